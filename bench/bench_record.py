"""What recording adds to a `pioneer` control step (target: under 10 %).

Each round drives the same slow circle from the same start: a round of plain steps, then a
round of steps whose frames are also added to an episode being recorded (one new episode per
round, closed and renamed at its end, as `visavoid drive` does). Reported: the median extra
time per step, as a share of the median plain step.

    python bench/bench_record.py [--steps 256] [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    pin_one_core()

    from visavoid.data import DatasetMeta, Recorder
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    meta = DatasetMeta.from_observation(
        robot.observe(),
        robot="pioneer",
        action_names=["v_m_s", "w_rad_s"],
        laser_angles_rad=robot.config.laser.angles_rad.tolist(),
    )
    cmd = Command(0.2, 0.5)
    plain, recorded = [], []
    with tempfile.TemporaryDirectory() as tmp, Recorder(tmp, meta) as rec:
        for _ in range(args.rounds):
            robot.reset(start=0)
            t0 = time.perf_counter()
            for _ in range(args.steps):
                robot.apply(cmd)
                robot.observe()
            plain.append((time.perf_counter() - t0) / args.steps)

            robot.reset(start=0)
            t0 = time.perf_counter()
            with rec.episode() as ep:
                for _ in range(args.steps):
                    executed = robot.apply(cmd)
                    ep.add(robot.observe(), executed=executed, expert=cmd)
            recorded.append((time.perf_counter() - t0) / args.steps)
    step, with_rec = statistics.median(plain), statistics.median(recorded)
    print(f"step           {1 / step:7.1f} steps/s")
    print(f"step + record  {1 / with_rec:7.1f} steps/s")
    print(f"recording adds {100 * (with_rec / step - 1):.1f} % to the step time (target < 10 %)")
    robot.close()


if __name__ == "__main__":
    main()
