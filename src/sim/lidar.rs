//! Spinning LiDAR simulator (Ouster OS1-64-like): every beam is ray-cast against the scene's
//! floor, walls, columns, crates and the target with its tripod; hits get Gaussian range noise,
//! some returns drop out.

use super::scenes::{Pose2, Scene, Target};
use crate::lidar::cloud::PointCloud;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LidarSim {
    /// LiDAR pose in the scene frame; the sensor is at the scene's sensor height.
    pub pose: Pose2,
    pub beams: usize,
    /// Elevation of the lowest and highest beam (rad).
    pub min_elevation_rad: f64,
    pub max_elevation_rad: f64,
    pub columns: usize,
    pub range_noise_m: f64,
    pub dropout: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// The head is not phase-locked: every scan starts its columns at a random azimuth.
    pub random_phase: bool,
    /// Edge of the square tag board, and of the foam board a corner reflector hides behind (m).
    pub board_size_m: f64,
    /// Edge of the trihedral's triangular faces (m): its apex sits edge/√3 behind the board.
    pub trihedral_edge_m: f64,
    pub corner_mount: CornerMount,
}

/// How the corner reflector presents itself to the LiDAR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CornerMount {
    /// Behind a foam board of `board_size_m` (Peršić et al.): visible to 15 m and beyond.
    #[default]
    FoamBoard,
    /// Bare: the LiDAR sees the inner faces, a 10 cm trihedral only up to about 6 m.
    Bare,
}

impl Default for LidarSim {
    fn default() -> Self {
        LidarSim {
            pose: Pose2::default(),
            beams: 64,
            min_elevation_rad: -22.5f64.to_radians(),
            max_elevation_rad: 22.5f64.to_radians(),
            columns: 1024,
            range_noise_m: 0.025,
            dropout: 0.01,
            min_range_m: 0.3,
            max_range_m: 100.0,
            random_phase: true,
            board_size_m: 0.2,
            trihedral_edge_m: 0.1,
            corner_mount: CornerMount::FoamBoard,
        }
    }
}

/// What a scan hit, for ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Surface {
    Floor,
    Wall,
    Column,
    Crate,
    Target,
    Tripod,
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn add_scaled(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}
fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}

/// A vertical square plate of half-size `s` centred on `c`, spanned by the horizontal `side`.
fn board(c: V3, side: V3, s: f64) -> Polygon {
    let corner = |a: f64, b: f64| add_scaled(add_scaled(c, side, a), [0.0, 0.0, 1.0], b);
    Polygon::new(vec![
        corner(-s, -s),
        corner(s, -s),
        corner(s, s),
        corner(-s, s),
    ])
}

/// A vertical mast: centre x, y, radius, bottom and top z.
type Mast = (f64, f64, f64, f64, f64);

/// A flat convex polygon (board, trihedral face).
struct Polygon {
    verts: Vec<V3>,
    normal: V3,
}

impl Polygon {
    fn new(verts: Vec<V3>) -> Polygon {
        let normal = norm(cross(sub(verts[1], verts[0]), sub(verts[2], verts[0])));
        Polygon { verts, normal }
    }

    fn hit(&self, o: V3, d: V3) -> Option<f64> {
        let den = dot(self.normal, d);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = dot(self.normal, sub(self.verts[0], o)) / den;
        if t <= 0.0 {
            return None;
        }
        let p = add_scaled(o, d, t);
        let n = self.verts.len();
        let mut sign = 0.0;
        for i in 0..n {
            let e = sub(self.verts[(i + 1) % n], self.verts[i]);
            let c = dot(cross(e, sub(p, self.verts[i])), self.normal);
            if sign == 0.0 {
                sign = c.signum();
            } else if c * sign < 0.0 {
                return None;
            }
        }
        Some(t)
    }
}

/// Vertical cylinder from z0 to z1.
fn hit_cylinder(o: V3, d: V3, c: [f64; 2], r: f64, z0: f64, z1: f64) -> Option<f64> {
    let (ox, oy) = (o[0] - c[0], o[1] - c[1]);
    let a = d[0] * d[0] + d[1] * d[1];
    if a < 1e-12 {
        return None;
    }
    let b = 2.0 * (ox * d[0] + oy * d[1]);
    let cc = ox * ox + oy * oy - r * r;
    let disc = b * b - 4.0 * a * cc;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    let z = o[2] + t * d[2];
    (t > 0.0 && z >= z0 && z <= z1).then_some(t)
}

fn hit_box(o: V3, d: V3, lo: V3, hi: V3) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// Ground truth of a scan.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarScan {
    pub cloud: PointCloud,
    /// What each point hit.
    pub surfaces: Vec<Surface>,
    /// The target's reference point in the LiDAR frame: the tag board's centre or the
    /// trihedral's apex (the radar's phase centre).
    pub target_xyz: Option<V3>,
}

impl LidarSim {
    fn target_geometry(&self, scene: &Scene) -> (Vec<Polygon>, Vec<Mast>) {
        let h = scene.sensor_height_m;
        let mut polys = Vec::new();
        let mut poles = Vec::new();
        let Some(pos) = scene.target.position() else {
            return (polys, poles);
        };
        let f = scene.target_facing;
        let (dx, dy) = (f[0] - pos[0], f[1] - pos[1]);
        let l = dx.hypot(dy).max(1e-9);
        let towards = [dx / l, dy / l, 0.0];
        let side = [-towards[1], towards[0], 0.0];
        // A board `depth` in front of the target's reference point, on a tripod mast 3 cm
        // behind that point reaching up to the board's lower edge.
        let half = self.board_size_m / 2.0;
        let board_on_mast = |depth: f64, polys: &mut Vec<Polygon>, poles: &mut Vec<Mast>| {
            let c = [pos[0] + depth * towards[0], pos[1] + depth * towards[1], h];
            polys.push(board(c, side, half));
            poles.push((
                pos[0] - 0.03 * towards[0],
                pos[1] - 0.03 * towards[1],
                0.015,
                0.0,
                h - half,
            ));
        };
        match scene.target {
            Target::Tag { .. } => board_on_mast(0.0, &mut polys, &mut poles),
            Target::CornerReflector { .. } if self.corner_mount == CornerMount::Bare => {
                // Three orthogonal edges whose sum points at the radar: the opening faces it,
                // and the LiDAR sees the inner faces, never the apex.
                let axis = towards;
                let u = norm(cross([0.0, 0.0, 1.0], axis));
                let v = cross(axis, u);
                let (k, r) = (1.0 / 3f64.sqrt(), (2.0f64 / 3.0).sqrt());
                let edges: Vec<V3> = (0..3)
                    .map(|i| {
                        let phi = 2.0 * PI * i as f64 / 3.0 + PI / 2.0;
                        norm(add_scaled(
                            add_scaled(add_scaled([0.0; 3], axis, k), u, r * phi.cos()),
                            v,
                            r * phi.sin(),
                        ))
                    })
                    .collect();
                let apex = [pos[0], pos[1], h];
                let a = self.trihedral_edge_m;
                for i in 0..3 {
                    let (e1, e2) = (edges[i], edges[(i + 1) % 3]);
                    polys.push(Polygon::new(vec![
                        apex,
                        add_scaled(apex, e1, a),
                        add_scaled(apex, e2, a),
                    ]));
                }
                poles.push((
                    pos[0] - 0.05 * towards[0],
                    pos[1] - 0.05 * towards[1],
                    0.015,
                    0.0,
                    h - 0.06,
                ));
            }
            // Peršić et al.'s mounting: behind a radar-transparent foam board that the LiDAR
            // sees; the trihedral's aperture lies in the board, its apex edge/√3 behind.
            Target::CornerReflector { .. } => {
                board_on_mast(self.trihedral_edge_m / 3f64.sqrt(), &mut polys, &mut poles)
            }
            Target::None => {}
        }
        (polys, poles)
    }

    /// Simulates one scan; `seed` fixes the phase, noise and dropouts.
    pub fn simulate(&self, scene: &Scene, seed: u64) -> LidarScan {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x11da_0000);
        let h = scene.sensor_height_m;
        let origin = [self.pose.x, self.pose.y, h];
        let (polys, poles) = self.target_geometry(scene);
        let walls: Vec<Polygon> = scene
            .walls
            .iter()
            .map(|w| {
                Polygon::new(vec![
                    [w.a[0], w.a[1], 0.0],
                    [w.b[0], w.b[1], 0.0],
                    [w.b[0], w.b[1], w.height_m],
                    [w.a[0], w.a[1], w.height_m],
                ])
            })
            .collect();
        let phase = if self.random_phase {
            rng.random_range(0.0..1.0)
        } else {
            0.0
        };
        let mut points = Vec::new();
        let mut intensity = Vec::new();
        let mut surfaces = Vec::new();
        let (cy, sy) = (self.pose.yaw.cos(), self.pose.yaw.sin());
        for b in 0..self.beams {
            let el = if self.beams == 1 {
                0.0
            } else {
                self.min_elevation_rad
                    + (self.max_elevation_rad - self.min_elevation_rad) * b as f64
                        / (self.beams - 1) as f64
            };
            for col in 0..self.columns {
                let az = 2.0 * PI * (col as f64 + phase) / self.columns as f64;
                let local = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                let d = [
                    cy * local[0] - sy * local[1],
                    sy * local[0] + cy * local[1],
                    local[2],
                ];
                let mut best = (f64::INFINITY, Surface::Floor);
                let mut consider = |t: Option<f64>, s: Surface| {
                    if let Some(t) = t
                        && t >= self.min_range_m
                        && t < best.0
                    {
                        best = (t, s);
                    }
                };
                if d[2] < 0.0 {
                    consider(Some(-origin[2] / d[2]), Surface::Floor);
                }
                for w in &walls {
                    consider(w.hit(origin, d), Surface::Wall);
                }
                for c in &scene.columns {
                    consider(
                        hit_cylinder(origin, d, c.centre, c.radius_m, 0.0, c.height_m),
                        Surface::Column,
                    );
                }
                for c in &scene.crates {
                    let lo = [
                        c.centre[0] - c.size_m[0] / 2.0,
                        c.centre[1] - c.size_m[1] / 2.0,
                        0.0,
                    ];
                    let hi = [
                        c.centre[0] + c.size_m[0] / 2.0,
                        c.centre[1] + c.size_m[1] / 2.0,
                        c.size_m[2],
                    ];
                    consider(hit_box(origin, d, lo, hi), Surface::Crate);
                }
                for p in &polys {
                    consider(p.hit(origin, d), Surface::Target);
                }
                for &(x, y, r, z0, z1) in &poles {
                    consider(hit_cylinder(origin, d, [x, y], r, z0, z1), Surface::Tripod);
                }
                let (t, s) = best;
                if !t.is_finite()
                    || t > self.max_range_m
                    || rng.random_range(0.0..1.0) < self.dropout
                {
                    continue;
                }
                let noisy = t + self.range_noise_m * rng.sample::<f64, _>(StandardNormal);
                points.push([noisy * local[0], noisy * local[1], noisy * local[2]]);
                intensity.push(
                    match s {
                        Surface::Target => 200.0,
                        Surface::Tripod | Surface::Column | Surface::Crate => 60.0,
                        Surface::Wall => 40.0,
                        Surface::Floor => 20.0,
                    } / (1.0 + 0.05 * t),
                );
                surfaces.push(s);
            }
        }
        let target_xyz = scene.target.position().map(|p| {
            let q = self.pose.to_local(p);
            [q[0], q[1], 0.0]
        });
        LidarScan {
            cloud: PointCloud {
                points,
                intensity: Some(intensity),
                dropped_non_finite: 0,
            },
            surfaces,
            target_xyz,
        }
    }
}
