"""
Quickstart
==========

Learn a skill from two demonstrations of reaching over an obstacle (paper Sect. 6.1), generate
motions for new obstacle heights, inside and outside the demonstrated range, and look at the
uncertainty that the GMR covariance gives.
"""

# %%
# Two demonstrations whose task parameter is the peak height.
import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.experiments import obstacle_demos

heights = np.array([[0.0903], [0.1598]])  # (n_demos, n_task_dims)
demos = obstacle_demos("bump", heights.ravel())  # two (200, 2) arrays: x and y over 1 s
fig = plot.plot_demonstrations(demos, heights, dof_names=["x (m)", "y (m)"])

# %%
# Fit GMR1S with the library defaults (the components per demo K and of the IDGMM W chosen
# from the data, deterministic annealing over ten temperatures up to beta = 1) and check how
# well it reproduces its own demonstrations before trusting it elsewhere.
model = TPDMP().fit(demos, heights)
print("K, W chosen:", int(model.n_components_), int(model.n_input_components_))
print("reproduction error per demo and DOF (m):\n", model.reproduction_errors())
fig = plot.plot_reproductions(model, dof_names=["x (m)", "y (m)"])

# %%
# Generate for new heights: 0.12 is interpolation, 0.22 and 0.26 are extrapolation.
new = [0.12, 0.22, 0.26]
for T in new:
    t, x = model.generate([T])
    print(f"T = {T:.2f}: peak height {x[:, 1].max():.4f} m")
fig = plot.plot_generated(model, new, dof_names=["x (m)", "y (m)"])

# %%
# Uncertainty (not in the paper): the GMR variance of the forcing term, carried exactly through
# the linear DMP rollout (method page §9). With the library's default model it is only the
# variance of the mixture on the residual of a linear prior (method page §11.1): tiny, and the
# same at every height. The paper's model (``PAPER_MODEL``) has the variance of the whole mixture;
# ``'full'`` (the whole forcing curve off by the same number of standard deviations) is the upper
# bound, ``'independent'`` steps the lower one. Fitting the paper's model warns
# (``ReproductionWarning``) that it misses its own demonstrations by more than 10 % of the height.
from tpdmp import PAPER_MODEL  # noqa: E402
from tpdmp.estimators.uncertainty import forcing_variance_band  # noqa: E402

paper = TPDMP(**PAPER_MODEL).fit(demos, heights)
for name, m in (("default", model), ("PAPER_MODEL", paper)):
    for corr in ("independent", "full"):
        _, _, sd = forcing_variance_band(m, [0.22], correlation=corr)
        print(f"{name:11s} {corr:11s}: largest SD of y at T = 0.22: {sd[:, 1].max() * 1e3:.2f} mm")
fig = plot.plot_generated(paper, new, uncertainty="full", dof_names=["x (m)", "y (m)"],
                          title="PAPER_MODEL: +-2 SD bands, fully correlated forcing errors")

# %%
# The learned regression surface of the height DOF, F(s, T): the dashed lines are the
# demonstrations; above them the model extrapolates.
fig = plot.plot_regression_surfaces({"GMR1S": model}, np.linspace(0.0903, 0.2641, 40), dof=1,
                                    task_values=heights.ravel())

# %%
# Models are saved to a versioned, pickle-free ``.npz`` file.
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from tpdmp import load  # noqa: E402

with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "obstacle.npz"
    model.save(path)
    same = load(path)
    print("loaded model generates the same motion:",
          np.allclose(same.generate([0.2])[1], model.generate([0.2])[1]))
