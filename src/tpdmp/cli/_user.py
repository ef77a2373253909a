"""The user-data verbs of the ``tpdmp`` command: ``demos`` (``obstacle``, ``import``), ``fit``,
``generate``, ``infer``, ``inspect``, ``plot`` (part of :mod:`tpdmp.cli`; the only other module
of tpdmp that prints).

Unix conventions: results on standard output (CSV or JSON when asked), messages and errors on
standard error (``error: ...``, no traceback), exit status 0 on success, 1 on an error, 2 on a
usage error; no existing file is overwritten without ``--force`` and the input is never
overwritten. Warnings of the library are shown once each as ``warning: ...`` lines.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

from ..core._registry import CLI_METHODS, WRAPPERS, estimator_class
from ..estimators import _infer
from ..estimators._state import jsonable

#: ``--method`` name -> estimator class name (the registry, :mod:`tpdmp.core._registry`)
METHODS = CLI_METHODS
_METHOD_OF = {v: k for k, v in METHODS.items()}

#: named shortcuts of ``fit`` -> hyper-parameter name
SHORTCUTS = {"n_components": "n_components", "n_input_components": "n_input_components",
             "eps": "eps", "n_basis": "n_basis", "alpha_s": "alpha_s", "spring": "k"}


class CLIError(Exception):
    """An error the command reports as ``error: message`` with exit status 1."""


# ------------------------------------------------------------------------------------------------
# small helpers (no click here: they are unit-testable)
def parse_numbers(text: str, what: str) -> np.ndarray:
    """``'0.1, 0.2'`` -> array([0.1, 0.2]); ``CLIError`` naming ``what`` otherwise."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise CLIError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise CLIError(f"{what} must be finite numbers, got {text!r}")
    return np.array(vals)


def parse_param(text: str) -> tuple[str, Any]:
    """``'name=value'`` with value as JSON (numbers, true/false, null, lists), Python's
    ``True`` / ``False`` / ``None``, or else a string."""
    name, sep, raw = text.partition("=")
    if not sep or not name.strip():
        raise CLIError(f"--param must look like NAME=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = {"True": True, "False": False, "None": None}.get(raw.strip(), raw)
    return name.strip().replace("-", "_"), value


def parse_rows(texts: tuple[str, ...], what: str) -> np.ndarray:
    """Repeated ``--task-params 0.1,0.2`` options -> array (n_rows, n_values), ``CLIError``
    naming ``what`` if the rows differ in length."""
    rows = [parse_numbers(t, what) for t in texts]
    sizes = sorted({r.size for r in rows})
    if len(sizes) > 1:
        raise CLIError(f"every {what} needs the same number of values, got "
                       f"{[r.size for r in rows]} ({', '.join(repr(t) for t in texts)})")
    return np.array(rows)


def check_output(path: str, force: bool, inputs: tuple[str, ...] = ()) -> None:
    """Refuse to overwrite an input, (without ``force``) an existing file, and (even with it) a
    symbolic link, FIFO, device or socket; the directory must exist and be writable. Runs
    *before* any work is done."""
    from ..io import SpecialFileError, check_replaceable

    real = os.path.realpath(path)
    for inp in inputs:
        same = os.path.realpath(inp) == real or (
            os.path.exists(inp) and os.path.exists(path) and os.path.samefile(inp, path))
        if same:
            raise CLIError(f"output {path!r} is the input file; choose another name")
    if os.path.isdir(path):
        raise CLIError(f"output {path!r} is a directory")
    try:
        check_replaceable(path)
    except SpecialFileError as exc:
        raise CLIError(str(exc)) from None
    if os.path.exists(path) and not force:
        raise CLIError(f"output {path!r} exists; use --force to overwrite it")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise CLIError(f"cannot write {path!r}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise CLIError(f"cannot write {path!r}: directory {directory!r} is not writable")


#: ``generate --sd-kind`` -> ``trajectory_uncertainty(kind=..., correlation=...)``
SD_KINDS = {"calibrated": ("calibrated", None), "loo": ("loo", None),
            "gmr-independent": ("gmr", "independent"), "gmr-full": ("gmr", "full")}
#: ``--goals-as-task`` -> ``fit(goal_as_task_param=...)``
GOALS_AS_TASK = {"auto": "auto", "yes": True, "no": False}
#: ``fit --align`` -> ``fit(align=...)`` (:mod:`tpdmp.estimators._align`)
ALIGN = {"none": None, "dtw": "dtw"}


def parse_kinds(text: str) -> str | tuple[str, ...]:
    """``fit --kinds``: ``'pose'``, ``'quaternion'`` or a comma-separated sequence of
    ``linear`` / ``quaternion`` (:class:`tpdmp.estimators.pose.PoseDMP`'s ``kinds``); ``CLIError`` naming
    ``--kinds`` otherwise."""
    from ..estimators.pose import KINDS, LAYOUTS

    value = text.strip()
    if value in LAYOUTS:
        return value
    parts = tuple(k.strip() for k in value.split(","))
    if not all(k in KINDS for k in parts):
        raise CLIError(f"--kinds must be one of {', '.join(sorted(LAYOUTS))} or a comma-separated "
                       f"sequence of {', '.join(sorted(KINDS))} (one per DOF, a quaternion "
                       f"taking 4 columns w,x,y,z), got {text!r}")
    return parts


def build_estimator(method: str, params: dict[str, Any], goals_as_task: str,
                    paper: str | None) -> tuple[Any, dict[str, Any]]:
    """The estimator of ``--method`` with ``params`` and the keyword arguments of its ``fit``."""
    cls = estimator_class(METHODS[method])
    est = cls()
    valid = est.get_params()
    fit_kw: dict[str, Any] = {}
    if paper is not None:
        if method != "gmr1s":
            raise CLIError(f"--{paper.replace('_', '-')} applies to gmr1s only")
        from ..estimators import model

        est.set_params(**(model.PAPER_PROCEDURE if paper == "paper_procedure"
                          else model.PAPER_MODEL))
    if "options" in valid:  # TPDMP: -p NAME=VALUE of an option goes into its options dict
        from ..estimators._options import OPTIONS

        opts = {k: v for k, v in params.items() if k in OPTIONS}
        if opts:
            params = {**{k: v for k, v in params.items() if k not in OPTIONS},
                      "options": {**(est.get_params()["options"] or {}), **opts}}
    unknown = [k for k in params if k not in valid]
    if unknown:
        raise CLIError(f"{', '.join(unknown)}: not a hyper-parameter of {method}; it has "
                       f"{', '.join(sorted(valid))}")
    if "frames" in params:
        raise CLIError("frames cannot be set from the command line")
    est.set_params(**params)
    if goals_as_task not in GOALS_AS_TASK:
        raise CLIError(f"--goals-as-task must be one of {', '.join(GOALS_AS_TASK)}, got "
                       f"{goals_as_task!r}")
    fit_kw["goal_as_task_param"] = GOALS_AS_TASK[goals_as_task]
    return est, fit_kw


#: unit text of the DOFs in ``tpdmp plot`` when neither --units nor --dof-names is given: the
#: demo file stores no units, so the labels say that the values are in the file's own units
PLOT_UNITS = "demo units"


def is_pose(model: Any) -> bool:
    """Whether ``model`` is a :class:`tpdmp.estimators.pose.PoseDMP` (columns of a pose row, not the
    estimator's DOFs)."""
    return type(model).__name__ in WRAPPERS


def _inner(model: Any) -> Any:
    """The fitted estimator: the model itself, or the one a PoseDMP wraps."""
    return model.estimator_ if is_pose(model) else model


def _n_columns(model: Any) -> int:
    """Columns of a motion row: the DOFs, or a PoseDMP's columns (4 per quaternion)."""
    return int(model.start_.shape[0]) if is_pose(model) else int(model.n_dofs_)


def _quaternion_groups(model: Any) -> list[list[str]]:
    """A PoseDMP's quaternion columns (4 names each) and the linear column names, in the
    order of ``kinds_``: one list per entry."""
    names, out, c = _names(model), [], 0
    for k in model.kinds_:
        w = 4 if k == "quaternion" else 1
        out.append(names[c:c + w])
        c += w
    return out


def _names(model: Any) -> list[str]:
    """DOF (column) names saved with the model (from the demo file), else ``x0, x1, ...``;
    a PoseDMP's default: ``x, y, z, qw, qx, qy, qz`` for ``kinds='pose'``, else ``x0, ...`` per
    linear and ``qw, qx, qy, qz`` (several: ``q0w, ...``) per quaternion column."""
    names = getattr(model, "dof_names_", None)
    if names:
        return list(names)
    if not is_pose(model):
        return [f"x{j}" for j in range(model.n_dofs_)]
    from ..estimators.pose import column_names

    return column_names(model.kinds_)


def _dof_headers(model: Any, prefix: str, rot: str) -> list[str]:
    """Headers of per-DOF columns (velocities, sd): ``PREFIX_NAME`` per linear DOF (``NAME``
    for an empty prefix); for a PoseDMP's quaternion three ``ROT[b]_x, _y, _z`` (angular
    velocity or rotation sd, rad)."""
    def head(name: str) -> str:
        return f"{prefix}_{name}" if prefix else name

    if not is_pose(model):
        return [head(n) for n in _names(model)]
    n_q = sum(k == "quaternion" for k in model.kinds_)
    out, b = [], 0
    for k, cols in zip(model.kinds_, _quaternion_groups(model), strict=True):
        if k == "quaternion":
            out += [f"{rot}{'' if n_q == 1 else b}_{a}" for a in "xyz"]
            b += 1
        else:
            out.append(head(cols[0]))
    return out


def _residual_labels(model: Any) -> tuple[list[str], list[str]]:
    """Names and units of ``infer_task``'s per-DOF residual: the column names; for a PoseDMP's
    quaternion ``rot_x, rot_y, rot_z`` (the rotation's components, rad)."""
    heads = _dof_headers(model, "", "rot")
    if not is_pose(model):
        return heads, [""] * len(heads)
    return heads, [" rad" if h.startswith("rot") else "" for h in heads]


def _named(v: Any) -> Any:
    """A callable as its name (a hyper-parameter such as a kernel), anything else as it is."""
    return getattr(v, "__name__", repr(v)) if callable(v) else v


def describe(model: Any) -> dict[str, Any]:
    """What a fitted model learned, as plain data (``tpdmp inspect``).

    For a :class:`tpdmp.estimators.pose.PoseDMP`: ``class`` is ``'PoseDMP'``, ``method`` and
    ``hyper_parameters`` are the wrapped estimator's, ``n_dofs`` counts the columns of a pose
    row (``kinds`` says which are quaternions; ``n_estimator_dofs`` the estimator's), ``start``
    and ``goal`` are poses (the goal: the mean demonstrated one), and the reproduction errors
    are per entry of ``kinds`` (``error_columns``): a linear DOF's largest deviation, a
    quaternion's largest rotation angle (rad).
    """
    name = type(model).__name__
    est = _inner(model)
    est_name = type(est).__name__
    errs = model.reproduction_errors()
    lo, hi = est.task_params_.min(axis=0), est.task_params_.max(axis=0)
    info: dict[str, Any] = {
        "class": name, "method": _METHOD_OF.get(est_name, est_name),
        "hyper_parameters": {k: jsonable(v, _named) for k, v in est.get_params().items()},
        "n_demos": int(est.n_demos_), "n_dofs": _n_columns(model),
        "n_task_dims": int(est.n_task_dims_), "n_steps": int(est.n_steps_),
        "duration": float(est.duration_),
        "task_params": est.task_params_.tolist(),
        "demonstrated_task_range": {"min": lo.tolist(), "max": hi.tolist()},
        "dof_names": _names(model),
        "start": model.start_.tolist(), "goal": est.goal_.tolist(),
        "learns_goal": bool(getattr(est, "learns_goal_", False)),
        "align": getattr(est, "align_", None),
        "reproduction_errors": {
            "per_demo_max": errs.max(axis=1).tolist(), "per_demo_and_dof": errs.tolist(),
            "error_columns": _names(model),
            "units": "max |x(t) - x_demo(t)|, in the demonstrations' units"},
    }
    if is_pose(model):
        groups = _quaternion_groups(model)
        info.update(kinds=list(model.kinds_), n_estimator_dofs=int(est.n_dofs_),
                    goal=model.goal_.tolist())
        info["reproduction_errors"].update(
            error_columns=[",".join(c) if k == "quaternion" else c[0]
                           for k, c in zip(model.kinds_, groups, strict=True)],
            per_demo_max=describe_errors(model, errs),
            units="linear DOFs: max |x(t) - x_demo(t)| in the demonstrations' units; "
                  "quaternions: the largest rotation angle to the demo (rad)")
    if est_name == "TPDMP":
        info["learned"] = {
            "n_components": int(est.n_components_),
            "n_input_components": int(est.n_input_components_),
            "daem_betas": [float(b) for b in est.trace_.betas],
            "daem_iterations": [int(n) for n in est.trace_.n_iter],
        }
    return info


def describe_demos(ds: Any) -> dict[str, Any]:
    """What a demo file holds, as plain data (``tpdmp inspect`` of a demo file)."""
    tp = ds.task_params
    return {
        "kind": "demo file", "n_demos": len(ds.demos), "n_dofs": int(ds.demos[0].shape[1]),
        "n_task_dims": None if tp is None else int(tp.shape[1]),
        "dof_names": list(ds.dof_names),
        "n_samples": [int(d.shape[0]) for d in ds.demos],
        "durations": None if ds.times is None else [float(t[-1] - t[0]) for t in ds.times],
        "task_params": None if tp is None else tp.tolist(),
        "goals": None if ds.goals is None else ds.goals.tolist(),
    }


def load_model_or_demos(path: str) -> tuple[Any, Any]:
    """``(model, None)`` for a model file, ``(None, DemoSet)`` for a demo file (``.npz`` without
    tpdmp metadata, or CSV); the model file's error for a broken model file."""
    from ..io import ModelFileError, load, read_demos

    try:
        return load(path), None
    except ModelFileError as exc:
        if "no tpdmp metadata" not in str(exc) and "not an .npz" not in str(exc):
            raise
    return None, read_demos(path)


@contextmanager
def reported_warnings(echo: Callable[[str], None]) -> Iterator[None]:
    """Collect the warnings of a command and show each distinct one once (no source line)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            seen = set()
            for w in caught:
                msg = f"warning: {w.category.__name__}: {w.message}"
                if msg not in seen:
                    seen.add(msg)
                    echo(msg)


def write_csv(path: str | None, header: list[str], data: np.ndarray,
              exact: tuple[int, ...] = ()) -> None:
    """CSV to ``path`` (atomically) or standard output: 9 significant digits, the columns
    ``exact`` (indices) with 17, which read back as the same doubles (a pose's quaternions keep
    their unit norm to rounding)."""
    from ..io import atomic_write

    fmt = ["{:.17g}" if j in exact else "{:.9g}" for j in range(len(header))]
    lines = [",".join(header)] + [",".join(f.format(v) for f, v in zip(fmt, row, strict=True))
                                  for row in data]
    text = "\n".join(lines) + "\n"
    if path is None:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        atomic_write(path, lambda fh: fh.write(text.encode()))



def read_motion(path: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The observed part of a motion for ``tpdmp infer``: a CSV file with a time column (``t``,
    ``time`` or ``timestamp``) and one column per DOF, the layout ``tpdmp generate`` writes
    (without ``--velocities`` / ``--sd``); a ``demo`` column, if present, must hold one demo.
    Returns ``(times (n,), positions (n, n_dofs), column names)``."""
    from ..io import DemoFileError, _csv_records, _read_demo_csv, _read_text, open_input

    with open_input(path, "motion file", DemoFileError) as fh:
        text = _read_text(fh, repr(path), CLIError, "is not a UTF-8 CSV file")
    first = next(_csv_records(text, repr(path)), None)
    if first is not None and "demo" not in [h.strip() for h in first[1]]:
        # one motion: add the demo column (the header is the first record, on line first[0])
        text = "\n".join(
            ln if not ln.strip() or ln.lstrip().startswith("#")
            else ("demo," if i == first[0] else "0,") + ln
            for i, ln in enumerate(text.splitlines(), start=1))
    ds = _read_demo_csv(text, repr(path))
    if not ds.demos:
        raise CLIError(f"{path!r} has no samples")
    if len(ds.demos) != 1:
        raise CLIError(f"{path!r} holds {len(ds.demos)} demos; --motion takes one motion")
    if ds.times is None:
        raise CLIError(f"{path!r} has no time column (t, time or timestamp)")
    return ds.times[0], ds.demos[0], list(ds.dof_names)


def _finite_or_none(values: Any) -> Any:
    """Nested lists of floats with infinities as None (JSON has no infinity)."""
    return jsonable(np.asarray(values, dtype=float).tolist(),
                    lambda v: None if isinstance(v, float) and not math.isfinite(v) else v)


# ------------------------------------------------------------------------------------------------
class _Kit(NamedTuple):
    """What every command of this module shares: click, the error and warning reporting, the
    ``-o/--output`` and ``--force`` options and the rich console class."""

    click: Any
    note: Callable[[str], None]
    run: Callable[[Callable[[], None]], None]
    output: Any
    force: Any
    console_cls: Any


def _kit(click: Any, console_cls: Any) -> _Kit:
    """The shared pieces of the commands (:class:`_Kit`)."""
    def note(msg: str) -> None:
        click.echo(msg, err=True)

    def run(fn: Callable[[], None]) -> None:
        """Library errors -> ``error: ...`` (exit 1), warnings shown once each."""
        from ..io import DemoFileError, ModelFileError

        with reported_warnings(note):
            try:
                fn()
            except (CLIError, DemoFileError, ModelFileError, ValueError) as exc:
                raise click.ClickException(str(exc)) from None
            except ImportError as exc:
                raise click.ClickException(f"{exc} (install the extra it names)") from None
            except BrokenPipeError:  # `tpdmp inspect --json ... | head`: tpdmp.cli.main exits 0
                raise
            except OSError as exc:
                where = f" {exc.filename!r}" if exc.filename else ""
                raise click.ClickException(f"cannot write or read{where}: "
                                           f"{exc.strerror or exc}") from None

    output = click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
                          help="File to write.")
    force = click.option("--force", is_flag=True, help="Overwrite an existing output file.")
    return _Kit(click, note, run, output, force, console_cls)


def add_user_commands(cli: Any, click: Any, console_cls: Any) -> None:
    """Add ``demos``, ``fit``, ``generate``, ``infer``, ``inspect`` and ``plot`` to the click
    group (one function per command, in this order)."""
    kit = _kit(click, console_cls)
    for add in (_add_demos, _add_fit, _add_generate, _add_infer, _add_inspect, _add_plot):
        add(cli, kit)


def _add_demos(cli: Any, kit: _Kit) -> None:
    """``demos obstacle`` and ``demos import``: write a demo file."""
    click, note, run, output, force = kit.click, kit.note, kit.run, kit.output, kit.force

    @cli.group(help="Write a demo file for `tpdmp fit`: synthetic demonstrations (obstacle) or "
               "demonstrations imported from ROS bags (import).")
    def demos() -> None:
        pass

    @demos.command("obstacle", short_help="The obstacle demos of the paper (Sect. 6.1).",
                   help="The obstacle demos of the paper's Sect. 6.1 (two bumps of "
                   "heights 0.0903 and 0.1598) as .npz, or .csv if OUT ends in .csv.")
    @click.argument("out", type=click.Path(dir_okay=False))
    @click.option("--family", type=click.Choice(["bump", "shape"]), default="bump",
                  show_default=True)
    @click.option("--n-steps", type=click.IntRange(min=3), default=200, show_default=True)
    @force
    def demos_obstacle(out: str, family: str, n_steps: int, force: bool) -> None:
        def go() -> None:
            from ..experiments.obstacle import OBSTACLE_TASK_VALUES, obstacle_demos
            from ..io import write_demos

            check_output(out, force)
            d = obstacle_demos(family, OBSTACLE_TASK_VALUES, n_steps)
            write_demos(out, d, np.array(OBSTACLE_TASK_VALUES)[:, None], dof_names=["x", "y"])
            note(f"{len(d)} demos, {n_steps} samples each, T = {list(OBSTACLE_TASK_VALUES)} "
                 f"-> {out}")
        run(go)

    @demos.command("import", short_help="Demonstrations from ROS bags (ROS 1, ROS 2 sqlite3 / "
                   "MCAP).",
                   help="Read demonstrations from the ROS bags BAG... (ROS 1 .bag files, ROS 2 "
                   "bag directories, sqlite3 or MCAP; extra 'bags': pip install 'tpdmp[bags]') "
                   "and write them as a demo file (.csv, or .npz) for `tpdmp fit`. One demo per "
                   "bag, or one per motion between pauses with --pause-speed. TOPIC is a "
                   "sensor_msgs/JointState, geometry_msgs/PoseStamped or tf2_msgs/TFMessage "
                   "topic; time stamps come from the message headers. The rules are those of "
                   "tpdmp.io.read_bag.")
    @click.argument("bags", metavar="BAG...", nargs=-1, required=True, type=click.Path())
    @click.option("--topic", required=True, help="Topic of the motion (e.g. /joint_states).")
    @click.option("--joints", help="JointState: the joints, comma-separated, in column order "
                  "(default: the first message's).")
    @click.option("--frames", help="TF (required): PARENT,CHILD; the child's pose in the parent.")
    @click.option("--orientation", is_flag=True, help="PoseStamped / TF: also the quaternion as "
                  "4 plain columns qw,qx,qy,qz.")
    @click.option("--task", "tasks", multiple=True, help="Task parameters of one demo, "
                  "comma-separated; repeat once per demo, in order.")
    @click.option("--task-table", type=click.Path(dir_okay=False), help="CSV of task parameters: "
                  "columns bag, optional part, T / task... .")
    @click.option("--task-topic", help="Topic of each bag with the task parameters (Float64, "
                  "Float64MultiArray, Point(Stamped), Vector3(Stamped), Pose(Stamped)).")
    @click.option("--pause-speed", type=float, help="Split each bag at pauses: speed below this "
                  "(position units per second) ...")
    @click.option("--pause-duration", type=float, default=0.5, show_default=True,
                  help="... for at least this many seconds (also the shortest motion kept).")
    @output
    @force
    def demos_import(bags: tuple[str, ...], topic: str, joints: str | None, frames: str | None,
                     orientation: bool, tasks: tuple[str, ...], task_table: str | None,
                     task_topic: str | None, pause_speed: float | None, pause_duration: float,
                     output: str, force: bool) -> None:
        def go() -> None:
            from ..io import read_bag, write_demos

            check_output(output, force, bags + ((task_table,) if task_table else ()))
            ds = read_bag(list(bags), topic,
                          joints=None if joints is None else joints.split(","),
                          frames=None if frames is None else frames.split(","),
                          orientation=orientation,
                          task_params=parse_rows(tasks, "--task") if tasks else None,
                          task_table=task_table, task_topic=task_topic,
                          pause_speed=pause_speed, pause_duration=pause_duration)
            write_demos(output, ds.demos, ds.task_params, times=ds.times,
                        dof_names=ds.dof_names)
            n_t = 0 if ds.task_params is None else ds.task_params.shape[1]
            note(f"{len(ds.demos)} demos from {len(bags)} bag(s), topic {topic}, columns "
                 f"{','.join(ds.dof_names)}, {n_t} task dim(s) -> {output}")
        run(go)


def _kinds_option(ctx: Any, param: Any, value: str | None) -> Any:
    """click callback of ``fit --kinds``: a bad value is a usage error (exit status 2)."""
    if value is None:
        return None
    try:
        return parse_kinds(value)
    except CLIError as exc:
        import click

        raise click.BadParameter(str(exc), ctx=ctx, param=param) from None


def _looks_like_pose(names: list[str]) -> bool:
    """Whether four consecutive columns are named ``qw, qx, qy, qz`` (a hint only: the
    orientation is learned as one only when declared with ``--kinds``)."""
    low = [n.strip().lower() for n in names]
    return any(low[j:j + 4] == ["qw", "qx", "qy", "qz"] for j in range(len(low) - 3))


def describe_errors(model: Any, errs: np.ndarray) -> dict[str, Any]:
    """A PoseDMP's reproduction errors (n_demos, n_kinds) as the worst per demo of its linear
    DOFs and of its quaternions (rad); None for a kind it does not have."""
    quat = [i for i, k in enumerate(model.kinds_) if k == "quaternion"]
    lin = [i for i, k in enumerate(model.kinds_) if k == "linear"]
    return {"linear": errs[:, lin].max(axis=1).tolist() if lin else None,
            "quaternion": errs[:, quat].max(axis=1).tolist() if quat else None}


def _add_fit(cli: Any, kit: _Kit) -> None:
    """``fit``: fit an estimator to a demo file and save it."""
    click, note, run, output, force = kit.click, kit.note, kit.run, kit.output, kit.force

    @cli.command("fit", short_help="Fit a model to demonstrations (.npz or .csv) and save it.",
                 help="Fit a model to the demonstrations in DEMOS (.npz or .csv, see the README "
                 "for the layout) and save it to OUTPUT (.npz). Hyper-parameters: the named "
                 "options below or --param NAME=VALUE for any constructor argument of the "
                 "method (e.g. -p projection=true -p betas=[0.5,1]).")
    @click.argument("demos_path", metavar="DEMOS", type=click.Path(dir_okay=False))
    @output
    @click.option("--method", "-m", type=click.Choice(list(METHODS)), default="gmr1s",
                  show_default=True, help="gmr1s = the paper's TPDMP; the others are baselines.")
    @click.option("--task-params", "-t", multiple=True,
                  help="Task parameters of one demo, comma-separated; repeat once per demo "
                       "(default: the file's).")
    @click.option("--goals-as-task", type=click.Choice(list(GOALS_AS_TASK)), default="auto",
                  is_flag=False, flag_value="yes", show_default=True,
                  help="Learn the goal from the task parameters (yes; alone: yes), use the "
                       "mean demonstrated goal (no), or decide from the demos (auto: learned "
                       "when their goals differ by more than 0.5 % of a DOF's range).")
    @click.option("-K", "--n-components", help="gmr1s: components per demo GMM (int or auto).")
    @click.option("-W", "--n-input-components", help="gmr1s: IDGMM components (int or auto).")
    @click.option("--eps", type=float, help="gmr1s, tpgmm: eigenvalue floor.")
    @click.option("--n-basis", type=int, help="Two-step baselines: RBFs per DOF.")
    @click.option("--alpha-s", type=float, help="DMP canonical decay.")
    @click.option("--spring", type=float, help="DMP spring constant k.")
    @click.option("--param", "-p", "params", multiple=True, metavar="NAME=VALUE",
                  help="Any hyper-parameter (value as JSON, else a string); repeatable.")
    @click.option("--paper-procedure", is_flag=True,
                  help="gmr1s: the paper's model and procedure (tpdmp.PAPER_PROCEDURE).")
    @click.option("--paper-model", is_flag=True,
                  help="gmr1s: the paper's model with the library's procedure (PAPER_MODEL).")
    @click.option("--align", type=click.Choice(list(ALIGN)), default="none", show_default=True,
                  help="Temporal alignment of repeated recordings (demos with one task value): "
                       "dtw re-times each group's recordings onto their mean timing law before "
                       "their mean (fit(..., align='dtw'); docs/trust.md).")
    @click.option("--kinds", callback=_kinds_option,
                  help="Learn unit-quaternion orientations (tpdmp.estimators.pose.PoseDMP around the "
                       "method): 'pose' (columns x,y,z,qw,qx,qy,qz), 'quaternion' (qw,qx,qy,qz) "
                       "or a comma-separated sequence of linear / quaternion (a quaternion takes "
                       "4 columns w,x,y,z). Default: every column a plain DOF.")
    @click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
    @force
    def fit_cmd(demos_path: str, output: str, method: str, task_params: tuple[str, ...],
                goals_as_task: str, params: tuple[str, ...], paper_procedure: bool,
                paper_model: bool, align: str, kinds: Any, as_json: bool, force: bool,
                **shortcuts: Any) -> None:
        def go() -> None:
            from ..io import read_demos

            check_output(output, force, (demos_path,))
            if paper_procedure and paper_model:
                raise CLIError("--paper-procedure and --paper-model exclude each other")
            given = dict(parse_param(p) for p in params)
            for opt, value in shortcuts.items():
                if value is not None:
                    if opt in ("n_components", "n_input_components") and value != "auto":
                        try:
                            value = int(value)
                        except ValueError:
                            raise CLIError(f"--{opt.replace('_', '-')} must be an integer or "
                                           f"'auto', got {value!r}") from None
                    given[SHORTCUTS[opt]] = value
            paper = ("paper_procedure" if paper_procedure else
                     "paper_model" if paper_model else None)
            est, fit_kw = build_estimator(method, given, goals_as_task, paper)
            fit_kw["align"] = ALIGN[align]
            ds = read_demos(demos_path)
            tp = ds.task_params
            if task_params:
                tp = parse_rows(task_params, "--task-params")
            if tp is None:
                raise CLIError(f"{demos_path!r} has no task parameters: give --task-params once "
                               "per demo")
            model = est
            if kinds is not None:
                from ..estimators.pose import PoseDMP

                model = PoseDMP(est, kinds=kinds)
                model.dof_names_ = list(ds.dof_names)  # its warnings name the file's columns
            elif _looks_like_pose(ds.dof_names):
                note("note: the columns qw,qx,qy,qz are learned as 4 plain DOFs; --kinds pose "
                     "learns them as an orientation (unit quaternions)")
            t0 = time.perf_counter()
            model.fit(ds.demos, tp, times=ds.times, goals=ds.goals, **fit_kw)
            seconds = time.perf_counter() - t0
            model.dof_names_ = list(ds.dof_names)  # saved with the model (CSV and plot labels)
            model.save(output)
            est = _inner(model)
            errs = model.reproduction_errors()
            if is_pose(model):
                per = describe_errors(model, errs)
                worst = "; ".join(f"{k} {max(v):.4g}" + (" rad" if k == "quaternion" else "")
                                  for k, v in per.items() if v is not None)
                json_errs: Any = per
            else:
                worst, json_errs = f"{errs.max():.4g}", errs.max(axis=1).tolist()
            if as_json:
                print(json.dumps({"output": output, "method": method, "fit_seconds": seconds,
                                  "n_demos": est.n_demos_, "n_dofs": _n_columns(model),
                                  "align": fit_kw["align"],
                                  "kinds": None if kinds is None else list(model.kinds_),
                                  "reproduction_errors": json_errs}))
            n_rec = len(est.groups_)
            groups = (f" (the means of {n_rec} recordings with repeated task values"
                      f"{', aligned by DTW' if fit_kw['align'] else ''})"
                      if n_rec > est.n_demos_ else "")
            what = (f"{type(est).__name__}" if not is_pose(model)
                    else f"PoseDMP of {type(est).__name__}, kinds {','.join(model.kinds_)}")
            note(f"fitted {method} ({what}) on {est.n_demos_} demos{groups} x "
                 f"{_n_columns(model)} {'columns' if is_pose(model) else 'DOFs'} in "
                 f"{seconds:.2f} s; worst reproduction error "
                 f"{worst} -> {output}")
        run(go)


def _add_generate(cli: Any, kit: _Kit) -> None:
    """``generate``: a motion for new task parameters, as CSV."""
    click, note, run, force = kit.click, kit.note, kit.run, kit.force

    @cli.command("generate", short_help="Generate a motion for new task parameters (CSV).",
                 help="Generate a motion from the model in MODEL for new task parameters and "
                 "write it as CSV (t, x0, x1, ...; with --velocities also v0, v1, ...) to "
                 "OUTPUT or standard output.")
    @click.argument("model_path", metavar="MODEL", type=click.Path(dir_okay=False))
    @click.option("--task", required=True, multiple=True,
                  help="Task parameters, comma-separated (e.g. 0.2); give it once.")
    @click.option("--start", help="Start position, comma-separated (default: the demos').")
    @click.option("--goal", help="Goal position, comma-separated (default: learned / demos').")
    @click.option("--duration", type=float, help="Duration (default: the demos').")
    @click.option("--t-end", type=float, help="Continue the rollout up to this time.")
    @click.option("--n-steps", type=click.IntRange(min=2), help="Samples over the duration.")
    @click.option("--velocities", is_flag=True, help="Also write the velocities.")
    @click.option("-o", "--output", "--csv", "out", type=click.Path(dir_okay=False),
                  help="CSV file to write (default: standard output).")
    @click.option("--dof-names", help="Column names of the DOFs, comma-separated.")
    @click.option("--sd", "with_sd", is_flag=True,
                  help="Also write sd_NAME columns: the standard deviation of each position, "
                       "by default of the calibrated predictive band (every method; "
                       "tpdmp.estimators.uncertainty.trajectory_uncertainty).")
    @click.option("--sd-kind", type=click.Choice(list(SD_KINDS)),
                  help="With --sd: 'calibrated' (default); 'loo', the same band without its "
                       "growth outside the demonstrated set (linear in the distance); or the GMR "
                       "variance of the forcing term with independent or fully correlated steps "
                       "(gmr1s only; not a predictive band).")
    @force
    def generate_cmd(model_path: str, task: tuple[str, ...], start: str | None, goal: str | None,
                     duration: float | None, t_end: float | None, n_steps: int | None,
                     velocities: bool, out: str | None, dof_names: str | None, with_sd: bool,
                     sd_kind: str | None, force: bool) -> None:
        def go() -> None:
            if out is not None:
                check_output(out, force, (model_path,))
            if len(task) > 1:
                raise CLIError(f"--task given {len(task)} times ({', '.join(map(repr, task))}); "
                               "give it once, with the values of all task dims comma-separated")
            if sd_kind is not None and not with_sd:
                raise CLIError("--sd-kind applies only with --sd")
            band_kind, correlation = SD_KINDS[sd_kind or "calibrated"]
            if with_sd and t_end is not None:
                raise CLIError("--sd covers the motion up to its duration: it cannot be combined "
                               "with --t-end")
            from ..io import load

            T = parse_numbers(task[0], "--task")
            model = load(model_path)
            if with_sd:
                from ..estimators.uncertainty import check_supported

                check_supported(_inner(model), band_kind)
            kw: dict[str, Any] = {"duration": duration, "t_end": t_end, "n_steps": n_steps}
            if start is not None:
                kw["start"] = parse_numbers(start, "--start")
            if goal is not None:
                kw["goal"] = parse_numbers(goal, "--goal")
            if "t_end" in kw and kw["t_end"] is None:
                del kw["t_end"]
            n_cols = _n_columns(model)
            names = dof_names.split(",") if dof_names else _names(model)
            if len(names) != n_cols:
                raise CLIError(f"--dof-names needs {n_cols} names, got {len(names)}")
            if dof_names:
                model.dof_names_ = names  # the headers of the columns below (not saved)
            res = model.generate(T, return_velocities=velocities, **kw)
            header = ["t", *names] + (_dof_headers(model, "v", "omega") if velocities else [])
            if with_sd:
                if is_pose(model):
                    _, _, sd = model.trajectory_uncertainty(
                        T, kw.get("start"), kw.get("goal"), duration, n_steps, kind=band_kind,
                        correlation=correlation)
                else:
                    from ..estimators.uncertainty import trajectory_uncertainty

                    _, _, sd = trajectory_uncertainty(
                        model, T, kw.get("start"), kw.get("goal"), duration, n_steps,
                        correlation=correlation, kind=band_kind)
                res = (*res, sd)
                header += _dof_headers(model, "sd", "sd_rot")
            dup = sorted({h for h in header if header.count(h) > 1})
            if dup:
                raise CLIError(f"--dof-names gives the CSV duplicate columns {dup} (the time "
                               "column is 't', velocities 'v_NAME')")
            exact: tuple[int, ...] = ()
            if is_pose(model):  # the quaternion columns (after t)
                cols = np.cumsum([0] + [4 if k == "quaternion" else 1 for k in model.kinds_])
                exact = tuple(1 + j for k, c in zip(model.kinds_, cols, strict=False)
                              if k == "quaternion" for j in range(int(c), int(c) + 4))
            write_csv(out, header, np.column_stack(res), exact)
            if out is not None:
                note(f"{res[0].size} samples -> {out}")
        run(go)


def _add_infer(cli: Any, kit: _Kit) -> None:
    """``infer``: the task parameters of a motion in progress."""
    click, note, run = kit.click, kit.note, kit.run

    @cli.command("infer", short_help="Infer the task parameters of a motion in progress.",
                 help="Infer the task parameters T of a motion in progress from its first part "
                 "in MOTION_FILE (--motion: CSV with a time column and one column per DOF, as "
                 "`tpdmp generate` writes it; the motion starts at its first row): the T whose "
                 "motion from the model in MODEL explains the part best (least squares), and "
                 "its standard deviation.")
    @click.argument("model_path", metavar="MODEL", type=click.Path(dir_okay=False))
    @click.option("--motion", "motion_path", required=True, type=click.Path(dir_okay=False),
                  help="CSV of the observed part of the motion.")
    @click.option("--duration", type=float, help="Duration of the whole motion (default: the "
                  "demos').")
    @click.option("--goal", help="Goal of the motion, comma-separated, if known (default: the "
                  "one the model aims at for each T).")
    @click.option("--widen", type=float, default=0.5, show_default=True,
                  help="Search the demonstrated task range widened by this many spreads.")
    @click.option("--uncertainty", type=click.Choice(list(_infer.UNCERTAINTIES)),
                  default=_infer.UNCERTAINTIES[0], show_default=True,
                  help="sd from the residual plus the calibrated band's model error (its "
                       "first use refits the model once per demo), or from the residual alone.")
    @click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
    def infer_cmd(model_path: str, motion_path: str, duration: float | None, goal: str | None,
                  widen: float, uncertainty: str, as_json: bool) -> None:
        def go() -> None:
            from ..io import load

            model = load(model_path)
            if not hasattr(model, "infer_task"):
                raise CLIError(f"{_METHOD_OF.get(type(model).__name__, type(model).__name__)} "
                               "models do not infer task parameters (the DMP estimators do)")
            t, x, _ = read_motion(motion_path)
            if x.shape[1] != _n_columns(model):
                raise CLIError(f"{motion_path!r} has {x.shape[1]} DOF column(s), the model "
                               f"{_n_columns(model)} ({', '.join(_names(model))})")
            g = None if goal is None else parse_numbers(goal, "--goal")
            est = model.infer_task(t, x, duration=duration, goal=g, widen=widen,
                                   uncertainty=uncertainty)
            info = {"task_params": est.task_params.tolist(), "sd": _finite_or_none(est.sd),
                    "cov": _finite_or_none(est.cov),
                    "residual_rms": est.residual_rms.tolist(),
                    "residual_rms_names": _residual_labels(model)[0], "n_used": est.n_used,
                    "observed_seconds": float(t[-1] - t[0]),
                    "duration": float(_inner(model).duration_ if duration is None
                                      else duration),
                    "distance": est.distance, "converged": est.converged, "path": est.path,
                    "identifiable": est.identifiable.tolist(), "uncertainty": uncertainty}
            if as_json:
                print(json.dumps(info, indent=1, allow_nan=False))
                return
            vals = ", ".join(f"{v:.6g} +- {s:.3g}" for v, s in zip(
                est.task_params, est.sd, strict=True))
            print(f"T = {vals} (1 sd, {uncertainty})")
            names, units = _residual_labels(model)
            rms = ", ".join(f"{n} {v:.3g}{u}" for n, u, v in zip(names, units, est.residual_rms,
                                                                 strict=True))
            print(f"from {est.n_used} samples, {info['observed_seconds']:.4g} s of a "
                  f"{info['duration']:.4g} s motion; distance from the demonstrated task "
                  f"parameters {est.distance:.3g} spreads; residual rms {rms}")
            if not est.converged:
                note("warning: the search did not converge; the estimate may be poor")
            if not est.identifiable.all():
                dims = ", ".join(str(d) for d in np.flatnonzero(~est.identifiable))
                note(f"warning: the observed part does not determine task dimension(s) {dims}; "
                     "there the estimate is the demos' mean")
        run(go)


def _add_inspect(cli: Any, kit: _Kit) -> None:
    """``inspect``: what a model learned, or what a demo file holds."""
    click, run, console_cls = kit.click, kit.run, kit.console_cls

    @cli.command("inspect", short_help="Show what a saved model learned (or a demo file holds).",
                 help="Show what the model in MODEL learned: method, hyper-parameters, sizes, "
                 "the demonstrated task range, and how far it reproduces each demonstration. "
                 "For a demo file (.npz or .csv): its demos, DOFs and task parameters.")
    @click.argument("model_path", metavar="MODEL", type=click.Path(dir_okay=False))
    @click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
    def inspect_cmd(model_path: str, as_json: bool) -> None:
        def go() -> None:
            from rich.table import Table

            model, ds = load_model_or_demos(model_path)
            out = console_cls(highlight=False, width=None if sys.stdout.isatty() else 110)
            if ds is not None:
                dinfo = describe_demos(ds)
                if as_json:
                    print(json.dumps(dinfo, indent=1, allow_nan=False))
                    return
                dims = ("no task parameters" if dinfo["n_task_dims"] is None
                        else f"{dinfo['n_task_dims']} task dim(s)")
                out.print(f"{model_path}: a demo file (not a model), {dinfo['n_demos']} demos x "
                          f"{dinfo['n_dofs']} DOFs ({', '.join(dinfo['dof_names'])}), {dims}"
                          f"{', goals given' if dinfo['goals'] is not None else ''}",
                          markup=False)
                t = Table(title="demonstrations", title_justify="left")
                for c in ("demo", "samples", "duration (s)", "task parameters"):
                    t.add_column(c, justify="left" if c == "task parameters" else "right")
                for o, n in enumerate(dinfo["n_samples"]):
                    dur = "1 (no times)" if dinfo["durations"] is None else \
                        f"{dinfo['durations'][o]:.4g}"
                    T = "-" if ds.task_params is None else \
                        ", ".join(f"{v:.5g}" for v in ds.task_params[o])
                    t.add_row(str(o), str(n), dur, T)
                out.print(t)
                return
            info = describe(model)
            if as_json:
                print(json.dumps(info, indent=1, allow_nan=False))
                return
            pose = "kinds" in info
            kind = (f"PoseDMP of {info['method']}, kinds {','.join(info['kinds'])}" if pose
                    else f"{info['method']} ({info['class']})")
            out.print(f"{model_path}: {kind}, {info['n_demos']} demos x {info['n_dofs']} "
                      f"{'columns' if pose else 'DOFs'}, {info['n_task_dims']} task dim(s), "
                      f"{info['n_steps']} samples over {info['duration']:.4g} s", markup=False)
            rng = info["demonstrated_task_range"]
            out.print(f"demonstrated task range: {rng['min']} .. {rng['max']}; learns goal: "
                      f"{info['learns_goal']}; alignment: {info['align'] or 'none'}",
                      markup=False)
            if "learned" in info:
                ln = info["learned"]
                out.print(f"K = {ln['n_components']}, W = {ln['n_input_components']}, DAEM "
                          f"iterations per beta {ln['daem_iterations']}", markup=False)
            t = Table(title="reproduction of each demo at its own task parameters "
                      "(max |error| per DOF" + ("; quaternions: max rotation angle, rad)"
                                                if pose else ")"), title_justify="left")
            t.add_column("demo", justify="right")
            t.add_column("task parameters")
            for name in info["reproduction_errors"]["error_columns"]:
                t.add_column(name, justify="right")
            per = info["reproduction_errors"]["per_demo_and_dof"]
            for o, (T, e) in enumerate(zip(info["task_params"], per, strict=True)):
                t.add_row(str(o), ", ".join(f"{v:.5g}" for v in T), *[f"{v:.4g}" for v in e])
            out.print(t)
            hp = ", ".join(f"{k}={v}" for k, v in info["hyper_parameters"].items())
            out.print(f"hyper-parameters: {hp}", markup=False)
        run(go)


def _add_plot(cli: Any, kit: _Kit) -> None:
    """``plot``: demos, reproductions or generated motions as a figure."""
    click, note, run, output, force = kit.click, kit.note, kit.run, kit.output, kit.force

    @cli.command("plot", short_help="Plot demos, reproductions or generated motions (PNG/PDF/SVG).",
                 help="Plot FILE: for a demo file its demonstrations; for a model its "
                 "reproductions of the demos or, with --task (repeatable), the motions it "
                 "generates for those task values. One time plot per DOF and the path for 2-3 "
                 "DOFs. A pose model (fit --kinds) or a pose demo file (--kinds) is drawn as "
                 "its positions and, per quaternion, the rotation vector from the mean "
                 "demonstrated start orientation (rad; bands propagated to it), with the path "
                 "of x, y, z. The format follows the extension of OUTPUT (png, pdf, svg).")
    @click.argument("path", metavar="FILE", type=click.Path(dir_okay=False))
    @output
    @click.option("--task", "tasks", multiple=True, help="Task values of a generated motion, "
                  "comma-separated; repeat for several motions.")
    @click.option("--kind", type=click.Choice(["auto", "demos", "reproductions", "generated"]),
                  default="auto", show_default=True)
    @click.option("--uncertainty",
                  type=click.Choice(["none", "calibrated", "independent", "full"]),
                  default="none", show_default=True,
                  help="+-2 sd bands around generated motions (--task): 'calibrated', the "
                       "predictive band (every method); 'independent' / 'full', the GMR "
                       "variance of the forcing term (gmr1s only; not a predictive band, it "
                       "does not grow outside the demonstrated range). The title says which. "
                       "Refused where it does not apply.")
    @click.option("--duration", type=float, help="Duration of the generated motions.")
    @click.option("--dof-names", help="Axis labels of the DOFs, comma-separated.")
    @click.option("--units", help="Unit of the DOFs, added to the axis labels and to the errors "
                  f"in the legend (default {PLOT_UNITS!r}; none with --dof-names, whose labels "
                  "then carry their own units).")
    @click.option("--path-only", is_flag=True, help="Draw the path panel only.")
    @click.option("--kinds", callback=_kinds_option,
                  help="For a demo file: its columns are poses, as in fit --kinds (a model "
                       "file knows its own).")
    @force
    def plot_cmd(path: str, output: str, tasks: tuple[str, ...], kind: str, uncertainty: str,
                 duration: float | None, dof_names: str | None, units: str | None,
                 path_only: bool, kinds: Any, force: bool) -> None:
        def go() -> None:
            check_output(output, force, (path,))
            ext = os.path.splitext(output)[1].lower().lstrip(".")
            if ext not in ("png", "pdf", "svg"):
                raise CLIError(f"output {output!r} must end in .png, .pdf or .svg")
            import matplotlib

            matplotlib.use("Agg")
            from .. import plot

            names = dof_names.split(",") if dof_names else None
            if units is not None and not units.strip():
                raise CLIError("--units must not be empty")
            style: dict[str, Any] = {"dof_names": names, "time_panels": not path_only,
                                     "units": units or (None if names else PLOT_UNITS)}
            model, ds = load_model_or_demos(path)
            what = kind if kind != "auto" else ("generated" if tasks and ds is None else
                                                "demos" if ds is not None else "reproductions")
            if uncertainty != "none":
                if what != "generated":
                    raise CLIError(f"--uncertainty draws bands around generated motions only "
                                   f"(--task), not around {what}")
                from ..estimators.uncertainty import check_supported

                check_supported(_inner(model),
                                "calibrated" if uncertainty == "calibrated" else "gmr")
            if ds is not None:
                if kind not in ("auto", "demos") or tasks:
                    raise CLIError(f"{path!r} is a demo file: only its demonstrations can be "
                                   "plotted (fit a model for the other kinds)")
                tp = ds.task_params if ds.task_params is not None else np.arange(len(ds.demos))
                fig = plot.plot_demonstrations(ds.demos, tp, times=ds.times, kinds=kinds,
                                               **{**style, "dof_names": names or ds.dof_names})
            else:
                if kinds is not None:
                    raise CLIError(f"--kinds applies to demo files; {path!r} is a model, which "
                                   "knows its kinds")
                style["dof_names"] = names or _names(model)
                if what == "demos" and is_pose(model):
                    times, demos = model.demonstrations()
                    fig = plot.plot_demonstrations(
                        list(demos), model.estimator_.task_params_, times=[times] * len(demos),
                        kinds=model.kinds_, reference=model.start_, **style)
                elif what == "demos":
                    fig = plot.plot_demonstrations(list(model.positions_), model.task_params_,
                                                   times=[model.times_] * model.n_demos_, **style)
                elif what == "reproductions":
                    fig = plot.plot_reproductions(model, **style)
                else:
                    if not tasks:
                        raise CLIError("--kind generated needs --task (repeatable)")
                    T = parse_rows(tasks, "--task")
                    fig = plot.plot_generated(
                        model, T, duration=duration,
                        uncertainty=None if uncertainty == "none" else uncertainty, **style)
            from ..io import atomic_write

            atomic_write(output, lambda fh: fig.savefig(fh, format=ext, dpi=120))
            note(f"figure -> {output}")
        run(go)
