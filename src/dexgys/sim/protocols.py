"""The grasp-test registry: each protocol's name, what it is, and the simulator that runs it.

`dgb-fc` and `dgn-gravity6` are ports of the references' own code; `dexgys-fc` and `dexgys-gravity6` are
dexgys's own tests (its pregrasp/squeeze rule) and carry its name. `fc` and `gravity6`, the names the dexgys
tests had before 2026-12-21, are refused with a message that says which test the caller wants.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from dexgys.errors import DexgysError
from dexgys.hands import HandModel
from dexgys.sim.config import SimConfig
from dexgys.sim.dgb import DgbFcSimulator
from dexgys.sim.dgn import DgnGravity6Simulator
from dexgys.sim.protocol import GraspSimulator
from dexgys.sim.result import SimResult

PROTOCOLS = ("dgb-fc", "dgn-gravity6", "dexgys-fc", "dexgys-gravity6")
DEFAULT_PROTOCOL = "dgb-fc"
DESCRIPTIONS = {
    "dgb-fc": "DexGraspBench's evaluation (pregrasp x0.9 / squeeze x1.1, six 1 N pushes, 5 cm / 15 deg)",
    "dgn-gravity6": "DexGraspNet's validator (contraction, six gravity directions, contact kept; all six)",
    "dexgys-fc": "dexgys's own pregrasp/squeeze rule, then DexGraspBench's six pushes",
    "dexgys-gravity6": "dexgys's own pregrasp/squeeze rule under six gravity directions (any of six)",
}
_RENAMED = {"fc": "dexgys-fc", "gravity6": "dexgys-gravity6"}


class ProtocolError(DexgysError, ValueError):
    """An unknown or retired protocol name."""


def check_protocol(name: str) -> str:
    """`name` if it is a protocol; otherwise a ProtocolError naming the choices (and a retired name's successor)."""
    if name in PROTOCOLS:
        return name
    if name in _RENAMED:
        raise ProtocolError(
            f"protocol {name!r} was renamed {_RENAMED[name]!r} (dexgys's own pregrasp/squeeze rule, not a "
            f"reference's); DexGraspBench's own test is 'dgb-fc', DexGraspNet's validator 'dgn-gravity6'"
        )
    raise ProtocolError(f"unknown protocol {name!r}; choose from {list(PROTOCOLS)}")


def legacy_protocol(name: str) -> str:
    """A protocol name read from a file written before the rename ("fc" -> "dexgys-fc"), else `name`."""
    return _RENAMED.get(name, name)


def protocol_decomposition(protocol: str, cfg: SimConfig, override: str | None = None) -> str:
    """The object collision shape `protocol` builds under `cfg` ("coacd" or "hull"); `override` wins when given."""
    if override is not None:
        return override
    if protocol == "dgb-fc":
        return cfg.dgb_fc.decomposition
    if protocol == "dgn-gravity6":
        return cfg.dgn_gravity6.decomposition
    return cfg.object.decomposition


def protocol_aggregate(protocol: str, cfg: SimConfig) -> str | None:
    """What a success of a gravity6 protocol counts under `cfg` ("any" / "all" of six directions), else None."""
    if protocol == "dgn-gravity6":
        return cfg.dgn_gravity6.aggregate
    if protocol == "dexgys-gravity6":
        return cfg.dexgys_gravity6.aggregate
    return None


class Simulator(Protocol):
    """What every protocol's simulator offers: one model per (hand, object), grasps run one by one."""

    def run(self, pose: np.ndarray | Any, stop_early: bool = False) -> SimResult: ...


class _Dexgys:
    """dexgys-fc / dexgys-gravity6 on one GraspSimulator."""

    def __init__(self, protocol: str, hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None) -> None:
        self.protocol = protocol
        self.sim = GraspSimulator(hand, obj, cfg, decomposition)

    def run(self, pose: np.ndarray | Any, stop_early: bool = False) -> SimResult:
        return self.sim.run(pose, self.protocol, stop_early)


def make_simulator(
    protocol: str, hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None
) -> Simulator:
    """The simulator of `protocol` for grasps of `hand` on `obj`."""
    check_protocol(protocol)
    if protocol == "dgb-fc":
        return DgbFcSimulator(hand, obj, cfg, decomposition)
    if protocol == "dgn-gravity6":
        return DgnGravity6Simulator(hand, obj, cfg, decomposition)
    return _Dexgys(protocol, hand, obj, cfg, decomposition)
