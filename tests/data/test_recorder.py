"""Recorder: round trip, appending, exceptions inside an episode, frame validation."""

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from tests.data._record_forever import (
    CAMERAS,
    expected_arrays,
    make_meta,
    record_dataset,
    synthetic_frames,
)

import visavoid
from visavoid.data import Dataset, DatasetMeta, Recorder
from visavoid.errors import DatasetError
from visavoid.robot.interfaces import Command, Manoeuvre, Observation, Truth

LENGTHS = [20, 300, 1]  # 300 crosses two write blocks and ends mid-block


def test_round_trip_every_field(tmp_path):
    record_dataset(tmp_path, LENGTHS)
    ds = Dataset(tmp_path)
    assert ds.meta == make_meta()
    assert [(e.index, e.n_frames) for e in ds.episodes] == list(enumerate(LENGTHS))
    assert ds.dropped == []
    for seed, n in enumerate(LENGTHS):
        frames = synthetic_frames(seed, n)
        want = expected_arrays(frames)
        with ds.episode(seed) as ep:
            assert ep.attrs["world"] == "office"
            assert ep.attrs["seed"] == seed
            assert ep.attrs["complete"] is True
            assert ep.attrs["format"] == "visavoid-episode"
            assert set(ep.fields) == set(want)
            for name, array in want.items():
                assert ep[name].dtype == array.dtype, name
                np.testing.assert_array_equal(ep[name][:], array, err_msg=name)
            no_expert = [i for i, (_, _, e) in enumerate(frames) if e is None]
            assert np.isnan(ep["action_expert"][:][no_expert]).all()
            assert not np.isnan(np.delete(ep["action_expert"][:], no_expert, axis=0)).any()
            frame = ep.frame(-1)
            for name, array in want.items():
                np.testing.assert_array_equal(frame[name], array[-1], err_msg=name)


def test_meta_json_contents(tmp_path):
    record_dataset(tmp_path, [1])
    raw = json.loads((tmp_path / "meta.json").read_text())
    assert raw["format"] == "visavoid-dataset"
    assert raw["format_version"] == 1
    assert raw["code_version"] == visavoid.__version__
    assert raw["created_utc"].endswith("+00:00")
    assert raw["cameras"] == {c: {"height": 12, "width": 16} for c in CAMERAS}
    assert raw["features"]["images/left"] == {"dtype": "uint8", "shape": [12, 16, 3]}
    assert raw["features"]["collision"] == {"dtype": "bool", "shape": []}
    assert raw["label_semantics"]["classes"][1] == "wall"
    assert not list(tmp_path.glob("*.tmp"))


def test_manoeuvres_stored_as_index(tmp_path):
    obs = Observation(t_s=0.0, images={"down": np.zeros((2, 3, 3), np.uint8)})
    meta = DatasetMeta.from_observation(obs, robot="drone", action_names=["manoeuvre"])
    with Recorder(tmp_path, meta) as rec, rec.episode() as ep:
        ep.add(obs, executed=Manoeuvre("up"), expert=Manoeuvre("diagonal-left"))
        ep.add(obs, executed=Manoeuvre("forward"))
    with Dataset(tmp_path).episode(0) as ep:
        np.testing.assert_array_equal(ep["action_executed"][:], [[3], [0]])
        np.testing.assert_array_equal(ep["action_expert"][:], [[1], [np.nan]])
        assert "pose" not in ep.fields and "laser_m" not in ep.fields


def test_file_is_partial_until_closed(tmp_path):
    with Recorder(tmp_path, make_meta()) as rec, rec.episode() as ep:
        for frame in synthetic_frames(0, 3):
            ep.add(*frame)
        assert [p.name for p in tmp_path.glob("episode_*")] == ["episode_000000.h5.partial"]
    assert [p.name for p in tmp_path.glob("episode_*")] == ["episode_000000.h5"]


def test_append_continues_numbering(tmp_path):
    record_dataset(tmp_path, [2, 3])
    with Recorder(tmp_path, make_meta()) as rec:
        with rec.episode(world="corridor") as ep:
            ep.add(*synthetic_frames(7, 1)[0])
        ep = rec.episode()  # closed by rec.close(), as complete
        ep.add(*synthetic_frames(8, 1)[0])
    ds = Dataset(tmp_path)
    assert [e.index for e in ds.episodes] == [0, 1, 2, 3]
    assert ds.episodes[2].attrs["world"] == "corridor"
    assert ds.episodes[3].attrs["complete"] is True


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"robot": "drone"}, r"robot 'pioneer' but the Recorder was given 'drone'"),
        ({"action_names": ["v", "w"]}, r"action_names \['v_m_s', 'w_rad_s'\] but .*\['v', 'w'\]"),
        ({"label_semantics": {}}, "label_semantics"),
    ],
)
def test_append_with_other_meta_raises(tmp_path, change, match):
    record_dataset(tmp_path, [1])
    other = dataclasses.replace(make_meta(), **change)
    with pytest.raises(DatasetError, match=r"meta\.json: the dataset has " + match):
        Recorder(tmp_path, other)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            {
                "images": {"left": np.zeros((12, 16, 3), np.uint8)},
                "truth": Truth(np.zeros(3), False, {"left": np.zeros((12, 16), np.uint8)}),
            },
            r"cameras \{'left'.*'right'",
        ),
        ({"odometry": None}, r"features \{.*'odometry'"),
    ],
)
def test_append_with_other_observations_raises(tmp_path, change, match):
    record_dataset(tmp_path, [1])
    obs = dataclasses.replace(synthetic_frames(0, 1)[0][0], **change)
    other = DatasetMeta.from_observation(
        obs,
        robot="pioneer",
        action_names=["v_m_s", "w_rad_s"],
        laser_angles_rad=make_meta().laser_angles_rad,
        label_semantics=make_meta().label_semantics,
    )
    with pytest.raises(DatasetError, match=r"meta\.json: the dataset has " + match):
        Recorder(tmp_path, other)


def test_folder_with_files_but_no_meta_raises(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match=r"holds files but no meta\.json"):
        Recorder(tmp_path, make_meta())


def test_exception_in_episode_saves_frames_and_propagates(tmp_path):
    frames = synthetic_frames(0, 140)
    with Recorder(tmp_path, make_meta()) as rec:
        with pytest.raises(RuntimeError, match="simulator died"), rec.episode(seed=0) as ep:
            for frame in frames:
                ep.add(*frame)
            raise RuntimeError("simulator died")
        with rec.episode() as ep:  # the recorder carries on
            ep.add(*frames[0])
    path = tmp_path / "episode_000000.h5"
    with h5py.File(path, "r") as f:
        assert f.attrs["complete"] == False  # noqa: E712 (numpy bool)
        assert f.attrs["error"] == "RuntimeError('simulator died')"
        assert f.attrs["n_frames"] == 140
        np.testing.assert_array_equal(f["images/right"][:], expected_arrays(frames)["images/right"])
    ds = Dataset(tmp_path)
    assert [e.index for e in ds.episodes] == [1]
    assert [p for p, _ in ds.dropped] == [path]
    assert "simulator died" in ds.dropped[0][1] and "include_incomplete" in ds.dropped[0][1]
    assert [e.n_frames for e in Dataset(tmp_path, include_incomplete=True).episodes] == [140, 1]


def _bad_frames():
    obs, cmd, _ = synthetic_frames(0, 1)[0]
    images, truth = obs.images, obs.truth
    return {
        "camera name": (
            dataclasses.replace(obs, images={"left": images["left"], "rigth": images["right"]}),
            cmd,
            r"missing \['images/right'\], unexpected \['images/rigth'\]",
        ),
        "image shape": (
            dataclasses.replace(obs, images={**images, "left": images["left"][:, :-1]}),
            cmd,
            r"images/left: expected shape \(12, 16, 3\) uint8, got shape \(12, 15, 3\) uint8",
        ),
        "image dtype": (
            dataclasses.replace(obs, images={**images, "left": images["left"] / 255.0}),
            cmd,
            r"images/left: expected shape \(12, 16, 3\) uint8, got shape \(12, 16, 3\) float64",
        ),
        "laser rays": (
            dataclasses.replace(obs, laser_m=obs.laser_m[:5]),
            cmd,
            r"laser_m: expected shape \(9,\) float32, got shape \(5,\)",
        ),
        "no truth": (dataclasses.replace(obs, truth=None), cmd, r"missing \['pose', 'collision'"),
        "label shape": (
            dataclasses.replace(obs, truth=Truth(truth.pose, False, {**truth.labels, "left": 0})),
            cmd,
            r"labels/left: expected shape \(12, 16\) uint8, got shape \(\)",
        ),
        "manoeuvre": (obs, Manoeuvre("up"), r"action_executed: expected shape \(2,\)"),
    }


@pytest.mark.parametrize("case", list(_bad_frames()))
def test_bad_frame_raises_and_nothing_is_stored(tmp_path, case):
    obs, cmd, match = _bad_frames()[case]
    with Recorder(tmp_path, make_meta()) as rec, rec.episode() as ep:
        with pytest.raises(ValueError, match=match):
            ep.add(obs, executed=cmd)
        ep.add(*synthetic_frames(0, 1)[0])
    with Dataset(tmp_path).episode(0) as ep:
        assert ep.n_frames == 1


def test_bad_action_and_attrs(tmp_path):
    with Recorder(tmp_path, make_meta()) as rec:
        with pytest.raises(ValueError, match="'complete' is reserved"):
            rec.episode(complete=True)
        with pytest.raises(ValueError, match="attr 'pose' must be a str, bool, int or float"):
            rec.episode(pose=[1, 2])
        with rec.episode() as ep:
            with pytest.raises(TypeError, match="must be a Command or a Manoeuvre"):
                ep.add(synthetic_frames(0, 1)[0][0], executed=(0.1, 0.2))
            with pytest.raises(RuntimeError, match="still open"):
                rec.episode()
        with pytest.raises(RuntimeError, match="episode is closed"):
            ep.add(*synthetic_frames(0, 1)[0])
    with pytest.raises(RuntimeError, match=r"Recorder .* is closed"):
        rec.episode()
    assert [e.index for e in Dataset(tmp_path).episodes] == [0]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"robot": ""}, "robot must be a non-empty str"),
        ({"cameras": {"a/b": {"height": 2, "width": 2}}}, "cameras must map camera names"),
        ({"action_names": []}, "action_names must be a non-empty list"),
        ({"laser_angles_rad": [0.0]}, r"features\['laser_m'\] must be float32 of shape \[1\]"),
        ({"laser_angles_rad": None}, "unknown field 'laser_m' \\(set laser_angles_rad\\)"),
        ({"robot_config": {"f": object()}}, "robot_config must be JSON-serialisable"),
    ],
)
def test_meta_validation(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(make_meta(), **change)


def test_meta_features_validation():
    features = make_meta().features
    with pytest.raises(ValueError, match=r"features lacks t_s"):
        dataclasses.replace(make_meta(), features={k: v for k, v in features.items() if k != "t_s"})
    with pytest.raises(ValueError, match=r"features lacks collision"):
        dataclasses.replace(
            make_meta(), features={k: v for k, v in features.items() if k != "collision"}
        )
    with pytest.raises(ValueError, match=r"features\['pose'\] must be float64 of shape \[3\]"):
        dataclasses.replace(
            make_meta(), features={**features, "pose": {"dtype": "f4", "shape": [3]}}
        )
    obs = synthetic_frames(0, 1)[0][0]
    with pytest.raises(ValueError, match="9 laser rays but laser_angles_rad has None angles"):
        DatasetMeta.from_observation(obs, robot="pioneer", action_names=["v_m_s", "w_rad_s"])


def test_commands_round_trip_as_float32(tmp_path):
    obs = Observation(t_s=1, images={"c": np.zeros((1, 1, 3), np.uint8)})
    meta = DatasetMeta.from_observation(obs, robot="pioneer", action_names=["v_m_s", "w_rad_s"])
    with Recorder(tmp_path, meta) as rec, rec.episode() as ep:
        ep.add(obs, Command(0.1, -0.2), Command(1, 2))
    with Dataset(tmp_path).episode(0) as ep:
        frame = ep.frame(0)
    assert frame["t_s"] == 1.0 and frame["t_s"].dtype == np.float64
    np.testing.assert_array_equal(frame["action_executed"], np.float32([0.1, -0.2]))
    np.testing.assert_array_equal(frame["action_expert"], [1, 2])
    np.testing.assert_array_equal(frame["gyro_rad_s"], [0, 0, 0])


@pytest.mark.parametrize("durable", [False, True])
def test_durable_recorder_fsyncs_each_finished_episode(tmp_path, monkeypatch, durable):
    import visavoid.data.recorder as recorder_module

    synced = []
    monkeypatch.setattr(recorder_module, "_fsync", lambda path: synced.append(Path(path).name))
    record_dataset(tmp_path / "ds", [3, 2], durable=durable)
    episodes = [n for n in synced if n.startswith("episode_")]
    assert episodes == (
        ["episode_000000.h5.partial", "episode_000001.h5.partial"] if durable else []
    )


def test_extras_and_camera_free_frames_round_trip(tmp_path):
    obs = Observation(t_s=0.5, images={}, gyro_rad_s=np.zeros(3, np.float32))
    flow = np.arange(1536, dtype=np.float32)
    meta = DatasetMeta.from_observation(
        obs,
        robot="pioneer",
        action_names=["v", "w"],
        extras={"flow": flow, "unmatched": np.int32(3)},
    )
    assert meta.features["extra/flow"] == {"dtype": "float32", "shape": [1536]}
    with Recorder(tmp_path, meta) as rec, rec.episode() as ep:
        ep.add(obs, executed=Command(0.2, 0.0), extras={"flow": flow, "unmatched": 7})
        with pytest.raises(ValueError, match="missing"):
            ep.add(obs, executed=Command(0.2, 0.0))
    with Dataset(tmp_path).episode(0) as ep:
        np.testing.assert_array_equal(ep["extra/flow"][0], flow)
        assert ep["extra/unmatched"][0] == 7
