"""The CAN driver's compiled frame arithmetic (drivers/a465_bridge/frame_kernels.py) against the
DBC (cantools, a layout read independently of protocol.py's structs) and the Python functions it
replaced, value by value."""

import cantools
import numpy as np
import pytest

from ailc_hw.drivers.a465_bridge import frame_kernels as fk
from ailc_hw.drivers.a465_bridge import protocol as p

from can_helpers import CONFIGS, rigged

DBC = cantools.database.load_file(str(CONFIGS / "a465-bridge.dbc"))


def _frames():
    a, b = bytearray(8), bytearray(8)
    return a, b, np.frombuffer(a, np.uint8), np.frombuffer(b, np.uint8)


def test_pack_command_matches_torque_to_raw_and_the_dbc():
    rng = np.random.default_rng(11)
    a, b, va, vb = _frames()
    # uniform torques, exact halves of an LSB (round half to even), the field's ends and past them
    halves = (np.arange(-40, 40) + 0.5) * p.TORQUE_LSB_NM
    edges = np.array([327.67, 327.674, 327.675, 327.68, 1e3, 1e300, -327.67, -327.675, -1e300,
                      0.0, -0.0, 5e-3, -5e-3, 1.5e-2, 2.5e-2])
    values = np.concatenate([rng.uniform(-400, 400, 6000), halves, edges])
    values = np.resize(values, (len(values) + 5) // 6 * 6).reshape(-1, 6)
    for k, tau in enumerate(values):
        seq, ctrl = k & 0xFF, k % 8
        assert fk.pack_command(tau, seq, ctrl, va, vb)
        want = [p.CMD.pack(*[p.torque_to_raw(t) for t in tau[j:j + 3]], seq, ctrl) for j in (0, 3)]
        assert (bytes(a), bytes(b)) == tuple(want), tau
        d = DBC.decode_message("CMD_B", bytes(b), scaling=False)
        assert [d["tau4"], d["tau5"], d["tau6"]] == [p.torque_to_raw(t) for t in tau[3:]]
        assert d["seq"] == seq


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_torque_that_is_not_finite_is_refused_and_nothing_is_written(bad):
    a, b, va, vb = _frames()
    assert fk.pack_command(np.full(6, 1.0), 3, 1, va, vb)
    before = bytes(a), bytes(b)
    tau = np.full(6, 2.0)
    tau[4] = bad
    assert not fk.pack_command(tau, 4, 1, va, vb)
    assert (bytes(a), bytes(b)) == before


def test_feedback_counts_match_the_dbc_over_the_int24_field():
    rng = np.random.default_rng(12)
    fb = np.zeros(24, np.uint8)
    pos = np.zeros(6, np.int64)
    ends = [p.INT24_MIN, p.INT24_MIN + 1, -65536, -65535, -1, 0, 1, 65535, 65536, p.INT24_MAX]
    for k in range(400):
        want = rng.integers(p.INT24_MIN, p.INT24_MAX + 1, 6)
        if k < len(ends):
            want[k % 6] = ends[k]
        for j, name in enumerate(("FB_A", "FB_B", "FB_C")):
            fields = dict.fromkeys((s.name for s in DBC.get_message_by_name(name).signals), 0)
            fields |= {f"pos{2 * j + 1}": int(want[2 * j]), f"pos{2 * j + 2}": int(want[2 * j + 1]),
                       "seq": k & 0xFF}
            fb[8 * j:8 * j + 8] = np.frombuffer(DBC.encode_message(name, fields), np.uint8)
        fk.feedback_counts(fb, pos)
        assert pos.tolist() == want.tolist()


def test_counts_to_rad_is_the_robots_conversion(robot):
    rng = np.random.default_rng(13)
    pos = rng.integers(p.INT24_MIN, p.INT24_MAX + 1, 6)
    offset = rng.integers(-100000, 100000, 6)
    scale = np.ascontiguousarray(robot.rad_per_count, dtype=np.float64)
    counts, q, q_last = np.zeros(6, np.int64), np.zeros(6), np.zeros(6)
    fk.counts_to_rad(pos, offset, scale, counts, q, q_last)
    assert np.array_equal(q, robot.counts_to_rad(pos, offset))  # the same two operations
    assert np.array_equal(q_last, q) and np.array_equal(counts, pos)


def test_another_array_type_is_refused_not_compiled_for():
    """Fixed signatures: a float32 command fails at once (the cycle never compiles)."""
    _, _, va, vb = _frames()
    with pytest.raises(TypeError):
        fk.pack_command(np.zeros(6, np.float32), 0, 0, va, vb)
    assert len(fk.pack_command.signatures) == 1


def test_a_torque_that_is_not_finite_faults_the_driver_and_only_zero_goes_out(tmp_path, robot):
    with rigged(tmp_path, "nan-torque") as (exp, _, drv, emu, sniffer):
        drv.open()
        drv.set_state(np.radians(exp.reference.ik_seed_deg), np.zeros(6))
        drv.enable()
        q = np.zeros(6)
        drv.read_encoders(q)
        tau = np.full(6, 0.5)
        tau[2] = np.nan
        drv.write_torques(tau)  # stored; packed, and refused, by the next read
        before = len(sniffer.drain())
        with pytest.raises(Exception, match="not finite"):
            drv.read_encoders(q)
        assert drv.state.value == "fault"
        sent = [m for m in sniffer.drain()[before:]
                if m.arbitration_id in (emu.ids.cmd_a, emu.ids.cmd_b)]
        # what went out after is the fault's zero with ENABLE clear, never the command
        assert sent and all(p.CMD.unpack_from(m.data)[:3] == (0, 0, 0) and
                            not m.data[7] & p.CTRL_ENABLE for m in sent)
