"""Watch a grasp's simulated test: every protocol's run recorded step by step, rendered offscreen, verdict on top.

`record_test` runs the protocol's own simulator (`dexgys.sim.protocols.make_simulator`) unchanged while
`mujoco.mj_step` is wrapped for the run: each step's state is kept with the phase it belongs to (closing from
the pregrasp to the grasp, the squeeze, each push or gravity direction; pushes and gravity are read off the
model itself, the closing phases off the simulator's own phase methods). `render_frames` draws a chosen number
of those states with MuJoCo's renderer from one camera on the object, and writes the phase, the direction's
outcome and the verdict over each; `write_video` writes a GIF (Pillow) or an MP4 (PyAV, H.264).
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from dexgys.atomic import write_bytes_atomic
from dexgys.errors import DexgysError
from dexgys.sim.protocols import make_simulator
from dexgys.viz.palette import HAND_COLOR, REPLAY_OBJECT_COLOR
from dexgys.viz.render import open_renderer

OBJECT_BODIES = ("object", "dexgys_object", "dgn_object")  # the object body of the dgb, dexgys and dgn scenes
# Each protocol's phase methods: a call of `method` starts the phase named, in order of the calls.
PHASE_METHODS: dict[str, tuple[str, tuple[str, ...]]] = {
    "dgb-fc": ("interpolate", ("pregrasp -> grasp", "grasp -> squeeze")),
    "dexgys-fc": ("approach", ("pregrasp -> grasp",)),
    "dexgys-gravity6": ("approach", ("pregrasp -> grasp",)),
    "dgn-gravity6": ("run_direction", ("contracted grasp",)),
}
SQUEEZE_METHOD = {"dexgys-fc": "squeeze"}
GRAVITY_TESTS = ("dgn-gravity6", "dexgys-gravity6")  # protocols whose directions are gravity's (dgb-fc's scene
# turns gravity off by a flag and keeps MuJoCo's default vector: no phase of its test)


class ReplayError(DexgysError, RuntimeError):
    """The test could not be recorded or its video written."""


@dataclass
class Frame:
    """One recorded simulation state and the phase it belongs to."""

    phase: str
    time: float
    qpos: np.ndarray


@dataclass
class Recording:
    """A protocol's run of one grasp: its model, its states step by step, and its result."""

    protocol: str
    model: mujoco.MjModel | None = None
    frames: list[Frame] = field(default_factory=list)
    result: Any = None

    def phases(self) -> list[str]:
        """The phases in the order they were run (a phase run twice, e.g. replayed, is listed each time)."""
        out: list[str] = []
        for f in self.frames:
            if not out or out[-1] != f.phase:
                out.append(f.phase)
        return out


def direction_name(vec: np.ndarray) -> str:
    """'+x', '-z', ... of an axis direction (the largest component), or the rounded vector otherwise."""
    v = np.asarray(vec, dtype=float)
    k = int(np.argmax(np.abs(v)))
    if np.allclose(np.delete(v, k), 0.0, atol=1e-9 * max(1.0, abs(v[k]))):
        return ("+" if v[k] > 0 else "-") + "xyz"[k]
    return "(" + ", ".join(f"{x / np.linalg.norm(v):.2f}" for x in v) + ")"


@contextlib.contextmanager
def _recording_steps(rec: Recording, phase: list[str]) -> Iterator[None]:
    """Wrap mujoco.mj_step for the run: keep each step's state, labelled by push, gravity or `phase[0]`."""
    gravity_test = rec.protocol in GRAVITY_TESTS
    original = mujoco.mj_step

    def step(m: mujoco.MjModel, d: mujoco.MjData, *args: Any) -> None:
        original(m, d, *args)
        if rec.model is None:
            rec.model = m
        pushed = np.nonzero(np.abs(d.xfrc_applied[:, :3]).sum(1) > 0)[0]
        if len(pushed):
            label = f"push {direction_name(d.xfrc_applied[pushed[0], :3])}"
        elif (
            gravity_test
            and np.linalg.norm(m.opt.gravity) > 0
            and not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
        ):
            label = f"gravity {direction_name(m.opt.gravity)}"
        else:
            label = phase[0]
        rec.frames.append(Frame(label, float(d.time), d.qpos.copy()))

    mujoco.mj_step = step
    try:
        yield
    finally:
        mujoco.mj_step = original


def _label_calls(target: Any, method: str, labels: tuple[str, ...], phase: list[str]) -> None:
    """Make each call of target.method set phase[0] to the next of `labels` (the last one repeats)."""
    orig = getattr(target, method)
    calls = [0]

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        phase[0] = labels[min(calls[0], len(labels) - 1)]
        calls[0] += 1
        return orig(*args, **kwargs)

    setattr(target, method, wrapped)


def record_test(
    protocol: str, hand: Any, obj: Any, pose: np.ndarray, cfg: Any, decomposition: str | None = None
) -> Recording:
    """Run `protocol`'s test of one pose [6 + J] and record it step by step (the simulator is not changed)."""
    sim = make_simulator(protocol, hand, obj, cfg, decomposition)
    rec = Recording(protocol)
    phase = ["pregrasp"]
    target = getattr(sim, "sim", sim)  # dexgys-* wrap a GraspSimulator
    method, labels = PHASE_METHODS[protocol]
    _label_calls(target, method, labels, phase)
    if protocol in SQUEEZE_METHOD:
        _label_calls(target, SQUEEZE_METHOD[protocol], ("squeeze",), phase)
    with _recording_steps(rec, phase):
        rec.result = sim.run(np.asarray(pose, dtype=float))
    if rec.model is None:  # decided before any step (a penetrating pregrasp): show the pose as it was set
        rec.model = getattr(target, "model", None)
        data = getattr(target, "data", None)
        if rec.model is not None and data is not None:
            rec.frames.append(Frame("refused before any step", float(data.time), data.qpos.copy()))
    return rec


def pick_frames(frames: list[Frame], count: int) -> list[Frame]:
    """About `count` frames spread evenly over the run, always keeping each phase's first and last."""
    if len(frames) <= count:
        return list(frames)
    keep = set(np.linspace(0, len(frames) - 1, count).round().astype(int).tolist())
    for k in range(len(frames)):
        if (
            k == 0
            or k == len(frames) - 1
            or frames[k].phase != frames[k - 1].phase
            or frames[k].phase != frames[min(k + 1, len(frames) - 1)].phase
        ):
            keep.add(k)
    return [frames[k] for k in sorted(keep)]


def _outcome(result: Any, phase: str) -> str:
    """'held (1.2 cm, 3.0 deg)' / 'failed (...)' of a push or gravity phase, '' otherwise."""
    name = phase.split(" ", 1)[-1] if phase.startswith(("push ", "gravity ")) else None
    if name is None or result is None:
        return ""
    ok = (getattr(result, "direction_success", {}) or {}).get(name)
    if ok is None:
        return ""
    t = (getattr(result, "translation", {}) or {}).get(name)
    r = (getattr(result, "rotation", {}) or {}).get(name)
    size = f" ({100 * t:.1f} cm, {r:.1f} deg)" if t is not None and r is not None else ""
    return ("held" if ok else "lost") + size


def verdict_text(result: Any, protocol: str) -> str:
    """The verdict line: 'dgb-fc: SUCCESS' or 'dgb-fc: FAILED slip: ...'."""
    if result is None:
        return f"{protocol}: no result"
    if result.success:
        return f"{protocol}: SUCCESS"
    detail = f": {result.detail}" if getattr(result, "detail", "") else ""
    return f"{protocol}: FAILED {result.failure_reason}{detail}"


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu Sans when installed (Debian's fonts-dejavu-core), else Pillow's own font, at `size` px."""
    for path in ("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "DejaVuSans.ttf"):
        with contextlib.suppress(OSError):
            return ImageFont.truetype(path, size)
    return ImageFont.load_default(size)


def _wrap(
    draw: ImageDraw.ImageDraw, text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, width: int
) -> list[str]:
    """Words of `text` in lines no wider than `width` px."""
    lines: list[str] = []
    for word in text.split():
        if lines and draw.textlength(lines[-1] + " " + word, font=font) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines or [""]


def overlay(image: np.ndarray, top: str, bottom: str, ok: bool | None) -> np.ndarray:
    """The frame with `top` (phase) on a band above and `bottom` (verdict) on a green/red band below."""
    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img, "RGBA")
    w, h = img.size
    size = max(10, h // 28)
    font = _font(size)
    draw.rectangle([0, 0, w, size + 10], fill=(0, 0, 0, 150))
    draw.text((6, 4), top, fill=(255, 255, 255, 255), font=font)
    lines = _wrap(draw, bottom, font, w - 12)[:3]
    band = len(lines) * (size + 4) + 8
    colour = (20, 130, 50, 200) if ok else (170, 30, 30, 200) if ok is not None else (60, 60, 60, 200)
    draw.rectangle([0, h - band, w, h], fill=colour)
    for k, line in enumerate(lines):
        draw.text((6, h - band + 4 + k * (size + 4)), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(img)


def render_frames(
    rec: Recording,
    count: int = 120,
    width: int = 480,
    height: int = 360,
    azimuth: float | None = None,
    elevation: float = -25.0,
) -> list[np.ndarray]:
    """`count` frames of the recording (hand blue, object orange), phase and verdict written over each.

    The camera looks at the object from the side the hand is on at the start, turned 30 degrees (`azimuth`,
    degrees, overrides), from `elevation` degrees (negative: from above).
    """
    m = rec.model
    if m is None or not rec.frames:
        raise ReplayError("nothing was recorded: the test ran no step and set no pose")
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    m.vis.headlight.ambient[:] = 0.4
    m.vis.headlight.diffuse[:] = 0.6
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(m.nbody)]
    obj = next((b for b, n in enumerate(names) if n in OBJECT_BODIES), None)
    if obj is None:
        raise ReplayError(f"the {rec.protocol} scene has no object body (looked for {OBJECT_BODIES})")
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0:
            continue
        m.geom_rgba[g] = REPLAY_OBJECT_COLOR if b == obj else HAND_COLOR
    d = mujoco.MjData(m)
    d.qpos[:] = rec.frames[0].qpos
    mujoco.mj_forward(m, d)
    radius = max(float(m.geom_rbound[m.geom_bodyid == obj].max()), 0.02)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = d.xpos[obj]
    cam.distance = 3.5 * radius
    if azimuth is None:
        hand = [b for b in range(1, m.nbody) if b != obj and m.body_mocapid[b] < 0]
        side = d.xpos[hand].mean(0) - d.xpos[obj] if hand else np.array([1.0, 0.0, 0.0])
        azimuth = float(np.degrees(np.arctan2(-side[1], -side[0]))) + 30.0 if np.linalg.norm(side[:2]) > 1e-6 else 135.0
    cam.azimuth, cam.elevation = azimuth, elevation
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1
    renderer = open_renderer(m, height, width)
    verdict = verdict_text(rec.result, rec.protocol)
    ok = bool(rec.result.success) if rec.result is not None else None
    out = []
    picked = pick_frames(rec.frames, count)
    if len(picked) == 1:  # decided before any step: the one pose, held for a while
        picked = picked * min(count, 30)
    try:
        for f in picked:
            d.qpos[:] = f.qpos
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera=cam, scene_option=opt)
            outcome = _outcome(rec.result, f.phase)
            top = f"{f.phase}" + (f": {outcome}" if outcome else "") + f"   t = {f.time:.2f} s"
            out.append(overlay(renderer.render().copy(), top, verdict, ok))
    finally:
        renderer.close()
    return out


def encode_video(frames: list[np.ndarray], suffix: str, fps: float = 20.0) -> bytes:
    """The frames as a GIF (Pillow, looping) or an MP4 (H.264 through PyAV); bytes to write atomically."""
    if not frames:
        raise ReplayError("no frames to write")
    buf = io.BytesIO()
    if suffix == ".gif":
        imgs = [
            Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            for f in frames
        ]
        imgs[0].save(
            buf, format="GIF", save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0, optimize=False
        )
        return buf.getvalue()
    if suffix == ".mp4":
        import av  # local: about a second to import, and only an MP4 needs it

        h, w = frames[0].shape[:2]
        with av.open(buf, mode="w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=int(round(fps)))
            stream.width, stream.height = w - w % 2, h - h % 2
            stream.pix_fmt = "yuv420p"
            for f in frames:
                frame = av.VideoFrame.from_ndarray(
                    np.ascontiguousarray(f[: stream.height, : stream.width]), format="rgb24"
                )
                for packet in stream.encode(frame):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)
        return buf.getvalue()
    raise ReplayError(f"unknown video type {suffix!r}; write .gif or .mp4")


def write_video(path: Path, frames: list[np.ndarray], fps: float = 20.0) -> int:
    """Write the frames to `path` (.gif or .mp4) atomically; returns the bytes written."""
    data = encode_video(frames, path.suffix.lower(), fps)
    write_bytes_atomic(path, data)
    return len(data)
