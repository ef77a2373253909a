"""The ``tpdmp`` command line (the only place in tpdmp that prints).

Commands (``tpdmp COMMAND --help`` for the options)::

    tpdmp bench NAME [--json PATH] [--out DIR] [--no-plots] [--jobs N]
                     [--backend loky|dask] [--scheduler ADDRESS] [--method NAME ...]
                     [experiment options, e.g. obstacle: --family bump|shape|both]
    tpdmp demos obstacle OUT.npz|OUT.csv [--family bump|shape]
    tpdmp demos import BAG... --topic TOPIC -o OUT.csv [--joints A,B] [--frames PARENT,CHILD]
              [--orientation] [--task 0.1 ... | --task-table T.csv | --task-topic TOPIC]
              [--pause-speed V [--pause-duration S]] [--force]
    tpdmp fit DEMOS.npz|DEMOS.csv -o MODEL.npz [--method gmr1s|linear2s|lwr2s|gpr1s|gpr2s|tpgmm]
              [--task-params 0.09 --task-params 0.16] [--goals-as-task auto|yes|no]
              [-K N] [-W N] [--eps E] [-p NAME=VALUE ...] [--align none|dtw]
              [--kinds pose|quaternion|linear,quaternion,...] [--json] [--force]
    tpdmp generate MODEL.npz --task 0.2 [--start X --goal X --duration S --t-end S]
              [-o OUT.csv] [--velocities] [--sd [--sd-kind calibrated|loo|gmr-independent|gmr-full]]
              [--force]
    tpdmp infer MODEL.npz --motion PART.csv [--duration S --goal X --widen W]
              [--uncertainty residual|calibrated] [--json]
    tpdmp inspect MODEL.npz [--json]
    tpdmp plot MODEL.npz|DEMOS -o FIG.png [--task 0.1 --task 0.2] [--kind ...]
              [--uncertainty calibrated|independent|full]
    tpdmp --version

The user-data verbs (demos, fit, generate, infer, inspect, plot) are in :mod:`tpdmp.cli._user`.

``bench NAME`` runs any experiment registered in :mod:`tpdmp.experiments._harness` (one command
per experiment; ``bench obstacle`` is Pervez & Lee (2018) Sect. 6.1: Table 2, the ranking by
extrapolation ME, Table 3 beside the paper's numbers, end-point errors) and prints its tables;
optionally JSON (the harness's result schema) and the experiment's figures.

click and rich are optional dependencies (``pip install -e '.[cli]'``), imported in :func:`main`
and :func:`build_cli`.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from .. import __version__
from ._user import add_user_commands


def _require() -> tuple[Any, Any]:
    try:
        import click
        import rich  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the tpdmp command needs click and rich: pip install -e '.[cli]' in a clone of tpdmp"
        ) from exc
    from rich.console import Console

    return click, Console


def _mm(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{1e3 * v:.2f}"


# ------------------------------------------------------------------------------------------------
# experiments (generic: every experiment registered in tpdmp.experiments._harness)
_NOTE_STYLES = {"ok": "green", "bad": "red", "warn": "yellow", "info": None}


def print_tables(console: Any, tables: list[Any]) -> None:
    """Render :class:`tpdmp.experiments._harness.Table` objects (and their notes) with rich.

    Parameters
    ----------
    console : rich.console.Console
    tables : list of Table
    """
    from rich.table import Table as RichTable

    for t in tables:
        rt = RichTable(title=t.title, title_justify="left")
        for j, col in enumerate(t.columns):
            rt.add_column(col, justify="left" if j == 0 or col == "method" else "right")
        for row in t.rows:
            rt.add_row(*row)
        console.print(rt)
        print_notes(console, t.notes)


def print_notes(console: Any, notes: list[Any]) -> None:
    """Print :class:`tpdmp.experiments._harness.Note` lines, coloured by level.

    Parameters
    ----------
    console : rich.console.Console
    notes : list of Note
    """
    for n in notes:
        console.print(n.text, style=_NOTE_STYLES.get(n.level), markup=False, highlight=False)


def _bench_options(click: Any, exp: Any) -> list[Any]:
    """click options of one experiment: the common ones and the experiment's own."""
    from ..experiments._harness import BACKENDS

    opts = [
        click.Option(["--json", "json_path"], type=click.Path(dir_okay=False), default=None,
                     help="Write all results as JSON here (default: DIR/results.json with --out)."),
        click.Option(["--out", "out_dir"], type=click.Path(file_okay=False), default=None,
                     help="Directory for the figures (PNG) and results.json."),
        click.Option(["--no-plots"], is_flag=True, help="Do not write figures."),
        click.Option(["--jobs"], type=click.IntRange(min=1), default=min(2, os.cpu_count() or 1),
                     show_default=True, help="Worker processes (or local Dask workers)."),
        click.Option(["--backend"], type=click.Choice(list(BACKENDS)), default="loky",
                     show_default=True, help="joblib's loky processes or dask.distributed."),
        click.Option(["--scheduler"], default=None,
                     help="Dask scheduler address (default: a local cluster of --jobs workers)."),
        click.Option(["--method", "method_names"], multiple=True,
                     help="Run only these methods (repeatable); default all."),
    ]
    for o in exp.options:
        kind = click.Choice(list(o.choices)) if o.choices else o.type
        opts.append(click.Option([f"--{o.name.replace('_', '-')}", o.name], default=o.default,
                                 help=o.help, show_default=not o.is_flag, multiple=o.multiple,
                                 is_flag=o.is_flag, type=None if o.is_flag else kind))
    return opts


def _run_bench(click: Any, Console: Any, exp: Any, kw: dict[str, Any]) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from ..experiments._harness import diagnostics, run_experiment, select, write_json

    json_path, out_dir = kw.pop("json_path"), kw.pop("out_dir")
    no_plots, jobs, names = kw.pop("no_plots"), kw.pop("jobs"), kw.pop("method_names")
    backend, scheduler = kw.pop("backend"), kw.pop("scheduler")
    if scheduler is not None and backend != "dask":
        raise click.BadParameter("only with --backend dask", param_hint="--scheduler")
    try:
        methods = select(exp.methods(), list(names))
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--method") from None
    # wide enough for the tables when the output is not a terminal (rich defaults to 80)
    console = Console(highlight=False, width=None if sys.stdout.isatty() else 140)
    err_console = Console(stderr=True)
    t0 = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=err_console,
                  transient=True, auto_refresh=False) as bar:
        task = bar.add_task("preparing demos and jobs", total=None)
        bar.refresh()

        def progress(done: int, total: int, label: str) -> None:
            bar.update(task, completed=done, total=total, description=f"done: {label}")
            bar.refresh()

        try:
            result = run_experiment(exp, methods, kw, n_jobs=jobs, backend=backend,
                                    scheduler=scheduler, progress=progress)
        except (ValueError, OSError) as exc:  # bad input; an unreachable scheduler
            raise click.ClickException(str(exc)) from None
    t_fit = time.perf_counter() - t0
    print_tables(console, result.tables)
    shown = {n.text for t in result.tables for n in t.notes}
    print_notes(console, [n for n in diagnostics(result) if n.text not in shown])
    written: list[Path] = []
    if out_dir is not None and not no_plots and exp.figures is not None:
        err_console.print("writing figures ...")
        written = exp.figures(result, out_dir, jobs)
    if json_path is None and out_dir is not None:
        json_path = str(Path(out_dir) / "results.json")
    runtime = time.perf_counter() - t0
    result.meta.update(runtime_s=runtime, fit_and_evaluate_s=t_fit)
    if json_path is not None:
        console.print(f"JSON: {write_json(result, json_path)}")
    if written:
        console.print(f"{len(written)} figures in {out_dir}")
    console.print(f"runtime {runtime:.1f} s (fit and evaluate {t_fit:.1f} s, {jobs} job(s), "
                  f"{backend})")


def _bench_group(click: Any, Console: Any) -> Any:
    """The ``bench`` group: one sub-command per available experiment, imported when used."""
    from ..experiments._harness import EXPERIMENT_MODULES, available_experiments, get_experiment

    class BenchGroup(click.Group):
        def list_commands(self, ctx: Any) -> list[str]:
            return available_experiments()

        def get_command(self, ctx: Any, name: str) -> Any:
            if name not in EXPERIMENT_MODULES or name not in available_experiments():
                return None
            try:
                exp = get_experiment(name)
            except (ImportError, ValueError) as exc:  # missing extra, or no EXPERIMENT yet
                msg = f"experiment {name!r} is not available: {exc}"

                def unavailable() -> None:
                    raise click.ClickException(msg)

                return click.Command(name, callback=unavailable, help=msg)

            def callback(**kw: Any) -> None:
                _run_bench(click, Console, exp, kw)

            return click.Command(name, callback=callback, params=_bench_options(click, exp),
                                 help=exp.help, short_help=exp.help)

    return BenchGroup("bench", help="Reproduce the paper's experiments "
                      "(tpdmp bench NAME --help for the options).")


def build_cli() -> Any:
    """Build the click command group of ``tpdmp`` (imports click and rich).

    Returns
    -------
    click.Group
    """
    click, Console = _require()

    @click.group(help="Task-parameterized DMPs with a mixture of GMMs (Pervez & Lee 2018).",
                 context_settings={"help_option_names": ["-h", "--help"],
                                   "max_content_width": 100})
    @click.version_option(__version__, "--version", prog_name="tpdmp",
                          message="%(prog)s %(version)s")
    def cli() -> None:
        pass

    cli.add_command(_bench_group(click, Console))

    add_user_commands(cli, click, Console)

    return cli


def main(argv: list[str] | None = None) -> Any:
    """Entry point of the ``tpdmp`` command.

    Exit status 0 on success, 1 on an error (``error: ...`` on standard error, no traceback;
    set ``TPDMP_DEBUG=1`` for one on unexpected errors), 2 on a usage error, 130 on Ctrl-C.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    object
        What the command returns; in practice it exits with ``SystemExit`` and the status above.
    """
    try:
        cli = build_cli()
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    try:
        return cli.main(args=argv, prog_name="tpdmp", standalone_mode=True)
    except BrokenPipeError:  # e.g. `tpdmp generate ... | head`
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the final flush
        raise SystemExit(0) from None
    except Exception as exc:  # noqa: BLE001 - a bug: report it briefly unless debugging
        if os.environ.get("TPDMP_DEBUG"):
            raise
        print(f"error: internal error ({type(exc).__name__}: {exc}); set TPDMP_DEBUG=1 for "
              "the traceback and please report it", file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
