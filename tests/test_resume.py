"""`ailc-hw run --resume RUN_DIR`: a stopped run goes on from its last learned theta, and ends
exactly where an uninterrupted run ends."""

import json

import pytest

from ailc_hw.cli import main

COMMON = ["run", "--duration", "2", "--tau-f", "0", "--quiet"]


def e_sums(run_dir):
    s = json.loads((run_dir / "summary.json").read_text())
    return [r.get("e_sum") for r in s["sets"][0]["iterations"]], s


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    assert main(COMMON + ["--iterations", "4", "--no-log", "--out", str(out)]) == 0
    return e_sums(out)[0]


def test_more_iterations_continue_bit_for_bit(tmp_path, uninterrupted):
    out = tmp_path / "run"
    assert main(COMMON + ["--iterations", "2", "--out", str(out)]) == 0
    assert main(["run", "--resume", str(out), "--iterations", "4", "--quiet"]) == 0
    got, summary = e_sums(out)
    assert got == uninterrupted  # trials 2 and 3 start from theta_2 on disk, as if never stopped
    assert summary["resumed_from"] == {"tau_f_0": 2}
    index = json.loads((out / "index.json").read_text())["trials"]
    assert [t["k"] for t in index] == [0, 1, 2, 3]
    assert main(["replay", str(out)]) == 0


@pytest.mark.parametrize("stepping", ["cycles", "blocks"])
def test_a_run_interrupted_mid_trial_reruns_that_trial_only(tmp_path, monkeypatch, uninterrupted,
                                                           stepping):
    from helpers import raise_in_block, raise_in_cycle

    out = tmp_path / "run"
    if stepping == "cycles":  # warm-ups counted
        restore = raise_in_cycle(monkeypatch, 2001 + 2001 + 700, KeyboardInterrupt())  # trial 2
    else:
        restore = raise_in_block(monkeypatch, 2001 + 2001 + 700, KeyboardInterrupt())
    assert main(COMMON + ["--iterations", "4", "--no-log", "--out", str(out),
                          "--sim-stepping", stepping]) == 130
    restore()
    done, _ = e_sums(out)
    assert done == uninterrupted[:2]  # trials 0 and 1 learned; trial 2 was cut
    assert main(["run", "--resume", str(out), "--quiet", "--no-log"]) == 0
    got, summary = e_sums(out)
    assert got == uninterrupted
    assert summary["ended"] == "completed" and summary["resumed_from"] == {"tau_f_0": 2}
    assert "resumed at k=2" in (out / "session.log").read_text()


@pytest.mark.parametrize("extra, message", [
    (["--set", "learning.v0=0.1"], "--set would change it"),
    (["--tau-f", "1"], "--tau-f would change it"),
    (["--out", "elsewhere"], "drop --out"),
])
def test_resume_refuses_what_would_change_the_experiment(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    assert main(COMMON + ["--iterations", "1", "--duration", "1", "--no-log", "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    assert main(["run", "--resume", str(out)] + extra) == 2
    assert message in capsys.readouterr().err
    assert (out / "summary.json").read_text() == before  # refused before anything ran


def test_resume_of_a_directory_that_is_not_a_run(tmp_path, capsys):
    assert main(["run", "--resume", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


@pytest.mark.parametrize("preset", ["paper.yaml", "paper-literal.yaml"])
def test_the_saved_run_definition_reloads_to_the_same_experiment(tmp_path, preset):
    from ailc_hw.config.experiment import load_experiment
    from ailc_hw.resume import save_run_definition

    from helpers import CONFIGS

    exp, robot = load_experiment(CONFIGS / preset, {"plant.faults": [
        {"kind": "nan_encoder", "trial": 1, "cycle": 5, "duration_cycles": 1, "joint": 2,
         "value": 0.0}]})
    save_run_definition(tmp_path, exp, exp.sets, robot.source)
    again, robot2 = load_experiment(tmp_path / "experiment.yaml")
    assert again.model_dump() == exp.model_copy(update={"robot": "robot.yaml"}).model_dump()
    assert robot2.config == robot.config


@pytest.fixture
def stopped_run(tmp_path):
    out = tmp_path / "run"
    assert main(COMMON + ["--iterations", "3", "--no-log", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("forge", ["constant -50", "1e6", "nan", "int8", "outside", "other k"])
def test_resume_refuses_a_theta_it_did_not_learn(stopped_run, capsys, forge):
    """Issue 10.1: resume drives torque only from the set's own theta_{k_next}, matching its hash,
    of the right shape and dtype, finite, non-negative and within what law (4) can give."""
    import numpy as np

    set_dir = stopped_run / "tau_f_0"
    path = set_dir / "theta_03.npy"
    theta = np.load(path)
    learned = json.loads((set_dir / "learned.json").read_text())
    if forge == "constant -50":
        np.save(path, np.full_like(theta, -50.0))
    elif forge == "1e6":
        np.save(path, np.full_like(theta, 1e6))
    elif forge == "nan":
        np.save(path, theta * np.nan)
    elif forge == "int8":
        np.save(path, theta.astype(np.int8))
    elif forge == "outside":
        (stopped_run.parent / "evil.npy").write_bytes(path.read_bytes())
        learned["files"]["theta"] = "../../evil.npy"
        (set_dir / "learned.json").write_text(json.dumps(learned))
    else:
        learned["files"]["theta"] = "theta_01.npy"
        (set_dir / "learned.json").write_text(json.dumps(learned))
    assert main(["run", "--resume", str(stopped_run), "--iterations", "4", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--resume refused" in err and "Traceback" not in err
    assert len(json.loads((stopped_run / "summary.json").read_text())["sets"][0]["iterations"]) == 3


def test_resume_refuses_a_theta_that_passes_every_test_but_its_hash(stopped_run, capsys):
    import numpy as np

    path = stopped_run / "tau_f_0" / "theta_03.npy"
    np.save(path, np.load(path) * 0.5)  # plausible, yet not what was learned
    assert main(["run", "--resume", str(stopped_run), "--iterations", "4", "--quiet"]) == 2
    assert "does not match the hash" in capsys.readouterr().err


@pytest.mark.parametrize("edit, key", [
    (("experiment.yaml", "kp: 0.5", "kp: 0.6"), "experiment.controller.kp"),
    (("experiment.yaml", "gamma: ", "gamma: 2"), "experiment.learning.gamma"),
    (("robot.yaml", "max_torque_nm: [", "max_torque_nm: [1, "), "robot.safety.max_torque_nm"),
])
def test_resume_refuses_an_edited_definition_naming_the_keys(stopped_run, capsys, edit, key):
    """Issue 10.2: the definition is hashed when the run starts; an edit is refused with the keys
    that differ, or allowed explicitly and recorded."""
    name, old, new = edit
    path = stopped_run / name
    text = path.read_text()
    assert old in text, text[:400]
    path.write_text(text.replace(old, new, 1))
    code = main(["run", "--resume", str(stopped_run), "--iterations", "4", "--quiet"])
    err = capsys.readouterr().err
    if code == 2 and "definition changed" in err:
        assert key in err
    else:  # the edit made the file invalid: refused all the same, naming the key
        assert code == 2 and key.split(".")[-1] in err
    if key == "experiment.controller.kp":  # a valid edit, allowed explicitly: run and recorded
        assert main(["run", "--resume", str(stopped_run), "--iterations", "4", "--quiet",
                     "--allow-changed-definition"]) == 0
        summary = json.loads((stopped_run / "summary.json").read_text())
        assert summary["definition_changed_on_resume"] == [key]
        assert summary["config"]["controller"]["kp"] == 0.6
