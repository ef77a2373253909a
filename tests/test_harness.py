"""The experiment harness: method registry, result schema, JSON, tables, runner backends.

Small fake estimators only (no model fits); the obstacle experiment on the harness, against a
reference loop and across backends, is tested in test_experiments.py.
"""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np
import pytest

from tpdmp.experiments import _harness as H
from tpdmp.experiments._runner import Job, run_jobs


class Affine:
    """A fake estimator: ``generate`` returns ``a * T`` as its only metric source."""

    def __init__(self, a=1.0, fail=False):
        self.a, self.fail = a, fail

    def get_params(self):
        return {"a": self.a, "fail": self.fail}

    def fit(self, demos, task_params, scale=1.0):
        if self.fail:
            raise RuntimeError("cannot fit")
        self.scale_ = scale
        return self


def _evaluate(model, grid):
    cases = [H.Case("", "interp" if T < 1 else "extrap", (T,),
                    {"error": abs(model.a * model.scale_ * T - T)}) for T in grid]
    return cases, {"n": np.array([len(grid)])}


def _square(x):
    return x * x


def _em_backend():
    from tpdmp import get_backend

    return get_backend()


def test_method_with_params_merges_and_keeps_the_original():
    m = H.Method("A", partial(Affine, a=2.0))
    m2 = m.with_params(fail=True).with_fit_options(scale=3.0)
    assert m().get_params() == {"a": 2.0, "fail": False}
    assert m2().get_params() == {"a": 2.0, "fail": True} and m2.fit_kwargs == {"scale": 3.0}
    assert m2.renamed("B", in_paper=False).name == "B"
    with pytest.raises(ValueError, match="duplicate"):
        H.method_set(m, m2)
    with pytest.raises(ValueError, match="methods"):
        H.as_methods({"x": 3})


def test_base_registry_has_the_papers_methods():
    b = H.base_methods()
    assert list(b)[:2] == ["GMR1S", "GMR1S (paper procedure)"]
    assert {n for n, m in b.items() if m.in_paper} == {
        "GMR1S", "GMR1S (paper procedure)", "LWR2S", "GPR1S", "GPR2S", "TP-GMM"}
    assert b["GMR1S (paper procedure)"].paper_name == "GMR1S"
    assert b["LWR2S"].with_params(n_basis=60)().n_basis == 60


def test_fit_jobs_fits_identical_estimators_once_and_records_failures():
    methods = H.method_set(H.Method("a", Affine), H.Method("b", partial(Affine, a=1.0)),
                           H.Method("c", partial(Affine, a=2.0)).with_fit_options(scale=0.5),
                           H.Method("bad", partial(Affine, fail=True), in_paper=False))
    ev = partial(_evaluate, grid=(0.5, 2.0))
    jobs, collect = H.fit_jobs(methods, {"g1": ([], None, ev), "g2": ([], None, ev)})
    assert [j.label for j in jobs] == ["g1: a", "g1: c", "g1: bad", "g2: a", "g2: c", "g2: bad"]
    done = collect(run_jobs(jobs))
    assert done[("g2", "b")].model is done[("g2", "a")].model
    assert [c.method for c in done[("g1", "b")].cases] == ["b", "b"]
    assert done[("g1", "c")].cases[1].metrics["error"] == 0.0  # a * scale = 1: fit options used
    bad = done[("g1", "bad")]
    assert bad.run.failure == "RuntimeError: cannot fit" and bad.cases == []
    assert not bad.run.in_paper and done[("g1", "a")].run.params == {"a": 1.0, "fail": False}


def test_fit_options_that_differ_only_inside_a_large_array_are_not_merged():
    t1, t2 = np.zeros(5000), np.zeros(5000)
    t2[2500] = 1.0  # the arrays' reprs are equal ("..."), their contents are not
    methods = H.method_set(H.Method("a", Affine).with_fit_options(times=t1),
                           H.Method("b", Affine).with_fit_options(times=t2),
                           H.Method("c", Affine).with_fit_options(times=t1.copy()))
    jobs, _ = H.fit_jobs(methods, {"": ([], None, None)})
    assert [j.label for j in jobs] == ["a", "b"]


def _result():
    r = H.ExperimentResult("toy", "m", ["A", "B"])
    r.runs = [H.MethodRun("A", fit_time=0.5), H.MethodRun("B", failure="X: y")]
    r.cases = [H.Case("A", "interp", (0.1,), {"error": -1.0}),
               H.Case("A", "interp", (0.2,), {"error": 2.0}),
               H.Case("A", "interp", (0.3,), {"error": 3.0}),
               H.Case("A", "extrap", (0.9,), {"error": 0.5, "speed": np.inf})]
    return r


def test_stats_tables_and_claims():
    r = _result()
    assert r.stat("A", "error", ["interp"], "me") == pytest.approx(2.0)
    assert r.stat("A", "error", ["interp"], "sd") == pytest.approx(1.0)  # ddof=1 of |e|
    assert r.stat("A", "error", None, "max") == 3.0
    assert math.isnan(r.stat("B", "error", ["interp"]))  # failed: no cases
    with pytest.raises(ValueError, match="stat"):
        r.stat("A", "error", None, "median")
    t = H.summary_table(r, "T", [H.Column("interp ME", "error", ("interp",)),
                                 H.Column("extrap max", "error", ("extrap",), "max", 1.0, 1)])
    assert t.columns == ["method", "interp ME", "extrap max", "fit (s)"]
    assert t.rows == [["A", "2000.00", "0.5", "0.50"], ["B", "-", "-", "-"]]
    note = H.claim_lowest(r, "A is best", "A", ["B"], kinds=("interp",))
    assert note.level == "bad" and "B (interp)" in note.text  # NaN is not beaten
    r.cases.append(H.Case("B", "interp", (0.1,), {"error": 9.0}))
    assert H.claim_lowest(r, "A is best", "A", ["B", "C"], kinds=("interp",)).level == "ok"
    for who, others in (("A", ["C"]), ("C", ["A", "B"])):  # nothing to compare: not checked
        note = H.claim_lowest(r, "best", who, others)
        assert note.level == "info" and "not checked" in note.text
    notes = H.diagnostics(r)
    assert [(n.level, n.text) for n in notes] == [("bad", "FAILED B: X: y")]


def test_json_is_strict_and_written_atomically(tmp_path, monkeypatch):
    r = _result()
    r.tables = [H.Table("T", ["method"], [["A"]], [H.Note("n", "ok")])]
    p = H.write_json(r, tmp_path / "sub" / "r.json")
    d = json.loads(p.read_text())
    assert d["cases"][3]["metrics"] == {"error": 0.5, "speed": None}  # inf -> null
    assert d["runs"][1]["failure"] == "X: y" and d["tables"][0]["notes"][0]["level"] == "ok"
    before = p.read_text()

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(H.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        H.write_json({"x": 1}, p)
    assert p.read_text() == before and sorted(x.name for x in p.parent.iterdir()) == ["r.json"]


def test_run_jobs_keeps_job_order_and_reports_progress():
    calls = []
    jobs = [Job(f"j{i}", _square, (i,)) for i in range(5)]
    assert run_jobs(jobs, progress=lambda *a: calls.append(a)) == [0, 1, 4, 9, 16]
    assert calls == [(i + 1, 5, f"j{i}") for i in range(5)]
    assert run_jobs(jobs, n_jobs=2) == [0, 1, 4, 9, 16]
    import tpdmp

    before = tpdmp.get_backend()
    try:
        for name in ("numpy", before):  # the workers follow the caller's tpdmp.set_backend
            tpdmp.set_backend(name)
            assert run_jobs([Job("b", _em_backend)] * 2, n_jobs=2) == [name, name]
    finally:
        tpdmp.set_backend(before)
    assert run_jobs([]) == []
    with pytest.raises(ValueError, match="backend"):
        run_jobs(jobs, backend="threads")
    with pytest.raises(ValueError, match="scheduler"):
        run_jobs(jobs, scheduler="tcp://x:1")
    with pytest.raises(ValueError, match="jobs"):
        run_jobs([_square])
    with pytest.raises(ValueError, match="n_jobs"):
        run_jobs(jobs, n_jobs=0)


def test_experiment_registry():
    assert "obstacle" in H.available_experiments()
    exp = H.get_experiment("obstacle")
    assert exp.name == "obstacle" and [o.name for o in exp.options] == ["family"]
    with pytest.raises(ValueError, match="experiment"):
        H.get_experiment("juggling")
    with pytest.raises(ValueError, match="unknown method"):
        H.select(exp.methods(), ["nope"])


def test_on_recording_keeps_the_last_sample_and_forwards_generate():
    from tpdmp.baselines import Linear2S
    from tpdmp.experiments._harness import OnRecording

    u = np.linspace(0.0, 1.0, 96)  # 95 intervals: not a multiple of the step
    demos = [np.column_stack([g * u**2 * (3 - 2 * u)]) for g in (0.5, 0.8)]
    times = [1.9 * u, 1.9 * u]
    m = OnRecording(Linear2S, step=10, n_basis=8).fit(demos, [[0.0], [1.0]], times)
    assert m.model_.n_steps_ == 11  # samples 0, 10, ..., 90 and the last, 95
    np.testing.assert_allclose(m.goals_[:, 0], [0.5, 0.8])
    np.testing.assert_allclose(m.model_.duration_, 1.9)
    t, x, v = m.generate([1.0], goal=[0.7], return_velocities=True)
    assert x.shape == v.shape == (96, 1)  # the full grid
    t2, x2 = m.model_.generate([1.0], goal=[0.7], n_steps=96)
    np.testing.assert_array_equal(x, x2)


def test_jsonable_of_model_files_and_of_results():
    """One conversion, two uses: model files keep floats as they are (NaN included) and dicts
    untouched; the results' version also maps NaN / inf to None, dict keys to str, the rest to
    plain JSON (np.longdouble, whose item() stays NumPy, to a float)."""
    from tpdmp.estimators._state import jsonable as file_json

    d = {1: np.int64(2)}
    v = (np.float32(0.5), np.array([1.0, np.nan]), d, np.bool_(True), np.longdouble(1.5), np.inf)
    f = file_json(v)
    assert f[0] == 0.5 and type(f[0]) is float and f[1][0] == 1.0 and math.isnan(f[1][1])
    assert f[2] is d and f[3] is True and f[5] == math.inf
    r = H.jsonable(v)
    assert r == [0.5, [1.0, None], {"1": 2}, True, 1.5, None]
    assert [type(x) for x in r] == [float, list, dict, bool, float, type(None)]
    assert type(r[2]["1"]) is int
    json.dumps(r, allow_nan=False)
