"""evsc.dist: the same runs as simulate, stored once each, resumed, bad runs as rows, and a Ray
campaign that survives a killed worker."""

import json
import os
import signal
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import evsc
from evsc import dist


def specs_small():
    return [dist.spec("step-steer", c, mu=m) for m in (0.5, 0.9) for c in ("off", "esc")]


def test_rows_equal_simulate_and_keep_the_list_order(tmp_path):
    sensed = {"vehicle.mass": 1500, "sensors.enabled": True}
    specs = specs_small() + [dist.spec("step-steer", "esc", mu=0.9, overrides=sensed, seed=3)]
    df = dist.run(specs, out=tmp_path / "r.parquet", threads=2)
    assert [c for c, _ in dist.COLUMNS] == list(df.columns)
    assert list(df.controller) == [s["controller"] for s in specs] and df.error.isna().all()
    for s, (_, row) in zip(specs, df.iterrows()):
        p = evsc.Params().replace({**s.get("overrides", {}), **({"sensors.seed": s["seed"]} if "seed" in s else {})})
        r = evsc.simulate(s["scenario"], s["controller"], mu=s["mu"], params=p)
        summary = json.loads(row.summary)
        for k in ("completed", "spun", "indices", "max_abs_beta_deg", "cone_hits", "maneuver"):
            assert summary[k] == r.summary[k], k
        assert row.p_gamma == r.summary["indices"]["p_gamma"]
    assert json.loads(df.overrides.iloc[-1]) == sensed and df.seed.iloc[-1] == 3
    # The seed reaches the sensor models: another seed, other noise, other torques of the ESC.
    other = dist.run([dict(specs[-1], seed=4)])
    assert other.p_t[0] != df.p_t.iloc[-1] and df.p_t.iloc[-1] > 0
    on_disk = pq.read_table(tmp_path / "r.parquet").to_pandas()
    assert sorted(on_disk.id) == sorted(df.id)
    assert os.listdir(tmp_path) == ["r.parquet"], "no part files or temporaries left"


def test_a_failing_run_is_a_row_with_its_error_and_the_rest_goes_on(tmp_path):
    specs = [
        dist.spec("step-steer", "pid", mu=0.9),
        dist.spec("step-steer", "off", mu=0.9, overrides={"vehicle.mas": 1}),
        dist.spec("step-steer", "off", mu=7.0),
        dist.spec("nowhere.toml", "off"),
        dist.spec("step-steer", "off", mu=0.9),
    ]
    df = dist.run(specs, out=tmp_path / "r.parquet")
    assert len(df) == 5
    assert "unknown controller `pid`" in df.error[0]
    assert df.error[1].startswith("parameter overrides: unknown field `mas`")
    assert df.error[2].startswith("mu 7 is outside the allowed range")
    assert "nowhere.toml" in df.error[3]
    assert pd.isna(df.error[4]) and df.completed[4] and df.summary[:4].isna().all()
    # A malformed specification is refused before anything runs.
    with pytest.raises(evsc.EvscError, match="run 1: run specification: unknown field `contoller`"):
        dist.run([dist.spec("step-steer"), {"scenario": "step-steer", "contoller": "off"}])
    with pytest.raises(TypeError, match="run 0"):
        dist.run(["step-steer"])
    with pytest.raises(evsc.EvscError, match="backend"):
        dist.run([dist.spec("step-steer")], backend="spark")


def test_resumed_with_the_same_output_it_skips_what_is_stored(tmp_path):
    out = tmp_path / "r.parquet"
    specs = [dist.spec("step-steer", "off", mu=m) for m in np.round(np.linspace(0.3, 0.9, 7), 2)]

    class Stop(Exception):
        pass

    def stop_after_first(done, total):
        raise Stop

    # The first 3 runs, interrupted (by the progress callback) once they are done.
    with pytest.raises(Stop):
        dist.run((s for s in specs[:3]), out=out, threads=1, progress=stop_after_first)
    assert dist.read(out).shape[0] == 3, "the finished batch is kept in its part file"
    calls = []
    df = dist.run(specs, out=out, progress=lambda d, t: calls.append((d, t)))
    assert sorted(df.id) == sorted(dist._normalize(s, 0)["id"] for s in specs)
    assert df.id.is_unique and len(df) == 7
    assert calls == [(7, 7)], "one batch of the 4 runs not yet stored, counted with the 3 skipped"
    again = []
    df2 = dist.run(specs, out=out, progress=lambda d, t: again.append(d))
    assert again == [7] and df2.equals(df)
    # An edited parameter file is another run; the rows of the old one stay, after the list's.
    f = tmp_path / "p.toml"
    f.write_text("[vehicle]\nmass = 1500\n")
    one = [dist.spec("step-steer", "off", mu=0.9, params=str(f))]
    first = dist.run(one, out=out)
    f.write_text("[vehicle]\nmass = 1700\n")
    second = dist.run(one, out=out)
    assert len(first) == 8 and len(second) == 9 and second.id[0] != first.id[0]
    assert second.id[0] not in set(first.id) and second.params[0] == str(f.resolve())


def test_non_finite_and_malformed_specs_name_what_is_wrong():
    with pytest.raises(evsc.EvscError, match="run 1: mu is not a finite number"):
        dist.run([dist.spec("step-steer"), dist.spec("step-steer", mu=float("nan"))])
    with pytest.raises(evsc.EvscError, match="run 0: overrides.vehicle.mass is not a finite number"):
        dist.run([dist.spec("step-steer", overrides={"vehicle.mass": float("inf")})])
    with pytest.raises(TypeError, match="controllers must be a list"):
        dist.montecarlo("step-steer", 2, controllers="adaptive")
    with pytest.raises(evsc.EvscError, match="mu = \\[\\]"):
        dist.montecarlo("step-steer", 2, controllers=["off"], mu=[])
    with pytest.raises(evsc.EvscError, match="unknown controller `pid`"):
        dist.montecarlo("step-steer", 2, controllers=["pid"])
    with pytest.raises(evsc.EvscError, match="clip"):
        dist.Relative(0.1, clip=1.5)


def test_montecarlo_is_seeded_and_pairs_the_controllers(tmp_path):
    disp = {"vehicle.mass": dist.Relative(0.05), "vehicle.cg_height": dist.Uniform(0.5, 0.6)}
    a = dist.montecarlo("step-steer", 3, disp, controllers=("off", "esc"), mu=[0.5, 0.9], seed=4)
    assert len(a) == 3 * 2 * 2 and set(a.columns) >= {"sample", "vehicle.mass", "vehicle.cg_height", "failed"}
    assert a.error.isna().all()
    assert ((a["vehicle.cg_height"] >= 0.5) & (a["vehicle.cg_height"] <= 0.6)).all()
    m = evsc.Params()["vehicle.mass"]
    assert (abs(a["vehicle.mass"] / m - 1) <= 0.15).all() and a["vehicle.mass"].nunique() == 3
    # Both controllers and both μ of a sample see the same car.
    assert (a.groupby("sample")["vehicle.mass"].nunique() == 1).all()
    b = dist.montecarlo("step-steer", 4, disp, controllers=("off", "esc"), mu=[0.5, 0.9], seed=4)
    first = b[b["sample"] < 3].reset_index(drop=True)
    assert np.array_equal(first["vehicle.mass"], a["vehicle.mass"]), "a sample does not change when n grows"
    c = dist.montecarlo("step-steer", 3, disp, controllers=("off",), mu=0.9, seed=5)
    assert not np.isin(c["vehicle.mass"], a["vehicle.mass"]).any()
    with pytest.raises(evsc.EvscError, match="vehicle.mas"):
        dist.montecarlo("step-steer", 2, {"vehicle.mas": dist.Uniform(1, 2)})
    assert list(dist.failed(pd.DataFrame({"error": [None, "x", None], "spun": [False, False, True],
                                          "completed": [True, True, True], "cone_hits": [0, 0, 0]}))) == \
        [False, True, True]


def ray_workers_running(name="_ray_batch"):
    """PIDs of Ray worker processes executing a task of that name (Ray sets the process title)."""
    pids = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    if f"ray::{name}".encode() in f.read():
                        pids.append(int(pid))
            except OSError:
                pass
    return pids


def test_a_ray_campaign_survives_a_killed_worker(tmp_path, capfd):
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        # upper.max_time = 1: the NMPC's results do not depend on how busy the machine is.
        steady = {"upper.max_time": 1.0}
        specs = [dist.spec("step-steer", c, mu=m, speed=v, overrides=steady) for m in (0.5, 0.7, 0.9)
                 for v in (60.0, 80.0) for c in ("off", "esc", "adaptive")]
        killed = []

        def kill_one(done, total):
            # After the first stored batch, a worker in the middle of its batch.
            for _ in range(100):
                if killed:
                    return
                pids = ray_workers_running()
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                    return
                time.sleep(0.05)

        out = tmp_path / "r.parquet"
        counts = []
        df = dist.run(specs, out=out, backend="ray", batch_size=2,
                      progress=lambda done, total: (counts.append(done), kill_one(done, total)))
        assert killed, "a worker was killed mid-campaign"
        # Ray saw the worker die in its task and retried the task.
        assert "will be retried" in capfd.readouterr().out
        ids = {dist._normalize(s, 0)["id"] for s in specs}
        stored = pq.read_table(out).to_pandas()
        assert len(stored) == len(specs) and set(stored.id) == ids
        assert stored.error.isna().all(), "the killed batch was retried, not lost"
        # Each batch was stored once: the rows counted as they came add up to the runs.
        assert counts[-1] == len(specs) and len(df) == len(specs)
        # The retried runs give what a run in this process gives.
        local = dist.run(specs, threads=2)
        key = ["id", "completed", "spun", "p_gamma", "p_vy", "max_abs_beta_deg"]
        a = stored[key].sort_values("id").reset_index(drop=True)
        b = local[key].sort_values("id").reset_index(drop=True)
        assert a.equals(b)
    finally:
        ray.shutdown()


def test_ctrl_c_keeps_the_finished_runs_and_the_rest_resumes(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "r.parquet"
    parts = tmp_path / ".r.parquet.parts"
    runs = [dist.spec("step-steer", "adaptive", mu=round(0.3 + 0.006 * k, 3)) for k in range(100)]
    code = (
        "from evsc import dist\n"
        f"runs = {runs!r}\n"
        f"dist.run(runs, out={str(out)!r}, threads=1)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    # Interrupted once the first chunk (32 runs on one thread) is stored, in the middle of the next.
    deadline = time.monotonic() + 120
    while not (parts.is_dir() and any(f.suffix == ".parquet" for f in parts.iterdir())):
        assert p.poll() is None and time.monotonic() < deadline, "the campaign ended before a chunk was stored"
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err
    kept = dist.read(out)
    assert 32 <= len(kept) < 100 and kept.error.isna().all(), len(kept)
    assert not out.exists(), "the merged file is written only by a call that finishes"
    calls = []
    df = dist.run(runs, out=out, threads=2, progress=lambda d, t: calls.append(d))
    assert len(df) == 100 and calls[-1] == 100 and df.error.isna().all()
    assert calls[0] > len(kept), "the stored runs were skipped, not run again"


def test_duplicate_ids_and_a_foreign_output_are_refused_before_any_run(tmp_path):
    specs = specs_small()
    # The same id twice: refused, nothing run, nothing written.
    twice = [dict(specs[0], id="a"), dict(specs[1], id="a")]
    with pytest.raises(evsc.EvscError, match="runs 0 and 1 have the same id 'a'"):
        dist.run(twice, out=tmp_path / "r.parquet")
    assert os.listdir(tmp_path) == []
    # An unrelated Parquet file at the output path: refused and left as it was.
    foreign = tmp_path / "mine.parquet"
    pd.DataFrame({"x": [1, 2, 3]}).to_parquet(foreign)
    before = foreign.read_bytes()
    with pytest.raises(evsc.EvscError, match="not evsc's results file"):
        dist.run(specs, out=foreign)
    assert foreign.read_bytes() == before
    # Not a file at all (a folder under that name): refused before the runs.
    (tmp_path / "d.parquet").mkdir()
    with pytest.raises(evsc.EvscError, match="not a regular file"):
        dist.run(specs, out=tmp_path / "d.parquet")


def test_a_robustness_campaign_gives_the_same_figures_on_ray_as_on_the_cli(tmp_path, evsc_bin):
    """`evsc robustness --write-specs` writes the campaign's runs; Ray runs them to the same
    summaries as this process and as `evsc batch`."""
    import ray

    from conftest import cli

    disp = tmp_path / "d.toml"
    disp.write_text('runs = 2\n[[test]]\nscenario = "iso3888-2"\nspeed = 50.0\nmu = [0.5, 1.0]\ncones = 0\n')
    specs_file = tmp_path / "robust.jsonl"
    code, _, err = cli(evsc_bin, "robustness", "--dispersions", disp, "--controllers", "esc,fixed",
                       "--write-specs", specs_file)
    assert code == 0, err
    specs = [json.loads(line) for line in specs_file.read_text().splitlines()]
    assert len(specs) == 4 and all(k.startswith("plant.") for s in specs for k in s["overrides"])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = dist.run(specs, backend="ray", batch_size=1)
    finally:
        ray.shutdown()
    local = dist.run(specs, threads=2)
    key = ["id", "completed", "spun", "cone_hits", "p_gamma", "p_vy", "max_abs_beta_deg"]
    a = on_ray[key].sort_values("id").reset_index(drop=True)
    b = local[key].sort_values("id").reset_index(drop=True)
    assert a.equals(b)
    code, _, err = cli(evsc_bin, "batch", specs_file, "--threads", "2", "--out", tmp_path)
    assert code == 0, err
    batch = {}
    for f in tmp_path.glob("batch-*/results.jsonl"):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            batch[r["id"]] = r["summary"]
    for _, row in a.iterrows():
        s = batch[row["id"]]
        assert (s["spun"], s["cone_hits"], s["indices"]["p_gamma"]) == (row["spun"], row["cone_hits"], row["p_gamma"])
