r"""Figures of the obstacle experiment (Pervez & Lee 2018, Figs. 6-9) and an error-vs-T plot.

matplotlib is an optional dependency (``pip install tpdmp[plot]``) and is imported only inside
these functions; nothing else in tpdmp imports it. Every function builds a
:class:`matplotlib.figure.Figure` directly (no ``pyplot`` state, no GUI backend) and returns it;
:func:`save_obstacle_figures` writes PNG files.

* :func:`plot_demonstrations`: the demonstrations (Fig. 6a).
* :func:`plot_mixture`: per-demo GMMs and the transformed (post-DAEM) GMMs of one DOF as 2-sigma
  ellipses over ``(s, F)`` and ``(T, F)`` (Figs. 6b, 6c).
* :func:`plot_regression_surfaces`: ``F(s, T)`` of one DOF per method (Figs. 6d, 7).
* :func:`plot_trajectories`: trajectories over the evaluation grid coloured by ``T`` (Figs. 6e, 8).
* :func:`plot_varying`: trajectories with the height changed during execution (Fig. 9).
* :func:`plot_errors`: ``|T - max y|`` against ``T`` for every method (ours, not in the paper).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .experiments.obstacle import ObstacleResult

#: colour map for task parameters
TASK_CMAP = "viridis"
#: colours of the demonstrations (GMM ellipses and demo curves)
DEMO_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _mpl() -> Any:
    """Import matplotlib lazily with a helpful message."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "tpdmp.plot needs matplotlib: pip install tpdmp[plot]"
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
def plot_demonstrations(
    demos: Sequence[Any], task_values: Any, title: str | None = None
) -> Figure:
    """The demonstrations in the plane (paper Fig. 6a).

    Parameters
    ----------
    demos : sequence of array_like, each shape (n_steps, 2)
        Positions ``(x, y)``.
    task_values : array_like, shape (n_demos,)
        Height of each demonstration (used in the legend).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    Ts = np.atleast_1d(np.asarray(task_values, dtype=float))
    if len(demos) != Ts.size:
        raise ValueError(f"task_values must have one value per demo ({len(demos)}), got {Ts.size}")
    fig, (ax,) = _figure(1, panel=(6.0, 3.6))
    for o, (X, T) in enumerate(zip(demos, Ts, strict=True)):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 2:
            raise ValueError(f"demos[{o}] must have shape (n_steps, 2), got {X.shape}")
        c = DEMO_COLORS[o % len(DEMO_COLORS)]
        ax.plot(X[:, 0], X[:, 1], color=c, lw=2, label=f"demo {o + 1}: T = {T:.4f} m")
        ax.axhline(T, color=c, ls=":", lw=1)
    ax.plot(*np.asarray(demos[0])[0], "ko", ms=5, label="start")
    ax.plot(*np.asarray(demos[0])[-1], "ks", ms=5, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "Demonstrations (Fig. 6a); dotted: task parameter T = max height")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    return fig


def _ellipse(ax: Any, mean: Any, cov: Any, color: str, n_std: float = 2.0, **kw: Any) -> None:
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    vals = np.clip(vals, 0.0, None)
    angle = float(np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1])))
    w, h = 2 * n_std * np.sqrt(vals[-1]), 2 * n_std * np.sqrt(vals[0])
    ax.add_patch(Ellipse(tuple(mean), w, h, angle=angle, facecolor=color, edgecolor=color,
                         alpha=0.25, lw=1.2, **kw))
    ax.add_patch(Ellipse(tuple(mean), w, h, angle=angle, facecolor="none", edgecolor=color,
                         lw=1.2))


def plot_mixture(
    model: Any, dof: int = 1, task_dim: int = 0, n_std: float = 2.0, title: str | None = None,
) -> Figure:
    r"""Per-demo GMMs and the transformed (post-DAEM) GMMs of one DOF (paper Figs. 6b, 6c).

    Three panels: the initial per-demo GMMs over ``(s, F)`` with the forcing targets; the
    transformed components over ``(s, F)``; the transformed components over ``(T, F)`` (the
    initial ones there are needles of variance ``eps`` at ``T_o``, drawn as vertical marks).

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
    fi, ti = D - 1, 1 + task_dim
    s, F, Tp = model.s_, model.forcing_targets_[:, :, dof], model.task_params_[:, task_dim]
    fig, axes = _figure(3, ncols=3, panel=(5.0, 4.4))
    panels = ((init, 0, "initial per-demo GMMs over (s, F) (Fig. 6b)"),
              (mix, 0, "transformed GMMs over (s, F) (Fig. 6c)"),
              (mix, ti, "transformed GMMs over (T, F)"))
    for ax, (mx, xi, name) in zip(axes, panels, strict=True):
        idx = np.array([xi, fi])
        for o in range(M):
            c = DEMO_COLORS[o % len(DEMO_COLORS)]
            label = f"demo {o + 1} (T = {Tp[o]:.4f})"
            if xi == 0:
                ax.plot(s, F[o], color=c, lw=1, alpha=0.8, label=f"F_tar, {label}")
            else:
                ax.plot(np.full_like(F[o], Tp[o]), F[o], "|", color=c, ms=4, alpha=0.4,
                        label=f"F_tar at T_o, {label}")
            for m in range(K):
                _ellipse(ax, mx.means[dof, o, m, idx],
                         mx.covariances[dof, o, m][np.ix_(idx, idx)], c, n_std)
        ax.autoscale_view()
        ax.set_xlabel("phase s" if xi == 0 else f"task parameter T{'' if n_task == 1 else task_dim}"
                      " (m)")
        ax.set_ylabel(f"forcing term F (DOF {dof})")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    if xi_range := np.ptp(Tp):
        lo, hi = float(Tp.min()), float(Tp.max())
        axes[2].set_xlim(lo - 1.5 * xi_range, hi + 1.5 * xi_range)
    fig.suptitle(title or f"Mixture of GMMs, DOF {dof} ({n_std:g}-sigma ellipses)")
    return fig


def _s_grid(model: Any, n: int) -> np.ndarray:
    s_min = float(np.min(model.s_)) if hasattr(model, "s_") else float(np.exp(-model.alpha_s))
    return np.linspace(s_min, 1.0, n)


def plot_regression_surfaces(
    models: Mapping[str, Any], grid: Any, dof: int = 1, task_values: Any = None,
    n_interp: int | None = None, n_s: int = 120, title: str | None = None,
) -> Figure:
    r"""Learned regression surfaces ``F(s, T)`` of one DOF per method (paper Figs. 6d, 7).

    One panel per DMP-based method (models without ``predict_forcing``, e.g. TP-GMM, are
    skipped), ``s`` over ``[s_min, 1]`` on the horizontal axis and ``T`` over the evaluation grid
    on the vertical axis; a shared colour scale and a colour bar. Dashed lines mark the demonstrated
    heights, the dotted line the end of the interpolation range.

    Parameters
    ----------
    models : mapping of str -> fitted estimator
    grid : array_like, shape (n_T,)
        Task parameter values.
    dof : int
    task_values : array_like, shape (n_demos,), optional
        Demonstrated heights to mark.
    n_interp : int, optional
        Number of interpolation values in ``grid`` (marks the boundary).
    n_s : int
        Phase samples.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    _mpl()
    from matplotlib.colors import Normalize

    Tg = np.asarray(grid, dtype=float).ravel()
    if Tg.size < 2:
        raise ValueError("grid must have at least two task values")
    names = [n for n, m in models.items() if hasattr(m, "predict_forcing")]
    if not names:
        raise ValueError("models must contain at least one model with predict_forcing")
    surfaces = {}
    for name in names:
        m = models[name]
        s = _s_grid(m, n_s)
        Z = np.empty((Tg.size, s.size))
        with np.errstate(divide="ignore"):  # log of zero component weights is harmless (-inf)
            for i, T in enumerate(Tg):
                Z[i] = np.asarray(m.predict_forcing(s, [T]))[:, dof]
        surfaces[name] = (s, Z)
    allz = np.concatenate([z.ravel() for _, z in surfaces.values()])
    lo, hi = np.nanpercentile(allz, [1, 99])
    norm = Normalize(vmin=float(lo), vmax=float(hi))
    fig, axes = _figure(len(names), ncols=3, panel=(4.4, 3.4))
    for ax, name in zip(axes, names, strict=True):
        s, Z = surfaces[name]
        mesh = ax.pcolormesh(s, Tg, Z, norm=norm, cmap="coolwarm", shading="auto")
        ax.contour(s, Tg, Z, levels=12, colors="k", linewidths=0.5, alpha=0.6)
        if task_values is not None:
            for T in np.atleast_1d(task_values):
                ax.axhline(float(T), color="k", ls="--", lw=1)
        if n_interp is not None and 0 < n_interp < Tg.size:
            ax.axhline(0.5 * (Tg[n_interp - 1] + Tg[n_interp]), color="k", ls=":", lw=1.2)
        ax.set_xlabel("phase s")
        ax.set_ylabel("task parameter T (m)")
        ax.set_title(name, fontsize=10)
    fig.colorbar(mesh, ax=axes, label=f"forcing term F (DOF {dof})", shrink=0.9)
    note = "; dotted: interpolation | extrapolation" if n_interp is not None else ""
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


def plot_trajectories(
    result: ObstacleResult, methods: Sequence[str] | None = None, title: str | None = None,
) -> Figure:
    """Generated trajectories over the evaluation grid, coloured by ``T`` (paper Figs. 6e, 8).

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
    _colorbar(fig, norm, axes, "desired height T (m)")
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
    fig.suptitle(title or f"Height x1.5 at sample {j} ({result.family} demos; Fig. 9); "
                 "o: switch, x: new target")
    return fig


def plot_errors(result: ObstacleResult, methods: Sequence[str] | None = None,
                title: str | None = None) -> Figure:
    """Height error ``|T - max y|`` against ``T`` for every method (ours, not in the paper).

    Left: the evaluation grid (Table 2), with the interpolation | extrapolation boundary and the
    demonstrated heights; right (if available): the varying-height runs (Table 3) against the
    final desired height. Logarithmic error axis in mm.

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
    n_panels = 2 if result.varying is not None else 1
    fig, axes = _figure(n_panels, ncols=2, panel=(6.2, 4.2))
    _mpl()
    import matplotlib

    colors = matplotlib.colormaps["tab10"]
    styles = ("-", "--", "-.", ":")
    floor = 1e-3  # mm, so that exact zeros stay on the log axis
    for i, name in enumerate(names):
        kw = {"color": colors(i % 10), "ls": styles[(i // 10) % 4], "lw": 1.5, "marker": ".",
              "ms": 4, "label": name}
        axes[0].plot(result.grid, np.maximum(1e3 * result.errors[name], floor), **kw)
        if n_panels == 2 and result.varying is not None:
            v = result.varying
            axes[1].plot(v.final, np.maximum(1e3 * v.errors[name], floor), **kw)
    ax = axes[0]
    b = 0.5 * (result.grid[result.n_interp - 1] + result.grid[result.n_interp])
    ax.axvline(b, color="k", ls=":", lw=1.2)
    for T in result.task_values:
        ax.axvline(float(T), color="0.5", ls="--", lw=1)
    ax.text(b, 1.02, " extrapolation", transform=ax.get_xaxis_transform(), fontsize=8,
            ha="left")
    ax.text(b, 1.02, "interpolation ", transform=ax.get_xaxis_transform(), fontsize=8,
            ha="right")
    ax.set_xlabel("desired height T (m)")
    ax.set_ylabel("error |T - max y| (mm)")
    ax.set_title(f"Evaluation grid ({result.family}); dashed: demos", fontsize=10, pad=14)
    if n_panels == 2:
        axes[1].set_xlabel("desired height after the switch, 1.5 T_init (m)")
        axes[1].set_ylabel("error |1.5 T_init - max y| (mm)")
        axes[1].set_title("Height changed during execution", fontsize=10, pad=14)
    for a in axes:
        a.set_yscale("log")
        a.grid(alpha=0.3, which="both")
    axes[-1].legend(fontsize=7, loc="best")
    fig.suptitle(title or f"Height errors per method ({result.family} demos)")
    return fig


# ------------------------------------------------------------------------------------------------
def save_obstacle_figures(
    result: ObstacleResult, out_dir: str | os.PathLike[str], dpi: int = 110,
    mixture_methods: Sequence[str] = ("GMR1S",),
) -> dict[str, Path]:
    """Write all obstacle figures of one family as PNG files into ``out_dir``.

    Files: ``{family}_demos.png``, ``{family}_mixture_{method}.png`` (for each name in
    ``mixture_methods`` whose model exposes a mixture), ``{family}_surfaces.png``,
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
    figs: dict[str, Figure] = {"demos": plot_demonstrations(result.demos, result.task_values)}
    for name in mixture_methods:
        model = result.models.get(name)
        if model is not None and hasattr(model, "mixture_"):
            figs["mixture_" + _slug(name)] = plot_mixture(
                model, dof=1, title=f"{name}: mixture of GMMs for the y DOF ({fam} demos)")
    dmp_models = {n: result.models[n] for n in result.methods
                  if n in result.models and hasattr(result.models[n], "predict_forcing")}
    if dmp_models:
        figs["surfaces"] = plot_regression_surfaces(dmp_models, result.grid, dof=1,
                                                    task_values=result.task_values)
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
