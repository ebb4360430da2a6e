"""Shared fixtures: the evsc CLI to compare against, and a parameter set whose runs do not depend
on the machine's speed (the NMPC's deadline `upper.max_time` far beyond any solve)."""

import os
import pathlib
import subprocess

import pytest

import evsc

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def evsc_bin():
    """The `evsc` binary: $EVSC_BIN, else the workspace's debug or release build."""
    candidates = [os.environ.get("EVSC_BIN")] if os.environ.get("EVSC_BIN") else [
        REPO / "target" / "debug" / "evsc",
        REPO / "target" / "release" / "evsc",
    ]
    for c in candidates:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return str(c)
    pytest.fail(f"no evsc binary (tried {candidates}); build it with `cargo build -p evsc-cli` or set EVSC_BIN")


@pytest.fixture(scope="session")
def steady_params(tmp_path_factory):
    """(Params, path of the same set as a file) with `upper.max_time = 1`: the NMPC's solves
    never hit the deadline, so a debug CLI and the release package run the same iterations."""
    p = evsc.Params()
    p["upper.max_time"] = 1.0
    path = tmp_path_factory.mktemp("params") / "steady.toml"
    p.save(path)
    return p, str(path)


def cli(evsc_bin, *args, cwd=None):
    """Runs the CLI; returns (exit code, stdout, stderr)."""
    r = subprocess.run([evsc_bin, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=900)
    return r.returncode, r.stdout, r.stderr
