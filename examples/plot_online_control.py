"""
Online control with task parameters that change while the motion runs
======================================================================

A controller calls :meth:`~tpdmp.BaseTaskDMP.step` once per control period with the task
parameters it has *now*, e.g. an obstacle height that a sensor keeps re-estimating. The state is
a small immutable record (:class:`tpdmp.DMPState`); the DMP stays continuous when the task changes
(paper Sect. 6.1, Fig. 9). With constant task parameters the loop reproduces ``generate``
exactly.
"""

# %%
import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.experiments import obstacle_demos

heights = np.array([[0.0903], [0.1598]])
model = TPDMP().fit(obstacle_demos("bump", heights.ravel()), heights)

# %%
# The height estimate starts at 0.10 and is raised to 0.16 after a third of the motion, then
# corrected to 0.14 at two thirds.
def sensed_height(t):
    return 0.10 if t < 1 / 3 else (0.16 if t < 2 / 3 else 0.14)


state = model.initial_state()  # start, goal, duration and control period of the demos
xs, ts = [state.x], [state.t]
while state.index < model.n_steps_ - 1:
    state = model.step(state, np.array([sensed_height(state.t)]))
    xs.append(state.x)
    ts.append(state.t)
x_online = np.array(xs)
print(f"{len(xs)} control steps of {state.dt * 1e3:.2f} ms; peak height {x_online[:, 1].max():.4f} m")

# %%
# ``generate`` with the same schedule as a callable of time gives the same trajectory, and a
# constant-height loop equals ``generate`` for that height.
_, x_gen = model.generate(lambda t: [sensed_height(t)])
print("online loop == generate(callable):", np.allclose(x_online, x_gen, atol=1e-10))
state = model.initial_state()
for _ in range(model.n_steps_ - 1):
    state = model.step(state, np.array([0.14]))
print("constant 0.14: final state == generate([0.14])[-1]:",
      np.allclose(state.x, model.generate([0.14])[1][-1], atol=1e-10))

# %%
# The online trajectory among the fixed-height motions for the three values it used.
fig = plot.plot_generated(model, [0.10, 0.14, 0.16], show_demos=False, dof_names=["x (m)", "y (m)"],
                          title="fixed heights (colours) and the online run (black)")
time_x, time_y, path = fig.axes[:3]
time_x.plot(ts, x_online[:, 0], "k", lw=2)
time_y.plot(ts, x_online[:, 1], "k", lw=2)
path.plot(x_online[:, 0], x_online[:, 1], "k", lw=2)
