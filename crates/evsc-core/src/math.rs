//! Small smooth helpers shared by the models, and the scalar type they can be evaluated in.

use core::ops::{Add, Div, Mul, Neg, Sub};

/// Linear ramp from 0 at `lo` to 1 at `hi` (a step at `lo` when `hi <= lo`).
pub fn ramp(x: f64, lo: f64, hi: f64) -> f64 {
    if hi <= lo {
        return if x >= lo { 1.0 } else { 0.0 };
    }
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// A number the model functions can be evaluated in: `f64` in the controller, a dual number where
/// exact higher derivatives are wanted (the IPOPT baseline's Hessian, `evsc-ipopt`). Constants
/// enter on the right (`x * 2.0`), so `f64` evaluates exactly as the plain functions did.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    fn cst(x: f64) -> Self;
    fn sqrt(self) -> Self;
    fn exp(self) -> Self;
    fn atan(self) -> Self;
}

impl Real for f64 {
    #[inline]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline]
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    #[inline]
    fn exp(self) -> Self {
        libm::exp(self)
    }
    #[inline]
    fn atan(self) -> Self {
        libm::atan(self)
    }
}

/// Four `f64` lanes operated on elementwise: the four wheels side by side. Each lane computes
/// exactly what `f64` does (the same operations in the same order), but the wheels' independent
/// chains of square roots, divisions and exponentials overlap instead of running one after the
/// other, and the compiler may pair lanes in SIMD registers.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct X4(pub [f64; 4]);

impl X4 {
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> X4 {
        let [a, b, c, d] = self.0;
        X4([f(a), f(b), f(c), f(d)])
    }

    #[inline(always)]
    fn zip(self, o: X4, f: impl Fn(f64, f64) -> f64) -> X4 {
        let ([a, b, c, d], [e, g, h, k]) = (self.0, o.0);
        X4([f(a, e), f(b, g), f(c, h), f(d, k)])
    }
}

macro_rules! x4_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for X4 {
            type Output = X4;
            #[inline(always)]
            fn $f(self, o: X4) -> X4 {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl $tr<f64> for X4 {
            type Output = X4;
            #[inline(always)]
            fn $f(self, o: f64) -> X4 {
                self.map(|a| a $op o)
            }
        }
    };
}
x4_op!(Add, add, +);
x4_op!(Sub, sub, -);
x4_op!(Mul, mul, *);
x4_op!(Div, div, /);

impl Neg for X4 {
    type Output = X4;
    #[inline(always)]
    fn neg(self) -> X4 {
        self.map(|a| -a)
    }
}

impl Real for X4 {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        X4([x; 4])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(Real::sqrt)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        self.map(Real::exp)
    }
    #[inline(always)]
    fn atan(self) -> Self {
        self.map(Real::atan)
    }
}

/// `sqrt(x² + eps²)` in any [`Real`]: a smooth |x| that never reaches zero, so that slip
/// expressions stay finite and differentiable at standstill.
#[inline]
pub fn smooth_abs_of<T: Real>(x: T, eps: f64) -> T {
    (x * x + eps * eps).sqrt()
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
