//! The real symmetric eigenproblem as MUSIC needs it: every eigenvalue, but the eigenvectors
//! of the largest one or two only. Done the way LAPACK's `dsyevx` does it — Householder
//! tridiagonalisation, the tridiagonal's eigenvalues by implicit QR without vectors, the
//! wanted vectors by inverse iteration on the tridiagonal, mapped back through the
//! reflectors — which skips the O(n³) accumulation of all n vectors that a full
//! decomposition spends most of its time on.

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
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut random = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
