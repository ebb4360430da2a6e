//! Vertical wheel loads.

use crate::params::Vehicle;
use crate::G;

/// Quasi-static vertical loads [N] of the four wheels for longitudinal acceleration `ax` and lateral
/// acceleration `ay` [m/s²].
///
/// Longitudinal transfer `m ax h / L` moves load from the front to the rear axle (paper: Ax stands
/// for load transfer). Lateral transfer `m ay h / d` is split between the axles by their static
/// share (no roll-stiffness distribution in the controller's model); pass `ay = 0` for the paper's
/// form. A load is never below zero (a lifted wheel carries nothing).
pub fn wheel_loads(v: &Vehicle, ax: f64, ay: f64) -> [f64; 4] {
    let l = v.wheelbase();
    let m = v.mass;
    let front = m * (G * v.lr - ax * v.cg_height) / (2.0 * l);
    let rear = m * (G * v.lf + ax * v.cg_height) / (2.0 * l);
    // The right side gains and the left side loses m ay h / d in total (roll moment balance).
    let lat = m * ay * v.cg_height / v.track;
    let lat_f = lat * v.lr / l;
    let lat_r = lat * v.lf / l;
    // Positive ay (turning left) loads the right-hand wheels.
    [front - lat_f, front + lat_f, rear - lat_r, rear + lat_r].map(|f| if f > 0.0 { f } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_sum_to_weight_and_shift_with_acceleration() {
        let v = Vehicle::default();
        let w = v.mass * G;
        for (ax, ay) in [(0.0, 0.0), (-3.0, 0.0), (2.0, 4.0), (-1.5, -5.0)] {
            let f = wheel_loads(&v, ax, ay);
            assert!((f.iter().sum::<f64>() - w).abs() < 1e-9 * w);
            // Pitch moment balance: rear-minus-front transfer equals m ax h / L.
            let (f0, r0) = (v.mass * G * v.lr / v.wheelbase(), v.mass * G * v.lf / v.wheelbase());
            let dr = (f[2] + f[3]) - r0;
            let df = (f[0] + f[1]) - f0;
            assert!((dr - v.mass * ax * v.cg_height / v.wheelbase()).abs() < 1e-9 * w);
            assert!((df + dr).abs() < 1e-9 * w);
            // Roll moment balance.
            let roll = (f[1] + f[3] - f[0] - f[2]) * v.track / 2.0;
            assert!((roll - v.mass * ay * v.cg_height).abs() < 1e-9 * w);
        }
        // Braking at -1 g: front axle gains, rear loses.
        let f = wheel_loads(&v, -G, 0.0);
        assert!(f[0] > f[2]);
    }
}
