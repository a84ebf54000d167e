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
Numba is imported when a kernel is first compiled, not with this module, and each kernel is compiled
once per install: numba caches the machine code (``cache=True``) and later processes load it. A
kernel's first calls on a small batch run its Python function instead (:data:`INTERPRETED_CALLS`),
so a short run (an evaluation of one episode) neither imports numba nor compiles.
"""

from __future__ import annotations

import importlib.util
import os
import threading
from collections.abc import Callable
from types import CodeType
from typing import Any

__all__ = [
    "INTERPRETED_CALLS",
    "INTERPRETED_ROWS",
    "KERNELS",
    "jit",
    "jit_inline",
    "jit_loop",
    "kernels",
    "set_interpreted_calls",
    "set_kernels",
]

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
        _MADE.append(self)
        self.py_func = f
        self._options = options
        self._dispatcher: Any = None
        self._calls = 0
        self.__name__, self.__qualname__, self.__doc__ = f.__name__, f.__qualname__, f.__doc__
        self.__module__, self.__wrapped__ = f.__module__, f

    def __call__(self, *args: Any) -> Any:
        """``f(*args)``: interpreted while the work is small (see :data:`INTERPRETED_CALLS`), then compiled."""
        if self._dispatcher is None:
            if _inside.depth:  # called by a kernel running interpreted: part of its call, not one of its own
                return self.py_func(*args)
            if self._calls < _tier["calls"] and _small(args):
                self._calls += 1
                _inside.depth += 1
                try:
                    return self.py_func(*args)
                finally:
                    _inside.depth -= 1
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


INTERPRETED_CALLS = 2000
"""A kernel's first calls on a small batch (at most :data:`INTERPRETED_ROWS` rows) run its Python
function, numba neither imported nor compiling; the next call compiles it (or loads it from the cache).

Compiling a kernel costs a process 0.2-0.6 s (2 cores), and an evaluation of one episode calls each
kernel 500 times on one row: interpreted, those calls cost less than the compilation. The function
is the same (loops over the rows, in the same order, on float64 scalars), so the numbers are too:
``tests/test_kernels.py`` holds the two tiers equal bit for bit on every scenario.
``CHAINEDFORM_INTERPRETED_CALLS`` (read at import) sets the number; 0 compiles on the first call."""

INTERPRETED_ROWS = 8
"""The largest batch a kernel runs interpreted (the largest size of an argument's last axis)."""


class _Depth(threading.local):
    depth = 0  # this thread's kernels running interpreted, one inside the other


_inside = _Depth()
_tier = {"calls": int(os.environ.get("CHAINEDFORM_INTERPRETED_CALLS", INTERPRETED_CALLS)), "rows": INTERPRETED_ROWS}


def set_interpreted_calls(calls: int) -> int:
    """Set how many of each kernel's first small calls run interpreted (0: compile at the first call).

    Returns the previous number.
    """
    if not isinstance(calls, int) or calls < 0:
        raise ValueError(f"calls must be a non-negative int, got {calls!r}")
    previous = _tier["calls"]
    _tier["calls"] = calls
    return previous


def _small(args: tuple[Any, ...]) -> bool:
    """Whether the call's batch has at most :data:`INTERPRETED_ROWS` rows.

    A kernel's batch is its first array argument's first axis, or its last for an array of
    (components, rows): a state ``(6, N)`` or an input ``(2, N)``.
    """
    for a in args:
        shape = getattr(a, "shape", None)
        if shape:
            rows = shape[-1] if len(shape) == 2 and shape[0] in (2, 6) else shape[0]
            return bool(rows <= _tier["rows"])
    return True


_MADE: list[_Kernel] = []
"""Every kernel made, in the order of definition."""


def _forget_compiled() -> None:
    """Every kernel back to its state before its first call (a test's way to run the interpreted tier again)."""
    with _compiling:
        for kernel in _MADE:
            dispatcher, kernel._dispatcher, kernel._calls = kernel._dispatcher, None, 0
            if dispatcher is None:
                continue
            module = kernel.py_func.__globals__
            for name in [name for name, value in module.items() if value is dispatcher]:
                module[name] = kernel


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
