"""Crash-safe files: everything is written under a temporary name, fsynced, then renamed, so a
crash leaves either the old file or the new one, never half of one."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1, default=_json_default) + "\n").encode())


def save_theta(path: Path, theta: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, theta)
    atomic_write_bytes(path, buf.getvalue())


def load_learned(set_dir: Path) -> tuple[int, np.ndarray, dict]:
    """The learned state of the last finished trial of a set: (k_next, theta_{k_next}, record)."""
    record = json.loads((Path(set_dir) / "learned.json").read_text())
    return record["k_next"], np.load(Path(set_dir) / record["theta_file"]), record
