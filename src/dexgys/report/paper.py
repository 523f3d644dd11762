"""The paper's Tables 1, 2 and 5 from trained models: one evaluation per model, Markdown tables, a figure.

`paper_report(data, runs, out)` looks for one model per needed name under RUNS (an exported model folder, or a
`dexgys train all` run folder), evaluates each one once with `dexgys.inference.evaluate.evaluate_model` on the
same test queries (score files under OUT/scores/, reused when present, with a query log while one runs, so a
killed report resumes), and writes OUT/tables.md (each table in the paper's layout, with the paper's published
numbers beside ours) and OUT/cd_vs_success.png. A model that is missing is listed with the config that trains it.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from dexgys.atomic import write_json_atomic, write_text_atomic
from dexgys.errors import DexgysError
from dexgys.inference.evaluate import EvalConfig, evaluate_model
from dexgys.inference.generator import Generator
from dexgys.inference.query_log import partial_path
from dexgys.models.checkpoint import MODEL_FILE


class ReportError(DexgysError, RuntimeError):
    """A report cannot be made (no data, an unreadable score file)."""


@dataclass(frozen=True)
class Model:
    """A model a table needs: its folder name under RUNS, the config that trains it, how it is sampled."""

    name: str
    config: str
    sampler: str = "ddim"


@dataclass(frozen=True)
class Row:
    """One table row: which model's which stage, and the paper's numbers for it."""

    title: str
    model: str
    stage: str  # "idgc" (the generator's grasps) or "idgc+qgc"
    paper: dict[str, float] = field(default_factory=dict)


MODELS = {
    m.name: m
    for m in (
        Model("dexgysgrasp", "cpu_default"),
        Model("graspcvae", "graspcvae_cpu"),
        Model("grasptta", "grasptta_cpu"),
        Model("scenediffuser", "scenediffuser_cpu", sampler="ddpm"),  # the release's guided ancestral sampler
        Model("dgtr", "dgtr_cpu"),
        Model("idgc_pen100", "idgc_pen100_cpu"),
        Model("idgc_tta", "idgc_tta_pretrained_cpu --init pretrained"),
        Model("graspcvae_nopen_qgc", "graspcvae_nopen_qgc_cpu"),
        Model("scenediffuser_nopen_qgc", "scenediffuser_nopen_qgc_cpu", sampler="ddpm"),
    )
}

# Our score keys, the paper's column names (its units: CD and Con. as published, Pen. in cm, dt cm, dr/dq deg).
COLUMNS = (
    ("fid_dexgys", "FID"),
    ("pfid_dexgys", "P-FID"),
    ("cd_cm2", "CD"),
    ("con", "Con."),
    ("success", "Success"),
    ("q1", "Q1"),
    ("pen_cm", "Pen."),
    ("div_translation_cm", "dt"),
    ("div_rotation_deg", "dr"),
    ("div_joints_deg", "dq"),
)
_T1 = (
    "fid_dexgys",
    "pfid_dexgys",
    "cd_cm2",
    "con",
    "success",
    "q1",
    "pen_cm",
    "div_translation_cm",
    "div_rotation_deg",
    "div_joints_deg",
)


def _p(*values: float | None, keys: tuple[str, ...] = _T1) -> dict[str, float]:
    """The paper's numbers of one row, keyed by our score names."""
    return {k: v for k, v in zip(keys, values) if v is not None}


_T2 = ("cd_cm2", "con", "q1", "pen_cm", "div_translation_cm", "div_rotation_deg", "div_joints_deg")
_T5 = ("cd_cm2", "con", "q1", "pen_cm", "div_translation_cm")
# The paper's numbers (Tables 1, 2 and 5 of the NeurIPS 2024 paper; ../shared/NOTES.md section 6).
TABLES: dict[str, tuple[str, tuple[str, ...], tuple[Row, ...]]] = {
    "1": (
        "Table 1: comparison with the state of the art",
        _T1,
        (
            Row(
                "GraspCVAE",
                "graspcvae",
                "idgc",
                _p(31.26, 29.02, 3.138, 0.096, 0.2912, 0.054, 0.551, 0.179, 1.762, 0.179),
            ),
            Row(
                "GraspTTA",
                "grasptta",
                "idgc",
                _p(35.41, 33.15, 12.19, 0.111, 0.4346, 0.071, 0.188, 2.111, 6.150, 3.869),
            ),
            Row(
                "SceneDiffuser",
                "scenediffuser",
                "idgc",
                _p(20.44, 7.932, 1.679, 0.045, 0.6224, 0.083, 0.253, 0.346, 3.455, 0.387),
            ),
            Row("DGTR", "dgtr", "idgc", _p(23.31, 15.77, 2.895, 0.078, 0.5191, 0.078, 0.163, 2.037, 14.01, 4.299)),
            Row(
                "DexGYSGrasp",
                "dexgysgrasp",
                "idgc+qgc",
                _p(6.538, 5.595, 1.198, 0.036, 0.6331, 0.083, 0.223, 6.118, 55.68, 6.118),
            ),
        ),
    ),
    "2": (
        "Table 2: progressive components and losses",
        _T2,
        (
            Row(
                "IDGC (lambda_pen = 0)",
                "dexgysgrasp",
                "idgc",
                _p(1.276, 0.028, 0.024, 0.534, 5.710, 54.75, 7.741, keys=_T2),
            ),
            Row(
                "IDGC (lambda_pen = 100)",
                "idgc_pen100",
                "idgc",
                _p(4.009, 0.067, 0.072, 0.175, 2.701, 38.27, 3.785, keys=_T2),
            ),
            Row(
                "IDGC (lambda_pen = 0) + TTA",
                "idgc_tta",
                "idgc",
                _p(20.09, 0.102, 0.057, 0.178, 4.849, 51.91, 8.479, keys=_T2),
            ),
            Row(
                "IDGC (lambda_pen = 0) + QGC",
                "dexgysgrasp",
                "idgc+qgc",
                _p(1.198, 0.036, 0.083, 0.223, 6.118, 55.68, 6.118, keys=_T2),
            ),
        ),
    ),
    "5": (
        "Table 5: QGC as a plug-in",
        _T5,
        (
            Row("GraspCVAE", "graspcvae", "idgc", _p(3.138, 0.096, 0.054, 0.551, 0.179, keys=_T5)),
            Row("+ w/o L_pen", "graspcvae_nopen_qgc", "idgc", _p(2.638, 0.090, 0.005, 0.921, 0.266, keys=_T5)),
            Row("+ QGC", "graspcvae_nopen_qgc", "idgc+qgc", _p(2.425, 0.056, 0.074, 0.261, 0.315, keys=_T5)),
            Row("SceneDiffuser", "scenediffuser", "idgc", _p(1.679, 0.045, 0.083, 0.225, 0.346, keys=_T5)),
            Row("+ w/o L_pen", "scenediffuser_nopen_qgc", "idgc", _p(1.511, 0.041, 0.019, 0.488, 6.323, keys=_T5)),
            Row("+ QGC", "scenediffuser_nopen_qgc", "idgc+qgc", _p(1.495, 0.040, 0.082, 0.241, 6.015, keys=_T5)),
        ),
    ),
}


def find_model(runs: Path, name: str) -> Path | None:
    """RUNS/NAME when it is a model folder (model.json) or a run folder (idgc/), else None."""
    path = runs / name
    if (path / MODEL_FILE).is_file() or (path / "idgc").is_dir():
        return path
    return None


def load_generator(path: Path) -> Any:
    """The Generator of a model folder or of a run folder."""
    return Generator.from_pretrained(path) if (path / MODEL_FILE).is_file() else Generator.from_run(path)


def _last_wall(metrics: Path) -> float | None:
    """The last `wall_s` of a trainer folder's metrics.csv (the stage's training time), or None."""
    if not metrics.is_file():
        return None
    with metrics.open(newline="") as f:
        raw = [row.get("wall_s") for row in csv.DictReader(f)]
    walls = [float(w) for w in raw if w]
    return walls[-1] if walls else None


def training_seconds(path: Path) -> float | None:
    """Training wall time (s, all stages) of a run folder, or of the run a model folder was exported from."""
    folders: list[Path] = []
    if (path / MODEL_FILE).is_file():
        doc = json.loads((path / MODEL_FILE).read_text())
        for stage in ("idgc", "qgc"):
            src = (doc.get(stage) or {}).get("source")
            if src:
                folders.append(Path(src).parent)
    else:
        folders = [path / "idgc", path / "qgc"]
    walls = [w for w in (_last_wall(f / "metrics.csv") for f in folders if f.is_dir()) if w is not None]
    return sum(walls) if walls else None


def score_file(out: Path, model: Model) -> Path:
    """Where a model's scores are kept."""
    return out / "scores" / f"{model.name}.json"


def evaluate_all(
    data: Path,
    runs: Path,
    out: Path,
    base: Any,
    names: list[str] | None = None,
    log: Callable[[str], None] = lambda s: None,
) -> dict[str, dict[str, Any] | None]:
    """Every needed model's scores (None where the model is missing); finished score files are reused.

    `base` is the EvalConfig every model is scored with (its sampler replaced by the model's own).
    """
    needed = names or sorted({r.model for _, _, rows in TABLES.values() for r in rows})
    scores: dict[str, dict[str, Any] | None] = {}
    for name in needed:
        model = MODELS[name]
        path = find_model(runs, name)
        f = score_file(out, model)
        if f.is_file():
            try:
                scores[name] = json.loads(f.read_text())
            except json.JSONDecodeError as exc:
                raise ReportError(f"{f}: not a score file ({exc.msg}); remove it to evaluate {name} again") from None
            log(f"{name}: reusing {f}")
            continue
        if path is None:
            scores[name] = None
            log(f"{name}: missing ({runs / name}); train it with --config {model.config} and export it there")
            continue
        cfg = replace(
            base,
            sampler=model.sampler,
            steps=None if model.sampler == "ddpm" else base.steps,
            eta=None if model.sampler == "ddpm" else base.eta,
        )
        log(f"{name}: evaluating {path}")
        f.parent.mkdir(parents=True, exist_ok=True)
        result = evaluate_model(load_generator(path), data, "test", cfg=cfg, checkpoint=partial_path(f))
        result["model"] = {
            "name": name,
            "path": str(path),
            "config": model.config,
            "train_command": f"dexgys train all --config {model.config} --data {data} --out RUN",
            "training_s": training_seconds(path),
        }
        write_json_atomic(f, result, indent=1)
        partial_path(f).unlink(missing_ok=True)
        scores[name] = result
    return scores


def _cell(key: str, ours: float | None, paper: float | None) -> str:
    """`ours (paper)`, success in percent."""
    pct = key == "success"
    fmt = (lambda v: f"{100 * v:.1f}%") if pct else (lambda v: f"{v:.3g}")
    a = "-" if ours is None else fmt(ours)
    return a if paper is None else f"{a} ({fmt(paper)})"


def format_tables(scores: dict[str, dict[str, Any] | None]) -> str:
    """The three tables in the paper's layout, ours with the paper's number in brackets."""
    names = dict(COLUMNS)
    lines = [
        "Each cell: this project's number (the paper's). CD here is the mean-reduced hand chamfer in cm^2 and",
        "FID / P-FID use this project's feature networks, so those columns compare only within this report;",
        "success is the first protocol of the evaluation.",
        "",
    ]
    for title, keys, rows in TABLES.values():
        lines += [
            f"## {title}",
            "",
            "| method | " + " | ".join(names[k] for k in keys) + " |",
            "| --- |" + " --- |" * len(keys),
        ]
        for r in rows:
            res = scores.get(r.model)
            stage = (res or {}).get("stages", {}).get(r.stage) if res else None
            cells = [_cell(k, None if stage is None else stage.get(k), r.paper.get(k)) for k in keys]
            note = "" if stage is not None else " (not run)"
            lines.append(f"| {r.title}{note} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Models", "", "| name | config | model | training (h) | sampling |", "| --- | --- | --- | --- | --- |"]
    for name, res in sorted(scores.items()):
        if res is None:
            continue
        m = res.get("model") or {}
        t = m.get("training_s")
        samp = res.get("sampling") or {}
        lines.append(
            f"| {name} | `{m.get('config', MODELS[name].config)}` | {m.get('path', '?')} | "
            f"{'-' if t is None else f'{t / 3600:.2f}'} | {samp.get('sampler', '?')} |"
        )
    lines.append("")
    missing = sorted(n for n, s in scores.items() if s is None)
    if missing:
        lines.append("Not run: " + ", ".join(f"{n} (`--config {MODELS[n].config}`)" for n in missing))
    return "\n".join(lines)


def cd_success_figure(scores: dict[str, dict[str, Any] | None], path: Path) -> Path | None:
    """CD against success, one point per Table 1 method (ours filled, the paper's hollow); None without data."""
    points = []
    for r in TABLES["1"][2]:
        stage = ((scores.get(r.model) or {}).get("stages") or {}).get(r.stage)
        if stage is not None and stage.get("success") is not None:
            points.append((r.title, stage["cd_cm2"], stage["success"], r.paper))
    if not points:
        return None
    import matplotlib  # only when a figure is drawn: a costly import the report's tables do not need

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # local: after matplotlib.use

    fig, ax = plt.subplots(figsize=(5, 4))
    for title, cd, success, _paper in points:
        ax.scatter([cd], [100 * success], label=title)
        ax.annotate(title, (cd, 100 * success), fontsize=8, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("CD (cm^2, lower is better)")
    ax.set_ylabel("success (%)")
    ax.set_title("Table 1: intent (CD) against success")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def paper_report(
    data: str | Path, runs: str | Path, out: str | Path, base: Any = None, log: Callable[[str], None] = lambda s: None
) -> dict[str, Any]:
    """Evaluate what the tables need (resumably) and write OUT/tables.md and OUT/cd_vs_success.png."""
    data, runs, out = Path(data), Path(runs), Path(out)
    if not (data / "test.json").is_file():
        raise ReportError(f"{data}: no test.json; --data must be a DexGYSNet-format dataset folder")
    if not runs.is_dir():
        raise ReportError(f"{runs}: no such folder (--runs holds one model folder per method)")
    base = base or EvalConfig()
    scores = evaluate_all(data, runs, out, base, log=log)
    text = format_tables(scores)
    write_text_atomic(out / "tables.md", f"# The paper's tables on {data}\n\n" + text + "\n")
    fig = cd_success_figure(scores, out / "cd_vs_success.png")
    return {
        "tables": str(out / "tables.md"),
        "figure": str(fig) if fig else None,
        "evaluated": sorted(n for n, s in scores.items() if s is not None),
        "missing": sorted(n for n, s in scores.items() if s is None),
        "config": asdict(base),
    }
