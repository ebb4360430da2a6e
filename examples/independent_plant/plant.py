"""CommonRoad's multi-body vehicle model as a plant for the evsc controller FMU.

The vehicle is `vehicle_dynamics_mb` of the PyPI package `commonroad-vehicle-models` 3.0.2 with
`parameters_vehicle2` (BMW 320i, the `car`) or `parameters_vehicle3` (VW Vanagon, the `van`),
chosen by `select` (29 states, sprung mass with roll and pitch, two unsprung axles, compliant
joints, four wheel-spin states, Pacejka tires with combined slip). Its equations are used as they
are; this wrapper only changes what goes in and what comes out:

* **Inputs.** CommonRoad's inputs are a steering rate and one longitudinal acceleration that it
  splits into brake and engine torques. Here the front road-wheel angle is imposed directly (the
  rate limit of `parameters_vehicle2`, 0.4 rad/s, is a planner's limit; a steering robot is faster)
  and CommonRoad's acceleration input stays 0, so its own torques are 0; four wheel torques
  [N·m] (driver torque + the controller's additional torque, per wheel) are added to the spin
  equations `I_y_w dω/dt = T - R_w F_x`. A wheel cannot turn backwards: at ω = 0 a braking torque
  holds it (ω stays ≥ 0), as CommonRoad's own rule does.
* **Friction.** The tire data (ADAMS handbook, in `parameters_tire.yaml`) are taken as measured on
  a road of μ = 1. Each wheel gets its own copy with Pacejka's friction scaling λμ = μ of the road
  under it: the peak coefficients `p_dx1`, `p_dy1` and the camber force shift `p_vy1`, `p_vy3`
  multiplied by μ; the slip stiffnesses are unchanged, as in the Magic Formula. The road is μ left
  and right of a split line (μ-split) or one μ.
* **Lifted wheels.** CommonRoad's tire load comes from a tire spring and can go to zero or below
  when a wheel lifts; the tire force formulas get max(F_z, 1 N), so a lifted wheel carries
  (almost) no force instead of a reversed one. (The spring itself still pulls: CommonRoad has no
  lift-off; `min_fz` in the outputs shows when a wheel is lifted.)
* **Axes.** CommonRoad's multi-body model works in SAE-like axes: x forward, y right, z down, yaw
  and steering positive to the right (a positive steering angle loads its "L" wheels, which run on
  the outside of the turn, and the body rolls onto them). Everything this wrapper takes and
  returns is ISO 8855 (x forward, y left, z up, yaw counter-clockwise, steering positive to the
  left), with the wheels in the order fl, fr, rl, rr (CommonRoad's LF, RF, LR, RR: the same
  physical wheels): vy, yaw rate, steering angle, heading, ground Y and lateral acceleration
  change sign; vx, ax, X, roll and the wheel speeds do not.

The tire shim identifies the wheel of each tire-formula call by CommonRoad's fixed call order
(LF, RF, LR, RR), and checks that order on every evaluation: a CommonRoad version that calls its
tire model differently makes the wrapper fail loudly instead of mixing up wheels.

Units: SI everywhere (m, s, kg, N, N·m, rad, rad/s); μ and slip ratios are dimensionless.
"""

import dataclasses
import importlib.util
import math

import vehiclemodels.utils.tire_model as cr_tire
from vehiclemodels.init_mb import init_mb
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.parameters_vehicle3 import parameters_vehicle3

G = 9.81  # gravity [m/s²], the value CommonRoad's model uses
WHEELS = ("fl", "fr", "rl", "rr")
# Handwheel angle over road-wheel angle [-]. CommonRoad's BMW has none; evsc's default is used so
# that FMVSS 126's handwheel angles (the 270° cap) mean what they mean for evsc's car.
STEERING_RATIO = 16.0
# Smallest tire load the tire formulas see [N] (lifted-wheel guard).
FZ_MIN = 1.0
# Below this speed [m/s] CommonRoad switches to a kinematic model without tire forces: standstill.
STANDSTILL = 0.1
# The slip ratio's denominator is at least this wheel speed [m/s] (as evsc's plant reports it).
SLIP_SPEED_MIN = 0.5
# RK4 step: at most MAX_SUBSTEP [s], and short enough that the stiffest wheel-spin eigenvalue
# λ = R_w² K_x / (I_y_w v) (K_x = p_kx1 F_z, the tire's slip stiffness) times the step is at most
# SPIN_LAMBDA_STEP (RK4 is stable to 2.78): at 80 km/h the step is MAX_SUBSTEP, near standstill
# a few microseconds.
MAX_SUBSTEP = 5e-3
SPIN_LAMBDA_STEP = 2.0

# CommonRoad's state indices (vehicle_dynamics_mb's x1 … x29, zero-based).
_X, _Y, _DELTA, _VX, _PSI, _R = 0, 1, 2, 3, 4, 5
_ROLL = 6
_VY = 10
_OMEGA = 23  # 23 … 26: LF, RF, LR, RR wheel spin [rad/s]


class Road:
    """Friction coefficient of the road [-]: `mu_left` at ground Y ≥ `y_split` [m] (ISO, left of
    the split line when driving along +X), `mu_right` below it; one μ when both are equal."""

    def __init__(self, mu_left, mu_right=None, y_split=0.0):
        """μ left and right [-] (right defaults to left: a uniform road), split line at Y [m]."""
        self.mu_left = float(mu_left)
        self.mu_right = float(mu_left if mu_right is None else mu_right)
        self.y_split = float(y_split)

    def mu_at(self, y):
        """μ [-] at ground Y = `y` [m]."""
        return self.mu_left if y >= self.y_split else self.mu_right

    def lowest(self):
        """The lower μ of the two sides [-]: what the controller is told on a μ-split."""
        return min(self.mu_left, self.mu_right)


class TireShim:
    """Stands in for `vehiclemodels.utils.tire_model` inside a private copy of
    `vehicle_dynamics_mb`: the same formulas, called with the parameters scaled to the μ under
    each wheel and with the tire load floored at `fz_min` [N].

    CommonRoad evaluates the pure-slip formulas wheel by wheel in the order LF, RF, LR, RR; the
    shim counts the calls of one evaluation (`begin`, then `end` checks there were four of each)."""

    def __init__(self, tire, fz_min=FZ_MIN):
        """CommonRoad's tire parameters `tire` (for μ = 1) and the load floor `fz_min` [N]."""
        self.base = tire
        self.fz_min = fz_min
        self._cache = {}
        self.params = [self._scaled(1.0)] * 4
        self.n_long = self.n_lat = 0

    def _scaled(self, mu):
        """The tire parameters on a road of friction `mu` (Pacejka's λμ = μ), cached per value."""
        if mu not in self._cache:
            b = self.base
            self._cache[mu] = dataclasses.replace(
                b, p_dx1=b.p_dx1 * mu, p_dy1=b.p_dy1 * mu, p_vy1=b.p_vy1 * mu, p_vy3=b.p_vy3 * mu
            )
        return self._cache[mu]

    def set_mu(self, mu):
        """μ under the wheels fl, fr, rl, rr [-] for the evaluations that follow."""
        self.params = [self._scaled(float(m)) for m in mu]

    def begin(self):
        """Starts one evaluation of the model's right-hand side."""
        self.n_long = self.n_lat = 0

    def end(self):
        """Ends one evaluation: each pure-slip formula must have been called once per wheel."""
        if self.n_long != 4 or self.n_lat != 4:
            raise RuntimeError(
                f"CommonRoad called the tire model {self.n_long}/{self.n_lat} times (longitudinal/"
                "lateral), not 4/4: this wrapper is written for commonroad-vehicle-models 3.0.2"
            )

    def formula_longitudinal(self, kappa, gamma, F_z, p):
        """Pure longitudinal force [N] of the next wheel (CommonRoad's formula, scaled μ)."""
        i = self.n_long
        self.n_long += 1
        return cr_tire.formula_longitudinal(kappa, gamma, max(F_z, self.fz_min), self.params[i])

    def formula_lateral(self, alpha, gamma, F_z, p):
        """Pure lateral force [N] and friction [-] of the next wheel (CommonRoad's formula, scaled μ)."""
        i = self.n_lat
        self.n_lat += 1
        return cr_tire.formula_lateral(alpha, gamma, max(F_z, self.fz_min), self.params[i])

    @staticmethod
    def formula_longitudinal_comb(kappa, alpha, F0_x, p):
        """Combined-slip longitudinal force [N]: CommonRoad's, unchanged (it scales the pure force)."""
        return cr_tire.formula_longitudinal_comb(kappa, alpha, F0_x, p)

    def formula_lateral_comb(self, kappa, alpha, gamma, mu_y, F_z, F0_y, p):
        """Combined-slip lateral force [N]: CommonRoad's, with the floored load."""
        return cr_tire.formula_lateral_comb(kappa, alpha, gamma, mu_y, max(F_z, self.fz_min), F0_y, p)


def _private_dynamics(shim):
    """CommonRoad's `vehicle_dynamics_mb`, loaded as a private module whose tire model is `shim`
    (the installed module and any other user of it are left alone)."""
    spec = importlib.util.find_spec("vehiclemodels.vehicle_dynamics_mb")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.tireModel = shim
    return module.vehicle_dynamics_mb


# CommonRoad's parameter sets by the name this example gives them: (description, constructor).
VEHICLES = {
    "car": ("BMW 320i (parameters_vehicle2)", parameters_vehicle2),
    "van": ("VW Vanagon (parameters_vehicle3)", parameters_vehicle3),
}
_SELECTED = "car"


def select(name):
    """Makes `name` (a key of VEHICLES) the vehicle every later call simulates."""
    global _SELECTED
    if name not in VEHICLES:
        raise ValueError(f"unknown vehicle {name!r}; known: {', '.join(VEHICLES)}")
    _SELECTED = name


def vehicle_name():
    """The selected vehicle's description."""
    return VEHICLES[_SELECTED][0]


def vehicle_parameters():
    """The selected CommonRoad parameter set, the object its model reads."""
    return VEHICLES[_SELECTED][1]()


def controller_parameters(p=None):
    """The FMU's vehicle parameters for this car, from CommonRoad's (SI units): mass [kg], yaw
    inertia [kg·m²], CG to axles [m], mean track [m], CG height [m], wheel radius [m] and spin
    inertia [kg·m²]."""
    p = p or vehicle_parameters()
    return {
        "m": p.m,
        "Iz": p.I_z,
        "lf": p.a,
        "lr": p.b,
        "track": 0.5 * (p.T_f + p.T_r),
        "h_cg": p.h_cg,
        "r_wheel": p.R_w,
        "I_wheel": p.I_y_w,
    }


def static_loads(p=None):
    """Tire loads at rest [N], fl, fr, rl, rr, as CommonRoad's `init_mb` sets them up."""
    p = p or vehicle_parameters()
    front = p.m_s * G * p.b / (p.a + p.b) + p.m_uf * G
    rear = p.m_s * G * p.a / (p.a + p.b) + p.m_ur * G
    return [0.5 * front, 0.5 * front, 0.5 * rear, 0.5 * rear]


def bicycle(p=None):
    """The linear single-track model of this car from CommonRoad's parameters: axle cornering
    stiffnesses [N/rad] from the tire's K_y = |p_ky1| F_z at the static loads (μ does not change
    them), and the understeer gradient [rad/(m/s²)] they give. Returns a dict with `cf`, `cr`,
    `wheelbase` [m], `kus` and `yaw_gain(vx)`: steady yaw rate per handwheel angle [1/s] at speed
    `vx` [m/s] (steering ratio `STEERING_RATIO`)."""
    p = p or vehicle_parameters()
    fz = static_loads(p)
    k = abs(p.tire.p_ky1)
    cf, cr = 2.0 * k * fz[0], 2.0 * k * fz[2]
    length = p.a + p.b
    mf, mr = 2.0 * fz[0] / G, 2.0 * fz[2] / G  # axle masses [kg]
    kus = mf / cf - mr / cr  # δ = L/R + kus·ay

    def yaw_gain(vx):
        """Steady yaw rate per handwheel angle [1/s] at speed `vx` [m/s]."""
        return vx / (length + kus * vx * vx) / STEERING_RATIO

    return {"cf": cf, "cr": cr, "wheelbase": length, "kus": kus, "yaw_gain": yaw_gain}


class CommonRoadPlant:
    """The multi-body model with four wheel torques, per-wheel friction and ISO 8855 signals.

    `step(dt, delta_f, torques)` integrates `dt` [s] with the front road-wheel angle `delta_f`
    [rad, ISO: positive left] and the wheel torques [N·m] held (zero-order hold), in classic RK4
    sub-steps short enough for the stiff wheel-spin dynamics at low speed. `outputs()` gives the
    ISO signals of the current state."""

    def __init__(self, vx0, road, fz_min=FZ_MIN):
        """Driving straight along +X at `vx0` [m/s] on `road` (a `Road`), in CommonRoad's static
        equilibrium (`init_mb`)."""
        self.p = vehicle_parameters()
        self.road = road
        self.shim = TireShim(self.p.tire, fz_min)
        self._dynamics = _private_dynamics(self.shim)
        self.x = init_mb([0.0, 0.0, 0.0, float(vx0), 0.0, 0.0, 0.0], self.p)
        self.t = 0.0
        self.torque = [0.0] * 4  # wheel torques fl, fr, rl, rr being applied [N·m]
        # Wheel positions relative to the CG, ISO (x forward, y left) [m].
        p = self.p
        self.wheel_pos = [
            (p.a, 0.5 * p.T_f),
            (p.a, -0.5 * p.T_f),
            (-p.b, 0.5 * p.T_r),
            (-p.b, -0.5 * p.T_r),
        ]
        self._update_mu()

    # --- CommonRoad ↔ ISO -------------------------------------------------------------------

    def _update_mu(self):
        """Looks up μ under each wheel at the current ground position and hands it to the shim."""
        y, psi = -self.x[_Y], -self.x[_PSI]  # ISO ground Y and heading
        c, s = math.cos(psi), math.sin(psi)
        self.mu = [self.road.mu_at(y + px * s + py * c) for px, py in self.wheel_pos]
        self.shim.set_mu(self.mu)

    def _rhs(self, x):
        """d(state)/dt [CommonRoad units and axes] at state `x` with the held torques: CommonRoad's
        right-hand side with zero steering rate and zero acceleration input, plus T/I_y_w on each
        wheel; a wheel at ω ≤ 0 is not driven further backwards."""
        self.shim.begin()
        f = self._dynamics(list(x), [0.0, 0.0], self.p)
        self.shim.end()
        f[_DELTA] = 0.0  # the steering angle is imposed
        for i in range(4):
            j = _OMEGA + i
            f[j] += self.torque[i] / self.p.I_y_w
            if x[j] <= 0.0 and f[j] < 0.0:
                f[j] = 0.0
        return f

    def substep(self):
        """The RK4 step [s] for the current speed and tire loads (MAX_SUBSTEP, SPIN_LAMBDA_STEP)."""
        p = self.p
        v = max(abs(self.x[_VX]), STANDSTILL)
        fz = max(max(self.tire_loads()), static_loads(p)[0])
        lam = p.R_w * p.R_w * p.tire.p_kx1 * fz / (p.I_y_w * v)
        return min(MAX_SUBSTEP, SPIN_LAMBDA_STEP / lam)

    def step(self, dt, delta_f, torques):
        """Advances `dt` [s] with road-wheel angle `delta_f` [rad, ISO] and wheel torques
        `torques` [N·m] (fl, fr, rl, rr; positive driving) held over the step."""
        self.torque = [float(t) for t in torques]
        self.x[_DELTA] = -float(delta_f)  # CommonRoad: positive to the right
        remaining = dt
        while remaining > 1e-12:
            h = min(self.substep(), remaining)
            # Equal sub-steps over what is left of the period.
            n = math.ceil(remaining / h - 1e-9)
            h = remaining / n
            self._update_mu()
            x = self.x
            k1 = self._rhs(x)
            k2 = self._rhs([a + 0.5 * h * b for a, b in zip(x, k1)])
            k3 = self._rhs([a + 0.5 * h * b for a, b in zip(x, k2)])
            k4 = self._rhs([a + h * b for a, b in zip(x, k3)])
            self.x = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
            for i in range(4):
                self.x[_OMEGA + i] = max(self.x[_OMEGA + i], 0.0)
            self.x[_DELTA] = -float(delta_f)
            remaining -= h
        self.t += dt
        if not all(math.isfinite(v) for v in self.x):
            raise FloatingPointError(f"the plant's state became non-finite at t = {self.t:.3f} s")

    def wheel_speeds_over_ground(self):
        """Longitudinal speed of each wheel centre in its own (steered) frame [m/s], fl, fr, rl,
        rr, computed in ISO axes."""
        vx, vy, r = self.x[_VX], -self.x[_VY], -self.x[_R]
        d = -self.x[_DELTA]
        cd, sd = math.cos(d), math.sin(d)
        out = []
        for i, (px, py) in enumerate(self.wheel_pos):
            ux, uy = vx - r * py, vy + r * px
            out.append(ux * cd + uy * sd if i < 2 else ux)
        return out

    def tire_loads(self):
        """Vertical tire-spring loads [N], fl, fr, rl, rr, as CommonRoad computes them (before the
        lifted-wheel floor; negative means the wheel is in the air)."""
        x, p = self.x, self.p

        def fz(z, roll, track, side):
            """CommonRoad's tire-spring load [N]: axle height `z` [m], axle roll [rad], `side` +1 left."""
            return (z + p.R_w * (math.cos(roll) - 1.0) - side * 0.5 * track * math.sin(roll)) * p.K_zt

        return [
            fz(x[16], x[13], p.T_f, 1.0),
            fz(x[16], x[13], p.T_f, -1.0),
            fz(x[21], x[18], p.T_r, 1.0),
            fz(x[21], x[18], p.T_r, -1.0),
        ]

    def outputs(self):
        """The ISO 8855 signals of the current state (with the torques last applied), SI units:
        vx, vy [m/s] (body frame, sprung mass), yaw_rate [rad/s], ax, ay [m/s²] (acceleration of
        the body, without gravity), delta_f [rad], omega_fl … omega_rr [rad/s], x, y [m], psi,
        beta [rad], roll [rad], slip_fl … slip_rr (kinematic slip ratio (R ω − v_w)/max(|v_w|,
        0.5 m/s), positive driving), fz_fl … fz_rr [N], min_fz [N], mu_fl … mu_rr [-], t [s]."""
        x = self.x
        self._update_mu()
        f = self._rhs(x)
        vx, vy, r = x[_VX], -x[_VY], -x[_R]
        out = {
            "t": self.t,
            "vx": vx,
            "vy": vy,
            "yaw_rate": r,
            # Body-frame accelerations: dv/dt minus the rotation of the frame.
            "ax": f[_VX] - x[_R] * x[_VY],
            "ay": -(f[_VY] + x[_R] * x[_VX]),
            "delta_f": -x[_DELTA],
            "x": x[_X],
            "y": -x[_Y],
            "psi": -x[_PSI],
            "beta": math.atan2(vy, abs(vx)) if abs(vx) >= STANDSTILL else 0.0,
            "roll": x[_ROLL],  # a rotation about x: the same in both axis systems
        }
        vw = self.wheel_speeds_over_ground()
        fz = self.tire_loads()
        for i, w in enumerate(WHEELS):
            omega = x[_OMEGA + i]
            out[f"omega_{w}"] = omega
            out[f"slip_{w}"] = (self.p.R_w * omega - vw[i]) / max(abs(vw[i]), SLIP_SPEED_MIN)
            out[f"fz_{w}"] = fz[i]
            out[f"mu_{w}"] = self.mu[i]
        out["min_fz"] = min(fz)
        return out
