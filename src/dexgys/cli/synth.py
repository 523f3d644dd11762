"""``dexgys synth human`` (human grasps with intent) and ``dexgys retarget`` (HOIR onto robot hands)."""

from __future__ import annotations

from pathlib import Path

import click
from tqdm import tqdm

from dexgys.cli.checks import InputError, check_output_file, check_shape_folder, read_json_file
from dexgys.objects import ObjectError
from dexgys.objects import categories as known_categories
from dexgys.objects.loaders import read_meta
from dexgys.synthesis.hoir import HOIR, JointMapping, MappingError
from dexgys.synthesis.human import SynthesisConfig
from dexgys.synthesis.human_file import HumanFileError, HumanGraspFile, human_settings, synthesize_into
from dexgys.synthesis.intents import IntentError, load_intents
from dexgys.synthesis.mano import ManoError
from dexgys.synthesis.pipeline import ObjectStore, human_batch_with_mano, mano_missing, retarget_batch, robot_records
from dexgys.synthesis.records import RecordError, read_json_list, write_json_atomic


@click.group("synth")
def synth() -> None:
    """Synthesise grasps."""


def _ids(objects_dir: Path, categories: str | None, limit: int | None) -> list[tuple[str, str]]:
    meta = read_meta(objects_dir)
    if categories:
        present = {str(rec.get("category") or rec.get("cate_id") or "") for rec, _ in meta.values()}
        bad = [c for c in categories.split(",") if c and c not in present and c not in known_categories()]
        if bad:
            raise InputError(
                f"--categories: {bad} are not categories of {objects_dir} "
                f"({', '.join(sorted(p for p in present if p)) or 'none named'})"
            )
    out = []
    for oid in sorted(meta):
        rec = meta[oid][0]
        cat = rec.get("category") or rec.get("cate_id") or ""
        if categories and cat not in categories.split(","):
            continue
        out.append((oid, cat))
    return out[:limit] if limit else out


@synth.command("human")
@click.option(
    "--objects",
    "objects_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    required=True,
    help="OakInk-style object folder (e.g. from `dexgys objects make`).",
)
@click.option("--grasps-per-object", type=click.IntRange(1, 1000), default=8, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True)
@click.option("--categories", default=None, help="Comma-separated categories to keep (default: all).")
@click.option("--limit-objects", type=click.IntRange(min=1), default=None, help="Only the first N objects.")
@click.option("--candidates", type=click.IntRange(1, 4096), default=None, help="Poses optimised per variant batch.")
@click.option("--iterations", type=click.IntRange(min=1), default=None)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Processes (one thread each); the output is the same for any number.",
)
@click.option(
    "--intents",
    "intents_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="A custom intent library TOML (default: the packaged one).",
)
def human(
    objects_dir: Path,
    grasps_per_object: int,
    out: Path,
    seed: int,
    categories: str | None,
    limit_objects: int | None,
    candidates: int | None,
    iterations: int | None,
    workers: int,
    intents_file: Path | None,
) -> None:
    """Synthesise human grasps with intent for every object of a folder (resumable: done objects are kept)."""
    # Imported here, not at the top: they load torch, and every `dexgys` command imports this module.

    cfg = SynthesisConfig()
    if candidates:
        cfg.candidates = candidates
    if iterations:
        cfg.iterations = iterations
    check_output_file(out, "--out", [("intent library", intents_file)], suffixes=(".json",))
    check_shape_folder(objects_dir)
    try:
        file = HumanGraspFile(out, human_settings(grasps_per_object, seed, cfg, intents_file))
    except HumanFileError as exc:
        hint = "remove it" if exc.reason == "json" else "remove it or choose another --out"
        raise click.ClickException(f"{exc}; {hint}") from exc
    try:
        load_intents(intents_file)
    except IntentError as exc:
        raise click.ClickException(str(exc)) from exc
    plan = _ids(objects_dir, categories, limit_objects)
    if not plan:
        raise InputError(f"--objects {objects_dir}: no object of categories {categories!r}")
    todo = file.todo(plan)
    bar = tqdm(total=len(todo), desc="objects", unit="obj")

    def saved(f: HumanGraspFile) -> None:
        bar.update(1)
        bar.set_postfix(grasps=len(f.grasps))

    try:
        synthesize_into(
            file,
            todo,
            objects_dir,
            grasps_per_object,
            seed=seed,
            config=cfg,
            workers=workers,
            intents=intents_file,
            on_saved=saved,
        )
    except ObjectError as exc:
        # Objects done so far are saved: fix or remove the bad one and rerun to resume.
        raise click.ClickException(f"{objects_dir}: {exc}") from exc
    finally:
        bar.close()
    click.echo(f"wrote {len(file.grasps)} human grasps on {len(file.done)} objects to {out}")


@click.command("retarget")
@click.argument("human_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--hand", type=click.Choice(["shadow", "allegro", "leap"]), required=True)
@click.option(
    "--objects",
    "objects_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="Object folder the human grasps refer to (default: procedural ids).",
)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option(
    "--seed",
    type=click.IntRange(0, 2**32 - 1),
    default=0,
    show_default=True,
    help="Seed of the object samples the losses use.",
)
@click.option("--batch-size", type=click.IntRange(min=1), default=None)
@click.option(
    "--mapping",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="A custom joint-mapping TOML (default: dexgys/synthesis/configs/<hand>.toml).",
)
@click.option(
    "--mano-model",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Your MANO right-hand model (MANO_RIGHT.pkl or .npz): records with MANO parameters but no "
    "keypoints get keypoints and vertices from it.",
)
@click.option(
    "--mano-translation",
    type=click.Choice(["wrist", "raw"]),
    default="wrist",
    show_default=True,
    help="MANO translation: the wrist's position (OakInk) or added to the model output (smplx).",
)
def retarget(
    human_file: Path,
    hand: str,
    objects_dir: Path | None,
    out: Path,
    seed: int,
    batch_size: int | None,
    mapping: Path | None,
    mano_model: Path | None,
    mano_translation: str,
) -> None:
    """Retarget human grasps (HOIR, 3 steps) onto a robot hand; write DexGYSNet-format records."""
    # Imported here, not at the top: they load torch, and every `dexgys` command imports this module.

    check_output_file(
        out,
        "--out",
        [("human grasps file", human_file), ("joint mapping", mapping), ("MANO model", mano_model)],
        suffixes=(".json",),
    )
    doc = read_json_file(human_file, "list of human grasps")
    grasps = doc.get("grasps") if isinstance(doc, dict) else doc
    if not isinstance(grasps, list) or not grasps:
        raise InputError(
            f'{human_file}: expected a non-empty JSON list of human grasps (or {{"grasps": [...]}}, '
            "as `dexgys synth human` writes)"
        )
    if objects_dir is not None:
        check_shape_folder(objects_dir)
    if mano_model is not None and not mano_model.is_file():
        raise InputError(f"--mano-model {mano_model}: no such file (your MANO_RIGHT.pkl or .npz)")
    try:
        recs = read_json_list(human_file)
        need = mano_missing(recs)
        if need and mano_model is None:
            raise click.ClickException(
                f"{human_file}: {len(need)} record(s) (first: record {need[0]}) carry MANO parameters but no "
                "'keypoints'; pass --mano-model MANO_RIGHT.pkl (your MANO model, .pkl or .npz) to compute them"
            )
        batch = human_batch_with_mano(recs, human_file, mano_model, mano_translation)
        hoir = HOIR(hand, mapping=JointMapping.load(mapping) if mapping else None)
    except (RecordError, MappingError, ManoError) as exc:
        raise click.ClickException(str(exc)) from exc
    if batch_size:
        hoir.cfg.batch_size = batch_size
    store = ObjectStore(objects_dir)
    with tqdm(total=len(batch.records), desc=f"HOIR {hand}", unit="grasp") as bar:
        poses = retarget_batch(hoir, batch, store, seed=seed, progress=bar.update)
    recs = robot_records(hoir, hand, batch, poses, store)
    write_json_atomic(out, recs)
    click.echo(f"wrote {len(recs)} {hand} grasps to {out}")
