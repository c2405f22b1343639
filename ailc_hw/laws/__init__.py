"""Learning laws as plug-ins (the interface: ailc_hw.laws.base). A law is its own file, its config
model and one line in REGISTRY; a set of an experiment names its law (``sets[].law``)."""

from __future__ import annotations

from .base import FinishedTrial, LawContext, LearningLaw
from .ilc import DTypeILC, PTypeILC
from .paper import PaperLaw
from .pd import PDOnly

REGISTRY: dict[str, type[LearningLaw]] = {law.name: law for law in (
    PaperLaw,
    PDOnly,
    PTypeILC,
    DTypeILC,
)}

#: the law whose settings are the experiment's ``learning`` section (the others: ``laws.<name>``)
PAPER = PaperLaw.name


def law_config(exp, name: str):
    """The validated config section of law ``name`` in experiment ``exp`` (defaults if absent)."""
    if name == PAPER:
        return exp.learning
    return REGISTRY[name].config_model.model_validate(exp.laws[name])


def build(name: str, exp, ctx: LawContext) -> LearningLaw:
    return REGISTRY[name](law_config(exp, name), ctx)


__all__ = ["REGISTRY", "PAPER", "FinishedTrial", "LawContext", "LearningLaw", "law_config", "build"]
