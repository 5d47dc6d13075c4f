"""The MuJoCo twin of the grid world: arena, robots, controller, cameras, perception.

Importing this package (or ``mjnav.physics.config``) does not import MuJoCo: only
``mjnav.physics.mj`` does, after ``mjnav.physics.gl`` has chosen ``MUJOCO_GL``. The
grid backend therefore never pays for MuJoCo, and a process picks its GL backend
before the first MuJoCo import.
"""
