"""Demonstration generators and evaluation sets (NumPy only).

* :mod:`tpdmp.datasets.families`: synthetic validation families with ground truth, split into a
  tuning and a validation half.
* :mod:`tpdmp.datasets.obstacle`: the variable-height obstacle avoidance of Sect. 6.1 (demos,
  evaluation grid, varying-height runs).
* :mod:`tpdmp.datasets.sweeping`: the sweeping demonstrations (trash position -> broom path and
  yaw), the paper's 5 x 5 evaluation grid and its path-distance error (Sect. 6.2.1).
"""
