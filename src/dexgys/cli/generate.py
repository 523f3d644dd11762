"""`dexgys generate`: grasps for an object and a sentence, as DexGYSNet records (and a picture).

Every input and output path is checked before the model is loaded; the outputs are written only once all of
them are made (records, the object folder, the picture), so a failure leaves nothing behind.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import numpy as np
import torch

from dexgys.atomic import write_bytes_atomic
from dexgys.cli.checks import (
    FiniteRange,
    InputError,
    check_output_dir,
    check_output_file,
    check_text,
    positive_finite,
    read_json_file,
)
from dexgys.cli.options import (
    check_model_choice,
    check_sampler,
    device_option,
    generator_from,
    model_option,
    repair_option,
    run_option,
    sampler_options,
    seed_option,
)
from dexgys.cli.settle_options import check_candidates, check_selection, settle_options
from dexgys.data.records import ACTIONS, write_records
from dexgys.hands import load_hand
from dexgys.inference.generator import Generator, check_memory
from dexgys.objects import ObjectAsset, categories, load_object, make_object
from dexgys.objects.generator import parse_object_id
from dexgys.objects.io import write_dataset
from dexgys.objects.loaders import MESH_SUFFIXES, UP_AXES
from dexgys.objects.views import PointsError, read_points
from dexgys.viz.render import check_gl, encode_png, grasp_sheet, parse_views

# Per grasp on one core, as measured for the help texts (docs/grasping.md): to say how long a stage will take.
SETTLE_SECONDS = 1.2
RELAX_SECONDS = 0.1
# A "grasp" whose wrist is farther than this beyond the object's own size is not a grasp of it.
FAR_MARGIN = 0.3
# Pictures on one --render sheet (grasps x views): past this the sheet is gigabytes and nobody reads it.
MAX_PICTURES = 256
# Side of each picture of a --render sheet without --render-size.
PICTURE_SIZE = 320


def objects_dir_for(out: Path) -> Path:
    """The object folder written next to a grasps file (`grasps.json` -> `grasps_objects/`)."""
    return out.with_name(f"{out.stem}_objects")


def _object_kind(obj: str) -> str:
    """ "file", "folder", "category" or "procedural" for --object; InputError for anything else."""
    p = Path(obj)
    if p.is_file():
        if p.suffix.lower() not in MESH_SUFFIXES:
            raise InputError(
                f"--object {obj}: unsupported mesh type {p.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}"
            )
        return "file"
    if p.is_dir():
        return "folder"
    if obj in categories():
        return "category"
    if parse_object_id(obj) is not None:
        return "procedural"
    raise InputError(
        f"--object {obj!r}: no such mesh file or folder, and not a category "
        f"({', '.join(categories())}) nor a procedural id such as mug_0003"
    )


def _check_source(
    model: Path | None,
    run_dir: Path | None,
    obj: str | None,
    points_file: Path | None,
    settle: bool,
    relax: bool,
    candidates: int | None,
) -> None:
    """One model (--model or --run) and one object (--object or --points); a cloud has no surface to settle on."""
    check_model_choice(model, run_dir)
    if (obj is None) == (points_file is None):
        raise click.UsageError(
            "give --object (a mesh file, category or procedural id) or --points (a point cloud file), one of them"
        )
    if points_file is not None and (settle or relax or candidates is not None):
        used = [o for o, v in (("--settle", settle), ("--relax", relax), ("--candidates", candidates is not None)) if v]
        raise click.UsageError(
            f"{' and '.join(used)} need the object's surface; --points gives a cloud only (use --object with a mesh)"
        )


def _check_texts_and_views(texts: list[str], n: int, views: str | None, render: Path | None) -> list[str]:
    """Before any work: every --text, and the --views of a --render sheet that holds them all; the view names."""
    for t in texts:
        check_text(t)
    view_names = ["iso"] if views is None else parse_views(views)
    if render is not None and len(texts) * n * len(view_names) > MAX_PICTURES:
        raise click.UsageError(
            f"--render: {len(texts) * n} grasps x {len(view_names)} view(s) is more than the "
            f"{MAX_PICTURES} pictures a sheet holds; render fewer grasps (-n) or views"
        )
    return view_names


def _check_usage(
    kind: str,
    n: int,
    sampler: str,
    steps: int | None,
    eta: float | None,
    no_refine: bool,
    refine_step: float | None,
    settle: bool,
    candidates: int | None,
    scale: float | None,
    up: str | None,
    repair: str | None,
    render: Path | None,
    views: str | None,
    size: int | None,
) -> None:
    """Options that contradict each other or the object: usage errors, before anything is loaded."""
    mesh_only = [o for o, v in (("--scale", scale), ("--up", up), ("--repair", repair)) if v is not None]
    if mesh_only and kind not in ("file", "folder"):
        verb = "applies" if len(mesh_only) == 1 else "apply"
        raise click.UsageError(
            f"{' and '.join(mesh_only)} {verb} to a mesh file; a {kind} object is made in metres, z up and closed"
        )
    check_sampler(sampler, steps, eta)
    if no_refine and refine_step is not None:
        raise click.UsageError("--refine-step scales QGC's refinement, which --no-refine skips: give one of them")
    if candidates is not None and not settle:
        raise click.UsageError("--candidates are ranked by their settling energy: they need settle on (--settle)")
    check_candidates(candidates, n)
    if render is None and (views is not None or size is not None):
        raise click.UsageError("--render-views and --render-size shape the picture of --render PNG: give it too")


def _check_outputs(out: Path, objects: Path, source: Path | None, render: Path | None) -> None:
    """--out, the object folder beside it (an earlier one must be an object list) and --render, before any work."""
    check_output_file(out, "--out", [("object mesh", source)], suffixes=(".json",))
    check_output_dir(objects, f"the object folder of --out ({out.name} -> {objects.name}/)", [("object mesh", source)])
    meta = objects / "metaV2" / "object_id.json"
    if meta.exists():
        doc = read_json_file(meta, "object list")
        if not isinstance(doc, dict):
            raise InputError(
                f"{meta}: expected a JSON object mapping obj_id to records; remove {objects} or choose another --out"
            )
    if render is not None:
        check_output_file(
            render, "--render", [("object mesh", source), ("records file (--out)", out)], suffixes=(".png",)
        )


def _load_object(
    obj: str, kind: str, seed: int, scale: float | None, up: str | None, repair: str | None, category: str | None
) -> ObjectAsset:
    """The object of --object, loaded and checked (units against --category when it is a known one)."""
    if kind == "category":
        return make_object(obj, seed)
    return load_object(obj, category=category, scale=scale, up=up, repair=repair)


def _load_generator(model: Path | None, run_dir: Path | None, device: str, texts: tuple[str, ...]) -> Generator:
    """The model of --model / --run, with every sentence checked against its tokenizer."""
    gen = generator_from(model, run_dir, device=device)
    for t in texts:
        gen.check_sentence(t)
    return gen


def _stages(drawn: int, total: int, sampler: str, refine: bool, settle: bool, relax: bool) -> str:
    """The line that says what is about to run and about how long the slow stages take."""
    stages = [f"sampling {drawn} grasp{'s' * (drawn != 1)} ({sampler})"]
    if refine:
        stages.append("refining them (QGC)")
    if settle:
        stages.append(f"settling them onto the surface (about {drawn * SETTLE_SECONDS:.0f} s on one core)")
    if relax:
        stages.append(f"relaxing them in MuJoCo (about {max(1.0, total * RELAX_SECONDS):.0f} s)")
    return ", then ".join(stages) + " ..."


def _sheet(res: Any, mesh: Any, view_names: list[str], size: int | None) -> bytes:
    """The --render PNG: a row per grasp, a column per view (hands alone when `mesh` is None)."""
    return encode_png(grasp_sheet(load_hand(res.hand_name), res.poses, mesh, view_names, size or PICTURE_SIZE))


def _warn_far(poses: torch.Tensor, diagonal: float) -> None:
    """Say so when grasps hold the wrist far from the object: those are not grasps of it."""
    dist = torch.linalg.vector_norm(poses[:, :3].double(), dim=1)
    far = int((dist > diagonal + FAR_MARGIN).sum()) + int((~torch.isfinite(poses).all(1)).sum())
    if far:
        click.echo(
            f"warning: {far} of {len(poses)} grasps hold the wrist more than {100 * FAR_MARGIN:.0f} cm "
            f"beyond the object ({float(dist.max()):.2f} m from its centre): they are not grasps of it",
            err=True,
        )


@click.command("generate")
@click.option(
    "--object",
    "obj",
    default=None,
    help="A mesh file (.obj/.stl/.ply/...), a category name (procedural object of --seed) or a "
    "procedural id such as mug_0003.",
)
@click.option(
    "--points",
    "points_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Instead of --object: a point cloud (.npy N x 3, .ply, .pcd; metres, the object's frame), e.g. "
    "the single view of a depth camera. No mesh: no --settle, --relax, object folder or --scale.",
)
@click.option(
    "--text",
    "texts",
    multiple=True,
    required=True,
    help="The guidance sentence (repeat for several; -n grasps each); words, at most the model's "
    "40 tokens (about 30 words).",
)
@click.option(
    "-n",
    "n",
    type=click.IntRange(min=1),
    default=8,
    show_default=True,
    help="Grasps per sentence (refused when they would not fit in the memory available).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Records file to write (.json: a JSON list, DexGYSNet format).",
)
@model_option
@run_option
@click.option(
    "--scale",
    type=float,
    default=None,
    callback=positive_finite,
    help="Mesh file only: multiply its coordinates (e.g. 0.001 for mm); a finite number > 0.",
)
@click.option(
    "--up",
    type=click.Choice(UP_AXES),
    default=None,
    help="Mesh file only: the file's up axis, turned to z (many files are Y-up) [default: z].",
)
@repair_option(
    "Mesh file only: auto fills holes and joins open pieces (pymeshfix, manifold3d), hull uses the convex "
    "hull, none refuses a mesh that needs repair [default: auto].",
    default=None,
)
@click.option(
    "--category",
    default=None,
    help="cate_id of the records [default: the object's]; a known category also sets the sizes the unit check accepts.",
)
@click.option(
    "--action-id",
    type=click.Choice(sorted(ACTIONS)),
    default="0001",
    show_default=True,
    help="Intent of the records: " + ", ".join(f"{k} {v}" for k, v in ACTIONS.items()) + ".",
)
@seed_option
@sampler_options
@click.option("--no-refine", is_flag=True, help="Skip QGC: keep IDGC's coarse grasps.")
@click.option(
    "--refine-step",
    type=FiniteRange(0.0, 2.0),
    default=None,
    help="Scale of QGC's residual (1: the trained refinement; smaller stays nearer IDGC's grasps) "
    "[default: the model's].",
)
@settle_options(
    "Then put the fingers onto the object's surface (contact settling; about 1.2 s a grasp on one core).",
    candidates="With --settle: sample and settle this many grasps per sentence (at least -n) and keep the "
    "-n with the lowest settling energy (what settling could not remove: penetration, gaps, "
    "imbalance).",
    relax="Then let MuJoCo close the hand on the object and keep the grasp it disturbs least (simulated "
    "relaxation, dexgys.sim.relax; about 0.1 s a grasp).",
)
@click.option(
    "--guidance-scale",
    type=FiniteRange(0.0, 20.0),
    default=None,
    help="Classifier-free guidance: 1 samples the model as trained, larger follows the sentence more "
    "strongly [default: the model's].",
)
@click.option(
    "--no-couple",
    is_flag=True,
    help="Keep the network's independent joints instead of mapping the grasps onto the hand's joint "
    "couplings (the Shadow Hand's distal pairs; DexGYSNet's poses ignore them).",
)
@device_option("cpu, cuda, cuda:N or auto.", default="cpu")
@click.option(
    "--render",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write a PNG sheet of the grasps (a row per grasp, a column per view).",
)
@click.option(
    "--render-views",
    "views",
    default=None,
    metavar="VIEW[,VIEW...]",
    help="Cameras of --render: iso, front, back, left, right, top, bottom, or all [default: iso].",
)
@click.option(
    "--render-size",
    "size",
    type=click.IntRange(64, 2048),
    default=None,
    help="Side of each picture of --render in pixels [default: 320].",
)
def generate(
    obj: str | None,
    points_file: Path | None,
    texts: tuple[str, ...],
    n: int,
    out: Path,
    model: Path | None,
    run_dir: Path | None,
    scale: float | None,
    up: str | None,
    repair: str | None,
    category: str | None,
    action_id: str,
    seed: int,
    sampler: str,
    steps: int | None,
    eta: float | None,
    no_refine: bool,
    refine_step: float | None,
    settle: bool,
    candidates: int | None,
    selection: str,
    relax: bool,
    guidance_scale: float | None,
    no_couple: bool,
    device: str,
    render: Path | None,
    views: str | None,
    size: int | None,
) -> None:
    """Generate grasps for OBJECT following TEXT; writes records that `dexgys evaluate-grasps` reads.

    The object is also written, bbox-centred as the grasps expect, to an OakInk-style folder next to OUT
    (grasps.json -> grasps_objects/), to pass as `evaluate-grasps --objects`.
    """
    # Generator.generate's sampling arguments, the same for a mesh and a cloud.
    sampling: dict[str, Any] = dict(
        seed=seed,
        sampler=sampler,
        steps=steps,
        eta=eta,
        refine=not no_refine,
        refine_step=refine_step,
        guidance_scale=guidance_scale,
        couple=not no_couple,
    )
    # ---- everything that can be checked without loading anything --------------------------------------------
    check_selection(selection, candidates)
    _check_source(model, run_dir, obj, points_file, settle, relax, candidates)
    if points_file is not None:
        return _generate_from_points(
            points_file,
            texts,
            n,
            out,
            model,
            run_dir,
            scale,
            up,
            repair,
            category,
            action_id,
            no_refine,
            refine_step,
            sampling,
            device,
            render,
            views,
            size,
        )
    assert obj is not None
    kind = _object_kind(obj)
    _check_usage(
        kind, n, sampler, steps, eta, no_refine, refine_step, settle, candidates, scale, up, repair, render, views, size
    )
    if category is not None and not category.strip():
        raise click.BadParameter("must be a non-empty name", param_hint="--category")
    view_names = _check_texts_and_views(list(texts), n, views, render)
    source = Path(obj) if kind == "file" else None
    objects = objects_dir_for(out)
    _check_outputs(out, objects, source, render)
    drawn = len(texts) * (candidates if candidates is not None else n)
    check_memory(drawn)
    if render is not None:
        check_gl()  # no OpenGL is found now, not after the grasps were made

    # ---- the object and the model (one line each when they are broken) -----------------------------------------
    asset = _load_object(obj, kind, seed, scale, up, repair, category)
    click.echo(f"object {asset.size_line()}", err=True)
    if kind in ("file", "folder"):
        click.echo(asset.repair_line(), err=True)
    gen = _load_generator(model, run_dir, device, texts)

    # ---- the grasps (and their picture) ---------------------------------------------------------------------
    click.echo(_stages(drawn, len(texts) * n, sampler, not no_refine, settle, relax), err=True)
    res = gen.generate(
        asset, list(texts), n=n, settle=settle, relax=relax, candidates=candidates, selection=selection, **sampling
    )
    if category is not None:
        asset.category = category
    recs = res.to_records(cate_id=asset.category, obj_id=asset.obj_id, action_id=action_id)
    picture = None
    if render is not None:
        click.echo(f"rendering {len(res)} grasps x {len(view_names)} view(s) ...", err=True)
        picture = _sheet(res, asset.mesh, view_names, size)

    # ---- every output is made: write them --------------------------------------------------------------------
    write_records(out, recs, indent=1)
    write_dataset([asset], objects)
    click.echo(f"wrote {len(recs)} grasps to {out} and the object {asset.obj_id} to {objects}/")
    if render is not None and picture is not None:
        write_bytes_atomic(render, picture)
        click.echo(f"wrote {render} ({len(view_names)} view(s): {', '.join(view_names)})")
    _warn_far(res.poses, asset.bbox_diagonal)
    click.echo(f"evaluate with: dexgys evaluate-grasps {out} --hand {res.hand_name} --objects {objects}")


def _generate_from_points(
    points_file: Path,
    texts: tuple[str, ...],
    n: int,
    out: Path,
    model: Path | None,
    run_dir: Path | None,
    scale: float | None,
    up: str | None,
    repair: str | None,
    category: str | None,
    action_id: str,
    no_refine: bool,
    refine_step: float | None,
    sampling: dict[str, Any],
    device: str,
    render: Path | None,
    views: str | None,
    size: int | None,
) -> None:
    """`generate --points`: grasps of a point cloud (a single view, say); records only, no object folder."""
    _check_usage(
        "points",
        n,
        sampling["sampler"],
        sampling["steps"],
        sampling["eta"],
        no_refine,
        refine_step,
        False,
        None,
        scale,
        up,
        repair,
        render,
        views,
        size,
    )
    view_names = _check_texts_and_views(list(texts), n, views, render)
    check_output_file(out, "--out", [("point cloud", points_file)], suffixes=(".json",))
    if render is not None:
        check_output_file(
            render, "--render", [("point cloud", points_file), ("records file (--out)", out)], suffixes=(".png",)
        )
    try:
        pts = read_points(points_file)
    except PointsError as exc:
        raise InputError(f"--points {exc}") from None
    diagonal = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    if not 0.01 <= diagonal <= 1.0:
        raise InputError(
            f"--points {points_file}: the cloud spans {diagonal:.3g} (bounding-box diagonal); an object "
            "a hand grasps spans 0.01 to 1 m: is the file in millimetres, or a whole scene?"
        )
    check_memory(len(texts) * n)
    if render is not None:
        check_gl()
    click.echo(f"points {points_file}: {len(pts)} points, {100 * diagonal:.1f} cm across", err=True)
    gen = _load_generator(model, run_dir, device, texts)
    drawn = len(texts) * n
    click.echo(
        f"sampling {drawn} grasp{'s' * (drawn != 1)} ({sampling['sampler']})"
        + ("" if no_refine else ", then refining them (QGC)")
        + " ...",
        err=True,
    )
    res = gen.generate(pts, list(texts), n=n, **sampling)
    obj_id = points_file.stem
    recs = res.to_records(cate_id=category or "unknown", obj_id=obj_id, action_id=action_id)
    picture = _sheet(res, None, view_names, size) if render is not None else None
    write_records(out, recs, indent=1)
    click.echo(f"wrote {len(recs)} grasps of the cloud {points_file.name} to {out} (obj_id {obj_id!r})")
    if render is not None and picture is not None:
        write_bytes_atomic(render, picture)
        click.echo(f"wrote {render} ({len(view_names)} view(s), hands only: a cloud has no mesh to draw)")
    _warn_far(res.poses, diagonal)
    click.echo(
        f"to test them, give the whole object as {obj_id!r} in a shape folder: dexgys evaluate-grasps {out} "
        f"--hand {res.hand_name} --objects DIR"
    )
