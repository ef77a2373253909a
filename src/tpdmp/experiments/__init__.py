"""Experiments of Pervez & Lee (2018), Sect. 6, as plain functions returning result objects.

* :mod:`tpdmp.experiments._harness`: what every experiment shares (method registry, result
  schema, JSON writer, tables as data, the joblib / Dask runner, the experiment registry behind
  ``tpdmp bench NAME``).
* :mod:`tpdmp.experiments.obstacle`: the simulated variable-height obstacle avoidance of Sect. 6.1
  (Table 2, Figs. 6-8) and the height changed during execution (Table 3, Fig. 9); its demos and
  grids are :mod:`tpdmp.datasets.obstacle`.

Nothing here prints or plots; figures live in :mod:`tpdmp.plot` and the command line in
:mod:`tpdmp.cli`.
"""

from .obstacle import (
    FAMILIES,
    OBSTACLE_TASK_VALUES,
    PAPER_TABLE3,
    ObstacleResult,
    VaryingResult,
    default_methods,
    obstacle_demos,
    obstacle_grid,
    ranking,
    run_families,
    run_obstacle,
)

__all__ = [
    "FAMILIES",
    "OBSTACLE_TASK_VALUES",
    "PAPER_TABLE3",
    "ObstacleResult",
    "VaryingResult",
    "default_methods",
    "obstacle_demos",
    "obstacle_grid",
    "ranking",
    "run_families",
    "run_obstacle",
]
