"""Pipeline runs shared by the end-to-end command-line tests (each made once a session).

`tiny_demo` is `visavoid demo` at a tiny scale; the optical-flow and FumeBot pipeline tests
start from its flow samples, network and key-driving data instead of collecting and training
the same things again. `mrf_pole_fence` is one `visavoid train mrf` run, flown by the aerial
trial tests. The constants and checks they share are in `tests/cli/helpers.py`. (A test
file run on its own pays for the whole fixture once; the suite pays for it once in all.)
"""

from __future__ import annotations

import json

import pytest
from tests.cli.helpers import MRF_ARGS, TINY


@pytest.fixture(scope="session")
def tiny_demo(tmp_path_factory):
    """(the demo's folder, its summary); read it, never write into it."""
    from visavoid.cli import demo

    out = tmp_path_factory.mktemp("demo")
    return out, demo.run(demo.Config(out=out, **TINY))


@pytest.fixture(scope="session")
def mrf_pole_fence(tmp_path_factory):
    """(the model path, its report, what `train mrf` printed) of one pole and fence model."""
    import contextlib
    import io

    from visavoid.cli import main

    out = tmp_path_factory.mktemp("mrf") / "models" / "mrf"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main([*MRF_ARGS, "--out", str(out)]) == 0
    report = json.loads(out.with_name("mrf.report.json").read_text())
    return out, report, printed.getvalue()
