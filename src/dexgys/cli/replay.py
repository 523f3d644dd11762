"""``dexgys replay``: watch one grasp's simulated test, rendered offscreen to a GIF or an MP4."""

from __future__ import annotations

from pathlib import Path

import click

from dexgys.cli.checks import PIXELS, InputError, check_hand, check_output_file, check_shape_folder
from dexgys.cli.grasp_inputs import load_grasp_object, read_grasps
from dexgys.cli.options import (
    HUMAN_HAND,
    decomposition_option,
    hand_option,
    protocol_option,
    repair_option,
    shape_folder_option,
    sim_config_option,
)
from dexgys.hands import load_hand
from dexgys.sim.config import load_sim_config
from dexgys.sim.protocols import protocol_decomposition
from dexgys.viz.render import RenderError, check_gl
from dexgys.viz.replay import record_test, render_frames, verdict_text, write_video


@click.command("replay")
@click.argument("grasps", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--index", type=click.IntRange(0), required=True, help="The record to replay (0-based).")
@shape_folder_option
@protocol_option("The test to replay (as evaluate-grasps).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The video: .gif or .mp4.")
@hand_option
@sim_config_option()
@decomposition_option("Object collision shape [default: the protocol's in the config].")
@repair_option("What loading may do to the object's mesh (as evaluate-grasps).")
@click.option(
    "--frames",
    type=click.IntRange(2, 2000),
    default=150,
    show_default=True,
    help="About this many frames, spread over the whole test (each phase's ends always kept).",
)
@click.option("--fps", type=click.IntRange(1, 60), default=15, show_default=True, help="Frames per second.")
@click.option("--width", type=PIXELS, default=480, show_default=True, help="Picture width (px).")
@click.option("--height", type=PIXELS, default=360, show_default=True, help="Picture height (px).")
def replay(
    grasps: Path,
    index: int,
    objects_dir: Path,
    protocol: str,
    out: Path,
    hand: str,
    config_path: Path | None,
    decomposition: str | None,
    repair: str,
    frames: int,
    fps: int,
    width: int,
    height: int,
) -> None:
    """Render the simulated test of record INDEX of GRASPS (closing, squeeze, each push or gravity direction)
    with the phase, each direction's outcome and the verdict written over the pictures."""
    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    check_hand(hand)
    if hand == HUMAN_HAND:
        raise InputError("--hand human: the simulated tests are of robot hands")
    check_output_file(out, "--out", [("grasps file", grasps), ("config", config_path)], suffixes=(".gif", ".mp4"))
    cfg = load_sim_config(config_path)
    model = load_hand(hand)
    ((i, rec),) = read_grasps(grasps, model.dof, hand, index)[0]
    check_shape_folder(objects_dir)
    asset = load_grasp_object(objects_dir, rec.obj_id, repair)
    shape = protocol_decomposition(protocol, cfg, decomposition)
    try:
        check_gl()
    except RenderError as exc:
        raise InputError(str(exc)) from None

    # ---- the work -------------------------------------------------------------------------------------------
    if shape == "coacd":
        asset.convex_parts()  # cached for the next run; a minute or so for a new object
    recording = record_test(protocol, model, asset, rec.dex_grasp, cfg, shape)
    pictures = render_frames(recording, frames, width, height)
    size = write_video(out, pictures, fps)
    click.echo(f"{verdict_text(recording.result, protocol)}")
    click.echo(
        f"wrote {out} ({len(pictures)} frames, {len(pictures) / fps:.1f} s, {size / 1e6:.2f} MB; phases: "
        f"{', '.join(recording.phases())})"
    )
