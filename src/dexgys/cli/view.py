"""``dexgys view``: look at grasps in 3-D in a web browser (live, or one offline page with --html)."""

from __future__ import annotations

import socket
import threading
from pathlib import Path

import click

from dexgys.cli.checks import InputError, check_hand, check_output_file, check_shape_folder
from dexgys.cli.grasp_inputs import load_grasp_object, read_evaluation, read_grasps
from dexgys.cli.options import hand_option, repair_option, shape_folder_option
from dexgys.hands import load_hand
from dexgys.viz.viewer import grasp_views, serve, write_html

MAX_GRASPS = 200  # one page (or viewer) holds at most this many grasps: each is a hand mesh in the page


@click.command("view")
@click.argument("grasps", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@shape_folder_option
@hand_option
@click.option(
    "--eval",
    "eval_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Results of `dexgys evaluate-grasps GRASPS` (verdict, failure reason, touching links).",
)
@click.option("--index", type=click.IntRange(0), default=None, help="Show only this record (0-based).")
@click.option(
    "--object-id", default=None, help="Show the grasps of this object [default: the object of the first usable record]."
)
@click.option(
    "--max-grasps",
    type=click.IntRange(1, MAX_GRASPS),
    default=50,
    show_default=True,
    help="At most this many grasps (the first ones of the object).",
)
@click.option(
    "--html",
    "html_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write one self-contained page (opens offline) instead of serving.",
)
@click.option("--host", default="127.0.0.1", show_default=True, help="Address the live viewer listens on.")
@click.option("--port", type=click.IntRange(1, 65535), default=8080, show_default=True, help="Port of the live viewer.")
@repair_option("What loading may do to the object's mesh (as evaluate-grasps).")
def view(
    grasps: Path,
    objects_dir: Path,
    hand: str,
    eval_path: Path | None,
    index: int | None,
    object_id: str | None,
    max_grasps: int,
    html_out: Path | None,
    host: str,
    port: int,
    repair: str,
) -> None:
    """Show the grasps of GRASPS on their object: parts coloured, the hand, contacts, sentence and verdict.

    Without --html a viewer is served at http://HOST:PORT (a slider and buttons step through the grasps; Ctrl-C
    stops it). With --html OUT one page is written that opens offline; its timeline steps through the grasps.
    """
    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    check_hand(hand)
    if html_out is not None:
        check_output_file(
            html_out, "--html", [("grasps file", grasps), ("evaluation file", eval_path)], suffixes=(".html", ".htm")
        )
    model = load_hand(hand)
    good, bad = read_grasps(grasps, model.dof, hand, index)
    evals = read_evaluation(eval_path, grasps) if eval_path is not None else None
    check_shape_folder(objects_dir)
    wanted = object_id or good[0][1].obj_id
    mine = [(i, r) for i, r in good if r.obj_id == wanted]
    if not mine:
        ids = sorted({r.obj_id for _, r in good})
        raise InputError(
            f"--object-id {wanted}: no usable record of {grasps} is a grasp of it; its objects: "
            f"{', '.join(ids[:10])}" + (" ..." if len(ids) > 10 else "")
        )
    for i, r in mine:
        row = (evals or {}).get(i)
        if row is not None and row.get("obj_id") not in (None, r.obj_id):
            raise InputError(
                f"--eval {eval_path}: row {i} is of object {row.get('obj_id')!r}, record {i} of {grasps} "
                f"of {r.obj_id!r}: not the evaluation of this grasps file"
            )
    others = len(good) - len(mine)
    mine = mine[:max_grasps]
    asset = load_grasp_object(objects_dir, wanted, repair)
    if html_out is None:
        _check_port(host, port)

    # ---- the work -------------------------------------------------------------------------------------------
    views = grasp_views(model, asset, mine, evals)
    note = (f"; {others} grasp(s) of other objects not shown (--object-id)" if others else "") + (
        f"; {len(bad)} unusable record(s) left out (first: {bad[0][1]})" if bad else ""
    )
    if html_out is not None:
        size = write_html(html_out, asset, views, title=f"dexgys grasps: {grasps.name}, object {wanted}")
        click.echo(
            f"wrote {html_out} ({size / 1e6:.1f} MB, {len(views)} grasp(s) of object {wanted}; opens offline){note}"
        )
        return
    click.echo(f"viewer at http://{host}:{port} ({len(views)} grasp(s) of object {wanted}){note}; Ctrl-C stops it")
    serve(asset, views, port, host, stop=threading.Event())


def _check_port(host: str, port: int) -> None:
    """InputError unless HOST:PORT can be listened on now."""
    try:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as exc:
        raise InputError(
            f"--host {host} --port {port}: cannot listen there ({exc.strerror or exc}); choose another port"
        ) from None
