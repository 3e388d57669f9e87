"""Control step of randomised worlds against the plain worlds of the same seeds.

One step = `apply` (the robot's control period of physics) and `observe` with its cameras:
the `pioneer` in `office` (two 128x96 cameras, 181-ray laser) and the FumeBot of
`visavoid collect-keys` (one 160x120 camera at 20 fps) in `cylinder-course:plain`. A
randomised world has the plain world's layout, so both drive the same path and do the same
physics; what differs is the looks (textures, 1-3 lights, shadows in some draws, decor) and
the camera model on every frame (lens remap, blur, colour, noise, JPEG). Each of
`--worlds` seeds runs as a plain and a randomised robot, the pair alternating round by
round on one core; the figure is the ratio of the mean step times over the seeds (target:
at most 1.3), with each seed's own ratio listed. Draws whose main light casts shadows
(`SHADOW_SHARE`: 5 % indoors) are timed apart (`--shadow-worlds` of them: other looks of
the same layouts), for the expected ratio over all draws. World build times (`make_world`
alone) are printed too.

    python bench/bench_randomize.py [--steps 100] [--rounds 5] [--worlds 8] [--shadow-worlds 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates

CASES = (  # (label, world, options, robot)
    ("pioneer in office", "office", {}, "pioneer"),
    ("fumebot in cylinder-course", "cylinder-course", {"variant": "plain"}, "fumebot-keys"),
)


def _robot(world, robot: str):
    from visavoid.robot.fumebot_keys import fumebot_config
    from visavoid.sim.sim_robot import make_sim_robot

    config = fumebot_config(20.0, (160, 120)) if robot == "fumebot-keys" else robot
    return make_sim_robot(world, config, seed=0, start=0)


def _stepper(robot):
    from visavoid.robot import Command

    k = [0]

    def step():
        k[0] += 1
        if k[0] % 200 == 0:  # back to the start before the circle drifts into a wall
            robot.reset(start=0)
        robot.apply(Command(0.2, 0.3 * np.sin(k[0] / 20)))
        robot.observe()

    return step


def build_times(name: str, options: dict, seeds) -> tuple[float, float]:
    """Median `make_world` time over `seeds`, plain and randomised, ms."""
    from visavoid.sim.worlds import make_world

    out = []
    for randomize in (False, True):
        times = []
        for seed in seeds:
            t0 = time.perf_counter()
            make_world(name, seed, randomize=randomize, **options)
            times.append((time.perf_counter() - t0) * 1e3)
        out.append(statistics.median(times))
    return out[0], out[1]


def _pair(name, options, robot_name, seed, args, randomize_seed=None):
    """(plain ms, randomised ms, the randomised world) of one world seed's step."""
    from visavoid.sim.worlds import make_world

    plain = make_world(name, seed, **options)
    world = make_world(name, seed, randomize=True, randomize_seed=randomize_seed, **options)
    robots = {"plain": _robot(plain, robot_name), "randomised": _robot(world, robot_name)}
    # the pair alternates round by round: a busy machine slows both alike
    r = rates(
        {k: _stepper(robot) for k, robot in robots.items()},
        n=args.steps,
        rounds=args.rounds,
        warmup=10,
    )
    for robot in robots.values():
        robot.close()
    return 1e3 / r["plain"], 1e3 / r["randomised"], world


def _line(what, plain_ms, rand_ms, world) -> str:
    lens, lit = world.camera_model, world.lighting
    return (
        f"  {what}: plain {plain_ms:5.2f} ms, randomised {rand_ms:5.2f} ms, "
        f"x{rand_ms / plain_ms:.3f}  (lens {lens.hfov_deg:5.1f} deg, alpha "
        f"{lens.lens_alpha:.2f}, sharpness {lens.sharpness:.2f}, JPEG {lens.jpeg_quality}; "
        f"{len(lit.lights)} light(s), shadows {'on' if lit.shadow_size_px else 'off'}; "
        f"{len(world.decor)} decor)"
    )


def _ratio(pairs) -> float:
    return statistics.mean(q for _, q, _ in pairs) / statistics.mean(p for p, _, _ in pairs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100, help="steps per world per round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--worlds", type=int, default=8, help="world seeds 0..N-1")
    parser.add_argument(
        "--shadow-worlds", type=int, default=2, help="draws with shadows timed on their own"
    )
    args = parser.parse_args()
    pin_one_core()

    from visavoid.sim.worlds import make_world
    from visavoid.sim.worlds.parts import SHADOW_SHARE

    seeds = range(args.worlds)
    for label, name, options, robot_name in CASES:
        print(f"{label}: {args.worlds} world seeds, {args.steps} steps x {args.rounds} rounds")
        pairs = []
        for seed in seeds:
            pairs.append(_pair(name, options, robot_name, seed, args))
            print(_line(f"seed {seed}", *pairs[-1]))
        plain_ms = statistics.mean(p for p, _, _ in pairs)
        rand_ms = statistics.mean(q for _, q, _ in pairs)
        print(
            f"  mean step: plain {plain_ms:.2f} ms, randomised {rand_ms:.2f} ms; ratio "
            f"randomised / plain: {rand_ms / plain_ms:.3f} (target <= 1.3)"
        )
        # draws with shadows are rare (SHADOW_SHARE): look for some (other looks of the
        # same layouts) and time them apart, for the mean over all draws
        shadowed, k = [], 0
        while len(shadowed) < args.shadow_worlds and k < 2000:
            seed, looks = k % args.worlds, 10_000 + k
            lit = make_world(name, seed, randomize=True, randomize_seed=looks, **options).lighting
            if lit.shadow_size_px:
                shadowed.append(_pair(name, options, robot_name, seed, args, looks))
                print(_line(f"seed {seed}, looks {looks}", *shadowed[-1]))
            k += 1
        if shadowed:
            share = SHADOW_SHARE["indoor"]
            plain_only = [p for p in pairs if not p[2].lighting.shadow_size_px]
            mean = (1 - share) * _ratio(plain_only) + share * _ratio(shadowed)
            print(
                f"  draws with shadows: x{_ratio(shadowed):.3f}; over all draws, with shadows "
                f"in {share:.0%} of them: x{mean:.3f} (target <= 1.3)"
            )
        plain_b, rand_b = build_times(name, options, seeds)
        print(f"  make_world median: plain {plain_b:.0f} ms, randomised {rand_b:.0f} ms")


if __name__ == "__main__":
    main()
