"""simulate, compare and campaign against the CLI: the same numbers for the same run."""

import json
import math

import numpy as np
import pandas as pd
import pytest

import evsc
from conftest import cli


def strip_timing(summary):
    return {k: v for k, v in summary.items() if k not in evsc.TIMING_KEYS}


def same(a, b):
    """Equal JSON values, NaN equal to NaN, floats bit for bit."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b and type(a) is type(b)


@pytest.mark.parametrize("controller, mu, speed", [("adaptive", 0.6, None), ("esc", None, 70.0)])
def test_simulate_equals_the_cli(controller, mu, speed, evsc_bin, steady_params, tmp_path):
    params, path = steady_params
    r = evsc.simulate("dlc-decel", controller, params=params, mu=mu, speed=speed)
    args = ["simulate", "dlc-decel", "--controller", controller, "--params", path, "--out", tmp_path]
    args += ["--mu", mu] if mu is not None else []
    args += ["--speed", speed] if speed is not None else []
    code, out, err = cli(evsc_bin, *args)
    assert code == 0, err
    (run,) = list(tmp_path.iterdir())
    summary = json.loads((run / "summary.json").read_text())
    assert same(strip_timing(r.summary), strip_timing(summary))
    # pandas ≥ 3 reads floats exactly by default; older ones need "round_trip".
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    csv = pd.read_csv(run / "timeseries.csv", **exact)
    assert list(csv.columns) == r.columns == list(r.timeseries.columns)
    # Bit for bit, NaN where the CSV has NaN; step_time is the wall clock's.
    timed = [c for c in r.columns if c in ("upper_time_s", "lower_time_s", "step_time_s")]
    a = r.timeseries.drop(columns=timed).to_numpy()
    b = csv.drop(columns=timed).to_numpy(dtype=float)
    assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    assert r.summary["completed"] and not r.summary["spun"]


def test_parameter_sets_by_name_and_bad_runs(evsc_bin):
    r = evsc.simulate("step-steer", "off", params="paper", mu=0.9)
    assert r.summary["controller"] == "off" and r.array.shape[1] == len(r.columns)
    # The CLI's words for a bad controller, μ and speed.
    for kwargs, option, words in [
        ({"controller": "pid"}, ["--controller", "pid"], "unknown controller `pid`"),
        ({"mu": 7.0}, ["--mu", "7"], "7 is outside the allowed range"),
        ({"speed": -50.0}, ["--speed", "-50"], "-50 is outside the allowed range [1, 250] km/h"),
    ]:
        with pytest.raises(evsc.EvscError) as e:
            evsc.simulate("dlc-decel", **kwargs)
        code, _, err = cli(evsc_bin, "simulate", "dlc-decel", *option, "--out", "/nonexistent")
        assert code == 2 and words in str(e.value) and words in err
        if "controller" in kwargs:
            # The same words; each build lists its own controllers (the CLI's tests are built
            # with IPOPT, the wheel without).
            head = lambda m: m.split("; available: ")[0]  # noqa: E731
            assert head(err.strip()) == head(f"error: {e.value}")
            assert str(e.value).endswith("available: " + ", ".join(evsc.controllers()))
    with pytest.raises(TypeError):
        evsc.simulate("dlc-decel", mu="high")


def test_compare_runs_each_controller_once():
    c = evsc.compare("step-steer", controllers=["off", "esc", "off"], mu=0.9)
    assert list(c.runs) == ["off", "esc"]
    assert [s["controller"] for s in c.summary["runs"]] == ["off", "esc"]
    assert set(c.timeseries) == {"off", "esc"} and len(c.table()) == 2
    one = evsc.simulate("step-steer", "esc", mu=0.9)
    assert same(strip_timing(one.summary), strip_timing(c.runs["esc"].summary))
    with pytest.raises(evsc.EvscError, match="unknown controller"):
        evsc.compare("step-steer", controllers=["off", "pid"])


def test_campaign_writes_the_cli_folder_and_its_scorecard(tmp_path):
    r = evsc.campaign("smoke", controllers=["off", "esc"], out=tmp_path)
    sc = r.summary
    assert sc["controllers"] == ["off", "esc"] and not sc["partial"]
    assert (tmp_path / r.dir.split("/")[-1] / "report.html").is_file()
    table = r.table()
    assert list(table.columns) == ["off", "esc"] and len(table) == len(sc["tests"])
    # The production-style ESC passes more of the battery than the car without control.
    passes = {c: int((table[c] == "pass").sum()) for c in table.columns}
    assert passes["esc"] > passes["off"]
    assert r.passed["esc"].startswith(f"{passes['esc']}/")
    with pytest.raises(evsc.EvscError, match="unknown controller"):
        evsc.campaign("smoke", controllers=["pid"], out=tmp_path)
