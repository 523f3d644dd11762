"""PoseCodec: DexGYSNet's `dex_grasp` poses <-> the normalised vectors the networks learn on.

Layout of the normalised vector x (official order): [t (3), q (J), rotation (3 Euler or 6 rot6d)].
- t / t_scale (the release's ±0.22 m box maps to [-1, 1]);
- q mapped linearly from each joint's limits to [-1, 1];
- rotation "euler": the release's angles (x, y, z) with R = Rz(z) Ry(y) Rx(x) (pytorch3d's intrinsic "ZYX"
  angles read in reverse, i.e. extrinsic x-y-z), each divided by pi (the release divides by 3.14);
  "rot6d": the first two columns of R (Zhou et al. 2019), already in [-1, 1] and continuous.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from dexgys.geometry import (
    axis_angle_to_matrix,
    euler_to_matrix,
    matrix_to_axis_angle,
    matrix_to_euler,
    matrix_to_rot6d,
    rot6d_to_matrix,
)

if TYPE_CHECKING:
    from dexgys.hands import HandModel

ROTATIONS = {"euler": 3, "rot6d": 6}
# pytorch3d's intrinsic "ZYX" triple (z, y, x), which the release flips into (x, y, z).
_EULER = "ZYX"


class PoseCodec:
    """Encode dex_grasp [B, 6+J] (t m, axis-angle rad, q rad) to x [B, dim] in about [-1, 1] and back."""

    def __init__(self, hand: HandModel, rotation: str = "euler", t_scale: float = 0.22) -> None:
        if rotation not in ROTATIONS:
            raise ValueError(f"rotation must be one of {sorted(ROTATIONS)}, got {rotation!r}")
        if t_scale <= 0:
            raise ValueError(f"t_scale must be positive, got {t_scale}")
        self.rotation = rotation
        self.t_scale = float(t_scale)
        self.dof = hand.dof
        lo, hi = hand.joint_limits
        # Kept in float64 on the CPU; every call casts to its input's device and dtype.
        self._lo = lo.detach().to("cpu", torch.float64).clone()
        self._span = (hi.detach().to("cpu", torch.float64) - self._lo).clamp_min(1e-9)

    @property
    def rot_dim(self) -> int:
        """Width of the rotation block (3 or 6)."""
        return ROTATIONS[self.rotation]

    @property
    def dim(self) -> int:
        """Width D of the normalised vector, 3 + J + rot_dim."""
        return 3 + self.dof + self.rot_dim

    def slices(self) -> dict[str, slice]:
        """Where translation, joints and rotation sit in x."""
        j = 3 + self.dof
        return {"translation": slice(0, 3), "joints": slice(3, j), "rotation": slice(j, j + self.rot_dim)}

    def _check(self, x: Tensor, width: int, what: str) -> None:
        if x.shape[-1] != width:
            raise ValueError(f"{what} must end in {width} numbers, got shape {tuple(x.shape)}")

    def encode(self, dex_grasp: Tensor) -> Tensor:
        """dex_grasp [..., 6+J] -> x [..., dim]; differentiable (Euler away from gimbal lock)."""
        self._check(dex_grasp, 6 + self.dof, "dex_grasp")
        t, aa, q = dex_grasp[..., :3], dex_grasp[..., 3:6], dex_grasp[..., 6:]
        lo, span = self._lo.to(q), self._span.to(q)
        qn = 2.0 * (q - lo) / span - 1.0
        m = axis_angle_to_matrix(aa)
        if self.rotation == "euler":
            rot = matrix_to_euler(m, _EULER).flip(-1) / math.pi
        else:
            rot = matrix_to_rot6d(m)
        return torch.cat([t / self.t_scale, qn, rot], dim=-1)

    def rotation_matrix(self, x: Tensor) -> Tensor:
        """The rotation [..., 3, 3] that x encodes (rot6d is Gram-Schmidt orthonormalised)."""
        rot = x[..., self.slices()["rotation"]]
        if self.rotation == "euler":
            return euler_to_matrix((rot * math.pi).flip(-1), _EULER)
        return rot6d_to_matrix(rot)

    def decode(self, x: Tensor) -> Tensor:
        """x [..., dim] -> dex_grasp [..., 6+J] with axis-angle rotation; differentiable, no clamping."""
        self._check(x, self.dim, "x")
        s = self.slices()
        q = x[..., s["joints"]]
        lo, span = self._lo.to(q), self._span.to(q)
        q = lo + 0.5 * (q + 1.0) * span
        aa = matrix_to_axis_angle(self.rotation_matrix(x))
        return torch.cat([x[..., s["translation"]] * self.t_scale, aa, q], dim=-1)

    def config_dict(self) -> dict:
        """The arguments that rebuild this codec (with the same hand)."""
        return {"rotation": self.rotation, "t_scale": self.t_scale}

    def __repr__(self) -> str:
        return f"PoseCodec(rotation={self.rotation!r}, t_scale={self.t_scale}, dim={self.dim})"
