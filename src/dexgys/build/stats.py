"""Summary statistics of a DexGYSNet-format dataset folder, and a figure of them."""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from dexgys.data.dataset import EXTRAS_FILE, SPLIT_FILES, record_key
from dexgys.data.records import ACTIONS, RecordError, read_records
from dexgys.viz.render import save_png

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

_WORD = re.compile(r"[a-z]+")


def _split_files(root: Path) -> dict[str, Path]:
    found = {}
    for split in ("train", "test", "val"):
        for pattern in SPLIT_FILES:
            p = root / pattern.format(split=split)
            if p.is_file():
                found[split] = p
                break
    if not found:
        raise RecordError(
            f"{root}: no train/test record files ({', '.join(p.format(split='train') for p in SPLIT_FILES)})"
        )
    return found


def dataset_stats(root: str | Path) -> dict[str, Any]:
    """Counts by split, category, intent and hand; guidance length and vocabulary; quality summary."""
    root = Path(root)
    out: dict[str, Any] = {"root": str(root), "splits": {}}
    cats: Counter = Counter()
    intents: Counter = Counter()
    hands: Counter = Counter()
    lengths: list[int] = []
    vocab: Counter = Counter()
    objects: set[str] = set()
    quality: dict[str, list[float]] = {"success": [], "max_penetration": [], "q1": []}
    for split, path in _split_files(root).items():
        recs = read_records(path)
        extras_path = root / EXTRAS_FILE.format(split=split)
        extras = json.loads(extras_path.read_text()) if extras_path.is_file() else {}
        out["splits"][split] = len(recs)
        for r in recs:
            cats[r.cate_id] += 1
            intents[ACTIONS.get(r.action_id, r.action_id)] += 1
            objects.add(r.obj_id)
            words = _WORD.findall(r.guidance.lower())
            lengths.append(len(words))
            vocab.update(words)
            ex = extras.get(record_key(r), {})
            hands[ex.get("hand", r.extra.get("hand", "unknown"))] += 1
            for k in quality:
                v = ex.get("metrics", {}).get(k)
                if v is not None:
                    quality[k].append(float(v))
    lens = np.array(lengths) if lengths else np.zeros(1)
    out.update(
        records=sum(out["splits"].values()),
        objects=len(objects),
        categories=dict(sorted(cats.items())),
        intents=dict(sorted(intents.items())),
        hands=dict(sorted(hands.items())),
        guidance_words={
            "mean": float(lens.mean()),
            "min": int(lens.min()),
            "max": int(lens.max()),
            "vocabulary": len(vocab),
        },
        top_words=vocab.most_common(20),
        quality={k: {"n": len(v), "mean": float(np.mean(v)) if v else None} for k, v in quality.items()},
    )
    return out


def format_stats(stats: dict[str, Any]) -> str:
    """The statistics as a short text report."""
    lines = [
        f"{stats['root']}: {stats['records']} records, {stats['objects']} objects",
        "splits: " + ", ".join(f"{k} {v}" for k, v in stats["splits"].items()),
        "hands: " + ", ".join(f"{k} {v}" for k, v in stats["hands"].items()),
        "intents: " + ", ".join(f"{k} {v}" for k, v in stats["intents"].items()),
        "categories: " + ", ".join(f"{k} {v}" for k, v in stats["categories"].items()),
    ]
    g = stats["guidance_words"]
    lines.append(f"guidance: {g['mean']:.1f} words on average ({g['min']}-{g['max']}), vocabulary {g['vocabulary']}")
    q = stats["quality"]
    parts = []
    if q["success"]["n"]:
        parts.append(f"success {100 * q['success']['mean']:.1f}%")
    if q["max_penetration"]["n"]:
        parts.append(f"mean max penetration {100 * q['max_penetration']['mean']:.3f} cm")
    if q["q1"]["n"]:
        parts.append(f"mean Q1 {q['q1']['mean']:.3f}")
    lines.append("quality: " + (", ".join(parts) if parts else "no metrics in the extras files"))
    return "\n".join(lines)


def plot_stats(stats: dict[str, Any], path: str | Path) -> Path:
    """A PNG with the category, intent and guidance-length distributions (written atomically)."""
    import matplotlib  # local: a costly import only the plot needs; the backend must be set before pyplot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # local: after matplotlib.use

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), dpi=100)
    c = stats["categories"]
    axes[0].barh(list(c), list(c.values()), color="#3b7dd8")
    axes[0].set_title("records per category")
    i = stats["intents"]
    axes[1].bar(list(i), list(i.values()), color="#e58a2b")
    axes[1].set_title("records per intent")
    top = stats["top_words"][:12]
    axes[2].barh([w for w, _ in top][::-1], [n for _, n in top][::-1], color="#4a9a4a")
    axes[2].set_title(f"most common guidance words (vocabulary {stats['guidance_words']['vocabulary']})")
    fig.tight_layout()
    fig.canvas.draw()
    canvas = cast("FigureCanvasAgg", fig.canvas)  # matplotlib.use("Agg") above
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return save_png(image, path)
