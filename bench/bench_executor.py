"""The executor's backends on the same work: flow-sample collection and ground trials.

Each round runs every candidate once on the same items (the candidates alternating, so
drift in the machine's speed hits them alike) and the figures are medians over the rounds:

- `ray 2 / ray 1`: a local Ray of 2 CPUs running 2 tasks at once against 1 at a time
  (target: at least 1.8x on a machine with 2 free cores);
- `ray 2 / pool 2`: Ray's overhead against this machine's process pool at the same worker
  count (target: Ray at most 10 % slower, a ratio of at least 0.91).

Ray's workers stay up between rounds (a first warm-up round starts them), as they do over
a command's run; the pool starts its processes in every call (fork), as a command does, from
a helper process forked before Ray starts (a process running Ray spawns its pools instead:
`executor.start_method`). Starting the local Ray itself (once a command) is timed apart.
The per-episode and per-trial costs printed at the end are what `docs/cluster.md` uses to
estimate a cluster's time.

Many short items: a 10 s ground trial is about 1.5 s of work and a flow episode 3.4 s, so
with few of them the last item of a round leaves a core idle for a large share of it.

    python bench/bench_executor.py [--episodes 12] [--trials 24] [--seconds 10] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time


def _flow_work(episodes: int, seconds: float):
    from visavoid.flow.samples import collect, plan_episodes

    specs = plan_episodes(episodes, seconds=seconds, world_seed=50_000)

    def run(workers: int):
        # one episode a task, as on a cluster (the default pairs two of one world)
        return [s for _, s in collect(specs, workers=workers, episodes_per_task=1)]

    return run


def _trial_work(trials: int, seconds: float):
    from visavoid.evaluation.trials import TrialSpec, random_starts, run_trials

    starts = random_starts("office", trials, seed=7, world_seed=50_001)
    specs = [
        TrialSpec(policy="vff", world="office", world_seed=50_001, start=s, duration_s=seconds,
                  seed=k)
        for k, s in enumerate(starts)
    ]  # fmt: skip

    def run(workers: int):
        return run_trials(specs, workers=workers, progress=False)

    return run


def _pool_server(conn, works) -> None:
    """A process without Ray: runs a work on the local pool on request, answers the time."""
    while True:
        name = conn.recv()
        if name is None:
            return
        t0 = time.perf_counter()
        works[name][0](2)
        conn.send(time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=12, help="flow episodes per round")
    parser.add_argument("--trials", type=int, default=24, help="ground trials per round")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated s per item")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args()

    from visavoid.runtime.executor import RayExecutor, using

    works = {
        "flow collection": (_flow_work(args.episodes, args.seconds), args.episodes),
        "ground trials": (_trial_work(args.trials, args.seconds), args.trials),
    }
    import multiprocessing

    here, there = multiprocessing.get_context("fork").Pipe()
    server = multiprocessing.get_context("fork").Process(target=_pool_server, args=(there, works))
    server.start()
    ray = RayExecutor("auto", local_cpus=2)
    times: dict[str, dict[str, list[float]]] = {w: {} for w in works}
    t0 = time.perf_counter()
    with ray:
        with using(ray):
            from visavoid.runtime.pool import imap

            list(imap(abs, [-1, -2], workers=2))
        start_s = time.perf_counter() - t0
        print(f"local Ray started, first tasks back: {start_s:.1f} s", flush=True)
        for r in range(args.rounds + 1):  # round 0 warms Ray's workers up
            for name, (run, _) in works.items():
                for label, backend, workers in (
                    ("pool 2", "pool", 2),
                    ("ray 1", ray, 1),
                    ("ray 2", ray, 2),
                ):
                    if backend == "pool":
                        here.send(name)
                        dt = here.recv()
                    else:
                        with using(backend):
                            t1 = time.perf_counter()
                            run(workers)
                            dt = time.perf_counter() - t1
                    if r:
                        times[name].setdefault(label, []).append(dt)
                    print(f"round {r} {name:<16} {label}: {dt:6.2f} s", flush=True)
    here.send(None)
    server.join()
    out = {"ray_start_s": round(start_s, 2)}
    print()
    print(f"{'work':<16} {'ray 2 / ray 1':>14} {'ray 2 / pool 2':>15} {'per item, 1 worker':>19}")
    for name, (_, n) in works.items():
        med = {k: statistics.median(v) for k, v in times[name].items()}
        scaling = med["ray 1"] / med["ray 2"]
        overhead = med["pool 2"] / med["ray 2"]
        per_item = med["ray 1"] / n
        out[name] = {
            "ray2_over_ray1": round(scaling, 3),
            "ray2_over_pool2": round(overhead, 3),
            "seconds_per_item_one_worker": round(per_item, 3),
            "simulated_s_per_item": args.seconds,
            "medians_s": {k: round(v, 3) for k, v in med.items()},
        }
        print(f"{name:<16} {scaling:>13.2f}x {overhead:>14.2f}x {per_item:>17.2f} s")
    print("targets: ray 2 / ray 1 >= 1.8x; ray 2 / pool 2 >= 0.91x (Ray at most 10 % slower)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
