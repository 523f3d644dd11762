"""Offscreen pictures of triangle meshes (objects, posed hands) with MuJoCo's renderer."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import trimesh
from PIL import Image

from dexgys.atomic import write_bytes_atomic
from dexgys.errors import DexgysError

Color = tuple[float, float, float, float]

# Named cameras (azimuth, elevation in degrees; MuJoCo's free camera looks along azimuth, negative elevation
# looks down): "iso" is the one earlier sheets used; the sides look at the object from -y, +y, -x, +x, above, below.
VIEWS: dict[str, tuple[float, float]] = {
    "iso": (135.0, -25.0),
    "front": (90.0, -10.0),
    "back": (-90.0, -10.0),
    "left": (0.0, -10.0),
    "right": (180.0, -10.0),
    "top": (90.0, -89.0),
    "bottom": (90.0, 89.0),
}
OBJECT_COLOR: Color = (0.75, 0.75, 0.72, 1.0)
HAND_COLOR: Color = (0.35, 0.55, 0.9, 1.0)
MAX_SIZE = 2048  # the offscreen buffer's side (offwidth / offheight below)


class RenderError(DexgysError, RuntimeError):
    """No OpenGL context could be made for offscreen rendering."""


_HINT = (
    "MuJoCo's offscreen renderer needs OSMesa or EGL. On Debian/Ubuntu: `apt-get install libosmesa6` "
    "(then MUJOCO_GL=osmesa) or `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (MUJOCO_GL=egl)."
)


def _scene_spec(meshes: Sequence[trimesh.Trimesh], colors: Sequence[Color]) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.55, 0.55, 0.55]
    spec.visual.global_.offwidth = MAX_SIZE
    spec.visual.global_.offheight = MAX_SIZE
    spec.visual.quality.shadowsize = 0
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [1.0, 1.0, 1.0]
    sky.rgb2 = [0.82, 0.85, 0.9]
    sky.width = 64
    sky.height = 64
    world = spec.worldbody
    light = world.add_light()
    light.pos = [0.3, -0.3, 1.0]
    light.dir = [-0.3, 0.3, -1.0]
    light.diffuse = [0.4, 0.4, 0.4]
    for i, (mesh, color) in enumerate(zip(meshes, colors)):
        if len(mesh.faces) == 0:
            continue
        m = spec.add_mesh()
        m.name = f"m{i}"
        m.uservert = np.asarray(mesh.vertices, dtype=np.float32).ravel()
        m.userface = np.asarray(mesh.faces, dtype=np.int32).ravel()
        g = world.add_geom()
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = m.name
        g.rgba = list(color)
        g.contype = 0
        g.conaffinity = 0
    return spec


def render_meshes(
    meshes: Sequence[trimesh.Trimesh],
    colors: Sequence[Color],
    *,
    width: int = 640,
    height: int = 480,
    azimuth: float = 135.0,
    elevation: float = -25.0,
    distance: float | None = None,
    lookat: Sequence[float] | None = None,
) -> np.ndarray:
    """Render meshes (world frame, metres) with one RGBA colour each; returns an (H, W, 3) uint8 image."""
    if len(meshes) != len(colors):
        raise ValueError(f"got {len(meshes)} meshes but {len(colors)} colours")
    if not meshes:
        raise ValueError("nothing to render: no meshes")
    if not (1 <= int(width) <= MAX_SIZE and 1 <= int(height) <= MAX_SIZE):
        raise RenderError(f"picture size {width} x {height} px: each side must be 1-{MAX_SIZE} px")
    # MuJoCo recentres mesh geoms on their own frame; give each mesh's world placement back through the geom pose.
    spec = _scene_spec(meshes, colors)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    allv = np.concatenate([np.asarray(m.vertices) for m in meshes if len(m.vertices)])
    lo, hi = allv.min(0), allv.max(0)
    centre = 0.5 * (lo + hi) if lookat is None else np.asarray(lookat, dtype=np.float64)
    radius = max(float(np.linalg.norm(hi - lo)) * 0.5, 1e-3)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    cam.distance = distance if distance is not None else 2.6 * radius
    cam.azimuth = azimuth
    cam.elevation = elevation
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # the GL backends raise several unrelated types
        raise RenderError(f"could not create an offscreen OpenGL context ({exc}). {_HINT}") from None
    try:
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()
    finally:
        renderer.close()


def parse_views(text: str) -> list[str]:
    """A comma-separated list of VIEWS names ("all": every one) as a list; RenderError naming an unknown one."""
    names = [v.strip().lower() for v in text.split(",") if v.strip()]
    if names == ["all"]:
        return list(VIEWS)
    bad = [v for v in names if v not in VIEWS]
    if bad or not names:
        raise RenderError(f"unknown view {', '.join(map(repr, bad)) or repr(text)}; choose from "
                          f"{', '.join(VIEWS)} or all (comma-separated)")
    return names


def check_gl() -> None:
    """Raise RenderError now, before any work, when no offscreen OpenGL context can be made."""
    render_meshes([trimesh.creation.box((0.01, 0.01, 0.01))], [OBJECT_COLOR], width=16, height=16)


def grasp_sheet(hand, poses, object_mesh: trimesh.Trimesh | None, views: Sequence[str] = ("iso",),
                size: int = 320) -> np.ndarray:
    """A picture sheet of grasps: one row per grasp, one column per view (object grey, hand blue)."""
    if not 16 <= size <= MAX_SIZE:
        raise RenderError(f"picture size must be 16-{MAX_SIZE} px, got {size}")
    views = list(views)
    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        raise RenderError(f"unknown view(s) {unknown}; choose from {', '.join(VIEWS)}")
    images = []
    for pose in poses:
        meshes = hand_meshes(hand, pose[None].cpu() if hasattr(pose, "cpu") else np.asarray(pose)[None])
        colors = [HAND_COLOR] * len(meshes)
        if object_mesh is not None:
            meshes, colors = [object_mesh, *meshes], [OBJECT_COLOR, *colors]
        for v in views:
            az, el = VIEWS[v]
            images.append(render_meshes(meshes, colors, width=size, height=size, azimuth=az, elevation=el))
    return tile(images, len(views) if len(views) > 1 else min(4, len(images)))


def encode_png(image: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes (to write later, with the other outputs)."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def hand_meshes(hand, pose) -> list[trimesh.Trimesh]:
    """The posed surface meshes of a hand (first pose of the batch), one per link, world frame."""
    import torch

    pose = torch.as_tensor(pose, dtype=torch.float64).reshape(-1, 6 + hand.dof)[:1]
    pos, rot = hand.forward_kinematics(pose.to(hand.device))
    out = []
    for link, mesh in hand.surface_meshes.items():
        tf = np.eye(4)
        tf[:3, :3] = rot[0, link].detach().cpu().numpy()
        tf[:3, 3] = pos[0, link].detach().cpu().numpy()
        out.append(mesh.copy().apply_transform(tf))
    return out


def view_from(normal: Sequence[float], turn: float = 25.0) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of a camera that looks at the side `normal` points to."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    fwd = -n
    az = float(np.degrees(np.arctan2(fwd[1], fwd[0])))
    el = float(np.degrees(np.arcsin(np.clip(fwd[2], -1.0, 1.0))))
    return az + turn, el - 15.0


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 image to PNG atomically."""
    return write_bytes_atomic(path, encode_png(image))


def tile(images: Sequence[np.ndarray], columns: int) -> np.ndarray:
    """Arrange equally sized images in a grid, row by row (white fill)."""
    h, w, _ = images[0].shape
    rows = -(-len(images) // columns)
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    for i, im in enumerate(images):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = im
    return sheet
