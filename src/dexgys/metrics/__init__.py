"""Grasp metrics of DexGYS: Q1, penetration, contact maps, chamfer, contact distance and diversity."""

from dexgys.metrics.grasp import (
    CONTACT_THRESHOLD,
    PENETRATION_THRESHOLD,
    contact_distance,
    contact_map,
    diversity_std,
    grasp_q1,
    hand_chamfer,
    hand_object_contacts,
    max_penetration,
    nearest_distance,
    self_penetration,
)
from dexgys.metrics.q1 import contact_wrenches, q1

__all__ = [
    "CONTACT_THRESHOLD",
    "PENETRATION_THRESHOLD",
    "contact_distance",
    "contact_map",
    "contact_wrenches",
    "diversity_std",
    "grasp_q1",
    "hand_chamfer",
    "hand_object_contacts",
    "max_penetration",
    "nearest_distance",
    "q1",
    "self_penetration",
]
