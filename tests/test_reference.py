"""The Section 4 ellipse mapped to joint space, and its checks."""

import numpy as np
import pytest

from ailc_hw.reference import ReferenceError, ellipse, generate

from conftest import CONFIGS


def test_fk_of_q_d_is_the_ellipse(robot, paper_reference):
    exp, ref = paper_reference
    for i in range(0, ref.q.shape[0], 25):
        T = robot.fk(ref.q[i])
        assert np.allclose(T[:3, 3], ref.x[i], atol=1e-9)
        assert np.allclose(T[:3, :3], ref.rotation, atol=1e-9)
    p, _, _ = ellipse(ref.t, exp.reference)
    # the paper's ellipse: x = X0 (1 - cos), y = Y0 sin, in the task frame at start_m
    rel = p - np.asarray(exp.reference.start_m)
    assert np.allclose(((rel[:, 0] - 0.1) / 0.1) ** 2 + (rel[:, 1] / 0.15) ** 2, 1.0)
    assert np.allclose(rel[:, 2], 0.0)


def test_derivatives_agree_with_finite_differences(paper_reference):
    _, ref = paper_reference
    dt = ref.dt
    fd_qd = (ref.q[2:] - ref.q[:-2]) / (2 * dt)
    fd_qdd = (ref.qd[2:] - ref.qd[:-2]) / (2 * dt)
    assert np.abs(fd_qd - ref.qd[1:-1]).max() < 1e-6
    assert np.abs(fd_qdd - ref.qdd[1:-1]).max() < 1e-6
    assert np.abs(ref.qd).max() > 0.05  # not a trivially still reference


def test_reference_respects_checks(robot, paper_reference):
    _, ref = paper_reference
    assert ref.min_singular_value > 0.05
    assert np.degrees(ref.min_limit_margin_rad) > 10


def test_reference_too_close_to_limits_is_refused(robot, paper_reference):
    exp, _ = paper_reference
    cfg = exp.reference.model_copy(update={"limit_margin_deg": 30.0})
    with pytest.raises(ReferenceError, match="joint 3 comes within .* of its limit"):
        generate(robot, cfg, 1e-2, 10.0)


def test_reference_too_fast_is_refused(robot, paper_reference):
    exp, _ = paper_reference
    cfg = exp.reference.model_copy(update={"frequency_hz": 2.0})
    with pytest.raises(ReferenceError, match="speed .* exceeds"):
        generate(robot, cfg, 1e-3, 0.5)


def test_near_singular_reference_is_refused(robot, paper_reference):
    exp, _ = paper_reference
    cfg = exp.reference.model_copy(update={"min_singular_value": 0.5})
    with pytest.raises(ReferenceError, match="smallest Jacobian singular value"):
        generate(robot, cfg, 1e-2, 10.0)


def test_the_cached_reference_is_the_generated_one_and_a_bad_file_is_regenerated(tmp_path,
                                                                                 monkeypatch):
    """Issue 13: the reference is kept on disk (its IK is most of a run's start-up); a cached one
    is bit for bit the generated one, checked again on load, keyed by every input, and an
    unreadable file is generated again."""
    from ailc_hw import reference
    from ailc_hw.config.experiment import load_experiment

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    exp, robot = load_experiment(CONFIGS / "paper.yaml")
    calls = []
    real = reference.generate
    monkeypatch.setattr(reference, "generate", lambda *a: calls.append(a) or real(*a))
    first = reference.cached(robot, exp.reference, 1e-3, 2.0)
    again = reference.cached(robot, exp.reference, 1e-3, 2.0)
    assert len(calls) == 1
    for name in ("t", "q", "qd", "qdd", "x", "rotation"):
        assert np.array_equal(getattr(first, name), getattr(again, name))
    assert again.min_singular_value == first.min_singular_value
    fresh = real(robot, exp.reference, 1e-3, 2.0)
    assert np.array_equal(fresh.q, again.q) and np.array_equal(fresh.qdd, again.qdd)
    reference.cached(robot, exp.reference, 1e-3, 1.0)  # another duration: another key
    assert len(calls) == 2
    files = list((tmp_path / "ailc-hw" / "reference").glob("*.npz"))
    assert len(files) == 2
    for f in files:
        f.write_bytes(b"not a zip")
    again = reference.cached(robot, exp.reference, 1e-3, 2.0)
    assert len(calls) == 3 and np.array_equal(again.q, first.q)
    # a reference its checks refuse is refused, whether generated or cached
    strict = exp.reference.model_copy(update={"limit_margin_deg": 170.0})
    with pytest.raises(reference.ReferenceError, match="limit_margin_deg"):
        reference.cached(robot, strict, 1e-3, 2.0)


def test_the_cached_bounds_are_the_computed_ones_and_keyed_by_the_experiment(tmp_path,
                                                                             monkeypatch):
    """Issue 13: (7)-(8)'s sampled bounds are kept on disk too (0.8 s of every start-up): the
    cached ones equal a fresh computation field by field, bit for bit; another experiment value
    is another key; an unreadable file is computed again."""
    from ailc_hw import bounds as B
    from ailc_hw.config.experiment import load_experiment
    from ailc_hw.reference import generate
    from ailc_hw.units import controller_units

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    exp, robot = load_experiment(CONFIGS / "paper.yaml", {"trial_duration_s": 2.0})
    ref = generate(robot, exp.reference, 1e-3, 2.0)
    units = controller_units(robot, exp.units)
    calls = []
    real = B.paper_bounds
    monkeypatch.setattr(B, "paper_bounds", lambda *a: calls.append(a) or real(*a))
    first = B.cached_bounds(robot, ref, exp, units)
    again = B.cached_bounds(robot, ref, exp, units)
    assert len(calls) == 1 and again == first == real(robot, ref, exp, units)
    assert [float(v).hex() for v in again.as_dict().values() if isinstance(v, float)] == \
        [float(v).hex() for v in first.as_dict().values() if isinstance(v, float)]
    other, _ = load_experiment(CONFIGS / "paper.yaml", {"trial_duration_s": 2.0,
                                                         "bounds.samples": 150})
    B.cached_bounds(robot, ref, other, units)
    assert len(calls) == 2
    for f in (tmp_path / "ailc-hw" / "bounds").glob("*.json"):
        f.write_text("{not json")
    assert B.cached_bounds(robot, ref, exp, units) == first and len(calls) == 3
