"""Shared fixtures of the simulation tests: reference objects, reference grasps and simulators."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

FIXTURES = Path(__file__).resolve().parent / "fixtures"
HANDS = ("shadow", "allegro", "leap")


def load_references(hand: str) -> list[dict]:
    """The reference records of one hand (regenerate with fixtures/make_reference_grasps.py)."""
    return json.loads((FIXTURES / f"reference_{hand}.json").read_text())


@pytest.fixture(scope="session")
def ref_objects():
    from dexgys.sim.reference import reference_objects

    return reference_objects()


@pytest.fixture(scope="session")
def sim_config():
    from dexgys.sim.config import load_sim_config

    return load_sim_config()


@pytest.fixture(scope="session")
def simulators(ref_objects, sim_config):
    """Simulators built on demand, one per (hand, object, decomposition), kept for the session."""
    from dexgys.hands import load_hand
    from dexgys.sim.protocol import GraspSimulator

    cache: dict = {}

    def get(hand: str, obj_id: str, decomposition: str = "coacd") -> GraspSimulator:
        key = (hand, obj_id, decomposition)
        if key not in cache:
            cache[key] = GraspSimulator(load_hand(hand), ref_objects[obj_id], sim_config, decomposition)
        return cache[key]

    return get
