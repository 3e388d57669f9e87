"""Choosing the OpenGL backend for MuJoCo, once, before MuJoCo is imported.

`MUJOCO_GL` wins when set; otherwise EGL (Mesa or a GPU driver) is used. Failures surface
only when a render is attempted, with the Debian packages that fix them.
"""

from __future__ import annotations

import os
import sys

from visavoid.errors import RenderBackendError

_FIX = {
    "egl": "apt-get install libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri",
    "osmesa": "apt-get install libosmesa6",
    "glfw": "a display (or set MUJOCO_GL=egl for headless rendering)",
}


_CHOSEN_BEFORE_IMPORT = "mujoco" not in sys.modules


def import_mujoco():
    """Import MuJoCo with a headless backend chosen (EGL unless `MUJOCO_GL` says otherwise)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    # llvmpipe's worker threads cost more than they give for 128x96 renders.
    os.environ.setdefault("LP_NUM_THREADS", "0")
    import mujoco

    return mujoco


def make_renderer(model, height: int, width: int):
    """A `mujoco.Renderer`, or a `RenderBackendError` that names the package to install."""
    mujoco = import_mujoco()
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # the backends raise assorted types
        backend = os.environ.get("MUJOCO_GL", "egl")
        if not _CHOSEN_BEFORE_IMPORT:
            raise RenderBackendError(
                f"MuJoCo could not render ({exc}): it was imported before visavoid chose a "
                f"headless backend. Fix: set MUJOCO_GL=egl in the environment, or import "
                f"visavoid.sim before mujoco."
            ) from exc
        raise RenderBackendError(
            f"MuJoCo could not render with MUJOCO_GL={backend!r} ({exc}). "
            f"Fix: {_FIX.get(backend, 'set MUJOCO_GL to egl or osmesa')}."
        ) from exc
