"""Hand-Object Interaction Retargeting (DexGYS §3.2): human grasps onto Shadow, Allegro and LEAP, batched.

Step 1 copies human joint angles onto similar robot joints (a table per hand in configs/<hand>.toml) and places
the robot root where the human's palm was; step 2 aligns fingertips over (r, t, q); step 3 refines (r, q) with
t fixed under object penetration, self-penetration, joint-limit and contact-map consistency losses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from dexgys.config import check_keys, from_dict, parse_toml, read_toml
from dexgys.errors import DexgysError
from dexgys.geometry import axis_angle_to_matrix, matrix_to_axis_angle
from dexgys.hands import HandModel, load_hand
from dexgys.synthesis.energy import contact_map_from_distance, joint_limit_energy
from dexgys.synthesis.geometry import FingerSurfaces, RoundedBoxSDF, link_points
from dexgys.synthesis.templates import TEMPLATES, template_q

MANO_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "little": 20}
MANO_MCP = {"index": 5, "middle": 9, "ring": 13}


class MappingError(DexgysError, ValueError):
    """A malformed per-hand retargeting table (the message names the file and the entry)."""


@dataclass(frozen=True)
class _JointEntry:
    """One row of a table's [joints]: robot joint = scale * human joint + offset."""

    human: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass
class JointMapping:
    """Step 1's table: robot joint = scale * human joint + offset; robot finger -> human finger.

    Read from `dexgys/synthesis/configs/<hand>.toml`, synthesis's share of a hand's facts (the hand itself is
    `dexgys/hands/configs/<hand>.toml`; why three files: `dexgys.hands.config`).
    """

    hand: str
    fingers: dict[str, str]
    joints: dict[str, tuple[str, float, float]]
    source: str = ""
    calibrate: bool = False
    hoir: dict = field(default_factory=dict)

    @classmethod
    def load(cls, name_or_path: str | Path) -> JointMapping:
        """The packaged table of a hand (shadow, allegro, leap) or a TOML file in the same format."""
        p = Path(str(name_or_path))
        if p.suffix == ".toml" and p.is_file():
            src = str(p)
            doc = read_toml(p, MappingError, "retargeting table")
        else:
            res = resources.files("dexgys.synthesis").joinpath("configs", f"{name_or_path}.toml")
            if not res.is_file():
                raise MappingError(
                    f"no retargeting table for hand {name_or_path!r} "
                    f"(expected dexgys/synthesis/configs/{name_or_path}.toml)"
                )
            src = f"dexgys/synthesis/configs/{name_or_path}.toml"
            doc = parse_toml(res.read_text(), src, MappingError)
        check_keys(doc, ("hand", "calibrate", "fingers", "joints", "hoir"), "", src, MappingError)
        for key in ("hand", "fingers", "joints"):
            if key not in doc:
                raise MappingError(f"{src}: missing field {key!r}")
        joints = {}
        for rj, e in doc["joints"].items():
            j = from_dict(_JointEntry, e, source=src, name=f"joints.{rj}", error=MappingError)
            joints[rj] = (j.human, j.scale, j.offset)
        over = dict(doc.get("hoir", {}))
        # Checked as HOIRConfig's fields, kept as written: the dataset builder's stage keys hash the table.
        from_dict(HOIRConfig, over, source=src, name="hoir", error=MappingError)
        return cls(str(doc["hand"]), dict(doc["fingers"]), joints, src, bool(doc.get("calibrate", False)), over)

    def validate(self, robot: HandModel, human: HandModel) -> None:
        """Check every name against the two hand models."""
        for rj, (hj, _, _) in self.joints.items():
            if rj not in robot.joint_names:
                raise MappingError(f"{self.source}: joints.{rj}: hand {robot.name!r} has no joint {rj!r}")
            if hj not in human.joint_names:
                raise MappingError(f"{self.source}: joints.{rj}: human hand has no joint {hj!r}")
        for rf, hf in self.fingers.items():
            if rf not in robot.finger_names:
                raise MappingError(f"{self.source}: fingers.{rf}: hand {robot.name!r} has no finger {rf!r}")
            if hf not in MANO_TIPS:
                raise MappingError(f"{self.source}: fingers.{rf}: {hf!r} is not a human finger")


@dataclass
class HOIRConfig:
    """HOIR settings; defaults are the paper's (20 iterations at lr 0.01, then 300 at lr 1e-4)."""

    step2_iterations: int = 20
    step2_lr: float = 0.01
    step3_iterations: int = 300
    step3_lr: float = 1e-4
    lambda_pen: float = 100.0
    lambda_spen: float = 10.0
    lambda_joint: float = 10.0
    lambda_cmap: float = 10.0
    lambda_tip: float = 1.0  # fingertip loss weight when it joins step 3 (all-in-one-stage)
    object_points: int = 1024  # object samples per grasp for the step-3 losses
    near_points: int = 128  # of which the nearest to the step-2 hand enter the losses
    candidate_geoms: int = 2  # nearest hand geoms kept per object point
    refresh_every: int = 100  # re-pick near points and geoms (the hand moves millimetres)
    batch_size: int = 256
    clamp_step2: bool = True  # project joint angles into the limits during step 2
    couple: bool = True  # keep the hand's coupled joints on their couplings (the Shadow's distal
    # pairs; False: DexGYSNet's 22 free joints)


@dataclass
class HOIRResult:
    """Robot poses after each step that ran [B, 6 + J]."""

    step1: Tensor
    step2: Tensor | None = None
    step3: Tensor | None = None
    extra: dict = field(default_factory=dict)

    @property
    def final(self) -> Tensor:
        """The last pose computed."""
        return self.step3 if self.step3 is not None else (self.step2 if self.step2 is not None else self.step1)


def _frame(hand: HandModel) -> np.ndarray:
    """Columns: palm normal, finger direction, their cross product (the hand's canonical frame)."""
    n = np.asarray(hand.config.palm_normal, dtype=np.float64)
    f = np.asarray(hand.config.fingers_axis, dtype=np.float64)
    n, f = n / np.linalg.norm(n), f / np.linalg.norm(f)
    f = f - (f @ n) * n
    f /= np.linalg.norm(f)
    return np.stack([n, f, np.cross(n, f)], axis=1)


def _palm_reference(hand: HandModel, knuckles: np.ndarray) -> np.ndarray:
    """Knuckle centroid moved along the palm normal onto the palm's front surface (root frame, open pose)."""
    n = np.asarray(hand.config.palm_normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    link, local, _ = hand.surface_samples(2048, seed=0)
    palm_ids = [hand.link_index(p) for p in hand.config.palm_links]
    pose = hand.open_pose(1, dtype=torch.float64)
    pts = hand.surface_points(pose, n=2048, seed=0)[0].cpu().numpy()
    sel = np.isin(link.cpu().numpy(), palm_ids)
    c = knuckles.mean(0)
    if sel.any():
        h = np.percentile((pts[sel] - c) @ n, 95)
        c = c + h * n
    return c


class HOIR:
    """Retargets human grasps (poses + keypoints) onto one robot hand."""

    def __init__(
        self,
        hand: str | HandModel,
        config: HOIRConfig | None = None,
        mapping: JointMapping | None = None,
        human: HandModel | None = None,
        device: str = "cpu",
    ) -> None:
        self.robot = load_hand(hand, device=device) if isinstance(hand, str) else hand
        self.human = human if human is not None else load_hand("human", device=self.robot.device)
        self.mapping = mapping or JointMapping.load(self.robot.name)
        # Per-hand defaults from the table's [hoir] section; an explicit config wins.
        self.cfg = config or HOIRConfig(**self.mapping.hoir)
        self.mapping.validate(self.robot, self.human)
        self.device, self.dtype = self.robot.device, self.robot.dtype
        r, h = self.robot, self.human
        self.fast_sdf = RoundedBoxSDF(r)
        self._pen_points = link_points(r, *r.penetration_layout)
        self._fingers: FingerSurfaces | None = None
        # Step 1 tables.
        rj = [r.joint_names.index(j) for j in self.mapping.joints]
        hj = [h.joint_names.index(v[0]) for v in self.mapping.joints.values()]
        self._rj = torch.tensor(rj, dtype=torch.long, device=self.device)
        self._hj = torch.tensor(hj, dtype=torch.long, device=self.device)
        self._scale = torch.tensor([v[1] for v in self.mapping.joints.values()], dtype=self.dtype, device=self.device)
        self._offset = torch.tensor([v[2] for v in self.mapping.joints.values()], dtype=self.dtype, device=self.device)
        self.robot_fingers = [f for f in r.finger_names if f in self.mapping.fingers]
        self._tip_r = torch.tensor([r.finger_names.index(f) for f in self.robot_fingers], device=self.device)
        self._tip_h = torch.tensor([MANO_TIPS[self.mapping.fingers[f]] for f in self.robot_fingers], device=self.device)
        # Root alignment: robot frame -> human frame, and the palm reference points of both.
        self._align = torch.tensor(_frame(h) @ _frame(r).T, dtype=self.dtype, device=self.device)
        hk = h.keypoints(h.open_pose(1, dtype=torch.float64))[0].cpu().numpy()
        c_h = _palm_reference(h, hk[list(MANO_MCP.values())])
        pos, _ = r.forward_kinematics(r.open_pose(1, dtype=torch.float64))
        fingers = {f.name: f for f in r.config.fingers}
        kn = np.stack(
            [
                pos[0, r.link_index(fingers[rf].links[0])].cpu().numpy()
                for rf, hf in self.mapping.fingers.items()
                if hf in MANO_MCP
            ]
        )
        c_r = _palm_reference(r, kn)
        self._c_h = torch.tensor(c_h, dtype=self.dtype, device=self.device)
        self._c_r = torch.tensor(c_r, dtype=self.dtype, device=self.device)
        if self.mapping.calibrate:
            self._calibrate_offsets()

    def _calibrate_offsets(self, iterations: int = 300) -> None:
        """Replace the table's offsets by the mean joint residual of fingertip IK on the grasp templates.

        Robot joints rarely share the human's zero: on the canonical open pose and the six grasp-type
        postures (root at the origin), robot joints are solved for the human fingertips, and each mapped
        joint's offset becomes mean(q_robot - scale * q_human). Deterministic; runs once per HOIR.
        """
        h = self.human
        qs = [h.open_pose(1)[0, 6:]] + [template_q(h, t) for t in TEMPLATES.values()]
        hp = torch.cat([torch.zeros(len(qs), 6, dtype=self.dtype, device=self.device), torch.stack(qs)], 1)
        targets = self.fingertip_targets(h.keypoints(hp))
        init = self.initial_pose(hp)
        x = init[:, 6:].clone().requires_grad_()
        opt = torch.optim.Adam([x], lr=0.02)
        for _ in range(iterations):
            loss = self.fingertip_loss(torch.cat([init[:, :6], x], 1), targets).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                x[:] = self.robot.clamp_joints(x)
        with torch.no_grad():
            resid = x[:, self._rj] - hp[:, 6:][:, self._hj] * self._scale
            self._offset = resid.mean(0)

    # ------------------------------------------------------------------ step 1
    def initial_pose(self, human_pose: Tensor, copy_joints: bool = True) -> Tensor:
        """Step 1: the robot root placed like the human palm; joints copied through the table (or open)."""
        b = human_pose.shape[0]
        hp = human_pose.to(self.device, self.dtype)
        r_h = axis_angle_to_matrix(hp[:, 3:6])
        r_r = r_h @ self._align
        t_r = hp[:, :3] + (r_h @ self._c_h) - (r_r @ self._c_r)
        if copy_joints:
            q = torch.zeros(b, self.robot.dof, dtype=self.dtype, device=self.device)
            q[:, self._rj] = hp[:, 6:][:, self._hj] * self._scale + self._offset
        else:
            q = self.robot.open_pose(b)[:, 6:]
        q = self._joints(q)
        return torch.cat([t_r, matrix_to_axis_angle(r_r), q], 1)

    # ------------------------------------------------------------------ step 2
    def fingertip_targets(self, keypoints: Tensor) -> Tensor:
        """Human fingertip keypoints [B, F, 3] of the robot's mapped fingers (little dropped on 4-finger hands)."""
        return keypoints.to(self.device, self.dtype)[:, self._tip_h]

    def fingertip_loss(self, pose: Tensor, targets: Tensor) -> Tensor:
        """Sum over mapped fingers of squared fingertip distances [B] (paper eq. 2)."""
        tips = self.robot.fingertips(pose)[:, self._tip_r]
        return ((tips - targets) ** 2).sum((1, 2))

    def align_fingertips(
        self, init: Tensor, targets: Tensor, iterations: int | None = None, lr: float | None = None
    ) -> Tensor:
        """Step 2: Adam over (r, t, q) on the fingertip loss."""
        cfg = self.cfg
        x = init.clone().requires_grad_()
        opt = torch.optim.Adam([x], lr=cfg.step2_lr if lr is None else lr)
        for _ in range(cfg.step2_iterations if iterations is None else iterations):
            loss = self.fingertip_loss(x, targets).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if cfg.clamp_step2:
                with torch.no_grad():
                    x[:, 6:] = self._joints(x[:, 6:])
        return x.detach()

    def _joints(self, q: Tensor) -> Tensor:
        """Joint angles in the limits and, with `couple`, on the hand's couplings."""
        q = self.robot.clamp_joints(q)
        return self.robot.couplings.project(q) if self.cfg.couple else q

    # ------------------------------------------------------------------ step 3
    def _near(self, pose: Tensor, object_points: Tensor) -> tuple[Tensor, Tensor]:
        """Per grasp, the object points nearest the hand [B, K, 3] and their nearest geoms [B, K, C]."""
        cfg = self.cfg
        with torch.no_grad():
            pos, rot = self.robot.forward_kinematics(pose)
            k = min(cfg.near_points, object_points.shape[1])
            # Pre-select by the cheap bound, then rank exactly: the dense exact SDF on every point is costly.
            lb = self.fast_sdf.bound_distance(object_points, pos, rot).amin(-1)
            k2 = min(2 * k, object_points.shape[1])
            pre = lb.topk(k2, dim=1, largest=False).indices
            pts2 = torch.gather(object_points, 1, pre[..., None].expand(-1, -1, 3))
            d = self.fast_sdf.signed_distance(pts2, pos, rot)
            idx = d.topk(k, dim=1, largest=False).indices
            pts = torch.gather(pts2, 1, idx[..., None].expand(-1, -1, 3))
            cand = self.fast_sdf.nearest_geoms(pts, pos, rot, cfg.candidate_geoms)
        return pts, cand

    def refine(
        self,
        init: Tensor,
        object_points: Tensor,
        target_pose: Tensor | None = None,
        fix_translation: bool = True,
        tip_targets: Tensor | None = None,
        schedule: list[tuple[int, float]] | None = None,
    ) -> Tensor:
        """Step 3 (and its ablations): Adam over (r, q) (or (r, t, q)) on pen, spen, joint and cmap losses.

        object_points [B, N, 3]: each grasp's object cloud. The contact-map target is `target_pose`'s map
        (step 2's result; default `init`). With `tip_targets` the fingertip loss joins (all-in-one-stage).
        """
        cfg, robot = self.cfg, self.robot
        schedule = schedule or [(cfg.step3_iterations, cfg.step3_lr)]
        target_pose = init if target_pose is None else target_pose
        pts, cand = self._near(target_pose, object_points)
        with torch.no_grad():
            pos, rot = robot.forward_kinematics(target_pose)
            target_map = contact_map_from_distance(
                self.fast_sdf.signed_distance_candidates(pts, pos, rot, cand).clamp_min(0.0)
            )
        t = init[:, :3].clone().requires_grad_(not fix_translation)
        rq = init[:, 3:].clone().requires_grad_()
        params = [rq] if fix_translation else [t, rq]
        lo, hi = (v.to(self.dtype) for v in robot.joint_limits)
        it = 0
        for n_it, lr in schedule:
            opt = torch.optim.Adam(params, lr=lr)
            for _ in range(n_it):
                if it > 0 and it % cfg.refresh_every == 0:
                    pose_now = torch.cat([t, rq], 1).detach()
                    new_pts, cand = self._near(pose_now, object_points)
                    if not fix_translation or tip_targets is not None:
                        # The hand may travel: the map target follows the re-picked points.
                        with torch.no_grad():
                            p2, r2 = robot.forward_kinematics(target_pose)
                            c2 = self.fast_sdf.nearest_geoms(new_pts, p2, r2, cfg.candidate_geoms)
                            target_map = contact_map_from_distance(
                                self.fast_sdf.signed_distance_candidates(new_pts, p2, r2, c2).clamp_min(0.0)
                            )
                        pts = new_pts
                    else:
                        cand = self.fast_sdf.nearest_geoms(
                            pts, *robot.forward_kinematics(pose_now), cfg.candidate_geoms
                        )
                pose = torch.cat([t, rq], 1)
                pos, rot = robot.forward_kinematics(pose)
                d = self.fast_sdf.signed_distance_candidates(pts, pos, rot, cand)
                l_pen = torch.relu(-d).sum(1)
                l_cmap = ((contact_map_from_distance(d.clamp_min(0.0)) - target_map) ** 2).sum(1)
                l_spen = robot.self_penetration_from_points(self._pen_points.transform(pos, rot))
                l_joint = joint_limit_energy(pose[:, 6:], lo, hi)
                loss = (
                    cfg.lambda_pen * l_pen
                    + cfg.lambda_spen * l_spen
                    + cfg.lambda_joint * l_joint
                    + cfg.lambda_cmap * l_cmap
                )
                if tip_targets is not None:
                    loss = loss + cfg.lambda_tip * self.fingertip_loss(pose, tip_targets)
                opt.zero_grad(set_to_none=True)
                loss.sum().backward()
                opt.step()
                if cfg.couple and len(robot.couplings):
                    with torch.no_grad():  # projected steps: the coupled pair moves as one degree of freedom
                        rq[:, 3:] = robot.couplings.project(rq[:, 3:])
                it += 1
        out = torch.cat([t, rq], 1).detach()
        out[:, 6:] = self._joints(out[:, 6:])
        return out

    # ------------------------------------------------------------------ the pipeline
    def retarget(
        self,
        human_pose: Tensor,
        keypoints: Tensor,
        object_points: Tensor | None = None,
        steps: tuple[int, ...] = (1, 2, 3),
        mode: str = "three_stage",
    ) -> HOIRResult:
        """Run HOIR on a batch: human poses [B, 27], MANO keypoints [B, 21, 3], object clouds [B, N, 3].

        steps: any of (1,), (2,), (1, 2), (1, 2, 3); mode: "three_stage" (paper), "one_stage" (all losses at
        once over (r, t, q)) or "free_translation" (step 3 also moves t).
        """
        if mode not in ("three_stage", "one_stage", "free_translation"):
            raise ValueError(f"mode must be three_stage, one_stage or free_translation, got {mode!r}")
        targets = self.fingertip_targets(keypoints)
        p1 = self.initial_pose(human_pose, copy_joints=1 in steps)
        res = HOIRResult(step1=p1)
        if mode == "one_stage":
            if object_points is None:
                raise ValueError("one_stage needs object_points")
            cfg = self.cfg
            res.step3 = self.refine(
                p1,
                object_points.to(self.device, self.dtype),
                target_pose=None,
                fix_translation=False,
                tip_targets=targets,
                schedule=[(cfg.step2_iterations, cfg.step2_lr), (cfg.step3_iterations, cfg.step3_lr)],
            )
            return res
        if 2 in steps:
            res.step2 = self.align_fingertips(p1, targets)
        if 3 in steps:
            if object_points is None:
                raise ValueError("step 3 needs object_points")
            base = res.step2 if res.step2 is not None else p1
            res.step3 = self.refine(
                base, object_points.to(self.device, self.dtype), fix_translation=(mode == "three_stage")
            )
        return res

    def retarget_batched(
        self,
        human_pose: Tensor,
        keypoints: Tensor,
        object_points: Tensor | None = None,
        steps: tuple[int, ...] = (1, 2, 3),
        mode: str = "three_stage",
        progress: Callable[[int], object] | None = None,
    ) -> Tensor:
        """`retarget` in chunks of `batch_size`; returns the final poses [B, 6 + J]."""
        out = []
        bs = self.cfg.batch_size
        for s in range(0, human_pose.shape[0], bs):
            op = None if object_points is None else object_points[s : s + bs]
            out.append(self.retarget(human_pose[s : s + bs], keypoints[s : s + bs], op, steps, mode).final)
            if progress is not None:
                progress(min(bs, human_pose.shape[0] - s))
        return torch.cat(out) if out else torch.zeros(0, 6 + self.robot.dof)

    # ------------------------------------------------------------------ contacts
    @torch.no_grad()
    def finger_part_distances(self, pose: Tensor, cloud_points: Tensor, cloud_parts: Tensor, n_parts: int) -> Tensor:
        """Distance [B, F, n_parts] from each robot finger's surface to each part (cloud [B, N, 3] + part ids)."""
        if self._fingers is None:
            self._fingers = FingerSurfaces(self.robot, self.fast_sdf)
        pos, rot = self.robot.forward_kinematics(pose)
        return self._fingers.part_distances(pos, rot, cloud_points, cloud_parts, n_parts)
