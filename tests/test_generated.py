"""Generated families (tpdmp.datasets.generated): determinism, ground truth, split, coverage."""

from __future__ import annotations

import numpy as np
import pytest

from tpdmp.datasets import generated as gen
from tpdmp.datasets.generated import GEN_HALVES, SHAPES, generated, generated_families, split
from tpdmp.estimators._distance import task_distance

FAMS = generated_families()


def _u(t: np.ndarray) -> np.ndarray:
    return (t - t[0]) / (t[-1] - t[0])


def test_same_seed_same_families_other_seed_others():
    again = generated_families.__wrapped__(gen.SEED, gen.N_FAMILIES)  # bypass the cache
    assert [f.name for f in again] == [f.name for f in FAMS]
    for a, b in zip(FAMS, again, strict=True):
        assert a.half == b.half and a.properties == b.properties
        np.testing.assert_array_equal(a.task, b.task)
        np.testing.assert_array_equal(a.eval_task, b.eval_task)
        np.testing.assert_array_equal(a.truth, b.truth)
        for x, y in zip(a.demos, b.demos, strict=True):
            np.testing.assert_array_equal(x, y)
    other = generated_families.__wrapped__(gen.SEED + 1, gen.N_FAMILIES)
    assert any(not np.array_equal(a.truth, b.truth) for a, b in zip(FAMS, other, strict=True))


def test_demos_are_the_ground_truth_at_their_task_plus_declared_noise():
    for f in FAMS:
        for o, (d, c, t) in enumerate(zip(f.demos, f.clean_demos, f.times, strict=True)):
            np.testing.assert_array_equal(c, f.generator(f.task[o], _u(t)))
            if f.noise_std == 0:
                np.testing.assert_array_equal(d, c)
        if f.noise_std > 0:
            r = np.concatenate([(d - c).ravel() for d, c in zip(f.demos, f.clean_demos,
                                                                 strict=True)])
            # sample sd of N >= 300 normals: relative standard error 1/sqrt(2N) <= 4.1 %; 5 se
            assert abs(r.std() / f.noise_std - 1.0) < 5.0 / np.sqrt(2 * r.size)
            assert abs(r.mean()) < 5.0 * f.noise_std / np.sqrt(r.size)
        u = np.linspace(0.0, 1.0, len(f.truth_times))
        for T, x in zip(f.eval_task, f.truth, strict=True):
            np.testing.assert_array_equal(x, f.generator(T, u))


def test_motions_start_at_rest_from_a_fixed_start_and_goals_follow_the_declaration():
    for f in FAMS:
        u = np.array([0.0, 1e-4, 1.0 - 1e-4, 1.0])
        xs = np.array([f.generator(T, u) for T in f.eval_task])
        assert np.all(xs[:, 0] == xs[0, 0])  # the start does not depend on T (mj(0) = 0 exactly)
        # mj(1e-4) ~ 1e-11: position change at both ends far below 1e-6 of the range
        assert np.all(np.abs(xs[:, 1] - xs[:, 0]) < 1e-6)
        assert np.all(np.abs(xs[:, 3] - xs[:, 2]) < 1e-6)
        goals_differ = np.ptp(xs[:, 3], axis=0).max() > 1e-9
        assert goals_differ == f.goal_as_task_param == ("goal" in f.properties)


def test_split_is_disjoint_balanced_and_covers_all():
    names = [f.name for f in FAMS]
    halves = split(names)
    assert set(halves) == set(names) and set(halves.values()) == set(GEN_HALVES)
    assert {f.name: f.half for f in FAMS} == halves
    parts = [[f.name for f in generated(h)] for h in GEN_HALVES]
    assert sorted(sum(parts, [])) == sorted(names)
    assert max(map(len, parts)) - min(map(len, parts)) <= 1
    assert split(names, seed=gen.SEED + 1) != halves  # the hash is seeded
    with pytest.raises(ValueError, match="half"):
        generated("train")


def test_the_draw_covers_the_properties_the_issue_asks_for():
    assert len(FAMS) >= 30
    assert {f.n_task_dims for f in FAMS} == {1, 2, 3}
    assert {f.n_demos for f in FAMS} == {2, 3, 4, 6}
    props = {p for f in FAMS for p in f.properties}
    for s in SHAPES:
        assert f"forcing-{s}" in props and f"goal-{s}" in props
    assert {"joint", "task-space", "durations", "noise", "goal", "linear", "nonlinear"} <= props
    for f in FAMS:
        assert f.n_dofs <= 4 and max(len(t) for t in f.times) <= 300
        assert f.interp.any() and f.extrap.any()
        d = task_distance(f.task, f.eval_task)
        assert np.all((d == 0) == f.interp)
        assert d.max() >= 0.5 - 1e-12  # extrapolation reaches half a spread beyond the hull
        lin = "forcing-linear" in f.properties and (
            "goal-linear" in f.properties or "goal-fixed" in f.properties)
        assert ("linear" in f.properties) == lin


def test_linear_families_are_affine_in_T_and_nonlinear_ones_are_not():
    """x(T) at a quarter of the way between two task values against the same mix of motions."""
    u = np.linspace(0.0, 1.0, 50)
    for f in FAMS:
        E = f.eval_task
        X = np.array([f.generator(T, u) for T in E])
        gap = max(np.abs(f.generator(0.75 * E[i] + 0.25 * E[j], u)
                         - (0.75 * X[i] + 0.25 * X[j])).max()
                  for i in range(len(E)) for j in range(len(E)))
        if "linear" in f.properties:
            # affine up to rounding: a few ulps of the motion's magnitude (<= ~1 m or rad)
            assert gap < 1e-12
        else:  # a bend of at least 0.1 % of the smallest DOF range
            assert gap > 1e-3 * f.dof_ranges.min()


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="n_families"):
        generated_families(gen.SEED, 0)
    with pytest.raises(ValueError, match="name"):
        gen.shape("cubic", np.zeros(2))


def test_nonlinear_laws_are_not_affine_over_the_demos():
    """No symmetry hides the nonlinearity: the demos' motions are not affine in T where the
    demos over-determine an affine law (the first generator's odd shapes about a symmetric
    layout were, so leave-one-demo-out saw no error there)."""
    u = np.linspace(0.0, 1.0, 60)
    for f in FAMS:
        if "nonlinear" not in f.properties or f.n_demos <= f.n_task_dims + 1:
            continue
        X = np.stack([f.generator(T, u).ravel() for T in f.task])
        A = np.hstack([np.ones((f.n_demos, 1)), f.task])
        resid = X - A @ np.linalg.lstsq(A, X, rcond=None)[0]
        assert np.abs(resid).max() > 1e-3 * f.dof_ranges.min(), f.name
