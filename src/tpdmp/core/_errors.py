"""Errors of tpdmp's files (exported as ``tpdmp.ModelFileError`` and ``tpdmp.DemoFileError``).

A low layer: :mod:`tpdmp.io` and the estimators' state hooks (``_get_state`` /
``_from_state``) both raise them, and neither has to import the other for it.
"""

from __future__ import annotations


class ModelFileError(ValueError):
    """A model file is missing, unreadable, foreign, of another version, corrupted or invalid."""


class DemoFileError(ValueError):
    """A demonstration file is missing, unreadable, or not in the documented layout."""
