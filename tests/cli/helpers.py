"""Constants and checks shared by the end-to-end command-line tests (fixtures: conftest)."""

from __future__ import annotations

#: the demo's options in the tests: every stage, each as small as it still works
TINY = {
    "steps": 120,
    "train_samples": 250,
    "test_samples": 80,
    "collect_seconds": 20.0,
    "max_epochs": 30,
    "trials": 1,
    "trial_seconds": 3.0,
    "video_seconds": 3.0,
    "mrf_images": 16,
    "aerial_trials": 1,
    "cnn_episodes": 3,
    "cnn_epochs": 1,
    "cnn_seconds": 4.0,
    "cnn_trials": 1,
    "cnn_rounds": 1,
    "progress": False,
}

#: frames of one of the demo's key-driving episodes (20 frames a second)
CNN_EPISODE_FRAMES = round(20 * TINY["cnn_seconds"])

#: `visavoid train mrf` as the aerial tests train it
MRF_ARGS = ["train", "mrf", "--images", "16", "--bands", "1", "--classes", "pole,fence",
            "--max-samples", "1500"]  # fmt: skip


def nnoa_within_5(model, data) -> tuple[float, int]:
    """(share of the test set's driving samples within ±5 °/s, epochs trained) of the NNOA
    model saved at `model`, on the flow samples of `data/test`, recomputed from the files."""
    from visavoid.flow.nnoa import NNOA, within_tolerance
    from visavoid.flow.samples import load_flow_samples

    net = NNOA.load(model)
    test = load_flow_samples(data / "test", recovery=net.recovery)
    heading, _ = net.predict_action(test.X)
    drive = test.recovery == 0
    return within_tolerance(test.y[drive], heading[drive]), len(net.history_)


def key_test_samples(model, data, **heads):
    """(the CNN saved at `model`, the samples of the episodes it held out of `data`)."""
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import load_key_samples

    net = CNNPilot.load(model)
    return net, load_key_samples(data, net.meta_["test_episodes"], **heads)


def recall_of(row: dict) -> float:
    """tp / (tp + fn) of a precision-recall table entry."""
    return row["tp"] / (row["tp"] + row["fn"])
