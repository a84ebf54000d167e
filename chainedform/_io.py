"""Atomic file writes: a file is either its old content or its complete new content, never a part.

Each writer writes a temporary file in the destination's folder (so the rename stays on one
filesystem), flushes it to disk, and :func:`os.replace` s it into place; on an error the
temporary file is removed and the destination is untouched.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_NAME",
    "OutputLock",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_file",
    "file_sha256",
    "publish",
    "staging",
    "write_json",
]

LOCK_NAME = ".chainedform.lock"
"""The lock file a command creates (exclusively) in its output folder while it writes there."""


@contextmanager
def atomic_path(path: str | Path, *, overwrite: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` that is renamed to ``path`` when the block succeeds.

    For writers that take a file name (``fig.savefig(tmp)``, ``model.save(tmp)``). The temporary
    name keeps ``path``'s suffix, so writers that infer the format from it still do. The writer
    must create the file; it is created with the usual permissions (the process's umask).

    Args:
        path: the destination; its folder must exist.
        overwrite: replace an existing ``path``; if false, the rename is exclusive (a hard link), so a
            file that appeared since the caller's check is kept and FileExistsError raised.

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
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if path exists, atomically
            except FileExistsError:
                raise FileExistsError(f"{path} exists; not overwriting it") from None
            tmp.unlink()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes, *, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); returns ``path``."""
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "xb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8", *, overwrite: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically, encoded as is (no newline translation); returns ``path``."""
    return atomic_write_bytes(path, text.encode(encoding), overwrite=overwrite)


def write_json(path: str | Path, data: Any, *, overwrite: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically, creating its folder.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false (checked again at the rename).
        ValueError: ``data`` holds a NaN or an infinity (JSON has none); nothing is written.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; not overwriting it")
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"  # fails before anything is written
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, text, overwrite=overwrite)


def check_output_file(path: str | Path, option: str, *, force: bool) -> Path:
    """Check, before any work, that the file ``path`` given by ``option`` can be written.

    Raises:
        ValueError: ``path`` is a folder, or a part of its folder is a file, or it exists and not
            ``force``; the message names ``option``.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"argument {option}: {path} is a folder; give a file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"argument {option}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise ValueError(f"argument {option}: cannot write into {parent} (permission denied)")
            break
    if path.exists() and not force:
        raise ValueError(f"argument {option}: {path} already exists: pass --force to overwrite it, or choose another")
    return path


def file_sha256(path: str | Path) -> str:
    """The hex sha256 of the file at ``path`` (binds a model file to its metadata)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class OutputLock:
    """Hold an output folder for one writer: ``folder/.chainedform.lock``, created with ``O_EXCL``.

    Taken when a command starts, before its overwrite check, and released when it ends, so the
    check and the writes agree: a second command on the same folder is refused at once instead of
    mixing its files with the first one's. A lock left by a killed process names its pid; delete
    it when no command is running.

    Args:
        folder: the output folder, created if missing.
        option: the option naming the folder in the message (``"--out"``).

    Raises:
        FileExistsError: another command holds the folder (on :meth:`acquire`).
    """

    def __init__(self, folder: str | Path, option: str = "--out") -> None:
        self.folder, self.option = Path(folder), option
        self.path = self.folder / LOCK_NAME
        self.held = self.created = False

    def acquire(self) -> OutputLock:
        """Create the lock file, or raise FileExistsError naming the holder."""
        if self.folder.exists() and not self.folder.is_dir():
            raise NotADirectoryError(f"argument {self.option}: {self.folder} exists and is not a folder")
        self.created = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = self.path.read_text(errors="replace").strip() or "unknown"
            raise FileExistsError(
                f"argument {self.option}: {self.folder} is being written by another command (pid {holder}); "
                f"if none is running, delete {self.path}"
            ) from None
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        self.held = True
        return self

    def release(self) -> None:
        """Remove the lock file (if this object holds it)."""
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False
            if self.created:  # a refused or failed command leaves no empty folder behind
                try:
                    self.folder.rmdir()
                except OSError:
                    pass

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextmanager
def staging(folder: str | Path) -> Iterator[Path]:
    """A fresh hidden folder inside ``folder`` to write a run's files into, removed at the end.

    Files written there are on the destination's filesystem, so :func:`publish` renames them.
    """
    path = Path(folder) / f".staging-{secrets.token_hex(6)}"
    path.mkdir(parents=True)
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def publish(folder: str | Path, files: dict[str, bytes | Path], manifest: str, stale: tuple[str, ...] = ()) -> Path:
    """Put a set of files into ``folder`` so that a reader never takes a mix of two runs for one.

    Every file is first written complete beside its destination; then the old manifest is
    removed, the files are renamed into place, the names of ``stale`` not in ``files`` (what an
    earlier run wrote and this one does not: a replaced run is replaced, not merged) are deleted,
    and the manifest (name → sha256) is written last. A folder whose manifest is missing or
    disagrees with a file's hash holds an incomplete write.

    Args:
        folder: the destination folder (must exist).
        files: file name → its content, or a finished temporary file to rename into place.
        manifest: the manifest's file name.
        stale: names an earlier run of the same command may have left.

    Returns:
        The manifest's path.
    """
    folder = Path(folder)
    staged: list[tuple[Path, Path]] = []
    try:
        for name, content in files.items():
            if isinstance(content, Path):
                staged.append((content, folder / name))
                continue
            tmp = folder / f".{name}.{secrets.token_hex(6)}.tmp"
            with open(tmp, "xb") as f:
                f.write(content)
                f.flush()
                os.fsync(f.fileno())
            staged.append((tmp, folder / name))
        hashes = {dest.name: file_sha256(tmp) for tmp, dest in staged}
        text = json.dumps({"files": hashes}, indent=2) + "\n"
        (folder / manifest).unlink(missing_ok=True)
        for tmp, dest in staged:
            os.replace(tmp, dest)
        staged = []
    finally:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
    for name in stale:
        if name not in files:
            (folder / name).unlink(missing_ok=True)
    return atomic_write_text(folder / manifest, text)
