"""Vessels and kitchenware: mug, cup, bottle, lotion_pump, trigger_sprayer, wineglass, bowl, teapot, fryingpan."""

from __future__ import annotations

import numpy as np

from ..parts import (
    Assembly,
    capsule_chain,
    cylinder,
    extrude_cs,
    mov,
    revolve,
    ring_segment,
    rot,
    rounded_box,
    sphere,
    stroke2d,
    xz,
)
from .registry import register


def _elliptic_path(x0: float, z0: float, reach: float, half_h: float, n: int = 11, span: float = 90.0) -> np.ndarray:
    t = np.deg2rad(np.linspace(-span, span, n))
    return np.stack([x0 + reach * np.cos(t), np.zeros(n), z0 + half_h * np.sin(t)], axis=1)


@register("mug")
def mug(p: dict[str, float]) -> Assembly:
    """Cylindrical mug with a loop handle."""
    h, r, w = p["height"], p["radius"], p["wall"]
    rt = r * p["top_scale"]
    a = Assembly()
    a.add("body", revolve([(0, 0), (r - 0.003, 0), (r, 0.003), (rt, h), (0, h)], 64))
    zc = h * p["handle_center"]
    r_at = r + (rt - r) * p["handle_center"]
    path = _elliptic_path(r_at - w, zc, p["handle_reach"], p["handle_half_height"], 13)
    a.add("handle", capsule_chain(path, p["handle_thickness"], 12))
    b = p["bottom"]
    a.cut("body", revolve([(0, b), (r - w, b), (rt - w, h + 0.01), (0, h + 0.01)], 64))
    return a


@register("cup")
def cup(p: dict[str, float]) -> Assembly:
    """Tapered drinking cup with a rolled rim and a foot."""
    h, rb, rt, w = p["height"], p["bottom_radius"], p["top_radius"], p["wall"]
    fh = p["foot_height"]
    a = Assembly()
    a.add("base", cylinder(fh + 0.001, rb * 0.97, rb * 0.99, 48))
    a.add("body", revolve([(0, fh), (rb, fh), (rt, h), (0, h)], 64))
    a.add("rim", mov(ring_segment(rt - w * 0.3, p["rim"], 360, 64, 10), z=h - p["rim"] * 0.5))
    a.cut("body", revolve([(0, fh + p["bottom"]), (rb - w, fh + p["bottom"]), (rt - w, h + 0.02), (0, h + 0.02)], 64))
    return a


def _bottle_profile(
    r: float, h_sh: float, h_top: float, rn: float, chamfer: float = 0.004, n: int = 10
) -> list[tuple[float, float]]:
    pts = [(0.0, 0.0), (r - chamfer, 0.0), (r, chamfer), (r, h_sh)]
    t = np.linspace(0, 1, n)[1:]
    # Shoulder as a quarter-cosine from the body radius down to the neck radius.
    for ti in t:
        pts.append((rn + (r - rn) * 0.5 * (1 + np.cos(np.pi * ti)), h_sh + (h_top - h_sh) * ti))
    pts.append((0.0, h_top))
    return pts


@register("bottle")
def bottle(p: dict[str, float]) -> Assembly:
    """Drinks bottle: body, shoulder into a neck, screw cap."""
    h, r, rn = p["height"], p["radius"], p["neck_radius"]
    h_sh, h_n = h * p["shoulder"], h - p["neck_length"] - p["cap_height"]
    a = Assembly()
    a.add("body", revolve(_bottle_profile(r, h_sh, h_n, rn), 64))
    a.add("neck", cylinder(p["neck_length"] + 0.004, rn, rn, 40).translate((0, 0, h_n - 0.002)))
    a.add(
        "cap",
        revolve(
            [
                (0, h - p["cap_height"]),
                (rn + 0.0025, h - p["cap_height"]),
                (rn + 0.0025, h - 0.0015),
                (rn + 0.001, h),
                (0, h),
            ],
            40,
        ),
    )
    return a


@register("lotion_pump")
def lotion_pump(p: dict[str, float]) -> Assembly:
    """Pump dispenser bottle: body, collar, pump head with a nozzle."""
    h, r = p["body_height"], p["radius"]
    rn = r * 0.45
    a = Assembly()
    a.add("body", revolve(_bottle_profile(r, h * 0.8, h, rn, 0.006), 64))
    ch = p["collar_height"]
    a.add("collar", cylinder(ch, rn + 0.003, rn + 0.003, 40).translate((0, 0, h - 0.002)))
    top = h - 0.002 + ch
    sh = p["stem_height"]
    a.add("pump_head", cylinder(sh + 0.002, 0.0045, 0.0045, 20).translate((0, 0, top - 0.001)))
    hr, hh = p["head_radius"], p["head_height"]
    a.add(
        "pump_head", revolve([(0, 0), (hr, 0), (hr, hh * 0.7), (hr * 0.7, hh), (0, hh)], 40).translate((0, 0, top + sh))
    )
    nl = p["nozzle_length"]
    noz = rot(cylinder(nl + hr * 0.5, 0.0038, 0.0032, 16), y=90).translate((hr * 0.5, 0, top + sh + hh * 0.45))
    a.add("nozzle", noz)
    return a


@register("trigger_sprayer")
def trigger_sprayer(p: dict[str, float]) -> Assembly:
    """Spray bottle: flattened body, sprayer head, nozzle and trigger."""
    h, r = p["body_height"], p["radius"]
    rn = 0.014
    a = Assembly()
    a.add("body", revolve(_bottle_profile(r, h * 0.78, h, rn, 0.006), 64).scale((1.0, p["flatten"], 1.0)))
    a.add("collar", cylinder(0.016, rn + 0.004, rn + 0.004, 40).translate((0, 0, h - 0.002)))
    top = h + 0.013
    hl, hh = p["head_length"], p["head_height"]
    head = rounded_box((hl, 0.034, hh), 0.006, 8).translate((hl / 2 - 0.02, 0, top + hh / 2))
    a.add("head", head)
    nose = top + hh * 0.55
    a.add("nozzle", rot(cylinder(0.016, 0.0065, 0.0055, 20), y=90).translate((hl - 0.025, 0, nose)))
    tl = p["trigger_length"]
    x0 = hl - 0.03
    curve = [(x0, top + 0.004), (x0 + 0.004, top - tl * 0.35), (x0 - 0.002, top - tl * 0.7), (x0 - 0.01, top - tl)]
    a.add("trigger", xz(extrude_cs(stroke2d(curve, 0.004, 12), 0.016)))
    return a


@register("wineglass")
def wineglass(p: dict[str, float]) -> Assembly:
    """Stemmed glass: thin bowl, stem and round foot."""
    R, bh, w = p["bowl_radius"], p["bowl_height"], p["wall"]
    sl, sr = p["stem_length"], p["stem_radius"]
    br, bt = p["base_radius"], p["base_thickness"]
    t = np.linspace(0, 1, 16)
    z = t * bh
    t0 = 0.5
    rr = np.where(t < t0, R * np.sqrt(np.clip(1 - (1 - t / t0) ** 2, 0, 1)), R * (1 - p["taper"] * (t - t0) / (1 - t0)))
    rr[0] = sr * 1.5
    outer = [(0.0, 0.0)] + list(zip(rr, z)) + [(0.0, bh)]
    z0 = bt + sl
    a = Assembly()
    a.add("base", revolve([(0, 0), (br, 0), (br, bt * 0.6), (sr * 2, bt), (0, bt)], 64))
    a.add("stem", cylinder(sl + 0.004, sr, sr, 24).translate((0, 0, bt - 0.002)))
    a.add("bowl", revolve(outer, 64).translate((0, 0, z0)))
    inner_r = np.clip(rr - w, 0.0005, None)
    inner = (
        [(0.0, w * 2)] + [(ri, zi) for ri, zi in zip(inner_r[2:], z[2:])] + [(inner_r[-1], bh + 0.01), (0.0, bh + 0.01)]
    )
    a.cut("bowl", revolve(inner, 64).translate((0, 0, z0)))
    return a


@register("bowl")
def bowl(p: dict[str, float]) -> Assembly:
    """Round bowl with a rim and a foot ring."""
    R, d, w = p["radius"], p["depth"], p["wall"]
    fr, fh = R * p["foot_scale"], p["foot_height"]
    t = np.linspace(0, 1, 14)
    # Bowl wall: a superellipse quarter from the foot radius up to the rim.
    rr = fr * 0.9 + (R - fr * 0.9) * np.sin(0.5 * np.pi * t) ** p["roundness"]
    zz = fh + d * (1 - np.cos(0.5 * np.pi * t))
    a = Assembly()
    a.add("base", revolve([(fr * 0.6, 0), (fr, 0), (fr, fh + 0.002), (fr * 0.6, fh + 0.002)], 64))
    a.add("base", cylinder(fh * 0.5, fr * 0.62, fr * 0.62, 48).translate((0, 0, fh * 0.5 + 0.001)))
    a.add("body", revolve([(0.0, fh)] + list(zip(rr, zz)) + [(0.0, fh + d)], 64))
    a.add("rim", mov(ring_segment(R - w * 0.4, w * 0.8, 360, 64, 10), z=fh + d))
    inner = [(0.0, fh + w)] + [(max(ri - w, 0.001), zi + w * 0.5) for ri, zi in zip(rr[1:], zz[1:])]
    inner += [(R - w, fh + d + 0.02), (0.0, fh + d + 0.02)]
    a.cut("body", revolve(inner, 64))
    return a


@register("teapot")
def teapot(p: dict[str, float]) -> Assembly:
    """Teapot: bulbous body, lid with knob, spout and handle."""
    R, H = p["radius"], p["height"]
    t = np.linspace(0, 1, 16)
    rr = R * np.sin(np.pi * (0.12 + 0.76 * t)) ** 0.8
    zz = H * t
    lr = R * p["lid_scale"]
    rr = np.maximum(rr, np.where(t > 0.5, lr, 0))
    rr[0] = R * 0.6
    rr[-1] = lr
    a = Assembly()
    a.add("body", revolve([(0.0, 0.0)] + list(zip(rr, zz)) + [(0.0, H)], 64))
    lh = p["lid_height"]
    a.add(
        "lid",
        revolve([(0, H - 0.004), (lr + 0.004, H - 0.004), (lr + 0.004, H), (lr * 0.6, H + lh * 0.8), (0, H + lh)], 48),
    )
    a.add("knob", sphere(p["knob_radius"], 16).translate((0, 0, H + lh + p["knob_radius"] * 0.6)))
    sl = p["spout_length"]
    spout = [(R * 0.85, 0, H * 0.3), (R + sl * 0.35, 0, H * 0.45), (R + sl * 0.7, 0, H * 0.7), (R + sl, 0, H * 0.9)]
    a.add("spout", capsule_chain(spout, [0.014, 0.011, 0.008, 0.006], 14))
    hr = p["handle_reach"]
    a.add("handle", capsule_chain(_elliptic_path(-R * 0.85, H * 0.55, -hr, H * 0.3, 13), p["handle_thickness"], 12))
    return a


@register("fryingpan")
def fryingpan(p: dict[str, float]) -> Assembly:
    """Frying pan: shallow body and a long tilted handle."""
    R, d, w = p["radius"], p["depth"], p["wall"]
    rb = R * p["bottom_scale"]
    a = Assembly()
    a.add("body", revolve([(0, 0), (rb, 0), (R, d), (0, d)], 72))
    hl, hw, ht = p["handle_length"], p["handle_width"], p["handle_thickness"]
    handle = rounded_box((hl, hw, ht), min(ht, hw) * 0.45, 8).translate((hl / 2, 0, 0))
    handle = rot(handle, y=-p["handle_tilt"]).translate((R - 0.01, 0, d * 0.75))
    a.add("handle", handle)
    a.cut("body", revolve([(0, w), (rb - w, w), (R - w, d + 0.001), (R - w, d + 0.05), (0, d + 0.05)], 72))
    return a
