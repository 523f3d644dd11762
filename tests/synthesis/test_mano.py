"""MANO layer on a synthetic but structurally valid model (no MANO file ships): skinning, keypoint order,
reading a chumpy pickle without chumpy, clear errors, parameter records and the `retarget` hook."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import pickle
import sys
import types

import numpy as np
import pytest
import scipy.sparse as sp
import torch

from dexgys.geometry import axis_angle_to_matrix
from dexgys.synthesis.mano import (
    FINGERTIP_VERTICES,
    KEYPOINT_NAMES,
    MANO_PARENTS,
    ManoError,
    ManoModel,
    load_mano_model,
    mano_records,
)

TIPS = [FINGERTIP_VERTICES[f] for f in ("thumb", "index", "middle", "ring", "little")]
# MANO's joint order: wrist, index 1-3, middle 1-3, little 1-3, ring 1-3, thumb 1-3; base (x along the palm).
_BASES = {
    "index": (0.090, 0.0, 0.025),
    "middle": (0.095, 0.0, 0.005),
    "little": (0.080, 0.0, -0.033),
    "ring": (0.090, 0.0, -0.015),
    "thumb": (0.030, 0.0, 0.030),
}
_LENGTHS = (0.04, 0.025, 0.02)


def _skeleton() -> tuple[np.ndarray, np.ndarray]:
    """Joint positions [16, 3] in MANO's order and fingertip points [5, 3] (thumb, index, middle, ring, little)."""
    joints, tips = [np.zeros(3)], {}
    for f in ("index", "middle", "little", "ring", "thumb"):
        d = np.array([1.0, 0.0, 1.0]) / np.sqrt(2) if f == "thumb" else np.array([1.0, 0.0, 0.0])
        p = np.array(_BASES[f])
        for k in range(3):
            joints.append(p.copy())
            p = p + _LENGTHS[k] * d
        tips[f] = p
    return np.array(joints), np.array([tips[f] for f in ("thumb", "index", "middle", "ring", "little")])


def _synthetic_mano(seed: int = 0) -> dict[str, np.ndarray]:
    """A MANO-shaped model: 778 vertices along the 16 bones, 4-vertex rings regressing each joint exactly."""
    rng = np.random.default_rng(seed)
    joints, tips = _skeleton()
    parents = np.array(MANO_PARENTS)
    children = {j: [c for c in range(16) if parents[c] == j] for j in range(16)}
    tip_of = {3: 1, 6: 2, 9: 4, 12: 3, 15: 0}  # distal joint -> row of `tips`
    bone = np.arange(778) % 16
    ends = np.array([tips[tip_of[j]] if j in tip_of else joints[children[j]].mean(0) for j in range(16)])
    t = rng.uniform(0.0, 1.0, 778)[:, None]
    v = joints[bone] + t * (ends[bone] - joints[bone]) + rng.normal(0.0, 0.004, (778, 3))
    reg = np.zeros((16, 778))
    free = [i for i in range(778) if i not in TIPS]
    ring = np.array([[0.005, 0.0, 0.0], [-0.005, 0.0, 0.0], [0.0, 0.005, 0.0], [0.0, -0.005, 0.0]])
    for j in range(16):
        ids = [i for i in free if bone[i] == j][:4]
        v[ids] = joints[j] + ring
        reg[j, ids] = 0.25
    for row, vid in enumerate(TIPS):
        bone[vid] = [15, 3, 6, 12, 9][row]
        v[vid] = tips[row]
    weights = np.zeros((778, 16))
    weights[np.arange(778), bone] = 0.8
    par = np.where(parents[bone] < 0, bone, parents[bone])
    weights[np.arange(778), par] += 0.2
    weights[TIPS] = 0.0
    weights[TIPS, bone[TIPS]] = 1.0
    # pose blend shapes: joint k's 9 features move only the vertices of bone k and its descendants
    desc = {j: {j} for j in range(16)}
    for j in range(15, 0, -1):
        desc[parents[j]] |= desc[j]
    posedirs = np.zeros((778, 3, 135))
    for k in range(1, 16):
        mask = np.isin(bone, list(desc[k]))
        posedirs[mask, :, (k - 1) * 9 : k * 9] = rng.normal(0.0, 0.002, (mask.sum(), 3, 9))
    comps = np.linalg.qr(rng.normal(size=(45, 45)))[0]
    return {
        "v_template": v,
        "shapedirs": rng.normal(0.0, 0.002, (778, 3, 10)),
        "posedirs": posedirs,
        "J_regressor": reg,
        "weights": weights,
        "kintree_table": np.array([[4294967295] + list(MANO_PARENTS[1:]), list(range(16))], dtype=np.int64),
        "hands_components": comps,
        "hands_mean": rng.normal(0.0, 0.1, 45),
        "f": np.zeros((1538, 3), int),
    }


@pytest.fixture(scope="module")
def arrays() -> dict[str, np.ndarray]:
    return _synthetic_mano()


@pytest.fixture(scope="module")
def model(arrays) -> ManoModel:
    return ManoModel(arrays, dtype=torch.float64)


@contextlib.contextmanager
def _fake_chumpy():
    """A stand-in `chumpy.ch.Ch` in sys.modules just for pickling (chumpy's Ch pickles its __dict__ less its
    caches; the array is 'x'); removed again on exit."""
    chumpy, ch = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x
            self._dirty_vars, self._itr, self._depends_on_deps = set(), None, {}
            self._make_dense = self._make_sparse = False

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    ch.Ch, chumpy.ch = Ch, ch
    old = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = chumpy, ch
    try:
        yield Ch
    finally:
        for k, m in old.items():
            if m is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = m


def _write_chumpy_pickle(path, arrays) -> None:
    """A latin1-readable protocol-2 pickle whose arrays are chumpy Ch objects and whose J_regressor is a scipy
    CSC matrix, as in the official MANO_RIGHT.pkl."""
    with _fake_chumpy() as Ch:
        doc = dict(arrays)
        doc["shapedirs"] = Ch(arrays["shapedirs"])
        doc["posedirs"] = Ch(Ch(arrays["posedirs"]))  # nested, defensively unwrapped
        doc["weights"] = Ch(arrays["weights"])
        doc["J_regressor"] = sp.csc_matrix(arrays["J_regressor"])
        doc["bs_style"], doc["bs_type"] = "lbs", "lrotmin"
        with open(path, "wb") as f:
            pickle.dump(doc, f, protocol=2)


# ----- reading -------------------------------------------------------------------------------------------------
def test_pickle_with_chumpy_objects_loads_without_chumpy(tmp_path, arrays):
    path = tmp_path / "MANO_RIGHT.pkl"
    _write_chumpy_pickle(path, arrays)
    assert "chumpy" not in sys.modules and importlib.util.find_spec("chumpy") is None
    m = load_mano_model(path, dtype=torch.float64)
    assert "chumpy" not in sys.modules
    for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "hands_mean"):
        np.testing.assert_allclose(getattr(m, k).numpy(), arrays[k], atol=1e-12, err_msg=k)
    np.savez(tmp_path / "mano.npz", **arrays)
    m2 = load_mano_model(tmp_path / "mano.npz", dtype=torch.float64)
    g = torch.tensor([[0.2, -0.3, 0.1]], dtype=torch.float64)
    for a, b in zip(m(g), m2(g), strict=True):
        torch.testing.assert_close(a, b)


def test_model_errors_name_file_key_and_shape(tmp_path, arrays):
    with pytest.raises(ManoError, match=r"nope\.pkl: MANO model file not found"):
        load_mano_model(tmp_path / "nope.pkl")
    bad = dict(arrays)
    del bad["weights"]
    np.savez(tmp_path / "a.npz", **bad)
    with pytest.raises(ManoError, match=r"a\.npz: missing key 'weights' \(expected shape \(778, 16\)\)"):
        load_mano_model(tmp_path / "a.npz")
    bad = dict(arrays, posedirs=arrays["posedirs"][..., :100])
    np.savez(tmp_path / "b.npz", **bad)
    with pytest.raises(ManoError, match=r"b\.npz: key 'posedirs' has shape \(778, 3, 100\), expected \(778, 3, 135\)"):
        load_mano_model(tmp_path / "b.npz")
    bad = dict(arrays, kintree_table=np.array([[-1] + [0] * 15, list(range(16))]))
    np.savez(tmp_path / "c.npz", **bad)
    with pytest.raises(ManoError, match="not MANO's hand tree"):
        load_mano_model(tmp_path / "c.npz")
    # a chumpy object whose state holds no array; a pickle that wants to import something else
    with _fake_chumpy() as Ch:
        obj = Ch(None)
        del obj.x
        obj.a, obj.idxs = 1, [0]  # like chumpy.reordering.Select
        (tmp_path / "d.pkl").write_bytes(pickle.dumps({"v_template": obj}, protocol=2))
    with pytest.raises(
        ManoError,
        match=r"d\.pkl: key 'v_template': cannot recover an array from the pickled "
        r"chumpy\.ch\.Ch",
    ):
        load_mano_model(tmp_path / "d.pkl")
    (tmp_path / "e.pkl").write_bytes(pickle.dumps({"v_template": sys.exit}, protocol=2))
    with pytest.raises(ManoError, match=r"e\.pkl: unexpected object sys\.exit"):
        load_mano_model(tmp_path / "e.pkl")


# ----- skinning ------------------------------------------------------------------------------------------------
def test_zero_pose_is_the_template(model, arrays):
    verts, kp = model()
    assert verts.shape == (1, 778, 3) and kp.shape == (1, 21, 3) and len(KEYPOINT_NAMES) == 21
    j = arrays["J_regressor"] @ arrays["v_template"]
    np.testing.assert_allclose(verts[0].numpy(), arrays["v_template"], atol=1e-12)
    expect = np.concatenate([j, arrays["v_template"][TIPS]])
    order = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]
    np.testing.assert_allclose(kp[0].numpy(), expect[order], atol=1e-12)
    joints, tips = _skeleton()
    assert KEYPOINT_NAMES[0] == "wrist" and KEYPOINT_NAMES[8] == "index4" and KEYPOINT_NAMES[17] == "little1"
    np.testing.assert_allclose(kp[0, 0].numpy(), 0.0, atol=1e-12)  # wrist first
    np.testing.assert_allclose(kp[0, [4, 8, 12, 16, 20]].numpy(), tips, atol=1e-12)  # tips as in hoir.MANO_TIPS
    np.testing.assert_allclose(kp[0, 17].numpy(), joints[7], atol=1e-12)  # little MCP = MANO 7


def test_translation_and_global_rotation(model):
    tr = torch.tensor([[0.1, -0.2, 0.3]], dtype=torch.float64)
    v0, k0 = model()
    v1, k1 = model(transl=tr)
    torch.testing.assert_close(v1, v0 + tr[:, None])
    torch.testing.assert_close(k1, k0 + tr[:, None])
    g = torch.tensor([[0.4, -1.1, 0.7]], dtype=torch.float64)
    r = axis_angle_to_matrix(g)[0]
    v2, k2 = model(global_orient=g, transl=tr)
    w = k0[0, 0]  # rotation about the wrist joint
    torch.testing.assert_close(k2[0], (k0[0] - w) @ r.T + w + tr[0])
    torch.testing.assert_close(v2[0], (v0[0] - w) @ r.T + w + tr[0])
    _, k3 = model(global_orient=g, transl=tr, wrist_at_transl=True)  # OakInk: the wrist lands on transl
    torch.testing.assert_close(k3[0, 0], tr[0])
    torch.testing.assert_close(k3[0], k2[0] - w)


def test_one_finger_joint_moves_only_its_downstream_keypoints(model):
    _, k0 = model()
    hp = torch.zeros(1, 45, dtype=torch.float64)
    hp[0, 3:6] = torch.tensor([0.0, 0.0, 0.9])  # MANO joint 2 = index PIP
    verts, k1 = model(hand_pose=hp)
    moved = (k1 - k0).norm(dim=-1)[0]
    assert set(torch.nonzero(moved > 1e-9).flatten().tolist()) == {7, 8}  # index DIP and index tip
    assert float(moved[8]) > 0.01
    hp = torch.zeros(1, 45, dtype=torch.float64)
    hp[0, 39:42] = torch.tensor([0.3, 0.2, 0.0])  # MANO joint 14 = thumb MCP
    _, k2 = model(hand_pose=hp)
    assert set(torch.nonzero((k2 - k0).norm(dim=-1)[0] > 1e-9).flatten().tolist()) == {3, 4}
    torch.testing.assert_close(k1[:, [4, 8, 12, 16, 20]], verts[:, TIPS])


def _reference_lbs(a, go, hp, betas, tr):
    """Plain numpy MANO (4x4 transforms, per joint), independent of ManoModel's einsum formulation."""

    def rod(w):
        th = np.linalg.norm(w)
        if th < 1e-12:
            return np.eye(3)
        k = w / th
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx

    v = a["v_template"] + a["shapedirs"] @ betas
    j = a["J_regressor"] @ v
    rots = [rod(w) for w in np.concatenate([go, hp]).reshape(16, 3)]
    v = v + a["posedirs"] @ np.concatenate([(r - np.eye(3)).ravel() for r in rots[1:]])
    g = []
    for i, p in enumerate(MANO_PARENTS):
        local = np.eye(4)
        local[:3, :3], local[:3, 3] = rots[i], j[i] - (j[p] if p >= 0 else 0)
        g.append(local if p < 0 else g[p] @ local)
    out = np.zeros_like(v)
    for n in range(778):
        m = sum(
            a["weights"][n, i] * (g[i] @ np.block([[np.eye(3), -j[i][:, None]], [np.zeros((1, 3)), 1]]))
            for i in range(16)
        )
        out[n] = (m @ np.append(v[n], 1.0))[:3]
    joints = np.array([gi[:3, 3] for gi in g])
    return out + tr, joints + tr


def test_matches_a_plain_reference_and_batches(model, arrays):
    gen = torch.Generator().manual_seed(1)
    go = torch.randn(3, 3, generator=gen, dtype=torch.float64) * 0.8
    hp = torch.randn(3, 45, generator=gen, dtype=torch.float64) * 0.4
    be = torch.randn(3, 10, generator=gen, dtype=torch.float64)
    tr = torch.randn(3, 3, generator=gen, dtype=torch.float64) * 0.1
    verts, kp = model(go, hp, be, tr)
    rv, rj = _reference_lbs(arrays, go[0].numpy(), hp[0].numpy(), be[0].numpy(), tr[0].numpy())
    np.testing.assert_allclose(verts[0].numpy(), rv, atol=1e-10)
    np.testing.assert_allclose(kp[0, [0, 5, 6, 7]].numpy(), rj[[0, 1, 2, 3]], atol=1e-10)
    for i in range(3):
        vi, ki = model(go[i : i + 1], hp[i : i + 1], be[i : i + 1], tr[i : i + 1])
        torch.testing.assert_close(vi[0], verts[i])
        torch.testing.assert_close(ki[0], kp[i])
    f32 = ManoModel(arrays)  # float32 by default
    v32, _ = f32(go.float(), hp.float(), be.float(), tr.float())
    assert v32.dtype == torch.float32 and float((v32.double() - verts).abs().max()) < 1e-5


def test_hands_mean_and_pca(arrays, model):
    mean = ManoModel(arrays, flat_hand_mean=False, dtype=torch.float64)
    hm = torch.tensor(arrays["hands_mean"])[None]
    torch.testing.assert_close(mean()[1], model(hand_pose=hm)[1])
    c = torch.zeros(1, 6, dtype=torch.float64)
    c[0, 2] = 0.5
    torch.testing.assert_close(model.pca_to_hand_pose(c), 0.5 * torch.tensor(arrays["hands_components"][2])[None])
    no_mean = {k: v for k, v in arrays.items() if k != "hands_mean"}
    with pytest.raises(ManoError, match="hands_mean"):
        ManoModel(no_mean, flat_hand_mean=False)


# ----- records and the CLI -------------------------------------------------------------------------------------
def _params_record(seed: int, style: str = "oakink") -> dict:
    rng = np.random.default_rng(seed)
    go, hp, be, tr = rng.normal(0, 0.5, 3), rng.normal(0, 0.3, 45), rng.normal(0, 1, 10), rng.normal(0, 0.05, 3)
    rec = {"obj_id": "P040000", "cate_id": "trigger_sprayer", "action_id": "0001"}
    if style == "oakink":
        rec.update(hand_pose=np.concatenate([go, hp]).tolist(), hand_shape=be.tolist(), hand_tsl=tr.tolist())
    else:
        rec.update(global_orient=go.tolist(), hand_pose=hp.tolist(), betas=be.tolist(), transl=tr.tolist())
    return rec


def test_mano_records_load_as_captured_grasps(tmp_path, model):
    from dexgys.synthesis.records import RecordError, load_human_records

    recs = [_params_record(0), _params_record(1, "smplx")]
    out = mano_records(recs, model, translation="wrist")
    assert len(out) == 2 and np.array(out[0]["keypoints"]).shape == (21, 3)
    assert np.array(out[1]["vertices"]).shape == (778, 3) and out[0]["hand_tsl"] == recs[0]["hand_tsl"]
    np.testing.assert_allclose(out[0]["keypoints"][0], recs[0]["hand_tsl"], atol=2e-6)  # wrist at tsl
    same = mano_records([_params_record(1, "oakink")], model)[0]
    np.testing.assert_allclose(same["keypoints"], out[1]["keypoints"], atol=1e-9)  # both namings agree
    raw = mano_records(recs[:1], model, translation="raw")[0]
    shaped = model.v_template.numpy() + model.shapedirs.numpy() @ np.array(recs[0]["hand_shape"])
    wrist = (model.J_regressor.numpy() @ shaped)[0]  # "raw" - "wrist" = the rest wrist
    np.testing.assert_allclose(
        np.array(raw["keypoints"]) - out[0]["keypoints"], np.broadcast_to(wrist, (21, 3)), atol=3e-6
    )
    path = tmp_path / "captured.json"
    path.write_text(json.dumps(out))
    batch = load_human_records(path, fit_iterations=3)
    assert batch.keypoints.shape == (2, 21, 3) and batch.vertices[1].shape == (778, 3)
    np.testing.assert_allclose(batch.keypoints.double().numpy(), [o["keypoints"] for o in out], atol=1e-6)
    kept = mano_records([dict(recs[0], keypoints=[[0.0] * 3] * 21)], model, only_missing=True)[0]
    assert kept["keypoints"] == [[0.0] * 3] * 21
    with pytest.raises(RecordError, match=r"h\.json: record 0: missing field 'hand_tsl' \(or 'transl'\)"):
        mano_records([{k: v for k, v in recs[0].items() if k != "hand_tsl"}], model, source="h.json")
    with pytest.raises(RecordError, match=r"record 0: field 'hand_pose' has 45 numbers"):
        mano_records([dict(recs[0], hand_pose=recs[0]["hand_pose"][3:])], model)


def test_retarget_needs_a_mano_model_for_parameter_records(tmp_path, capsys, arrays):
    from dexgys.cli.main import main

    human = tmp_path / "human.json"
    human.write_text(json.dumps([_params_record(0)]))
    args = ["retarget", str(human), "--hand", "leap", "--out", str(tmp_path / "r.json")]
    assert main(args) != 0
    err = capsys.readouterr().err
    assert "--mano-model" in err and "record 0" in err and "Traceback" not in err
    assert main(args + ["--mano-model", str(tmp_path / "MANO_RIGHT.pkl")]) != 0
    assert "MANO_RIGHT.pkl: no such file" in capsys.readouterr().err  # checked before any record is read
    np.savez(tmp_path / "mano.npz", **arrays)
    rec = _params_record(0)
    del rec["hand_tsl"]
    human.write_text(json.dumps([rec]))
    assert main(args + ["--mano-model", str(tmp_path / "mano.npz")]) != 0
    err = capsys.readouterr().err
    assert f"{human}: record 0: missing field 'hand_tsl'" in err
    # a complete record goes through the model and load_human_records (stopped before HOIR by a bad table)
    human.write_text(json.dumps([_params_record(0)]))
    bad_table = tmp_path / "bad.toml"
    bad_table.write_text("hand = [")
    assert main(args + ["--mano-model", str(tmp_path / "mano.npz"), "--mapping", str(bad_table)]) != 0
    assert "bad.toml: not valid TOML" in capsys.readouterr().err


def test_shared_inputs_broadcast_and_bad_shapes_fail(model):
    be = torch.randn(10, dtype=torch.float64)
    go = torch.randn(4, 3, dtype=torch.float64)
    v, k = model(go, betas=be)
    torch.testing.assert_close(v[2], model(go[2:3], betas=be[None])[0][0])
    with pytest.raises(ValueError, match=r"hand_pose must be \[B, 45\]"):
        model(go, torch.zeros(4, 44, dtype=torch.float64))
