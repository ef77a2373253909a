"""Demonstration generators and evaluation sets (NumPy only).

* :mod:`tpdmp.datasets.families`: synthetic validation families with ground truth, split into a
  tuning and a validation half.
"""
