"""The paper tasks (DESIGN.md §12): grasp tasks ``pick-place``, ``peg-in-hole``
(``grasp``) and path tasks ``circle``, ``heading`` (``paths``), scored by ``scoring``."""

from teleop_mujoco.tasks.grasp import (
    CLEARANCE_M,
    CYLINDER_H,
    CYLINDER_R,
    GRASP_OPTIONS,
    HOLE_DEPTH,
    HOLE_HALF,
    PEG_H,
    PEG_HALF,
    PegInHoleTask,
    PickPlaceTask,
)
from teleop_mujoco.tasks.paths import (
    PATH_OPTIONS,
    PLANES,
    CircleTask,
    HeadingTask,
    planar_extents,
    size_shape,
)

__all__ = ["CLEARANCE_M", "CYLINDER_H", "CYLINDER_R", "GRASP_OPTIONS", "HOLE_DEPTH",
           "HOLE_HALF", "PATH_OPTIONS", "PEG_H", "PEG_HALF", "PLANES", "CircleTask",
           "HeadingTask", "PegInHoleTask", "PickPlaceTask", "planar_extents", "size_shape"]
