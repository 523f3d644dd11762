"""A user-supplied MANO right-hand model: 21 MANO-order keypoints (and 778 vertices) from MANO parameters.

No MANO file ships with dexgys (the model has its own licence). `load_mano_model` reads a user's official
``MANO_RIGHT.pkl`` (a Python-2 pickle holding chumpy objects and a scipy sparse matrix; read without chumpy
or scipy's pickle support) or an ``.npz`` with the same keys; `ManoModel` is a batched torch implementation of
MANO's linear blend skinning; `mano_records` turns OakInk-style parameter records into records that
`dexgys.synthesis.records.load_human_records` reads.

Conventions (see docs/synthesis.md, "Captured data with MANO parameters"):
- ``hand_pose`` is 45 axis-angle numbers, MANO's 15 hand joints in MANO's order. With ``flat_hand_mean=True``
  (the default, as OakInk's manotorch layer, ``use_pca=False, flat_hand_mean=True``) zeros are the flat hand;
  with ``False`` the model's ``hands_mean`` is added first (manopth/smplx's default, DexYCB).
- keypoints: MANO's 16 regressed joints plus the fingertip vertices 745 (thumb), 317 (index), 444 (middle),
  556 (ring), 673 (little), ordered wrist, thumb 1-4, index 1-4, middle 1-4, ring 1-4, little 1-4 (the order
  of the `human` hand's keypoints and of `hoir.MANO_TIPS`); metres, as MANO.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.errors import DexgysError
from dexgys.geometry import axis_angle_to_matrix
from dexgys.synthesis.records import RecordError, read_json_list

N_VERTS = 778
N_JOINTS = 16
N_BETAS = 10
#: Parent of each of MANO's 16 joints: wrist, index 1-3, middle 1-3, little 1-3, ring 1-3, thumb 1-3.
MANO_PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
MANO_JOINT_NAMES = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "little1",
    "little2",
    "little3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
)
#: Right-hand fingertip vertex ids (the common choice of manopth / manotorch / OakInk).
FINGERTIP_VERTICES = {"thumb": 745, "index": 317, "middle": 444, "ring": 556, "little": 673}
_FINGER_JOINTS = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "little": (7, 8, 9),
}
_FINGERS = ("thumb", "index", "middle", "ring", "little")
_TIP_ROW = {f: N_JOINTS + i for i, f in enumerate(_FINGERS)}  # rows 16..20 of [joints; tips]
#: Row of [16 MANO joints; 5 tips] for each of the 21 keypoints (wrist, then thumb..little, base to tip).
KEYPOINT_ORDER = (0,) + tuple(j for f in _FINGERS for j in (*_FINGER_JOINTS[f], _TIP_ROW[f]))
KEYPOINT_NAMES = ("wrist",) + tuple(f"{f}{k}" for f in _FINGERS for k in range(1, 5))

_REQUIRED = {
    "v_template": (N_VERTS, 3),
    "shapedirs": (N_VERTS, 3, N_BETAS),
    "posedirs": (N_VERTS, 3, 135),
    "J_regressor": (N_JOINTS, N_VERTS),
    "weights": (N_VERTS, N_JOINTS),
    "kintree_table": (2, N_JOINTS),
}
_OPTIONAL = {"hands_components": (45, 45), "hands_mean": (45,)}


class ManoError(DexgysError, ValueError):
    """A missing or malformed MANO model file (the message names the file, the key and the shape)."""


# ----- reading the pickle without chumpy ------------------------------------------------------------------------
class _StandIn:
    """Stand-in for a pickled chumpy / scipy.sparse object: keeps the constructor args and the pickled state."""

    qualname = "?"
    args: tuple[Any, ...]  # the constructor's arguments
    state: Any  # what __setstate__ received (None until then)

    def __new__(cls, *args: Any, **kwargs: Any) -> _StandIn:
        obj = super().__new__(cls)
        obj.args, obj.state = args, None
        return obj

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self.state = state

    @property
    def r(self) -> np.ndarray:
        """The numpy array (chumpy's name for a Ch's value)."""
        return _recover(self, "?", "?")

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        a = self.r
        return a if dtype is None else a.astype(dtype)


_STANDINS: dict[str, type] = {}

_NUMPY_MODULES = {
    "numpy",
    "numpy.core.multiarray",
    "numpy._core.multiarray",
    "numpy.core.numeric",
    "numpy._core.numeric",
}
_NUMPY_NAMES = {"_reconstruct", "scalar", "ndarray", "dtype", "_frombuffer"}
_BUILTINS = {"object", "set", "frozenset", "list", "dict", "tuple", "bytearray", "complex", "slice"}


class _ManoUnpickler(pickle.Unpickler):
    """Unpickler for MANO files: chumpy and scipy.sparse classes become stand-ins; only numpy arrays and plain
    containers are otherwise built (a pickle can run code, so nothing else is imported)."""

    def __init__(self, f: io.BufferedIOBase, source: str) -> None:
        super().__init__(f, encoding="latin1")
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        if module == "chumpy" or module.startswith("chumpy.") or module.startswith("scipy.sparse"):
            key = f"{module}.{name}"
            if key not in _STANDINS:
                _STANDINS[key] = type(name, (_StandIn,), {"qualname": key})
            return _STANDINS[key]
        if module in _NUMPY_MODULES and name in _NUMPY_NAMES:
            if module.startswith("numpy.core") and hasattr(np, "_core"):
                module = "numpy._core" + module[len("numpy.core") :]  # numpy 2 renamed numpy.core
            return super().find_class(module, name)
        if (
            (module in ("copy_reg", "copyreg") and name in ("_reconstructor", "__newobj__"))
            or (module == "_codecs" and name == "encode")
            or (module in ("__builtin__", "builtins") and name in _BUILTINS)
            or (module == "collections" and name == "OrderedDict")
        ):
            return super().find_class(module, name)
        raise ManoError(
            f"{self.source}: unexpected object {module}.{name} in the pickle (only numpy arrays, "
            "chumpy and scipy.sparse objects are read)"
        )


def _sparse_to_dense(obj: _StandIn, source: str, key: str) -> np.ndarray:
    st = obj.state if isinstance(obj.state, dict) else {}
    kind = obj.qualname.rsplit(".", 1)[-1][:3]
    shape = st.get("_shape", st.get("shape"))
    try:
        shape = tuple(int(s) for s in shape)  # type: ignore[union-attr]  # None: the TypeError is reported below
        data = np.asarray(st["data"], dtype=np.float64)
        out = np.zeros(shape, dtype=np.float64)
        if kind in ("csc", "csr"):
            indices = np.asarray(st["indices"], dtype=np.int64)
            indptr = np.asarray(st["indptr"], dtype=np.int64)
            outer = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
            rows, cols = (indices, outer) if kind == "csc" else (outer, indices)
        elif kind == "coo":
            coords = st.get("coords", (st.get("row"), st.get("col")))
            rows, cols = (np.asarray(c, dtype=np.int64) for c in coords)
        else:
            raise ManoError(f"{source}: key {key!r}: sparse format {obj.qualname} is not supported (csc, csr or coo)")
        np.add.at(out, (rows, cols), data)
    except ManoError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ManoError(
            f"{source}: key {key!r}: cannot recover a matrix from the pickled {obj.qualname} "
            f"(state keys {sorted(st)}; {exc})"
        ) from exc
    return out


def _recover(obj: Any, source: str, key: str, depth: int = 0) -> np.ndarray:
    """The numpy array behind a pickled value: an ndarray, a chumpy stand-in (its state's 'x') or a sparse one."""
    if isinstance(obj, _StandIn):
        if obj.qualname.startswith("scipy.sparse"):
            return _sparse_to_dense(obj, source, key)
        st = obj.state
        if isinstance(st, tuple) and len(st) == 2 and isinstance(st[0], dict):
            st = st[0]  # (dict state, slot state)
        if isinstance(st, dict) and "x" in st and depth < 8:
            return _recover(st["x"], source, key, depth + 1)
        keys = sorted(st) if isinstance(st, dict) else type(st).__name__
        raise ManoError(
            f"{source}: key {key!r}: cannot recover an array from the pickled {obj.qualname} "
            f"(no 'x' in its state: {keys}); save the model as .npz with plain arrays"
        )
    try:
        return np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ManoError(f"{source}: key {key!r}: not numeric ({type(obj).__name__}: {exc})") from exc


def _read_arrays(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ManoError(
            f"{path}: MANO model file not found (dexgys ships none: download MANO_RIGHT.pkl from "
            "https://mano.is.tue.mpg.de and pass its path)"
        )
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ManoError(f"{path}: not a readable .npz ({exc})") from exc
    try:
        with path.open("rb") as f:
            doc = _ManoUnpickler(f, str(path)).load()
    except ManoError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise ManoError(f"{path}: not a readable MANO pickle ({type(exc).__name__}: {exc})") from exc
    if not isinstance(doc, dict):
        raise ManoError(f"{path}: expected a pickled dict of MANO arrays, got {type(doc).__name__}")
    return doc


def _checked(doc: dict[str, Any], key: str, shape: tuple[int, ...], source: str) -> np.ndarray:
    if key not in doc:
        raise ManoError(f"{source}: missing key {key!r} (expected shape {shape})")
    a = _recover(doc[key], source, key)
    if a.shape != shape:
        raise ManoError(f"{source}: key {key!r} has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ManoError(f"{source}: key {key!r} has non-finite values")
    return a


def _parents(kintree: np.ndarray, source: str) -> list[int]:
    ids = [int(v) for v in kintree[1]]
    pos = {j: i for i, j in enumerate(ids)}
    if sorted(ids) != list(range(N_JOINTS)):
        raise ManoError(f"{source}: key 'kintree_table' row 1 must hold the joint ids 0..15, got {ids}")
    parents = [-1] * N_JOINTS
    for i, j in enumerate(ids):
        p = int(kintree[0][i])
        parents[j] = p if p in pos and p != j else -1
    if tuple(parents) != MANO_PARENTS:
        raise ManoError(
            f"{source}: key 'kintree_table' is not MANO's hand tree: parents {parents}, expected {list(MANO_PARENTS)}"
        )
    return parents


def load_mano_model(
    path: str | Path,
    flat_hand_mean: bool = True,
    dtype: torch.dtype = torch.float32,
    device: str | torch.device | None = None,
) -> ManoModel:
    """Read a MANO right-hand model: the official MANO_RIGHT.pkl (no chumpy needed) or an .npz, same keys."""
    p = Path(path)
    doc = _read_arrays(p)
    arrays = {k: _checked(doc, k, s, str(p)) for k, s in _REQUIRED.items()}
    for k, s in _OPTIONAL.items():
        if k in doc:
            arrays[k] = _checked(doc, k, s, str(p))
    return ManoModel(arrays, flat_hand_mean=flat_hand_mean, source=str(p), dtype=dtype, device=device)


# ----- the model ---------------------------------------------------------------------------------------------------
class ManoModel(torch.nn.Module):
    """MANO (right hand) as batched torch: shape blend, pose blend on (R - I), joint regression, kinematic chain,
    linear blend skinning. `forward` returns vertices [B, 778, 3] and keypoints [B, 21, 3] (KEYPOINT_NAMES)."""

    # Buffers (register_buffer), declared so that they read as tensors rather than `Tensor | Module`.
    v_template: Tensor  # [778, 3]
    shapedirs: Tensor  # [778, 3, 10]
    posedirs: Tensor  # [778, 3, 135]
    J_regressor: Tensor  # [16, 778]
    weights: Tensor  # [778, 16]
    hands_components: Tensor | None  # [45, 45] (optional key)
    hands_mean: Tensor | None  # [45] (optional key)
    tip_ids: Tensor  # [5] fingertip vertices
    order: Tensor  # [21] keypoint rows of [joints; tips]

    def __init__(
        self,
        arrays: dict[str, np.ndarray],
        flat_hand_mean: bool = True,
        source: str = "<arrays>",
        dtype: torch.dtype = torch.float32,
        device: str | torch.device | None = None,
    ) -> None:
        super().__init__()
        self.source = source
        self.flat_hand_mean = flat_hand_mean
        self.parents = _parents(np.asarray(arrays["kintree_table"]), source)
        for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"):
            self.register_buffer(k, torch.tensor(np.asarray(arrays[k]), dtype=dtype, device=device))
        for k in _OPTIONAL:
            a = arrays.get(k)
            self.register_buffer(k, None if a is None else torch.tensor(np.asarray(a), dtype=dtype, device=device))
        if not flat_hand_mean and self.hands_mean is None:
            raise ManoError(f"{source}: flat_hand_mean=False needs key 'hands_mean' (shape (45,))")
        self.register_buffer("tip_ids", torch.tensor([FINGERTIP_VERTICES[f] for f in _FINGERS], device=device))
        self.register_buffer("order", torch.tensor(KEYPOINT_ORDER, device=device))

    @property
    def dtype(self) -> torch.dtype:
        return self.v_template.dtype

    @property
    def device(self) -> torch.device:
        return self.v_template.device

    def pca_to_hand_pose(self, coeffs: Tensor) -> Tensor:
        """PCA pose coefficients [B, k] (k <= 45) -> axis-angle hand_pose [B, 45] (the mean is not added)."""
        if self.hands_components is None:
            raise ManoError(f"{self.source}: PCA poses need key 'hands_components' (shape (45, 45))")
        k = coeffs.shape[-1]
        if k > 45:
            raise ValueError(f"at most 45 PCA coefficients, got {k}")
        return coeffs.to(self.dtype) @ self.hands_components[:k]

    def _batch(self, x: Tensor | None, n: int, name: str, b: int) -> Tensor | None:
        if x is None:
            return None
        x = torch.as_tensor(x, dtype=self.dtype, device=self.device)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != n or x.shape[0] not in (1, b):
            raise ValueError(f"{name} must be [B, {n}] (or [{n}]) with B = {b}, got {tuple(x.shape)}")
        return x.expand(b, n)

    def forward(
        self,
        global_orient: Tensor | None = None,
        hand_pose: Tensor | None = None,
        betas: Tensor | None = None,
        transl: Tensor | None = None,
        wrist_at_transl: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """Vertices [B, 778, 3] and keypoints [B, 21, 3], metres.

        global_orient [B, 3] and hand_pose [B, 45] are axis-angle (hand_pose relative to the flat hand, or to
        `hands_mean` when the model was made with flat_hand_mean=False); betas [B, 10]; transl [B, 3] is added
        to the model's output (smplx / manopth ``center_idx=None``), or, with ``wrist_at_transl`` (OakInk,
        manotorch ``center_idx=0``), is where the wrist joint ends up. Missing inputs are zeros; [n] or [1, n]
        inputs are shared by the batch.
        """
        b = max(
            (
                torch.as_tensor(x).shape[0]
                for x in (global_orient, hand_pose, betas, transl)
                if x is not None and torch.as_tensor(x).ndim > 1
            ),
            default=1,
        )
        go = self._batch(global_orient, 3, "global_orient", b)
        hp = self._batch(hand_pose, 45, "hand_pose", b)
        be = self._batch(betas, N_BETAS, "betas", b)
        tr = self._batch(transl, 3, "transl", b)
        z = torch.zeros(b, 45, dtype=self.dtype, device=self.device)
        hp = z if hp is None else hp
        if not self.flat_hand_mean:
            assert self.hands_mean is not None  # __init__ refuses flat_hand_mean=False without it
            hp = hp + self.hands_mean
        go = z[:, :3] if go is None else go
        pose = torch.cat([go, hp], 1).reshape(b, N_JOINTS, 3)

        v = self.v_template.expand(b, -1, -1)
        if be is not None:
            v = v + torch.einsum("vck,bk->bvc", self.shapedirs, be)
        joints = torch.einsum("jv,bvc->bjc", self.J_regressor, v)  # rest joints [B, 16, 3]
        rot = axis_angle_to_matrix(pose)  # [B, 16, 3, 3]
        eye = torch.eye(3, dtype=self.dtype, device=self.device)
        feat = (rot[:, 1:] - eye).reshape(b, 135)
        v = v + torch.einsum("vck,bk->bvc", self.posedirs, feat)

        g_rot: list[Tensor] = []
        g_pos: list[Tensor] = []
        for j, p in enumerate(self.parents):
            if p < 0:
                g_rot.append(rot[:, j])
                g_pos.append(joints[:, j])
            else:
                g_rot.append(g_rot[p] @ rot[:, j])
                g_pos.append(g_pos[p] + (g_rot[p] @ (joints[:, j] - joints[:, p])[..., None])[..., 0])
        r_world = torch.stack(g_rot, 1)  # [B, 16, 3, 3]
        j_world = torch.stack(g_pos, 1)  # [B, 16, 3]
        t_skin = j_world - (r_world @ joints[..., None])[..., 0]  # x -> R x + t per joint
        r_v = torch.einsum("vj,bjxy->bvxy", self.weights, r_world)
        t_v = torch.einsum("vj,bjx->bvx", self.weights, t_skin)
        verts = (r_v @ v[..., None])[..., 0] + t_v

        kp = torch.cat([j_world, verts[:, self.tip_ids]], 1)[:, self.order]
        shift = None
        if wrist_at_transl:
            shift = -joints[:, :1]  # the posed wrist is the rest wrist (root rotates about it)
        if tr is not None:
            shift = tr[:, None] if shift is None else shift + tr[:, None]
        if shift is not None:
            verts, kp = verts + shift, kp + shift
        return verts, kp


# ----- parameter records ---------------------------------------------------------------------------------------------
_SHAPE_KEYS = ("hand_shape", "betas")
_TSL_KEYS = ("hand_tsl", "transl")


def has_mano_params(rec: Any) -> bool:
    """Whether a record carries MANO parameters (a `hand_pose`, or a `global_orient`)."""
    return isinstance(rec, dict) and any(rec.get(k) is not None for k in ("hand_pose", "global_orient"))


def _vec(rec: dict, key: str, size: int | None, where: str) -> np.ndarray:
    try:
        a = np.asarray(rec[key], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"{where}: field {key!r} is not numeric ({exc})") from exc
    if size is not None and a.size != size:
        raise RecordError(f"{where}: field {key!r} has {a.size} numbers, expected {size}")
    if not np.isfinite(a).all():
        raise RecordError(f"{where}: field {key!r} has non-finite values")
    return a


def _one_of(rec: dict, keys: Sequence[str], size: int, where: str, required: bool) -> np.ndarray | None:
    present = [k for k in keys if rec.get(k) is not None]
    if len(present) > 1:
        raise RecordError(f"{where}: both {present[0]!r} and {present[1]!r} given; use one")
    if not present:
        if required:
            raise RecordError(f"{where}: missing field {keys[0]!r} (or {keys[1]!r}), {size} numbers")
        return None
    return _vec(rec, present[0], size, where)


def _params(rec: dict, where: str, use_pca: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(global_orient [3], hand pose [45] or PCA coefficients [k], betas [10], tsl [3]) of one record."""
    side = str(rec.get("mano_side", rec.get("hand_side", "right"))).lower()
    if side not in ("right", "r", "rh", "rhand"):
        raise RecordError(f"{where}: only right hands are supported (side {side!r})")
    if rec.get("hand_pose") is None:
        raise RecordError(
            f"{where}: missing field 'hand_pose' (48 numbers: global 3 + hand 45; or 45 with 'global_orient')"
        )
    pose = _vec(rec, "hand_pose", None, where)
    if rec.get("global_orient") is not None:
        go, hand, what = _vec(rec, "global_orient", 3, where), pose, "with 'global_orient'"
    else:
        go, hand, what = pose[:3], pose[3:], "without 'global_orient' (global 3 first)"
    if use_pca and not 1 <= hand.size <= 45 or not use_pca and hand.size != 45:
        need = "1 to 45 PCA coefficients" if use_pca else "45 axis-angle numbers"
        raise RecordError(f"{where}: field 'hand_pose' has {pose.size} numbers; {what} the hand part must be {need}")
    if len(go) != 3:
        raise RecordError(f"{where}: field 'hand_pose' has {pose.size} numbers, too few")
    betas = _one_of(rec, _SHAPE_KEYS, N_BETAS, where, required=False)
    tsl = _one_of(rec, _TSL_KEYS, 3, where, required=True)
    assert tsl is not None  # required: _one_of raises rather than answer None
    return go, hand, np.zeros(N_BETAS) if betas is None else betas, tsl


def _stack(chunk: list, model: ManoModel) -> tuple[Tensor, ...]:
    """Batch tensors of a list of _params results (PCA poses of different lengths padded with zeros)."""
    k = max(c[1].size for c in chunk)
    hp = np.zeros((len(chunk), k))
    for i, c in enumerate(chunk):
        hp[i, : c[1].size] = c[1]
    cols = [np.array([c[0] for c in chunk]), hp, np.array([c[2] for c in chunk]), np.array([c[3] for c in chunk])]
    return tuple(torch.tensor(c, dtype=model.dtype, device=model.device) for c in cols)


def mano_records(
    params: str | Path | Iterable[dict[str, Any]],
    model: ManoModel,
    *,
    translation: str = "wrist",
    use_pca: bool = False,
    only_missing: bool = False,
    source: str | Path | None = None,
    batch_size: int = 1024,
    decimals: int = 6,
) -> list[dict[str, Any]]:
    """Records with MANO parameters -> the same records plus `keypoints` [21][3] and `vertices` [778][3].

    Each record needs obj_id, cate_id, action_id and MANO parameters in either naming:
    OakInk's `hand_pose` [48] (global 3 + hand 45), `hand_shape` [10], `hand_tsl` [3]; or smplx's
    `global_orient` [3] + `hand_pose` [45], `betas` [10], `transl` [3]. Shape is optional (zeros).
    `translation`: "wrist" (OakInk's hand_param.pkl, manotorch center_idx=0: the tsl is the wrist's position)
    or "raw" (smplx / manopth center_idx=None: the tsl is added to the model's output). With `use_pca` the
    hand part of `hand_pose` is PCA coefficients (k <= 45). With `only_missing`, records that already have
    keypoints or carry no MANO parameters are passed through unchanged. Other fields are kept.
    """
    if translation not in ("wrist", "raw"):
        raise ValueError(f"translation must be 'wrist' or 'raw', got {translation!r}")
    if isinstance(params, (str, Path)):
        src = str(source or params)
        recs = read_json_list(params)
    else:
        src = str(source) if source else "MANO records"
        recs = list(params)
    todo, inputs = [], []
    for i, r in enumerate(recs):
        where = f"{src}: record {i}"
        if not isinstance(r, dict):
            raise RecordError(f"{where}: expected an object")
        if only_missing and (r.get("keypoints") is not None or not has_mano_params(r)):
            continue
        for key in ("obj_id", "cate_id", "action_id"):
            if key not in r:
                raise RecordError(f"{where}: missing field {key!r}")
        todo.append(i)
        inputs.append(_params(r, where, use_pca))
    out = [dict(r) for r in recs]
    for s in range(0, len(todo), batch_size):
        chunk = inputs[s : s + batch_size]
        go, hp, be, tr = _stack(chunk, model)
        if use_pca:
            hp = model.pca_to_hand_pose(hp)
        with torch.no_grad():
            verts, kp = model(go, hp, be, tr, wrist_at_transl=translation == "wrist")
        kp_np, v_np = kp.double().cpu().numpy(), verts.double().cpu().numpy()
        for k, i in enumerate(todo[s : s + batch_size]):
            out[i]["keypoints"] = np.round(kp_np[k], decimals).tolist()
            out[i]["vertices"] = np.round(v_np[k], decimals).tolist()
    return out
