"""A recipe stage's epoch models, single or with their weights averaged, on fresh validation
course trials: how the epoch a train-pilot run kept drives on seeds that did not choose it.

Each CHOICE is an epoch (`3`) or a range whose weights are averaged (`1-6`: the mean of
epochs 1 to 6 of the stage, a network of the same shape: the small and the paper's CNN have
no batch norm). Every choice drives every course test on `--trials` validation world seeds
from 54,000 + `--skip` (train-pilot's validation uses 54,000 + 0 .. --val-trials - 1), and
prints the trials completed, the collisions (out of view) and the key switches a second.

    python bench/pilot_epochs.py RUN STAGE CHOICE [CHOICE ...] [--skip 2] [--trials 4]
    python bench/pilot_epochs.py /tmp/s26/pt r6 3 1-6 1-3 --out /tmp/epochs
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a train-pilot --choose-epoch trials folder")
    parser.add_argument("stage", help="its stage, e.g. r2")
    parser.add_argument("choices", nargs="+", help="epochs (3) or ranges to average (1-6)")
    parser.add_argument("--skip", type=int, default=2, help="validation seeds to skip")
    parser.add_argument("--trials", type=int, default=4, help="validation seeds per test")
    parser.add_argument("--out", type=Path, default=Path("pilot-epochs"), help="folder to write")
    args = parser.parse_args()

    import numpy as np

    from visavoid.cli import train_pilot
    from visavoid.fumebot.cnn_train import epoch_model_path
    from visavoid.tasks.course import course_tests

    args.out.mkdir(parents=True, exist_ok=True)
    cfg = train_pilot.Config(out=args.out, val_trials=args.trials, progress=False)
    done = {}
    for choice in args.choices:
        first, _, last = choice.partition("-")
        try:
            epochs = range(int(first), int(last or first) + 1)
        except ValueError:
            sys.exit(f"{choice!r} is not an epoch or a range like 1-6")
        models = [epoch_model_path(args.run / "models" / args.stage, e) for e in epochs]
        missing = [str(m) for m in models if not Path(f"{m}.npz").is_file()]
        if missing:
            sys.exit(f"no such epoch model: {missing[0]} (a --choose-epoch trials run?)")
        path = args.out / f"{args.run.name}-{args.stage}-{choice}"
        weights = [np.load(f"{m}.npz") for m in models]
        np.savez(f"{path}.npz", **{k: np.mean([w[k] for w in weights], axis=0).astype(
            weights[0][k].dtype) for k in weights[0].files})  # fmt: skip
        shutil.copyfile(f"{models[0]}.json", f"{path}.json")
        train_pilot._configure(path)
        # on seeds after the run's own validation: ones its choices never read
        s = train_pilot._validate(cfg, course_tests("all"), str(path), choice, skip=args.skip)
        done[choice] = s
        print(f"{choice}: {s['completed']}/{s['trials']} completed, {s['collided']} collisions "
              f"({s['unseen_collisions']} out of view), {s['switch_rate_hz']:.2f} switches/s",
              flush=True)  # fmt: skip
    (args.out / "results.json").write_text(json.dumps(done, indent=1) + "\n")


if __name__ == "__main__":
    main()
