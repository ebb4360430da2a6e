//! What a closed-loop run records, one [`Sample`] per control period.
//!
//! Column names carry their unit as a suffix (`_s`, `_m`, `_rad`, `_mps`, `_mps2`, `_radps`, `_n`,
//! `_nm`; none = dimensionless); per-wheel quantities end in `_fl`, `_fr`, `_rl`, `_rr` before the
//! unit. Quantities a controller does not provide are NaN.

use evsc_core::WHEEL_NAMES;

/// One logged instant: the state at `t` and the inputs applied over the period that ended at `t`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub vx: f64,
    pub vy: f64,
    pub yaw_rate: f64,
    /// The bench's yaw-rate reference (the same for every controller) [rad/s].
    pub yaw_rate_ref: f64,
    pub beta: f64,
    pub ax: f64,
    pub ay: f64,
    pub handwheel: f64,
    pub delta_f: f64,
    pub torque_driver: f64,
    pub omega: [f64; 4],
    pub slip: [f64; 4],
    pub slip_angle: [f64; 4],
    pub fz: [f64; 4],
    pub fx: [f64; 4],
    pub fy: [f64; 4],
    pub mu: [f64; 4],
    /// Additional torque commanded by the controller (after the ±limit) [N·m].
    pub torque_add: [f64; 4],
    /// Torque the motors deliver [N·m].
    pub torque: [f64; 4],
    /// Controller status code (0 ok, 1 fallback, 2 invalid input, 3 inactive).
    pub status: f64,
    /// The controller's own reference and internals (NaN when it has none).
    pub ctrl_yaw_rate_ref: f64,
    pub slip_ref: [f64; 4],
    pub slip_limit_front: f64,
    pub slip_limit_rear: f64,
    /// The bench's stability index ξ (the same function for every controller) [-].
    pub stability_index: f64,
    /// Subspace code: 0 Θin, 1 Θmid, 2 Θout, 3 below the index's speed.
    pub subspace: f64,
    pub upper_time: f64,
    pub lower_time: f64,
    /// Wall time of the whole controller step [s].
    pub step_time: f64,
    /// The course's reference line at the car's X [m].
    pub y_ref: f64,
    /// Distinct cones hit so far.
    pub cone_hits: f64,
    /// The estimator's Vx, Vy [m/s] and μ from the measurement at the start of the period, and
    /// its fault bits (NaN when the controller runs on true states).
    pub est_vx: f64,
    pub est_vy: f64,
    pub est_mu: f64,
    pub est_faults: f64,
}

/// Receives one column: base name, wheel index for per-wheel columns, unit suffix, value.
type Visitor<'a> = dyn FnMut(&str, Option<usize>, &str, f64) + 'a;

impl Sample {
    /// Visits every column in a fixed order.
    fn visit(&self, f: &mut Visitor<'_>) {
        let scalars: [(&str, &str, f64); 13] = [
            ("t", "_s", self.t),
            ("x", "_m", self.x),
            ("y", "_m", self.y),
            ("psi", "_rad", self.psi),
            ("vx", "_mps", self.vx),
            ("vy", "_mps", self.vy),
            ("yaw_rate", "_radps", self.yaw_rate),
            ("yaw_rate_ref", "_radps", self.yaw_rate_ref),
            ("beta", "_rad", self.beta),
            ("ax", "_mps2", self.ax),
            ("ay", "_mps2", self.ay),
            ("handwheel", "_rad", self.handwheel),
            ("delta_f", "_rad", self.delta_f),
        ];
        for (n, u, v) in scalars {
            f(n, None, u, v);
        }
        f("torque_driver", None, "_nm", self.torque_driver);
        let wheels: [(&str, &str, &[f64; 4]); 10] = [
            ("omega", "_radps", &self.omega),
            ("slip", "", &self.slip),
            ("slip_angle", "_rad", &self.slip_angle),
            ("fz", "_n", &self.fz),
            ("fx", "_n", &self.fx),
            ("fy", "_n", &self.fy),
            ("mu", "", &self.mu),
            ("torque_add", "_nm", &self.torque_add),
            ("torque", "_nm", &self.torque),
            ("slip_ref", "", &self.slip_ref),
        ];
        for (n, u, v) in wheels {
            for (i, x) in v.iter().enumerate() {
                f(n, Some(i), u, *x);
            }
        }
        let tail: [(&str, &str, f64); 15] = [
            ("status", "", self.status),
            ("ctrl_yaw_rate_ref", "_radps", self.ctrl_yaw_rate_ref),
            ("slip_limit_front", "", self.slip_limit_front),
            ("slip_limit_rear", "", self.slip_limit_rear),
            ("stability_index", "", self.stability_index),
            ("subspace", "", self.subspace),
            ("upper_time", "_s", self.upper_time),
            ("lower_time", "_s", self.lower_time),
            ("step_time", "_s", self.step_time),
            ("y_ref", "_m", self.y_ref),
            ("cone_hits", "", self.cone_hits),
            ("est_vx", "_mps", self.est_vx),
            ("est_vy", "_mps", self.est_vy),
            ("est_mu", "", self.est_mu),
            ("est_faults", "", self.est_faults),
        ];
        for (n, u, v) in tail {
            f(n, None, u, v);
        }
    }

    /// CSV header.
    pub fn header() -> Vec<String> {
        let mut h = Vec::new();
        Sample::default().visit(&mut |n, w, u, _| {
            h.push(match w {
                Some(i) => format!("{n}_{}{u}", WHEEL_NAMES[i]),
                None => format!("{n}{u}"),
            })
        });
        h
    }

    /// Values in header order.
    pub fn values(&self, out: &mut Vec<f64>) {
        out.clear();
        self.visit(&mut |_, _, _, v| out.push(v));
    }

    /// The columns (indices into [`Sample::header`]) a run's time series holds: all but those of
    /// a part that was off for the whole run — the estimator's `est_*` when the controller ran on
    /// true states. A NaN left in a written column is undefined by design (`docs/indices.md`).
    pub fn columns_in_use(log: &[Sample]) -> Vec<usize> {
        let header = Sample::header();
        let est: Vec<usize> = (0..header.len()).filter(|&i| header[i].starts_with("est_")).collect();
        let mut row = Vec::with_capacity(header.len());
        let est_off = !log.is_empty()
            && log.iter().all(|s| {
                s.values(&mut row);
                est.iter().all(|&i| row[i].is_nan())
            });
        (0..header.len()).filter(|i| !(est_off && est.contains(i))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_values_line_up_and_names_are_unique() {
        let h = Sample::header();
        let mut v = Vec::new();
        Sample::default().values(&mut v);
        assert_eq!(h.len(), v.len());
        let mut sorted = h.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), h.len());
        assert!(h.contains(&"omega_rr_radps".to_string()) && h[0] == "t_s");
    }
}
