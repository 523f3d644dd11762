"""Load DexGYS's own Shadow Hand MJCF (shadow_hand.xml of the official release) under MuJoCo 4."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco

from dexgys.hands.builders.common import HandBuildError


def dexgys_shadow_reference(path: str | Path) -> mujoco.MjModel:
    """Compile DexGYS's shadow_hand.xml after removing what MuJoCo 4 rejects (legacy attributes, wrist actuators)."""
    path = Path(path)
    text = path.read_text()
    text = re.sub(r"<option[^>]*/>", "", text)
    text = re.sub(r"<size[^>]*/>", "", text)
    for section in ("actuator", "tendon", "sensor", "contact", "equality"):
        text = re.sub(rf"<{section}>.*?</{section}>", "", text, flags=re.S)
    text = re.sub(r'meshdir="[^"]*"', f'meshdir="{path.parent / "meshes"}/"', text)
    text = re.sub(r'texturedir="[^"]*"', f'texturedir="{path.parent / "textures"}/"', text)
    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        raise HandBuildError(f"{path}: could not compile DexGYS's Shadow MJCF: {exc}") from None
