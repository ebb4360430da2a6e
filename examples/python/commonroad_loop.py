"""evsc's controller in a Python simulation loop, driving a vehicle model that is not evsc's.

The plant is CommonRoad's multi-body BMW 320i (`commonroad-vehicle-models`, wrapped for ISO 8855
axes and four wheel torques in ../independent_plant/plant.py). Each 10 ms the loop measures it,
steps `evsc.Controller`, clips the torques as a motor would and adds them to the driver's. The
manoeuvre is FMVSS 126's sine with dwell (0.7 Hz, 0.5 s dwell) from 80 km/h on μ 0.9 at 6.5 A
(A = 15.98° for this car, docs/independent-plant.md), without control and with the controller.

    pip install ./crates/evsc-py -r examples/independent_plant/requirements.txt
    python examples/python/commonroad_loop.py [--controller adaptive] [--amplitude-a 6.5]
"""

import argparse
import math
import os
import sys

import evsc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "independent_plant"))
import plant as P  # noqa: E402

TS = 0.01  # the controller's period [s] (evsc's upper.ts)
A_DEG = 15.98  # FMVSS 126's A of this car [deg handwheel]
T_BOS, F, DWELL = 0.5, 0.7, 0.5  # beginning of steer [s], frequency [Hz], dwell [s]


def sine_with_dwell(t, amplitude):
    """Handwheel angle [rad] at `t` [s]: the sine to its second peak, held, then back to zero."""
    tau, q3 = t - T_BOS, 0.75 / F
    if tau < 0.0:
        return 0.0
    if tau < q3:
        return amplitude * math.sin(2 * math.pi * F * tau)
    if tau < q3 + DWELL:
        return -amplitude
    if tau < 1.0 / F + DWELL:
        return amplitude * math.sin(2 * math.pi * F * (tau - DWELL))
    return 0.0


def params_for_the_bmw():
    """evsc's parameter set with CommonRoad's car: the controller's model must be the car's."""
    c = P.controller_parameters()
    return evsc.Params().replace({
        "vehicle.mass": c["m"], "vehicle.yaw_inertia": c["Iz"], "vehicle.lf": c["lf"], "vehicle.lr": c["lr"],
        "vehicle.track": c["track"], "vehicle.cg_height": c["h_cg"], "vehicle.wheel_radius": c["r_wheel"],
        "vehicle.wheel_inertia": c["I_wheel"], "vehicle.steering_ratio": P.STEERING_RATIO,
    })


def run(controller_name, amplitude_a, duration=4.5):
    """One sine with dwell; returns the log (one dict per period)."""
    params = params_for_the_bmw()
    controller = None if controller_name == "off" else evsc.Controller(controller_name, params)
    limit = params["vehicle.torque_add_max"]
    road = P.Road(0.9)
    car = P.CommonRoadPlant(80 / 3.6, road)
    o, log = car.outputs(), []
    for k in range(round(duration / TS)):
        t = k * TS
        delta = sine_with_dwell(t, math.radians(amplitude_a * A_DEG)) / P.STEERING_RATIO
        td = 0.0  # coasting, as FMVSS 126 has it
        add = [0.0] * 4
        if controller is not None:
            m = {"t": t, "vx": o["vx"], "vy": o["vy"], "yaw_rate": o["yaw_rate"], "ax": o["ax"], "ay": o["ay"],
                 "delta_f": delta, "omega": [o[f"omega_{w}"] for w in P.WHEELS], "torque_driver": td,
                 "mu": road.lowest()}
            add, diag = controller.step(m)
            add = [min(max(a, min(-limit, -td)), max(limit, -td)) for a in add]
        car.step(TS, delta, [td + a for a in add])
        o = car.outputs()
        log.append(dict(o, torque_add=add))
        if abs(math.degrees(o["beta"])) > 20.0 and o["vx"] > 5.0:
            break  # spun
    return log


def summary(log):
    beta = max(abs(math.degrees(s["beta"])) for s in log)
    spun = beta > 20.0
    t_cos = T_BOS + 1.0 / F + DWELL
    peak = max((abs(s["yaw_rate"]) for s in log if s["t"] <= t_cos + 1.0), default=float("nan"))
    r175 = next((abs(s["yaw_rate"]) / peak for s in log if s["t"] >= t_cos + 1.75 - 1e-9), float("nan"))
    work = sum(sum(abs(a) for a in s["torque_add"]) for s in log) * TS
    return {"spun": spun, "max_abs_beta_deg": beta, "yaw_ratio_1_75": None if spun else r175, "torque_nms": work}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="adaptive", choices=evsc.controllers())
    ap.add_argument("--amplitude-a", type=float, default=6.5)
    a = ap.parse_args()
    for name in ("off", a.controller):
        s = summary(run(name, a.amplitude_a))
        ratio = "–" if s["yaw_ratio_1_75"] is None else f"{s['yaw_ratio_1_75']:.2f}"
        print(f"{name:<10} spun {str(s['spun']):<5}  max|β| {s['max_abs_beta_deg']:5.1f}°  "
              f"yaw ratio at 1.75 s {ratio:>5}  ∫|ΔT| dt {s['torque_nms']:7.0f} N·m·s")


if __name__ == "__main__":
    main()
