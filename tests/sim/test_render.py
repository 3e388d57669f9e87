"""CameraRenderer gives exactly what mujoco.Renderer gives, RGB and segmentation alike."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.sim.render import CameraRenderer, import_mujoco
from visavoid.sim.sim_robot import make_sim_robot
from visavoid.sim.worlds import make_world


@pytest.mark.parametrize(
    ("world", "robot", "camera"), [("mixed", "aerial", "front"), ("office", "pioneer", "left")]
)
def test_camera_renderer_matches_the_stock_renderer(world, robot, camera):
    mujoco = import_mujoco()
    sim_robot = make_sim_robot(make_world(world, 0), robot, seed=0, start=1)
    sim = sim_robot.sim
    cam = next(c for c in sim_robot.config.cameras if c.name == camera)
    stock = mujoco.Renderer(sim.model, cam.height_px, cam.width_px)
    stock.update_scene(sim.data, camera=camera)
    rgb_ref = stock.render()
    stock.enable_segmentation_rendering()
    seg_ref = stock.render()
    stock.close()
    ids_ref = np.where(seg_ref[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg_ref[..., 0], -1)
    ours = CameraRenderer(sim.model, cam.height_px, cam.width_px)
    cam_id = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    rgb, ids = ours.render(sim.data, cam_id, segmentation=True)
    ours.close()
    np.testing.assert_array_equal(rgb, rgb_ref)
    np.testing.assert_array_equal(ids, ids_ref)
    assert len(np.unique(ids)) > 3  # the view holds several solids, not one flat colour
    sim_robot.close()


def test_unknown_camera_and_oversized_images_are_refused():
    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0)
    with pytest.raises(ValueError, match="no camera 'top'"):
        robot.sim.render("top", 96, 128)
    with pytest.raises(ValueError, match="does not fit the model's"):
        robot.sim.render("left", 960, 1280)
    robot.close()
