import os

import numpy as np
import pytest
import torch
import trimesh

from dexgys.objects import ObjectError, categories, make_object
from dexgys.objects.sdf import (
    SignedDistanceField,
    accuracy_queries,
    closest_on_faces,
    closest_point_on_triangle,
    triangle_table,
)


def _check_accuracy(cat, n, seed=1):
    o = make_object(cat, seed)
    pts = accuracy_queries(o, n)
    ref = -trimesh.proximity.signed_distance(o.mesh, pts)  # trimesh is positive inside
    d, _ = o.signed_distance(torch.from_numpy(pts)[None])
    d = d[0].numpy().astype(np.float64)
    m = np.abs(ref) > 1e-3
    assert (np.sign(d[m]) == np.sign(ref[m])).mean() >= 0.999, cat
    w = np.abs(ref) < 0.02
    assert np.abs(d - ref)[w].max() <= 5e-4, (cat, np.abs(d - ref)[w].max())


@pytest.mark.parametrize("cat", ["mug", "knife", "scissors"])
def test_accuracy_small(cat):
    _check_accuracy(cat, 2000)


@pytest.mark.slow
@pytest.mark.parametrize("cat", categories())
def test_accuracy_full(cat):
    # DEXGYS_SDF_SEEDS sets the number of objects (seeds 0..n-1) directly.
    n_obj = int(os.environ.get("DEXGYS_SDF_SEEDS", max(1, int(os.environ.get("DEXGYS_OBJECT_SEEDS", "50")) // 25)))
    for s in range(n_obj):
        _check_accuracy(cat, 10_000, seed=s)


def test_gradient_is_normal_and_shapes():
    o = make_object("bottle", 0)
    pts = torch.from_numpy(accuracy_queries(o, 600)).reshape(2, 300, 3).requires_grad_(True)
    d, n = o.signed_distance(pts)
    assert d.shape == (2, 300) and n.shape == (2, 300, 3) and d.dtype == torch.float32
    d.sum().backward()
    g = pts.grad
    np.testing.assert_allclose(n.norm(dim=-1).detach().numpy(), 1.0, atol=1e-4)
    # Near the surface (batch 0) d is exact, so its gradient is the unit normal;
    # far away normals come from the smoothed grid gradient and agree loosely.
    cos = torch.nn.functional.cosine_similarity(g, n.detach(), dim=-1)
    assert (cos[0] > 0.999).float().mean() > 0.98
    assert cos[1].mean() > 0.9
    # Finite differences agree with autograd.
    p0 = pts.detach()[0, :50].double()
    eps = 1e-5
    e = torch.zeros_like(p0)
    e[:, 0] = eps
    fd = (o.signed_distance(p0 + e)[0] - o.signed_distance(p0 - e)[0]) / (2 * eps)
    assert (torch.abs(fd - g[0, :50, 0].double()) < 2e-2).float().mean() > 0.9


def test_far_points_dtype_and_errors():
    o = make_object("cup", 0)
    far = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -2.0]], dtype=torch.float64)
    d, n = o.signed_distance(far)
    assert d.dtype == torch.float64
    ref = -trimesh.proximity.signed_distance(o.mesh, far.numpy())
    assert torch.all(d > 0.9 * torch.from_numpy(ref)) and torch.all(d < 1.1 * torch.from_numpy(ref))
    assert n[0, 0] > 0.9 and n[1, 2] < -0.9
    inside = torch.zeros(1, 3)
    inside[0, 2] = float(o.mesh.bounds[0, 2]) + 0.002  # inside the cup's bottom
    assert o.signed_distance(inside)[0][0] < 0
    with pytest.raises(ObjectError, match="shape"):
        o.signed_distance(torch.zeros(4, 2))


def test_face_kernel_float32_on_thin_faces():
    # Long thin faces are where barycentric formulas fail in float32; the face frames must not.
    rng = np.random.default_rng(3)
    tris = rng.normal(size=(3000, 3, 3)) * 0.05
    tris[:500, 2] = tris[:500, 0] + 0.3 * (tris[:500, 1] - tris[:500, 0]) + 1e-5 * rng.normal(size=(500, 3))
    tris[500:520, 2] = tris[500:520, 0] + 0.5 * (tris[500:520, 1] - tris[500:520, 0])  # collinear
    tris[520:530, 1] = tris[520:530, 2] = tris[520:530, 0]  # a point
    p = torch.from_numpy(rng.normal(size=(3000, 3)) * 0.05)
    t = torch.from_numpy(tris)
    q_ref, region_ref = closest_point_on_triangle(p, t[:, 0], t[:, 1], t[:, 2])
    table = torch.from_numpy(triangle_table(tris))
    q, region = closest_on_faces(p.float(), table.float())
    assert (q.double() - q_ref).norm(dim=1).max() < 1e-6
    assert (region == region_ref)[530:].float().mean() > 0.999


def _brute_distance(mesh, pts):
    t = torch.from_numpy(np.array(mesh.triangles))
    best = torch.full((len(pts),), np.inf, dtype=torch.float64)
    for f in range(0, len(t), 128):
        tt = t[f : f + 128]
        q, _ = closest_point_on_triangle(pts[:, None], tt[None, :, 0], tt[None, :, 1], tt[None, :, 2])
        best = torch.minimum(best, (pts[:, None] - q).norm(dim=2).min(1).values)
    return best


# A thin blade (long thin faces, creases on both sides), small dense parts, a revolved part (axis cells).
@pytest.mark.parametrize("cat,seed", [("knife", 1), ("scissors", 2), ("screwdriver", 3)])
def test_candidate_lists_hold_the_closest_face(cat, seed):
    o = make_object(cat, seed)
    sdf = SignedDistanceField(o.mesh)
    cs = [s - 1 for s in sdf.shape]
    cells = np.nonzero(sdf._slot.numpy() >= 0)[0]
    rng = np.random.default_rng(0)
    pick = rng.choice(cells, 1000)
    ijk = np.stack(np.unravel_index(pick, cs), 1)
    # Corners and random points of refined cells, including the far corner (the worst case).
    frac = rng.random((len(pick), 3))
    frac[:300] = 1.0
    frac[300:400] = 0.0
    pts = torch.from_numpy(sdf.origin + (ijk + frac) * sdf.h)
    best = _brute_distance(o.mesh, pts)
    slot = sdf._slot[torch.from_numpy(pick)]
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 2e-6)):
        d, _ = sdf._refine(pts.to(dtype), slot, torch.from_numpy(ijk), sdf._tensors(pts.device, dtype))
        np.testing.assert_allclose(d.abs().double().numpy(), best.numpy(), atol=tol)
    assert sdf.candidates_max >= sdf.candidates_mean > 1
    # Lists are sorted by distance from the cell centre, the first face is the centre's closest.
    keys, offs = sdf._keys.numpy(), sdf._offs.numpy()
    assert (np.diff(keys) >= 0).all() and (keys[offs[:-1]] >> 32 == np.arange(len(offs) - 1)).all()
    assert (sdf._cface.numpy() == sdf._cand.numpy()[offs[:-1]]).all()


def test_same_object_same_answer():
    o = make_object("scissors", 0)
    a, b = SignedDistanceField(o.mesh), SignedDistanceField(o.mesh)
    for name in ("_coef64", "_slot", "_offs", "_cand", "_keys", "_cface"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    pts = torch.from_numpy(accuracy_queries(o, 4000))
    d, n = a(pts)
    d2, n2 = b(pts)
    assert torch.equal(d, d2) and torch.equal(n, n2)
    # A point's answer does not depend on the batch it comes in.
    sub = torch.arange(0, 4000, 7)
    d3, n3 = a(pts[sub])
    assert torch.equal(d3, d[sub]) and torch.equal(n3, n[sub])


def test_gradcheck_float64():
    o = make_object("mug", 0)
    sdf = o.sdf
    p, nn, _ = o.sample_points(40, 0)
    rng = np.random.default_rng(1)
    # Near the surface (exact refinement) and a few cells out (trilinear), off the medial axis.
    near = p + nn * rng.uniform(0.0005, 0.003, (40, 1))
    far = p + nn * rng.uniform(0.012, 0.018, (40, 1))
    pts = torch.from_numpy(np.concatenate([near, far]).astype(np.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: sdf(x)[0], (pts,), eps=1e-7, atol=1e-5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    o = make_object("scissors", 0)
    pts = torch.from_numpy(accuracy_queries(o, 20000))
    d, n = o.signed_distance(pts)
    x = pts.cuda().requires_grad_(True)
    dc, nc = o.signed_distance(x)
    dc.sum().backward()
    assert (dc.cpu() - d).abs().max() < 1e-5
    assert ((nc.cpu() * n).sum(-1) > 0.99).float().mean() > 0.999
    assert torch.isfinite(x.grad).all()
