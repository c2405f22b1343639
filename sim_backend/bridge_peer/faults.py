# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""Fault injection for the peer: one action grammar for the command line and the control socket.

ACTION is NAME[=VALUE][,KEY=VALUE...]:
  silent | talk                    stop / resume every frame the bridge sends (it keeps running)
  heartbeat=off|on                 stop / resume the heartbeat only
  fault=CODE[,joint=J][,detail=D][,hold]
                                   a fault (docs/bridge-protocol.md fault codes 1-7); `hold` keeps
                                   its cause present until `clear=CODE` (else it is gone at once)
  clear=CODE                       the held cause CODE is gone
  estop=on|off                     the external e-stop input
  encoder_error=J | encoder_ok=J   joint J's encoder reports an error / stops reporting it
  rehome=J                         joint J's position is known again (an index pulse)
  reboot                           power cycle: BOOT heartbeat, counts and counters back to 0
  refuse_enable=on|off             DISABLED stays DISABLED on ENABLE (an amplifier not ready)
  delay=MS                         answer feedback MS milliseconds after CMD_B (late answers)
  status                           (control socket only) the state and counters as JSON
A schedule (--fault) is WHEN:ACTION with WHEN = t=SECONDS (after start) or cycle=N (after the
N-th valid pair has been answered).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

from . import protocol as p
from .bridge import Bridge


class ActionError(ValueError):
    pass


@dataclass(frozen=True)
class Action:
    name: str
    value: str = ""
    options: tuple = ()

    def option(self, key: str, default=None):
        for k, v in self.options:
            if k == key:
                return v
        return default


def parse_action(text: str) -> Action:
    parts = [s.strip() for s in text.strip().split(",") if s.strip()]
    if not parts:
        raise ActionError("empty action")
    name, _, value = parts[0].partition("=")
    options = tuple((k, v) for k, _, v in (s.partition("=") for s in parts[1:]))
    return Action(name.strip(), value.strip(), options)


def _on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise ActionError(f"expected on or off, got {value!r}")
    return value == "on"


def _joint(value: str) -> int:
    joint = int(value)
    if not 1 <= joint <= 6:
        raise ActionError(f"joint {joint} is not 1..6")
    return joint


class Injector:
    """Applies actions to a bridge; the transport reads `silent` before it sends anything."""

    def __init__(self, bridge: Bridge):
        self.bridge = bridge
        self.silent = False
        self.suppressed_frames = 0

    def apply(self, action: Action, now: float) -> dict:
        bridge = self.bridge
        name, value = action.name, action.value
        if name == "silent":  # docs/bridge-protocol.md, "Host obligations": a lost bridge is silence
            self.silent = True
        elif name == "talk":
            self.silent = False
        elif name == "heartbeat":  # docs/bridge-protocol.md, "States": the 100 ms HEARTBEAT
            bridge.heartbeats_on = _on_off(value)
        elif name == "fault":
            code = int(value)
            if not 1 <= code <= 7:  # docs/bridge-protocol.md, "Frames": fault codes 1..7 (FB_C, EMCY)
                raise ActionError(f"fault code {code} is not 1..7")
            joint = int(action.option("joint", 0))
            detail = int(action.option("detail", 0))
            if action.option("hold") is not None:
                bridge.hold_cause(now, code, joint, detail)
            else:
                bridge.trip(now, code, joint, detail)
        elif name == "clear":
            bridge.clear_cause(int(value))
        elif name == "estop":  # docs/bridge-protocol.md, "Bridge obligations": the e-stop input, fault 6
            bridge.set_estop(now, _on_off(value))
        elif name == "encoder_error":  # docs/bridge-protocol.md, "Encoder faults and the position field (1.2)"
            bridge.set_encoder_error(now, _joint(value), True)
        elif name == "encoder_ok":
            bridge.set_encoder_error(now, _joint(value), False)
        elif name == "rehome":  # docs/bridge-protocol.md, "Encoder faults ...": counters restart at zero
            if not bridge.rehome(now, _joint(value)):
                raise ActionError(f"joint {value} still reports an encoder error")
        elif name == "reboot":  # docs/bridge-protocol.md, "Resolved in 1.1: what a BOOT heartbeat means"
            bridge.power_up(now)
        elif name == "refuse_enable":
            bridge.refuse_enable = _on_off(value)
        elif name == "delay":  # docs/bridge-protocol.md, "Timing budget": a late answer, past the host's deadline
            bridge.answer_delay_s = float(value) / 1000.0
        elif name == "status":
            pass
        else:
            raise ActionError(f"unknown action {name!r}")
        return self.status()

    def status(self) -> dict:
        bridge = self.bridge
        return {
            "state": p.State(bridge.state).name,
            "fault": p.Fault(bridge.fault).name,
            "counts": bridge.counts(),
            "applied_torque_bits": list(bridge.applied_bits),
            "q_rad": list(bridge.plant.q),
            "silent": self.silent,
            "suppressed_frames": self.suppressed_frames,
            "counters": dataclasses.asdict(bridge.counters) | {"malformed": bridge.counters.malformed},
        }


@dataclass(frozen=True)
class Scheduled:
    at_time_s: float | None
    at_cycle: int | None
    action: Action


def parse_schedule(text: str) -> Scheduled:
    when, sep, action_text = text.partition(":")
    key, _, value = when.partition("=")
    if not sep or key not in ("t", "cycle"):
        raise ActionError(f"--fault wants t=SECONDS:ACTION or cycle=N:ACTION, got {text!r}")
    action = parse_action(action_text)
    if key == "t":
        return Scheduled(float(value), None, action)
    return Scheduled(None, int(value), action)


class Schedule:
    """The --fault list, fired once each when its time or cycle comes."""

    def __init__(self, items: list[Scheduled], start: float):
        self.pending = list(items)
        self.start = start

    def next_deadline(self) -> float:
        times = [self.start + s.at_time_s for s in self.pending if s.at_time_s is not None]
        return min(times, default=float("inf"))

    def fire_due(self, injector: Injector, now: float) -> None:
        cycles = injector.bridge.counters.valid_pairs
        due = [s for s in self.pending
               if (s.at_time_s is not None and now >= self.start + s.at_time_s)
               or (s.at_cycle is not None and cycles >= s.at_cycle)]
        for item in due:
            self.pending.remove(item)
            injector.apply(item.action, now)


def status_json(status: dict) -> str:
    return json.dumps(status, sort_keys=True)
