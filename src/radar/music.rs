//! 1D MUSIC for uniformly sampled sequences: tones in time or plane waves on a uniform array.
//!
//! Both uses share one model, x[n] = Σ_i s_i e^{jω_i n} + noise, so one implementation serves
//! range (ω in radians per decimated sample) and angle (ω = 2π d sin θ per element).

use nalgebra::{DMatrix, SymmetricEigen};
use rustfft::num_complex::Complex64;

/// Sample covariance of every length-`l` window of every sequence (spatial smoothing), with
/// forward–backward averaging. Sequences shorter than `l` contribute nothing.
pub fn smoothed_covariance(sequences: &[&[Complex64]], l: usize) -> DMatrix<Complex64> {
    let mut r = DMatrix::<Complex64>::zeros(l, l);
    let mut count = 0usize;
    for seq in sequences {
        if seq.len() < l {
            continue;
        }
        for start in 0..=seq.len() - l {
            let v = &seq[start..start + l];
            for i in 0..l {
                let vi = v[i];
                for j in i..l {
                    r[(i, j)] += vi * v[j].conj();
                }
            }
            count += 1;
        }
    }
    for i in 0..l {
        for j in 0..i {
            r[(i, j)] = r[(j, i)].conj();
        }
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

/// The noise subspace of a Hermitian covariance, stored as rows (conjugated eigenvectors).
#[derive(Debug, Clone)]
pub struct NoiseSubspace {
    rows: Vec<Vec<Complex64>>,
    /// Eigenvalues in descending order.
    pub eigenvalues: Vec<f64>,
}

impl NoiseSubspace {
    /// Eigen-decomposes `r` and keeps the eigenvectors beyond the `signal_dim` largest.
    pub fn new(r: DMatrix<Complex64>, signal_dim: usize) -> Option<NoiseSubspace> {
        Self::with_order(r, |_| signal_dim).map(|(ns, _)| ns)
    }

    /// As [`new`](Self::new) with the signal dimension chosen by MDL (at least 1, at most
    /// `max_dim`) from the same eigen-decomposition. Returns the subspace and the order.
    pub fn with_mdl_order(
        r: DMatrix<Complex64>,
        snapshots: usize,
        max_dim: usize,
    ) -> Option<(NoiseSubspace, usize)> {
        Self::with_order(r, |ev| mdl_order(ev, snapshots, max_dim).max(1))
    }

    /// Decomposes once; `signal_dim` picks the dimension from the descending eigenvalues.
    fn with_order(
        r: DMatrix<Complex64>,
        signal_dim: impl FnOnce(&[f64]) -> usize,
    ) -> Option<(NoiseSubspace, usize)> {
        let l = r.nrows();
        if r.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
            return None;
        }
        let eig = SymmetricEigen::new(r);
        let mut order: Vec<usize> = (0..l).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let eigenvalues: Vec<f64> = order.iter().map(|&c| eig.eigenvalues[c]).collect();
        let dim = signal_dim(&eigenvalues);
        if dim >= l {
            return None;
        }
        let rows = order[dim..]
            .iter()
            .map(|&c| {
                eig.eigenvectors
                    .column(c)
                    .iter()
                    .map(|z| z.conj())
                    .collect()
            })
            .collect();
        Some((NoiseSubspace { rows, eigenvalues }, dim))
    }

    pub fn len(&self) -> usize {
        self.rows.first().map_or(0, |r| r.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// ‖E_nᴴ a(ω)‖² / ‖a‖² with a_n = e^{jωn}; its reciprocal is the pseudo-spectrum.
    pub fn null_power(&self, omega: f64) -> f64 {
        let l = self.len();
        let rot = Complex64::from_polar(1.0, omega);
        let mut a = Vec::with_capacity(l);
        let mut z = Complex64::new(1.0, 0.0);
        for n in 0..l {
            // Re-anchor the recurrence every 16 steps so rounding never accumulates.
            if n % 16 == 0 {
                z = Complex64::from_polar(1.0, omega * n as f64);
            }
            a.push(z);
            z *= rot;
        }
        let total: f64 = self
            .rows
            .iter()
            .map(|row| {
                row.iter()
                    .zip(&a)
                    .map(|(e, x)| e * x)
                    .sum::<Complex64>()
                    .norm_sqr()
            })
            .sum();
        total / l as f64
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
    let k = omegas.len();
    let n = x.len();
    if k == 0 || n < k {
        return None;
    }
    let v = DMatrix::from_fn(n, k, |r, c| {
        let (s, co) = (omegas[c] * r as f64).sin_cos();
        Complex64::new(co, s)
    });
    let vh = v.adjoint();
    let gram = &vh * &v;
    let rhs = &vh * nalgebra::DVector::from_column_slice(x);
    let sol = gram.lu().solve(&rhs)?;
    Some(sol.iter().copied().collect())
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

    #[test]
    fn mdl_counts_sources() {
        let x = tones(200, &[0.2, 1.1, -2.0], 0.05, 3);
        let r = smoothed_covariance(&[&x], 20);
        let ns = NoiseSubspace::new(r, 1).unwrap();
        assert_eq!(mdl_order(&ns.eigenvalues, 181, 6), 3);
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
