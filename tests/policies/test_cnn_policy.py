"""The cnn policy: keys to commands, the paper's rejection rule, memory over an episode, the
side guard."""

from __future__ import annotations

import numpy as np
import pytest
from tests.models.test_cnn import _learnable

from visavoid.data.key_driving import fumebot_config
from visavoid.experts.key_operator import KEYS
from visavoid.models.cnn import CNNPilot
from visavoid.policies import make_policy
from visavoid.robot.interfaces import Command, Observation, Odometry
from visavoid.sim.robots.fumebot import motion_command


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("cnn") / "m"
    CNNPilot("small", "concat", epochs=4, past_frames=3).fit(_learnable()).save(path)
    return path


@pytest.fixture(scope="module")
def ray_model(tmp_path_factory):
    """A memoryless model with a ray range head (its estimates are replaced in each test)."""
    from visavoid.data.key_samples import RAY_COUNT

    s = _learnable(n_episodes=2)
    s.rays = np.ones((len(s), RAY_COUNT), np.float32)
    path = tmp_path_factory.mktemp("rays") / "rays"
    CNNPilot("small", epochs=1, ray_weight=1.0).fit(s).save(path)
    return path


def _ray_policy(ray_model, **options):
    """The cnn policy on `ray_model`, never rejecting, with `options`."""
    return make_policy("cnn", fumebot_config(), model=str(ray_model), threshold=0.0, **options)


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


def test_an_uncertain_prediction_is_rejected_and_the_robot_stops(model):
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=1.0)
    cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
    assert cmd == Command(0.0, 0.0)
    assert policy.info["rejected"] and policy.info["key"] is None
    assert policy.info["mode"] == "rejected"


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

    def spy(frames, prev_key=None):
        fed.append(prev_key)
        return original(frames, prev_key)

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


def test_the_side_guard_turns_away_from_the_side_the_head_says_is_near(tmp_path):
    s = _learnable(n_episodes=2)
    s.side = np.ones((len(s), 8), np.float32)
    CNNPilot("small", epochs=1, side_weight=1.0).fit(s).save(tmp_path / "side")
    config = fumebot_config()
    policy = make_policy("cnn", config, model=str(tmp_path / "side"), threshold=0.0, side_guard=0.5)
    said = {}  # what the network "says": scores and side estimates, set per case below
    policy.pilot.outputs_of_inputs = lambda x: (said["scores"][None], {"side": said["side"][None]})
    far = np.ones(8, np.float32)
    # SIDE_POINTS_M: 0-3 left (x -0.15, 0.05, 0.25, 0.45), 4-7 right; the guard reads x > 0
    cases = [  # (scores, side, key pressed, mode)
        ([0.1, 0.8, 0.1], far, "W", "drive"),
        ([0.1, 0.8, 0.1], np.r_[1, 1, 0.2, 1, 1, 1, 1, 1], "W+D", "guard"),
        ([0.1, 0.8, 0.1], np.r_[1, 1, 1, 1, 1, 0.3, 1, 1], "W+A", "guard"),
        ([0.8, 0.1, 0.1], np.r_[1, 1, 1, 0.3, 1, 1, 1, 0.1], "W+A", "drive"),  # right nearer
        ([0.1, 0.8, 0.1], np.r_[0.1, 1, 1, 1, 1, 1, 1, 1], "W", "drive"),  # behind the axle
        ([0.1, 0.1, 0.8], np.r_[0.4, 0.4, 0.4, 0.4, 1, 1, 1, 1], "W+D", "drive"),
    ]
    for scores, side, key, mode in cases:
        said["scores"], said["side"] = np.asarray(scores, np.float32), np.asarray(side)
        cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
        assert (policy.info["key"], policy.info["mode"]) == (key, mode), (scores, side)
        assert cmd == motion_command(key, config)
        assert policy._prev_key == KEYS.index(key)  # the pressed key, guard or not
    assert policy.info["side"] == {"left": 0.4, "right": 1.0}
    policy.threshold = 0.9  # a rejected frame stays rejected: standing still is safe
    said["side"] = np.r_[1, 0.1, 1, 1, 1, 1, 1, 1]
    assert policy.act(Observation(0.0, {"front": _frame(40)})) == Command(0.0, 0.0)
    assert policy.info["mode"] == "rejected"


def test_the_side_guard_needs_a_side_head_and_a_scale_value(model, tmp_path):
    with pytest.raises(ValueError, match=r"side clearance head.*--side-weight"):
        make_policy("cnn", fumebot_config(), model=str(model), side_guard=0.5)
    with pytest.raises(ValueError, match="side_guard must be in"):
        make_policy("cnn", fumebot_config(), model=str(model), side_guard=1.5)
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.0)
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert "side" not in policy.info  # no head, no estimates


def test_the_ray_memory_keeps_an_obstacle_that_left_the_view_and_the_guard_steers_off_it(
    ray_model,
):
    from visavoid.data.key_samples import RAY_COUNT, RAY_MAX_M
    from visavoid.robot.interfaces import Odometry

    policy = _ray_policy(
        ray_model,
        side_guard=0.5,
        ray_memory_s=3.0,
    )
    rays = np.ones(RAY_COUNT, np.float32)
    rays[0] = 0.9 / RAY_MAX_M  # an obstacle 0.9 m off along the leftmost ray
    said = {"rays": rays}
    policy.pilot.outputs_of_inputs = lambda x: (
        np.array([[0.1, 0.8, 0.1]], np.float32),
        {"rays": said["rays"][None]},
    )
    modes = []
    for i in range(40):  # 2 s at 20 fps, straight on at 0.25 m/s by the wheels
        odometry = Odometry(0.25, 0.0) if i else None
        policy.act(Observation(i * 0.05, {"front": _frame(40)}, odometry=odometry))
        said["rays"] = np.ones(RAY_COUNT, np.float32)  # seen once, then out of view
        modes.append((policy.info["key"], policy.info["mode"]))
    assert modes[0] == ("W", "drive")  # 0.9 m ahead-left: not yet beside the robot
    assert ("W+D", "guard") in modes  # passing it, the guard turns away from the left
    assert policy.info["side"]["left"] < policy.info["side"]["right"]
    # something within GUARD_OPEN_M on the right half of the view: no turn that way; the
    # network's straight on stands, its turn towards the remembered obstacle does not
    said["rays"] = np.ones(RAY_COUNT, np.float32)
    said["rays"][-3:] = 0.3 / RAY_MAX_M
    policy.act(Observation(2.0, {"front": _frame(40)}, odometry=Odometry(0.0, 0.0)))
    assert (policy.info["key"], policy.info["mode"]) == ("W", "drive")
    towards = np.array([[0.8, 0.1, 0.1]], np.float32)  # the network: W+A
    policy.pilot.outputs_of_inputs = lambda x: (towards, {"rays": said["rays"][None]})
    policy.act(Observation(2.05, {"front": _frame(40)}, odometry=Odometry(0.0, 0.0)))
    assert (policy.info["key"], policy.info["mode"]) == ("W", "guard")
    policy.reset()
    policy.act(Observation(0.0, {"front": _frame(40)}))
    assert policy.info["remembered"] == 3  # this frame's three short rays, nothing older


def test_the_ray_memory_follows_the_commands_when_the_robot_reports_no_odometry(ray_model):
    from visavoid.data.key_samples import RAY_COUNT

    policy = _ray_policy(ray_model, ray_memory_s=3.0)
    rays = np.ones(RAY_COUNT, np.float32)
    rays[RAY_COUNT // 2] = 0.4  # 0.6 m straight ahead of the camera
    policy.pilot.outputs_of_inputs = lambda x: (
        np.array([[0.1, 0.8, 0.1]], np.float32),
        {"rays": rays[None]},
    )
    policy.act(Observation(0.0, {"front": _frame(40)}))
    first = policy.memory.points[0].copy()
    policy.act(Observation(0.5, {"front": _frame(40)}))  # 0.5 s of W since
    moved = policy.memory.points[0]
    speed = motion_command("W", fumebot_config()).v_m_s
    np.testing.assert_allclose(moved, first - (speed * 0.5, 0.0), atol=1e-9)
    assert "side" in policy.info and policy.info["remembered"] == 2


def test_the_ray_memory_keeps_only_rays_that_end_nearer_than_ray_hit_m(ray_model):
    from visavoid.data.key_samples import RAY_COUNT, RAY_MAX_M

    rays = np.ones(RAY_COUNT, np.float32)
    rays[[2, 7]] = np.array([1.2, 0.6]) / RAY_MAX_M  # one far hit, one near
    remembered = {}
    for hit_m in (1.425, 1.0):
        policy = _ray_policy(ray_model, ray_memory_s=3.0, ray_hit_m=hit_m)
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([[0.1, 0.8, 0.1]], np.float32),
            {"rays": rays[None]},
        )
        policy.act(Observation(0.0, {"front": _frame(40)}))
        remembered[hit_m] = policy.info["remembered"]
    assert remembered == {1.425: 2, 1.0: 1}
    with pytest.raises(ValueError, match=r"ray_hit_m must be in \(0, 1.5\]"):
        _ray_policy(ray_model, ray_memory_s=3.0, ray_hit_m=2.0)


def test_the_ray_memory_needs_a_ray_head(model):
    with pytest.raises(ValueError, match=r"ray range head.*--ray-weight"):
        make_policy("cnn", fumebot_config(), model=str(model), ray_memory_s=2.0)
    with pytest.raises(ValueError, match=r"ray_memory_s must be in"):
        make_policy("cnn", fumebot_config(), model=str(model), ray_memory_s=-1.0)


def test_the_ray_memory_turns_with_the_gyro_or_the_wheels(ray_model):
    from visavoid.data.key_samples import RAY_COUNT
    from visavoid.robot.interfaces import Odometry

    quarter = np.array([0.0, 0.0, np.pi / 2], np.float32)  # a quarter turn left in 1 s
    for yaw, expected in (("gyro", [0.0, -1.0]), ("odometry", [1.0, 0.0])):
        policy = _ray_policy(
            ray_model,
            ray_memory_s=3.0,
            memory_yaw=yaw,
        )
        clear = np.ones(RAY_COUNT, np.float32)
        policy.pilot.outputs_of_inputs = lambda x, c=clear: (
            np.array([[0.1, 0.8, 0.1]], np.float32),
            {"rays": c[None]},
        )
        policy.act(Observation(0.0, {"front": _frame(40)}))
        policy.memory.reset()
        policy.memory.place([[1.0, 0.0]])
        obs = Observation(1.0, {"front": _frame(40)}, gyro_rad_s=quarter, odometry=Odometry(0, 0))
        policy.act(obs)
        np.testing.assert_allclose(policy.memory.points[0], expected, atol=1e-6)
    with pytest.raises(ValueError, match="memory_yaw is gyro or odometry"):
        make_policy("cnn", fumebot_config(), model=str(ray_model), memory_yaw="compass")


def test_the_guard_can_read_only_what_left_the_view(ray_model):
    from visavoid.data.key_samples import RAY_COUNT, RAY_MAX_M

    rays = np.ones(RAY_COUNT, np.float32)
    rays[0] = 0.35 / RAY_MAX_M  # in view, 0.35 m along the leftmost ray: by the front corner
    for unseen_only, mode in ((False, "guard"), (True, "drive")):
        policy = _ray_policy(
            ray_model,
            side_guard=0.5,
            ray_memory_s=3.0,
            guard_unseen_only=unseen_only,
        )
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([[0.1, 0.8, 0.1]], np.float32),
            {"rays": rays[None]},
        )
        policy.act(Observation(0.0, {"front": _frame(40)}))
        assert policy.info["mode"] == mode


def test_between_two_remembered_obstacles_the_guard_turns_into_neither(ray_model):
    """A post 0.15 m off the left side points and one 0.17 m off the right: the plain guard
    turns away from the nearer (left) into the other; with `guard_between` a turn towards
    the nearer becomes W and straight on stands. With the right side clear, both turn."""
    from visavoid.data.key_samples import RAY_COUNT

    left_post, right_post = [0.25, 0.45], [0.25, -0.47]
    got = {}
    for between in (False, True):
        for net_key, scores in (("W+A", [0.8, 0.1, 0.1]), ("W", [0.1, 0.8, 0.1])):
            for posts in ((left_post, right_post), (left_post,)):
                policy = _ray_policy(
                    ray_model, side_guard=0.5, ray_memory_s=3.0, guard_between=between
                )
                policy.pilot.outputs_of_inputs = lambda x, s=scores: (
                    np.array([s], np.float32),
                    {"rays": np.ones((1, RAY_COUNT), np.float32)},
                )
                policy.memory.place(posts)
                policy.act(Observation(0.0, {"front": _frame(40)}))
                got[between, net_key, len(posts)] = (policy.info["key"], policy.info["mode"])
    for net_key in ("W+A", "W"):
        assert got[False, net_key, 2] == ("W+D", "guard")
        assert got[True, net_key, 1] == got[False, net_key, 1] == ("W+D", "guard")
    assert got[True, "W+A", 2] == ("W", "guard")
    assert got[True, "W", 2] == ("W", "drive")


def test_the_vetoing_guard_only_stops_turns_towards_the_near_side(ray_model):
    """With `guard_veto`, a post 0.15 m off the left side points turns W+A into W; W and
    W+D stand (the plain guard turns them all into W+D); a far post changes nothing; with
    a nearer post on the right as well, W+A (towards the farther side) stands."""
    from visavoid.data.key_samples import RAY_COUNT

    left, right, far = [0.25, 0.45], [0.25, -0.38], [0.25, 0.9]
    got = {}
    for veto in (False, True):
        for net_key, scores in KEY_SCORES.items():
            for name, posts in (("left", [left]), ("far", [far]), ("both", [left, right])):
                policy = _ray_policy(ray_model, side_guard=0.5, ray_memory_s=3.0, guard_veto=veto)
                policy.pilot.outputs_of_inputs = lambda x, s=scores: (
                    np.array([s], np.float32),
                    {"rays": np.ones((1, RAY_COUNT), np.float32)},
                )
                policy.memory.place(posts)
                policy.act(Observation(0.0, {"front": _frame(40)}))
                got[veto, net_key, name] = (policy.info["key"], policy.info["mode"])
    assert got[True, "W+A", "left"] == ("W", "guard")
    assert got[True, "W", "left"] == ("W", "drive")
    assert got[True, "W+D", "left"] == ("W+D", "drive")
    assert got[False, "W+A", "left"] == got[False, "W", "left"] == ("W+D", "guard")
    assert got[True, "W+A", "both"] == ("W+A", "drive")
    assert got[True, "W+D", "both"] == ("W", "guard")
    for veto in (False, True):
        for net_key in KEY_SCORES:
            assert got[veto, net_key, "far"] == (net_key, "drive")


def test_the_guard_holds_the_side_it_took_until_the_other_reads_clearly_nearer(ray_model):
    """Posts on both sides read a few centimetres apart: the plain guard swaps the side it
    turns away from as their order swaps; with `guard_hold` 0.25 it keeps its first side
    until the other reads nearer by more than 0.25 (0.1 m), and forgets it once nothing is
    near."""
    from visavoid.data.key_samples import RAY_COUNT

    frames = [  # (left post, right post): 0.15 / 0.17 m, 0.17 / 0.15, 0.35 / 0.15 m off
        ([0.25, 0.45], [0.25, -0.47]),
        ([0.25, 0.47], [0.25, -0.45]),
        ([0.25, 0.65], [0.25, -0.45]),
        ([0.25, 0.45], [0.25, -0.47]),
        ([0.25, 0.9], [0.25, -0.9]),  # nothing near: the guard lets go
        ([0.25, 0.47], [0.25, -0.45]),
    ]
    got = {}
    for hold in (0.0, 0.25):
        policy = _ray_policy(ray_model, side_guard=0.5, ray_memory_s=3.0, guard_hold=hold)
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([KEY_SCORES["W"]], np.float32),
            {"rays": np.ones((1, RAY_COUNT), np.float32)},
        )
        keys = []
        for posts in frames:
            policy.memory.reset()
            policy.memory.place(posts)
            policy.act(Observation(0.0, {"front": _frame(40)}))
            keys.append(policy.info["key"])
        got[hold] = keys
    assert got[0.0] == ["W+D", "W+A", "W+A", "W+D", "W", "W+A"]
    assert got[0.25] == ["W+D", "W+D", "W+A", "W+A", "W", "W+A"]
    with pytest.raises(ValueError, match=r"guard_hold must be in \[0, 1\)"):
        _ray_policy(ray_model, side_guard=0.5, ray_memory_s=3.0, guard_hold=1.5)


def test_the_path_check_turns_to_the_open_side_when_a_point_lies_in_the_swept_path(ray_model):
    """With `guard_path_m` 0.4, a point 0.3 m ahead and 5 cm left of the centre line turns
    the robot towards the side that reads clearer (right: a post beside the left side points),
    over the network's W and over the vetoing guard's W; a point beside the path, one beyond
    0.4 m or no path check leave the key alone."""
    from visavoid.data.key_samples import RAY_COUNT

    post = [0.25, 0.45]
    got = {}
    for path_m in (0.0, 0.4):
        for net_key in ("W", "W+A"):
            for name, point in (("in", [0.3, 0.05]), ("beside", [0.3, 0.3]), ("far", [0.6, 0.0])):
                policy = _ray_policy(
                    ray_model,
                    side_guard=0.5,
                    ray_memory_s=3.0,
                    guard_veto=True,
                    guard_path_m=path_m,
                )
                policy.pilot.outputs_of_inputs = lambda x, k=net_key: (
                    np.array([KEY_SCORES[k]], np.float32),
                    {"rays": np.ones((1, RAY_COUNT), np.float32)},
                )
                policy.memory.place([post, point])
                policy.act(Observation(0.0, {"front": _frame(40)}))
                got[path_m, net_key, name] = (policy.info["key"], policy.info["mode"])
    assert got[0.4, "W", "in"] == got[0.4, "W+A", "in"] == ("W+D", "guard")
    for name in ("beside", "far"):
        assert got[0.4, "W", name] == got[0.0, "W", name] == ("W", "drive")
        assert got[0.4, "W+A", name] == ("W", "guard")  # the veto alone
    assert got[0.0, "W", "in"] == ("W", "drive")
    with pytest.raises(ValueError, match=r"guard_path_m reads the ray memory"):
        _ray_policy(ray_model, guard_path_m=0.4)
    with pytest.raises(ValueError, match=r"guard_path_m must be in \[0, 1.5\]"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_path_m=2.0)


def test_the_spin_escape_turns_in_place_away_from_a_side_read_nearer_than_its_threshold(
    ray_model,
):
    """With `guard_spin` 0.2, a post 5 cm inside the left side points spins the robot right
    in place (motion D, no forward speed, the key W+D); a post within the guard's reach but
    beyond the spin's leaves the motion to the key; the mirror image spins left."""
    from visavoid.data.key_samples import RAY_COUNT

    seen = {}
    for name, post in (
        ("touching", [0.05, 0.25]),
        ("near", [0.25, 0.45]),
        ("right", [0.05, -0.25]),
    ):
        policy = _ray_policy(
            ray_model, side_guard=0.5, ray_memory_s=3.0, guard_veto=True, guard_spin=0.2
        )
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([KEY_SCORES["W"]], np.float32),
            {"rays": np.ones((1, RAY_COUNT), np.float32)},
        )
        policy.memory.place([post])
        cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
        seen[name] = (policy.info["key"], policy.info["motion"], cmd, policy.info["side"])
    key, motion, cmd, side = seen["touching"]
    assert side["left"] < 0.2 <= side["right"]
    assert (key, motion) == ("W+D", "D") and cmd.v_m_s == 0 and cmd.w_rad_s < 0
    key, motion, cmd, side = seen["near"]
    assert 0.2 <= side["left"] < 0.5  # the guard is engaged, the spin is not
    assert motion == key == "W" and cmd.v_m_s > 0
    key, motion, cmd, _ = seen["right"]
    assert (key, motion) == ("W+A", "A") and cmd.v_m_s == 0 and cmd.w_rad_s > 0
    with pytest.raises(ValueError, match=r"guard_spin must be in \[0, side_guard\)"):
        _ray_policy(ray_model, side_guard=0.5, ray_memory_s=3.0, guard_spin=0.5)
    with pytest.raises(ValueError, match=r"guard_spin must be in"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_spin=0.1)  # no side guard


def test_the_policy_passes_the_ray_memory_its_span_and_confirmation(ray_model):
    """`ray_memory_deg` leaves the outer rays out of the memory; with `ray_confirm` 3 a
    near point seen in one frame does not move the guard, seen in three frames it does."""
    from visavoid.data.key_samples import RAY_COUNT, RAY_MAX_M

    near = np.ones(RAY_COUNT, np.float32)
    near[[0, -1]] = 0.45 / RAY_MAX_M  # both outer rays end 0.45 m off
    policy = _ray_policy(ray_model, ray_memory_s=3.0, ray_memory_deg=20)
    policy.pilot.outputs_of_inputs = lambda x: (
        np.array([[0.1, 0.8, 0.1]], np.float32),
        {"rays": near[None]},
    )
    policy.act(Observation(0.0, {"front": _frame(40)}))
    assert policy.info["remembered"] == 0
    rays = np.ones(RAY_COUNT, np.float32)
    rays[-2] = 0.4 / RAY_MAX_M  # 24 deg right, 0.4 m off: 0.16 m from a right side point
    modes = []
    policy = _ray_policy(ray_model, side_guard=0.5, ray_memory_s=3.0, ray_confirm=3)
    policy.pilot.outputs_of_inputs = lambda x: (
        np.array([[0.1, 0.8, 0.1]], np.float32),
        {"rays": rays[None]},
    )
    for i in range(3):  # standing still: the same point three times
        policy.act(Observation(0.05 * i, {"front": _frame(40)}, odometry=Odometry(0, 0)))
        modes.append(policy.info["mode"])
    assert modes == ["drive", "drive", "guard"] and policy.info["key"] == "W+A"
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="ray_confirm is a frame count"):
            _ray_policy(ray_model, ray_memory_s=3.0, ray_confirm=bad)


def test_the_sweep_check_keeps_the_whole_body_clear_of_what_is_remembered(ray_model):
    """With `guard_sweep_s` 1: a post beside the left side, out of view, is swept into by the
    front corner on the arc of W+D (the turn away), so the network's W+D becomes W; a post
    ahead in the path turns W into the network's likelier free turn; with no sweep check, or
    nothing remembered near, the network's key stands. `info["contact_s"]` has each key's
    time to contact."""
    from visavoid.data.key_samples import RAY_COUNT

    got = {}
    for sweep in (0.0, 1.0):
        for name, net, points in (
            ("beside", [0.1, 0.1, 0.8], [[0.0, 0.23]]),
            ("ahead", [0.3, 0.5, 0.2], [[0.4, 0.1]]),
            ("ahead-d", [0.2, 0.5, 0.3], [[0.4, -0.1]]),
            ("clear", [0.1, 0.1, 0.8], [[0.0, 0.6]]),
        ):
            policy = _ray_policy(ray_model, ray_memory_s=3.0, guard_sweep_s=sweep)
            policy.pilot.outputs_of_inputs = lambda x, s=net: (
                np.array([s], np.float32),
                {"rays": np.ones((1, RAY_COUNT), np.float32)},
            )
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
    for name, key in (("beside", "W+D"), ("ahead", "W"), ("ahead-d", "W"), ("clear", "W+D")):
        assert got[0.0, name] == (key, "drive")
    # a post 0.45 m ahead, 3.4 cm outside the body's side: clear with the default margin,
    # in the way of W (and of W+A) with a margin of 5 cm
    for margin, key in ((0.02, "W"), (0.05, "W+D")):
        policy = _ray_policy(
            ray_model, ray_memory_s=3.0, guard_sweep_s=1.0, guard_sweep_margin_m=margin
        )
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([KEY_SCORES["W"]], np.float32),
            {"rays": np.ones((1, RAY_COUNT), np.float32)},
        )
        policy.memory.place([[0.45, 0.215]])
        policy.act(Observation(0.0, {"front": _frame(40)}))
        assert policy.info["key"] == key, margin
    with pytest.raises(ValueError, match=r"guard_sweep_margin_m must be in \[0, 0.5\]"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_sweep_s=1.0, guard_sweep_margin_m=0.6)
    with pytest.raises(ValueError, match=r"guard_sweep_s reads the ray memory"):
        _ray_policy(ray_model, guard_sweep_s=1.0)
    with pytest.raises(ValueError, match=r"guard_sweep_s must be in \[0, 5\]"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_sweep_s=-1.0)


def test_the_brake_stops_the_robot_when_every_key_would_touch_what_is_remembered(ray_model):
    """A post 0.27 m ahead, 5 cm left of the centre line: every key touches it within 0.25 s,
    so with `guard_brake_s` 0.25 the robot stops (no key, mode "brake", not a rejection);
    without the brake the sweep check presses the key that touches last (W+A or W, 0.25 s,
    over W+D's 0.2 s: W, the least change from the network's W); a post 0.3 m ahead
    on the centre line leaves W 0.35 s, the latest of the three, and the brake stays off."""
    from visavoid.data.key_samples import RAY_COUNT

    seen = {}
    for brake in (0.0, 0.25):
        for name, post in (("near", [0.27, 0.05]), ("farther", [0.3, 0.0])):
            policy = _ray_policy(
                ray_model, ray_memory_s=3.0, guard_sweep_s=1.0, guard_brake_s=brake
            )
            policy.pilot.outputs_of_inputs = lambda x: (
                np.array([KEY_SCORES["W"]], np.float32),
                {"rays": np.ones((1, RAY_COUNT), np.float32)},
            )
            policy.memory.place([post])
            cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
            seen[brake, name] = (policy.info["key"], policy.info["mode"], cmd)
    key, mode, cmd = seen[0.25, "near"]
    assert (key, mode) == (None, "brake") and cmd == Command(0.0, 0.0)
    assert seen[0.0, "near"][:2] == ("W", "drive")
    for brake in (0.0, 0.25):
        key, mode, cmd = seen[brake, "farther"]
        assert (key, mode) == ("W", "drive") and cmd.v_m_s > 0
    with pytest.raises(ValueError, match=r"guard_brake_s must be in \[0, guard_sweep_s\]"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_sweep_s=1.0, guard_brake_s=1.5)
    with pytest.raises(ValueError, match=r"guard_brake_s must be in"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_brake_s=0.2)  # no sweep check


def test_the_braked_robot_spins_towards_the_clearer_side_and_keeps_its_direction(ray_model):
    """With `guard_brake_turn`, the brake on a post 0.27 m ahead and 5 cm left spins the
    robot right in place (D: no key, mode "brake"); with the post moved to the mirror image
    the spin under way goes on (still clear), where a fresh brake would spin left; with
    both sides' spins blocked it stands."""
    from visavoid.data.key_samples import RAY_COUNT

    def policy_on(points, policy=None):
        policy = policy or _ray_policy(
            ray_model,
            ray_memory_s=3.0,
            guard_sweep_s=1.0,
            guard_brake_s=0.25,
            guard_brake_turn=True,
        )
        policy.pilot.outputs_of_inputs = lambda x: (
            np.array([KEY_SCORES["W"]], np.float32),
            {"rays": np.ones((1, RAY_COUNT), np.float32)},
        )
        policy.memory.reset()
        policy.memory.place(points)
        cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
        return policy, cmd

    policy, cmd = policy_on([[0.27, 0.05]])
    assert (policy.info["key"], policy.info["mode"], policy.info["motion"]) == (None, "brake", "D")
    assert cmd.v_m_s == 0 and cmd.w_rad_s < 0
    policy, cmd = policy_on([[0.27, -0.05]], policy)
    assert policy.info["motion"] == "D"  # the spin under way stays clear, so it goes on
    fresh, cmd = policy_on([[0.27, -0.05]])
    assert fresh.info["motion"] == "A" and cmd.w_rad_s > 0
    boxed, cmd = policy_on([[0.23, 0.15], [0.23, -0.15]])  # each spin sweeps a corner into one
    assert boxed.info["mode"] == "brake" and boxed.info["motion"] is None
    assert cmd == Command(0.0, 0.0)
    with pytest.raises(ValueError, match=r"guard_brake_turn turns the braked robot"):
        _ray_policy(ray_model, ray_memory_s=3.0, guard_sweep_s=1.0, guard_brake_turn=True)
