"""Batched human grasp synthesis with intent: optimise the `human` hand onto an object for a contact spec."""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor

from dexgys.hands import HandModel, load_hand
from dexgys.synthesis.energy import contact_map_from_distance, normal_opposition, soft_min
from dexgys.synthesis.geometry import FingerSurfaces, ObjectCloud, RoundedBoxSDF, coarse_object_sdf, link_points
from dexgys.synthesis.intents import INTENT_WORDS, IntentVariant, variants_for
from dexgys.synthesis.templates import TEMPLATES, approach_mask, place_templates, template_q

if TYPE_CHECKING:
    from dexgys.objects import ObjectAsset  # annotations only: this module does not load dexgys.objects

HUMAN_FINGERS = ("thumb", "index", "middle", "ring", "little")


@dataclass
class SynthesisConfig:
    """Settings of human grasp synthesis (SI units)."""

    candidates: int = 64  # largest batch per (object, variant)
    candidates_per_grasp: float = 3.0  # batch size per wanted grasp (about half pass; 4 cost a quarter more time
    # and kept fewer grasps in the `default` build: docs/data.md)
    min_candidates: int = 4  # smallest batch synthesize_object runs for one variant
    iterations: int = 100
    lr_translation: float = 3e-3
    lr_rotation: float = 2e-2
    lr_joints: float = 8e-2  # in the sigmoid-reparametrised joint space
    w_contact: float = 5.0  # strong enough that the specified contacts close to < 5 mm
    w_penetration: float = 60.0  # hand points inside the object and object points inside the hand
    w_force_closure: float = 0.1  # opposing contact normals (see docs/synthesis.md)
    fc_tau: float = 0.004  # m: softness of the contact normal in the force-closure term
    w_prior: float = 0.01
    w_self_penetration: float = 3.0
    energy_anchors_per_link: int = 5  # contact anchors per finger link in the energy (all in acceptance)
    energy_part_points: int = 512  # part samples for the contact energy
    contact_tau: float = 0.002  # soft-min temperature over a finger's anchors (m)
    hand_points: int = 384  # hand surface samples for the penetration energy
    object_points: int = 1024  # object surface samples for the penetration energy
    near_points: int = 160  # of which the nearest to each hand enter the energy (refreshed)
    near_hand_points: int = 96  # hand samples nearest the object whose exact SDF enters the energy
    candidate_geoms: int = 3  # nearest hand geoms kept per near object point (refreshed)
    refresh_every: int = 10
    pen_ramp_start: float = 0.1  # penetration weight grows from this fraction to 1 over the first half
    check_hand_points: int = 1024
    check_object_points: int = 4096
    dense_points: int = 8192  # object samples for part distances (contacts)
    accept_penetration: float = 0.003
    accept_contact: float = 0.005
    touch_threshold: float = 0.01  # a finger "touches" a part when an anchor is this close (DexGraspNet's 1 cm)
    dedup_distance: float = 0.01  # accepted grasps whose mean keypoint distance is below this are duplicates
    max_rounds: int = 4


@dataclass
class HumanGrasp:
    """One accepted human grasp with its intent, contacts and summary of the object contact map."""

    obj_id: str
    cate_id: str
    action_id: str
    intent: str
    variant: str
    grasp_type: str
    pose: list[float]
    keypoints: list[list[float]]
    contacts: dict[str, str | None]
    specified: dict[str, str]
    contact_distance: dict[str, float]
    penetration: float
    contact_map: dict[str, Any] = field(default_factory=dict)
    seed: int = 0

    def to_record(self) -> dict[str, Any]:
        """The JSON record (schema in docs/synthesis.md)."""
        return {
            "obj_id": self.obj_id,
            "cate_id": self.cate_id,
            "action_id": self.action_id,
            "intent": self.intent,
            "intent_words": INTENT_WORDS[self.intent],
            "variant": self.variant,
            "grasp_type": self.grasp_type,
            "hand": "human",
            "pose": [round(float(v), 6) for v in self.pose],
            "keypoints": [[round(float(c), 6) for c in p] for p in self.keypoints],
            "contacts": self.contacts,
            "specified": self.specified,
            "contact_distance": {k: round(v, 6) for k, v in self.contact_distance.items()},
            "penetration": round(self.penetration, 6),
            "contact_map": self.contact_map,
            "seed": self.seed,
        }


def _seed(*parts: Any) -> int:
    return zlib.crc32("/".join(str(p) for p in parts).encode()) & 0x7FFFFFFF


class _ObjectData:
    """Per-object samples and fields reused across variants."""

    def __init__(self, obj: ObjectAsset, cfg: SynthesisConfig, device: torch.device, dtype: torch.dtype) -> None:
        self.obj = obj
        self.opt = ObjectCloud.sample(obj, cfg.object_points, seed=1, device=device, dtype=dtype)
        self.check = ObjectCloud.sample(obj, cfg.check_object_points, seed=2, device=device, dtype=dtype)
        self.dense = ObjectCloud.sample(obj, cfg.dense_points, seed=3, device=device, dtype=dtype)
        self.coarse_sdf = coarse_object_sdf(obj)
        self.np_points = self.dense.points.cpu().numpy()
        self.np_normals = self.dense.normals.cpu().numpy()
        self.np_parts = self.dense.part_ids.cpu().numpy()

    def part_samples(self, part: str, limit: int = 1024) -> tuple[Tensor, Tensor]:
        m = self.dense.part_mask(part)
        pts, nrm = self.dense.points[m], self.dense.normals[m]
        if len(pts) > limit:
            idx = torch.linspace(0, len(pts) - 1, limit).long()
            pts, nrm = pts[idx], nrm[idx]
        return pts, nrm


def contact_energy(
    anchors: Tensor, tables: tuple[Tensor, Tensor, Tensor, Tensor], fc: bool, cfg: SynthesisConfig
) -> Tensor:
    """Contact (+ force-closure) energy [b] of anchors [b, N, 3] for one variant's padded contact tables."""
    aidx, amask, ppts, pnrm = tables
    a = anchors[:, aidx]  # [b, G, A, 3]
    nb, ng, na = a.shape[:3]
    # The nearest part sample is found without a graph; the distance to it carries the same gradient as the
    # min over all samples, without cdist's backward over [b, G, A, P].
    with torch.no_grad():
        flat = a.permute(1, 0, 2, 3).reshape(ng, nb * na, 3)
        arg = torch.cdist(flat, ppts).argmin(2).reshape(ng, nb, na).permute(1, 0, 2)  # [b, G, A]
    gi = torch.arange(ng, device=a.device)[None, :, None]
    dmin = (a - ppts[gi, arg]).norm(dim=-1)
    dmin = torch.where(amask, dmin, torch.ones_like(dmin))  # padded anchors lie 1 m away
    e = cfg.w_contact * soft_min(dmin, cfg.contact_tau).sum(1)
    if fc:
        # Each finger's contact normal: the object normals near its closest anchor, weighted by a softmax of
        # the distance. The weights carry the gradient; the normal of one picked sample would be a constant
        # and leave force closure unoptimised.
        best = dmin.argmin(2, keepdim=True)[..., None].expand(-1, -1, 1, 3)
        closest = a.gather(2, best).squeeze(2)  # [b, G, 3]
        dist = (closest[:, :, None] - ppts[None]).norm(dim=-1)  # [b, G, P]
        wts = torch.softmax(-dist / cfg.fc_tau, dim=-1)
        normals = torch.nn.functional.normalize((wts[..., None] * pnrm[None]).sum(2), dim=-1)
        e = e + cfg.w_force_closure * normal_opposition(normals)
    return e


class HumanGraspSynthesizer:
    """Optimises the `human` hand onto objects for intent variants; keeps grasps that pass acceptance."""

    def __init__(
        self, config: SynthesisConfig | None = None, hand: HandModel | None = None, device: str = "cpu"
    ) -> None:
        self.cfg = config or SynthesisConfig()
        self.hand = hand if hand is not None else load_hand("human", device=device)
        self.device = self.hand.device
        self.dtype = self.hand.dtype
        self.fast_sdf = RoundedBoxSDF(self.hand)
        self._fingers = FingerSurfaces(self.hand, self.fast_sdf)
        h = self.hand
        self._anchors = link_points(h, *h.anchor_layout)
        self._pen_points = link_points(h, *h.penetration_layout)
        self._surface = link_points(h, *h.surface_samples(self.cfg.hand_points, seed=0)[:2])
        self._check_surface = link_points(h, *h.surface_samples(self.cfg.check_hand_points, seed=1)[:2])
        self._objects: dict[int, _ObjectData] = {}

    # ------------------------------------------------------------------ helpers
    def _data(self, obj: ObjectAsset) -> _ObjectData:
        key = id(obj)
        if key not in self._objects:
            if len(self._objects) > 8:
                self._objects.clear()
            self._objects[key] = _ObjectData(obj, self.cfg, self.device, self.dtype)
        return self._objects[key]

    def anchor_groups(self, variant: IntentVariant, per_link: int | None = None) -> list[tuple[str, str, list[int]]]:
        """(finger, part, anchor indices) for every finger the variant specifies (optionally per_link per link)."""
        out = []
        links = self.hand.anchor_layout.links.tolist()
        fingers, segs = self.hand.anchor_fingers, self.hand.anchor_segments
        for c in variant.contacts:
            for f in c.fingers:
                idx = [
                    i
                    for i, (af, s) in enumerate(zip(fingers, segs))
                    if af == f and (not c.segments or s in c.segments or f == "palm")
                ]
                if per_link is not None:
                    count: dict[int, int] = {}
                    sub = []
                    for i in idx:
                        count[links[i]] = count.get(links[i], 0) + 1
                        if count[links[i]] <= per_link:
                            sub.append(i)
                    idx = sub
                if not idx:
                    raise ValueError(f"{variant.key}: hand {self.hand.name!r} has no anchors for {f} {c.segments}")
                out.append((f, c.part, idx))
        return out

    def _pen_keypoints_energy(self, pos: Tensor, rot: Tensor) -> Tensor:
        """`HandModel.self_penetration` [B] from link frames already computed."""
        return self.hand.self_penetration_from_points(self._pen_points.transform(pos, rot))

    def _contact_tables(
        self, data: _ObjectData, groups: list[tuple[str, str, list[int]]]
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Padded per-group tables: anchor ids [G, A], their mask, part samples [G, P, 3] and normals."""
        na = max(len(idx) for _, _, idx in groups)
        samples = [data.part_samples(part, self.cfg.energy_part_points) for _, part, _ in groups]
        npts = max(len(p) for p, _ in samples)
        aidx = torch.zeros(len(groups), na, dtype=torch.long, device=self.device)
        amask = torch.zeros(len(groups), na, dtype=torch.bool, device=self.device)
        # Padding samples lie far away, so they are never the nearest to an anchor.
        ppts = torch.full((len(groups), npts, 3), 1e3, dtype=self.dtype, device=self.device)
        pnrm = torch.zeros(len(groups), npts, 3, dtype=self.dtype, device=self.device)
        for g, ((_, _, idx), (pts, nrm)) in enumerate(zip(groups, samples)):
            aidx[g, : len(idx)] = torch.as_tensor(idx, device=self.device)
            amask[g, : len(idx)] = True
            ppts[g, : len(pts)], pnrm[g, : len(pts)] = pts, nrm
        return aidx, amask[None], ppts, pnrm

    # ------------------------------------------------------------------ optimisation
    def optimise(self, obj: ObjectAsset, variant: IntentVariant, init: Tensor) -> Tensor:
        """Run the energy minimisation from initial poses [B, 6 + J]; returns the final poses."""
        return self.optimise_many(obj, [(variant, init)])[0]

    def optimise_many(self, obj: ObjectAsset, jobs: list[tuple[IntentVariant, Tensor]]) -> list[Tensor]:
        """`optimise` for several (variant, initial poses) at once: one batch, one result per job.

        Every term of the energy is per pose and Adam is per element, so each pose follows the same path as
        it would alone; batching only shares the per-iteration cost (kinematics, penetration) between variants.
        """
        cfg, hand = self.cfg, self.hand
        data = self._data(obj)
        sizes = [int(init.shape[0]) for _, init in jobs]
        bounds = np.cumsum([0] + sizes)
        init = torch.cat([i.to(self.device, self.dtype) for _, i in jobs])
        specs = []
        for (variant, _), s0, s1 in zip(jobs, bounds[:-1], bounds[1:]):
            groups = self.anchor_groups(variant, per_link=cfg.energy_anchors_per_link)
            fc = TEMPLATES[variant.grasp].force_closure and len(groups) >= 2
            specs.append((slice(int(s0), int(s1)), self._contact_tables(data, groups), fc))
        lo, hi = (x.to(self.dtype) for x in hand.joint_limits)
        span = (hi - lo).clamp_min(1e-6)
        frac = ((init[:, 6:] - lo) / span).clamp(0.02, 0.98)
        z = torch.logit(frac).clone().requires_grad_()
        t = init[:, :3].clone().requires_grad_()
        aa = init[:, 3:6].clone().requires_grad_()
        q_prior = torch.cat([template_q(hand, TEMPLATES[v.grasp]).expand(n, -1) for (v, _), n in zip(jobs, sizes)])
        opt = torch.optim.Adam(
            [
                {"params": [t], "lr": cfg.lr_translation},
                {"params": [aa], "lr": cfg.lr_rotation},
                {"params": [z], "lr": cfg.lr_joints},
            ]
        )
        base = [g["lr"] for g in opt.param_groups]
        b = init.shape[0]
        op_all = data.opt.points[None].expand(b, -1, -1)
        n_hand = self._surface.local.shape[0]
        for it in range(cfg.iterations):
            scale = 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * it / max(cfg.iterations - 1, 1)))
            for g, lr in zip(opt.param_groups, base):
                g["lr"] = lr * scale
            q = lo + span * torch.sigmoid(z)
            pose = torch.cat([t, aa, q], 1)
            pos, rot = hand.forward_kinematics(pose)
            hp_all = self._surface.transform(pos, rot)
            if it % cfg.refresh_every == 0:
                # Only object points near the hand, and hand points near the object, can penetrate before the
                # next refresh (the hand moves millimetres in between): the energy uses those alone.
                with torch.no_grad():
                    k_obj = min(cfg.near_points, op_all.shape[1])
                    d_all = self.fast_sdf.signed_distance(op_all, pos, rot)
                    near = d_all.topk(k_obj, dim=1, largest=False).indices
                    op = torch.gather(op_all, 1, near[..., None].expand(-1, -1, 3))
                    geoms = self.fast_sdf.nearest_geoms(op, pos, rot, cfg.candidate_geoms)
                    k_hand = min(cfg.near_hand_points, n_hand)
                    hand_near = data.coarse_sdf(hp_all).topk(k_hand, dim=1, largest=False).indices
            anchors = self._anchors.transform(pos, rot)
            per_job = []
            for rows, tables, fc in specs:
                per_job.append(contact_energy(anchors[rows], tables, fc, cfg))
            hp = torch.gather(hp_all, 1, hand_near[..., None].expand(-1, -1, 3))
            e_pen = torch.relu(-data.coarse_sdf(hp)).sum(1)
            e_pen = e_pen + torch.relu(-self.fast_sdf.signed_distance_candidates(op, pos, rot, geoms)).sum(1)
            ramp = cfg.pen_ramp_start + (1.0 - cfg.pen_ramp_start) * min(1.0, it / max(0.5 * cfg.iterations, 1))
            energy = torch.cat(per_job) + cfg.w_penetration * ramp * e_pen
            energy = energy + cfg.w_self_penetration * self._pen_keypoints_energy(pos, rot)
            energy = energy + cfg.w_prior * ((q - q_prior) ** 2).sum(1)
            opt.zero_grad(set_to_none=True)
            energy.sum().backward()
            opt.step()
        with torch.no_grad():
            q = lo + span * torch.sigmoid(z)
            final = torch.cat([t, aa, q], 1).detach()
        return [final[rows] for rows, _, _ in specs]

    # ------------------------------------------------------------------ evaluation
    @torch.no_grad()
    def evaluate(self, obj: ObjectAsset, variant: IntentVariant, poses: Tensor) -> dict[str, Tensor]:
        """Exact penetration (both ways) and specified-contact distances of poses [B, 6 + J]."""
        data = self._data(obj)
        hand = self.hand
        pos, rot = hand.forward_kinematics(poses)
        hp = self._check_surface.transform(pos, rot)
        pen_h = torch.relu(-obj.signed_distance(hp)[0]).amax(1)
        op = data.check.points[None].expand(poses.shape[0], -1, -1)
        pen_o = torch.relu(-self.fast_sdf.signed_distance(op, pos, rot)).amax(1)
        anchors = self._anchors.transform(pos, rot)
        dists = []
        for _, part, idx in self.anchor_groups(variant):
            m = data.dense.part_mask(part)
            dists.append(torch.cdist(anchors[:, idx], data.dense.points[m]).amin((1, 2)))
        contact = torch.stack(dists, 1)
        return {
            "penetration": torch.maximum(pen_h, pen_o),
            "contact": contact,
            "self_penetration": hand.self_penetration(poses),
        }

    @torch.no_grad()
    def finger_part_distances(self, obj: ObjectAsset, poses: Tensor) -> Tensor:
        """Distance [B, 5, n_parts] from each finger's surface to each part (human finger order)."""
        data = self._data(obj)
        pos, rot = self.hand.forward_kinematics(poses)
        b = poses.shape[0]
        d = self._fingers.part_distances(
            pos,
            rot,
            data.dense.points[None].expand(b, -1, -1),
            data.dense.part_ids[None].expand(b, -1),
            len(data.dense.part_names),
        )
        order = [self.hand.finger_names.index(f) for f in HUMAN_FINGERS]
        return d[:, order]

    @torch.no_grad()
    def contact_map_summary(self, obj: ObjectAsset, poses: Tensor) -> list[dict[str, Any]]:
        """Per grasp and part: the largest contact value and the fraction of the part within 5 mm of the hand."""
        data = self._data(obj)
        pos, rot = self.hand.forward_kinematics(poses)
        op = data.check.points[None].expand(poses.shape[0], -1, -1)
        d = self.fast_sdf.signed_distance(op, pos, rot).clamp_min(0.0)
        cmap = contact_map_from_distance(d)
        out = []
        for b in range(poses.shape[0]):
            parts = {}
            for i, name in enumerate(data.check.part_names):
                m = data.check.part_ids == i
                if bool(m.any()):
                    parts[name] = {
                        "max": round(float(cmap[b, m].max()), 4),
                        "touch_fraction": round(float((d[b, m] < 0.005).float().mean()), 4),
                    }
            out.append({"points": data.check.points.shape[0], "seed": 2, "parts": parts})
        return out

    # ------------------------------------------------------------------ public API
    def _initial(self, obj: ObjectAsset, variant: IntentVariant, n: int, seed: int) -> Tensor:
        """Grasp-type templates placed around the variant's part: `n` initial poses [n, 6 + J]."""
        data = self._data(obj)
        pid = data.dense.part_index(variant.place)
        mask = data.np_parts == pid
        ok = mask & approach_mask(data.np_normals, variant.approach)
        if ok.sum() < 4:
            ok = mask
        rng = np.random.default_rng(_seed(obj.obj_id, variant.key, seed))
        return place_templates(
            self.hand, TEMPLATES[variant.grasp], data.np_points[ok], data.np_normals[ok], data.np_points[mask], n, rng
        )

    def synthesize(
        self, obj: ObjectAsset, variant: IntentVariant, n: int | None = None, seed: int = 0, limit: int | None = None
    ) -> list[HumanGrasp]:
        """Optimise `n` candidates for one variant on one object; return the accepted, deduplicated grasps."""
        return self.synthesize_many(obj, [(variant, n or self.cfg.candidates, seed, limit)])[0]

    def synthesize_many(
        self, obj: ObjectAsset, jobs: list[tuple[IntentVariant, int, int, int | None]]
    ) -> list[list[HumanGrasp]]:
        """`synthesize` for several (variant, n, seed, limit) of one object, optimised as one batch."""
        inits = [self._initial(obj, v, n, seed) for v, n, seed, _ in jobs]
        torch.manual_seed(_seed("torch", obj.obj_id, *[(v.key, seed) for v, _, seed, _ in jobs]))
        finals = self.optimise_many(obj, [(v, init) for (v, *_), init in zip(jobs, inits)])
        return [self._accepted(obj, v, poses, seed, limit) for (v, _, seed, limit), poses in zip(jobs, finals)]

    def _accepted(
        self, obj: ObjectAsset, variant: IntentVariant, poses: Tensor, seed: int, limit: int | None
    ) -> list[HumanGrasp]:
        """The optimised poses that pass acceptance, best first, deduplicated, as HumanGrasps."""
        cfg, hand = self.cfg, self.hand
        data = self._data(obj)
        ev = self.evaluate(obj, variant, poses)
        accept = (ev["penetration"] <= cfg.accept_penetration) & (ev["contact"] <= cfg.accept_contact).all(1)
        idx = torch.nonzero(accept).squeeze(1)
        if len(idx) == 0:
            return []
        # Best first (smallest worst contact + penetration), then greedy deduplication on keypoints.
        score = ev["contact"][idx].amax(1) + ev["penetration"][idx]
        idx = idx[score.argsort()]
        kps = hand.keypoints(poses[idx])
        keep: list[int] = []
        for i in range(len(idx)):
            if all(float((kps[i] - kps[j]).norm(dim=-1).mean()) >= cfg.dedup_distance for j in keep):
                keep.append(i)
            if limit is not None and len(keep) >= limit:
                break
        sel = idx[keep]
        poses_k, kps_k = poses[sel], kps[keep]
        fpd = self.finger_part_distances(obj, poses_k)
        summaries = self.contact_map_summary(obj, poses_k)
        groups = self.anchor_groups(variant)
        out = []
        for j, b in enumerate(sel.tolist()):
            contacts: dict[str, str | None] = {}
            for fi, f in enumerate(HUMAN_FINGERS):
                dmin, p = fpd[j, fi].min(0)
                contacts[f] = data.dense.part_names[int(p)] if float(dmin) <= cfg.touch_threshold else None
            spec = {f: part for f, part, _ in groups}
            cd = {f: float(ev["contact"][b, gi]) for gi, (f, _, _) in enumerate(groups)}
            out.append(
                HumanGrasp(
                    obj.obj_id,
                    obj.category,
                    variant.action_id,
                    variant.intent,
                    variant.name,
                    variant.grasp,
                    poses_k[j].tolist(),
                    kps_k[j].tolist(),
                    contacts,
                    spec,
                    cd,
                    float(ev["penetration"][b]),
                    summaries[j],
                    seed,
                )
            )
        return out

    def synthesize_object(
        self, obj: ObjectAsset, grasps: int, seed: int = 0, variants: list[IntentVariant] | None = None
    ) -> list[HumanGrasp]:
        """Up to `grasps` accepted grasps for one object, spread over its category's intent variants."""
        vs = variants if variants is not None else variants_for(obj.category, parts=list(obj.part_names))
        if not vs:
            return []
        rng = np.random.default_rng(_seed(obj.obj_id, "order", seed))
        order = [vs[i] for i in rng.permutation(len(vs))]
        out: list[HumanGrasp] = []
        start = 0
        for r in range(self.cfg.max_rounds):
            need = grasps - len(out)
            if need <= 0:
                break
            # The need is dealt round-robin over the variants from where the last round stopped: every
            # variant is used once before any is used twice, and a variant that failed leaves its grasp to the
            # next. Each batch is sized from the acceptance rate, so few candidates are optimised in vain.
            wants = [0] * len(order)
            for k in range(need):
                wants[(start + k) % len(order)] += 1
            jobs: list[tuple[IntentVariant, int, int, int | None]] = []
            wanted: list[int] = []
            for k in range(len(order)):
                v = (start + k) % len(order)
                if wants[v]:
                    n = math.ceil(wants[v] * self.cfg.candidates_per_grasp)
                    # A batch may return up to twice its share: the surplus covers other variants' shortfalls.
                    jobs.append(
                        (
                            order[v],
                            int(min(self.cfg.candidates, max(self.cfg.min_candidates, n))),
                            seed * 1000 + r,
                            2 * wants[v],
                        )
                    )
                    wanted.append(wants[v])
            start = (start + min(need, len(order))) % len(order)
            got = self.synthesize_many(obj, jobs)
            # Each variant's own share first; a shortfall is then filled from the other variants' surplus, so
            # that one failed batch does not cost another round.
            for g, w in zip(got, wanted):
                out.extend(g[: min(w, max(0, grasps - len(out)))])
            for g, w in zip(got, wanted):
                out.extend(g[w : w + max(0, grasps - len(out))])
        return out
