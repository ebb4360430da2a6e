//! Road friction μ under each wheel, from how much of its force the tire is using.
//!
//! The measured force utilisation `ρ = |F| / Fz` (Fx from each wheel's spin balance, Fy from
//! `m ay` shared by load) is set against the estimator's tire ([`super::tire`]) at the estimated
//! slips: the μ at which the tire gives that utilisation is found by false position (its force
//! grows with μ at any slip). In the tire's linear range the force hardly depends on μ, the
//! inversion's sensitivity ∂ρ/∂μ is small and the scalar Kalman update barely moves: the estimate
//! holds. Near the limit the sensitivity is large and μ follows within a few periods. A slip too
//! small for the force seen at any μ up to [`MU_MAX`] reads as `MU_MAX` with that μ's (small)
//! sensitivity; the estimate is never below the utilisation itself.

use crate::params::{Estimation, Vehicle};
use crate::vehicle::kinematics::{slip_angle, wheel_positions, wheel_speed_coeffs};

/// Lateral forces beyond this share of the weight make it a turn: axles, not wheels [-].
const LATERAL_SHARE: f64 = 0.1;
/// Slips whose linear force is below this share of μ Fz are left alone [-].
const LINEAR_SPAN: f64 = 0.35;
/// Bounds of the estimate [-].
pub const MU_MIN: f64 = 0.1;
pub const MU_MAX: f64 = 1.3;
/// Initial variance of each wheel's estimate.
const P0: f64 = 0.1;
/// The inversion stops when its bracket is this narrow [-], or after [`STEPS`] steps.
const TOLERANCE: f64 = 0.005;
const STEPS: usize = 8;
/// Step of the one-sided sensitivity at the ends of the range [-].
const SLOPE_STEP: f64 = 0.02;
/// Largest common slip taken out of the four slip ratios as the speed reference's error [-]
/// (about 1–2 % after a limit manoeuvre, when the estimated Vx has integrated the lateral
/// filter's error). See [`common_slip`].
const COMMON_SLIP_MAX: f64 = 0.02;
/// The wheel that shows the common slip, pushing that way with more than this share of its load,
/// makes it its own slip, not the speed reference's [-]: a tenth, a wheel at its limit on ice.
const COMMON_SLIP_FORCE: f64 = 0.1;
/// Wheels slower than this or carrying less load tell nothing [m/s], [N].
const VX_MIN: f64 = 3.0;
const FZ_MIN: f64 = 300.0;

/// Per-wheel estimates with their variances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    pub mu: [f64; 4],
    pub var: [f64; 4],
}

impl Friction {
    pub fn new(e: &Estimation) -> Self {
        Friction { mu: [e.mu_initial; 4], var: [P0; 4] }
    }

    /// Confidence of wheel `i`'s estimate, 1 when its variance is nil and 0 at the initial one.
    pub fn confidence(&self, i: usize) -> f64 {
        (1.0 - self.var[i] / P0).clamp(0.0, 1.0)
    }

    /// One period of `ts` [s]: the state (Vx, Vy, γ), road-wheel angle, slip ratios, loads and
    /// measured forces (wheel frame) of the four wheels; `transient` when the forces lag their
    /// slips too much to be compared with a steady tire.
    ///
    /// In a turn the lateral force is known only for the whole car (`m ay`; splitting it between
    /// the axles needs the yaw acceleration, which the differenced gyro makes too noisy, and noise
    /// in a utilisation near the limit biases the inverted μ low), so the four wheels are inverted
    /// together; running straight, each wheel alone from its own longitudinal force (which tells the
    /// sides of a μ-split apart).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        e: &Estimation,
        v: &Vehicle,
        ts: f64,
        x: [f64; 3],
        delta: f64,
        kappa: &[f64; 4],
        fz: &[f64; 4],
        tires: &[super::tire::WheelTire; 4],
        force: &[[f64; 2]; 4],
        transient: bool,
    ) {
        let common = common_slip(kappa, fz, tires, force);
        let kappa: [f64; 4] = core::array::from_fn(|i| kappa[i] - common);
        let kappa = &kappa;
        let q = e.mu_process * e.mu_process * ts;
        for var in self.var.iter_mut() {
            *var = (*var + q).min(P0);
        }
        let pos = wheel_positions(v);
        let coeffs = wheel_speed_coeffs(v, delta);
        let alpha: [f64; 4] = core::array::from_fn(|i| {
            let (xi, yi) = pos[i];
            let steer = if i < 2 { delta } else { 0.0 };
            slip_angle(x[0] - yi * x[2], x[1] + xi * x[2], steer).0
        });
        let usable: [bool; 4] =
            core::array::from_fn(|i| x[0] + coeffs[i] * x[2] >= VX_MIN && fz[i] >= FZ_MIN);
        let lateral = force.iter().map(|f| f[1].abs()).sum::<f64>() > LATERAL_SHARE * fz.iter().sum::<f64>();
        let groups: &[&[usize]] = if lateral { &[&[0, 1, 2, 3]] } else { &[&[0], &[1], &[2], &[3]] };
        for &g in groups {
            if !g.iter().all(|&i| usable[i]) {
                continue;
            }
            let load: f64 = g.iter().map(|&i| fz[i]).sum();
            let sum = |f: &dyn Fn(usize) -> [f64; 2]| {
                // f(i) once per wheel: each is a tire evaluation.
                let (a, b) = g.iter().fold((0.0, 0.0), |(a, b), &i| {
                    let [x, y] = f(i);
                    (a + x, b + y)
                });
                libm::hypot(a, b) / load
            };
            let model = |mu: f64| {
                sum(&|i| {
                    let (fx, fy) = tires[i].forces(mu, kappa[i], alpha[i]);
                    [fz[i] * fx, fz[i] * fy]
                })
            };
            let rho = sum(&|i| force[i]);
            // The road gives at least what the tires use.
            let floor = (rho / e.tire_peak_lateral.max(e.tire_peak_longitudinal)).min(MU_MAX);
            let held = g.iter().map(|&i| self.mu[i]).sum::<f64>() / g.len() as f64;
            for &i in g {
                self.mu[i] = self.mu[i].max(floor);
            }
            // Slip well inside the linear range at the current estimate tells nothing of μ but the
            // sensors' noise; forces beyond the model's at any μ (not near the limit) only the
            // lower bound; nor do forces that lag their slips.
            let linear = g
                .iter()
                .map(|&i| {
                    fz[i]
                        * (e.tire_slip_stiffness * kappa[i].abs()
                            + e.tire_cornering_stiffness * alpha[i].abs())
                })
                .sum::<f64>()
                / load;
            if transient || linear < LINEAR_SPAN * held {
                continue;
            }
            // A utilisation beyond the model's at MU_MAX reads as MU_MAX (with its small
            // sensitivity) rather than being dropped: dropping the high side of a noisy
            // measurement would bias the estimate low.
            let (f_lo, f_hi) = (model(MU_MIN), model(MU_MAX));
            let (mu_seen, sensitivity) = if rho >= f_hi {
                (MU_MAX, (f_hi - model(MU_MAX - SLOPE_STEP)) / SLOPE_STEP)
            } else if rho <= f_lo {
                (MU_MIN, (model(MU_MIN + SLOPE_STEP) - f_lo) / SLOPE_STEP)
            } else {
                invert(&model, rho, (MU_MIN, f_lo), (MU_MAX, f_hi))
            };
            let sigma = e.mu_noise / sensitivity.max(1e-6);
            for &i in g {
                let gain = self.var[i] / (self.var[i] + sigma * sigma);
                self.mu[i] = (self.mu[i] + gain * (mu_seen - self.mu[i])).clamp(MU_MIN, MU_MAX);
                self.var[i] *= 1.0 - gain;
            }
        }
    }
}

/// The part of the four slip ratios that the speed reference's error explains: an error δ of the
/// estimated Vx shifts every wheel's slip by about −δ/Vx alike, whatever its force, while real
/// slips follow each wheel's own force. Each wheel's slip less the slip its measured force needs
/// in the tire's linear range; when all four lean the same way, the smallest of them (what all
/// share), at most [`COMMON_SLIP_MAX`] — provided the wheel that shows it does not itself push
/// that way with more than [`COMMON_SLIP_FORCE`] of its load. A braking (driving) car's wheels
/// all slip backwards (forwards) with their forces, near the limit beyond their linear slip, and
/// that slip is real: taking it out would read every wheel as gripping more than it does. A wheel
/// that carries little force in that direction is the speed reference a production ESC trusts.
/// Without the rule a coasting car whose speed estimate runs 1.4 % low reads as four tires at
/// their limit, and μ̂ falls to its floor on a dry road.
fn common_slip(
    kappa: &[f64; 4],
    fz: &[f64; 4],
    tires: &[super::tire::WheelTire; 4],
    force: &[[f64; 2]; 4],
) -> f64 {
    let load = |i: usize| fz[i].max(FZ_MIN);
    let residual: [f64; 4] =
        core::array::from_fn(|i| kappa[i] - force[i][0] / (tires[i].slip_stiffness() * load(i)));
    let sign = if residual.iter().all(|r| *r > 0.0) {
        1.0
    } else if residual.iter().all(|r| *r < 0.0) {
        -1.0
    } else {
        return 0.0;
    };
    let least = (1..4).fold(0, |m, i| if libm::fabs(residual[i]) < libm::fabs(residual[m]) { i } else { m });
    if sign * force[least][0] > COMMON_SLIP_FORCE * load(least) {
        return 0.0;
    }
    sign * libm::fabs(residual[least]).min(COMMON_SLIP_MAX)
}

/// The μ in the bracket `(lo, f(lo))`, `(hi, f(hi))` at which the increasing `model` gives `rho`,
/// by false position with the Illinois modification (a few evaluations where bisection needs
/// eight), and the model's slope ∂ρ/∂μ there (from the final bracket).
fn invert(model: &dyn Fn(f64) -> f64, rho: f64, lo: (f64, f64), hi: (f64, f64)) -> (f64, f64) {
    // (μ, the model there, the value false position uses: halved on the side that stays).
    let (mut a, mut b) = ((lo.0, lo.1, lo.1), (hi.0, hi.1, hi.1));
    let mut side = 0;
    for _ in 0..STEPS {
        let x = b.0 - (b.2 - rho) * (b.0 - a.0) / (b.2 - a.2);
        let fx = model(x);
        if fx < rho {
            a = (x, fx, fx);
            if side == -1 {
                b.2 = rho + 0.5 * (b.2 - rho);
            }
            side = -1;
        } else {
            b = (x, fx, fx);
            if side == 1 {
                a.2 = rho + 0.5 * (a.2 - rho);
            }
            side = 1;
        }
        if b.0 - a.0 < TOLERANCE || (fx - rho).abs() < 1e-4 {
            break;
        }
    }
    let secant = (b.1 - a.1) / (b.0 - a.0);
    let x = if secant > 0.0 { a.0 + (rho - a.1) / secant } else { 0.5 * (a.0 + b.0) };
    let x = x.clamp(lo.0, hi.0);
    // A wide final bracket (stopped on the residual): the slope from a central difference at x.
    let slope = if b.0 - a.0 > 2.0 * TOLERANCE {
        let h = 0.5 * TOLERANCE;
        (model(x + h) - model(x - h)) / (2.0 * h)
    } else {
        secant
    };
    (x, slope.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inversion_finds_the_friction_and_the_slope() {
        // A saturating curve of the kind the tire gives at a fixed slip: ρ(μ) = 0.5 tanh(2 μ).
        let model = |mu: f64| 0.5 * libm::tanh(2.0 * mu);
        for truth in [0.2, 0.35, 0.6, 0.9, 1.2] {
            let rho = model(truth);
            let (mu, slope) = invert(&model, rho, (MU_MIN, model(MU_MIN)), (MU_MAX, model(MU_MAX)));
            assert!((mu - truth).abs() < 1e-3, "{truth}: {mu}");
            let exact = 1.0 / libm::cosh(2.0 * truth).powi(2);
            assert!((slope - exact).abs() < 0.02 * exact.max(0.05), "{truth}: {slope} vs {exact}");
        }
    }

    type Tires = [super::super::tire::WheelTire; 4];

    /// The default estimator and car running straight at 20 m/s, 4 kN on each wheel.
    fn straight_at_20_mps() -> (Estimation, Vehicle, [f64; 4], Tires, [f64; 3]) {
        let e = Estimation::default();
        let fz = [4000.0; 4];
        let tires: Tires = core::array::from_fn(|i| super::super::tire::WheelTire::new(&e, fz[i]));
        (e, Vehicle::default(), fz, tires, [20.0, 0.0, 0.0])
    }

    /// The forces the tires give at slips `kappa` (no slip angle) on roads `mu`, as measured.
    fn measured(tires: &Tires, fz: &[f64; 4], mu: [f64; 4], kappa: &[f64; 4]) -> [[f64; 2]; 4] {
        core::array::from_fn(|i| {
            let (fx, fy) = tires[i].forces(mu[i], kappa[i], 0.0);
            [fx * fz[i], fy * fz[i]]
        })
    }

    #[test]
    fn friction_is_held_in_the_linear_range_and_found_at_the_limit() {
        let (e, v, fz, tires, x) = straight_at_20_mps();
        // Braking straight on μ 0.3 at the tire's limit (κ −0.1), the measured force the tire's.
        let kappa = [-0.1; 4];
        let force = measured(&tires, &fz, [0.3; 4], &kappa);
        let mut f = Friction::new(&e);
        for _ in 0..100 {
            f.step(&e, &v, 0.01, x, 0.0, &kappa, &fz, &tires, &force, false);
        }
        for mu in f.mu {
            assert!((mu - 0.3).abs() < 0.02, "{mu}");
        }
        // A small slip says nothing: the estimate stays where it is.
        let small = [-0.005; 4];
        let force: [[f64; 2]; 4] =
            core::array::from_fn(|i| [tires[i].forces(0.3, small[i], 0.0).0 * fz[i], 0.0]);
        let mut f = Friction::new(&e);
        for _ in 0..100 {
            f.step(&e, &v, 0.01, x, 0.0, &small, &fz, &tires, &force, false);
        }
        assert_eq!(f.mu, [e.mu_initial; 4]);
    }

    #[test]
    fn a_speed_estimate_off_by_a_common_slip_is_not_read_as_a_tire_at_its_limit() {
        let (e, v, fz, tires, x) = straight_at_20_mps();
        // Coasting (no force on any wheel) with the speed estimate 1.4 % low: every wheel seems to
        // slip +1.4 %, which at the tire's slip stiffness needs 0.45 of the load. The estimate holds.
        let kappa = [0.014; 4];
        let force = [[0.0; 2]; 4];
        assert_eq!(common_slip(&kappa, &fz, &tires, &force), 0.014);
        let mut f = Friction::new(&e);
        for _ in 0..100 {
            f.step(&e, &v, 0.01, x, 0.0, &kappa, &fz, &tires, &force, false);
        }
        assert_eq!(f.mu, [e.mu_initial; 4]);
        // Slips that differ with their forces are slips: braking on a μ-split, the left wheels at
        // 2 % on μ 0.9, the right ones locked up to 10 % on μ 0.2, each side's μ is found.
        let kappa = [-0.02, -0.1, -0.02, -0.1];
        let mu = [0.9, 0.2, 0.9, 0.2];
        let force = measured(&tires, &fz, mu, &kappa);
        assert_eq!(common_slip(&kappa, &fz, &tires, &force), 0.0);
        let mut f = Friction::new(&e);
        for _ in 0..100 {
            f.step(&e, &v, 0.01, x, 0.0, &kappa, &fz, &tires, &force, false);
        }
        for i in [1, 3] {
            assert!((f.mu[i] - 0.2).abs() < 0.02, "{:?}", f.mu);
        }
        for i in [0, 2] {
            assert!((f.mu[i] - 0.9).abs() < 0.1, "{:?}", f.mu);
        }
        // Braking on one road near its limit, every wheel alike: the slips are the brakes', not
        // the speed reference's; μ̂ comes down to the road's from the dry prior.
        for (mu, k) in [(0.3, -0.03), (0.5, -0.04), (0.9, -0.04)] {
            let kappa = [k; 4];
            let force = measured(&tires, &fz, [mu; 4], &kappa);
            assert_eq!(common_slip(&kappa, &fz, &tires, &force), 0.0);
            let mut f = Friction::new(&e);
            for _ in 0..100 {
                f.step(&e, &v, 0.01, x, 0.0, &kappa, &fz, &tires, &force, false);
            }
            for m in f.mu {
                assert!((m - mu).abs() < 0.03, "μ {mu}, κ {k}: {:?}", f.mu);
            }
        }
    }
}
