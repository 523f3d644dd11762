"""Joint couplings: pairs of joints a hand cannot move independently (the Shadow Hand's distal joints).

The DexGYS Shadow MJCF (OpenAI's hand, `shared/assets/hands/shadow_dexgys/shadow_hand.xml`, `<tendon>`) ties
each finger's distal joint J0 to its middle joint J1 with a fixed tendon `0.00705 J0 - 0.00805 J1` limited to
+-0.001, and its actuator drives J1 only; the real hand and DexGraspBench drive the two with one actuator on
their sum. A `Coupling` is that pair: `coef . (q_a, q_b)` must stay within `range`.

A pose is mapped onto the coupled hand by keeping the sum q_a + q_b (what the one actuator commands) and moving
the split into the band (`project`); where no split of that sum is feasible the sum is clipped to the feasible
range first. Everything is batched and works in numpy and torch alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import torch
from torch import Tensor

# Every operation takes numpy or torch and returns the same kind (not a mix: one call is one library's).
Arr = TypeVar("Arr", Tensor, np.ndarray)


@dataclass(frozen=True)
class Coupling:
    """Joints (a, b) with `coef[0] q_a + coef[1] q_b` in `range`; `limits` are the two joints' own ranges."""

    joints: tuple[str, str]
    coef: tuple[float, float]
    range: tuple[float, float]
    limits: tuple[tuple[float, float], tuple[float, float]]

    def residual(self, qa: Arr, qb: Arr) -> Arr:
        """coef . (q_a, q_b) (same type as the inputs)."""
        return self.coef[0] * qa + self.coef[1] * qb

    def violation(self, qa: Arr, qb: Arr) -> Arr:
        """How far (in the units of `range`) the pair is outside the band; 0 inside."""
        r = self.residual(qa, qb)
        lo, hi = self.range
        if isinstance(r, Tensor):
            return torch.relu(lo - r) + torch.relu(r - hi)
        return np.maximum(lo - r, 0.0) + np.maximum(r - hi, 0.0)

    def _split_interval(self, s: Arr) -> tuple[Arr, Arr]:
        """Interval of q_a whose split (q_a, s - q_a) is in the band and the joint limits, for sums s."""
        ca, cb = self.coef
        lo, hi = self.range
        (la, ua), (lb, ub) = self.limits
        d = ca - cb
        if abs(d) < 1e-15:
            raise ValueError(f"coupling {self.joints}: coefficients {self.coef} do not constrain the split")
        # ca qa + cb (s - qa) = d qa + cb s in [lo, hi]
        b1, b2 = (lo - cb * s) / d, (hi - cb * s) / d
        lib = np if not isinstance(s, Tensor) else torch
        band_lo, band_hi = lib.minimum(b1, b2), lib.maximum(b1, b2)
        low = lib.maximum(lib.maximum(band_lo, s - ub), s * 0 + la)
        high = lib.minimum(lib.minimum(band_hi, s - lb), s * 0 + ua)
        return low, high

    def sum_range(self) -> tuple[float, float]:
        """Smallest and largest feasible q_a + q_b (band and limits together)."""
        (la, ua), (lb, ub) = self.limits
        grid = np.linspace(la + lb, ua + ub, 20001)
        low, high = self._split_interval(grid)
        ok = grid[low <= high + 1e-12]
        if not len(ok):
            raise ValueError(f"coupling {self.joints}: no joint angles satisfy it within the limits")
        return float(ok.min()), float(ok.max())

    def project(self, qa: Arr, qb: Arr) -> tuple[Arr, Arr]:
        """(q_a, q_b) mapped onto the coupling: the same sum (clipped to the feasible sums), split in the band."""
        smin, smax = self._sums
        (la, ua), (lb, ub) = self.limits
        s = qa + qb
        lib = torch if isinstance(s, Tensor) else np
        # A pair already on the coupling (and in its limits) is returned as it is, bit for bit.
        keep = (self.violation(qa, qb) <= 1e-12) & (qa >= la) & (qa <= ua) & (qb >= lb) & (qb <= ub)
        s = lib.clip(s, smin, smax)
        low, high = self._split_interval(s)
        a = lib.minimum(lib.maximum(qa, low), lib.maximum(low, high))
        return lib.where(keep, qa, a), lib.where(keep, qb, s - a)

    @property
    def _sums(self) -> tuple[float, float]:
        cached = self.__dict__.get("_sum_cache")
        if cached is None:
            cached = self.sum_range()
            object.__setattr__(self, "_sum_cache", cached)
        return cached


class JointCouplings:
    """The couplings of one hand, applied to joint vectors [..., J] in the hand's joint order."""

    def __init__(self, couplings: tuple[Coupling, ...], joint_names: list[str]) -> None:
        self.couplings = couplings
        self.index = [(joint_names.index(c.joints[0]), joint_names.index(c.joints[1])) for c in couplings]
        flat = [j for pair in self.index for j in pair]
        # Pairs without a shared joint can be projected all at once (`_project_all`); otherwise pair by pair.
        self._disjoint = len(set(flat)) == len(flat)
        self._consts: dict[tuple[torch.dtype, torch.device], tuple[Tensor, ...]] = {}

    def __len__(self) -> int:
        return len(self.couplings)

    def violation(self, q: Arr) -> Arr:
        """Per coupling, how far q [..., J] is outside its band: [..., C] (0 where coupled)."""
        lib = torch if isinstance(q, Tensor) else np
        if not self.couplings:
            return lib.zeros(q.shape[:-1] + (0,), dtype=q.dtype)
        return lib.stack([c.violation(q[..., a], q[..., b]) for c, (a, b) in zip(self.couplings, self.index)], -1)

    def project(self, q: Arr) -> Arr:
        """q [..., J] with every coupled pair mapped onto its coupling (other joints unchanged)."""
        if not self.couplings:
            return q
        if isinstance(q, Tensor) and self._disjoint and q.is_floating_point():
            return self._project_all(q)
        out = q.clone() if isinstance(q, Tensor) else np.array(q, dtype=float, copy=True)
        for c, (a, b) in zip(self.couplings, self.index):
            qa, qb = c.project(q[..., a], q[..., b])
            out[..., a], out[..., b] = qa, qb
        return out

    def _constants(self, q: Tensor) -> tuple[Tensor, ...]:
        """Every coupling's numbers as [C] tensors of q's dtype and device (made once per dtype and device)."""
        key = (q.dtype, q.device)
        if key not in self._consts:
            rows = []
            for c in self.couplings:
                (la, ua), (lb, ub) = c.limits
                smin, smax = c._sums
                rows.append(
                    (c.coef[0], c.coef[1], c.range[0], c.range[1], la, ua, lb, ub, smin, smax, c.coef[0] - c.coef[1])
                )  # d in float64 first, as Coupling does, then rounded
            cols = torch.tensor(rows, dtype=torch.float64).T.to(q.dtype)
            ia = torch.tensor([a for a, _ in self.index], device=q.device)
            ib = torch.tensor([b for _, b in self.index], device=q.device)
            self._consts[key] = (ia, ib, *cols.to(q.device))
        return self._consts[key]

    def _project_all(self, q: Tensor) -> Tensor:
        """`project` of a float tensor, every coupling at once: `Coupling.project`'s operations on [..., C].

        The same elementwise operations in the same order on the same float values, so the same bits; one pass
        instead of some 25 tiny operations per coupling (settling projects every step).
        """
        ia, ib, ca, cb, lo, hi, la, ua, lb, ub, smin, smax, d = self._constants(q)
        qa, qb = q[..., ia], q[..., ib]
        s = qa + qb
        r = ca * qa + cb * qb
        keep = ((torch.relu(lo - r) + torch.relu(r - hi)) <= 1e-12) & (qa >= la) & (qa <= ua) & (qb >= lb) & (qb <= ub)
        s = torch.minimum(torch.maximum(s, smin), smax)
        b1, b2 = (lo - cb * s) / d, (hi - cb * s) / d
        band_lo, band_hi = torch.minimum(b1, b2), torch.maximum(b1, b2)
        low = torch.maximum(torch.maximum(band_lo, s - ub), s * 0 + la)
        high = torch.minimum(torch.minimum(band_hi, s - lb), s * 0 + ua)
        a = torch.minimum(torch.maximum(qa, low), torch.maximum(low, high))
        out = q.clone()
        out[..., ia] = torch.where(keep, qa, a)
        out[..., ib] = torch.where(keep, qb, s - a)
        return out

    def angle_error(self, q: Arr) -> Arr:
        """Per coupling, how far (rad) the mapping moves the follower joint b: [..., C]."""
        lib = torch if isinstance(q, Tensor) else np
        if not self.couplings:
            return lib.zeros(q.shape[:-1] + (0,), dtype=q.dtype)
        p = self.project(q)
        return lib.stack([abs(p[..., b] - q[..., b]) for _, b in self.index], -1)
