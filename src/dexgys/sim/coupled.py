"""A pose on the hand as built: joint limits and couplings applied before any protocol simulates it.

dexgys's own step, before every protocol's rule: the joints are clipped to their limits and, on a coupled hand
(`Actuation.coupled`), every coupled pair keeps its sum (what its one actuator drives) while its split moves into
the coupling's band (`dexgys.hands.coupling`). A failed grasp whose pose was off the coupling by more than
`UNCOUPLED_ABOVE` reports `uncoupled`: the hand could not take the pose as given.
"""

from __future__ import annotations

import numpy as np

from dexgys.hands import HandModel
from dexgys.sim.config import Actuation
from dexgys.sim.result import NO_CONTACT, SLIP, UNCOUPLED, SimResult


def map_onto_hand(hand: HandModel, pose: np.ndarray, act: Actuation) -> tuple[np.ndarray, float]:
    """The pose with its joints in the limits and, for a coupled hand, on its couplings; and the coupling error.

    dexgys's own step before the reference's rule: the coupled pair keeps its sum (what the one actuator
    drives) and its split moves into the coupling's band (`dexgys.hands.coupling`).
    """
    lo, hi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
    q = np.clip(np.asarray(pose[6:], dtype=float), lo, hi)
    err = 0.0
    if act.coupled and len(hand.couplings):
        err = float(hand.couplings.angle_error(q).max())
        q = hand.couplings.project(q)
    return np.concatenate([np.asarray(pose[:6], dtype=float), q]), err


UNCOUPLED_ABOVE = np.radians(3.0)  # rad: a failed pose this far off the coupling reports "uncoupled"


def mark_uncoupled(res: SimResult) -> None:
    """A failed grasp whose pose broke the hand's coupling says so in its failure reason (dexgys's rule)."""
    if res.failure_reason in (SLIP, NO_CONTACT) and res.coupling_error > UNCOUPLED_ABOVE:
        res.detail = (
            f"the pose breaks the hand's joint coupling by {np.degrees(res.coupling_error):.1f} deg; its "
            f"coupled projection was tested and failed ({res.failure_reason}): " + res.detail
        )
        res.failure_reason = UNCOUPLED


def coupling_summary(errors: list[float | None]) -> dict[str, float | int]:
    """How many poses break the hand's coupling (by more than 1e-6 rad) and by how much (degrees)."""
    vals = np.array([e for e in errors if e is not None], dtype=float)
    broken = vals[vals > 1e-6]
    return {
        "poses": int(len(vals)),
        "broken": int(len(broken)),
        "median_deg": float(np.degrees(np.median(broken))) if len(broken) else 0.0,
        "max_deg": float(np.degrees(broken.max())) if len(broken) else 0.0,
    }
