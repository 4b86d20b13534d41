//! DBSCAN in the plane with a uniform-grid spatial index: each neighbourhood query visits the
//! 3 × 3 cells around a point, so clustering costs O(n · density) instead of O(n²).

use std::collections::HashMap;

/// Cluster label of every point: `Some(k)` for cluster k, `None` for noise.
pub fn dbscan(points: &[[f64; 2]], eps: f64, min_points: usize) -> Vec<Option<usize>> {
    let n = points.len();
    let mut labels: Vec<Option<usize>> = vec![None; n];
    if n == 0 || !(eps > 0.0 && eps.is_finite()) {
        return labels;
    }
    let cell = |p: &[f64; 2]| ((p[0] / eps).floor() as i64, (p[1] / eps).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    let eps2 = eps * eps;
    let neighbours = |i: usize, out: &mut Vec<usize>| {
        out.clear();
        let (cx, cy) = cell(&points[i]);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(v) = grid.get(&(cx + dx, cy + dy)) {
                    for &j in v {
                        let (ex, ey) = (points[j][0] - points[i][0], points[j][1] - points[i][1]);
                        if ex * ex + ey * ey <= eps2 {
                            out.push(j);
                        }
                    }
                }
            }
        }
    };
    let mut visited = vec![false; n];
    let mut next = 0;
    let mut buf = Vec::new();
    let mut queue = Vec::new();
    for i in 0..n {
        if visited[i] {
            continue;
        }
        visited[i] = true;
        neighbours(i, &mut buf);
        if buf.len() < min_points {
            continue;
        }
        let k = next;
        next += 1;
        labels[i] = Some(k);
        queue.clear();
        queue.extend_from_slice(&buf);
        while let Some(j) = queue.pop() {
            if labels[j].is_none() {
                labels[j] = Some(k);
            }
            if visited[j] {
                continue;
            }
            visited[j] = true;
            neighbours(j, &mut buf);
            if buf.len() >= min_points {
                queue.extend(
                    buf.iter()
                        .copied()
                        .filter(|&q| labels[q].is_none() || !visited[q]),
                );
            }
        }
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference O(n²) DBSCAN to check the indexed one against.
    fn naive(points: &[[f64; 2]], eps: f64, min_points: usize) -> Vec<Option<usize>> {
        let n = points.len();
        let nb = |i: usize| -> Vec<usize> {
            (0..n)
                .filter(|&j| {
                    (points[i][0] - points[j][0]).hypot(points[i][1] - points[j][1]) <= eps
                })
                .collect()
        };
        let mut labels = vec![None; n];
        let mut visited = vec![false; n];
        let mut k = 0;
        for i in 0..n {
            if visited[i] {
                continue;
            }
            visited[i] = true;
            let nbi = nb(i);
            if nbi.len() < min_points {
                continue;
            }
            labels[i] = Some(k);
            let mut q = nbi;
            while let Some(j) = q.pop() {
                if labels[j].is_none() {
                    labels[j] = Some(k);
                }
                if !visited[j] {
                    visited[j] = true;
                    let nj = nb(j);
                    if nj.len() >= min_points {
                        q.extend(nj);
                    }
                }
            }
            k += 1;
        }
        labels
    }

    /// Same partition up to renaming of the clusters (border points may go either way only when
    /// they touch two clusters, which this fixture avoids).
    #[test]
    fn matches_the_naive_algorithm() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let mut pts = Vec::new();
        for c in [[0.0, 0.0], [3.0, 1.0], [-2.0, 4.0]] {
            for _ in 0..150 {
                pts.push([
                    c[0] + rng.random_range(-0.4..0.4),
                    c[1] + rng.random_range(-0.4..0.4),
                ]);
            }
        }
        for _ in 0..60 {
            pts.push([rng.random_range(-8.0..8.0), rng.random_range(-8.0..8.0)]);
        }
        let a = dbscan(&pts, 0.15, 4);
        let b = naive(&pts, 0.15, 4);
        let mut map = HashMap::new();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.is_some(), y.is_some());
            if let (Some(x), Some(y)) = (x, y) {
                assert_eq!(*map.entry(*x).or_insert(*y), *y);
            }
        }
        assert!(a.iter().flatten().max().unwrap() >= &2);
    }
}
