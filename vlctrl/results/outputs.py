"""Output directories and files: claimed and locked for one command, written atomically.

`claim_output_dir` makes a directory a command's own for as long as it runs:
it refuses a directory that holds an earlier run (unless forced, and then it
removes only this command's own products, by name), and holds a lock in it, so
a second command writing into the same directory is refused, naming the first
one's pid. Every file is written under a temporary name in the same folder,
flushed to disk and renamed into place, so a reader never sees half a file and
a run that fails part way leaves only whole files. A write that fails (a full
disk, an I/O error) is an `OutputWriteError`, one line.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np

from vlctrl.errors import ConfigError, OutputExistsError, OutputLockedError, OutputWriteError

__all__ = [
    "LOCK_FILE",
    "OutputDir",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "claim_output_dir",
    "json_safe",
    "open_temporary",
    "prepare_output_dir",
    "publish_temporary",
    "remove_products",
    "temporary_for",
    "write_error",
]

# mkstemp creates files readable by their owner only; outputs get the usual umask-based mode.
_UMASK = os.umask(0)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK

LOCK_FILE = ".vlctrl.lock"  # held by the command writing into the directory (pid inside)
_TEMPORARY_SUFFIX = ".tmp"


def temporary_for(target: Path) -> tuple[int, Path]:
    """A new temporary file beside ``target`` (``.NAME.XXXXXXXX.tmp``): its descriptor and path.

    Raises:
        OutputWriteError: the folder cannot take a new file.
    """
    try:
        handle, name = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=_TEMPORARY_SUFFIX, dir=target.parent
        )
    except OSError as exc:
        raise write_error(target, exc) from None
    return handle, Path(name)


def open_temporary(handle: int, target: Path) -> IO[bytes]:
    """The stream a product bound for ``target`` is written through (from `temporary_for`).

    Every product goes through here, so a test can put a failing disk under all of them.
    """
    return os.fdopen(handle, "wb")


def _is_temporary_of(name: str, product: str) -> bool:
    # Exactly what `temporary_for` makes for `product` (mkstemp: 8 characters of [a-z0-9_]).
    pattern = rf"\.{re.escape(product)}\.[a-z0-9_]{{8}}{re.escape(_TEMPORARY_SUFFIX)}"
    return re.fullmatch(pattern, name) is not None


def write_error(target: str | Path, exc: OSError) -> OutputWriteError:
    """The one-line error for an ``OSError`` met writing ``target``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return OutputWriteError(f"cannot write {target}: {reason}")


def remove_products(folder: str | Path, products: Iterable[str]) -> list[Path]:
    """Remove this command's own files from ``folder``: ``products`` by name, and the
    temporary files an earlier, killed run left of them. Nothing else is touched;
    a folder of the same name as a product is left alone. Returns what was removed.
    """
    out = Path(folder)
    names = tuple(products)
    removed: list[Path] = []
    try:
        entries = list(out.iterdir())
    except FileNotFoundError:
        return removed
    except OSError as exc:
        raise ConfigError(f"cannot read output directory {out}: {exc.strerror}") from None
    for entry in entries:
        mine = entry.name in names or any(_is_temporary_of(entry.name, p) for p in names)
        if mine and (entry.is_symlink() or entry.is_file()):
            try:
                entry.unlink()
            except OSError as exc:
                raise ConfigError(f"cannot remove {entry} (--force): {exc.strerror}") from None
            removed.append(entry)
    return removed


class OutputDir:
    """An output directory claimed by one command: its path, and the lock held on it.

    Use as a context manager (or call `release`); `abandon` also removes the
    directory if this claim created it and nothing was written into it.
    """

    def __init__(self, path: Path, lock_fd: int | None, created: bool) -> None:
        self.path = path
        self.created = created
        self._lock_fd = lock_fd

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc: object) -> None:
        self.release()

    def release(self) -> None:
        """Give up the lock (removing the lock file first, so no one waits on a stale one)."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            (self.path / LOCK_FILE).unlink()
        with contextlib.suppress(OSError):
            os.close(fd)

    def abandon(self) -> None:
        """Release, and remove the directory if this claim made it and it is still empty."""
        self.release()
        if self.created:
            with contextlib.suppress(OSError):
                self.path.rmdir()  # only succeeds if empty


def _holder(fd: int) -> str:
    with contextlib.suppress(OSError, UnicodeDecodeError):
        os.lseek(fd, 0, os.SEEK_SET)
        words = os.read(fd, 256).decode("utf-8").split(maxsplit=1)
        if words and words[0].isdigit():
            what = words[1].strip() if len(words) > 1 else "vlctrl"
            return f"{what} (pid {words[0]})"
    return "another vlctrl command (pid unknown)"


def _lock(out: Path, command: str) -> int:
    """Take the directory's lock for this process; OutputLockedError if another holds it."""
    path = out / LOCK_FILE
    for _attempt in range(20):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, FILE_MODE)
        except OSError as exc:
            raise ConfigError(f"cannot write to output directory {out}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _holder(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputLockedError(
                    f"output directory {out} is in use by {holder}; wait for it to finish "
                    "or choose another --out"
                ) from None
            raise ConfigError(f"cannot lock output directory {out}: {exc.strerror}") from None
        # The holder before us removes the file before letting go: if the name now points
        # at another file (or none), our lock is on a file no one else will look at.
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {command}\n".encode())
        except OSError as exc:
            os.close(fd)
            raise ConfigError(f"cannot write to output directory {out}: {exc.strerror}") from None
        return fd
    raise OutputLockedError(f"output directory {out} is being claimed by other commands")


def claim_output_dir(
    path: str | Path, *, force: bool, products: Iterable[str] = (), command: str = "vlctrl"
) -> OutputDir:
    """Create or reuse ``path`` for one command, and lock it until released.

    Args:
        path: The output directory.
        force: Reuse a directory that holds files: the ones named in ``products``
            (this command's own outputs) and their stale temporary files are
            removed first, so that none of an earlier run's is left to be taken
            for this one's. Other files are left alone.
        products: File names this command writes.
        command: Who holds the lock, for the message another command gets.

    Raises:
        OutputLockedError: another command holds the directory (with or without ``force``).
        OutputExistsError: ``path`` holds files and ``force`` is false.
        ConfigError: ``path`` is not a directory, or cannot be created or written.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output path {out} exists and is not a directory")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory {out}: {exc.strerror}") from None
    claim = OutputDir(out, None, created)
    try:
        claim._lock_fd = _lock(out, command)
        held = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE)
        if held and not force:
            shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
            raise OutputExistsError(
                f"output directory {out} already holds files ({shown}; an earlier run?); "
                "choose another --out or pass --force to overwrite"
            )
        if held:
            remove_products(out, products)
    except BaseException:
        claim.abandon()
        raise
    return claim


def prepare_output_dir(path: str | Path, *, force: bool, products: Iterable[str] = ()) -> Path:
    """`claim_output_dir` without keeping the lock (for callers that write at once)."""
    claim = claim_output_dir(path, force=force, products=products)
    claim.release()
    return claim.path


def atomic_write_bytes(path: str | Path, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` via a temporary file, flushed to disk, and a rename.

    Raises:
        OutputWriteError: the file could not be written (nothing is left of the attempt).
    """
    target = Path(path)
    handle, temporary = temporary_for(target)
    try:
        with open_temporary(handle, target) as stream:
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())
        publish_temporary(temporary, target)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        raise write_error(target, exc) from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return target


def publish_temporary(temporary: str | Path, target: str | Path) -> None:
    """Give a finished temporary file the usual permissions and rename it to ``target``."""
    os.chmod(temporary, FILE_MODE)
    os.replace(temporary, target)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON atomically (NaN is refused: use None, or `json_safe`)."""
    return atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON values: NaN and infinities as None, numpy values as Python ones.

    Mappings (keys as strings), lists and tuples are converted recursively;
    a complex number becomes ``{"re": ..., "im": ...}``.
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, complex):
        return {"re": json_safe(value.real), "im": json_safe(value.imag)}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
