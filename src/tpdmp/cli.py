"""The ``tpdmp`` command line (the only place in tpdmp that prints).

Commands::

    tpdmp bench obstacle [--family bump|shape|both] [--json PATH] [--out DIR] [--no-plots]
                         [--jobs N] [--method NAME ...]
    tpdmp demos obstacle OUT.npz [--family bump|shape]
    tpdmp fit DEMOS.npz [--task-params 0.09 --task-params 0.16] -o MODEL.npz
    tpdmp generate MODEL.npz --task 0.2 [--csv OUT.csv]

``bench obstacle`` reproduces the obstacle experiment of Pervez & Lee (2018) Sect. 6.1: Table 2
(interpolation / extrapolation ME and SD per method, plus the errors at the demonstrated heights),
the ranking by extrapolation ME, and Table 3 (height changed during execution) beside the paper's
numbers; optionally JSON and the figures of :mod:`tpdmp.plot`.

click and rich are optional dependencies (``pip install tpdmp[cli]``), imported in :func:`main`
and :func:`build_cli`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def _require() -> tuple[Any, Any]:
    try:
        import click
        import rich  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the tpdmp command needs click and rich: pip install tpdmp[cli]"
        ) from exc
    from rich.console import Console

    return click, Console


def _mm(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{1e3 * v:.2f}"


# ------------------------------------------------------------------------------------------------
# demo files
def read_demos(path: str | os.PathLike[str]) -> tuple[list[np.ndarray], np.ndarray | None]:
    """Read demonstrations from an ``.npz`` file.

    Accepted layouts: an array ``demos`` of shape (n_demos, n_steps, n_dofs), or arrays
    ``demo_0``, ``demo_1``, ... each of shape (n_steps_o, n_dofs); optionally ``task_params`` of
    shape (n_demos, n_task_dims) (or (n_demos,)).

    Returns
    -------
    demos : list of ndarray, each shape (n_steps_o, n_dofs)
    task_params : ndarray, shape (n_demos, n_task_dims), or None
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            content = {k: np.asarray(data[k]) for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"demo file {os.fspath(path)!r} does not exist") from None
    except Exception as exc:
        raise ValueError(f"cannot read demo file {os.fspath(path)!r}: {exc}") from None
    if "demos" in content:
        arr = content["demos"]
        if arr.ndim != 3:
            raise ValueError(f"'demos' must have shape (n_demos, n_steps, n_dofs), got {arr.shape}")
        demos = [np.asarray(a, dtype=float) for a in arr]
    else:
        keys = sorted((k for k in content if k.startswith("demo_")),
                      key=lambda k: int(k[5:]) if k[5:].isdigit() else -1)
        if not keys:
            raise ValueError(f"{os.fspath(path)!r} has neither 'demos' nor 'demo_0', 'demo_1', ...")
        demos = [np.asarray(content[k], dtype=float) for k in keys]
    tp = content.get("task_params")
    if tp is not None:
        tp = np.asarray(tp, dtype=float)
        tp = tp[:, None] if tp.ndim == 1 else tp
    return demos, tp


# ------------------------------------------------------------------------------------------------
def _print_obstacle(console: Any, res: Any) -> None:
    from rich.table import Table

    from .experiments.obstacle import ABLATIONS, PAPER_BASELINES, ranking

    fam = res.family
    t = Table(title=f"Table 2 ({fam} demos): |T - max y| in mm; interpolation T <= "
              f"{res.grid[res.n_interp - 1]:.5f}, extrapolation T >= {res.grid[res.n_interp]:.5f}",
              title_justify="left")
    for col in ("method", "interp ME", "interp SD", "extrap ME", "extrap SD", "own-T ME",
                "own-T max", "fit (s)"):
        t.add_column(col, justify="left" if col == "method" else "right")
    for m in res.methods:
        r = res.table[m]
        t.add_row(m, _mm(r["interp_me"]), _mm(r["interp_sd"]), _mm(r["extrap_me"]),
                  _mm(r["extrap_sd"]), _mm(r["own_me"]), _mm(r["own_max"]),
                  f"{res.fit_times[m]:.2f}")
    console.print(t)
    rk = Table(title=f"Ranking by extrapolation ME ({fam})", title_justify="left")
    rk.add_column("#", justify="right")
    rk.add_column("method")
    rk.add_column("extrap ME (mm)", justify="right")
    for i, (m, v) in enumerate(ranking(res), 1):
        rk.add_row(str(i), m, _mm(v))
    console.print(rk)
    if "GMR1S" in res.table:
        others = [m for m in PAPER_BASELINES + ABLATIONS if m in res.table]
        g = res.table["GMR1S"]["extrap_me"]
        beaten = [m for m in others if not g < res.table[m]["extrap_me"]]
        if others:
            verdict = ("[green]reproduced[/green]" if not beaten else
                       f"[red]not reproduced[/red] (not better than: {', '.join(beaten)})")
            console.print(f"Paper claim 'GMR1S is best in extrapolation' vs {', '.join(others)}: "
                          f"{verdict}")
    v = res.varying
    if v is not None:
        t3 = Table(title=f"Table 3 ({fam} demos): height x1.5 at sample {v.switch_index}, "
                   "|1.5 T_init - max y| in mm", title_justify="left")
        for col in ("method", "ME ours", "SD ours", "ME paper", "SD paper"):
            t3.add_column(col, justify="left" if col == "method" else "right")
        for m in v.methods:
            p = v.paper(m)
            t3.add_row(m, _mm(v.table[m]["me"]), _mm(v.table[m]["sd"]),
                       _mm(p["me"]) if p else "", _mm(p["sd"]) if p else "")
        console.print(t3)
    for m, msg in res.failures.items():
        console.print(f"[red]FAILED[/red] {fam}: {m}: {msg}")
    for m, ws in res.warnings.items():
        for w in ws[:3]:
            console.print(f"[yellow]warning[/yellow] {fam}: {m}: {w}", highlight=False)


def _save_figures(results: list[Any], out_dir: str, jobs: int) -> list[Path]:
    """Write the figures of every family (one worker process per family when ``jobs > 1``)."""
    from .plot import save_obstacle_figures

    if jobs > 1 and len(results) > 1:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_all_start_methods, get_context

        ctx = get_context("fork" if "fork" in get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(results)), mp_context=ctx) as pool:
            maps = list(pool.map(save_obstacle_figures, results, [out_dir] * len(results)))
    else:
        maps = [save_obstacle_figures(r, out_dir) for r in results]
    return [p for m in maps for p in m.values()]


def build_cli() -> Any:
    """Build the click command group of ``tpdmp`` (imports click and rich).

    Returns
    -------
    click.Group
    """
    click, Console = _require()
    from .experiments.obstacle import FAMILIES

    @click.group(help="Task-parameterized DMPs with a mixture of GMMs (Pervez & Lee 2018).")
    def cli() -> None:
        pass

    @cli.group(help="Reproduce the paper's experiments.")
    def bench() -> None:
        pass

    @bench.command("obstacle", help="Variable-height obstacle avoidance (Sect. 6.1, Tables 2-3).")
    @click.option("--family", type=click.Choice([*FAMILIES, "both"]), default="both",
                  show_default=True, help="Synthetic demo family.")
    @click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
                  help="Write all results as JSON here (default: DIR/results.json with --out).")
    @click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
                  help="Directory for the figures (PNG).")
    @click.option("--no-plots", is_flag=True, help="Do not write figures.")
    @click.option("--jobs", type=click.IntRange(min=1), default=min(2, os.cpu_count() or 1),
                  show_default=True, help="Worker processes for fitting.")
    @click.option("--method", "method_names", multiple=True,
                  help="Run only these methods (repeatable); default all.")
    def bench_obstacle(family: str, json_path: str | None, out_dir: str | None, no_plots: bool,
                       jobs: int, method_names: tuple[str, ...]) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        from .experiments.obstacle import PAPER_TABLE3, default_methods, run_families

        t0 = time.perf_counter()
        # wide enough for the tables when the output is not a terminal (rich defaults to 80)
        console = Console(highlight=False, width=None if sys.stdout.isatty() else 110)
        methods = default_methods()
        if method_names:
            unknown = [m for m in method_names if m not in methods]
            if unknown:
                raise click.BadParameter(
                    f"unknown method(s) {unknown}; choose from {list(methods)}",
                    param_hint="--method")
            methods = {m: methods[m] for m in methods if m in method_names}
        fams = list(FAMILIES) if family == "both" else [family]
        err_console = Console(stderr=True)
        # no auto-refresh thread: the runner forks worker processes while the bar is shown
        with Progress("[progress.description]{task.description}", BarColumn(),
                      MofNCompleteColumn(), TimeElapsedColumn(), console=err_console,
                      transient=True, auto_refresh=False) as bar:
            task = bar.add_task("fitting", total=len(fams) * len(methods))
            bar.refresh()

            def progress(done: int, total: int, label: str) -> None:
                bar.update(task, completed=done, total=total, description=f"done: {label}")
                bar.refresh()

            results = run_families(fams, methods, progress=progress, n_jobs=jobs)
        t_fit = time.perf_counter() - t0
        for res in results.values():
            _print_obstacle(console, res)
        written: list[Path] = []
        if out_dir is not None and not no_plots:
            err_console.print("writing figures ...")
            written = _save_figures(list(results.values()), out_dir, jobs)
        if json_path is None and out_dir is not None:
            json_path = str(Path(out_dir) / "results.json")
        runtime = time.perf_counter() - t0
        if json_path is not None:
            payload = {
                "experiment": "obstacle",
                "units": "m",
                "families": {f: r.to_dict() for f, r in results.items()},
                "paper_table3": PAPER_TABLE3,
                "runtime_s": runtime,
                "fit_and_evaluate_s": t_fit,
                "jobs": jobs,
            }
            p = Path(json_path)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps(payload, indent=1, allow_nan=False))
            console.print(f"JSON: {p}")
        if written:
            console.print(f"{len(written)} figures in {out_dir}")
        console.print(f"runtime {runtime:.1f} s (fit and evaluate {t_fit:.1f} s, {jobs} job(s))")

    @cli.group(help="Write synthetic demonstrations.")
    def demos() -> None:
        pass

    @demos.command("obstacle", help="Obstacle demos (docs/method.rst §7.1) as an .npz file.")
    @click.argument("out", type=click.Path(dir_okay=False))
    @click.option("--family", type=click.Choice(list(FAMILIES)), default="bump",
                  show_default=True)
    @click.option("--n-steps", type=click.IntRange(min=2), default=200, show_default=True)
    def demos_obstacle(out: str, family: str, n_steps: int) -> None:
        from .experiments.obstacle import OBSTACLE_TASK_VALUES, obstacle_demos

        d = obstacle_demos(family, OBSTACLE_TASK_VALUES, n_steps)
        np.savez(out, demos=np.array(d), task_params=np.array(OBSTACLE_TASK_VALUES)[:, None])
        Console().print(f"{len(d)} demos, {n_steps} samples each, T = {OBSTACLE_TASK_VALUES} "
                        f"-> {out}")

    @cli.command("fit", help="Fit a TPDMP (GMR1S) to demonstrations and save it.")
    @click.argument("demos_path", metavar="DEMOS.npz", type=click.Path(dir_okay=False))
    @click.option("--task-params", "-t", multiple=True,
                  help="Task parameters of one demo, comma-separated (repeat once per demo); "
                       "default the file's 'task_params'.")
    @click.option("--output", "-o", type=click.Path(dir_okay=False), required=True)
    @click.option("--paper-procedure", is_flag=True,
                  help="Use the paper's procedure (tpdmp.PAPER_PROCEDURE).")
    def fit_cmd(demos_path: str, task_params: tuple[str, ...], output: str,
                paper_procedure: bool) -> None:
        from .model import PAPER_PROCEDURE, TPDMP

        try:
            demos_list, tp = read_demos(demos_path)
            if task_params:
                try:
                    tp = np.array([[float(v) for v in s.split(",")] for s in task_params])
                except ValueError:
                    raise ValueError(f"--task-params must be numbers, got {task_params}") from None
            if tp is None:
                raise ValueError("no task parameters: give --task-params once per demo")
            t0 = time.perf_counter()
            model = TPDMP(**(PAPER_PROCEDURE if paper_procedure else {})).fit(demos_list, tp)
            model.save(output)
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
        Console().print(f"fitted TPDMP on {len(demos_list)} demos in "
                        f"{time.perf_counter() - t0:.2f} s -> {output}")

    @cli.command("generate", help="Generate a trajectory from a saved model.")
    @click.argument("model_path", metavar="MODEL.npz", type=click.Path(dir_okay=False))
    @click.option("--task", "task", required=True,
                  help="Task parameters, comma-separated (e.g. 0.2).")
    @click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None,
                  help="Write t, x0, x1, ... here (default: standard output).")
    @click.option("--n-steps", type=click.IntRange(min=2), default=None)
    @click.option("--duration", type=float, default=None)
    def generate_cmd(model_path: str, task: str, csv_path: str | None, n_steps: int | None,
                     duration: float | None) -> None:
        from .io import load

        try:
            T = np.array([float(v) for v in task.split(",")])
        except ValueError:
            raise click.BadParameter(f"must be comma-separated numbers, got {task!r}",
                                     param_hint="--task") from None
        try:
            model = load(model_path)
            t, x = model.generate(T, n_steps=n_steps, duration=duration)
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
        data = np.column_stack([t, x])
        header = ",".join(["t"] + [f"x{j}" for j in range(x.shape[1])])
        if csv_path is None:
            np.savetxt(sys.stdout, data, delimiter=",", header=header, comments="", fmt="%.9g")
        else:
            np.savetxt(csv_path, data, delimiter=",", header=header, comments="", fmt="%.9g")
            Console(stderr=True).print(f"{t.size} samples -> {csv_path}")

    return cli


def main(argv: list[str] | None = None) -> Any:
    """Entry point of the ``tpdmp`` command."""
    try:
        cli = build_cli()
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    return cli.main(args=argv, prog_name="tpdmp")


if __name__ == "__main__":
    main()
