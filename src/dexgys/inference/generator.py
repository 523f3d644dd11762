"""Generator: grasps from an object and a sentence with a trained DexGYSGrasp (IDGC, then QGC refinement).

from dexgys import Generator
gen = Generator.from_pretrained("path/to/model")            # a folder made by `dexgys export`
res = gen.generate("mug", "To use the mug, hold its handle with the thumb and index finger.", n=8)
res.poses          # [8, 6 + J] dex_grasp (t m, axis-angle rad, q rad), the object's frame
res.to_records()   # DexGYSNet records, ready for `dexgys evaluate-grasps`
gen.generate("mug", "...", settle=True)   # then put the fingers onto the surface (dexgys.inference.contact)
gen.generate("mug", "...", settle=True, relax=True)  # and let MuJoCo close the hand (dexgys.sim.relax)
"""

from __future__ import annotations

import math
import numbers
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from torch import Tensor, nn

from dexgys.data.records import validate_record
from dexgys.errors import DexgysError
from dexgys.hands import load_hand
from dexgys.inference.contact import (
    DEFAULT_SELECTION,
    SELECTIONS,
    GraspSettler,
    intent_rank,
    named_parts,
    select_lowest,
    stated_approaches,
)
from dexgys.models.checkpoint import (
    DEFAULT_SAMPLER,
    MODEL_FILE,
    load_stage_model,
    load_trainable_state_dict,
    pick_checkpoint,
    read_model_folder,
    resolve_device,
)
from dexgys.models.idgc import DDIM_STEPS
from dexgys.models.qgc import is_valid_step
from dexgys.models.registry import ModelKindError, model_kind
from dexgys.synthesis.settle import SettleConfig
from dexgys.viz.render import grasp_scene, render_meshes, save_png, tile

if TYPE_CHECKING:
    from dexgys.hands import HandModel

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "shadow"


class InferenceError(DexgysError, RuntimeError):
    """A model cannot be loaded or asked (missing model folder, bad object or text input)."""


# QGC's residual scale: 1 is the trained refinement; past 2 the "refinement" throws the wrist metres away.
MAX_REFINE_STEP = 2.0
# torch's generators take seeds below 2**64 and numpy's any integer >= 0; evaluations add the query's index.
MAX_SEED = 2**63 - 1
# The sampler-steps bound of a generator without diffusion (GraspCVAE, DGTR), which ignores them.
ONE_PASS_STEPS = 1000
# A guidance sentence longer than this is no sentence (the models read 40 tokens, about 30 words).
MAX_TEXT_CHARS = 1000
# Peak memory of `generate`, measured on the shipped model (1 thread): about 150 MB, plus 0.3 MB per grasp drawn
# (the diffusion samples every grasp of a call at once); `-n 100000` was killed at 19.5 GB before the check.
BASE_BYTES = 150 * 2**20
BYTES_PER_GRASP = 300 * 2**10
# The share of the memory available now that one call may plan to use.
MEMORY_SHARE = 0.8


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation now (Linux MemAvailable), or None when unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def estimate_bytes(grasps: int) -> int:
    """Peak memory (bytes) of generating `grasps` grasps in one call."""
    return BASE_BYTES + BYTES_PER_GRASP * int(grasps)


def check_memory(grasps: int, what: str = "grasps") -> None:
    """Raise InferenceError when drawing `grasps` grasps at once would need more memory than is available."""
    need = estimate_bytes(grasps)
    have = available_memory()
    if have is None or need <= MEMORY_SHARE * have:
        return
    fit = max(0, int((MEMORY_SHARE * have - BASE_BYTES) // BYTES_PER_GRASP))
    raise InferenceError(
        f"{grasps} {what} at once need about {need / 2**30:.1f} GiB of memory; "
        f"{have / 2**30:.1f} GiB is available: ask for at most {fit} (or run several times with "
        "other seeds)"
    )


def check_device(device: Any) -> torch.device:
    """`device` as a torch.device (auto: CUDA when available); InferenceError for a name torch does not know."""
    if isinstance(device, torch.device):
        return resolve_device(device)
    name = str(device).strip().lower() if device is not None else "auto"
    if not re.fullmatch(r"auto|cpu|cuda|cuda:\d+|mps", name):
        raise InferenceError(f"device {device!r} is not a device; use auto, cpu, cuda or cuda:N")
    dev = resolve_device(name)
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise InferenceError(f"device {device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return dev


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def check_candidates(candidates: Any, n: int, settle: bool) -> None:
    """Raise InferenceError unless `candidates` is None or an integer >= n with settling on."""
    if candidates is None:
        return
    if isinstance(candidates, bool) or not isinstance(candidates, int) or candidates < n:
        raise InferenceError(f"candidates must be an integer >= n ({n}), got {candidates!r}")
    if not settle:
        raise InferenceError("candidates are ranked by their settling energy: they need settle on")


def _check_counts(n: Any, seed: Any, batch_size: Any, n_points: Any) -> None:
    """InferenceError unless n, seed, batch_size and n_points (None: the model's) are integers in their ranges."""
    if not _is_int(n) or n < 1:
        raise InferenceError(f"n must be an integer >= 1, got {n!r}")
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise InferenceError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    if not _is_int(batch_size) or batch_size < 1:
        raise InferenceError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if n_points is not None and (not _is_int(n_points) or not 16 <= n_points <= 65536):
        raise InferenceError(f"n_points must be an integer in [16, 65536], got {n_points!r}")


def _check_scale(obj: Any, scale: Any) -> None:
    """InferenceError unless `scale` is None, or a finite number > 0 with a mesh file as the object."""
    if scale is None:
        return
    if (
        isinstance(scale, bool)
        or not isinstance(scale, numbers.Real)
        or not (math.isfinite(scale) and cast(float, scale) > 0)
    ):
        raise InferenceError(f"scale must be a finite number > 0, got {scale!r}")
    if not (isinstance(obj, (str, Path)) and Path(str(obj)).exists()):
        raise InferenceError(
            "scale applies to a mesh file; the object is "
            f"{obj if isinstance(obj, (str, Path)) else type(obj).__name__!r}, "
            "which is used as it is (load it yourself to rescale it)"
        )


def _check_mesh_uses(asset: Any, settle: bool, relax: bool, relax_rounds: Any) -> None:
    """InferenceError when settling or relaxing lacks the object's mesh, or relax_rounds is not an integer >= 0."""
    if settle and asset is None:
        raise InferenceError(
            "settle needs the object's mesh (its surface and convex pieces): pass a mesh "
            "file, a category name or an ObjectAsset instead of bare points"
        )
    if relax and asset is None:
        raise InferenceError(
            "relax needs the object's mesh (it is simulated): pass a mesh file, a category "
            "name or an ObjectAsset instead of bare points"
        )
    bad_rounds = isinstance(relax_rounds, bool) or not isinstance(relax_rounds, int) or relax_rounds < 0
    if relax and relax_rounds is not None and bad_rounds:
        raise InferenceError(f"relax_rounds must be an integer >= 0, got {relax_rounds!r}")


def _settle(
    settler: Any,
    coarse: Tensor,
    poses: Tensor,
    asset: Any,
    seed: int,
    batch_size: int,
    candidates: int | None,
    sentences: int,
    n: int,
    named: Tensor | None = None,
    approaches: Sequence[str | None] | None = None,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(coarse, settled poses, poses before settling, settling energy); with candidates, the n lowest-energy
    grasps of every sentence, lowest first. `named` [M, F]: each grasp's named finger parts (`named_parts`);
    `approaches` (one per grasp): rank the grasps that miss their sentence's stated approach last
    (`intent_rank`; None: by energy alone)."""
    unsettled = poses.float().cpu()
    poses, energy = settler(poses, asset, seed=seed, batch_size=batch_size, return_energy=True, named=named)
    energy = energy.float().cpu()
    if candidates is not None:
        key = energy if approaches is None else intent_rank(energy, settler.hand, poses, approaches)
        keep = select_lowest(key, sentences, n)
        on = keep.to(poses.device)
        coarse, poses, unsettled, energy = coarse[on], poses[on], unsettled[keep], energy[keep]
    return coarse, poses, unsettled, energy


@dataclass
class GraspResult:
    """Generated grasps of one object: final `poses` and IDGC's `coarse` ones, [M, 6 + J] each.

    With settling, `unsettled` holds the grasps before it (QGC's, or IDGC's without refinement) and
    `settle_energy` what settling left of its objective at each grasp; with relaxation, `unrelaxed` the
    grasps before that. With candidates, every field describes the grasps that were kept.
    """

    poses: Tensor
    coarse: Tensor
    guidance: list[str]
    joint_names: list[str]
    joint_values: list[dict[str, float]]
    hand_points: Tensor
    points: Tensor
    object: Any = None
    hand_name: str = "shadow"
    refined: bool = True
    extra: dict[str, Any] = field(default_factory=dict)
    unsettled: Tensor | None = None
    unrelaxed: Tensor | None = None
    settle_energy: Tensor | None = None

    def __len__(self) -> int:
        return len(self.poses)

    def to_records(
        self,
        cate_id: str | None = None,
        obj_id: str | None = None,
        action_id: str = "0001",
        guidance: str | Sequence[str] | None = None,
    ) -> list[dict[str, Any]]:
        """DexGYSNet record dicts (validated); ids default to the object's, guidance to the sentences used."""
        if (cate_id is None or obj_id is None) and self.object is None:
            raise InferenceError("the grasps were made for a bare point cloud: pass cate_id and obj_id")
        cate_id = cate_id if cate_id is not None else self.object.category
        obj_id = obj_id if obj_id is not None else self.object.obj_id
        if guidance is None:
            texts = list(self.guidance)
        elif isinstance(guidance, str):
            texts = [guidance] * len(self)
        else:
            texts = list(guidance)
        if len(texts) != len(self):
            raise InferenceError(f"{len(texts)} guidance sentences for {len(self)} grasps")
        out = []
        for i, (pose, text) in enumerate(zip(self.poses, texts)):
            raw = {
                "cate_id": cate_id,
                "obj_id": obj_id,
                "action_id": action_id,
                "guidance": text,
                "dex_grasp": [float(x) for x in pose.tolist()],
            }
            out.append(validate_record(raw, i, dof=len(self.joint_names)).to_dict())
        return out

    def render(self, path: str | Path, columns: int = 4, size: int = 320) -> Path:
        """A PNG sheet: one picture per grasp (object grey, hand blue), `columns` a row."""
        # Local: dexgys.hands and the renderer load trimesh and pyrender (seconds); few callers render.

        hand = load_hand(self.hand_name)
        images = []
        for pose in self.poses:
            meshes, colors = grasp_scene(hand, pose[None].cpu(), self.object.mesh if self.object is not None else None)
            images.append(render_meshes(meshes, colors, width=size, height=size))
        return save_png(tile(images, min(columns, len(images))), path)


class Generator:
    """A trained IDGC (and optional QGC) on one device, with the settings it was exported with."""

    def __init__(
        self, idgc: nn.Module, qgc: nn.Module | None, meta: dict[str, Any], device: str | torch.device = "cpu"
    ) -> None:
        self.device = torch.device(device)
        # Any registered kind (IDGC or a baseline; QGC): they share `sample` and `hand`, not a typed base class.
        self.idgc: Any = idgc.to(self.device).eval()
        self.qgc: Any = qgc.to(self.device).eval() if qgc is not None else None
        self.meta = meta
        self.hand = cast("HandModel", idgc.hand)
        self.n_points = int(meta.get("n_points", 4096))
        self.sampler_defaults: dict[str, Any] = dict(meta.get("sampler") or DEFAULT_SAMPLER)
        self.refine_step = float(meta.get("refine_step", 1.0))  # `dexgys export --refine-step`
        self._settlers: dict[Any, Any] = {}
        self._warned_long_text = False

    # ----- loading ---------------------------------------------------------------------------------------------
    @classmethod
    def from_pretrained(cls, path: str | Path | None = None, device: str | torch.device = "cpu") -> Generator:
        """Load a model folder made by `dexgys export` (None: the model shipped in dexgys/pretrained/shadow)."""
        from dexgys.hands import available_hands, load_hand  # local: about 2.5 s to import (trimesh)

        folder = Path(path) if path is not None else PRETRAINED_DIR
        if not (folder / MODEL_FILE).is_file():
            if path is None:
                raise InferenceError(
                    f"no pretrained model is shipped yet ({folder} has no {MODEL_FILE}). Train and export one: "
                    "`dexgys train all --data DATA --config cpu_small --out RUN` then "
                    "`dexgys export RUN --out MODEL_DIR`, and load it with Generator.from_pretrained(MODEL_DIR) "
                    "(CLI: --model MODEL_DIR)"
                )
            raise InferenceError(f"{folder}: no {MODEL_FILE}; not a model folder (make one with `dexgys export`)")
        dev = check_device(device)
        doc, states = read_model_folder(folder)
        meta_file = folder / MODEL_FILE
        if doc["hand"] not in available_hands():
            raise InferenceError(
                f"{meta_file}: field 'hand' is {doc['hand']!r}, not a hand dexgys knows "
                f"({', '.join(available_hands())})"
            )
        hand = load_hand(doc["hand"], device=dev)

        def build(stage: str) -> nn.Module:
            info = doc[stage]
            weights = folder / info["weights"]
            try:
                cls = model_kind(str(info.get("kind", stage)), stage).load()
            except ModelKindError as exc:
                raise InferenceError(f"{meta_file}: {exc}") from None
            try:
                model = cls.from_config_dict(info["config"], hand)
            except Exception as exc:  # a config field of the wrong type or value, or a missing one
                raise InferenceError(
                    f"{meta_file}: the {stage} config cannot build a model ({type(exc).__name__}: {exc})"
                ) from None
            state = states[stage]
            assert state is not None  # read_model_folder reads the weights of every stage model.json lists
            try:
                load_trainable_state_dict(model, state, str(weights))
            except RuntimeError as exc:  # load_state_dict: tensors whose shapes the config does not give
                first = next((ln.strip() for ln in str(exc).splitlines() if "size mismatch" in ln), str(exc)[:200])
                raise InferenceError(
                    f"{weights}: the weights do not fit the {stage} model that {MODEL_FILE} "
                    f"describes (hand {doc['hand']!r}, width {info['config'].get('width')!r}): "
                    f"{first}; the folder mixes two models, export it again"
                ) from None
            return model

        idgc = build("idgc")
        qgc = build("qgc") if doc.get("qgc") is not None else None
        return cls(idgc, qgc, doc, dev)

    @classmethod
    def from_run(cls, run_dir: str | Path, device: str | torch.device = "cpu", which: str = "best") -> Generator:
        """Load straight from a training run folder (RUN_DIR/idgc and, when present, RUN_DIR/qgc)."""
        run_dir = Path(run_dir)
        if not (run_dir / "idgc").is_dir():
            raise InferenceError(f"{run_dir}: no idgc/ folder; not a `dexgys train all` run folder")
        dev = check_device(device)
        idgc, ck = load_stage_model(pick_checkpoint(run_dir / "idgc", which), dev)
        qgc = None
        if (run_dir / "qgc").is_dir():
            qgc, _ = load_stage_model(pick_checkpoint(run_dir / "qgc", which), dev)
        data = ck["meta"].get("train_config", {}).get("data", {})
        meta = {
            "hand": ck["meta"].get("hand"),
            "n_points": data.get("n_points", 4096),
            **({"kind": ck["meta"]["kind"]} if ck["meta"].get("kind") else {}),
            "sampler": dict(DEFAULT_SAMPLER),
            "source": str(run_dir),
            "training": {"split": ck["meta"].get("split", {})},
        }
        return cls(idgc, qgc, meta, dev)

    @property
    def diffusion_steps(self) -> int:
        """The generator's diffusion steps T (the bound on sampler steps); for a one-pass baseline (CVAE, DGTR),
        which ignores the sampler's steps, ONE_PASS_STEPS."""
        diffusion = getattr(self.idgc, "diffusion", None)
        return int(diffusion.steps) if diffusion is not None else ONE_PASS_STEPS

    @property
    def kind(self) -> str:
        """The generator's registered kind ("idgc" or a baseline's, dexgys.models.registry)."""
        info = self.meta.get("idgc")
        return str(info.get("kind", "idgc")) if isinstance(info, dict) else str(self.meta.get("kind", "idgc"))

    def held_out_objects(self) -> list[str]:
        """The training objects the model never saw (its validation split), as recorded in training; [] if unknown."""
        split = (self.meta.get("training") or {}).get("split") or {}
        return [str(o) for o in split.get("val_objects", [])]

    # ----- inputs ----------------------------------------------------------------------------------------------
    def object_points(
        self, obj: Any, seed: int = 0, n_points: int | None = None, scale: float | None = None
    ) -> tuple[Any, Tensor, Tensor]:
        """(asset or None, points [N, 3] float32 around the origin, offset [3] added back to the grasps).

        `obj`: an ObjectAsset; a mesh file (metres unless `scale`); a category name (make_object(category, seed));
        a procedural id ("mug_0003"); or points [N, 3] (array or tensor), bbox-centred here and offset back.
        """
        from dexgys.objects import ObjectAsset, ObjectError, categories, load_object, make_object  # local: trimesh

        n = n_points or self.n_points
        if isinstance(obj, (np.ndarray, Tensor)):
            pts = torch.as_tensor(
                np.asarray(obj.detach().cpu() if isinstance(obj, Tensor) else obj), dtype=torch.float32
            )
            if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 16:
                raise InferenceError(f"a point cloud must be [N, 3] with N >= 16, got {tuple(pts.shape)}")
            if not torch.isfinite(pts).all():
                raise InferenceError("the point cloud holds non-finite values")
            # The networks learnt on bbox-centred objects; the grasps are shifted back afterwards.
            centre = (pts.min(0).values + pts.max(0).values) / 2
            g = torch.Generator().manual_seed(seed)
            idx = torch.randint(len(pts), (n,), generator=g) if len(pts) != n else torch.arange(n)
            return None, pts[idx] - centre, centre
        if isinstance(obj, ObjectAsset):
            asset = obj
        elif isinstance(obj, (str, Path)):
            key = str(obj)
            if Path(key).exists():
                asset = load_object(key, scale=scale)
            elif key in categories():
                asset = make_object(key, seed)
            else:
                try:
                    asset = load_object(key)
                except ObjectError:
                    raise InferenceError(
                        f"{key!r} is neither a mesh file, a category ({', '.join(categories())}) "
                        "nor a procedural object id"
                    ) from None
        else:
            raise InferenceError(
                f"cannot make an object of {type(obj).__name__}; pass a mesh path, an "
                "ObjectAsset, a category name or points [N, 3]"
            )
        sampled, _, _ = asset.sample_points(n, seed)
        return asset, torch.as_tensor(np.asarray(sampled), dtype=torch.float32), torch.zeros(3)

    # ----- generation ------------------------------------------------------------------------------------------
    @torch.no_grad()
    def generate(
        self,
        object: Any,
        text: str | Sequence[str],
        n: int = 8,
        seed: int = 0,
        sampler: str = "ddim",
        steps: int | None = None,
        refine: bool = True,
        n_points: int | None = None,
        scale: float | None = None,
        batch_size: int = 64,
        refine_step: float | None = None,
        settle: bool = False,
        settle_config: Any = None,
        relax: bool = False,
        relax_rounds: int | None = None,
        eta: float | None = None,
        candidates: int | None = None,
        guidance_scale: float | None = None,
        couple: bool = True,
        selection: str = DEFAULT_SELECTION,
    ) -> GraspResult:
        """n grasps per sentence (sentence-major order); every random step seeded by `seed`.

        `steps` and `eta` (DDIM's noise, 0: deterministic given the seed) default to the model's for its sampler.
        `refine_step` scales QGC's residual (1: the trained refinement; smaller keeps grasps nearer IDGC's,
        with more penetration left: docs/grasping.md has the measured trade-off); None: the model's setting.
        `settle` then puts the fingers onto the object's surface (`dexgys.inference.contact`, a
        `SettleConfig` in `settle_config`, default `GENERATED_SETTLE`); it needs a mesh, not bare points.
        `relax` then closes the hand on the object in MuJoCo and keeps, per grasp, the one among it and its
        first `relax_rounds` relaxations that the closing disturbs least (`dexgys.sim.relax`, whose
        `DEFAULT_ROUNDS` None stands for; a mesh too).
        `candidates` (with `settle`): sample and settle this many grasps per sentence and keep the `n` with
        the lowest settling energy, lowest first (`dexgys.inference.contact.select_lowest`); None keeps all `n`.
        `selection` "intent" ranks the candidates that do not come from the approach the sentence states
        ("from above", read by `dexgys.language.parse_guidance`) after the others; "energy": by energy alone.
        `guidance_scale` (classifier-free guidance, >= 0): 1 samples the conditional model as trained, larger
        values push the grasps further toward what the sentence asks (x0 = x0(null) + s (x0(text) - x0(null)));
        None: the model's default (1 for a model trained without condition dropout).
        `couple` maps every grasp onto the hand's joint couplings (the Shadow Hand's distal pairs; False keeps
        the network's 22 independent joints, as DexGYSNet's poses are).
        """
        # Every argument is checked before the work starts (and the object is made before the checks that need it).
        sentences = self._sentences(text)
        _check_counts(n, seed, batch_size, n_points)
        refine_step = self._refine_step(refine, refine_step)
        steps, eta = self._sampler_settings(sampler, steps, eta)
        _check_scale(object, scale)
        check_candidates(candidates, n, settle)
        if selection not in SELECTIONS:
            raise InferenceError(f"selection must be one of {list(SELECTIONS)}, got {selection!r}")
        drawn = n if candidates is None else candidates
        check_memory(len(sentences) * drawn)
        asset, pts, offset = self.object_points(object, seed, n_points, scale)
        _check_mesh_uses(asset, settle, relax, relax_rounds)
        guidance_scale = self._guidance_scale(guidance_scale)
        settler = self._settler(settle_config) if settle else None
        pts = pts.to(self.device)
        coarse, poses = self._sample(
            pts,
            sentences,
            drawn,
            seed,
            sampler,
            steps,
            float(eta),
            float(guidance_scale),
            refine_step if refine else None,
            batch_size,
        )
        offset = offset.to(poses)
        coarse, poses, coupling_error = self._fit_hand(coarse, poses, offset, couple)
        unsettled, energy = None, None
        if settler is not None:
            # The parts the sentence names for each finger, which settling puts those fingers onto (when the
            # settling config's named_threshold is on).
            named = named_parts(settler.fingers, sentences, asset).repeat_interleave(drawn, 0)
            approaches = None
            if selection == "intent":
                approaches = [a for a in stated_approaches(sentences, asset) for _ in range(drawn)]
            coarse, poses, unsettled, energy = _settle(
                settler, coarse, poses, asset, int(seed), batch_size, candidates, len(sentences), n, named, approaches
            )
        unrelaxed, relaxed = None, None
        if relax:
            poses, unrelaxed, relaxed = self._relax(poses, asset, relax_rounds)
        extra = {
            "seed": seed,
            "sampler": sampler,
            "candidates": candidates,
            "selection": selection if candidates is not None else None,
            "steps": self.diffusion_steps if sampler == "ddpm" else steps,  # that ran
            "eta": float(eta) if sampler == "ddim" else None,
            "refine_step": float(refine_step) if refine else None,
            "guidance_scale": float(guidance_scale),
            "couple": bool(couple),
            "coupling_error_before": coupling_error,
            "settle": asdict(settler.config) if settler is not None else None,
            "relax": relaxed,
        }
        return GraspResult(
            poses=poses.float().cpu(),
            coarse=coarse.float().cpu(),
            guidance=[s for s in sentences for _ in range(n)],
            joint_names=list(self.hand.joint_names),
            joint_values=self._joint_values(poses),
            hand_points=self._hand_points(poses, batch_size),
            points=(pts.cpu() + offset.cpu()),
            object=asset,
            hand_name=self.hand.name,
            refined=refine,
            unsettled=unsettled,
            unrelaxed=unrelaxed,
            settle_energy=energy,
            extra=extra,
        )

    # ----- the pieces of `generate` ----------------------------------------------------------------------------
    def _sentences(self, text: str | Sequence[str]) -> list[str]:
        """The guidance sentences of `text` (one or a list), each checked (one past the token limit warns)."""
        sentences = [text] if isinstance(text, str) else list(text) if isinstance(text, (list, tuple)) else None
        if not sentences or not all(isinstance(s, str) and s.strip() for s in sentences):
            raise InferenceError("text must be a non-empty sentence or a list of them")
        for s in sentences:
            self.check_sentence(s, strict=False)
        return sentences

    def _refine_step(self, refine: bool, refine_step: float | None) -> float:
        """The QGC residual scale to use (None: the model's), checked; refining needs a QGC."""
        if refine and self.qgc is None:
            raise InferenceError("this model has no QGC (refinement); pass refine=False (CLI --no-refine)")
        refine_step = self.refine_step if refine_step is None else refine_step
        if not is_valid_step(refine_step) or not refine_step <= MAX_REFINE_STEP:
            raise InferenceError(
                f"refine_step must be a finite number >= 0 and <= {MAX_REFINE_STEP:g} (1: the "
                f"trained refinement), got {refine_step!r}"
            )
        return refine_step

    def _sampler_settings(self, sampler: str, steps: int | None, eta: float | None) -> tuple[int | None, float]:
        """(steps, eta) for `sampler`: the model's defaults when it is the sampler the model was exported with."""
        if sampler not in ("ddpm", "ddim"):
            raise InferenceError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
        total_steps = self.diffusion_steps
        if steps is not None and (not _is_int(steps) or not 1 <= steps <= total_steps):
            raise InferenceError(
                f"steps must be an integer in [1, {total_steps}] (the model's diffusion steps), got {steps!r}"
            )
        own = sampler == self.sampler_defaults.get("sampler")
        if steps is None:
            steps = self.sampler_defaults.get("steps") if own else None
            if sampler == "ddim" and steps is None:
                steps = DDIM_STEPS
        if eta is None:
            eta = float(self.sampler_defaults.get("eta", 0.0)) if own else 0.0
        if isinstance(eta, bool) or not isinstance(eta, numbers.Real) or not 0.0 <= eta <= 1.0:
            raise InferenceError(f"eta must be a number in [0, 1], got {eta!r}")
        return steps, eta

    def _guidance_scale(self, guidance_scale: float | None) -> float:
        """The classifier-free guidance scale to use (None: the model's default), checked to lie in [0, 20]."""
        if guidance_scale is None:
            guidance_scale = float(self.sampler_defaults.get("guidance_scale", 1.0))
        if (
            isinstance(guidance_scale, bool)
            or not isinstance(guidance_scale, numbers.Real)
            or not (math.isfinite(guidance_scale) and 0.0 <= guidance_scale <= 20.0)
        ):
            raise InferenceError(f"guidance_scale must be a number in [0, 20], got {guidance_scale!r}")
        return guidance_scale

    def _sample(
        self,
        pts: Tensor,
        sentences: list[str],
        drawn: int,
        seed: int,
        sampler: str,
        steps: int | None,
        eta: float,
        guidance_scale: float,
        refine_step: float | None,
        batch_size: int,
    ) -> tuple[Tensor, Tensor]:
        """(IDGC's coarse grasps, the grasps after QGC's refinement, or the coarse ones with refine_step None),
        [len(sentences) * drawn, 6 + J] each, around the origin."""
        cloud = pts[None].expand(len(sentences), -1, -1)
        # A CPU generator: the diffusion draws its noise there, so a seed gives the same grasps on any device.
        g = torch.Generator().manual_seed(int(seed))
        coarse = self.idgc.sample(
            cloud, sentences, n=drawn, sampler=sampler, steps=steps, eta=eta, generator=g, guidance_scale=guidance_scale
        )
        coarse = coarse.reshape(len(sentences) * drawn, -1)
        if refine_step is None:
            return coarse, coarse
        assert self.qgc is not None
        # Every grasp is of the same object: its tokens are encoded once, not once per grasp.
        obj_tokens = self.qgc.encode_object(pts[None])
        poses = torch.cat(
            [
                self.qgc(c, pts[None].expand(len(c), -1, -1), step=float(refine_step), object_tokens=obj_tokens)
                for c in coarse.split(batch_size)
            ]
        )
        return coarse, poses

    def _fit_hand(self, coarse: Tensor, poses: Tensor, offset: Tensor, couple: bool) -> tuple[Tensor, Tensor, float]:
        """(coarse, poses) within the joint limits, coupled when asked, moved back by `offset`; and the mean
        coupling error of the poses before coupling."""
        coarse, poses = coarse.clone(), poses.clone()
        # The networks do not bound joint angles; a robot (and the simulator) cannot go past the limits, nor
        # move a coupled pair apart (the Shadow's distal joints): `couple` maps the grasps onto the hand as built.
        coarse[:, 6:] = self.hand.clamp_joints(coarse[:, 6:])
        poses[:, 6:] = self.hand.clamp_joints(poses[:, 6:])
        coupling_error = float(self.hand.coupling_error(poses).mean()) if len(poses) else 0.0
        if couple:
            coarse, poses = self.hand.couple(coarse), self.hand.couple(poses)
        coarse[:, :3] += offset
        poses[:, :3] += offset
        return coarse, poses, coupling_error

    def _relax(self, poses: Tensor, asset: Any, rounds: int | None) -> tuple[Tensor, Tensor, dict[str, Any]]:
        """(relaxed poses, the poses before, {"rounds", "chosen"}): MuJoCo closes the hand on the object."""
        from dexgys.sim.relax import DEFAULT_ROUNDS, relax_grasps  # local: imports MuJoCo and trimesh (seconds)

        rounds = DEFAULT_ROUNDS if rounds is None else rounds
        unrelaxed = poses.float().cpu()
        relaxed, info = relax_grasps(self.hand, asset, poses.double().cpu().numpy(), rounds=rounds)
        poses = torch.as_tensor(relaxed, dtype=poses.dtype, device=poses.device)
        return poses, unrelaxed, {"rounds": rounds, "chosen": [r.chosen for r in info]}

    def _hand_points(self, poses: Tensor, batch_size: int) -> Tensor:
        """The hand's surface points [M, 1024, 3] (float32, CPU) at every pose."""
        return torch.cat([self.hand.surface_points(p, n=1024) for p in poses.split(batch_size)]).float().cpu()

    def _joint_values(self, poses: Tensor) -> list[dict[str, float]]:
        """Every pose's joint angles by joint name."""
        names = list(self.hand.joint_names)
        return [dict(zip(names, (float(v) for v in p[6:].tolist()))) for p in poses.float().cpu()]

    def check_sentence(self, sentence: str, strict: bool = True) -> None:
        """Raise InferenceError unless `sentence` has words and fits the text encoder, which would cut it short.

        With `strict` False a sentence past the encoder's token limit only warns, the first time (a dataset's
        sentences were cut the same way in training); one past MAX_TEXT_CHARS characters is refused either way.
        """
        if not any(c.isalpha() for c in sentence):
            raise InferenceError(f"text {sentence[:40]!r} has no words (no letter at all)")
        if len(sentence) > MAX_TEXT_CHARS:
            raise InferenceError(
                f"text has {len(sentence)} characters, over the {MAX_TEXT_CHARS} a guidance "
                "sentence may have (the model reads about 30 words): shorten it"
            )
        enc = getattr(self.idgc, "text_encoder", None)
        limit = getattr(enc, "max_tokens", None)
        if enc is None or limit is None:
            return
        tokens = len(enc.backbone.tokenizer(sentence, add_special_tokens=True)["input_ids"])
        if tokens <= limit:
            return
        message = (
            f"text has {tokens} tokens; this model reads at most {limit} (special tokens included), the "
            f"rest is cut off ({sentence[:40]!r}...)"
        )
        if strict:
            raise InferenceError(message + ": shorten it")
        if not self._warned_long_text:  # once per generator: an evaluation over a dataset would repeat it
            self._warned_long_text = True
            warnings.warn(message + "; later sentences past the limit are cut without a warning", stacklevel=3)

    def _settler(self, config: Any = None) -> Any:
        """The GraspSettler for `config` (None: GENERATED_SETTLE), made once per config."""
        # Local: settling loads MuJoCo and trimesh (seconds), for the calls that settle only.

        if config is not None and not isinstance(config, SettleConfig):
            raise InferenceError(f"settle_config must be a SettleConfig, got {type(config).__name__}")
        key = None if config is None else tuple(sorted(asdict(config).items()))
        if key not in self._settlers:
            self._settlers[key] = GraspSettler(self.hand, config)
        return self._settlers[key]
