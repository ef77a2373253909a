"""
7-DOF joint space with goals inferred from the task
===================================================

A reaching motion of a 7-joint arm in joint space, demonstrated for three targets. The final joint
angles differ per target, so the goal of every DMP has to be predicted from the task parameter
as well (paper Sect. 6.2.2): ``fit(..., goal_as_task_param=True)`` appends each joint's goal to its
mixture as an extra task variable and ``generate`` uses :math:`E[g \\mid T]`.

The demonstrations come from :mod:`tpdmp.datasets.families`, which also holds the ground truth at
new task values, so we can check the predicted goals and motions.
"""

# %%
import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.datasets.families import get_family

fam = get_family("joint7_goal")
print(fam.description)
print("demonstrated task values:", fam.task.ravel(), "; demos:", [d.shape for d in fam.demos])
joints = [f"q{j} (rad)" for j in range(7)]
fig = plot.plot_demonstrations(fam.demos, fam.task, times=fam.times, dof_names=joints, path=None)

# %%
# Fit with goals as task variables. The demos carry their own time stamps (2 s each).
model = TPDMP().fit(fam.demos, fam.task, times=fam.times, goal_as_task_param=True)
print("largest reproduction error (rad):", model.reproduction_errors().max())

# %%
# Predicted goals against the true final joint angles, inside (0.5) and outside (0.7) the
# demonstrated range 0.3 ... 0.6.
for T in (0.5, 0.7):
    truth = fam.generator(np.array([T]), np.array([1.0]))[0]
    print(f"T = {T}: |predicted goal - true goal| per joint (rad):",
          np.round(np.abs(model.predict_goal([T]) - truth), 4))

# %%
# Motions for new targets, each joint over time; the path panel shows three of the joints.
fig = plot.plot_generated(model, [0.35, 0.5, 0.7], dof_names=joints, path=(0, 1, 3))
