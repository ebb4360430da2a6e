"""The FMI 3.0 FMUs under FMPy, against the FMI 2.0 ones.

    python3 fmpy_fmi3_check.py CONTROLLER2.fmu CONTROLLER3.fmu PLANT2.fmu PLANT3.fmu CONFIG.toml

1. `fmpy.validation.validate_fmu` finds no problem in either FMI 3.0 FMU, whose model description
   says fmiVersion 3.0 and has the FMI 2.0 one's variables (by name, value reference, causality).
2. `fmpy.simulate_fmu` runs the controller FMI 2.0 and FMI 3.0 FMUs (controller A, CONFIG.toml:
   the upper layer's wall-clock cap lifted) on the same 1 s of inputs, a steering sine at 20 m/s;
   every output but the wall time `upper_solve_time` is the same bit for bit.
3. The same for the plant FMUs on a handwheel sine and a driver torque.

Prints a JSON report; exits 1 with the reason when a check fails.
"""

import json
import math
import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu


def fail(msg):
    print(msg)
    sys.exit(1)


def same_variables(f2, f3):
    m2, m3 = read_model_description(f2), read_model_description(f3)
    if m3.fmiVersion != "3.0":
        fail(f"{f3}: fmiVersion {m3.fmiVersion}")
    key = lambda v: (v.name, v.valueReference, v.causality)
    v2 = sorted(key(v) for v in m2.modelVariables)
    v3 = sorted(key(v) for v in m3.modelVariables if v.causality != "independent")
    if v2 != v3:
        fail(f"{f3}: variables differ from {f2}: {set(v2) ^ set(v3)}")
    types = {v.name: v.type for v in m3.modelVariables}
    return m3, types


def compare(f2, f3, inputs, start, skip):
    kw = dict(stop_time=1.0, output_interval=0.01, step_size=0.01, input=inputs, start_values=start)
    m3 = read_model_description(f3)
    outputs = [v.name for v in m3.modelVariables if v.causality == "output"]
    r2 = simulate_fmu(f2, output=outputs, **kw)
    r3 = simulate_fmu(f3, output=outputs, **kw)
    if len(r2) != len(r3) or len(r3) < 100:
        fail(f"{f3}: {len(r3)} samples, FMI 2.0 {len(r2)}")
    if not np.array_equal(r2["time"], r3["time"]):
        fail(f"{f3}: the output times differ")
    compared = []
    for n in outputs:
        if n in skip:
            continue
        a, b = np.asarray(r2[n]), np.asarray(r3[n])
        if a.tobytes() != b.tobytes():
            k = int(np.argmax(a != b))
            fail(f"{f3}: {n} differs from the FMI 2.0 FMU's at t = {r3['time'][k]}: {a[k]!r} vs {b[k]!r}")
        compared.append(n)
    return r3, compared


def main():
    c2, c3, p2, p3, config = sys.argv[1:6]
    report = {}
    for f in (c3, p3):
        problems = validate_fmu(f)
        if problems:
            fail(f"validate_fmu({f}): {problems}")
    report["validate"] = "no problems"
    _, ctypes = same_variables(c2, c3)
    _, ptypes = same_variables(p2, p3)
    report["types"] = {"controller": ctypes, "plant": ptypes}

    # Controller: 20 m/s, a 1 Hz steering sine with the yaw rate and lateral speed of a linear car.
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    vx, r_wheel = 20.0, 0.3
    delta = 0.05 * np.sin(2 * math.pi * t)
    cols = {
        "vx": np.full_like(t, vx),
        "vy": 0.5 * delta,
        "yaw_rate": vx * delta / 2.8 * 0.9,
        "ax": np.zeros_like(t),
        "ay": vx * vx * delta / 2.8 * 0.9,
        "delta_f": delta,
        "torque_driver": np.full_like(t, 50.0),
        "mu": np.full_like(t, 0.8),
    }
    for w in ("fl", "fr", "rl", "rr"):
        cols[f"omega_{w}"] = np.full_like(t, vx / r_wheel)
    dtype = [("time", np.float64)] + [(n, np.float64) for n in cols]
    sig = np.array(list(zip(t, *cols.values())), dtype=dtype)
    r, compared = compare(c2, c3, sig, {"mode": 2, "config_file": config}, {"upper_solve_time"})
    report["controller"] = {
        "compared": compared,
        "max_abs_yaw_rate_ref": float(np.max(np.abs(r["yaw_rate_ref"]))),
        "max_abs_torque_add_fl": float(np.max(np.abs(r["torque_add_fl"]))),
    }
    if report["controller"]["max_abs_yaw_rate_ref"] == 0.0:
        fail("the controller's yaw-rate reference stayed 0: the run shows nothing")

    # Plant: a handwheel sine and a driver torque.
    sig = np.array(
        list(zip(t, 1.0 * np.sin(2 * math.pi * t), np.full_like(t, 30.0))),
        dtype=[("time", np.float64), ("handwheel", np.float64), ("torque_driver", np.float64)],
    )
    r, compared = compare(p2, p3, sig, {"vx0": 20.0}, set())
    report["plant"] = {"compared": compared, "max_abs_yaw_rate": float(np.max(np.abs(r["yaw_rate"])))}
    if report["plant"]["max_abs_yaw_rate"] == 0.0:
        fail("the plant's yaw rate stayed 0: the run shows nothing")
    print(json.dumps(report, indent=1))


main()
