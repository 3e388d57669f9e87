"""What the thermal camera and the UI's composed views cost, against the optical camera.

In one process on one core, FumeBot at the gate course:

- render: the 160x120 thermal frame (segmentation render, temperature look-up, blur,
  noise) against the 320x240 optical frame it rides beside;
- encode: the thermal frame as grey PNG with its scale (`to_grey`) against the optical
  frame as JPEG, what the agent sends each;
- compose: the UI's blended view (decode, colourize, blend, encode) and the obstacle-map
  overlay against decoding and re-encoding the optical JPEG alone (with nothing to draw,
  the UI passes the JPEG through as it came, at no cost).

Prints frames per second and ratios to the baseline of each pair.

    python bench/bench_thermal.py [--n 100]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("MUJOCO_GL", "egl")

from _timing import pin_one_core, rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=100, help="calls per round")
    args = parser.parse_args()
    pin_one_core()
    import cv2

    from visavoid.robot.link import encode_frame
    from visavoid.robot.specs import FumeBotConfig
    from visavoid.robot.thermal import blend, colourize, to_grey
    from visavoid.sim.sim_robot import SimRobot
    from visavoid.sim.worlds import make_world
    from visavoid.ui.overlays import obstacle_overlay

    robot = SimRobot(make_world("gate", seed=0), FumeBotConfig(), seed=0, start=0)
    optical = robot.sim.render("front", 240, 320)[0]
    thermal = robot.thermal_image()
    jpeg = encode_frame(optical, camera="front", frame=0, capture_t=0.0, seq=0)[1]
    grey, _ = to_grey(thermal)
    cells = np.zeros((30, 40), bool)
    cells[:, :20] = True

    def compose(draw):
        image = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR),
                             cv2.COLOR_BGR2RGB)  # fmt: skip
        cv2.imencode(".jpg", cv2.cvtColor(draw(image), cv2.COLOR_RGB2BGR))

    pairs = {
        "render": {
            "optical 320x240": lambda: robot.sim.render("front", 240, 320),
            "thermal 160x120": robot.thermal_image,
        },
        "encode": {
            "optical JPEG": lambda: encode_frame(
                optical, camera="front", frame=0, capture_t=0, seq=0
            ),
            "thermal grey PNG": lambda: encode_frame(
                *[to_grey(thermal)[0]],
                camera="thermal",
                frame=0,
                capture_t=0,
                seq=0,
                encoding="png",
                scale_c=(20.0, 24.0),
            ),
        },
        "compose": {
            "re-encode only": lambda: compose(lambda im: im),
            "blend": lambda: compose(lambda im: blend(im, colourize(grey))),
            "obstacle overlay": lambda: compose(lambda im: obstacle_overlay(im, cells)),
        },
    }
    for group, candidates in pairs.items():
        got = rates(candidates, n=args.n)
        base = next(iter(got.values()))
        for name, rate in got.items():
            print(f"{group:<8} {name:<18} {rate:9.1f} /s   {1e3 / rate:7.3f} ms   "
                  f"x{base / rate:6.2f} the time of {next(iter(got))}")  # fmt: skip
    robot.close()


if __name__ == "__main__":
    main()
