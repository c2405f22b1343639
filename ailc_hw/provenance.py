"""Where a run came from: the package version and the git revision, for the logs' metadata."""

from __future__ import annotations

from pathlib import Path


def version() -> str:
    from . import __version__

    return __version__


def git_revision() -> str:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parents[1],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
