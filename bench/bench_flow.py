"""Optical-flow step of the two-camera rig against the bare OpenCV calls on the same frames.

Frames: the pioneer in `office` driving a slow weave at 0.2 m/s, both 128x96 cameras, 0.1 s
apart, rendered once. LK: the default pipeline step (grayscale, bottom-half crop, LK on
2x1536 grid points and back for the forward-backward check, the motion bound, derotation,
filter, subsampling, features) and the network against the four bare
`cv2.calcOpticalFlowPyrLK` calls (forward and back, same grid, window, levels and criteria)
on pre-cropped grayscale frames, target ratio at most 1.3; and the cost of the checks: the
default step against the step with them off (`fb_max_px=inf`, the default before them),
both with the network. DIS: the whole step (preset "fast", with its default
forward-backward check) plus a 1536-8-31 tanh network stand-in, in ms; target under 3 ms.
One core, `cv2.setNumThreads(1)`, medians over rounds, all in one process.

With `--accuracy`, the measurement behind `FlowConfig`'s forward-backward default instead:
the VFF expert drives (a wall-following strength of 0-0.3 on a random side, from a random
start) in `office` and `lab`, world seeds 50000 onwards (validation), and every pair of
consecutive frames (0.1 s) goes through the LK pipeline with the checks off, with 0.5, 1
and 2 px forward-backward thresholds, and through the DIS pipeline. The true flow at the
grid points comes from ray casts: each point's ray in the first frame hits the static world,
and the hit is projected into the second frame (points occluded there are left out). Per
configuration: the share of points kept, their end-point error, the tracks off by more than
1 and 5 px, and the unmatched points per pair against the paper's sample filter (150).

    python bench/bench_flow.py [--frames 20] [--rounds 5]
    python bench/bench_flow.py --accuracy [--seeds 10] [--steps 80]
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
    parser.add_argument("--accuracy", action="store_true", help="errors on rendered frames")
    parser.add_argument("--seeds", type=int, default=10, help="world seeds per world")
    parser.add_argument("--steps", type=int, default=80, help="control steps per episode")
    args = parser.parse_args()
    if args.accuracy:
        accuracy(args.seeds, args.steps)
    else:
        timing(args.frames, args.rounds)


def timing(n_frames: int, rounds: int) -> None:
    """The timing figures (module docstring)."""
    pin_one_core()

    import cv2

    from visavoid.flow.optical_flow import FlowConfig, FlowPipeline
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    cv2.setNumThreads(1)
    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    observations = []
    for k in range(n_frames):
        robot.apply(Command(0.2, 0.3 * math.sin(k / 5)))
        observations.append(robot.observe())
    robot.close()
    cameras = robot.config.cameras
    frames = [o.images for o in observations]
    yaw_rates = [float(o.gyro_rad_s[2]) for o in observations]
    pairs = len(frames) - 1

    lk, dis = FlowPipeline(cameras), FlowPipeline(cameras, FlowConfig(backend="dis"))
    unchecked = FlowPipeline(cameras, FlowConfig(fb_max_px=math.inf))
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
        win = (cfg.window_px, cfg.window_px)
        for a, b in itertools.pairwise(crops):
            for name, pts in grid.items():
                ends, _, _ = cv2.calcOpticalFlowPyrLK(
                    a[name], b[name], pts, None, winSize=win, maxLevel=cfg.max_level,
                    criteria=cfg.lk_criteria,
                )  # fmt: skip
                cv2.calcOpticalFlowPyrLK(
                    b[name], a[name], ends, None, winSize=win, maxLevel=cfg.max_level,
                    criteria=cfg.lk_criteria,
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
        "LK step, checks off + network": pipeline(unchecked, network=True),
        "bare DIS": bare_dis,
        "DIS step + network": pipeline(dis, network=True),
    }
    ms = {k: 1e3 / (r * pairs) for k, r in rates(candidates, n=1, rounds=rounds, warmup=2).items()}
    print(f"{pairs} frame pairs, both cameras, one core, medians of {rounds} rounds")
    step, off = ms["LK step + network"], ms["LK step, checks off + network"]
    print(f"bare LK calls (2 x 1536 points, forward and back)  {ms['bare LK']:7.2f} ms")
    print(f"LK step + 1536-8-31 network                        {step:7.2f} ms")
    print(f"  ratio to the bare calls {step / ms['bare LK']:.3f} (target <= 1.3)")
    print(f"LK step, checks off (fb_max_px=inf) + network      {off:7.2f} ms")
    print(f"  cost of the checks: default / checks off {step / off:.3f}")
    print(f"bare DIS fast calls (forward)                      {ms['bare DIS']:7.2f} ms")
    dis_ms = ms["DIS step + network"]
    print(f"DIS step + 1536-8-31 network                       {dis_ms:7.2f} ms (target < 3 ms)")


def true_grid_flow(sim, cam, pixels: np.ndarray, before, after) -> np.ndarray:
    """(n, 2) true image motion of `cam`'s grid `pixels` (n, 2) from pose `before` to
    `after` (camera position, rotation), NaN where the point is hidden in the second frame."""
    f, cx, cy = cam.focal_px, (cam.width_px - 1) / 2, (cam.height_px - 1) / 2
    # MuJoCo cameras look along -z with y up; pixel rows run down
    rays = np.stack([(pixels[:, 0] - cx) / f, (cy - pixels[:, 1]) / f, -np.ones(len(pixels))], 1)
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True) @ before[1].T
    dist, geom = sim.ray_scan(before[0], rays, 50.0)
    hits = before[0] + rays * dist[:, None]
    local = (hits - after[0]) @ after[1]  # in the second camera's frame
    reach = np.linalg.norm(hits - after[0], axis=1)
    dist2, _ = sim.ray_scan(after[0], (hits - after[0]) / reach[:, None], 50.0)
    visible = (geom >= 0) & (local[:, 2] < 0) & (dist2 > reach - 0.01)
    moved = np.stack([cx - f * local[:, 0] / local[:, 2], cy + f * local[:, 1] / local[:, 2]], 1)
    return np.where(visible[:, None], moved - pixels, np.nan)


def accuracy(n_seeds: int, n_steps: int) -> None:
    """The accuracy figures on rendered frames (module docstring)."""
    import mujoco

    from visavoid.flow.optical_flow import FlowConfig, FlowPipeline
    from visavoid.flow.vff import VFFNavigator
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    configs = {
        "LK, checks off": FlowConfig(fb_max_px=math.inf),
        "LK, fb 0.5 px": FlowConfig(fb_max_px=0.5),
        "LK, fb 1 px (default)": FlowConfig(),
        "LK, fb 2 px": FlowConfig(fb_max_px=2.0),
        "DIS (default)": FlowConfig(backend="dis"),
    }
    errors: dict[str, list] = {k: [] for k in configs}  # per pair: (3072,) errors
    matched: dict[str, list] = {k: [] for k in configs}  # per pair: (3072,) kept
    truths = []
    for world, seed in itertools.product(("office", "lab"), range(50000, 50000 + n_seeds)):
        rng = np.random.default_rng(seed)
        robot = make_sim_robot(make_world(world, seed), "pioneer", seed=seed)
        cameras, sim = robot.config.cameras, robot.sim
        strength = float(rng.choice([0.0, 0.1, 0.2, 0.3]))
        side = str(rng.choice(["left", "right"])) if strength else None
        vff = VFFNavigator.for_robot(robot.config, wall_follow_gain=strength, wall_side=side)
        pipes = {k: FlowPipeline(cameras, c) for k, c in configs.items()}
        ids = {c.name: mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_CAMERA, c.name)
               for c in cameras}  # fmt: skip
        poses = None
        for k in range(n_steps):
            obs = robot.observe()
            data, before = sim.data, poses
            poses = {
                name: (data.cam_xpos[i].copy(), data.cam_xmat[i].reshape(3, 3).copy())
                for name, i in ids.items()
            }
            fields = {name: pipe.step(obs.images, 0.0, 0.1) for name, pipe in pipes.items()}
            if before is not None and k > 4:  # the wheels spun up
                grid = {c.name: pipes["LK, checks off"].points_px(c.name) for c in cameras}
                truth = np.concatenate([
                    true_grid_flow(sim, c, grid[c.name].reshape(-1, 2).astype(np.float64),
                                   before[c.name], poses[c.name])
                    for c in cameras
                ])  # fmt: skip
                truths.append(truth)
                for name, field in fields.items():
                    raw = np.concatenate([field.raw[c.name].reshape(-1, 2) for c in cameras])
                    kept = np.concatenate([field.status[c.name].ravel() for c in cameras])
                    errors[name].append(np.linalg.norm(raw - truth, axis=1))
                    matched[name].append(kept)
            robot.apply(vff.act(obs) if k > 2 else Command(0.2, 0.0))
        robot.close()
    truth = np.stack(truths)
    valid = np.isfinite(truth).all(-1)
    speed = np.linalg.norm(truth[valid], axis=-1)
    print(f"{len(truth)} consecutive pairs x 3072 points, {valid.mean():.2%} with true flow; "
          f"true motion median {np.median(speed):.2f} px, max {speed.max():.1f} px")  # fmt: skip
    off, tracked = np.stack(errors["LK, checks off"]), np.stack(matched["LK, checks off"])
    good, bad = valid & tracked & (off <= 0.5), valid & tracked & (off > 1)
    for name in configs:
        e, kept = np.stack(errors[name]), np.stack(matched[name])
        ek = e[kept & valid]
        unmatched = (~kept).sum(1)
        print(f"{name:22s} EPE all {e[valid].mean():.3f} px; kept {kept[valid].mean():.2%}, "
              f"EPE {ek.mean():.3f} px (median {np.median(ek):.3f}, max {ek.max():.1f}), off "
              f"by >1 px {np.mean(ek > 1):.2%}, >5 px {np.mean(ek > 5):.3%}; unmatched/pair "
              f"median {np.median(unmatched):.0f}, >150 in {np.mean(unmatched > 150):.1%} of "
              "pairs")  # fmt: skip
        if name.startswith("LK") and name != "LK, checks off":
            print(f"{'':22s} drops {np.mean(~kept[bad]):.1%} of the status-1 tracks off by "
                  f">1 px, {np.mean(~kept[good]):.2%} of those within 0.5 px")  # fmt: skip


if __name__ == "__main__":
    main()
