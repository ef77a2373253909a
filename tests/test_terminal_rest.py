"""The terminal correction applies only to demonstrations that end at rest (``terminal_correction_``).

Oracles: demos built in closed form that end at rest (minimum-jerk) or moving (``x = 0.5 u^2``,
``y = T sin(pi u)``: end velocities 1 and ``-pi T`` per second), an independently fitted model
without the correction, and the DMP's rest condition at ``t = tau``.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import tpdmp
from tpdmp import TPDMP, ModelFileError
from tpdmp.core import dmp

TASK = [[0.1], [0.15]]


def _demos(moving: bool, n: int = 100) -> list[np.ndarray]:
    u = np.linspace(0.0, 1.0, n)[:, None]
    m = 10 * u**3 - 15 * u**4 + 6 * u**5
    x, ph = (0.5 * u**2, u) if moving else (0.5 * m, m)
    return [np.hstack([x, T * np.sin(np.pi * ph)]) for (T,) in TASK]


def _fit(moving: bool, **kw) -> TPDMP:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tpdmp.ReproductionWarning)
        return TPDMP(**kw).fit(_demos(moving), TASK)


@pytest.fixture(scope="module")
def moving():
    return _fit(True), _fit(True, terminal_correction=False)


@pytest.fixture(scope="module")
def at_rest():
    return _fit(False)


def test_ends_at_rest_closed_form():
    # x = v t: the one-sided second-order difference is exact, travel = |v| span tau
    n, tau, v = 101, 2.0, np.array([0.3, -0.01])
    t = np.linspace(0.0, tau, n)
    X = np.stack([np.outer(t, v), np.outer(t, 0.5 * v)])
    travel = np.abs(v) * dmp.terminal_span(n) * tau
    assert dmp.ends_at_rest(X, tau, travel * 1.001)
    assert not dmp.ends_at_rest(X, tau, travel * np.array([1.001, 0.999]))
    assert dmp.ends_at_rest(np.zeros((2, 3, 1)), 1.0, np.zeros(1))
    with pytest.raises(ValueError, match="positions"):
        dmp.ends_at_rest(np.zeros((2, 2, 1)), 1.0, np.ones(1))


def test_moving_end_is_not_forced_to_rest(moving):
    default, plain = moving
    assert default.terminal_correction and not default.terminal_correction_
    # own-demo error no worse than the model fitted without the correction (53 mm before)
    own, own_plain = default.reproduction_errors(), plain.reproduction_errors()
    assert own.max() <= own_plain.max()
    # the demos' end velocity is kept, not cancelled: x ends near 1 m/s
    _, _, xd = default.generate(TASK[0], return_velocities=True)
    assert xd[-1, 0] > 0.5


def test_moving_end_step_equals_generate(moving):
    model = moving[0]
    T = np.array([0.12])
    _, x = model.generate(T)
    state = model.initial_state()
    xs = [state.x]
    for _ in range(model.n_steps_ - 1):
        state = model.step(state, T)
        xs.append(state.x)
    np.testing.assert_allclose(np.array(xs), x, rtol=0, atol=1e-12)


def test_at_rest_demos_end_at_rest(at_rest):
    model = at_rest
    assert model.terminal_correction_
    rng = np.ptp(model.positions_, axis=(0, 1))
    for T in (0.1, 0.125, 0.15):
        _, x, xd = model.generate([T], return_velocities=True)
        assert np.all(np.abs(x[-1] - model.goal_) <= 1e-9 * rng)
        assert np.all(np.abs(xd[-1]) <= 1e-9 * rng / model.duration_)


def test_saved_decision_round_trips_and_is_validated(moving, at_rest, tmp_path):
    model = moving[0]
    path = tmp_path / "m.npz"
    model.save(path)
    back = tpdmp.load(path)
    assert back.terminal_correction_ is False
    np.testing.assert_array_equal(back.generate([0.12])[1], model.generate([0.12])[1])
    with np.load(path, allow_pickle=False) as f:
        members = {k: f[k] for k in f.files}
    meta = json.loads(str(members["__meta__"]))
    # the edited files as format 2 (no digest, no manifest; TPDMP's members are the same), as
    # tpdmp wrote them before the digest: an edited format-3 file fails its digest first
    del members["__digest__"], meta["arrays"]
    meta["version"] = 2
    for value, ok in ((None, True), ("no", False)):  # None: a file written before the attribute
        fitted = dict(meta["fitted"])
        if value is None:
            fitted.pop("terminal_correction_")
        else:
            fitted["terminal_correction_"] = value
        p = tmp_path / f"t{ok}.npz"
        with open(p, "wb") as fh:
            np.savez(fh, **dict(members, __meta__=np.array(json.dumps(dict(meta, fitted=fitted)))))
        if ok:  # older files: the correction applies, as it did when they were written
            assert tpdmp.load(p).terminal_correction_ is True
        else:
            with pytest.raises((ValueError, ModelFileError), match="terminal_correction_"):
                tpdmp.load(p)
    at_rest.save(path)
    assert tpdmp.load(path).terminal_correction_ is True
