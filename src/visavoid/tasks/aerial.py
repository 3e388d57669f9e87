"""The aerial hover task (the MRF paper's Table II): hover before an obstacle, capture one
image, fly the one manoeuvre the policy picks.

`AerialTrialSpec` names a trial, `HoverTask` runs it under `visavoid.runtime.rollout`: it
builds the world (with the optional flank obstacle), places the hover (the world's start
as it is, or with `placement="random"` moved and turned), and builds the policy the spec
asks for (`mrf`, or a reference of `visavoid.mrf.baselines`: `blind`, `random`, `truth`);
at the start it flies every manoeuvre of the library exactly from the hover to learn which
are truly safe and which end past the obstacle; it stops after the one step; its metrics
are an `AerialTrialResult` (see `visavoid.evaluation.aerial_trials` for the rates).

**Past the obstacle.** The line of sight runs from the hover through the solid it faces
(a tree's trunk, a pole's column, a point of a fence's panel); `far_m` is where it leaves
that solid. A flight ends past the obstacle when its last point lies beyond `far_m` along
the line of sight. `passed` asks for that and a clear flight: a manoeuvre that stops short,
turns back or hovers never passes, however clear it is.

>>> AerialTrialSpec("pole", "model.npz").world_name
'poles'
>>> AerialTrialSpec("pole", "", policy="blind", placement="random").name
'blind'
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from visavoid._validation import check_range, did_you_mean
from visavoid.core.step import Step
from visavoid.robot.interfaces import MANOEUVRES

#: a map is right ("classification") when it finds at least this share of the obstacle
#: pixels the controller looks at ...
FOUND_MIN = 0.5
#: ... and calls less than this share of the free ones obstacle (the policy's default
#: threshold: false alarms alone then cannot make a free mask unsafe)
FALSE_SHARE_MAX = 0.1
#: the outdoor world of each obstacle class
CLASS_WORLDS = {"tree": "trees", "pole": "poles", "fence": "fences", "building": "buildings"}
#: the hover-trial policies: the learned one and its references (`visavoid.mrf.baselines`)
POLICIES = ("mrf", "blind", "random", "truth")
#: where the hover stands: "paper", the world's start as it is (2.5-7.5 m before the
#: obstacle, facing it); "random", moved along its line of sight and turned (below)
PLACEMENTS = ("paper", "random")
#: placement="random": the hover's distance from the faced solid's surface, m (near enough
#: that every manoeuvre of the library reaches past the obstacle) ...
RANDOM_DISTANCE_M = (2.0, 4.0)
#: ... and its heading turned by a uniform draw up to this, degrees, so the obstacle stands
#: anywhere from straight ahead to the edge of a diagonal's path (the diagonals fly 30°
#: out; 30° was measured too, with fewer clean passes for the true labels:
#: docs/aerial-trials-notes.md)
RANDOM_HEADING_DEG = 20.0


@dataclass(frozen=True)
class AerialTrialSpec:
    """One aerial trial.

    Attributes:
        klass: the obstacle class faced ("tree", "pole", "fence", "building").
        model: path of the region model (`visavoid train mrf`).
        world_seed: the world's seed.
        start: index into the world's hover starts.
        seed: the robot's seed (its execution noise).
        world: the world; None for `CLASS_WORLDS[klass]`.
        per_class: True runs the classifier of `klass` only, as in the paper's Table II;
            False runs every class of the model, a manoeuvre safe only when safe for all.
        execution_noise_m: per-axis standard deviation of the waypoint offsets of the flown
            manoeuvre, m (wind, drift).
        flank: put a copy of an obstacle of the class on one diagonal's path (vertical
            classes only; see the module docstring).
        policy_options: more options of the policy (`MRFPolicy`: threshold, order,
            inference; the references: threshold, order).
        label: name for tables (default: `policy`).
        policy: "mrf" (the learned policy, from `model`) or a reference that needs no
            model: "blind" (the first manoeuvre of the order, never looking), "random" (a
            manoeuvre of the whole library drawn from `seed`), "truth" (the mrf decision
            rule on the true labels).
        placement: "paper" (the world's start) or "random" (the hover moved to
            `RANDOM_DISTANCE_M` from the obstacle and turned by up to `RANDOM_HEADING_DEG`,
            drawn from the trial's seeds; with `flank`, the harder protocol).
    """

    klass: str
    model: str
    world_seed: int = 0
    start: int = 0
    seed: int = 0
    world: str | None = None
    per_class: bool = True
    execution_noise_m: float = 0.2
    flank: bool = False
    policy_options: dict = field(default_factory=dict)
    label: str | None = None
    policy: str = "mrf"
    placement: str = "paper"

    def __post_init__(self) -> None:
        if self.klass not in CLASS_WORLDS:
            raise ValueError(
                f"Aerial trials face one of {sorted(CLASS_WORLDS)}; got class {self.klass!r}."
            )
        check_range("AerialTrialSpec", "execution_noise_m", self.execution_noise_m, 0.0, 5.0)
        if self.policy not in POLICIES:
            raise did_you_mean("Hover-trial policy", str(self.policy), POLICIES)
        if self.placement not in PLACEMENTS:
            raise did_you_mean("Hover placement", str(self.placement), PLACEMENTS)

    @property
    def name(self) -> str:
        return self.label or self.policy

    @property
    def world_name(self) -> str:
        return self.world or CLASS_WORLDS[self.klass]


@dataclass
class AerialTrialResult:
    """What happened in one aerial trial (see the module docstring for the rates)."""

    spec: AerialTrialSpec
    chosen: str
    order: tuple[str, ...]
    scores: dict[str, float]
    truth_scores: dict[str, float]
    predicted_safe: dict[str, bool]
    truth_mask_safe: dict[str, bool]
    flight_safe: dict[str, bool]
    found: float
    false_share: float
    verdicts_ok: bool
    classification_ok: bool
    motion_ok: bool
    success: bool
    all_unsafe: bool
    flank: str | None
    start_pose: tuple[float, float, float, float]
    path: np.ndarray
    plans: dict[str, np.ndarray]
    n_spikes: int | None
    energy_j: float | None
    ms: float
    #: the flown manoeuvre touched nothing and ended past the obstacle (module docstring)
    passed: bool = False
    #: manoeuvre -> its exact flight touches nothing and ends past the obstacle
    flight_passed: dict[str, bool] = field(default_factory=dict)
    #: how far past the obstacle's far side the flight ended along the line of sight, m
    #: (negative: short of it)
    past_m: float = float("nan")
    #: where the line of sight leaves the faced solid, m from the hover
    far_m: float = float("nan")
    #: placement="random": {"distance_m", "heading_deg", "fallback"}; else None
    placement: dict | None = None

    @property
    def blocked(self) -> bool:
        """The forward flight would hit something."""
        return not self.flight_safe["forward"]

    @property
    def avoidable(self) -> bool:
        """Some manoeuvre of the library flies clear."""
        return any(self.flight_safe.values())

    @property
    def passable(self) -> bool:
        """Some manoeuvre of the library flies clear and ends past the obstacle."""
        return any(self.flight_passed.values())

    def summary(self) -> dict:
        """JSON-able record (without the paths)."""
        s = self.spec
        return {
            "label": s.name,
            "policy": s.policy,
            "placement": s.placement,
            "class": s.klass,
            "world": s.world_name,
            "world_seed": s.world_seed,
            "start": s.start,
            "seed": s.seed,
            "chosen": self.chosen,
            "order": list(self.order),
            "scores": self.scores,
            "truth_scores": self.truth_scores,
            "flight_safe": self.flight_safe,
            "found": self.found,
            "false_share": self.false_share,
            "verdicts_ok": self.verdicts_ok,
            "classification_ok": self.classification_ok,
            "motion_ok": self.motion_ok,
            "success": self.success,
            "passed": self.passed,
            "past_m": round(self.past_m, 4),
            "far_m": round(self.far_m, 4),
            "flight_passed": self.flight_passed,
            "blocked": self.blocked,
            "avoidable": self.avoidable,
            "passable": self.passable,
            "hover": self.placement,
            "all_unsafe": self.all_unsafe,
            "flank": self.flank,
            "start_pose": list(self.start_pose),
            "end_pose": self.path[-1].tolist(),
            "n_spikes": self.n_spikes,
            "energy_j": self.energy_j,
            "ms": round(self.ms, 3),
        }


class HoverTask:
    """An `AerialTrialSpec` as a one-step task.

    Building it makes the world, places the hover (`spec.placement`), moves the flank
    obstacle in (with `spec.flank`) and makes the robot config; `make_policy` builds the
    spec's policy, which the metrics judge (its classes, masks, threshold and obstacle map).

    Attributes:
        world, config: the outdoor world and the `AerialConfig`.
        flank: the diagonal the flank obstacle blocks, or None.
        start_pose: index into `world.starts` (the paper's placement) or the
            `(x, y, yaw)` hover (placement="random").
        sight: `(x, y, ux, uy)`: the hover and the unit line of sight to the faced solid.
        far_m: where the line of sight leaves that solid, m from the hover.
        placement: placement="random": {"distance_m", "heading_deg", "fallback"}; else None.
        policy: the policy being judged (set by `make_policy`, or assign one).

    >>> task = HoverTask(AerialTrialSpec("fence", "models/mrf"))
    >>> task.config.execution_noise_m, task.flank, task.policy is None
    (0.2, None, True)
    """

    def __init__(self, spec: AerialTrialSpec):
        from visavoid.robot.specs import AerialConfig
        from visavoid.sim.worlds import make_world

        world = make_world(spec.world_name, spec.world_seed)
        if not world.starts:
            raise ValueError(
                f"World {spec.world_name} (seed {spec.world_seed}) has no hover starts."
            )
        if not 0 <= spec.start < len(world.starts):
            raise ValueError(
                f"World {spec.world_name} (seed {spec.world_seed}) has {len(world.starts)} "
                f"hover starts; start {spec.start} is not one of them."
            )
        self.spec, self.world = spec, world
        self.config = AerialConfig(execution_noise_m=spec.execution_noise_m)
        self.start_pose, self.sight, self.far_m, self.placement = _place_hover(world, spec)
        pose = world.starts[spec.start] if spec.placement == "paper" else self.start_pose
        self.flank = _add_flank(world, spec, self.config, pose) if spec.flank else None
        self.policy = None

    def make_policy(self):
        """The spec's policy (its class only, with `per_class`); kept as `policy`.

        `mrf` is `MRFPolicy` on `spec.model`; the references (`visavoid.mrf.baselines`)
        need no model and, without `per_class`, look at every class of `CLASS_WORLDS`.
        """
        spec = self.spec
        options = dict(spec.policy_options)
        if spec.policy == "mrf":
            from visavoid.mrf.policy import MRFPolicy

            if spec.per_class:
                options["classes"] = [spec.klass]
            self.policy = MRFPolicy(self.config, spec.model, **options)
            return self.policy
        from visavoid.mrf.baselines import BASELINES

        classes = [spec.klass] if spec.per_class else list(CLASS_WORLDS)
        if spec.policy == "random":
            options.setdefault("seed", spec.seed)
        self.policy = BASELINES[spec.policy](classes, **options)
        return self.policy

    def past_m(self, point) -> float:
        """How far `point` ((2,) or (3,), m) lies past the obstacle's far side along the
        line of sight, m (negative: short of it)."""
        x, y, ux, uy = self.sight
        return float((point[0] - x) * ux + (point[1] - y) * uy - self.far_m)

    def start(self, robot):
        """Capture the hover's image, fly every manoeuvre exactly from the hover (to know
        which are safe), return to the hover; the first observation."""
        from visavoid.robot.interfaces import Manoeuvre

        self.pose = robot.start_pose
        obs = robot.observe()
        cam = self.config.camera.name
        self.image = obs.images[cam]
        self.labels_px = obs.truth.labels[cam]
        self.altitude = obs.truth.altitude_m
        self.flight_safe, self.plans = {}, {}
        for name in MANOEUVRES:
            robot.reset(start=self.pose)
            robot.apply(Manoeuvre(name), exact=True)
            self.flight_safe[name] = not robot.observe().truth.collision
            self.plans[name] = robot.last_path
        robot.reset(start=self.pose)
        self.step: Step | None = None
        return obs

    def update(self, robot, step: Step) -> bool:
        self.step = step
        self.collided = step.next_observation.truth.collision
        self.path = robot.last_path
        return True

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> AerialTrialResult:
        from visavoid.mrf.policy import truth_scores

        policy, step, spec = self.policy, self.step, self.spec
        if policy is None:
            raise ValueError("HoverTask judges a policy: call make_policy() or set .policy.")
        chosen = step.action.name
        info = step.info
        truth = truth_scores(self.labels_px, policy.classes, policy.masks)
        truth_safe = {m: truth[m] < policy.threshold for m in truth}
        predicted_safe = info["safe"]
        found, false_share = _map_quality(info, self.labels_px, policy)
        pose = self.pose
        past_m = self.past_m(self.path[-1])
        flight_passed = {m: self.flight_safe[m] and self.past_m(self.plans[m][-1]) > 0.0
                         for m in MANOEUVRES}  # fmt: skip
        return AerialTrialResult(
            spec=spec,
            chosen=chosen,
            order=policy.order,
            scores=info["scores"],
            truth_scores=truth,
            predicted_safe=predicted_safe,
            truth_mask_safe=truth_safe,
            flight_safe=self.flight_safe,
            found=found,
            false_share=false_share,
            verdicts_ok=all(predicted_safe[m] == truth_safe[m] for m in policy.order),
            classification_ok=found >= FOUND_MIN and false_share < FALSE_SHARE_MAX,
            motion_ok=self.flight_safe[chosen],
            success=not self.collided,
            all_unsafe=info["all_unsafe"],
            flank=self.flank,
            start_pose=(pose[0], pose[1], self.altitude, pose[2]),
            path=self.path,
            plans=self.plans,
            n_spikes=info["n_spikes"],
            energy_j=info["energy_j"],
            ms=1e3 * step.act_s,
            passed=not self.collided and past_m > 0.0,
            flight_passed=flight_passed,
            past_m=past_m,
            far_m=self.far_m,
            placement=self.placement,
        )


def _place_hover(world, spec: AerialTrialSpec):
    """(start pose, line of sight, far_m, placement record) of the spec's hover.

    "paper": the world's start; its line of sight is its heading. "random": the start moved
    along its line of sight and turned (`visavoid.sim.worlds.outdoor.jittered_hover`), drawn
    from the trial's seeds (`seed`, `world_seed`, `start`), so the same spec gives the same
    hover and every policy of a comparison faces the same one.
    """
    import math

    from visavoid.sim.worlds.outdoor import faced_solid, jittered_hover

    if spec.placement == "paper":
        x, y, yaw = world.starts[spec.start]
        _, _, t_out = faced_solid(world, x, y, yaw)
        return spec.start, (x, y, math.cos(yaw), math.sin(yaw)), t_out, None
    rng = np.random.default_rng([spec.seed, spec.world_seed, spec.start, 23])
    hover = jittered_hover(
        world, spec.start, rng, distance_m=RANDOM_DISTANCE_M,
        heading_rad=math.radians(RANDOM_HEADING_DEG),
    )  # fmt: skip
    record = {k: hover[k] for k in ("distance_m", "heading_deg", "fallback")}
    return hover["pose"], hover["sight"], hover["far_m"], record


def _add_flank(world, spec: AerialTrialSpec, config, pose) -> str | None:
    """Move a copy of an obstacle of the trial's class onto the path of one diagonal of the
    hover at `pose` ((x, y, yaw)); return the diagonal, or None (a horizontal class, or no
    placement keeps the hover clear)."""
    from visavoid.mrf.policy import VERTICAL_CLASSES
    from visavoid.mrf.region_mrf import class_value

    if spec.klass not in VERTICAL_CLASSES:
        return None
    rng = np.random.default_rng([spec.seed, spec.world_seed, spec.start, 11])
    x0, y0, yaw = pose
    side = "diagonal-left" if rng.random() < 0.5 else "diagonal-right"
    fwd, left = np.asarray(config.manoeuvres[side][-1][:2], dtype=np.float64)
    heading = yaw + np.arctan2(left, fwd)
    u = np.array([np.cos(heading), np.sin(heading)])
    value = class_value(spec.klass)
    groups: dict[tuple[float, float], list] = {}
    for ob in world.obstacles:  # one object = the solids sharing a centre (trunk + canopy)
        if ob.klass == value:
            groups.setdefault((round(ob.pos_m[0], 6), round(ob.pos_m[1], 6)), []).append(ob)
    keys = list(groups)
    for _ in range(30):
        kx, ky = keys[int(rng.integers(len(keys)))]
        target = np.array([x0, y0]) + rng.uniform(2.5, 5.0) * u + rng.normal(0.0, 0.15, 2)
        moved = [
            dataclasses.replace(
                ob, pos_m=(target[0] + ob.pos_m[0] - kx, target[1] + ob.pos_m[1] - ky, ob.pos_m[2])
            )
            for ob in groups[(kx, ky)]
        ]
        world.obstacles.extend(moved)
        if world.clearance_m(x0, y0) >= 1.0:
            return side
        del world.obstacles[-len(moved) :]
    return None


def _map_quality(info: dict, labels_px: np.ndarray, policy) -> tuple[float, float]:
    """(share of true obstacle pixels found, share of free pixels called obstacle) in the
    union of the default masks of the order's manoeuvres (the same region whatever masks a
    run gives the policy); found is 1.0 when there is no obstacle there; both NaN for a
    policy without a map."""
    from visavoid.mrf.metrics import cells_to_pixels
    from visavoid.mrf.policy import DEFAULT_MASKS
    from visavoid.mrf.region_mrf import class_value

    if info.get("obstacle") is None:  # a policy that never looks: no map to judge
        return float("nan"), float("nan")
    h, w = labels_px.shape
    view = np.zeros((h, w), bool)
    for mask in DEFAULT_MASKS:
        if mask.manoeuvre in policy.order:
            view |= mask.pixels(h, w)
    truth = np.isin(labels_px, [int(class_value(c)) for c in policy.classes]) & view
    predicted = cells_to_pixels(info["obstacle"], policy.cell_px, (h, w)) & view
    n_true, n_free = int(truth.sum()), int((view & ~truth).sum())
    found = float((predicted & truth).sum() / n_true) if n_true else 1.0
    false_share = float((predicted & ~truth).sum() / n_free) if n_free else 0.0
    return found, false_share
