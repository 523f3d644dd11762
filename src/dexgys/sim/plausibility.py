"""Grasps no simulation should be asked to test: values no grasp has, and records written for another hand.

`implausible` tells a dex_grasp in other units (millimetres, degrees) or numeric junk from a grasp in SI units;
`other_hands` names the hands a whole file of wrong-length records may belong to. Both run before any simulation, so
that such a file is one clear input error rather than a batch of failed grasps.
"""

from __future__ import annotations

import math
from collections import Counter

from dexgys.hands import available_hands, load_hand

# Values no grasp of a hand-sized object has: a wrist this far away is a file in other units (mm), a joint
# beyond two turns is in degrees, and anything past MAX_VALUE is numeric junk that would blow up the simulator.
MAX_WRIST_DISTANCE = 10.0
MAX_JOINT = 2 * math.pi
MAX_VALUE = 1e3
# A dex_grasp is the wrist's translation (3) and axis-angle rotation (3), then the hand's joints.
WRIST_VALUES = 6


def implausible(pose: list[float]) -> str | None:
    """Why a dex_grasp [t, axis-angle, q] cannot be a grasp in SI units, or None when it can."""
    big = max(abs(x) for x in pose)
    if big > MAX_VALUE:
        return f"field `dex_grasp` holds a value of {big:.3g}; a grasp has metres and radians, far below that"
    wrist = math.sqrt(sum(x * x for x in pose[:3]))
    if wrist > MAX_WRIST_DISTANCE:
        return (
            f"field `dex_grasp` puts the wrist {wrist:.1f} m from the object; its translation is in metres "
            "(a file in millimetres?)"
        )
    joint = max((abs(x) for x in pose[WRIST_VALUES:]), default=0.0)
    if joint > MAX_JOINT:
        return f"field `dex_grasp` has a joint angle of {joint:.3g}; joint angles are in radians (degrees?)"
    return None


def other_hands(lengths: Counter, hand: str) -> list[str]:
    """The shipped robot hands but `hand` whose grasps have the one dex_grasp length all `lengths` have.

    `lengths` counts the dex_grasp lengths of the records refused for `hand`; [] unless they have one length.
    """
    if len(lengths) != 1:
        return []
    (length,) = lengths
    return [h for h in available_hands() if h not in (hand, "human") and WRIST_VALUES + load_hand(h).dof == length]
