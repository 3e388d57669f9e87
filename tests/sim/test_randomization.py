"""Domain randomisation (issue 30): the plain path unchanged, the randomised looks drawn
from the world seed (deterministic, other per seed, the plain layout kept), decor that is
seen but not solid, and the camera model (lens map, labels, noise, JPEG)."""

from __future__ import annotations

import dataclasses
import inspect
import re

import cv2
import numpy as np
import pytest

from visavoid.robot.fumebot_keys import fumebot_config
from visavoid.sim import textures
from visavoid.sim.camera_model import JPEG_QUALITY, CameraModel, draw_camera_model
from visavoid.sim.scene import DECOR_GROUP, RobotMJCF, world_mjcf
from visavoid.sim.sim_robot import make_sim_robot
from visavoid.sim.worlds import make_world
from visavoid.sim.worlds.base import ObstacleClass
from visavoid.sim.worlds.custom import custom_world

EMPTY = RobotMJCF(body="")
SMALL_FUMEBOT = fumebot_config(20.0, (64, 48))


def _assets(world) -> bytes:
    a = world.textures.assets()
    return b"".join(k.encode() + a[k] for k in sorted(a))


# ------------------------------------------------------------------------ the plain path
def test_plain_textures_are_the_noise_textures_of_the_layout_generator(monkeypatch):
    """Each plain material is `noise_texture` of its style, drawn from the world generator at
    the point the material is made, and the plain MJCF holds one white sun, no shadows, the
    grey headlight and no decor."""
    made = []
    add = textures.TextureBank.add

    def recording_add(self, name, style, rng, **kw):
        made.append((name, style, dataclasses.replace(style), rng.bit_generator.state))
        return add(self, name, style, rng, **kw)

    monkeypatch.setattr(textures.TextureBank, "add", recording_add)
    world = make_world("gate", 3)
    assets = world.textures.assets()
    assert [m[0] for m in made] == [k.removesuffix(".png") for k in assets]
    for name, style, _, state in made:
        rng = np.random.default_rng()
        rng.bit_generator.state = state
        png = cv2.imencode(".png", textures.noise_texture(style, rng)[..., ::-1])[1].tobytes()
        assert assets[f"{name}.png"] == png, name
    xml = world_mjcf(world, EMPTY)
    assert xml.count("<light ") == 1 and 'castshadow="false"' in xml
    assert 'shadowsize="0"' in xml and "shadowclip" not in xml
    assert '<headlight ambient="0.35 0.35 0.35" diffuse="0.25 0.25 0.25"' in xml
    assert "decor" not in xml and not re.search(r"<material [^>]*(specular|shininess)=", xml)
    assert world.lighting is None and world.camera_model is None and world.decor == []


def test_a_plain_frame_is_the_render_of_the_configured_camera():
    robot = make_sim_robot(make_world("gate", 3), SMALL_FUMEBOT, seed=0, start=0)
    cam = SMALL_FUMEBOT.cameras[0]
    fovy = robot.sim.model.cam_fovy[robot.sim.model.camera(cam.name).id]
    assert fovy == pytest.approx(cam.fovy_deg, abs=1e-4)
    frame = robot.observe().images[cam.name]
    rgb, _ = robot.sim.render(cam.name, cam.height_px, cam.width_px)
    np.testing.assert_array_equal(frame, rgb)
    robot.close()


def test_skip_noise_texture_draws_what_noise_texture_draws():
    style = textures.TextureStyle((100, 90, 80), n_marks=50, size_px=32)
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    textures.noise_texture(style, a)
    textures.skip_noise_texture(style, b)
    assert a.bit_generator.state == b.bit_generator.state


# ------------------------------------------------------------------------ the draws
@pytest.mark.parametrize(("name", "options"), [("gate", {"variant": "lying"}), ("poles", {})])
def test_randomized_worlds_keep_the_layout_and_are_seeded(name, options):
    plain = make_world(name, 5, **options)
    a = make_world(name, 5, randomize=True, **options)
    b = make_world(name, 5, randomize=True, **options)
    other = make_world(name, 5, randomize=True, randomize_seed=6, **options)
    for w in (a, other):
        assert (w.obstacles, w.walls, w.starts, w.goal_m) == (
            plain.obstacles,
            plain.walls,
            plain.starts,
            plain.goal_m,
        )
    assert _assets(a) == _assets(b) and world_mjcf(a, EMPTY) == world_mjcf(b, EMPTY)
    assert a.camera_model == b.camera_model and a.lighting == b.lighting
    assert _assets(a) != _assets(plain)
    assert _assets(other) != _assets(a) and other.camera_model != a.camera_model
    assert other.options["randomize_seed"] == 6


def test_randomize_seed_needs_randomize():
    with pytest.raises(ValueError, match="give randomize=True"):
        make_world("gate", 1, randomize_seed=2)
    with pytest.raises(ValueError, match="randomize_seed of a world must be a non-negative"):
        make_world("gate", 1, randomize=True, randomize_seed=-1)


def test_every_texture_family_is_textured_and_tiles_without_a_seam():
    rng = np.random.default_rng(0)
    for family in textures.FAMILIES:
        img = textures.procedural_texture(family, (150, 120, 90), rng, 64).astype(float)
        assert img.shape == (64, 64, 3) and img.std() > 3, family
    field = textures.value_noise(64, 4, rng)
    seam = np.abs(field[0] - field[-1]).mean() + np.abs(field[:, 0] - field[:, -1]).mean()
    inside = np.abs(np.diff(field, axis=0)).mean() + np.abs(np.diff(field, axis=1)).mean()
    assert seam < 3 * inside
    with pytest.raises(ValueError, match="Texture family must be one of"):
        textures.procedural_texture("velvet", (1, 2, 3), rng)


def test_lights_shadows_and_materials_reach_the_mjcf():
    shadowed = next(
        w
        for k in range(200)
        if (w := make_world("gate", 0, randomize=True, randomize_seed=k)).lighting.shadow_size_px
    )
    xml = world_mjcf(shadowed, EMPTY)
    lights = shadowed.lighting.lights
    assert xml.count("<light ") == len(lights) and 'castshadow="true"' in xml
    assert f'shadowsize="{shadowed.lighting.shadow_size_px}"' in xml and "shadowclip" in xml
    assert re.search(r'<material name="floor" [^>]*specular="', xml)
    assert shadowed.light_dir == lights[0].dir


# ------------------------------------------------------------------------ decor
def test_decor_is_seen_and_labelled_but_neither_solid_nor_scanned():
    world = next(
        w
        for k in range(50)
        if len((w := make_world("cylinder-course", 2, randomize=True, randomize_seed=k)).decor) > 4
    )
    robot = make_sim_robot(world, "fumebot", seed=0, start=0)
    sim, m = robot.sim, robot.sim.model
    decor = np.flatnonzero(sim.decor_geom)
    assert len(decor) >= 2  # the ceiling and at least one group of floor or wall decor
    assert (m.geom_contype[decor] == 0).all() and (m.geom_conaffinity[decor] == 0).all()
    assert (m.geom_group[decor] == DECOR_GROUP).all()
    assert set(sim.geom_class[decor]) <= {ObstacleClass.NONE, ObstacleClass.WALL}
    assert ObstacleClass.WALL not in {d.klass for d in world.decor if d.pos_m[2] < 0.01}
    # rays from the centre of the course at every height the decor has: none hits decor
    x0, y0, x1, y1 = world.bounds_m
    angles = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1)
    for z in (0.002, 0.3, 1.2):
        _, hit = sim.ray_scan(np.array([(x0 + x1) / 2, (y0 + y1) / 2, z]), dirs, 20.0)
        assert not np.isin(hit, decor).any()
    robot.close()


# ------------------------------------------------------------------------ the camera model
def test_a_neutral_camera_changes_nothing():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (24, 32, 3), np.uint8)
    labels = rng.integers(0, 8, (24, 32), np.uint8)
    out, out_labels = CameraModel(jpeg_quality=0).apply(rgb, labels, rng, frame_hw=(24, 32))
    np.testing.assert_array_equal(out, rgb)
    np.testing.assert_array_equal(out_labels, labels)


def test_a_fisheye_bends_lines_and_warps_labels_with_the_image():
    lens = CameraModel(hfov_deg=130.0, lens_alpha=0.4, sharpness=0.8, jpeg_quality=0)
    w, h = lens.render_size(64, 48)
    labels = np.zeros((h, w), np.uint8)
    labels[h // 4 : h // 4 + 3] = 5  # a straight horizontal band above the centre
    rgb = np.repeat(labels[..., None] * 40, 3, axis=2).astype(np.uint8)
    out, warped = lens.apply(rgb, labels, np.random.default_rng(0), frame_hw=(48, 64))
    assert out.shape == (48, 64, 3) and warped.shape == (48, 64)
    assert set(np.unique(warped)) <= {0, 5}  # nearest: no label value is invented
    rows = [np.flatnonzero(warped[:, x] == 5).mean() for x in (10, 32, 54)]
    assert rows[1] < rows[0] - 2 and rows[1] < rows[2] - 2  # barrel: bowed towards the top
    band = warped == 5
    assert (out[band].mean() > 100) and (out[~band].mean() < 30)  # the image took the same map
    centre_fov = 2 * np.degrees(np.arctan(32 / lens.focal_px(64)))  # a pinhole of the centre's
    assert lens.render_hfov_deg(64, 48) > centre_fov + 20  # focal length sees much less


def test_noise_shake_and_jpeg_are_drawn_from_the_frame_generator():
    lens = CameraModel(noise_std=4.0, shake_px=3.0)
    rgb = np.full((48, 64, 3), 120, np.uint8)
    a = lens.apply(rgb, None, np.random.default_rng(1), frame_hw=(48, 64))[0]
    b = lens.apply(rgb, None, np.random.default_rng(1), frame_hw=(48, 64))[0]
    c = lens.apply(rgb, None, np.random.default_rng(2), frame_hw=(48, 64))[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c) and 1.0 < a.astype(float).std() < 8.0


def test_the_camera_model_validates_and_matches_the_link():
    from visavoid.robot.link import encode_frame

    assert inspect.signature(encode_frame).parameters["quality"].default == JPEG_QUALITY
    with pytest.raises(ValueError, match="'hfov_deg' parameter of CameraModel"):
        CameraModel(hfov_deg=200.0)
    with pytest.raises(ValueError, match="wb_rgb gains must be >= 0"):
        CameraModel(wb_rgb=(1.0, -0.1, 1.0))
    with pytest.raises(ValueError, match="reads a 32x24 render"):
        CameraModel(sharpness=0.5).apply(
            np.zeros((48, 64, 3), np.uint8), None, np.random.default_rng(0), frame_hw=(48, 64)
        )
    rng = np.random.default_rng(0)
    lenses = [draw_camera_model(rng) for _ in range(200)]
    fov = np.array([c.hfov_deg for c in lenses])
    assert fov.min() < 60 and fov.max() > 130
    pink = [c for c in lenses if c.wb_rgb[1] < 0.87 * min(c.wb_rgb[0], c.wb_rgb[2])]
    assert len(pink) > 10  # the JetBot's green deficit


def test_a_randomized_robot_sees_through_its_camera_model_reproducibly():
    from visavoid.robot import Command

    world = make_world("gate", 3, randomize=True, randomize_seed=1)
    cam = SMALL_FUMEBOT.cameras[0]
    frames, poses = [], []
    for w, seed in ((world, 7), (world, 7), (world, 8), (make_world("gate", 3), 7)):
        with make_sim_robot(w, SMALL_FUMEBOT, seed=seed, start=0) as robot:
            for _ in range(5):
                robot.apply(Command(0.3, 0.8))
            if w is world:
                built = world.camera_model.render_camera(cam)
                fovy = robot.sim.model.cam_fovy[robot.sim.model.camera(cam.name).id]
                assert fovy == pytest.approx(built.fovy_deg, abs=1e-4)
            frames.append(robot.observe().images[cam.name])
            poses.append(robot.sim.body_pose())
    assert frames[0].shape == (cam.height_px, cam.width_px, 3)
    np.testing.assert_array_equal(frames[0], frames[1])
    assert not np.array_equal(frames[0], frames[2])  # the frame noise follows the robot seed
    np.testing.assert_array_equal(poses[0], poses[3])  # decor and lights change no physics


def test_the_aerial_robot_ignores_decor_and_warps_its_labels():
    plain = make_world("poles", 1)
    world = make_world("poles", 1, randomize=True)
    assert world.decor
    with (
        make_sim_robot(plain, "aerial", seed=0, start=0) as a,
        make_sim_robot(world, "aerial", seed=0, start=0) as b,
    ):
        position = np.array([*world.starts[0][:2], 1.0])
        assert b.clearance_m(position) == a.clearance_m(position)
        obs = b.observe()
    labels = obs.truth.labels["front"]
    assert labels.shape == obs.images["front"].shape[:2]
    assert np.isin(labels, [int(c) for c in ObstacleClass]).all() and (labels == 2).any()


def test_custom_worlds_take_randomized_looks():
    plain, looks = custom_world(), custom_world(randomize_seed=3)
    assert plain.walls == looks.walls and plain.camera_model is None
    assert looks.camera_model is not None and _assets(looks) != _assets(plain)


# ------------------------------------------------------------------------ commands
def test_view_randomize_writes_a_grid_of_draws(tmp_path):
    from visavoid.cli import view

    out = view.run(
        view.Config(world="poles", robot="aerial", randomize=True, draws=2, out=tmp_path / "g.png")
    )
    grid = cv2.imread(str(out))
    assert grid.shape == (16 + 192, 3 * 256, 3)  # plain + 2 draws, doubled, label strips
    tiles = [grid[16:208, k * 256 : (k + 1) * 256] for k in range(3)]
    assert not np.array_equal(tiles[1], tiles[2]) and not np.array_equal(tiles[0], tiles[1])
    with pytest.raises(ValueError, match="--draws must be"):
        view.run(view.Config(randomize=True, draws=0, out=tmp_path / "g.png"))


def test_collect_keys_randomize_puts_randomize_in_every_episode(tmp_path, monkeypatch):
    import json

    from tests.cli.test_collect_keys_plan import _stub_frames

    import visavoid.fumebot.driving as key_driving
    from visavoid.cli import collect_keys

    driven = []

    def stub(todo, workers=2):
        for spec in todo:
            driven.append(spec)
            yield spec, _stub_frames(spec)

    monkeypatch.setattr(key_driving, "collect_key_episodes", stub)
    kw = dict(courses="gate", episodes=2, raw_size="32x24", progress=False)
    collect_keys.run(collect_keys.Config(out=tmp_path / "r", randomize=True, **kw))
    assert len(driven) == 2 and all(s.world_options["randomize"] is True for s in driven)
    assert json.loads((tmp_path / "r" / collect_keys.RUN_FILE).read_text())["randomize"] == "True"
    collect_keys.run(collect_keys.Config(out=tmp_path / "p", **kw))
    assert all("randomize" not in s.world_options for s in driven[2:])
    assert "randomize" not in json.loads((tmp_path / "p" / collect_keys.RUN_FILE).read_text())
