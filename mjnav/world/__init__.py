"""The pure world: mazes, move rules, tiles, the message channel, Table I graphs, config.

Importable with numpy alone: nothing here imports torch, MuJoCo, dm_control,
gymnasium, pettingzoo or OpenCV (``tests/test_layers.py`` checks it), and nothing
here imports another layer of mjnav.
"""
