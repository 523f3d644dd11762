"""Q1 grasp quality (Ferrari & Canny's epsilon metric) in DexGraspNet's discretisation."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError
from torch import Tensor

MU = 1.0
N_EDGES = 8
TORQUE_SCALE = 10.0


def contact_frames(normals: Tensor) -> tuple[Tensor, Tensor]:
    """Tangents (u, v) per unit normal [..., 3]: u = normalise((-n_y, n_x, 0)) or (1, 0, 0), v = u x n."""
    zero = torch.zeros_like(normals[..., 0])
    u = torch.stack([-normals[..., 1], normals[..., 0], zero], dim=-1)
    norm = u.norm(dim=-1, keepdim=True)
    # A normal along z has no (x, y) part: DexGraspNet falls back to the x axis there.
    ex = torch.zeros_like(u)
    ex[..., 0] = 1.0
    degenerate = norm < 1e-6
    u = torch.where(degenerate, ex, u / norm.clamp_min(1e-12))
    v = torch.cross(u, normals, dim=-1)
    return u, v


def contact_wrenches(
    points: Tensor,
    normals: Tensor,
    mu: float = MU,
    n_edges: int = N_EDGES,
    torque_scale: float = TORQUE_SCALE,
    centre: Tensor | None = None,
) -> Tensor:
    """Friction-cone edge wrenches [B, K, n_edges, 6] = [f, torque_scale * (p - centre) x f]."""
    n = normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    u, v = contact_frames(n)
    theta = torch.arange(n_edges, dtype=points.dtype, device=points.device) * (2.0 * torch.pi / n_edges)
    c, s = torch.cos(theta), torch.sin(theta)
    f = n[..., None, :] + mu * (c[:, None] * u[..., None, :] + s[:, None] * v[..., None, :])
    p = points if centre is None else points - centre.reshape(-1, 1, 3).to(points)
    tau = torque_scale * torch.cross(p[..., None, :].expand_as(f), f, dim=-1)
    return torch.cat([f, tau], dim=-1)


def _hull_q1(w: np.ndarray) -> float:
    pts = np.concatenate([np.zeros((1, 6)), w], axis=0)
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):  # flat or degenerate wrench set: no force closure
        return 0.0
    eq = hull.equations
    dist = np.abs(eq[:, -1]) / np.linalg.norm(eq[:, :-1], axis=1)
    return float(min(1.0, dist.min()))


def _spans_plane(p: np.ndarray, tol: float = 1e-9) -> bool:
    """True when the contact points are not all on one line (rank of the centred set >= 2)."""
    c = p - p.mean(0)
    s = np.linalg.svd(c, compute_uv=False)
    return len(s) >= 2 and s[1] > tol * max(1.0, s[0])


def q1(
    contact_points: Tensor,
    contact_normals: Tensor,
    mask: Tensor | None = None,
    mu: float = MU,
    n_edges: int = N_EDGES,
    torque_scale: float = TORQUE_SCALE,
    centre: Tensor | None = None,
) -> Tensor:
    """Q1 [B]: smallest facet distance of the hull of friction-cone wrenches and 0; 0 when degenerate.

    DexGraspNet's definition: per contact with unit normal n, u = normalise((-n_y, n_x, 0)) (or (1, 0, 0)),
    v = u x n, cone edges f_k = n + mu (cos t_k u + sin t_k v), t_k = 2 pi k / n_edges; wrench
    w = [f, torque_scale (p x f)] with p about the object centre (origin unless `centre` [B, 3] or [3]);
    the zero wrench joins the set; Q1 = min(1, min over hull facets |offset| / |normal|). Fewer than three
    contacts, collinear contacts, or a hull Qhull cannot build give 0. Points [B, K, 3] in metres; mask [B, K].
    """
    if contact_points.ndim != 3 or contact_points.shape[-1] != 3 or contact_normals.shape != contact_points.shape:
        raise ValueError(
            f"contact_points and contact_normals must both be [B, K, 3], got "
            f"{tuple(contact_points.shape)} and {tuple(contact_normals.shape)}"
        )
    b, k, _ = contact_points.shape
    if mask is None:
        mask = torch.ones(b, k, dtype=torch.bool, device=contact_points.device)
    if mask.shape != (b, k):
        raise ValueError(f"mask must be [B, K] = [{b}, {k}], got {tuple(mask.shape)}")
    with torch.no_grad():
        w = contact_wrenches(
            contact_points.double(),
            contact_normals.double(),
            mu,
            n_edges,
            torque_scale,
            None if centre is None else centre.double(),
        )
    w_np = w.cpu().numpy()
    m_np = mask.bool().cpu().numpy()
    p_np = contact_points.detach().double().cpu().numpy()
    out = np.zeros(b)
    for i in range(b):
        sel = m_np[i]
        if sel.sum() < 3 or not _spans_plane(p_np[i, sel]):
            continue
        out[i] = _hull_q1(w_np[i, sel].reshape(-1, 6))
    return torch.tensor(out, dtype=contact_points.dtype, device=contact_points.device)
