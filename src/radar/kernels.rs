//! The inner loops that touch every sample, compiled twice: for the baseline target and for
//! AVX2 + FMA, picked at run time. A portable build (no `target-cpu=native`) then runs at
//! full vector width on the machines that have it, and still runs everywhere.

use super::cube::RealSample;
use rustfft::num_complex::Complex32;

/// a·b + c, fused where the code is compiled for FMA, plain otherwise (an `fma` libm call
/// would be slower than both).
trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
    fn mul_add64(a: f64, b: f64, c: f64) -> f64;
}

struct Fused;
struct Plain;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn mul_add64(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

impl MulAdd for Plain {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
    #[inline(always)]
    fn mul_add64(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// A `chunks_exact` chunk as an array, so the loop over it has a length the compiler knows and
/// vectorises without bounds checks.
#[inline(always)]
fn chunk<T, const W: usize>(c: &[T]) -> &[T; W] {
    c.try_into().expect("chunks_exact yields W elements")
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
    /// re[i] += cr·x[i], im[i] += ci·x[i]; with `overwrite`, = instead of += (the first
    /// chirp of a sum, so the accumulators need no zeroing pass).
    fn rotate_accumulate<T: RealSample>(
        src: &[T],
        rot: (f32, f32),
        re: &mut [f32],
        im: &mut [f32],
        overwrite: bool,
    ) {
        let (cr, ci) = rot;
        let n = src.len();
        let (re, im) = (&mut re[..n], &mut im[..n]);
        if overwrite {
            for i in 0..n {
                let x = src[i].to_f32();
                re[i] = cr * x;
                im[i] = ci * x;
            }
        } else {
            for i in 0..n {
                let x = src[i].to_f32();
                re[i] = M::mul_add(cr, x, re[i]);
                im[i] = M::mul_add(ci, x, im[i]);
            }
        }
    } with M
}

dispatched! {
    /// rotate_accumulate of four chirps in one pass: the accumulators are loaded and stored
    /// once per four chirps, which is what bounds the single-chirp loop.
    fn rotate_accumulate4<T: RealSample>(
        src: [&[T]; 4],
        rot: [(f32, f32); 4],
        re: &mut [f32],
        im: &mut [f32],
        overwrite: bool,
    ) {
        let n = re.len().min(im.len());
        let (re, im) = (&mut re[..n], &mut im[..n]);
        let [a, b, c, d] = src.map(|x| &x[..n]);
        let [(ar, ai), (br, bi), (cr, ci), (dr, di)] = rot;
        let term = |i: usize, (r0, m0): (f32, f32)| {
            let (xa, xb, xc, xd) = (a[i].to_f32(), b[i].to_f32(), c[i].to_f32(), d[i].to_f32());
            let r = M::mul_add(ar, xa, M::mul_add(br, xb, M::mul_add(cr, xc, M::mul_add(dr, xd, r0))));
            let m = M::mul_add(ai, xa, M::mul_add(bi, xb, M::mul_add(ci, xc, M::mul_add(di, xd, m0))));
            (r, m)
        };
        if overwrite {
            for i in 0..n {
                (re[i], im[i]) = term(i, (0.0, 0.0));
            }
        } else {
            for i in 0..n {
                (re[i], im[i]) = term(i, (re[i], im[i]));
            }
        }
    } with M
}

dispatched! {
    /// rotate_accumulate4 at two Dopplers in one pass: the chirps' samples are loaded and
    /// converted once for both.
    fn rotate_accumulate4_pair<T: RealSample>(
        src: [&[T]; 4],
        rot: [[(f32, f32); 4]; 2],
        re: [&mut [f32]; 2],
        im: [&mut [f32]; 2],
        overwrite: bool,
    ) {
        let [re0, re1] = re;
        let [im0, im1] = im;
        let n = re0.len().min(im0.len()).min(re1.len()).min(im1.len());
        let (re0, im0, re1, im1) = (&mut re0[..n], &mut im0[..n], &mut re1[..n], &mut im1[..n]);
        let [a, b, c, d] = src.map(|x| &x[..n]);
        let term = |x: [f32; 4], r: [(f32, f32); 4], (r0, m0): (f32, f32)| {
            let re = M::mul_add(r[0].0, x[0], M::mul_add(r[1].0, x[1], M::mul_add(r[2].0, x[2], M::mul_add(r[3].0, x[3], r0))));
            let im = M::mul_add(r[0].1, x[0], M::mul_add(r[1].1, x[1], M::mul_add(r[2].1, x[2], M::mul_add(r[3].1, x[3], m0))));
            (re, im)
        };
        for i in 0..n {
            let x = [a[i].to_f32(), b[i].to_f32(), c[i].to_f32(), d[i].to_f32()];
            let (p0, p1) = if overwrite { ((0.0, 0.0), (0.0, 0.0)) } else { ((re0[i], im0[i]), (re1[i], im1[i])) };
            (re0[i], im0[i]) = term(x, rot[0], p0);
            (re1[i], im1[i]) = term(x, rot[1], p1);
        }
    } with M
}

dispatched! {
    /// Σ_s a[s]·conj(b[s]) over split f64 slices (b at least as long as a), as (re, im); in
    /// eight lanes, so the loop vectorises.
    fn correlate<>(a_re: &[f64], a_im: &[f64], b_re: &[f64], b_im: &[f64]) -> (f64, f64) {
        const W: usize = 8;
        let n = a_re.len();
        let (ar, ai, br, bi) = (&a_re[..n], &a_im[..n], &b_re[..n], &b_im[..n]);
        let mut sr = [0.0f64; W];
        let mut si = [0.0f64; W];
        let full = n / W * W;
        for (((ar, ai), br), bi) in ar[..full]
            .chunks_exact(W)
            .zip(ai[..full].chunks_exact(W))
            .zip(br[..full].chunks_exact(W))
            .zip(bi[..full].chunks_exact(W))
        {
            let (ar, ai, br, bi) = (chunk::<_, W>(ar), chunk::<_, W>(ai), chunk::<_, W>(br), chunk::<_, W>(bi));
            for i in 0..W {
                sr[i] = M::mul_add64(ar[i], br[i], M::mul_add64(ai[i], bi[i], sr[i]));
                si[i] = M::mul_add64(ai[i], br[i], M::mul_add64(-ar[i], bi[i], si[i]));
            }
        }
        let (mut re, mut im) = (sr.iter().sum::<f64>(), si.iter().sum::<f64>());
        for k in full..n {
            re += ar[k] * br[k] + ai[k] * bi[k];
            im += ai[k] * br[k] - ar[k] * bi[k];
        }
        (re, im)
    } with M
}

dispatched! {
    /// dst += c·x over split complex f32 slices (dst at least as long as x).
    fn complex_axpy<>(dst_re: &mut [f32], dst_im: &mut [f32], c: (f32, f32), x_re: &[f32], x_im: &[f32]) {
        let n = x_re.len().min(x_im.len());
        let (dst_re, dst_im, x_re, x_im) = (&mut dst_re[..n], &mut dst_im[..n], &x_re[..n], &x_im[..n]);
        let (cr, ci) = c;
        for i in 0..n {
            dst_re[i] = M::mul_add(cr, x_re[i], M::mul_add(-ci, x_im[i], dst_re[i]));
            dst_im[i] = M::mul_add(cr, x_im[i], M::mul_add(ci, x_re[i], dst_im[i]));
        }
    } with M
}

dispatched! {
    /// dst[i] += x[i].
    fn add_into<>(dst: &mut [f32], x: &[f32]) {
        let n = dst.len().min(x.len());
        let (dst, x) = (&mut dst[..n], &x[..n]);
        for i in 0..n {
            dst[i] += x[i];
        }
    } with M
}

dispatched! {
    /// acc[j] += a·x*[w + j] − b·x*[j] for every j < acc's length, over split f64 slices (`x`
    /// as (re, im), `w` its offset of the second window): one sequence's step of the smoothed
    /// covariance's diagonal recurrence, for one row.
    fn conj_rank2_update<>(
        acc_re: &mut [f64],
        acc_im: &mut [f64],
        a: (f64, f64),
        b: (f64, f64),
        x_re: &[f64],
        x_im: &[f64],
        w: usize,
    ) {
        let n = acc_re.len().min(acc_im.len());
        let (acc_re, acc_im) = (&mut acc_re[..n], &mut acc_im[..n]);
        let (head_re, head_im) = (&x_re[..n], &x_im[..n]);
        let (tail_re, tail_im) = (&x_re[w..w + n], &x_im[w..w + n]);
        let ((ar, ai), (br, bi)) = (a, b);
        for j in 0..n {
            let (cr, ci, dr, di) = (tail_re[j], tail_im[j], head_re[j], head_im[j]);
            let re = M::mul_add64(ar, cr, M::mul_add64(ai, ci, M::mul_add64(-br, dr, M::mul_add64(-bi, di, acc_re[j]))));
            let im = M::mul_add64(ai, cr, M::mul_add64(-ar, ci, M::mul_add64(-bi, dr, M::mul_add64(br, di, acc_im[j]))));
            acc_re[j] = re;
            acc_im[j] = im;
        }
    } with M
}

dispatched! {
    /// Σ x[l]·t[l] for interleaved complex `x` and the twiddles given as (re, re, …) and
    /// (im, im, …) duplicated per lane pair, so every term is two plain multiply-adds and the
    /// loop vectorises; as (re, im).
    fn complex_dot_dup<>(x: &[f32], t_re: &[f32], t_im: &[f32]) -> (f32, f32) {
        const W: usize = 8;
        let len = x.len() & !1;
        let (x, t_re, t_im) = (&x[..len], &t_re[..len], &t_im[..len]);
        let n = len / W * W;
        // a = (xr·tr, xi·tr, …), b = (xr·ti, xi·ti, …)
        let mut a = [0.0f32; W];
        let mut b = [0.0f32; W];
        for ((x, tr), ti) in x[..n]
            .chunks_exact(W)
            .zip(t_re[..n].chunks_exact(W))
            .zip(t_im[..n].chunks_exact(W))
        {
            let (x, tr, ti) = (chunk::<_, W>(x), chunk::<_, W>(tr), chunk::<_, W>(ti));
            for i in 0..W {
                a[i] = M::mul_add(x[i], tr[i], a[i]);
                b[i] = M::mul_add(x[i], ti[i], b[i]);
            }
        }
        for k in n..len {
            a[k - n] = M::mul_add(x[k], t_re[k], a[k - n]);
            b[k - n] = M::mul_add(x[k], t_im[k], b[k - n]);
        }
        let (mut re, mut im) = (0.0, 0.0);
        for i in (0..W).step_by(2) {
            re += a[i] - b[i + 1];
            im += a[i + 1] + b[i];
        }
        (re, im)
    } with M
}

/// The f32 pairs of a complex slice.
pub(crate) fn complex_floats(z: &[Complex32]) -> &[f32] {
    // SAFETY: Complex<f32> is #[repr(C)] { re: f32, im: f32 }, so n of them are 2n
    // contiguous, aligned f32; the borrow is carried over to the result.
    unsafe { std::slice::from_raw_parts(z.as_ptr().cast::<f32>(), z.len() * 2) }
}

/// Lanes of the accumulators in [`complex_dot`]; slices it reads are multiples of this.
pub const LANES: usize = 8;

/// out[k] = Σ_t g[t]·x[k·step + t] over split complex slices: a filter run at a decimated
/// rate. g's length is a multiple of [`LANES`] and x must hold every window.
pub(crate) fn strided_dots(
    (gr, gi): (&[f32], &[f32]),
    (xr, xi): (&[f32], &[f32]),
    step: usize,
    out: &mut [(f32, f32)],
) {
    let w = gr.len();
    let need = out.len().checked_sub(1).map_or(0, |k| k * step + w);
    assert!(
        w.is_multiple_of(LANES) && gi.len() == w && xr.len() >= need && xi.len() >= need,
        "strided_dots: {w} taps, {} outputs at step {step} over {} samples",
        out.len(),
        xr.len().min(xi.len())
    );
    #[cfg(target_arch = "x86_64")]
    if avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA, checked just above; lengths asserted.
        return unsafe { strided_dots_avx2((gr, gi), (xr, xi), step, out) };
    }
    for (k, o) in out.iter_mut().enumerate() {
        let (xr, xi) = (&xr[k * step..k * step + w], &xi[k * step..k * step + w]);
        let mut a = [0f32; LANES];
        let mut b = [0f32; LANES];
        for c in (0..w).step_by(LANES) {
            for i in 0..LANES {
                let t = c + i;
                a[i] += gr[t] * xr[t] - gi[t] * xi[t];
                b[i] += gr[t] * xi[t] + gi[t] * xr[t];
            }
        }
        *o = (a.iter().sum(), b.iter().sum());
    }
}

/// The autovectoriser pairs the real and imaginary sums instead of widening each, so this
/// one is written with intrinsics; the lanes are summed in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn strided_dots_avx2(
    (gr, gi): (&[f32], &[f32]),
    (xr, xi): (&[f32], &[f32]),
    step: usize,
    out: &mut [(f32, f32)],
) {
    use std::arch::x86_64::*;
    let w = gr.len();
    for (k, o) in out.iter_mut().enumerate() {
        let base = k * step;
        let mut a = _mm256_setzero_ps();
        let mut b = _mm256_setzero_ps();
        for c in (0..w).step_by(LANES) {
            // SAFETY: c + LANES ≤ w = the taps' length, and base + w ≤ the samples' length
            // (asserted by strided_dots).
            let (g_r, g_i, x_r, x_i) = unsafe {
                (
                    _mm256_loadu_ps(gr.as_ptr().add(c)),
                    _mm256_loadu_ps(gi.as_ptr().add(c)),
                    _mm256_loadu_ps(xr.as_ptr().add(base + c)),
                    _mm256_loadu_ps(xi.as_ptr().add(base + c)),
                )
            };
            a = _mm256_fmadd_ps(g_r, x_r, a);
            a = _mm256_fnmadd_ps(g_i, x_i, a);
            b = _mm256_fmadd_ps(g_r, x_i, b);
            b = _mm256_fmadd_ps(g_i, x_r, b);
        }
        // [a01 a23 b01 b23 | a45 a67 b45 b67] → [a0123 b0123 … | a4567 b4567 …]
        let h = _mm256_hadd_ps(a, b);
        let h = _mm256_hadd_ps(h, h);
        let s = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
        *o = (_mm_cvtss_f32(s), _mm_cvtss_f32(_mm_movehdup_ps(s)));
    }
}

/// The even/odd split of a real FFT packed into an h-point complex one, for the contiguous bins
/// k0 ≤ k < k0 + len (0 < k0, k0 + len ≤ h, so neither a bin nor its mirror h − k wraps):
/// out[i·stride] = scale·((Z[k] + Z*[h−k])/2 + t[i]·(Z[k] − Z*[h−k])), k = k0 + i.
/// Written with intrinsics: the mirror runs backwards, which the autovectoriser leaves scalar.
pub(crate) fn split_band(
    z: &[Complex32],
    k0: usize,
    t: &[Complex32],
    scale: f32,
    out: &mut [Complex32],
    stride: usize,
) {
    let (h, len) = (z.len(), t.len());
    assert!(
        k0 >= 1 && k0 + len <= h && (len == 0 || (len - 1) * stride < out.len()),
        "split_band: bins {k0}..{} of {h}, {} outputs at stride {stride}",
        k0 + len,
        out.len()
    );
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA, checked just above; the bounds are asserted.
        done = unsafe { split_band_avx2(z, k0, t, scale, out, stride) };
    }
    split_band_scalar(z, k0, t, scale, out, stride, done);
}

fn split_band_scalar(
    z: &[Complex32],
    k0: usize,
    t: &[Complex32],
    scale: f32,
    out: &mut [Complex32],
    stride: usize,
    from: usize,
) {
    let h = z.len();
    for (i, &ti) in t.iter().enumerate().skip(from) {
        let k = k0 + i;
        let (za, zb) = (z[k], z[h - k].conj());
        out[i * stride] = ((za + zb) * 0.5 + ti * (za - zb)) * scale;
    }
}

/// The 4-bin groups of [`split_band`]; returns how many bins it wrote.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn split_band_avx2(
    z: &[Complex32],
    k0: usize,
    t: &[Complex32],
    scale: f32,
    out: &mut [Complex32],
    stride: usize,
) -> usize {
    use std::arch::x86_64::*;
    let (h, len) = (z.len(), t.len());
    let groups = len / 4;
    let conj = _mm256_setr_ps(0.0, -0.0, 0.0, -0.0, 0.0, -0.0, 0.0, -0.0);
    let half = _mm256_set1_ps(0.5);
    let s = _mm256_set1_ps(scale);
    let (zp, tp, op) = (
        z.as_ptr().cast::<f32>(),
        t.as_ptr().cast::<f32>(),
        out.as_mut_ptr(),
    );
    for g in 0..groups {
        let i = 4 * g;
        let k = k0 + i;
        // SAFETY (every access below): split_band asserted k0 ≥ 1 and k0 + len ≤ h, so bins
        // k..k+4 and mirrors h−k−3..=h−k lie in z; i + 3 < len ≤ t.len(); and
        // (i + 3)·stride < out.len().
        unsafe {
            let za = _mm256_loadu_ps(zp.add(2 * k));
            let back = _mm256_loadu_ps(zp.add(2 * (h - k - 3)));
            let zb = _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(back), 0x1B));
            let zb = _mm256_xor_ps(zb, conj);
            let (u, v) = (_mm256_add_ps(za, zb), _mm256_sub_ps(za, zb));
            let tw = _mm256_loadu_ps(tp.add(2 * i));
            let swapped = _mm256_permute_ps(v, 0xB1);
            let tv = _mm256_fmaddsub_ps(
                _mm256_moveldup_ps(tw),
                v,
                _mm256_mul_ps(_mm256_movehdup_ps(tw), swapped),
            );
            let x = _mm256_mul_ps(_mm256_fmadd_ps(u, half, tv), s);
            if stride == 1 {
                _mm256_storeu_ps(op.add(i).cast::<f32>(), x);
                continue;
            }
            let lo = _mm256_castpd256_pd128(_mm256_castps_pd(x));
            let hi = _mm256_extractf128_pd(_mm256_castps_pd(x), 1);
            _mm_store_sd(op.add(i * stride).cast::<f64>(), lo);
            _mm_storeh_pd(op.add((i + 1) * stride).cast::<f64>(), lo);
            _mm_store_sd(op.add((i + 2) * stride).cast::<f64>(), hi);
            _mm_storeh_pd(op.add((i + 3) * stride).cast::<f64>(), hi);
        }
    }
    groups * 4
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
        rotate_accumulate(&src, (0.6, -0.8), &mut re, &mut im, false);
        assert!((re[5] - 0.6 * src[5] as f32).abs() < 1e-3);
        assert!((im[5] + 0.8 * src[5] as f32).abs() < 1e-3);
        let a: Vec<f64> = (0..21).map(|i| i as f64 * 0.5 - 3.0).collect();
        let b: Vec<f64> = (0..23).map(|i| 2.0 - i as f64 * 0.25).collect();
        let (r, i) = correlate(&a, &b, &b, &a);
        let (mut wr, mut wi) = (0.0, 0.0);
        for k in 0..21 {
            // a = a + jb, b = b + ja
            wr += a[k] * b[k] + b[k] * a[k];
            wi += b[k] * b[k] - a[k] * a[k];
        }
        assert!(
            (r - wr).abs() < 1e-9 && (i - wi).abs() < 1e-9,
            "{r} {i} vs {wr} {wi}"
        );
        let z: Vec<f32> = (0..22).map(|i| (i as f32 * 0.7).sin()).collect();
        let (t_re, t_im): (Vec<f32>, Vec<f32>) = (0..22)
            .map(|i| {
                let k = i / 2;
                ((k as f32 * 0.3).cos(), -(k as f32 * 0.3).sin())
            })
            .unzip();
        let (r, i) = complex_dot_dup(&z, &t_re, &t_im);
        let (mut wr, mut wi) = (0.0, 0.0);
        for k in 0..11 {
            let (xr, xi, tr, ti) = (z[2 * k], z[2 * k + 1], t_re[2 * k], t_im[2 * k]);
            wr += xr * tr - xi * ti;
            wi += xr * ti + xi * tr;
        }
        assert!(
            (r - wr).abs() < 1e-4 && (i - wi).abs() < 1e-4,
            "{r} {i} vs {wr} {wi}"
        );
        // Two Dopplers at once equal each alone, over the first 37 samples of four chirps.
        let chirps: Vec<Vec<i16>> = (0..4)
            .map(|c| src.iter().map(|&x| x.wrapping_mul(c + 1)).collect())
            .collect();
        let quads = [
            [(0.6, -0.8), (0.1, 0.2), (-0.5, 0.5), (1.0, 0.0)],
            [(0.0, 1.0), (-0.3, 0.9), (0.7, 0.7), (-1.0, 0.25)],
        ];
        let srcs = [0, 1, 2, 3].map(|c| chirps[c].as_slice());
        let (mut pr, mut pi) = (vec![vec![0.5f32; 37]; 2], vec![vec![-0.5f32; 37]; 2]);
        let [pr0, pr1] = &mut pr[..] else {
            unreachable!()
        };
        let [pi0, pi1] = &mut pi[..] else {
            unreachable!()
        };
        rotate_accumulate4_pair(srcs, quads, [pr0, pr1], [pi0, pi1], false);
        for (k, quad) in quads.iter().enumerate() {
            let (mut sr, mut si) = (vec![0.5f32; 37], vec![-0.5f32; 37]);
            rotate_accumulate4(srcs, *quad, &mut sr, &mut si, false);
            assert_eq!((&pr[k], &pi[k]), (&sr, &si));
            let want: f32 = (0..4).map(|c| quad[c].0 * chirps[c][9] as f32).sum::<f32>() + 0.5;
            assert!((sr[9] - want).abs() < 1e-2 * want.abs().max(1.0));
        }
        // dst += c·x, and dst += x.
        let (xr, xi): (Vec<f32>, Vec<f32>) = (0..19).map(|i| (i as f32, 1.0 - i as f32)).unzip();
        let (mut dr, mut di) = (vec![1.0f32; 19], vec![2.0f32; 19]);
        complex_axpy(&mut dr, &mut di, (0.5, -2.0), &xr, &xi);
        for i in 0..19 {
            let z = Complex32::new(0.5, -2.0) * Complex32::new(xr[i], xi[i]);
            assert!((dr[i] - 1.0 - z.re).abs() < 1e-4 && (di[i] - 2.0 - z.im).abs() < 1e-4);
        }
        add_into(&mut dr, &xr);
        assert!((dr[7] - 1.0 - (0.5 * 7.0 + 2.0 * (1.0 - 7.0)) - 7.0).abs() < 1e-4);
        // acc[j] += a·x*[w + j] − b·x*[j].
        let (x_re, x_im): (Vec<f64>, Vec<f64>) = (0..15)
            .map(|i| ((i as f64 * 0.4).cos(), (i as f64 * 0.9).sin()))
            .unzip();
        let (mut ar, mut ai) = (vec![0.25f64; 9], vec![-0.75f64; 9]);
        let (a, b) = ((0.3, -1.1), (-0.6, 0.2));
        conj_rank2_update(&mut ar, &mut ai, a, b, &x_re, &x_im, 6);
        for j in 0..9 {
            let c = |re: f64, im: f64| rustfft::num_complex::Complex64::new(re, im);
            let want = c(0.25, -0.75) + c(a.0, a.1) * c(x_re[6 + j], x_im[6 + j]).conj()
                - c(b.0, b.1) * c(x_re[j], x_im[j]).conj();
            assert!((ar[j] - want.re).abs() < 1e-12 && (ai[j] - want.im).abs() < 1e-12);
        }
        let (mut re2, mut im2) = (vec![f32::NAN; 37], vec![f32::NAN; 37]);
        rotate_accumulate(&src, (0.6, -0.8), &mut re2, &mut im2, true);
        assert_eq!(
            (re2[5], im2[5]),
            (re[5], im[5]),
            "overwrite ignores the old value"
        );
        let (mut re4, mut im4) = (vec![f32::NAN; 37], vec![f32::NAN; 37]);
        rotate_accumulate4([&src; 4], [(0.25, 0.5); 4], &mut re4, &mut im4, true);
        assert!(
            (re4[7] - src[7] as f32).abs() < 1e-3 && (im4[7] - 2.0 * src[7] as f32).abs() < 1e-2
        );
        let rev: Vec<i16> = src.iter().rev().copied().collect();
        let rot = [(0.1, 0.2), (-0.3, 0.4), (0.5, -0.6), (0.7, 0.8)];
        rotate_accumulate4([&src, &rev, &src, &rev], rot, &mut re, &mut im, false);
        for i in 0..37 {
            let (x, y) = (src[i] as f32, rev[i] as f32);
            let want_re = 0.6 * x + (0.1 + 0.5) * x + (-0.3 + 0.7) * y;
            let want_im = -0.8 * x + (0.2 - 0.6) * x + (0.4 + 0.8) * y;
            assert!(
                (re[i] - want_re).abs() < 1e-2 && (im[i] - want_im).abs() < 1e-2,
                "{i}"
            );
        }
        let g: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let x: Vec<f32> = (0..40).map(|i| 1.0 - i as f32 / 8.0).collect();
        let y: Vec<f32> = (0..40).map(|i| (i as f32 * 0.3).sin()).collect();
        let mut out = vec![(0.0, 0.0); 4];
        strided_dots((&g, &x[..16]), (&x, &y), 7, &mut out);
        for (k, &(r, i)) in out.iter().enumerate() {
            let (mut wr, mut wi) = (0.0f64, 0.0f64);
            for t in 0..16 {
                let (gr, gi) = (g[t] as f64, x[t] as f64);
                let (xr, xi) = (x[7 * k + t] as f64, y[7 * k + t] as f64);
                wr += gr * xr - gi * xi;
                wi += gr * xi + gi * xr;
            }
            assert!(
                (r as f64 - wr).abs() < 1e-3 && (i as f64 - wi).abs() < 1e-3,
                "output {k}: {r} {i} vs {wr} {wi}"
            );
        }
    }

    #[test]
    fn split_band_matches_the_formula_in_both_builds() {
        let h = 64;
        let z: Vec<Complex32> = (0..h)
            .map(|i| Complex32::new((i * 37 % 23) as f32 - 11.0, (i * 13 % 17) as f32 - 8.0))
            .collect();
        let (k0, len, stride) = (3, 22, 5);
        let t: Vec<Complex32> = (0..len)
            .map(|i| Complex32::from_polar(0.5, 0.3 * i as f32))
            .collect();
        let want: Vec<Complex32> = (0..len)
            .map(|i| {
                let (a, b) = (z[k0 + i], z[h - k0 - i].conj());
                ((a + b) * 0.5 + t[i] * (a - b)) * 0.75
            })
            .collect();
        let mut wide = vec![Complex32::new(9.0, 9.0); len * stride];
        split_band(&z, k0, &t, 0.75, &mut wide, stride);
        let mut scalar = vec![Complex32::new(9.0, 9.0); len * stride];
        split_band_scalar(&z, k0, &t, 0.75, &mut scalar, stride, 0);
        for (i, w) in want.iter().enumerate() {
            for got in [wide[i * stride], scalar[i * stride]] {
                assert!((got - w).norm() < 1e-4, "bin {}: {got} vs {w}", k0 + i);
            }
            assert_eq!(
                wide[i * stride + 1],
                Complex32::new(9.0, 9.0),
                "wrote off stride"
            );
        }
    }
}
