//! A dense primal–dual interior-point QP solver in fixed storage: no heap, `no_std`, for the
//! lower layer's small per-wheel QPs (10 variables, 30 rows at the default horizon) on an ECU.
//!
//! Mehrotra predictor–corrector on `min ½ xᵀPx + qᵀx, Ax + s = b, s ≥ 0` with multipliers z ≥ 0.
//! Each Newton step eliminates s and z and solves the normal equations
//! `(P + Aᵀ S⁻¹Z A) dx = r` by Cholesky; rows with a single nonzero (the bounds) cost one entry.
//! The same algorithm family as Clarabel, without its generality: the tests check it against the
//! KKT conditions and against Clarabel.

use super::{DenseQp, QpError, QpSolver, MAX_CONS, MAX_VARS};

/// Settings of [`DenseIpm`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IpmSettings {
    /// Iteration cap.
    pub max_iter: u32,
    /// Stop when the residuals, relative to the data's size, and the mean complementarity fall
    /// below this.
    pub tol: f64,
}

impl Default for IpmSettings {
    fn default() -> Self {
        IpmSettings { max_iter: 40, tol: 1e-9 }
    }
}

/// The dense interior-point backend of [`QpSolver`].
#[derive(Clone, Debug, Default)]
pub struct DenseIpm {
    pub settings: IpmSettings,
}

impl DenseIpm {
    pub fn new(settings: IpmSettings) -> Self {
        DenseIpm { settings }
    }
}

/// Nonzero column indices of each row of A (rows are sparse: bounds have one entry).
struct Rows {
    idx: [[u8; MAX_VARS]; MAX_CONS],
    len: [u8; MAX_CONS],
}

impl Rows {
    fn of(qp: &DenseQp) -> Rows {
        let mut r = Rows { idx: [[0; MAX_VARS]; MAX_CONS], len: [0; MAX_CONS] };
        for k in 0..qp.nc {
            for j in 0..qp.nv {
                if qp.a[k][j] != 0.0 {
                    r.idx[k][r.len[k] as usize] = j as u8;
                    r.len[k] += 1;
                }
            }
        }
        r
    }
    fn cols(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        self.idx[k][..self.len[k] as usize].iter().map(|&j| j as usize)
    }
}

/// In-place Cholesky of the leading n×n block; false if not positive definite.
#[allow(clippy::needless_range_loop)]
fn cholesky(h: &mut [[f64; MAX_VARS]; MAX_VARS], n: usize) -> bool {
    for j in 0..n {
        let mut d = h[j][j];
        for k in 0..j {
            d -= h[j][k] * h[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = libm::sqrt(d);
        h[j][j] = d;
        for i in j + 1..n {
            let mut v = h[i][j];
            for k in 0..j {
                v -= h[i][k] * h[j][k];
            }
            h[i][j] = v / d;
        }
    }
    true
}

/// Solves L Lᵀ x = r in place with the factor from [`cholesky`].
#[allow(clippy::needless_range_loop)]
fn cholesky_solve(l: &[[f64; MAX_VARS]; MAX_VARS], n: usize, r: &mut [f64; MAX_VARS]) {
    for i in 0..n {
        let mut v = r[i];
        for k in 0..i {
            v -= l[i][k] * r[k];
        }
        r[i] = v / l[i][i];
    }
    for i in (0..n).rev() {
        let mut v = r[i];
        for k in i + 1..n {
            v -= l[k][i] * r[k];
        }
        r[i] = v / l[i][i];
    }
}

/// Largest step in (0, 1] keeping v + α dv > 0.
fn max_step(v: &[f64], dv: &[f64]) -> f64 {
    let mut a: f64 = 1.0;
    for (x, d) in v.iter().zip(dv) {
        if *d < 0.0 {
            a = a.min(-x / d);
        }
    }
    a
}

impl QpSolver for DenseIpm {
    #[allow(clippy::needless_range_loop)]
    fn solve(&mut self, qp: &DenseQp, x_out: &mut [f64], z_out: &mut [f64]) -> Result<u32, QpError> {
        let (n, m) = (qp.nv, qp.nc);
        if n == 0 || n > MAX_VARS || m > MAX_CONS || x_out.len() < n || z_out.len() < m {
            return Err(QpError::Setup);
        }
        let rows = Rows::of(qp);
        let ax = |x: &[f64; MAX_VARS], k: usize| rows.cols(k).map(|j| qp.a[k][j] * x[j]).sum::<f64>();
        let scale_d = 1.0 + qp.q[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let scale_p = 1.0 + qp.b[..m].iter().fold(0.0f64, |a, v| a.max(v.abs()));

        let mut x = [0.0; MAX_VARS];
        let (mut s, mut z) = ([1.0; MAX_CONS], [1.0; MAX_CONS]);
        for k in 0..m {
            s[k] = (qp.b[k] - ax(&x, k)).max(1.0);
        }
        let (mut dx, mut ds, mut dz) = ([0.0; MAX_VARS], [0.0; MAX_CONS], [0.0; MAX_CONS]);
        let (mut rd, mut rp) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        let mut h = [[0.0; MAX_VARS]; MAX_VARS];
        // The last iterate within NEAR_CONVERGED × tol in its residuals and within tol in
        // complementarity: returned when the iterations stall just above the tolerance and then
        // end or break down (the normal matrix loses definiteness as s∘z → 0).
        // x_out and z_out hold it.
        let mut near: Option<u32> = None;
        for it in 0..self.settings.max_iter {
            // Residuals: rd = Px + q + Aᵀz, rp = Ax + s − b.
            for i in 0..n {
                rd[i] = qp.q[i] + (0..n).map(|j| qp.p[i][j] * x[j]).sum::<f64>();
            }
            for k in 0..m {
                rp[k] = ax(&x, k) + s[k] - qp.b[k];
                for j in rows.cols(k) {
                    rd[j] += qp.a[k][j] * z[k];
                }
            }
            let mu = (0..m).map(|k| s[k] * z[k]).sum::<f64>() / m.max(1) as f64;
            let res_d = rd[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let res_p = rp[..m].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if !(res_d.is_finite() && res_p.is_finite() && mu.is_finite()) {
                return near.ok_or(QpError::NotConverged);
            }
            // Never below what the scalar can resolve (an f32 build: 1e-9 is under its epsilon).
            let tol = self.settings.tol.max(super::TOL_FLOOR);
            if res_d <= tol * scale_d && res_p <= tol * scale_p && mu <= tol {
                x_out[..n].copy_from_slice(&x[..n]);
                z_out[..m].copy_from_slice(&z[..m]);
                return Ok(it);
            }
            let loose = NEAR_CONVERGED * tol;
            if res_d <= loose * scale_d && res_p <= loose * scale_p && mu <= tol {
                x_out[..n].copy_from_slice(&x[..n]);
                z_out[..m].copy_from_slice(&z[..m]);
                near = Some(it);
            }
            // Normal matrix H = P + Aᵀ diag(z/s) A, factored once for both directions.
            for i in 0..n {
                h[i][..n].copy_from_slice(&qp.p[i][..n]);
            }
            for k in 0..m {
                let w = z[k] / s[k];
                for i in rows.cols(k) {
                    let wi = w * qp.a[k][i];
                    for j in rows.cols(k) {
                        h[i][j] += wi * qp.a[k][j];
                    }
                }
            }
            if !cholesky(&mut h, n) {
                return near.ok_or(QpError::NotConverged);
            }
            // Newton direction towards s∘z = σμ − corr, with rc = s∘z + corr − σμ:
            // ds = −rp − A dx, dz = −(rc + Z ds)/S, H dx = −rd − Aᵀ (Z rp − rc)/S.
            let direction = |rc: &[f64; MAX_CONS],
                             dx: &mut [f64; MAX_VARS],
                             ds: &mut [f64; MAX_CONS],
                             dz: &mut [f64; MAX_CONS]| {
                let mut r = [0.0; MAX_VARS];
                for i in 0..n {
                    r[i] = -rd[i];
                }
                for k in 0..m {
                    let c = (z[k] * rp[k] - rc[k]) / s[k];
                    for j in rows.cols(k) {
                        r[j] -= qp.a[k][j] * c;
                    }
                }
                cholesky_solve(&h, n, &mut r);
                dx[..n].copy_from_slice(&r[..n]);
                for k in 0..m {
                    let adx = rows.cols(k).map(|j| qp.a[k][j] * dx[j]).sum::<f64>();
                    ds[k] = -rp[k] - adx;
                    dz[k] = -(rc[k] + z[k] * ds[k]) / s[k];
                }
            };
            // Predictor (affine scaling).
            let mut rc = [0.0; MAX_CONS];
            for k in 0..m {
                rc[k] = s[k] * z[k];
            }
            direction(&rc, &mut dx, &mut ds, &mut dz);
            let a_aff = max_step(&s[..m], &ds[..m]).min(max_step(&z[..m], &dz[..m]));
            let mu_aff = (0..m).map(|k| (s[k] + a_aff * ds[k]) * (z[k] + a_aff * dz[k])).sum::<f64>()
                / m.max(1) as f64;
            let sigma = libm::pow(mu_aff / mu, 3.0).clamp(0.0, 1.0);
            // Corrector.
            for k in 0..m {
                rc[k] = s[k] * z[k] + ds[k] * dz[k] - sigma * mu;
            }
            direction(&rc, &mut dx, &mut ds, &mut dz);
            let alpha = (0.99 * max_step(&s[..m], &ds[..m]).min(max_step(&z[..m], &dz[..m]))).min(1.0);
            for i in 0..n {
                x[i] += alpha * dx[i];
            }
            for k in 0..m {
                s[k] += alpha * ds[k];
                z[k] += alpha * dz[k];
            }
        }
        near.ok_or(QpError::NotConverged)
    }
}

/// How far above the tolerance a stalled iterate's residuals may be for it to be returned.
pub const NEAR_CONVERGED: f64 = 1e3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_constrained_quadratic_has_its_analytic_solution() {
        // min (x0 − 2)² + (x1 + 0.5)² + x0 x1 s.t. x0 ≤ 1, −x1 ≤ 0 (x1 ≥ 0), x0 + x1 ≤ 3.
        let mut qp = DenseQp { nv: 2, nc: 3, ..DenseQp::default() };
        qp.p[0][0] = 2.0;
        qp.p[1][1] = 2.0;
        qp.p[0][1] = 1.0;
        qp.p[1][0] = 1.0;
        qp.q[0] = -4.0;
        qp.q[1] = 1.0;
        qp.a[0][0] = 1.0;
        qp.b[0] = 1.0;
        qp.a[1][1] = -1.0;
        qp.a[2][0] = 1.0;
        qp.a[2][1] = 1.0;
        qp.b[2] = 3.0;
        let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        DenseIpm::default().solve(&qp, &mut x, &mut z).unwrap();
        // Both bounds active: x = (1, 0); stationarity gives z0 = 4 − 2 − 0 = 2, z1 = 1 + 1 = 2.
        assert!((x[0] - 1.0).abs() < 1e-8 && x[1].abs() < 1e-8, "{:?}", &x[..2]);
        assert!((z[0] - 2.0).abs() < 1e-7 && (z[1] - 2.0).abs() < 1e-7 && z[2].abs() < 1e-7, "{:?}", &z[..3]);
    }

    #[test]
    fn an_infeasible_qp_is_an_error_not_a_wrong_answer() {
        // x ≤ −1 and −x ≤ −1 (x ≥ 1).
        let mut qp = DenseQp { nv: 1, nc: 2, ..DenseQp::default() };
        qp.p[0][0] = 1.0;
        qp.a[0][0] = 1.0;
        qp.b[0] = -1.0;
        qp.a[1][0] = -1.0;
        qp.b[1] = -1.0;
        let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        assert!(DenseIpm::default().solve(&qp, &mut x, &mut z).is_err());
    }
}
