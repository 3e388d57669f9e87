"""The cnn policy: keys to commands, the paper's rejection rule, memory over an episode, the
ray memory and its guards (veto, path check, sweep check, brake), the typed config."""

from __future__ import annotations

import numpy as np
import pytest
from tests.fumebot.pilots import ray_pilot
from tests.fumebot.test_cnn import _learnable

from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.driving import fumebot_config
from visavoid.fumebot.operator import KEYS
from visavoid.policies import make_policy
from visavoid.robot.fumebot_keys import motion_command
from visavoid.robot.interfaces import Command, Observation, Odometry


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("cnn") / "m"
    CNNPilot("small", "concat", epochs=4, past_frames=3).fit(_learnable()).save(path)
    return path


@pytest.fixture(scope="module")
def ray_model(tmp_path_factory):
    """A memoryless model with a ray range head (its estimates are replaced in each test)."""
    return ray_pilot(tmp_path_factory.mktemp("rays") / "rays")


def _ray_policy(ray_model, hold_s=3.0, **guard):
    """The cnn policy on `ray_model`, never rejecting, with a ray memory of `hold_s` and the
    `guard` settings."""
    return make_policy(
        "cnn",
        fumebot_config(),
        model=str(ray_model),
        threshold=0.0,
        memory={"hold_s": hold_s},
        guard=guard,
    )


def _says(policy, scores, rays=None):
    """Make the policy's network give `scores` (3,) and ray ranges `rays` (none seen by
    default) on every frame."""
    from visavoid.fumebot.samples import RAY_COUNT

    rays = np.ones(RAY_COUNT, np.float32) if rays is None else rays
    policy.pilot.outputs_of_inputs = lambda x: (
        np.array([scores], np.float32),
        {"rays": rays[None]},
    )


#: class scores that make the network press each key
KEY_SCORES = {"W+A": [0.8, 0.1, 0.1], "W": [0.1, 0.8, 0.1], "W+D": [0.1, 0.1, 0.8]}


def _frame(bar_x):
    rgb = np.full((120, 160, 3), 20, np.uint8)
    rgb[40:, 2 * bar_x : 2 * bar_x + 12] = 230
    return rgb


def test_keys_become_fumebot_motions_with_their_scores(model):
    config = fumebot_config()
    policy = make_policy("cnn", config, model=str(model), threshold=0.0)
    policy.reset()
    cmd = policy.act(Observation(0.0, {"front": _frame(10)}))
    assert policy.info["key"] == "W+D" and cmd == motion_command("W+D", config)
    assert set(policy.info["scores"]) == {"W+A", "W", "W+D"}
    assert sum(policy.info["scores"].values()) == pytest.approx(1.0, abs=1e-3)
    for _ in range(4):  # the memory needs the past frames to see the bar in both halves
        policy.act(Observation(0.0, {"front": _frame(65)}))
    assert policy.info["key"] == "W+A"
    decision = policy.decide(Observation(0.0, {"front": _frame(65)}))  # the typed record
    assert decision.action == motion_command("W+A", config) and decision.mode == "drive"
    assert set(decision.scores) == {"W+A", "W", "W+D"} and decision.info["key"] == "W+A"
    assert decision.as_info() == policy.info


def test_an_uncertain_prediction_is_rejected_and_the_robot_stops(model):
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=1.0)
    cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
    assert cmd == Command(0.0, 0.0)
    assert policy.info["rejected"] and policy.info["key"] is None
    assert policy.info["mode"] == "rejected"


def test_the_switch_margin_keeps_the_key_until_another_beats_it_by_the_margin(model):
    def keys(margin, said):
        policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.0,
                             switch_margin=margin)  # fmt: skip
        pressed = []
        for scores in said:
            policy.pilot.outputs_of_inputs = lambda x, s=scores: (np.array([s], np.float32), {})
            policy.act(Observation(0.0, {"front": _frame(40)}))
            pressed.append(policy.info["key"])
        return pressed

    said = [[0.45, 0.1, 0.45 - 0.01], [0.40, 0.1, 0.50], [0.30, 0.1, 0.60], [0.62, 0.1, 0.28]]
    # without the margin the highest score wins every frame: a weave
    assert keys(0.0, said) == ["W+A", "W+D", "W+D", "W+A"]
    # with 0.25: W+D beats the pressed W+A by 0.10, then by 0.30 (it switches); W+A then
    # beats W+D by 0.34
    assert keys(0.25, said) == ["W+A", "W+A", "W+D", "W+A"]
    assert keys(1.0, said) == ["W+A"] * 4  # never beaten by the whole scale: never switches
    # the rejection rule still reads the highest score, and a rejected frame keeps nothing
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.7,
                         switch_margin=0.5)  # fmt: skip
    for scores, key in (([0.8, 0.1, 0.1], "W+A"), ([0.3, 0.05, 0.65], None),
                        ([0.2, 0.1, 0.7], "W+D")):  # fmt: skip
        policy.pilot.outputs_of_inputs = lambda x, s=scores: (np.array([s], np.float32), {})
        policy.act(Observation(0.0, {"front": _frame(40)}))
        assert policy.info["key"] == key
    with pytest.raises(ValueError, match="switch_margin"):
        make_policy("cnn", fumebot_config(), model=str(model), switch_margin=1.5)


def test_reset_forgets_the_past_frames(model):
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.0)
    for _ in range(5):
        policy.act(Observation(0.0, {"front": _frame(65)}))
    policy.reset()
    assert len(policy._frames) == 0
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert len(policy._frames) == 1


def test_bad_options_are_refused(model):
    with pytest.raises(ValueError, match="needs a trained model"):
        make_policy("cnn", fumebot_config())
    with pytest.raises(ValueError, match="threshold"):
        make_policy("cnn", fumebot_config(), model=str(model), threshold=2.0)
    with pytest.raises(ValueError, match="Camera 'rear'"):
        make_policy("cnn", fumebot_config(), model=str(model), camera="rear")
    policy = make_policy("cnn", fumebot_config(), model=str(model))
    with pytest.raises(ValueError, match="observation has"):
        policy.act(Observation(0.0, {"left": _frame(10)}))


def test_an_action_memory_model_reads_the_key_the_policy_pressed_before(tmp_path):
    path = tmp_path / "pk"
    CNNPilot("small", epochs=4, prev_key=True, key_noise=0.3).fit(_learnable()).save(path)
    policy = make_policy("cnn", fumebot_config(), model=str(path), threshold=0.0)
    fed = []
    original = policy.pilot.input_from_history

    def spy(frames, prev_key=None, goal=None):
        fed.append(prev_key)
        return original(frames, prev_key, goal)

    policy.pilot.input_from_history = spy
    policy.reset()
    pressed = []
    for bar in (10, 65, 65, 40):
        policy.act(Observation(0.0, {"front": _frame(bar)}))
        pressed.append(KEYS.index(policy.info["key"]))
    assert fed == [None, *pressed[:-1]]  # W (None) first, then its own last key
    policy.threshold = 1.0  # every prediction rejected: the robot stops, so no key is held
    policy.act(Observation(0.0, {"front": _frame(10)}))
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert fed[-1] is None
    policy.reset()
    policy.threshold = 0.0
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert fed[-1] is None


def test_a_model_without_a_ray_head_has_no_memory_and_no_guards(model):
    with pytest.raises(ValueError, match=r"ray range head.*--ray-weight"):
        make_policy("cnn", fumebot_config(), model=str(model), memory={"hold_s": 2.0})
    with pytest.raises(ValueError, match=r"memory.hold_s must be ≥ 0"):
        make_policy("cnn", fumebot_config(), model=str(model), memory={"hold_s": -1.0})
    with pytest.raises(ValueError, match=r"the guards read the ray memory"):
        make_policy("cnn", fumebot_config(), model=str(model), guard={"veto_m": 0.2})
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.0)
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert "side" not in policy.info and policy.info["guards"] == []


def test_the_ray_memory_keeps_an_obstacle_that_left_the_view_and_the_veto_reads_it(ray_model):
    """An obstacle seen once on the leftmost ray, 0.9 m off, is carried by the wheel
    odometry as the robot drives on; once it is beside the robot the veto turns the
    network's W+A (towards it) into W, and W itself stands."""
    from visavoid.fumebot.samples import RAY_COUNT, RAY_MAX_M

    policy = _ray_policy(ray_model, veto_m=0.2)
    rays = np.ones(RAY_COUNT, np.float32)
    rays[0] = 0.9 / RAY_MAX_M
    _says(policy, KEY_SCORES["W+A"], rays)
    modes = []
    for i in range(40):  # 2 s at 20 fps, straight on at 0.25 m/s by the wheels
        odometry = Odometry(0.25, 0.0) if i else None
        policy.act(Observation(i * 0.05, {"front": _frame(40)}, odometry=odometry))
        _says(policy, KEY_SCORES["W+A"])  # seen once, then out of view
        modes.append((policy.info["key"], policy.info["mode"], tuple(policy.info["guards"])))
    assert modes[0] == ("W+A", "drive", ())  # 0.9 m ahead-left: not yet beside the robot
    assert ("W", "guard", ("veto",)) in modes  # passing it, the turn towards it is vetoed
    assert policy.info["side"]["left"] < policy.info["side"]["right"]
    _says(policy, KEY_SCORES["W"])
    policy.act(Observation(2.0, {"front": _frame(40)}, odometry=Odometry(0.0, 0.0)))
    assert (policy.info["key"], policy.info["mode"]) == ("W", "drive")
    policy.reset()
    policy.act(Observation(0.0, {"front": _frame(40)}))
    assert policy.info["remembered"] == 0  # nothing seen this frame, nothing older


def test_the_ray_memory_follows_the_commands_when_the_robot_reports_no_odometry(ray_model):
    from visavoid.fumebot.samples import RAY_COUNT

    policy = _ray_policy(ray_model)
    rays = np.ones(RAY_COUNT, np.float32)
    rays[RAY_COUNT // 2] = 0.4  # 0.6 m straight ahead of the camera
    _says(policy, KEY_SCORES["W"], rays)
    policy.act(Observation(0.0, {"front": _frame(40)}))
    first = policy.memory.points[0].copy()
    policy.act(Observation(0.5, {"front": _frame(40)}))  # 0.5 s of W since
    moved = policy.memory.points[0]
    speed = motion_command("W", fumebot_config()).v_m_s
    np.testing.assert_allclose(moved, first - (speed * 0.5, 0.0), atol=1e-9)
    assert "side" in policy.info and policy.info["remembered"] == 2


def test_the_ray_memory_keeps_only_rays_that_end_on_something(ray_model):
    """A ray that reads under 95 % of its reach (1.425 m) ended on an obstacle and is kept;
    one at 1.45 m is taken for a ray that saw nothing."""
    from visavoid.fumebot.samples import RAY_COUNT, RAY_MAX_M

    rays = np.ones(RAY_COUNT, np.float32)
    rays[[2, 7, 11]] = np.array([1.45, 1.4, 0.6]) / RAY_MAX_M
    policy = _ray_policy(ray_model)
    _says(policy, KEY_SCORES["W"], rays)
    policy.act(Observation(0.0, {"front": _frame(40)}))
    assert policy.info["remembered"] == 2


def test_the_ray_memory_turns_with_the_gyro_or_the_wheels(ray_model):
    quarter = np.array([0.0, 0.0, np.pi / 2], np.float32)  # a quarter turn left in 1 s
    for yaw, expected in (("gyro", [0.0, -1.0]), ("odometry", [1.0, 0.0])):
        policy = make_policy(
            "cnn",
            fumebot_config(),
            model=str(ray_model),
            threshold=0.0,
            memory={"hold_s": 3.0, "yaw": yaw},
        )
        _says(policy, KEY_SCORES["W"])
        policy.act(Observation(0.0, {"front": _frame(40)}))
        policy.memory.reset()
        policy.memory.place([[1.0, 0.0]])
        obs = Observation(1.0, {"front": _frame(40)}, gyro_rad_s=quarter, odometry=Odometry(0, 0))
        policy.act(obs)
        np.testing.assert_allclose(policy.memory.points[0], expected, atol=1e-6)
    with pytest.raises(ValueError, match=r"memory\.yaw must be one of 'gyro' or 'odometry'"):
        make_policy("cnn", fumebot_config(), model=str(ray_model), memory={"yaw": "compass"})


def test_the_veto_only_stops_turns_towards_the_near_side(ray_model):
    """A post 0.15 m off the left side points turns W+A into W; W and W+D stand; a far post
    changes nothing; with a nearer post on the right as well, W+A (towards the farther
    side) stands and W+D becomes W."""
    left, right, far = [0.25, 0.45], [0.25, -0.38], [0.25, 0.9]
    got = {}
    for net_key, scores in KEY_SCORES.items():
        for name, posts in (("left", [left]), ("far", [far]), ("both", [left, right])):
            policy = _ray_policy(ray_model, veto_m=0.2)
            _says(policy, scores)
            policy.memory.place(posts)
            policy.act(Observation(0.0, {"front": _frame(40)}))
            got[net_key, name] = (policy.info["key"], policy.info["mode"])
    assert got["W+A", "left"] == ("W", "guard")
    assert got["W", "left"] == ("W", "drive")
    assert got["W+D", "left"] == ("W+D", "drive")
    assert got["W+A", "both"] == ("W+A", "drive")
    assert got["W+D", "both"] == ("W", "guard")
    for net_key in KEY_SCORES:
        assert got[net_key, "far"] == (net_key, "drive")


def test_the_path_check_turns_to_the_open_side_when_a_point_lies_in_the_swept_path(ray_model):
    """With `path_m` 0.4, a point 0.3 m ahead and 5 cm left of the centre line turns the
    robot towards the side that reads clearer (right: a post beside the left side points),
    over the network's W and over the veto's W; a point beside the path, one beyond 0.4 m or
    no path check leave the key alone."""
    post = [0.25, 0.45]
    got = {}
    for path_m in (0.0, 0.4):
        for net_key in ("W", "W+A"):
            for name, point in (("in", [0.3, 0.05]), ("beside", [0.3, 0.3]), ("far", [0.6, 0.0])):
                policy = _ray_policy(ray_model, veto_m=0.2, path_m=path_m)
                _says(policy, KEY_SCORES[net_key])
                policy.memory.place([post, point])
                policy.act(Observation(0.0, {"front": _frame(40)}))
                got[path_m, net_key, name] = (policy.info["key"], policy.info["guards"])
    assert got[0.4, "W", "in"] == ("W+D", ["path"])
    assert got[0.4, "W+A", "in"] == ("W+D", ["veto", "path"])
    for name in ("beside", "far"):
        assert got[0.4, "W", name] == got[0.0, "W", name] == ("W", [])
        assert got[0.4, "W+A", name] == ("W", ["veto"])  # the veto alone
    assert got[0.0, "W", "in"] == ("W", [])
    with pytest.raises(ValueError, match=r"the guards read the ray memory"):
        _ray_policy(ray_model, hold_s=0.0, path_m=0.4)
    with pytest.raises(ValueError, match=r"guard.path_m must be ≤ 1.5"):
        _ray_policy(ray_model, path_m=2.0)


def test_the_sweep_check_keeps_the_whole_body_clear_of_what_is_remembered(ray_model):
    """With `sweep_s` 1: a post beside the left side, out of view, is swept into by the front
    corner on the arc of W+D (the turn away), so the network's W+D becomes W; a post ahead in
    the path turns W into the network's likelier free turn; with no sweep check, or nothing
    remembered near, the network's key stands. `info["contact_s"]` has each key's time to
    contact. A post 0.45 m ahead, 3.4 cm outside the body's side, is clear of W."""
    got = {}
    for sweep in (0.0, 1.0):
        for name, net, points in (
            ("beside", [0.1, 0.1, 0.8], [[0.0, 0.23]]),
            ("ahead", [0.3, 0.5, 0.2], [[0.4, 0.1]]),
            ("ahead-d", [0.2, 0.5, 0.3], [[0.4, -0.1]]),
            ("clear", [0.1, 0.1, 0.8], [[0.0, 0.6]]),
            ("outside", [0.1, 0.8, 0.1], [[0.45, 0.215]]),
        ):
            policy = _ray_policy(ray_model, sweep_s=sweep)
            _says(policy, net)
            policy.memory.place(points)
            policy.act(Observation(0.0, {"front": _frame(40)}))
            got[sweep, name] = (policy.info["key"], policy.info["mode"])
            if sweep and name == "beside":
                contact = policy.info["contact_s"]
    assert got[1.0, "beside"] == ("W", "guard")
    assert contact["W+D"] is not None and contact["W"] is None and contact["W+A"] is None
    # ahead and a little left: W+A and W run into it, W+D does not (and the reverse)
    assert got[1.0, "ahead"] == ("W+D", "guard")
    assert got[1.0, "ahead-d"] == ("W+A", "guard")
    assert got[1.0, "clear"] == ("W+D", "drive")
    assert got[1.0, "outside"] == ("W", "drive")
    for name, key in (("beside", "W+D"), ("ahead", "W"), ("ahead-d", "W"), ("clear", "W+D")):
        assert got[0.0, name] == (key, "drive")
    with pytest.raises(ValueError, match=r"guard.sweep_s must be ≥ 0"):
        _ray_policy(ray_model, sweep_s=-1.0)


def test_the_brake_stops_the_robot_when_every_key_would_touch_what_is_remembered(ray_model):
    """A post 0.27 m ahead, 5 cm left of the centre line: every key touches it within 0.25 s,
    so with `brake_s` 0.25 the robot stops (no key, mode "brake", not a rejection); without
    the brake the sweep check presses the key that touches last (W+A or W, 0.25 s, over
    W+D's 0.2 s: W, the least change from the network's W); a post 0.3 m ahead on the centre
    line leaves W 0.35 s, the latest of the three, and the brake stays off."""
    seen = {}
    for brake in (0.0, 0.25):
        for name, post in (("near", [0.27, 0.05]), ("farther", [0.3, 0.0])):
            policy = _ray_policy(ray_model, sweep_s=1.0, brake_s=brake)
            _says(policy, KEY_SCORES["W"])
            policy.memory.place([post])
            cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
            seen[brake, name] = (policy.info["key"], policy.info["mode"], cmd)
    key, mode, cmd = seen[0.25, "near"]
    assert (key, mode) == (None, "brake") and cmd == Command(0.0, 0.0)
    assert seen[0.0, "near"][:2] == ("W", "drive")
    for brake in (0.0, 0.25):
        key, mode, cmd = seen[brake, "farther"]
        assert (key, mode) == ("W", "drive") and cmd.v_m_s > 0
    with pytest.raises(ValueError, match=r"brake_s must be at most sweep_s"):
        _ray_policy(ray_model, sweep_s=1.0, brake_s=1.5)
    with pytest.raises(ValueError, match=r"brake_s reads the sweep check"):
        _ray_policy(ray_model, brake_s=0.2)  # no sweep check


def test_a_rejected_frame_is_not_guarded(ray_model):
    """The guards act on the network's key: a frame it rejects stays a rejection (no
    contact times computed, no brake)."""
    policy = make_policy(
        "cnn",
        fumebot_config(),
        model=str(ray_model),
        threshold=1.0,
        memory={"hold_s": 3.0},
        guard={"sweep_s": 1.0, "brake_s": 0.25},
    )
    _says(policy, KEY_SCORES["W"])
    policy.memory.place([[0.27, 0.05]])
    policy.act(Observation(0.0, {"front": _frame(40)}))
    assert (policy.info["mode"], policy.info["rejected"]) == ("rejected", True)
    assert "contact_s" not in policy.info


# ------------------------------------------------------------------ the typed config
def test_the_config_is_one_typed_object_given_as_keywords_groups_or_dotted_paths(ray_model):
    from visavoid.fumebot.guards import GuardConfig
    from visavoid.fumebot.policy import CNNPolicyConfig

    a = make_policy(
        "cnn", fumebot_config(), model=str(ray_model), memory={"hold_s": 2}, guard={"veto_m": 0.2}
    )
    b = make_policy(
        "cnn",
        fumebot_config(),
        model=str(ray_model),
        **{"memory.hold_s": 2.0, "guard": GuardConfig(veto_m=0.2)},
    )
    assert a.config == b.config == CNNPolicyConfig(memory={"hold_s": 2.0}, guard={"veto_m": 0.2})
    assert [g.name for g in a.guards.guards] == ["veto"]
    with pytest.raises(TypeError, match=r"no option `guard.veto`\. Did you mean: `guard.veto_m`"):
        make_policy("cnn", fumebot_config(), model=str(ray_model), **{"guard.veto": 0.2})
    with pytest.raises(TypeError, match=r"no option `side_guard`"):  # retired
        make_policy("cnn", fumebot_config(), model=str(ray_model), side_guard=0.5)
    with pytest.raises(ValueError, match=r"threshold must be a number"):
        make_policy("cnn", fumebot_config(), model=str(ray_model), threshold="high")


def test_a_config_saved_beside_the_model_is_what_it_runs_with(ray_model, tmp_path):
    """`MODEL.policy.json` is the policy's starting point; options given go on top; a config
    of another policy, a retired or misspelt option in the file, or a foreign file are
    refused with the file named."""
    import json
    import shutil

    from visavoid.errors import CheckpointError
    from visavoid.fumebot.policy import CNNPolicyConfig
    from visavoid.policies import model_policy, policy_config, save_policy_config

    for suffix in (".json", ".npz"):
        shutil.copy(ray_model.with_name(ray_model.name + suffix), tmp_path / f"m{suffix}")
    path = tmp_path / "m"
    assert model_policy(path) == "cnn"  # from the model's format alone
    saved = CNNPolicyConfig(threshold=0.0, memory={"hold_s": 5.0}, guard={"sweep_s": 1.0})
    written = save_policy_config(path, "cnn", saved)
    assert written == tmp_path / "m.policy.json"
    policy = make_policy("cnn", fumebot_config(), model=str(path))
    assert policy.config == saved and policy.threshold == 0.0
    on_top = make_policy("cnn", fumebot_config(), model=str(path), **{"guard.brake_s": 0.25})
    assert on_top.config.guard.brake_s == 0.25 and on_top.config.guard.sweep_s == 1.0
    assert policy_config("cnn", path).memory.hold_s == 5.0
    doc = json.loads(written.read_text())
    doc["config"]["guard"]["side_guard"] = 0.5
    written.write_text(json.dumps(doc))
    with pytest.raises(TypeError, match=r"m\.policy\.json: .*no option `guard.side_guard`"):
        make_policy("cnn", fumebot_config(), model=str(path))
    doc["policy"] = "nnoa"
    written.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"configures the nnoa policy, not cnn"):
        make_policy("cnn", fumebot_config(), model=str(path))
    written.write_text("[1, 2]")
    with pytest.raises(CheckpointError, match="not a visavoid policy config"):
        make_policy("cnn", fumebot_config(), model=str(path))
