"""Keeping numba's on-disk cache of vlctrl's compiled code in step with its sources.

numba caches a compiled function next to its source file and invalidates it
when that file changes, but not when a function it inlines, or a module
constant it froze in, changes in another file. `drop_stale_cache` closes
that gap: a module that compiles with ``cache=True`` names the vlctrl files
its compiled code depends on, and when their contents change, its cache files
are removed before numba looks at them (so an edited kernel cannot keep
running as its old self from the cache).
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Sequence
from pathlib import Path

__all__ = ["drop_stale_cache"]


def _source(module: str) -> bytes:
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return b""
    return Path(spec.origin).read_bytes()


def drop_stale_cache(cache_dir: str | Path, module_file: str, depends_on: Sequence[str]) -> bool:
    """Remove ``module_file``'s numba cache in ``cache_dir`` if a module it depends on changed.

    Args:
        cache_dir: numba's cache folder for the module (a dispatcher's
            ``_cache._cache_path``).
        module_file: The module's ``__file__``.
        depends_on: Dotted names of the modules its compiled code inlines or
            takes constants from.

    Returns:
        Whether cache files were removed. Errors (a read-only folder) are
        ignored: numba then recompiles or reuses as it would have.
    """
    folder = Path(cache_dir)
    stem = Path(module_file).stem
    digest = hashlib.sha256(b"".join(_source(name) for name in depends_on)).hexdigest()
    stamp = folder / f"{stem}.depends.sha256"
    try:
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
        removed = False
        for path in [*folder.glob(f"{stem}.*.nbi"), *folder.glob(f"{stem}.*.nbc")]:
            path.unlink(missing_ok=True)
            removed = True
        folder.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:
        return False
    return removed
