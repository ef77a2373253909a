r"""GPR2S: two-step DMP with Gaussian-process regression ``T -> theta`` (Forte et al. 2012).

Pervez & Lee (2018) Sect. 6.1 ("as in [27], GPR is used with the covariance function of the
Matern form, with isotropic distance measure and hyperparameters optimization"), specified in
docs/method.rst §6.3. This module also holds the small GP kernels shared with :mod:`.gpr1s`:
hyper-parameters come from scikit-learn's type-II maximum likelihood; prediction is our own
``k(x*, X) @ alpha`` with the fitted kernel (fast, and usable in the online ``step``).

scikit-learn is an optional dependency (``pip install -e '.[baselines]'``), imported only in
``fit``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.spatial.distance import cdist

from ..core import dmp
from ..core._errors import ModelFileError
from ..core.validation import FloatArray, check_int
from ..estimators._state import check_norms, is_number, take
from ._twostep import TwoStepDMP

#: Matern smoothness values with a closed form (``inf`` is the squared-exponential kernel).
MATERN_NUS = (0.5, 1.5, 2.5, float("inf"))
#: diagonal jitter added to every kernel matrix (scikit-learn's ``alpha`` default)
GP_JITTER = 1e-10


def _import_sklearn() -> Any:
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor, kernels
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the GP baselines need scikit-learn: pip install -e '.[baselines]' in a clone of tpdmp"
        ) from exc
    return GaussianProcessRegressor, kernels


def check_nu(nu: Any) -> float:
    """Validate the Matern smoothness ``nu`` (one of :data:`MATERN_NUS`).

    Parameters
    ----------
    nu : float

    Returns
    -------
    nu : float
    """
    try:
        v = float(nu)
    except (TypeError, ValueError):
        raise ValueError(f"nu must be one of {MATERN_NUS}, got {nu!r}") from None
    if v not in MATERN_NUS:
        raise ValueError(f"nu must be one of {MATERN_NUS}, got {nu!r}")
    return v


def matern(r: FloatArray, nu: float) -> FloatArray:
    r"""Unit-variance Matern correlation of scaled distances ``r = |x - x'| / ell``.

    ``nu = 1/2: exp(-r)``; ``3/2: (1 + sqrt3 r) exp(-sqrt3 r)`` (GPML ``covMaterniso``, d=3);
    ``5/2: (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)``; ``inf: exp(-r^2 / 2)``.

    Parameters
    ----------
    r : ndarray, any shape
    nu : float

    Returns
    -------
    k : ndarray, shape like ``r``
    """
    if nu == 0.5:
        return np.exp(-r)
    if nu == 1.5:
        a = np.sqrt(3.0) * r
        return (1.0 + a) * np.exp(-a)
    if nu == 2.5:
        a = np.sqrt(5.0) * r
        return (1.0 + a + a**2 / 3.0) * np.exp(-a)
    if np.isinf(nu):
        return np.exp(-0.5 * r**2)
    raise ValueError(f"nu must be one of {MATERN_NUS}, got {nu!r}")


@dataclass(frozen=True)
class GPHyperparameters:
    """ML-II hyper-parameters of ``k = sigma_f^2 Matern_nu(r / ell) + sigma_n^2 delta``.

    ``at_bounds`` names the hyper-parameters that ended within 1 % (in log space: 0.01) of a
    bound, e.g. ``'length_scale:upper'``.
    """

    signal_var: float
    length_scale: float
    noise_var: float
    nu: float
    log_marginal_likelihood: float
    at_bounds: tuple[str, ...] = field(default_factory=tuple)


def restored_or_fitted(
    est: Any, i: int, fit: Callable[[], GPHyperparameters]
) -> GPHyperparameters:
    """Hyper-parameters of the ``i``-th GP of ``est``: those :func:`tpdmp.load` restored from a
    file (attribute ``_restored_hyperparameters``; no optimizer run, so a loaded model does not
    depend on the installed scikit-learn), else ``fit()`` (ML-II).

    Parameters
    ----------
    est : estimator
        A GP baseline.
    i : int
        Index of the GP among the estimator's GPs.
    fit : callable
        ``fit() -> GPHyperparameters``, run only when nothing was restored.

    Returns
    -------
    GPHyperparameters
    """
    restored = getattr(est, "_restored_hyperparameters", None)
    if restored is None:
        return fit()
    if i >= len(restored):
        raise ValueError(f"the file holds {len(restored)} GP hyper-parameter sets, the model "
                         "needs more")
    return restored[i]


#: relative tolerance within which two optima of the ML-II objective are ties: scipy's L-BFGS-B
#: default ``ftol`` (``factr = 1e7`` times machine epsilon), below which it stops improving, so
#: optima closer than that differ only by where the optimizer happened to stop or by rounding
LML_TIE_RTOL = 1e7 * float(np.finfo(float).eps)


def first_optimum(optima: list[tuple[FloatArray, float]]) -> tuple[FloatArray, float]:
    """The first ``(theta, f)`` whose ``f`` is within :data:`LML_TIE_RTOL` of the smallest.

    ``f`` is minimised; a tie is ``f - f_min <= LML_TIE_RTOL * max(|f|, |f_min|, 1)`` (the scale
    of L-BFGS-B's relative reduction test). The first tie in the given order is taken, so the
    choice among equal optima does not depend on their last bits.

    Parameters
    ----------
    optima : list of (ndarray, float)
        ``(theta, f)`` of each optimizer run, in start order; at least one.

    Returns
    -------
    theta : ndarray
    f : float
    """
    if not optima:
        raise ValueError("optima must hold at least one (theta, f)")
    f_min = min(f for _, f in optima)
    for theta, f in optima:
        if f - f_min <= LML_TIE_RTOL * max(abs(f), abs(f_min), 1.0):
            return theta, f
    raise AssertionError("unreachable: the smallest f is its own tie")  # pragma: no cover


def hyperparameters_meta(hypers: list[GPHyperparameters]) -> list[dict[str, Any]]:
    """GP hyper-parameters as the JSON metadata ``gp_hyperparameters`` of a model file.

    Parameters
    ----------
    hypers : list of GPHyperparameters

    Returns
    -------
    list of dict
    """
    return [{"signal_var": h.signal_var, "length_scale": h.length_scale,
             "noise_var": h.noise_var, "log_marginal_likelihood": h.log_marginal_likelihood,
             "at_bounds": list(h.at_bounds)} for h in hypers]


def saved_hyperparameters(meta: dict[str, Any], nu: float, count: int) -> list[GPHyperparameters]:
    """The ``count`` GP hyper-parameter sets of a model file's metadata, validated.

    Parameters
    ----------
    meta : dict
        Metadata with ``gp_hyperparameters`` (see :func:`hyperparameters_meta`).
    nu : float
        The model's Matern smoothness.
    count : int
        Number of GPs of the model.

    Returns
    -------
    list of GPHyperparameters
    """
    raw = meta.get("gp_hyperparameters")
    keys = {"signal_var", "length_scale", "noise_var", "log_marginal_likelihood", "at_bounds"}
    if not isinstance(raw, list) or not 1 <= len(raw) <= 10_000:
        raise ModelFileError("gp_hyperparameters must be a non-empty list")
    if len(raw) != count:
        raise ModelFileError(f"the file holds {len(raw)} GP hyper-parameter sets, the model "
                             f"has {count} GPs")
    out = []
    for h in raw:
        if not isinstance(h, dict) or set(h) != keys:
            raise ModelFileError(f"gp_hyperparameters entries need the keys {sorted(keys)}")
        pos = [h[k] for k in ("signal_var", "length_scale", "noise_var")]
        if not all(is_number(v) and v > 0 for v in pos) or \
                not is_number(h["log_marginal_likelihood"]):
            raise ModelFileError("GP hyper-parameters must be finite and positive")
        if not (isinstance(h["at_bounds"], list)
                and all(isinstance(b, str) and len(b) < 100 for b in h["at_bounds"])):
            raise ModelFileError("at_bounds must be a list of strings")
        out.append(GPHyperparameters(
            signal_var=float(pos[0]), length_scale=float(pos[1]), noise_var=float(pos[2]), nu=nu,
            log_marginal_likelihood=float(h["log_marginal_likelihood"]),
            at_bounds=tuple(h["at_bounds"])))
    return out


def restored_posterior(X: FloatArray, alpha: FloatArray, Y: FloatArray,
                       hyper: GPHyperparameters, name: str) -> GPPosterior:
    """The posterior of :meth:`GPPosterior.fit` from saved weights ``alpha``, checked against
    what the fit solves: ``alpha = (K + s I)^-1 Y`` with ``K`` positive semi-definite and
    ``s = noise_var + GP_JITTER``, so ``|alpha_j| <= |Y_j| / s`` per output ``j``, and the
    system holds (to the rounding of a backward-stable solve) on up to 64 of its rows.

    Parameters
    ----------
    X : ndarray, shape (n, n_inputs)
        Training inputs (derived from the demonstrations).
    alpha : ndarray, shape (n, n_outputs)
    Y : ndarray, shape (n, n_outputs)
        Training targets (derived from the demonstrations).
    hyper : GPHyperparameters
    name : str
        Member name for the message.

    Returns
    -------
    GPPosterior
    """
    check_norms(alpha.T, np.linalg.norm(Y, axis=0) / (hyper.noise_var + GP_JITTER), name)
    # (K + s I) alpha = Y on up to 64 evenly spread rows: O(64 n) work, not the n x n system
    rows = np.unique(np.linspace(0, X.shape[0] - 1, min(X.shape[0], 64)).round().astype(int))
    Kr = hyper.signal_var * matern(cdist(X[rows], X) / hyper.length_scale, hyper.nu)
    Kr[np.arange(rows.size), rows] += hyper.noise_var + GP_JITTER
    resid = Kr @ alpha - Y[rows]
    scale = np.abs(Kr) @ np.abs(alpha) + np.abs(Y[rows])
    if not np.all(np.abs(resid) <= 1e-8 * scale.max(axis=0) + 1e-300):
        raise ModelFileError(f"{name} are not the GP weights of the saved demonstrations (the "
                             "file is corrupted or was edited)")
    # in the memory order cho_solve gives in the fit (Fortran), so predictions are bit-identical
    return GPPosterior(X, np.asfortranarray(alpha), hyper)


def fit_gp_hyperparameters(
    X: FloatArray, Y: FloatArray, nu: float, length_scale_bounds: tuple[float, float],
    n_restarts: int = 5, random_state: int = 0,
) -> GPHyperparameters:
    r"""Type-II maximum likelihood for a zero-mean isotropic Matern GP with white noise.

    Kernel ``ConstantKernel * Matern(nu, isotropic) + WhiteKernel``; for a 2-D ``Y`` the log
    marginal likelihoods of the outputs are summed, i.e. the hyper-parameters are shared across
    the outputs (docs/method.rst §6.3). Bounds: length scale as given; ``sigma_f^2`` within
    ``[1e-5, 1e5]`` times the second moment of ``Y`` about the prior mean 0;
    ``sigma_n >= 1e-6 std(Y)`` (and ``sigma_n^2 <= 10`` times that second moment).
    L-BFGS-B from the initial point and ``n_restarts`` random restarts (scikit-learn's starts).
    Of the optima, the first in that order whose negative log marginal likelihood is within
    :data:`LML_TIE_RTOL` of the smallest is taken (not the smallest itself): with two training
    points the likelihood depends on the kernel matrix only through its two eigenvalues, so the
    three hyper-parameters have a ridge of equal maxima, and which restart is smallest by a few
    ulps changed with the scipy / scikit-learn version (and can with the machine).

    Parameters
    ----------
    X : ndarray, shape (n, n_inputs)
    Y : ndarray, shape (n, n_outputs)
    nu : float
        Matern smoothness.
    length_scale_bounds : (float, float)
    n_restarts : int
    random_state : int

    Returns
    -------
    GPHyperparameters
    """
    GPR, kernels = _import_sklearn()
    m2 = float(np.mean(Y**2))
    scale2 = m2 if m2 > 0 else 1.0
    sd = float(np.std(Y))
    sd = sd if sd > 0 else np.sqrt(scale2)
    lo, hi = float(length_scale_bounds[0]), float(length_scale_bounds[1])
    noise_lo = (1e-6 * sd) ** 2
    noise_hi = 10.0 * scale2
    kernel = (
        kernels.ConstantKernel(scale2, (1e-5 * scale2, 1e5 * scale2))
        * kernels.Matern(length_scale=float(np.sqrt(lo * hi)), length_scale_bounds=(lo, hi),
                         nu=nu)
        + kernels.WhiteKernel(max(1e-4 * scale2, noise_lo), (noise_lo, noise_hi))
    )
    optima: list[tuple[FloatArray, float]] = []

    def lbfgsb(obj_func: Callable, initial_theta: FloatArray, bounds: FloatArray) -> tuple:
        # scikit-learn's default optimizer ('fmin_l_bfgs_b'), each optimum recorded
        from scipy.optimize import minimize

        res = minimize(obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds)
        optima.append((np.asarray(res.x, dtype=float), float(res.fun)))
        return res.x, res.fun

    gp = GPR(kernel=kernel, alpha=GP_JITTER, normalize_y=False, optimizer=lbfgsb,
             n_restarts_optimizer=n_restarts, random_state=random_state, copy_X_train=False)
    with warnings.catch_warnings():
        # bound hits are reported in ``at_bounds`` instead of a ConvergenceWarning
        warnings.simplefilter("ignore")
        gp.fit(X, Y)
    theta_best, f_best = first_optimum(optima)
    k = gp.kernel_.clone_with_theta(theta_best)
    names = ("signal_var", "length_scale", "noise_var")
    at_bounds = []
    for name, hp, theta in zip(names, k.hyperparameters, k.theta, strict=True):
        blo, bhi = np.log(hp.bounds[0])
        if theta - blo < 1e-2:
            at_bounds.append(f"{name}:lower")
        elif bhi - theta < 1e-2:
            at_bounds.append(f"{name}:upper")
    return GPHyperparameters(
        signal_var=float(k.k1.k1.constant_value), length_scale=float(k.k1.k2.length_scale),
        noise_var=float(k.k2.noise_level), nu=nu,
        log_marginal_likelihood=-f_best,
        at_bounds=tuple(at_bounds),
    )


@dataclass(frozen=True)
class GPPosterior:
    """Posterior mean of a zero-mean GP: ``m(x*) = sigma_f^2 Matern(|x* - X| / ell) @ alpha``.

    ``alpha = (K + (sigma_n^2 + jitter) I)^{-1} Y`` is precomputed (Cholesky).
    """

    X: FloatArray  # (n, n_inputs)
    alpha: FloatArray  # (n, n_outputs)
    hyper: GPHyperparameters

    @classmethod
    def fit(cls, X: FloatArray, Y: FloatArray, hyper: GPHyperparameters) -> GPPosterior:
        """Condition on data with given hyper-parameters.

        Parameters
        ----------
        X : ndarray, shape (n, n_inputs)
        Y : ndarray, shape (n, n_outputs)
        hyper : GPHyperparameters

        Returns
        -------
        GPPosterior
        """
        K = hyper.signal_var * matern(cdist(X, X) / hyper.length_scale, hyper.nu)
        K[np.diag_indices_from(K)] += hyper.noise_var + GP_JITTER
        alpha = cho_solve(cho_factor(K, lower=True), Y)
        return cls(np.array(X, dtype=float), alpha, hyper)

    def predict(self, Xq: FloatArray) -> FloatArray:
        """Posterior mean at the query points.

        Parameters
        ----------
        Xq : ndarray, shape (m, n_inputs)

        Returns
        -------
        mean : ndarray, shape (m, n_outputs)
        """
        Ks = self.hyper.signal_var * matern(cdist(Xq, self.X) / self.hyper.length_scale,
                                            self.hyper.nu)
        return Ks @ self.alpha


class GPR2S(TwoStepDMP):
    r"""Two-step DMP: RBF weights per demo, then zero-mean GPs ``T -> theta`` (docs/method.rst §6.3).

    Step 1 (docs/method.rst §6.1): per-demo weights ``theta_o``. Step 2: for each DOF ``j`` one GP
    with the ``n_basis`` weights ``omega_j`` as outputs (and, with learned goals, one more GP
    for the goals), kernel::

        k(T, T') = sigma_f^2 (1 + sqrt3 r / ell) exp(-sqrt3 r / ell) + sigma_n^2 [T = T'],
        r = |T - T'|                                          (Matern nu = 3/2, isotropic)

    zero prior mean (the GPML default, so far from the data the weights revert to 0 and the
    DMP to its spring-damper part), hyper-parameters ``(ell, sigma_f, sigma_n)`` by type-II
    maximum likelihood shared across the outputs of one GP (summed log marginal likelihood; with
    two demos per-output ML-II is degenerate), ``ell in [1e-2, 1e2] * range(T)`` (``range`` is
    the largest per-dimension span), ``sigma_n >= 1e-6 std``, L-BFGS-B with ``n_restarts``
    restarts. Prediction is the posterior mean.

    Parameters
    ----------
    n_basis : int
        RBF basis functions per DOF.
    nu : float
        Matern smoothness, one of 0.5, 1.5, 2.5, inf (paper: unspecified; ours 1.5).
    n_restarts : int
        Optimizer restarts.
    random_state : int
        Seed of the restarts.
    predict_goal : bool or None
        Deprecated (removed in the next release): use ``fit(..., goal_as_task_param=...)``,
        the keyword of every estimator (default ``'auto'``). True / False are that keyword's
        True / False: regress the goals (their own GP and hyper-parameters), or not.
    weight_fit : {'ls', 'lwr'}
        Step-1 weight estimator.
    alpha_s, k, d, gating, smoothing :
        DMP constants and the demonstrations' smoothing, see :class:`tpdmp.estimators.base.BaseTaskDMP`.

    Attributes
    ----------
    gps_ : list of GPPosterior
        One per DOF (outputs ``n_basis``), then the goal GP (outputs ``n_dofs``).
    hyperparameters_ : list of GPHyperparameters
        The fitted hyper-parameters of each GP (see ``at_bounds`` for bound hits).
    """

    def __init__(
        self, n_basis: int = 10, nu: float = 1.5, n_restarts: int = 5, random_state: int = 0,
        predict_goal: bool | None = None, weight_fit: str = "ls",
        alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False,
        smoothing: str | None = "auto",
    ) -> None:
        super().__init__(n_basis=n_basis, predict_goal=predict_goal, weight_fit=weight_fit,
                         alpha_s=alpha_s, k=k, d=d, gating=gating,
                         smoothing=smoothing)
        self.nu = nu
        self.n_restarts = n_restarts
        self.random_state = random_state

    def _check_hyperparameters(self) -> None:
        check_nu(self.nu)
        check_int(self.n_restarts, "n_restarts", minimum=0)
        check_int(self.random_state, "random_state", minimum=0)
        _import_sklearn()

    def _fit_regressor(self, T: FloatArray, Theta: FloatArray) -> None:
        span = float(np.max(np.ptp(T, axis=0)))
        nu = check_nu(self.nu)
        self.gps_: list[GPPosterior] = []
        self.hyperparameters_: list[GPHyperparameters] = []
        for i, g in enumerate(self.output_groups_):
            Y = Theta[:, g]

            def ml2(Y: FloatArray = Y) -> GPHyperparameters:
                return fit_gp_hyperparameters(T, Y, nu, (1e-2 * span, 1e2 * span),
                                              self.n_restarts, self.random_state)

            hyper = restored_or_fitted(self, i, ml2)
            self.gps_.append(GPPosterior.fit(T, Y, hyper))
            self.hyperparameters_.append(hyper)

    def _predict_theta(self, T: FloatArray) -> FloatArray:
        return np.hstack([gp.predict(T) for gp in self.gps_])

    _STATE_META = ("gp_hyperparameters",)

    def _regressor_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        alpha = np.hstack([gp.alpha for gp in self.gps_])
        return {"alpha_": alpha}, {"gp_hyperparameters": hyperparameters_meta(self.hyperparameters_)}

    def _hypers_of_file(self, meta: dict[str, Any]) -> list[GPHyperparameters]:
        check_nu(self.nu)
        return saved_hyperparameters(meta, float(self.nu), len(self.output_groups_))

    def _legacy_fit(self, meta: dict[str, Any]) -> None:
        self._set_demo_weights(None)
        self._restored_hyperparameters = self._hypers_of_file(meta)
        try:
            self._fit_regressor(self.task_params_, self.demo_params_)
        finally:
            self.__dict__.pop("_restored_hyperparameters", None)

    def _restore_regressor(self, arrays: Any, meta: dict[str, Any]) -> None:
        hypers = self._hypers_of_file(meta)
        T, Theta = self.task_params_, self.demo_params_
        alpha = take(arrays, "fit.alpha_", Theta.shape)
        X = np.array(T, dtype=float)
        self.gps_ = [restored_posterior(X, alpha[:, g], Theta[:, g], h, "fit.alpha_")
                     for g, h in zip(self.output_groups_, hypers, strict=True)]
        self.hyperparameters_ = hypers
