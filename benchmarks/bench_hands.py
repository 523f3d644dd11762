"""Hand kinematics speed: dexgys vs pytorch_kinematics on the Shadow Hand, and signed-distance cost.

Work per iteration (both libraries): batch-1024 poses -> all link transforms (root transform applied) ->
1024 surface points transformed -> sum -> backward. Prints both medians and the ratio (goal: ours <= 0.8x).
Run: DEXGYS_ASSET_DIR=../shared/assets .venv/bin/python benchmarks/bench_hands.py
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
import dexgys  # noqa: F401,E402  (sets the GL backend before mujoco loads)
from _timing import machine, median_ms  # noqa: E402
from dexgys.geometry import axis_angle_to_matrix  # noqa: E402
from dexgys.hands import load_hand  # noqa: E402


def pk_chain(hand):
    """pytorch_kinematics chain of the same hand, from our MJCF (pk 0.10's MuJoCo-4 enum lookup patched)."""
    import pytorch_kinematics as pk
    import pytorch_kinematics.mjcf as pk_mjcf

    # pk 0.10 keys JOINT_TYPE_MAP by mjtJoint members; MuJoCo 4 reports joint types as numpy ints.
    pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()}
    chain = pk.build_chain_from_mjcf(hand.mjcf, body=hand.link_names[0])
    return chain.to(dtype=torch.float32)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--points", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    torch.manual_seed(0)
    hand = load_hand("shadow")
    g = torch.Generator().manual_seed(0)
    pose0 = hand.random_pose(args.batch, generator=g)
    # The same fixed surface samples, moved by the same routine, so that only the kinematics differs.
    samples, _ = hand._surface(args.points, 0)

    def ours():
        pose = pose0.clone().requires_grad_(True)
        pts = hand.surface_points(pose, n=args.points)
        pts.sum().backward()

    chain = pk_chain(hand)
    pk_names = chain.get_joint_parameter_names()
    perm = torch.tensor([hand.joint_names.index(n) for n in pk_names])
    frame_names = hand.link_names

    def theirs():
        pose = pose0.clone().requires_grad_(True)
        rot0 = axis_angle_to_matrix(pose[:, 3:6])
        frames = chain.forward_kinematics(pose[:, 6:][:, perm])
        mats = torch.stack([frames[n].get_matrix() for n in frame_names], dim=1)  # [B, L, 4, 4]
        rot = rot0[:, None] @ mats[..., :3, :3]
        pos = (rot0[:, None] @ mats[..., :3, 3:]).squeeze(-1) + pose[:, None, :3]
        pts = samples.transform(pos, rot)
        pts.sum().backward()

    # Same results first, so that the timing compares equal work.
    with torch.no_grad():
        a = hand.surface_points(pose0, n=args.points)
        rot0 = axis_angle_to_matrix(pose0[:, 3:6])
        frames = chain.forward_kinematics(pose0[:, 6:][:, perm])
        mats = torch.stack([frames[n].get_matrix() for n in frame_names], dim=1)
        rot = rot0[:, None] @ mats[..., :3, :3]
        pos = (rot0[:, None] @ mats[..., :3, 3:]).squeeze(-1) + pose0[:, None, :3]
        b = samples.transform(pos, rot)
    diff = (a - b).abs().max().item()

    t_ours = median_ms(ours, repeat=args.repeat)
    t_pk = median_ms(theirs, repeat=args.repeat)
    print(f"machine: {machine()}")
    print(f"shadow, batch {args.batch}, {args.points} surface points, forward+backward (max |diff| {diff:.2e} m)")
    print(f"  dexgys             median {t_ours:8.2f} ms")
    print(f"  pytorch_kinematics median {t_pk:8.2f} ms")
    print(f"  ratio dexgys/pk    {t_ours / t_pk:8.3f}  (goal <= 0.8)")

    for b in (1, 64):
        pose = pose0[:b].clone()
        pts = (torch.rand(b, 2048, 3, generator=g) - 0.5) * 0.3

        def sd(pose=pose, pts=pts):
            p = pose.clone().requires_grad_(True)
            hand.signed_distance(pts, p).sum().backward()

        def sd_fwd(pose=pose, pts=pts):
            with torch.no_grad():
                hand.signed_distance(pts, pose)

        t_f = median_ms(sd_fwd, repeat=args.repeat)
        t_fb = median_ms(sd, repeat=args.repeat)
        print(
            f"  signed_distance, batch {b:4d} x 2048 points: forward {t_f:7.2f} ms, forward+backward {t_fb:7.2f} ms"
            f" ({t_fb / b:.3f} ms per pose)"
        )


if __name__ == "__main__":
    main()
