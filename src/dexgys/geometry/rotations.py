"""Rotation conversions, batched over leading dimensions and differentiable.

Conventions: quaternions are (w, x, y, z) with w >= 0 on output; rotation matrices act on
column vectors (world = R @ local); axis-angle is the rotation vector (axis * angle, radians);
the continuous 6-D representation (Zhou et al. 2019) is the first two columns of R.
Euler angles follow the convention string of pytorch3d: upper-case axes, applied intrinsically,
R = R_a(θ0) R_b(θ1) R_c(θ2) for convention "abc". DexGYS normalises rotations as "XYZ" Euler.
"""

from __future__ import annotations

import torch
from torch import Tensor

_EPS = 1e-8


def _skew(v: Tensor) -> Tensor:
    """Cross-product matrices [..., 3, 3] of vectors [..., 3]."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(aa: Tensor) -> Tensor:
    """Rodrigues' formula, [..., 3] -> [..., 3, 3]; smooth (Taylor series) near the identity."""
    theta2 = (aa * aa).sum(-1, keepdim=True)
    small = theta2 < 1e-8
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = safe2.sqrt()
    # sin(θ)/θ and (1-cos θ)/θ² with their series where θ is tiny, so gradients stay finite at 0.
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / safe2)
    k = _skew(aa)
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(k.shape)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


def quaternion_to_matrix(q: Tensor) -> Tensor:
    """Unit quaternions (w, x, y, z) [..., 4] -> rotation matrices [..., 3, 3] (q is normalised)."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    w, x, y, z = q.unbind(-1)
    m = torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(m: Tensor) -> Tensor:
    """Rotation matrices [..., 3, 3] -> unit quaternions (w, x, y, z) with w >= 0."""
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # Four candidate solutions; pick the best conditioned one per element (Shepperd's method).
    q_abs = torch.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], dim=-1
    ).clamp_min(0.0)
    q_abs = torch.sqrt(q_abs + 1e-12)
    cands = torch.stack(
        [
            torch.stack([q_abs[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01], dim=-1),
            torch.stack([m21 - m12, q_abs[..., 1] ** 2, m10 + m01, m02 + m20], dim=-1),
            torch.stack([m02 - m20, m10 + m01, q_abs[..., 2] ** 2, m12 + m21], dim=-1),
            torch.stack([m10 - m01, m20 + m02, m21 + m12, q_abs[..., 3] ** 2], dim=-1),
        ],
        dim=-2,
    )
    cands = cands / (2.0 * q_abs[..., None]).clamp_min(0.1)
    best = q_abs.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def matrix_to_axis_angle(m: Tensor) -> Tensor:
    """Rotation matrices [..., 3, 3] -> rotation vectors [..., 3] with angle in [0, π]."""
    q = matrix_to_quaternion(m)
    xyz = q[..., 1:]
    s = xyz.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., :1])
    small = s < 1e-6
    # angle/sin(angle/2) -> 2 as the angle -> 0.
    factor = torch.where(small, 2.0 + angle * angle / 12.0, angle / torch.where(small, torch.ones_like(s), s))
    return xyz * factor


def rot6d_to_matrix(d6: Tensor) -> Tensor:
    """Continuous 6-D representation [..., 6] (two columns) -> rotation matrices by Gram-Schmidt."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(m: Tensor) -> Tensor:
    """Rotation matrices [..., 3, 3] -> 6-D representation [..., 6] (first two columns)."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def _axis_rotation(axis: str, angle: Tensor) -> Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    o, i = torch.zeros_like(angle), torch.ones_like(angle)
    if axis == "X":
        flat = (i, o, o, o, c, -s, o, s, c)
    elif axis == "Y":
        flat = (c, o, s, o, i, o, -s, o, c)
    elif axis == "Z":
        flat = (c, -s, o, s, c, o, o, o, i)
    else:
        raise ValueError(f"Euler axis must be X, Y or Z, got {axis!r}")
    return torch.stack(flat, dim=-1).reshape(angle.shape + (3, 3))


def _check_convention(convention: str) -> None:
    if len(convention) != 3 or any(c not in "XYZ" for c in convention):
        raise ValueError(f"Euler convention must be three letters of X/Y/Z, got {convention!r}")
    if convention[0] == convention[1] or convention[1] == convention[2]:
        raise ValueError(f"Euler convention {convention!r} repeats an axis in consecutive positions")


def euler_to_matrix(angles: Tensor, convention: str = "XYZ") -> Tensor:
    """Intrinsic Euler angles [..., 3] (radians) -> rotation matrices [..., 3, 3]."""
    _check_convention(convention)
    mats = [_axis_rotation(c, a) for c, a in zip(convention, angles.unbind(-1))]
    return mats[0] @ mats[1] @ mats[2]


def _index(axis: str) -> int:
    return "XYZ".index(axis)


def _angle_from_tait_bryan(axis: str, other: str, data: Tensor, horizontal: bool, tait_bryan: bool) -> Tensor:
    i1, i2 = {"X": (2, 1), "Y": (0, 2), "Z": (1, 0)}[axis]
    if horizontal:
        i2, i1 = i1, i2
    even = (axis + other) in ["XY", "YZ", "ZX"]
    if horizontal == even:
        return torch.atan2(data[..., i1], data[..., i2])
    if tait_bryan:
        return torch.atan2(-data[..., i2], data[..., i1])
    return torch.atan2(data[..., i2], -data[..., i1])


def matrix_to_euler(m: Tensor, convention: str = "XYZ") -> Tensor:
    """Rotation matrices [..., 3, 3] -> intrinsic Euler angles [..., 3] for `convention`."""
    _check_convention(convention)
    i0, i2 = _index(convention[0]), _index(convention[2])
    tait_bryan = i0 != i2
    if tait_bryan:
        sign = -1.0 if (i0 - i2) in (-1, 2) else 1.0
        central = torch.asin((m[..., i0, i2] * sign).clamp(-1.0, 1.0))
    else:
        central = torch.acos(m[..., i0, i0].clamp(-1.0, 1.0))
    first = _angle_from_tait_bryan(convention[0], convention[1], m[..., i2], False, tait_bryan)
    third = _angle_from_tait_bryan(convention[2], convention[1], m[..., i0, :], True, tait_bryan)
    return torch.stack([first, central, third], dim=-1)


def rotation_angle(r1: Tensor, r2: Tensor) -> Tensor:
    """Geodesic angle (rad, in [0, pi]) between rotation matrices [..., 3, 3] (broadcast).

    atan2(|sin|, cos) of the relative rotation stays accurate near 0 and pi, where arccos of the trace does not.
    """
    r = r1.transpose(-1, -2) @ r2
    cos = (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0) / 2.0
    v = torch.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return torch.atan2(0.5 * v.norm(dim=-1), cos)
