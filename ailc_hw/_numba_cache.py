"""Where numba caches the compiled kernels.

numba invalidates a cached function when its own file changes, not when a kernel it calls (in
another module) does: a stale plant step would silently use old dynamics. The cache therefore
lives in a directory named by a hash of every source file of the project, so any edit gives a
fresh cache. NUMBA_CACHE_DIR set by the user wins."""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
# where the subpackages' sources are: beside ailc_hw/ in a checkout (package-dir), inside it when
# installed
_SOURCES = {"ailc_hw": [_PACKAGE],
            "ailc_hw/sim": [_PACKAGE / "sim", _PACKAGE.parent / "sim_backend"],
            "ailc_hw/drivers": [_PACKAGE / "drivers", _PACKAGE.parent / "drivers"]}


def _source_hash() -> str:
    h = hashlib.sha1()
    for name, candidates in _SOURCES.items():
        root = next((c for c in candidates if (c / "__init__.py").exists()), None)
        if root is None:
            continue
        for path in sorted(root.rglob("*.py")):
            h.update(f"{name}/{path.relative_to(root).as_posix()}".encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _writable_base(kind: str = "numba") -> Path:
    """~/.cache/ailc-hw/KIND (or $XDG_CACHE_HOME), else a per-user folder under the temporary
    directory when there is no writable home (a service account, a read-only HOME)."""
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ailc-hw" / kind
        base.mkdir(parents=True, exist_ok=True)
        if os.access(base, os.W_OK):
            return base
    except (OSError, RuntimeError):  # RuntimeError: no home directory can be determined
        pass
    base = Path(tempfile.gettempdir()) / f"ailc-hw-{kind}-{os.getuid()}"
    base.mkdir(parents=True, exist_ok=True)
    return base


def source_hash() -> str:
    """The hash of every source file of the project (a cache key that any edit changes)."""
    return _source_hash()


def cache_dir(kind: str) -> Path:
    return _writable_base(kind)


def keyed_path(kind: str, key: dict, suffix: str) -> Path:
    """The cache file of KIND for everything in ``key`` plus the project's sources (any edit
    gives a fresh key)."""
    import json

    digest = hashlib.sha256(json.dumps({"sources": source_hash(), **key},
                                       sort_keys=True).encode()).hexdigest()
    return cache_dir(kind) / f"{digest[:32]}{suffix}"


def store(path: Path, write) -> None:
    """write(tmp) then rename it onto path (atomic: a parallel run never reads half a file); a
    full or read-only cache only costs the next run its time."""
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def configure_numba_cache() -> None:
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    target = str(_writable_base() / _source_hash())
    os.environ["NUMBA_CACHE_DIR"] = target
    if "numba" in sys.modules:  # imported before us: set the live config too
        import numba

        numba.config.CACHE_DIR = target


def cache_is_warm() -> bool:
    """True when this source tree's kernels are already compiled on disk (numba's index files)."""
    target = os.environ.get("NUMBA_CACHE_DIR")
    return bool(target) and any(Path(target).rglob("*.nbi"))
