"""The one registry through which ailc_hw reaches a backend (drivers and sim_backend are imported
lazily, here only): sim, and can (a real bridge, or the emulated one with --bridge sim)."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CAN_CONFIG = ROOT / "configs" / "can.yaml"
NAMES = ("sim", "can")


def can_config(args):
    """configs/can.yaml (or --can-config) with the command line's interface/channel/bitrate."""
    from drivers.a465_bridge.config import CanConfig

    from .config.base import read_yaml, validate

    path = Path(getattr(args, "can_config", None) or DEFAULT_CAN_CONFIG)
    data = read_yaml(path)
    for key in ("interface", "channel", "bitrate"):
        value = getattr(args, f"can_{key}", None)
        if value is not None:
            data[key] = value
    if getattr(args, "bridge", None) == "sim":
        data["interface"] = "virtual"  # the emulated bridge lives on python-can's virtual bus
        data["channel"] = data.get("channel") if getattr(args, "can_channel", None) else \
            f"ailc-hw-{os.getpid()}"
    return validate(CanConfig, data, str(path))


def build(name: str, args, exp, robot, out_dir: Path):
    """The backend for a run; for --bridge sim the calibration is taken in-process first (the
    simulated operator holds the arm at the reference pose)."""
    pacing = getattr(args, "pacing", None) or "none"
    if name == "sim":
        from sim_backend import SimBackend

        clock = {"none": "virtual", "realtime": "wall"}.get(pacing, "hardware")
        return SimBackend(robot, exp.plant, 1.0 / exp.rate_hz, clock=clock)
    if name != "can":
        raise ValueError(f"unknown backend {name!r}: one of {', '.join(NAMES)}")
    cfg = can_config(args)
    calibration = getattr(args, "calibration", None)
    if getattr(args, "bridge", None) == "sim":
        import numpy as np

        from sim_backend.can_sim import simulated_can

        from sim_backend.bridge_emulator import parse_bridge_fault

        path = Path(calibration or Path(out_dir) / "calibration.json")
        drive = "lockstep" if pacing == "none" else "thread"
        faults = [parse_bridge_fault(s) for s in getattr(args, "bridge_faults", None) or []]
        driver, _ = simulated_can(robot, exp, cfg, cfg.channel, path, drive=drive,
                                  bridge_faults=faults)
        driver.open()
        driver.hold_arm_at(np.radians(cfg.calibration_pose_deg))
        driver.calibrate()
        driver.close()  # the session opens it again, on the same emulated bridge
        return driver
    from drivers.a465_bridge.backend import CanBridgeBackend

    return CanBridgeBackend(robot, cfg, exp.rate_hz, calibration_path=calibration)


def config_models():
    from drivers.a465_bridge.config import CanConfig

    return [("CAN backend file (configs/can.yaml)", CanConfig)]
