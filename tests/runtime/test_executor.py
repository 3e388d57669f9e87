"""The executor: the local pool and Ray give the same results for the same seeds (dataset
files byte for byte, trials step for step), a worker killed mid-run costs its item and
not the run, the work's own errors come back as themselves, and a missing Ray is a clear
error."""

from __future__ import annotations

import glob
import hashlib
import json
import math
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from visavoid.errors import ConfigError
from visavoid.runtime.executor import LocalPool, RayExecutor, active, executor_for, using
from visavoid.runtime.pool import imap, run_all


def _kill_soon(find_pids, after_s: float = 0.3) -> list[int]:
    """Kill the first process `find_pids` returns, `after_s` after it appears (a thread)."""
    killed: list[int] = []

    def kill():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            pids = find_pids()
            if pids:
                time.sleep(after_s)
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            time.sleep(0.02)

    threading.Thread(target=kill, daemon=True).start()
    return killed


def _ray_task_pids() -> list[int]:
    """Ray workers busy with one of the executor's tasks (Ray names them by the task)."""
    out = []
    for d in glob.glob("/proc/[0-9]*"):
        try:
            if Path(d, "cmdline").read_bytes().startswith(b"ray::_run_item"):
                out.append(int(d.rsplit("/", 1)[1]))
        except OSError:
            continue
    return out


def _digests(root: Path) -> dict[str, str]:
    """Every file's SHA-256 under `root`; meta.json without its creation time."""
    out = {}
    for p in sorted(root.rglob("*")):
        if not p.is_file() or p.name == "collect.json":
            continue
        data = p.read_bytes()
        if p.name == "meta.json":
            meta = json.loads(data)
            meta.pop("created_utc", None)
            data = json.dumps(meta, sort_keys=True).encode()
        out[p.relative_to(root).as_posix()] = hashlib.sha256(data).hexdigest()
    return out


# ---------------------------------------------------------------------------- the local pool
def _same_episodes(expected, got) -> None:
    assert len(got) == len(expected)
    for (s1, a), (s2, b) in zip(expected, got, strict=True):
        assert s1 == s2
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_a_killed_pool_worker_costs_its_episode_not_the_run():
    from visavoid.flow.samples import collect, plan_episodes

    specs = plan_episodes(4, seconds=4.0)
    expected = list(collect(specs, workers=1))
    killed = _kill_soon(lambda: [p.pid for p in multiprocessing.active_children()])
    with pytest.warns(RuntimeWarning, match="worker process died"):
        got = list(collect(specs, workers=2))
    assert killed, "no pool worker was found to kill"
    _same_episodes(expected, got)


def test_the_pools_own_errors_are_not_retried():
    with pytest.raises(ValueError, match="math domain error"):
        list(LocalPool(retries=3).imap(math.sqrt, [1.0, -1.0, 4.0], workers=2))


def test_using_nests_and_restores_the_default():
    outer, inner = LocalPool(), LocalPool(retries=0)
    with using(outer):
        with using(inner):
            assert active() is inner
        assert active() is outer
    assert active() is None
    assert isinstance(executor_for(None), LocalPool)
    assert isinstance(executor_for("auto", 3), RayExecutor)
    assert executor_for("auto", 3).local_cpus == 3


def test_a_blank_ray_address_is_refused():
    with pytest.raises(ConfigError, match="--ray takes `auto`"):
        RayExecutor("  ")


def test_a_missing_ray_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)
    with pytest.raises(ConfigError, match=r"pip install 'visavoid\[cluster\]'"):
        RayExecutor("auto").open()


# ------------------------------------------------------------------------------- on Ray
def test_ray_gives_items_in_order_and_stops_early(ray_session):
    with using(ray_session):
        assert list(imap(math.factorial, [5, 1, 4, 2, 3], workers=2)) == [120, 1, 24, 2, 6]
        assert run_all(math.factorial, [3, 0], workers=1, progress=False) == [6, 1]
        done = imap(math.factorial, range(50), workers=2)
        assert next(done) == 1
        done.close()
        assert list(done) == []


def test_the_works_own_error_comes_back_as_itself_on_ray(ray_session):
    with using(ray_session), pytest.raises(ValueError) as err:
        list(imap(math.sqrt, [1.0, -1.0], workers=2))
    assert type(err.value) is ValueError  # not Ray's wrapper: the CLI prints it as one line
    assert "math domain error" in str(err.value)


def test_flow_collection_writes_the_same_files_on_every_backend(tmp_path, ray_session):
    import ray

    from visavoid.cli import collect

    def run(name, workers, ray):
        out = tmp_path / name
        collect.run(
            collect.Config(
                out=out,
                train_samples=40,
                test_samples=0,
                seconds=4.0,
                workers=workers,
                ray=ray,
                progress=False,
            )
        )
        return _digests(out)

    in_process = run("one", 1, None)
    assert any(k.endswith(".h5") for k in in_process)
    assert run("ray", 2, "auto") == in_process  # joins the session's Ray, leaves it running
    assert ray.is_initialized()


def test_trials_and_key_drives_are_the_same_in_this_process_and_on_ray(ray_session):
    """Against this process (the pool's own tests compare it with this process; here, with
    Ray up, the pool would spawn its workers)."""
    from visavoid.evaluation.trials import TrialSpec, run_trials
    from visavoid.fumebot.driving import collect_key_episodes, plan_key_episodes

    specs = [
        TrialSpec(policy=p, world="office", world_seed=50_000, start=k, duration_s=3.0, seed=k)
        for k, p in enumerate(("vff", "flow-balance"))
    ]
    keys = plan_key_episodes(["corridor-obstacles"], 1, seconds=3.0)

    def run_all_kinds(workers):
        trials = run_trials(specs, workers=workers, progress=False, reference=True)
        drives = [frames for _, frames in collect_key_episodes(keys, workers=workers)]
        return trials, drives

    here_trials, here_drives = run_all_kinds(1)
    with using(ray_session):
        ray_trials, ray_drives = run_all_kinds(2)
    for a, b in zip(here_trials, ray_trials, strict=True):
        assert (a.collided, a.steps, a.success) == (b.collided, b.steps, b.success)
        np.testing.assert_array_equal(a.path, b.path)
    for a, b in zip(here_drives, ray_drives, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def test_a_ray_worker_killed_mid_collection_costs_its_episode_not_the_run(ray_session):
    from visavoid.flow.samples import collect, plan_episodes

    specs = plan_episodes(4, seconds=4.0)
    expected = list(collect(specs, workers=1))
    with using(ray_session):
        killed = _kill_soon(_ray_task_pids)
        got = list(collect(specs, workers=2))
    assert killed, "no busy Ray worker was found to kill"
    _same_episodes(expected, got)


def test_the_cli_says_in_one_line_that_ray_is_missing(monkeypatch, capsys, tmp_path):
    from visavoid.cli import main

    monkeypatch.setitem(__import__("sys").modules, "ray", None)
    argv = ["evaluate", "--policies", "standstill", "--trials", "1", "--seconds", "1"]
    assert main([*argv, "--ray", "auto", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("visavoid evaluate: error: --ray needs Ray") and "\n" not in err
    # on Ray, --workers counts a cluster's tasks: 65 passes the check (Ray is what is missing)
    assert main([*argv, "--ray", "auto", "--workers", "65", "--out", str(tmp_path / "f")]) == 2
    assert "--ray needs Ray" in capsys.readouterr().err
    assert main([*argv, "--workers", "65", "--out", str(tmp_path / "g")]) == 2
    assert "--workers must be a whole number in 1..64" in capsys.readouterr().err
