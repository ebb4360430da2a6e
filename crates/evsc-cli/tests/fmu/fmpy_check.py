"""The FMUs under FMPy, the reference FMI importer.

    python3 fmpy_check.py [--measured] CONTROLLER.fmu PLANT.fmu NATIVE_RUN_DIR CONFIG.toml WORK_DIR

1. `fmpy.validation.validate_fmu` finds no problem in either FMU.
2. Closed loop: a fixed-step master couples the controller FMU and the plant FMU and replays the
   handwheel angle and driver torque of the native run (`evsc simulate dlc-decel --controller
   adaptive`); the four performance indices agree with the native run's within 1 %.
3. Open loop: `fmpy.simulate_fmu` runs the controller FMU on an input CSV file holding the native
   run's measurements; its torques are the native controller's.

With `--measured` the controller FMU runs with `inputs` = 1 (the production sensors in, Vx, Vy and
mu estimated inside) against a native run with `--estimation on`: 1. also checks the `inputs`
parameter and the estimate outputs in the model description; 2. and 3. feed the controller only
the sensors (its vx, vy and mu inputs NaN: not read), check that no step warns (status 0
throughout) and compare the estimates with the native run's as well.

Prints a JSON report; exits 1 with the reason when a check fails.
"""

import csv
import json
import math
import os
import shutil
import sys

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

WHEELS = ["fl", "fr", "rl", "rr"]
EVAL_SLIP_LIMIT = 0.10  # evsc_sim::indices::EVAL_SLIP_LIMIT
MEASURED = ["vx", "vy", "yaw_rate", "ax", "delta_f"] + [f"omega_{w}" for w in WHEELS]
# What the controller reads with `inputs` = 1, besides the driver's torque.
SENSORS = ["yaw_rate", "ax", "ay", "delta_f"] + [f"omega_{w}" for w in WHEELS]
ESTIMATES = {"vx_est": "est_vx_mps", "vy_est": "est_vy_mps", "mu_est": "est_mu"}


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def read_native(run_dir):
    with open(os.path.join(run_dir, "timeseries.csv")) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    return rows, summary


def indices(rows):
    """As evsc_sim::indices::indices, with Pγ against the controller's own reference."""
    dt = rows[1]["t"] - rows[0]["t"]
    sq = p_vy = p_t = p_kappa = 0.0
    for r in rows[1:]:
        sq += (r["yaw_rate"] - r["yaw_rate_ref"]) ** 2
        p_vy += abs(r["vy"]) * dt
        p_t += sum(abs(r[f"torque_add_{w}"] * r[f"omega_{w}"]) for w in WHEELS) * dt
        p_kappa += sum(max(0.0, abs(r[f"slip_{w}"]) - EVAL_SLIP_LIMIT) for w in WHEELS) * dt
    return {"p_gamma": math.sqrt(sq / (len(rows) - 1)), "p_vy": p_vy, "p_t": p_t, "p_kappa": p_kappa}


def native_series(rows):
    """The native log in the FMU variables' names."""
    out = []
    for r in rows:
        s = {
            "t": r["t_s"],
            "vx": r["vx_mps"],
            "vy": r["vy_mps"],
            "yaw_rate": r["yaw_rate_radps"],
            "yaw_rate_ref": r["ctrl_yaw_rate_ref_radps"],
            "ax": r["ax_mps2"],
            "ay": r["ay_mps2"],
            "delta_f": r["delta_f_rad"],
            "handwheel": r["handwheel_rad"],
            "torque_driver": r["torque_driver_nm"],
            "mu": min(r[f"mu_{w}"] for w in WHEELS),
        }
        for w in WHEELS:
            s[f"omega_{w}"] = r[f"omega_{w}_radps"]
            s[f"slip_{w}"] = r[f"slip_{w}"]
            s[f"torque_add_{w}"] = r[f"torque_add_{w}_nm"]
        for fmu_name, column in ESTIMATES.items():
            s[fmu_name] = r.get(column, math.nan)
        out.append(s)
    return out


class Slave:
    """One FMU instance, its variables by name."""

    def __init__(self, path, name):
        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        # extract() alone leaves its temporary directory behind; this one goes with close().
        self.unzip_dir = extract(path)
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def set(self, **values):
        names = list(values)
        self.fmu.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def get(self, names):
        return dict(zip(names, self.fmu.getReal([self.vr[n] for n in names])))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


def closed_loop(ctrl_fmu, plant_fmu, native, config, measured=False):
    dt = native[1]["t"] - native[0]["t"]
    plant = Slave(plant_fmu, "plant")
    ctrl = Slave(ctrl_fmu, "controller")
    plant.set(vx0=native[0]["vx"], mu_road=native[0]["mu"])
    plant.set(torque_driver=native[0]["torque_driver"], handwheel=native[0]["handwheel"])
    ratio = plant.get(["steering_ratio"])["steering_ratio"]
    ctrl.fmu.setInteger([ctrl.vr["mode"]], [2])
    ctrl.fmu.setString([ctrl.vr["config_file"]], [config])
    if measured:
        ctrl.fmu.setInteger([ctrl.vr["inputs"]], [1])
    plant.fmu.exitInitializationMode()
    ctrl.fmu.exitInitializationMode()
    if measured and ctrl.fmu.getInteger([ctrl.vr["inputs"]])[0] != 1:
        fail("the controller FMU does not report inputs = 1 after initialization")

    plant_out = MEASURED + ["ay", "mu"] + [f"slip_{w}" for w in WHEELS]
    torques = [f"torque_add_{w}" for w in WHEELS]
    ctrl_out = torques + ["yaw_rate_ref"] + (list(ESTIMATES) if measured else [])
    y = plant.get(plant_out)
    log = [dict(y, t=0.0, **{k: 0.0 for k in ctrl_out})]
    for k in range(len(native) - 1):
        t = k * dt
        # The driver's commands over [t_k, t_k+1), as the native runner applied them.
        hw, td = native[k + 1]["handwheel"], native[k + 1]["torque_driver"]
        if measured:
            # Only the sensors; the states the FMU estimates are NaN, so any use of them would show.
            meas = {n: y[n] for n in SENSORS}
            meas.update(delta_f=hw / ratio, torque_driver=td, vx=math.nan, vy=math.nan, mu=math.nan)
        else:
            meas = {n: y[n] for n in MEASURED}
            meas.update(delta_f=hw / ratio, torque_driver=td, mu=y["mu"])
        ctrl.set(**meas)
        # fmi2DoStep itself, for its status (FMU2Slave.doStep raises on errors but drops warnings).
        step_status = ctrl.fmu.fmi2DoStep(ctrl.fmu.component, t, dt, 1)
        if measured and step_status != 0:
            fail(f"controller fmi2DoStep at t = {t} returned status {step_status} with inputs = 1")
        c = ctrl.get(ctrl_out)
        plant.set(torque_driver=td, handwheel=hw, **{n: c[n] for n in torques})
        plant.fmu.doStep(t, dt)
        y = plant.get(plant_out)
        log.append(dict(y, t=(k + 1) * dt, **c))
    status = ctrl.fmu.getInteger([ctrl.vr["status"]])[0]
    ctrl.close()
    plant.close()
    return log, status


def open_loop(ctrl_fmu, native, config, work, measured=False):
    """simulate_fmu with an input file of the native measurements at each sample."""
    path = os.path.join(work, "controller-input-measured.csv" if measured else "controller-input.csv")
    if measured:
        # The states the FMU estimates are columns of NaN: not read (they would give status 2).
        names = SENSORS + ["torque_driver", "vx", "vy", "mu"]
    else:
        # Every input has a column (FMPy warns of a missing one); `ay` feeds the online adaptation.
        names = ["vx", "vy", "yaw_rate", "ax", "ay", "delta_f"] + [f"omega_{w}" for w in WHEELS] + ["torque_driver", "mu"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time"] + names)
        for k in range(len(native) - 1):
            now, nxt = native[k], native[k + 1]
            # Measured at t_k; steering and driver torque are those of the period that starts.
            row = [now[n] for n in names]
            if measured:
                row[-3:] = [math.nan] * 3
            row[names.index("delta_f")] = nxt["delta_f"]
            row[names.index("torque_driver")] = nxt["torque_driver"]
            w.writerow([repr(now["t"])] + [repr(x) for x in row])
    dt = native[1]["t"] - native[0]["t"]
    stop = native[-2]["t"]
    res = simulate_fmu(
        ctrl_fmu,
        start_time=0.0,
        stop_time=stop,
        step_size=dt,
        output_interval=dt,
        input=read_csv(path),
        start_values=dict({"mode": 2, "config_file": config}, **({"inputs": 1} if measured else {})),
        output=[f"torque_add_{w}" for w in WHEELS]
        + ["status", "stability_index", "yaw_rate_ref"]
        + (list(ESTIMATES) if measured else []),
    )
    # The result at t_k+1 holds what the controller computed at t_k.
    worst = 0.0
    worst_est = {n: 0.0 for n in ESTIMATES}
    for r in res[1:]:
        k = int(round(r["time"] / dt))
        for w in WHEELS:
            worst = max(worst, abs(r[f"torque_add_{w}"] - native[k][f"torque_add_{w}"]))
        if measured:
            for n in ESTIMATES:
                worst_est[n] = max(worst_est[n], abs(r[n] - native[k][n]))
    report = {"rows": int(len(res)), "max_abs_torque_diff_nm": worst, "statuses": sorted(set(int(s) for s in res["status"]))}
    if measured:
        report["max_abs_estimate_diff"] = worst_est
    return report


def check_measured_description(ctrl_fmu):
    """The model description declares the `inputs` parameter (0 or 1) and the estimate outputs."""
    md = read_model_description(ctrl_fmu)
    by_name = {v.name: v for v in md.modelVariables}
    v = by_name.get("inputs")
    if v is None or v.type != "Integer" or v.causality != "parameter":
        fail("the controller FMU has no Integer parameter `inputs`")
    if (int(v.start), int(v.min), int(v.max)) != (0, 0, 1):
        fail(f"`inputs`: start {v.start}, min {v.min}, max {v.max}; expected 0, 0, 1")
    for n in list(ESTIMATES) + ["ay"]:
        if n not in by_name:
            fail(f"the controller FMU has no variable `{n}`")
    for n in ESTIMATES:
        if by_name[n].causality != "output":
            fail(f"`{n}` is not an output")


def main():
    args = sys.argv[1:]
    measured = args[:1] == ["--measured"]
    if measured:
        args = args[1:]
    if len(args) != 5:
        fail(__doc__)
    ctrl_fmu, plant_fmu, run_dir, config, work = args
    report = {"inputs": 1 if measured else 0}

    for f in (ctrl_fmu, plant_fmu):
        problems = validate_fmu(f)
        if problems:
            fail(f"validate_fmu({f}): {problems}")
    if measured:
        check_measured_description(ctrl_fmu)
    report["validate"] = "no problems"

    rows, summary = read_native(run_dir)
    native = native_series(rows)
    nat = indices(native)
    # The script's indices are the simulator's (Pγ aside, whose reference is the controller's here).
    for k in ("p_vy", "p_t", "p_kappa"):
        ref = summary["indices"][k]
        if abs(nat[k] - ref) > 1e-9 * max(1.0, abs(ref)):
            fail(f"native {k}: the script computes {nat[k]}, the summary says {ref}")

    if measured and not all(math.isfinite(r["vx_est"]) for r in native[1:]):
        fail("the native run has no estimates: run it with --estimation on")
    log, status = closed_loop(ctrl_fmu, plant_fmu, native, config, measured)
    fmu = indices(log)
    report["native"] = nat
    report["fmu"] = fmu
    report["controller_status_at_end"] = status
    report["max_abs_vy_diff_mps"] = max(abs(a["vy"] - b["vy"]) for a, b in zip(log, native))
    report["max_abs_yaw_rate_diff_radps"] = max(abs(a["yaw_rate"] - b["yaw_rate"]) for a, b in zip(log, native))
    for k in nat:
        if abs(fmu[k] - nat[k]) > 0.01 * abs(nat[k]) + 1e-9:
            fail(f"index {k}: FMUs {fmu[k]} vs native {nat[k]} differ by more than 1 %")
    if len(log) != len(native):
        fail(f"the co-simulation has {len(log)} samples, the native run {len(native)}")
    if measured:
        # The estimates of each step, against the native estimator's: within 1 % of their range,
        # as the indices above.
        diffs = {}
        for n in ESTIMATES:
            diffs[n] = max(abs(a[n] - b[n]) for a, b in zip(log[1:], native[1:]))
            scale = max(abs(b[n]) for b in native[1:])
            if not diffs[n] <= 0.01 * scale:
                fail(f"{n}: the FMU's estimates differ from the native run's by {diffs[n]} (scale {scale})")
        report["max_abs_estimate_diff"] = diffs

    report["simulate_fmu"] = open_loop(ctrl_fmu, native, config, work, measured)
    if report["simulate_fmu"]["max_abs_torque_diff_nm"] > 1.0:
        fail(f"simulate_fmu: torques differ from the native controller's: {report['simulate_fmu']}")
    if measured and report["simulate_fmu"]["statuses"] != [0]:
        fail(f"simulate_fmu: statuses other than 0 with inputs = 1: {report['simulate_fmu']}")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
