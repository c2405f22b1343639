"""Quanser's Python HIL API, reached only through here and only when a real board is asked for.

ailc-hw installs, tests and runs without it: ``load()`` imports ``quanser.hardware`` inside the call,
and a missing SDK becomes one message that says where to get it. The backend never imports the SDK
itself: it is handed an ``Api`` (this module's, or the board emulator's in ailc_hw.sim), so nothing
of ours ever stands in for the package named ``quanser`` on sys.path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ailc_hw.hal import HALError

#: task_start's num_samples for "until task_stop" (the C API's INFINITE, a t_uint32 of all ones)
INFINITE = 0xFFFFFFFF

GET_THE_SDK = (
    "the Quanser HIL API for Python (the package quanser.hardware) is not installed. It is not on "
    "PyPI: it ships with QUARC and with the Quanser SDK (Windows installer; on Linux `sudo apt-get "
    "install quanser-sdk` from repo.quanser.com, see https://github.com/quanser/quanser_sdk_linux), "
    "whose python/ folder has the wheels to pip-install into this environment. Check that your board "
    "type is supported on your platform. Without a board: --board sim runs the same backend against "
    "the emulator.")


class MissingSDK(HALError):
    """quanser.hardware cannot be imported."""


@dataclass(frozen=True)
class Api:
    """The names the backend uses from quanser.hardware (or from an emulator of it)."""

    HIL: Any
    HILError: type
    Clock: Any
    BufferOverflowMode: Any
    DigitalState: Any
    EncoderQuadratureMode: Any


def load() -> Api:
    """The installed Quanser SDK, or MissingSDK with how to get it."""
    try:
        from quanser.hardware import (HIL, BufferOverflowMode, Clock, DigitalState,
                                      EncoderQuadratureMode, HILError)
    except ImportError as exc:
        raise MissingSDK(f"{GET_THE_SDK} (import failed: {exc})") from None
    return Api(HIL, HILError, Clock, BufferOverflowMode, DigitalState, EncoderQuadratureMode)


class HILCallError(HALError):
    """A call into the HIL API raised HILError: which call, Quanser's code and message."""

    def __init__(self, call: str, exc: BaseException):
        self.call = call
        self.code = getattr(exc, "error_code", None)
        try:
            message = exc.get_error_message()
        except Exception:  # noqa: BLE001 - a message is a nicety; the code is what matters
            message = str(exc)
        self.hil_message = message
        super().__init__(f"{call} failed: HILError {self.code}: {message}")
