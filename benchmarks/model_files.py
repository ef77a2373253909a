"""Model files of every estimator: write them with this tpdmp, or check old ones still load.

``python benchmarks/model_files.py write DIR`` fits one small model of every saved estimator
(:data:`CASES`) on the obstacle demos, saves each to ``DIR/<case>.npz`` and writes
``DIR/generate_hashes.json``: the sha256 of the ``generate`` outputs of each model at
:data:`QUERIES` (the model as fitted, before saving).

``python benchmarks/model_files.py check DIR`` loads every file of ``DIR`` with this tpdmp and
compares the sha256 of its ``generate`` outputs with the recorded ones (bit-identical on the
machine that wrote them); exit status 1 on any difference.

The small format-2 fixtures of ``tests/data/format2`` were written by ``write`` with the code
before the estimators saved themselves (format 3); ``tests/test_model_files.py`` loads them.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: task values the outputs are hashed at (inside and beyond the demonstrated 0.09 .. 0.16)
QUERIES = ([0.05], [0.12], [0.3])
#: the demonstrations' task values
T_DEMO = np.array([[0.0903], [0.1598]])


def _cases() -> dict[str, Callable[[], Any]]:
    from tpdmp import TPDMP
    from tpdmp.baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S

    return {
        "tpdmp": lambda: TPDMP(n_components=3, n_input_components=4, betas=[0.5, 1.0]),
        "tpdmp_goal": lambda: TPDMP(n_components=3, n_input_components=4, betas=[1.0],
                                    eps=1e-4),
        "linear2s": lambda: Linear2S(predict_goal=True),
        "lwr2s": lambda: LWR2S(),
        "gpr2s": lambda: GPR2S(n_restarts=0),
        "gpr1s": lambda: GPR1S(max_fit_points=30, n_restarts=0, predict_goal=True),
        "tpgmm": lambda: TPGMM(),
    }


CASES = ("tpdmp", "tpdmp_goal", "linear2s", "lwr2s", "gpr2s", "gpr1s", "tpgmm")


def demos() -> list[np.ndarray]:
    """The obstacle ('bump') demonstrations, 40 samples each."""
    from tpdmp.experiments.obstacle import obstacle_demos

    return obstacle_demos("bump", n_steps=40)


def fit_case(case: str) -> Any:
    """The model of ``case`` fitted on :func:`demos` (goals 0.01 beyond the last samples)."""
    d = demos()
    goals = np.array([x[-1] for x in d]) + 0.01
    est = _cases()[case]()
    if case == "tpdmp_goal":
        return est.fit(d, T_DEMO, goal_as_task_param=True)
    return est.fit(d, T_DEMO, goals=goals)


def generate_hash(model: Any) -> str:
    """sha256 over the ``generate`` positions (and times) at :data:`QUERIES`."""
    h = hashlib.sha256()
    for T in QUERIES:
        for a in model.generate(T):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def write(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    hashes = {}
    for case in CASES:
        model = fit_case(case)
        model.save(directory / f"{case}.npz")
        hashes[case] = generate_hash(model)
    (directory / "generate_hashes.json").write_text(json.dumps(hashes, indent=1) + "\n")


def check(directory: Path) -> int:
    import tpdmp

    hashes = json.loads((directory / "generate_hashes.json").read_text())
    bad = 0
    for case, want in hashes.items():
        got = generate_hash(tpdmp.load(directory / f"{case}.npz"))
        print(f"{case:12s} {'same' if got == want else 'DIFFERENT'} {got[:16]}")
        bad += got != want
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("write", "check"):
        sys.exit(__doc__)
    if sys.argv[1] == "write":
        write(Path(sys.argv[2]))
    else:
        sys.exit(check(Path(sys.argv[2])))
