"""Optical-flow step of the two-camera rig against the bare OpenCV calls on the same frames.

Frames: the pioneer in `office` driving a slow weave at 0.2 m/s, both 128x96 cameras, 0.1 s
apart, rendered once. LK: the pipeline step (grayscale, bottom-half crop, LK on 2x1536 grid
points, derotation, filter, subsampling, features) and the network against the two bare
`cv2.calcOpticalFlowPyrLK` calls (same grid, window, levels and criteria) on pre-cropped
grayscale frames; target ratio at most 1.3. DIS: the whole step (preset "fast", with its
default forward-backward check) plus a 1536-8-31 tanh network stand-in, in ms; target under
3 ms. One core, `cv2.setNumThreads(1)`, medians over rounds.

    python bench/bench_flow.py [--frames 20] [--rounds 5]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    pin_one_core()

    import cv2

    from visavoid.flow.optical_flow import FlowConfig, FlowPipeline
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    cv2.setNumThreads(1)
    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    observations = []
    for k in range(args.frames):
        robot.apply(Command(0.2, 0.3 * math.sin(k / 5)))
        observations.append(robot.observe())
    robot.close()
    cameras = robot.config.cameras
    frames = [o.images for o in observations]
    yaw_rates = [float(o.gyro_rad_s[2]) for o in observations]
    pairs = len(frames) - 1

    lk, dis = FlowPipeline(cameras), FlowPipeline(cameras, FlowConfig(backend="dis"))
    cfg, top = lk.config, cameras[0].height_px // 2
    crops = [
        {c.name: np.ascontiguousarray(cv2.cvtColor(f[c.name], cv2.COLOR_RGB2GRAY)[top:])
         for c in cameras}
        for f in frames
    ]  # fmt: skip
    grid = {
        c.name: (lk.points_px(c.name) - np.float32([0, top])).reshape(-1, 1, 2) for c in cameras
    }
    rng = np.random.default_rng(0)
    w1 = rng.normal(0, 1 / math.sqrt(1536), (1536, 8)).astype(np.float32)
    w2 = rng.normal(0, 1 / math.sqrt(8), (8, 31)).astype(np.float32)

    def bare_lk():
        for a, b in itertools.pairwise(crops):
            for name, pts in grid.items():
                cv2.calcOpticalFlowPyrLK(
                    a[name], b[name], pts, None, winSize=(cfg.window_px, cfg.window_px),
                    maxLevel=cfg.max_level, criteria=cfg.lk_criteria,
                )  # fmt: skip

    def bare_dis():
        flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_FAST)
        for a, b in itertools.pairwise(crops):
            for name in grid:
                flow.calc(a[name], b[name], None)

    def pipeline(pipe, network=False):
        def run():
            pipe.reset()
            for images, yaw_rate in zip(frames, yaw_rates, strict=True):
                field = pipe.step(images, yaw_rate, 0.1)
                if network and field is not None:
                    np.tanh(np.tanh(field.features() @ w1) @ w2)

        return run

    candidates = {
        "bare LK": bare_lk,
        "LK step + network": pipeline(lk, network=True),
        "bare DIS": bare_dis,
        "DIS step + network": pipeline(dis, network=True),
    }
    ms = {
        k: 1e3 / (r * pairs)
        for k, r in rates(candidates, n=1, rounds=args.rounds, warmup=2).items()
    }
    print(f"{pairs} frame pairs, both cameras, one core, medians of {args.rounds} rounds")
    print(f"bare LK calls (2 x 1536 points)  {ms['bare LK']:7.2f} ms")
    print(f"LK step + 1536-8-31 network      {ms['LK step + network']:7.2f} ms")
    print(f"  ratio {ms['LK step + network'] / ms['bare LK']:.3f} (target <= 1.3)")
    print(f"bare DIS fast calls (forward)    {ms['bare DIS']:7.2f} ms")
    print(f"DIS step + 1536-8-31 network     {ms['DIS step + network']:7.2f} ms (target < 3 ms)")


if __name__ == "__main__":
    main()
