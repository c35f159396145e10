//! Runtime choice of vector instructions for the crate's own elementwise loops (Adam's
//! update, bias and ReLU passes, their backward rules).
//!
//! The release build targets baseline x86-64, whose vector registers hold 4 `f32` or
//! 2 `f64`; faer already picks AVX-512 or AVX2 kernels for its matrix products at run
//! time, and [`widest`] does the same for a closure: it runs the closure inside a
//! function compiled with the widest instructions this CPU has that pay off for the
//! precision, after checking the CPU supports them.
//!
//! The arithmetic does not change with the width: Rust never contracts a multiply and
//! an add into a fused multiply-add, the loops here keep their sums in order, and IEEE
//! addition, multiplication, division and square root are correctly rounded at any
//! width. Every version computes the same bits; only the lane count differs.

use super::float::{Float, Precision};

/// Runs `f`, compiled for AVX-512 (`f32`) or AVX2 (`f64`, and `f32` without AVX-512)
/// when this CPU has them, otherwise as built.
///
/// `f` must be a closure marked `#[inline(always)]` whose loops are inlined into it, so
/// that they are compiled inside the wide function. For `f64` AVX2 is the ceiling:
/// with Adam's update (divider-bound) in AVX-512 the f64 MBE training step took 422 us
/// against 406 us in AVX2, and AVX-512 for the tape's loops gave no measurable gain.
#[inline(always)]
pub(crate) fn widest<T: Float, R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if T::PRECISION == Precision::F32 && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked on the line above.
            return unsafe { with_avx512(f) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (and so AVX), checked on the line above.
            return unsafe { with_avx2(f) };
        }
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
mod tests {
    use super::widest;

    /// The wide version and the plain loop give the same bits (sums, products,
    /// quotients, square roots, maxima), in both precisions.
    #[test]
    fn widest_computes_the_plain_loops_bits() {
        fn kernel<T: crate::nn::Float>(x: &[T], out: &mut [T]) {
            for (i, o) in out.iter_mut().enumerate() {
                let a = x[i];
                let b = x[(i * 7 + 3) % x.len()];
                *o = (a * b + a) / ((b * b).sqrt() + T::from_f64(1e-8)) - a.max(T::ZERO);
            }
        }
        fn check<T: crate::nn::Float>() {
            let x: Vec<T> = (0..1031)
                .map(|i| T::from_f64(((i as f64) * 0.618).sin() * 1e3))
                .collect();
            let mut plain = vec![T::ZERO; x.len()];
            kernel(&x, &mut plain);
            let mut wide = vec![T::ZERO; x.len()];
            widest::<T, _>(
                #[inline(always)]
                || kernel(&x, &mut wide),
            );
            assert_eq!(plain, wide);
        }
        check::<f32>();
        check::<f64>();
    }
}
