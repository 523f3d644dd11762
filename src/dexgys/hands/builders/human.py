"""A MANO-layout human right hand written as MJCF: anthropometric bone lengths, human joint limits, capsule flesh.

Frame: root body "wrist" at keypoint 0, fingers along +z, palm facing -y, thumb on the +x side.
Bone lengths are Buchholz, Armstrong & Goldstein (1992), "Anthropometric data for describing the kinematics
of the human hand", segment-length coefficients (fraction of hand length). Joint ranges are active ranges
of motion reported for adults (e.g. Hume et al. 1990; Cobos et al. 2008), rounded.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from dexgys.hands.config import HandConfig

# Segment-length coefficients (Buchholz et al. 1992): metacarpal, proximal, middle, distal.
BONES = {
    "thumb": (0.251, 0.196, None, 0.158),
    "index": (0.374, 0.265, 0.143, 0.097),
    "middle": (0.373, 0.277, 0.170, 0.108),
    "ring": (0.336, 0.259, 0.165, 0.107),
    "little": (0.295, 0.206, 0.117, 0.093),
}
# Capsule radii (m) of proximal, middle, distal flesh, for a 0.185 m hand; scaled with hand length.
RADII = {
    "thumb": (0.0125, 0.0105, 0.0095),
    "index": (0.0095, 0.0085, 0.0078),
    "middle": (0.0098, 0.0088, 0.0080),
    "ring": (0.0092, 0.0083, 0.0076),
    "little": (0.0080, 0.0072, 0.0067),
}
# Metacarpal base (x, z) on the carpus and fan angle about y (radians, + towards the thumb side).
FAN = {"index": (0.021, 0.090), "middle": (0.004, 0.0), "ring": (-0.012, -0.090), "little": (-0.026, -0.185)}
# Joint ranges (radians): flexion positive curls the finger towards the palm (-y).
MCP_FLEX = (-0.35, 1.57)
MCP_ABD = {"index": (-0.30, 0.35), "middle": (-0.30, 0.30), "ring": (-0.30, 0.30), "little": (-0.45, 0.35)}
PIP_FLEX = (0.0, 1.92)
DIP_FLEX = (-0.09, 1.40)
THUMB = {
    "cmc_flex": (-0.30, 1.00),
    "cmc_abd": (-0.60, 0.60),
    "mcp_flex": (-0.20, 1.00),
    "mcp_abd": (-0.20, 0.20),
    "ip_flex": (-0.25, 1.40),
}
REFERENCE_LENGTH = 0.185


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _quat(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=np.float64), angle)
    return q


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _joint(body: ET.Element, name: str, axis: str, rng: tuple[float, float]) -> None:
    ET.SubElement(body, "joint", name=name, type="hinge", axis=axis, range=_fmt(rng))


def _capsule(body: ET.Element, name: str, length: float, radius: float) -> None:
    ET.SubElement(body, "geom", name=name, type="capsule", fromto=f"0 0 0 0 0 {length:.6g}", size=f"{radius:.6g}")


def human_mjcf(hand_length: float = REFERENCE_LENGTH) -> str:
    """MJCF text of the human hand for a given hand length (wrist crease to middle fingertip, metres)."""
    s = hand_length / REFERENCE_LENGTH
    root = ET.Element("mujoco", model="human")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", limited="true", damping="0.05", armature="0.001")
    ET.SubElement(default, "geom", rgba="0.87 0.72 0.62 1", friction="1 0.005 0.001", density="1100")
    world = ET.SubElement(root, "worldbody")
    wrist = ET.SubElement(world, "body", name="wrist", pos="0 0 0")
    ET.SubElement(wrist, "site", name="wrist", pos="0 0 0", size="0.004")
    # Palm flesh: the metacarpal block, from the carpus to just short of the knuckles.
    ET.SubElement(
        wrist,
        "geom",
        name="palm",
        type="box",
        pos=_fmt(np.array([-0.002, -0.003, 0.043]) * s),
        size=_fmt(np.array([0.040, 0.0125, 0.036]) * s),
    )
    ET.SubElement(
        wrist,
        "geom",
        name="palm_heel",
        type="capsule",
        fromto=_fmt(np.array([-0.030, -0.004, 0.012, 0.022, -0.004, 0.012]) * s),
        size=_fmt(0.012 * s),
    )

    for finger in ("index", "middle", "ring", "little"):
        meta, prox, mid, dist = BONES[finger]
        assert mid is not None  # only the thumb lacks a middle phalanx
        meta, prox, mid, dist = meta * hand_length, prox * hand_length, mid * hand_length, dist * hand_length
        rp, rm, rd = (r * s for r in RADII[finger])
        x0, fan = FAN[finger]
        base = np.array([x0 * s, 0.0, 0.010 * s])
        mcp = base + meta * np.array([math.sin(fan), 0.0, math.cos(fan)])
        quat = _quat((0, 1, 0), fan)
        b1 = ET.SubElement(wrist, "body", name=f"{finger}_proximal", pos=_fmt(mcp), quat=_fmt(quat))
        _joint(b1, f"{finger}_mcp_abd", "0 1 0", MCP_ABD[finger])
        _joint(b1, f"{finger}_mcp_flex", "1 0 0", MCP_FLEX)
        _capsule(b1, f"{finger}_proximal", prox, rp)
        ET.SubElement(b1, "site", name=f"{finger}_mcp", pos="0 0 0", size="0.003")
        b2 = ET.SubElement(b1, "body", name=f"{finger}_middle", pos=f"0 0 {prox:.6g}")
        _joint(b2, f"{finger}_pip", "1 0 0", PIP_FLEX)
        _capsule(b2, f"{finger}_middle", mid, rm)
        ET.SubElement(b2, "site", name=f"{finger}_pip", pos="0 0 0", size="0.003")
        b3 = ET.SubElement(b2, "body", name=f"{finger}_distal", pos=f"0 0 {mid:.6g}")
        _joint(b3, f"{finger}_dip", "1 0 0", DIP_FLEX)
        _capsule(b3, f"{finger}_distal", dist, rd)
        ET.SubElement(b3, "site", name=f"{finger}_dip", pos="0 0 0", size="0.003")
        ET.SubElement(b3, "site", name=f"{finger}_tip", pos=f"0 0 {dist + rd:.6g}", size="0.003")

    meta, prox, _, dist = BONES["thumb"]
    meta, prox, dist = meta * hand_length, prox * hand_length, dist * hand_length
    rp, rm, rd = (r * s for r in RADII["thumb"])
    cmc = np.array([0.020, -0.006, 0.016]) * s
    # Rest orientation: tilted 50 deg towards the radial side, pronated 60 deg so that flexion brings the
    # pad across the palm towards the fingers (opposition).
    quat = _qmul(_quat((0, 1, 0), math.radians(50.0)), _quat((0, 0, 1), math.radians(-60.0)))
    t1 = ET.SubElement(wrist, "body", name="thumb_metacarpal", pos=_fmt(cmc), quat=_fmt(quat))
    _joint(t1, "thumb_cmc_flex", "1 0 0", THUMB["cmc_flex"])
    _joint(t1, "thumb_cmc_abd", "0 1 0", THUMB["cmc_abd"])
    _capsule(t1, "thumb_metacarpal", meta, rp)
    ET.SubElement(t1, "site", name="thumb_cmc", pos="0 0 0", size="0.003")
    t2 = ET.SubElement(t1, "body", name="thumb_proximal", pos=f"0 0 {meta:.6g}")
    _joint(t2, "thumb_mcp_flex", "1 0 0", THUMB["mcp_flex"])
    _joint(t2, "thumb_mcp_abd", "0 1 0", THUMB["mcp_abd"])
    _capsule(t2, "thumb_proximal", prox, rm)
    ET.SubElement(t2, "site", name="thumb_mcp", pos="0 0 0", size="0.003")
    t3 = ET.SubElement(t2, "body", name="thumb_distal", pos=f"0 0 {prox:.6g}")
    _joint(t3, "thumb_ip", "1 0 0", THUMB["ip_flex"])
    _capsule(t3, "thumb_distal", dist, rd)
    ET.SubElement(t3, "site", name="thumb_ip", pos="0 0 0", size="0.003")
    ET.SubElement(t3, "site", name="thumb_tip", pos=f"0 0 {dist + rd:.6g}", size="0.003")
    return ET.tostring(root, encoding="unicode")


def build_human(cfg: HandConfig) -> mujoco.MjSpec:
    """MjSpec of the human hand at the config's hand length."""
    return mujoco.MjSpec.from_string(human_mjcf(cfg.hand_length or REFERENCE_LENGTH))
