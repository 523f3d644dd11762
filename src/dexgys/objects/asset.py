"""ObjectAsset: one object's mesh, part labels and the queries built on them."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh

from .decompose import convex_decomposition
from .errors import ObjectError

if TYPE_CHECKING:
    import torch

    from .sdf import SignedDistanceField


def human_part_name(part: str) -> str:
    """Default human wording of a part identifier ("pump_head" -> "pump head")."""
    return part.replace("_", " ")


@dataclass(eq=False)
class ObjectAsset:
    """A watertight object mesh in metres with a part label on every face."""

    obj_id: str
    category: str
    mesh: trimesh.Trimesh
    part_names: list[str]
    face_part_ids: np.ndarray
    name: str = ""
    part_labels: dict[str, str] = field(default_factory=dict)
    source: str = "procedural"
    params: dict[str, float] = field(default_factory=dict)
    repairs: list[str] = field(default_factory=list)  # what loading changed (validate_mesh), one line each
    _sdf: Any = field(default=None, repr=False)
    _decomp: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.face_part_ids = np.asarray(self.face_part_ids, dtype=np.int64)
        if not self.name:
            self.name = self.obj_id
        if self.face_part_ids.shape != (len(self.mesh.faces),):
            raise ObjectError(
                f"{self.obj_id}: face_part_ids has shape {self.face_part_ids.shape}, "
                f"expected ({len(self.mesh.faces)},) (one label per face)"
            )
        if len(self.face_part_ids) and (
            self.face_part_ids.min() < 0 or self.face_part_ids.max() >= len(self.part_names)
        ):
            raise ObjectError(
                f"{self.obj_id}: face_part_ids must index part_names "
                f"(0..{len(self.part_names) - 1}), got range "
                f"{self.face_part_ids.min()}..{self.face_part_ids.max()}"
            )
        for p in self.part_names:
            self.part_labels.setdefault(p, human_part_name(p))

    # ------------------------------------------------------------ geometry
    @property
    def bbox_diagonal(self) -> float:
        """Length of the axis-aligned bounding-box diagonal (m)."""
        lo, hi = self.mesh.bounds
        return float(np.linalg.norm(hi - lo))

    @property
    def extents(self) -> tuple[float, float, float]:
        """Size of the axis-aligned bounding box along x, y, z (m)."""
        lo, hi = self.mesh.bounds
        return tuple(float(x) for x in hi - lo)  # type: ignore[return-value]

    def size_line(self) -> str:
        """One line for people: the object's name, category, size in cm and face count."""
        x, y, z = (100.0 * e for e in self.extents)
        return (
            f"{self.obj_id} ({self.category}): {x:.1f} x {y:.1f} x {z:.1f} cm (x y z, z up), "
            f"diagonal {100.0 * self.bbox_diagonal:.1f} cm, {len(self.mesh.faces)} faces"
        )

    def repair_line(self) -> str:
        """One line: the repairs loading made, or that none were needed."""
        return "repair: " + ("; ".join(self.repairs) if self.repairs else "none needed")

    def part_mesh(self, part: str | int) -> trimesh.Trimesh:
        """The faces of one part as their own (open) mesh."""
        idx = self.part_names.index(part) if isinstance(part, str) else int(part)
        faces = np.nonzero(self.face_part_ids == idx)[0]
        mesh = self.mesh.submesh([faces], append=True, repair=False)
        assert isinstance(mesh, trimesh.Trimesh)  # append=True joins the pieces into one mesh
        return mesh

    def sample_points(self, n: int, seed: int | np.random.Generator = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Area-uniform surface samples: (points[n, 3], outward normals[n, 3], part_ids[n])."""
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        tris = np.asarray(self.mesh.triangles, dtype=np.float64)
        area = np.asarray(self.mesh.area_faces, dtype=np.float64)
        cdf = np.cumsum(area)
        face = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right").clip(0, len(area) - 1)
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        t = tris[face]
        pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
        nrm = np.asarray(self.mesh.face_normals, dtype=np.float64)[face]
        return pts.astype(np.float32), nrm.astype(np.float32), self.face_part_ids[face].copy()

    # ------------------------------------------------------------ queries
    @property
    def sdf(self) -> SignedDistanceField:
        """The signed-distance field of this mesh (built on first use)."""
        if self._sdf is None:
            from .sdf import SignedDistanceField  # torch: imported only when a field is needed (CLI start-up)

            self._sdf = SignedDistanceField(self.mesh)
        return self._sdf

    def signed_distance(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance (negative inside) and outward unit normals for points[..., 3]."""
        return self.sdf(points)

    def release(self) -> None:
        """Drop the signed-distance field and convex pieces built on first use (rebuilt when asked again).

        A long job that visits many objects keeps them all; without this each one holds its field for good.
        """
        self._sdf = None
        self._decomp = None

    def convex_parts(self, cache_dir: str | Path | None = None, **kwargs: Any) -> list[trimesh.Trimesh]:
        """Convex pieces for simulation (CoACD, cached on disk)."""
        if self._decomp is None:
            self._decomp = convex_decomposition(self.mesh, cache_dir=cache_dir, **kwargs)
        return self._decomp
