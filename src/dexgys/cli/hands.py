"""`dexgys hands ...`: list hands, picture them, export their MJCF."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import torch
from tqdm import tqdm

from dexgys.atomic import write_text_atomic
from dexgys.cli.checks import PIXELS, SEED, check_hand, check_output_dir, check_output_file
from dexgys.hands import available_hands, load_config, load_hand
from dexgys.viz.render import check_gl, hand_picture, save_png, tile


@click.group()
def hands() -> None:
    """Robot and human hand models."""


@hands.command("list")
def list_hands() -> None:
    """List the hands with their degrees of freedom and fingers."""
    for name in available_hands():
        cfg = load_config(name)
        fingers = ", ".join(f.name for f in cfg.fingers)
        click.echo(f"{name:8s} {cfg.description}  [fingers: {fingers}]")


def _hand_picture(name: str, pose: str, seed: int, width: int, height: int) -> np.ndarray:
    """Hand NAME in the `--pose` asked for ("open", or "random" joints drawn with `seed`), pictured alone."""
    hand = load_hand(name)
    if pose == "open":
        p = hand.open_pose(1)
    else:
        p = hand.random_pose(1, generator=torch.Generator().manual_seed(seed), root=False)
    return hand_picture(hand, p, width, height)


@hands.command("show")
@click.argument("name")
@click.option("--pose", type=click.Choice(["open", "random"]), default="open", show_default=True)
@click.option("--seed", type=SEED, default=0, show_default=True, help="seed of the random pose")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="PNG file to write")
@click.option("--width", type=PIXELS, default=640, show_default=True)
@click.option("--height", type=PIXELS, default=640, show_default=True)
def show(name: str, pose: str, seed: int, out: Path, width: int, height: int) -> None:
    """Render hand NAME to a PNG picture."""
    check_hand(name, "NAME")
    check_output_file(out, "--out", suffixes=(".png",))
    check_gl()
    path = save_png(_hand_picture(name, pose, seed, width, height), out)
    click.echo(f"wrote {path}")


@hands.command("gallery")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("out/gallery"), show_default=True)
@click.option("--seed", type=SEED, default=0, show_default=True)
def gallery(out: Path, seed: int) -> None:
    """Render every hand, open and in a random pose, to OUT/<hand>_<pose>.png and one contact sheet."""
    check_output_dir(out, "--out")
    check_gl()

    names = available_hands()
    images = []
    for name in tqdm(names, desc="hands", unit="hand"):
        for pose in ("open", "random"):
            images.append(_hand_picture(name, pose, seed, 480, 480))
            save_png(images[-1], out / f"{name}_{pose}.png")
    sheet = save_png(tile(images, 4), out / "gallery.png")
    click.echo(f"wrote {len(images)} pictures and {sheet}")


@hands.command("export")
@click.argument("name")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="MJCF file to write")
def export(name: str, out: Path) -> None:
    """Write the MJCF that hand NAME is compiled from (meshes referenced by absolute path)."""
    check_hand(name, "NAME")
    check_output_file(out, "--out", suffixes=(".xml", ".mjcf"))
    write_text_atomic(out, load_hand(name).mjcf)
    click.echo(f"wrote {out}")
