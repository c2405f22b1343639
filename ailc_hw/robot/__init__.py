"""The A465 description: kinematics and rigid-body dynamics (no Pinocchio)."""

from .model import IKError, LinkInertia, Robot, load, rotation_error

__all__ = ["IKError", "LinkInertia", "Robot", "load", "rotation_error"]
