"""The DexGYSNet-format dataset builder: objects -> human grasps -> HOIR -> quality filter -> guidance -> files.

Every stage works per object and writes one file per object under `<out>/.work/<stage>/` atomically, so a
killed build resumes where it stopped with nothing lost or doubled, and `--shard i/n` splits the objects over
processes or machines. Every random step is seeded from (seed, object, stage), so results do not depend on
the order objects are processed in, on sharding, or on interruptions. The final files are assembled once
every object has passed every stage.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from dexgys.build.measured import measure_facts
from dexgys.config import from_dict, parse_toml
from dexgys.data.contacts import contact_info
from dexgys.data.dataset import EXTRAS_FILE, record_key
from dexgys.data.records import Record, atomic_write_json
from dexgys.errors import DexgysError
from dexgys.hands import load_hand
from dexgys.language import GraspFacts, grounded_guidance
from dexgys.language.guidance import brief_instruction, offline_guidance, record_seed
from dexgys.language.llm import LLMClient
from dexgys.language.words import contact_description
from dexgys.objects import categories, make_object
from dexgys.objects.decompose import DEFAULTS as COACD
from dexgys.objects.generator import object_id
from dexgys.objects.io import write_dataset
from dexgys.sim.config import default_config_path
from dexgys.sim.coupled import coupling_summary
from dexgys.sim.runner import GraspTask, evaluate_tasks
from dexgys.synthesis.hoir import HOIR, HOIRConfig, JointMapping
from dexgys.synthesis.human import HumanGraspSynthesizer, SynthesisConfig
from dexgys.synthesis.pipeline import ObjectStore, human_records, retarget_batch
from dexgys.synthesis.records import human_batch
from dexgys.synthesis.select import select_by_q1
from dexgys.synthesis.settle import ContactSettler, settle_preset

MAX_PENETRATION = 0.005  # m: the quality filter's bound (with simulated success)


# The contact settling of retargeted grasps in a build (why: its file, dexgys/synthesis/settle_presets/build.toml).
BUILD_SETTLE = settle_preset("build")
STAGES = ("human", "robot", "sim")
QUALITY = ("sim", "penetration")


class BuildError(DexgysError, RuntimeError):
    """The dataset could not be built (bad arguments, inconsistent work folder)."""


def _jsonable(stated: Mapping[str, object]) -> dict[str, Any]:
    """A `stated` dict with tuples and sets as sorted lists (JSON, stable across runs)."""
    out: dict[str, Any] = {}
    for k, v in stated.items():
        out[k] = sorted(v) if isinstance(v, (set, frozenset)) else list(v) if isinstance(v, tuple) else v
    return out


def passes_quality(metrics: dict[str, Any], quality: str = "sim") -> bool:
    """The quality filter on one grasp's stored metrics: penetration within the bound, and (for "sim") success."""
    if quality not in QUALITY:
        raise BuildError(f"quality must be one of {QUALITY}, got {quality!r}")
    pen = metrics.get("max_penetration")
    shallow = pen is not None and pen <= MAX_PENETRATION
    return shallow and (bool(metrics.get("success")) or quality == "penetration")


@dataclass(frozen=True)
class Preset:
    """Sizes of a build."""

    categories: int
    objects_per_category: int
    grasps_per_object: int


def _read_presets() -> dict[str, Preset]:
    """The build sizes of dexgys/build/build_presets.toml, by name, in the file's order."""
    source = "dexgys/build/build_presets.toml"
    text = resources.files("dexgys.build").joinpath("build_presets.toml").read_text()
    return {
        name: from_dict(Preset, table, source=source, name=name, error=BuildError)
        for name, table in parse_toml(text, source, BuildError).items()
    }


PRESETS = _read_presets()


@dataclass
class BuildConfig:
    """What to build and where."""

    out: Path
    hand: str = "shadow"
    preset: str = "small"
    seed: int = 0
    # The quality filter's success test (dexgys.sim.PROTOCOLS). dexgys-gravity6 (dexgys's rule, any of six
    # gravity directions) keeps about 45 % of the settled retargeted grasps; DexGraspBench's dgb-fc keeps 3-9 %,
    # too few to train on (docs/data.md): builds are filtered with the first and scored with both.
    protocol: str = "dexgys-gravity6"
    quality: str = "sim"  # "sim": success and penetration; "penetration": penetration only
    settle: bool = True  # contact settling after HOIR (dexgys.synthesis.settle)
    test_fraction: float = 0.2
    guidance: str = "grounded"  # "grounded" (measured facts, dexgys.language), "offline" (the
    # finger/part templates of builds before 2026-12-21) or "llm"
    human_oversample: int = 2  # human grasps synthesised per grasp kept (the best by Q1, per intent variant)
    categories: list[str] | None = None
    workers: int = 1
    shard: tuple[int, int] = (0, 1)
    extra: dict[str, Any] = field(default_factory=dict)

    def sizes(self) -> Preset:
        """The preset's sizes."""
        if self.human_oversample < 1:
            raise BuildError(f"human_oversample must be at least 1, got {self.human_oversample}")
        if self.preset not in PRESETS:
            raise BuildError(f"unknown preset {self.preset!r}; choose from {sorted(PRESETS)}")
        return PRESETS[self.preset]


def plan_objects(cfg: BuildConfig) -> list[tuple[str, int]]:
    """(category, seed) of every object of the build, in a fixed order."""
    sizes = cfg.sizes()
    cats = cfg.categories or categories()[: sizes.categories]
    unknown = [c for c in cats if c not in categories()]
    if unknown:
        raise BuildError(f"unknown categories {unknown}; known: {categories()}")
    return [(c, cfg.seed * 10_000 + k) for c in cats for k in range(sizes.objects_per_category)]


def write_objects(cfg: BuildConfig, folder: Path) -> list:
    """Make the build's objects and write those `folder` lacks as an OakInk-style shape folder; return them all.

    Objects are procedural and seeded, so this regenerates a build's `objects/` folder byte for byte: a
    dataset can be shipped as its JSON files alone.
    """
    objs = [make_object(c, s) for c, s in plan_objects(cfg)]
    meta = folder / "metaV2" / "object_id.json"
    have = set(json.loads(meta.read_text())) if meta.is_file() else set()
    missing = [o for o in objs if o.obj_id not in have]
    if missing:
        write_dataset(missing, folder)
    return objs


def stage_key(cfg: BuildConfig, stage: str) -> str:
    """A short hash of every setting a stage's files depend on (its own and the earlier stages').

    Each stage folder carries its key, so a build resumed after a setting changed redoes the stages it
    affects and never mixes files made with different settings.
    """
    return _stage_key(cfg.hand, cfg.human_oversample, cfg.settle, cfg.protocol, stage)


@functools.lru_cache(maxsize=64)
def _stage_key(hand: str, oversample: int, settle: bool, protocol: str, stage: str) -> str:
    intents = resources.files("dexgys.synthesis").joinpath("intents.toml").read_bytes()
    settings: dict[str, Any] = {
        "human": asdict(SynthesisConfig()),
        "oversample": oversample,
        "intents": hashlib.sha256(intents).hexdigest(),
    }
    if stage in ("robot", "sim"):
        settings["coacd"] = COACD  # settling and the simulator collide with the convex pieces
        mapping = JointMapping.load(hand)
        settings["hoir"] = asdict(mapping)
        settings["hoir_config"] = asdict(HOIRConfig(**mapping.hoir))
        # key(): asdict less the settling fields added since at their defaults, so the keys stay as they were.
        settings["settle"] = BUILD_SETTLE.key() if settle else None
    if stage == "sim":
        settings["protocol"] = protocol
        settings["sim_config"] = hashlib.sha256(default_config_path().read_bytes()).hexdigest()
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]


def _work(cfg: BuildConfig, stage: str, obj_id: str) -> Path:
    tag = f"{cfg.hand}-{cfg.preset}-{cfg.seed}" + ("" if cfg.settle else "-nosettle")
    # Verdicts depend on the protocol: each has its own folder, so switching protocols never mixes them.
    folder = f"sim-{cfg.protocol}" if stage == "sim" else stage
    return cfg.out / ".work" / tag / f"{folder}-{stage_key(cfg, stage)}" / f"{obj_id}.json"


def _read(path: Path) -> Any:
    return json.loads(path.read_text())


class DatasetBuilder:
    """Runs the pipeline for one BuildConfig; `run()` does this shard's share and assembles when complete."""

    def __init__(self, cfg: BuildConfig, progress: Callable[[str, int, int], None] | None = None) -> None:
        self.cfg = cfg
        self.progress = progress or (lambda stage, done, total: None)
        self.objects_dir = cfg.out / "objects"
        self._human: HumanGraspSynthesizer | None = None
        self._hoir: HOIR | None = None
        self._settler: ContactSettler | None = None

    # ----- stage helpers ------------------------------------------------------------------------------------
    def _objects(self) -> list:
        return write_objects(self.cfg, self.objects_dir)

    def _mine(self, objs: list) -> list:
        i, n = self.cfg.shard
        return [o for k, o in enumerate(objs) if k % n == i]

    def human(self, obj) -> list[dict[str, Any]]:
        """The human stage of one object: its synthesised grasps (the best by Q1 per intent variant)."""
        if self._human is None:
            self._human = HumanGraspSynthesizer()
        seed = record_seed(self.cfg.seed, obj.obj_id, "human") % (2**31)
        n = self.cfg.sizes().grasps_per_object
        records = human_records(self._human, obj, n * self.cfg.human_oversample, seed)
        if records:
            records = select_by_q1(self._human.hand, records, obj, n)
        # Through JSON, so a stage computed in memory equals one read back from its file.
        return json.loads(json.dumps(records))

    def robot(self, obj, human: list[dict[str, Any]]) -> list[list[float]]:
        """The robot stage of one object: HOIR of its human grasps, then contact settling."""
        if not human:
            return []
        if self._hoir is None:
            self._hoir = HOIR(self.cfg.hand)
        torch.manual_seed(record_seed(self.cfg.seed, obj.obj_id, "robot") % (2**31))
        batch = human_batch(human, _work(self.cfg, "human", obj.obj_id))
        cloud_seed = record_seed(self.cfg.seed, obj.obj_id, "cloud") % (2**31)
        robot = retarget_batch(self._hoir, batch, ObjectStore(None).put(obj), seed=cloud_seed)
        if self.cfg.settle:
            if self._settler is None:
                self._settler = ContactSettler(self._hoir.robot, BUILD_SETTLE)
            robot = self._settler.settle(robot, obj, seed=record_seed(self.cfg.seed, obj.obj_id, "settle") % (2**31))
        return [[round(float(v), 7) for v in r] for r in robot.tolist()]

    def sim(self, obj, robot: list[list[float]]) -> list[dict[str, Any]]:
        """The sim stage of one object: the quality filter's verdict and metrics of each robot grasp."""
        tasks = [GraspTask(i, obj.obj_id, p) for i, p in enumerate(robot)]
        # Only the verdict, its reason and the metrics are kept: each test may stop once its verdict is known.
        rows = (
            evaluate_tasks(
                self.cfg.hand, tasks, {obj.obj_id: obj}, protocol=self.cfg.protocol, workers=1, stop_early=True
            )
            if tasks
            else []
        )
        keep = ("success", "q1", "max_penetration", "failure_reason")
        return json.loads(json.dumps([{k: r.get(k) for k in keep} for r in rows]))

    def object_stages(self, obj, done: dict[str, Any]) -> dict[str, Any]:
        """Every stage of one object that `done` (stage -> its content) lacks, each from the one before."""
        out = dict(done)
        if "human" not in out:
            out["human"] = self.human(obj)
        if "robot" not in out:
            out["robot"] = self.robot(obj, out["human"])
        if "sim" not in out:
            out["sim"] = self.sim(obj, out["robot"])
        return {st: out[st] for st in STAGES if st not in done}

    def _finished(self, obj) -> dict[str, Any]:
        """The stages of `obj` already on disk (stage -> content), up to the first missing one."""
        done: dict[str, Any] = {}
        for st in STAGES:
            path = _work(self.cfg, st, obj.obj_id)
            if not path.is_file():
                break
            done[st] = _read(path)
        return done

    def _run_object(self, obj) -> None:
        """Every missing stage of one object, each written as soon as it is done (a kill loses at most one)."""
        done = self._finished(obj)
        for st in STAGES[len(done) :]:
            done[st] = (
                self.human(obj)
                if st == "human"
                else self.robot(obj, done["human"])
                if st == "robot"
                else self.sim(obj, done["robot"])
            )
            atomic_write_json(_work(self.cfg, st, obj.obj_id), done[st])

    # ----- assembly -----------------------------------------------------------------------------------------
    def _split(self, objs: list) -> dict[str, str]:
        """obj_id -> 'train'/'test': 80/20 by object instance within each category, seeded."""
        out: dict[str, str] = {}
        by_cat: dict[str, list[str]] = {}
        for o in objs:
            by_cat.setdefault(o.category, []).append(o.obj_id)
        for ids in by_cat.values():
            order = sorted(ids, key=lambda i: record_seed(self.cfg.seed, "split", i))
            n_test = int(round(len(ids) * self.cfg.test_fraction))
            if len(ids) >= 2:
                n_test = min(max(n_test, 1), len(ids) - 1)
            for k, oid in enumerate(order):
                out[oid] = "test" if k < n_test else "train"
        return out

    def _guidance_fn(self):
        if self.cfg.guidance in ("offline", "grounded"):
            return None
        if self.cfg.guidance == "llm":
            return LLMClient.from_env()
        raise BuildError(f"guidance must be 'offline' or 'llm', got {self.cfg.guidance!r}")

    def _passes(self, s: dict[str, Any]) -> bool:
        """The quality filter of one simulated grasp."""
        return passes_quality(s, self.cfg.quality)

    def assemble(self, objs: list) -> dict[str, Any]:
        """Quality filter, contact information, guidance, split; writes train/test JSON and extras."""
        hand = load_hand(self.cfg.hand)
        llm = self._guidance_fn()
        split = self._split(objs)
        files: dict[str, list[dict]] = {"train": [], "test": []}
        extras: dict[str, dict[str, dict]] = {"train": {}, "test": {}}
        counts = {"objects": len(objs), "human": 0, "robot": 0, "passed_quality": 0, "described": 0}
        coupling: list[float | None] = []
        for obj in objs:
            human = _read(_work(self.cfg, "human", obj.obj_id))
            robot = _read(_work(self.cfg, "robot", obj.obj_id))
            sim = _read(_work(self.cfg, "sim", obj.obj_id))
            counts["human"] += len(human)
            counts["robot"] += len(robot)
            if robot:
                coupling += hand.coupling_error(torch.tensor(robot, dtype=torch.float64)).tolist()
            keep = [i for i, s in enumerate(sim) if self._passes(s)]
            counts["passed_quality"] += len(keep)
            if not keep:
                continue
            poses = torch.tensor([robot[i] for i in keep], dtype=hand.dtype)
            infos = contact_info(hand, poses, obj)
            for i, info in zip(keep, infos):
                by_part = info.by_part()
                if not by_part:
                    continue  # nothing touches a part: there is nothing to say
                h = human[i]
                brief = brief_instruction(h["action_id"], obj.category)
                text, stated = self._sentence(hand, obj, poses[keep.index(i)], info, by_part, h, i, brief, llm)
                rec = Record(obj.category, obj.obj_id, h["action_id"], text, robot[i])
                s = split[obj.obj_id]
                files[s].append(rec.to_dict())
                extras[s][record_key(rec)] = {
                    "hand": self.cfg.hand,
                    "brief": brief,
                    "contacts": info.to_json(),
                    "human_contacts": h.get("contacts"),
                    "intent_variant": h.get("variant"),
                    "grasp_type": h.get("grasp_type"),
                    "metrics": sim[i],
                }
                if stated is not None:
                    extras[s][record_key(rec)]["stated"] = stated  # what the sentence says (intent metrics)
                counts["described"] += 1
        return self._write_outputs(files, extras, counts, coupling)

    def _sentence(
        self,
        hand: Any,
        obj: Any,
        pose: torch.Tensor,
        info: Any,
        by_part: Any,
        human: dict,
        index: int,
        brief: str,
        llm: Any,
    ) -> tuple[str, dict[str, Any] | None]:
        """One record's guidance sentence, and (grounded guidance) what it states for the intent metrics."""
        seed = record_seed(self.cfg.seed, obj.obj_id, index, "guidance")
        if self.cfg.guidance == "grounded":
            facts = measure_facts(
                hand,
                pose,
                obj,
                by_part,
                human["action_id"],
                human.get("grasp_type"),
                seed=record_seed(self.cfg.seed, obj.obj_id, "facts") % 2**31,
            )
            g = grounded_guidance(GraspFacts(**facts), seed)
            stated = {
                "mentions": [[p, list(f)] for p, f in g.mentions],
                **_jsonable(g.stated),
                "facts": {
                    "approach": facts["approach"],
                    "grasp_type": facts["grasp_type"],
                    "tips_only": sorted(facts["tips_only"]),
                    "avoid": list(facts["avoid"]),
                },
            }
            return g.text, stated
        if llm is None:
            return offline_guidance(brief, by_part, hand.finger_names, obj.part_labels, seed=seed).text, None
        return llm.guidance(brief, contact_description(info, obj.part_labels)), None

    def _write_outputs(
        self,
        files: dict[str, list[dict]],
        extras: dict[str, dict[str, dict]],
        counts: dict[str, int],
        coupling: list[float | None],
    ) -> dict[str, Any]:
        """Write train/test JSON, their extras and build_summary.json; returns the summary."""
        for s in ("train", "test"):
            atomic_write_json(self.cfg.out / f"{s}.json", files[s])
            atomic_write_json(self.cfg.out / EXTRAS_FILE.format(split=s), extras[s])
        summary = {
            "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self.cfg).items()},
            "counts": counts,
            "train": len(files["train"]),
            "test": len(files["test"]),
            # how many retargeted poses break the hand's joint coupling, and by how much
            "coupling": coupling_summary(coupling),
        }
        atomic_write_json(self.cfg.out / "build_summary.json", summary, indent=1)
        return summary

    def stage_counts(self) -> dict[str, int]:
        """Counts over the objects whose every stage is done so far: objects, human, robot, passed_quality."""
        out = {"objects": 0, "human": 0, "robot": 0, "passed_quality": 0}
        for c, k in plan_objects(self.cfg):
            oid = object_id(c, k)
            paths = [_work(self.cfg, st, oid) for st in STAGES]
            if not all(p.is_file() for p in paths):
                continue
            human, robot, sim = (_read(p) for p in paths)
            out["objects"] += 1
            out["human"] += len(human)
            out["robot"] += len(robot)
            out["passed_quality"] += sum(self._passes(r) for r in sim)
        return out

    def run(self) -> dict[str, Any] | None:
        """Do this shard's work; assemble and return the summary once every object is done (else None)."""
        objs = self._objects()
        mine = self._mine(objs)
        for stage in STAGES:
            self.progress(stage, 0, len(mine))
        # Each object goes through all three stages before the next, so its distance field and convex pieces are
        # built once; released afterwards, since the plan holds every object and their fields add up to gigabytes.
        # Every stage is seeded per object, so the order changes no file.
        for k, obj in enumerate(mine):
            self._run_object(obj)
            for stage in STAGES:
                self.progress(stage, k + 1, len(mine))
            obj.release()
        return self._assemble_if_complete(objs)

    def run_ray(self, pool: Any) -> dict[str, Any]:
        """Every object's missing stages as Ray tasks (`dexgys.cluster.RayPool`); the files a local build writes.

        Tasks get the object's plan entry and its finished stages, and return the rest; this process writes
        them, so workers need no shared file system, and a killed run resumes from the files written.
        """
        if self.cfg.shard != (0, 1):
            raise BuildError("a Ray build does every object: drop --shard")
        objs = self._objects()
        plan = dict(zip((o.obj_id for o in objs), plan_objects(self.cfg)))
        todo = [(o, self._finished(o)) for o in objs]
        todo = [(o, done) for o, done in todo if len(done) < len(STAGES)]
        for stage in STAGES:
            self.progress(stage, len(objs) - len(todo), len(objs))
        jobs = [(self.cfg, *plan[o.obj_id], done) for o, done in todo]
        for n, (i, stages) in enumerate(pool.map_unordered(object_task, jobs), start=1):
            for st in STAGES:
                if st in stages:
                    atomic_write_json(_work(self.cfg, st, todo[i][0].obj_id), stages[st])
            for stage in STAGES:
                self.progress(stage, len(objs) - len(todo) + n, len(objs))
        summary = self._assemble_if_complete(objs)
        if summary is None:  # every task returned, so every stage file exists
            raise BuildError(f"{self.cfg.out}: stage files missing after the Ray build")
        return summary

    def _assemble_if_complete(self, objs: list) -> dict[str, Any] | None:
        if all(_work(self.cfg, st, o.obj_id).is_file() for st in STAGES for o in objs):
            return self.assemble(objs)
        return None


_TASK_BUILDERS: dict[str, DatasetBuilder] = {}


def object_task(cfg: BuildConfig, category: str, seed: int, done: dict[str, Any]) -> dict[str, Any]:
    """A Ray task: the missing stages of the object (category, seed) of a build, computed in memory."""
    # One builder per worker process and config: its synthesiser, HOIR and settler are built once.
    key = json.dumps({k: str(v) for k, v in asdict(cfg).items()}, sort_keys=True)
    builder = _TASK_BUILDERS.setdefault(key, DatasetBuilder(cfg))
    obj = make_object(category, seed)
    try:
        return builder.object_stages(obj, done)
    finally:
        obj.release()
