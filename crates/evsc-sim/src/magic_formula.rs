//! The plant's tires: Pacejka's Magic Formula with the published coefficient set of Bakker, Nyborg
//! & Pacejka (1987, SAE 870421) — the "Michelin MXV8" set reproduced in many texts — and combined
//! slip by normalized slips.
//!
//! Pure slip (Fz in kN, slip ratio in %, slip angle in degrees, forces in N):
//!
//! ```text
//! y(x) = D sin(C atan(B x − E (B x − atan(B x))))
//! lateral:       C = a0, D = μ (a1 Fz² + a2 Fz), BCD = a3 sin(a4 atan(a5 Fz)), E = a6 Fz² + a7 Fz + a8
//! longitudinal:  C = b0, D = μ (b1 Fz² + b2 Fz), BCD = (b3 Fz² + b4 Fz) exp(−b5 Fz), E = b6 Fz² + b7 Fz + b8
//! ```
//!
//! Friction scaling: the set was measured on a dry surface, taken here as μ = 1, and the road's μ
//! scales the peak D while the slip stiffness BCD stays (MF's λμ scaling). Shifts and camber terms
//! are zero.
//!
//! Combined slip: with the pure-slip peak positions x_m, the normalized slips `sx = κ/κm`,
//! `sy = α/αm` and `s = ‖(sx, sy)‖` give `Fx = (sx/s) Fx0(s κm)`, `Fy = (sy/s) Fy0(s αm)`: each
//! pure curve is kept, and under combined slip the force follows a friction ellipse.

const A: [f64; 9] = [1.30, -22.1, 1011.0, 1078.0, 1.82, 0.208, 0.0, -0.354, 0.707];
const B: [f64; 9] = [1.65, -21.3, 1144.0, 49.6, 226.0, 0.069, -0.006, 0.056, 0.486];

/// One pure-slip curve at a given load and friction: `y(x) = D sin(C atan(B x − E(B x − atan B x)))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curve {
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub e: f64,
    /// Slip at the peak, in the curve's own unit (% or deg).
    pub x_peak: f64,
}

impl Curve {
    fn new(bcd: f64, c: f64, d: f64, e: f64) -> Self {
        let b = bcd / (c * d);
        // Peak where the inner argument reaches tan(π/(2C)): (1 − E) φ + E atan φ = tan(π/(2C)).
        let target = (core::f64::consts::PI / (2.0 * c)).tan();
        let mut phi = target;
        for _ in 0..4 {
            let h = (1.0 - e) * phi + e * (phi).atan() - target;
            let dh = (1.0 - e) + e / (1.0 + phi * phi);
            phi -= h / dh;
        }
        Curve { b, c, d, e, x_peak: phi / b }
    }

    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let bx = self.b * x;
        self.d * (self.c * (bx - self.e * (bx - (bx).atan())).atan()).sin()
    }

    /// Slope at zero slip, BCD.
    pub fn stiffness(&self) -> f64 {
        self.b * self.c * self.d
    }
}

/// Both pure-slip curves of one tire at load `fz` [N] on friction `mu`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tire {
    /// Fx against slip ratio in %.
    pub long: Curve,
    /// |Fy| against slip angle in degrees.
    pub lat: Curve,
}

/// Below this load [N] a tire carries nothing.
pub const FZ_MIN: f64 = 1.0;

impl Tire {
    pub fn new(fz: f64, mu: f64) -> Option<Self> {
        if fz <= FZ_MIN || mu <= 0.0 {
            return None;
        }
        let z = fz / 1000.0;
        let lat = Curve::new(
            A[3] * (A[4] * (A[5] * z).atan()).sin(),
            A[0],
            mu * (A[1] * z * z + A[2] * z),
            A[6] * z * z + A[7] * z + A[8],
        );
        let long = Curve::new(
            (B[3] * z * z + B[4] * z) * (-B[5] * z).exp(),
            B[0],
            mu * (B[1] * z * z + B[2] * z),
            B[6] * z * z + B[7] * z + B[8],
        );
        Some(Tire { long, lat })
    }

    /// Combined-slip forces [N] in the wheel frame for slip ratio `kappa` [-] and ISO slip angle
    /// `alpha` [rad] (positive α gives negative Fy).
    pub fn forces(&self, kappa: f64, alpha: f64) -> (f64, f64) {
        let x = 100.0 * kappa;
        let a = alpha.to_degrees();
        let sx = x / self.long.x_peak;
        let sy = a / self.lat.x_peak;
        let s = (sx).hypot(sy);
        if s < 1e-9 {
            return (self.long.stiffness() * x, -self.lat.stiffness() * a);
        }
        let fx = sx / s * self.long.eval(s * self.long.x_peak);
        let fy = -sy / s * self.lat.eval(s * self.lat.x_peak);
        (fx, fy)
    }
}

/// Combined-slip forces of a tire at load `fz` on friction `mu`; zero when the wheel is unloaded.
pub fn forces(fz: f64, mu: f64, kappa: f64, alpha: f64) -> (f64, f64) {
    Tire::new(fz, mu).map_or((0.0, 0.0), |t| t.forces(kappa, alpha))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_set_gives_the_textbook_figures_at_4_kn() {
        let t = Tire::new(4000.0, 1.0).unwrap();
        // D = a1 Fz² + a2 Fz, BCD = a3 sin(a4 atan(a5 Fz)) at Fz = 4 kN.
        assert!((t.lat.d - (-22.1 * 16.0 + 1011.0 * 4.0)).abs() < 1e-9);
        let c_alpha = t.lat.stiffness() * 180.0 / core::f64::consts::PI; // N/rad
        assert!((12.0..18.0).contains(&(c_alpha / 4000.0)), "{} Fz/rad", c_alpha / 4000.0);
        // Peak where the curve's maximum is.
        let (mut best, mut at) = (0.0, 0.0);
        for i in 1..4000 {
            let x = i as f64 * 0.005;
            let y = t.lat.eval(x);
            if y > best {
                best = y;
                at = x;
            }
        }
        assert!((at - t.lat.x_peak).abs() < 0.01 && (best - t.lat.d).abs() < 1e-6 * t.lat.d);
        let (mut bestx, mut atx) = (0.0, 0.0);
        for i in 1..10000 {
            let x = i as f64 * 0.01;
            let y = t.long.eval(x);
            if y > bestx {
                bestx = y;
                atx = x;
            }
        }
        assert!((atx - t.long.x_peak).abs() < 0.02, "{atx} vs {}", t.long.x_peak);
        assert!((8.0..=20.0).contains(&atx), "longitudinal peak at {atx} %");
    }

    #[test]
    fn combined_slip_keeps_pure_curves_and_stays_inside_the_ellipse() {
        let t = Tire::new(4500.0, 0.8).unwrap();
        for k in [-0.5, -0.1, 0.03, 0.2] {
            let (fx, fy) = t.forces(k, 0.0);
            assert!((fx - t.long.eval(100.0 * k)).abs() < 1e-9 && fy == 0.0);
        }
        for a in [-0.2, -0.03, 0.05] {
            let (fx, fy) = t.forces(0.0, a);
            assert!(fx == 0.0 && (fy + t.lat.eval(a.to_degrees())).abs() < 1e-9);
        }
        for i in -20..=20 {
            for j in -20..=20 {
                let (fx, fy) = t.forces(i as f64 * 0.05, j as f64 * 0.02);
                let r = (fx / t.long.d).powi(2) + (fy / t.lat.d).powi(2);
                assert!(r <= 1.0 + 1e-9, "outside the friction ellipse at {i},{j}: {r}");
            }
        }
    }

    #[test]
    fn friction_scales_the_peak_not_the_stiffness() {
        let hi = Tire::new(4000.0, 1.0).unwrap();
        let lo = Tire::new(4000.0, 0.3).unwrap();
        assert!((lo.lat.d / hi.lat.d - 0.3).abs() < 1e-12);
        assert!((lo.lat.stiffness() - hi.lat.stiffness()).abs() < 1e-9);
        assert_eq!(forces(0.0, 0.8, 0.1, 0.1), (0.0, 0.0));
    }
}
