//! Safety-requirements adaptive strategy (paper eqs. (19)–(21)): weights and slip limits from the
//! stability index ξ, the longitudinal acceleration Ax and the friction μ. A pure function.
//!
//! ```text
//! Γy = S1 ξ² + S2  (ξ ≤ 0),   S2        (ξ > 0)
//! Γγ = S3 − S4 Γy  (ξ ≤ 0),   S3 − S2   (ξ > 0)
//! ζ  = ν / (1 + exp(τ (1 + Ax/(μg)))) + ν / (1 + exp(τ (1 − Ax/(μg))))
//! κup,f = κup − ζ, κup,r = κup + ζ   (Ax ≥ 0: the unloaded front gets the tighter limit)
//! κup,f = κup + ζ, κup,r = κup − ζ   (Ax < 0: the unloaded rear gets the tighter limit)
//! ```
//!
//! Two departures from the paper, each a parameter (`docs/stability.md`, "Where evsc departs from
//! the paper"): the ξ-driven rise S1 ξ² of Γy is scaled by a sideslip gate g(|β|) ∈ [0, 1]
//! (`beta_gate_*`; g = 1 everywhere is the paper), and with `tighten_unloaded` false the unloaded
//! axle keeps κup instead of κup − ζ.
//!
//! Weights never go below `weight_floor`, limits never below `kappa_floor`. Γγ is continuous at
//! ξ = 0 when S4 = 1 (the default); the limits jump at Ax = 0 by 2 ζ(0) = 4ν/(1 + e^τ), 6e-4 with
//! the defaults, as in the paper's formula.

use crate::params::Adaptive;
use crate::G;

/// Weights and slip limits for the NMPC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Requirements {
    /// Weight of the lateral-speed term Γy.
    pub gamma_y: f64,
    /// Weight of the yaw-rate term Γγ.
    pub gamma_r: f64,
    /// Slip-ratio limits, front and rear (the inputs are bounded by ±these).
    pub kappa_front: f64,
    pub kappa_rear: f64,
}

/// ζ of (20).
pub fn relaxation(a: &Adaptive, ax: f64, mu: f64) -> f64 {
    let r = ax / (mu.max(1e-3) * G);
    a.nu / (1.0 + libm::exp(a.tau * (1.0 + r))) + a.nu / (1.0 + libm::exp(a.tau * (1.0 - r)))
}

/// Share g ∈ [0, 1] of the ξ-driven rise of Γy at sideslip `beta` [rad] and friction `mu`: 0 while
/// |β| is that of a healthy turn, 1 beyond the band, linear between. A steady turn well inside the
/// tires' grip can read ξ < 0 (the linear range ends early on a slippery road) with the car far from
/// trouble; there the rise would trade the driver's yaw rate for lateral speed the car does not need.
pub fn sideslip_gate(a: &Adaptive, beta: f64, mu: f64) -> f64 {
    let (lo, hi) = a.sideslip_gate_band(mu);
    crate::math::ramp(beta.abs(), lo, hi)
}

/// Weights and limits for stability index `xi`, acceleration `ax` [m/s²], friction `mu` and
/// sideslip `beta` [rad].
pub fn requirements(a: &Adaptive, xi: f64, ax: f64, mu: f64, beta: f64) -> Requirements {
    let gamma_y = if xi <= 0.0 { a.s1 * sideslip_gate(a, beta, mu) * xi * xi + a.s2 } else { a.s2 };
    let gamma_r = if xi <= 0.0 { a.s3 - a.s4 * gamma_y } else { a.s3 - a.s2 };
    let z = relaxation(a, ax, mu);
    let tight = if a.tighten_unloaded { a.kappa_up - z } else { a.kappa_up };
    let (f, r) = if ax >= 0.0 { (tight, a.kappa_up + z) } else { (a.kappa_up + z, tight) };
    Requirements {
        gamma_y: gamma_y.max(a.weight_floor),
        gamma_r: gamma_r.max(a.weight_floor),
        kappa_front: f.max(a.kappa_floor),
        kappa_rear: r.max(a.kappa_floor),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's strategy: no sideslip gate, (21) as written.
    fn paper() -> Adaptive {
        Adaptive {
            beta_gate_low: 0.0,
            beta_gate_high: 0.0,
            beta_gate_floor: 0.0,
            tighten_unloaded: true,
            ..Adaptive::default()
        }
    }

    #[test]
    fn weights_are_monotone_in_xi_and_continuous_at_zero() {
        let a = paper();
        let mut last = requirements(&a, -2.0, 0.0, 0.8, 0.0);
        for i in 1..=300 {
            let xi = -2.0 + i as f64 * 0.01;
            let r = requirements(&a, xi, 0.0, 0.8, 0.0);
            assert!(r.gamma_y <= last.gamma_y + 1e-12, "Γy rises at ξ = {xi}");
            assert!(r.gamma_r >= last.gamma_r - 1e-12, "Γγ falls at ξ = {xi}");
            last = r;
        }
        let below = requirements(&a, -1e-9, 0.0, 0.8, 0.0);
        let above = requirements(&a, 1e-9, 0.0, 0.8, 0.0);
        assert!((below.gamma_y - above.gamma_y).abs() < 1e-6);
        assert!((below.gamma_r - above.gamma_r).abs() < 1e-6);
        // In Θout the lateral speed matters most; in Θin the yaw rate.
        let out = requirements(&a, -2.0, 0.0, 0.8, 0.0);
        let inside = requirements(&a, 1.0, 0.0, 0.8, 0.0);
        assert!(out.gamma_y / out.gamma_r > inside.gamma_y / inside.gamma_r);
    }

    #[test]
    fn limits_are_ordered_as_eq_21_and_stay_positive() {
        let a = paper();
        for mu in [0.2, 0.5, 0.9] {
            for i in -20..=20 {
                let ax = i as f64 * 0.05 * mu * G;
                let r = requirements(&a, 0.5, ax, mu, 0.0);
                assert!(r.kappa_front >= a.kappa_floor && r.kappa_rear >= a.kappa_floor);
                if ax > 0.0 {
                    assert!(r.kappa_front <= r.kappa_rear);
                } else if ax < 0.0 {
                    assert!(r.kappa_front >= r.kappa_rear);
                }
            }
        }
        // The relaxation grows towards the friction limit and is continuous in Ax away from 0.
        assert!(relaxation(&a, 0.9 * 0.8 * G, 0.8) > relaxation(&a, 0.3 * 0.8 * G, 0.8));
        let jump = requirements(&a, 0.5, 1e-12, 0.8, 0.0).kappa_front
            - requirements(&a, 0.5, -1e-12, 0.8, 0.0).kappa_front;
        assert!(jump.abs() <= 4.0 * a.nu / (1.0 + libm::exp(a.tau)) + 1e-12);
        let big = Adaptive { nu: 0.5, ..a };
        assert_eq!(requirements(&big, 0.0, 1.5 * 0.8 * G, 0.8, 0.0).kappa_front, big.kappa_floor);
    }

    #[test]
    fn the_gate_holds_the_weights_of_a_healthy_turn_and_opens_beyond_it() {
        let a = Adaptive::default();
        let mu = 0.6;
        let (lo, hi) = a.sideslip_gate_band(mu);
        assert!(lo >= a.beta_gate_floor && hi > lo);
        let inside = requirements(&a, 0.5, 0.0, mu, 0.0);
        // Healthy sideslip: ξ < 0 does not move the weights off those of Θin.
        let healthy = requirements(&a, -0.8, 0.0, mu, 0.5 * lo);
        assert!((healthy.gamma_y - inside.gamma_y).abs() < 1e-12);
        assert!((healthy.gamma_r - inside.gamma_r).abs() < 1e-12);
        // Beyond the band, the paper's weights exactly; continuous and monotone across it.
        let out = requirements(&a, -0.8, 0.0, mu, -1.01 * hi);
        let paper_out = requirements(&paper(), -0.8, 0.0, mu, 0.0);
        assert!((out.gamma_y - paper_out.gamma_y).abs() < 1e-12);
        let mut last = healthy.gamma_y;
        for i in 0..=100 {
            let beta = lo + (hi - lo) * i as f64 / 100.0;
            let g = requirements(&a, -0.8, 0.0, mu, beta).gamma_y;
            assert!(g >= last - 1e-12 && g - last < 0.05 * a.s1, "β {beta}: {last} → {g}");
            last = g;
        }
        assert!((sideslip_gate(&a, 0.3, mu) - 1.0).abs() < 1e-12);
        // The floor: on a slippery road the band does not start below it.
        assert_eq!(a.sideslip_gate_band(0.1).0, a.beta_gate_floor);
    }

    #[test]
    fn without_tightening_the_unloaded_axle_keeps_kappa_up() {
        let a = Adaptive::default();
        let g = 0.8 * G;
        let brake = requirements(&a, 0.5, -0.7 * g, 0.8, 0.0);
        assert_eq!(brake.kappa_rear, a.kappa_up);
        assert!(brake.kappa_front > a.kappa_up);
        let drive = requirements(&a, 0.5, 0.7 * g, 0.8, 0.0);
        assert_eq!(drive.kappa_front, a.kappa_up);
        assert!(drive.kappa_rear > a.kappa_up);
        let tight = requirements(&paper(), 0.5, -0.7 * g, 0.8, 0.0);
        assert!(tight.kappa_rear < a.kappa_up);
    }
}
