r"""Figures for any task (any number of DOFs and task dimensions) and the obstacle experiment.

matplotlib is an optional dependency (``pip install -e '.[plot]'``) and is imported only inside
these functions; nothing else in tpdmp imports it. Every function builds a
:class:`matplotlib.figure.Figure` directly (no ``pyplot`` state, no GUI backend) and returns it;
save it with ``fig.savefig(path)``.

Any task:

* :func:`plot_demonstrations`: demonstrations, one time plot per DOF and the path of 2-3 DOFs.
* :func:`plot_reproductions`: each demo and the model's reproduction at its own task parameters.
* :func:`plot_generated`: motions for a list of task values, optionally with uncertainty bands
  (the calibrated predictive band, or the GMR covariance: :mod:`tpdmp.estimators.uncertainty`; not in the
  paper).
* :func:`plot_coverage`: observed against nominal coverage of a predictive band (the
  calibration check of :func:`tpdmp.estimators.uncertainty.observed_coverage`; not in the paper).
* :func:`plot_regression_surfaces`: ``F(s, T_d)`` of one DOF per method over one task dimension
  (the others held fixed); :func:`plot_task_surface`: ``F`` over two task dimensions.
* :func:`plot_mixture`: per-demo GMMs and the transformed (post-DAEM) GMMs of one DOF as 2-sigma
  ellipses over ``(s, F)`` and ``(T, F)`` (paper Figs. 6b, 6c).

Obstacle experiment (paper Sect. 6.1, Figs. 6-9; :func:`save_obstacle_figures` writes them all):
:func:`plot_trajectories` (Figs. 6e, 8), :func:`plot_varying` (Fig. 9) and :func:`plot_errors`
(signed height error against ``T``, ours).

Experiment-specific figures of other experiments are appended at the end of this module.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .core.validation import as_finite_array, check_int, check_positive, check_vector

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .experiments.obstacle import ObstacleResult

#: colour map for task parameters
TASK_CMAP = "viridis"
#: colours of the demonstrations (GMM ellipses and demo curves)
DEMO_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")
#: z-order of demonstration curves: above the motions drawn with them (default lines: 2)
DEMO_ZORDER = 3.0


def _mpl() -> Any:
    """Import matplotlib lazily with a helpful message."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "tpdmp.plot needs matplotlib: pip install -e '.[plot]' in a clone of tpdmp"
        ) from exc
    return matplotlib


def _figure(n_panels: int, ncols: int = 3, panel: tuple[float, float] = (4.6, 3.6)) -> tuple[
        Figure, list[Any]]:
    """A figure with ``n_panels`` axes on a grid of ``ncols`` columns (extra cells removed)."""
    _mpl()
    from matplotlib.figure import Figure

    ncols = max(1, min(ncols, n_panels))
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(panel[0] * ncols, panel[1] * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel().tolist()
    for ax in axes[n_panels:]:
        ax.remove()
    return fig, axes[:n_panels]


def _task_norm(values: Any) -> Any:
    from matplotlib.colors import Normalize

    v = np.asarray(values, dtype=float)
    return Normalize(vmin=float(np.nanmin(v)), vmax=float(np.nanmax(v)))


def _colorbar(
    fig: Figure, norm: Any, axes: Sequence[Any], label: str, cmap: str = TASK_CMAP
) -> Any:
    from matplotlib.cm import ScalarMappable

    sm = ScalarMappable(norm=norm, cmap=cmap)
    sm.set_array([])
    return fig.colorbar(sm, ax=list(axes), label=label, shrink=0.9)


# ------------------------------------------------------------------------------------------------
# General plots: any number of DOFs and task dimensions
# ------------------------------------------------------------------------------------------------
#: at most this many DOFs get a path panel automatically (2-D for 2 DOFs, 3-D for 3)
MAX_PATH_DOFS = 3


def _as_demo_list(demos: Any, name: str = "demos") -> list[np.ndarray]:
    """Validate trajectories: a sequence of (n_steps_o, n_dofs) arrays (1-D = one DOF)."""
    if isinstance(demos, np.ndarray) and demos.ndim == 3:
        demos = list(demos)
    if not isinstance(demos, (list, tuple)) or len(demos) == 0:
        raise ValueError(f"{name} must be a non-empty list of arrays of shape (n_steps, n_dofs)")
    out = []
    for i, d in enumerate(demos):
        a = as_finite_array(d, f"{name}[{i}]", ndim=(1, 2))
        out.append(a[:, None] if a.ndim == 1 else a)
    if len({a.shape[1] for a in out}) != 1:
        raise ValueError(f"{name} must all have the same number of DOFs")
    if out[0].shape[1] < 1:
        raise ValueError(f"{name} must have at least one DOF")
    return out


def _as_task_rows(task_params: Any, n: int, name: str = "task_params") -> np.ndarray:
    """Task parameters as (n, n_task_dims); a 1-D array of length n is one task dimension."""
    arr = as_finite_array(task_params, name, ndim=(0, 1, 2))
    if arr.ndim < 2:
        arr = arr.reshape(n, -1) if arr.size == n else arr.reshape(1, -1)
    if arr.shape[0] != n:
        raise ValueError(f"{name} must have one row per trajectory ({n}), got shape {arr.shape}")
    return arr


def _query_rows(task_values: Any, n_task_dims: int, name: str = "task_values") -> np.ndarray:
    """Query task values as (n_values, n_task_dims); 1-D is a list of values for one task dim
    and one task vector otherwise."""
    arr = as_finite_array(task_values, name, ndim=(0, 1, 2))
    if arr.ndim < 2:
        arr = arr.reshape(-1, 1) if n_task_dims == 1 else arr.reshape(1, -1)
    if arr.shape[1] != n_task_dims or arr.shape[0] == 0:
        raise ValueError(f"{name} must have shape (n_values, {n_task_dims}), got {arr.shape}")
    return arr


def _task_label(T: np.ndarray) -> str:
    return "T = " + (f"{T[0]:.4g}" if T.size == 1 else "(" + ", ".join(f"{v:.3g}" for v in T) + ")")


def _dof_names(names: Sequence[str] | None, n_dofs: int, units: str | None = None) -> list[str]:
    """Axis labels of the DOFs: ``names`` (default ``DOF b``), with `` (units)`` if given."""
    if names is None:
        names = [f"DOF {b}" for b in range(n_dofs)]
    names = [str(n) for n in names]
    if len(names) != n_dofs:
        raise ValueError(f"dof_names must have {n_dofs} entries, got {len(names)}")
    if units is not None:
        if not isinstance(units, str) or not units.strip():
            raise ValueError(f"units must be a non-empty string or None, got {units!r}")
        names = [f"{n} ({units})" for n in names]
    return names


def _error_units(units: str | None) -> str:
    """The unit text after an error in a legend: the given units, else the DOFs' own."""
    return f" {units}" if units is not None else " (in the DOFs' units)"


def _path_dofs(path: Any, n_dofs: int) -> tuple[int, ...]:
    """DOF indices of the path panel: ``'auto'`` (2-3 DOFs), ``None``/``False`` or indices."""
    if path is None or path is False:
        return ()
    if isinstance(path, str):
        if path != "auto":
            raise ValueError(f"path must be 'auto', None or 2-3 DOF indices, got {path!r}")
        return tuple(range(n_dofs)) if 2 <= n_dofs <= MAX_PATH_DOFS else ()
    idx = tuple(int(i) for i in path)
    if len(idx) not in (2, 3) or any(not 0 <= i < n_dofs for i in idx) or len(set(idx)) != len(idx):
        raise ValueError(f"path must name 2 or 3 distinct DOFs in [0, {n_dofs}), got {path!r}")
    return idx


class _Series(NamedTuple):
    """One trajectory to draw: times (n,), positions (n, B), style, optional sd (n, B)."""

    t: np.ndarray
    x: np.ndarray
    color: Any
    label: str | None
    ls: str = "-"
    lw: float = 1.5
    sd: np.ndarray | None = None
    zorder: float = 2.0
    alpha: float = 1.0


def _trajectory_figure(
    series: Sequence[_Series], dof_names: Sequence[str] | None, path: Any, title: str,
    n_std: float = 2.0, time_panels: bool = True, units: str | None = None,
    ncols: int = 4,
) -> tuple[Figure, list[Any]]:
    """Per-DOF time plots (one panel per DOF) and the path of 2-3 DOFs, for any DOF count, on
    a grid of at most ``ncols`` columns."""
    n_dofs = series[0].x.shape[1]
    names = _dof_names(dof_names, n_dofs, units)
    pdofs = _path_dofs(path, n_dofs)
    n_time = n_dofs if time_panels else 0
    n_panels = n_time + (1 if pdofs else 0)
    if n_panels == 0:
        raise ValueError("nothing to draw: time_panels=False needs a path of 2-3 DOFs")
    fig, axes = _figure(n_panels, ncols=min(ncols, n_panels), panel=(4.2, 3.2))
    for b in range(n_time):
        ax = axes[b]
        for sr in series:
            ax.plot(sr.t, sr.x[:, b], color=sr.color, ls=sr.ls, lw=sr.lw, label=sr.label,
                    zorder=sr.zorder, alpha=sr.alpha)
            if sr.sd is not None:
                ax.fill_between(sr.t, sr.x[:, b] - n_std * sr.sd[:, b],
                                sr.x[:, b] + n_std * sr.sd[:, b], color=sr.color, alpha=0.2,
                                lw=0)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(names[b])
        ax.grid(alpha=0.3)
    if pdofs:
        axes[-1] = _path_panel(fig, axes[-1], series, pdofs, names, n_std)
    fig.suptitle(_wrap_title(title, fig))
    return fig, axes


#: average width of a character of the suptitle (12 pt DejaVu Sans: about 0.6 em), in points
TITLE_CHAR_PT = 7.2


def _wrap_title(title: str, fig: Figure) -> str:
    """``title`` broken at spaces into lines that fit the figure's width (a one-DOF figure is
    4.2 in wide: about 40 characters)."""
    import textwrap

    width = max(20, int(0.95 * fig.get_figwidth() * 72.0 / TITLE_CHAR_PT))
    return "\n".join(textwrap.fill(line, width) for line in title.split("\n"))


def _path_panel(fig: Figure, ax: Any, series: Sequence[_Series], pdofs: tuple[int, ...],
                names: Sequence[str], n_std: float) -> Any:
    if len(pdofs) == 3:  # replace the 2-D axes by a 3-D one in the same grid cell
        spec = ax.get_subplotspec()
        ax.remove()
        ax = fig.add_subplot(spec, projection="3d")
        # the layout engine sizes the cell by the 2-D bounding box: shrink the box inside it so
        # that the z label, drawn outside the box, stays in the figure; few, small tick labels
        # so that neighbours do not run into each other
        ax.set_box_aspect(None, zoom=0.86)
        from matplotlib.ticker import MaxNLocator

        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(3))
        ax.tick_params(labelsize=7, pad=0)
    for sr in series:
        ax.plot(*(sr.x[:, i] for i in pdofs), color=sr.color, ls=sr.ls, lw=sr.lw,
                zorder=sr.zorder, alpha=sr.alpha)
        if sr.sd is not None and len(pdofs) == 2:
            for j in np.linspace(0, sr.t.size - 1, 12).astype(int)[1:]:
                _ellipse(ax, sr.x[j, list(pdofs)], np.diag(sr.sd[j, list(pdofs)] ** 2),
                         sr.color, n_std, alpha=0.12)
    ax.set_xlabel(names[pdofs[0]])
    ax.set_ylabel(names[pdofs[1]])
    if len(pdofs) == 3:
        ax.set_zlabel(names[pdofs[2]])
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.labelpad = 2
    else:
        ax.grid(alpha=0.3)
    ax.set_title("path", fontsize=10)
    return ax


def _task_colors(task_rows: np.ndarray) -> tuple[list[Any], Any]:
    """One colour per row: by value for one task dim (returns the norm), else categorical."""
    _mpl()
    import matplotlib

    n = task_rows.shape[0]
    if task_rows.shape[1] == 1 and n > 1 and np.ptp(task_rows) > 0:
        norm = _task_norm(task_rows[:, 0])
        cmap = matplotlib.colormaps[TASK_CMAP]
        return [cmap(norm(v)) for v in task_rows[:, 0]], norm
    if n <= len(DEMO_COLORS):
        return [DEMO_COLORS[i] for i in range(n)], None
    cmap = matplotlib.colormaps[TASK_CMAP]
    return [cmap(i / max(n - 1, 1)) for i in range(n)], None


def _finish_legend(fig: Figure, axes: Sequence[Any], norm: Any, n_lines: int,
                   legend: bool = False) -> None:
    """A colour bar for colours by task value, else (or with ``legend``) a legend of <= 12 lines."""
    if norm is not None:
        _colorbar(fig, norm, axes, "task parameter T")
    if (norm is None or legend) and n_lines <= 12 and axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7, loc="best")


def plot_demonstrations(
    demos: Any, task_params: Any, times: Any = None, dof_names: Sequence[str] | None = None,
    path: Any = "auto", time_panels: bool = True, title: str | None = None,
    units: str | None = None, kinds: Any = None, reference: Any = None,
) -> Figure:
    """Demonstrations of any task: one time plot per DOF and the path of 2-3 DOFs.

    With ``kinds`` the rows are poses (:class:`tpdmp.estimators.pose.PoseDMP`'s layout): each
    quaternion is drawn as three panels, its rotation vector relative to ``reference``
    (:data:`POSE_VIEW`).

    Parameters
    ----------
    demos : sequence of array_like, each shape (n_steps_o, n_dofs)
        Any number of DOFs; lengths may differ.
    task_params : array_like, shape (n_demos, n_task_dims) or (n_demos,), or None
        Task parameters of each demonstration (colour by value for one task dimension, legend
        otherwise); None: the demos are only numbered.
    times : sequence of array_like, each shape (n_steps_o,), optional
        Time stamps; default each demo spans one second.
    dof_names : sequence of str, optional
        Axis labels, one per DOF.
    path : 'auto', None or sequence of 2-3 int
        DOFs of the path panel; ``'auto'`` draws one for 2 or 3 DOFs (3-D for 3).
    time_panels : bool
        Draw one time plot per DOF (``False``: the path panel only).
    title : str, optional
    units : str, optional
        Unit text appended to every DOF label as ``name (units)``, e.g. ``'m'`` (with
        ``kinds``: to the linear columns; rotations are in rad).
    kinds : {'pose', 'quaternion'} or sequence of {'linear', 'quaternion'}, optional
        Declared layout of pose rows (``n_dofs`` is then the number of columns, ``dof_names``
        name the columns and ``path`` indexes the drawn panels); default plain DOFs.
    reference : array_like, shape (n_columns,), optional
        With ``kinds``: the pose whose quaternions the rotations are relative to; default the
        mean start (the normalized mean of the sign-aligned first samples, as
        ``PoseDMP.start_``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    X = _as_demo_list(demos)
    view = None
    if kinds is not None:
        view = _PoseView.of(kinds, X, reference, dof_names, units)
        X = [view.convert(x) for x in X]
    elif reference is not None:
        raise ValueError("reference applies to poses only (give kinds)")
    T = None if task_params is None else _as_task_rows(task_params, len(X))
    if times is None:
        ts = [np.linspace(0.0, 1.0, x.shape[0]) for x in X]
    else:
        ts = _as_demo_list(times, "times")
        if len(ts) != len(X) or any(t.shape[0] != x.shape[0] for t, x in zip(ts, X, strict=True)):
            raise ValueError("times must have one array per demo, as long as the demo")
        ts = [t[:, 0] for t in ts]
    colors, norm = _task_colors(np.zeros((len(X), 0)) if T is None else T)
    labels = [f"demo {o + 1}" + ("" if T is None else f": {_task_label(T[o])}")
              for o in range(len(X))]
    series = [_Series(t, x, c, lab, lw=2.0)
              for t, x, c, lab in zip(ts, X, colors, labels, strict=True)]
    if view is not None:
        fig, axes = view.figure(series, path, title or f"{len(X)} pose demonstrations",
                                time_panels=time_panels)
        _finish_legend(fig, axes, norm, len(series))
        return fig
    fig, axes = _trajectory_figure(series, dof_names, path,
                                   title or f"{len(X)} demonstrations, {X[0].shape[1]} DOFs",
                                   time_panels=time_panels, units=units)
    _finish_legend(fig, axes, norm, len(series))
    return fig


def _fitted(model: Any) -> None:
    for attr in ("positions_", "times_", "task_params_", "starts_", "goals_"):
        if not hasattr(model, attr):
            raise ValueError(f"model must be a fitted tpdmp estimator (missing {attr!r})")


def plot_reproductions(
    model: Any, dof_names: Sequence[str] | None = None, path: Any = "auto",
    time_panels: bool = True, title: str | None = None, units: str | None = None,
) -> Figure:
    """Each demonstration (black, dashed) and the model's reproduction at its task parameters.

    The reproduction of demo ``o`` is ``generate(task_params_[o], start=starts_[o],
    goal=goals_[o])`` (the learned goal for models that learn goals), the same rollout as
    :meth:`tpdmp.BaseTaskDMP.reproduction_errors`, whose per-demo maximum over the DOFs is in
    the legend (with ``units``, else marked as in the DOFs' units). The demonstrations (black,
    dashed) are drawn on top of the reproductions (coloured by task value), so that a
    reproduction that matches its demo does not hide it.

    Parameters
    ----------
    model : fitted estimator
        Any tpdmp estimator (TPDMP, the baselines) or a
        :class:`tpdmp.estimators.pose.PoseDMP`: then the demos are
        :meth:`~tpdmp.estimators.pose.PoseDMP.demonstrations`, the reproductions start at the
        demo's start with the goal :meth:`~tpdmp.estimators.pose.PoseDMP.generate` gives (the
        rollouts of its ``reproduction_errors``, whose linear maximum and rotation angle are
        in the legend) and the quaternions are drawn as rotation vectors (:data:`POSE_VIEW`).
    dof_names : sequence of str, optional
        One per DOF (for a pose model: per column).
    path : 'auto', None or sequence of 2-3 int
    time_panels : bool
    title : str, optional
    units : str, optional
        Unit text of the DOFs (appended to the labels and to the errors in the legend).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if _is_pose(model):
        return _pose_reproductions(model, dof_names, path, time_panels, title, units)
    _fitted(model)
    T = model.task_params_
    colors, norm = _task_colors(T)
    series = []
    for o in range(model.n_demos_):
        goal = None if getattr(model, "learns_goal_", False) else model.goals_[o]
        t, x = model.generate(T[o], start=model.starts_[o], goal=goal)
        err = float(np.max(np.abs(x - model.positions_[o])))
        series.append(_Series(model.times_, model.positions_[o], "k", None, "--", 1.0,
                              zorder=DEMO_ZORDER))
        # wide and light under the black dashed demo, so that both show where they agree
        series.append(_Series(t, x, colors[o], f"{_task_label(T[o])}: max error {err:.3g}"
                              f"{_error_units(units)}", lw=2.8, alpha=0.6))
    fig, axes = _trajectory_figure(
        series, dof_names, path, title or f"{type(model).__name__}: reproductions (wide, coloured "
        "by T) of the demonstrations (black, dashed, on top)", time_panels=time_panels,
        units=units)
    _finish_legend(fig, axes, norm, len(series), legend=True)  # the legend holds the errors
    return fig


def plot_generated(
    model: Any, task_values: Any, start: Any = None, goal: Any = None, duration: Any = None,
    uncertainty: str | None = None, n_std: float = 2.0, show_demos: bool = True,
    dof_names: Sequence[str] | None = None, path: Any = "auto", time_panels: bool = True,
    title: str | None = None, units: str | None = None,
) -> Figure:
    """Motions generated for a list of task values, optionally with uncertainty bands.

    Parameters
    ----------
    model : fitted estimator
        A tpdmp estimator or a :class:`tpdmp.estimators.pose.PoseDMP`: then each quaternion
        is drawn as its rotation vector relative to the model's ``start_`` (:data:`POSE_VIEW`,
        whatever ``start`` is given) and its band is the tangent band propagated to those
        coordinates (:meth:`~tpdmp.estimators.pose.PoseDMP.trajectory_uncertainty` with
        ``reference``); ``dof_names`` name the columns.
    task_values : array_like, shape (n_values, n_task_dims) or (n_values,) for one task dim
        One motion per row.
    start, goal, duration : optional
        As in :meth:`tpdmp.BaseTaskDMP.generate`.
    uncertainty : {None, 'calibrated', 'independent', 'full'}
        Draw ``mean +- n_std sd`` bands: ``'calibrated'`` the predictive band of
        :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty` (every estimator); ``'independent'`` /
        ``'full'`` the GMR forcing variance propagated through the DMP with that correlation
        between steps (:func:`tpdmp.estimators.uncertainty.forcing_variance_band`; models with a forcing
        variance only, ValueError for the others). The title says what the band is
        (:func:`tpdmp.estimators.uncertainty.band_label`). On the 2-D path they are ellipses at 11
        instants.
    n_std : float
        Band half-width in standard deviations.
    show_demos : bool
        Also draw the demonstrations (black, dashed, on top of the motions).
    dof_names : sequence of str, optional
    path : 'auto', None or sequence of 2-3 int
    time_panels : bool
    title : str, optional
    units : str, optional
        Unit text appended to every DOF label.

    Returns
    -------
    matplotlib.figure.Figure
    """
    pose = _is_pose(model)
    est = model.estimator_ if pose else model
    _fitted(est)
    T = _query_rows(task_values, est.n_task_dims_)
    check_positive(n_std, "n_std")
    band = ""
    if uncertainty is not None:
        from .estimators.uncertainty import CORRELATIONS, band_label

        if uncertainty != "calibrated" and uncertainty not in CORRELATIONS:
            raise ValueError(f"uncertainty must be None, 'calibrated' or a correlation of the GMR "
                             f"band {CORRELATIONS}, got {uncertainty!r}")
        if uncertainty == "calibrated":  # the label says the level and the half-width
            band = f"; bands: {band_label(est, 'calibrated', n_std)}"
        else:
            band = f"; bands: +-{n_std:g} sd ({uncertainty} steps), {band_label(est, 'gmr')}"
    colors, norm = _task_colors(T)
    if pose:
        return _pose_generated(model, T, colors, norm, band, start, goal, duration, uncertainty,
                               n_std, show_demos, dof_names, path, time_panels, title, units)
    series = []
    if show_demos:
        series += [_Series(model.times_, x, "k", "demos" if o == 0 else None, "--", 1.0,
                           zorder=DEMO_ZORDER) for o, x in enumerate(model.positions_)]
    for i, Ti in enumerate(T):
        sd = None
        if uncertainty is None:
            t, x = model.generate(Ti, start=start, goal=goal, duration=duration)
        else:
            from .estimators.uncertainty import trajectory_uncertainty

            if uncertainty == "calibrated":
                t, x, sd = trajectory_uncertainty(model, Ti, start, goal, duration)
            else:
                t, x, sd = trajectory_uncertainty(model, Ti, start, goal, duration,
                                                  correlation=uncertainty, kind="gmr")
        series.append(_Series(t, x, colors[i], _task_label(Ti), sd=sd))
    fig, axes = _trajectory_figure(
        series, dof_names, path, n_std=n_std, time_panels=time_panels, units=units,
        title=title or f"{type(model).__name__}: {T.shape[0]} generated motions{band}")
    _finish_legend(fig, axes, norm, len(series), legend=show_demos)  # names the dashed demos
    return fig


#: what the orientation panels of a pose figure show: the rotation vector ``2 log(q q_s*)``
#: (:func:`tpdmp.estimators.pose.rotation_vector`) of each orientation relative to one start
#: orientation ``q_s`` for every curve (the mean demonstrated start), so that the curves start
#: together and their ends show how the goal orientation changes with T
POSE_VIEW = ("orientation: rotation vector from the mean demonstrated start orientation "
             "(rad, fixed x, y, z axes)")


def _is_pose(model: Any) -> bool:
    from .estimators.pose import PoseDMP

    return isinstance(model, PoseDMP)


class _PoseView(NamedTuple):
    """How a pose figure draws the columns: linear ones as they are, each quaternion as 3
    rotation-vector components relative to the quaternions of ``ref``."""

    kinds: tuple[str, ...]
    ref: np.ndarray
    labels: list[str]
    linear: list[int]  # panels of the linear columns

    @classmethod
    def of(cls, kinds: Any, demos: Sequence[np.ndarray] | None, reference: Any,
           names: Sequence[str] | None, units: str | None) -> _PoseView:
        """The view of the layout ``kinds`` (validated); ``reference`` (n_columns,) or, if
        None, the mean start of ``demos``."""
        from .estimators.pose import KINDS, LAYOUTS, column_names

        default = column_names(kinds)  # validates kinds
        ks = LAYOUTS[kinds] if isinstance(kinds, str) else tuple(kinds)
        n_cols = len(default)
        if demos is not None and demos[0].shape[1] != n_cols:
            raise ValueError(f"demos must have {n_cols} columns for kinds {ks}, got "
                             f"{demos[0].shape[1]}")
        names = default if names is None else [str(n) for n in names]
        if len(names) != n_cols:
            raise ValueError(f"dof_names must have {n_cols} entries (one per column), got "
                             f"{len(names)}")
        if units is not None and (not isinstance(units, str) or not units.strip()):
            raise ValueError(f"units must be a non-empty string or None, got {units!r}")
        quats = [c for c, k in zip(np.cumsum([0] + [KINDS[k][0] for k in ks]), ks,
                                   strict=False) if k == "quaternion"]
        if reference is None:
            assert demos is not None
            ref = np.mean([d[0] for d in demos], axis=0)
            for c in quats:  # sign-aligned with the first demo's start, normalized
                Q = np.array([d[0, c:c + 4] for d in demos])
                Q *= np.where(Q @ Q[0] < 0.0, -1.0, 1.0)[:, None]
                m = Q.mean(axis=0)
                ref[c:c + 4] = m / np.linalg.norm(m)
        else:
            ref = np.array(as_finite_array(reference, "reference", ndim=1), dtype=float)
            if ref.shape != (n_cols,):
                raise ValueError(f"reference must have shape ({n_cols},), got {ref.shape}")
        labels: list[str] = []
        linear: list[int] = []
        c = 0
        for k in ks:
            if k == "linear":
                linear.append(len(labels))
                labels.append(names[c] + ("" if units is None else f" ({units})"))
            else:
                who = "" if len(quats) == 1 else f"{','.join(names[c:c + 4])}: "
                labels += [f"{who}rotation {a} (rad)" for a in "xyz"]
            c += KINDS[k][0]
        return cls(ks, ref, labels, linear)

    def convert(self, P: np.ndarray) -> np.ndarray:
        """Pose rows (n, n_columns) as the drawn panels (n, n_dofs)."""
        from .estimators.pose import rotation_vector

        out, c = [], 0
        for k in self.kinds:
            if k == "linear":
                out.append(P[:, c:c + 1])
                c += 1
            else:
                out.append(rotation_vector(P[:, c:c + 4], self.ref[c:c + 4]))
                c += 4
        return np.hstack(out)

    def figure(self, series: Sequence[_Series], path: Any, title: str, n_std: float = 2.0,
               time_panels: bool = True) -> tuple[Figure, list[Any]]:
        """The panels of ``series`` (converted); ``path='auto'``: the linear columns' path
        when there are 2-3, else indices of the drawn panels."""
        if isinstance(path, str) and path == "auto":
            path = self.linear if 2 <= len(self.linear) <= MAX_PATH_DOFS else None
        # three columns: a row per quaternion's rotation (and x, y, z of a pose in the first)
        return _trajectory_figure(series, self.labels, path, f"{title}; {POSE_VIEW}",
                                  n_std=n_std, time_panels=time_panels, ncols=3)


def _pose_reproductions(model: Any, dof_names: Sequence[str] | None, path: Any,
                        time_panels: bool, title: str | None, units: str | None) -> Figure:
    """:func:`plot_reproductions` of a PoseDMP."""
    est = model.estimator_
    T = est.task_params_
    view = _PoseView.of(model.kinds_, None, model.start_, dof_names, units)
    times, demos = model.demonstrations()
    errs = model.reproduction_errors()
    lin = [i for i, k in enumerate(model.kinds_) if k == "linear"]
    quat = [i for i, k in enumerate(model.kinds_) if k == "quaternion"]
    colors, norm = _task_colors(T)
    series = []
    for o, D in enumerate(demos):
        t, P = model.generate(T[o], start=D[0])
        err = [f"{errs[o, lin].max():.3g}{_error_units(units)}"] if lin else []
        err += [f"{1e3 * errs[o, quat].max():.3g} mrad"] if quat else []
        series.append(_Series(times, view.convert(D), "k", None, "--", 1.0, zorder=DEMO_ZORDER))
        series.append(_Series(t, view.convert(P), colors[o],
                              f"{_task_label(T[o])}: max error {', '.join(err)}", lw=2.8,
                              alpha=0.6))
    fig, axes = view.figure(series, path, title or f"PoseDMP of {type(est).__name__}: "
                            "reproductions (wide, coloured by T) of the demonstrations (black, "
                            "dashed, on top)", time_panels=time_panels)
    _finish_legend(fig, axes, norm, len(series), legend=True)
    return fig


def _pose_generated(model: Any, T: np.ndarray, colors: list[Any], norm: Any, band: str,
                    start: Any, goal: Any, duration: Any, uncertainty: str | None,
                    n_std: float, show_demos: bool, dof_names: Sequence[str] | None, path: Any,
                    time_panels: bool, title: str | None, units: str | None) -> Figure:
    """:func:`plot_generated` of a PoseDMP."""
    view = _PoseView.of(model.kinds_, None, model.start_, dof_names, units)
    series = []
    if show_demos:
        times, demos = model.demonstrations()
        series += [_Series(times, view.convert(D), "k", "demos" if o == 0 else None, "--", 1.0,
                           zorder=DEMO_ZORDER) for o, D in enumerate(demos)]
    for i, Ti in enumerate(T):
        sd = None
        if uncertainty is None:
            t, P = model.generate(Ti, start=start, goal=goal, duration=duration)
        else:
            kind = "calibrated" if uncertainty == "calibrated" else "gmr"
            t, P, sd = model.trajectory_uncertainty(
                Ti, start, goal, duration, kind=kind,
                correlation=None if kind == "calibrated" else uncertainty,
                reference=model.start_)
        series.append(_Series(t, view.convert(P), colors[i], _task_label(Ti), sd=sd))
    fig, axes = view.figure(series, path, title or f"PoseDMP of "
                            f"{type(model.estimator_).__name__}: {T.shape[0]} generated "
                            f"motions{band}", n_std=n_std, time_panels=time_panels)
    _finish_legend(fig, axes, norm, len(series), legend=show_demos)
    return fig


def plot_task_surface(
    model: Any, dof: int = 0, phases: Sequence[float] = (0.9, 0.6, 0.3), task_dims: Sequence[int] = (0, 1),
    task_fixed: Any = None, n_grid: int = 40, extent: float = 1.5, title: str | None = None,
) -> Figure:
    """Regression surface ``F(T_a, T_b)`` of one DOF over two task dimensions, at fixed phases.

    For 2-D task parameters (e.g. a planar target) this shows how the forcing term generalizes
    over the task plane; the demonstrated task values are marked, the dashed box is their
    bounding box (inside: interpolation, outside: extrapolation).

    Parameters
    ----------
    model : fitted DMP-based estimator with ``predict_forcing`` and at least 2 task dims
    dof : int
    phases : sequence of float
        Phase values ``s`` in (0, 1], one panel each.
    task_dims : pair of int
        The two task dimensions on the axes.
    task_fixed : array_like, shape (n_task_dims,), optional
        Values of the other task dimensions; default the mean demonstrated ones.
    n_grid : int
        Grid points per axis.
    extent : float
        The grid spans ``extent`` times the demonstrated range of each axis (centred).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    _fitted(model)
    if not hasattr(model, "predict_forcing"):
        raise ValueError(f"{type(model).__name__} has no forcing term (predict_forcing)")
    D_T = model.n_task_dims_
    a, b = (int(i) for i in task_dims)
    if D_T < 2 or a == b or not (0 <= a < D_T and 0 <= b < D_T):
        raise ValueError(f"task_dims must be two distinct dims in [0, {D_T}), got {task_dims!r}")
    if not 0 <= dof < model.n_dofs_:
        raise ValueError(f"dof must be in [0, {model.n_dofs_}), got {dof}")
    ph = as_finite_array(phases, "phases", ndim=1)
    if ph.size == 0 or np.any(ph <= 0) or np.any(ph > 1):
        raise ValueError("phases must be values in (0, 1]")
    n = check_int(n_grid, "n_grid", minimum=2)
    check_positive(extent, "extent")
    Td = model.task_params_
    base = Td.mean(axis=0) if task_fixed is None else check_vector(task_fixed, D_T, "task_fixed")
    axes_vals = []
    for i in (a, b):
        lo, hi = Td[:, i].min(), Td[:, i].max()
        c, half = 0.5 * (lo + hi), 0.5 * extent * (hi - lo)
        axes_vals.append(np.linspace(c - half, c + half, n))
    A, Bm = np.meshgrid(*axes_vals)
    Q = np.broadcast_to(base, (A.size, D_T)).copy()
    Q[:, a], Q[:, b] = A.ravel(), Bm.ravel()
    Z = np.empty((ph.size,) + A.shape)
    with np.errstate(divide="ignore"):
        for p, s in enumerate(ph):
            Z[p] = np.asarray(model.predict_forcing(np.full(A.size, s), Q))[:, dof].reshape(A.shape)
    _mpl()
    from matplotlib.colors import Normalize
    from matplotlib.patches import Rectangle

    fig, axes = _figure(ph.size, ncols=3, panel=(4.2, 3.6))
    norm = Normalize(float(Z.min()), float(Z.max()))
    for ax, s, z in zip(axes, ph, Z, strict=True):
        mesh = ax.pcolormesh(A, Bm, z, norm=norm, cmap="coolwarm", shading="auto")
        ax.contour(A, Bm, z, levels=10, colors="k", linewidths=0.5, alpha=0.6)
        ax.plot(Td[:, a], Td[:, b], "k^", ms=6, label="demonstrations")
        lo, hi = Td[:, [a, b]].min(axis=0), Td[:, [a, b]].max(axis=0)
        ax.add_patch(Rectangle(tuple(lo), *(hi - lo), fill=False, ls="--", lw=1))
        ax.set_xlabel(f"task parameter T{a}")
        ax.set_ylabel(f"task parameter T{b}")
        ax.set_title(f"phase s = {s:.2f}", fontsize=10)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.colorbar(mesh, ax=axes, label=f"forcing term F (DOF {dof})", shrink=0.9)
    fig.suptitle(title or f"{type(model).__name__}: F over the task plane, DOF {dof}; dashed: "
                 "demonstrated range (outside: extrapolation)")
    return fig


# ------------------------------------------------------------------------------------------------
# Mixture, regression surfaces and the obstacle experiment
# ------------------------------------------------------------------------------------------------
#: share of a 2-D Gaussian's mass inside its n-sigma ellipse: 1 - exp(-n^2 / 2)
def plot_coverage(
    levels: Any, observed: Mapping[str, Mapping[str, Any]],
    styles: Mapping[str, Mapping[str, Any]] | None = None, title: str | None = None,
) -> Figure:
    """Observed against nominal coverage of a predictive band (a reliability diagram).

    One panel per entry of ``observed`` (e.g. a half of a benchmark), with the diagonal
    (observed = nominal: a calibrated band) and one curve per group (e.g. inside / outside the
    demonstrated range). A curve below the diagonal is a band that is too narrow. Not in the
    paper; the values come from :func:`tpdmp.estimators.uncertainty.observed_coverage`.

    Parameters
    ----------
    levels : array_like, shape (n_levels,)
        Nominal levels in (0, 1), increasing.
    observed : mapping of str to mapping of str to array_like
        ``{panel title: {group label: values}}``; ``values`` of shape (n_levels,) draws one line;
        of shape (n_members, n_levels) (e.g. one row per family) the median over the members as
        the line and the range between their quartiles shaded.
    styles : mapping of str to mapping, optional
        Matplotlib line keywords per group label (``color``, ``ls``, ``marker``, ...).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    p = as_finite_array(levels, "levels", ndim=1)
    if p.size == 0 or np.any((p <= 0) | (p >= 1)) or np.any(np.diff(p) <= 0):
        raise ValueError("levels must be increasing values in (0, 1)")
    if not isinstance(observed, Mapping) or not observed:
        raise ValueError("observed must be a non-empty mapping of panel titles to groups")
    data: dict[str, dict[str, np.ndarray]] = {}
    for panel, groups in observed.items():
        if not isinstance(groups, Mapping) or not groups:
            raise ValueError(f"observed[{panel!r}] must be a non-empty mapping of groups")
        data[panel] = {}
        for label, values in groups.items():
            v = as_finite_array(values, f"observed[{panel!r}][{label!r}]", ndim=(1, 2))
            if v.shape[-1] != p.size or v.size == 0 or np.any((v < 0) | (v > 1)):
                raise ValueError(f"observed[{panel!r}][{label!r}] must hold fractions in "
                                 f"[0, 1], {p.size} per row (one per level), got shape {v.shape}")
            data[panel][label] = v
    styles = dict(styles or {})
    fig, axes = _figure(len(data), ncols=len(data), panel=(4.4, 4.2))
    _mpl()
    import matplotlib

    colors = matplotlib.colormaps["tab10"]
    lo = max(0.0, 100.0 * float(p[0]) - 10.0)
    for ax, (panel, groups) in zip(axes, data.items(), strict=True):
        ax.plot([0, 100], [0, 100], color="k", lw=1.0, ls=":",
                label="calibrated (observed = nominal)")
        for i, (label, v) in enumerate(groups.items()):
            kw = {"color": colors(i % 10), "marker": "o", "ms": 4, "lw": 1.6,
                  **dict(styles.get(label, {}))}
            line = v if v.ndim == 1 else np.median(v, axis=0)
            (drawn,) = ax.plot(100 * p, 100 * line, label=label, **kw)
            if v.ndim == 2 and v.shape[0] > 1:
                q1, q3 = np.percentile(v, [25, 75], axis=0)
                ax.fill_between(100 * p, 100 * q1, 100 * q3, color=drawn.get_color(),
                                alpha=0.15, lw=0)
        ax.set_xlim(lo, 100)
        ax.set_ylim(0, 100)
        ax.set_xlabel("nominal coverage (%)")
        ax.set_ylabel("observed coverage (%)")
        ax.set_title(panel, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title or "Observed against nominal coverage of the band")
    return fig


def _ellipse_mass(n_std: float) -> float:
    return 1.0 - math.exp(-0.5 * n_std * n_std)


def _ellipse(ax: Any, mean: Any, cov: Any, color: Any, n_std: float = 2.0,
             alpha: float = 0.25, zorder: float = 1.0) -> None:
    """An ``n_std``-sigma ellipse of a 2-D Gaussian: a light fill and an outline."""
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    vals = np.clip(vals, 0.0, None)
    angle = float(np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1])))
    w, h = 2 * n_std * np.sqrt(vals[-1]), 2 * n_std * np.sqrt(vals[0])
    ax.add_patch(Ellipse(tuple(mean), w, h, angle=angle, facecolor=color, edgecolor="none",
                         alpha=alpha, zorder=zorder))
    ax.add_patch(Ellipse(tuple(mean), w, h, angle=angle, facecolor="none", edgecolor=color,
                         lw=0.9, alpha=0.7, zorder=zorder))


def plot_mixture(
    model: Any, dof: int = 1, task_dim: int = 0, n_std: float = 2.0, title: str | None = None,
) -> Figure:
    r"""Per-demo GMMs and the transformed (post-DAEM) GMMs of one DOF (paper Figs. 6b, 6c).

    Three panels: the initial per-demo GMMs over ``(s, F)`` with the data they were fitted to;
    the transformed components over ``(s, F)``; the transformed components over ``(T, F)`` (the
    initial ones there are needles of variance ``eps`` at ``T_o``; the data are vertical marks).
    The data are drawn in the mixture's own coordinates: the forcing targets over ``T`` for the
    paper's model (``tpdmp.PAPER_MODEL``), the residual of the linear prior divided by the forcing
    scale over the standardized ``z(T)`` for the library's default (method page §11.1). Each
    component is drawn as its ``n_std``-sigma ellipse (the marginal over the two plotted dims; at
    2 sigma it holds 86 % of the component's mass), lightly filled and under the data curves,
    which are drawn on top in a darker line.

    Parameters
    ----------
    model : TPDMP
        A fitted model exposing ``initial_mixture_`` and ``mixture_`` with ``means`` (B, M, K, D)
        and ``covariances`` (B, M, K, D, D), dims ordered ``(s, T..., F)``, plus ``s_``,
        ``forcing_targets_`` (M, n, B) and ``task_params_`` (M, D_T).
    dof : int
        DOF index (1 = y in the obstacle task).
    task_dim : int
        Which task dimension to show in the ``(T, F)`` panel.
    n_std : float
        Ellipse radius in standard deviations.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    for attr in ("initial_mixture_", "mixture_", "s_", "forcing_targets_", "task_params_"):
        if not hasattr(model, attr):
            raise ValueError(f"model must be a fitted TPDMP (missing {attr!r})")
    init, mix = model.initial_mixture_, model.mixture_
    B, M, K, D = mix.means.shape
    if not 0 <= dof < B:
        raise ValueError(f"dof must be in [0, {B}), got {dof}")
    n_task = model.task_params_.shape[1]
    if not 0 <= task_dim < n_task:
        raise ValueError(f"task_dim must be in [0, {n_task}), got {task_dim}")
    check_positive(n_std, "n_std")
    _mpl()
    from matplotlib.patches import Patch

    fi, ti = D - 1, 1 + task_dim
    s = model.s_
    F, Tp, f_label, t_label = _mixture_data(model, dof, task_dim)
    fig, axes = _figure(3, ncols=3, panel=(5.0, 4.4))
    panels = ((init, 0, "initial per-demo GMMs over (s, F) (Fig. 6b)"),
              (mix, 0, "transformed GMMs over (s, F) (Fig. 6c)"),
              (mix, ti, "transformed GMMs over (T, F)"))
    ell = f"{n_std:g}-sigma ellipse of a component ({100 * _ellipse_mass(n_std):.0f} % of its mass)"
    for ax, (mx, xi, name) in zip(axes, panels, strict=True):
        idx = np.array([xi, fi])
        for o in range(M):
            c = DEMO_COLORS[o % len(DEMO_COLORS)]
            label = f"demo {o + 1} (T = {model.task_params_[o, task_dim]:.4g})"
            for m in range(K):
                _ellipse(ax, mx.means[dof, o, m, idx],
                         mx.covariances[dof, o, m][np.ix_(idx, idx)], c, n_std, alpha=0.08)
            if xi == 0:
                ax.plot(s, F[o], color="k", lw=2.6, alpha=0.8, zorder=3)
                ax.plot(s, F[o], color=c, lw=1.4, zorder=4, label=f"data, {label}")
            else:
                ax.plot(np.full_like(F[o], Tp[o]), F[o], "|", color=c, ms=5, zorder=4,
                        label=f"data at T_o, {label}")
        ax.autoscale_view()
        ax.set_xlabel("phase s" if xi == 0 else t_label)
        ax.set_ylabel(f_label)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Patch(facecolor="0.8", edgecolor="0.3", label=ell))
        ax.legend(handles=handles, fontsize=7, loc="best")
    if xi_range := float(np.ptp(Tp)):
        lo, hi = float(Tp.min()), float(Tp.max())
        axes[2].set_xlim(lo - 1.5 * xi_range, hi + 1.5 * xi_range)
    fig.suptitle(title or f"Mixture of GMMs, DOF {dof}: {n_std:g}-sigma ellipses of the "
                 "components under the data they model")
    return fig


def _mixture_data(model: Any, dof: int, task_dim: int) -> tuple[np.ndarray, np.ndarray, str, str]:
    """The data the mixture models, in its own coordinates, and the axis labels.

    The paper's model (options ``prior='none'``, ``standardize=False``) fits the forcing targets over the
    task parameters. The library's default fits the residual of the linear prior, divided by the
    forcing scale, over the standardized task parameters (method page §11.1); the mixture's means
    and covariances are in those units, so the data are drawn in them too.

    Returns
    -------
    F : ndarray, shape (n_demos, n_steps)
    T : ndarray, shape (n_demos,)
    f_label, t_label : str
    """
    F = model.forcing_targets_[:, :, dof]
    T = model.task_params_
    center = getattr(model, "task_center_", np.zeros(T.shape[1]))
    scale = getattr(model, "task_scale_", np.ones(T.shape[1]))
    Z = (T - center) / scale
    name = "T" if T.shape[1] == 1 else f"T{task_dim}"
    standardized = bool(np.any(center != 0) or np.any(scale != 1))
    t_label = f"standardized task parameter z({name})" if standardized else f"task parameter {name}"
    table = getattr(model, "forcing_table_", None)
    f_label = f"forcing target F_tar (DOF {dof})"
    if table is not None:
        coef = table[:, : 1 + T.shape[1], dof]  # (n_steps, 1 + D_T): the linear prior
        if np.any(coef != 0):
            F = F - np.hstack([np.ones((Z.shape[0], 1)), Z]) @ coef.T
            f_label = f"residual of the linear prior (DOF {dof})"
    f_scale = float(np.asarray(getattr(model, "forcing_scale_", np.ones(dof + 1)))[dof])
    if f_scale != 1.0:
        F = F / f_scale
        f_label += ", / forcing scale"
    return F, Z[:, task_dim], f_label, t_label


def _forcing_outline(model: Any, dof: int, task_dim: int, mean: np.ndarray, cov: np.ndarray,
                     xi: int, n_std: float, n_pts: int = 96) -> np.ndarray:
    """The ``n_std``-sigma ellipse of one mixture component, mapped exactly to the forcing term.

    The mixture of DOF ``dof`` models ``r`` over ``(s, z, [g], r)``; the forcing term is
    ``F = sigma_F r + O(s, z)`` with ``O`` the linear prior plus the demo correction
    (``TPDMP.forcing_.outer``; zero for the paper's model) and ``T = c + scale z``. The ellipse of
    the component's marginal over ``(s, r)`` (``xi = 0``, at the component's mean ``z``) or over
    ``(z_task_dim, r)`` (``xi = 1``, at its mean ``s`` and the other ``z``) is drawn point by point
    through that map (``O`` held at its end values outside ``[s_min, 1]``), so for the paper's
    model it is the ellipse itself and otherwise its exact image, a band along the prior.

    Returns
    -------
    ndarray, shape (n_pts, 2)
        Outline points ``(s, F)`` or ``(T, F)``.
    """
    D_T = model.n_task_dims_
    center = np.asarray(getattr(model, "task_center_", np.zeros(D_T)), dtype=float)
    tscale = np.asarray(getattr(model, "task_scale_", np.ones(D_T)), dtype=float)
    f_scale = float(np.asarray(getattr(model, "forcing_scale_", np.ones(dof + 1)))[dof])
    idx = [0 if xi == 0 else 1 + task_dim, mean.size - 1]
    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float)[np.ix_(idx, idx)])
    theta = np.linspace(0.0, 2 * np.pi, n_pts)
    circle = np.stack([np.cos(theta), np.sin(theta)])
    pts = mean[idx][:, None] + n_std * (vecs * np.sqrt(np.clip(vals, 0.0, None))) @ circle
    s_q = np.full(n_pts, float(mean[0])) if xi else pts[0]
    Z = np.broadcast_to(np.asarray(mean[1 : 1 + D_T], dtype=float), (n_pts, D_T)).copy()
    if xi:
        Z[:, task_dim] = pts[0]
    forcing = getattr(model, "forcing_", None)  # the default TPDMP's ForcingTerm
    offset = (0.0 if forcing is None
              else forcing.outer(np.clip(s_q, float(np.min(model.s_)), 1.0), Z)[:, dof])
    x = pts[0] if xi == 0 else center[task_dim] + tscale[task_dim] * pts[0]
    return np.column_stack([x, f_scale * pts[1] + offset])


def _mixture_models_residual(model: Any, dof: int) -> bool:
    """Whether the mixture of DOF ``dof`` models the residual of a prior (the library default)
    rather than the forcing term itself (the paper's model)."""
    table = getattr(model, "forcing_table_", None)
    return table is not None and bool(np.any(table[..., dof] != 0))


def _forcing_mixture_row(axes: Sequence[Any], name: str, model: Any, dof: int, task_dim: int,
                         n_std: float, f_label: str, unit: str) -> None:
    """One row of :func:`plot_forcing_mixture`: panels (a)-(d) of one model."""
    from matplotlib.patches import Patch, Polygon

    init, mix = model.initial_mixture_, model.mixture_
    _, M, K, _ = mix.means.shape
    Td = np.asarray(model.task_params_, dtype=float)
    s = np.asarray(model.s_, dtype=float)
    F = model.forcing_targets_[:, :, dof]
    tname = "T" if Td.shape[1] == 1 else f"T{task_dim}"
    residual = _mixture_models_residual(model, dof)
    ell = f"{n_std:g}-sigma ellipse of a component ({100 * _ellipse_mass(n_std):.0f} % of its mass)"
    if residual:
        ell += ",\nmapped through F = sigma_F r + prior + demo correction"
    panels = ((init, 0, "(a) per-demo GMMs over (s, F) (Fig. 6b)"),
              (mix, 0, "(b) transformed GMMs over (s, F) (Fig. 6c)"),
              (mix, 1, f"(c) transformed GMMs over ({tname}, F)"))
    for ax, (mx, xi, head) in zip(axes, panels, strict=False):
        for o in range(M):
            c = DEMO_COLORS[o % len(DEMO_COLORS)]
            label = f"demo {o + 1} ({tname} = {Td[o, task_dim]:.4g}{unit})"
            for k in range(K):
                xy = _forcing_outline(model, dof, task_dim, mx.means[dof, o, k],
                                      mx.covariances[dof, o, k], xi, n_std)
                ax.add_patch(Polygon(xy, closed=True, facecolor=c, edgecolor="none",
                                     alpha=0.08, zorder=1))
                ax.add_patch(Polygon(xy, closed=True, facecolor="none", edgecolor=c, lw=0.9,
                                     alpha=0.7, zorder=1))
            if xi == 0:
                ax.plot(s, F[o], color="k", lw=2.6, alpha=0.8, zorder=3)
                ax.plot(s, F[o], color=c, lw=1.4, zorder=4, label=f"F_tar of {label}")
            else:
                ax.plot(np.full_like(F[o], Td[o, task_dim]), F[o], "|", color=c, ms=5,
                        zorder=4, label=f"F_tar at {tname}_o, {label}")
        ax.autoscale_view()
        if xi == 0:
            ax.set_xlim(-0.05, 1.05)  # the phase range; outlines of wide components leave it
        ax.set_xlabel("phase s" if xi == 0 else f"task parameter {tname}"
                      + (f" ({unit.strip()})" if unit else ""))
        ax.set_ylabel(f_label)
        ax.set_title(f"{name}\n{head}", fontsize=9)
        ax.grid(alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Patch(facecolor="0.8", edgecolor="0.3", label=ell))
        ax.legend(handles=handles, fontsize=6.5, loc="upper right")
    if span := float(np.ptp(Td[:, task_dim])):
        lo, hi = float(Td[:, task_dim].min()), float(Td[:, task_dim].max())
        axes[2].set_xlim(lo - 1.5 * span, hi + 1.5 * span)
    if residual:
        Fr, _, _, _ = _mixture_data(model, dof, task_dim)
        scale = float(np.asarray(model.forcing_scale_)[dof])
        rmax = scale * float(np.max(np.abs(Fr)))
        axes[2].text(0.02, 0.5, f"the mixture models the residual r of the linear prior:\n"
                     f"|sigma_F r| <= {rmax:.2g}{unit} here, so its components lie\n"
                     "on the curves (a, b) and on the prior's trend in T (c)",
                     transform=axes[2].transAxes, fontsize=7, va="center",
                     bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1.5})
    ax = axes[3]
    beyond = Td[int(np.argmax(Td[:, task_dim]))].copy()
    beyond[task_dim] += 0.5 * (float(np.ptp(Td[:, task_dim])) or 1.0)
    rows = [(Td[o], DEMO_COLORS[o % len(DEMO_COLORS)], f"demo {o + 1}") for o in range(M)]
    rows.append((beyond, "0.45", "beyond the demos"))
    with np.errstate(divide="ignore"):  # log of zero component weights is harmless (-inf)
        for o, (Tq, c, who) in enumerate(rows):
            mean, var = model.predict_forcing(s, Tq, return_cov=True)
            m_b, sd_b = mean[:, dof], np.sqrt(var[:, dof])
            ax.fill_between(s, m_b - n_std * sd_b, m_b + n_std * sd_b, color=c, alpha=0.2, lw=0)
            ax.plot(s, m_b, color=c, lw=1.6, ls="-" if o < M else "--",
                    label=f"E[F | s, {tname} = {Tq[task_dim]:.4g}{unit}] ({who})")
            if o < M:
                ax.plot(s, F[o], color="k", ls=":", lw=1.4, zorder=DEMO_ZORDER,
                        label="F_tar of the demos" if o == 0 else None)
    ax.set_xlim(-0.05, 1.05)
    ax.set_xlabel("phase s")
    ax.set_ylabel(f_label)
    ax.set_title(f"{name}\n(d) the mixture conditioned on {tname} (GMR mean +- {n_std:g} sd)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="upper right")


def plot_forcing_mixture(
    models: Any, dof: int = 1, task_dim: int = 0, n_std: float = 2.0, title: str | None = None,
    dof_name: str | None = None, units: str | None = None,
) -> Figure:
    r"""The mixture of GMMs of one DOF over the forcing targets, in ``(s, F)`` and ``(T, F)``.

    What the paper's Fig. 6b-6c shows, in the forcing term's own units (``F`` has the units of
    the DOF: the transformation system adds ``s k F`` to ``k (g - x)``), one row per model:

    (a) the per-demo GMMs (before DAEM) over ``(s, F)`` with each demo's forcing targets
        ``F_tar`` (Fig. 6b);
    (b) the transformed (post-DAEM) components over ``(s, F)`` (Fig. 6c);
    (c) the transformed components over ``(T, F)``, the data as marks at each demo's ``T``;
    (d) the mixture conditioned on each demonstrated ``T`` (the GMR forcing term
        ``E[F | s, T]`` with ``+- n_std`` of its standard deviation) over the forcing targets,
        and conditioned on one ``T`` beyond the demonstrations (extrapolation, grey, dashed).

    Each component's ``n_std``-sigma ellipse (of its marginal over the two plotted dims) is
    mapped point by point from the mixture's coordinates (standardized ``z(T)``, the residual
    ``r`` of the prior divided by the forcing scale) through ``F = sigma_F r + P(s, T) + C(s, T)``
    (:func:`_forcing_outline`): for the paper's model (:data:`tpdmp.PAPER_MODEL`), where this
    map is the identity, it is the ellipse; for the library's default, whose mixture models only
    the residual of its linear prior, a band along the prior, and a note gives the residual's
    size (with two demonstrations the prior interpolates them exactly: the residual is zero and
    the components lie on the curves). Draw the paper's model beside the default to see a
    mixture that carries the forcing term (what ``tpdmp bench obstacle`` does).

    Parameters
    ----------
    models : TPDMP or mapping of str -> TPDMP
        Fitted models exposing ``initial_mixture_``, ``mixture_`` (means (B, M, K, D),
        covariances (B, M, K, D, D), dims ``(s, T..., [g], F)``), ``s_`` (n,),
        ``forcing_targets_`` (M, n, B), ``task_params_`` (M, D_T) and ``predict_forcing``;
        one row per model, titled by its key (a single model: by its class name).
    dof : int
        DOF index (1 = y in the obstacle task).
    task_dim : int
        Task dimension of panel (c) and of the extrapolated value in (d); the other task
        dimensions are held at each demo's values.
    n_std : float
        Ellipse and band half-width in standard deviations.
    title : str, optional
    dof_name : str, optional
        Name of the DOF in the axis labels (default ``DOF {dof}``).
    units : str, optional
        Unit of the DOF (and of ``F``), e.g. ``'m'``; also used for the task values.

    Returns
    -------
    matplotlib.figure.Figure
    """
    named = dict(models) if isinstance(models, Mapping) else {type(models).__name__: models}
    if not named:
        raise ValueError("models must not be empty")
    for name, model in named.items():
        for attr in ("initial_mixture_", "mixture_", "s_", "forcing_targets_", "task_params_"):
            if not hasattr(model, attr):
                raise ValueError(f"models[{name!r}] must be a fitted TPDMP (missing {attr!r})")
        B = model.mixture_.means.shape[0]
        if not 0 <= dof < B:
            raise ValueError(f"dof must be in [0, {B}), got {dof}")
        D_T = np.asarray(model.task_params_).shape[1]
        if not 0 <= task_dim < D_T:
            raise ValueError(f"task_dim must be in [0, {D_T}), got {task_dim}")
    check_positive(n_std, "n_std")
    if units is not None and (not isinstance(units, str) or not units.strip()):
        raise ValueError(f"units must be a non-empty string or None, got {units!r}")
    unit = f" {units}" if units else ""
    who = dof_name or f"DOF {dof}"
    f_label = f"forcing term F of {who}" + (f" ({units})" if units else "")
    fig, axes = _figure(4 * len(named), ncols=4, panel=(5.0, 4.0))
    for r, (name, model) in enumerate(named.items()):
        _forcing_mixture_row(axes[4 * r : 4 * r + 4], name, model, dof, task_dim, n_std,
                             f_label, unit)
    fig.suptitle(title or f"Mixture of GMMs of {who} over the forcing targets: "
                 f"{n_std:g}-sigma ellipses of the components under the data they model")
    return fig


def _s_grid(model: Any, n: int) -> np.ndarray:
    s_min = float(np.min(model.s_)) if hasattr(model, "s_") else float(np.exp(-model.alpha_s))
    return np.linspace(s_min, 1.0, n)


def dmp_constants(model: Any) -> str:
    """The DMP constants of an estimator as a short label (``'no DMP'`` for e.g. TP-GMM).

    Parameters
    ----------
    model : estimator

    Returns
    -------
    str
        E.g. ``'alpha_s = 4.605, k = 1000, d = 63.25'``.
    """
    if not hasattr(model, "k") or not hasattr(model, "alpha_s"):
        return "no DMP"
    d = model.d_ if hasattr(model, "d_") else model.d
    return f"alpha_s = {float(model.alpha_s):.4g}, k = {float(model.k):.4g}, d = {float(d):.4g}"


def _constants_note(fig: Figure, models: Mapping[str, Any]) -> None:
    """A footnote grouping the methods by their DMP constants (they differ between methods).

    Broken into lines between the groups (never inside one) to the figure's width, and the
    layout keeps the panels above it, so that it covers no axis label.
    """
    groups: dict[str, list[str]] = {}
    for name, m in models.items():
        groups.setdefault(dmp_constants(m), []).append(name)
    parts = [f"{', '.join(v)}: {k}" for k, v in groups.items()]
    width_in, height_in = fig.get_size_inches()
    per_line = max(40, int(width_in * 72 / (NOTE_FONTSIZE * 0.56)))  # ~0.56 em per character
    lines = ["DMP constants:"]
    for i, part in enumerate(parts):
        piece = part + (";" if i < len(parts) - 1 else "")
        if len(lines[-1]) + 1 + len(piece) > per_line:
            lines.append(piece)
        else:
            lines[-1] += " " + piece
    fig.text(0.01, 0.004, "\n".join(lines), fontsize=NOTE_FONTSIZE, ha="left", va="bottom")
    bottom = (len(lines) * 1.3 * NOTE_FONTSIZE + 6.0) / (72.0 * height_in)
    engine: Any = fig.get_layout_engine()
    if engine is not None:
        engine.set(rect=(0, bottom, 1, 1 - bottom))


#: font size (pt) of the footnotes under the experiment figures
NOTE_FONTSIZE = 7.0


def _extend(Z: np.ndarray, lo: float, hi: float) -> str:
    """Colour-bar ``extend`` for values clipped below ``lo`` / above ``hi``."""
    below, above = bool(np.nanmin(Z) < lo), bool(np.nanmax(Z) > hi)
    return {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
        (below, above), "neither")


def plot_regression_surfaces(
    models: Mapping[str, Any], grid: Any, dof: int = 1, task_values: Any = None,
    n_interp: int | None = None, n_s: int = 120, task_dim: int = 0, task_fixed: Any = None,
    title: str | None = None, f_label: str | None = None,
) -> Figure:
    r"""Learned regression surfaces ``F(s, T)`` of one DOF per method (paper Figs. 6d, 7).

    One panel per DOF-forcing method (models without ``predict_forcing``, e.g. TP-GMM, are
    skipped), ``s`` over ``[s_min, 1]`` on the horizontal axis and task dimension ``task_dim``
    over the grid (padded by 4 % so that lines at its ends stay visible) on the vertical one; the
    other task dimensions are held at ``task_fixed``. A shared colour scale clipped to the 1-99th
    percentiles, with extend arrows where values are clipped. Dashed lines mark the
    demonstrated values, the dotted line the end of the interpolation range. Each title names the
    method's DMP constants (they differ between methods).

    Parameters
    ----------
    models : mapping of str -> fitted estimator
    grid : array_like, shape (n_T,)
        Values of task dimension ``task_dim``.
    dof : int
    task_values : array_like, shape (n_demos,), optional
        Demonstrated values of that dimension to mark.
    n_interp : int, optional
        Number of interpolation values at the start of ``grid`` (marks the boundary).
    n_s : int
        Phase samples.
    task_dim : int
        The task dimension on the vertical axis.
    task_fixed : array_like, shape (n_task_dims,), optional
        Values of the other task dimensions; default the mean demonstrated ones of each model.
    title : str, optional
    f_label : str, optional
        Colour-bar label (default ``forcing term F (DOF dof)``; give the unit, e.g.
        ``'forcing term F of y (m)'``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    from matplotlib.colors import Normalize

    Tg = as_finite_array(grid, "grid", ndim=1)
    if Tg.size < 2:
        raise ValueError("grid must have at least two task values")
    names = [n for n, m in models.items() if hasattr(m, "predict_forcing")]
    if not names:
        raise ValueError("models must contain at least one model with predict_forcing")
    pad = 0.04 * float(np.ptp(Tg))
    Te = np.linspace(Tg.min() - pad, Tg.max() + pad, max(Tg.size, 60))
    surfaces = {}
    for name in names:
        m = models[name]
        D_T = m.n_task_dims_
        if not 0 <= task_dim < D_T:
            raise ValueError(f"task_dim must be in [0, {D_T}) for {name!r}, got {task_dim}")
        if not 0 <= dof < m.n_dofs_:
            raise ValueError(f"dof must be in [0, {m.n_dofs_}), got {dof}")
        base = (m.task_params_.mean(axis=0) if task_fixed is None
                else check_vector(task_fixed, D_T, "task_fixed"))
        s = _s_grid(m, n_s)
        Z = np.empty((Te.size, s.size))
        Q = np.broadcast_to(base, (s.size, D_T)).copy()
        with np.errstate(divide="ignore"):  # log of zero component weights is harmless (-inf)
            for i, T in enumerate(Te):
                Q[:, task_dim] = T
                Z[i] = np.asarray(m.predict_forcing(s, Q[0]))[:, dof]
        surfaces[name] = (s, Z)
    allz = np.concatenate([z.ravel() for _, z in surfaces.values()])
    lo, hi = (float(v) for v in np.nanpercentile(allz, [1, 99]))
    norm = Normalize(vmin=lo, vmax=hi)
    fig, axes = _figure(len(names), ncols=3, panel=(4.4, 3.4))
    b = None
    if n_interp is not None and 0 < n_interp < Tg.size:
        b = 0.5 * (Tg[n_interp - 1] + Tg[n_interp])
    for ax, name in zip(axes, names, strict=True):
        s, Z = surfaces[name]
        mesh = ax.pcolormesh(s, Te, Z, norm=norm, cmap="coolwarm", shading="auto")
        ax.contour(s, Te, Z, levels=12, colors="k", linewidths=0.5, alpha=0.6)
        if task_values is not None:
            for T in np.atleast_1d(np.asarray(task_values, dtype=float)):
                ax.axhline(float(T), color="k", ls="--", lw=1.2)
        if b is not None:
            ax.axhline(b, color="k", ls=":", lw=1.4)
            ax.text(0.99, b, "interp. | extrap.", fontsize=7, ha="right", va="bottom",
                    transform=ax.get_yaxis_transform(),
                    bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 1.0})
        ax.set_xlabel("phase s")
        ax.set_ylabel(f"task parameter T{task_dim if models[name].n_task_dims_ > 1 else ''}")
        ax.set_title(f"{name}\n{dmp_constants(models[name])}", fontsize=9)
    fig.colorbar(mesh, ax=axes, label=f_label or f"forcing term F (DOF {dof})", shrink=0.9,
                 extend=_extend(allz, lo, hi))
    note = "; dotted: interpolation | extrapolation" if b is not None else ""
    fig.suptitle(title or f"Regression surfaces F(s, T), DOF {dof} (Figs. 6d, 7); dashed: "
                 f"demonstrated T{note}")
    return fig


def _method_names(result: ObstacleResult, methods: Sequence[str] | None) -> list[str]:
    names = list(result.methods if methods is None else methods)
    unknown = [n for n in names if n not in result.trajectories]
    if unknown:
        raise ValueError(f"methods not in the result: {unknown}")
    if not names:
        raise ValueError("methods must not be empty")
    return names


def _interp_boundary(result: ObstacleResult) -> float:
    return 0.5 * float(result.grid[result.n_interp - 1] + result.grid[result.n_interp])


def plot_obstacle_demos(result: ObstacleResult, title: str | None = None) -> Figure:
    """The obstacle demonstrations in the plane (paper Fig. 6a), titled with their family.

    Dotted lines: each demonstration's task parameter ``T`` (its peak height).

    Parameters
    ----------
    result : ObstacleResult
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    Ts = np.asarray(result.task_values, dtype=float).ravel()
    fig, (ax,) = _figure(1, panel=(6.0, 3.6))
    for o, (X, T) in enumerate(zip(result.demos, Ts, strict=True)):
        c = DEMO_COLORS[o % len(DEMO_COLORS)]
        ax.plot(X[:, 0], X[:, 1], color=c, lw=2, label=f"demo {o + 1}: T = {T:.4f} m")
        ax.axhline(T, color=c, ls=":", lw=1)
    ax.plot(*result.demos[0][0], "ko", ms=5, label="start")
    ax.plot(*result.demos[0][-1], "ks", ms=5, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"'{result.family}' demonstrations (Fig. 6a)\ndotted: task parameter "
                 "T = max height", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    return fig


def plot_trajectories(
    result: ObstacleResult, methods: Sequence[str] | None = None, title: str | None = None,
) -> Figure:
    """Generated trajectories over the evaluation grid, coloured by ``T`` (paper Figs. 6e, 8).

    The colour bar marks the interpolation | extrapolation boundary; a footnote gives each
    method's DMP constants.

    Parameters
    ----------
    result : ObstacleResult
    methods : sequence of str, optional
        Default all methods of the result.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = _method_names(result, methods)
    _mpl()
    import matplotlib
    from matplotlib.collections import LineCollection

    cmap = matplotlib.colormaps[TASK_CMAP]
    norm = _task_norm(result.grid)
    fig, axes = _figure(len(names), ncols=3, panel=(4.4, 3.0))
    ymax = np.nanmax([np.nanmax(result.trajectories[n][..., 1]) for n in names
                      if np.any(np.isfinite(result.trajectories[n]))] + [result.grid.max()])
    for ax, name in zip(axes, names, strict=True):
        X = result.trajectories[name]
        ax.add_collection(LineCollection(list(X), colors=cmap(norm(result.grid)), lw=0.9))
        ax.autoscale_view()
        for d in result.demos:
            ax.plot(d[:, 0], d[:, 1], "k--", lw=1.3)
        tb = result.table[name]
        ax.set_title(f"{name}\nME interp {1e3 * tb['interp_me']:.1f} mm, "
                     f"extrap {1e3 * tb['extrap_me']:.1f} mm", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_ylim(min(-0.02, ax.get_ylim()[0]), 1.1 * ymax)
        ax.grid(alpha=0.3)
    cb = _colorbar(fig, norm, axes, "desired height T (m); line: interp. | extrap.")
    cb.ax.axhline(_interp_boundary(result), color="w", lw=2)
    cb.ax.axhline(_interp_boundary(result), color="k", lw=1, ls=":")
    _constants_note(fig, {n: result.models[n] for n in names if n in result.models})
    fig.suptitle(title or f"Reproductions for {result.grid.size} heights ({result.family} demos, "
                 "dashed; Figs. 6e, 8)")
    return fig


def plot_varying(
    result: ObstacleResult, methods: Sequence[str] | None = None, title: str | None = None,
) -> Figure:
    """Trajectories with the height multiplied by 1.5 during execution (paper Fig. 9).

    Dots mark the switch sample; crosses the new desired height (drawn above ``x = 0.25``, where
    the demonstrations peak).

    Parameters
    ----------
    result : ObstacleResult
        With ``result.varying`` set.
    methods : sequence of str, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    v = result.varying
    if v is None:
        raise ValueError("result has no varying-height run (run_obstacle(..., varying=True))")
    names = _method_names(result, methods)
    _mpl()
    import matplotlib
    from matplotlib.collections import LineCollection

    cmap = matplotlib.colormaps[TASK_CMAP]
    norm = _task_norm(v.final)
    fig, axes = _figure(len(names), ncols=3, panel=(4.4, 3.0))
    j = v.switch_index
    for ax, name in zip(axes, names, strict=True):
        X = v.trajectories[name]
        colors = cmap(norm(v.final))
        ax.add_collection(LineCollection(list(X), colors=colors, lw=0.9))
        ax.scatter(X[:, j, 0], X[:, j, 1], c=colors, s=6, marker="o")
        ax.scatter(np.full(v.final.size, 0.25), v.final, c=colors, s=14, marker="x")
        ax.autoscale_view()
        tb = v.table[name]
        ax.set_title(f"{name}\nME {1e3 * tb['me']:.1f} mm, SD {1e3 * tb['sd']:.1f} mm",
                     fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
    _colorbar(fig, norm, axes, "desired height after the switch, 1.5 T_init (m)")
    _constants_note(fig, {n: result.models[n] for n in names if n in result.models})
    fig.suptitle(title or f"Height x1.5 at sample {j} ({result.family} demos; Fig. 9); "
                 "o: switch, x: new target")
    return fig


#: half-height (mm) of the zoomed rows of :func:`plot_errors`
ERROR_ZOOM_MM = 15.0


def plot_errors(result: ObstacleResult, methods: Sequence[str] | None = None,
                title: str | None = None) -> Figure:
    """Signed height error ``max y - T`` against ``T`` for every method (ours, not in the paper).

    Left column: the evaluation grid (Table 2), with the interpolation | extrapolation boundary
    and the demonstrated heights; right column (if available): the varying-height runs (Table 3)
    against the final desired height. Linear error axes in mm (positive: too high), the top row
    over the full range, the bottom row zoomed to +-15 mm, so that a sign change reads as a
    crossing of zero and not as a deep win. A footnote gives each method's DMP constants.

    Parameters
    ----------
    result : ObstacleResult
    methods : sequence of str, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = _method_names(result, methods)
    n_cols = 2 if result.varying is not None else 1
    fig, axes = _figure(2 * n_cols, ncols=n_cols, panel=(6.2, 3.2))
    grid_axes, var_axes = axes[0::n_cols], axes[1::n_cols] if n_cols == 2 else []
    _mpl()
    import matplotlib

    colors = matplotlib.colormaps["tab10"]
    styles = ("-", "--", "-.", ":")
    for i, name in enumerate(names):
        kw = {"color": colors(i % 10), "ls": styles[(i // 10) % 4], "lw": 1.4, "marker": ".",
              "ms": 3, "label": name}
        signed = 1e3 * (result.heights[name] - result.grid)
        for ax in grid_axes:
            ax.plot(result.grid, signed, **kw)
        if result.varying is not None:
            v = result.varying
            for ax in var_axes:
                ax.plot(v.final, 1e3 * (v.heights[name] - v.final), **kw)
    b = _interp_boundary(result)
    for ax in grid_axes:
        ax.axvline(b, color="k", ls=":", lw=1.2)
        for T in np.atleast_1d(result.task_values):
            ax.axvline(float(T), color="0.5", ls="--", lw=1)
        ax.set_xlabel("desired height T (m)")
        ax.set_ylabel("max y - T (mm)")
    for ax in (grid_axes[0],):
        ax.text(b, 1.02, " extrapolation", transform=ax.get_xaxis_transform(), fontsize=8,
                ha="left")
        ax.text(b, 1.02, "interpolation ", transform=ax.get_xaxis_transform(), fontsize=8,
                ha="right")
        ax.set_title(f"Evaluation grid ({result.family}); dashed: demos", fontsize=10, pad=14)
    for ax in var_axes:
        ax.set_xlabel("desired height after the switch, 1.5 T_init (m)")
        ax.set_ylabel("max y - 1.5 T_init (mm)")
    if var_axes:
        var_axes[0].set_title("Height changed during execution", fontsize=10, pad=14)
    for row, ax in enumerate(axes):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.grid(alpha=0.3)
        if row >= n_cols:
            ax.set_ylim(-ERROR_ZOOM_MM, ERROR_ZOOM_MM)
            ax.text(0.01, 0.97, f"zoom: +-{ERROR_ZOOM_MM:g} mm", transform=ax.transAxes,
                    fontsize=7, va="top")
    # outside the zoomed panel, to its right: inside it the legend covered the curves
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    _constants_note(fig, {n: result.models[n] for n in names if n in result.models})
    fig.suptitle(title or f"Signed height errors per method ({result.family} demos; positive: "
                 "too high)")
    return fig


# ------------------------------------------------------------------------------------------------
def save_obstacle_figures(
    result: ObstacleResult, out_dir: str | os.PathLike[str], dpi: int = 110,
    mixture_methods: Sequence[str] = ("GMR1S (paper procedure)", "GMR1S"),
) -> dict[str, Path]:
    """Write all obstacle figures of one family as PNG files into ``out_dir``.

    Files: ``{family}_demos.png``, ``{family}_mixture_GMR1S.png`` (one row per name in
    ``mixture_methods`` whose model exposes a mixture, :func:`plot_forcing_mixture`: the paper's
    model, whose mixture carries the forcing term, above the library default, whose mixture
    models the residual of its linear prior), ``{family}_surfaces.png``,
    ``{family}_trajectories.png``, ``{family}_varying.png`` (if the varying run exists) and
    ``{family}_errors.png``.

    Parameters
    ----------
    result : ObstacleResult
    out_dir : str or path-like
        Created if missing.
    dpi : int
    mixture_methods : sequence of str

    Returns
    -------
    dict of str -> Path
        Figure key -> written file.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fam = result.family
    figs: dict[str, Figure] = {"demos": plot_obstacle_demos(result)}
    mixtures = {name: result.models[name] for name in mixture_methods
                if hasattr(result.models.get(name), "mixture_")}
    if mixtures:
        figs["mixture_GMR1S"] = plot_forcing_mixture(
            mixtures, dof=1, dof_name="y", units="m",
            title=f"Mixture of GMMs for the y DOF over the forcing targets ({fam} demos; "
            "Figs. 6b, 6c), one row per model")
    dmp_models = {n: result.models[n] for n in result.methods
                  if n in result.models and hasattr(result.models[n], "predict_forcing")}
    if dmp_models:
        figs["surfaces"] = plot_regression_surfaces(
            dmp_models, result.grid, dof=1, task_values=result.task_values,
            n_interp=result.n_interp, f_label="forcing term F of y (m)",
            title=f"Regression surfaces F(s, T) of the y DOF ({fam} demos; Figs. 6d, 7); dashed: "
            "demonstrated T, dotted: interpolation | extrapolation")
    figs["trajectories"] = plot_trajectories(result)
    if result.varying is not None:
        figs["varying"] = plot_varying(result)
    figs["errors"] = plot_errors(result)
    paths = {}
    for key, fig in figs.items():
        p = out / f"{fam}_{key}.png"
        fig.savefig(p, dpi=dpi)
        paths[key] = p
    return paths


def _slug(name: str) -> str:
    keep = "".join(c if c.isalnum() else "_" for c in name)
    return "_".join(filter(None, keep.split("_")))


# ------------------------------------------------------------------------------------------------
# Experiment-specific figures of other experiments (appended below)
# ------------------------------------------------------------------------------------------------


# sweeping (paper Sect. 6.2.1, Fig. 12) ------------------------------------------------------------
#: the table area every sweeping panel shows (m): the dustpan, the grid and the start
SWEEP_XLIM, SWEEP_YLIM = (-0.32, 0.24), (-0.665, -0.335)


def _sweeping_scene_panel(ax: Any, details: Mapping[str, Any], demos: bool = True) -> None:
    """Demonstrated box, grid (blue interpolation, red extrapolation), dustpan, start / end.

    The dustpan, the broom's start and its end (the collection point at the dustpan's mouth)
    are labelled in the panel; the limits are :data:`SWEEP_XLIM`, :data:`SWEEP_YLIM`.
    """
    from matplotlib.patches import Rectangle

    from .datasets.sweeping import BOX_X, BOX_Y, COLLECTION, DUSTPAN_X, DUSTPAN_Y, START

    grid, interp = np.asarray(details["grid"]), np.asarray(details["interp"], bool)
    ax.add_patch(Rectangle((BOX_X[0], BOX_Y[0]), BOX_X[1] - BOX_X[0], BOX_Y[1] - BOX_Y[0],
                           fill=False, ec="k", lw=1.0, ls="--", label="box of the demo trash"))
    ax.add_patch(Rectangle((DUSTPAN_X[0], DUSTPAN_Y[0]), DUSTPAN_X[1] - DUSTPAN_X[0],
                           DUSTPAN_Y[1] - DUSTPAN_Y[0], fc=(0.2, 0.45, 0.8, 0.15), ec="C0",
                           label="dustpan"))
    ax.text(0.5 * sum(DUSTPAN_X), 0.5 * sum(DUSTPAN_Y), "dustpan", ha="center", va="center",
            rotation=90, fontsize=8, color="C0")
    ax.scatter(*grid[interp].T, s=14, c="tab:blue", zorder=3, label="interpolation")
    ax.scatter(*grid[~interp].T, s=14, c="tab:red", zorder=3, label="extrapolation")
    if demos:
        ax.scatter(*np.asarray(details["demo_trash"]).T, s=40, facecolors="none",
                   edgecolors="k", zorder=4, label="demo trash")
    ax.plot(*START, "k>", ms=6, label="broom start")
    ax.plot(*COLLECTION, "ks", ms=5, label="broom end (collection point)")
    ax.annotate("start", START, xytext=(0, 6), textcoords="offset points", ha="center",
                va="bottom", fontsize=7)
    ax.annotate("end", COLLECTION, xytext=(4, 6), textcoords="offset points", ha="left",
                va="bottom", fontsize=7)
    ax.set_xlim(*SWEEP_XLIM)
    ax.set_ylim(*SWEEP_YLIM)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _scene_legend(fig: Figure, ax: Any) -> None:
    """The scene's symbols of ``ax`` as one legend under the figure (no panel covered)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(handles)),
               fontsize=8)


def plot_sweeping_paths(result: Any) -> Figure:
    """Fig. 12-like: demos and box, the grid, and every method's generated paths.

    Parameters
    ----------
    result : tpdmp.experiments._harness.ExperimentResult
        Of the sweeping experiment (``extra`` holds the demos and the generated paths).

    Returns
    -------
    matplotlib.figure.Figure
    """
    d, arrays = result.details, result.extra["arrays"]
    names = [m for m in result.methods if "paths" in arrays.get(m, {})]
    fig, axes = _figure(2 + len(names), ncols=3, panel=(4.4, 2.7))
    _sweeping_scene_panel(axes[0], d)
    for demo in result.extra["demos"]:
        axes[0].plot(demo[:, 0], demo[:, 1], "k-", lw=1.2)
    axes[0].set_title("(a) demonstrations (black), box of the trash positions", fontsize=9)
    _sweeping_scene_panel(axes[1], d)
    axes[1].set_title("(b) evaluation grid: blue interp., red extrap.", fontsize=9)
    _scene_legend(fig, axes[1])
    interp = np.asarray(d["interp"], bool)
    for k, (ax, name) in enumerate(zip(axes[2:], names, strict=True)):
        _sweeping_scene_panel(ax, d, demos=False)
        for p, inner in zip(arrays[name]["paths"], interp, strict=True):
            ax.plot(p[:, 0], p[:, 1], color="tab:blue" if inner else "tab:red", lw=0.7,
                    alpha=0.8)
        me = [result.stat(name, "error", (k_,)) for k_ in ("interp", "extrap")]
        ax.set_title(f"({chr(ord('c') + k)}) {name}\nME interp {1e3 * me[0]:.1f} mm, "
                     f"extrap {1e3 * me[1]:.1f} mm", fontsize=9)
    fig.suptitle("Sweeping (Fig. 12): generated broom paths per method (blue: interpolation, "
                 "red: extrapolation trash positions)")
    return fig


def plot_sweeping_outcomes(result: Any) -> Figure:
    """Final trash positions of every method's executed sweeps, with the dustpan.

    Parameters
    ----------
    result : tpdmp.experiments._harness.ExperimentResult
        Of the sweeping experiment run with physics.

    Returns
    -------
    matplotlib.figure.Figure
    """
    d, arrays = result.details, result.extra["arrays"]
    names = [m for m in result.methods if "final_trash" in arrays.get(m, {})]
    fig, axes = _figure(max(1, len(names)), ncols=3, panel=(5.0, 3.2))
    interp = np.asarray(d["interp"], bool)
    for ax, name in zip(axes, names, strict=False):
        _sweeping_scene_panel(ax, d, demos=False)
        tp, fin = arrays[name]["trash_path"], arrays[name]["final_trash"]
        for track, inner in zip(tp, interp, strict=True):
            ax.plot(track[:, 0], track[:, 1], color="tab:blue" if inner else "tab:red", lw=0.6,
                    alpha=0.6)
        ax.scatter(*fin.T, marker="x", s=22, c="k", zorder=5, label="final trash position")
        rate = result.stat(name, "success", ("interp", "extrap"), "mean")
        ax.set_title(f"{name}\ntrash in dustpan: {100 * rate:.0f} %", fontsize=9)
    if names:
        _scene_legend(fig, axes[0])
    fig.suptitle("Simulated iiwa: trash paths (blue interp., red extrap.) and final positions (x)")
    return fig


def plot_sweep_frames(frames: Sequence[tuple[float, Any]], title: str,
                      captions: Sequence[str] | None = None) -> Figure:
    """Rendered frames of one executed sweep side by side, each with its time.

    Parameters
    ----------
    frames : sequence of (float, image (h, w, 3) uint8)
        Time (s) since the start of the motion and the rendered frame
        (:func:`tpdmp.sim.sweeping.sweep_frames`).
    title : str
    captions : sequence of str, optional
        Extra text per frame (after ``t = ... s``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    from matplotlib.figure import Figure

    if len(frames) == 0:
        raise ValueError("frames must not be empty")
    if captions is not None and len(captions) != len(frames):
        raise ValueError(f"captions must have one entry per frame ({len(frames)})")
    h, w = np.asarray(frames[0][1]).shape[:2]
    fig = Figure(figsize=(len(frames) * 3.6, 3.6 * h / w + 0.8), layout="constrained")
    axes = fig.subplots(1, len(frames), squeeze=False)[0]
    for i, (ax, (t, img)) in enumerate(zip(axes, frames, strict=True)):
        ax.imshow(np.asarray(img))
        extra = f": {captions[i]}" if captions is not None and captions[i] else ""
        ax.set_title(f"({chr(ord('a') + i)}) t = {float(t):.2f} s{extra}", fontsize=9)
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    return fig


def save_sweeping_figures(result: Any, out_dir: str | os.PathLike[str], dpi: int = 110
                          ) -> list[Path]:
    """Write ``sweeping_paths.png`` (Fig. 12-like) and, with physics, ``sweeping_outcomes.png``.

    Parameters
    ----------
    result : tpdmp.experiments._harness.ExperimentResult
    out_dir : str or path-like
        Created if missing.
    dpi : int

    Returns
    -------
    list of Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = {"sweeping_paths": plot_sweeping_paths(result)}
    if result.details.get("physics"):
        figs["sweeping_outcomes"] = plot_sweeping_outcomes(result)
    paths = []
    for key, fig in figs.items():
        p = out / f"{key}.png"
        fig.savefig(p, dpi=dpi)
        paths.append(p)
    return paths


# ------------------------------------------------------------------------------------------------
# striking experiment (paper Sect. 6.2.2, Figs. 13-19)
def plot_striking_motions(
    t: Any, demos_q: Sequence[Any], demos_path: Sequence[Any], motions: Mapping[str, tuple[Any, Any]],
    title: str,
) -> Figure:
    """Joint angles over time with the demos, and the end-effector path (paper Figs. 13-18).

    Parameters
    ----------
    t : array_like, shape (n,)
        Times (s) of every trajectory.
    demos_q, demos_path : sequence of array_like, shapes (n, 7) and (n, 3)
        Demonstrated joint angles and their end-effector positions (forward kinematics).
    motions : mapping of str -> (array_like (n, 7), array_like (n, 3))
        Generated joint angles and end-effector positions per label (e.g. the target).
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    import matplotlib

    tt = as_finite_array(t, "t", ndim=1)
    cmap = matplotlib.colormaps["plasma"]
    colors = [cmap(0.1 + 0.75 * i / max(len(motions) - 1, 1)) for i in range(len(motions))]
    joints = [_Series(tt, as_finite_array(q, "demos_q", ndim=2), "k",
                      "demos" if o == 0 else None, "--", 1.0, zorder=DEMO_ZORDER)
              for o, q in enumerate(demos_q)]
    paths = [_Series(tt, as_finite_array(p, "demos_path", ndim=2), "k", None, "--", 1.0,
                     zorder=DEMO_ZORDER) for p in demos_path]
    for (label, (q, p)), c in zip(motions.items(), colors, strict=True):
        joints.append(_Series(tt, as_finite_array(q, "motions q", ndim=2), c, label))
        paths.append(_Series(tt, as_finite_array(p, "motions path", ndim=2), c, label))
    fig, axes = _figure(8, ncols=4, panel=(3.6, 2.9))
    for j in range(7):
        ax = axes[j]
        for sr in joints:
            ax.plot(sr.t, sr.x[:, j], color=sr.color, ls=sr.ls, lw=sr.lw, label=sr.label,
                    zorder=sr.zorder)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(f"joint {j + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    ax = _path_panel(fig, axes[7], paths, (0, 1, 2), ["x (m)", "y (m)", "z (m)"], 2.0)
    ax.set_title("end-effector (stick end) path", fontsize=10)
    fig.suptitle(title)
    return fig


#: landing errors (mm) of two methods closer than this everywhere count as one curve
COINCIDE_MM = 2.0
#: markers and line styles of the methods in :func:`plot_landing_errors`
METHOD_MARKERS = ("o", "s", "D", "^", "P", "v", "X", "*", "h", "<")
METHOD_STYLES = ("-", "--", "-.", ":")
#: share of the smallest target spacing over which :func:`plot_landing_errors` dodges the methods
DODGE_SHARE = 0.8


def _coinciding(errors: Mapping[str, np.ndarray], tol: float) -> dict[str, list[str]]:
    """For each method, the other methods whose curve equals its own within ``tol``.

    Two curves coincide when they have the same targets with no landing and their finite
    values differ by at most ``tol`` everywhere.
    """
    names = list(errors)
    out: dict[str, list[str]] = {n: [] for n in names}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ea, eb = errors[a], errors[b]
            if ea.shape != eb.shape or not np.array_equal(np.isfinite(ea), np.isfinite(eb)):
                continue
            fin = np.isfinite(ea)
            if fin.any() and np.max(np.abs(ea[fin] - eb[fin])) <= tol:
                out[a].append(b)
                out[b].append(a)
    return out


def plot_landing_errors(
    targets: Mapping[str, Any], errors: Mapping[str, Any], success: Mapping[str, Any],
    demo_targets: Sequence[float], tolerance: float, title: str,
) -> Figure:
    """Signed landing error along the target line against the target, per method.

    Each method has its own colour, marker and line style; a filled marker is a success, a
    hollow one a failure. The methods are dodged along ``x``: method ``i`` of ``n`` is drawn at
    ``target + (i - (n - 1) / 2) * d`` with ``d`` = :data:`DODGE_SHARE` of the smallest target
    spacing divided by ``n`` (stated in the x label), and the first methods are drawn on top, so
    that no curve hides another even where they agree. Methods whose curves coincide (within
    :data:`COINCIDE_MM` at every target) are named together in the legend. A strike with no
    landing (NaN error) is not an error of 0: it is drawn in a strip above the error panel, one
    row per method, with the method's marker, and counted in the legend.

    Parameters
    ----------
    targets, errors, success : mapping of method -> array_like, shape (n,)
        Targets (m), signed errors ``x_land - x_target`` (m; NaN: no landing) and success flags.
    demo_targets : sequence of float
        Demonstrated targets (vertical lines; between them is interpolation).
    tolerance : float
        Success band along the line (m), drawn as +-tolerance.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    names = list(errors)
    if not names:
        raise ValueError("errors must name at least one method")
    xs = {n: as_finite_array(targets[n], "targets", ndim=1) for n in names}
    es = {n: 1e3 * np.asarray(errors[n], dtype=float) for n in names}
    oks = {n: np.asarray(success[n], dtype=bool) for n in names}
    for n in names:
        if not xs[n].shape == es[n].shape == oks[n].shape:
            raise ValueError(f"targets, errors and success of {n!r} must have the same length")
    same = _coinciding(es, COINCIDE_MM)
    spacing = min((float(np.min(np.diff(np.sort(v)))) for v in xs.values() if v.size > 1),
                  default=0.0)
    step = DODGE_SHARE * spacing / len(names)
    gone_names = [n for n in names if np.any(~np.isfinite(es[n]))]
    fig = Figure(figsize=(10.0, 7.2), layout="constrained")
    if gone_names:
        ax_gone, ax = fig.subplots(2, 1, sharex=True, gridspec_kw={
            "height_ratios": [0.6 + 0.35 * len(gone_names), 8.0]})
    else:
        ax_gone, ax = None, fig.add_subplot()
    for i, name in enumerate(names):
        dx = (i - 0.5 * (len(names) - 1)) * step
        x, e, ok = xs[name] + dx, es[name], oks[name]
        color, marker = f"C{i % 10}", METHOD_MARKERS[i % len(METHOD_MARKERS)]
        ls = METHOD_STYLES[i % len(METHOD_STYLES)]
        z = 3.0 + len(names) - i  # the first methods on top
        label = name
        if same[name]:
            label += f" (= {', '.join(same[name])} within {COINCIDE_MM:g} mm)"
        gone = ~np.isfinite(e)
        if gone.any():
            label += f"; {int(gone.sum())} without landing"
        ax.plot(x, e, color=color, ls=ls, lw=1.2, marker=marker, ms=6, mfc="white",
                markevery=np.flatnonzero(~ok & ~gone).tolist(), label=label, zorder=z)
        ax.plot(x[ok], e[ok], ls="none", marker=marker, ms=6, color=color, zorder=z)
        if ax_gone is not None and gone.any():
            row = len(gone_names) - 1 - gone_names.index(name)
            ax_gone.plot(x[gone], np.full(int(gone.sum()), row), ls="none", marker=marker, ms=6,
                         color=color, gid="no landing")
    if ax_gone is not None:
        ax_gone.set_ylim(-0.7, len(gone_names) - 0.3)
        ax_gone.set_yticks(range(len(gone_names)), gone_names[::-1], fontsize=7)
        ax_gone.set_title("no landing (no landing point: the ball did not fly free to the floor)",
                          fontsize=8, loc="left")
        ax_gone.grid(alpha=0.3, axis="x")
        ax_gone.tick_params(labelbottom=False)
    ax.axhspan(-1e3 * tolerance, 1e3 * tolerance, color="tab:green", alpha=0.12, lw=0,
               label=f"success band +-{1e3 * tolerance:.0f} mm")
    for a in (ax, ax_gone):
        for xd in demo_targets if a is not None else ():
            a.axvline(xd, color="k", ls="--", lw=0.8)
    ax.set_xlabel(f"target x (m); dashed: demonstrated targets; methods dodged by "
                  f"{1e3 * step:.1f} mm each along x so none hides another")
    ax.set_ylabel("landing error along the line (mm)")
    ax.set_ylim(-300, 300)
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], ls="none", marker="o", color="0.3", label="filled: success"),
                Line2D([], [], ls="none", marker="o", mfc="white", color="0.3",
                       label="hollow: failure")]
    fig.legend(handles=handles, fontsize=7, loc="outside lower center", ncols=3)
    fig.suptitle(title + "\n(errors beyond +-300 mm leave the panel)", fontsize=10)
    return fig


def plot_strike_frames(
    frames: Mapping[str, Sequence[tuple[str, Any]]], balls: Mapping[str, Any],
    targets: Mapping[str, float], ball_start: Sequence[float] | np.ndarray, title: str,
) -> Figure:
    """Rendered strikes and the ball's flight (paper Fig. 19).

    Parameters
    ----------
    frames : mapping of label -> sequence of (caption, image (h, w, 3) uint8)
        One row of rendered frames per strike.
    balls : mapping of label -> array_like, shape (n, 3)
        Ball centre over time for each strike.
    targets : mapping of label -> float
        Target x (m) of each strike.
    ball_start : array_like, shape (3,)
        Initial ball centre.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    from matplotlib.figure import Figure

    n_rows = len(frames)
    n_cols = max(len(v) for v in frames.values()) + 1
    fig = Figure(figsize=(3.6 * n_cols, 3.0 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    for r, (label, row) in enumerate(frames.items()):
        for c, (caption, img) in enumerate(row):
            axes[r][c].imshow(np.asarray(img))
            axes[r][c].set_title(f"{label}: {caption}", fontsize=9)
            axes[r][c].axis("off")
        for c in range(len(row), n_cols - 1):
            axes[r][c].axis("off")
        ax = axes[r][-1]
        b = as_finite_array(balls[label], "balls", ndim=2)
        ax.plot(b[:, 0], b[:, 2], color="tab:orange", lw=1.5, label="ball centre")
        ax.plot([ball_start[0]], [ball_start[2]], "o", color="tab:orange")
        ax.axvline(targets[label], color="tab:red", ls="--", lw=1, label="target")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_title(f"{label}: ball flight (side view)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return fig
