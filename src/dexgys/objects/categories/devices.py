"""Devices: power_drill, game_controller, flashlight, headphones."""

from __future__ import annotations

import numpy as np

from ..parts import Assembly, capsule_chain, cylinder, ellipsoid, revolve, ring_segment, rot, rounded_box
from .registry import register


@register("power_drill")
def power_drill(p: dict[str, float]) -> Assembly:
    """Cordless drill: motor body along +x, chuck at the front, pistol handle, trigger, battery."""
    bl, br = p["body_length"], p["body_radius"]
    a = Assembly()
    a.add("body", rot(cylinder(bl, br, br * 0.92, 40), y=90).translate((-bl * 0.5, 0, 0)))
    a.add("body", ellipsoid((br * 0.6, br, br), 24).translate((-bl * 0.5, 0, 0)))
    cl, cr = p["chuck_length"], p["chuck_radius"]
    a.add("chuck", rot(cylinder(cl, cr, cr * 0.75, 32), y=90).translate((bl * 0.5 - 0.002, 0, 0)))
    hl, hw, ht = p["handle_length"], p["handle_width"], p["handle_thickness"]
    tilt = p["handle_tilt"]
    handle = rounded_box((hw, ht, hl), ht * 0.4, 8).translate((0, 0, -hl / 2))
    hx = -bl * 0.1
    a.add("handle", rot(handle, y=tilt).translate((hx, 0, -br * 0.6)))
    trig = rounded_box((0.02, ht * 0.45, 0.022), 0.005, 6)
    ang = np.deg2rad(tilt)
    tz = -br * 0.6 - 0.028
    a.add("trigger", trig.translate((hx + hw * 0.5 + 0.004 - np.sin(ang) * 0.028, 0, tz)))
    bx, by, bz = p["battery_length"], p["battery_width"], p["battery_height"]
    foot_x = hx - np.sin(ang) * hl
    foot_z = -br * 0.6 - np.cos(ang) * hl
    a.add("battery", rounded_box((bx, by, bz), 0.006, 6).translate((foot_x + bx * 0.1, 0, foot_z - bz * 0.3)))
    return a


@register("game_controller")
def game_controller(p: dict[str, float]) -> Assembly:
    """Gamepad lying face-up: body, two grips, buttons, thumbsticks."""
    W, D, T = p["width"], p["depth"], p["thickness"]
    a = Assembly()
    a.add("body", rounded_box((W * 0.75, D * 0.7, T), T * 0.45, 10))
    gl, gr = p["grip_length"], p["grip_radius"]
    for s in (1.0, -1.0):
        path = [(s * W * 0.3, D * 0.05, 0), (s * W * 0.38, -D * 0.2, -T * 0.1), (s * (W * 0.5 - gr), -gl, -T * 0.2)]
        a.add("grip", capsule_chain(path, [gr * 1.05, gr, gr * 0.9], 16))
    top = T * 0.5
    br = p["button_radius"]
    bx, by = W * 0.24, D * 0.08
    for dx, dy in ((br * 2.4, 0), (-br * 2.4, 0), (0, br * 2.4), (0, -br * 2.4)):
        a.add("button", cylinder(0.006, br, br, 16).translate((bx + dx, by + dy, top - 0.004)))
    for dx, dy in ((0.012, 0), (-0.012, 0), (0, 0.012), (0, -0.012)):
        a.add("dpad", rounded_box((0.011, 0.011, 0.007), 0.002, 4).translate((-bx + dx, by + dy, top)))
    sr = p["stick_radius"]
    for x in (-W * 0.12, W * 0.12):
        a.add("joystick", cylinder(0.009, 0.004, 0.004, 12).translate((x, -D * 0.15, top - 0.003)))
        a.add("joystick", cylinder(0.004, sr, sr * 0.9, 24).translate((x, -D * 0.15, top + 0.005)))
    return a


@register("flashlight")
def flashlight(p: dict[str, float]) -> Assembly:
    """Torch along +z: tail cap, barrel body with a side button, wider head with a recessed lens."""
    L, r = p["body_length"], p["body_radius"]
    hr, hl = r * p["head_scale"], p["head_length"]
    a = Assembly()
    tail = 0.012
    a.add(
        "tail_cap", revolve([(0, 0), (r * 0.9, 0), (r * 1.02, 0.003), (r * 1.02, tail + 0.001), (0, tail + 0.001)], 40)
    )
    a.add("body", cylinder(L - tail + 0.002, r, r, 40).translate((0, 0, tail)))
    z1 = L
    a.add("head", revolve([(0, z1 - 0.002), (r, z1 - 0.002), (hr, z1 + hl * 0.6), (hr, z1 + hl), (0, z1 + hl)], 48))
    a.cut("lens", cylinder(0.01, hr - 0.003, hr - 0.003, 48).translate((0, 0, z1 + hl - 0.003)))
    bz = L * p["button_position"]
    a.add("button", rot(cylinder(0.006, 0.005, 0.0045, 16), y=90).translate((r - 0.003, 0, bz)))
    return a


@register("headphones")
def headphones(p: dict[str, float]) -> Assembly:
    """Over-ear headphones: headband arc in the xz-plane, ear cups with cushions facing each other."""
    R, bt = p["band_radius"], p["band_thickness"]
    cr, cd = p["cup_radius"], p["cup_depth"]
    ct = p["cushion_thickness"]
    t = np.deg2rad(np.linspace(0, 180, 15))
    arc = np.stack([R * np.cos(t), np.zeros_like(t), R * np.sin(t)], axis=1)
    a = Assembly()
    a.add("headband", capsule_chain(arc, bt, 12).scale((1.0, 2.2, 1.0)))
    drop = p["cup_drop"]
    for s in (1.0, -1.0):
        a.add("headband", capsule_chain([(s * R, 0, 0), (s * (R - 0.004), 0, -drop)], bt * 0.8, 12))
        x_out = s * (R + cd * 0.2)
        cup = rot(cylinder(cd, cr, cr * 0.9, 40), y=-90 * s).translate((x_out, 0, -drop))
        a.add("ear_cup", cup)
        x_in = x_out - s * cd
        cush = rot(ring_segment(cr * 0.62, ct * 0.5, 360, 40, 10), y=90).translate((x_in - s * ct * 0.2, 0, -drop))
        a.add("cushion", cush)
    return a
