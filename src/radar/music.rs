//! 1D MUSIC for uniformly sampled sequences: tones in time or plane waves on a uniform array.
//!
//! Both uses share one model, x[n] = Σ_i s_i e^{jω_i n} + noise, so one implementation serves
//! range (ω in radians per decimated sample) and angle (ω = 2π d sin θ per element).

use super::eigen::{self, Tridiagonal};
use super::kernels;
use nalgebra::{DMatrix, SymmetricEigen};
use rustfft::num_complex::Complex64;

/// Sample covariance of every length-`l` window of every sequence (spatial smoothing), with
/// forward–backward averaging. Sequences shorter than `l` contribute nothing.
///
/// The windows overlap, so R(i+1, j+1) = R(i, j) + x[i+W]x*[j+W] − x[i]x*[j] (W windows):
/// only the first row is summed in full, O(l·W + l²) per sequence instead of O(l²·W).
pub fn smoothed_covariance(sequences: &[&[Complex64]], l: usize) -> DMatrix<Complex64> {
    let mut r = DMatrix::<Complex64>::zeros(l, l);
    if l == 0 {
        return r;
    }
    let mut count = 0usize;
    let used: Vec<(Vec<f64>, Vec<f64>)> = sequences
        .iter()
        .filter(|s| s.len() >= l)
        .map(|s| {
            (
                s.iter().map(|z| z.re).collect(),
                s.iter().map(|z| z.im).collect(),
            )
        })
        .collect();
    // Row-major upper triangle, split: row[i][j] = R(i, j) for j ≥ i.
    let (mut row_re, mut row_im) = (vec![0.0; l * l], vec![0.0; l * l]);
    for (re, im) in &used {
        let w = re.len() - l + 1;
        for j in 0..l {
            // Σ_s x[s]·x*[s+j]
            let (sr, si) = kernels::correlate(&re[..w], &im[..w], &re[j..j + w], &im[j..j + w]);
            row_re[j] += sr;
            row_im[j] += si;
        }
        count += w;
    }
    for i in 0..l - 1 {
        // Row i + 1 from row i: R(i+1, j+1) = R(i, j) + Σ x[i+W]x*[j+W] − x[i]x*[j], j ≥ i.
        let (done_re, next_re) = row_re.split_at_mut((i + 1) * l);
        let (done_im, next_im) = row_im.split_at_mut((i + 1) * l);
        let (acc_re, acc_im) = (&mut next_re[i + 1..l], &mut next_im[i + 1..l]);
        acc_re.copy_from_slice(&done_re[i * l + i..i * l + l - 1]);
        acc_im.copy_from_slice(&done_im[i * l + i..i * l + l - 1]);
        for (re, im) in &used {
            let w = re.len() - l + 1;
            let a = (re[i + w], im[i + w]);
            let b = (re[i], im[i]);
            kernels::conj_rank2_update(acc_re, acc_im, a, b, &re[i..], &im[i..], w);
        }
    }
    for i in 0..l {
        for j in i..l {
            r[(i, j)] = Complex64::new(row_re[i * l + j], row_im[i * l + j]);
            r[(j, i)] = r[(i, j)].conj();
        }
        r[(i, i)].im = 0.0;
    }
    if count > 0 {
        r /= Complex64::new(count as f64, 0.0);
    }
    forward_backward(&mut r);
    r
}

/// R ← (R + J R* J) / 2: decorrelates coherent sources and halves the estimator's variance.
pub fn forward_backward(r: &mut DMatrix<Complex64>) {
    let l = r.nrows();
    let orig = r.clone();
    for i in 0..l {
        for j in 0..l {
            r[(i, j)] = (orig[(i, j)] + orig[(l - 1 - i, l - 1 - j)].conj()) * 0.5;
        }
    }
}

/// The noise subspace of a Hermitian covariance, held as the coefficients of its projector's
/// trigonometric polynomial: aᴴ(ω) P a(ω) = c₀ + 2 Re Σ_{d≥1} c_d e^{jωd} with c_d the sum of
/// P's d-th superdiagonal, so the pseudo-spectrum costs O(l) per frequency instead of O(l²).
#[derive(Debug, Clone)]
pub struct NoiseSubspace {
    coeffs: Vec<Complex64>,
    /// ‖Q a(ω)‖²'s coefficients where interferers were projected out by Q
    /// ([`with_interferers`](Self::with_interferers)); ‖a‖² = l otherwise.
    norm: Option<Vec<Complex64>>,
    /// Eigenvalues in descending order: every one when the dimension is chosen from them
    /// ([`with_mdl_order`](Self::with_mdl_order)); from [`new`](Self::new) of a forward–backward
    /// averaged matrix, possibly only the `signal_dim` largest.
    pub eigenvalues: Vec<f64>,
}

impl NoiseSubspace {
    /// Eigen-decomposes `r` and keeps the eigenvectors beyond the `signal_dim` largest. A
    /// forward–backward averaged `r` gets its signal vectors by Lanczos where they converge
    /// (see [`eigen::largest`]), and the full decomposition otherwise.
    pub fn new(r: DMatrix<Complex64>, signal_dim: usize) -> Option<NoiseSubspace> {
        Self::with_order(r, Some(signal_dim), |_| signal_dim).map(|(ns, _)| ns)
    }

    /// As [`new`](Self::new) with the signal dimension chosen by MDL (at least 1, at most
    /// `max_dim`) from the same eigen-decomposition. Returns the subspace and the order.
    pub fn with_mdl_order(
        r: DMatrix<Complex64>,
        snapshots: usize,
        max_dim: usize,
    ) -> Option<(NoiseSubspace, usize)> {
        Self::with_order(r, None, |ev| mdl_order(ev, snapshots, max_dim).max(1))
    }

    /// As [`new`](Self::new) with tones at `interferers` (ω, radians per sample) taken out of
    /// both the covariance and the steering vectors: with Q the projector onto their
    /// complement, the subspace of Q R Q and the pseudo-spectrum 1/(‖E_nᴴ Q a‖² / ‖Q a‖²).
    /// A tone there pulls no peak, and one predicted there but absent costs no bias, only the
    /// dimensions it takes. Interferers closer together than the subarray resolves count once.
    pub fn with_interferers(
        r: DMatrix<Complex64>,
        signal_dim: usize,
        interferers: &[f64],
    ) -> Option<NoiseSubspace> {
        let l = r.nrows();
        let basis = orthonormal_steering(l, interferers);
        if basis.is_empty() {
            return Self::new(r, signal_dim);
        }
        if basis.len() + signal_dim >= l {
            return None;
        }
        let mut q = DMatrix::<Complex64>::identity(l, l);
        for u in &basis {
            for i in 0..l {
                for j in 0..l {
                    q[(i, j)] -= u[i] * u[j].conj();
                }
            }
        }
        let projected = &q * r * &q;
        let mut ns = Self::new(projected, signal_dim)?;
        // The signal vectors lie in Q's range: E_n Q = Q − U_s U_sᴴ, whose diagonal sums
        // are Q's less what `new` took off the identity's.
        let diagonal_sums: Vec<Complex64> = (0..l)
            .map(|d| (0..l - d).map(|i| q[(i, i + d)]).sum())
            .collect();
        for (d, c) in ns.coeffs.iter_mut().enumerate() {
            *c += diagonal_sums[d];
            if d == 0 {
                *c -= Complex64::new(l as f64, 0.0);
            }
        }
        ns.norm = Some(diagonal_sums);
        Some(ns)
    }

    /// Decomposes once; `signal_dim` picks the dimension from the descending eigenvalues.
    /// A forward–backward averaged (centro-Hermitian) matrix is decomposed as the real
    /// symmetric matrix Qᴴ R Q (Q the sparse unitary of Lee's unitary MUSIC): a real
    /// eigenproblem of the same size, about a quarter of the complex one's work.
    fn with_order(
        r: DMatrix<Complex64>,
        fixed: Option<usize>,
        signal_dim: impl FnOnce(&[f64]) -> usize,
    ) -> Option<(NoiseSubspace, usize)> {
        let l = r.nrows();
        if l == 0 || r.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
            return None;
        }
        let (eigenvalues, vectors, dim) = if is_centro_hermitian(&r) {
            real_eigen(&r, fixed, signal_dim)?
        } else {
            let eig = SymmetricEigen::new(r);
            let (values, vectors) = descending(eig.eigenvalues.as_slice(), |c| {
                eig.eigenvectors.column(c).iter().copied().collect()
            });
            let dim = signal_dim(&values);
            (values, vectors, dim)
        };
        if dim >= l {
            return None;
        }
        // P_noise = I − U_s U_sᴴ (the eigenvectors are orthonormal): only the signal
        // vectors' autocorrelations are needed.
        let mut coeffs = vec![Complex64::default(); l];
        coeffs[0] = Complex64::new((l - dim) as f64, 0.0);
        for u in vectors.iter().take(dim) {
            for (d, c) in coeffs.iter_mut().enumerate().skip(1) {
                let mut acc = Complex64::default();
                for i in 0..l - d {
                    acc += u[i] * u[i + d].conj();
                }
                *c -= acc;
            }
        }
        Some((
            NoiseSubspace {
                coeffs,
                norm: None,
                eigenvalues,
            },
            dim,
        ))
    }

    pub fn len(&self) -> usize {
        self.coeffs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// ‖E_nᴴ a(ω)‖² / ‖a‖² with a_n = e^{jωn} (a projected as in
    /// [`with_interferers`](Self::with_interferers)); its reciprocal is the pseudo-spectrum.
    pub fn null_power(&self, omega: f64) -> f64 {
        let l = self.coeffs.len();
        let z = Complex64::from_polar(1.0, omega);
        let norm = match &self.norm {
            // Where Q a vanishes (at an interferer) there is nothing left to peak.
            Some(n) => match trig_poly(n, z) {
                v if v > 1e-9 * l as f64 => v,
                _ => return 1.0,
            },
            None => l as f64,
        };
        (trig_poly(&self.coeffs, z) / norm).max(0.0)
    }

    /// Pseudo-spectrum in dB: −10 log10 of the normalised null power.
    pub fn spectrum_db(&self, omega: f64) -> f64 {
        -10.0 * self.null_power(omega).max(1e-300).log10()
    }

    /// Grid search of the pseudo-spectrum over [lo, hi] with step `step`, then (if `refine`)
    /// golden-section minimisation of the null power within one step of the best grid point.
    /// Returns (ω, pseudo-spectrum in dB).
    pub fn peak(&self, lo: f64, hi: f64, step: f64, refine: bool) -> Option<(f64, f64)> {
        self.peak_mapped(lo, hi, step, refine, |x| x)
    }

    /// As [`peak`](Self::peak) over a parameter x with ω = `omega_of(x)` (e.g. x an angle,
    /// ω = 2π d sin x), so that the grid is uniform in the quantity a person asks for.
    /// Returns (x, pseudo-spectrum in dB).
    pub fn peak_mapped(
        &self,
        lo: f64,
        hi: f64,
        step: f64,
        refine: bool,
        omega_of: impl Fn(f64) -> f64,
    ) -> Option<(f64, f64)> {
        if !(lo.is_finite() && hi.is_finite() && step > 0.0 && hi >= lo) {
            return None;
        }
        let n = ((hi - lo) / step).floor() as usize + 1;
        if n > 10_000_000 {
            return None;
        }
        let f = |x: f64| self.null_power(omega_of(x));
        let (mut best, mut best_v) = (lo, f64::INFINITY);
        for i in 0..n {
            let x = lo + i as f64 * step;
            let v = f(x);
            if v < best_v {
                best = x;
                best_v = v;
            }
        }
        if refine {
            let a = (best - step).max(lo);
            let b = (best + step).min(hi);
            let (x, v) = golden_min(f, a, b, step * 1e-7);
            if v <= best_v {
                best = x;
                best_v = v;
            }
        }
        Some((best, -10.0 * best_v.max(1e-300).log10()))
    }
}

/// c₀ + 2 Re Σ_{d≥1} c_d z^d, z on the unit circle: aᴴ M a from M's diagonal sums.
fn trig_poly(c: &[Complex64], z: Complex64) -> f64 {
    let mut acc = Complex64::default();
    for c in c[1..].iter().rev() {
        acc = acc * z + c;
    }
    acc *= z;
    c[0].re + 2.0 * acc.re
}

/// An orthonormal basis (Gram–Schmidt) of the length-`l` steering vectors e^{jωn} of
/// `omegas`, leaving out each one its predecessors already span to 1e-3.
fn orthonormal_steering(l: usize, omegas: &[f64]) -> Vec<Vec<Complex64>> {
    let mut basis: Vec<Vec<Complex64>> = Vec::new();
    for &w in omegas {
        if !w.is_finite() {
            continue;
        }
        let mut v: Vec<Complex64> = (0..l)
            .map(|n| Complex64::from_polar(1.0, w * n as f64))
            .collect();
        for u in &basis {
            let p: Complex64 = u.iter().zip(&v).map(|(a, b)| a.conj() * b).sum();
            v.iter_mut().zip(u).for_each(|(x, a)| *x -= p * a);
        }
        let norm = v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
        if norm > 1e-3 * (l as f64).sqrt() {
            v.iter_mut().for_each(|x| *x /= norm);
            basis.push(v);
        }
    }
    basis
}

/// Whether J R* J = R to rounding (the forward–backward averaged form).
fn is_centro_hermitian(r: &DMatrix<Complex64>) -> bool {
    let l = r.nrows();
    let scale = r
        .iter()
        .map(|z| z.norm_sqr())
        .fold(0.0, f64::max)
        .max(1e-300);
    (0..l).all(|i| {
        (0..l).all(|j| (r[(i, j)] - r[(l - 1 - i, l - 1 - j)].conj()).norm_sqr() <= 1e-24 * scale)
    })
}

/// Columns of the sparse unitary Q (Lee's unitary MUSIC): each column's (row, value) pairs.
fn unitary_columns(l: usize) -> Vec<[(usize, Complex64); 2]> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let k = l / 2;
    let mut cols = Vec::with_capacity(l);
    for i in 0..k {
        cols.push([
            (i, Complex64::new(h, 0.0)),
            (l - 1 - i, Complex64::new(h, 0.0)),
        ]);
    }
    if l % 2 == 1 {
        cols.push([(k, Complex64::new(1.0, 0.0)), (k, Complex64::default())]);
    }
    for i in 0..k {
        cols.push([
            (i, Complex64::new(0.0, h)),
            (l - 1 - i, Complex64::new(0.0, -h)),
        ]);
    }
    cols
}

/// Eigenvalues (descending) of a centro-Hermitian R through the real symmetric Re(Qᴴ R Q),
/// the signal dimension `signal_dim` picks from them, and the eigenvectors of the signal
/// subspace only (all that the noise projector needs), mapped back, u = Q v; with a `fixed`
/// dimension, by Lanczos where it converges (then only the signal eigenvalues). None if a
/// value is non-finite or the dimension is not below R's size.
type Decomposition = (Vec<f64>, Vec<Vec<Complex64>>, usize);

fn real_eigen(
    r: &DMatrix<Complex64>,
    fixed: Option<usize>,
    signal_dim: impl FnOnce(&[f64]) -> usize,
) -> Option<Decomposition> {
    let l = r.nrows();
    let q = unitary_columns(l);
    // RQ, two nonzeros per column of Q.
    let mut rq = DMatrix::<Complex64>::zeros(l, l);
    for (c, col) in q.iter().enumerate() {
        for &(row, v) in col {
            for i in 0..l {
                rq[(i, c)] += r[(i, row)] * v;
            }
        }
    }
    let t = DMatrix::<f64>::from_fn(l, l, |a, b| {
        q[a].iter()
            .map(|&(row, v)| (v.conj() * rq[(row, b)]).re)
            .sum()
    });
    let t = (&t + t.transpose()) * 0.5;
    let to_complex = |v: &[f64]| {
        let mut u = vec![Complex64::default(); l];
        for (col, &vc) in q.iter().zip(v) {
            for &(row, qv) in col {
                u[row] += qv * vc;
            }
        }
        u
    };
    if let Some(dim) = fixed
        && let Some((values, vectors)) = eigen::largest(&t, dim)
    {
        return Some((values, vectors.iter().map(|v| to_complex(v)).collect(), dim));
    }
    let tri = Tridiagonal::new(t.clone());
    let (values, vectors) = match tri.eigenvalues() {
        Some(values) => {
            let dim = signal_dim(&values);
            if dim >= l {
                return None;
            }
            let vectors = tri.eigenvectors(&values[..dim]);
            return Some((values, vectors.iter().map(|v| to_complex(v)).collect(), dim));
        }
        // Not seen: the QR iteration converges for every symmetric matrix in theory; the
        // full decomposition stays as the fallback should rounding ever defeat it.
        None => {
            let eig = SymmetricEigen::new(t);
            descending(eig.eigenvalues.as_slice(), |c| {
                to_complex(eig.eigenvectors.column(c).as_slice())
            })
        }
    };
    let dim = signal_dim(&values);
    Some((values, vectors, dim))
}

/// Eigenvalues in descending order with their eigenvectors, `vector(c)` giving column c's.
fn descending(
    values: &[f64],
    vector: impl Fn(usize) -> Vec<Complex64>,
) -> (Vec<f64>, Vec<Vec<Complex64>>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    (
        order.iter().map(|&c| values[c]).collect(),
        order.iter().map(|&c| vector(c)).collect(),
    )
}

/// Golden-section search for the minimum of a unimodal function on [a, b].
pub fn golden_min(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> (f64, f64) {
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let mut c = b - (b - a) * INV_PHI;
    let mut d = a + (b - a) * INV_PHI;
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..200 {
        if (b - a).abs() <= tol {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - (b - a) * INV_PHI;
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + (b - a) * INV_PHI;
            fd = f(d);
        }
    }
    if fc < fd { (c, fc) } else { (d, fd) }
}

/// Model order by the minimum description length (Wax–Kailath) on descending eigenvalues,
/// capped at `max_dim`.
pub fn mdl_order(eigenvalues: &[f64], snapshots: usize, max_dim: usize) -> usize {
    let l = eigenvalues.len();
    let n = snapshots.max(1) as f64;
    let mut best = (f64::INFINITY, 0);
    for k in 0..l.min(max_dim + 1) {
        let tail = &eigenvalues[k..];
        let m = tail.len() as f64;
        let floor = 1e-300;
        let arith = tail.iter().map(|v| v.max(floor)).sum::<f64>() / m;
        let geo = (tail.iter().map(|v| v.max(floor).ln()).sum::<f64>() / m).exp();
        let ll = -n * m * (geo / arith).ln();
        let penalty = 0.5 * (k as f64) * (2.0 * l as f64 - k as f64) * n.ln();
        let score = ll + penalty;
        if score < best.0 {
            best = (score, k);
        }
    }
    best.1
}

/// Least-squares complex amplitudes of known tones e^{jω_i n} in `x`.
pub fn tone_amplitudes(x: &[Complex64], omegas: &[f64]) -> Option<Vec<Complex64>> {
    ToneFit::new(omegas, x.len())?.fit(x)
}

/// Least-squares amplitudes of fixed tones over sequences of one length: the pseudo-inverse
/// (VᴴV)⁻¹Vᴴ is formed once and applied to every sequence.
#[derive(Debug, Clone)]
pub struct ToneFit {
    /// The k rows of the pseudo-inverse, each n long.
    rows: Vec<Vec<Complex64>>,
}

impl ToneFit {
    pub fn new(omegas: &[f64], n: usize) -> Option<ToneFit> {
        let k = omegas.len();
        if k == 0 || n < k {
            return None;
        }
        // Columns e^{jωr} by recurrence (rounding grows as r·ε, 1e-13 at the lengths MUSIC
        // hands here), re-anchored every 64 samples.
        let v: Vec<Vec<Complex64>> = omegas
            .iter()
            .map(|&w| {
                let step = Complex64::from_polar(1.0, w);
                let mut z = Complex64::new(1.0, 0.0);
                (0..n)
                    .map(|r| {
                        if r % 64 == 0 {
                            z = Complex64::from_polar(1.0, w * r as f64);
                        }
                        let out = z;
                        z *= step;
                        out
                    })
                    .collect()
            })
            .collect();
        let gram = DMatrix::from_fn(k, k, |i, j| {
            v[i].iter()
                .zip(&v[j])
                .map(|(a, b)| a.conj() * b)
                .sum::<Complex64>()
        });
        let inv = gram.try_inverse()?;
        if inv.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
            return None;
        }
        // (VᴴV)⁻¹Vᴴ: row i is Σ_j inv[i, j]·conj(v_j).
        let rows = (0..k)
            .map(|i| {
                (0..n)
                    .map(|r| (0..k).map(|j| inv[(i, j)] * v[j][r].conj()).sum())
                    .collect()
            })
            .collect();
        Some(ToneFit { rows })
    }

    /// Tone `i`'s row of the pseudo-inverse: its amplitude is Σ_n row[n]·x[n].
    pub fn row(&self, i: usize) -> &[Complex64] {
        &self.rows[i]
    }

    pub fn fit(&self, x: &[Complex64]) -> Option<Vec<Complex64>> {
        if self.rows.first().is_none_or(|r| r.len() != x.len()) {
            return None;
        }
        Some(
            self.rows
                .iter()
                .map(|r| r.iter().zip(x).map(|(p, v)| p * v).sum())
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    fn tones(n: usize, omegas: &[f64], noise: f64, seed: u64) -> Vec<Complex64> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let s: Complex64 = omegas
                    .iter()
                    .enumerate()
                    .map(|(k, w)| Complex64::from_polar(1.0 + k as f64, w * i as f64 + k as f64))
                    .sum();
                let e = Complex64::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
                s + e * noise
            })
            .collect()
    }

    #[test]
    fn resolves_two_close_tones_off_grid() {
        let truth = [0.3137, 0.3731];
        let x = tones(100, &truth, 1e-3, 1);
        let r = smoothed_covariance(&[&x], 40);
        let ns = NoiseSubspace::new(r, 2).unwrap();
        for w in truth {
            let (est, db) = ns.peak(w - 0.02, w + 0.02, 0.005, true).unwrap();
            assert!((est - w).abs() < 1e-4, "{est} vs {w}");
            assert!(db > 30.0);
        }
    }

    #[test]
    fn an_interferer_projected_out_pulls_no_peak_and_leaves_the_tone_exact() {
        // The tone 0.3 rad, a stronger one at 0.5 (1.3 resolution cells of a 40-long subarray).
        let (tone, interferer) = (0.3137, 0.5);
        let x = tones(100, &[tone, interferer], 1e-3, 2);
        let r = smoothed_covariance(&[&x], 40);
        // Modelled as one tone, the stronger takes the signal subspace: no peak at the tone.
        let alone = NoiseSubspace::new(r.clone(), 1).unwrap();
        let (est, _) = alone.peak(0.25, 0.35, 0.005, true).unwrap();
        assert!((est - tone).abs() > 1e-3, "{est}");
        // Projected out (its frequency known to 1e-4 rad, as a prediction would be), the
        // interferer leaves the tone exact, and a search over both finds the tone, not it.
        for twice in [false, true] {
            let known = if twice {
                vec![interferer + 1e-4, interferer]
            } else {
                vec![interferer + 1e-4]
            };
            let ns = NoiseSubspace::with_interferers(r.clone(), 1, &known).unwrap();
            let (est, db) = ns.peak(0.25, 0.55, 0.005, true).unwrap();
            assert!((est - tone).abs() < 1e-4, "{est} vs {tone} ({known:?})");
            assert!(db > 30.0, "{db}");
        }
    }

    #[test]
    fn an_interferer_projected_out_but_absent_costs_no_bias() {
        let tone = 0.3137;
        let x = tones(100, &[tone], 1e-3, 3);
        let r = smoothed_covariance(&[&x], 40);
        let ns = NoiseSubspace::with_interferers(r, 1, &[0.45, -1.0]).unwrap();
        let (est, _) = ns.peak(0.25, 0.4, 0.005, true).unwrap();
        assert!((est - tone).abs() < 1e-4, "{est} vs {tone}");
        // More interferers than the subarray has room for beside the signal: refused.
        let many: Vec<f64> = (0..39).map(|k| -3.0 + 0.15 * k as f64).collect();
        let r = smoothed_covariance(&[&x], 40);
        assert!(NoiseSubspace::with_interferers(r, 1, &many).is_none());
    }

    /// The recurrence against the definition: every window's outer product, averaged, then
    /// forward–backward; sequences of two lengths and one too short to count.
    #[test]
    fn smoothed_covariance_is_the_windows_average() {
        let seqs = [
            tones(37, &[0.4], 0.5, 12),
            tones(50, &[0.4, -1.0], 0.5, 13),
            tones(5, &[0.1], 0.5, 14),
        ];
        let l = 9;
        let refs: Vec<&[Complex64]> = seqs.iter().map(|s| s.as_slice()).collect();
        let got = smoothed_covariance(&refs, l);
        let mut want = DMatrix::<Complex64>::zeros(l, l);
        let mut count = 0.0;
        for s in seqs.iter().filter(|s| s.len() >= l) {
            for start in 0..=s.len() - l {
                let x = &s[start..start + l];
                for i in 0..l {
                    for j in 0..l {
                        want[(i, j)] += x[i] * x[j].conj();
                    }
                }
                count += 1.0;
            }
        }
        want /= Complex64::new(count, 0.0);
        forward_backward(&mut want);
        let scale = want.iter().map(|z| z.norm()).fold(0.0, f64::max);
        for (g, w) in got.iter().zip(want.iter()) {
            assert!((g - w).norm() < 1e-12 * scale, "{g} vs {w}");
        }
    }

    #[test]
    fn coherent_tones_need_forward_backward_only() {
        // Two equal-power tones with a fixed phase relation in one snapshot sequence.
        let truth = [-0.5, 0.9];
        let x = tones(64, &truth, 0.0, 2);
        let ns = NoiseSubspace::new(smoothed_covariance(&[&x], 24), 2).unwrap();
        for w in truth {
            let (est, _) = ns.peak(w - 0.1, w + 0.1, 0.01, true).unwrap();
            assert!((est - w).abs() < 1e-8, "{est} vs {w}");
        }
    }

    /// The Lanczos signal vectors give the dense decomposition's noise projector: the same
    /// peaks to 1e-8 rad, noiseless and at 30, 10 and 0 dB per sample (a noiseless minimum is
    /// flat to rounding over ~1e-9 rad, so the golden-section search ends anywhere in that).
    #[test]
    fn lanczos_and_dense_signal_subspaces_give_the_same_peaks() {
        let truth = [0.3, 0.9];
        for (noise, seed) in [(0.0, 7), (0.03, 8), (0.3, 9), (1.0, 10)] {
            let x = tones(120, &truth, noise, seed);
            let r = smoothed_covariance(&[&x], 30);
            let fast = NoiseSubspace::new(r.clone(), 2).unwrap();
            let (dense, _) = NoiseSubspace::with_order(r, None, |_| 2).unwrap();
            assert_eq!((fast.eigenvalues.len(), dense.eigenvalues.len()), (2, 30));
            for w in truth {
                let (a, _) = fast.peak(w - 0.05, w + 0.05, 0.005, true).unwrap();
                let (b, _) = dense.peak(w - 0.05, w + 0.05, 0.005, true).unwrap();
                assert!((a - b).abs() < 1e-8, "noise {noise}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn mdl_counts_sources() {
        let x = tones(200, &[0.2, 1.1, -2.0], 0.05, 3);
        let r = smoothed_covariance(&[&x], 20);
        let (ns, order) = NoiseSubspace::with_mdl_order(r, 181, 6).unwrap();
        assert_eq!(ns.eigenvalues.len(), 20);
        assert_eq!((mdl_order(&ns.eigenvalues, 181, 6), order), (3, 3));
    }

    #[test]
    fn amplitudes_by_least_squares() {
        let x = tones(50, &[0.4, -1.3], 0.0, 4);
        let a = tone_amplitudes(&x, &[0.4, -1.3]).unwrap();
        assert!((a[0] - Complex64::from_polar(1.0, 0.0)).norm() < 1e-10);
        assert!((a[1] - Complex64::from_polar(2.0, 1.0)).norm() < 1e-10);
    }

    #[test]
    fn golden_section_finds_parabola_minimum() {
        let (x, _) = golden_min(|x| (x - 0.123).powi(2), -1.0, 1.0, 1e-10);
        assert!((x - 0.123).abs() < 1e-8);
    }
}
