"""evsc.Controller stepped from Python: the closed loop's torques, the NaN guard, bad input."""

import math

import numpy as np
import pytest

import evsc


def measurements(r, steering_ratio):
    """The measurements the runner handed the controller, rebuilt from a run's log: row k holds
    the state measured at step k, row k + 1 the handwheel angle and driver torque of step k."""
    ts = r.timeseries
    for k in range(len(ts) - 1):
        now, nxt = ts.iloc[k], ts.iloc[k + 1]
        yield {
            "t": k * 0.01,
            "vx": now.vx_mps, "vy": now.vy_mps, "yaw_rate": now.yaw_rate_radps,
            "ax": now.ax_mps2, "ay": now.ay_mps2,
            "delta_f": nxt.handwheel_rad / steering_ratio,
            "omega": [now.omega_fl_radps, now.omega_fr_radps, now.omega_rl_radps, now.omega_rr_radps],
            "torque_driver": nxt.torque_driver_nm,
            "mu": min(now.mu_fl, now.mu_fr, now.mu_rl, now.mu_rr),
        }, [nxt[f"torque_add_{w}_nm"] for w in ("fl", "fr", "rl", "rr")]


@pytest.mark.parametrize("name", ["adaptive", "esc"])
def test_stepping_from_python_reproduces_the_closed_loop(name, steady_params):
    params, _ = steady_params
    r = evsc.simulate("dlc-decel", name, params=params, mu=0.6)
    c = evsc.Controller(name, params)
    assert c.name == name and c.period == 0.01
    limit = params["vehicle.torque_add_max"]
    steps = list(measurements(r, params["vehicle.steering_ratio"]))

    def replay(steps):
        worst, active = 0.0, 0
        for m, logged in steps:
            torques, diag = c.step(m)
            # The runner's clamp: ±torque_add_max, or as much as cancels the driver's torque.
            lo, hi = min(-limit, -m["torque_driver"]), max(limit, -m["torque_driver"])
            torques = [min(max(t, lo), hi) for t in torques]
            worst = max(worst, max(abs(a - b) for a, b in zip(torques, logged)))
            active += any(abs(t) > 1.0 for t in torques)
            assert diag["status"] in ("ok", "fallback", "inactive")
        return worst, active

    worst, active = replay(steps)
    assert active > 100, "the controller acted in the lane change"
    # The log holds the driver's torque as (Td + ΔT) − ΔT, Td to its last bits only: hence 1e-9.
    assert worst < 1e-9, f"torques differ from the closed loop's by up to {worst} N·m"
    # After reset it starts over exactly: the lane change's first 4 s again.
    c.reset()
    assert replay(steps[:400])[0] < 1e-9


def test_non_finite_measurements_are_held_over_and_say_so():
    c = evsc.Controller("adaptive")
    m = {"t": 0.0, "vx": 20.0, "vy": 0.0, "yaw_rate": 0.1, "ax": 0.0, "ay": 2.0, "delta_f": 0.02,
         "omega": [66.0] * 4, "torque_driver": 0.0, "mu": 0.9}
    torques, diag = c.step(m)
    assert diag["status"] == "ok" and any(abs(t) > 0 for t in torques)
    assert -1.0 <= diag["stability_index"] <= 1.0 and diag["estimate"] is None
    # A non-finite sample never reaches the controller: its last plausible value does (status 5,
    # docs/reliability.md), and the torques stay finite.
    for k, field in enumerate(("vx", "yaw_rate", "mu")):
        bad = dict(m, t=0.01 * (k + 1), **{field: math.nan})
        torques, diag = c.step(bad)
        assert diag["status"] == "substituted" and diag["status_code"] == 5, diag
        assert all(math.isfinite(t) for t in torques)
    torques, diag = c.step(dict(m, t=0.04, omega=[66.0, math.inf, 66.0, 66.0]))
    assert diag["status"] == "substituted"


def test_bad_measurements_are_refused_with_the_field_named():
    c = evsc.Controller("esc")
    m = {f: 0.0 for f in evsc.Controller.fields()}
    m["omega"] = [0.0] * 4
    c.step(m)
    with pytest.raises(evsc.EvscError, match="lacks `vx`"):
        c.step({k: v for k, v in m.items() if k != "vx"})
    with pytest.raises(evsc.EvscError, match="unknown measurement field `speed`"):
        c.step(dict(m, speed=3.0))
    with pytest.raises(evsc.EvscError, match="holds 3 values, not 4"):
        c.step(dict(m, omega=[0.0] * 3))
    with pytest.raises(TypeError, match="`vx` must be a number"):
        c.step(dict(m, vx="fast"))
    with pytest.raises(TypeError, match="a measurement is a dict"):
        c.step([1, 2, 3])
    with pytest.raises(evsc.EvscError, match="unknown controller `pid`"):
        evsc.Controller("pid")


def test_on_estimates_it_reports_the_estimate():
    c = evsc.Controller("adaptive", evsc.Params("realistic"))
    m = {"t": 0.0, "vx": 20.0, "vy": 0.0, "yaw_rate": 0.0, "ax": 0.0, "ay": 0.0, "delta_f": 0.0,
         "omega": [20.0 / 0.3] * 4, "torque_driver": 0.0, "mu": 0.9}
    for k in range(50):
        torques, diag = c.step(dict(m, t=k * 0.01))
    e = diag["estimate"]
    # Free-rolling wheels: the speed is the wheels' ω r.
    assert e is not None and abs(e["vx"] - 20.0 / 0.3 * evsc.Params()["vehicle.wheel_radius"]) < 0.3
    assert np.isfinite(e["mu"]) and e["faults"] == 0
