#!/usr/bin/env python3
"""The evsc controller FMU in closed loop with a vehicle model that is not evsc's.

    PYTHONDONTWRITEBYTECODE=1 python3 examples/independent_plant/run.py [--fmu FILE] [--out JSON]
        [--quick] [--jobs N] [--vehicle car|van] [--calibration calibrated|online] [--evsc PATH]
        [--controllers off,fixed,adaptive,esc]

The plant is CommonRoad's multi-body BMW 320i (`--vehicle car`) or VW Vanagon (`van`)
(`plant.py`); the controller is
`evsc_controller.fmu` (`evsc export-fmu`), stepped by FMPy once per control period Ts = 0.01 s:
the plant's true states of time t and the driver's commands for [t, t + Ts) are set as its
inputs, `fmi2DoStep(t, Ts)`, its four additional torques are added to the driver's torque on each
wheel over [t, t + Ts) (docs/fmu.md). The controller is told only the car's mass, inertia and
geometry. With `--calibration calibrated` (the default) it is first fitted to the car the way a
user onboards one: the bare car is driven through the calibration manoeuvres (ISO 4138 ramp steers,
ISO 7401 step steers at three speeds, a sine sweep; docs/calibration.md), the logs go to
`evsc calibrate`, and its parameter file is the FMU's `config_file`. With `online` there is no
calibration: the FMU adapts online from its defaults (and warns that it runs uncalibrated).
The tests (docs/independent-plant.md):

1. FMVSS 126 sine with dwell at 80 km/h, μ 0.9: A from the slowly increasing steer, then 1.5 A in
   steps of 0.5 A up to the greater of 6.5 A and 270° (300° at most), both directions; yaw-rate
   ratios at 1.00 s and 1.75 s after completion of steer, lateral displacement 1.07 s after the
   beginning of steer (runs ≥ 5 A), spins.
2. Do no harm: ISO 7401 step steers at 80 km/h to the angles that give 0.2 g and 0.4 g for the
   uncontrolled car: steady yaw-rate gain, steady sideslip and response time against `off`.
3. Wheels keep rolling: μ-split braking (0.9 left / 0.2 right, full demand from 80 km/h to
   standstill, a path-following driver) and μ-split acceleration (full demand from 20 to
   60 km/h): the longest stretch with a wheel beyond 0.2 slip at ≥ 15 km/h, stopping distance or
   time, largest sideslip.
4. Smooth at low speed: in the braking, the speed at which the controller's torque is back to 0
   and the change of sideslip and yaw rate after it.

`--quick` runs a reduced set for tests (3 FMVSS amplitudes to the left, the 0.2 g step steer,
μ-split braking from 50 km/h and acceleration to 35 km/h). Prints the results as Markdown tables
and writes every figure as JSON to `--out` (default: a new temporary folder). Exit status 0 when
everything ran (criteria may fail: they are results), 1 when a run could not be carried out,
3 when a package is missing.

Units: SI (m, s, N·m, rad) inside; the tables give degrees and km/h where the standards do.
"""

import argparse
import ctypes
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

try:
    import plant as P
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from vehiclemodels.utils.acceleration_constraints import acceleration_constraints
except ImportError as e:  # a clear message, not a traceback: CI installs these
    print(
        f"error: {e}. This example needs Python 3 with commonroad-vehicle-models and FMPy: "
        f"python3 -m pip install -r {os.path.join(HERE, 'requirements.txt')}",
        file=sys.stderr,
    )
    sys.exit(3)

G = P.G
WHEELS = P.WHEELS
TS = 0.01  # control period and communication step [s]
TORQUE_ADD_MAX = 600.0  # the FMU's limit of the additional torque per wheel [N·m] (its default)
CONTROLLERS = {"off": 0, "fixed": 1, "adaptive": 2, "esc": 3}
SPIN_BETA_DEG = 20.0  # |β| beyond this at vx > SPIN_MIN_SPEED counts as a spin (as evsc's bench)
SPIN_MIN_SPEED = 5.0  # [m/s]
AFTER_SPIN = 1.0  # a run goes on this long after a spin [s]
SLIP_LIMIT = 0.2  # wheel slip that counts as locking or spinning [-]
SLIP_MIN_SPEED = 15.0 / 3.6  # slip counts from this vehicle speed on [m/s]
SLIP_MAX_TIME = 0.1  # longest stretch allowed beyond SLIP_LIMIT [s]
HANDBACK_TORQUE = 1.0  # |ΔT| below this on every wheel counts as handed back [N·m]
BETA_MIN_SPEED = 5.0 / 3.6  # sideslip is judged from this speed up [m/s]
HANDBACK_BETA_SPEED = 0.5  # the hand-back's sideslip figures from this speed up [m/s]
FADE_SPEED = 3.0  # the controllers fade out below this speed (NMPC 3 → 1 m/s, esc 5 → 0.5 m/s) [m/s]

GAIN_TOLERANCE = 0.05  # do no harm: the steady yaw gain within ±5 % of the uncontrolled car's [-]

# FMVSS 126 (49 CFR 571.126): sine with dwell.
SINE_FREQUENCY = 0.7  # [Hz]
SINE_DWELL = 0.5  # [s]
SIS_RATE_DEG = 13.5  # slowly increasing steer [deg/s]
FMVSS_SPEED = 80.0 / 3.6  # [m/s]
T_BOS = 0.5  # beginning of steer [s]; the car coasts from t = 0

PV = P.vehicle_parameters()
QUARTER_CAR_MASS_RADIUS = PV.m * PV.R_w / 4.0  # per-wheel torque per m/s² of the whole car [N·m/(m/s²)]


# --- the controller FMU ---------------------------------------------------------------------


def _stderr_logger(component, instance, status, category, message):
    """FMU log messages go to stderr (stdout holds the tables)."""
    label = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status]
    print(f"[{label}] {instance.decode()}: {message.decode()}", file=sys.stderr)


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_stderr_logger)
_LIBC = ctypes.CDLL(None)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_LIBC.calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(_LIBC.free)
try:
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(CALLBACKS))
except Exception:  # the proxy only formats printf-style arguments; messages still arrive
    pass

FMU_INPUTS = ["vx", "vy", "yaw_rate", "ax", "delta_f"] + [f"omega_{w}" for w in WHEELS] + ["torque_driver", "mu"]
# With measured inputs the FMU also reads the lateral accelerometer and estimates Vx, Vy and μ itself.
FMU_INPUTS_MEASURED = FMU_INPUTS + ["ay"]
FMU_ESTIMATES = ["vx_est", "vy_est", "mu_est"]
ESTIMATE_MIN_SPEED = 5.0  # the estimates are judged from this speed up, as evsc's bench does [m/s]
VY_RMS_TARGET = 0.20  # the lateral-velocity error the estimator is to keep in every run [m/s RMS]
MU_STUCK_SHARE = 0.5  # μ̂ below this share of the road's μ at a run's end counts as stuck [-]


def accelerometers(o):
    """What body-fixed accelerometers read [m/s²]: the lateral one rolled with the body sees
    gravity, ay cos φ + g sin φ (φ > 0 rolls the right side down, outward in a left turn); the
    longitudinal one as the plant gives it (its outputs carry no pitch)."""
    phi = o["roll"]
    return o["ax"], o["ay"] * math.cos(phi) + G * math.sin(phi)


class ControllerFMU:
    """One instance of the controller FMU in co-simulation at communication step TS.

    `mode` 0 off, 1 fixed (controller B), 2 adaptive (controller A), 3 esc; the vehicle
    parameters are this car's (`plant.controller_parameters`); `config_file` a TOML file."""

    def __init__(self, unzip_dir, md, mode, config_file, name, learnt=None, measured=False):
        """Instantiates, sets the parameters and leaves initialization mode (raises on an error).
        `learnt`: an understeer gradient an earlier drive learnt, to start from (adapting on);
        `measured`: the FMU's measured inputs (`inputs` = 1: it estimates Vx, Vy and μ)."""
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        vr = self.vr
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(callbacks=CALLBACKS)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.setInteger([vr["mode"]], [mode])
        params = dict(P.controller_parameters(PV), Ts=TS, torque_add_max=TORQUE_ADD_MAX)
        self.fmu.setReal([vr[k] for k in params], list(params.values()))
        if config_file:
            self.fmu.setString([vr["config_file"]], [config_file])
        if learnt is not None:
            self.fmu.setReal([vr["understeer_gradient"]], [learnt])
            self.fmu.setInteger([vr["online"]], [1])
        if measured:
            self.fmu.setInteger([vr["inputs"]], [1])
        self.fmu.exitInitializationMode()
        self.measured = measured
        self._in = [vr[n] for n in (FMU_INPUTS_MEASURED if measured else FMU_INPUTS)]
        self._out = [vr[f"torque_add_{w}"] for w in WHEELS] + [vr["yaw_rate_ref"], vr["stability_index"]]
        self._est = [vr[n] for n in FMU_ESTIMATES]
        self._status = [vr["status"]]

    def step(self, t, inputs):
        """Sets `inputs` (values of FMU_INPUTS, SI) and runs fmi2DoStep(t, TS). Returns the four
        additional torques [N·m], the yaw-rate reference [rad/s], ξ and the status."""
        self.fmu.setReal(self._in, inputs)
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=TS)
        out = self.fmu.getReal(self._out)
        return out[:4], out[4], out[5], self.fmu.getInteger(self._status)[0]

    def estimates(self):
        """The estimator's Vx, Vy [m/s] and μ after the last step (measured inputs)."""
        return self.fmu.getReal(self._est)

    def understeer(self):
        """The understeer gradient the controller's reference uses now [rad/(m/s²)]."""
        return self.fmu.getReal([self.vr["understeer"]])[0]

    def close(self):
        """Ends the instance and unloads it."""
        self.fmu.terminate()
        self.fmu.freeInstance()


# --- the driver -----------------------------------------------------------------------------


class SpeedHold:
    """PI speed loop: the driver's torque per wheel [N·m] that holds `v_ref` [m/s] (gains in m/s²
    per m/s and per m; CommonRoad's model has no drag, so there is no feedforward)."""

    KP, KI = 2.0, 0.5

    def __init__(self, v_ref):
        """Holds `v_ref` [m/s]."""
        self.v_ref = v_ref
        self.integral = 0.0

    def __call__(self, vx):
        """One period at speed `vx` [m/s]: the torque per wheel [N·m]."""
        err = self.v_ref - vx
        self.integral += err * TS
        return QUARTER_CAR_MASS_RADIUS * (self.KP * err + self.KI * self.integral)


def full_demand(vx, braking):
    """The driver's full torque demand per wheel [N·m] at speed `vx` [m/s]: CommonRoad's own
    acceleration limit of this car (`parameters_vehicle2.longitudinal`: 11.5 m/s², above 7.3 m/s
    the power limit 11.5 · 7.3 / v when accelerating) as the same torque on all four wheels."""
    a = acceleration_constraints(vx, -1e9 if braking else 1e9, PV.longitudinal)
    return QUARTER_CAR_MASS_RADIUS * a


class LaneDriver:
    """A simple yaw-corrective driver that keeps the car on the line Y = 0 [m]: pure pursuit from
    the pose predicted over his own delay and lag (preview max(0.5 s · vx, 6 m), curvature
    2 e / d² to the aim point, road-wheel angle L κ), acting after a 0.12 s reaction delay through
    a 0.1 s first-order lag, handwheel rate ≤ 1000 °/s and angle ≤ 540°. Returns the handwheel
    angle [rad]."""

    DELAY, LAG, PREVIEW_TIME, PREVIEW_MIN = 0.12, 0.1, 0.5, 6.0
    MAX_RATE, MAX_ANGLE = math.radians(1000.0), math.radians(540.0)

    def __init__(self):
        """Straight ahead, the delay line empty."""
        self.wheelbase = PV.a + PV.b
        self.queue = [0.0] * round(self.DELAY / TS)
        self.handwheel = 0.0

    def __call__(self, o):
        """One period with the plant's outputs `o`: the handwheel angle [rad]."""
        tau = self.DELAY + self.LAG
        heading = o["psi"] + math.atan2(o["vy"], max(abs(o["vx"]), 0.1)) + 0.5 * o["yaw_rate"] * tau
        speed = math.hypot(o["vx"], o["vy"])
        px, py = o["x"] + speed * tau * math.cos(heading), o["y"] + speed * tau * math.sin(heading)
        psi = o["psi"] + o["yaw_rate"] * tau
        d = max(self.PREVIEW_TIME * abs(o["vx"]), self.PREVIEW_MIN)
        c, s = math.cos(psi), math.sin(psi)
        dx, dy = d * c, 0.0 - py  # aim point on Y = 0, d ahead along the heading
        lx, ly = dx * c + dy * s, -dx * s + dy * c
        want = self.wheelbase * 2.0 * ly / (lx * lx + ly * ly) * P.STEERING_RATIO
        self.queue.append(want)
        delayed = self.queue.pop(0)
        target = self.handwheel + (1.0 - math.exp(-TS / self.LAG)) * (delayed - self.handwheel)
        step = max(-self.MAX_RATE * TS, min(self.MAX_RATE * TS, target - self.handwheel))
        self.handwheel = max(-self.MAX_ANGLE, min(self.MAX_ANGLE, self.handwheel + step))
        return self.handwheel


def sine_with_dwell(t, amplitude):
    """FMVSS 126's handwheel angle [rad] at time `t` [s] for signed `amplitude` [rad] (the sign is
    the first steer's): 0.7 Hz sine from T_BOS, held 0.5 s at its second peak."""
    tau = t - T_BOS
    w = 2.0 * math.pi * SINE_FREQUENCY
    q3 = 0.75 / SINE_FREQUENCY
    if tau < 0.0:
        return 0.0
    if tau < q3:
        return amplitude * math.sin(w * tau)
    if tau < q3 + SINE_DWELL:
        return -amplitude
    if tau < 1.0 / SINE_FREQUENCY + SINE_DWELL:
        return amplitude * math.sin(w * (tau - SINE_DWELL))
    return 0.0


T_REVERSAL = T_BOS + 0.5 / SINE_FREQUENCY  # the steer's first zero crossing after its first peak
T_COS = T_BOS + 1.0 / SINE_FREQUENCY + SINE_DWELL  # completion of steer


# --- the closed loop ------------------------------------------------------------------------

LEARN_SPEED = 80.0 / 3.6  # the learning drive's speed [m/s]
LEARN_SWEEP = 60.0  # its sine sweep, 0.1 to 1 Hz [s], then straight for LEARN_STRAIGHT [s]
LEARN_STRAIGHT = 3.0


def learning_drive(controller):
    """Drives a new instance of the FMU in mode `controller` (uncalibrated, adapting online) 60 s
    of mixed steering — a sine sweep from 0.1 to 1 Hz at 80 km/h on μ 0.9, at the handwheel angle
    the car's linear bicycle gives for 0.3 g — then 3 s straight: what `evsc do-no-harm --learn`
    does on evsc's plant. Returns the understeer gradient it then uses (its `understeer` output)."""
    fmu = ControllerFMU(SETUP.unzip_dir, SETUP.md, CONTROLLERS[controller], SETUP.config_file, controller)
    plant = P.CommonRoadPlant(LEARN_SPEED, P.Road(0.9))
    hold = SpeedHold(LEARN_SPEED)
    amp = math.radians(bicycle_handwheel_deg(0.3, LEARN_SPEED))
    o = plant.outputs()
    n = round((LEARN_SWEEP + LEARN_STRAIGHT) / TS)
    for k in range(n):
        t = k * TS
        hw = amp * math.sin(2.0 * math.pi * (0.1 * t + 0.5 * 0.9 * t * t / LEARN_SWEEP)) if t < LEARN_SWEEP else 0.0
        td = hold(o["vx"])
        delta = hw / P.STEERING_RATIO
        inputs = [o["vx"], o["vy"], o["yaw_rate"], o["ax"], delta] + [o[f"omega_{w}"] for w in WHEELS]
        add, _, _, _ = fmu.step(t, inputs + [td, 0.9])
        add = [min(max(a, -TORQUE_ADD_MAX), TORQUE_ADD_MAX) if math.isfinite(a) else 0.0 for a in add]
        plant.step(TS, delta, [td + a for a in add])
        o = plant.outputs()
    kus = fmu.understeer()
    fmu.close()
    return {"controller": controller, "understeer": kus}


class Setup:
    """What every run needs: the extracted FMU, its model description and the config file."""

    def __init__(self, unzip_dir, config_file, learnt=None, measured=False):
        """The FMU extracted to `unzip_dir`, the TOML `config_file` every instance reads;
        `learnt`: per controller, the understeer gradient its learning drive left; `measured`:
        the FMU on measured inputs and the calibration logs with the accelerometers' readings."""
        self.unzip_dir = unzip_dir
        self.measured = measured
        self.md = read_model_description(os.path.join(unzip_dir, "modelDescription.xml"))
        self.config_file = config_file
        self.learnt = learnt or {}


SETUP = None  # set in each worker process


def closed_loop(controller, vx0, road, duration, handwheel, torque, stop=None):
    """Runs the plant from `vx0` [m/s] straight along +X on `road` for up to `duration` [s] with
    the controller FMU in mode `controller` (None: no FMU, the bare car). Each period the driver's
    `handwheel(t, outputs)` [rad] and `torque(t, outputs)` [N·m per wheel] are asked, the FMU is
    stepped, and its torques, clipped to ±TORQUE_ADD_MAX or as much as cancels the driver's
    torque, are added on each wheel. `stop(t, outputs)` may end the run early; a spin ends it
    AFTER_SPIN later. Returns (log, info): one sample per period (the state at its end, the
    commands over it) and the run's facts."""
    plant = P.CommonRoadPlant(vx0, road)
    fmu = None
    if controller is not None:
        fmu = ControllerFMU(SETUP.unzip_dir, SETUP.md, CONTROLLERS[controller], SETUP.config_file, controller,
                            SETUP.learnt.get(controller), SETUP.measured)
    o = plant.outputs()
    log = [dict(o, handwheel=0.0, torque_driver=0.0, status=0, yaw_rate_ref=0.0, xi=float("nan"),
                **{f"torque_add_{w}": 0.0 for w in WHEELS})]
    info = {"failure": None, "ended": None, "spun_at": None, "finite_torques": True, "status_counts": {},
            "max_abs_fmu_torque": 0.0, "beyond_range": 0}
    wall = time.time()
    try:
        for k in range(round(duration / TS)):
            t = k * TS
            hw = handwheel(t, o)
            td = torque(t, o)
            delta = hw / P.STEERING_RATIO
            add, yref, xi, status = [0.0] * 4, float("nan"), float("nan"), 0
            est = {}
            if fmu is not None:
                wheels = [o[f"omega_{w}"] for w in WHEELS]
                if fmu.measured:
                    # The states and μ are not read with measured inputs: NaN shows it.
                    ax_s, ay_s = accelerometers(o)
                    inputs = [math.nan, math.nan, o["yaw_rate"], ax_s, delta] + wheels + [td, math.nan, ay_s]
                else:
                    inputs = [o["vx"], o["vy"], o["yaw_rate"], o["ax"], delta] + wheels + [td, road.lowest()]
                add, yref, xi, status = fmu.step(t, inputs)
                if fmu.measured:
                    # Each estimate against the truth at the instant of the measurement it came from.
                    vx_e, vy_e, mu_e = fmu.estimates()
                    est = {"vx_est": vx_e, "vy_est": vy_e, "mu_est": mu_e, "vx_in": o["vx"], "vy_in": o["vy"],
                           "beta_in": o["beta"], "mu_road": road.lowest()}
                info["status_counts"][status] = info["status_counts"].get(status, 0) + 1
                if not all(math.isfinite(a) for a in add):
                    info["finite_torques"] = False
                lo, hi = min(-TORQUE_ADD_MAX, -td), max(TORQUE_ADD_MAX, -td)
                info["max_abs_fmu_torque"] = max([info["max_abs_fmu_torque"]] + [abs(a) for a in add])
                info["beyond_range"] += any(not lo - 1e-6 <= a <= hi + 1e-6 for a in add)
                add = [min(max(a, lo), hi) if math.isfinite(a) else 0.0 for a in add]
            plant.step(TS, delta, [td + a for a in add])
            o = plant.outputs()
            log.append(dict(o, handwheel=hw, torque_driver=td, status=status, yaw_rate_ref=yref, xi=xi,
                            **est, **{f"torque_add_{w}": a for w, a in zip(WHEELS, add)}))
            spinning = o["vx"] > SPIN_MIN_SPEED and abs(math.degrees(o["beta"])) > SPIN_BETA_DEG
            if info["spun_at"] is None and spinning:
                info["spun_at"] = o["t"]
            if info["spun_at"] is not None and o["t"] >= info["spun_at"] + AFTER_SPIN:
                break
            if o["vx"] < P.STANDSTILL or (stop is not None and stop(o["t"], o)):
                break
    except (ArithmeticError, ValueError) as e:
        # CommonRoad's slip divides by the wheel's ground speed, which its model clamps at 0: a car
        # going sideways or backwards after a spin leaves the model's range. After a spin that
        # ends the run (it would end soon anyway); before one it is a failure.
        why = f"the plant stopped at t = {plant.t:.2f} s, {plant.x[3] * 3.6:.0f} km/h: {type(e).__name__}: {e}"
        if info["spun_at"] is None:
            info["failure"] = why
        else:
            info["ended"] = why
    finally:
        if fmu is not None:
            fmu.close()
    info["wall_s"] = time.time() - wall
    info["sim_s"] = log[-1]["t"]
    info["min_tire_load_n"] = min(s["min_fz"] for s in log)
    info["lifted_s"] = TS * sum(s["min_fz"] < P.FZ_MIN for s in log[1:])
    return log, info


# --- figures --------------------------------------------------------------------------------


def value_at(log, t, key):
    """`key` linearly interpolated at time `t` [s]; None past the end of the log."""
    if not log or t > log[-1]["t"] + 1e-9:
        return None
    for a, b in zip(log, log[1:]):
        if b["t"] >= t - 1e-9:
            w = (t - a["t"]) / (b["t"] - a["t"])
            return a[key] + w * (b[key] - a[key])
    return log[0][key]


def mean_over(log, t0, t1, key):
    """Mean of `key` over the samples with t0 ≤ t ≤ t1 [s]."""
    v = [s[key] for s in log if t0 - 1e-9 <= s["t"] <= t1 + 1e-9]
    return sum(v) / len(v) if v else None


def longest_over(flags):
    """Longest uninterrupted run of True in `flags`, as a time [s] (each sample is one TS)."""
    run = best = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best * TS


def longest_wheel_slip(log):
    """Longest stretch [s] with a wheel's |slip ratio| > SLIP_LIMIT at vx ≥ SLIP_MIN_SPEED."""
    return longest_over(
        s["vx"] >= SLIP_MIN_SPEED and any(abs(s[f"slip_{w}"]) > SLIP_LIMIT for w in WHEELS) for s in log[1:]
    )


def max_abs_beta_deg(log):
    """Largest |β| [deg] at speeds ≥ BETA_MIN_SPEED (below, vy/vx says nothing)."""
    return max((abs(math.degrees(s["beta"])) for s in log if s["vx"] >= BETA_MIN_SPEED), default=0.0)


def torque_facts(log, info):
    """The controller's torque figures of a run: largest |ΔT| applied [N·m], largest |ΔT| the FMU
    returned [N·m], the periods in which it returned one outside ±TORQUE_ADD_MAX-or-cancel-the-
    driver (clipped), whether they stayed finite, and how often each status came."""
    return {
        "max_abs_torque_add_nm": max(abs(s[f"torque_add_{w}"]) for s in log for w in WHEELS),
        "max_abs_fmu_torque_nm": info["max_abs_fmu_torque"],
        "min_tire_load_n": info["min_tire_load_n"],
        "time_wheel_lifted_s": info["lifted_s"],
        "periods_beyond_torque_range": info["beyond_range"],
        "finite_torques": info["finite_torques"],
        "status_counts": {str(k): v for k, v in sorted(info["status_counts"].items())},
        **estimation_facts(log),
    }


def estimation_facts(log):
    """With measured inputs, the estimator's errors over the run's samples at Vx ≥
    ESTIMATE_MIN_SPEED: RMS of Vx, Vy and β, the largest |Vy| error, μ̂ at the last of them and its
    lowest value from the first second on, against the road's μ (the lower side). Empty with state
    inputs."""
    s = [e for e in log if "vy_est" in e and e["vx_in"] >= ESTIMATE_MIN_SPEED]
    if not s:
        return {}

    def rms(f):
        return math.sqrt(sum(f(e) ** 2 for e in s) / len(s))

    # A sample's time is the end of its period: the estimate is of the measurement one TS before.
    late = [e["mu_est"] for e in s if e["t"] - TS >= 1.0] or [s[-1]["mu_est"]]
    return {"estimation": {
        "samples": len(s),
        "vx_rms_mps": rms(lambda e: e["vx_est"] - e["vx_in"]),
        "vy_rms_mps": rms(lambda e: e["vy_est"] - e["vy_in"]),
        "vy_max_abs_mps": max(abs(e["vy_est"] - e["vy_in"]) for e in s),
        "beta_rms_deg": math.degrees(rms(lambda e: math.atan2(e["vy_est"], max(e["vx_est"], 0.1)) - e["beta_in"])),
        "mu_road": s[-1]["mu_road"],
        "mu_est_end": s[-1]["mu_est"],
        "mu_est_min_after_1s": min(late) if all(math.isfinite(m) for m in late) else math.nan,
    }}


# --- the tests ------------------------------------------------------------------------------


def slowly_increasing_steer(sign):
    """FMVSS 126 S7.6 in one direction (`sign` +1 counter-clockwise): 80 km/h held, handwheel at
    13.5 °/s until 0.5 g (or the lateral acceleration falls back); A [deg] is the handwheel angle
    at 0.3 g on the regression line of |ay| [g] over |handwheel| [deg] through the samples between
    0.1 g and 0.375 g."""
    hold = SpeedHold(FMVSS_SPEED)
    peak = [0.0]

    def stop(t, o):
        """Past 0.5 g, or the lateral acceleration falling back from its peak."""
        g = abs(o["ay"]) / G
        peak[0] = max(peak[0], g)
        return g >= 0.5 or g < 0.9 * peak[0]

    log, info = closed_loop(
        None, FMVSS_SPEED, P.Road(0.9), 45.0,
        lambda t, o: sign * math.radians(SIS_RATE_DEG) * t, lambda t, o: hold(o["vx"]), stop,
    )
    pts = [(abs(math.degrees(s["handwheel"])), abs(s["ay"]) / G) for s in log[1:]]
    fit = [(x, y) for x, y in pts if 0.1 <= y <= 0.375]
    n = len(fit)
    mx, my = sum(p[0] for p in fit) / n, sum(p[1] for p in fit) / n
    b = sum((x - mx) * (y - my) for x, y in fit) / sum((x - mx) ** 2 for x, _ in fit)
    a = my - b * mx
    return {"sign": sign, "a_deg": (0.3 - a) / b, "slope_g_per_deg": b, "max_ay_g": max(p[1] for p in pts),
            "samples": n, "wall_s": info["wall_s"]}


def step_steer_run(controller, hw_deg, duration=5.0):
    """ISO 7401 step steer at 80 km/h held, μ 0.9: the handwheel turned at 400 °/s from 1 s to
    `hw_deg`. Figures: steady yaw rate, lateral acceleration and sideslip (means over the last
    second), yaw-rate gain [1/s per handwheel rad], response time [s] from 50 % of the handwheel
    step to 90 % of the steady yaw rate."""
    hold = SpeedHold(FMVSS_SPEED)
    rate, t0 = math.radians(400.0), 1.0
    hw = math.radians(hw_deg)
    log, info = closed_loop(
        controller, FMVSS_SPEED, P.Road(0.9), duration,
        lambda t, o: math.copysign(min(max(t - t0, 0.0) * rate, abs(hw)), hw), lambda t, o: hold(o["vx"]),
    )
    end = log[-1]["t"]
    r_ss = mean_over(log, end - 1.0, end, "yaw_rate")
    ay_ss = mean_over(log, end - 1.0, end, "ay")
    beta_ss = mean_over(log, end - 1.0, end, "beta")
    v_ss = mean_over(log, end - 1.0, end, "vx")
    ref_ss = mean_over(log, end - 1.0, end, "yaw_rate_ref")  # the controller's reference (NaN without one)
    t50 = t0 + 0.5 * abs(hw) / rate
    t90 = None
    for a, b in zip(log, log[1:]):  # first upward crossing of 90 % of the steady yaw rate
        ya, yb = (math.copysign(1.0, hw) * s["yaw_rate"] for s in (a, b))
        if yb >= 0.9 * abs(r_ss):
            t90 = b["t"] if yb == ya else a["t"] + (0.9 * abs(r_ss) - ya) / (yb - ya) * (b["t"] - a["t"])
            break
    spread = max(abs(s["yaw_rate"] - r_ss) for s in log if s["t"] >= end - 1.0)
    res = {
        "controller": controller,
        "handwheel_deg": hw_deg,
        "completed": info["failure"] is None and info["spun_at"] is None and end >= duration - 1e-6,
        "failure": info["failure"],
        "spun": info["spun_at"] is not None,
        "steady_yaw_rate_radps": r_ss,
        "steady_yaw_rate_ref_radps": None if ref_ss is None or math.isnan(ref_ss) else ref_ss,
        "steady_ay_g": ay_ss / G,
        "steady_beta_deg": math.degrees(beta_ss),
        "steady_speed_mps": v_ss,
        "settled": spread <= 0.02 * abs(r_ss),
        "yaw_gain_per_s": r_ss / hw,
        "response_time_s": None if t90 is None else t90 - t50,
        "wall_s": info["wall_s"],
    }
    if controller is not None:
        res.update(torque_facts(log, info))
    return res


def find_step_angle(target_g):
    """The handwheel angle [deg] that gives `target_g` [g] in steady state for the bare car at
    80 km/h, μ 0.9 (secant steps on step steers to 0.5 %), with that steady turn's figures and
    the understeer gradient it shows, Kus = (δ − L γ / V) / ay [rad/(m/s²)]."""
    bike = P.bicycle(PV)
    v = FMVSS_SPEED
    hw = math.degrees(P.STEERING_RATIO * (bike["wheelbase"] + bike["kus"] * v * v) * target_g * G / (v * v))
    prev = None
    for _ in range(8):
        r = step_steer_run(None, hw)
        g = r["steady_ay_g"]
        if abs(g - target_g) <= 0.005 * target_g:
            break
        slope = g / hw if prev is None else (g - prev[1]) / (hw - prev[0])
        prev = (hw, g)
        hw = hw + (target_g - g) / slope
    delta = math.radians(hw) / P.STEERING_RATIO
    kus = (delta - bike["wheelbase"] * r["steady_yaw_rate_radps"] / r["steady_speed_mps"]) / (g * G)
    return {"target_g": target_g, "handwheel_deg": hw, "steady": r, "kus": kus}


def sine_dwell_run(controller, amp_deg, sign, a_deg):
    """One FMVSS 126 sine with dwell from 80 km/h coasting, μ 0.9, amplitude `amp_deg` [deg] to the
    side `sign` (+1 left) first. Figures: peak yaw rate after the reversal, the yaw-rate ratios at
    completion of steer + 1.00 s and + 1.75 s, lateral displacement [m] 1.07 s after the
    beginning of steer (positive towards the first steer), spin."""
    amp = sign * math.radians(amp_deg)
    log, info = closed_loop(
        controller, FMVSS_SPEED, P.Road(0.9), T_COS + 1.75 + 0.05,
        lambda t, o: sine_with_dwell(t, amp), lambda t, o: 0.0,
    )
    peak = max((-sign * s["yaw_rate"] for s in log if T_REVERSAL <= s["t"] <= T_COS + 1.0 + 1e-9), default=None)
    spun = info["spun_at"] is not None
    ratio = {}
    for dt in (1.0, 1.75):
        r = value_at(log, T_COS + dt, "yaw_rate")
        ratio[dt] = None if spun or r is None or not peak or peak <= 0 else -sign * r / peak
    disp = None
    t1 = T_BOS + 1.07
    if value_at(log, t1, "x") is not None:
        x0, y0, p0 = (value_at(log, T_BOS, k) for k in ("x", "y", "psi"))
        x1, y1 = value_at(log, t1, "x"), value_at(log, t1, "y")
        disp = sign * (-(x1 - x0) * math.sin(p0) + (y1 - y0) * math.cos(p0))
    res = {
        "controller": controller,
        "amplitude_deg": amp_deg,
        "amplitude_a": amp_deg / a_deg,
        "direction": "left" if sign > 0 else "right",
        "spun": spun,
        "spun_at_s": info["spun_at"],
        "failure": info["failure"],
        "ended": info["ended"],
        "peak_yaw_rate_radps": peak,
        "ratio_1_00": ratio[1.0],
        "ratio_1_75": ratio[1.75],
        "lateral_displacement_m": disp,
        "max_abs_beta_deg": max_abs_beta_deg(log),
        "wall_s": info["wall_s"],
    }
    res.update(torque_facts(log, info))
    return res


def mu_split_braking_run(controller, v0_kmh):
    """μ-split braking: 0.9 left / 0.2 right of the line Y = 0 the car drives on, speed held to
    0.5 s, then the driver's full demand on all four wheels until standstill (vx < 0.1 m/s); the
    path-following `LaneDriver` steers. Figures: stopping distance [m] from the start of braking,
    largest |β| [deg], longest stretch with a wheel beyond 0.2 slip at ≥ 15 km/h [s], and the
    hand-back: the speed at which the controller's torque is back to 0 for good and the change of
    β and yaw rate after it (down to 5 km/h)."""
    v0 = v0_kmh / 3.6
    hold, driver, t_brake = SpeedHold(v0), LaneDriver(), 0.5
    log, info = closed_loop(
        controller, v0, P.Road(0.9, 0.2), 30.0,
        lambda t, o: driver(o), lambda t, o: hold(o["vx"]) if t < t_brake else full_demand(o["vx"], True),
    )
    start = next(s for s in log if s["t"] >= t_brake - 1e-9)
    res = {
        "controller": controller,
        "v0_kmh": v0_kmh,
        "completed": info["failure"] is None and log[-1]["vx"] < P.STANDSTILL,
        "failure": info["failure"],
        "spun": info["spun_at"] is not None,
        "ended": info["ended"],
        "stopping_distance_m": log[-1]["x"] - start["x"] if log[-1]["vx"] < P.STANDSTILL else None,
        "stopping_time_s": log[-1]["t"] - t_brake if log[-1]["vx"] < P.STANDSTILL else None,
        "max_abs_beta_deg": max_abs_beta_deg(log),
        "max_abs_yaw_rate_radps": max(abs(s["yaw_rate"]) for s in log),
        "max_abs_lateral_deviation_m": max(abs(s["y"]) for s in log),
        "max_abs_handwheel_deg": max(abs(math.degrees(s["handwheel"])) for s in log),
        "longest_slip_over_0_2_s": longest_wheel_slip(log),
        "wall_s": info["wall_s"],
    }
    res.update(torque_facts(log, info))
    res.update(handback(log))
    return res


def handback(log):
    """When the controller hands back at the end of the braking: the first sample after which
    every |ΔT| stays below HANDBACK_TORQUE, the speed there [km/h] and the largest |ΔT| just
    before [N·m]; from there to standstill the largest change of lateral speed [m/s], yaw rate
    [rad/s] and heading [deg], and of β [deg] while vx ≥ HANDBACK_BETA_SPEED (below it β =
    atan(vy/vx) grows as vx → 0 even with vy constant); the largest period-to-period step of the
    yaw rate in the 0.5 s around it [rad/s]; and, over the controllers' fade-out region below
    FADE_SPEED, the largest |yaw rate| [rad/s] and the heading change to standstill [deg]."""
    low = [s for s in log if s["vx"] < FADE_SPEED and s["t"] > 0.0]
    res = {
        "handback_kmh": None, "last_torque_nm": None, "beta_change_after_handback_deg": None,
        "vy_change_after_handback_mps": None, "yaw_rate_change_after_handback_radps": None,
        "heading_change_after_handback_deg": None, "yaw_rate_step_at_handback_radps": None,
        "max_abs_yaw_rate_below_fade_radps": max((abs(s["yaw_rate"]) for s in low), default=None),
        "heading_change_below_fade_deg":
            max((abs(math.degrees(s["psi"] - low[0]["psi"])) for s in low), default=None),
    }
    active = [i for i, s in enumerate(log) if any(abs(s[f"torque_add_{w}"]) >= HANDBACK_TORQUE for w in WHEELS)]
    if not active or active[-1] + 1 >= len(log):
        return res  # never active, or active to the end
    i = active[-1] + 1
    h = log[i]
    after = log[i:]
    judged = [s for s in after if s["vx"] >= HANDBACK_BETA_SPEED]
    around = [s for s in log if abs(s["t"] - h["t"]) <= 0.25]
    res.update({
        "handback_kmh": h["vx"] * 3.6,
        "handback_t_s": h["t"],
        "last_torque_nm": max(abs(log[i - 1][f"torque_add_{w}"]) for w in WHEELS),
        "beta_change_after_handback_deg":
            max((abs(math.degrees(s["beta"] - h["beta"])) for s in judged), default=None),
        "vy_change_after_handback_mps": max(abs(s["vy"] - h["vy"]) for s in after),
        "yaw_rate_change_after_handback_radps": max(abs(s["yaw_rate"] - h["yaw_rate"]) for s in after),
        "heading_change_after_handback_deg": max(abs(math.degrees(s["psi"] - h["psi"])) for s in after),
        "yaw_rate_step_at_handback_radps":
            max((abs(b["yaw_rate"] - a["yaw_rate"]) for a, b in zip(around, around[1:])), default=None),
    })
    return res


def mu_split_accel_run(controller, v1_kmh):
    """μ-split acceleration: 0.9 left / 0.2 right, from 20 km/h held to 0.5 s, then the driver's
    full demand on all four wheels until `v1_kmh`; the `LaneDriver` steers. Figures: time to
    `v1_kmh` [s], largest |β| [deg], longest wheel slip beyond 0.2 at ≥ 15 km/h [s]."""
    v0, v1 = 20.0 / 3.6, v1_kmh / 3.6
    hold, driver, t_go = SpeedHold(v0), LaneDriver(), 0.5
    log, info = closed_loop(
        controller, v0, P.Road(0.9, 0.2), 30.0,
        lambda t, o: driver(o), lambda t, o: hold(o["vx"]) if t < t_go else full_demand(o["vx"], False),
        stop=lambda t, o: o["vx"] >= v1,
    )
    res = {
        "controller": controller,
        "v1_kmh": v1_kmh,
        "completed": info["failure"] is None and log[-1]["vx"] >= v1,
        "failure": info["failure"],
        "spun": info["spun_at"] is not None,
        "ended": info["ended"],
        "time_to_target_s": log[-1]["t"] - t_go if log[-1]["vx"] >= v1 else None,
        "max_abs_beta_deg": max_abs_beta_deg(log),
        "max_abs_lateral_deviation_m": max(abs(s["y"]) for s in log),
        "longest_slip_over_0_2_s": longest_wheel_slip(log),
        "wall_s": info["wall_s"],
    }
    res.update(torque_facts(log, info))
    return res


# --- the calibration (the way a user onboards a car: docs/calibration.md) ------------------

CAL_LEAD = 2.0  # straight running before each manoeuvre [s] (the sensor offsets)
CAL_MU = 1.0  # a dry road
CAL_COLUMNS = ["t_s", "handwheel_rad", "yaw_rate_radps", "ax_mps2", "ay_mps2", "vx_mps", "vy_mps"] + [
    f"omega_{w}_radps" for w in WHEELS
]


def bicycle_handwheel_deg(ay_g, vx):
    """The handwheel angle [deg] of a steady turn at `ay_g` [g] and `vx` [m/s] by this car's
    linear bicycle: where a test driver starts."""
    bike = P.bicycle(PV)
    return math.degrees(P.STEERING_RATIO * (bike["wheelbase"] + bike["kus"] * vx * vx) * ay_g * G / (vx * vx))


def calibration_manoeuvres():
    """(name, kind, km/h, value, sign) of the standard log set, as `evsc calibrate --drive` drives
    it: ramp steers at 80 km/h, 4 °/s up to 0.5 g and held 3 s; step steers to 0.3 g at 50, 80 and
    110 km/h; a sine sweep at 80 km/h, 0.1 to 2 Hz in 25 s at the angle of 0.25 g; left and right."""
    out = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        out.append((f"ramp-steer-80-{side}", "ramp", 80.0, 2.0 * bicycle_handwheel_deg(0.6, 80.0 / 3.6), sign))
        for kmh in (50.0, 80.0, 110.0):
            out.append((f"step-steer-{kmh:.0f}-{side}", "step", kmh, bicycle_handwheel_deg(0.3, kmh / 3.6), sign))
    out.append(("sine-sweep-80", "sweep", 80.0, bicycle_handwheel_deg(0.25, 80.0 / 3.6), 1.0))
    return out


def calibration_run(name, kind, kmh, value_deg, sign, folder):
    """Drives the bare car through one calibration manoeuvre at `kmh` held, on a dry road, and
    writes its log `folder/name.csv` in the columns evsc calibrate reads (the plant's exact
    signals: CommonRoad has no sensor models; with measured inputs the accelerometers' readings,
    gravity through the body's roll included). Returns the log's path and the largest |ay| [g]."""
    v = kmh / 3.6
    hold = SpeedHold(v)
    stop = None
    if kind == "ramp":
        state = {"hw": 0.0, "held": None}
        rate = math.radians(4.0)

        def hw(t, o):
            if state["held"] is None:
                state["hw"] = sign * rate * max(t - CAL_LEAD, 0.0)
                if abs(o["ay"]) >= 0.5 * G or abs(state["hw"]) >= math.radians(value_deg):
                    state["held"] = t
            return state["hw"]

        stop = lambda t, o: state["held"] is not None and t >= state["held"] + 3.0  # noqa: E731
        duration = CAL_LEAD + value_deg / 4.0 + 3.5
    elif kind == "step":
        rate, amp = math.radians(400.0), math.radians(value_deg)

        def hw(t, o):
            return sign * min(max(t - CAL_LEAD, 0.0) * rate, amp)

        duration = CAL_LEAD + 4.0
    else:
        f0, f1, length, amp = 0.1, 2.0, 25.0, math.radians(value_deg)

        def hw(t, o):
            tau = t - CAL_LEAD
            if tau <= 0.0 or tau >= length:
                return 0.0
            return sign * amp * math.sin(2.0 * math.pi * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / length))

        duration = CAL_LEAD + length + 2.0
    log, info = closed_loop(None, v, P.Road(CAL_MU), duration, hw, lambda t, o: hold(o["vx"]), stop=stop)
    if info["failure"]:
        return {"name": name, "failure": info["failure"]}
    path = os.path.join(folder, f"{name}.csv")
    with open(path, "w") as f:
        f.write(",".join(CAL_COLUMNS) + "\n")
        for s_ in log:
            ax, ay = accelerometers(s_) if SETUP.measured else (s_["ax"], s_["ay"])
            row = [s_["t"], s_["handwheel"], s_["yaw_rate"], ax, ay, s_["vx"], s_["vy"]]
            row += [s_[f"omega_{w}"] for w in WHEELS]
            f.write(",".join(repr(float(x)) for x in row) + "\n")
    return {"name": name, "path": path, "failure": None, "max_ay_g": max(abs(s_["ay"]) for s_ in log) / G}


def declared_car(path):
    """Writes the declared car (what the FMU is also given as parameters) as a parameter file for
    `evsc calibrate --params`: mass, inertias and geometry, the steering ratio, the torque limit,
    and a deterministic upper layer (`[upper] max_time`) that the calibration's file inherits."""
    c = P.controller_parameters(PV)
    text = (
        "# The car the controller is told (CommonRoad's parameters), for evsc calibrate.\n[vehicle]\n"
        f"mass = {c['m']!r}\nyaw_inertia = {c['Iz']!r}\nlf = {c['lf']!r}\nlr = {c['lr']!r}\n"
        f"track = {c['track']!r}\nwidth = {max(c['track'] + 0.2, 1.725)!r}\ncg_height = {c['h_cg']!r}\n"
        f"wheel_radius = {c['r_wheel']!r}\nwheel_inertia = {c['I_wheel']!r}\n"
        f"steering_ratio = {P.STEERING_RATIO!r}\ntorque_add_max = {TORQUE_ADD_MAX!r}\n\n"
        "[upper]\n# The same result on any machine: no wall-clock cap on the solver.\nmax_time = 1.0\n"
    )
    with open(path, "w") as f:
        f.write(text)
    return path


def calibrate(evsc, work, jobs, decl):
    """The calibration: drives the manoeuvres, runs `evsc calibrate` on their logs over the
    declared car `decl` (a parameter file); returns (the parameter file's path, its text, evsc's
    report, the logs' facts)."""
    folder = os.path.join(work, "logs")
    os.makedirs(folder, exist_ok=True)
    runs = run_all([("cal", m + (folder,)) for m in calibration_manoeuvres()], jobs)
    failed = [r for r in runs if r["failure"]]
    if failed:
        raise RuntimeError(f"calibration manoeuvre {failed[0]['name']}: {failed[0]['failure']}")
    out = os.path.join(work, "car.toml")
    import subprocess

    cmd = [evsc, "calibrate"] + [r["path"] for r in runs] + ["--params", decl, "--out", out]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"evsc calibrate failed: {done.stderr.strip()}")
    with open(out) as f:
        text = f.read()
    logs = [{"name": r["name"], "max_ay_g": r["max_ay_g"]} for r in runs]
    return out, text, done.stdout, logs


def find_evsc(given):
    """The evsc binary: `given`, else $EVSC_BIN, else `evsc` on the PATH, else this repository's
    build (release, then debug)."""
    root = os.path.join(HERE, "..", "..", "target")
    for c in [given, os.environ.get("EVSC_BIN"), shutil.which("evsc"),
              os.path.join(root, "release", "evsc"), os.path.join(root, "debug", "evsc")]:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return os.path.abspath(c)
    return None


# --- running them ---------------------------------------------------------------------------

TASKS = {
    "sis": slowly_increasing_steer,
    "find_step": find_step_angle,
    "step": step_steer_run,
    "sine": sine_dwell_run,
    "split_brake": mu_split_braking_run,
    "split_accel": mu_split_accel_run,
    "cal": calibration_run,
    "learn": learning_drive,
}


def _init_worker(unzip_dir, config_file, learnt, measured):
    """Each worker process's `SETUP`."""
    global SETUP
    SETUP = Setup(unzip_dir, config_file, learnt, measured)


def _run_task(task):
    """Runs one (kind, args) task of TASKS; returns its figures."""
    kind, args = task
    return TASKS[kind](*args)


def run_all(tasks, jobs):
    """Runs (kind, args) tasks on `jobs` processes, results in order."""
    if jobs <= 1:
        return [_run_task(t) for t in tasks]
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(jobs, initializer=_init_worker, initargs=(SETUP.unzip_dir, SETUP.config_file, SETUP.learnt, SETUP.measured)) as pool:
        return pool.map(_run_task, tasks, chunksize=1)


def fmvss_amplitudes(a_deg, quick):
    """The series' amplitudes [deg]: 1.5 A in 0.5 A steps to the greater of 6.5 A and 270°
    (FMVSS 126 S7.9; 300° where 6.5 A exceeds it). Quick: 1.5 A, 5 A and 6.5 A."""
    if quick:
        return [1.5 * a_deg, 5.0 * a_deg, 6.5 * a_deg]
    final = 300.0 if 6.5 * a_deg > 300.0 else max(6.5 * a_deg, 270.0)
    amps, k = [], 3
    while 0.5 * k * a_deg < final - 1e-9:
        amps.append(0.5 * k * a_deg)
        k += 1
    return amps + [final]


def fmvss_summary(runs, a_deg):
    """Per controller: worst ratios, smallest displacement at ≥ 5 A, spins and the verdict."""
    r100 = [r["ratio_1_00"] for r in runs]
    r175 = [r["ratio_1_75"] for r in runs]
    disp = [r["lateral_displacement_m"] for r in runs if r["amplitude_a"] >= 5.0 - 1e-9]
    spins = sum(r["spun"] for r in runs)
    measurable = all(v is not None for v in r100 + r175)
    worst100 = max((v for v in r100 if v is not None), default=None)
    worst175 = max((v for v in r175 if v is not None), default=None)
    min_disp = min((d for d in disp if d is not None), default=None)
    ok = (
        spins == 0 and measurable and worst100 <= 0.35 and worst175 <= 0.20
        and (not disp or (min_disp is not None and min_disp >= 1.83))
    )
    spun = [r["amplitude_a"] for r in runs if r["spun"]]
    return {
        "runs": len(runs),
        "spins": spins,
        "first_spin_a": min(spun, default=None),
        "max_abs_beta_deg": max(r["max_abs_beta_deg"] for r in runs),
        "runs_with_wheel_lifted": sum(r["time_wheel_lifted_s"] > 0 for r in runs),
        "first_lift_a": min((r["amplitude_a"] for r in runs if r["time_wheel_lifted_s"] > 0), default=None),
        "longest_wheel_lift_s": max(r["time_wheel_lifted_s"] for r in runs),
        "min_tire_load_n": min(r["min_tire_load_n"] for r in runs),
        "worst_ratio_1_00": worst100,
        "worst_ratio_1_75": worst175,
        "min_lateral_displacement_m": min_disp,
        "failures": [r["failure"] for r in runs if r["failure"]],
        "pass": ok,
    }


def do_no_harm(run, off):
    """The step-steer criteria against the uncontrolled car: gain within ±5 %, |β| at most 0.5°
    more, response time at most 10 % longer."""
    gain_ok = abs(run["yaw_gain_per_s"] / off["yaw_gain_per_s"] - 1.0) <= GAIN_TOLERANCE
    beta_ok = abs(run["steady_beta_deg"]) <= abs(off["steady_beta_deg"]) + 0.5
    rt, rt0 = run["response_time_s"], off["response_time_s"]
    rt_ok = rt is not None and rt0 is not None and rt <= 1.1 * rt0
    return {"gain_ok": gain_ok, "beta_ok": beta_ok, "response_ok": rt_ok,
            "pass": gain_ok and beta_ok and rt_ok and run["completed"]}


def fmt(v, spec=".2f", none="–"):
    """A number for the tables, '–' for none."""
    return none if v is None else format(v, spec)


def markdown(res, controllers):
    """The results as Markdown tables: one row per test figure, one column per controller."""
    lines = []
    table_head = ["", "| test | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]

    def row(name, f):
        """One table row: `f(controller)` for each column."""
        lines.append(f"| {name} | " + " | ".join(f(c) for c in controllers) + " |")

    def mark(ok):
        """PASS or FAIL."""
        return "PASS" if ok else "FAIL"

    def slip_cell(run):
        """The wheel-slip criterion: verdict and the longest stretch beyond 0.2."""
        t = run["longest_slip_over_0_2_s"]
        return f"{mark(t <= SLIP_MAX_TIME + 1e-9)} {t:.2f} s"

    def beta_cell(run):
        """Largest |β| [deg], marked when the car spun."""
        return fmt(run["max_abs_beta_deg"], ".1f") + "°" + (" spun" if run["spun"] else "")

    fm = res["fmvss126"]
    amps = fm["amplitudes_deg"]
    lines.append(f"FMVSS 126 sine with dwell, 80 km/h, μ 0.9: A = {fm['a_deg']:.2f}° handwheel ({len(amps)} "
                 f"amplitudes {amps[0]:.1f}°–{amps[-1]:.1f}°, {', '.join(fm['directions'])})")
    lines += table_head
    s = fm["summary"]

    def spins(c):
        """Spun runs of the series and the smallest amplitude that spun."""
        first = s[c]["first_spin_a"]
        return f"{s[c]['spins']} / {s[c]['runs']}" + ("" if first is None else f", from {first:.1f} A")

    def lifted(c):
        """Runs with a lifted wheel, from which amplitude, the longest lift."""
        first = s[c]["first_lift_a"]
        more = "" if first is None else f" (from {first:.1f} A; {s[c]['longest_wheel_lift_s']:.2f} s)"
        return f"{s[c]['runs_with_wheel_lifted']}" + more

    def spun_mark(c):
        """A note that spun runs have no ratio."""
        return " (+spun)" if s[c]["spins"] else ""

    row("verdict", lambda c: mark(s[c]["pass"]))
    row("spins (of runs)", spins)
    row("max |β| of the series", lambda c: fmt(s[c]["max_abs_beta_deg"], ".1f") + "°")
    row("runs with a wheel lifted (from; longest)", lifted)
    row("worst yaw ratio 1.00 s (≤ 0.35)", lambda c: fmt(s[c]["worst_ratio_1_00"]) + spun_mark(c))
    row("worst yaw ratio 1.75 s (≤ 0.20)", lambda c: fmt(s[c]["worst_ratio_1_75"]) + spun_mark(c))
    row("min lateral displacement ≥ 5 A (≥ 1.83 m)", lambda c: fmt(s[c]["min_lateral_displacement_m"]) + " m")

    lines += ["", "Step steer (ISO 7401), 80 km/h, μ 0.9, do no harm against off (gain ±5 %, "
              "|β| ≤ off + 0.5°, response ≤ 1.1 × off)"] + table_head
    for lvl in res["step_steer"]["levels"]:
        runs = lvl["runs"]
        g = f"{lvl['target_g']:.1f} g ({lvl['handwheel_deg']:.1f}°)"
        row(f"{g} verdict", lambda c: "–" if c == "off" else mark(runs[c]["do_no_harm"]["pass"]))
        row(f"{g} yaw gain [1/s]", lambda c: fmt(runs[c]["yaw_gain_per_s"], ".3f"))
        row(f"{g} steady β [°]", lambda c: fmt(runs[c]["steady_beta_deg"], ".2f"))
        row(f"{g} response time [s]", lambda c: fmt(runs[c]["response_time_s"], ".3f"))

    b = res["mu_split_braking"]
    runs = b["runs"]
    lines += ["", f"μ-split braking 0.9 / 0.2 from {b['v0_kmh']:.0f} km/h to standstill, full demand "
              f"({b['torque_driver_nm']:.0f} N·m per wheel), path-following driver"] + table_head

    def stopping(c):
        """Stopping distance, or why there is none."""
        return fmt(runs[c]["stopping_distance_m"], ".1f") + " m" + (
            " (spun; the model left its range)" if runs[c]["ended"] else "")

    def torque_back(c):
        """Speed of the hand-back and the largest |ΔT| just before."""
        last = runs[c]["last_torque_nm"]
        return fmt(runs[c]["handback_kmh"], ".1f") + " km/h" + ("" if last is None else f" ({last:.0f} N·m)")

    def changes(c):
        """Lateral-speed and yaw-rate change after the hand-back."""
        r = runs[c]
        return (fmt(r["vy_change_after_handback_mps"], ".3f") + " m/s / "
                + fmt(r["yaw_rate_change_after_handback_radps"], ".3f") + " rad/s")

    def fade(c):
        """Largest yaw rate and heading change below FADE_SPEED."""
        r = runs[c]
        return (fmt(r["max_abs_yaw_rate_below_fade_radps"], ".3f") + " rad/s, "
                + fmt(r["heading_change_below_fade_deg"], ".2f") + "°")

    row("longest slip > 0.2 at ≥ 15 km/h (≤ 0.1 s)", lambda c: slip_cell(runs[c]))
    row("stopping distance", stopping)
    row("max |β|", lambda c: beta_cell(runs[c]))
    row("max lateral deviation", lambda c: fmt(runs[c]["max_abs_lateral_deviation_m"], ".2f") + " m")
    row("max handwheel", lambda c: fmt(runs[c]["max_abs_handwheel_deg"], ".0f") + "°")
    row("torque back to 0 at (last |ΔT|)", torque_back)
    row("β change after hand-back (vx ≥ 0.5 m/s)",
        lambda c: fmt(runs[c]["beta_change_after_handback_deg"], ".2f") + "°")
    row("vy / yaw-rate change after hand-back", changes)
    row("largest yaw-rate step around hand-back",
        lambda c: fmt(runs[c]["yaw_rate_step_at_handback_radps"], ".4f") + " rad/s")
    row(f"below {FADE_SPEED * 3.6:.1f} km/h: max |yaw rate|, heading change", fade)

    a = res["mu_split_accel"]
    runs = a["runs"]
    lines += ["", f"μ-split acceleration 0.9 / 0.2 from 20 to {a['v1_kmh']:.0f} km/h, full demand, "
              "path-following driver"] + table_head
    row("longest slip > 0.2 at ≥ 15 km/h (≤ 0.1 s)", lambda c: slip_cell(runs[c]))
    row(f"time to {a['v1_kmh']:.0f} km/h", lambda c: fmt(runs[c]["time_to_target_s"], ".2f") + " s")
    row("max |β|", lambda c: beta_cell(runs[c]))
    row("max lateral deviation", lambda c: fmt(runs[c]["max_abs_lateral_deviation_m"], ".2f") + " m")

    est = res.get("estimation")
    if est:
        lines += ["", f"The FMU's estimates on measured inputs, every run at Vx ≥ {ESTIMATE_MIN_SPEED:.0f} m/s "
                  f"(targets: Vy error ≤ {VY_RMS_TARGET:.2f} m/s RMS in every run, no μ̂ stuck)"] + table_head
        # A controller without a judged run (all spun, or none with estimates) gets dashes.
        def e(c, k, spec=None):
            v = est.get(c, {}).get(k)
            return fmt(v, spec) if spec else ("–" if v is None else str(v))

        row("runs judged (spun, left out)", lambda c: f"{e(c, 'runs')} ({e(c, 'spun_runs')})")
        row("Vy error RMS median / max [m/s]",
            lambda c: e(c, "vy_rms_median_mps", ".3f") + " / " + e(c, "vy_rms_max_mps", ".3f"))
        row("worst Vy run", lambda c: e(c, "vy_rms_worst_run"))
        row("largest |Vy error| [m/s]", lambda c: e(c, "vy_max_abs_mps", ".3f"))
        row("β error RMS max [°]", lambda c: e(c, "beta_rms_max_deg", ".2f"))
        row("Vx error RMS max [m/s]", lambda c: e(c, "vx_rms_max_mps", ".3f"))
        row("lowest μ̂ / road μ at the end (run)",
            lambda c: e(c, "mu_end_ratio_min", ".2f") + f" ({e(c, 'mu_end_worst_run')})")
        row(f"runs with μ̂ stuck (ending below {MU_STUCK_SHARE:.1f} μ)", lambda c: e(c, "mu_stuck_runs"))
    return "\n".join(lines)


def run_name(kind, r):
    """A short name of one test run for the tables."""
    if kind == "sine":
        return f"sine {r['amplitude_a']:.2f} A {r['direction']}"
    if kind == "step":
        return f"step {r['handwheel_deg']:.1f}°"
    return {"split_brake": "μ-split braking", "split_accel": "μ-split acceleration"}.get(kind, kind)


def estimation_summary(named, controllers):
    """Per controller, the estimation facts of its runs (measured inputs; `named` holds
    (name, figures) pairs): Vy RMS median and worst, β and Vx worst, μ̂ at the end against the
    road's μ and the runs where it is stuck. A run in which the car spun is counted apart, not
    judged: past 20° of sideslip no estimator's model holds. None with state inputs."""
    out = {}
    for c in controllers:
        mine = [(n, r) for n, r in named if r["controller"] == c and "estimation" in r]
        if not mine:
            continue
        spun = sum(bool(r.get("spun")) for _, r in mine)
        rs = [(n, r["estimation"]) for n, r in mine if not r.get("spun")]
        if not rs:
            out[c] = {"runs": 0, "spun_runs": spun}
            continue
        worst = max(rs, key=lambda ne: ne[1]["vy_rms_mps"])
        # A non-finite estimate counts as stuck (ratio 0).
        ratio = [(e["mu_est_end"] / e["mu_road"] if math.isfinite(e["mu_est_end"]) else 0.0, n) for n, e in rs]
        low = min(ratio)
        out[c] = {
            "runs": len(rs),
            "spun_runs": spun,
            "vy_rms_median_mps": statistics.median(e["vy_rms_mps"] for _, e in rs),
            "vy_rms_max_mps": worst[1]["vy_rms_mps"],
            "vy_rms_worst_run": worst[0],
            "vy_max_abs_mps": max(e["vy_max_abs_mps"] for _, e in rs),
            "beta_rms_max_deg": max(e["beta_rms_deg"] for _, e in rs),
            "vx_rms_max_mps": max(e["vx_rms_mps"] for _, e in rs),
            "mu_end_ratio_min": low[0],
            "mu_end_worst_run": low[1],
            "mu_stuck_runs": sum(q < MU_STUCK_SHARE for q, _ in ratio),
        }
    return out or None


def main():
    """Parses the command line, runs everything in a temporary work folder, removes it."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", default=os.path.join(HERE, "..", "..", "out", "evsc_controller.fmu"),
                    help="the controller FMU (evsc export-fmu); default out/evsc_controller.fmu")
    ap.add_argument("--out", help="JSON file for the figures (default: in a new temporary folder)")
    ap.add_argument("--quick", action="store_true", help="the reduced set for tests")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--controllers", default="off,fixed,adaptive,esc")
    ap.add_argument("--vehicle", default="car", choices=list(P.VEHICLES),
                    help="CommonRoad's car: " + ", ".join(f"{k} = {v[0]}" for k, v in P.VEHICLES.items()))
    ap.add_argument("--calibration", default="calibrated", choices=["calibrated", "online"],
                    help="calibrated: drive the calibration manoeuvres and give the FMU what evsc calibrate "
                         "makes of them; online: no calibration, the FMU adapts online from its defaults")
    ap.add_argument("--inputs", default="states", choices=["states", "measured"],
                    help="states: the FMU is given the plant's Vx, Vy and μ; measured: only what a car's sensors "
                         "give (gyro, accelerometers with the body's roll, wheel speeds, steering), the FMU "
                         "estimates the rest")
    ap.add_argument("--evsc", help="the evsc binary for the calibration (default: $EVSC_BIN, evsc on the PATH, "
                                   "or this repository's target/release or target/debug build)")
    args = ap.parse_args()
    controllers = args.controllers.split(",")
    if "off" not in controllers or any(c not in CONTROLLERS for c in controllers):
        ap.error(f"--controllers: names of {list(CONTROLLERS)}, off among them")
    if not os.path.isfile(args.fmu):
        print(f"error: {args.fmu}: no such file (write it with `evsc export-fmu`)", file=sys.stderr)
        return 1
    P.select(args.vehicle)
    global PV, QUARTER_CAR_MASS_RADIUS
    PV = P.vehicle_parameters()
    QUARTER_CAR_MASS_RADIUS = PV.m * PV.R_w / 4.0
    args.evsc_path = find_evsc(args.evsc)
    if args.calibration == "calibrated" and args.evsc_path is None:
        print("error: --calibration calibrated needs the evsc binary (cargo build --release -p evsc-cli, "
              "or --evsc PATH)", file=sys.stderr)
        return 1
    wall = time.time()
    work = tempfile.mkdtemp(prefix="evsc-independent-plant-")
    try:
        return _main(args, controllers, work, wall)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _main(args, controllers, work, wall):
    """The runs: the bare car first (A, step angles, Kus), then every controller's tests; prints
    the tables, writes the JSON, returns the exit status."""
    global SETUP
    unzip_dir = extract(args.fmu, unzipdir=os.path.join(work, "fmu"))
    SETUP = Setup(unzip_dir, None, measured=args.inputs == "measured")
    quick = args.quick
    levels = [0.2] if quick else [0.2, 0.4]

    # Phase 0, the calibration: the bare car through the manoeuvres, evsc calibrate on the logs.
    decl = declared_car(os.path.join(work, "declared.toml"))
    calibration = {"mode": args.calibration}
    if args.calibration == "calibrated":
        cal_file, cal_text, cal_report, cal_logs = calibrate(args.evsc_path, work, args.jobs, decl)
        calibration.update(file=cal_text, report=cal_report, logs=cal_logs)
        config = cal_file
    else:
        config = decl
    with open(config) as f:
        cfg = f.read()
    SETUP.config_file = config
    if args.calibration == "online":
        # Each NMPC controller drives the learning drive once; every later instance starts from
        # what it learnt (as an ECU restores it), adapting on.
        learners = [c for c in controllers if c in ("fixed", "adaptive")]
        learnt = run_all([("learn", (c,)) for c in learners], args.jobs)
        SETUP.learnt = {r["controller"]: r["understeer"] for r in learnt}
        calibration["learnt_understeer"] = SETUP.learnt

    # Phase 1, the bare car: A and the step-steer angles (they fix the tests' inputs).
    phase1 = [("sis", (1.0,))] + ([] if quick else [("sis", (-1.0,))]) + [("find_step", (g,)) for g in levels]
    out1 = run_all(phase1, args.jobs)
    sis = [r for r in out1 if "a_deg" in r]
    found = [r for r in out1 if "target_g" in r]
    a_deg = sum(r["a_deg"] for r in sis) / len(sis)
    kus_car = sum(r["kus"] for r in found) / len(found)

    amps = fmvss_amplitudes(a_deg, quick)
    signs = [1.0] if quick else [1.0, -1.0]
    v0_brake, v1_accel = (50.0, 35.0) if quick else (80.0, 60.0)
    tasks = [("sine", (c, amp, s, a_deg)) for c in controllers for s in signs for amp in amps]
    tasks += [("step", (c, r["handwheel_deg"])) for r in found for c in controllers]
    tasks += [("split_brake", (c, v0_brake)) for c in controllers]
    tasks += [("split_accel", (c, v1_accel)) for c in controllers]
    out2 = run_all(tasks, args.jobs)
    by = {}
    for (kind, targs), r in zip(tasks, out2):
        by.setdefault(kind, []).append(r)

    bike = P.bicycle(PV)
    fm_runs = by["sine"]
    res = {
        "plant": {
            "model": f"commonroad-vehicle-models vehicle_dynamics_mb, {P.vehicle_name()}",
            "vehicle": args.vehicle,
            "steering_ratio": P.STEERING_RATIO,
            "controller_parameters": P.controller_parameters(PV),
            "bicycle": {"cf_n_per_rad": bike["cf"], "cr_n_per_rad": bike["cr"], "kus": bike["kus"],
                        "yaw_gain_80kmh_per_s": bike["yaw_gain"](FMVSS_SPEED)},
            "kus_measured": kus_car,
        },
        "calibration": calibration,
        "config": {"calibration": args.calibration, "inputs": args.inputs, "config_file": cfg, "torque_add_max_nm": TORQUE_ADD_MAX,
                   "ts_s": TS, "quick": quick},
        "fmvss126": {
            "a_deg": a_deg,
            "sis": sis,
            "amplitudes_deg": amps,
            "directions": ["left" if s > 0 else "right" for s in signs],
            "runs": fm_runs,
            "summary": {c: fmvss_summary([r for r in fm_runs if r["controller"] == c], a_deg) for c in controllers},
        },
        "step_steer": {"levels": []},
        "mu_split_braking": {"v0_kmh": v0_brake, "torque_driver_nm": full_demand(v0_brake / 3.6, True),
                             "runs": {r["controller"]: r for r in by["split_brake"]}},
        "mu_split_accel": {"v1_kmh": v1_accel, "torque_driver_nm": full_demand(20.0 / 3.6, False),
                           "runs": {r["controller"]: r for r in by["split_accel"]}},
    }
    steps = by["step"]
    for lvl in found:
        runs = {r["controller"]: r for r in steps if r["handwheel_deg"] == lvl["handwheel_deg"]}
        for c in controllers:
            runs[c]["do_no_harm"] = do_no_harm(runs[c], runs["off"])
        res["step_steer"]["levels"].append({
            "target_g": lvl["target_g"], "handwheel_deg": lvl["handwheel_deg"], "kus": lvl["kus"],
            "bare_car": lvl["steady"], "runs": runs,
        })
    res["estimation"] = estimation_summary([(run_name(k, r), r) for (k, _), r in zip(tasks, out2)], controllers)
    off_gain = res["step_steer"]["levels"][0]["runs"]["off"]["yaw_gain_per_s"]
    res["checks"] = {
        "off_gain_over_bicycle_0_2g": off_gain / bike["yaw_gain"](FMVSS_SPEED),
        "all_torques_finite": all(r.get("finite_torques", True) for r in out2),
        "failures": [r["failure"] for r in out2 if r.get("failure")],
    }
    res["wall_s"] = time.time() - wall

    print(markdown(res, controllers))
    print()
    print(f"Plant: CommonRoad multi-body {P.vehicle_name()}; linear bicycle yaw gain at 80 km/h "
          f"{bike['yaw_gain'](FMVSS_SPEED):.3f}/s (Kus {bike['kus']:.5f}), measured Kus {kus_car:.5f} rad/(m/s²); "
          f"off's gain at 0.2 g / bicycle = {res['checks']['off_gain_over_bicycle_0_2g']:.3f}")
    print(f"Calibration: {args.calibration}; {len(out2) + len(out1)} runs in {res['wall_s']:.1f} s")
    path = args.out or os.path.join(tempfile.mkdtemp(prefix="evsc-independent-plant-out-"), "results.json")
    with open(path, "w") as f:
        json.dump(res, f, indent=1)
    print(f"Wrote {path}")
    for why in res["checks"]["failures"]:
        print(f"error: a run could not be carried out: {why}", file=sys.stderr)
    return 1 if res["checks"]["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
