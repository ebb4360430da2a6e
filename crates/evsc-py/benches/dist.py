"""Throughput of evsc.dist on Ray against the CLI's rayon path (`evsc batch`), side by side.

The same runs both ways: dlc-decel with `off` and `adaptive` (controller A) on dispersed cars and
roads (mass ±5 %, yaw inertia ±10 %, CG height 0.50–0.60 m, μ 0.5–0.9), 2,000 by default. The
CLI runs them on `--threads` rayon threads; Ray on a local cluster of as many CPUs (started
before the clock starts; its start-up is reported apart), in tasks of `--batch-size` runs, the
results streamed into Parquet. Throughput is runs per second of wall-clock time; the ratio is
the target (≥ 0.85). A benchmark, not a test: run it on a quiet machine.

    cargo build --release -p evsc-cli && pip install ./crates/evsc-py pyarrow pandas ray
    python crates/evsc-py/benches/dist.py [--runs 2000] [--threads 2] [--batch-size 8]
"""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import tempfile
import time

from evsc import dist

REPO = pathlib.Path(__file__).resolve().parents[3]


def specs(n, seed=11):
    """n run specifications: n/2 dispersed cars, each with off and adaptive."""
    import numpy as np

    out = []
    for i in range(n // 2):
        rng = np.random.default_rng((seed, i))
        over = {
            "vehicle.mass": float(1650.0 * (1 + 0.05 * rng.standard_normal())),
            "vehicle.yaw_inertia": float(2700.0 * (1 + 0.10 * rng.standard_normal())),
            "vehicle.cg_height": float(rng.uniform(0.50, 0.60)),
        }
        mu = float(np.round(rng.uniform(0.5, 0.9), 3))
        for c in ("off", "adaptive"):
            out.append(dist.spec("dlc-decel", c, mu=mu, overrides=over))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--evsc", default=str(REPO / "target" / "release" / "evsc"))
    a = ap.parse_args()
    runs = specs(a.runs)
    work = pathlib.Path(tempfile.mkdtemp(prefix="evsc-bench-dist-"))
    try:
        path = work / "runs.jsonl"
        path.write_text("".join(json.dumps(s) + "\n" for s in runs))

        t = time.perf_counter()
        r = subprocess.run([a.evsc, "batch", str(path), "--threads", str(a.threads), "--out", str(work / "cli")],
                           capture_output=True, text=True)
        cli_s = time.perf_counter() - t
        if r.returncode != 0:
            raise SystemExit(f"evsc batch failed: {r.stderr}")
        (folder,) = (work / "cli").iterdir()
        cli_rows = sum(1 for _ in open(folder / "results.jsonl"))

        import ray

        t = time.perf_counter()
        ray.init(num_cpus=a.threads, include_dashboard=False, log_to_driver=False)
        init_s = time.perf_counter() - t
        t = time.perf_counter()
        df = dist.run(runs, out=work / "ray.parquet", backend="ray", batch_size=a.batch_size)
        ray_s = time.perf_counter() - t
        ray.shutdown()
        errors = int(df.error.notna().sum())
    finally:
        shutil.rmtree(work, ignore_errors=True)

    print(f"{len(runs)} runs (dlc-decel, off and adaptive, dispersed), {a.threads} threads / Ray CPUs, "
          f"batch size {a.batch_size}")
    print(f"{'path':<28} {'wall s':>8} {'runs/s':>8} {'ratio':>6}")
    print(f"{'CLI (evsc batch, rayon)':<28} {cli_s:8.1f} {cli_rows / cli_s:8.2f} {1.0:6.2f}")
    print(f"{'evsc.dist.run, Ray':<28} {ray_s:8.1f} {len(df) / ray_s:8.2f} {cli_s / ray_s:6.2f}")
    print(f"Ray start-up (not counted): {init_s:.1f} s; rows {len(df)} (errors {errors}), CLI rows {cli_rows}")


if __name__ == "__main__":
    main()
