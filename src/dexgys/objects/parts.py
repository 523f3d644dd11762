"""Part-labelled solid modelling on top of manifold3d booleans.

Every primitive handed to an :class:`Assembly` is tagged with manifold3d's
``original_id``; booleans keep those ids per output triangle, so after all the
unions and cuts each face still knows which part produced it (including the
walls left behind by a cut, which belong to the part that did the cutting).
"""

from __future__ import annotations

from collections.abc import Sequence

import manifold3d as m3d
import numpy as np
import trimesh
from manifold3d import Manifold


class Assembly:
    """A solid built from labelled unions and cuts; yields a labelled triangle mesh."""

    def __init__(self) -> None:
        self.solid = Manifold()
        self.part_names: list[str] = []
        self._id_to_part: dict[int, int] = {}

    def _tag(self, part: str, solid: Manifold) -> Manifold:
        if part not in self.part_names:
            self.part_names.append(part)
        tagged = solid.as_original()
        self._id_to_part[tagged.original_id()] = self.part_names.index(part)
        return tagged

    def add(self, part: str, solid: Manifold) -> Assembly:
        """Union ``solid`` into the assembly, its faces labelled ``part``."""
        self.solid = self.solid + self._tag(part, solid)
        return self

    def cut(self, part: str, solid: Manifold) -> Assembly:
        """Subtract ``solid``; the new walls it leaves are labelled ``part``."""
        self.solid = self.solid - self._tag(part, solid)
        return self

    def to_mesh(self) -> tuple[trimesh.Trimesh, list[str], np.ndarray]:
        """Return (mesh, part_names, face_part_ids), dropping parts that own no faces."""
        if self.solid.is_empty():
            raise RuntimeError("assembly is empty")
        mesh = self.solid.to_mesh()
        verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
        faces = np.asarray(mesh.tri_verts, dtype=np.int64)
        run_index = np.asarray(mesh.run_index, dtype=np.int64) // 3
        run_ids = np.asarray(mesh.run_original_id, dtype=np.int64)
        labels = np.full(len(faces), -1, dtype=np.int64)
        for r, oid in enumerate(run_ids):
            labels[run_index[r] : run_index[r + 1]] = self._id_to_part[int(oid)]
        if (labels < 0).any():
            raise RuntimeError("unlabelled faces after booleans")
        # Parts swallowed entirely by other parts own no faces: drop them so
        # every listed part can be pointed at.
        used = [i for i in range(len(self.part_names)) if (labels == i).any()]
        remap = np.full(len(self.part_names), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        names = [self.part_names[i] for i in used]
        tm = trimesh.Trimesh(verts, faces, process=False)
        return tm, names, remap[labels]


# ---------------------------------------------------------------- primitives


def revolve(profile: Sequence[tuple[float, float]], segments: int = 48) -> Manifold:
    """Solid of revolution about +z from a closed (radius, z) polygon."""
    pts = np.asarray(profile, dtype=np.float64)
    cs = m3d.CrossSection([pts])
    if cs.area() < 0:
        cs = m3d.CrossSection([pts[::-1]])
    return Manifold.revolve(cs, circular_segments=segments)


def cylinder(h: float, r0: float, r1: float | None = None, segments: int = 32, center: bool = False) -> Manifold:
    """Cylinder (or cone frustum) along +z."""
    return Manifold.cylinder(h, r0, r0 if r1 is None else r1, circular_segments=segments, center=center)


def box(size: Sequence[float], center: bool = True) -> Manifold:
    """Axis-aligned box."""
    return Manifold.cube(tuple(float(s) for s in size), center=center)


def sphere(r: float, segments: int = 24) -> Manifold:
    """Sphere at the origin."""
    return Manifold.sphere(r, segments)


def ellipsoid(radii: Sequence[float], segments: int = 24) -> Manifold:
    """Axis-aligned ellipsoid at the origin."""
    return Manifold.sphere(1.0, segments).scale(tuple(float(r) for r in radii))


def rounded_box(size: Sequence[float], radius: float, segments: int = 12) -> Manifold:
    """Box with rounded edges and corners (hull of eight corner spheres), centred."""
    sx, sy, sz = (float(s) / 2 - radius for s in size)
    if min(sx, sy, sz) <= 0:
        raise ValueError("rounded_box radius too large for its size")
    ball = Manifold.sphere(radius, segments)
    corners = [ball.translate((x, y, z)) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]
    return Manifold.batch_hull(corners)


def capsule_chain(
    points: Sequence[Sequence[float]] | np.ndarray, radii: float | Sequence[float], segments: int = 16
) -> Manifold:
    """Tube through ``points``: union of convex hulls of consecutive spheres."""
    pts = np.asarray(points, dtype=np.float64)
    rs = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(pts),))
    balls = [Manifold.sphere(float(r), segments).translate(tuple(p)) for p, r in zip(pts, rs)]
    pieces = [Manifold.batch_hull([balls[i], balls[i + 1]]) for i in range(len(pts) - 1)]
    return Manifold.batch_boolean(pieces, m3d.OpType.Add)


def ring_segment(
    major: float,
    minor: float,
    degrees: float = 360.0,
    segments: int = 32,
    minor_segments: int = 12,
    scale_minor: tuple[float, float] = (1.0, 1.0),
) -> Manifold:
    """Torus (or an arc of one) around +z in the xy-plane, starting at +x."""
    circle = m3d.CrossSection.circle(minor, minor_segments).scale(scale_minor).translate((major, 0.0))
    return Manifold.revolve(circle, circular_segments=segments, revolve_degrees=degrees)


def extrude(outline: Sequence[tuple[float, float]] | np.ndarray, thickness: float) -> Manifold:
    """Prism from a closed xy outline, centred on z = 0."""
    pts = np.asarray(outline, dtype=np.float64)
    cs = m3d.CrossSection([pts])
    if cs.area() < 0:
        cs = m3d.CrossSection([pts[::-1]])
    return Manifold.extrude(cs, thickness).translate((0.0, 0.0, -thickness / 2))


def rot(solid: Manifold, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Manifold:
    """Rotate by Euler angles in degrees (x, then y, then z)."""
    return solid.rotate((float(x), float(y), float(z)))


def mov(solid: Manifold, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Manifold:
    """Translate."""
    return solid.translate((float(x), float(y), float(z)))


def arc_points(
    radius: float, start_deg: float, end_deg: float, n: int, center: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """Points on a circular arc in a plane, as (n, 2)."""
    t = np.deg2rad(np.linspace(start_deg, end_deg, n))
    return np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)], axis=1)


def stroke2d(points: Sequence[Sequence[float]], radii: float | Sequence[float], segments: int = 16) -> m3d.CrossSection:
    """2-D thick polyline: union of hulls of consecutive circles."""
    pts = np.asarray(points, dtype=np.float64)
    rs = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(pts),))
    discs = [m3d.CrossSection.circle(float(r), segments).translate(tuple(p)) for p, r in zip(pts, rs)]
    pieces = [m3d.CrossSection.batch_hull([discs[i], discs[i + 1]]) for i in range(len(pts) - 1)]
    return m3d.CrossSection.batch_boolean(pieces, m3d.OpType.Add)


def extrude_cs(cs: m3d.CrossSection, thickness: float) -> Manifold:
    """Prism from a cross-section, centred on z = 0."""
    return Manifold.extrude(cs, thickness).translate((0.0, 0.0, -thickness / 2))


def xz(solid: Manifold) -> Manifold:
    """Map a solid built in the xy-plane (thickness along z) into the xz-plane."""
    return solid.rotate((90.0, 0.0, 0.0))
