//! The real symmetric eigenproblem as MUSIC needs it: every eigenvalue, but the eigenvectors
//! of the largest one or two only. Done the way LAPACK's `dsyevx` does it — Householder
//! tridiagonalisation, the tridiagonal's eigenvalues by implicit QR without vectors, the
//! wanted vectors by inverse iteration on the tridiagonal, mapped back through the
//! reflectors — which skips the O(n³) accumulation of all n vectors that a full
//! decomposition spends most of its time on.
//!
//! Where only the largest few pairs are wanted and they stand well above the rest (a MUSIC
//! signal subspace over its noise floor), [`largest`] gets them by Lanczos in a handful of
//! matrix–vector products, O(n²) each, instead of the tridiagonalisation's O(n³).

use nalgebra::DMatrix;

/// T = Hᵀ A H for a symmetric A, with H the product of the Householder reflectors kept.
#[derive(Debug, Clone)]
pub struct Tridiagonal {
    diagonal: Vec<f64>,
    /// off_diagonal[i] = T[i + 1, i].
    off_diagonal: Vec<f64>,
    /// Reflector k acts on indices k + 1..n as I − β v vᵀ; (β, v), β = 0 for the identity.
    reflectors: Vec<(f64, Vec<f64>)>,
}

impl Tridiagonal {
    /// A matrix that is tridiagonal already (no reflectors): `off_diagonal[i]` = T[i + 1, i].
    fn from_parts(diagonal: Vec<f64>, off_diagonal: Vec<f64>) -> Tridiagonal {
        Tridiagonal {
            diagonal,
            off_diagonal,
            reflectors: Vec::new(),
        }
    }

    /// Reduces `a`, which must be square and symmetric (only its lower triangle is read).
    pub fn new(mut a: DMatrix<f64>) -> Tridiagonal {
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "Tridiagonal::new: square matrix");
        for j in 0..n {
            for i in 0..j {
                a[(i, j)] = a[(j, i)];
            }
        }
        let mut diagonal = Vec::with_capacity(n);
        let mut off_diagonal = Vec::with_capacity(n.saturating_sub(1));
        let mut reflectors = Vec::with_capacity(n.saturating_sub(1));
        let mut p = vec![0.0; n];
        let s = a.as_mut_slice();
        for k in 0..n.saturating_sub(1) {
            diagonal.push(s[k * n + k]);
            let m = n - k - 1;
            let x = &s[k * n + k + 1..(k + 1) * n];
            let tail: f64 = x[1..].iter().map(|v| v * v).sum();
            if tail == 0.0 {
                off_diagonal.push(x[0]);
                reflectors.push((0.0, Vec::new()));
                continue;
            }
            let norm = (x[0] * x[0] + tail).sqrt();
            let alpha = if x[0] > 0.0 { -norm } else { norm };
            let mut v = x.to_vec();
            v[0] -= alpha;
            let beta = 2.0 / (v[0] * v[0] + tail);
            off_diagonal.push(alpha);
            // A₂₂ ← H A₂₂ H as the rank-2 update A₂₂ − v wᵀ − w vᵀ, w = p − (β/2)(pᵀv) v,
            // p = β A₂₂ v; columns are contiguous (column-major), so every loop runs down one.
            let p = &mut p[..m];
            p.fill(0.0);
            for (j, &vj) in v.iter().enumerate() {
                let col = &s[(k + 1 + j) * n + k + 1..(k + 2 + j) * n];
                for (pi, &aij) in p.iter_mut().zip(col) {
                    *pi += aij * vj;
                }
            }
            let pv: f64 = p.iter().zip(&v).map(|(pi, vi)| pi * vi).sum::<f64>() * beta;
            for (pi, &vi) in p.iter_mut().zip(&v) {
                *pi = beta * *pi - 0.5 * beta * pv * vi;
            }
            for j in 0..m {
                let (vj, wj) = (v[j], p[j]);
                let col = &mut s[(k + 1 + j) * n + k + 1..(k + 2 + j) * n];
                for ((aij, &vi), &wi) in col.iter_mut().zip(&v).zip(p.iter()) {
                    *aij -= vi * wj + wi * vj;
                }
            }
            reflectors.push((beta, v));
        }
        if n > 0 {
            diagonal.push(s[n * n - 1]);
        }
        Tridiagonal {
            diagonal,
            off_diagonal,
            reflectors,
        }
    }

    /// Every eigenvalue, in descending order; None if the QR iteration fails to converge
    /// (30 sweeps per eigenvalue) or the matrix holds a non-finite value.
    pub fn eigenvalues(&self) -> Option<Vec<f64>> {
        let mut d = self.diagonal.clone();
        let mut e = self.off_diagonal.clone();
        if !d.iter().chain(&e).all(|v| v.is_finite()) {
            return None;
        }
        let n = d.len();
        let negligible = |d: &[f64], e: &[f64], i: usize| {
            e[i].abs() <= f64::EPSILON * (d[i].abs() + d[i + 1].abs())
        };
        let mut hi = n.saturating_sub(1);
        let mut sweeps = 0;
        while hi > 0 {
            if negligible(&d, &e, hi - 1) {
                e[hi - 1] = 0.0;
                hi -= 1;
                continue;
            }
            let mut lo = hi - 1;
            while lo > 0 && !negligible(&d, &e, lo - 1) {
                lo -= 1;
            }
            sweeps += 1;
            if sweeps > 30 * n {
                return None;
            }
            // Wilkinson's shift: the trailing 2×2 block's eigenvalue nearer its last entry.
            let delta = (d[hi - 1] - d[hi]) / 2.0;
            let eh = e[hi - 1];
            let sign = if delta >= 0.0 { 1.0 } else { -1.0 };
            let mu = d[hi] - eh * eh / (delta + sign * delta.hypot(eh));
            let (mut x, mut z) = (d[lo] - mu, e[lo]);
            // The implicit QR step: a rotation of rows and columns (k, k + 1) chases the
            // bulge at (k + 1, k − 1) down and off the block.
            for k in lo..hi {
                let r = x.hypot(z);
                let (c, s) = if r == 0.0 { (1.0, 0.0) } else { (x / r, z / r) };
                if k > lo {
                    e[k - 1] = r;
                }
                let (a, f, g) = (d[k], e[k], d[k + 1]);
                d[k] = c * c * a + 2.0 * c * s * f + s * s * g;
                d[k + 1] = s * s * a - 2.0 * c * s * f + c * c * g;
                e[k] = c * s * (g - a) + (c * c - s * s) * f;
                if k + 1 < hi {
                    let h = e[k + 1];
                    z = s * h;
                    e[k + 1] = c * h;
                    x = e[k];
                }
            }
        }
        d.sort_by(|a, b| b.total_cmp(a));
        Some(d)
    }

    /// Unit eigenvectors of the original matrix for `values` (eigenvalues as
    /// [`eigenvalues`](Self::eigenvalues) gave them), each orthogonalised against those
    /// before it, so a cluster of close eigenvalues still yields an orthonormal basis of
    /// its eigenspace.
    pub fn eigenvectors(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let n = self.diagonal.len();
        let scale = self
            .diagonal
            .iter()
            .chain(&self.off_diagonal)
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let tiny = f64::EPSILON * if scale > 0.0 { scale } else { 1.0 };
        // Fixed pseudo-random starts, a fresh one per vector: no eigenvector of an unreduced
        // tridiagonal is orthogonal to one except by accident, and within a cluster a start
        // shared with the previous vector would have nothing left once that is removed.
        let mut random = uniform(0x9E37_79B9_7F4A_7C15);
        let mut solver = Solver::new(n);
        let mut found: Vec<Vec<f64>> = Vec::with_capacity(values.len());
        for &mu in values {
            let mut v: Vec<f64> = (0..n).map(|_| random()).collect();
            for _ in 0..3 {
                solver.solve(&self.diagonal, &self.off_diagonal, mu, tiny, &mut v);
                let mut tries = 0;
                while !orthonormalise(&mut v, &found) && tries < 4 * n {
                    // Only when v lay in the span already found: start over.
                    v.iter_mut().for_each(|x| *x = random());
                    tries += 1;
                }
            }
            found.push(v);
        }
        for v in &mut found {
            for (k, (beta, r)) in self.reflectors.iter().enumerate().rev() {
                if *beta == 0.0 {
                    continue;
                }
                let seg = &mut v[k + 1..];
                let s = beta * r.iter().zip(seg.iter()).map(|(a, b)| a * b).sum::<f64>();
                for (x, &ri) in seg.iter_mut().zip(r) {
                    *x -= s * ri;
                }
            }
        }
        found
    }
}

/// Residual, relative to ‖A‖ (Frobenius), below which a Ritz pair is taken as converged: its
/// vector is then within that over the eigenvalue gap of the true one, far below anything a
/// MUSIC peak can resolve, and within a few ulps of what the dense path gives.
const LANCZOS_TOLERANCE: f64 = 1e-13;

/// The `k` largest eigenvalues of the symmetric `a` (descending) and their unit eigenvectors,
/// by Lanczos with full reorthogonalisation from a fixed pseudo-random start, stopped once every
/// wanted Ritz pair's residual ‖A y − θ y‖ is below [`LANCZOS_TOLERANCE`]·‖A‖. None if that
/// has not happened within n / 2 steps (n for n ≤ 16; past that the dense path is about as
/// cheap), `k` is 0 or
/// not below n, or `a` holds a non-finite value; the caller then takes the dense path.
pub fn largest(a: &DMatrix<f64>, k: usize) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let n = a.nrows();
    if k == 0 || k >= n || a.ncols() != n {
        return None;
    }
    let norm = a.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let tol = LANCZOS_TOLERANCE * norm;
    let mut random = uniform(0x2545_F491_4F6C_DD1D);
    let s = a.as_slice();
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let (mut alpha, mut beta) = (Vec::new(), Vec::new());
    let mut v: Vec<f64> = (0..n).map(|_| random()).collect();
    if !orthonormalise(&mut v, &[]) {
        return None;
    }
    let mut w = vec![0.0; n];
    // Small matrices may take all n steps (where the space closes exactly); larger ones stop
    // at n / 2, past which the dense path costs no more.
    let steps = if n <= 16 { n } else { n.div_ceil(2) };
    for _ in 0..steps {
        w.fill(0.0);
        for (col, &vj) in s.chunks_exact(n).zip(&v) {
            for (wi, &aij) in w.iter_mut().zip(col) {
                *wi += aij * vj;
            }
        }
        alpha.push(w.iter().zip(&v).map(|(x, y)| x * y).sum::<f64>());
        basis.push(std::mem::take(&mut v));
        // Twice is enough (Kahan's "twice is enough"): the basis stays orthogonal to rounding.
        for _ in 0..2 {
            for u in &basis {
                let d: f64 = u.iter().zip(&w).map(|(x, y)| x * y).sum();
                for (wi, &ui) in w.iter_mut().zip(u) {
                    *wi -= d * ui;
                }
            }
        }
        let b = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        let m = basis.len();
        if m >= k {
            let tri = Tridiagonal::from_parts(alpha.clone(), beta.clone());
            let values = tri.eigenvalues()?;
            let ritz = tri.eigenvectors(&values[..k]);
            // The residual of Ritz pair (θ, Q s) is b·|s_m|.
            if ritz.iter().all(|y| b * y[m - 1].abs() <= tol) {
                let vectors = ritz
                    .iter()
                    .map(|y| {
                        let mut x = vec![0.0; n];
                        for (q, &c) in basis.iter().zip(y) {
                            for (xi, &qi) in x.iter_mut().zip(q) {
                                *xi += c * qi;
                            }
                        }
                        x
                    })
                    .collect();
                return Some((values[..k].to_vec(), vectors));
            }
        }
        if b > tol {
            v = w.iter().map(|x| x / b).collect();
            beta.push(b);
        } else {
            // An invariant subspace without every wanted pair: go on from a fresh direction.
            v = (0..n).map(|_| random()).collect();
            if !orthonormalise(&mut v, &basis) {
                return None;
            }
            beta.push(0.0);
        }
    }
    None
}

/// A fixed pseudo-random sequence, uniform on [−0.5, 0.5) (Knuth's 64-bit LCG, top 53 bits):
/// the starts of the iterations, the same on every run.
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Removes from `v` its components along the orthonormal `basis` and scales it to unit
/// length; false if nothing (or nothing finite) is left.
fn orthonormalise(v: &mut [f64], basis: &[Vec<f64>]) -> bool {
    for u in basis {
        let dot: f64 = u.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
        for (vi, ui) in v.iter_mut().zip(u) {
            *vi -= dot * ui;
        }
    }
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return false;
    }
    for x in v.iter_mut() {
        *x /= norm;
    }
    true
}

/// Gaussian elimination with partial pivoting for (T − μI) x = b, T symmetric tridiagonal;
/// the upper factor has up to two superdiagonals.
struct Solver {
    u: Vec<[f64; 3]>,
}

impl Solver {
    fn new(n: usize) -> Solver {
        Solver {
            u: vec![[0.0; 3]; n],
        }
    }

    /// Overwrites `b` with the solution; pivots smaller than `tiny` are replaced by it (the
    /// shift is an eigenvalue, so the matrix is singular to working precision by design).
    fn solve(&mut self, d: &[f64], e: &[f64], mu: f64, tiny: f64, b: &mut [f64]) {
        let n = d.len();
        if n == 0 {
            return;
        }
        let guard = |p: f64| {
            if p.abs() < tiny {
                if p < 0.0 { -tiny } else { tiny }
            } else {
                p
            }
        };
        let (mut diag, mut sup) = (d[0] - mu, if n > 1 { e[0] } else { 0.0 });
        for i in 0..n - 1 {
            let (l, a, c) = (e[i], d[i + 1] - mu, if i + 2 < n { e[i + 1] } else { 0.0 });
            if l.abs() > diag.abs() {
                self.u[i] = [l, a, c];
                let f = diag / l;
                b.swap(i, i + 1);
                b[i + 1] -= f * b[i];
                (diag, sup) = (sup - f * a, -f * c);
            } else {
                let p = guard(diag);
                self.u[i] = [p, sup, 0.0];
                let f = l / p;
                b[i + 1] -= f * b[i];
                (diag, sup) = (a - f * sup, c);
            }
        }
        self.u[n - 1] = [guard(diag), 0.0, 0.0];
        for i in (0..n).rev() {
            let [p, s1, s2] = self.u[i];
            let mut x = b[i];
            if i + 1 < n {
                x -= s1 * b[i + 1];
            }
            if i + 2 < n {
                x -= s2 * b[i + 2];
            }
            b[i] = x / p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SymmetricEigen;
    use rand::{Rng, SeedableRng};

    fn check(a: DMatrix<f64>, k: usize) {
        let n = a.nrows();
        let full = SymmetricEigen::new(a.clone());
        let mut want: Vec<f64> = full.eigenvalues.iter().copied().collect();
        want.sort_by(|a, b| b.total_cmp(a));
        let tri = Tridiagonal::new(a.clone());
        let got = tri.eigenvalues().expect("converges");
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g - w).abs() <= 1e-12 * scale,
                "n {n}: eigenvalue {g} vs {w}"
            );
        }
        let k = k.min(n);
        let vectors = tri.eigenvectors(&got[..k]);
        for (i, u) in vectors.iter().enumerate() {
            let un = DMatrix::from_column_slice(n, 1, u);
            let residual = (&a * &un - &un * got[i]).norm();
            assert!(
                residual <= 1e-10 * scale,
                "n {n}: vector {i} residual {residual}"
            );
            for (j, w) in vectors.iter().enumerate() {
                let dot: f64 = u.iter().zip(w).map(|(x, y)| x * y).sum();
                let expect = if i == j { 1.0 } else { 0.0 };
                assert!((dot - expect).abs() < 1e-10, "n {n}: u{i}·u{j} = {dot}");
            }
        }
    }

    #[test]
    fn matches_the_full_decomposition_on_random_matrices() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        for n in [1, 2, 3, 5, 8, 17, 35, 40] {
            let b = DMatrix::<f64>::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            check(&b + b.transpose(), 3);
            // A covariance-like matrix: two strong directions over a noise floor.
            let s = DMatrix::<f64>::from_fn(n, 2, |_, _| rng.random_range(-1.0..1.0));
            let cov =
                &s * s.transpose() * 1e4 + DMatrix::identity(n, n) + (&b * b.transpose()) * 1e-2;
            check(cov, 2);
        }
    }

    /// Lanczos against the dense decomposition: eigenvalues to 1e-12 of the largest, vectors
    /// to the same up to sign, on covariance-like matrices (signal directions over a noise
    /// floor, the case it is for) of every size MUSIC uses.
    #[test]
    fn lanczos_finds_the_largest_pairs_of_covariance_like_matrices() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        for n in [4, 8, 17, 35, 47, 60] {
            for k in [1, 2] {
                let s = DMatrix::<f64>::from_fn(n, k, |_, _| rng.random_range(-1.0..1.0));
                let b = DMatrix::<f64>::from_fn(n, 3 * n, |_, _| rng.random_range(-1.0..1.0));
                let a = &s * s.transpose() * 50.0 * n as f64 + &b * b.transpose() / (3 * n) as f64;
                let full = SymmetricEigen::new(a.clone());
                let mut order: Vec<usize> = (0..n).collect();
                order.sort_by(|&i, &j| full.eigenvalues[j].total_cmp(&full.eigenvalues[i]));
                let (values, vectors) = largest(&a, k).expect("converges");
                let scale = full.eigenvalues[order[0]];
                for (i, (&got, u)) in values.iter().zip(&vectors).enumerate() {
                    let want = full.eigenvalues[order[i]];
                    assert!(
                        (got - want).abs() <= 1e-12 * scale,
                        "n {n}: λ{i} {got} vs {want}"
                    );
                    let dense = full.eigenvectors.column(order[i]);
                    let dot: f64 = u.iter().zip(dense.iter()).map(|(x, y)| x * y).sum();
                    assert!(
                        (dot.abs() - 1.0).abs() < 1e-10,
                        "n {n}: vector {i} · dense = {dot}"
                    );
                }
            }
        }
        // Rank-deficient (the noiseless case): the Krylov space closes after k steps.
        let s = DMatrix::<f64>::from_fn(20, 2, |_, _| rng.random_range(-1.0..1.0));
        let a = &s * s.transpose();
        let (values, _) = largest(&a, 2).expect("an exact invariant subspace");
        let full = SymmetricEigen::new(a);
        let mut want: Vec<f64> = full.eigenvalues.iter().copied().collect();
        want.sort_by(|a, b| b.total_cmp(a));
        assert!(
            (values[0] - want[0]).abs() < 1e-12 * want[0]
                && (values[1] - want[1]).abs() < 1e-12 * want[0]
        );
        // The stopping rule is relative to ‖A‖: a covariance 1e-9 as large gives the same
        // vectors and its values scaled.
        let s = DMatrix::<f64>::from_fn(30, 1, |_, _| rng.random_range(-1.0..1.0));
        let b = DMatrix::<f64>::from_fn(30, 90, |_, _| rng.random_range(-1.0..1.0));
        let a = &s * s.transpose() * 20.0 + &b * b.transpose() / 90.0;
        let (big_values, big) = largest(&a, 1).expect("converges");
        let (small_values, small) = largest(&(&a * 1e-9), 1).expect("converges");
        let dot: f64 = big[0].iter().zip(&small[0]).map(|(x, y)| x * y).sum();
        assert!((dot.abs() - 1.0).abs() < 1e-10, "scaled: {dot}");
        assert!((small_values[0] / big_values[0] - 1e-9).abs() < 1e-20);
        let (values, vectors) = largest(&DMatrix::identity(5, 5), 1).expect("one step");
        assert!(
            (values[0] - 1.0).abs() < 1e-15
                && (vectors[0].iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12
        );
        // The space closes after one step, short of two pairs: a fresh direction gives the
        // second, orthogonal to the first.
        let (values, vectors) = largest(&DMatrix::identity(5, 5), 2).expect("two steps");
        let dot: f64 = vectors[0].iter().zip(&vectors[1]).map(|(x, y)| x * y).sum();
        assert!(values.iter().all(|v| (v - 1.0).abs() < 1e-15) && dot.abs() < 1e-12);
        assert!(largest(&DMatrix::zeros(5, 5), 1).is_none());
        assert!(largest(&DMatrix::identity(5, 5), 5).is_none());
        let mut bad = DMatrix::identity(5, 5);
        bad[(2, 3)] = f64::NAN;
        assert!(largest(&bad, 1).is_none());
    }

    #[test]
    fn clustered_and_reduced_spectra_give_orthonormal_eigenspaces() {
        // Two equal eigenvalues on top (a 2-D eigenspace), a diagonal (already reduced)
        // matrix with repeats, and a zero matrix.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let n = 12;
        let q = SymmetricEigen::new({
            let b = DMatrix::<f64>::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            &b + b.transpose()
        })
        .eigenvectors;
        let values = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| {
            if i < 2 { 50.0 } else { i as f64 * 0.1 }
        }));
        check(&q * values * q.transpose(), 2);
        let diag =
            DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![3.0, 1.0, 3.0, 2.0, 1.0]));
        check(diag, 3);
        check(DMatrix::zeros(4, 4), 2);
    }
}
