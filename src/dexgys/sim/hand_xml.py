"""The hand as built, as MJCF: collision geometry, joint dynamics, couplings and actuators of one `Actuation`.

Every protocol simulates the hand from this text, and the validation against DexGraspBench feeds the very same
text to DexGraspBench's own code (as the `hand.xml_path` of its config), so both compile one model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco

from dexgys.hands import HandModel, build_spec
from dexgys.sim.config import Actuation

SUM_TENDON = "dexgys_sum_"  # + the coupled pair's first joint: the tendon q_a + q_b one actuator drives
COUPLING_TENDON = "dexgys_coupling_"  # + the pair's first joint: the hand's coupling, held within its range
ACTUATOR = "dexgys_act_"  # + the joint (or the pair's first joint) it drives


def _strip_visuals(spec: mujoco.MjSpec) -> None:
    """Drop visual-only geoms and the meshes only they use: the tests collide, they do not render."""
    used: set[str] = set()
    for g in list(spec.geoms):
        if g.contype == 0 and g.conaffinity == 0:
            spec.delete(g)
        elif g.type == mujoco.mjtGeom.mjGEOM_MESH:
            used.add(g.meshname)
    for m in list(spec.meshes):
        if m.name not in used:
            spec.delete(m)


def actuated_pairs(hand: HandModel, act: Actuation, per_joint: bool = False) -> list[tuple[str, str]]:
    """The joint pairs one actuator drives together (the hand's couplings when `act.coupled`, unless per_joint)."""
    return [c.joints for c in hand.couplings.couplings] if act.coupled and not per_joint else []


def hand_spec(hand: HandModel, act: Actuation, per_joint: bool = False) -> mujoco.MjSpec:
    """MjSpec of the hand as built: collision geoms only, joint dynamics of `act`, couplings and actuators.

    `per_joint` gives every joint its own actuator while keeping the couplings (DexGraspNet's validator drives
    each of the 22 joints of a hand whose MJCF couples them).
    """
    spec = build_spec(hand.config)
    _strip_visuals(spec)
    for a in list(spec.actuators):
        spec.delete(a)
    for t in list(spec.tendons):
        spec.delete(t)
    # User data (the OpenAI MJCF's joint/actuator ids) means nothing to a simulation and conflicts on attach.
    for name in (
        "nuser_jnt",
        "nuser_actuator",
        "nuser_tendon",
        "nuser_sensor",
        "nuser_site",
        "nuser_body",
        "nuser_geom",
        "nuser_cam",
    ):
        setattr(spec, name, -1)
    for el in list(spec.joints) + list(spec.bodies) + list(spec.geoms) + list(spec.sites):
        el.userdata = []
    for j in spec.joints:
        if act.armature is not None:
            j.armature = act.armature
        if act.damping is not None:
            j.damping = [act.damping, 0.0, 0.0]
        if act.frictionloss is not None:
            j.frictionloss = act.frictionloss
    for g in spec.geoms:
        # Contacts start at the surface (the hand's own 0.5 mm geom margins are a modelling choice of its MJCF,
        # DexGraspBench's hands have none); the protocols set friction and solver parameters themselves.
        g.margin = 0.0
        g.gap = 0.0
    pairs = actuated_pairs(hand, act, per_joint)
    paired = {a: b for a, b in pairs}
    followers = {b for _, b in pairs}
    if act.coupled:
        for c in hand.couplings.couplings:
            t = spec.add_tendon(name=COUPLING_TENDON + c.joints[0])
            t.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            t.range = list(c.range)
            for name, coef in zip(c.joints, c.coef):
                t.wrap_joint(name, coef)
    for a, b in pairs:
        t = spec.add_tendon(name=SUM_TENDON + a)
        t.wrap_joint(a, 1.0)
        t.wrap_joint(b, 1.0)
    for name in hand.joint_names:
        if name in followers:
            continue
        actuator = spec.add_actuator(name=ACTUATOR + name)
        if name in paired:
            actuator.trntype = mujoco.mjtTrn.mjTRN_TENDON
            actuator.target = SUM_TENDON + name
        else:
            actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
            actuator.target = name
        actuator.set_to_position(kp=act.kp, kv=act.kv)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if act.forcerange is not None:
            actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.forcerange = [-act.forcerange, act.forcerange]
    return spec


def _num(x: float) -> str:
    return repr(float(x))


def hand_xml(hand: HandModel, act: Actuation, per_joint: bool = False) -> str:
    """`hand_spec` as MJCF text that MuJoCo 3.3 (DexGraspBench's pin) and 4 both read.

    MuJoCo 4 writes actuators as `<general input=...>`, which MuJoCo 3.3 rejects; they are written again as
    `<position>` elements (the same gains). DexGraspBench's own code is given this text in the validation run,
    and `dexgys.sim.dgb` compiles the same text, so both simulate one model.
    """
    spec = hand_spec(hand, act, per_joint)
    root = ET.fromstring(spec.to_xml())
    for old in root.findall("actuator"):
        root.remove(old)
    acts = ET.SubElement(root, "actuator")
    for a in spec.actuators:
        el = ET.SubElement(acts, "position", name=a.name)
        if a.trntype == mujoco.mjtTrn.mjTRN_TENDON:
            el.set("tendon", a.target)
        else:
            el.set("joint", a.target)
        el.set("kp", _num(a.gainprm[0]))
        if act.kv:
            el.set("kv", _num(act.kv))
        el.set("ctrllimited", "false")
        if act.forcerange is not None:
            el.set("forcelimited", "true")
            el.set("forcerange", f"{_num(-act.forcerange)} {_num(act.forcerange)}")
        else:
            el.set("forcelimited", "false")
    return ET.tostring(root, encoding="unicode")


def control_matrix(
    hand: HandModel, act: Actuation, per_joint: bool = False
) -> tuple[list[str], list[list[tuple[int, float]]]]:
    """Actuator names and, per actuator, (joint index in hand order, coefficient): ctrl = sum coef * q."""
    pairs = dict(actuated_pairs(hand, act, per_joint))
    followers = set(pairs.values())
    names, rows = [], []
    for i, name in enumerate(hand.joint_names):
        if name in followers:
            continue
        names.append(ACTUATOR + name)
        row = [(i, 1.0)]
        if name in pairs:
            row.append((hand.joint_names.index(pairs[name]), 1.0))
        rows.append(row)
    return names, rows
