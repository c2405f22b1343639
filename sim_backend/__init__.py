"""The analytic A465 simulation: plant kernels and a HAL backend over them (no Pinocchio)."""

from .backend import SimBackend

__all__ = ["SimBackend"]
