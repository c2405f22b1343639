"""The hardware contract: encoder-read and torque-write inside a small lifecycle.

closed -> open -> enabled -> open -> closed, plus fault. Torque is refused unless enabled; disable and
close are safe from any state, twice, and always leave zero torque commanded. A backend implements
the underscore methods; the state machine, the argument checks and the zero-torque guarantee are
here, once, for every backend (the ros2_control / python-can shape: the framework owns the lifecycle).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod

import numpy as np


class HALState(enum.Enum):
    CLOSED = "closed"
    OPEN = "open"
    ENABLED = "enabled"
    FAULT = "fault"


class HALError(RuntimeError):
    """The backend cannot do what was asked (wrong state, device error)."""


class HALTimeout(HALError):
    """No fresh encoder data by the read deadline; stale data is never returned."""


class Backend(ABC):
    """One robot behind encoder-read and torque-write (SI units at the joint)."""

    #: True when read_encoders blocks until fresh data (a bridge answering each command):
    #: the loop then lets the read pace the cycle instead of sleeping.
    hardware_paced: bool = False
    name: str = "backend"

    def __init__(self, n_joints: int):
        self.n_joints = n_joints
        self.state = HALState.CLOSED
        self.counts = np.zeros(n_joints, np.int64)  # last encoder counts, filled by read
        self._zero = np.zeros(n_joints)
        self.last_command = np.zeros(n_joints)  # what the backend was last told to apply [N m]

    # --- lifecycle --------------------------------------------------------------------------------
    def open(self) -> None:
        if self.state is not HALState.CLOSED:
            raise HALError(f"open() in state {self.state.value}")
        self._open()
        self.state = HALState.OPEN

    def enable(self) -> None:
        if self.state is not HALState.OPEN:
            raise HALError(f"enable() in state {self.state.value}: open the backend first")
        self._enable()
        self.state = HALState.ENABLED

    def disable(self) -> None:
        """Zero torque, amplifiers off. Safe from any state, any number of times."""
        if self.state is HALState.CLOSED:
            return
        try:
            self._disable()
        finally:
            self.last_command[:] = 0.0
            if self.state is HALState.ENABLED:
                self.state = HALState.OPEN

    def close(self) -> None:
        """Disable, then release the device. Safe from any state, any number of times."""
        if self.state is HALState.CLOSED:
            return
        try:
            self.disable()
        finally:
            try:
                self._close()
            finally:
                self.state = HALState.CLOSED

    def fault(self, reason: str) -> None:
        """Enter FAULT: zero torque now; only disable/close leave it."""
        try:
            self._disable()
        finally:
            self.last_command[:] = 0.0
            self.state = HALState.FAULT
            self.fault_reason = reason

    def clear_fault(self) -> None:
        if self.state is HALState.FAULT:
            self.state = HALState.OPEN

    # --- the cycle ----------------------------------------------------------------------------------
    def read_encoders(self, q_out: np.ndarray) -> float:
        """Fill q_out with joint positions [rad] (and self.counts); return the sample time [s].
        Raises HALTimeout rather than returning stale data."""
        if self.state is HALState.CLOSED:
            raise HALError("read_encoders() on a closed backend")
        return self._read(q_out)

    def write_torques(self, tau: np.ndarray) -> None:
        """Command joint torques [N m]; refused unless enabled."""
        if self.state is not HALState.ENABLED:
            raise HALError(f"write_torques() refused in state {self.state.value}")
        self._write(tau)
        self.last_command[:] = tau

    # --- what a backend implements ------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _enable(self) -> None: ...

    @abstractmethod
    def _read(self, q_out: np.ndarray) -> float: ...

    @abstractmethod
    def _write(self, tau: np.ndarray) -> None: ...

    @abstractmethod
    def _disable(self) -> None:
        """Command zero torque and switch the amplifiers off."""

    @abstractmethod
    def _close(self) -> None: ...

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ReadonlyBackend(Backend):
    """Dry run: the inner backend is opened and read, never enabled and never written. The loop,
    the controller and the supervisor run unchanged; the commands they would have sent are kept in
    would_command (last) and counted."""

    def __init__(self, inner: Backend):
        super().__init__(inner.n_joints)
        self.inner = inner
        self.name = f"{inner.name} (read-only)"
        self.hardware_paced = inner.hardware_paced
        self.counts = inner.counts
        self.would_command = np.zeros(inner.n_joints)
        self.writes_suppressed = 0

    def _open(self) -> None:
        self.inner.open()

    def _enable(self) -> None:
        pass  # never enable the drives

    def _read(self, q_out: np.ndarray) -> float:
        return self.inner.read_encoders(q_out)

    def _write(self, tau: np.ndarray) -> None:
        self.would_command[:] = tau
        self.writes_suppressed += 1

    def _disable(self) -> None:
        self.inner.disable()

    def _close(self) -> None:
        self.inner.close()

    def __getattr__(self, name):  # simulation-only controls (set_state, start_trial, ...)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
