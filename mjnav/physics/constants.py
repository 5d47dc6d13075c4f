"""Names and paths of the MuJoCo model, in one place.

The robot model (``assets/robot.xml``) names its elements with the constants below;
once attached to the arena each robot's names carry the prefix ``robot_<i>/``
(``dm_control.mjcf`` namespaces), see ``scoped``.
"""

from __future__ import annotations

from mjnav.world.data_files import data_dir

#: The shipped ``assets`` folder (``mjnav.world.data_files``).
ASSETS_DIR = data_dir("assets")
ROBOT_XML = ASSETS_DIR / "robot.xml"

# -- robot model (names inside one robot's namespace) --------------------------
CHASSIS_BODY = "chassis"
CHASSIS_GEOM = "chassis_geom"
TOP_GEOM = "top_plate"
NOSE_GEOM = "nose"
LEFT_WHEEL_BODY = "left_wheel"
RIGHT_WHEEL_BODY = "right_wheel"
LEFT_WHEEL_JOINT = "left_wheel_joint"
RIGHT_WHEEL_JOINT = "right_wheel_joint"
LEFT_ACTUATOR = "left_motor"
RIGHT_ACTUATOR = "right_motor"
CASTER_FRONT_GEOM = "caster_front"
CASTER_BACK_GEOM = "caster_back"
#: Joints the arena adds to each robot's attachment frame: (name, type, axis), qpos order.
BASE_JOINTS: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("base_x", "slide", (1.0, 0.0, 0.0)),
    ("base_y", "slide", (0.0, 1.0, 0.0)),
    ("base_z", "slide", (0.0, 0.0, 1.0)),
    ("base_yaw", "hinge", (0.0, 0.0, 1.0)),
)
CAMERA_MOUNT_BODY = "camera_mount"
EGO_CAMERA = "ego_camera"
"""Top-down camera: follows the chassis position with a world-fixed orientation."""
FPV_CAMERA = "fpv_camera"
"""First-person camera looking forward, for videos."""

#: Geometry of the robot in assets/robot.xml, in metres (kept in sync by a test).
ROBOT_RADIUS = 0.14
WHEEL_RADIUS = 0.04
WHEEL_BASE = 0.22
"""Distance between the two wheel contact points, in metres."""

# -- arena ---------------------------------------------------------------------
FLOOR_GEOM = "floor"
GOAL_GEOM = "goal_pad"
#: Geom group of the goal pad alone (MuJoCo renders groups 0-2 by default; the robots'
#: casters are group 3): a camera hides the pad by switching this group off.
GOAL_GROUP = 2
WALL_GEOM_PREFIX = "wall_"
OVERVIEW_CAMERA = "overview"
ROBOT_MODEL_PREFIX = "robot_"

# -- collision filtering (contype / conaffinity bits) ---------------------------
# Walls touch nothing but robots' chassis: no wall-wall or wall-floor pairs to test.
FLOOR_BIT = 1
WALL_BIT = 2
ROBOT_BIT = 4

# The scene's paints are in mjnav.world.colors (the wheels' rubber: assets/robot.xml).


def robot_model_name(index: int) -> str:
    """The namespace of robot ``index`` once attached (``robot_<index>``)."""
    return f"{ROBOT_MODEL_PREFIX}{index}"


def scoped(index: int, name: str) -> str:
    """The full name of a robot element in the composed model, e.g. ``robot_0/chassis``."""
    return f"{robot_model_name(index)}/{name}"
