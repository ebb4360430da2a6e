//! The standard maneuvers' figures as pure functions over sampled signals (time, values), so that
//! each can be checked on synthetic signals with known answers. `indices` applies them to a run.
//! Definitions in `docs/indices.md`.

/// Linear interpolation of `v(t)` at `at`; the first value before the start, `None` after the end
/// (or for mismatched or empty slices).
pub fn value_at(t: &[f64], v: &[f64], at: f64) -> Option<f64> {
    if t.is_empty() || t.len() != v.len() {
        return None;
    }
    let i = t.iter().position(|&s| s >= at - 1e-9)?;
    if i == 0 {
        return Some(v[0]);
    }
    let w = (at - t[i - 1]) / (t[i] - t[i - 1]);
    Some(v[i - 1] + w * (v[i] - v[i - 1]))
}

/// First time at or after `from` at which `v` reaches `level` (crossing upwards, interpolated).
pub fn first_crossing(t: &[f64], v: &[f64], from: f64, level: f64) -> Option<f64> {
    let n = t.len().min(v.len());
    for i in 0..n {
        if t[i] < from - 1e-12 || v[i] < level {
            continue;
        }
        if i == 0 || t[i - 1] < from - 1e-12 || v[i - 1] >= level {
            return Some(t[i]);
        }
        let w = (level - v[i - 1]) / (v[i] - v[i - 1]);
        return Some(t[i - 1] + w * (t[i] - t[i - 1]));
    }
    None
}

/// Least-squares line `y = a + b x` through the samples with `lo ≤ y ≤ hi`: `(a, b)`; `None` with
/// fewer than two such samples or no spread in x.
pub fn regression(x: &[f64], y: &[f64], lo: f64, hi: f64) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && (lo..=hi).contains(*b))
        .map(|(a, b)| (*a, *b))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 1e-12 * n {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// FMVSS 126's A from one slowly increasing steer: the handwheel angle [deg] at which the linear
/// regression of lateral acceleration [g] on handwheel angle, over the samples between 0.1 g and
/// 0.375 g, reads 0.3 g. Both inputs as magnitudes. `None` when 0.375 g is never reached (the fit
/// range is not covered) or the line does not rise.
pub fn fit_a(handwheel_deg: &[f64], ay_g: &[f64]) -> Option<f64> {
    let max = ay_g.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if handwheel_deg.len() != ay_g.len() || max < 0.375 {
        return None;
    }
    let (a, b) = regression(handwheel_deg, ay_g, 0.1, 0.375)?;
    (b > 0.0).then(|| (0.3 - a) / b)
}

/// Yaw figures of a sine with dwell: `(peak, ratio at COS + 1.00 s, ratio at COS + 1.75 s)`.
/// `sign` is the first steer's (+1 left): the peak is the largest of −sign·γ between the steering
/// reversal `t_reversal` and `t_cos + 1 s` (the first peak after the reversal), and the ratios are
/// −sign·γ at the two instants over it. `None` where the log ends early or there is no peak.
pub fn sine_dwell_yaw(
    t: &[f64],
    yaw_rate: &[f64],
    sign: f64,
    t_reversal: f64,
    t_cos: f64,
) -> (Option<f64>, Option<f64>, Option<f64>) {
    let peak = t
        .iter()
        .zip(yaw_rate)
        .filter(|(s, _)| **s >= t_reversal && **s <= t_cos + 1.0 + 1e-9)
        .map(|(_, r)| -sign * r)
        .fold(f64::NEG_INFINITY, f64::max);
    if !(peak.is_finite() && peak > 0.0) {
        return (None, None, None);
    }
    let ratio =
        |dt: f64| value_at(t, yaw_rate, t_cos + dt).filter(|_| t.last() >= Some(&(t_cos + dt - 1e-9)));
    (Some(peak), ratio(1.0).map(|v| -sign * v / peak), ratio(1.75).map(|v| -sign * v / peak))
}

/// Lateral displacement of the CG [m] `after` seconds past `t_bos` (1.07 s in FMVSS 126), in the
/// frame of the heading at `t_bos`, positive towards the first steer (`sign` +1 left).
pub fn lateral_displacement(
    t: &[f64],
    x: &[f64],
    y: &[f64],
    psi: &[f64],
    t_bos: f64,
    after: f64,
    sign: f64,
) -> Option<f64> {
    let p0 = value_at(t, psi, t_bos)?;
    let (x0, y0) = (value_at(t, x, t_bos)?, value_at(t, y, t_bos)?);
    if t.last().is_none_or(|&e| e < t_bos + after - 1e-9) {
        return None;
    }
    let (x1, y1) = (value_at(t, x, t_bos + after)?, value_at(t, y, t_bos + after)?);
    Some(sign * (-(x1 - x0) * p0.sin() + (y1 - y0) * p0.cos()))
}

/// ISO 7401 step-response times of one signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResponse {
    /// From `t50` (50 % of the handwheel step) to 90 % of the steady value [s].
    pub response_time: Option<f64>,
    /// From `t50` to the peak, when the signal overshoots [s].
    pub peak_response_time: Option<f64>,
    /// Peak over steady minus one; 0 without overshoot.
    pub overshoot: f64,
}

/// Response times of `v(t)` (from the start of the step on) to a step whose handwheel passes 50 %
/// at `t50`, settling at `steady`.
/// The signal is taken in the direction of `steady`; a peak counts when it exceeds the steady
/// value by more than 0.1 %.
pub fn step_response(t: &[f64], v: &[f64], t50: f64, steady: f64) -> StepResponse {
    let sign = if steady < 0.0 { -1.0 } else { 1.0 };
    let s = steady.abs();
    let w: Vec<f64> = v.iter().map(|x| sign * x).collect();
    // Searched from the first sample: pass the signal from the start of the step on.
    let t90 = if s > 0.0 { first_crossing(t, &w, f64::NEG_INFINITY, 0.9 * s) } else { None };
    let peak =
        t.iter().zip(&w).filter(|(a, _)| **a >= t50).fold(None, |m: Option<(f64, f64)>, (a, b)| match m {
            Some((_, pb)) if pb >= *b => m,
            _ => Some((*a, *b)),
        });
    let (peak_time, overshoot) = match peak {
        Some((tp, p)) if s > 0.0 && p > 1.001 * s => (Some(tp - t50), p / s - 1.0),
        _ => (None, 0.0),
    };
    StepResponse { response_time: t90.map(|x| x - t50), peak_response_time: peak_time, overshoot }
}

/// A circle in the plane: centre and radius (signed: positive for a left turn).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    pub cx: f64,
    pub cy: f64,
    pub radius: f64,
}

impl Circle {
    /// The circle of signed radius `radius` tangent to the velocity direction `course` [rad] at
    /// (x, y): its centre lies `radius` to the left of the motion.
    pub fn tangent(x: f64, y: f64, course: f64, radius: f64) -> Circle {
        Circle { cx: x - radius * course.sin(), cy: y + radius * course.cos(), radius }
    }

    /// Signed distance of (x, y) from the circle, positive outward.
    pub fn deviation(&self, x: f64, y: f64) -> f64 {
        (x - self.cx).hypot(y - self.cy) - self.radius.abs()
    }
}

/// Total and longest uninterrupted time [s] during which `over` holds, each sample counting for
/// the period `dt` it closes.
pub fn time_over(over: &[bool], dt: f64) -> (f64, f64) {
    let (mut total, mut run, mut longest) = (0usize, 0usize, 0usize);
    for &o in over {
        if o {
            total += 1;
            run += 1;
            longest = longest.max(run);
        } else {
            run = 0;
        }
    }
    (total as f64 * dt, longest as f64 * dt)
}

/// Frequency above which torque oscillation counts as chatter [Hz].
pub const CHATTER_HZ: f64 = 10.0;
/// Below this RMS of the additional torques there is nothing to judge [N·m].
pub const CHATTER_MIN_RMS: f64 = 1.0;
/// Hysteresis of the reversal count [N·m].
pub const CHATTER_HYSTERESIS: f64 = 5.0;

/// Share of the signals' power above `f_cut` [Hz]: per signal the mean is removed and the power
/// spectrum is that of the DFT of the `n` samples (spacing `dt`); the share is Σ power in the bins
/// above `f_cut` over Σ power in all bins above 0 Hz, summed over the signals (power-weighted).
/// 0 when the RMS of all samples is below `min_rms` or there is no power.
pub fn hf_share(signals: &[&[f64]], dt: f64, f_cut: f64, min_rms: f64) -> f64 {
    let count: usize = signals.iter().map(|s| s.len()).sum();
    if count == 0 || dt.is_nan() || dt <= 0.0 {
        return 0.0;
    }
    let rms = (signals.iter().flat_map(|s| s.iter()).map(|v| v * v).sum::<f64>() / count as f64).sqrt();
    if rms.is_nan() || rms < min_rms {
        return 0.0;
    }
    let (mut high, mut total) = (0.0, 0.0);
    for s in signals {
        let n = s.len();
        if n < 2 {
            continue;
        }
        let mean = s.iter().sum::<f64>() / n as f64;
        let x: Vec<f64> = s.iter().map(|v| v - mean).collect();
        // Parseval: Σ_k |X_k|² = n Σ x². Only the low bins are computed.
        let all = n as f64 * x.iter().map(|v| v * v).sum::<f64>();
        // Bins k and n − k both have frequency min(k, n − k) / (n dt).
        let k_cut = (f_cut * n as f64 * dt).floor() as usize;
        let mut low = 0.0;
        for k in 1..=k_cut.min(n / 2) {
            let p = dft_power(&x, k);
            low += if 2 * k == n { p } else { 2.0 * p };
        }
        high += (all - low).max(0.0);
        total += all;
    }
    if total > 0.0 {
        (high / total).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// |X_k|² of the DFT of `x` (a phasor rotated sample by sample, re-seeded every 256 samples).
fn dft_power(x: &[f64], k: usize) -> f64 {
    let n = x.len();
    let w = -2.0 * std::f64::consts::PI * k as f64 / n as f64;
    let (ws, wc) = w.sin_cos();
    let (mut re, mut im) = (0.0, 0.0);
    let (mut c, mut s) = (1.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        if i % 256 == 0 {
            // Phase (k i mod n) keeps the argument small and exact.
            let ph = -2.0 * std::f64::consts::PI * ((k * i) % n) as f64 / n as f64;
            (s, c) = ph.sin_cos();
        }
        re += v * c;
        im += v * s;
        (c, s) = (c * wc - s * ws, s * wc + c * ws);
    }
    re * re + im * im
}

/// Reversals of a signal's direction per second: the signal counts as moving one way until it has
/// come back by more than `hysteresis` from its extreme; each such turn is a reversal. Over the
/// span (n − 1) dt.
pub fn reversals_per_s(x: &[f64], dt: f64, hysteresis: f64) -> f64 {
    if x.len() < 2 || dt.is_nan() || dt <= 0.0 {
        return 0.0;
    }
    let mut dir = 0i8;
    let mut ext = x[0];
    let mut count = 0usize;
    for &v in &x[1..] {
        if !v.is_finite() {
            continue;
        }
        match dir {
            1 if v > ext => ext = v,
            1 if ext - v > hysteresis => (dir, ext, count) = (-1, v, count + 1),
            -1 if v < ext => ext = v,
            -1 if v - ext > hysteresis => (dir, ext, count) = (1, v, count + 1),
            0 if v - ext > hysteresis => (dir, ext) = (1, v),
            0 if ext - v > hysteresis => (dir, ext) = (-1, v),
            _ => {}
        }
    }
    count as f64 / ((x.len() - 1) as f64 * dt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn times(n: usize, dt: f64) -> Vec<f64> {
        (0..n).map(|k| k as f64 * dt).collect()
    }

    #[test]
    fn fit_a_of_a_line_and_of_a_saturating_curve() {
        // ay = 0.01 g/deg · hw: A = 30°.
        let hw: Vec<f64> = (0..500).map(|k| k as f64 * 0.1).collect();
        let ay: Vec<f64> = hw.iter().map(|h| 0.01 * h).collect();
        assert!((fit_a(&hw, &ay).unwrap() - 30.0).abs() < 1e-9);
        // An offset line: ay = 0.02 + 0.01 hw → A = 28°.
        let ay2: Vec<f64> = hw.iter().map(|h| 0.02 + 0.01 * h).collect();
        assert!((fit_a(&hw, &ay2).unwrap() - 28.0).abs() < 1e-9);
        // Points outside 0.1–0.375 g do not count: a saturating tail changes nothing.
        let ay3: Vec<f64> =
            ay.iter().map(|a| if *a > 0.375 { 0.375 + 0.1 * (a - 0.375) } else { *a }).collect();
        assert!((fit_a(&hw, &ay3).unwrap() - 30.0).abs() < 1e-9);
        // Never reaching 0.375 g: undefined.
        let low: Vec<f64> = hw.iter().map(|h| (0.01 * h).min(0.3)).collect();
        assert_eq!(fit_a(&hw, &low), None);
        assert_eq!(fit_a(&[], &[]), None);
        assert_eq!(fit_a(&hw[..3], &ay), None);
    }

    #[test]
    fn yaw_ratios_of_a_decaying_sinusoid() {
        // Left first: after the reversal the yaw rate is r(t) = −P e^{−στ} sin(ω τ), τ = t − t_r.
        let (sigma, omega, p) = (1.5, 2.0, 0.6);
        let t_r = 0.714;
        let t_cos = 1.929;
        let dt = 1e-4;
        let t = times(60_000, dt);
        let r = |tt: f64| {
            let tau = tt - t_r;
            if tau < 0.0 {
                0.3 * (tt / t_r * PI).sin()
            } else {
                -p * (-sigma * tau).exp() * (omega * tau).sin()
            }
        };
        let yaw: Vec<f64> = t.iter().map(|&x| r(x)).collect();
        let (peak, r1, r175) = sine_dwell_yaw(&t, &yaw, 1.0, t_r, t_cos);
        // Analytic peak at τp = atan(ω/σ)/ω.
        let tp = (omega / sigma).atan() / omega;
        let peak_exact = p * (-sigma * tp).exp() * (omega * tp).sin();
        assert!((peak.unwrap() - peak_exact).abs() < 1e-6);
        let ratio = |dtc: f64| -r(t_cos + dtc) / peak_exact;
        assert!((r1.unwrap() - ratio(1.0)).abs() < 1e-5, "{r1:?} vs {}", ratio(1.0));
        assert!((r175.unwrap() - ratio(1.75)).abs() < 1e-5);
        // Steering right first mirrors everything: the same figures.
        let mirrored: Vec<f64> = yaw.iter().map(|v| -v).collect();
        let (pm, r1m, _) = sine_dwell_yaw(&t, &mirrored, -1.0, t_r, t_cos);
        assert!((pm.unwrap() - peak.unwrap()).abs() < 1e-12 && (r1m.unwrap() - r1.unwrap()).abs() < 1e-12);
        // A log that ends before COS + 1.75 s has no second ratio.
        let n = ((t_cos + 1.5) / dt) as usize;
        assert_eq!(sine_dwell_yaw(&t[..n], &yaw[..n], 1.0, t_r, t_cos).2, None);
    }

    #[test]
    fn lateral_displacement_in_the_initial_frame() {
        // Straight at 30° heading, then 1 m/s sideways to the left of that heading from t = 1 s.
        let h: f64 = 30f64.to_radians();
        let t = times(301, 0.01);
        let side = |tt: f64| (tt - 1.0).max(0.0);
        let x: Vec<f64> = t.iter().map(|&s| 20.0 * s * h.cos() - side(s) * h.sin()).collect();
        let y: Vec<f64> = t.iter().map(|&s| 20.0 * s * h.sin() + side(s) * h.cos()).collect();
        let psi = vec![h; t.len()];
        let d = lateral_displacement(&t, &x, &y, &psi, 1.0, 1.07, 1.0).unwrap();
        assert!((d - 1.07).abs() < 1e-9, "{d}");
        assert!((lateral_displacement(&t, &x, &y, &psi, 1.0, 1.07, -1.0).unwrap() + 1.07).abs() < 1e-9);
        assert_eq!(lateral_displacement(&t, &x, &y, &psi, 2.5, 1.07, 1.0), None);
    }

    #[test]
    fn response_times_of_first_and_second_order_steps() {
        // First order, step at t0 (= t50 for an instant step): 90 % at τ ln 10, no peak.
        let (t0, tau, s) = (1.0, 0.15, 0.4);
        let t = times(5001, 1e-3);
        let v: Vec<f64> =
            t.iter().map(|&x| if x < t0 { 0.0 } else { s * (1.0 - (-(x - t0) / tau).exp()) }).collect();
        let r = step_response(&t, &v, t0, s);
        assert!((r.response_time.unwrap() - tau * 10f64.ln()).abs() < 1e-5, "{r:?}");
        assert_eq!((r.peak_response_time, r.overshoot), (None, 0.0));
        // Negative steps are measured the same way.
        let neg: Vec<f64> = v.iter().map(|x| -x).collect();
        assert!((step_response(&t, &neg, t0, -s).response_time.unwrap() - tau * 10f64.ln()).abs() < 1e-5);
        // Second order, ζ = 0.5, ωn = 8: peak at π/ωd, overshoot e^{−ζπ/√(1−ζ²)}.
        let (z, wn): (f64, f64) = (0.5, 8.0);
        let wd = wn * (1.0 - z * z).sqrt();
        let phi = (1.0 - z * z).sqrt().atan2(z);
        let v2: Vec<f64> = t
            .iter()
            .map(|&x| {
                let u = x - t0;
                if u < 0.0 {
                    0.0
                } else {
                    s * (1.0 - (-z * wn * u).exp() * (wd * u + phi).sin() / (1.0 - z * z).sqrt())
                }
            })
            .collect();
        let r2 = step_response(&t, &v2, t0, s);
        assert!((r2.peak_response_time.unwrap() - PI / wd).abs() < 2e-3, "{r2:?}");
        assert!((r2.overshoot - (-z * PI / (1.0 - z * z).sqrt()).exp()).abs() < 1e-4, "{r2:?}");
    }

    #[test]
    fn circle_deviation_is_positive_outward() {
        // Heading +X at the origin, left turn of 100 m: centre at (0, 100).
        let c = Circle::tangent(0.0, 0.0, 0.0, 100.0);
        assert!((c.cx).abs() < 1e-12 && (c.cy - 100.0).abs() < 1e-12);
        assert!((c.deviation(0.0, -2.0) - 2.0).abs() < 1e-12);
        assert!((c.deviation(100.0, 100.0)).abs() < 1e-12);
        // Right turn heading +Y: centre to the right, at (50, 0) from (0, 0).
        let r = Circle::tangent(0.0, 0.0, PI / 2.0, -50.0);
        assert!((r.cx - 50.0).abs() < 1e-12 && r.cy.abs() < 1e-12);
        assert!((r.deviation(-1.0, 0.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn stretches_of_slip() {
        let o = [false, true, true, false, true, true, true, false, true];
        let (total, longest) = time_over(&o, 0.01);
        assert!((total - 0.06).abs() < 1e-12 && (longest - 0.03).abs() < 1e-12);
        assert_eq!(time_over(&[], 0.01), (0.0, 0.0));
    }

    #[test]
    fn chatter_index_of_synthetic_torques() {
        let dt = 0.01;
        // 10 s: whole numbers of periods for 2 Hz and 20 Hz.
        let t = times(1000, dt);
        let slow: Vec<f64> = t.iter().map(|x| 100.0 * (2.0 * PI * 2.0 * x).sin()).collect();
        let fast: Vec<f64> = t.iter().map(|x| 100.0 * (2.0 * PI * 20.0 * x).sin()).collect();
        assert!(hf_share(&[&slow], dt, 10.0, 1.0) < 1e-9);
        assert!((hf_share(&[&fast], dt, 10.0, 1.0) - 1.0).abs() < 1e-9);
        assert_eq!(hf_share(&[&vec![0.0; 1000]], dt, 10.0, 1.0), 0.0);
        // A constant offset is removed first; a tiny signal is not judged.
        let offset: Vec<f64> = fast.iter().map(|v| v + 300.0).collect();
        assert!((hf_share(&[&offset], dt, 10.0, 1.0) - 1.0).abs() < 1e-9);
        let tiny: Vec<f64> = fast.iter().map(|v| v * 1e-3).collect();
        assert_eq!(hf_share(&[&tiny], dt, 10.0, 1.0), 0.0);
        // Sum of amplitudes a at 2 Hz and b at 20 Hz: the share is b² / (a² + b²).
        let (a, b) = (80.0, 30.0);
        let mixed: Vec<f64> =
            t.iter().map(|x| a * (2.0 * PI * 2.0 * x).sin() + b * (2.0 * PI * 20.0 * x).sin()).collect();
        let want = b * b / (a * a + b * b);
        assert!((hf_share(&[&mixed], dt, 10.0, 1.0) - want).abs() < 1e-9);
        // Power-weighted over wheels: one slow and one fast wheel of equal amplitude → ½.
        assert!((hf_share(&[&slow, &fast], dt, 10.0, 1.0) - 0.5).abs() < 1e-9);
        // Reversals: 2 Hz turns 4 times a second; 20 Hz 40 times (amplitude ≫ hysteresis).
        let r = reversals_per_s(&slow, dt, 5.0);
        assert!((r - 4.0).abs() < 0.15, "{r}");
        assert!((reversals_per_s(&fast, dt, 5.0) - 40.0).abs() < 0.5);
        assert_eq!(reversals_per_s(&vec![0.0; 100], dt, 5.0), 0.0);
        // Within the hysteresis nothing counts.
        let small: Vec<f64> = t.iter().map(|x| 2.0 * (2.0 * PI * 20.0 * x).sin()).collect();
        assert_eq!(reversals_per_s(&small, dt, 5.0), 0.0);
    }
}
