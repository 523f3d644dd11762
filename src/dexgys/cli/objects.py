"""``dexgys objects``: write procedural objects in the OakInk layout; render objects by part."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

PART_COLORS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
               (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
               (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]


@click.group("objects")
def objects() -> None:
    """Procedural part-annotated objects and real-mesh loading."""


@objects.command("make")
@click.option("--categories", "cats", default="all", show_default=True,
              help="Comma-separated category names, or 'all'.")
@click.option("--per-category", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="First seed; instance k of a category uses seed + k.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
def make(cats: str, per_category: int, seed: int, out: Path) -> None:
    """Write an OakInk-style shape folder (meta JSON, meshes, part labels)."""
    from dexgys.objects import categories, make_object
    from dexgys.objects.io import write_dataset

    known = categories()
    chosen = known if cats.strip() == "all" else [c.strip() for c in cats.split(",") if c.strip()]
    bad = [c for c in chosen if c not in known]
    if bad:
        raise click.BadParameter(f"unknown categories {bad}; known: {', '.join(known)}", param_hint="--categories")
    assets = [make_object(c, seed + k) for c in chosen for k in range(per_category)]
    write_dataset(assets, out)
    click.echo(f"wrote {len(assets)} objects to {out}")


def _render_asset(asset, width: int, height: int):  # type: ignore[no-untyped-def]
    from dexgys.viz.render import render_meshes
    meshes, colors = [], []
    for i, _ in enumerate(asset.part_names):
        meshes.append(asset.part_mesh(i))
        r, g, b = PART_COLORS[i % len(PART_COLORS)]
        colors.append((r, g, b, 1.0))
    return render_meshes(meshes, colors, width=width, height=height)


@objects.command("show")
@click.argument("target")
@click.option("--root", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
              help="OakInk-style shape folder that TARGET (an obj_id or name) is in.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--scale", type=float, default=None, help="Scale a mesh file by this factor (e.g. 0.001 for mm).")
@click.option("--width", type=int, default=640, show_default=True)
@click.option("--height", type=int, default=480, show_default=True)
def show(target: str, root: Path | None, out: Path, scale: float | None, width: int, height: int) -> None:
    """Render TARGET coloured by part: an id/name, a mesh file, or a whole shape folder (a contact sheet)."""
    from dexgys.objects import ObjectError, load_object
    from dexgys.objects.io import META_DIR
    from dexgys.objects.loaders import load_oakink, oakink_ids

    try:
        from dexgys.viz.render import save_png
    except ImportError as exc:
        raise click.ClickException(f"rendering needs dexgys.viz.render ({exc})") from exc
    try:
        p = Path(target)
        if root is None and p.is_dir() and (p / META_DIR).is_dir():
            assets = [load_oakink(p, i) for i in oakink_ids(p)]
        else:
            assets = [load_object(target, root=root, scale=scale)]
    except ObjectError as exc:
        raise click.ClickException(str(exc)) from exc
    tiles = [_render_asset(a, width, height) for a in assets]
    cols = int(np.ceil(np.sqrt(len(tiles))))
    rows = int(np.ceil(len(tiles) / cols))
    sheet = np.full((rows * height, cols * width, 3), 255, dtype=np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        sheet[r * height:(r + 1) * height, c * width:(c + 1) * width] = t
    out.parent.mkdir(parents=True, exist_ok=True)
    save_png(sheet, out)
    for a in assets:
        click.echo(f"{a.obj_id} {a.name} {a.category}: " + ", ".join(
            f"{PART_COLORS[i % len(PART_COLORS)]}={n}" for i, n in enumerate(a.part_names)))
    click.echo(f"wrote {out}")
