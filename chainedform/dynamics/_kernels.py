"""Compiled loops over a batch (numba), with the numpy code as the fallback.

The chained form's batch plant step (:func:`~chainedform.dynamics.chained.chained_zoh_rows`) runs
as a numba loop over the sub-envs that calls the single env's scalar code, ``chained_zoh``,
compiled: one implementation, the same numbers bit for bit, 2-3x faster than numpy on its rows.
The manipulator's (:func:`~chainedform.dynamics.manipulator.manipulator_zoh` on rows) is one
vectorised loop too, with one ``tan`` per plant from numpy instead of scalar ``cos``/``sin`` at the
four nodes (those made an earlier compiled step slower than numpy's SIMD ones): within rounding of
the numpy step, 1.5-3x faster. The rest of the vector env's step (the actions' clip, the errors,
failure, reward and observation: :mod:`chainedform.envs.transition`) is a few compiled loops
around numpy's ``log``, each simple enough to vectorise (one fused loop over all of it, with its
many memory streams and branches, was 2-3x slower than these).
Numba is a dependency (the env's batch step, :mod:`chainedform.envs.transition`, is compiled loops
only); the plant steps here keep a numpy path: without numba, with the environment variable
``CHAINEDFORM_KERNELS=numpy`` (read at import), or after ``set_kernels("numpy")``, numpy runs.
Numba is imported on the first call of a kernel, not with this module, and each kernel is compiled
once per install: numba caches the machine code (``cache=True``) and later processes load it.
"""

from __future__ import annotations

import importlib.util
import os
import threading
from collections.abc import Callable
from types import CodeType
from typing import Any

__all__ = ["KERNELS", "jit", "jit_inline", "jit_loop", "kernels", "set_kernels"]

KERNELS = ("numba", "numpy")
"""The paths :func:`set_kernels` takes."""

# importing numba costs a process 1-2 s, which the numpy path, the paper's reproduction and the CLI's help do not need
_HAVE_NUMBA = importlib.util.find_spec("numba") is not None  # optional: the numpy path is complete without it

_state = {"kernels": "numba" if _HAVE_NUMBA and os.environ.get("CHAINEDFORM_KERNELS") != "numpy" else "numpy"}
_compiling = threading.RLock()


def kernels() -> str:
    """The batch path in use: ``"numba"`` or ``"numpy"``."""
    return _state["kernels"]


def set_kernels(name: str) -> str:
    """Select the batch path (``"numba"`` needs numba installed); returns the previous one."""
    if name not in KERNELS:
        raise ValueError(f"kernels must be one of {', '.join(KERNELS)}, got {name!r}")
    if name == "numba" and not _HAVE_NUMBA:
        raise ValueError("kernels='numba' needs numba installed (pip install numba)")
    previous = _state["kernels"]
    _state["kernels"] = name
    return previous


class _Kernel:
    """``numba.njit(**options)(f)``, made on the first call: numba is imported then, not at definition.

    That first call also swaps the dispatcher in for every placeholder ``f``'s module holds of it,
    and, before numba compiles ``f``, for the placeholders of the kernels ``f`` calls (numba types
    a callee only if it is a dispatcher); later calls from that module reach numba directly.
    ``cache=True``: numba writes the machine code next to the module (or into its user cache when
    that folder is not writable), and a later process loads it instead of compiling.
    """

    def __init__(self, f: Callable[..., Any], options: dict[str, Any]) -> None:
        self.py_func = f
        self._options = options
        self._dispatcher: Any = None
        self.__name__, self.__qualname__, self.__doc__ = f.__name__, f.__qualname__, f.__doc__
        self.__module__, self.__wrapped__ = f.__module__, f

    def __call__(self, *args: Any) -> Any:
        """``f(*args)`` compiled."""
        return self.dispatcher(*args)

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher of ``f`` (numba imported and the dispatcher made on first use)."""
        if self._dispatcher is None:
            with _compiling:
                if self._dispatcher is None:
                    self._dispatcher = self._make()
        return self._dispatcher

    def _make(self) -> Any:
        try:
            import numba
        except ImportError:  # pragma: no cover  (found but broken, e.g. built for another numpy): numpy from now
            _state["kernels"] = "numpy"
            return self.py_func

        module = self.py_func.__globals__
        for name in _global_names(self.py_func.__code__):
            callee = module.get(name)
            if isinstance(callee, _Kernel):
                module[name] = callee.dispatcher
        dispatcher = numba.njit(**self._options)(self.py_func)
        for name in [name for name, value in module.items() if value is self]:
            module[name] = dispatcher
        return dispatcher


def _global_names(code: CodeType) -> set[str]:
    """The names ``code`` and the functions defined in it read (globals among them)."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, CodeType):
            names |= _global_names(const)
    return names


def _kernel(f: Callable[..., Any], **options: Any) -> Callable[..., Any]:
    if not _HAVE_NUMBA:  # pragma: no cover
        return f
    return _Kernel(f, {"cache": True, **options})


def jit(f: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit(cache=True)`` of ``f``, compiled on its first call; ``f`` itself without numba."""
    return _kernel(f)


def jit_inline(f: Callable[..., Any]) -> Callable[..., Any]:
    """As :func:`jit`, inlined into the kernels that call it (so that their loops vectorise)."""
    return _kernel(f, inline="always")


def jit_loop(f: Callable[..., Any]) -> Callable[..., Any]:
    """As :func:`jit`, without the checks for a zero divisor (``f`` has none), which keep a loop scalar.

    With them (numba's default, Python's ``ZeroDivisionError``), LLVM does not vectorise a loop
    that divides: the manipulator's step runs 3x slower.
    """
    return _kernel(f, error_model="numpy")
