//! Comparing float arrays.

use std::ops::Sub;

/// A float a test compares: `f32` or `f64`.
pub trait Float: Copy + Sub<Output = Self> {
    const ZERO: Self;
    fn abs(self) -> Self;
    fn max(self, other: Self) -> Self;
    fn to_f64(self) -> f64;
}

impl Float for f32 {
    const ZERO: f32 = 0.0;
    fn abs(self) -> f32 {
        f32::abs(self)
    }
    fn max(self, other: f32) -> f32 {
        f32::max(self, other)
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Float for f64 {
    const ZERO: f64 = 0.0;
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    fn max(self, other: f64) -> f64 {
        f64::max(self, other)
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// The largest `|a[i] - b[i]|`, computed in `T` (0 for empty slices); panics when the
/// lengths differ.
pub fn max_abs_diff<T: Float>(a: &[T], b: &[T]) -> T {
    assert_eq!(a.len(), b.len(), "compared arrays differ in length");
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x - y).abs())
        .fold(T::ZERO, T::max)
}

/// The largest `|a[i] - b[i]|` with both sides widened to `f64` first (f32 results against
/// f64 references); panics when the lengths differ.
pub fn max_abs_diff_f64<A: Float, B: Float>(a: &[A], b: &[B]) -> f64 {
    assert_eq!(a.len(), b.len(), "compared arrays differ in length");
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x.to_f64() - y.to_f64()).abs())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_are_taken_in_the_right_precision() {
        assert_eq!(max_abs_diff(&[1.0f32, 2.0], &[1.5, 1.0]), 1.0);
        assert_eq!(max_abs_diff::<f64>(&[], &[]), 0.0);
        assert_eq!(
            max_abs_diff_f64(&[0.1f32], &[0.1f64]),
            (f64::from(0.1f32) - 0.1).abs()
        );
    }

    #[test]
    #[should_panic(expected = "differ in length")]
    fn lengths_must_agree() {
        max_abs_diff(&[1.0f32], &[]);
    }
}
