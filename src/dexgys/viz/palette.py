"""The colours of every picture of hands, objects and grasps, in one place.

Offscreen pictures (`dexgys.viz.render`, `dexgys.viz.replay`) take RGBA in 0-1; the web viewer (viser,
`dexgys.viz.viewer`) takes RGB in 0-255. Each picture keeps the colours it has always had (so its pixels do
not change); they are named here by what they show.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

Color = tuple[float, float, float, float]
RGB255 = tuple[int, int, int]

HAND_COLOR: Color = (0.35, 0.55, 0.9, 1.0)  # blue: a robot hand on its object (grasp sheets, replays)
OBJECT_COLOR: Color = (0.75, 0.75, 0.72, 1.0)  # grey: a whole object under a grasp
REPLAY_OBJECT_COLOR: Color = (0.85, 0.62, 0.2, 1.0)  # orange: the object of a simulated test
LONE_HAND_COLOR: Color = (0.78, 0.8, 0.86, 1.0)  # pale grey-blue: a hand pictured alone (`dexgys hands show`)
SKIN_COLOR: Color = (0.93, 0.72, 0.6, 1.0)  # skin: a human hand (beside its retargeted robot hands)

# Object parts: matplotlib's tab10, in its order, cycled for more parts.
PART_COLORS: tuple[Color, ...] = (
    (0.12, 0.47, 0.71, 1.0),
    (1.0, 0.5, 0.05, 1.0),
    (0.17, 0.63, 0.17, 1.0),
    (0.84, 0.15, 0.16, 1.0),
    (0.58, 0.4, 0.74, 1.0),
    (0.55, 0.34, 0.29, 1.0),
    (0.89, 0.47, 0.76, 1.0),
    (0.5, 0.5, 0.5, 1.0),
    (0.74, 0.74, 0.13, 1.0),
    (0.09, 0.75, 0.81, 1.0),
)
# Under a skin-coloured hand: tab10 without the colours near skin (orange, red, pink, olive).
SKIN_PART_COLORS: tuple[Color, ...] = tuple(PART_COLORS[i] for i in (0, 2, 4, 5, 9, 7))

# The web viewer (0-255). Parts: Okabe-Ito's palette without its blues and black (blue is the hand's).
VIEWER_HAND_RGB: RGB255 = (90, 140, 230)
VIEWER_CONTACT_LINK_RGB: RGB255 = (40, 200, 220)  # links the evaluation found touching the object
VIEWER_CONTACT_POINT_RGB: RGB255 = (220, 30, 30)  # hand surface points at the object
VIEWER_PART_RGB: tuple[RGB255, ...] = (
    (230, 159, 0),
    (0, 158, 115),
    (204, 121, 167),
    (240, 228, 66),
    (213, 94, 0),
    (150, 150, 150),
)


_C = TypeVar("_C")


def part_color(index: int, palette: Sequence[_C]) -> _C:
    """The colour of part `index` in `palette` (cycled for more parts than colours)."""
    return palette[index % len(palette)]
