"""Key-driving datasets: the CNN input, recording and reading back, balancing, episode splits."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.data import Dataset, Recorder
from visavoid.errors import DatasetError
from visavoid.fumebot.driving import (
    KeyEpisodeSpec,
    drive_episode,
    key_meta,
    parse_course,
    plan_key_episodes,
    write_key_episode,
)
from visavoid.fumebot.samples import (
    RAY_COUNT,
    RAY_MAX_M,
    SIDE_POINTS_M,
    KeySamples,
    class_counts,
    class_weights,
    concat_samples,
    episode_split,
    frames_from_switch,
    load_key_samples,
    ray_bearings_rad,
    undersample,
)
from visavoid.robot.fumebot_keys import KEYS, fumebot_config, gray_input, switch_rate_hz


def test_gray_input_is_60_rows_by_80_columns_of_luminance():
    image = np.zeros((120, 160, 3), np.uint8)
    image[:, :80] = (255, 0, 0)  # left half red
    image[:60, 80:] = (0, 255, 0)  # top right green
    gray = gray_input(image)
    assert gray.shape == (60, 80) and gray.dtype == np.uint8
    assert gray[45, 10] == pytest.approx(76, abs=1)  # 0.299 * 255
    assert gray[10, 70] == pytest.approx(150, abs=1)  # 0.587 * 255
    assert gray[50, 70] == 0
    with pytest.raises(ValueError, match="uint8 RGB"):
        gray_input(np.zeros((60, 80), np.uint8))


def test_courses_parse_and_bad_names_are_refused():
    assert parse_course("corridor-obstacles:c") == ("corridor-obstacles", {"variant": "c"})
    with pytest.raises(ValueError, match="not a FumeBot course"):
        parse_course("office")
    specs = plan_key_episodes(["gate"], 4, world_seed=7)
    assert [s.world_options["variant"] for s in specs] == ["standing", "lying"] * 2
    assert [s.world_seed for s in specs] == [7, 8, 9, 10]
    with pytest.raises(ValueError, match="fps"):
        fumebot_config(fps=0.5)


@pytest.fixture(scope="module")
def key_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("keys") / "ds"
    config = fumebot_config(20.0, (64, 48))
    with Recorder(root, key_meta(config), compression="lzf") as rec:
        for k, world in enumerate(["gate", "gate", "cylinder-course"]):
            spec = KeyEpisodeSpec(
                world,
                {},
                world_seed=k,
                seed=k,
                seconds=3.0,
                raw_size=(64, 48),
                slip_rate=0.2,
                smooth_aim=k == 2,
            )
            frames = drive_episode(spec)
            write_key_episode(rec, spec, frames)
    return root, frames


def test_recorded_frames_read_back_exactly(key_dataset):
    root, last = key_dataset
    ds = Dataset(root)
    assert len(ds) == 3
    assert ds.meta.label_semantics["key_order"] == list(KEYS)
    assert ds.meta.label_semantics["fps"] == 20.0
    with ds.episode(2) as ep:
        assert ep.attrs["world"] == "cylinder-course" and ep.attrs["outcome"] == "timeout"
        assert bool(ep.attrs["smooth_aim"])  # the operator's settings travel with the drive
        np.testing.assert_array_equal(ep["images/front"][:], last["raw"])
        np.testing.assert_array_equal(ep["extra/gray"][:], last["gray"])
        np.testing.assert_array_equal(ep["extra/key"][:], last["key"])
        # the gray input is the raw frame's, downsized
        np.testing.assert_array_equal(ep["extra/gray"][5], gray_input(ep["images/front"][5]))
    with ds.episode(0) as ep:
        assert not bool(ep.attrs["smooth_aim"])
    samples = load_key_samples(root)
    assert len(samples) == 3 * 60
    assert samples.episode.tolist() == [0] * 60 + [1] * 60 + [2] * 60
    assert samples.frame[:3].tolist() == [0, 1, 2]


def test_side_clearance_targets_see_the_wall_beside_the_robot(tmp_path):
    """Driving along a wall 0.3 m to its right, then the other way: the targets on the
    wall's side read about 0 (touching), those on the open side more."""
    spec = KeyEpisodeSpec("gate", {"variant": "standing"}, world_seed=0, seconds=1.0)
    frames = drive_episode(spec)  # the gate room's bottom wall runs along y = 0
    n = len(frames["key"])
    frames["pose"] = np.array([(1.45, 0.3, 0.0)] * (n // 2) + [(1.45, 0.3, np.pi)] * (n - n // 2))
    with Recorder(tmp_path / "ds", key_meta(fumebot_config(20.0, (160, 120)))) as rec:
        write_key_episode(rec, spec, frames)
    s = load_key_samples(tmp_path / "ds", side=True)
    assert s.side.shape == (n, len(SIDE_POINTS_M)) and s.side.dtype == np.float32
    left = np.array([y > 0 for _, y in SIDE_POINTS_M])
    east, west = s.side[0], s.side[-1]  # heading +x: the wall on the right; heading -x: left
    assert east[~left].max() < 0.1 and west[left].max() < 0.1
    assert east[left].min() > 0.5 and west[~left].min() > 0.5
    assert ((s.side >= 0) & (s.side <= 1)).all()
    both = concat_samples([s, s.subset(s.frame < 5)])
    assert both.side.shape == (n + 5, len(SIDE_POINTS_M))
    assert concat_samples([s, load_key_samples(tmp_path / "ds")]).side is None


def test_ray_targets_measure_the_way_to_the_wall_in_front_and_beside(tmp_path):
    """Facing the gate room's bottom wall (y = 0) from 0.3 m, every ray ends on it, the
    camera being 0.17 m ahead of the axle; heading along it, the rightmost ray meets it at
    0.3 m / sin 28 deg and the leftmost ones see nothing so near."""
    spec = KeyEpisodeSpec("gate", {"variant": "standing"}, world_seed=0, seconds=0.5)
    frames = drive_episode(spec)
    n = len(frames["key"])
    frames["pose"] = np.array(
        [(1.45, 0.3, -np.pi / 2)] * (n // 2) + [(1.45, 0.3, 0.0)] * (n - n // 2)
    )
    with Recorder(tmp_path / "ds", key_meta(fumebot_config(20.0, (160, 120)))) as rec:
        write_key_episode(rec, spec, frames)
    s = load_key_samples(tmp_path / "ds", rays=True)
    assert s.side is None and s.rays.shape == (n, RAY_COUNT) and s.rays.dtype == np.float32
    facing, along = s.rays[0] * RAY_MAX_M, s.rays[-1] * RAY_MAX_M
    # the wall fills the grid's first row of 2 cm cells: its face is at y = 0.02
    np.testing.assert_allclose(facing, 0.11 / np.cos(ray_bearings_rad()), atol=0.012)
    assert along[-1] == pytest.approx(0.28 / np.sin(np.radians(28)), abs=0.03)
    assert along[0] > along[-1] + 0.3
    assert concat_samples([s, s.subset(s.frame < 3)]).rays.shape == (n + 3, RAY_COUNT)
    assert concat_samples([s, load_key_samples(tmp_path / "ds")]).rays is None


def test_side_targets_need_the_simulated_world(tmp_path):
    from visavoid.robot.interfaces import Command, Observation, Truth

    config = fumebot_config(20.0, (64, 48))
    spec = KeyEpisodeSpec("gate", {}, world_seed=0, seconds=0.5, raw_size=(64, 48))
    frames = drive_episode(spec)
    with Recorder(tmp_path / "real", key_meta(config)) as rec, rec.episode() as ep:
        for i in range(3):  # recorded without naming the world the frames come from
            obs = Observation(
                0.05 * i,
                {"front": frames["raw"][i]},
                truth=Truth(pose=frames["pose"][i], collision=False),
            )
            ep.add(
                obs,
                executed=Command(0.0, 0.0),
                expert=Command(0.0, 0.0),
                extras={k: frames[k][i] for k in ("gray", "key", "planned", "driven")},
            )
    assert len(load_key_samples(tmp_path / "real")) == 3
    with pytest.raises(DatasetError, match="does not name its simulated world"):
        load_key_samples(tmp_path / "real", side=True)
    with pytest.raises(DatasetError, match="ray range targets need it"):
        load_key_samples(tmp_path / "real", rays=True)


def test_a_dataset_without_keys_is_refused(tmp_path):
    from visavoid.data import DatasetMeta
    from visavoid.robot.interfaces import Command, Observation

    obs = Observation(0.0, {"front": np.zeros((4, 6, 3), np.uint8)})
    with (
        Recorder(
            tmp_path, DatasetMeta.from_observation(obs, robot="fumebot", action_names=["v", "w"])
        ) as rec,
        rec.episode() as ep,
    ):
        ep.add(obs, executed=Command(0.0, 0.0))
    with pytest.raises(DatasetError, match="not a key-driving dataset"):
        load_key_samples(tmp_path)


def test_undersampling_gives_equal_classes_and_weights_balance_the_loss():
    rng = np.random.default_rng(0)
    keys = rng.choice(3, size=1000, p=[0.15, 0.7, 0.15])
    idx = undersample(keys, seed=1)
    counts = class_counts(keys[idx])
    assert counts[0] == counts[1] == counts[2] == class_counts(keys).min()
    assert len(set(idx.tolist())) == len(idx)  # no sample twice
    assert not np.all(np.diff(idx) > 0)  # shuffled
    w = class_weights(keys)
    per_class = w * class_counts(keys)
    assert per_class == pytest.approx(np.full(3, per_class[0]))  # every class weighs the same
    assert np.average(w[keys]) == pytest.approx(1.0)


def test_episode_splits_never_share_an_episode():
    for seed in range(5):
        train, test = episode_split(range(20), 0.25, seed=seed)
        assert not set(train) & set(test)
        assert sorted(train + test) == list(range(20))
        assert len(test) == 5
    with pytest.raises(ValueError, match="at least 2"):
        episode_split([3], 0.2)


def test_switch_rate_counts_key_changes_per_second():
    assert switch_rate_hz(np.array([1, 1, 1, 1]), 20.0) == 0
    assert switch_rate_hz(np.array([0, 2, 0, 2, 0]), 20.0) == pytest.approx(20.0)


def test_distance_to_a_key_switch_stays_inside_its_episode():
    key = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 1, 1, 1, 1], np.int8)
    episode = np.array([0] * 8 + [1] * 7)  # the 1 -> 2 change at index 8 is a new episode
    frame = np.r_[np.arange(8), np.arange(7)]
    s = KeySamples(np.zeros((15, 60, 80), np.uint8), key, episode, frame)
    d = frames_from_switch(s)
    assert d[:8].tolist() == [4, 3, 2, 1, 0, 1, 2, 3]
    assert d[8:].tolist() == [3, 2, 1, 0, 1, 2, 3]  # 2 -> 1 at index 11 only
    # a model that is late by one frame at every switch errs only near switches
    late = np.r_[key[:1], key[:-1]]
    late[8] = key[8]
    wrong = late != key
    assert wrong.sum() == 2 and (d[wrong] == 0).all()
