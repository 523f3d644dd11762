"""Offscreen pictures of hands, objects and grasps with MuJoCo's renderer.

`grasp_scene` is what a picture shows (an object whole or part by part, a posed hand, their colours from
`dexgys.viz.palette`); `render_meshes` draws such a scene from one camera. The pictures made of them: grasp sheets
(`grasp_sheet`, `dexgys generate --render`), a hand alone (`hand_picture`, `dexgys hands show / gallery`), objects
by part (`object_sheet`, `dexgys objects show`) and human-beside-robot retargeting sheets (`retarget_sheet`).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import trimesh
from PIL import Image

from dexgys.atomic import write_bytes_atomic
from dexgys.errors import DexgysError
from dexgys.viz.palette import (
    HAND_COLOR,
    LONE_HAND_COLOR,
    OBJECT_COLOR,
    PART_COLORS,
    SKIN_COLOR,
    SKIN_PART_COLORS,
    Color,
    part_color,
)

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
    renderer = open_renderer(model, height, width)
    try:
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()
    finally:
        renderer.close()


def open_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """MuJoCo's offscreen renderer of `model`; RenderError with an install hint when no GL context can be made."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # the GL backends raise several unrelated types
        raise RenderError(f"could not create an offscreen OpenGL context ({exc}). {_HINT}") from None


def parse_views(text: str) -> list[str]:
    """A comma-separated list of VIEWS names ("all": every one) as a list; RenderError naming an unknown one."""
    names = [v.strip().lower() for v in text.split(",") if v.strip()]
    if names == ["all"]:
        return list(VIEWS)
    bad = [v for v in names if v not in VIEWS]
    if bad or not names:
        raise RenderError(
            f"unknown view {', '.join(map(repr, bad)) or repr(text)}; choose from "
            f"{', '.join(VIEWS)} or all (comma-separated)"
        )
    return names


def check_gl() -> None:
    """Raise RenderError now, before any work, when no offscreen OpenGL context can be made."""
    render_meshes([trimesh.creation.box((0.01, 0.01, 0.01))], [OBJECT_COLOR], width=16, height=16)


def posed_hand_meshes(hand: Any, pose: Any) -> dict[int, trimesh.Trimesh]:
    """Link index -> that link's surface mesh posed by the first pose of `pose` ([6 + J] or [B, 6 + J]), world frame."""
    import torch  # local: torch takes seconds to import, and `check_gl` / `parse_views` run before any work

    pose = torch.as_tensor(pose, dtype=torch.float64).reshape(-1, 6 + hand.dof)[:1]
    pos, rot = hand.forward_kinematics(pose.to(hand.device))
    out = {}
    for link, mesh in hand.surface_meshes.items():
        tf = np.eye(4)
        tf[:3, :3] = rot[0, link].detach().cpu().numpy()
        tf[:3, 3] = pos[0, link].detach().cpu().numpy()
        out[link] = mesh.copy().apply_transform(tf)
    return out


def hand_meshes(hand: Any, pose: Any) -> list[trimesh.Trimesh]:
    """The posed surface meshes of a hand (first pose of the batch), one per link, world frame."""
    return list(posed_hand_meshes(hand, pose).values())


def grasp_scene(
    hand: Any = None,
    pose: Any = None,
    obj: Any = None,
    *,
    hand_color: Color = HAND_COLOR,
    object_color: Color = OBJECT_COLOR,
    part_colors: Sequence[Color] | None = None,
) -> tuple[list[trimesh.Trimesh], list[Color]]:
    """The meshes and colours of a grasp picture, for `render_meshes`: the object first, then the posed hand.

    `obj` is a mesh or an ObjectAsset (drawn whole in `object_color`), or, with `part_colors`, an ObjectAsset
    drawn part by part (colours cycled); either may be left out (None) for a picture of the other alone.
    """
    meshes: list[trimesh.Trimesh] = []
    colors: list[Color] = []
    if obj is not None and part_colors is not None:
        for i in range(len(obj.part_names)):
            meshes.append(obj.part_mesh(i))
            colors.append(part_color(i, part_colors))
    elif obj is not None:
        meshes.append(obj if isinstance(obj, trimesh.Trimesh) else obj.mesh)
        colors.append(object_color)
    if hand is not None:
        posed = hand_meshes(hand, pose)
        meshes += posed
        colors += [hand_color] * len(posed)
    return meshes, colors


def grasp_sheet(
    hand: Any, poses: Any, object_mesh: trimesh.Trimesh | None, views: Sequence[str] = ("iso",), size: int = 320
) -> np.ndarray:
    """A picture sheet of grasps: one row per grasp, one column per view (object grey, hand blue)."""
    if not 16 <= size <= MAX_SIZE:
        raise RenderError(f"picture size must be 16-{MAX_SIZE} px, got {size}")
    views = list(views)
    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        raise RenderError(f"unknown view(s) {unknown}; choose from {', '.join(VIEWS)}")
    images = []
    for pose in poses:
        meshes, colors = grasp_scene(
            hand, pose[None].cpu() if hasattr(pose, "cpu") else np.asarray(pose)[None], object_mesh
        )
        for v in views:
            az, el = VIEWS[v]
            images.append(render_meshes(meshes, colors, width=size, height=size, azimuth=az, elevation=el))
    return tile(images, len(views) if len(views) > 1 else min(4, len(images)))


def hand_picture(hand: Any, pose: Any, width: int = 640, height: int = 640) -> np.ndarray:
    """A hand alone (first pose of `pose`), pale, seen from the side its palm faces: (H, W, 3) uint8."""
    meshes, colors = grasp_scene(hand, pose, hand_color=LONE_HAND_COLOR)
    az, el = view_from(hand.config.palm_normal)
    return render_meshes(meshes, colors, width=width, height=height, azimuth=az, elevation=el)


def object_picture(asset: Any, width: int = 640, height: int = 480) -> np.ndarray:
    """An ObjectAsset coloured part by part (`PART_COLORS`, in the order of its `part_names`): (H, W, 3) uint8."""
    meshes, colors = grasp_scene(obj=asset, part_colors=PART_COLORS)
    return render_meshes(meshes, colors, width=width, height=height)


def object_sheet(assets: Sequence[Any], width: int = 640, height: int = 480) -> np.ndarray:
    """`object_picture` of each asset, tiled in a square-ish grid (ceil(sqrt(n)) columns)."""
    return tile([object_picture(a, width, height) for a in assets], int(np.ceil(np.sqrt(len(assets)))))


def retarget_picture(obj: Any, hand: Any, pose: Any, width: int = 320, height: int = 320) -> np.ndarray:
    """One grasp [6 + J]: object parts in colour, the hand in skin tone, seen from beside its palm."""
    import torch  # local: as in `posed_hand_meshes`

    from dexgys.geometry import axis_angle_to_matrix  # local: imports torch

    meshes, colors = grasp_scene(hand, pose.reshape(1, -1), obj, hand_color=SKIN_COLOR, part_colors=SKIN_PART_COLORS)
    normal = (
        axis_angle_to_matrix(pose.reshape(1, -1)[:, 3:6].double())[0]
        @ torch.tensor(hand.config.palm_normal, dtype=torch.float64)
    ).numpy()
    az, el = view_from(normal, turn=70.0)  # from beside the palm, so the object does not hide the fingers
    return render_meshes(meshes, colors, width=width, height=height, azimuth=az, elevation=el)


def retarget_sheet(
    objects: Sequence[Any],
    human: Any,
    human_poses: Any,
    robots: Sequence[Any],
    robot_poses: Sequence[Any],
    size: int = 320,
) -> np.ndarray:
    """Rows of [human, robot 1, robot 2, ...] `retarget_picture`s, one row per grasp (object i, pose i)."""
    ims = []
    for i, obj in enumerate(objects):
        ims.append(retarget_picture(obj, human, human_poses[i], size, size))
        for hand, poses in zip(robots, robot_poses):
            ims.append(retarget_picture(obj, hand, poses[i], size, size))
    return tile(ims, 1 + len(robots))


def encode_png(image: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes (to write later, with the other outputs)."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def view_from(normal: Sequence[float] | np.ndarray, turn: float = 25.0) -> tuple[float, float]:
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
