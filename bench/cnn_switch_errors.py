"""Where a trained CNN pilot's offline errors lie: by distance to the operator's key switches.

For each model (trained with `--split episodes`), runs it on its held-out episodes and
prints the test accuracy, the accuracy of pressing the previous key again, and the accuracy
at 0, 1, 2, 3, 5 and 10+ frames from the nearest key switch of the operator's (0 = the
first frame of a new key), plus the share of errors within two frames of a switch. A model
that only repeats the key before is wrong exactly at distance 0.

    python bench/cnn_switch_errors.py MODEL [MODEL ...]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", nargs="+", help="trained cnn models (`visavoid train cnn`)")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    import torch

    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.metrics import switch_scores
    from visavoid.fumebot.samples import frames_from_switch, load_key_samples

    torch.set_num_threads(1)
    distances = (0, 1, 2, 3, 5)
    print(
        "| model | test frames | accuracy | repeat previous key | "
        + " | ".join(f"{d} from a switch" for d in distances)
        + " | 10+ | errors within 2 of a switch |"
    )
    print("|---|---|---|---|" + "---|" * (len(distances) + 2))
    for path in args.models:
        pilot = CNNPilot.load(path)
        if pilot.meta_.get("split") != "episodes":
            raise SystemExit(f"{path}: trained with --split frames; this needs held-out episodes.")
        test = load_key_samples(pilot.meta_["dataset"], pilot.meta_["test_episodes"])
        predicted = pilot.scores(test).argmax(1)
        d = frames_from_switch(test)
        right = predicted == test.key
        repeat = CNNPilot.previous_keys(test, np.arange(len(test))) == test.key
        cells = [f"{right[d == k].mean():.1%}" for k in distances]
        near = switch_scores(d, test.key, predicted)
        print(
            f"| {path} | {len(test)} | {right.mean():.2%} | {repeat.mean():.2%} | "
            + " | ".join(cells)
            + f" | {right[d >= 10].mean():.1%} | {near['errors_near_switches']:.1%} |"
        )


if __name__ == "__main__":
    main()
