"""Where task inference errs: the model's own error at the true task (issue 19, item 4).

``benchmarks/task_inference.py`` shows that the search is exact (inferring from the model's own
motion at ``T*`` returns ``T*``: its *own* column, 0.00 %), so every error of the estimate comes
from the difference between the observed motion and the model's motion at ``T*``. This script
measures that difference per case and sets the inference error against it.

Protocol. It reads a ``task_inference`` JSON (default ``results/task_inference.json``, written
by ``task_inference.py``), refits each (family, method) exactly as that script did
(``band_coverage.fit``: deterministic, so the same model) and, for every case (interpolation
task ``T*``, fraction ``f``), computes the **model error on the observed part**: the noise-free
ground truth at ``T*`` on the family's ``truth_times`` against ``model.generate(T*)`` from the
same start with the same duration on the same grid, over the first ``round(f (n - 1)) + 1``
samples, the largest ``|error|`` in % of the DOF's range. The cases are put in three bins by
that error (at most 1 %, 1-5 %, over 5 % of the range: fixed before the run) and per bin the
median inference error (in % of the demonstrated task spread) and the share of cases within the
2 % target are reported, with Spearman's rank correlation between the two errors over all cases
of the set. Nothing here is tuned: it reads the estimates, it does not make them.

Usage::

    cd benchmarks && python inference_model_error.py [--json results/task_inference.json]
        [--methods GMR1S] [--seed 18]

writes ``results/<the JSON's stem>_model_error.md`` (and ``.json``) and prints the Markdown
(``--seed 19`` for a JSON of the seed-19 draw).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from band_coverage import _commit, fit  # noqa: E402  (this script's directory is on the path)
from scipy.stats import spearmanr  # noqa: E402
from task_inference import _set_of  # noqa: E402

from tpdmp.datasets.families import families  # noqa: E402
from tpdmp.datasets.generated import SEED, generated  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: upper edges of the model-error bins, fraction of the DOF range (fixed before the first run)
BINS = (0.01, 0.05, np.inf)
TARGET = 0.02


def model_errors(family: Any, method: str, cases: list[dict[str, Any]]) -> list[float]:
    """Largest |truth - model| on each case's observed part, in DOF ranges."""
    model, _ = fit(family, method)
    u = family.truth_times
    tasks = [tuple(np.round(t, 12)) for t in family.eval_task]
    out = []
    for c in cases:
        i = tasks.index(tuple(np.round(c["task"], 12)))
        xs = family.truth[i]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, x = model.generate(family.eval_task[i], start=xs[0], duration=float(u[-1]),
                                  n_steps=len(u))
        n = c["n"]
        out.append(float(np.max(np.abs(xs[:n] - x[:n]) / family.dof_ranges)))
    return out


def binned(pairs: list[tuple[float, float]]) -> list[dict[str, Any]]:
    """Per bin of :data:`BINS` (a case goes to the first bin whose edge its model error does not
    exceed): the count, the median inference error and the share within :data:`TARGET`."""
    which = [int(np.searchsorted(BINS, m)) for m, _ in pairs]
    rows, lo = [], 0.0
    for k, hi in enumerate(BINS):
        sel = [err for (_, err), b in zip(pairs, which, strict=True) if b == k]
        rows.append({"bin": [lo, hi], "cases": len(sel),
                     "median_err": float(np.median(sel)) if sel else float("nan"),
                     "within_target": float(np.mean([e <= TARGET for e in sel])) if sel
                     else float("nan")})
        lo = hi
    return rows


def _edge(v: float) -> str:
    return "inf" if not np.isfinite(v) else f"{100 * v:g}"


def markdown(result: dict[str, Any]) -> str:
    lines = [
        "# Task inference: the model's own error at the true task (issue 19)", "",
        f"- date: {result['date']}", f"- command: `{result['command']}`",
        f"- commit: `{result['commit']}`; estimates read from `{result['source']}` "
        f"(commit `{result['source_commit']}`)",
        "- protocol: benchmarks/inference_model_error.py docstring. *model err*: the largest "
        "|truth - model(T*)| on the observed part, % of the DOF range; *err*: the inference error "
        "|T_hat - T*| in % of the demonstrated spread (the default `infer_task`); *<= 2 %*: the "
        "share of the bin's cases within the 60 %-target.", "",
        "| set | method | fraction | model err bin (% range) | cases | median err (%) | <= 2 % |",
        "|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        for b in r["bins"]:
            med = "-" if b["cases"] == 0 else f"{100 * b['median_err']:.2f}"
            share = "-" if b["cases"] == 0 else f"{100 * b['within_target']:.0f} %"
            lines.append(f"| {r['set']} | {r['method']} | {int(100 * r['fraction'])} % | "
                         f"{_edge(b['bin'][0])}-{_edge(b['bin'][1])} | {b['cases']} | {med} | "
                         f"{share} |")
    lines += ["", "| set | method | fraction | cases | Spearman rho (model err, err) | "
              "median model err (% range) |", "|---|---|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['set']} | {r['method']} | {int(100 * r['fraction'])} % | "
                     f"{r['cases']} | {r['spearman']:.2f} | {100 * r['median_model_err']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=str(RESULTS / "task_inference.json"))
    ap.add_argument("--methods", default="GMR1S")
    ap.add_argument("--seed", type=int, default=SEED,
                    help="the draw of the generated families the JSON was run on")
    args = ap.parse_args(argv)
    source = json.loads(Path(args.json).read_text())
    methods = args.methods.split(",")
    names = {row["family"] for row in source["rows"]}
    pool = generated(None, seed=args.seed) + (
        families() if any(not (n[0] == "g" and n[1:].isdigit()) for n in names) else [])
    fams = {f.name: f for f in pool if f.name in names}
    per: dict[tuple[str, str, float], list[tuple[float, float]]] = {}
    for row in source["rows"]:
        if row["method"] not in methods or row["family"] not in fams:
            continue
        fam = fams[row["family"]]
        errs = model_errors(fam, row["method"], row["cases"])
        for c, m in zip(row["cases"], errs, strict=True):
            per.setdefault((_set_of(fam), row["method"], c["fraction"]), []).append(
                (m, c["err"]))
    rows = []
    for (which, method, frac), pairs in sorted(per.items()):
        rho = spearmanr([m for m, _ in pairs], [e for _, e in pairs]).statistic
        rows.append({"set": which, "method": method, "fraction": frac, "cases": len(pairs),
                     "spearman": float(rho),
                     "median_model_err": float(np.median([m for m, _ in pairs])),
                     "bins": binned(pairs), "pairs": pairs})
    result = {"date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
              "command": " ".join(["python benchmarks/inference_model_error.py",
                                   *(sys.argv[1:] if argv is None else argv)]),
              "commit": _commit(), "source": os.path.relpath(args.json, RESULTS.parent.parent),
              "source_commit": source.get("commit", "?"), "rows": rows}
    text = markdown(result)
    stem = Path(args.json).stem + "_model_error"
    (RESULTS / f"{stem}.md").write_text(text)
    (RESULTS / f"{stem}.json").write_text(json.dumps(result, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
