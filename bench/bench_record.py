"""What recording adds to a `pioneer` control step (target: under 10 %).

Alternates rounds of plain steps and steps that also `add` the frame to an episode being
recorded, in one process.

    python bench/bench_record.py [--steps 200] [--rounds 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    pin_one_core()

    from visavoid.data import DatasetMeta, Recorder
    from visavoid.robot import Command
    from visavoid.robot.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    first = robot.observe()
    meta = DatasetMeta.from_observation(
        first,
        robot="pioneer",
        action_names=["v", "w"],
        laser_angles_rad=robot.config.laser.angles_rad.tolist(),
    )
    k = [0]

    def step():
        k[0] += 1
        cmd = Command(0.2, 0.3 * np.sin(k[0] / 20))
        executed = robot.apply(cmd)
        return robot.observe(), executed, cmd

    with tempfile.TemporaryDirectory() as tmp, Recorder(tmp, meta) as rec:
        ep = rec.episode()

        def recorded_step():
            obs, executed, cmd = step()
            ep.add(obs, executed=executed, expert=cmd)

        r = rates({"step": step, "step + record": recorded_step}, n=args.steps, rounds=args.rounds)
        ep.close()
    for name, rate in r.items():
        print(f"{name:<14} {rate:7.1f} steps/s")
    extra = r["step"] / r["step + record"] - 1
    print(f"recording adds {100 * extra:.1f} % to the step time (target < 10 %)")
    robot.close()


if __name__ == "__main__":
    main()
