"""The malformed-input corpus of issue 28: bad inputs for every `dexgys` command, each with the exit code and the
words of the one-line message it must get. Every case fails in the checks made before any expensive work.

`build_env(root)` writes the inputs the cases read (meshes, shape folders, records, datasets, damaged model
folders); `run_case(case, env, out_dir)` runs one case in-process and returns what it printed. The test module
runs each case; its sweep test runs them all again in a fresh interpreter and fails on any traceback.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import traceback
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "src" / "dexgys" / "pretrained" / "shadow"
TEXT = "To use the mug, hold its handle with the thumb and index finger."
LONG_TEXT = " ".join(["hold the mug by the handle with the thumb and the index finger"] * 6)  # ~80 tokens
SHADOW_LEN = 28  # 6 + 22 joints


@dataclass(frozen=True)
class Case:
    """One bad input: the command line (`{name}` fields from the env, `{out}` a fresh folder), the exit code and
    the words the error line must hold (lower case)."""

    id: str
    argv: tuple[str, ...]
    code: int
    needles: tuple[str, ...]

    @property
    def command(self) -> str:
        """The command (first words before the options), e.g. 'data stats'."""
        words = []
        for a in self.argv:
            if a.startswith("-") or "{" in a or "/" in a:
                break
            words.append(a)
        return " ".join(
            words[:2] if words and words[0] in ("data", "train", "hands", "objects", "synth") else words[:1]
        )


def C(id: str, argv: str | list[str], code: int, *needles: str) -> Case:
    """A case; `argv` as one string is split on spaces (use a list for arguments with spaces)."""
    args = tuple(argv.split()) if isinstance(argv, str) else tuple(argv)
    return Case(id, args, code, tuple(n.lower() for n in needles))


# ----- the inputs ----------------------------------------------------------------------------------------------
def _box(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    return trimesh.creation.box(extents)


def _write_obj(path: Path, mesh: trimesh.Trimesh) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    v = "\n".join(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices)
    f = "\n".join(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces)
    path.write_text(v + "\n" + f + "\n")
    return path


def _shape_folder(
    root: Path, mesh_writer: Callable[[Path], object], category: str = "mug", name: str = "thing"
) -> Path:
    """An OakInk folder holding one object X1 whose mesh file `mesh_writer(path)` writes."""
    (root / "metaV2").mkdir(parents=True)
    (root / "metaV2" / "object_id.json").write_text(json.dumps({"X1": {"name": name, "category": category}}))
    mesh = root / "OakInkObjectsV2" / name / "align_ds" / f"{name}.obj"
    mesh.parent.mkdir(parents=True)
    mesh_writer(mesh)
    return root


def _record(**kw) -> dict:  # type: ignore[no-untyped-def]
    rec = {
        "cate_id": "mug",
        "obj_id": "X1",
        "action_id": "0001",
        "guidance": "hold it",
        "dex_grasp": [0.0, 0.0, 0.12] + [0.0] * (SHADOW_LEN - 3),
    }
    rec.update(kw)
    return rec


def _records(path: Path, recs: object) -> str:
    path.write_text(json.dumps(recs))
    return str(path)


def _model_variant(
    root: Path,
    name: str,
    edit=None,
    idgc_bytes: bytes | None = None,  # type: ignore[no-untyped-def]
    json_text: str | None = None,
    drop_idgc_file: bool = False,
) -> str:
    """A copy of the shipped model folder (weights linked) with one thing damaged."""
    folder = root / "models" / name
    folder.mkdir(parents=True)
    doc = json.loads((SHIPPED / "model.json").read_text())
    if edit is not None:
        edit(doc)
    (folder / "model.json").write_text(json_text if json_text is not None else json.dumps(doc))
    (folder / "qgc.safetensors").symlink_to(SHIPPED / "qgc.safetensors")
    if idgc_bytes is not None:
        (folder / "idgc.safetensors").write_bytes(idgc_bytes)
    elif not drop_idgc_file:
        (folder / "idgc.safetensors").symlink_to(SHIPPED / "idgc.safetensors")
    return str(folder)


def build_env(root: Path) -> dict[str, str]:
    """Write every input the cases read under `root`; returns {name: path} for the cases' `{name}` fields."""
    from dexgys.objects import make_object
    from dexgys.objects.io import write_dataset
    from dexgys.training.toy import write_toy_dataset

    root.mkdir(parents=True, exist_ok=True)
    env: dict[str, str] = {"root": str(root)}
    rng = np.random.default_rng(28)
    m = root / "meshes"
    m.mkdir()
    env["good"] = str(_write_obj(m / "good.obj", _box((0.08, 0.08, 0.1))))
    env["mm"] = str(_write_obj(m / "mm.obj", _box((80.0, 80.0, 100.0))))
    env["tiny"] = str(_write_obj(m / "tiny.obj", _box((0.001, 0.001, 0.001))))
    env["dm"] = str(_write_obj(m / "toy_dm.obj", _box((0.8, 0.8, 0.75))))  # a 13.6 cm toy modelled in dm
    env["cm"] = str(_write_obj(m / "mug_cm.obj", _box((9.0, 9.0, 11.0))))
    (m / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    env["nan"] = str(m / "nan.obj")
    (m / "empty.obj").write_bytes(b"")
    env["empty"] = str(m / "empty.obj")
    (m / "binary.obj").write_bytes(rng.bytes(4000))
    env["binary"] = str(m / "binary.obj")
    (m / "noface.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    env["noface"] = str(m / "noface.obj")
    sheet = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0.02]], [[0, 1, 2], [1, 3, 2]])
    env["sheet"] = str(_write_obj(m / "sheet.obj", sheet))
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24)
    env["opencyl"] = str(
        _write_obj(
            m / "opencyl.obj",
            trimesh.Trimesh(cyl.vertices, cyl.faces[np.abs(cyl.face_normals[:, 2]) < 0.5], process=False),
        )
    )
    (m / "garbage.stl").write_text("hello, not a mesh\n")
    env["garbage_stl"] = str(m / "garbage.stl")
    (m / "points.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n0.1 0 0\n0 0.1 0\n"
    )
    env["points"] = str(m / "points.ply")
    (m / "notes.txt").write_text("not a mesh")
    env["txt"] = str(m / "notes.txt")
    _write_obj(m / "labelled.obj", _box((0.08, 0.08, 0.1)))
    (m / "labelled_parts.json").write_text("{not json")
    env["badparts"] = str(m / "labelled.obj")
    (m / "nomesh").mkdir()
    env["nomesh_dir"] = str(m / "nomesh")
    env["afile"] = str(m / "good.obj")  # a regular file, to put outputs "under"
    (m / "clash_objects").write_text("a file where generate's object folder would go")
    env["unwritable"] = "/proc/dexgys-no-such-place"

    # shape folders
    s = root / "shapes"
    write_dataset([make_object("mug", 0)], s / "good")
    env["shapes"] = str(s / "good")
    (s / "none").mkdir()
    env["no_meta"] = str(s / "none")
    (s / "emptymeta" / "metaV2").mkdir(parents=True)
    (s / "emptymeta" / "metaV2" / "object_id.json").write_text("{}")
    env["empty_meta"] = str(s / "emptymeta")
    (s / "badmeta" / "metaV2").mkdir(parents=True)
    (s / "badmeta" / "metaV2" / "object_id.json").write_text("{broken")
    env["bad_meta"] = str(s / "badmeta")
    env["obj_mm"] = str(_shape_folder(s / "mm", lambda p: _write_obj(p, _box((80.0, 80.0, 100.0)))))
    env["obj_tiny"] = str(_shape_folder(s / "tiny", lambda p: _write_obj(p, _box((0.001, 0.001, 0.001)))))
    env["obj_empty"] = str(_shape_folder(s / "empty", lambda p: p.write_bytes(b"")))
    env["obj_nan"] = str(_shape_folder(s / "nan", lambda p: shutil.copyfile(m / "nan.obj", p)))
    env["obj_binary"] = str(_shape_folder(s / "binary", lambda p: shutil.copyfile(m / "binary.obj", p)))
    env["obj_sheet"] = str(_shape_folder(s / "sheet", lambda p: shutil.copyfile(m / "sheet.obj", p)))
    env["obj_open"] = str(_shape_folder(s / "open", lambda p: shutil.copyfile(m / "opencyl.obj", p)))
    env["obj_good"] = str(_shape_folder(s / "boxgood", lambda p: _write_obj(p, _box((0.08, 0.08, 0.1)))))
    missing = s / "missing"
    (missing / "metaV2").mkdir(parents=True)
    (missing / "metaV2" / "object_id.json").write_text(json.dumps({"X1": {"name": "gone"}}))
    env["obj_missing_mesh"] = str(missing)

    # records (evaluate-grasps)
    r = root / "records"
    r.mkdir()
    mug_id = make_object("mug", 0).obj_id
    env["mug_id"] = mug_id
    env["rec_good_x1"] = _records(r / "good_x1.json", [_record()])
    env["rec_empty"] = _records(r / "empty.json", [])
    env["rec_dict"] = _records(r / "dict.json", {"records": []})
    (r / "broken.json").write_text("[{")
    env["rec_broken"] = str(r / "broken.json")
    (r / "latin1.json").write_bytes(json.dumps([_record(guidance="caf\u00e9")], ensure_ascii=False).encode("latin-1"))
    env["rec_latin1"] = str(r / "latin1.json")
    env["rec_no_grasp"] = _records(r / "no_grasp.json", [{k: v for k, v in _record().items() if k != "dex_grasp"}])
    env["rec_27"] = _records(r / "r27.json", [_record(dex_grasp=[0.0] * 27)])
    env["rec_29"] = _records(r / "r29.json", [_record(dex_grasp=[0.0] * 29)])
    (r / "nan.json").write_text(json.dumps([_record()]).replace("0.12", "NaN"))
    env["rec_nan"] = str(r / "nan.json")
    env["rec_strings"] = _records(r / "strings.json", [_record(dex_grasp=["a"] * SHADOW_LEN)])
    env["rec_number"] = _records(r / "number.json", [_record(dex_grasp=3.0)])
    env["rec_unknown_obj"] = _records(r / "unknown.json", [_record(obj_id="NOPE")])
    env["rec_empty_obj"] = _records(r / "empty_obj.json", [_record(obj_id="")])
    env["rec_strs"] = _records(r / "strs.json", ["junk", "more junk"])
    env["rec_far"] = _records(r / "far.json", [_record(dex_grasp=[43.0, 0.0, 0.0] + [0.0] * (SHADOW_LEN - 3))])
    env["rec_degrees"] = _records(r / "deg.json", [_record(dex_grasp=[0.0, 0.0, 0.12, 0, 0, 0] + [90.0] * 22)])
    env["rec_huge"] = _records(r / "huge.json", [_record(dex_grasp=[0.0, 0.0, 0.1, 1e30, 0, 0] + [0.0] * 22)])
    env["rec_mug"] = _records(r / "mug.json", [_record(obj_id=mug_id)])
    (r / "bad_sim.toml").write_text("[object\nbroken")
    env["bad_sim_toml"] = str(r / "bad_sim.toml")

    # datasets (evaluate-model, data, train)
    d = root / "data"
    env["toy"] = str(write_toy_dataset(d / "toy", categories=("mug",), objects_per_category=1, records_per_object=1))
    (d / "toy" / "build_summary.json").write_text(json.dumps({"config": {"hand": "shadow"}}))
    (d / "empty").mkdir()
    env["data_empty"] = str(d / "empty")
    for name, content in (
        ("latin1", '[{"guidance": "caf\u00e9"}]'.encode("latin-1")),
        ("dict", b"{}"),
        ("emptylist", b"[]"),
        ("broken", b"[{"),
    ):
        folder = d / name
        shutil.copytree(d / "toy" / "objects", folder / "objects")
        for split in ("train", "test"):
            (folder / f"{split}.json").write_bytes(content)
        env[f"data_{name}"] = str(folder)
    bad_rec = d / "badrecord"
    shutil.copytree(d / "toy", bad_rec)
    recs = json.loads((bad_rec / "train.json").read_text())
    del recs[0]["dex_grasp"]
    (bad_rec / "train.json").write_text(json.dumps(recs))
    env["data_badrecord"] = str(bad_rec)
    nosum = d / "nosummary"
    shutil.copytree(d / "toy", nosum)
    (nosum / "build_summary.json").unlink()
    env["data_nosummary"] = str(nosum)
    notest = d / "notest"
    shutil.copytree(d / "toy", notest)
    (notest / "test.json").unlink()
    env["data_notest"] = str(notest)
    noobj = d / "noobjects"
    shutil.copytree(d / "toy", noobj, ignore=shutil.ignore_patterns("objects"))
    (noobj / "objects").mkdir()
    env["data_noobjects"] = str(noobj)
    env["toy_test"] = str(d / "toy" / "test.json")
    (d / "scores_broken.json").write_text("not json")
    env["scores_broken"] = str(d / "scores_broken.json")
    (d / "bad_lr.toml").write_text("[idgc.optim]\nlr = -1\n")
    env["bad_lr"] = str(d / "bad_lr.toml")

    # damaged model folders
    idgc = (SHIPPED / "idgc.safetensors").read_bytes()
    env["m_empty"] = _model_variant(root, "empty", idgc_bytes=b"")
    env["m_trunc"] = _model_variant(root, "trunc", idgc_bytes=idgc[:1000])
    env["m_list"] = _model_variant(root, "list", json_text="[]")
    env["m_badjson"] = _model_variant(root, "badjson", json_text='{"format": ')
    env["m_width"] = _model_variant(root, "width", edit=lambda doc: doc["idgc"]["config"].update(width=128))
    env["m_hand"] = _model_variant(root, "hand", edit=lambda doc: doc.update(hand="allegro"))
    env["m_nohand"] = _model_variant(root, "nohand", edit=lambda doc: doc.update(hand="robot9"))
    env["m_missing"] = _model_variant(root, "missing", drop_idgc_file=True)
    env["m_noidgc"] = _model_variant(root, "noidgc", edit=lambda doc: doc.pop("idgc"))
    env["m_config"] = _model_variant(root, "config", edit=lambda doc: doc["idgc"].update(config="wide"))
    (root / "models" / "nojson").mkdir()
    env["m_nojson"] = str(root / "models" / "nojson")
    run = root / "runs" / "norun"
    run.mkdir(parents=True)
    env["run_empty"] = str(run)
    (root / "runs" / "full").mkdir()
    (root / "runs" / "full" / "notes.md").write_text("mine")
    env["dir_with_files"] = str(root / "runs" / "full")

    # synthesis inputs
    y = root / "synth"
    y.mkdir()
    (y / "intents.toml").write_text("[mug\nbroken")
    env["bad_intents"] = str(y / "intents.toml")
    (y / "human_broken.json").write_text("[")
    env["human_broken"] = str(y / "human_broken.json")
    (y / "human_empty.json").write_text("[]")
    env["human_empty"] = str(y / "human_empty.json")
    (y / "human_nokeys.json").write_text(json.dumps([{"obj_id": mug_id, "cate_id": "mug"}]))
    env["human_nokeys"] = str(y / "human_nokeys.json")
    (y / "old.json").write_text("{not json")
    env["synth_old_broken"] = str(y / "old.json")
    return env


# ----- the cases -----------------------------------------------------------------------------------------------
GEN = ["generate", "--object", "mug", "--text", TEXT]


def _gen(*extra: str, obj: str | None = None, text: str | None = None, out: str = "{out}/g.json") -> list[str]:
    args = ["generate", "--object", obj or "mug", "--text", text if text is not None else TEXT]
    return args + (["--out", out] if out else []) + list(extra)


CASES: list[Case] = [
    # --- generate: outputs --------------------------------------------------------------------------------------
    C("gen-out-is-input", _gen(obj="{good}", out="{good}"), 2, "is the object mesh", "destroy"),
    C("gen-out-under-file", _gen(out="{afile}/g.json"), 2, "is a file, not a folder"),
    C("gen-out-unwritable", _gen(out="{unwritable}/g.json"), 2, "cannot write"),
    C("gen-out-is-dir", _gen(out="{out}"), 2, "--out", "is a directory"),
    C("gen-out-not-json", _gen(out="{out}/g.obj"), 2, "expected a .json file"),
    C("gen-objects-dir-is-file", _gen(out="{root}/meshes/clash.json"), 2, "clash_objects", "is a file"),
    C("gen-render-under-file", _gen("--render", "{afile}/r.png"), 2, "--render", "is a file, not a folder"),
    C("gen-render-not-png", _gen("--render", "{out}/r.jpg"), 2, "--render", "expected a .png"),
    C("gen-render-is-input", _gen("--render", "{good}", obj="{good}"), 2, "--render", "is the object mesh"),
    C(
        "gen-render-views-bad",
        _gen("--render", "{out}/r.png", "--render-views", "iso,sideways"),
        2,
        "unknown view",
        "sideways",
    ),
    C("gen-render-size-small", _gen("--render", "{out}/r.png", "--render-size", "10"), 2, "--render-size"),
    C("gen-render-size-big", _gen("--render", "{out}/r.png", "--render-size", "99999"), 2, "--render-size"),
    C(
        "gen-render-too-many",
        _gen("-n", "100", "--render", "{out}/r.png", "--render-views", "all"),
        2,
        "--render",
        "256 pictures",
    ),
    C("gen-render-views-alone", _gen("--render-views", "top"), 2, "--render-views", "--render"),
    C("gen-out-missing", GEN, 2, "missing option", "--out"),
    # --- generate: numbers --------------------------------------------------------------------------------------
    C("gen-n-zero", _gen("-n", "0"), 2, "-n", "range"),
    C("gen-n-word", _gen("-n", "many"), 2, "-n", "not a valid integer"),
    C("gen-n-memory", _gen("-n", "100000000"), 2, "memory", "at most"),
    C("gen-n-memory-candidates", _gen("-n", "1", "--settle", "--candidates", "100000000"), 2, "memory"),
    C("gen-steps-zero", _gen("--steps", "0"), 2, "--steps", "range"),
    C("gen-steps-past-model", _gen("--steps", "100000"), 2, "steps", "[1, 100]"),
    C("gen-steps-ddpm", _gen("--sampler", "ddpm", "--steps", "5"), 2, "ddim", "ddpm"),
    C("gen-eta-ddpm", _gen("--sampler", "ddpm", "--eta", "0.5"), 2, "ddim", "ddpm"),
    C("gen-eta-big", _gen("--eta", "2"), 2, "--eta", "range"),
    C("gen-eta-nan", _gen("--eta", "nan"), 2, "--eta", "not a finite number"),
    C("gen-refine-huge", _gen("--refine-step", "1000"), 2, "--refine-step", "range"),
    C("gen-refine-negative", _gen("--refine-step", "-1"), 2, "--refine-step", "range"),
    C("gen-refine-nan", _gen("--refine-step", "nan"), 2, "--refine-step", "not a finite number"),
    C("gen-refine-no-refine", _gen("--refine-step", "0.5", "--no-refine"), 2, "--no-refine"),
    C("gen-guidance-big", _gen("--guidance-scale", "50"), 2, "--guidance-scale", "range"),
    C("gen-guidance-inf", _gen("--guidance-scale", "inf"), 2, "--guidance-scale"),
    C("gen-seed-negative", _gen("--seed", "-1"), 2, "--seed", "range"),
    C("gen-seed-huge", _gen("--seed", "99999999999999999999999"), 2, "--seed", "range"),
    C("gen-candidates-no-settle", _gen("--candidates", "16"), 2, "--candidates", "--settle"),
    C("gen-candidates-few", _gen("-n", "8", "--settle", "--candidates", "4"), 2, "--candidates", "at least"),
    C("gen-selection-alone", _gen("--settle", "--selection", "energy"), 2, "--selection", "--candidates"),
    C("gen-action-id", _gen("--action-id", "0009"), 2, "--action-id"),
    C("gen-category-blank", _gen("--category", "  "), 2, "--category"),
    C("gen-device-potato", _gen("--device", "potato"), 2, "--device", "not a device"),
    C("gen-device-cuda", _gen("--device", "cuda:7"), 2, "--device", "cuda"),
    C("gen-unknown-option", _gen("--temperature", "3"), 2, "no such option"),
    # --- generate: text -----------------------------------------------------------------------------------------
    C("gen-text-blank", _gen(text="   "), 2, "--text", "empty"),
    C("gen-text-punctuation", _gen(text="?!... ---"), 2, "--text", "no words"),
    C("gen-text-10000", _gen(text="a" * 10000), 2, "--text", "10000 characters"),
    C("gen-text-tokens", _gen(text=LONG_TEXT), 2, "tokens", "at most 40"),
    C("gen-text-missing", ["generate", "--object", "mug", "--out", "{out}/g.json"], 2, "missing option", "--text"),
    # --- generate: the object -----------------------------------------------------------------------------------
    C("gen-object-missing", _gen(obj="{out}/nothing.obj"), 2, "no such mesh file", "category"),
    C("gen-object-word", _gen(obj="spaceship"), 2, "spaceship", "not a category"),
    C("gen-object-txt", _gen(obj="{txt}"), 2, "unsupported mesh type", ".txt"),
    C("gen-object-binary", _gen(obj="{binary}"), 2, "binary data"),
    C("gen-object-empty", _gen(obj="{empty}"), 2, "empty", "0 bytes"),
    C("gen-object-noface", _gen(obj="{noface}"), 2, "empty", "0 faces"),
    C("gen-object-nan", _gen(obj="{nan}"), 2, "non-finite"),
    C("gen-object-sheet", _gen(obj="{sheet}"), 2, "not closed", "sheet"),
    C("gen-object-open-none", _gen("--repair", "none", obj="{opencyl}"), 2, "not closed", "--repair auto"),
    C("gen-object-mm", _gen(obj="{mm}"), 2, "implausible", "millimetres", "--scale 0.001"),
    C("gen-object-tiny", _gen(obj="{tiny}"), 2, "implausible", "0.00173"),
    C("gen-object-dm", _gen(obj="{dm}"), 2, "implausible", "decimetres", "--scale 0.1"),
    C(
        "gen-object-cm-mug",
        _gen("--category", "mug", obj="{cm}"),
        2,
        "implausible for a mug",
        "centimetres",
        "--scale 0.01",
    ),
    C("gen-object-garbage-stl", _gen(obj="{garbage_stl}"), 2, "garbage.stl"),
    C("gen-object-points", _gen(obj="{points}"), 2, "points.ply"),
    C("gen-object-parts", _gen(obj="{badparts}"), 2, "cannot read part labels"),
    C("gen-object-folder-empty", _gen(obj="{nomesh_dir}"), 2, "no mesh file inside"),
    C("gen-scale-zero", _gen("--scale", "0", obj="{good}"), 2, "--scale", "> 0"),
    C("gen-scale-negative", _gen("--scale", "-1", obj="{good}"), 2, "--scale", "> 0"),
    C("gen-scale-nan", _gen("--scale", "nan", obj="{good}"), 2, "--scale", "> 0"),
    C("gen-scale-inf", _gen("--scale", "inf", obj="{good}"), 2, "--scale", "> 0"),
    C("gen-scale-procedural", _gen("--scale", "0.5"), 2, "--scale", "mesh file"),
    C("gen-up-procedural", _gen("--up", "y", obj="mug_0003"), 2, "--up", "mesh file"),
    C("gen-repair-procedural", _gen("--repair", "hull"), 2, "--repair", "mesh file"),
    C("gen-up-bad", _gen("--up", "w", obj="{good}"), 2, "--up"),
    C("gen-repair-bad", _gen("--repair", "magic", obj="{good}"), 2, "--repair"),
    # --- generate: the model ------------------------------------------------------------------------------------
    C("gen-model-and-run", _gen("--model", "{m_width}", "--run", "{run_empty}"), 2, "--model or --run"),
    C("gen-model-nojson", _gen("--model", "{m_nojson}"), 2, "no model.json"),
    C("gen-model-empty-weights", _gen("--model", "{m_empty}"), 2, "idgc.safetensors", "empty"),
    C("gen-model-truncated", _gen("--model", "{m_trunc}"), 2, "idgc.safetensors", "damaged weights"),
    C("gen-model-json-list", _gen("--model", "{m_list}"), 2, "model.json", "expected a json object"),
    C("gen-model-json-broken", _gen("--model", "{m_badjson}"), 2, "model.json", "not valid json"),
    C("gen-model-width", _gen("--model", "{m_width}"), 2, "idgc.safetensors", "do not fit", "width 128"),
    C("gen-model-hand", _gen("--model", "{m_hand}"), 2, "model.json", "allegro"),
    C("gen-model-unknown-hand", _gen("--model", "{m_nohand}"), 2, "robot9", "not a hand"),
    C("gen-model-missing-weights", _gen("--model", "{m_missing}"), 2, "idgc.safetensors is missing"),
    C("gen-model-no-idgc", _gen("--model", "{m_noidgc}"), 2, "no 'idgc' entry"),
    C("gen-model-config-type", _gen("--model", "{m_config}"), 2, "model.json", "'config'"),
    C("gen-model-absent", _gen("--model", "{out}/nomodel"), 2, "--model", "does not exist"),
    C("gen-run-empty", _gen("--run", "{run_empty}"), 2, "no idgc/ folder"),
    # --- evaluate-grasps ----------------------------------------------------------------------------------------
    C("eg-objects-no-meta", "evaluate-grasps {rec_good_x1} --objects {no_meta}", 2, "not an oakink shape folder"),
    C("eg-objects-empty-meta", "evaluate-grasps {rec_good_x1} --objects {empty_meta}", 2, "lists no objects"),
    C("eg-objects-bad-meta", "evaluate-grasps {rec_good_x1} --objects {bad_meta}", 2, "not valid json"),
    C("eg-objects-absent", "evaluate-grasps {rec_good_x1} --objects {out}/none", 2, "--objects", "does not exist"),
    C("eg-records-empty", "evaluate-grasps {rec_empty} --objects {obj_good} --out {out}/e.json", 2, "holds no records"),
    C(
        "eg-records-dict",
        "evaluate-grasps {rec_dict} --objects {obj_good} --out {out}/e.json",
        2,
        "expected a json list",
    ),
    C("eg-records-broken", "evaluate-grasps {rec_broken} --objects {obj_good} --out {out}/e.json", 2, "not valid json"),
    C("eg-records-latin1", "evaluate-grasps {rec_latin1} --objects {obj_good} --out {out}/e.json", 2, "not utf-8"),
    C(
        "eg-records-no-grasp",
        "evaluate-grasps {rec_no_grasp} --objects {obj_good} --out {out}/e.json",
        2,
        "none of the 1 records",
        "missing field `dex_grasp`",
    ),
    C(
        "eg-records-27",
        "evaluate-grasps {rec_27} --objects {obj_good} --out {out}/e.json",
        2,
        "27 numbers, expected 28",
    ),
    C(
        "eg-records-29",
        "evaluate-grasps {rec_29} --objects {obj_good} --out {out}/e.json",
        2,
        "29 numbers, expected 28",
    ),
    C("eg-records-nan", "evaluate-grasps {rec_nan} --objects {obj_good} --out {out}/e.json", 2, "non-finite"),
    C(
        "eg-records-strings",
        "evaluate-grasps {rec_strings} --objects {obj_good} --out {out}/e.json",
        2,
        "must be a list of numbers",
    ),
    C(
        "eg-records-number",
        "evaluate-grasps {rec_number} --objects {obj_good} --out {out}/e.json",
        2,
        "must be a list of numbers",
    ),
    C(
        "eg-records-not-objects",
        "evaluate-grasps {rec_strs} --objects {obj_good} --out {out}/e.json",
        2,
        "expected a json object",
    ),
    C(
        "eg-records-empty-obj-id",
        "evaluate-grasps {rec_empty_obj} --objects {obj_good} --out {out}/e.json",
        2,
        "obj_id",
        "non-empty string",
    ),
    C(
        "eg-unknown-obj",
        "evaluate-grasps {rec_unknown_obj} --objects {obj_good} --out {out}/e.json",
        2,
        "'nope' is not in",
    ),
    C(
        "eg-other-hand",
        "evaluate-grasps {rec_good_x1} --hand allegro --objects {obj_good} --out {out}/e.json",
        2,
        "expected 22",
        "shadow grasps",
        "--hand shadow",
    ),
    C(
        "eg-hand-unknown",
        "evaluate-grasps {rec_good_x1} --hand potato --objects {obj_good} --out {out}/e.json",
        2,
        "unknown hand",
        "potato",
    ),
    C(
        "eg-wrist-far",
        "evaluate-grasps {rec_far} --objects {obj_good} --out {out}/e.json",
        2,
        "wrist 43.0 m",
        "millimetres",
    ),
    C(
        "eg-joints-degrees",
        "evaluate-grasps {rec_degrees} --objects {obj_good} --out {out}/e.json",
        2,
        "radians",
        "degrees",
    ),
    C("eg-values-huge", "evaluate-grasps {rec_huge} --objects {obj_good} --out {out}/e.json", 2, "1e+30"),
    C(
        "eg-object-mm",
        "evaluate-grasps {rec_good_x1} --objects {obj_mm} --out {out}/e.json",
        2,
        "implausible",
        "millimetres",
    ),
    C("eg-object-tiny", "evaluate-grasps {rec_good_x1} --objects {obj_tiny} --out {out}/e.json", 2, "implausible"),
    C("eg-object-empty", "evaluate-grasps {rec_good_x1} --objects {obj_empty} --out {out}/e.json", 2, "mesh is empty"),
    C("eg-object-nan", "evaluate-grasps {rec_good_x1} --objects {obj_nan} --out {out}/e.json", 2, "non-finite"),
    C("eg-object-binary", "evaluate-grasps {rec_good_x1} --objects {obj_binary} --out {out}/e.json", 2, "binary data"),
    C("eg-object-sheet", "evaluate-grasps {rec_good_x1} --objects {obj_sheet} --out {out}/e.json", 2, "not closed"),
    C(
        "eg-object-open-none",
        "evaluate-grasps {rec_good_x1} --objects {obj_open} --repair none --out {out}/e.json",
        2,
        "not closed",
        "--repair auto",
    ),
    C(
        "eg-object-no-mesh",
        "evaluate-grasps {rec_good_x1} --objects {obj_missing_mesh} --out {out}/e.json",
        2,
        "no .obj/.ply mesh",
    ),
    C(
        "eg-out-is-input",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --out {rec_good_x1}",
        2,
        "is the grasps file",
    ),
    C(
        "eg-out-under-file",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --out {afile}/e.json",
        2,
        "is a file, not a folder",
    ),
    C(
        "eg-out-unwritable",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --out {unwritable}/e.json",
        2,
        "cannot write",
    ),
    C("eg-out-dir", "evaluate-grasps {rec_good_x1} --objects {obj_good} --out {out}", 2, "--out", "is a directory"),
    C("eg-out-suffix", "evaluate-grasps {rec_good_x1} --objects {obj_good} --out {out}/e.txt", 2, "expected a .json"),
    C("eg-protocol-old", "evaluate-grasps {rec_good_x1} --objects {obj_good} --protocol gravity6", 2, "--protocol"),
    C("eg-workers-zero", "evaluate-grasps {rec_good_x1} --objects {obj_good} --workers 0", 2, "--workers"),
    C(
        "eg-config-absent",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --config {out}/x.toml",
        2,
        "--config",
        "does not exist",
    ),
    C(
        "eg-config-broken",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --config {bad_sim_toml}",
        2,
        "bad_sim.toml",
    ),
    C(
        "eg-settle-set-form",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --settle-set iterations",
        2,
        "key=value",
    ),
    C(
        "eg-settle-set-key",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --settle-set iteratoins=5",
        2,
        "iteratoins",
    ),
    C("eg-settle-seed", "evaluate-grasps {rec_good_x1} --objects {obj_good} --settle-seed -1", 2, "--settle-seed"),
    C("eg-grasps-absent", "evaluate-grasps {out}/none.json --objects {obj_good}", 2, "grasps", "does not exist"),
    C("eg-grasps-dir", "evaluate-grasps {out} --objects {obj_good}", 2, "grasps", "directory"),
    C(
        "eg-decomposition",
        "evaluate-grasps {rec_good_x1} --objects {obj_good} --decomposition vhacd",
        2,
        "--decomposition",
    ),
    # --- evaluate-model -----------------------------------------------------------------------------------------
    C("em-data-empty", "evaluate-model --data {data_empty} --no-sim", 2, "no test.json"),
    C("em-data-dict", "evaluate-model --data {data_dict} --no-sim", 2, "expected a json list"),
    C("em-data-latin1", "evaluate-model --data {data_latin1} --no-sim", 2, "not utf-8"),
    C("em-data-emptylist", "evaluate-model --data {data_emptylist} --no-sim", 2, "holds no records"),
    C("em-data-broken", "evaluate-model --data {data_broken} --no-sim", 2, "not valid json"),
    C(
        "em-objects-not-shapes",
        "evaluate-model --data {toy} --objects {no_meta} --no-sim",
        2,
        "not an oakink shape folder",
    ),
    C("em-out-is-input", "evaluate-model --data {toy} --no-sim --out {toy_test}", 2, "is the dataset file"),
    C("em-out-under-file", "evaluate-model --data {toy} --no-sim --out {afile}/s.json", 2, "is a file, not a folder"),
    C("em-out-dir", "evaluate-model --data {toy} --no-sim --out {out}", 2, "--out", "is a directory"),
    C("em-out-suffix", "evaluate-model --data {toy} --no-sim --out {out}/s.csv", 2, "expected a .json"),
    C("em-model-empty", "evaluate-model --data {toy} --no-sim --model {m_empty}", 2, "empty"),
    C("em-model-width", "evaluate-model --data {toy} --no-sim --model {m_width}", 2, "do not fit"),
    C(
        "em-model-and-run",
        "evaluate-model --data {toy} --no-sim --model {m_width} --run {run_empty}",
        2,
        "--model or --run",
    ),
    C("em-steps-past", "evaluate-model --data {toy} --no-sim --steps 1000", 2, "--steps", "100 diffusion steps"),
    C("em-steps-ddpm", "evaluate-model --data {toy} --no-sim --sampler ddpm --steps 5", 2, "ddpm"),
    C("em-candidates-few", "evaluate-model --data {toy} --no-sim -n 8 --candidates 2", 2, "--candidates"),
    C("em-seed-negative", "evaluate-model --data {toy} --no-sim --seed -1", 2, "--seed"),
    C("em-n-one", "evaluate-model --data {toy} --no-sim -n 1", 2, "-n"),
    C("em-n-memory", "evaluate-model --data {toy} --no-sim -n 100000000", 2, "grasps per query", "memory"),
    C("em-refine-big", "evaluate-model --data {toy} --no-sim --refine-step 5", 2, "--refine-step"),
    C("em-eta-nan", "evaluate-model --data {toy} --no-sim --eta nan", 2, "--eta"),
    C("em-relax-rounds-alone", "evaluate-model --data {toy} --no-sim --relax-rounds 2", 2, "--relax"),
    C("em-swap-both", "evaluate-model --data {toy} --no-sim --no-swap --swap-queries 3", 2, "--no-swap"),
    C("em-settle-set", "evaluate-model --data {toy} --no-sim --settle-set junk", 2, "key=value"),
    C("em-sim-stage-no-sim", "evaluate-model --data {toy} --no-sim --sim-stage idgc", 2, "--no-sim"),
    C("em-sim-stage-bad", "evaluate-model --data {toy} --sim-stage qgc", 2, "--sim-stage"),
    C("em-selection-alone", "evaluate-model --data {toy} --no-sim --selection energy", 2, "--candidates"),
    C("em-protocol-old", "evaluate-model --data {toy} --protocol fc", 2, "--protocol"),
    C("em-data-absent", "evaluate-model --data {out}/nodata --no-sim", 2, "--data", "does not exist"),
    # --- data ---------------------------------------------------------------------------------------------------
    C("stats-empty", "data stats {data_empty}", 2, "no train/test record files"),
    C("stats-latin1", "data stats {data_latin1}", 2, "not utf-8"),
    C("stats-dict", "data stats {data_dict}", 2, "expected a json list"),
    C("stats-out-jpg", "data stats {toy} --out {out}/s.jpg", 2, "expected a .png"),
    C("stats-out-under-file", "data stats {toy} --out {afile}/s.png", 2, "is a file, not a folder"),
    C("verify-no-summary", "data verify {data_nosummary} --no-sim", 2, "build_summary.json"),
    C("verify-no-test", "data verify {data_notest} --no-sim", 2, "test.json"),
    C("verify-objects", "data verify {data_noobjects} --no-sim", 2, "not an oakink shape folder"),
    C("verify-limit-zero", "data verify {toy} --limit 0", 2, "--limit"),
    C("verify-broken", "data verify {data_broken} --no-sim", 2, "not valid json"),
    C("dobjects-category", "data objects --preset tiny --categories spaceship --out {out}/o", 2, "unknown categories"),
    C("dobjects-out-file", "data objects --preset tiny --out {afile}", 2, "--out", "is a file"),
    C("dobjects-seed", "data objects --preset tiny --seed -5 --out {out}/o", 2, "--seed"),
    C("dobjects-preset", "data objects --preset huge --out {out}/o", 2, "--preset"),
    C("build-shard-order", "data build --preset tiny --shard 3/2 --out {out}/b", 2, "shard"),
    C("build-shard-word", "data build --preset tiny --shard half --out {out}/b", 2, "i/n"),
    C("build-category", "data build --preset tiny --categories nope --out {out}/b", 2, "unknown categories"),
    C("build-out-file", "data build --preset tiny --out {afile}", 2, "--out", "is a file"),
    C("build-seed-huge", "data build --preset tiny --seed 1099511627776 --out {out}/b", 2, "--seed"),
    C("build-hand", "data build --preset tiny --hand mano --out {out}/b", 2, "--hand"),
    C("filter-scores-form", "data filter {toy} --scores train --out {out}/f", 2, "expected split=file"),
    C("filter-scores-missing", "data filter {toy} --scores train={out}/none.json --out {out}/f", 2, "no such file"),
    C("filter-scores-broken", "data filter {toy} --scores train={scores_broken} --out {out}/f", 2, "not valid json"),
    C("filter-out-is-root", "data filter {toy} --scores train={rec_good_x1} --out {toy}", 2, "holds the dataset"),
    C(
        "filter-root-empty",
        "data filter {data_empty} --scores train={rec_good_x1} --out {out}/f",
        2,
        "no train/test record files",
    ),
    # --- train / export -----------------------------------------------------------------------------------------
    C("train-out-file", "train idgc --data {toy} --config toy --out {afile}", 2, "--out", "is a file"),
    C("train-out-unwritable", "train idgc --data {toy} --config toy --out {unwritable}/run", 2, "cannot write"),
    C("train-device", "train idgc --data {toy} --config toy --out {out}/r --device potato", 2, "not a device"),
    C("train-data-empty", "train idgc --data {data_empty} --config toy --out {out}/r", 2, "no train/test record files"),
    C("train-data-latin1", "train all --data {data_latin1} --config toy --out {out}/r", 2, "not utf-8"),
    C(
        "train-data-record",
        "train all --data {data_badrecord} --config toy --out {out}/r",
        2,
        "missing field `dex_grasp`",
    ),
    C(
        "train-idgc-data-record",
        "train idgc --data {data_badrecord} --config toy --out {out}/r",
        2,
        "missing field `dex_grasp`",
    ),
    C("train-config-absent", "train idgc --data {toy} --config {out}/none.toml --out {out}/r", 2, "none.toml"),
    C("train-config-lr", "train idgc --data {toy} --config {bad_lr} --out {out}/r", 2, "idgc.optim.lr"),
    C(
        "train-objects",
        "train idgc --data {toy} --objects {no_meta} --config toy --out {out}/r",
        2,
        "not an oakink shape folder",
    ),
    C("train-init", "train all --data {toy} --config toy --init {out}/nothing --out {out}/r", 2, "--init"),
    C("train-max-steps", "train all --data {toy} --config toy --max-steps 0 --out {out}/r", 2, "--max-steps"),
    C("train-workers", "train all --data {toy} --config toy --num-workers -1 --out {out}/r", 2, "--num-workers"),
    C("train-qgc-idgc", "train qgc --data {toy} --config toy --idgc {out}/none --out {out}/r", 2, "--idgc"),
    C("export-no-idgc", "export {run_empty} --out {out}/m", 2, "no idgc/ folder"),
    C("export-out-run", "export {run_empty} --out {run_empty}", 2, "holds the run folder"),
    C("export-out-file", "export {run_empty} --out {afile}", 2, "--out", "is a file"),
    C("export-out-full", "export {run_empty} --out {dir_with_files}", 2, "holds other files"),
    C("export-max-mb", "export {run_empty} --out {out}/m --max-mb 0", 2, "--max-mb"),
    C("export-refine", "export {run_empty} --out {out}/m --refine-step 3", 2, "--refine-step"),
    C("export-dtype", "export {run_empty} --out {out}/m --dtype int8", 2, "--dtype"),
    C("train-export-guidance", "train export {run_empty} --out {out}/m --guidance-scale nan", 2, "--guidance-scale"),
    # --- hands --------------------------------------------------------------------------------------------------
    C("hands-show-unknown", "hands show nope --out {out}/h.png", 2, "unknown hand", "nope"),
    C("hands-show-jpg", "hands show shadow --out {out}/h.jpg", 2, "expected a .png"),
    C("hands-show-width-zero", "hands show shadow --out {out}/h.png --width 0", 2, "--width"),
    C("hands-show-width-huge", "hands show shadow --out {out}/h.png --width 100000", 2, "--width"),
    C("hands-show-seed", "hands show shadow --pose random --seed -1 --out {out}/h.png", 2, "--seed"),
    C("hands-show-under-file", "hands show shadow --out {afile}/h.png", 2, "is a file, not a folder"),
    C("hands-show-pose", "hands show shadow --pose flat --out {out}/h.png", 2, "--pose"),
    C("hands-export-unknown", "hands export nope --out {out}/h.xml", 2, "unknown hand"),
    C("hands-export-dir", "hands export shadow --out {out}", 2, "--out", "is a directory"),
    C("hands-export-suffix", "hands export shadow --out {out}/h.json", 2, "expected a .xml"),
    C("hands-gallery-file", "hands gallery --out {afile}", 2, "--out", "is a file"),
    # --- objects ------------------------------------------------------------------------------------------------
    C("omake-category", "objects make --categories spoon --out {out}/s", 2, "unknown categories"),
    C("omake-per-zero", "objects make --per-category 0 --out {out}/s", 2, "--per-category"),
    C("omake-per-huge", "objects make --per-category 100000 --out {out}/s", 2, "--per-category"),
    C("omake-out-file", "objects make --categories mug --out {afile}", 2, "--out", "is a file"),
    C("omake-seed", "objects make --categories mug --seed -1 --out {out}/s", 2, "--seed"),
    C("omake-blank", ["objects", "make", "--categories", " , ", "--out", "{out}/s"], 2, "no category"),
    C("oshow-missing", "objects show {out}/none.obj --out {out}/o.png", 2, "neither a mesh file"),
    C("oshow-jpg", "objects show {good} --out {out}/o.jpg", 2, "expected a .png"),
    C("oshow-scale", "objects show {good} --scale 0 --out {out}/o.png", 2, "--scale"),
    C("oshow-open-none", "objects show {opencyl} --repair none --out {out}/o.png", 2, "not closed"),
    C("oshow-mm", "objects show {mm} --out {out}/o.png", 2, "millimetres"),
    C("oshow-folder-scale", "objects show {shapes} --scale 2 --out {out}/o.png", 2, "--scale"),
    C("oshow-width", "objects show {good} --width 5000 --out {out}/o.png", 2, "--width"),
    C("oshow-root-id", "objects show nothing --root {shapes} --out {out}/o.png", 2, "'nothing' not in"),
    C("oshow-binary", "objects show {binary} --out {out}/o.png", 2, "binary data"),
    C("oshow-out-is-input", "objects show {good} --out {good}", 2, "is the mesh"),
    # --- synth human / retarget ---------------------------------------------------------------------------------
    C("human-objects", "synth human --objects {no_meta} --out {out}/h.json", 2, "not an oakink shape folder"),
    C("human-out-suffix", "synth human --objects {shapes} --out {out}/h.txt", 2, "expected a .json"),
    C("human-out-dir", "synth human --objects {shapes} --out {out}", 2, "--out", "is a directory"),
    C(
        "human-categories",
        "synth human --objects {shapes} --categories teapot --out {out}/h.json",
        2,
        "no object of categories",
    ),
    C("human-categories-unknown", "synth human --objects {shapes} --categories rocket --out {out}/h.json", 2, "rocket"),
    C(
        "human-intents-absent",
        "synth human --objects {shapes} --intents {out}/i.toml --out {out}/h.json",
        2,
        "--intents",
        "does not exist",
    ),
    C(
        "human-intents-broken",
        "synth human --objects {shapes} --intents {bad_intents} --out {out}/h.json",
        2,
        "intents.toml",
    ),
    C(
        "human-grasps-zero",
        "synth human --objects {shapes} --grasps-per-object 0 --out {out}/h.json",
        2,
        "--grasps-per-object",
    ),
    C(
        "human-grasps-huge",
        "synth human --objects {shapes} --grasps-per-object 100000 --out {out}/h.json",
        2,
        "--grasps-per-object",
    ),
    C(
        "human-candidates-huge",
        "synth human --objects {shapes} --candidates 1000000 --out {out}/h.json",
        2,
        "--candidates",
    ),
    C("human-old-broken", "synth human --objects {shapes} --out {synth_old_broken}", 2, "not valid json"),
    C("retarget-broken", "retarget {human_broken} --hand leap --out {out}/r.json", 2, "not valid json"),
    C("retarget-empty", "retarget {human_empty} --hand leap --out {out}/r.json", 2, "non-empty json list"),
    C(
        "retarget-out-is-input",
        "retarget {human_broken} --hand leap --out {human_broken}",
        2,
        "is the human grasps file",
    ),
    C("retarget-hand", "retarget {human_empty} --hand mano --out {out}/r.json", 2, "--hand"),
    C(
        "retarget-objects",
        "retarget {human_nokeys} --hand leap --objects {no_meta} --out {out}/r.json",
        2,
        "not an oakink shape folder",
    ),
    C(
        "retarget-mano-absent",
        "retarget {human_nokeys} --hand leap --mano-model {out}/m.pkl --out {out}/r.json",
        2,
        "--mano-model",
        "no such file",
    ),
    C("retarget-no-keypoints", "retarget {human_nokeys} --hand leap --out {out}/r.json", 2, "record 0"),
    # --- the group ----------------------------------------------------------------------------------------------
    C("no-such-command", "grasp-everything", 2, "no such command"),
    C("bad-top-option", "--colour generate", 2, "no such option"),
]


# ----- running a case ------------------------------------------------------------------------------------------
@dataclass
class Result:
    """What a case printed, its exit code, and a traceback if one escaped main()."""

    code: int | None
    out: str
    err: str
    escaped: str | None


def expand(case: Case, env: dict[str, str], out_dir: Path) -> list[str]:
    """The case's argv with `{name}` fields filled from env and `{out}` by `out_dir`."""
    fields = {**env, "out": str(out_dir)}
    return [a.format(**fields) if "{" in a else a for a in case.argv]


def run_case(case: Case, env: dict[str, str], out_dir: Path) -> Result:
    """Run one case through `dexgys.cli.main.main`, in-process, capturing what it prints."""
    from dexgys.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    escaped, code = None, None
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(expand(case, env, out_dir))
        except BaseException:  # the test must see any exception main() let out (a traceback)
            escaped = traceback.format_exc()
    return Result(code, out.getvalue(), err.getvalue(), escaped)


def snapshot(*roots: Path) -> set[str]:
    """Every file and folder under `roots` (to tell that a case left nothing behind)."""
    found: set[str] = set()
    for r in roots:
        for dirpath, dirnames, filenames in os.walk(r):
            found.update(os.path.join(dirpath, n) for n in dirnames + filenames)
    return found


def problems(case: Case, res: Result) -> list[str]:
    """What is wrong with a case's result (empty: it behaved)."""
    bad = []
    text = res.out + res.err
    if res.escaped:
        bad.append(f"exception escaped main():\n{res.escaped}")
    if "Traceback" in text:
        bad.append(f"a traceback was printed:\n{text}")
    if "internal error" in text:
        bad.append(f"an internal error (a bug) instead of an input error: {res.err.strip()}")
    if res.code != case.code:
        bad.append(f"exit code {res.code}, expected {case.code}; stderr: {res.err.strip()[-500:]}")
    errors = [ln for ln in res.err.splitlines() if ln.startswith("error:")]
    if len(errors) != 1:
        bad.append(f"{len(errors)} error lines, expected one: {res.err.strip()[-500:]}")
    else:
        line = errors[0].lower()
        missing = [n for n in case.needles if n not in line]
        if missing:
            bad.append(f"the error line does not say {missing}: {errors[0]}")
        if res.err.rstrip().splitlines()[-1] != errors[0]:
            bad.append(f"the error is not the last line of stderr: {res.err.strip()[-500:]}")
    return bad


def sweep(root: Path) -> list[str]:
    """Run every case in this interpreter; one line per case that printed a traceback or raised."""
    env = build_env(root / "env")
    failures = []
    for k, case in enumerate(CASES):
        out_dir = root / "out" / f"{k:03d}"
        out_dir.mkdir(parents=True)
        res = run_case(case, env, out_dir)
        text = res.out + res.err + (res.escaped or "")
        if res.escaped or "Traceback" in text or "internal error" in text:
            failures.append(f"{case.id}: {text.strip()[-400:]}")
    return failures


if __name__ == "__main__":
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="dexgys-corpus-") as tmp:
        bad = sweep(Path(tmp))
    print(json.dumps({"cases": len(CASES), "tracebacks": bad}))
    sys.exit(1 if bad else 0)
