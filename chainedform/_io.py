"""Saved files that are whole: atomic files, file sets that switch as one, and output-folder locks.

* :func:`atomic_path` and the ``atomic_write_*`` helpers: a file is either its old content or its
  complete new content. Each is written beside its destination, flushed to disk and
  :func:`os.replace` d into place; on an error the temporary file is removed.
* :func:`switch` and :func:`publish`: a set of files (a benchmark's three, a comparison's five, a
  training checkpoint) is written whole into a staging folder beside its destination, then a
  *switch record* (``.chainedform.switch.json``) naming the set is written atomically: that write
  is the instant the new set replaces the old one. The files are then renamed into place and the
  record removed. A command killed before the record is written leaves the old set (its staging
  folder is removed by the next command); one killed after it leaves a record that the next
  command on the folder carries out (:func:`settle`), so the folder holds the old set or the new
  one, never a mix, and nothing of the old set is lost before the new one is whole.
* :class:`OutputLock`: an output folder is held by one command at a time, with an OS lock
  (``flock``) on ``.chainedform.lock`` that the system releases when the holder ends, killed or not.
  Taking it settles what an interrupted command left there.
* A full disk (``ENOSPC``) is raised as :class:`DiskFullError`, whose message names the path and
  says what was kept.
* :func:`signature` and :func:`check_signature`: the files the project must pickle (a training
  env in progress, SB3's replay buffer, Ray Tune's ``tuner.pkl``) are read only when they carry
  the HMAC this user's key (:data:`KEY_FILE`) gave them when they were written: a pickle from
  elsewhere can run code, so it is refused before it is opened.
"""

from __future__ import annotations

import errno
import hashlib
import hmac
import json
import os
import re
import secrets
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_NAME",
    "SWITCH_NAME",
    "DiskFullError",
    "OutputLock",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_file",
    "check_signature",
    "current",
    "file_sha256",
    "is_leftover",
    "publish",
    "settle",
    "signature",
    "staging",
    "switch",
    "write_json",
]

LOCK_NAME = ".chainedform.lock"
"""The lock file of an output folder: a command holds an OS lock on it while it writes there."""

SWITCH_NAME = ".chainedform.switch.json"
"""The switch record of a folder: present only between a file set's commit and its last rename."""

STAGING_PREFIX = ".staging-"
"""Name prefix of the folders a file set is written into before it switches."""

NEXT_PREFIX = ".next-"
"""Name prefix of the folders a long writer (a ``train --force`` over an earlier run) fills before they switch.

Unlike a staging folder, such a folder is not removed as a leftover: its writer decides (a run
with a checkpoint in it is continued by ``--resume``)."""

_TEMPORARY = re.compile(r"\..+\.[0-9a-f]{12}\.tmp(\.[A-Za-z0-9]+)?|\.evaluations\.tmp\.npz")
"""Names of the temporary files of :func:`atomic_path` (and of the validation's history)."""


class DiskFullError(OSError):
    """The disk (or quota) is full: the message names the path written and what was kept.

    Args:
        path: the file or folder being written.
        kept: what the failed write left, e.g. ``"the previous file is unchanged"``.
    """

    def __init__(self, path: str | Path, kept: str) -> None:
        super().__init__(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        self.kept = kept

    def __str__(self) -> str:
        return f"{self.strerror} writing {self.filename}: {self.kept}"


@contextmanager
def naming_full_disk(path: str | Path, kept: str) -> Iterator[None]:
    """Raise an ``ENOSPC`` from the block as :class:`DiskFullError` naming ``path`` and ``kept``."""
    try:
        yield
    except DiskFullError:
        raise
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise DiskFullError(path, kept) from e
        raise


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
        DiskFullError: the disk is full; ``path`` is as it was.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp{path.suffix}")
    kept = f"the previous {path.name} is unchanged" if path.exists() else "nothing was written"
    try:
        with naming_full_disk(path, kept):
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


# --------------------------------------------------------------------------- signed files

KEY_FILE = "CHAINEDFORM_KEY_FILE"
"""The environment variable naming this user's signing key (default ``~/.local/state/chainedform/signing.key``)."""


def _key_path() -> Path:
    named = os.environ.get(KEY_FILE)
    if named:
        return Path(named)
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "chainedform" / "signing.key"


def _signing_key() -> bytes:
    """This user's secret key (32 random bytes, created on first use, readable by the user alone)."""
    path = _key_path()
    try:
        key = path.read_bytes()
    except FileNotFoundError:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another process created it meanwhile
            key = path.read_bytes()
        else:
            key = secrets.token_bytes(32)
            with os.fdopen(fd, "wb") as f:
                f.write(key)
                f.flush()
                os.fsync(f.fileno())
    if len(key) != 32:
        raise ValueError(f"signing key {path}: holds {len(key)} bytes, expected 32; delete it (or set {KEY_FILE})")
    return key


def signature(path: str | Path) -> str:
    """The hex HMAC-SHA256 of the file at ``path`` under this user's key: record it where the file is named."""
    mac = hmac.new(_signing_key(), digestmod=hashlib.sha256)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            mac.update(block)
    return mac.hexdigest()


def check_signature(path: str | Path, recorded: Any, what: str, way_out: str) -> Path:
    """Check that the file ``path`` carries the signature ``recorded`` (from :func:`signature`), before it is read.

    Args:
        path: the file (a pickle).
        recorded: the signature recorded when it was written (None: none was).
        what: how the message names the file (``"replay buffer"``).
        way_out: what the user can do instead (``"start the run again with --force"``).

    Raises:
        ValueError: one line naming the file: it is missing, was not signed, or was signed by
            another key or changed since (written elsewhere, truncated, replaced).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {path} is missing; {way_out}")
    why = None
    if not isinstance(recorded, str):
        why = "no signature of it is recorded"
    elif not hmac.compare_digest(recorded, signature(path)):
        why = "it does not carry the signature recorded for it (written elsewhere, or changed since)"
    if why is not None:
        raise ValueError(
            f"{what} {path} was not written by chainedform under this user's key: {why}; a pickle from "
            f"elsewhere can run code, so it is not read; {way_out}"
        )
    return path


# --------------------------------------------------------------------------- file sets


@contextmanager
def staging(folder: str | Path) -> Iterator[Path]:
    """A fresh hidden folder inside ``folder`` to write a file set into, removed at the end.

    Files written there are on the destination's filesystem, so :func:`switch` renames them.
    A staging folder left by a killed command is removed by the next :func:`settle`. A full disk
    met in the block is a :class:`DiskFullError` saying that the earlier files are kept.
    """
    path = Path(folder) / f"{STAGING_PREFIX}{secrets.token_hex(6)}"
    kept = f"the earlier files in {folder} are kept"  # nothing written into a staging folder touches them
    try:
        with naming_full_disk(folder, kept):
            path.mkdir(parents=True)
            yield path
    finally:
        if not _committed(path):  # a committed set not yet all in place is the next settle's to finish
            shutil.rmtree(path, ignore_errors=True)


def _committed(staged: Path) -> bool:
    try:
        return _switch_record(staged.parent / SWITCH_NAME)["staging"] == staged.name
    except (OSError, ValueError):
        return False


def switch(folder: str | Path, staged: str | Path, names: Sequence[str], remove: Sequence[str] = ()) -> None:
    """Replace the files ``names`` of ``folder`` by those of the staging folder ``staged``, as one set.

    The switch record is written first (atomically: the commit), then each file is renamed into
    place, the files of ``remove`` not in ``names`` are deleted (an earlier set's member this one
    lacks: a replaced set is replaced, not merged) and the record is removed. Killed before the
    record exists, ``folder`` keeps its old set; killed after, :func:`settle` finishes the switch.

    Args:
        folder: the destination folder.
        staged: a folder inside ``folder`` (see :func:`staging`) holding every file of ``names``, complete.
        names: the files of the set.
        remove: names an earlier set may hold.

    Raises:
        DiskFullError: the record could not be written; ``folder`` is unchanged.
    """
    folder, staged = Path(folder), Path(staged)
    if staged.parent.resolve() != folder.resolve():
        raise ValueError(f"the staging folder {staged} must be inside {folder}")
    missing = [n for n in names if not (staged / n).exists()]
    if missing:
        raise FileNotFoundError(f"{staged}: the set lacks {', '.join(missing)}")
    record = {"staging": staged.name, "files": list(names), "remove": [n for n in remove if n not in names]}
    with naming_full_disk(folder, f"the earlier files in {folder} are kept"):
        for name in names:  # the files' content reaches the disk before the record that makes them the set
            if (staged / name).is_file():
                with open(staged / name, "rb+") as f:
                    os.fsync(f.fileno())
        atomic_write_text(folder / SWITCH_NAME, json.dumps(record, indent=2) + "\n")
    _fsync_folder(folder)
    try:
        _carry_out(folder, record)
    except BaseException as e:
        try:  # once more: a rename that failed once (or Ctrl-C) need not leave the switch to the next command
            _carry_out(folder, record)
        except Exception:
            raise e from None  # the record stays: the next command on the folder finishes the switch
        if not isinstance(e, Exception):
            raise


def _carry_out(folder: Path, record: Mapping[str, Any]) -> None:
    """Do the renames and deletions of a switch record (again: each step is skipped once done)."""
    staged = folder / record["staging"]
    for name in record["files"]:
        if (staged / name).exists():
            if (staged / name).is_dir() or (folder / name).is_dir():  # a folder of the set replaces what is there
                _remove(folder / name)
            os.replace(staged / name, folder / name)
    for name in record["remove"]:
        _remove(folder / name)
    _fsync_folder(folder)
    (folder / SWITCH_NAME).unlink(missing_ok=True)
    shutil.rmtree(staged, ignore_errors=True)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # a platform without directory handles: the renames are still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _switch_record(path: Path) -> dict[str, Any]:
    """The switch record at ``path``, checked, or a ValueError naming the file."""
    try:
        with open(path, "rb") as f:
            raw = f.read((1 << 20) + 1)
        if len(raw) > 1 << 20:
            raise ValueError("larger than 1 MiB")
        record = json.loads(raw.decode("utf-8"))
    except (ValueError, RecursionError) as e:  # not UTF-8, not JSON, too large, nested too deep to parse
        text = " ".join(str(e).split())[:160]
        raise ValueError(f"{path}: not a switch record written by chainedform ({text}); delete it") from None
    ok = (
        isinstance(record, dict)
        and isinstance(record.get("staging"), str)
        and record["staging"].startswith((STAGING_PREFIX, NEXT_PREFIX))
        and "/" not in record["staging"]
        and all(isinstance(record.get(k), list) for k in ("files", "remove"))
        and all(
            isinstance(n, str) and n and "/" not in n and n not in (".", "..")
            for k in ("files", "remove")
            for n in record[k]
        )
    )
    if not ok:
        raise ValueError(f"{path}: not a switch record written by chainedform; delete it")
    return record


def current(path: str | Path) -> Path:
    """Where a reader finds the file ``path`` now, without writing anything.

    Between a switch's commit and its last rename (or after a kill there, until the next command
    on the folder settles it), a file of the set may still be in the staging folder: a reader
    that takes each file of the set from here sees the new set whole, never a mix of two.
    """
    path = Path(path)
    record_path = path.parent / SWITCH_NAME
    if not record_path.is_file():
        return path
    try:
        record = _switch_record(record_path)
    except (OSError, ValueError):
        return path
    staged = path.parent / record["staging"] / path.name
    return staged if path.name in record["files"] and staged.exists() else path


def is_leftover(name: str) -> bool:
    """Whether ``name`` is a temporary file or staging folder of an interrupted write."""
    return name.startswith(STAGING_PREFIX) or _TEMPORARY.fullmatch(name) is not None


def settle(folder: str | Path) -> None:
    """Finish what an interrupted command left in ``folder``: a committed switch, temporary files.

    Call it holding the folder (:class:`OutputLock` does, when taken): a switch record is carried
    out, then the staging folders and temporary files of writes that did not commit are removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return
    record_path = folder / SWITCH_NAME
    if record_path.is_file():
        _carry_out(folder, _switch_record(record_path))
    for p in folder.iterdir():
        if is_leftover(p.name):
            _remove(p)


def publish(
    folder: str | Path, files: Mapping[str, bytes | Path], manifest: str | None = None, stale: Sequence[str] = ()
) -> Path:
    """Put a set of files into ``folder`` as one :func:`switch`, with an optional manifest.

    Args:
        folder: the destination folder (must exist).
        files: file name → its content, or a finished file (anywhere in ``folder``'s filesystem) to move.
        manifest: a file of the set listing the others with their sha256 (``{"files": {name: sha}}``).
        stale: names an earlier run of the same command may have left (removed unless in ``files``).

    Returns:
        The manifest's path (``folder`` if there is none).
    """
    folder = Path(folder)
    with staging(folder) as tmp:
        with naming_full_disk(folder, f"the earlier files in {folder} are kept"):
            for name, content in files.items():
                if isinstance(content, Path):
                    os.replace(content, tmp / name)
                else:
                    (tmp / name).write_bytes(content)
            names = list(files)
            if manifest is not None:
                hashes = {name: file_sha256(tmp / name) for name in names}
                (tmp / manifest).write_text(json.dumps({"files": hashes}, indent=2) + "\n")
                names.append(manifest)
        switch(folder, tmp, names, remove=[*stale, *([manifest] if manifest else [])])
    return folder / manifest if manifest is not None else folder


# --------------------------------------------------------------------------- the lock


class OutputLock:
    """Hold an output folder for one writer: an OS lock (``flock``) on ``folder/.chainedform.lock``.

    Taken when a command starts, before its overwrite check, and released when it ends, so the
    check and the writes agree: a second command on the same folder is refused at once instead of
    mixing its files with the first one's. The lock belongs to the process: the system releases it
    when the process ends, however it ends, so a lock file left by a killed command refuses no one.
    Taking the lock then :func:`settle` s the folder (a committed switch finished, temporary files
    of interrupted writes removed).

    Args:
        folder: the output folder, created if missing.
        option: the option naming the folder in the message (``"--out"``).

    Raises:
        FileExistsError: another running command holds the folder (on :meth:`acquire`).
        DiskFullError: the lock file cannot be created (a full disk); nothing is left.
    """

    def __init__(self, folder: str | Path, option: str = "--out") -> None:
        folder = Path(folder)
        # a symlinked folder is its target: one lock, one settle, one set of messages per real folder
        self.folder, self.option = folder.resolve() if folder.is_symlink() else folder, option
        self.path = self.folder / LOCK_NAME
        self.held = self.created = False
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        """Take the lock, or raise FileExistsError naming the running holder's pid."""
        if self.folder.exists() and not self.folder.is_dir():
            raise NotADirectoryError(f"argument {self.option}: {self.folder} exists and is not a folder")
        self.created = not self.folder.exists()
        try:
            with naming_full_disk(self.folder, "nothing was written"):
                self.folder.mkdir(parents=True, exist_ok=True)
                self._fd = self._locked_fd()
        except BaseException:
            self._remove_created_folder()
            raise
        try:  # the pid is for the message of a refused command only: a full disk does not stop the lock
            os.ftruncate(self._fd, 0)
            os.write(self._fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass
        self.held = True
        try:
            settle(self.folder)
        except BaseException:
            self.release()
            raise
        return self

    def _locked_fd(self) -> int:
        """An open descriptor of the lock file holding its lock (the file at the path, not an unlinked one)."""
        import fcntl

        while True:
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise FileExistsError(
                    f"argument {self.option}: {self.folder} is being written by another command (pid {holder}); "
                    "wait for it to end, or choose another folder"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)  # the holder released (and removed) the file meanwhile: lock the new one

    def release(self) -> None:
        """Remove the lock file and release the lock (if this object holds it)."""
        if self.held and self._fd is not None:
            self.path.unlink(missing_ok=True)  # while locked: no one else holds this file
            os.close(self._fd)
            self._fd, self.held = None, False
            self._remove_created_folder()

    def _remove_created_folder(self) -> None:
        if self.created:  # a refused or failed command leaves no empty folder behind
            try:
                self.folder.rmdir()
            except OSError:
                pass

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
