//! The estimator's tire: a Magic Formula fitted to the car's own tire (what a supplier measures on
//! a tire test rig), with stiffness and peak varying linearly with load. The controllers keep the
//! paper's LuGre model; the estimator needs a model that is right in the linear range, where the
//! lateral filter takes Vy from it, and whose force grows with μ the way the road's does
//! (`docs/estimation.md`, "Why the estimator has its own tire").
//!
//! Pure slip, per unit load: `F/(μ Fz) = d sin(C atan(B s − E (B s − atan(B s))))` with the
//! slip stiffness per load `k = B C d μ` independent of μ (only the peak scales with the road),
//! `s` the slip ratio or the slip angle [rad]. Combined slip by normalised slips: `sx = κ/κm`,
//! `sy = α/αm`, `σ = ‖(sx, sy)‖`, `Fx = (sx/σ) Fx0(σ κm)`, `Fy = (sy/σ) Fy0(σ αm)`.

use crate::params::Estimation;

/// Load at which the fitted values hold [N].
pub const FZ_NOMINAL: f64 = 4000.0;

/// One pure-slip curve's shape at a load: slip stiffness per load `k`, peak per μ Fz `d`, shape
/// `c`, curvature `e`, and `phi`, the inner argument at the peak (it depends on `c` and `e` only,
/// so it is found once per load, not once per friction).
#[derive(Clone, Copy, Debug)]
struct Shape {
    k: f64,
    d: f64,
    c: f64,
    e: f64,
    phi: f64,
}

impl Shape {
    fn new(k: f64, d: f64, c: f64, e: f64) -> Self {
        // The peak is where the inner argument reaches tan(π / 2C).
        let target = libm::tan(core::f64::consts::PI / (2.0 * c));
        let mut phi = target;
        for _ in 0..4 {
            let h = (1.0 - e) * phi + e * libm::atan(phi) - target;
            let dh = (1.0 - e) + e / (1.0 + phi * phi);
            phi -= h / dh;
        }
        Shape { k, d, c, e, phi }
    }

    /// `(B, D, slip at the peak)` on friction `mu`.
    fn at(&self, mu: f64) -> (f64, f64, f64) {
        let d = self.d * mu;
        let b = self.k / (self.c * d);
        (b, d, self.phi / b)
    }

    fn eval(&self, b: f64, d: f64, x: f64) -> f64 {
        let bx = b * x;
        d * libm::sin(self.c * libm::atan(bx - self.e * (bx - libm::atan(bx))))
    }
}

/// The estimator's tire under one load: evaluate it at any friction and slip with [`Self::forces`].
#[derive(Clone, Copy, Debug)]
pub struct WheelTire {
    lat: Shape,
    long: Shape,
}

impl WheelTire {
    pub fn new(e: &Estimation, fz: f64) -> Self {
        Tire::new(e).wheels(e, &[fz; 4])[0]
    }

    /// The longitudinal slip stiffness per unit load at this load, ∂(Fx/Fz)/∂κ at κ = 0 [-].
    pub fn slip_stiffness(&self) -> f64 {
        self.long.k
    }

    /// Forces per unit load (Fx/Fz, Fy/Fz) at slip ratio `kappa` and ISO slip angle `alpha` [rad]
    /// (a positive angle gives a negative lateral force), on friction `mu`.
    pub fn forces(&self, mu: f64, kappa: f64, alpha: f64) -> (f64, f64) {
        let (bx, dx, kx) = self.long.at(mu);
        let (by, dy, ky) = self.lat.at(mu);
        let (sx, sy) = (kappa / kx, alpha / ky);
        let s = libm::hypot(sx, sy);
        if s < 1e-12 {
            return (0.0, 0.0);
        }
        let fx = sx / s * self.long.eval(bx, dx, s * kx);
        let fy = -(sy / s) * self.lat.eval(by, dy, s * ky);
        (fx, fy)
    }
}

/// The estimator's tire for one parameter set: the longitudinal shape depends on the parameters
/// alone and is found once (its φ by Newton's method), the lateral one with each wheel's load.
#[derive(Clone, Copy, Debug)]
pub struct Tire {
    long: Shape,
}

impl Tire {
    pub fn new(e: &Estimation) -> Self {
        let long = Shape::new(
            e.tire_slip_stiffness,
            e.tire_peak_longitudinal,
            e.tire_shape_longitudinal,
            e.tire_curvature_longitudinal,
        );
        Tire { long }
    }

    /// The four wheels' tires at their loads `fz` [N].
    pub fn wheels(&self, e: &Estimation, fz: &[f64; 4]) -> [WheelTire; 4] {
        let long = self.long;
        core::array::from_fn(|i| {
            let dz = fz[i] / FZ_NOMINAL - 1.0;
            let peak = (1.0 + e.tire_peak_load * dz).max(0.1);
            WheelTire {
                lat: Shape::new(
                    e.tire_cornering_stiffness * (1.0 + e.tire_cornering_load * dz).max(0.1),
                    e.tire_peak_lateral * peak,
                    e.tire_shape_lateral,
                    (e.tire_curvature_lateral + e.tire_curvature_load * dz).min(0.95),
                ),
                long: Shape {
                    k: e.tire_slip_stiffness * (1.0 + e.tire_slip_load * dz).max(0.1),
                    d: e.tire_peak_longitudinal * peak,
                    ..long
                },
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn forces(e: &Estimation, mu: f64, fz: f64, kappa: f64, alpha: f64) -> (f64, f64) {
        WheelTire::new(e, fz).forces(mu, kappa, alpha)
    }

    #[test]
    fn the_slope_at_zero_is_the_stiffness_and_the_peak_scales_with_mu() {
        let e = Estimation::default();
        let h = 1e-6;
        let (_, fy) = forces(&e, 0.9, FZ_NOMINAL, 0.0, h);
        assert!((-fy / h - e.tire_cornering_stiffness).abs() < 1e-3 * e.tire_cornering_stiffness);
        let (fx, _) = forces(&e, 0.35, FZ_NOMINAL, h, 0.0);
        assert!((fx / h - e.tire_slip_stiffness).abs() < 1e-3 * e.tire_slip_stiffness);
        let peak = |mu: f64| {
            (1..400).map(|k| -forces(&e, mu, FZ_NOMINAL, 0.0, k as f64 * 1e-3).1).fold(0.0, f64::max)
        };
        for mu in [0.35, 0.9] {
            assert!((peak(mu) - mu * e.tire_peak_lateral).abs() < 1e-3, "{mu}: {}", peak(mu));
        }
        // Combined slip stays inside the friction ellipse.
        let (fx, fy) = forces(&e, 0.9, FZ_NOMINAL, 0.1, 0.1);
        assert!((fx / e.tire_peak_longitudinal).hypot(fy / e.tire_peak_lateral) <= 0.9 + 1e-9);
    }
}
