"""Choosing the OpenGL backend for MuJoCo, once, before MuJoCo is imported.

`MUJOCO_GL` wins when set; otherwise EGL (Mesa or a GPU driver) is used. Failures surface
only when a render is attempted, with the Debian packages that fix them.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from visavoid.errors import RenderBackendError

_FIX = {
    "egl": "apt-get install libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri",
    "osmesa": "apt-get install libosmesa6",
    "glfw": "a display (or set MUJOCO_GL=egl for headless rendering)",
}


_CHOSEN_BEFORE_IMPORT = "mujoco" not in sys.modules


_MUJOCO: list = []


def import_mujoco():
    """Import MuJoCo with a headless backend chosen (EGL unless `MUJOCO_GL` says otherwise)."""
    if not _MUJOCO:
        os.environ.setdefault("MUJOCO_GL", "egl")
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
        # llvmpipe's worker threads cost more than they give for 128x96 renders.
        os.environ.setdefault("LP_NUM_THREADS", "0")
        import mujoco

        _MUJOCO.append(mujoco)
    return _MUJOCO[0]


class CameraRenderer:
    """Renders a model's fixed cameras into RGB and segmentation images of one size.

    A lean version of `mujoco.Renderer`: one scene update serves both passes, and the
    segmentation pass maps colours straight to geom ids through a cached table, which cuts
    the Python overhead around each small render.

    Raises:
        RenderBackendError: when no OpenGL context can be made (names the fix).
    """

    def __init__(self, model, height: int, width: int):
        mujoco = import_mujoco()
        vis = model.vis.global_
        if width > vis.offwidth or height > vis.offheight:
            raise ValueError(
                f"A {width}x{height} image does not fit the model's {vis.offwidth}x"
                f"{vis.offheight} offscreen buffer; raise <global offwidth/offheight>."
            )
        self.model, self.height, self.width = model, height, width
        try:
            from mujoco import gl_context

            self._gl = gl_context.GLContext(width, height)
            self._gl.make_current()
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        except Exception as exc:  # the backends raise assorted types
            raise _backend_error(exc) from exc
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._buf = np.empty((height, width, 3), np.uint8)
        self._seg_flags = (mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR)
        self._segid_to_geom: np.ndarray | None = None
        self._lookup_ngeom = -1

    def _draw(self, data, camera_id: int) -> None:
        mujoco = import_mujoco()
        self._gl.make_current()  # another renderer may have been used since
        self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(
            self.model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )

    def _read(self) -> np.ndarray:
        mujoco = import_mujoco()
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf[::-1]  # OpenGL rows run bottom-up

    def render(self, data, camera_id: int, *, segmentation: bool = False):
        """(H, W, 3) uint8 RGB of camera `camera_id`; with `segmentation` also (H, W) int32
        geom ids (-1 where no geom is seen)."""
        self._draw(data, camera_id)
        rgb = self._read().copy()
        if not segmentation:
            return rgb, None
        flags = self._scene.flags
        for f in self._seg_flags:
            flags[f] = 1
        try:
            colours = self._read()
        finally:
            for f in self._seg_flags:
                flags[f] = 0
        lookup = self._geom_lookup()
        if len(lookup) == 256:  # every id fits the red channel: one table look-up
            return rgb, lookup[colours[..., 0]]
        c = colours.astype(np.int32)
        segid = c[..., 0] + (c[..., 1] << 8) + (c[..., 2] << 16)
        return rgb, lookup[np.minimum(segid, len(lookup) - 1)]

    def _geom_lookup(self) -> np.ndarray:
        """segmentation colour -> geom id (-1 for background and non-geoms)."""
        n = self._scene.ngeom
        if self._segid_to_geom is None or self._lookup_ngeom != n:
            self._lookup_ngeom = n
            import mujoco

            lookup = np.full(max(n + 2, 256), -1, np.int32)
            for g in self._scene.geoms[:n]:
                if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    lookup[g.segid + 1] = g.objid
            self._segid_to_geom = lookup
        return self._segid_to_geom

    def close(self) -> None:
        """Free the GL resources."""
        if getattr(self, "_con", None) is not None:
            self._gl.make_current()
            self._con.free()
            self._gl.free()
            self._con = None


def _backend_error(exc: Exception) -> RenderBackendError:
    backend = os.environ.get("MUJOCO_GL", "egl")
    if not _CHOSEN_BEFORE_IMPORT:
        return RenderBackendError(
            f"MuJoCo could not render ({exc}): it was imported before visavoid chose a "
            f"headless backend. Fix: set MUJOCO_GL=egl in the environment, or import "
            f"visavoid before mujoco."
        )
    return RenderBackendError(
        f"MuJoCo could not render with MUJOCO_GL={backend!r} ({exc}). "
        f"Fix: {_FIX.get(backend, 'set MUJOCO_GL to egl or osmesa')}."
    )
