"""Q1 against an independent implementation, degenerate cases, and a hand-computed symmetric grasp."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial import ConvexHull

from dexgys.metrics import q1


def reference_q1(points: np.ndarray, normals: np.ndarray, mu: float = 1.0, m: int = 8, lam: float = 10.0) -> float:
    """Pure numpy, explicit loops; facet planes rebuilt from the hull's simplices (not Qhull's equations)."""
    wrenches = [np.zeros(6)]
    for p, n in zip(points, normals):
        n = n / math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
        u = np.array([-n[1], n[0], 0.0])
        ln = math.sqrt(u[0] ** 2 + u[1] ** 2)
        u = np.array([1.0, 0.0, 0.0]) if ln < 1e-6 else u / ln
        v = np.array([u[1] * n[2] - u[2] * n[1], u[2] * n[0] - u[0] * n[2], u[0] * n[1] - u[1] * n[0]])
        for k in range(m):
            th = 2.0 * math.pi * k / m
            f = n + mu * (math.cos(th) * u + math.sin(th) * v)
            tau = np.array([p[1] * f[2] - p[2] * f[1], p[2] * f[0] - p[0] * f[2], p[0] * f[1] - p[1] * f[0]])
            wrenches.append(np.concatenate([f, lam * tau]))
    w = np.array(wrenches)
    hull = ConvexHull(w)
    centroid = w[hull.vertices].mean(0)
    best = math.inf
    for simplex in hull.simplices:
        verts = w[simplex]
        # Facet normal: the null space of the facet's edge vectors.
        _, sv, vt = np.linalg.svd(verts[1:] - verts[0])
        if sv[-1] < 1e-9 * sv[0]:
            continue  # a sliver Qhull's triangulation of a flat facet left behind: no plane of its own
        normal = vt[-1]
        if normal @ (verts[0] - centroid) < 0:
            normal = -normal
        # Only supporting planes are facets: every wrench lies on the inner side.
        if (w @ normal).max() > normal @ verts[0] + 1e-9:
            continue
        best = min(best, abs(normal @ verts[0]))
    return min(1.0, best)


def _random_sets(seed: int, b: int, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(b, k, 3, generator=g, dtype=torch.float64)
    pts = 0.04 * pts / pts.norm(dim=-1, keepdim=True)
    nrm = -pts / pts.norm(dim=-1, keepdim=True) + 0.3 * torch.randn(b, k, 3, generator=g, dtype=torch.float64)
    return pts, nrm / nrm.norm(dim=-1, keepdim=True)


@pytest.mark.parametrize("k", [3, 5, 8])
def test_matches_independent_implementation(k: int) -> None:
    pts, nrm = _random_sets(k, 12, k)
    got = q1(pts, nrm)
    want = torch.tensor([reference_q1(p.numpy(), n.numpy()) for p, n in zip(pts, nrm)], dtype=torch.float64)
    assert (want > 1e-3).sum() >= 3, "the random sets should include force-closure grasps"
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)


def test_mask_and_float32() -> None:
    pts, nrm = _random_sets(7, 6, 6)
    mask = torch.ones(6, 6, dtype=torch.bool)
    mask[:, 4:] = False
    got = q1(pts.float(), nrm.float(), mask)
    assert got.dtype == torch.float32
    want = torch.tensor(
        [reference_q1(p[:4].float().double().numpy(), n[:4].float().double().numpy()) for p, n in zip(pts, nrm)],
        dtype=torch.float32,
    )
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)


def test_zero_for_fewer_than_three_contacts() -> None:
    pts, nrm = _random_sets(1, 4, 4)
    mask = torch.zeros(4, 4, dtype=torch.bool)
    mask[:, :2] = True  # two contacts: cannot resist torque about the line through them
    assert (q1(pts, nrm, mask) == 0).all()
    assert (q1(pts[:, :1], nrm[:, :1]) == 0).all()
    assert (q1(pts[:, :0], nrm[:, :0]) == 0).all()


def test_zero_for_collinear_contacts() -> None:
    x = torch.tensor([[-0.03, 0.0, 0.0], [0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.05, 0.0, 0.0]], dtype=torch.float64)
    n = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    assert q1(x[None], n[None]).item() == 0.0


def test_symmetric_octahedral_grasp_by_hand() -> None:
    """Six contacts at +-r along the axes, normals through the centre.

    Every octagon is axis-aligned (u, v along the other axes), so the torques lambda r (e_i x t) form a
    cuboctahedron of radius lambda r in torque space, whose facet towards (1, 1, 1)/sqrt(3) has the vertices
    lambda r (1, 1, 0)/sqrt(2), (1, 0, 1)/sqrt(2), (0, 1, 1)/sqrt(2): distance lambda r sqrt(2/3). Force directions
    reach 1, so for lambda r < 1 the torque facet is the nearest: Q1 = 10 * 0.03 * sqrt(2/3).
    """
    r = 0.03
    e = torch.eye(3, dtype=torch.float64)
    pts = torch.cat([e, -e]) * r
    nrm = -pts / r
    expected = 10.0 * r * math.sqrt(2.0 / 3.0)
    assert q1(pts[None], nrm[None]).item() == pytest.approx(expected, abs=1e-9)
    # The result does not depend on whether normals point in or out.
    assert q1(pts[None], -nrm[None]).item() == pytest.approx(expected, abs=1e-9)


def test_clamped_at_one_and_shape_errors() -> None:
    e = torch.eye(3, dtype=torch.float64)
    pts = torch.cat([e, -e]) * 0.5  # lambda r = 5: every facet is far, Q1 saturates
    assert q1(pts[None], -pts[None] / 0.5).item() <= 1.0
    with pytest.raises(ValueError, match="B, K, 3"):
        q1(torch.zeros(3, 3), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="mask"):
        q1(torch.zeros(1, 3, 3), torch.ones(1, 3, 3), torch.ones(2, 3, dtype=torch.bool))
