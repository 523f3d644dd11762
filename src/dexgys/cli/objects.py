"""``dexgys objects``: write procedural objects in the OakInk layout; render objects by part."""

from __future__ import annotations

from pathlib import Path

import click

from dexgys.cli.checks import PIXELS, InputError, check_output_dir, check_output_file, positive_finite
from dexgys.objects import categories, load_object, make_object
from dexgys.objects.io import META_DIR, write_dataset
from dexgys.objects.loaders import load_oakink, oakink_ids
from dexgys.viz.palette import PART_COLORS, part_color
from dexgys.viz.render import check_gl, object_sheet, save_png

# A contact sheet of a whole shape folder: more tiles than this is no picture anyone reads (and gigabytes).
MAX_TILES = 64


@click.group("objects")
def objects() -> None:
    """Procedural part-annotated objects and real-mesh loading."""


@objects.command("make")
@click.option(
    "--categories", "cats", default="all", show_default=True, help="Comma-separated category names, or 'all'."
)
@click.option("--per-category", type=click.IntRange(1, 1000), default=1, show_default=True)
@click.option(
    "--seed",
    type=click.IntRange(0, 2**32 - 1001),
    default=0,
    show_default=True,
    help="First seed; instance k of a category uses seed + k.",
)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
def make(cats: str, per_category: int, seed: int, out: Path) -> None:
    """Write an OakInk-style shape folder (meta JSON, meshes, part labels)."""
    known = categories()
    chosen = known if cats.strip() == "all" else [c.strip() for c in cats.split(",") if c.strip()]
    bad = [c for c in chosen if c not in known]
    if bad:
        raise click.BadParameter(f"unknown categories {bad}; known: {', '.join(known)}", param_hint="--categories")
    if not chosen:
        raise click.BadParameter("no category given", param_hint="--categories")
    check_output_dir(out, "--out")
    assets = [make_object(c, seed + k) for c in chosen for k in range(per_category)]
    write_dataset(assets, out)
    click.echo(f"wrote {len(assets)} objects to {out}")


@objects.command("show")
@click.argument("target")
@click.option(
    "--root",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="OakInk-style shape folder that TARGET (an obj_id or name) is in.",
)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="PNG file to write.")
@click.option(
    "--scale",
    type=float,
    default=None,
    callback=positive_finite,
    help="Scale a mesh file by this factor (e.g. 0.001 for mm); a finite number > 0.",
)
@click.option(
    "--up", type=click.Choice(["x", "y", "z"]), default=None, help="A mesh file's up axis, turned to z [default: z]."
)
@click.option(
    "--repair",
    type=click.Choice(["auto", "hull", "none"]),
    default=None,
    help="auto fills holes and joins open pieces, hull uses the convex hull, none refuses a mesh that "
    "needs repair [default: auto].",
)
@click.option("--category", default=None, help="The object's category (sets the sizes the unit check accepts).")
@click.option("--width", type=PIXELS, default=640, show_default=True)
@click.option("--height", type=PIXELS, default=480, show_default=True)
def show(
    target: str,
    root: Path | None,
    out: Path,
    scale: float | None,
    up: str | None,
    repair: str | None,
    category: str | None,
    width: int,
    height: int,
) -> None:
    """Render TARGET coloured by part: an id/name, a mesh file, or a whole shape folder (a contact sheet)."""
    p = Path(target)
    folder = root is None and p.is_dir() and (p / META_DIR).is_dir()
    check_output_file(out, "--out", [("mesh", p if p.is_file() else None)], suffixes=(".png",))
    if folder:
        if scale is not None or up is not None:
            raise click.UsageError("--scale and --up apply to a mesh file; a shape folder's objects keep their frame")
        ids = oakink_ids(p)
        if not ids:
            raise InputError(f"{p}: the shape folder lists no objects")
        if len(ids) > MAX_TILES:
            raise InputError(
                f"{p}: the shape folder holds {len(ids)} objects; a sheet shows at most {MAX_TILES} "
                f"(show one with TARGET ID --root {p})"
            )
    check_gl()
    if folder:
        assets = [load_oakink(p, i, repair=repair or "auto") for i in ids]
    else:
        assets = [load_object(target, root=root, scale=scale, up=up, repair=repair, category=category)]
    save_png(object_sheet(assets, width, height), out)
    for a in assets:
        click.echo(f"{a.size_line()}; {a.repair_line()}")
        click.echo("  parts: " + ", ".join(f"{part_color(i, PART_COLORS)[:3]}={n}" for i, n in enumerate(a.part_names)))
    click.echo(f"wrote {out}")
