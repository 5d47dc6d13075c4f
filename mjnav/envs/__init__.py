"""The env API and its backends: the PettingZoo env, its spaces, the flat form for
single-policy trainers, the grid backend, the numpy batch and the vector of envs.

``mjnav.envs.registry`` names the backends; the MuJoCo backend lives in
``mjnav.physics`` and is imported only when asked for.
"""
