"""Replays of the simulated test: phases recorded from each protocol, frames with the verdict, GIF and MP4."""

from __future__ import annotations

import io

import av
import numpy as np
import pytest
from PIL import Image
from tests.sim.conftest import load_references

from dexgys.hands import load_hand
from dexgys.sim.config import load_sim_config
from dexgys.viz.replay import Frame, direction_name, encode_video, pick_frames, record_test, render_frames, verdict_text


def _pose(kind: str) -> np.ndarray:
    rec = next(r for r in load_references("shadow") if r["obj_id"] == "R_cylinder" and r["kind"] == kind)
    return np.asarray(rec["dex_grasp"], dtype=float)


def test_direction_names() -> None:
    assert direction_name(np.array([0, 0, -9.8])) == "-z" and direction_name(np.array([1.0, 0, 0])) == "+x"
    assert direction_name(np.array([1.0, 1.0, 0])) == "(0.71, 0.71, 0.00)"


def test_pick_frames_keeps_phase_ends() -> None:
    frames = [Frame("a" if k < 50 else "b", k * 0.01, np.zeros(1)) for k in range(100)]
    picked = pick_frames(frames, 10)
    times = [f.time for f in picked]
    assert 0.0 in times and pytest.approx(0.49) in times and pytest.approx(0.5) in times and 0.99 in times
    assert len(picked) <= 14


@pytest.mark.parametrize(
    "protocol, phases",
    [
        (
            "dgb-fc",
            ["pregrasp -> grasp", "grasp -> squeeze", "push -x", "push +x", "push -y", "push +y", "push -z", "push +z"],
        ),
        (
            "dexgys-gravity6",
            ["pregrasp -> grasp", "gravity +x", "gravity -x", "gravity +y", "gravity -y", "gravity +z", "gravity -z"],
        ),
    ],
)
def test_record_and_render_a_success(protocol: str, phases: list[str], ref_objects) -> None:
    hand, cfg = load_hand("shadow"), load_sim_config()
    rec = record_test(protocol, hand, ref_objects["R_cylinder"], _pose("wrap"), cfg, "hull")
    assert rec.result.success and rec.phases() == phases
    # The recording does not change the test: the verdict is the plain simulator's.
    from dexgys.sim.protocols import make_simulator

    plain = make_simulator(protocol, hand, ref_objects["R_cylinder"], cfg, "hull").run(_pose("wrap"))
    assert plain.success == rec.result.success and plain.direction_success == rec.result.direction_success
    frames = render_frames(rec, count=12, width=160, height=120)
    assert 12 <= len(frames) <= 12 + 2 * len(phases) and frames[0].shape == (120, 160, 3)
    band = frames[-1][-3:, :, :].reshape(-1, 3).mean(0)
    assert band[1] > band[0] + 30  # the verdict band is green


def test_failed_grasp_has_a_red_band_and_reason(ref_objects) -> None:
    hand, cfg = load_hand("shadow"), load_sim_config()
    rec = record_test("dgb-fc", hand, ref_objects["R_cylinder"], _pose("far"), cfg, "hull")
    assert not rec.result.success
    assert verdict_text(rec.result, "dgb-fc").startswith("dgb-fc: FAILED no_contact")
    frames = render_frames(rec, count=4, width=160, height=120)
    band = frames[-1][-3:, :, :].reshape(-1, 3).mean(0)
    assert band[0] > band[1] + 30  # red


def test_gif_and_mp4() -> None:
    frames = [np.full((60, 81, 3), 40 * k, dtype=np.uint8) for k in range(5)]
    gif = Image.open(io.BytesIO(encode_video(frames, ".gif", fps=10)))
    assert gif.n_frames == 5 and gif.size == (81, 60)
    with av.open(io.BytesIO(encode_video(frames, ".mp4", fps=10))) as c:
        decoded = list(c.decode(video=0))
    assert len(decoded) == 5 and (decoded[0].width, decoded[0].height) == (80, 60)  # H.264 wants even sides
