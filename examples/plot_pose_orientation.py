"""
Poses with orientation: carrying a jug to a cup and pouring
===========================================================

:class:`tpdmp.estimators.pose.PoseDMP` learns positions and unit-quaternion orientations with any DMP
estimator. The demonstration columns are declared (``kinds="pose"``: ``x, y, z, qw, qx, qy,
qz``); each quaternion is learned as three tangent-space DOFs, the rotation vector of the error
to the goal (Koutras & Doulgeri 2020, see the orientation page), and the goal orientation is
learned from the task parameters like any goal.

The pose family ``pour1`` (:func:`tpdmp.datasets.families.get_pose_family`): a jug carried to
the cup at ``x = T``, turning to face it and tilting to pour, the tilt growing with the distance;
three demonstrations.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.datasets.families import get_pose_family
from tpdmp.estimators.pose import PoseDMP, rotation_angle

fam = get_pose_family("pour1")
print(fam.description)

# q and -q are the same orientation: flip the signs of half the samples of one demo, the model
# is the same
demos = [d.copy() for d in fam.demos]
demos[1][::2, 3:] *= -1.0
model = PoseDMP(TPDMP()).fit(demos, fam.task, fam.times, goal_as_task_param=True)
worst = 1e3 * model.reproduction_errors().max(axis=0)
print(f"own demos, worst error: {worst[0]:.3f} mm, {worst[3]:.3f} mrad")

# %%
# Motions for new cups, inside and outside the demonstrated range (0.30-0.60), against the
# ground truth of the family's generator: the path seen from above and the rotation angle from
# the start orientation over time.
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
q_start = fam.demos[0][0, 3:]
for T, color in zip((0.36, 0.52, 0.70), ("C0", "C1", "C3"), strict=True):
    t, pose = model.generate([T])
    truth = fam.ground_truth([T], len(t))
    ax0.plot(pose[:, 0], pose[:, 1], color=color, label=f"T = {T}")
    ax0.plot(truth[:, 0], truth[:, 1], color=color, ls=":")
    ax1.plot(t, rotation_angle(q_start, pose[:, 3:]), color=color, label=f"T = {T}")
    ax1.plot(t, rotation_angle(q_start, truth[:, 3:]), color=color, ls=":")
    print(f"T = {T}: |q| - 1 at most {np.abs(np.linalg.norm(pose[:, 3:], axis=1) - 1).max():.1e},"
          f" angle error to the truth at most {1e3 * rotation_angle(pose[:, 3:], truth[:, 3:]).max():.1f}"
          " mrad")
ax0.set(xlabel="x (m)", ylabel="y (m)", title="path (dotted: truth)")
ax1.set(xlabel="t (s)", ylabel="rotation from the start (rad)", title="orientation")
ax1.legend()
fig.tight_layout()

# %%
# The same motions as :mod:`tpdmp.plot` draws a pose model: x, y, z and the orientation as its
# rotation vector from the mean demonstrated start orientation (rad, fixed axes; the curves
# start together and end at the goal orientation learned for each T), with the calibrated 95 %
# band propagated to those coordinates, the demonstrations dashed and the 3-D path. The band
# grows outside the demonstrated range (T = 0.70).
fig = plot.plot_generated(model, [0.36, 0.52, 0.70], uncertainty="calibrated", units="m")

# %%
# A control loop: the cup moves from 0.40 to 0.55 after 0.6 s. The goal orientation follows;
# the state is re-expressed for the new goal, so the orientation does not jump.
state = model.initial_state([0.40])
angles = [0.0]
for _ in range(200):
    prev = state.pose[3:]
    state = model.step(state, [0.40] if state.t < 0.6 else [0.55])
    angles.append(float(rotation_angle(prev, state.pose[3:])))
print(f"largest rotation between two control steps: {max(angles):.4f} rad")
print("end pose:", np.round(state.pose, 4))
print("goal for 0.55:", np.round(model.predict_goal([0.55]), 4))
