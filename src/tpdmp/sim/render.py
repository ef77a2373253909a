"""Offscreen rendering of a scene to an RGB array or a PNG file.

MuJoCo renders through ``MUJOCO_GL`` (``egl`` by default here: works without a display, also on
CPU-only machines with Mesa). Without a usable GL context :class:`RenderingUnavailable` is raised,
so callers and tests can skip cleanly.
"""

from __future__ import annotations

import os
import struct
import zlib
from typing import Any

import numpy as np

from ..core.validation import check_int
from ._mujoco import import_mujoco
from .scene import Scene


class RenderingUnavailable(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


def render(
    scene: Scene, data: Any = None, *, width: int = 640, height: int = 480,
    lookat: Any = (0.0, -0.45, 0.1), distance: float = 1.6, azimuth: float = 60.0,
    elevation: float = -35.0,
) -> np.ndarray:
    """Render one frame from a free camera.

    Parameters
    ----------
    scene : Scene
    data : mujoco.MjData, optional
        State to draw (default: the home posture).
    width, height : int
        Image size in pixels (at most 1280 x 960).
    lookat : array_like, shape (3,)
        Point the camera looks at (m).
    distance, azimuth, elevation : float
        Camera distance (m) and angles (deg).

    Returns
    -------
    image : ndarray of uint8, shape (height, width, 3)

    Raises
    ------
    RenderingUnavailable
        If no GL context can be created.
    """
    mujoco = import_mujoco()
    w, h = check_int(width, "width"), check_int(height, "height")
    if w > 1280 or h > 960:
        raise ValueError(f"image size must be at most 1280 x 960, got {w} x {h}")
    d = scene.new_data() if data is None else data
    try:
        renderer = mujoco.Renderer(scene.model, height=h, width=w)
    except Exception as exc:  # noqa: BLE001 - any GL failure means: cannot render here
        raise RenderingUnavailable(
            f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}; it must be "
            f"set before mujoco is first imported, e.g. import tpdmp.sim first): {exc}"
        ) from None
    try:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = np.asarray(lookat, dtype=float)
        cam.distance, cam.azimuth, cam.elevation = float(distance), float(azimuth), float(elevation)
        renderer.update_scene(d, camera=cam)
        return renderer.render().copy()
    finally:
        renderer.close()


def write_png(image: Any, path: str | os.PathLike[str]) -> None:
    """Write an RGB image as a PNG file (zlib, no dependency), atomically.

    Parameters
    ----------
    image : ndarray of uint8, shape (height, width, 3)
    path : str or path-like
        Target file.
    """
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be uint8 of shape (height, width, 3), got {img.dtype} "
                         f"{img.shape}")
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    tmp = f"{os.fspath(path)}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(png)
    os.replace(tmp, path)
