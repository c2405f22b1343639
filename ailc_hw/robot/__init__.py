"""The A465 description: kinematics and rigid-body dynamics (no Pinocchio).

Robot and its kernels load on first use (numba's import and cache): a log reader that needs only
the geometry (robot.geometry, numpy alone) never pays for them."""

from __future__ import annotations

from typing import TYPE_CHECKING

__all__ = ["IKError", "LinkInertia", "Robot", "load", "rotation_error"]

if TYPE_CHECKING:
    from .model import IKError, LinkInertia, Robot, load, rotation_error


def __getattr__(name: str):
    if name in __all__:
        from . import model

        return getattr(model, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
