"""Where numba caches the compiled kernels.

numba invalidates a cached function when its own file changes, not when a kernel it calls (in
another module) does: a stale plant step would silently use old dynamics. The cache therefore
lives in a directory named by a hash of every source file of the project, so any edit gives a
fresh cache. NUMBA_CACHE_DIR set by the user wins."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]


def _source_hash() -> str:
    h = hashlib.sha1()
    for pkg in ("ailc_hw", "sim_backend", "drivers"):
        for path in sorted((_ROOT / pkg).rglob("*.py")):
            h.update(path.relative_to(_ROOT).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure_numba_cache() -> None:
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ailc-hw" / "numba"
    target = str(base / _source_hash())
    os.environ["NUMBA_CACHE_DIR"] = target
    if "numba" in sys.modules:  # imported before us: set the live config too
        import numba

        numba.config.CACHE_DIR = target


def cache_is_warm() -> bool:
    """True when this source tree's kernels are already compiled on disk (numba's index files)."""
    target = os.environ.get("NUMBA_CACHE_DIR")
    return bool(target) and any(Path(target).rglob("*.nbi"))
