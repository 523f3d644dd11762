"""implausible / other_hands: a dex_grasp in other units, and a file of another hand's records."""

from __future__ import annotations

import math
from collections import Counter

from dexgys.hands import load_hand
from dexgys.sim.plausibility import MAX_JOINT, implausible, other_hands


def test_a_grasp_in_si_units_is_plausible() -> None:
    assert implausible([0.05, -0.1, 0.2, 0.1, 0.2, 0.3] + [0.5] * 22) is None


def test_millimetres_degrees_and_junk_are_named() -> None:
    assert "millimetres" in implausible([50.0, 0, 0, 0, 0, 0] + [0.0] * 22)
    assert "degrees" in implausible([0.0] * 6 + [math.degrees(MAX_JOINT) / 10] + [0.0] * 21)
    assert "far below that" in implausible([0.0] * 6 + [1e9] + [0.0] * 21)


def test_other_hands_of_one_length() -> None:
    shadow = 6 + load_hand("shadow").dof
    assert other_hands(Counter({shadow: 3}), "allegro") == ["shadow"]
    assert other_hands(Counter({shadow: 3}), "shadow") == []  # its own length: not another hand's records
    assert other_hands(Counter({shadow: 2, 7: 1}), "allegro") == []  # several lengths: no single culprit
    assert other_hands(Counter({5: 1}), "shadow") == []
