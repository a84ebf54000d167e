"""Atomic file writes: a file is either its old content or its complete new content, never a part.

Each writer writes a temporary file in the destination's folder (so the rename stays on one
filesystem), flushes it to disk, and :func:`os.replace` s it into place; on an error the
temporary file is removed and the destination is untouched.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "write_json"]


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` that is renamed to ``path`` when the block succeeds.

    For writers that take a file name (``fig.savefig(tmp)``, ``model.save(tmp)``). The temporary
    name keeps ``path``'s suffix, so writers that infer the format from it still do. The writer
    must create the file; it is created with the usual permissions (the process's umask).

    Args:
        path: the destination; its folder must exist.

    Yields:
        The temporary path, in ``path``'s folder, not yet existing.

    Raises:
        FileNotFoundError: the block ended without creating the temporary file.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp{path.suffix}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp, open(tmp, "xb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, encoded as is (no newline translation); returns ``path``."""
    return atomic_write_bytes(path, text.encode(encoding))


def write_json(path: str | Path, data: Any, *, overwrite: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path``, creating its folder.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; not overwriting it")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path
