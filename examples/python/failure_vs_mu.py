"""Failure probability of the ISO 3888-1 lane change against road friction, by Monte Carlo.

Each sample draws a car (mass ±5 %, yaw inertia ±10 %, CG height 0.50–0.60 m) and an entry speed
(76–84 km/h, the pedal released at the entry gate); every sample runs at each μ with each controller (the same cars for all: a paired
comparison). A run fails when it spins, does not complete the lane change or hits a cone.
The runs go to Ray (a local cluster unless --address names one) and stream into a Parquet file;
run it again with the same --out and only the missing runs are run.

    pip install ./crates/evsc-py pandas pyarrow ray matplotlib
    python examples/python/failure_vs_mu.py --n 20 --out mc.parquet --png failure_vs_mu.png
"""

import argparse
import math
import os
import uuid

import evsc
from evsc import dist


def wilson(k, n, z=1.96):
    """95 % Wilson interval of a proportion k/n."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="samples (cars) per μ")
    ap.add_argument("--mu", default="0.3,0.4,0.5,0.6,0.7,0.8,0.9")
    ap.add_argument("--controllers", default="off,esc,adaptive")
    ap.add_argument("--backend", default="ray", choices=["ray", "local"])
    ap.add_argument("--address", default=None, help="a running Ray cluster (ray start --head …)")
    ap.add_argument("--out", default="failure_vs_mu.parquet")
    ap.add_argument("--png", default="failure_vs_mu.png")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()

    if a.backend == "ray":
        import ray

        ray.init(address=a.address, include_dashboard=False, log_to_driver=False)
    mus = [float(m) for m in a.mu.split(",")]
    controllers = a.controllers.split(",")
    df = dist.montecarlo(
        "iso3888-1",
        a.n,
        {
            "vehicle.mass": dist.Relative(0.05),
            "vehicle.yaw_inertia": dist.Relative(0.10),
            "vehicle.cg_height": dist.Uniform(0.50, 0.60),
        },
        controllers=controllers,
        mu=mus,
        speed=dist.Uniform(76.0, 84.0),
        seed=a.seed,
        out=a.out,
        backend=a.backend,
        progress=lambda done, total: print(f"\r{done}/{total} runs", end="", flush=True),
    )
    print()
    table = df.groupby(["controller", "mu"])["failed"].agg(["sum", "count"]).reset_index()
    table["p_fail"] = table["sum"] / table["count"]
    print(table.pivot(index="mu", columns="controller", values="p_fail").round(2).to_string())
    print(f"{len(df)} runs in {a.out}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no figure")
        return
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c in controllers:
        t = table[table.controller == c].sort_values("mu")
        lo_hi = [wilson(k, n) for k, n in zip(t["sum"], t["count"])]
        ax.plot(t.mu, t.p_fail, marker="o", label=c)
        ax.fill_between(t.mu, [l for l, _ in lo_hi], [h for _, h in lo_hi], alpha=0.15)
    ax.set_xlabel("road friction μ [-]")
    ax.set_ylabel("failure probability [-]")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"ISO 3888-1 from 76–84 km/h, {a.n} dispersed cars per μ (95 % Wilson bands)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = os.path.join(os.path.dirname(os.path.abspath(a.png)), f".{uuid.uuid4().hex[:8]}.png")
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, a.png)
    print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
