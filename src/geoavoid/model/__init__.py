"""The robot model: a Pinocchio model (from a D-H table or a URDF) and the capsule links it carries.

:mod:`.robot` (:class:`Robot`), :mod:`.links` (:class:`LinkSpec`), :mod:`.dh`
(D-H tables), :mod:`.urdf` (URDF models and their collision capsules),
:mod:`.placements` (frame placements read in place, :class:`KinematicState`),
:mod:`.example_robot_data` (the URDFs of that package). Lengths in [m], angles in [rad].
"""

from .dh import DHRow, dh_model
from .example_robot_data import example_robot_data_dir
from .links import LinkSpec
from .placements import KinematicState, frame_kinematics, placements_view
from .robot import Robot
from .urdf import read_urdf, urdf_collision_links

__all__ = [
    "DHRow",
    "KinematicState",
    "LinkSpec",
    "Robot",
    "dh_model",
    "example_robot_data_dir",
    "frame_kinematics",
    "placements_view",
    "read_urdf",
    "urdf_collision_links",
]
