from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def robot():
    from ailc_hw.robot import load

    return load(CONFIGS / "a465.yaml")


@pytest.fixture(scope="session")
def random_states(robot):
    rng = np.random.default_rng(1234)
    qs = rng.uniform(robot.q_min, robot.q_max, (25, robot.n))
    qds = rng.uniform(-1.5, 1.5, (25, robot.n))
    qdds = rng.uniform(-3.0, 3.0, (25, robot.n))
    return qs, qds, qdds


@pytest.fixture(scope="session")
def paper_reference(robot):
    """The paper's ellipse for one 10 s lap at 1 kHz (shared: it takes a second to build)."""
    from ailc_hw.config.experiment import load_experiment
    from ailc_hw.reference import generate

    exp, rob = load_experiment(CONFIGS / "paper.yaml")
    return exp, generate(rob, exp.reference, 1e-3, 10.0)
