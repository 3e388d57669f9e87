"""The mrf policy: masks, preference order, safety for every class, info, errors."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.errors import CheckpointError
from visavoid.mrf.policy import (
    DEFAULT_MASKS,
    MIXED_ORDER,
    ManoeuvreMask,
    MRFPolicy,
    choose,
    mask_scores,
    preference_order,
)
from visavoid.mrf.region_mrf import RegionMRF
from visavoid.policies import make_policy
from visavoid.robot.interfaces import MANOEUVRES, Observation
from visavoid.robot.specs import AerialConfig
from visavoid.sim.worlds.parts import ObstacleClass

H, W = 96, 128
RED, BLUE = (200, 30, 30), (30, 30, 200)  # "pole" and "fence" paint


def _scene(rng, poles=(), fence_rows=None):
    """A grass-and-sky image with red vertical bars (poles) and a blue band (fence)."""
    image = np.empty((H, W, 3), np.uint8)
    image[: H // 2] = (150, 190, 230)
    image[H // 2 :] = (60, 120, 50)
    image = np.clip(image + rng.normal(0, 6, image.shape), 0, 255).astype(np.uint8)
    labels = np.zeros((H, W), np.uint8)
    for c0, c1 in poles:
        image[16:, c0:c1] = RED
        labels[16:, c0:c1] = ObstacleClass.POLE
    if fence_rows is not None:
        r0, r1 = fence_rows
        image[r0:r1] = BLUE
        labels[r0:r1] = ObstacleClass.FENCE
    return image, labels


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    rng = np.random.default_rng(0)
    images, labels = [], []
    for i in range(16):
        c = int(rng.integers(0, W - 24)) // 8 * 8
        fence = (40 + 8 * (i % 4), 72 + 8 * (i % 3)) if i % 2 else None
        img, lab = _scene(rng, poles=[(c, c + 16)], fence_rows=fence)
        images.append(img)
        labels.append(lab)
    path = tmp_path_factory.mktemp("mrf") / "model"
    RegionMRF(("pole", "fence"), max_samples=1500, coupling=0.4).fit(images, labels).save(path)
    return path


def _obs(image):
    return Observation(t_s=0.0, images={"front": image})


def test_masks_cover_the_boxes_at_any_size():
    forward = next(m for m in DEFAULT_MASKS if m.manoeuvre == "forward")
    for h, w in ((96, 128), (120, 160), (7, 9)):
        px = forward.pixels(h, w)
        rows, cols = np.nonzero(px)
        assert (cols + 0.5).min() / w >= 0.38 and (cols + 0.5).max() / w < 0.62
        assert (rows + 0.5).min() / h >= 0.35
    with pytest.raises(ValueError, match="left < right"):
        ManoeuvreMask("forward", (0.6, 0.4, 0.0, 1.0))
    with pytest.raises(KeyError, match="Did you mean"):
        ManoeuvreMask("forwards", (0.0, 1.0, 0.0, 1.0))


def test_mask_scores_and_choice_follow_the_preference_order():
    obstacle = np.zeros((H, W), bool)
    scores = mask_scores(obstacle, DEFAULT_MASKS)
    assert set(scores) == set(MANOEUVRES) and max(scores.values()) == 0.0
    vertical = preference_order(["tree", "pole"])
    assert vertical == ("diagonal-left", "diagonal-right", "forward")
    assert preference_order(["fence"]) == ("forward", "up")
    assert preference_order(["fence", "pole"]) == MIXED_ORDER
    with pytest.raises(ValueError, match="No preference order"):
        preference_order(["car"])
    assert choose(scores, vertical, 0.1) == ("diagonal-left", True)
    obstacle[:, :38] = True  # the left edge is blocked
    scores = mask_scores(obstacle, DEFAULT_MASKS)
    assert scores["diagonal-left"] == 1.0 and scores["forward"] == 0.0
    assert scores["diagonal-right"] == 0.0
    assert choose(scores, vertical, 0.1) == ("diagonal-right", True)
    obstacle[:, 90:] = True  # and the right
    assert choose(mask_scores(obstacle, DEFAULT_MASKS), vertical, 0.1) == ("forward", True)
    obstacle[:] = True
    obstacle[60:, 100:] = False  # nothing is safe: the least-blocked manoeuvre of the order
    assert choose(mask_scores(obstacle, DEFAULT_MASKS), vertical, 0.1) == (
        "diagonal-right",
        False,
    )


def test_policy_steers_around_a_pole_and_over_a_fence(model_path):
    rng = np.random.default_rng(5)
    config = AerialConfig()
    poles = make_policy("mrf", config, model=str(model_path), classes="pole")
    ahead, _ = _scene(rng, poles=[(56, 72)])
    assert poles.act(_obs(ahead)).name == "diagonal-left"
    info = poles.info
    assert info["scores"]["forward"] > 0.1 and info["scores"]["diagonal-left"] < 0.1
    assert info["chosen"] == "diagonal-left" and not info["all_unsafe"]
    assert info["labels"].shape == (1, H // 8, W // 8) and info["n_spikes"] is None
    left, _ = _scene(rng, poles=[(8, 40)])
    assert poles.act(_obs(left)).name == "diagonal-right"

    fences = MRFPolicy(config, model_path, classes=["fence"])
    wall, _ = _scene(rng, fence_rows=(40, 96))
    assert fences.act(_obs(wall)).name == "up"
    assert fences.info["scores"]["up"] < 0.1 < fences.info["scores"]["forward"]
    clear, _ = _scene(rng)
    assert fences.act(_obs(clear)).name == "forward"


def test_a_manoeuvre_must_be_safe_for_every_class(model_path):
    rng = np.random.default_rng(6)
    both = MRFPolicy(AerialConfig(), model_path)  # pole and fence: the mixed order
    assert both.order == MIXED_ORDER
    image, _ = _scene(rng, poles=[(56, 72)])  # a pole ahead: forward is unsafe for poles
    assert both.act(_obs(image)).name == "diagonal-left"
    per = both.info["per_class"]
    assert per["pole"]["forward"] > 0.1 > per["fence"]["forward"]
    assert both.info["scores"]["forward"] == per["pole"]["forward"]


def test_spiking_inference_reports_spikes_and_energy(model_path):
    rng = np.random.default_rng(7)
    policy = MRFPolicy(AerialConfig(), model_path, classes="pole", inference="spiking")
    image, _ = _scene(rng, poles=[(56, 72)])
    assert policy.act(_obs(image)).name == "diagonal-left"
    spikes, energy = policy.info["n_spikes"], policy.info["energy_j"]
    assert spikes > 0 and energy == pytest.approx(spikes * 45e-12)
    local = MRFPolicy(AerialConfig(), model_path, classes="pole", inference="local")
    local.act(_obs(image))
    assert local.info["n_spikes"] is None and local.info["chosen"] == "diagonal-left"


def test_bad_options_and_inputs_are_named(model_path, tmp_path):
    config = AerialConfig()
    with pytest.raises(ValueError, match=r"needs a trained model.*visavoid train mrf"):
        make_policy("mrf", config)
    with pytest.raises(CheckpointError):
        MRFPolicy(config, tmp_path / "missing")
    with pytest.raises(ValueError, match="are not all among them"):
        MRFPolicy(config, model_path, classes="tree")
    with pytest.raises(KeyError, match="Did you mean"):
        MRFPolicy(config, model_path, classes="pole", order="diagonal-lft,forward")
    with pytest.raises(ValueError, match="threshold"):
        MRFPolicy(config, model_path, threshold=0.0)
    with pytest.raises(ValueError, match=r"masks.forward.3 is missing"):
        MRFPolicy(config, model_path, classes="pole", masks={"forward": (0.3, 0.7, 0.3)})
    policy = MRFPolicy(config, model_path, classes="pole")
    with pytest.raises(ValueError, match="reads camera 'front'"):
        policy.act(Observation(t_s=0.0, images={"left": np.zeros((H, W, 3), np.uint8)}))
    with pytest.raises(ValueError, match="uint8"):
        policy.act(_obs(np.zeros((H, W, 3), np.float32)))
