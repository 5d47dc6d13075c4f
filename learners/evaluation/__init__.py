"""Evaluation: the per-episode metric row (``metrics``), episodes on any env
(``evaluate``) and on the grid batch (``batch``), the trained team as an episode
policy (``agent``), the baseline policies, and the sim-to-grid transfer observer."""
