"""Checks for user input, applied once where it enters (constructors, reset options, CLI)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray


def plain(value: Any) -> str:
    """``value`` for a message: numpy scalars and arrays as plain numbers (``5.0``, not ``np.float64(5.0)``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)


def vector(name: str, value: Any, size: int) -> NDArray[np.float64]:
    """``value`` as a finite float array of shape ``(size,)``, or a ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} finite numbers, got {plain(value)}") from None
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def key_numbers(items: Any, sep: str, where: str, keys: Any = None) -> dict[str, float]:
    """``["a<sep>1", "b<sep>2e-3"]`` as ``{"a": 1.0, "b": 0.002}``, or a ValueError starting with ``where``.

    Each item is ``KEY<sep>NUMBER``; with ``keys``, KEY must be one of them; a key given twice is refused.
    """
    out: dict[str, float] = {}
    for item in items:
        key, found, value = item.partition(sep)
        key = key.strip()
        if not found or not key or (keys is not None and key not in keys):
            allowed = f" with KEY one of {', '.join(keys)}" if keys is not None else ""
            raise ValueError(f"{where} {item!r} is not KEY{sep}NUMBER{allowed}")
        if key in out:
            raise ValueError(f"{where} {key} given twice")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{where} {key} must be a number, got {value!r}") from None
    return out


def positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0, got {plain(value)}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {plain(value)}")
    return v


def nonnegative(name: str, value: Any) -> float:
    """``value`` as a finite float >= 0, or a ValueError naming ``name`` (an array, a string: refused by name)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number >= 0, got {plain(value)}") from None
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {plain(value)}")
    return v


def finite(name: str, value: Any) -> float:
    """``value`` as a finite float, or a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {plain(value)}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {plain(value)}")
    return v


def physical_memory() -> int | None:
    """The machine's physical memory [bytes], or None where the system does not say."""
    import os

    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def check_memory(name: str, count: int, bytes_each: int, share: float = 0.5) -> None:
    """Refuse ``count`` items of about ``bytes_each`` bytes each if they would take more than ``share`` of the memory.

    Raises:
        ValueError: naming ``name``, the estimate and the machine's memory.
    """
    total = physical_memory()
    need = int(count) * int(bytes_each)
    if total is not None and need > share * total:
        raise ValueError(
            f"{name}={count} would need about {need / 2**30:.1f} GiB ({bytes_each} bytes each), more than "
            f"{share:.0%} of this machine's {total / 2**30:.1f} GiB: at most {int(share * total) // bytes_each}"
        )


def steps_per_period(T: float, dt: float) -> int:
    """``T / dt`` as an integer, or a ValueError: a sampled plan needs whole samples per step."""
    n = round(T / dt)
    if n < 1 or abs(n * dt - T) > 1e-9 * T:
        raise ValueError(f"period T = {plain(T)} s must be a whole multiple of dt = {plain(dt)} s")
    return n


def in_range(name: str, value: Any, low: float, high: float, *, low_open: bool = False, unit: str = "") -> float:
    """``value`` as a finite float in ``[low, high]`` (``(low, high]`` if ``low_open``), else a ValueError.

    The message names ``name`` and the range (``unit`` follows it).
    """
    left = "(" if low_open else "["
    allowed = f"{left}{low:g}, {high:g}]{unit}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {allowed}, got {plain(value)}") from None
    if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        raise ValueError(f"{name} must be a number in {allowed}, got {plain(value)}")
    return v


MAX_FILE_BYTES = 64 << 20
"""The most bytes a structured file the project reads (JSON, YAML) may hold: 64 MiB."""

MAX_DEPTH = 64
"""The deepest nesting of lists and mappings a JSON or YAML file may hold."""

MAX_YAML_NODES = 100_000
"""The most nodes a YAML document may expand to, aliases counted at each use (an alias bomb expands to 10⁹)."""


def _yaml_size(root: Any) -> tuple[int, int]:
    """The nodes a composed YAML document expands to (aliases counted at each use) and its depth, without recursion."""
    import yaml

    total: dict[int, int] = {}
    memo: dict[int, tuple[int, int]] = {}
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if key in memo:
            continue
        kids = (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
            if isinstance(node, yaml.SequenceNode)
            else []
        )
        if not children_done:
            if key in total:  # a node met again while its children are pending: a recursive alias
                raise ValueError("a recursive alias")
            total[key] = 0
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in memo)
            continue
        size = 1 + sum(memo[id(k)][0] for k in kids)
        depth = 1 + max((memo[id(k)][1] for k in kids), default=0)
        memo[key] = (min(size, MAX_YAML_NODES + 1), depth)
    return memo[id(root)]


def unique_key_loader(base: Any = None) -> Any:
    """A YAML loader class (``base``, default ``yaml.SafeLoader``) that refuses a key given twice in one mapping.

    PyYAML keeps the last of two equal keys, so a duplicated key (or a duplicated algorithm block)
    would silently drop the first; this loader raises a ``yaml.constructor.ConstructorError``
    naming the key and its line instead. Merge keys (``<<``) still merge. A document whose aliases
    expand to more than :data:`MAX_YAML_NODES` nodes, or that nests deeper than :data:`MAX_DEPTH`,
    is refused (``yaml.YAMLError``) before anything of it is built.
    """
    import yaml

    class UniqueKeyLoader(base or yaml.SafeLoader):  # type: ignore[misc]
        def fetch_flow_collection_start(self, token_class: Any) -> None:
            if self.flow_level >= MAX_DEPTH:  # before the scanner's work grows with the square of the depth
                raise yaml.scanner.ScannerError(None, None, f"it nests deeper than {MAX_DEPTH}", self.get_mark())
            super().fetch_flow_collection_start(token_class)

        def get_single_node(self) -> Any:
            node = super().get_single_node()
            if node is not None:
                size, depth = _yaml_size(node)
                if size > MAX_YAML_NODES:
                    raise yaml.YAMLError(f"its aliases expand to more than {MAX_YAML_NODES} nodes (an alias bomb?)")
                if depth > MAX_DEPTH:
                    raise yaml.YAMLError(f"it nests {depth} deep, more than {MAX_DEPTH}")
            return node

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            if isinstance(node, yaml.MappingNode):
                seen: set[Any] = set()
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue
                    key = self.construct_object(key_node, deep=True)
                    try:
                        duplicate = key in seen
                        seen.add(key)
                    except TypeError:  # an unhashable key: PyYAML's own message follows
                        continue
                    if duplicate:
                        raise yaml.constructor.ConstructorError(
                            None,
                            None,
                            f"key {key!r} given twice (each key or block may appear once)",
                            key_node.start_mark,
                        )
            return super().construct_mapping(node, deep=deep)

    return UniqueKeyLoader


def load_yaml(path: Any, what: str, loader: Any = None) -> Any:
    """The YAML file ``path`` parsed, each key once (:func:`unique_key_loader`), or a one-line ValueError.

    Args:
        path: the file.
        what: how the message names the file (``"config file"``, ``"sweep"``).
        loader: a loader class to start from (default ``yaml.SafeLoader``).

    Raises:
        ValueError: the file cannot be read, is not UTF-8, is not valid YAML or gives a key twice;
            the message names the file (and the line).
    """
    import yaml

    text = read_text(path, what)
    try:
        return yaml.load(text, Loader=unique_key_loader(loader))  # noqa: S506 (a safe loader)
    except RecursionError:
        raise ValueError(f"{what} {path}: not valid YAML: it nests deeper than {MAX_DEPTH}") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{what} {path}: not valid YAML{line}: {e.problem or e.context}") from None
    except yaml.YAMLError as e:
        raise ValueError(f"{what} {path}: not valid YAML: {' '.join(str(e).split())}") from None


# --------------------------------------------------------------------------- records read from files


def shown(value: Any, limit: int = 60) -> str:
    """``value`` for a message, cut to ``limit`` characters (a file may hold anything)."""
    text = json.dumps(value) if isinstance(value, (dict, list, str, type(None), bool)) else plain(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_int(lo: int | None = None, hi: int | None = None) -> Callable[[Any], bool]:
    """A predicate: an integer (not a bool) in ``[lo, hi]``."""

    def ok(v: Any) -> bool:
        return bool(
            isinstance(v, (int, np.integer))
            and not isinstance(v, bool)
            and (lo is None or v >= lo)
            and (hi is None or v <= hi)
        )

    return ok


def is_number(lo: float | None = None) -> Callable[[Any], bool]:
    """A predicate: a finite real number (not a bool), at least ``lo``."""

    def ok(v: Any) -> bool:
        return bool(
            isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, bool)
            and math.isfinite(v)
            and (lo is None or v >= lo)
        )

    return ok


def is_str(v: Any) -> bool:
    """A predicate: a non-empty string."""
    return isinstance(v, str) and v != ""


def is_bool(v: Any) -> bool:
    """A predicate: true or false."""
    return isinstance(v, (bool, np.bool_))


def is_sha256(v: Any) -> bool:
    """A predicate: 64 lowercase hex digits."""
    return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)


def optional(ok: Callable[[Any], bool]) -> Callable[[Any], bool]:
    """A predicate: None, or what ``ok`` accepts."""
    return lambda v: v is None or ok(v)


def list_of(ok: Callable[[Any], bool]) -> Callable[[Any], bool]:
    """A predicate: a list whose every item ``ok`` accepts."""
    return lambda v: isinstance(v, list) and all(ok(x) for x in v)


def check_record(data: Any, where: str, fields: Any, required: Any = ()) -> dict[str, Any]:
    """Check a record read from a file: a mapping, its ``required`` keys present, each of ``fields`` as expected.

    Args:
        data: what the file held (parsed JSON).
        where: the file, as the message names it.
        fields: ``{key: (predicate, "what is expected")}``; keys not listed are not checked.
        required: keys that must be present.

    Returns:
        ``data``.

    Raises:
        ValueError: one line naming ``where``, the key, the value and what was expected.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{where}: must hold a JSON object, got {shown(data)}")
    for key in required:
        if key not in data:
            raise ValueError(f"{where}: the key {key!r} is missing (expected {fields[key][1]})")
    for key, (ok, expected) in fields.items():
        if key in data and not ok(data[key]):
            raise ValueError(f"{where}: key {key!r} is {shown(data[key])}, expected {expected}")
    return data


def json_depth(data: Any) -> int:
    """How deep lists and mappings nest in ``data`` (0 for a scalar), without recursion."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, depth)
            if depth <= MAX_DEPTH:
                stack.extend((v, depth + 1) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def read_json(path: Any, what: str, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """The JSON file ``path``, or a one-line ValueError naming ``what`` and the file.

    At most ``max_bytes`` are read and at most :data:`MAX_DEPTH` levels of nesting accepted.

    Raises:
        ValueError: unreadable, larger than ``max_bytes``, not UTF-8, not JSON, nested too deep.
    """
    text = read_text(path, what, max_bytes)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{what} {path}: not valid JSON ({e})") from None
    except RecursionError:
        data = None
    if data is None and text.strip() != "null" or json_depth(data) > MAX_DEPTH:
        raise ValueError(f"{what} {path}: nests lists or objects deeper than {MAX_DEPTH}; not a file chainedform wrote")
    return data


def read_text(path: Any, what: str, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the file ``path`` (at most ``max_bytes``), or a one-line ValueError naming ``what``."""
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
        if len(data) > max_bytes:
            raise ValueError(f"{what} {path}: larger than {max_bytes} bytes, more than such a file holds; not read")
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{what} {path}: not UTF-8 text (byte {e.start}: {e.reason})") from None
    except OSError as e:
        raise ValueError(f"{what} {path}: cannot be read ({e.strerror})") from None
