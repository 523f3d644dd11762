"""Shared small fixtures: a human grasp set synthesised once per session."""

from __future__ import annotations

import pytest
import torch

from dexgys.objects import make_object
from dexgys.synthesis.human import HumanGraspSynthesizer, SynthesisConfig
from dexgys.synthesis.intents import variants_for

# These batches are small: one thread avoids the oversubscription that makes two threads far slower on a
# shared machine (the project conftest picks two).
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def synthesizer() -> HumanGraspSynthesizer:
    """A human synthesizer with the default settings."""
    return HumanGraspSynthesizer(SynthesisConfig())


@pytest.fixture(scope="session")
def sprayer():
    """A procedural trigger sprayer (SDF built once)."""
    obj = make_object("trigger_sprayer", 0)
    _ = obj.sdf
    return obj


@pytest.fixture(scope="session")
def human_grasps(synthesizer, sprayer):
    """Accepted grasps of two variants on the sprayer (precision pinch of the head, tripod of the head)."""
    out = []
    for name in ("head_pinch", "head_tripod"):
        v = next(v for v in variants_for("trigger_sprayer") if v.name == name)
        out += synthesizer.synthesize(sprayer, v, n=16, seed=0)
    assert out, "no grasp accepted"
    torch.manual_seed(0)
    return out
