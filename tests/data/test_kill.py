"""SIGKILL a recording process: finished episodes survive intact, the partial one is dropped."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tests.data._record_forever import expected_arrays, make_meta, synthetic_frames

from visavoid.data import Dataset, Recorder

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"


def _state(root: Path) -> tuple[int, int]:
    names = [p.name for p in root.glob("episode_*")]
    return sum(n.endswith(".h5") for n in names), sum(n.endswith(".partial") for n in names)


def test_sigkill_mid_episode_loses_only_that_episode(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    log = (tmp_path / "stderr.txt").open("w")
    root = tmp_path / "ds"
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "_record_forever.py"), str(root)], env=env, stderr=log
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, (tmp_path / "stderr.txt").read_text()
            assert time.monotonic() < deadline, f"timed out; files: {_state(root)}"
            if root.exists() and _state(root)[0] >= 2 and _state(root)[1]:
                proc.send_signal(signal.SIGSTOP)  # freeze, then look again: no race with rename
                if _state(root)[0] >= 2 and _state(root)[1]:
                    break
                proc.send_signal(signal.SIGCONT)
            time.sleep(0.02)
    finally:
        proc.kill()  # SIGKILL
        proc.wait(timeout=10)
        log.close()
    assert proc.returncode == -signal.SIGKILL

    ds = Dataset(root)
    complete, _ = _state(root)
    assert len(ds) == complete >= 2
    for info in ds.episodes:
        assert info.attrs["complete"] is True
        with ds.episode(info.index) as ep:
            for name, array in expected_arrays(synthetic_frames(info.index)).items():
                np.testing.assert_array_equal(ep[name][:], array, err_msg=name)
    partial = root / f"episode_{len(ds):06d}.h5.partial"
    assert [p for p, _ in ds.dropped] == [partial]
    assert "interrupted" in ds.dropped[0][1]

    with Recorder(root, make_meta()) as rec, rec.episode() as ep:  # numbering skips the partial
        ep.add(*synthetic_frames(0, 1)[0])
    assert ep.index == len(ds) + 1
