//! Small smooth helpers shared by the models.

/// `sqrt(x² + eps²)`: a smooth |x| that never reaches zero, so that slip expressions stay finite and
/// differentiable at standstill.
#[inline]
pub fn smooth_abs(x: f64, eps: f64) -> f64 {
    libm::sqrt(x * x + eps * eps)
}

/// d smooth_abs(x)/dx.
#[inline]
pub fn smooth_abs_d(x: f64, eps: f64) -> f64 {
    x / smooth_abs(x, eps)
}

/// Maximizer of `f` on `[lo, hi]`: a coarse scan of `n` intervals, then golden-section refinement
/// around the best sample. Returns `(x, f(x))`. Suited to curves with one dominant peak.
pub fn maximize(f: impl Fn(f64) -> f64, lo: f64, hi: f64, n: usize) -> (f64, f64) {
    let n = n.max(2);
    let step = (hi - lo) / n as f64;
    let mut best = (lo, f(lo));
    for i in 1..=n {
        let x = lo + step * i as f64;
        let y = f(x);
        if y > best.1 {
            best = (x, y);
        }
    }
    let (mut a, mut b) = ((best.0 - step).max(lo), (best.0 + step).min(hi));
    const R: f64 = 0.618_033_988_749_894_8;
    let (mut c, mut d) = (b - R * (b - a), a + R * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..60 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - R * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + R * (b - a);
            fd = f(d);
        }
    }
    let x = 0.5 * (a + b);
    let y = f(x);
    if y >= best.1 {
        (x, y)
    } else {
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maximize_finds_a_smooth_peak() {
        let (x, y) = maximize(|x| -(x - 0.137) * (x - 0.137) + 2.0, 0.0, 1.0, 50);
        assert!((x - 0.137).abs() < 1e-7 && (y - 2.0).abs() < 1e-12);
        // Peak at the boundary.
        let (x, _) = maximize(|x| x, 0.0, 1.0, 10);
        assert!((x - 1.0).abs() < 1e-9);
    }
}
