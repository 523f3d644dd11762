"""The outcome of one simulated grasp, shared by every protocol, and the failure reasons."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

# Failure reasons (the record's `failure_reason`; None on success).
PENETRATION = "penetration"  # grasp or pregrasp deeper than grasp.max_penetration in the simulated object
NO_CONTACT = "no_contact"  # nothing of the hand touches the object, at the grasp or after the squeeze
SLIP = "slip"  # the object left the tolerance in some direction(s)
UNSTABLE = "unstable"  # the simulation diverged (non-finite state or bad accelerations)
INVALID_POSE = "invalid_pose"  # wrong length or non-finite numbers
UNCOUPLED = "uncoupled"  # failed, and the pose breaks the hand's joint coupling (its projection was tested)


@dataclass
class SimResult:
    """Outcome of one simulated grasp."""

    success: bool
    protocol: str
    failure_reason: str | None = None
    detail: str = ""
    success_any: bool = False
    success_all: bool = False
    direction_success: dict[str, bool] = field(default_factory=dict)
    translation: dict[str, float] = field(default_factory=dict)  # m, object displacement per direction
    rotation: dict[str, float] = field(default_factory=dict)  # degrees, object rotation per direction
    contacts: list[str] = field(default_factory=list)  # hand links touching the object after squeeze
    n_contacts: int = 0
    sim_penetration: float = 0.0  # m, deepest hand-object contact at the grasp
    coupling_error: float = 0.0  # rad, how far the pose was off the hand's coupling
    penetration_energy: float | None = None  # m, DexGraspNet's E_pen (dgn-gravity6 only)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return asdict(self)
