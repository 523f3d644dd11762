"""Contact sheets: each human grasp beside its retargeted Shadow, Allegro and LEAP grasps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

PART_COLORS = [(0.12, 0.47, 0.71, 1.0), (0.17, 0.63, 0.17, 1.0), (0.58, 0.4, 0.74, 1.0), (0.55, 0.34, 0.29, 1.0),
               (0.09, 0.75, 0.81, 1.0), (0.5, 0.5, 0.5, 1.0)]
HAND_COLOR = (0.93, 0.72, 0.6, 1.0)


def grasp_image(obj, hand, pose: torch.Tensor, width: int = 320, height: int = 320) -> np.ndarray:  # type: ignore[no-untyped-def]
    """One grasp rendered: object parts in colour, the hand in skin tone, viewed from the palm's side."""
    from dexgys.geometry import axis_angle_to_matrix
    from dexgys.viz.render import hand_meshes, render_meshes, view_from

    meshes = [obj.part_mesh(i) for i in range(len(obj.part_names))]
    colors = [PART_COLORS[i % len(PART_COLORS)] for i in range(len(meshes))]
    hm = hand_meshes(hand, pose.reshape(1, -1))
    normal = (axis_angle_to_matrix(pose.reshape(1, -1)[:, 3:6].double())[0]
              @ torch.tensor(hand.config.palm_normal, dtype=torch.float64)).numpy()
    az, el = view_from(normal, turn=70.0)  # from beside the palm, so the object does not hide the fingers
    return render_meshes(meshes + hm, colors + [HAND_COLOR] * len(hm), width=width, height=height,
                         azimuth=az, elevation=el)


def retarget_sheet(objects: Sequence, human, human_poses: torch.Tensor, robots: Sequence,  # type: ignore[no-untyped-def]
                   robot_poses: Sequence[torch.Tensor], size: int = 320) -> np.ndarray:
    """Rows of [human, robot 1, robot 2, ...] images, one row per grasp."""
    from dexgys.viz.render import tile

    ims = []
    for i, obj in enumerate(objects):
        ims.append(grasp_image(obj, human, human_poses[i], size, size))
        for hand, poses in zip(robots, robot_poses):
            ims.append(grasp_image(obj, hand, poses[i], size, size))
    return tile(ims, 1 + len(robots))
