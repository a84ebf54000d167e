"""The registry type: named entries, a lookup whose refusal lists the known names, a line per entry for ``--help``.

The library's four registries are instances of it: the systems (:data:`chainedform.systems.SYSTEMS`),
the policy kinds (:data:`chainedform.agents.policies.registry.POLICIES`), the algorithms
(:data:`chainedform.agents.rl.algos.ALGOS`), and the residual bases
(:data:`chainedform.agents.residual.bases.BASES`), the last a :class:`View` of the policy kinds that
can carry a residual rather than a second list. Gymnasium's ``registry`` and rl-baselines3-zoo's
``ALGOS`` are the model; this module imports nothing of chainedform.

    >>> colours = Registry("colour", help=lambda rgb: f"#{rgb:06x}")
    >>> colours.register("red", 0xFF0000)
    16711680
    >>> colours.get("blue")
    Traceback (most recent call last):
    ...
    ValueError: unknown colour 'blue': allowed red
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

__all__ = ["Registry", "View"]

T = TypeVar("T")
U = TypeVar("U")


_MISSING: Any = object()


def _help(item: Any) -> str:
    return str(getattr(item, "help", ""))


class _Reads(Generic[T]):
    """The read side shared by a :class:`Registry` and a :class:`View`: lookup, names, description."""

    def __init__(
        self,
        what: str,
        *,
        label: Callable[[str, T], str] | None = None,
        help: Callable[[T], str] = _help,
        key: Callable[[str], str] | None = None,
    ) -> None:
        self.what = what
        self._label = label
        self._help = help
        self._key = key

    def _entries(self) -> dict[str, T]:
        raise NotImplementedError

    def get(self, name: str, default: Any = _MISSING) -> T:
        """The entry ``name`` (``default``, when given, for an unknown name: as ``dict.get``).

        Raises:
            ValueError: ``unknown <what> 'name': allowed a, b, c`` (one line) when there is none and
                no ``default``.
        """
        key = self._key(name) if self._key is not None and isinstance(name, str) else name
        try:
            return self._entries()[key]
        except (KeyError, TypeError):  # TypeError: an unhashable name
            if default is not _MISSING:
                return default
            raise ValueError(self.refusal(name)) from None

    def refusal(self, name: Any) -> str:
        """The one-line message :meth:`get` raises for ``name``, listing the known entries."""
        return f"unknown {self.what} {name!r}: allowed {self.allowed()}"

    def allowed(self) -> str:
        """The known entries as a message lists them (``a, b, c``; ``none registered`` when empty)."""
        return ", ".join(self.labels()) or "none registered"

    def labels(self) -> list[str]:
        """How each entry is written in messages and ``--help`` (its name, unless a ``label`` says otherwise)."""
        entries = self._entries()
        if self._label is None:
            return list(entries)
        return [self._label(name, item) for name, item in entries.items()]

    def names(self) -> list[str]:
        """The entries' names, in registration order."""
        return list(self._entries())

    def describe(self) -> str:
        """One line per entry, ``label: help`` (for ``--help``)."""
        entries = self._entries()
        lines = []
        for label, item in zip(self.labels(), entries.values(), strict=True):
            text = self._help(item)
            lines.append(f"{label}: {text}" if text else label)
        return "\n".join(lines)

    # the dict-like reads
    def __getitem__(self, name: str) -> T:
        return self._entries()[name]

    def __contains__(self, name: object) -> bool:
        try:
            return name in self._entries()
        except TypeError:
            return False

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._entries()))

    def __len__(self) -> int:
        return len(self._entries())

    def keys(self) -> list[str]:
        """The names (as ``dict.keys``)."""
        return self.names()

    def values(self) -> list[T]:
        """The entries, in registration order."""
        return list(self._entries().values())

    def items(self) -> list[tuple[str, T]]:
        """``(name, entry)`` pairs, in registration order."""
        return list(self._entries().items())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.what!r}: {', '.join(self._entries())})"


class Registry(_Reads[T]):
    """Named entries of one kind, in registration order.

    Args:
        what: the kind's name in messages (``"system"``: ``unknown system 'x': allowed ...``).
        label: ``(name, entry) -> str``, how an entry is written in the refusal's list and in
            :meth:`describe` (default: its name).
        help: ``entry -> str``, the entry's one line for :meth:`describe` (default: its ``help``
            attribute, if any).
        key: ``name -> name``, applied to a name before it is looked up (``str.lower``: a
            case-insensitive registry; names are registered as given).
    """

    def __init__(self, what: str, **options: Any) -> None:  # the options: label, help, key (above)
        super().__init__(what, **options)
        self._items: dict[str, T] = {}
        self._pending: list[Callable[[], object]] = []

    def defer(self, load: Callable[[], object]) -> None:
        """Run ``load`` before the registry is next read or written, and not before.

        ``load`` registers entries (it imports the modules that hold them): entries whose modules are
        costly to import are known without importing them until someone asks.
        """
        self._pending.append(load)

    def _load(self) -> None:
        while self._pending:
            self._pending.pop(0)()

    def _entries(self) -> dict[str, T]:
        self._load()
        return self._items

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        """Add ``item`` as ``name`` and return it.

        Registering the same (or an equal) entry again is a no-op, so that a module may be imported twice.

        Raises:
            ValueError: ``name`` holds another entry already and ``replace`` is False.
        """
        if not isinstance(name, str) or not name:
            raise TypeError(f"a {self.what}'s name must be a non-empty string, got {name!r}")
        self._load()
        old = self._items.get(name)
        if old is not None and not replace and old is not item and old != item:
            raise ValueError(f"{self.what} {name!r} is registered already (pass replace=True to redefine it)")
        self._items[name] = item
        return item

    # the dict-like writes (what ``monkeypatch.setitem`` uses): a registration with ``replace`` and its undoing
    def __setitem__(self, name: str, item: T) -> None:
        self.register(name, item, replace=True)

    def __delitem__(self, name: str) -> None:
        self.unregister(name)

    def unregister(self, name: str) -> T:
        """Remove the entry ``name`` and return it (a plugin's clean-up, a test's restore).

        Raises:
            ValueError: no such entry (the message lists the known ones).
        """
        item = self.get(name)
        del self._items[name]
        return item

    def view(
        self,
        what: str,
        convert: Callable[[str, T], U | None],
        *,
        label: Callable[[str, U], str] | None = None,
        help: Callable[[U], str] = _help,
    ) -> View[U]:
        """A live read-only :class:`View`: the entries ``convert`` maps to something (None: left out)."""
        return View(self, what, convert, label=label, help=help)


class View(_Reads[U]):
    """A read-only registry derived from another: a subset of its entries, each seen through ``convert``.

    It holds no list of its own: an entry registered in the parent later is in the view at once.

    Args:
        parent: the registry it reads.
        what: the kind's name in messages.
        convert: ``(name, entry) -> U | None``, the view of an entry (None: not in the view); it is
            called on each read, so it should be cheap (or cached).
        label: as :class:`Registry`'s.
        help: as :class:`Registry`'s.
    """

    def __init__(
        self,
        parent: Registry[Any],
        what: str,
        convert: Callable[[str, T], U | None],
        *,
        label: Callable[[str, U], str] | None = None,
        help: Callable[[U], str] = _help,
    ) -> None:
        super().__init__(what, label=label, help=help)
        self._parent = parent
        self._convert = convert

    def _entries(self) -> dict[str, U]:
        out = {}
        for name, item in self._parent.items():
            seen = self._convert(name, item)
            if seen is not None:
                out[name] = seen
        return out
