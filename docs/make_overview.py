"""Draw `docs/overview.png`, the README's picture: one robot of each system in its world.

python docs/make_overview.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visavoid.evaluation.plots import CLASS_COLOURS, draw_map
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), dpi=100)
    # 1. optical flow: Pioneer with two cameras 30° out, in the office
    office = make_world("office", 0)
    with make_sim_robot(office, "pioneer", seed=0, start=2) as robot:
        for _ in range(5):
            robot.apply(Command(0.2, 0.0))
        obs = robot.observe()
        draw_map(
            axes[0, 0],
            office,
            pose=obs.truth.pose,
            scan=obs.laser_m,
            scan_angles=robot.config.laser.angles_rad,
            scan_origin_m=robot.config.laser.pos_m[:2],
            cameras=robot.config.cameras,
        )
        axes[0, 0].set_title("1. optical flow: Pioneer in `office`", fontsize=10)
        axes[1, 0].imshow(np.hstack([obs.images["left"], obs.images["right"]]))
        axes[1, 0].set_title("left and right cameras (±30°), 128x96", fontsize=10)
    # 2. single-image MRF: aerial robot among trees, with per-pixel labels
    trees = make_world("mixed", 0)
    with make_sim_robot(trees, "aerial", seed=0, start=0) as robot:
        obs = robot.observe()
        axes[0, 1].imshow(obs.images["front"])
        axes[0, 1].set_title("2. single image: aerial robot in `mixed`", fontsize=10)
        labels = obs.truth.labels["front"]
        colour = np.ones((*labels.shape, 3))
        for klass, hexcol in CLASS_COLOURS.items():
            colour[labels == klass] = matplotlib.colors.to_rgb(hexcol)
        axes[1, 1].imshow(colour)
        axes[1, 1].set_title("per-pixel obstacle classes from the simulator", fontsize=10)
    # 3. FumeBot CNN: one centred Raspberry Pi camera at a gate
    gate = make_world("gate", 0)
    with make_sim_robot(gate, "fumebot", seed=0, start=0) as robot:
        obs = robot.observe()
        axes[0, 2].imshow(obs.images["front"])
        axes[0, 2].set_title("3. FumeBot CNN: camera at the `gate`, 320x240", fontsize=10)
        draw_map(axes[1, 2], gate, pose=obs.truth.pose, cameras=robot.config.cameras)
        axes[1, 2].set_title("the gate course from above", fontsize=10)
    for ax in (axes[0, 1], axes[1, 1], axes[0, 2], axes[1, 0]):
        ax.axis("off")
    fig.tight_layout()
    out = Path(__file__).with_name("overview.png")
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
