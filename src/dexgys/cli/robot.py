"""``dexgys export-trajectory``: grasps as timed trajectories a robot executes, by the robot's own names."""

from __future__ import annotations

from pathlib import Path

import click

from dexgys.atomic import write_json_atomic
from dexgys.cli.checks import FiniteRange, InputError, check_hand, check_output_file
from dexgys.cli.errors import SomeInputsInvalid
from dexgys.cli.grasp_inputs import read_grasps
from dexgys.cli.options import HUMAN_HAND, hand_option, sim_config_option
from dexgys.hands import load_hand
from dexgys.robot.naming import TrajectoryError, robot_map
from dexgys.robot.trajectory import TrajectoryConfig, build_trajectory, parse_object_pose, trajectory_document
from dexgys.sim.config import load_sim_config

_SECONDS = FiniteRange(min=1e-3, max=600.0)


@click.command("export-trajectory")
@click.argument("grasps", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@hand_option
@click.option(
    "--object-pose",
    "object_pose",
    required=True,
    help="Where the object is in the robot's world frame: x,y,z (m), x,y,z,qw,qx,qy,qz, or a JSON file "
    '{"position": [...], "quaternion_wxyz": [...]} or {"matrix": 4x4}.',
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Trajectory JSON [default: GRASPS with suffix .traj.json].",
)
@click.option("--index", type=click.IntRange(0), default=None, help="Export only this record (0-based).")
@sim_config_option("Simulation config TOML (actuation, dgb-fc's scales) [default: the packaged one].")
@click.option(
    "--approach-distance",
    type=FiniteRange(min=0.0, max=1.0),
    default=0.10,
    show_default=True,
    help="How far (m) behind the grasp's wrist, against the palm's facing, the open hand starts.",
)
@click.option("--approach-time", type=_SECONDS, default=2.0, show_default=True, help="s to come in, open.")
@click.option(
    "--preshape-time", type=_SECONDS, default=1.0, show_default=True, help="s to shape the fingers to the pregrasp."
)
@click.option("--close-time", type=_SECONDS, default=1.0, show_default=True, help="s from pregrasp to grasp.")
@click.option("--squeeze-time", type=_SECONDS, default=0.5, show_default=True, help="s from grasp to squeeze.")
def export_trajectory(
    grasps: Path,
    hand: str,
    object_pose: str,
    out: Path | None,
    index: int | None,
    config_path: Path | None,
    approach_distance: float,
    approach_time: float,
    preshape_time: float,
    close_time: float,
    squeeze_time: float,
) -> None:
    """Write, per grasp of GRASPS, a timed trajectory of the wrist (robot world frame) and the hand's actuators.

    Waypoints: approach (open hand, backed off), reach, pregrasp, grasp, squeeze (dgb-fc's rule, the
    evaluation's default test); joints and actuator commands by the robot's names, clipped to the robot's limits
    (each clip reported). docs/robot.md maps the file onto a ROS JointTrajectory. Exit 3 when some records were
    unusable (listed under "skipped"), 2 before any work when none is.
    """
    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    check_hand(hand)
    if hand == HUMAN_HAND:
        raise InputError("--hand human: a human hand is not a robot; export a robot hand's grasps")
    out = out or grasps.with_suffix(".traj.json")
    pose_file = Path(object_pose) if Path(object_pose).suffix.lower() == ".json" else None
    check_output_file(out, "--out", [("grasps file", grasps), ("object pose file", pose_file)], suffixes=(".json",))
    cfg = load_sim_config(config_path)
    try:
        world = parse_object_pose(object_pose)
    except TrajectoryError as exc:
        raise InputError(str(exc)) from None
    model = load_hand(hand)
    robot_map(model)  # a hand without a [robot] table is refused here
    tcfg = TrajectoryConfig.from_sim_config(
        cfg,
        approach_distance=approach_distance,
        approach_time=approach_time,
        preshape_time=preshape_time,
        close_time=close_time,
        squeeze_time=squeeze_time,
    )
    good, bad = read_grasps(grasps, model.dof, hand, index)

    # ---- the work -------------------------------------------------------------------------------------------
    act = cfg.actuation_for(hand)
    trajs = [
        build_trajectory(
            model,
            rec.dex_grasp,
            world,
            tcfg,
            act,
            index=i,
            meta={"obj_id": rec.obj_id, "guidance": getattr(rec, "guidance", "") or ""},
        )
        for i, rec in good
    ]
    doc = trajectory_document(
        model, trajs, world, tcfg, source=str(grasps), skipped=[{"index": i, "reason": why} for i, why in bad]
    )
    write_json_atomic(out, doc, indent=1)
    clips = sum(len(t.clipped) for t in trajs)
    click.echo(
        f"wrote {len(trajs)} {'trajectory' if len(trajs) == 1 else 'trajectories'} of hand {hand} "
        f"({len(doc['robot']['actuator_names'])} actuators, {trajs[0].duration:.2f} s each) to {out}"
        + (f"; {clips} joint command(s) clipped to the robot's limits (listed under 'clipped')" if clips else "")
    )
    if bad:
        raise SomeInputsInvalid(len(bad), len(good) + len(bad), "records", [why for _, why in bad])
