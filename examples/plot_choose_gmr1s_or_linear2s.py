"""
Choosing between GMR1S and Linear2S
===================================

:class:`~tpdmp.baselines.Linear2S` (not in the paper) fits the DMP weights of every
demonstration and regresses them linearly on the task parameters. When the motion changes
(close to) linearly with the task, it is hard to beat: on the paper's obstacle task it beats the
paper's GMR1S (README, docs/sensitivity.md). When it does not, a linear map cannot follow. The
library's default GMR1S (not the paper's) contains a linear-in-T prior itself
(method page §11.1), so the comparison is between "linear, through RBF weights" and "linear
plus a mixture of GMMs on what the linear part misses".

What the numbers below show: on ``via3d`` (linear) both are within 0.2 mm, on ``wave4`` (not
linear) GMR1S is better in interpolation and both are off by centimetres in extrapolation, and the
leave-one-out errors on ``wave4`` rank the two methods the way the ground truth does.

On your own data there is no ground truth, so compare the two the way you would any models:
**leave one demonstration out**, fit on the others, and measure how far each model's motion at
the held-out task parameters is from the held-out demonstration. This needs at least three
demonstrations, and the held-out ones at the ends of the range test extrapolation.
"""

# %%
from functools import partial

import numpy as np

from tpdmp import TPDMP, plot
from tpdmp.baselines import Linear2S
from tpdmp.datasets.families import evaluate, get_family, summarize

# GMR1S with the library defaults (K and W chosen from the data); 30 basis functions instead of
# 10 keep Linear2S's own representation error below the differences shown.
METHODS = {"GMR1S": partial(TPDMP), "Linear2S": partial(Linear2S, n_basis=30)}


def leave_one_out(demos, task, times):
    """Worst deviation from each held-out demo, per method (in the demos' units)."""
    out = {name: [] for name in METHODS}
    for o in range(len(demos)):
        keep = [i for i in range(len(demos)) if i != o]
        for name, cls in METHODS.items():
            model = cls().fit([demos[i] for i in keep], task[keep], times=[times[i] for i in keep])
            _, x = model.generate(task[o], start=demos[o][0], goal=demos[o][-1],
                                  duration=times[o][-1] - times[o][0], n_steps=len(demos[o]))
            out[name].append(np.abs(x - demos[o]).max())
    return {name: np.array(v) for name, v in out.items()}


# %%
# Two synthetic families: ``via3d`` (3 DOFs; the via-point height enters linearly) and ``wave4``
# (a ripple whose *frequency* is the task parameter: not linear; demos of unequal duration).
fits = {}
for name in ("via3d", "wave4"):
    fam = get_family(name)
    loo = leave_one_out(fam.demos, fam.task, fam.times)
    fits[name] = {m: cls().fit(fam.demos, fam.task, times=fam.times) for m, cls in METHODS.items()}
    print(f"{name}: {fam.description}")
    for method, err in loo.items():
        print(f"  leave-one-out, worst deviation per held-out demo ({fam.units}): "
              f"{method:8s} {np.array2string(err, precision=4)}")

# %%
# Because these families are synthetic, the truth at new task values is known, and we can check
# that the leave-one-out comparison points the right way (errors: mean over the evaluation tasks
# of the worst deviation over time and DOFs).
for name in ("via3d", "wave4"):
    fam = get_family(name)
    for method, model in fits[name].items():
        s = summarize(evaluate(model, fam), fam)
        print(f"{name:6s} {method:8s} interpolation {s['interp']:.4f}, "
              f"extrapolation {s['extrap']:.4f} {fam.units}")

# %%
# The non-linear family at three new frequencies: GMR1S (top) and Linear2S (bottom).
figs = [plot.plot_generated(model, [1.1, 1.5, 2.2], title=f"{name} on wave4")
        for name, model in fits["wave4"].items()]
