"""A plant's 3-D picture as plain arrays (ROS-free): what ``/<plant>/markers`` shows.

Each plant's registry entry has a ``markers(scenario, t, q, v, u) -> list[Shape]`` view;
`ucm_msgs_py.markers` turns the shapes into a ``visualization_msgs/MarkerArray`` in frame
``world`` (Foxglove's 3-D panel and RViz read it). Lengths in metres, colours RGBA in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ('spheres', 'line_strip', 'arrows', 'axes', 'cylinders')


@dataclass(frozen=True)
class Shape:
    """One group of primitives drawn alike.

    Attributes
    ----------
    kind : {'spheres', 'line_strip', 'arrows', 'axes', 'cylinders'}
    name : str
        Marker namespace (stable across frames, so viewers replace rather than add).
    points : ndarray, shape (k, 3)
        Centres (spheres, cylinders), vertices (line_strip), tails (arrows), origins (axes).
    vectors : ndarray, shape (k, 3) or (k, 3, 3), optional
        Arrow vectors (tail to head); axes: the frame's three axis vectors per point;
        cylinders: the axis direction (length = height).
    colors : ndarray, shape (k, 4) or (4,)
    scale : float
        Sphere diameter, line width, arrow shaft diameter, axis length factor.
    """

    kind: str
    name: str
    points: np.ndarray
    colors: np.ndarray
    scale: float
    vectors: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'`kind` must be one of {KINDS}, got {self.kind!r}')


def diverging_colors(values: np.ndarray) -> np.ndarray:
    """Blue (negative) - white - red (positive) RGBA, scaled by max |values|."""
    values = np.asarray(values, dtype=float)
    scale = float(np.max(np.abs(values), initial=0.0)) or 1.0
    x = np.clip(values / scale, -1.0, 1.0)
    colors = np.ones((x.size, 4))
    colors[:, 0] = np.where(x < 0, 1.0 + x, 1.0)
    colors[:, 1] = 1.0 - np.abs(x)
    colors[:, 2] = np.where(x > 0, 1.0 - x, 1.0)
    return colors
