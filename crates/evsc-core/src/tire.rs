//! Steady-state combined-slip LuGre tire (paper eqs. (2)–(4)) and the modified lateral model with
//! longitudinal force (5).
//!
//! Inputs are slip velocities, not slip ratios, so nothing divides by the wheel speed:
//!
//! * `vrx = Re ω − Vx_i` — longitudinal slip velocity [m/s] (positive when driving);
//! * `vry = −Vx_i α_i` — lateral slip velocity [m/s], α_i the ISO 8855 slip angle, so a positive
//!   slip angle gives a negative (rightward) lateral force;
//! * `re_omega = Re ω` — wheel surface speed [m/s].
//!
//! ```text
//! ‖vr‖ = sqrt(vrx² + vry²)
//! g    = C2 + (C1 − C2) exp(−sqrt(‖vr‖ / C3))
//! Fx   = Fz vrx [ σ0 / (σ0 ‖vr‖ / (μ g) + σ2 |Re ω|) + σ1 ]
//! Fy   = Fz vry [ σ0 / (σ0 ‖vr‖ / (μ g) + σ2 |Re ω|) + σ1 ]
//! ```
//!
//! Regularization: ‖vr‖ is `sqrt(vrx² + vry² + SLIP_EPS²)` and |Re ω| is `sqrt((Re ω)² + ROLL_EPS²)`,
//! which keeps the model smooth (so Jacobians exist everywhere) and finite at standstill. The change
//! in force is below 0.1 % of Fz at any slip.

use crate::math::{smooth_abs_of, Real, X4};
use crate::params::Tire;

/// Regularization of the slip-velocity norm [m/s].
pub const SLIP_EPS: f64 = 1e-3;
/// Regularization of the wheel surface speed |Re ω| [m/s].
pub const ROLL_EPS: f64 = 1e-2;

/// Longitudinal and lateral tire force in the wheel frame [N].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Forces {
    pub fx: f64,
    pub fy: f64,
}

/// Partial derivatives of [`Forces`] with respect to `(vrx, vry, re_omega)` [N·s/m].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForcePartials {
    pub fx: [f64; 3],
    pub fy: [f64; 3],
}

/// Combined-slip LuGre forces (2).
pub fn lugre(t: &Tire, mu: f64, fz: f64, vrx: f64, vry: f64, re_omega: f64) -> Forces {
    let (fx, fy) = lugre_of(t, mu, fz, vrx, vry, re_omega);
    Forces { fx, fy }
}

/// [`lugre`] in any [`Real`]: `(Fx, Fy)`.
pub fn lugre_of<T: Real>(t: &Tire, mu: f64, fz: f64, vrx: T, vry: T, re_omega: T) -> (T, T) {
    let n = (vrx * vrx + vry * vry + SLIP_EPS * SLIP_EPS).sqrt();
    // Stribeck curve (4).
    let g = (-(n / t.stribeck_c3).sqrt()).exp() * (t.stribeck_c1 - t.stribeck_c2) + t.stribeck_c2;
    let w = smooth_abs_of(re_omega, ROLL_EPS);
    let a = T::cst(t.sigma0) / (n * t.sigma0 / (g * mu) + w * t.sigma2) + t.sigma1;
    (vrx * fz * a, vry * fz * a)
}

/// Combined-slip LuGre forces (2) with their partial derivatives (written with few divisions:
/// it runs for every tire at every prediction step).
pub fn lugre_partials(
    t: &Tire,
    mu: f64,
    fz: f64,
    vrx: f64,
    vry: f64,
    re_omega: f64,
) -> (Forces, ForcePartials) {
    let (f, p, _) = lugre_core::<f64, false>(t, mu, fz, vrx, vry, re_omega).scalar();
    (f, p)
}

/// [`lugre_partials`] and the second derivative of (Fx, Fy) along `(vrx, vry, re_omega)' = (1, 0, 1)`
/// — the direction a slip ratio moves them (`vrx = κ Vx_i`, `Re ω = Vx_i (1 + κ)`), so that
/// `∂²F/∂κ² = Vx_i² ·` this. The Newton solver's input curvature.
pub fn lugre_partials_slip2(
    t: &Tire,
    mu: f64,
    fz: f64,
    vrx: f64,
    vry: f64,
    re_omega: f64,
) -> (Forces, ForcePartials, [f64; 2]) {
    lugre_core::<f64, true>(t, mu, fz, vrx, vry, re_omega).scalar()
}

#[inline(always)]
fn lugre_core<T: Real, const SLIP2: bool>(t: &Tire, mu: f64, fz: T, vrx: T, vry: T, re_omega: T) -> Lugre<T> {
    // Constants on the right of each operation (commuted where the scalar form had them on the
    // left, which leaves every result unchanged), so that it runs in f64 and in lanes alike.
    let one = T::cst(1.0);
    let n = (vrx * vrx + vry * vry + SLIP_EPS * SLIP_EPS).sqrt();
    let inv_n = one / n;
    // Stribeck curve and its slope: s = sqrt(n / C3), g = C2 + (C1 − C2) e^{−s}.
    let inv_c3 = 1.0 / t.stribeck_c3;
    let sq = (n * inv_c3).sqrt();
    let e = (-sq).exp();
    let dc = t.stribeck_c1 - t.stribeck_c2;
    let g = e * dc + t.stribeck_c2;
    // One reciprocal each of s, g and w, shared by every quotient below (divisions are the
    // evaluation's latency).
    let (inv_sq, inv_g) = (one / sq, one / g);
    let dg_dn = e * (-0.5 * dc) * inv_c3 * inv_sq;
    let w = smooth_abs_of(re_omega, ROLL_EPS);
    let inv_w = one / w;
    let k = inv_g * (t.sigma0 / mu); // σ0 / (μ g)
    let d = k * n + w * t.sigma2;
    let inv_d = one / d;
    let a = inv_d * t.sigma0 + t.sigma1;
    // A = σ0 / D + σ1,  D = σ0 n / (μ g(n)) + σ2 w
    let dd_dn = k * (one - n * dg_dn * inv_g);
    let da_dd = inv_d * (-t.sigma0) * inv_d;
    let da_dn_over_n = da_dd * dd_dn * inv_n;
    let da_dvrx = da_dn_over_n * vrx;
    let da_dvry = da_dn_over_n * vry;
    let w1 = re_omega * inv_w;
    let da_dw = da_dd * t.sigma2 * w1;
    let f = [fz * vrx * a, fz * vry * a];
    let px = [fz * (a + vrx * da_dvrx), fz * vrx * da_dvry, fz * vrx * da_dw];
    let py = [fz * vry * da_dvrx, fz * (a + vry * da_dvry), fz * vry * da_dw];
    let mut slip2 = [T::cst(0.0); 2];
    if SLIP2 {
        // Along (1, 0, 1): n' = vrx/n, n'' = (vry² + ε²)/n³; w' = Re ω/w, w'' = ε_r²/w³.
        let n1 = vrx * inv_n;
        let n2 = (vry * vry + SLIP_EPS * SLIP_EPS) * inv_n * inv_n * inv_n;
        let w2 = inv_w * inv_w * inv_w * (ROLL_EPS * ROLL_EPS);
        // D = (σ0/μ) P(n) + σ2 w with P = n/g: P'' = −n g''/g² − 2 (g − n g') g'/g³.
        let d2g_dn2 = e * dc * (sq + 1.0) * inv_c3 * inv_c3 * (inv_sq * inv_sq * inv_sq * 0.25);
        let inv_g2 = inv_g * inv_g;
        let d2d_dn2 =
            ((-n) * d2g_dn2 * inv_g2 - (g - n * dg_dn) * 2.0 * dg_dn * inv_g2 * inv_g) * (t.sigma0 / mu);
        let d1 = dd_dn * n1 + w1 * t.sigma2;
        let d2 = d2d_dn2 * n1 * n1 + dd_dn * n2 + w2 * t.sigma2;
        // A' = −σ0 D'/D², A'' = σ0 (2 D'²/D³ − D''/D²).
        let a1 = da_dd * d1;
        let a2 = inv_d * t.sigma0 * inv_d * (d1 * 2.0 * d1 * inv_d - d2);
        slip2 = [fz * (a1 * 2.0 + vrx * a2), fz * vry * a2];
    }
    Lugre { f, px, py, slip2 }
}

/// [`lugre_partials`] of the four wheels at once, lane i wheel i (bit for bit the scalar
/// function's values, the four evaluations overlapped).
pub fn lugre_partials_x4(
    t: &Tire,
    mu: f64,
    fz: X4,
    vrx: X4,
    vry: X4,
    re_omega: X4,
) -> [(Forces, ForcePartials); 4] {
    let l = lugre_core::<X4, false>(t, mu, fz, vrx, vry, re_omega);
    core::array::from_fn(|i| {
        let (f, p, _) = l.lane(i);
        (f, p)
    })
}

/// [`lugre_partials_slip2`] of the four wheels at once, lane i wheel i (bit for bit the scalar
/// function's values).
pub fn lugre_partials_slip2_x4(
    t: &Tire,
    mu: f64,
    fz: X4,
    vrx: X4,
    vry: X4,
    re_omega: X4,
) -> [(Forces, ForcePartials, [f64; 2]); 4] {
    let l = lugre_core::<X4, true>(t, mu, fz, vrx, vry, re_omega);
    core::array::from_fn(|i| l.lane(i))
}

/// What [`lugre_core`] gives, in lanes: forces, partials, curvature along the slip ratio.
struct Lugre<T> {
    f: [T; 2],
    px: [T; 3],
    py: [T; 3],
    slip2: [T; 2],
}

impl Lugre<f64> {
    fn scalar(self) -> (Forces, ForcePartials, [f64; 2]) {
        (Forces { fx: self.f[0], fy: self.f[1] }, ForcePartials { fx: self.px, fy: self.py }, self.slip2)
    }
}

impl Lugre<X4> {
    fn lane(&self, i: usize) -> (Forces, ForcePartials, [f64; 2]) {
        let at = |v: X4| v.0[i];
        (
            Forces { fx: at(self.f[0]), fy: at(self.f[1]) },
            ForcePartials { fx: self.px.map(at), fy: self.py.map(at) },
            self.slip2.map(at),
        )
    }
}

/// Decay factor of the modified model (5), `1 − ρ (Fx / (μ Fz))²`, floored at zero so that a
/// longitudinal force beyond the friction circle leaves no lateral force rather than a reversed one.
pub fn decay_factor(t: &Tire, mu: f64, fz: f64, fx: f64) -> f64 {
    let r = fx / (mu * fz);
    let k = 1.0 - t.decay_rho(mu) * r * r;
    if k > 0.0 {
        k
    } else {
        0.0
    }
}

/// Modified lateral force (5): the free-rolling LuGre lateral force (`vrx = 0`, `Re ω = Vx_i`)
/// attenuated by the longitudinal force `fx` the tire carries. Returns the force and its partial
/// derivatives with respect to `vry` and `vx_wheel`.
pub fn modified_lateral_partials(
    t: &Tire,
    mu: f64,
    fz: f64,
    fx: f64,
    vry: f64,
    vx_wheel: f64,
) -> (f64, f64, f64) {
    let k = decay_factor(t, mu, fz, fx);
    let (f, p) = lugre_partials(t, mu, fz, 0.0, vry, vx_wheel);
    (k * f.fy, k * p.fy[1], k * p.fy[2])
}

/// [`modified_lateral_partials`] of the four wheels at once, lane i wheel i (bit for bit).
pub fn modified_lateral_partials_x4(
    t: &Tire,
    mu: f64,
    fz: [f64; 4],
    fx: [f64; 4],
    vry: X4,
    vx_wheel: X4,
) -> [(f64, f64, f64); 4] {
    let l = lugre_partials_x4(t, mu, X4(fz), X4([0.0; 4]), vry, vx_wheel);
    core::array::from_fn(|i| {
        let k = decay_factor(t, mu, fz[i], fx[i]);
        let (f, p) = l[i];
        (k * f.fy, k * p.fy[1], k * p.fy[2])
    })
}

/// Modified lateral force (5), see [`modified_lateral_partials`].
pub fn modified_lateral(t: &Tire, mu: f64, fz: f64, fx: f64, vry: f64, vx_wheel: f64) -> f64 {
    decay_factor(t, mu, fz, fx) * lugre(t, mu, fz, 0.0, vry, vx_wheel).fy
}

/// Forces at slip ratio `kappa` and ISO slip angle `alpha` for a wheel-centre speed `vx` (the
/// usual way to draw tire curves): `vrx = κ vx`, `vry = −vx α`, `Re ω = vx (1 + κ)`.
pub fn lugre_at_slip(t: &Tire, mu: f64, fz: f64, vx: f64, kappa: f64, alpha: f64) -> Forces {
    lugre(t, mu, fz, kappa * vx, -vx * alpha, vx * (1.0 + kappa))
}

/// Small-slip stiffness per unit load [1/rad] (lateral, per radian of slip angle; equally the
/// longitudinal stiffness per unit slip ratio): `σ0/σ2 + σ1 Vx`.
pub fn stiffness_per_load(t: &Tire, vx: f64) -> f64 {
    t.sigma0 / t.sigma2 + t.sigma1 * vx
}

/// Peak of the pure longitudinal (driving) curve at wheel-centre speed `vx`: `(κ at the peak,
/// peak Fx/Fz)`.
pub fn longitudinal_peak(t: &Tire, mu: f64, vx: f64) -> (f64, f64) {
    crate::math::maximize(|k| lugre_at_slip(t, mu, 1.0, vx, k, 0.0).fx, 0.0, 1.0, 400)
}

/// Peak of the pure braking curve: `(κ at the peak (negative), peak −Fx/Fz)`.
pub fn braking_peak(t: &Tire, mu: f64, vx: f64) -> (f64, f64) {
    let (k, f) = crate::math::maximize(|k| -lugre_at_slip(t, mu, 1.0, vx, -k, 0.0).fx, 0.0, 1.0, 400);
    (-k, f)
}

/// Peak of the pure lateral curve: `(|α| at the peak [rad], peak |Fy|/Fz)`.
pub fn lateral_peak(t: &Tire, mu: f64, vx: f64) -> (f64, f64) {
    crate::math::maximize(|a| -lugre_at_slip(t, mu, 1.0, vx, 0.0, a).fy, 0.0, 0.5, 400)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel_err(a: f64, b: f64, scale: f64) -> f64 {
        (a - b).abs() / scale
    }

    /// (vrx, vry, Re ω): small and large slip, braking, locked, near standstill, spinning.
    const SLIP_POINTS: [(f64, f64, f64); 7] = [
        (0.3, -0.2, 16.0),
        (3.0, 0.0, 19.0),
        (-8.0, 1.5, 8.0),
        (-16.0, -2.0, 0.05),
        (0.0, -4.0, 22.0),
        (12.0, 6.0, 30.0),
        (0.01, 0.0, 0.02),
    ];

    /// Every number of a tire evaluation as bits (so that −0 and +0, or two NaNs, are told apart).
    // The conversion is one in the f32 build (evsc-core-f32: `to_bits` gives u32 there).
    #[allow(clippy::useless_conversion)]
    fn bits((f, p, c): (Forces, ForcePartials, [f64; 2])) -> [u64; 10] {
        let v = [f.fx, f.fy, p.fx[0], p.fx[1], p.fx[2], p.fy[0], p.fy[1], p.fy[2], c[0], c[1]];
        v.map(|x| u64::from(x.to_bits()))
    }

    #[test]
    fn four_lanes_give_each_wheel_its_scalar_evaluation_bit_for_bit() {
        let t = Tire::default();
        // Four different wheels per evaluation (loads, slips from small to locked and standstill),
        // rotated so that every point passes through every lane.
        let fz = X4([3500.0, 4200.0, 3100.0, 4800.0]);
        let points: [(f64, f64, f64); 8] =
            core::array::from_fn(|i| SLIP_POINTS.get(i).copied().unwrap_or((-0.0, 0.0, 0.0)));
        for mu in [0.35, 0.85] {
            for s in 0..points.len() {
                let lane = |f: fn((f64, f64, f64)) -> f64| {
                    X4(core::array::from_fn(|k| f(points[(s + k) % points.len()])))
                };
                let (vrx, vry, w) = (lane(|p| p.0), lane(|p| p.1), lane(|p| p.2));
                let four = lugre_partials_slip2_x4(&t, mu, fz, vrx, vry, w);
                let plain = lugre_partials_x4(&t, mu, fz, vrx, vry, w);
                for k in 0..4 {
                    let one = lugre_partials_slip2(&t, mu, fz.0[k], vrx.0[k], vry.0[k], w.0[k]);
                    assert_eq!(bits(four[k]), bits(one), "μ {mu}, lane {k} of rotation {s}");
                    assert_eq!(bits((plain[k].0, plain[k].1, [0.0; 2])), bits((one.0, one.1, [0.0; 2])));
                }
                let fx = [300.0, -1200.0, 0.0, 2500.0];
                let modified = modified_lateral_partials_x4(&t, mu, fz.0, fx, vry, w);
                for k in 0..4 {
                    let one = modified_lateral_partials(&t, mu, fz.0[k], fx[k], vry.0[k], w.0[k]);
                    let b = |(a, b, c): (f64, f64, f64)| [a, b, c].map(f64::to_bits);
                    assert_eq!(b(modified[k]), b(one), "modified, μ {mu}, lane {k} of rotation {s}");
                }
            }
        }
    }

    #[test]
    fn slip_curvature_matches_central_differences_of_the_partials() {
        let t = Tire::default();
        let fz = 4000.0;
        let points = SLIP_POINTS;
        for mu in [0.35, 0.85] {
            for &(vrx, vry, w) in &points {
                let (f, p, c) = lugre_partials_slip2(&t, mu, fz, vrx, vry, w);
                assert_eq!((f, p), lugre_partials(&t, mu, fz, vrx, vry, w));
                // d/ds of the directional first derivative (∂F/∂vrx + ∂F/∂Re ω) at (vrx + s, vry, Re ω + s).
                let dir = |s: f64| {
                    let (_, q) = lugre_partials(&t, mu, fz, vrx + s, vry, w + s);
                    (q.fx[0] + q.fx[2], q.fy[0] + q.fy[2])
                };
                let h = 1e-6 * (1.0 + vrx.abs().max(w.abs()));
                let (px, py) = dir(h);
                let (mx, my) = dir(-h);
                let fd = [(px - mx) / (2.0 * h), (py - my) / (2.0 * h)];
                let scale = fd[0].abs().max(fd[1].abs()).max(1.0);
                for k in 0..2 {
                    assert!(
                        (fd[k] - c[k]).abs() < 1e-5 * scale,
                        "μ {mu} at ({vrx}, {vry}, {w}) [{k}]: analytic {} vs numeric {}",
                        c[k],
                        fd[k]
                    );
                }
            }
        }
    }

    #[test]
    fn partials_match_central_differences() {
        let t = Tire::default();
        let fz = 4000.0;
        let points = [
            (0.3, -0.2, 16.0),   // small combined slip
            (3.0, 0.0, 19.0),    // driving, pure longitudinal
            (-8.0, 1.5, 8.0),    // hard braking
            (-16.0, -2.0, 0.05), // locked wheel
            (0.0, -4.0, 22.0),   // large slip angle
            (12.0, 6.0, 30.0),   // spinning wheel
        ];
        for mu in [0.35, 0.85] {
            for &(vrx, vry, w) in &points {
                let (_, p) = lugre_partials(&t, mu, fz, vrx, vry, w);
                let x = [vrx, vry, w];
                for j in 0..3 {
                    let h = 1e-6 * (1.0 + x[j].abs());
                    let mut xp = x;
                    let mut xm = x;
                    xp[j] += h;
                    xm[j] -= h;
                    let fp = lugre(&t, mu, fz, xp[0], xp[1], xp[2]);
                    let fm = lugre(&t, mu, fz, xm[0], xm[1], xm[2]);
                    let dfx = (fp.fx - fm.fx) / (2.0 * h);
                    let dfy = (fp.fy - fm.fy) / (2.0 * h);
                    let sx = p.fx.iter().fold(1e-9_f64, |m, v| m.max(v.abs()));
                    let sy = p.fy.iter().fold(1e-9_f64, |m, v| m.max(v.abs()));
                    assert!(rel_err(p.fx[j], dfx, sx) < 1e-6, "fx/{j} at {x:?}: {} vs {dfx}", p.fx[j]);
                    assert!(rel_err(p.fy[j], dfy, sy) < 1e-6, "fy/{j} at {x:?}: {} vs {dfy}", p.fy[j]);
                }
            }
        }
    }

    #[test]
    fn forces_never_exceed_friction_by_much_and_oppose_sliding() {
        let t = Tire::default();
        let fz = 4000.0;
        let gmax = t.stribeck_c1.max(t.stribeck_c2);
        for mu in [0.2, 0.85, 1.2] {
            for i in -40..=40 {
                let kappa = i as f64 * 0.025;
                for j in -10..=10 {
                    let alpha = j as f64 * 0.05;
                    let f = lugre_at_slip(&t, mu, fz, 20.0, kappa, alpha);
                    let total = libm::hypot(f.fx, f.fy);
                    // Bounded by μ g_max Fz plus the viscous term.
                    let slip = 20.0 * libm::hypot(kappa, alpha);
                    assert!(total <= fz * (mu * gmax + t.sigma1 * slip) * (1.0 + 1e-9));
                    assert!(f.fx * kappa >= 0.0 && f.fy * alpha <= 0.0);
                }
            }
        }
    }

    /// The calibration targets of `docs/parameters.md` hold for the default set.
    #[test]
    fn default_calibration_is_realistic() {
        let t = Tire::default();
        let v60 = 60.0 / 3.6;
        let s = stiffness_per_load(&t, v60);
        assert!((15.0..=25.0).contains(&s), "cornering stiffness {s} Fz/rad");
        for mu in [0.35, 0.85] {
            let (k, f) = longitudinal_peak(&t, mu, v60);
            assert!((f / mu - 1.0).abs() < 0.15, "mu {mu}: peak {f}");
            assert!((0.05..=0.16).contains(&k), "mu {mu}: slip at peak {k}");
            // Sliding (locked wheel) friction below the peak, as on real tires.
            let locked = -lugre_at_slip(&t, mu, 1.0, v60, -1.0, 0.0).fx;
            assert!(locked < f && locked > 0.5 * f, "mu {mu}: locked {locked} vs peak {f}");
        }
        let (k85, _) = longitudinal_peak(&t, 0.85, v60);
        assert!((0.10..=0.15).contains(&k85), "slip at peak at mu 0.85: {k85}");
        // Steady-state LuGre: the peak falls and moves to smaller slip as speed rises.
        for mu in [0.35, 0.85] {
            let (k30, f30) = longitudinal_peak(&t, mu, 30.0 / 3.6);
            let (k83, f83) = longitudinal_peak(&t, mu, 83.0 / 3.6);
            assert!(f30 > f83 && k30 > k83);
        }
    }

    #[test]
    fn standstill_is_finite_and_zero() {
        let t = Tire::default();
        let f = lugre(&t, 0.85, 4000.0, 0.0, 0.0, 0.0);
        assert_eq!(f, Forces { fx: 0.0, fy: 0.0 });
        let (_, p) = lugre_partials(&t, 0.85, 4000.0, 0.0, 0.0, 0.0);
        assert!(p.fx.iter().chain(p.fy.iter()).all(|v| v.is_finite()));
    }

    #[test]
    fn small_slip_stiffness_is_sigma0_over_sigma2_plus_viscous() {
        let t = Tire::default();
        let fz = 4000.0;
        let vx = 20.0;
        let alpha = 1e-5;
        let fy = lugre_at_slip(&t, 0.85, fz, vx, 0.0, alpha).fy;
        let c_alpha = -fy / alpha / fz;
        let expected = t.sigma0 / t.sigma2 + t.sigma1 * vx;
        assert!((c_alpha - expected).abs() / expected < 1e-3, "{c_alpha} vs {expected}");
    }

    #[test]
    fn modified_model_equals_lugre_without_longitudinal_force_and_decays_parabolically() {
        let t = Tire::default();
        let (fz, mu, vx) = (4000.0, 0.85, 16.0);
        for alpha in [0.01, 0.05, 0.2] {
            let lug = lugre_at_slip(&t, mu, fz, vx, 0.0, alpha).fy;
            let m0 = modified_lateral(&t, mu, fz, 0.0, -vx * alpha, vx);
            assert!((lug - m0).abs() <= 1e-12 * lug.abs());
            let fx = 0.5 * mu * fz;
            let m1 = modified_lateral(&t, mu, fz, fx, -vx * alpha, vx);
            let rho = t.decay_rho(mu);
            assert!((m1 - lug * (1.0 - rho * 0.25)).abs() <= 1e-12 * lug.abs());
        }
        // Beyond the friction circle nothing is left, and the sign never flips.
        assert_eq!(modified_lateral(&t, mu, fz, 2.0 * mu * fz, -1.0, vx), 0.0);
    }
}
