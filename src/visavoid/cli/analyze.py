"""Analyse a trained model's weights. `nnoa`: the optical-flow paper's Section 7 — Hinton
diagrams of every hidden neuron's magnitude, direction and output weights, the four-level
direction-weight contour image, and the neuron classes of its Table 1.

Example:
    visavoid analyze nnoa --model models/nnoa --out analysis/nnoa
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt


@dataclass
class Config:
    model_kind: str = opt("nnoa", "what to analyse", positional=True, choices=["nnoa"])
    model: Path = opt(Path("visavoid-models/nnoa"), "model path written by `visavoid train`")
    out: Path = opt(Path("visavoid-analysis"), "folder for the figures and neurons.json")


def run(cfg: Config) -> dict:
    """Write the figures; print and return the Table 1 counts."""
    from visavoid.evaluation.nnoa_weights import save_analysis
    from visavoid.models.nnoa import NNOA

    result = save_analysis(NNOA.load(cfg.model), cfg.out)
    print("neuron contribution   no. of neurons (paper: 2, 2, 3, 1)")
    for name, count in result["table1"].items():
        print(f"{name:<21} {count}")
    print(
        f"direction / magnitude weight size: {result['direction_to_magnitude_weight_ratio']}"
        f" (paper: about 0.5) -> {cfg.out}"
    )
    return result
