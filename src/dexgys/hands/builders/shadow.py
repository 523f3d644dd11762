"""The DexGYSNet Shadow Hand, built offline from gymnasium-robotics' Shadow Hand (palm subtree, wrist dropped)."""

from __future__ import annotations

import copy
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco

from dexgys.hands.builders.common import HandBuildError
from dexgys.hands.config import HandConfig

_PALM = "robot0:palm"


def gym_hand_dir() -> Path:
    """Folder of gymnasium-robotics' Shadow Hand MJCF files."""
    # find_spec locates the package without importing it (importing registers environments and warns).
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise HandBuildError("the Shadow Hand is built from the package gymnasium-robotics; install it")
    root = Path(list(spec.submodule_search_locations)[0]) / "envs" / "assets"
    if not (root / "hand" / "robot.xml").is_file():
        raise HandBuildError(f"gymnasium-robotics has no Shadow Hand files at {root / 'hand'}")
    return root


def shadow_mjcf() -> str:
    """MJCF text of the 22-DoF DexGYSNet Shadow Hand (root robot0:palm at the origin)."""
    assets = gym_hand_dir()
    hand = assets / "hand"
    robot = ET.parse(hand / "robot.xml").getroot()
    shared = ET.parse(hand / "shared.xml").getroot()
    shared_asset = ET.parse(hand / "shared_asset.xml").getroot()
    palm = next((b for b in robot.iter("body") if b.get("name") == _PALM), None)
    if palm is None:
        raise HandBuildError(f"{hand / 'robot.xml'}: no body named {_PALM}")
    palm = copy.deepcopy(palm)
    # The wrist joints (WRJ0 lives in the palm) are not part of DexGYSNet's hand.
    for j in [j for j in palm.findall("joint") if (j.get("name") or "").startswith("robot0:WRJ")]:
        palm.remove(j)
    palm.set("pos", "0 0 0")
    palm.set("childclass", "robot0:asset_class")  # inherited from the forearm in the full robot

    root = ET.Element("mujoco", model="shadow")
    ET.SubElement(root, "compiler", angle="radian", meshdir=str(assets / "stls" / "hand"))
    default = shared.find("default")
    if default is None:
        raise HandBuildError(f"{hand / 'shared.xml'}: no <default> element")
    root.append(copy.deepcopy(default))
    asset = ET.SubElement(root, "asset")
    for el in shared_asset:
        if el.tag in ("material", "mesh") and el.get("name", "").startswith("robot0:") and "texture" not in el.attrib:
            asset.append(copy.deepcopy(el))
    world = ET.SubElement(root, "worldbody")
    world.append(palm)
    return ET.tostring(root, encoding="unicode")


def build_shadow(cfg: HandConfig) -> mujoco.MjSpec:
    """MjSpec of the Shadow Hand, before the shared finalisation."""
    spec = mujoco.MjSpec.from_string(shadow_mjcf())
    # "V_" geoms are visual by the model's own naming; two of them (1 mm boxes on thbase and thhub) inherit
    # collision flags from the default class, which would make those massless links collide.
    for geom in spec.geoms:
        if geom.name.startswith("robot0:V_"):
            geom.contype = 0
            geom.conaffinity = 0
    return spec
