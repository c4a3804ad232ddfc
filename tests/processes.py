"""Running test work in parallel processes, one core each (the suite's machine has two)."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run_parallel(jobs: dict, what: str) -> dict:
    """Run ``python -c CODE ARGS...`` for every job {key: [CODE, *ARGS]} at once and wait for all; return
    {key: its output} (stdout and stderr together). A job that fails fails the test with ``what.format(key)``
    and the end of its output."""
    procs = {k: subprocess.Popen([sys.executable, "-c", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
             for k, args in jobs.items()}
    outputs = {}
    for k, p in procs.items():
        out, _ = p.communicate()
        text = out.decode(errors="replace")
        if p.returncode != 0:
            pytest.fail(f"{what.format(k)} failed:\n{text[-3000:]}")
        outputs[k] = text
    return outputs
