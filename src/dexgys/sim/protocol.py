"""dexgys's own grasp tests, dexgys-fc and dexgys-gravity6: dexgys's pregrasp/squeeze rule, then pushes or gravity.

Neither is a reference's test: the pregrasp (palm backed off 1 cm, contacts opened by 1 cm along their normals)
and the squeeze (q_squeeze = 2 q - q_pre) are dexgys's construction. dexgys-fc then pushes as DexGraspBench does
(six pushes of 10 x mass newtons, 5 cm / 15 degrees); dexgys-gravity6 follows the paper's words (the fingers
contract under each of six gravity directions). They exist because the `default` dataset was filtered with them
and because their pregrasp is gentler on grasps that touch the object at many points. The reference tests are
`dexgys.sim.dgb` (dgb-fc) and `dexgys.sim.dgn` (dgn-gravity6).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from dexgys.hands import HandModel
from dexgys.sim.config import SimConfig
from dexgys.sim.coupled import map_onto_hand, mark_uncoupled
from dexgys.sim.result import INVALID_POSE, NO_CONTACT, PENETRATION, SLIP, UNSTABLE, SimResult
from dexgys.sim.scene import Scene, build_scene

DEXGYS_PROTOCOLS = ("dexgys-fc", "dexgys-gravity6")
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


def _quat_wxyz(rotvec: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_rotvec(rotvec).as_quat()
    return np.array([w, x, y, z])


def _angle_deg(quat_wxyz: np.ndarray) -> float:
    w = min(1.0, abs(float(quat_wxyz[0])) / max(float(np.linalg.norm(quat_wxyz)), 1e-12))
    return float(np.degrees(2.0 * np.arccos(w)))


class GraspSimulator:
    """Simulates grasps of one hand on one object; builds the model once and reuses one MjData."""

    def __init__(self, hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None) -> None:
        self.hand = hand
        self.cfg = cfg
        self.scene: Scene = build_scene(hand, obj, cfg, decomposition)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self._saved = mujoco.MjData(self.model)
        lo, hi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
        self.lower, self.upper = lo, hi
        self.act = cfg.actuation_for(hand.name)
        self.palm_normal = np.asarray(hand.config.palm_normal, dtype=float)
        self.palm_normal /= np.linalg.norm(self.palm_normal)
        m = self.model
        self._hand_body = np.zeros(m.nbody, dtype=bool)
        self._hand_body[self.scene.hand_bodies] = True
        self._geom_body = m.geom_bodyid.copy()
        self._body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)]

    # ----- the three poses of a grasp --------------------------------------------------------------------
    def phases(self, pose: np.ndarray) -> dict[str, np.ndarray]:
        """Root positions, root quaternion (w, x, y, z) and joint targets of pregrasp, grasp and squeeze.

        Rule: the pregrasp backs the palm off `grasp.backoff` against its facing direction and opens the
        joints so that every hand-object contact within `grasp.contact_margin` of the grasp moves `backoff`
        out along the object's normal (one damped least-squares step on the contact Jacobians; joints that
        carry no contact stay). The squeeze keeps the grasp root with q_squeeze = 2 q - q_pre (clipped to the
        joint limits), pressing each contact `backoff` into the object.
        """
        g = self.cfg.grasp
        t, aa, q = pose[:3], pose[3:6], np.clip(pose[6:], self.lower, self.upper)
        rot = Rotation.from_rotvec(aa).as_matrix()
        facing = rot @ self.palm_normal
        t_pre = t - g.backoff * facing
        quat = _quat_wxyz(aa)
        dq = self._opening(t, quat, q, facing)
        q_pre = np.clip(q + dq, self.lower, self.upper)
        if self.act.coupled and len(self.hand.couplings):
            q_pre = self.hand.couplings.project(q_pre)  # the opening keeps each coupled pair on its coupling
        q_squeeze = np.clip(2 * q - q_pre, self.lower, self.upper)  # pressing past a limit only loads the limit
        return {"t_pre": t_pre, "t": t, "quat": quat, "q_pre": q_pre, "q": q, "q_squeeze": q_squeeze}

    def _opening(self, t: np.ndarray, quat: np.ndarray, q: np.ndarray, facing: np.ndarray) -> np.ndarray:
        """Joint change moving each near contact `backoff` out along its normal despite the palm's retreat."""
        g = self.cfg.grasp
        m, d, s = self.model, self.data, self.scene
        margin = m.geom_margin.copy()
        m.geom_margin[:] = g.contact_margin
        try:
            self._set(t, quat, q)
        finally:
            m.geom_margin[:] = margin
        rows, rhs = [], []
        jacp = np.zeros((3, m.nv))
        ob = s.obj_body
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = self._geom_body[c.geom[0]], self._geom_body[c.geom[1]]
            if b1 == ob and self._hand_body[b2]:
                hb, normal = b2, np.array(c.frame[:3])  # MuJoCo's normal points from geom1 to geom2
            elif b2 == ob and self._hand_body[b1]:
                hb, normal = b1, -np.array(c.frame[:3])
            else:
                continue
            mujoco.mj_jac(m, d, jacp, None, c.pos, hb)
            jn = normal @ jacp[:, s.hand_dadr]
            if np.linalg.norm(jn) < 1e-9:
                continue  # a palm contact: only the root moves it
            rows.append(jn)
            # The retreating root drags the point by -backoff * facing; the joints make up the rest.
            rhs.append(g.backoff * (1.0 + float(normal @ facing)))
        if not rows:
            return np.zeros_like(q)
        jm, r = np.asarray(rows), np.asarray(rhs)
        lam = g.damping**2
        return jm.T @ np.linalg.solve(jm @ jm.T + lam * np.eye(len(r)), r)

    # ----- state helpers ------------------------------------------------------------------------------------
    def _set(self, t: np.ndarray, quat: np.ndarray, q: np.ndarray) -> None:
        s, d = self.scene, self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[s.root_qadr : s.root_qadr + 3] = t
        d.qpos[s.root_qadr + 3 : s.root_qadr + 7] = quat
        d.qpos[s.hand_qadr] = q
        d.qpos[s.obj_qadr : s.obj_qadr + 3] = 0.0
        d.qpos[s.obj_qadr + 3 : s.obj_qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        d.mocap_pos[s.mocap_id] = t
        d.mocap_quat[s.mocap_id] = quat
        d.ctrl[:] = self.scene.ctrl_matrix @ q
        mujoco.mj_forward(self.model, d)

    def hand_object_contacts(self) -> tuple[list[str], float]:
        """Hand links touching the object and the deepest penetration (m, >= 0)."""
        d = self.data
        links: set[str] = set()
        depth = 0.0
        ob = self.scene.obj_body
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = self._geom_body[c.geom[0]], self._geom_body[c.geom[1]]
            if b1 == ob and self._hand_body[b2]:
                hb = b2
            elif b2 == ob and self._hand_body[b1]:
                hb = b1
            else:
                continue
            links.add(self._body_names[hb])
            depth = max(depth, -float(c.dist))
        return sorted(links), depth

    def object_offset(self) -> tuple[float, float]:
        """The object's displacement from where a test puts it (origin, unrotated): translation (m), angle (deg)."""
        s, d = self.scene, self.data
        pos = d.qpos[s.obj_qadr : s.obj_qadr + 3]
        quat = d.qpos[s.obj_qadr + 3 : s.obj_qadr + 7]
        return float(np.linalg.norm(pos)), _angle_deg(quat)

    def _finite(self) -> bool:
        d = self.data
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        return bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()) and not bad

    def _drive(self, steps: int, t0: np.ndarray | None, t1: np.ndarray | None, q0: np.ndarray, q1: np.ndarray) -> bool:
        """Interpolate mocap position and joint targets linearly over `steps`; False if the run diverged."""
        m, d, mid = self.model, self.data, self.scene.mocap_id
        for k in range(steps):
            a = (k + 1) / steps
            if t0 is not None and t1 is not None:
                d.mocap_pos[mid] = t0 + a * (t1 - t0)
            d.ctrl[:] = self.scene.ctrl_matrix @ (q0 + a * (q1 - q0))
            mujoco.mj_step(m, d)
        return self._finite()

    def _hold(self, steps: int, check_every: int, max_t: float, max_r: float) -> tuple[bool, float, float]:
        """Step with fixed targets; returns (within tolerance at the end, translation m, rotation degrees).

        Stops early once the object is out of tolerance, or, with `settle` configured, once it has been at rest
        for `settle.time` and even a constant drift at its current speed could not leave the tolerance by the
        end (the remaining steps cannot change the outcome).
        """
        m, d, s = self.model, self.data, self.scene
        st = self.cfg.settle
        dt_step = m.opt.timestep
        need = max(1, int(round(st.time / (check_every * dt_step)))) if st.enabled else 0
        calm = 0
        done = 0
        while done < steps:
            n = min(check_every, steps - done)
            for _ in range(n):
                mujoco.mj_step(m, d)
            done += n
            if not self._finite():
                return False, float("nan"), float("nan")
            dt, dr = self.object_offset()
            if dt >= max_t or dr >= max_r:
                return False, dt, dr
            if st.enabled:
                v = float(np.linalg.norm(d.qvel[s.obj_dadr : s.obj_dadr + 3]))
                w = float(np.degrees(np.linalg.norm(d.qvel[s.obj_dadr + 3 : s.obj_dadr + 6])))
                calm = calm + 1 if (v < st.speed and w < st.angular_speed) else 0
                left = (steps - done) * dt_step
                if calm >= need and dt + v * left < max_t and dr + w * left < max_r:
                    return True, dt, dr
        dt, dr = self.object_offset()
        return True, dt, dr

    # ----- the test -------------------------------------------------------------------------------------------
    def run(self, pose: np.ndarray | Any, protocol: str = "dexgys-fc", stop_early: bool = False) -> SimResult:
        """Simulate one grasp pose [6 + J] (metres, axis-angle, radians) under "dexgys-fc" or "dexgys-gravity6".

        `stop_early`: stop at the first direction that decides the verdict (under gravity6 with aggregate "any",
        the first that holds; with "all", or under fc, the first that fails). The verdict is the full test's;
        the per-direction fields, contacts and failure reason describe the directions run (under "any" a failed
        grasp runs all six, so everything but a success's per-direction fields is as in the full test).
        """
        if protocol not in DEXGYS_PROTOCOLS:
            raise ValueError(f"protocol must be one of {DEXGYS_PROTOCOLS}, got {protocol!r}")
        pose = np.asarray(pose, dtype=float).reshape(-1)
        res = SimResult(success=False, protocol=protocol)
        if pose.shape[0] != 6 + self.hand.dof or not np.isfinite(pose).all():
            res.failure_reason = INVALID_POSE
            res.detail = (
                f"pose must be {6 + self.hand.dof} finite numbers for hand {self.hand.name!r}, "
                f"got {pose.shape[0]}" + ("" if np.isfinite(pose).all() else " with non-finite values")
            )
            return res
        cfg, m = self.cfg, self.model
        pose, res.coupling_error = map_onto_hand(self.hand, pose, self.act)
        ph = self.phases(pose)
        limit = cfg.grasp.max_penetration

        depth, depth_pre = self.static_depths(ph)
        res.sim_penetration = depth
        if depth > limit or depth_pre > limit:
            res.failure_reason = PENETRATION
            which = "grasp" if depth >= depth_pre else "pregrasp"
            res.detail = (
                f"{which} penetrates the object by {100 * max(depth, depth_pre):.2f} cm (> {100 * limit:.2f} cm)"
            )
            return res

        m.opt.gravity[:] = 0.0
        self._diverged: list[str] = []
        if not self.approach(ph):
            return self._unstable(res, "approach")
        # Whether the closed hand touches the object at all, before any load: under gravity6 an object that
        # drops out during the squeeze leaves no contact behind, yet it was touched (a slip, not a miss).
        touched = bool(self.hand_object_contacts()[0])
        if protocol == "dexgys-fc":
            if not self.squeeze(ph):
                return self._unstable(res, "squeeze")
            res.contacts, _ = self.hand_object_contacts()
            res.n_contacts = len(res.contacts)
            self._run_fc(res, stop_early)
        else:
            self._run_gravity6(res, ph, stop_early)
        ok = list(res.direction_success.values())
        res.success_all = bool(all(ok))
        res.success_any = bool(any(ok))
        if protocol == "dexgys-fc":
            res.success = res.success_all
        else:
            res.success = res.success_any if cfg.dexgys_gravity6.aggregate == "any" else res.success_all
        if not res.success:
            failed = [k for k, v in res.direction_success.items() if not v]
            if self._diverged:
                res.failure_reason = UNSTABLE
                res.detail = "simulation diverged under " + ", ".join(self._diverged)
            else:
                res.failure_reason = NO_CONTACT if res.n_contacts == 0 and not touched else SLIP
                res.detail = "object left the tolerance under " + ", ".join(
                    f"{k} ({100 * res.translation[k]:.1f} cm, {res.rotation[k]:.1f} deg)" for k in failed
                )
                mark_uncoupled(res)
        return res

    def static_depths(self, ph: dict[str, np.ndarray]) -> tuple[float, float]:
        """Deepest hand-object contact (m) of the grasp and of the pregrasp of `phases` output `ph`, static."""
        self._set(ph["t"], ph["quat"], ph["q"])
        _, depth = self.hand_object_contacts()
        self._set(ph["t_pre"], ph["quat"], ph["q_pre"])
        _, depth_pre = self.hand_object_contacts()
        return depth, depth_pre

    def approach(self, ph: dict[str, np.ndarray]) -> bool:
        """Drive pregrasp -> grasp of `ph` from the pregrasp state (after `static_depths`); False if diverged."""
        cfg = self.cfg
        return self._drive(cfg.steps(cfg.grasp.approach_time), ph["t_pre"], ph["t"], ph["q_pre"], ph["q"])

    def squeeze(self, ph: dict[str, np.ndarray]) -> bool:
        """Drive the joints grasp -> squeeze targets of `ph` (root held, after `approach`); False if diverged."""
        return self._drive(self.cfg.steps(self.cfg.grasp.squeeze_time), None, None, ph["q"], ph["q_squeeze"])

    def _unstable(self, res: SimResult, phase: str) -> SimResult:
        res.failure_reason = UNSTABLE
        res.detail = f"simulation diverged during the {phase}"
        return res

    def _run_fc(self, res: SimResult, stop_early: bool = False) -> None:
        cfg, m, d = self.cfg, self.model, self.data
        fc = cfg.dexgys_fc
        mujoco.mj_copyData(self._saved, m, d)
        force = fc.push_acceleration * cfg.object.mass
        steps = cfg.steps(fc.push_time)
        ob = self.scene.obj_body
        for name, direction in DIRECTIONS.items():
            mujoco.mj_copyData(d, m, self._saved)
            d.xfrc_applied[ob, :3] = force * np.asarray(direction)
            ok, dt, dr = self._hold(steps, fc.check_every, fc.max_translation, fc.max_rotation)
            d.xfrc_applied[ob, :] = 0.0
            if not np.isfinite(dt):
                self._diverged.append(name)
            res.direction_success[name] = ok
            res.translation[name] = dt
            res.rotation[name] = dr
            if stop_early and not ok:
                break

    def _run_gravity6(self, res: SimResult, ph: dict[str, np.ndarray], stop_early: bool = False) -> None:
        cfg, m, d = self.cfg, self.model, self.data
        g6 = cfg.dexgys_gravity6
        mujoco.mj_copyData(self._saved, m, d)
        steps = cfg.steps(g6.hold_time)
        contacts: set[str] = set()
        try:
            for name, direction in DIRECTIONS.items():
                mujoco.mj_copyData(d, m, self._saved)
                m.opt.gravity[:] = g6.gravity * np.asarray(direction)
                if not self.squeeze(ph):
                    ok, dt, dr = False, float("nan"), float("nan")
                else:
                    links, _ = self.hand_object_contacts()
                    contacts.update(links)
                    ok, dt, dr = self._hold(steps, g6.check_every, g6.max_translation, g6.max_rotation)
                if not np.isfinite(dt):
                    self._diverged.append(name)
                res.direction_success[name] = ok
                res.translation[name] = dt
                res.rotation[name] = dr
                if stop_early and ok == (g6.aggregate == "any"):
                    break  # "any" is decided by a hold, "all" by a failure
        finally:
            m.opt.gravity[:] = 0.0
        res.contacts = sorted(contacts)
        res.n_contacts = len(res.contacts)
