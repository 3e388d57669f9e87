"""Golden numbers of the whole pipeline, for fixed seeds at tiny scale (issue 28, "Must not
change"): a short run of every trial kind with every registered policy that drives that
robot, the three collections, and a training run of each model.

The numbers are the contract; the calls that make them are not. Each case is one small
function below (`collect_flow`, `train_nnoa`, `ground_trial`, ...) that says what to run in
today's spelling; a refactor that moves the code re-spells these functions only, and
`golden.json` must still come out the same (`tests/golden/test_golden.py` checks it).

Re-record after an intended change of numbers (and say why in the commit):

    cd /work/main && MUJOCO_GL=egl .venv/bin/python -m tests.golden.record

`--check` compares with `golden.json` instead of writing it and prints every difference;
`--threads N` runs torch, OpenCV and BLAS on N threads (default 1, as the test does).

What is recorded per case, in "values":

- arrays as `{"shape", "dtype", "sha256", "sum"}` (the hash of the raw bytes; the float64
  sum, to see how far a changed array moved);
- floats at full precision (JSON keeps every bit of a float64);
- per trial: the result fields (collisions, distance, clearance, steps, time, switch rate,
  modes; not wall time), the start and final pose, and a hash of the path (ground and
  aerial robots) or of the keys pressed (FumeBot);
- per collection: sample counts and a hash and sum of every array;
- per training run: the losses and accuracies of every epoch (not their wall time), a hash
  of each fitted weight array, and the outputs on fixed inputs.

Every case came out bit-identical in two runs on one thread. A case whose numbers moved
when run on two threads (`--check --threads 2`) carries a `"tolerance"` in the JSON (see
`TOLERANCES`: only `train/nnoa`'s per-epoch MSEs); the others must match bit for bit
(`"tolerance": null`). Camera images feed most cases, so the numbers are those of the
renderer named in `recorded_with` (Mesa llvmpipe through `MUJOCO_GL=egl`).

Bit for bit holds on the CPU the file was recorded on (`recorded_with.cpu`, torch's CPU
capability: OpenCV, BLAS and torch take other SIMD paths on another and round floats
differently; an AVX-512 machine moved every float array, and no trial result). On a CPU
with another capability the check is the portable one (`PORTABLE`): float arrays by shape
and dtype, floats within 1e-4 relative, everything else (trial results, counts, integer
arrays, flags) still exactly; it says so, and recording on that CPU makes it bit for bit.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).with_name("golden.json")
FORMAT = "visavoid.golden"
FORMAT_VERSION = 1
RECORD_COMMAND = "cd /work/main && MUJOCO_GL=egl .venv/bin/python -m tests.golden.record"

#: case name -> how close its floats must be: `{"rtol", "atol", "fields", "why"}`; only the
#: floats under `fields` (top-level names; all when absent) may differ, and hashes and other
#: values still match exactly. Cases not listed match bit for bit. Found by recording twice
#: on one thread (identical) and once on two (`--check --threads 2`):
TOLERANCES: dict[str, dict] = {
    "train/nnoa": {
        "rtol": 1e-6,
        "atol": 0.0,
        "fields": ["history"],
        "why": "the per-epoch float32 MSEs are torch reductions whose rounding depends on "
        "the thread count (2 threads moved val_mse by 1e-7 relative); the weights, "
        "outputs and predictions stayed bit-identical",
    },
}


#: the comparison on a CPU other than the recording's: float arrays by shape and dtype (their
#: hashes and sums move with the SIMD rounding), floats within `rtol`
PORTABLE = {"rtol": 1e-4, "atol": 1e-9, "float_arrays": "shape"}


def cpu() -> str:
    """The CPU's SIMD capability as torch reports it ("AVX512", "AVX2", ...): the floats of
    OpenCV, BLAS and torch round by it."""
    import torch

    return str(torch.backends.cpu.get_cpu_capability())


# ------------------------------------------------------------------------------ records
def array(a) -> dict:
    """`{"shape", "dtype", "sha256", "sum"}` of an array (the hash of its C-order bytes)."""
    a = np.ascontiguousarray(np.asarray(a))
    total = a.astype(np.float64).sum() if a.dtype != object else math.nan
    return {
        "shape": list(a.shape),
        "dtype": a.dtype.str,
        "sha256": hashlib.sha256(a.tobytes()).hexdigest(),
        "sum": float(total),
    }


def plain(value):
    """`value` as JSON: numpy scalars and arrays to Python (arrays as `array` records),
    tuples to lists, dict keys to str."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return array(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


# ------------------------------------------------------------------------------ collections
FLOW_EPISODES = (  # (start, wall followed): office seed 0, wall-following strength 0.25
    (0, "left"),
    (1, "right"),
)
FLOW_SECONDS = 4.0


def collect_flow(root: Path, backend: str, episodes=FLOW_EPISODES) -> dict:
    """Expert flow samples (`visavoid collect`): VFF episodes in office seed 0, flow by
    `backend` ("lk" or "dis"), written as a flow-sample dataset at `root` and read back
    with the paper's filters and mirroring."""
    from visavoid.data import Recorder
    from visavoid.flow.optical_flow import FlowConfig
    from visavoid.flow.samples import (
        EpisodeSpec,
        collect,
        load_flow_samples,
        sample_meta,
        write_episode,
    )
    from visavoid.robot.specs import PioneerConfig

    flow = FlowConfig(backend=backend)
    specs = [
        EpisodeSpec(
            "office", 0, start=s, strength=0.25, side=side, seconds=FLOW_SECONDS, seed=s, flow=flow
        )
        for s, side in episodes
    ]
    out: dict = {"episodes": []}
    with Recorder(root, sample_meta(PioneerConfig(), flow, 3.0)) as rec:
        for spec, samples in collect(specs, workers=1):
            write_episode(rec, spec, samples)
            out["episodes"].append({"samples": len(samples["t_s"]), **samples})
    loaded = load_flow_samples(root)
    out["loaded"] = {
        "counts": loaded.counts,
        "X": loaded.X,
        "y": loaded.y,
        "recovery": loaded.recovery,
        "episode": loaded.episode,
    }
    return out


KEY_EPISODES = (  # (course, options, world seed, seconds)
    ("gate", {"variant": "standing"}, 0, 3.0),
    ("cylinder-course", {"variant": "plain"}, 1, 3.0),
    ("corridor-obstacles", {"variant": "a"}, 2, 3.0),
)
KEY_RAW_SIZE = (64, 48)


def collect_keys(root: Path) -> dict:
    """Key-driving episodes of the scripted course operator (`visavoid collect-keys`),
    written as a key-driving dataset at `root` and read back as training samples."""
    from visavoid.data import Recorder
    from visavoid.fumebot.driving import (
        KeyEpisodeSpec,
        drive_episode,
        fumebot_config,
        key_meta,
        write_key_episode,
    )
    from visavoid.fumebot.samples import load_key_samples

    out: dict = {"episodes": []}
    config = fumebot_config(20.0, KEY_RAW_SIZE)
    with Recorder(root, key_meta(config), compression="lzf") as rec:
        for k, (world, options, world_seed, seconds) in enumerate(KEY_EPISODES):
            spec = KeyEpisodeSpec(
                world,
                options,
                world_seed=world_seed,
                start=k,
                seed=k,
                seconds=seconds,
                raw_size=KEY_RAW_SIZE,
                slip_rate=0.2,
            )
            frames = drive_episode(spec)
            write_key_episode(rec, spec, frames)
            out["episodes"].append({"frames": len(frames["key"]), **frames})
    s = load_key_samples(root)
    out["loaded"] = {
        "samples": len(s),
        "gray": s.gray,
        "key": s.key,
        "episode": s.episode,
        "frame": s.frame,
    }
    return out


def render_images() -> tuple[dict, object]:
    """Rendered labelled images of the aerial robot (`visavoid train mrf`'s data)."""
    from visavoid.mrf.images import render_labelled_images

    images = render_labelled_images(16, ("poles", "fences"), seed=3)
    record = {"n": len(images.images), "images": images.images, "labels": images.labels}
    return record, images


# ------------------------------------------------------------------------------ training
def fixed_flow_inputs(n_features: int = 1536) -> np.ndarray:
    """(8, 1536) float32 flow-like inputs from a fixed generator."""
    rng = np.random.default_rng(2028)
    return rng.normal(0.0, 1.0, (8, n_features)).astype(np.float32)


def train_nnoa(flow_root: Path, out: Path) -> dict:
    """The NNOA heading network (`visavoid train nnoa`), RPROP for 15 epochs, saved at
    `out` with its flow settings (for the `nnoa` policy)."""
    from visavoid.data import Dataset
    from visavoid.flow.nnoa import NNOA
    from visavoid.flow.samples import load_flow_samples

    train = load_flow_samples(flow_root)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # stops at max_epochs on purpose
        model = NNOA(max_epochs=15, patience=30, seed=0).fit(train.X, train.y)
    json_path, _ = model.save(out)
    meta = Dataset(flow_root).meta.label_semantics  # the flow settings, as the CLI keeps them
    json_path.with_name(json_path.stem + ".flow.json").write_text(
        json.dumps({"flow_config": meta["flow_config"], "sample_hz": meta["sample_hz"]})
    )
    return {
        "history": model.history_,
        "best_epoch": model.best_epoch_,
        "weights": {k: getattr(model, k + "_") for k in ("W1", "b1", "W2", "b2")},
        "outputs": model.decision_function(fixed_flow_inputs()),
        "train_predictions": model.predict(train.X),
    }


def train_region_mrf(images, out: Path) -> dict:
    """The region MRF (`visavoid train mrf`): L1 logistic pole and fence classifiers on the
    rendered images, saved at `out`; outputs on two of the images."""
    from visavoid.mrf.region_mrf import RegionMRF

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = RegionMRF(("pole", "fence"), max_nonzero=20, max_samples=2000).fit(
            list(images.images), list(images.labels)
        )
    model.save(out)
    local = model.local_
    record = {
        "classes": list(model.classes_),
        "weights": {
            k: getattr(local, k + "_") for k in ("mean", "scale", "coef", "intercept", "C")
        },
        "predictions": [],
    }
    for image in (images.images[0], images.images[-1]):
        p = model.predict(image)
        record["predictions"].append(
            {"probability": p.probability, "marginals": p.marginals, "labels": p.labels}
        )
    return record


def fixed_gray_inputs() -> np.ndarray:
    """(6, 1, 60, 80) uint8 frames from a fixed generator."""
    rng = np.random.default_rng(2028)
    return rng.integers(0, 256, (6, 1, 60, 80), dtype=np.uint8)


def train_cnn(keys_root: Path, out: Path) -> dict:
    """The FumeBot CNN, small architecture (`visavoid train cnn --arch small`), 3 epochs on
    one thread, saved at `out`."""
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import load_key_samples

    samples = load_key_samples(keys_root)
    pilot = CNNPilot("small", epochs=3, seed=0, threads=1).fit(samples)
    pilot.save(out)
    history = [
        {k: v for k, v in r.items() if k not in ("seconds", "samples_per_s")}
        for r in pilot.history_
    ]
    return {
        "history": history,
        "class_counts": pilot.class_counts_,
        "weights": {k: v.detach().numpy() for k, v in pilot.net_.state_dict().items()},
        "scores": pilot.scores_of_inputs(fixed_gray_inputs()),
    }


def train_cnn_rays(keys_root: Path, out: Path) -> dict:
    """The FumeBot CNN with a ray range head (`visavoid train cnn --arch small --ray-weight
    3`), 1 epoch on one thread, saved at `out`: the model the guard cases drive."""
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import load_key_samples

    samples = load_key_samples(keys_root, rays=True)
    pilot = CNNPilot("small", epochs=1, seed=0, threads=1, ray_weight=3.0).fit(samples)
    pilot.save(out)
    x = fixed_gray_inputs()
    scores, heads = pilot.outputs_of_inputs(pilot.input_from_history([x[0, 0]], None))
    return {
        "weights": {k: v.detach().numpy() for k, v in pilot.net_.state_dict().items()},
        "scores": scores,
        "rays": heads["rays"],
    }


#: the guarded pilot of the notes ("A brake"): ray memory, veto, path check, sweep, brake
GUARDED = {
    "threshold": 0.0,
    "memory": {"hold_s": 5.0},
    "guard": {"veto_m": 0.2, "path_m": 0.35, "sweep_s": 1.0, "brake_s": 0.25},
}


def guard_replay(model: Path) -> dict:
    """The guarded `cnn` policy fed 120 fixed random frames while the robot reports driving
    0.25 m/s and turning 0.4 rad/s (gyro and odometry): each frame's key, mode, motion,
    side clearances, remembered points and times to contact."""
    from visavoid.fumebot.policy import CNNPolicy
    from visavoid.robot.interfaces import Observation, Odometry
    from visavoid.robot.specs import FumeBotConfig

    config = FumeBotConfig()
    policy = CNNPolicy(config, model, **GUARDED)
    policy.reset(0)
    rng = np.random.default_rng(2029)
    cam = config.cameras[0]
    steps = []
    for i in range(120):
        image = rng.integers(0, 256, (cam.height_px, cam.width_px, 3), dtype=np.uint8)
        w = 0.4 if (i // 20) % 2 else -0.4
        obs = Observation(
            t_s=0.05 * i,
            images={cam.name: image},
            odometry=Odometry(0.25, w),
            gyro_rad_s=np.array([0.0, 0.0, w]),
        )
        cmd = policy.act(obs)
        skip = ("infer_ms", "scores", "guards")
        info = {k: v for k, v in policy.info.items() if k not in skip}
        steps.append({"v": cmd.v_m_s, "w": cmd.w_rad_s, **info})
    return {"steps": steps}


# ------------------------------------------------------------------------------ trials
GROUND_POLICIES = ("scripted", "constant", "vff", "vff-nofailsafe", "nnoa")
COURSE_POLICIES = ("course-operator", "scripted", "constant", "vff", "vff-nofailsafe", "cnn")


def ground_trial(policy: str, models: dict, **spec) -> dict:
    """One Pioneer trial (`visavoid evaluate`): by default 3 s in office seed 0 from start 0,
    seed 0; `spec` overrides `TrialSpec` fields."""
    from visavoid.evaluation.trials import TrialSpec, run_trial

    options = {"model": str(models[policy])} if policy in models else {}
    options |= spec.pop("policy_options", {})
    fields = {"world": "office", "start": 0, "duration_s": 3.0, "seed": 0} | spec
    r = run_trial(TrialSpec(policy=policy, policy_options=options, **fields))
    return {
        "collided": r.collided,
        "steps": r.steps,
        "time_to_collision_s": r.time_to_collision_s,
        "distance_m": r.distance_m,
        "min_clearance_m": r.min_clearance_m,
        "switch_rate_hz": r.switch_rate_hz,
        "modes": r.modes,
        "area_m2": r.area_m2,
        "start_pose": r.path[0].tolist(),
        "final_pose": r.path[-1].tolist(),
        "path": r.path,
    }


def course_trial(
    policy: str, models: dict, test: str = "gate", seconds: float = 3.0, options=None
) -> dict:
    """One FumeBot course trial (`visavoid evaluate --tests gate`): 3 s, world seed 1000,
    seed 0."""
    from visavoid.evaluation.course_trials import CourseTrialSpec, run_course_trial

    if options is None:
        options = {"model": str(models[policy])} if policy in models else {}
        if policy == "cnn":
            options["threshold"] = 0.0  # never reject: the tiny model's scores are near 1/3
    spec = CourseTrialSpec(
        policy, test, world_seed=1000, seed=0, seconds=seconds, policy_options=options
    )
    r = run_course_trial(spec)
    return {
        "completed": r.completed,
        "collided": r.collided,
        "unseen_collision": r.unseen_collision,
        "unseen_for_s": r.unseen_for_s,
        "time_s": r.time_s,
        "steps": len(r.keys),
        "distance_m": r.distance_m,
        "switch_rate_hz": r.switch_rate_hz,
        "rejected_share": r.rejected_share,
        "stopped_share": r.stopped_share,
        "start_pose": r.path[0].tolist(),
        "final_pose": r.path[-1].tolist(),
        "path": r.path,
        "keys": r.keys,
    }


def aerial_trial(model: Path, klass: str, **options) -> dict:
    """One aerial hover trial with the `mrf` policy (`visavoid evaluate --policy mrf`):
    world seed 0, start 0, seed 0, execution noise 0.2 m unless `options` say otherwise."""
    from visavoid.evaluation.aerial_trials import AerialTrialSpec, run_aerial_trial

    r = run_aerial_trial(AerialTrialSpec(klass, str(model), **options))
    fields = (
        "chosen",
        "order",
        "scores",
        "truth_scores",
        "predicted_safe",
        "truth_mask_safe",
        "flight_safe",
        "found",
        "false_share",
        "verdicts_ok",
        "classification_ok",
        "motion_ok",
        "success",
        "blocked",
        "avoidable",
        "all_unsafe",
        "flank",
        "n_spikes",
        "energy_j",
        "start_pose",
        "plans",
    )
    return {k: getattr(r, k) for k in fields} | {"end_pose": r.path[-1].tolist(), "path": r.path}


def sequence_flight(policy: str, model: Path) -> dict:
    """One flight of the sequence course (`visavoid evaluate --policy mrf --task sequence`),
    execution noise 0.2 m, course seed 0: `mrf` (fence and pole models), `truth`,
    `forward`."""
    from visavoid.evaluation.aerial_sequence import (
        SEQUENCE_CLASSES,
        ForwardPolicy,
        TruthPolicy,
        fly_sequence,
    )
    from visavoid.mrf.policy import MRFPolicy
    from visavoid.robot.specs import AerialConfig

    make = {
        "mrf": lambda: MRFPolicy(AerialConfig(), model, classes=SEQUENCE_CLASSES),
        "truth": TruthPolicy,
        "forward": ForwardPolicy,
    }[policy]
    r = fly_sequence(make(), world_seed=0, label=policy, execution_noise_m=0.2, seed=0)
    return {
        "chosen": r.chosen,
        "reached": r.reached,
        "collided": r.collided,
        "progress_m": r.progress_m,
        "final_point": r.path[-1].tolist(),
        "path": r.path,
        "scores": r.scores,
    }


# ------------------------------------------------------------------------------ all cases
@contextlib.contextmanager
def threads(n: int):
    """torch, OpenCV and BLAS on `n` threads inside the block."""
    import cv2
    import torch
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads(), cv2.getNumThreads()
    torch.set_num_threads(n)
    cv2.setNumThreads(n)
    try:
        with threadpool_limits(n):
            yield
    finally:
        torch.set_num_threads(before[0])
        cv2.setNumThreads(before[1])


def compute(n_threads: int = 1, *, log: Callable[[str], None] | None = None) -> dict[str, dict]:
    """Run every case, in order; case name -> its values (JSON-able)."""
    cases: dict[str, dict] = {}

    def run(name: str, fn, *args, **kwargs):
        t0 = time.perf_counter()
        value = fn(*args, **kwargs)
        record = value[0] if isinstance(value, tuple) else value
        cases[name] = plain(record)
        if log:
            log(f"{name}: {time.perf_counter() - t0:.2f} s")
        return value

    with tempfile.TemporaryDirectory(prefix="visavoid-golden-") as tmp, threads(n_threads):
        tmp = Path(tmp)
        run("collect/flow-lk", collect_flow, tmp / "flow-lk", "lk")
        run("collect/flow-dis", collect_flow, tmp / "flow-dis", "dis", FLOW_EPISODES[:1])
        run("collect/keys", collect_keys, tmp / "keys")
        _, images = run("render/labelled-images", render_images)
        models = {"nnoa": tmp / "nnoa", "cnn": tmp / "cnn", "mrf": tmp / "mrf"}
        run("train/nnoa", train_nnoa, tmp / "flow-lk", models["nnoa"])
        run("train/region-mrf", train_region_mrf, images, models["mrf"])
        run("train/cnn", train_cnn, tmp / "keys", models["cnn"])
        run("train/cnn-rays", train_cnn_rays, tmp / "keys", tmp / "cnn-rays")
        run("policy/cnn-guards-replay", guard_replay, tmp / "cnn-rays")
        for policy in GROUND_POLICIES:
            run(f"trial/ground/{policy}", ground_trial, policy, models)
        wall = {"world": "corridor", "start": (10.0, 2.0, math.pi / 2), "duration_s": 4.0}
        for policy in ("vff", "vff-nofailsafe"):  # 0.6 m before a wall, facing it
            run(f"trial/ground/{policy}-facing-wall", ground_trial, policy, models, **wall)
        into = wall | {"duration_s": 6.0, "policy_options": {"v_m_s": 0.3}}
        run("trial/ground/constant-into-wall", ground_trial, "constant", models, **into)
        for policy in COURSE_POLICIES:
            run(f"trial/course/{policy}", course_trial, policy, models)
        guarded = {"model": str(tmp / "cnn-rays"), **GUARDED}
        run("trial/course/cnn-guards", course_trial, "cnn", models, "gate", 6.0, guarded)
        mrf = models["mrf"]
        run("trial/aerial/mrf-fence", aerial_trial, mrf, "fence")
        spiking = {"world_seed": 1, "policy_options": {"inference": "spiking"}}
        run("trial/aerial/mrf-fence-spiking", aerial_trial, mrf, "fence", **spiking)
        flank = {"flank": True, "per_class": False, "seed": 1}
        run("trial/aerial/mrf-pole-flank", aerial_trial, mrf, "pole", **flank)
        for policy in ("mrf", "truth", "forward"):
            run(f"trial/sequence/{policy}", sequence_flight, policy, mrf)
    return cases


# ------------------------------------------------------------------------------ comparing
def differences(expected, actual, tolerance: dict | None = None, path: str = "") -> list[str]:
    """Every field where `actual` differs from `expected`, as 'field: expected X, got Y'.

    Floats under `tolerance["fields"]` (all floats when it names none) count as equal
    within `tolerance["atol"] + tolerance["rtol"] * |expected|`; everything else (hashes,
    counts, flags, names, other floats) must be equal. With `"float_arrays": "shape"` (the
    `PORTABLE` comparison) a float array's record is compared by shape and dtype only.

    >>> differences({"a": [1.0, 2.0], "n": 3}, {"a": [1.0, 2.5], "n": 4})
    ['a[1]: expected 2.0, got 2.5', 'n: expected 3, got 4']
    >>> differences({"loss": 1.0}, {"loss": 1.0 + 1e-9}, {"rtol": 1e-6, "fields": ["loss"]})
    []
    """
    if (
        tolerance
        and tolerance.get("float_arrays") == "shape"
        and _is_array_record(expected)
        and _is_array_record(actual)
        and np.dtype(expected["dtype"]).kind in "fc"
    ):
        expected, actual = (
            {k: r[k] for k in ("shape", "dtype")} for r in (expected, actual)
        )  # the SIMD rounding moves the bytes and the sum
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = []
        for key in sorted(set(expected) | set(actual)):
            where = f"{path}.{key}" if path else key
            if key not in actual:
                out.append(f"{where}: missing (expected {_short(expected[key])})")
            elif key not in expected:
                out.append(f"{where}: unexpected (got {_short(actual[key])})")
            else:
                out += differences(expected[key], actual[key], tolerance, where)
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{path}: expected {len(expected)} items, got {len(actual)}"]
        return [
            d
            for i, (e, a) in enumerate(zip(expected, actual, strict=True))
            for d in differences(e, a, tolerance, f"{path}[{i}]")
        ]
    if _same(expected, actual):
        return []
    if _tolerated(path, tolerance) and _is_float(expected) and _is_float(actual):
        e, a = float(expected), float(actual)
        if abs(a - e) <= tolerance.get("atol", 0.0) + tolerance.get("rtol", 0.0) * abs(e):
            return []
        bound = {k: tolerance[k] for k in ("rtol", "atol") if k in tolerance}
        return [f"{path}: expected {e!r}, got {a!r} (beyond the tolerance {bound})"]
    return [f"{path}: expected {_short(expected)}, got {_short(actual)}"]


def _is_array_record(v) -> bool:
    return isinstance(v, dict) and set(v) == {"shape", "dtype", "sha256", "sum"}


def comparison(golden: dict, name: str) -> dict | None:
    """How case `name` of the golden document is compared on this machine: its own
    tolerance on the CPU it was recorded on, else `PORTABLE` (the looser of the two)."""
    own = golden["cases"][name]["tolerance"]
    if golden["recorded_with"].get("cpu") == cpu():
        return own
    return {**PORTABLE, "rtol": max(PORTABLE["rtol"], (own or {}).get("rtol", 0.0))}


def cpu_note(golden: dict) -> str | None:
    """A line saying the check is the portable one, or None when it is bit for bit."""
    recorded, now = golden["recorded_with"].get("cpu"), cpu()
    if recorded == now:
        return None
    return (
        f"golden.json was recorded on a CPU with {recorded or 'an unrecorded capability'}, "
        f"this one has {now}: float arrays compared by shape, floats within "
        f"{PORTABLE['rtol']:g} relative, the rest exactly; `{RECORD_COMMAND}` on this CPU "
        f"records the numbers bit for bit"
    )


def _tolerated(path: str, tolerance: dict | None) -> bool:
    if not tolerance:
        return False
    fields = tolerance.get("fields")
    return not fields or any(path == f or path.startswith((f + ".", f + "[")) for f in fields)


def _is_float(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _same(e, a) -> bool:
    if isinstance(e, float) and isinstance(a, float) and math.isnan(e) and math.isnan(a):
        return True
    return type(e) is type(a) and e == a


def _short(v) -> str:
    text = json.dumps(v)
    return text if len(text) <= 120 else text[:117] + "..."


def renderer() -> str | None:
    """The OpenGL renderer MuJoCo's offscreen context gets (images, and so every number
    downstream of a camera, are those of this renderer), or None if it cannot be asked."""
    try:
        import mujoco
        from OpenGL import GL

        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        try:
            return " / ".join(GL.glGetString(k).decode() for k in (GL.GL_RENDERER, GL.GL_VERSION))
        finally:
            ctx.free()
    except Exception:  # a renderer that cannot be named does not stop the check
        return None


def golden_document(cases: dict[str, dict], n_threads: int) -> dict:
    """The JSON document: format, how it was recorded, and per case its values and
    tolerance (None: bit for bit)."""
    import mujoco
    import torch

    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "about": "Golden numbers of issue 28 (tests/golden/record.py says what each case "
        "runs); tolerance null: bit for bit. Re-record: " + RECORD_COMMAND,
        "recorded_with": {
            "command": RECORD_COMMAND,
            "threads": n_threads,
            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "torch": torch.__version__,
            "mujoco": mujoco.__version__,
            "renderer": renderer(),
            "cpu": cpu(),
        },
        "cases": {
            name: {"tolerance": TOLERANCES.get(name), "values": values}
            for name, values in cases.items()
        },
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with golden.json")
    parser.add_argument("--threads", type=int, default=1, help="torch/OpenCV/BLAS threads")
    parser.add_argument("--out", type=Path, default=GOLDEN, help="where to write (or check)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    cases = compute(args.threads, log=lambda line: print(line, file=sys.stderr))
    print(f"all cases: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    document = golden_document(cases, args.threads)
    if args.check:
        golden = json.loads(args.out.read_text())
        note = cpu_note(golden)
        if note:
            print(note)
        bad = 0
        for name in sorted(set(golden["cases"]) | set(cases)):
            if name not in cases or name not in golden["cases"]:
                print(f"{name}: only in {'the golden file' if name not in cases else 'this run'}")
                bad += 1
                continue
            entry = golden["cases"][name]
            for line in differences(entry["values"], cases[name], comparison(golden, name)):
                print(f"{name}: {line}")
                bad += 1
        print(f"{bad} difference(s)")
        return 1 if bad else 0
    args.out.write_text(json.dumps(document, indent=1, allow_nan=True) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
