//! The inner loops that touch every sample, compiled twice: for the baseline target and for
//! AVX2 + FMA, picked at run time. A portable build (no `target-cpu=native`) then runs at
//! full vector width on the machines that have it, and still runs everywhere.

use super::cube::RealSample;

/// a·b + c, fused where the code is compiled for FMA, plain otherwise (an `fma` libm call
/// would be slower than both).
trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

struct Fused;
struct Plain;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl MulAdd for Plain {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

#[cfg(target_arch = "x86_64")]
fn avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Declares `$name`, dispatching to its body compiled with AVX2 + FMA when available.
macro_rules! dispatched {
    (
        $(#[$meta:meta])*
        fn $name:ident<$($g:ident: $bound:path),*>($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
        $body:block with $m:ident
    ) => {
        $(#[$meta])*
        pub(crate) fn $name<$($g: $bound),*>($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body<$($g: $bound,)* $m: MulAdd>($($arg: $ty),*) $(-> $ret)? $body

            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn wide<$($g: $bound),*>($($arg: $ty),*) $(-> $ret)? {
                body::<$($g,)* Fused>($($arg),*)
            }

            #[cfg(target_arch = "x86_64")]
            if avx2_fma() {
                // SAFETY: the CPU has AVX2 and FMA, checked just above.
                return unsafe { wide::<$($g),*>($($arg),*) };
            }
            body::<$($g,)* Plain>($($arg),*)
        }
    };
}

dispatched! {
    /// dst[i] = x[i]·w[i], and sum[i] += weight·dst[i] when a sum is given.
    fn window_into<T: RealSample>(
        src: &[T],
        window: &[f32],
        dst: &mut [f32],
        sum: Option<(&mut [f32], f32)>,
    ) {
        let n = src.len();
        let (window, dst) = (&window[..n], &mut dst[..n]);
        match sum {
            Some((sum, weight)) => {
                let sum = &mut sum[..n];
                for i in 0..n {
                    let v = src[i].to_f32() * window[i];
                    dst[i] = v;
                    sum[i] = M::mul_add(v, weight, sum[i]);
                }
            }
            None => {
                for i in 0..n {
                    dst[i] = src[i].to_f32() * window[i];
                }
            }
        }
    } with M
}

dispatched! {
    /// re[i] += cr·x[i], im[i] += ci·x[i].
    fn rotate_accumulate<T: RealSample>(src: &[T], cr: f32, ci: f32, re: &mut [f32], im: &mut [f32]) {
        let n = src.len();
        let (re, im) = (&mut re[..n], &mut im[..n]);
        for i in 0..n {
            let x = src[i].to_f32();
            re[i] = M::mul_add(cr, x, re[i]);
            im[i] = M::mul_add(ci, x, im[i]);
        }
    } with M
}

/// Lanes of the accumulators in [`complex_dot`]; slices it reads are multiples of this.
pub const LANES: usize = 8;

/// Σ g·x over split complex slices (lengths a multiple of [`LANES`]), as (re, im) in f64.
pub(crate) fn complex_dot(gr: &[f32], gi: &[f32], xr: &[f32], xi: &[f32]) -> (f64, f64) {
    let n = gr.len() / LANES * LANES;
    let (gr, gi, xr, xi) = (&gr[..n], &gi[..n], &xr[..n], &xi[..n]);
    #[cfg(target_arch = "x86_64")]
    if avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA, checked just above.
        return unsafe { complex_dot_avx2(gr, gi, xr, xi) };
    }
    let mut a = [0f32; LANES];
    let mut b = [0f32; LANES];
    for c in (0..n).step_by(LANES) {
        for i in 0..LANES {
            let k = c + i;
            a[i] += gr[k] * xr[k] - gi[k] * xi[k];
            b[i] += gr[k] * xi[k] + gi[k] * xr[k];
        }
    }
    (
        a.iter().map(|&v| v as f64).sum(),
        b.iter().map(|&v| v as f64).sum(),
    )
}

/// The autovectoriser pairs the real and imaginary sums instead of widening each, so this
/// one is written with intrinsics.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn complex_dot_avx2(gr: &[f32], gi: &[f32], xr: &[f32], xi: &[f32]) -> (f64, f64) {
    use std::arch::x86_64::*;
    let n = gr.len();
    assert!(gi.len() == n && xr.len() == n && xi.len() == n && n.is_multiple_of(LANES));
    let mut a = _mm256_setzero_ps();
    let mut b = _mm256_setzero_ps();
    for c in (0..n).step_by(LANES) {
        // SAFETY: c + LANES ≤ n, the length of every slice (asserted above).
        let (g_r, g_i, x_r, x_i) = unsafe {
            (
                _mm256_loadu_ps(gr.as_ptr().add(c)),
                _mm256_loadu_ps(gi.as_ptr().add(c)),
                _mm256_loadu_ps(xr.as_ptr().add(c)),
                _mm256_loadu_ps(xi.as_ptr().add(c)),
            )
        };
        a = _mm256_fmadd_ps(g_r, x_r, a);
        a = _mm256_fnmadd_ps(g_i, x_i, a);
        b = _mm256_fmadd_ps(g_r, x_i, b);
        b = _mm256_fmadd_ps(g_i, x_r, b);
    }
    let mut la = [0f32; LANES];
    let mut lb = [0f32; LANES];
    // SAFETY: both arrays hold LANES f32.
    unsafe {
        _mm256_storeu_ps(la.as_mut_ptr(), a);
        _mm256_storeu_ps(lb.as_mut_ptr(), b);
    }
    (
        la.iter().map(|&v| v as f64).sum(),
        lb.iter().map(|&v| v as f64).sum(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_builds_agree_with_scalar_arithmetic() {
        let src: Vec<i16> = (0..37).map(|i| (i * 977 % 2001 - 1000) as i16).collect();
        let w: Vec<f32> = (0..37).map(|i| 0.5 + i as f32 / 74.0).collect();
        let mut dst = vec![0.0; 40];
        let mut sum = vec![1.0; 37];
        window_into(&src, &w, &mut dst, Some((&mut sum, 0.25)));
        for i in 0..37 {
            let v = src[i] as f32 * w[i];
            assert!((dst[i] - v).abs() <= 1e-3);
            assert!((sum[i] - (1.0 + 0.25 * v)).abs() <= 1e-3);
        }
        let (mut re, mut im) = (vec![0.0; 37], vec![0.0; 37]);
        rotate_accumulate(&src, 0.6, -0.8, &mut re, &mut im);
        assert!((re[5] - 0.6 * src[5] as f32).abs() < 1e-3);
        assert!((im[5] + 0.8 * src[5] as f32).abs() < 1e-3);
        let g: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let x: Vec<f32> = (0..16).map(|i| 1.0 - i as f32 / 8.0).collect();
        let (r, i) = complex_dot(&g, &x, &x, &g);
        let (mut wr, mut wi) = (0.0f64, 0.0f64);
        for k in 0..16 {
            let (gr, gi, xr, xi) = (g[k] as f64, x[k] as f64, x[k] as f64, g[k] as f64);
            wr += gr * xr - gi * xi;
            wi += gr * xi + gi * xr;
        }
        assert!(
            (r - wr).abs() < 1e-3 && (i - wi).abs() < 1e-3,
            "{r} {i} vs {wr} {wi}"
        );
    }
}
