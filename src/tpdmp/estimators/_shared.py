"""One model at a time: fitted state built whole, swapped in at once, read as one snapshot.

A fitted estimator may be shared by threads: some generate or step while another re-fits it,
changes a parameter or saves it. Every one of them must see the old or the new model, never
half of one. The rules, applied to every estimator by :class:`SharedModel`:

- **Writers build, then swap.** :func:`transactional` runs ``fit`` on a shallow copy of the
  estimator (a new attribute dict; fitting only ever *assigns* attributes, it never edits a
  fitted array in place), freezes the arrays of the result (``flags.writeable = False``, on
  read-only views, so an array the caller passed in stays writeable) and replaces the
  estimator's attribute dict in one statement. If ``fit`` raises, nothing was touched.
  :func:`swap_params` (``set_params``) does the same for constructor parameters.
- **Readers take one reference.** Each public reader (``generate``, ``step``,
  ``initial_state``, ``predict_*``, ``reproduction_errors``, ``save``, ...) runs on a
  *snapshot*: a new instance sharing the attribute dict that was current when the call began
  (:func:`snapshot`, O(1)). A concurrent swap replaces the estimator's dict, never edits it, so
  a reader's dict stays whole for the whole call.
- **Caches live in the fitted state.** A lazy cache is one attribute holding one tuple
  ``(key, value, ...)``, assigned whole and read once into a local variable, so a thread that
  reads it never sees another thread's half-written entry; it belongs to the dict of the model
  it was computed from.

Fitting one object from two threads at the same time is still not supported (each builds its
own model; the last swap wins).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])

#: the public methods that read a fitted model; each runs on one :func:`snapshot`
READERS = (
    "generate", "step", "initial_state", "predict_forcing", "predict_goal",
    "reproduction_errors", "save", "conditional_gmms", "predict_params", "predict_weights",
    "task_distance", "infer_task",
)


def snapshot(model: Any) -> Any:
    """A view of ``model`` that shares its current attribute dict (no copy, O(1)).

    A concurrent :func:`transactional` fit or :func:`swap_params` replaces ``model``'s dict and
    never edits the one a snapshot holds, so everything read through the snapshot comes from
    one model.

    Parameters
    ----------
    model : estimator
        Any object with an instance ``__dict__``.

    Returns
    -------
    view : same type as ``model``
        Reads (and lazy cache writes) go to the dict that was current at the call.
    """
    view = object.__new__(type(model))
    view.__dict__ = model.__dict__
    return view


def reads_one_model(method: _F) -> _F:
    """Run ``method`` on a :func:`snapshot` of ``self`` (see the module docstring).

    Parameters
    ----------
    method : callable
        A ``method(self, ...)`` that reads fitted state.

    Returns
    -------
    wrapped : callable
        The same method, reading one model from start to end.
    """

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        return method(snapshot(self), *args, **kwargs)

    wrapper.__reads_one_model__ = True  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]


def _frozen(value: Any) -> Any:
    """``value`` with its arrays (also inside tuples and named tuples) as read-only views."""
    if type(value) is np.ndarray:
        if not value.flags.writeable:
            return value
        view = value.view()
        view.flags.writeable = False
        return view
    if isinstance(value, tuple):
        items = [_frozen(v) for v in value]
        if all(a is b for a, b in zip(items, value, strict=True)):
            return value
        make = getattr(type(value), "_make", None)  # a NamedTuple keeps its type
        return make(items) if make is not None else tuple(items)
    return value


def frozen_state(state: dict[str, Any]) -> dict[str, Any]:
    """A new attribute dict whose arrays (also inside tuples) are read-only views.

    Parameters
    ----------
    state : dict of str -> object
        An estimator's attribute dict after ``fit``.

    Returns
    -------
    state : dict of str -> object
        Same keys and values, arrays frozen (their values unchanged, bit for bit).
    """
    return {k: _frozen(v) for k, v in state.items()}


def transactional(fit: _F) -> _F:
    """Make a ``fit`` method all-or-nothing and atomic for concurrent readers.

    ``fit`` runs on a shallow copy of the estimator; on success the copy's attribute dict, its
    fitted arrays frozen (:func:`frozen_state`), replaces the estimator's in one statement, so
    a thread reading the model (through :func:`snapshot`) sees the old or the new one, never a
    mix. If ``fit`` raises, the estimator is exactly as before (it was never touched).
    ``LinAlgError`` and ``FloatingPointError`` from the numerics are re-raised as
    ``ValueError``. A ``fit`` called from inside another (a subclass calling
    ``super().fit``) runs directly on the copy.

    Parameters
    ----------
    fit : callable
        A ``fit(self, ...)`` method returning ``self``.

    Returns
    -------
    wrapped : callable
        The same method, all-or-nothing and swapped in at once.
    """

    @functools.wraps(fit)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        if self.__dict__.get("_in_fit", False):  # nested (a subclass fit calling super().fit)
            return fit(self, *args, **kwargs)
        work = object.__new__(type(self))
        work.__dict__ = dict(self.__dict__)
        work._in_fit = True
        try:
            out = fit(work, *args, **kwargs)
            check = getattr(work, "_check_fit_result", None)
            if check is not None:
                check()
        except (np.linalg.LinAlgError, FloatingPointError) as exc:
            raise ValueError(
                f"{type(self).__name__}.fit failed numerically ({exc}); the demonstrations or "
                "hyper-parameters are degenerate (e.g. extreme values or too little variation)"
            ) from None
        del work._in_fit
        self.__dict__ = frozen_state(work.__dict__)  # the one statement readers can observe
        return self if out is work else out

    wrapper.__wrapped_transactional__ = True  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]


def swap_params(estimator: Any, params: dict[str, Any]) -> None:
    """Set attributes on a copy of ``estimator``'s dict and swap it in at once.

    Parameters
    ----------
    estimator : object
        The estimator (already checked: every name is a constructor parameter).
    params : dict of str -> object
        ``name: value`` to set.
    """
    state = dict(estimator.__dict__)
    state.update(params)
    estimator.__dict__ = state


class SharedModel:
    """Mixin: every ``fit`` a class defines is :func:`transactional`, and every reader of
    :data:`READERS` it defines runs on one :func:`snapshot` (see the module docstring)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        fit = cls.__dict__.get("fit")
        if fit is not None and not getattr(fit, "__wrapped_transactional__", False):
            cls.fit = transactional(fit)  # type: ignore[attr-defined]
        for name in READERS:
            method = cls.__dict__.get(name)
            if callable(method) and not getattr(method, "__reads_one_model__", False):
                setattr(cls, name, reads_one_model(method))
