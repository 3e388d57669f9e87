"""How finely must a pilot read the operator's heading error to call its key switches, and
how finely does a CNN read it?

The course operator (lag 0, no slips) turns when the heading error to its aim point passes
`deadband_deg` and stops turning under `release_deg`, so its key is a function of that
error and the key before. On a dataset recorded by it (`visavoid collect-keys --lag-frames
0 --slip-rate 0`), this script

1. replays `CourseOperator.key_for_pose` on the recorded poses of each episode (it must
   give the recorded keys: the script stops if not), keeping the heading error per frame;
2. scores the operator's own rule on the error plus Gaussian noise of standard deviation
   sigma, given the true previous key: the accuracy a pilot would reach if it read the error
   that finely and knew the key before (the previous key's accuracy for comparison);
3. trains a CNN pilot (the `visavoid train cnn` episode split: 20 % of the episodes held out,
   seed 0) whose second head learns the heading error besides the key, and reports how far
   its reading lies from the true error on held-out and on training drives (root mean
   square over frames with |error| < 25 degrees, where the switches are), and what the rule
   makes of its reading.

The second head is the side clearance head with targets [f(e), f(-e)],
f(e) = (clip(0.5 + e / 60, 0, 1), sigmoid((e - 12) / 2), sigmoid((e - 6) / 2),
sigmoid(e / 2)), so that mirroring a sample (which swaps the halves) negates the error;
the reading is e = 30 (out[0] - out[4]).

    python bench/key_aim_readout.py DATA [--arch small|fumebot] [--epochs 8] [--threads 1]
        [--aim-weight 10] [--mirror] [--no-train]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

SIGMAS_DEG = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)


def heading_errors(data: Path) -> dict[int, np.ndarray]:
    """{episode index: (n,) heading error in degrees} replayed from the recorded poses."""
    import h5py

    from visavoid.data import Dataset
    from visavoid.fumebot.driving import fumebot_config
    from visavoid.fumebot.operator import KEYS, CourseOperator
    from visavoid.sim.worlds import make_world

    ds = Dataset(data)
    out = {}
    for ep in ds.episodes:
        with h5py.File(ep.path, "r") as f:
            pose, key, attrs = f["pose"][:], f["extra/key"][:], dict(f.attrs)
        if (
            attrs.get("driver") != "course-operator"
            or attrs.get("lag_frames", 0)
            or attrs.get("slip_rate", 0)
        ):
            raise SystemExit(
                f"{ep.path}: not the course operator with lag 0 and no slips; record with "
                f"`visavoid collect-keys --lag-frames 0 --slip-rate 0`."
            )
        world = make_world(
            str(attrs["world"]), int(attrs["world_seed"]), variant=str(attrs["variant"])
        )
        op = CourseOperator(world, fumebot_config(), smooth_aim=bool(attrs.get("smooth_aim")))
        op.reset(seed=0)
        replay, err = [], []
        for x, y, yaw in pose:
            replay.append(KEYS.index(op.key_for_pose(float(x), float(y), float(yaw))))
            err.append(op.info["heading_error_deg"])
        if not np.array_equal(replay, key):
            raise SystemExit(f"{ep.path}: the replayed keys differ from the recorded ones.")
        out[ep.index] = np.asarray(err, np.float32)
    return out


def rule_keys(err: np.ndarray, prev: np.ndarray, band=12.0, release=6.0) -> np.ndarray:
    """The operator's key (index into KEYS) for each heading error `err` (degrees) after key
    `prev`: hysteresis as in `CourseOperator.key_for_pose`.

    >>> rule_keys(np.array([13.0, 7.0, 5.0, -13.0, 11.0]), np.array([1, 0, 0, 1, 1])).tolist()
    [0, 0, 1, 2, 1]
    """
    turning = np.select([prev == 0, prev == 2], [1, -1], 0)
    turning = np.where((turning != 0) & (err * turning < release), 0, turning)
    start = (turning == 0) & (np.abs(err) > band)
    turning = np.where(start, np.sign(err), turning).astype(int)
    return np.select([turning == 1, turning == -1], [0, 2], 1)


def oracle_table(errs: dict[int, np.ndarray], keys: dict[int, np.ndarray], seed=0) -> dict:
    """Accuracy of the rule on error + N(0, sigma) with the true previous key, per sigma,
    over every frame but each episode's first."""
    rng = np.random.default_rng(seed)
    err = np.concatenate([e[1:] for e in errs.values()])
    key = np.concatenate([keys[i][1:] for i in errs])
    prev = np.concatenate([keys[i][:-1] for i in errs])
    table = {}
    for s in SIGMAS_DEG:
        noisy = err + rng.normal(0, s, err.shape)
        table[f"{s:g}"] = round(float(np.mean(rule_keys(noisy, prev) == key)), 4)
    if table["0"] != 1.0:  # the rule here must be the operator's own
        raise SystemExit("rule_keys does not reproduce the operator's keys from its errors.")
    return {"rule_on_noisy_error": table, "previous_key": round(float(np.mean(prev == key)), 4)}


def aim_targets(err: np.ndarray) -> np.ndarray:
    """(n, 8) side-head targets for heading errors `err` (degrees): [f(e), f(-e)]."""

    def f(e):
        sig = 1 / (1 + np.exp(-np.stack([(e - 12) / 2, (e - 6) / 2, e / 2], 1)))
        return np.concatenate([np.clip(0.5 + e / 60, 0, 1)[:, None], sig], 1)

    return np.concatenate([f(err), f(-err)], 1).astype(np.float32)


def readout(model, samples, err: np.ndarray) -> dict:
    """How far the model's heading reading lies from `err`, and the rule's accuracy on it."""
    side = model.side(samples)
    hat = 30 * (side[:, 0] - side[:, 4])
    near = np.abs(err) < 25
    first = np.r_[True, np.diff(samples.episode) != 0]
    prev = np.r_[samples.key[:1], samples.key[:-1]]
    rule = np.where(first, samples.key, rule_keys(hat, prev))
    return {
        "rmse_deg_abs_error_under_25": round(float(np.sqrt(np.mean((hat - err)[near] ** 2))), 2),
        "median_abs_deg": round(float(np.median(np.abs(hat - err))), 2),
        "error_std_deg_under_25": round(float(err[near].std()), 2),
        "rule_on_reading_with_true_previous_key": round(float(np.mean(rule == samples.key)), 4),
        "key_accuracy": round(float(model.accuracy(samples)), 4),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, help="a key-driving dataset folder")
    ap.add_argument("--arch", choices=("small", "fumebot"), default="small")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--aim-weight", type=float, default=10.0)
    ap.add_argument("--mirror", action="store_true")
    ap.add_argument("--no-train", action="store_true", help="steps 1 and 2 only")
    ap.add_argument("--out", type=Path, default=None, help="save the trained model here")
    args = ap.parse_args(argv)
    if args.epochs < 1 or args.threads < 1 or not args.aim_weight > 0:
        raise SystemExit("--epochs and --threads must be at least 1, --aim-weight above 0.")

    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import episode_split, load_key_samples

    errs = heading_errors(args.data)
    samples = load_key_samples(args.data, sorted(errs))
    keys = {e: samples.key[samples.episode == e] for e in errs}
    report: dict = {"data": str(args.data), "frames": len(samples), **oracle_table(errs, keys)}
    print(json.dumps(report, indent=1), flush=True)
    if args.no_train:
        return report
    train_eps, test_eps = episode_split(sorted(errs), 0.2, seed=0)
    parts = {}
    for name, eps in (("train", train_eps), ("test", test_eps)):
        s = load_key_samples(args.data, eps)
        err = np.concatenate([errs[e] for e in eps])
        s.side = aim_targets(err)
        parts[name] = (s, err)
    model = CNNPilot(
        args.arch,
        "stack",
        epochs=args.epochs,
        balance="none",
        stack_offsets=(0, 1, 3),
        side_weight=args.aim_weight,
        mirror=args.mirror,
        threads=args.threads,
    )
    model.fit(parts["train"][0], parts["test"][0], progress=True)
    if args.out is not None:
        model.save(args.out)
    report.update(
        arch=args.arch,
        epochs=args.epochs,
        aim_weight=args.aim_weight,
        mirror=args.mirror,
        test_episodes=len(test_eps),
        held_out=readout(model, *parts["test"]),
        # a fifth of the training episodes: enough frames to tell fitting from reading
        training=readout(model, *_first_episodes(parts["train"], math.ceil(len(train_eps) / 5))),
    )
    print(json.dumps(report, indent=1))
    return report


def _first_episodes(part, n):
    samples, err = part
    keep = np.isin(samples.episode, np.unique(samples.episode)[:n])
    return samples.subset(keep), err[keep]


if __name__ == "__main__":
    main()
