//! The floor under a scan (a plane fit) and the search's optional range/azimuth region of
//! interest.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum GroundRemoval {
    /// RANSAC plane fit to the dominant near-horizontal plane, refined by least squares.
    Auto { threshold_m: f64, max_tilt_rad: f64 },
    /// The floor is z = `floor_z_m` in the LiDAR frame.
    FixedHeight { floor_z_m: f64 },
}

impl Default for GroundRemoval {
    fn default() -> Self {
        GroundRemoval::Auto {
            threshold_m: 0.06,
            max_tilt_rad: 15f64.to_radians(),
        }
    }
}

/// Optional region of interest in the LiDAR frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct Roi {
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub min_azimuth_rad: f64,
    pub max_azimuth_rad: f64,
}

/// A floor plane n·p + d = 0 with n pointing up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Plane {
    pub normal: [f64; 3],
    pub d: f64,
}

impl Plane {
    pub fn height(&self, p: &[f64; 3]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] + self.d
    }
}

/// Fits the floor: RANSAC over triples (seeded), planes tilted more than `max_tilt` from
/// horizontal refused, then a least-squares refit. Planes are scored by the area their inliers
/// cover (each point weighted by its squared horizontal range, as sample density falls with it),
/// not by their count: a car roof under a roof-mounted sensor holds more points than the
/// floor, never more area. The lowest plane wins among equals.
pub fn fit_floor(points: &[[f64; 3]], threshold: f64, max_tilt: f64, seed: u64) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut best: Option<(f64, Plane)> = None;
    let stride = (points.len() / 20_000).max(1);
    for _ in 0..200 {
        let s: Vec<[f64; 3]> = (0..3)
            .map(|_| points[rng.random_range(0..points.len())])
            .collect();
        let u = [s[1][0] - s[0][0], s[1][1] - s[0][1], s[1][2] - s[0][2]];
        let v = [s[2][0] - s[0][0], s[2][1] - s[0][1], s[2][2] - s[0][2]];
        let mut n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l < 1e-9 {
            continue;
        }
        n = [n[0] / l, n[1] / l, n[2] / l];
        if n[2] < 0.0 {
            n = [-n[0], -n[1], -n[2]];
        }
        if n[2].acos() > max_tilt {
            continue;
        }
        let plane = Plane {
            normal: n,
            d: -(n[0] * s[0][0] + n[1] * s[0][1] + n[2] * s[0][2]),
        };
        // The floor is below the sensor: a ceiling, however large, is not it.
        if plane.d <= 0.0 {
            continue;
        }
        let count: f64 = points
            .iter()
            .step_by(stride)
            .filter(|p| plane.height(p).abs() <= threshold)
            .map(|p| (p[0] * p[0] + p[1] * p[1]).min(2500.0))
            .sum();
        let better = match &best {
            None => true,
            Some((c, b)) => count > *c || (count == *c && plane.d > b.d),
        };
        if better {
            best = Some((count, plane));
        }
    }
    let (_, plane) = best?;
    refine_plane(points, &plane, threshold).or(Some(plane))
}

/// Least-squares plane z = a x + b y + c through the inliers, each weighted by the area it
/// stands for (squared horizontal range) so the far floor, where a small tilt error shows,
/// counts as much as the dense near floor; refitted once with the inliers of the first fit.
fn refine_plane(points: &[[f64; 3]], plane: &Plane, threshold: f64) -> Option<Plane> {
    let mut plane = *plane;
    for _ in 0..2 {
        let mut a = nalgebra::Matrix3::<f64>::zeros();
        let mut rhs = nalgebra::Vector3::<f64>::zeros();
        let mut n = 0;
        for p in points.iter().filter(|p| plane.height(p).abs() <= threshold) {
            let w = (p[0] * p[0] + p[1] * p[1]).clamp(1.0, 2500.0);
            let r = nalgebra::Vector3::new(p[0], p[1], 1.0);
            a += w * r * r.transpose();
            rhs += w * r * p[2];
            n += 1;
        }
        if n < 3 {
            return None;
        }
        let sol = a.lu().solve(&rhs)?;
        let nv = nalgebra::Vector3::new(-sol[0], -sol[1], 1.0).normalize();
        plane = Plane {
            normal: [nv[0], nv[1], nv[2]],
            d: -sol[2] * nv[2],
        };
    }
    Some(plane)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_tilted_floor_under_clutter() {
        let mut pts = Vec::new();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        for _ in 0..3000 {
            let (x, y): (f64, f64) = (rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0));
            pts.push([x, y, -1.2 + 0.02 * x + rng.random_range(-0.01..0.01)]);
        }
        for _ in 0..1500 {
            pts.push([
                rng.random_range(2.0..3.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ]);
        }
        let p = fit_floor(&pts, 0.05, 0.26, 3).unwrap();
        assert!((p.height(&[0.0, 0.0, -1.2])).abs() < 0.01);
        assert!((p.height(&[5.0, 0.0, -1.1])).abs() < 0.01);
    }
}
