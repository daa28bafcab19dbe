"""Output directories: refuse to overwrite an earlier run unless forced, write files atomically.

Every file is written under a temporary name in the same folder and renamed
into place, so a reader never sees half a file, and a run that fails part way
leaves the files it had finished.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from vlctrl.errors import ConfigError, OutputExistsError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "json_safe",
    "prepare_output_dir",
    "publish_temporary",
]

# mkstemp creates files readable by their owner only; outputs get the usual umask-based mode.
_UMASK = os.umask(0)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK


def prepare_output_dir(path: str | Path, *, force: bool, products: Iterable[str] = ()) -> Path:
    """Create ``path`` for a new run, or refuse if it already holds files.

    Args:
        path: The output directory.
        force: Reuse a non-empty directory; the files named in ``products``
            (this command's own outputs) are removed first so that none of an
            earlier run's is left to be mistaken for this one's. Other files
            are left alone.
        products: File names this command writes.

    Raises:
        OutputExistsError: ``path`` holds files and ``force`` is false.
        ConfigError: ``path`` exists and is not a directory, or cannot be created.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output path {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise OutputExistsError(
                f"output directory {out} already holds files (an earlier run?); "
                "choose another --out or pass --force to overwrite"
            )
        for name in products:
            target = out / name
            if target.is_file() or target.is_symlink():
                target.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory {out}: {exc.strerror}") from None
    return out


def atomic_write_bytes(path: str | Path, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` via a temporary file and a rename."""
    target = Path(path)
    handle, temporary = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=".tmp", dir=target.parent
    )
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(payload)
        publish_temporary(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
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
    """Write ``data`` as indented JSON atomically (NaN is refused: use None)."""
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
