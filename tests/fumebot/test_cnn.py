"""The FumeBot CNN pilot: the published layer shapes, memory inputs, training, int8, files."""

from __future__ import annotations

import dataclasses
import inspect
import json
import typing

import numpy as np
import pytest
import torch

from visavoid.errors import CheckpointError, ConfigError
from visavoid.fumebot.cnn import (
    ARCHS,
    MEMORY,
    CNNConfig,
    CNNPilot,
    RayBranchNet,
    _ray_loss,
    _WeightAverage,
    block_shapes,
    build_network,
)
from visavoid.fumebot.samples import BALANCE, RAY_COUNT, KeySamples

PAPER_SHAPES = [
    (96, 13, 18),  # conv 96 11x11 stride 4 + ReLU on 60x80
    (96, 8, 10),  # max pool 3/2, zero padding 1
    (256, 3, 4),  # conv 256 5x5 + ReLU, max pool 3/2, padding 1
    (384, 3, 4),  # conv 384 3x3, padding 1
    (384, 3, 4),  # conv 384 3x3, padding 1
    (256, 1, 1),  # conv 256 3x3, max pool 3/2
    (256,),  # flatten: the paper's 256 inputs of the dense layers
    (4096,),
    (4096,),
    (3,),
]


def test_the_fumebot_network_has_the_published_shapes_and_size():
    net = build_network("fumebot")
    assert [s for _, s in block_shapes(net, (1, 60, 80))] == PAPER_SHAPES
    assert sum(p.numel() for p in net.parameters()) == 21_570_243  # "about 21.6 M"
    acts = [type(m).__name__ for m in net.modules()]
    assert acts.count("ReLU") == 5 and acts.count("Tanh") == 2 and acts.count("Dropout") == 2
    # height 60 and width 80 are not interchangeable: the transposed frame gives other shapes
    assert block_shapes(net, (1, 80, 60))[0][1] == (96, 18, 13)


def _samples(n_episodes=4, n=30, seed=0):
    rng = np.random.default_rng(seed)
    gray = rng.integers(0, 256, (n_episodes * n, 60, 80), dtype=np.uint8)
    return KeySamples(
        gray=gray,
        key=rng.integers(0, 3, n_episodes * n).astype(np.int8),
        episode=np.repeat(np.arange(n_episodes), n),
        frame=np.tile(np.arange(n), n_episodes),
    )


def test_concat_memory_stacks_the_bottom_halves_of_the_frame_ten_back_and_now():
    s = _samples()
    pilot = CNNPilot(memory="concat", past_frames=10)
    x = pilot.inputs(s, np.array([45, 31, 5]))
    assert x.shape == (3, 1, 60, 80)
    np.testing.assert_array_equal(x[0, 0, :30], s.gray[35, 30:])  # old frame on top
    np.testing.assert_array_equal(x[0, 0, 30:], s.gray[45, 30:])  # current at the bottom
    np.testing.assert_array_equal(x[1, 0, :30], s.gray[30, 30:])  # clamped to its episode
    np.testing.assert_array_equal(x[2, 0, :30], s.gray[0, 30:])


def test_stack_and_recurrent_inputs_line_up_past_frames_oldest_first():
    s = _samples()
    stack = CNNPilot(memory="stack", stack_offsets=(0, 5, 10)).inputs(s, np.array([50]))
    np.testing.assert_array_equal(stack[0], s.gray[[50, 45, 40]])
    rec = CNNPilot(memory="recurrent", seq_len=4, seq_stride=2).inputs(s, np.array([50, 32]))
    np.testing.assert_array_equal(rec[0], s.gray[[44, 46, 48, 50]])
    np.testing.assert_array_equal(rec[1], s.gray[[30, 30, 30, 32]])  # episode 1 starts at 30


@pytest.mark.parametrize("memory", ["none", "concat", "stack", "recurrent"])
def test_live_history_gives_the_training_input(memory):
    s = _samples(n_episodes=1, n=40)
    pilot = CNNPilot(memory=memory, seq_len=3, seq_stride=4)
    history = pilot.new_history()
    for i in range(40):
        history.append(s.gray[i])
        if i in (0, 3, 25, 39):
            np.testing.assert_array_equal(
                pilot.input_from_history(list(history)), pilot.inputs(s, np.array([i]))
            )


def _learnable(n_episodes=6, n=60, seed=0):
    """Key = where a bright bar stands: left -> W+D, middle -> W, right -> W+A."""
    rng = np.random.default_rng(seed)
    key = rng.integers(0, 3, n_episodes * n).astype(np.int8)
    gray = rng.integers(0, 60, (len(key), 60, 80), dtype=np.uint8)
    for i, k in enumerate(key):
        x = {2: 10, 1: 40, 0: 65}[int(k)] + rng.integers(-4, 5)
        gray[i, 20:, x : x + 6] = 230
    return KeySamples(
        gray, key, np.repeat(np.arange(n_episodes), n), np.tile(np.arange(n), n_episodes)
    )


@pytest.mark.parametrize("memory", ["none", "concat", "recurrent"])
def test_a_tiny_training_run_lowers_the_loss_and_learns(memory):
    train, test = _learnable(), _learnable(n_episodes=2, seed=1)
    pilot = CNNPilot("small", memory, epochs=6, seed=0, seq_len=2).fit(train, test)
    losses = [h["loss"] for h in pilot.history_]
    assert losses[-1] < 0.7 * losses[0]
    assert pilot.history_[-1]["test_accuracy"] > 0.8
    assert pilot.history_[-1]["samples_per_s"] > 0


def test_save_load_round_trip_gives_the_same_scores(tmp_path):
    s = _learnable(n_episodes=2)
    pilot = CNNPilot("small", "stack", epochs=1, stack_offsets=(0, 3), prev_key=True).fit(s)
    pilot.meta_ = {"fps": 20.0}
    pilot.save(tmp_path / "m")
    back = CNNPilot.load(tmp_path / "m")
    assert back.memory == "stack" and back.stack_offsets == (0, 3) and back.meta_ == {"fps": 20.0}
    assert back.prev_key and back.in_channels == 5
    np.testing.assert_allclose(back.scores(s), pilot.scores(s), atol=1e-6)
    assert back.history_ == pilot.history_


def test_int8_dense_layers_keep_the_scores(tmp_path):
    s = _learnable(n_episodes=2)
    pilot = CNNPilot("small", epochs=3).fit(s)
    q = pilot.quantized()
    assert any("quantized" in type(m).__module__ for m in q.net_.modules())
    assert np.abs(q.scores(s) - pilot.scores(s)).max() < 0.05
    assert pilot.net_ is not q.net_  # the float model is untouched
    assert not any("quantized" in type(m).__module__ for m in pilot.net_.modules())
    # the FumeBot network: conv 4 and 5 (384 inputs) in int8; conv 1-3 stay float32
    full = CNNPilot("fumebot")
    full.net_ = build_network("fumebot").eval()
    kinds = [type(m).__name__ for m in full.quantized().net_.modules()]
    assert kinds.count("Conv2d") == 3 and kinds.count("UnfoldConv") == 2


def test_previous_key_planes_hold_the_key_of_the_frame_before_in_the_same_episode():
    s = _samples()
    pilot = CNNPilot(memory="stack", stack_offsets=(0, 1), prev_key=True)
    assert pilot.in_channels == 2 + 3
    x = pilot.inputs(s, np.array([45, 30, 31]))
    assert x.shape == (3, 5, 60, 80)
    np.testing.assert_array_equal(x[0, :2], s.gray[[45, 44]])
    planes = x[:, 2:]
    assert set(np.unique(planes)) == {0, 255}
    assert (planes.reshape(3, 3, -1).min(axis=2) == planes.reshape(3, 3, -1).max(axis=2)).all()
    pressed = planes[:, :, 0, 0].argmax(axis=1)
    assert (planes[:, :, 0, 0] == 255).sum(axis=1).tolist() == [1, 1, 1]
    # frame 45 reads the key of 44; 30 starts episode 1, so W; 31 reads the key of 30
    assert pressed.tolist() == [s.key[44], 1, s.key[30]]
    # a live episode gives the same input when fed the key that was pressed
    history = pilot.new_history()
    for i in range(30, 46):
        history.append(s.gray[i])
    live = pilot.input_from_history(list(history), prev_key=int(s.key[44]))
    np.testing.assert_array_equal(live, x[:1])
    with pytest.raises(ValueError, match="key index"):
        pilot.input_from_history(list(history), prev_key=3)


def _sticky(n_episodes=6, n=60, seed=0):
    """Images of noise; the key changes at random every 6 frames on average and is otherwise
    the previous one: only the previous key predicts it."""
    rng = np.random.default_rng(seed)
    keys = []
    for _ in range(n_episodes):
        k = 1
        for _ in range(n):
            if rng.random() < 1 / 6:
                k = int(rng.integers(0, 3))
            keys.append(k)
    return KeySamples(
        rng.integers(0, 256, (len(keys), 60, 80), dtype=np.uint8),
        np.array(keys, np.int8),
        np.repeat(np.arange(n_episodes), n),
        np.tile(np.arange(n), n_episodes),
    )


def test_the_previous_key_is_what_an_action_memory_model_learns_from():
    train, test = _sticky(), _sticky(n_episodes=3, seed=1)
    repeat = np.mean(CNNPilot.previous_keys(test, np.arange(len(test))) == test.key)
    with_key = CNNPilot("small", epochs=6, prev_key=True, key_noise=0.2, seed=0).fit(train)
    without = CNNPilot("small", epochs=6, seed=0).fit(train)
    assert with_key.accuracy(test) >= repeat - 0.03 > 0.75
    assert without.accuracy(test) < 0.6


def test_each_epoch_of_a_long_run_is_the_shorter_run():
    """A table of accuracies at 12, 15, 20 and 40 epochs may be read off one 40-epoch run:
    nothing in training depends on the number of epochs still to come."""
    train, test = _learnable(n_episodes=3), _learnable(n_episodes=1, seed=1)
    short = CNNPilot("small", epochs=2, seed=3).fit(train, test)
    long = CNNPilot("small", epochs=4, seed=3).fit(train, test)
    for a, b in zip(short.history_, long.history_[:2], strict=True):
        assert a["loss"] == b["loss"] and a["test_accuracy"] == b["test_accuracy"]
    assert long.history_[3]["loss"] != short.history_[1]["loss"]


def test_a_side_clearance_head_learns_its_target_and_leaves_the_keys_alone(tmp_path):
    """The side head (the clearance beside the robot, from the simulator) trains with the
    keys; scores stay three keys, the file round trip keeps the head."""
    train, test = _learnable(), _learnable(n_episodes=2, seed=1)
    for s in (train, test):  # "an obstacle on the right" whenever the bar says turn left
        s.side = np.repeat((s.key != 0).astype(np.float32)[:, None], 8, axis=1)
    pilot = CNNPilot("small", "stack", stack_offsets=(0, 2), epochs=6, side_weight=2.0).fit(
        train, test
    )
    estimate = pilot.side(test)
    assert estimate.shape == (len(test), 8)
    assert np.abs(estimate - test.side).mean() < 0.5 * np.abs(test.side.mean() - test.side).mean()
    assert pilot.scores(test).shape == (len(test), 3)
    assert pilot.history_[-1]["test_accuracy"] > 0.8
    pilot.save(tmp_path / "side")
    back = CNNPilot.load(tmp_path / "side")
    assert back.side_weight == 2.0
    np.testing.assert_allclose(back.side(test), estimate, atol=1e-6)
    np.testing.assert_allclose(back.quantized().scores(test).sum(1), 1.0, atol=1e-5)
    x = back.inputs(test, np.arange(40))  # one pass gives both outputs, as driving reads them
    scores, heads = back.outputs_of_inputs(x, batch=16)
    np.testing.assert_allclose(scores, back.scores(test, np.arange(40)), atol=1e-6)
    np.testing.assert_allclose(heads["side"], estimate[:40], atol=1e-6)
    plain = CNNPilot("small", epochs=1).fit(_learnable(n_episodes=1))
    assert plain.outputs_of_inputs(plain.inputs(test, np.arange(3)))[1] == {}
    with pytest.raises(ValueError, match="needs samples with side"):
        CNNPilot("small", side_weight=1.0).fit(_learnable(n_episodes=1))
    with pytest.raises(ValueError, match="no side clearance head"):
        CNNPilot("small", epochs=1).fit(_learnable(n_episodes=1)).side(test)
    with pytest.raises(ValueError, match="side_weight"):
        CNNPilot(side_weight=-1)


def test_mirroring_flips_the_frames_and_swaps_left_and_right():
    s = _learnable(n_episodes=1)
    s.side = np.tile(np.arange(8, dtype=np.float32), (len(s), 1))  # left 0-3, right 4-7
    pilot = CNNPilot("small", "stack", stack_offsets=(0, 1), prev_key=True)
    x, y = pilot.inputs(s, np.arange(4, 10)), s.key[4:10].astype(np.int64)
    flip = np.array([True, False, True, False, True, False])
    mx, my, ms = pilot._mirrored(x, y, s.side[4:10], flip)
    np.testing.assert_array_equal(mx[flip, :2], x[flip, :2, :, ::-1])  # both frames flipped
    np.testing.assert_array_equal(mx[~flip], x[~flip])
    assert my[flip].tolist() == (2 - y[flip]).tolist() and my[~flip].tolist() == y[~flip].tolist()
    prev = pilot.previous_keys(s, np.arange(4, 10))
    assert (mx[flip, 2:, 0, 0].argmax(1) == 2 - prev[flip]).all()  # previous key swapped too
    assert ms[0].tolist() == [4, 5, 6, 7, 0, 1, 2, 3] and ms[1].tolist() == list(range(8))
    assert x[0, 0, 0, 0] == pilot.inputs(s, np.arange(4, 5))[0, 0, 0, 0]  # inputs untouched
    trained = CNNPilot("small", epochs=4, mirror=True, seed=0).fit(s, _learnable(2, seed=1))
    assert trained.history_[-1]["test_accuracy"] > 0.8  # the bar task is mirror-symmetric
    rays = np.tile(np.arange(RAY_COUNT, dtype=np.float32), (6, 1))  # left to right
    *_, mr = pilot._mirrored(x, y, s.side[4:10], flip, rays)
    assert mr[0].tolist() == list(range(RAY_COUNT))[::-1] and mr[1].tolist() == rays[1].tolist()


def test_a_ray_range_head_learns_what_the_frame_shows_beside_the_side_head(tmp_path):
    """Ray targets: the bar's column says how near "the obstacle" is on every ray. With the
    side head as well, each head reads its own outputs; both survive a save and load."""
    train, test = _learnable(), _learnable(n_episodes=2, seed=1)
    for s in (train, test):
        s.rays = np.repeat((s.key / 2.0).astype(np.float32)[:, None], RAY_COUNT, axis=1)
        s.side = np.repeat((s.key == 1).astype(np.float32)[:, None], 8, axis=1)
    pilot = CNNPilot("small", epochs=6, side_weight=1.0, ray_weight=2.0).fit(train, test)
    rays, side = pilot.rays(test), pilot.side(test)
    assert rays.shape == (len(test), RAY_COUNT) and side.shape == (len(test), 8)
    for got, want in ((rays, test.rays), (side, test.side)):
        assert np.abs(got - want).mean() < 0.5 * np.abs(want.mean() - want).mean()
    pilot.save(tmp_path / "r")
    back = CNNPilot.load(tmp_path / "r")
    assert (back.side_weight, back.ray_weight) == (1.0, 2.0)
    np.testing.assert_allclose(back.rays(test), rays, atol=1e-6)
    with pytest.raises(ValueError, match="needs samples with ray targets"):
        CNNPilot("small", ray_weight=1.0).fit(_learnable(n_episodes=1))
    with pytest.raises(ValueError, match="no ray range head"):
        CNNPilot("small", epochs=1).fit(_learnable(n_episodes=1)).rays(test)
    with pytest.raises(ValueError, match="ray_weight"):
        CNNPilot(ray_weight=101)


@pytest.mark.parametrize("arch", ["small", "fumebot"])
def test_the_ray_head_is_a_branch_off_the_convolutional_features(arch):
    """The rays do not pass the key head's dropout bottleneck: the branch reads the flattened
    convolutional features, and changing it leaves the key and side outputs as they were."""
    net = build_network(arch, 1, "none", side_outputs=8, ray_outputs=RAY_COUNT).eval()
    assert isinstance(net, RayBranchNet)
    x = torch.rand(2, 1, 60, 80)
    with torch.no_grad():
        before = net(x)
        assert before.shape == (2, 3 + 8 + RAY_COUNT)
        net.rays[-1].bias.add_(1.0)
        after = net(x)
    assert torch.equal(after[:, :11], before[:, :11])
    assert torch.allclose(after[:, 11:], before[:, 11:] + 1.0)
    assert not isinstance(build_network(arch, 1, "none", side_outputs=8), RayBranchNet)


@pytest.mark.parametrize("memory, channels", [("none", 1), ("stack", 3)])
def test_a_column_ray_branch_reads_the_input_at_a_quarter_of_its_columns(
    memory, channels, tmp_path
):
    """With `ray_columns` the ray branch also reads a map of its own that keeps 20 of the 80
    columns: a change in one of the frame's last columns reaches it, and the key head does
    not see the column map; the setting survives a save and load."""
    net = build_network("small", channels, memory, ray_outputs=RAY_COUNT, ray_columns=True)
    assert [tuple(s) for _, s in block_shapes(net.columns, (channels, 60, 80))][-2:] == [
        (32, 2, 20),
        (32 * 2 * 20,),
    ]
    x = torch.rand(1, channels, 60, 80)
    with torch.no_grad():
        before = net.eval()(x)
        net.columns[0].bias.add_(1.0)
        after = net(x)
    assert torch.equal(after[:, :3], before[:, :3])
    assert not torch.allclose(after[:, 3:], before[:, 3:])
    for bad in ({"ray_outputs": 0}, {"memory": "recurrent", "ray_outputs": RAY_COUNT}):
        with pytest.raises(ValueError, match="ray_columns"):
            build_network("small", **{"in_channels": 1, "ray_columns": True, **bad})
    with pytest.raises(ValueError, match="ray_columns"):
        CNNPilot(ray_columns=True)
    s = _learnable(n_episodes=2)
    s.rays = np.repeat((s.key / 2.0).astype(np.float32)[:, None], RAY_COUNT, axis=1)
    model = CNNPilot("small", epochs=1, ray_weight=1.0, ray_columns=True).fit(s)
    model.save(tmp_path / "c")
    back = CNNPilot.load(tmp_path / "c")
    assert back.ray_columns and isinstance(back.net_.columns, torch.nn.Sequential)
    np.testing.assert_allclose(back.rays(s), model.rays(s), atol=1e-6)


def test_the_ray_loss_counts_a_miss_near_an_obstacle_more_than_one_in_the_open():
    near, far = torch.tensor([[0.1]]), torch.tensor([[1.0]])
    assert _ray_loss(near + 0.1, near) > 5 * _ray_loss(far - 0.1, far)
    assert float(_ray_loss(far, far)) == 0.0


def test_models_of_the_retired_ray_quantile_load_and_drive_but_do_not_resume(tmp_path):
    """`ray_quantile` (the ray head's pinball loss, measured no help) is retired: a model
    saved with it, null or a number, still loads and drives; a run trained with a number
    cannot go on, and the error names the option and the fix."""
    s = _learnable(n_episodes=2)
    s.rays = np.repeat((s.key / 2.0).astype(np.float32)[:, None], RAY_COUNT, axis=1)
    pilot = CNNPilot("small", epochs=1, ray_weight=1.0).fit(s, on_epoch=_saving(tmp_path / "m"))
    doc = json.loads((tmp_path / "m.json").read_text())
    assert "ray_quantile" not in doc["params"]
    x = pilot.inputs(s, np.arange(5))
    for value in (None, 0.3):
        doc["params"]["ray_quantile"] = value  # as every model saved before the retirement
        (tmp_path / "old.json").write_text(json.dumps(doc))
        (tmp_path / "old.npz").write_bytes((tmp_path / "m.npz").read_bytes())
        back = CNNPilot.load(tmp_path / "old")
        np.testing.assert_allclose(
            back.outputs_of_inputs(x)[1]["rays"], pilot.outputs_of_inputs(x)[1]["rays"], atol=1e-6
        )
    state_path = tmp_path / "m.train.pt"
    state = torch.load(state_path, weights_only=True)
    for value in (None, 0.3):
        params = {**json.loads(state["params"]), "ray_quantile": value}
        torch.save({**state, "params": json.dumps(params, sort_keys=True)}, state_path)
        again = CNNPilot("small", epochs=2, ray_weight=1.0)
        if value is None:
            assert len(again.fit(s, resume=tmp_path / "m").history_) == 2
            continue
        with pytest.raises(
            CheckpointError, match=r"ray_quantile 0.3 \(--ray-quantile\), an option retired"
        ) as e:
            again.fit(s, resume=tmp_path / "m")
        assert "still loads and drives" in str(e.value)
        assert "--overwrite instead of --resume" in str(e.value)
    with pytest.raises(TypeError, match="ray_quantile"):
        CNNPilot(ray_weight=1.0, ray_quantile=0.3)


def _saving(path):
    def save(model, record):
        model.save(path)
        model.save_training_state(path)

    return save


@pytest.mark.parametrize("memory", ["none", "recurrent"])
def test_a_resumed_run_ends_where_an_unbroken_run_ends(tmp_path, memory):
    """Stopped after one epoch and resumed (the paper's 40 epochs of the published network
    take hours here), a run gives the weights and history of one that never stopped."""
    train, test = _learnable(n_episodes=3), _learnable(n_episodes=1, seed=1)
    kw = {"seed": 3, "seq_len": 2, "balance": "undersample"}
    whole = CNNPilot("small", memory, epochs=3, **kw).fit(train, test)
    CNNPilot("small", memory, epochs=1, **kw).fit(train, test, on_epoch=_saving(tmp_path / "m"))
    resumed = CNNPilot("small", memory, epochs=3, **kw).fit(
        train, test, resume=tmp_path / "m", on_epoch=_saving(tmp_path / "m")
    )
    assert [h["loss"] for h in resumed.history_] == [h["loss"] for h in whole.history_]
    a, b = whole.net_.state_dict(), resumed.net_.state_dict()
    assert a.keys() == b.keys()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    assert len(CNNPilot.load(tmp_path / "m").history_) == 3  # saved as it went on


def test_the_weight_average_is_what_is_saved_and_does_not_change_training(tmp_path):
    """The averaged weights are tested, saved and driven; Adam goes on from the raw ones,
    so the raw weights are those of a run without the average, and a resumed averaged run
    ends where an unbroken one ends."""
    train, test = _learnable(n_episodes=3), _learnable(n_episodes=1, seed=1)
    plain = CNNPilot("small", epochs=3, seed=2).fit(train, test)
    whole = CNNPilot("small", epochs=3, seed=2, average=0.9)
    whole.fit(train, test, on_epoch=_saving(tmp_path / "whole"))
    raw = torch.load(tmp_path / "whole.train.pt", weights_only=True)["model"]
    ours, theirs = plain.net_.state_dict(), whole.net_.state_dict()
    assert all(np.array_equal(raw[k].numpy(), ours[k].numpy()) for k in ours)
    moved = [float((theirs[k] - ours[k]).abs().max()) for k in ours]
    assert min(moved) > 0  # every tensor of the average lags behind the raw weights
    assert [h["test_accuracy_raw"] for h in whole.history_] == [
        h["test_accuracy"] for h in plain.history_
    ]
    back = CNNPilot.load(tmp_path / "whole")
    assert back.average == 0.9
    x = back.inputs(test, np.arange(20))
    assert np.allclose(back.scores_of_inputs(x), whole.scores_of_inputs(x))
    CNNPilot("small", epochs=1, seed=2, average=0.9).fit(
        train, test, on_epoch=_saving(tmp_path / "m")
    )
    resumed = CNNPilot("small", epochs=3, seed=2, average=0.9).fit(
        train, test, resume=tmp_path / "m"
    )
    a, b = whole.net_.state_dict(), resumed.net_.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    with pytest.raises(CheckpointError, match="differs in average"):
        CNNPilot("small", epochs=3, seed=2).fit(train, resume=tmp_path / "m")
    with pytest.raises(ValueError, match=r"The cnn model's average must be < 1\. Got 1\.0\."):
        CNNPilot(average=1.0)


def test_the_average_warm_up_sets_how_old_the_averaged_steps_are():
    """Warm-up 2 is the plain mean of the first weights and every step's until the decay
    takes over; the usual 10 weighs the recent steps more; the setting is saved."""
    net = torch.nn.Linear(1, 1, bias=False)
    got = {}
    for warmup in (2.0, 10.0):
        with torch.no_grad():
            net.weight.fill_(0.0)
        avg = _WeightAverage(net, 0.999, warmup)
        for step in (1.0, 2.0, 3.0):
            with torch.no_grad():
                net.weight.fill_(step)
            avg.update()
        got[warmup] = float(avg.averaged()[0])
    assert got[2.0] == pytest.approx(1.5)  # the mean of 0, 1, 2, 3
    # 10: decays 1/10, 2/11, 3/12: each step's weight moves the average by 9/10, 9/11, 9/12
    want = 0.0
    for n, step in enumerate((1.0, 2.0, 3.0)):
        want += (step - want) * (1 - (1 + n) / (10 + n))
    assert got[10.0] == pytest.approx(want) and got[10.0] > got[2.0]
    with torch.no_grad():
        net.weight.fill_(0.0)
    capped = _WeightAverage(net, 0.5, 2.0)
    for step in (1.0, 2.0, 3.0):
        with torch.no_grad():
            net.weight.fill_(step)
        capped.update()
    assert float(capped.averaged()[0]) == pytest.approx(2.125)  # 0.5, 1.25, 2.125: decay 0.5
    pilot = CNNPilot("small", average=0.99, average_warmup=2)
    assert pilot.params()["average_warmup"] == 2.0 and CNNPilot().average_warmup == 10.0
    with pytest.raises(ValueError, match=r"The cnn model's average_warmup must be > 1\. Got 1"):
        CNNPilot(average=0.99, average_warmup=1.0)


def test_resuming_refuses_other_settings_missing_and_corrupt_states(tmp_path):
    train = _learnable(n_episodes=2)
    with pytest.raises(CheckpointError, match="nothing to resume"):
        CNNPilot("small", epochs=2).fit(train, resume=tmp_path / "m")
    CNNPilot("small", epochs=1, seed=1).fit(train, on_epoch=_saving(tmp_path / "m"))
    with pytest.raises(CheckpointError, match="differs in memory, stack_offsets"):
        CNNPilot("small", "stack", stack_offsets=(0, 2), epochs=2, seed=1).fit(
            train, resume=tmp_path / "m"
        )
    with pytest.raises(ValueError, match="done 1 epochs already"):
        CNNPilot("small", epochs=1, seed=1).fit(train, resume=tmp_path / "m")
    state = tmp_path / "m.train.pt"
    state.write_bytes(state.read_bytes()[:200])  # a run killed mid-write, without the rename
    with pytest.raises(CheckpointError, match="not a readable training state"):
        CNNPilot("small", epochs=2, seed=1).fit(train, resume=tmp_path / "m")
    with pytest.raises(RuntimeError, match="from fit"):
        CNNPilot("small").save_training_state(tmp_path / "x")


def test_bad_files_and_parameters_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        CNNPilot.load(tmp_path / "missing")
    s = _learnable(n_episodes=1)
    CNNPilot("small", epochs=1).fit(s).save(tmp_path / "m")
    doc = json.loads((tmp_path / "m.json").read_text())
    doc["params"]["arch"] = "fumebot"  # the weights are the small network's
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    (tmp_path / "bad.npz").write_bytes((tmp_path / "m.npz").read_bytes())
    with pytest.raises(CheckpointError, match=r"different models|holds arrays"):
        CNNPilot.load(tmp_path / "bad")
    doc["format"] = "something-else"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="not a visavoid CNN"):
        CNNPilot.load(tmp_path / "bad")
    for kwargs, match in (
        ({"arch": "vgg"}, "arch"),
        ({"memory": "lstm"}, "memory"),
        ({"epochs": 0}, "epochs"),
        ({"stack_offsets": (0, 0)}, "distinct"),
        ({"memory": "recurrent", "prev_key": True}, "prev_key"),
        ({"prev_key": True, "key_noise": 1.0}, "key_noise"),
        ({"key_noise": 0.3}, "needs prev_key"),
    ):
        with pytest.raises(ValueError, match=match):
            CNNPilot(**kwargs)
    with pytest.raises(RuntimeError, match="not trained"):
        CNNPilot().scores_of_inputs(np.zeros((1, 1, 60, 80), np.uint8))


def test_unfolded_convolutions_compute_the_same_as_the_convolutions():
    import torch

    from visavoid.fumebot.cnn import UnfoldConv
    from visavoid.fumebot.cnn_nets import _unfold_convs

    torch.manual_seed(0)
    conv = torch.nn.Conv2d(8, 5, 3, stride=2)
    x = torch.randn(2, 8, 9, 11)
    with torch.no_grad():
        torch.testing.assert_close(UnfoldConv(conv)(x), conv(x), rtol=1e-5, atol=1e-5)
        net = build_network("fumebot").eval()
        frames = torch.rand(3, 1, 60, 80)
        before = net(frames)
        _unfold_convs(net)
        kinds = [type(m).__name__ for m in net.modules()]
        assert kinds.count("Conv2d") == 1 and kinds.count("UnfoldConv") == 4  # conv1 stays
        torch.testing.assert_close(net(frames), before, rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="unpadded"):
        UnfoldConv(torch.nn.Conv2d(2, 2, 3, padding=1))


onnxruntime = pytest.importorskip("onnxruntime", reason="the onnx extra is not installed")


@pytest.mark.parametrize("memory", ["none", "stack"])
def test_onnx_runtime_gives_the_torch_scores_and_int8_keeps_the_accuracy(memory):
    train, test = _learnable(), _learnable(n_episodes=2, seed=1)
    pilot = CNNPilot("small", memory, epochs=5, seed=0, stack_offsets=(0, 2)).fit(train)
    exact = pilot.onnx(int8=False)
    np.testing.assert_allclose(exact.scores(test), pilot.scores(test), atol=1e-5)
    fast = pilot.onnx(int8=True)
    assert {"ConvInteger", "MatMulInteger"} <= set(fast.onnx_ops_)
    assert "ConvInteger" not in exact.onnx_ops_
    assert abs(fast.accuracy(test) - pilot.accuracy(test)) <= 0.005 + 1e-9
    assert np.abs(fast.scores(test) - pilot.scores(test)).max() < 0.1
    one = pilot.inputs(test, np.array([5]))
    np.testing.assert_allclose(fast.scores_of_inputs(one), fast.scores(test, np.array([5])))


def test_the_onnx_path_refuses_recurrent_models():
    pilot = CNNPilot("small", "recurrent", epochs=1, seq_len=2).fit(_learnable(n_episodes=2))
    with pytest.raises(ValueError, match="recurrent"):
        pilot.onnx()


# ------------------------------------------------------------------------ the config
CONFIG_ERRORS = {
    "range": ({"epochs": 0}, "The cnn model's epochs must be ≥ 1. Got 0."),
    "range, open": ({"lr": 1.0}, "The cnn model's lr must be < 1. Got 1.0."),
    "range, an offset": (
        {"stack_offsets": (0, -2)},
        "The cnn model's stack_offsets.1 must be ≥ 0. Got -2.",
    ),
    "a whole number": ({"batch_size": 2.5}, "The cnn model's batch_size must be a whole number."),
    "choice": ({"arch": "vgg"}, "The cnn model's arch must be one of 'fumebot' or 'small'."),
    "choice of balance": (
        {"balance": "all"},
        "The cnn model's balance must be one of 'undersample', 'weights' or 'none'. Got 'all'.",
    ),
    "distinct offsets": (
        {"stack_offsets": (0, 0)},
        "The cnn model's stack_offsets: needs at least one frame count, all distinct. Got (0, 0).",
    ),
    "cross-field, key noise": (
        {"key_noise": 0.3},
        "The cnn model: key_noise needs prev_key (it randomises the previous key). Got "
        "key_noise 0.3 without prev_key.",
    ),
    "cross-field, recurrent": (
        {"memory": "recurrent", "prev_key": True},
        "The cnn model: prev_key works with memory none, concat or stack",
    ),
    "cross-field, ray columns": (
        {"ray_columns": True, "ray_weight": 1.0, "memory": "recurrent"},
        "The cnn model: ray_columns needs ray_weight > 0 and memory none, concat or stack (it "
        "widens the ray head's branch). Got ray_weight 1.0 and memory recurrent.",
    ),
}


@pytest.mark.parametrize(("options", "message"), CONFIG_ERRORS.values(), ids=CONFIG_ERRORS)
def test_a_bad_setting_raises_one_config_error_naming_it(options, message):
    """Range, choice and cross-field errors alike: one `ConfigError` in one template, from
    the pilot's keywords and from the config itself."""
    for make in (CNNPilot, CNNConfig):
        with pytest.raises(ConfigError) as e:
            make(**options)
        assert str(e.value).startswith(message), str(e.value)


def test_the_config_is_the_pilots_settings_and_attributes():
    """`CNNPilot(...)` keeps its keywords, each a field of `CNNConfig` with the same default;
    the fields are read-only attributes; `lr` None is the arch's rate, chosen at once."""
    keywords = list(inspect.signature(CNNPilot).parameters)
    assert keywords == [f.name for f in dataclasses.fields(CNNConfig)]
    assert CNNPilot().config == CNNConfig() and CNNPilot("fumebot").config.lr == 1e-4
    assert CNNConfig(arch="fumebot", memory="recurrent").lr == 1e-3 == CNNConfig().lr
    for name, values in (("arch", ARCHS), ("memory", MEMORY), ("balance", BALANCE)):
        assert typing.get_args(CNNConfig.__pydantic_fields__[name].annotation) == values
    pilot = CNNPilot("small", "stack", stack_offsets=[0, 2], epochs=1, ray_weight=1)
    assert pilot.stack_offsets == (0, 2) and pilot.ray_weight == 1.0 and pilot.arch == "small"
    assert pilot.params() == {**dataclasses.asdict(pilot.config), "stack_offsets": [0, 2]}
    assert CNNPilot.from_config(pilot.config).config == pilot.config
    with pytest.raises(AttributeError):
        pilot.epochs = 3  # the config says what the pilot is


def test_the_config_round_trips_through_the_model_file(tmp_path):
    """What `params()` gives is what the file saves and what loading builds again; a model
    saved before the config (no `threads`) loads with its default."""
    s = _learnable(n_episodes=1)
    settings = dict(
        memory="stack",
        stack_offsets=(0, 2),
        epochs=1,
        lr=0.002,
        batch_size=16,
        balance="weights",
        prev_key=True,
        key_noise=0.2,
        mirror=True,
        average=0.9,
        average_warmup=2.0,
        seed=3,
        threads=1,
    )
    pilot = CNNPilot("small", **settings).fit(s)
    pilot.save(tmp_path / "m")
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["params"] == pilot.params() and doc["format_version"] == 1
    back = CNNPilot.load(tmp_path / "m")
    assert back.config == pilot.config and back.params() == pilot.params()
    np.testing.assert_allclose(back.scores(s), pilot.scores(s), atol=1e-6)
    del doc["params"]["threads"]  # as models saved before the config
    (tmp_path / "old.json").write_text(json.dumps(doc))
    (tmp_path / "old.npz").write_bytes((tmp_path / "m.npz").read_bytes())
    old = CNNPilot.load(tmp_path / "old")
    assert old.threads is None and old.config == dataclasses.replace(pilot.config, threads=None)
    doc["params"]["average"] = 1.5
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    (tmp_path / "bad.npz").write_bytes((tmp_path / "m.npz").read_bytes())
    with pytest.raises(CheckpointError, match=r"bad.json: bad parameters \(The cnn model's "):
        CNNPilot.load(tmp_path / "bad")
