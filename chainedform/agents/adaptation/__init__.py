"""The adaptation module (Rapid Motor Adaptation's, supervised): the plant estimated from the episode's history.

* :mod:`~chainedform.agents.adaptation.features`: a window of (measurement, input) history as the
  least-squares fits that make the plant visible (numpy).
* :mod:`~chainedform.agents.adaptation.estimator`: :class:`PlantEstimator`, the network from those
  features to the episode's plant vector (:func:`~chainedform.scenarios.plant_vector`), run in numpy
  from its shipped weights; :func:`load_estimator`, :func:`shipped_estimator`, :func:`vector_perturbation`.
* :mod:`~chainedform.agents.adaptation.policy`: :class:`LearnedTVLQRPolicy` (``tvlqr-learned``).
* :mod:`~chainedform.agents.rl.estimator_train`: the data and the training (torch, imported only there).
"""

from chainedform.agents.adaptation.estimator import (
    Estimator,
    PlantEstimator,
    TruePlant,
    check_plant_vector,
    check_window,
    load_estimator,
    shipped_estimator,
    vector_perturbation,
)
from chainedform.agents.adaptation.features import FeatureMap, feature_map
from chainedform.agents.adaptation.policy import LearnedTVLQRPolicy

__all__ = [
    "Estimator",
    "FeatureMap",
    "LearnedTVLQRPolicy",
    "PlantEstimator",
    "TruePlant",
    "check_plant_vector",
    "check_window",
    "feature_map",
    "load_estimator",
    "shipped_estimator",
    "vector_perturbation",
]
