"""
Your own demonstrations from a CSV file
=======================================

Demonstrations recorded on a robot usually arrive as a table: one row per sample, with a demo
id, a time stamp, the positions of every DOF and the task parameters of that demo. This example
writes such a file for three demonstrations of a 3-DOF reach (they could come from anywhere),
reads it with :func:`tpdmp.io.read_demos`, fits a model with the demos' own time stamps, and
writes a new motion as CSV. The command line does the same: ``tpdmp fit demos.csv -o model.npz``
(see the README).
"""

# %%
# A CSV file like one a robot logger writes: ``demo, t, x, y, z, task``. The demos have different
# lengths and durations; the task parameter (the height of a via point) is constant within a demo.
# Columns whose names start with ``task`` are task parameters, ``t`` is the time stamp, every
# other column but ``demo`` is a DOF (the layout is documented in :func:`tpdmp.io.read_demos`).
import tempfile
from pathlib import Path

import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.io import read_demos

tmp = Path(tempfile.mkdtemp())
rows = []
for demo, (T, duration, n) in enumerate([(0.10, 1.0, 120), (0.15, 1.2, 150), (0.20, 0.9, 100)]):
    t = np.linspace(0.0, duration, n)
    u = t / duration
    m = 10 * u**3 - 15 * u**4 + 6 * u**5
    lift = np.sin(np.pi * m) ** 2
    xyz = np.stack([0.4 * m, 0.2 * m + 0.05 * T * lift, T * lift], axis=1)
    rows += [[demo, ti, *p, T] for ti, p in zip(t, xyz, strict=True)]
csv_path = tmp / "demos.csv"
np.savetxt(csv_path, rows, delimiter=",", header="demo,t,x,y,z,task", comments="", fmt="%.6g")
print(csv_path.read_text().splitlines()[:3])

# %%
# Read it: positions (n_steps, n_dofs) and time stamps (n_steps,) per demo, one row of task
# parameters per demo (n_demos, n_task_dims), and the DOF names from the header. A malformed
# file raises :class:`tpdmp.io.DemoFileError` (a ``ValueError``) that says what is wrong.
ds = read_demos(csv_path)
print("demos:", [d.shape for d in ds.demos], "task parameters:", ds.task_params.ravel(),
      "DOFs:", ds.dof_names)
demos, times, task = ds.demos, ds.times, ds.task_params

# %%
# Fit with the time stamps: the demos are resampled to a common duration (their mean) and length.
model = TPDMP().fit(demos, task, times=times)
print(f"duration {model.duration_:.3f} s, {model.n_steps_} samples, "
      f"worst reproduction error {model.reproduction_errors().max() * 1e3:.2f} mm")
names = [f"{n} (m)" for n in ds.dof_names]
fig = plot.plot_reproductions(model, dof_names=names)

# %%
# A new motion for a via point at 0.25 m (extrapolation), 2 s long, written as CSV
# ``t, x, y, z``.
t, x = model.generate([0.25], duration=2.0)
out = tmp / "motion_T0.25.csv"
np.savetxt(out, np.column_stack([t, x]), delimiter=",", header="t,x,y,z", comments="",
           fmt="%.6g")
print(f"{out.name}: {len(t)} rows, peak z = {x[:, 2].max():.4f} m")
fig = plot.plot_generated(model, [0.12, 0.25], duration=2.0, dof_names=names)
