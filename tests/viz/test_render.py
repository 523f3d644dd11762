"""The composition of grasp pictures (no OpenGL needed): what `grasp_scene` puts in a scene, in which colours."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.viz.palette import HAND_COLOR, OBJECT_COLOR, PART_COLORS, SKIN_COLOR, part_color
from dexgys.viz.render import grasp_scene, posed_hand_meshes


@pytest.fixture(scope="module")
def leap():
    return load_hand("leap")


def test_grasp_scene_is_the_object_then_the_posed_hand(leap):
    obj = make_object("mug", 0)
    pose = leap.random_pose(1, generator=torch.Generator().manual_seed(0))
    meshes, colors = grasp_scene(leap, pose, obj.mesh)
    posed = posed_hand_meshes(leap, pose)
    assert meshes[0] is obj.mesh and colors == [OBJECT_COLOR] + [HAND_COLOR] * len(posed)
    for got, want in zip(meshes[1:], posed.values()):
        assert np.array_equal(got.vertices, want.vertices)
    # An ObjectAsset by part, in a palette of the caller's choosing; the hand alone; the object alone.
    meshes, colors = grasp_scene(leap, pose[0], obj, hand_color=SKIN_COLOR, part_colors=PART_COLORS[:1])
    assert len(meshes) == len(obj.part_names) + len(posed)
    assert colors[: len(obj.part_names)] == [PART_COLORS[0]] * len(obj.part_names) and colors[-1] == SKIN_COLOR
    assert grasp_scene(leap, pose)[1] == [HAND_COLOR] * len(posed)
    alone, _ = grasp_scene(obj=obj)
    assert len(alone) == 1 and alone[0] is obj.mesh


def test_part_colours_cycle():
    assert part_color(len(PART_COLORS) + 2, PART_COLORS) == PART_COLORS[2]
