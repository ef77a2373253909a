"""tpdmp: task-parameterized dynamic movement primitives with a mixture of GMMs.

Implements Pervez & Lee, "Learning task-parameterized dynamic movement primitives using mixture of
GMMs", Intelligent Service Robotics 11:61-78 (2018): DMPs whose forcing terms are a mixture of
per-demonstration GMMs over (s, T, F), fitted by deterministic-annealing EM with incomplete data.
"""

from . import dmp, gmm
from .base import BaseTaskDMP, DMPState

__all__ = ["BaseTaskDMP", "DMPState", "dmp", "gmm"]
__version__ = "0.1.0"
