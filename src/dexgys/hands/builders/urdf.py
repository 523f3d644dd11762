"""Robot hands described by URDF (Allegro, LEAP): read through MuJoCo's URDF importer."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco

from dexgys.assets import asset_dir_for, asset_path
from dexgys.hands.builders.common import HandBuildError
from dexgys.hands.config import HandConfig


def urdf_with_compiler(urdf_text: str, mesh_root: Path) -> str:
    """Insert the <mujoco><compiler/></mujoco> element MuJoCo needs to find meshes and keep every link."""
    inject = (
        f'<mujoco><compiler meshdir="{mesh_root}/" strippath="false" balanceinertia="true" '
        'discardvisual="false" fusestatic="false"/></mujoco>'
    )
    out, n = re.subn(r"(<robot\b[^>]*>)", lambda m: m.group(1) + inject, urdf_text, count=1)
    if n != 1:
        raise HandBuildError("URDF has no <robot> element")
    return out


def build_urdf(cfg: HandConfig) -> mujoco.MjSpec:
    """MjSpec of a URDF hand: every link kept as a body, visual meshes kept (contype = conaffinity = 0)."""
    if not cfg.urdf:
        raise HandBuildError(f"hand {cfg.name!r}: builder 'urdf' needs the field 'urdf'")
    folder = cfg.urdf.rsplit("/", 1)[0]
    asset_dir_for(folder)  # fetch meshes too
    path = asset_path(cfg.urdf)
    text = urdf_with_compiler(path.read_text(), path.parent)
    try:
        spec = mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise HandBuildError(f"{path}: MuJoCo could not read the URDF: {exc}") from None
    return spec
