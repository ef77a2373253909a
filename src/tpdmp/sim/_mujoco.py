"""Import of the optional MuJoCo dependency with a clear message (extra ``sim``)."""

from __future__ import annotations

import os
from typing import Any

# MuJoCo picks its GL backend when it is first imported: default to offscreen EGL
os.environ.setdefault("MUJOCO_GL", "egl")


def import_mujoco() -> Any:
    """Return the ``mujoco`` module; ImportError naming the extra if it is missing.

    ``MUJOCO_GL`` defaults to ``egl`` (offscreen rendering without a display, also on CPU) unless
    the user has set it; this only takes effect if ``tpdmp.sim`` is imported before ``mujoco``.
    """
    try:
        import mujoco
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("tpdmp.sim needs MuJoCo: pip install 'tpdmp[sim]'") from None
    return mujoco
