"""Typed, frozen, validated configuration."""

from .base import ConfigError, load_model
from .robot import RobotConfig

__all__ = ["ConfigError", "RobotConfig", "load_model"]
