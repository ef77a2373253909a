"""
Two task parameters: what the model learned over the task plane
================================================================

With several task parameters (the sweeping task of the paper has the 2-D position of the trash)
it helps to look at the forcing term over the task plane. Here a planar bump whose height is
``T[0]`` and whose sharpness grows with ``T[1]``, demonstrated at the four corners of a box
(:mod:`tpdmp.datasets.families`, family ``grid2d``).
"""

# %%
import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.datasets.families import get_family

fam = get_family("grid2d")
print(fam.description, "\ndemonstrated task parameters:\n", fam.task)
names = ["x (m)", "y (m)"]
model = TPDMP().fit(fam.demos, fam.task, times=fam.times)

# %%
# The forcing term of the height DOF over the two task dimensions at three phases; the dashed box
# is the demonstrated range (outside: extrapolation).
fig = plot.plot_task_surface(model, dof=1, phases=(0.8, 0.5, 0.3), extent=2.0)

# %%
# A slice: F(s, T[0]) with T[1] held at 0.125, and motions for three task values, one outside
# the box.
fig = plot.plot_regression_surfaces({"GMR1S": model}, np.linspace(0.05, 0.25, 30), dof=1,
                                    task_fixed=[0.15, 0.125], task_values=[0.10, 0.20])
fig = plot.plot_generated(model, [[0.12, 0.05], [0.18, 0.2], [0.24, 0.125]], dof_names=names)
