"""Hand tools: knife, hammer, screwdriver, pincer, scissors."""

from __future__ import annotations

import numpy as np

from ..parts import (
    Assembly,
    Manifold,
    box,
    capsule_chain,
    cylinder,
    extrude,
    extrude_cs,
    mov,
    revolve,
    ring_segment,
    rot,
    rounded_box,
    stroke2d,
    xz,
)
from .registry import register


@register("knife")
def knife(p: dict[str, float]) -> Assembly:
    """Kitchen knife lying in the xy-plane: blade towards +x, handle towards -x."""
    bl, bh, bt = p["blade_length"], p["blade_height"], p["blade_thickness"]
    t = np.linspace(0, 1, 12)
    edge = np.stack([bl * t, -bh / 2 + bh * 0.85 * t**2.5], axis=1)  # belly curving up to the tip
    spine = np.stack([bl * (1 - t) * 0.9, np.full_like(t, bh / 2)], axis=1)
    spine[0, 1] = bh / 2 - bh * 0.5 * p["tip_drop"]
    outline = np.concatenate([[[-0.01, -bh / 2]], edge, spine, [[-0.01, bh / 2]]])
    a = Assembly()
    a.add("blade", extrude(outline, bt))
    hl, hh, ht = p["handle_length"], p["handle_height"], p["handle_thickness"]
    a.add("handle", rounded_box((hl, hh, ht), min(hh, ht) * 0.4, 10).translate((-hl / 2, 0, 0)))
    return a


@register("hammer")
def hammer(p: dict[str, float]) -> Assembly:
    """Claw hammer standing on its handle: head along x at the top."""
    L, hrx, hry = p["handle_length"], p["handle_radius"], p["handle_radius"] * p["handle_flatten"]
    hl, hr = p["head_length"], p["head_radius"]
    a = Assembly()
    a.add("handle", cylinder(L, 1.0, 0.85, 24).scale((hrx, hry, 1.0)))
    gl = L * p["grip_fraction"]
    a.add(
        "grip",
        revolve([(0, 0), (1.1, 0), (1.2, 0.02 / gl if gl > 0 else 0), (1.15, 1.0), (0, 1.0)], 24).scale((hrx, hry, gl)),
    )
    top = L - hr
    face_len = hl * 0.45
    a.add("head", rot(cylinder(face_len, hr, hr * 1.05, 32), y=-90).translate((0, 0, top)))
    a.add("head", rounded_box((hr * 2.2, hr * 2.0, hr * 2.2), hr * 0.3, 8).translate((0, 0, top)))
    cl = hl - face_len
    claw_curve = [(hr * 0.8, top), (cl * 0.55, top + hr * 0.1), (cl, top - hr * p["claw_curl"])]
    claw = xz(extrude_cs(stroke2d(claw_curve, [hr * 0.95, hr * 0.7, hr * 0.25], 16), hr * 1.8))
    a.add("head", claw)
    a.cut("head", rot(box((cl * 0.75, hr * 0.35, hr * 4)), y=-8).translate((cl * 0.75, 0, top - hr * 1.2)))
    return a


@register("screwdriver")
def screwdriver(p: dict[str, float]) -> Assembly:
    """Screwdriver along +z: fluted handle, steel shaft, flat tip."""
    hl, hr = p["handle_length"], p["handle_radius"]
    sl, sr = p["shaft_length"], p["shaft_radius"]
    tl = p["tip_length"]
    prof = [(0, 0), (hr * 0.8, 0), (hr, hl * 0.08), (hr, hl * 0.75), (hr * 0.75, hl * 0.92), (hr * 0.55, hl), (0, hl)]
    a = Assembly()
    a.add("handle", revolve(prof, 40))
    n = 6
    for k in range(n):
        ang = 2 * np.pi * k / n
        flute = cylinder(hl * 0.6, hr * 0.22, hr * 0.22, 12).translate(
            (hr * 1.08 * np.cos(ang), hr * 1.08 * np.sin(ang), hl * 0.12)
        )
        a.cut("handle", flute)
    a.add("shaft", cylinder(sl + 0.004, sr, sr, 20).translate((0, 0, hl - 0.004)))
    z0 = hl + sl
    a.add("tip", _wedge(sr, tl).translate((0, 0, z0 - 0.0005)))
    return a


def _wedge(sr: float, tl: float) -> Manifold:
    """Flat-blade tip: hull of the round shaft end and a thin chisel edge."""
    root = cylinder(0.001, sr, sr, 20)
    edge = box((sr * 2.3, sr * 0.45, 0.0008)).translate((0, 0, tl))
    return Manifold.batch_hull([root, edge])


@register("pincer")
def pincer(p: dict[str, float]) -> Assembly:
    """Pliers in the xy-plane: jaws towards +x, handles towards -x, pivot at the origin."""
    jl, jw, t = p["jaw_length"], p["jaw_width"], p["thickness"]
    hl, sp = p["handle_length"], p["handle_spread"]
    a = Assembly()
    for s in (1.0, -1.0):
        jaw = [(-0.012, -s * 0.004), (0.0, s * jw * 0.25), (jl * 0.5, s * jw * 0.42), (jl, s * jw * 0.18)]
        a.add("jaw", extrude_cs(stroke2d(jaw, [0.009, jw * 0.3, jw * 0.25, jw * 0.12], 16), t))
        shank = [(-0.012, -s * 0.004), (-hl * 0.22, -s * sp * 0.3)]
        a.add("jaw", extrude_cs(stroke2d(shank, [0.008, 0.006], 16), t))
        grip = [(-hl * 0.2, -s * sp * 0.28), (-hl * 0.6, -s * sp * 0.75), (-hl, -s * sp)]
        a.add("handle", mov(capsule_chain([(x, y, 0) for x, y in grip], [t * 0.7, t * 0.75, t * 0.65], 14)))
    a.add("pivot", cylinder(t * 1.3, 0.0055, 0.0055, 20, center=True))
    return a


@register("scissors")
def scissors(p: dict[str, float]) -> Assembly:
    """Scissors in the xy-plane: blades towards +x, finger loops towards -x."""
    bl, bw, bt = p["blade_length"], p["blade_width"], p["blade_thickness"]
    lr, lt = p["loop_radius"], p["loop_thickness"]
    sl = p["shank_length"]
    a = Assembly()
    for s in (1.0, -1.0):
        blade = [(-0.008, -s * bw * 0.25), (0.0, s * bw * 0.2), (bl * 0.5, s * bw * 0.32), (bl, s * bw * 0.05)]
        a.add(
            "blade",
            extrude_cs(stroke2d(blade, [bw * 0.35, bw * 0.4, bw * 0.28, 0.001], 16), bt).translate(
                (0, 0, s * bt * 0.45)
            ),
        )
        cx, cy = -sl - lr, -s * (lr * 0.9 + 0.004)
        shank = [(0.0, 0.0), (-sl * 0.6, cy * 0.5), (cx + lr * 0.8, cy * 0.8)]
        a.add("handle", capsule_chain([(x, y, s * bt * 0.45) for x, y in shank], lt, 12))
        ring = ring_segment(lr, lt, 360, 32, 10, scale_minor=(1.0, 1.0)).translate((cx, cy, s * bt * 0.45))
        a.add("handle", ring)
    a.add("pivot", cylinder(bt * 2.6, 0.004, 0.004, 16, center=True))
    return a
