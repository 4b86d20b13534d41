//! Spinning LiDAR simulator: every beam of a head's vertical angle table (16-beam VLP-16-like
//! to 128-beam OS1-128-like) is ray-cast against the scene's floor (tilted or not), kerbs,
//! ramps, walls, columns, crates, distractors, the target with its mount, and the vehicle the
//! sensor sits on; hits get Gaussian range noise, some returns drop out.

use super::geometry::{Shape, V3, add_scaled, cross, norm, rotate};
use super::scenes::{Distractor, Mount, Pose2, Scene, Target};
use crate::lidar::cloud::PointCloud;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// A spinning head: the elevation of each beam and the columns per revolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Head {
    pub name: String,
    pub elevations_rad: Vec<f64>,
    pub columns: usize,
}

impl Head {
    /// `beams` beams spread evenly over ±`half_fov_deg`.
    pub fn uniform(name: &str, beams: usize, half_fov_deg: f64, columns: usize) -> Head {
        let lo = -half_fov_deg.to_radians();
        let elevations_rad = (0..beams)
            .map(|b| {
                if beams == 1 {
                    0.0
                } else {
                    lo + 2.0 * half_fov_deg.to_radians() * b as f64 / (beams - 1) as f64
                }
            })
            .collect();
        Head {
            name: name.into(),
            elevations_rad,
            columns,
        }
    }

    /// Velodyne VLP-16-like: 16 beams 2° apart over ±15°, 0.2° columns (10 Hz).
    pub fn vlp16() -> Head {
        Head {
            name: "VLP-16".into(),
            elevations_rad: (0..16)
                .map(|b| (-15.0 + 2.0 * b as f64).to_radians())
                .collect(),
            columns: 1800,
        }
    }

    /// Ouster OS1-like: 32, 64 or 128 beams over ±22.5°, 1024 columns.
    pub fn os1(beams: usize) -> Head {
        Head::uniform(&format!("OS1-{beams}"), beams, 22.5, 1024)
    }

    pub fn beams(&self) -> usize {
        self.elevations_rad.len()
    }
}

/// The vehicle a roof-mounted LiDAR sits on, in the LiDAR's frame: a cabin under the sensor
/// and a lower bonnet ahead of it. Its body hides the floor near the car and returns points of
/// its own, as a real roof mount does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Roof surface this far below the sensor (m).
    pub roof_below_m: f64,
    /// Cabin from `cabin_x_m[0]` to `[1]` along x, bonnet on to `front_x_m`; the body
    /// `half_width_m` wide each side, the cabin (narrowing towards the roof) `roof_half_width_m`.
    pub cabin_x_m: [f64; 2],
    pub front_x_m: f64,
    pub half_width_m: f64,
    pub roof_half_width_m: f64,
    /// Bonnet top height above the floor (m).
    pub bonnet_height_m: f64,
}

impl Vehicle {
    /// A passenger car with the LiDAR on a 25 cm roof rack 0.4 m behind the top of the
    /// windscreen, the bumper 2.1 m ahead: the bonnet hides the floor nearer than about 3 m.
    pub fn car() -> Vehicle {
        Vehicle {
            roof_below_m: 0.25,
            cabin_x_m: [-2.2, 0.4],
            front_x_m: 2.1,
            half_width_m: 0.92,
            roof_half_width_m: 0.68,
            bonnet_height_m: 0.95,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LidarSim {
    /// LiDAR pose in the scene frame.
    pub pose: Pose2,
    /// Height of the sensor's origin above the floor beneath it (m).
    pub height_m: f64,
    pub head: Head,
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
    /// The car under a roof mount; `None` for a sensor on a stand or in a bumper.
    pub vehicle: Option<Vehicle>,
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
            height_m: 1.0,
            head: Head::os1(64),
            range_noise_m: 0.025,
            dropout: 0.01,
            min_range_m: 0.3,
            max_range_m: 100.0,
            random_phase: true,
            board_size_m: 0.2,
            trihedral_edge_m: 0.1,
            corner_mount: CornerMount::FoamBoard,
            vehicle: None,
        }
    }
}

impl LidarSim {
    /// A LiDAR on a car's roof, its origin `height_m` above the floor.
    pub fn roof(head: Head, height_m: f64) -> LidarSim {
        LidarSim {
            head,
            height_m,
            vehicle: Some(Vehicle::car()),
            ..LidarSim::default()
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
    /// The boards of the scene's further tags (`Scene::more_tags`).
    MoreTag,
    /// Whatever holds the target up: mast, tripod, stand, base, pole and the hand holding it.
    Mount,
    Distractor,
    Step,
    Vehicle,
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
    /// Beams (rings) with at least one hit on the target.
    pub target_beams: usize,
    /// The board centres of the scene's further tags in the LiDAR frame, in its order.
    pub more_tags_xyz: Vec<V3>,
}

/// The scene as solids, each labelled with what it is.
struct Solids {
    shapes: Vec<(Shape, Surface)>,
    /// The target's reference point in the scene frame.
    reference: Option<V3>,
    /// The further tags' board centres in the scene frame.
    more: Vec<V3>,
}

fn push_mount(
    out: &mut Vec<(Shape, Surface)>,
    scene: &Scene,
    foot: [f64; 2],
    top_z: f64,
    behind: [f64; 2],
) {
    let f = scene.floor.z(foot);
    let m = Surface::Mount;
    let up = |h: f64| f + h;
    let legs = |out: &mut Vec<(Shape, Surface)>, phase: f64, hub: f64, spread: f64, r: f64| {
        for k in 0..3 {
            let a = phase + TAU * k as f64 / 3.0;
            let p = [foot[0] + spread * a.cos(), foot[1] + spread * a.sin()];
            out.push((
                Shape::Cylinder {
                    a: [foot[0], foot[1], up(hub)],
                    b: [p[0], p[1], scene.floor.z(p)],
                    r,
                },
                m,
            ));
        }
    };
    match scene.mount {
        Mount::Mast => out.push((Shape::vertical_cylinder(foot, 0.015, f, top_z), m)),
        Mount::Tripod { leg_phase_rad } => {
            let hub = (top_z - f - 0.1).clamp(0.12, 0.45);
            legs(out, leg_phase_rad, hub, 0.35, 0.012);
            out.push((
                Shape::vertical_cylinder(foot, 0.035, up(hub - 0.03), up(hub + 0.03)),
                m,
            ));
            out.push((Shape::vertical_cylinder(foot, 0.015, up(hub), top_z), m));
        }
        Mount::LightStand { leg_phase_rad } => {
            let collar = (top_z - f - 0.15).clamp(0.15, 0.6);
            legs(out, leg_phase_rad, collar, 0.45, 0.01);
            out.push((
                Shape::vertical_cylinder(foot, 0.0175, up(collar - 0.12), top_z),
                m,
            ));
        }
        Mount::MastOnBase => {
            out.push((Shape::vertical_cylinder(foot, 0.25, f - 0.01, up(0.06)), m));
            out.push((Shape::vertical_cylinder(foot, 0.02, up(0.06), top_z), m));
        }
        Mount::HandHeld { bearing_rad } => {
            let grip = up(1.1).max(top_z + 0.1);
            out.push((Shape::vertical_cylinder(foot, 0.015, f, grip), m));
            let (s, c) = bearing_rad.sin_cos();
            let dir = [c * behind[0] - s * behind[1], s * behind[0] + c * behind[1]];
            let body = [foot[0] + 0.8 * dir[0], foot[1] + 0.8 * dir[1]];
            let fb = scene.floor.z(body);
            out.push((Shape::vertical_cylinder(body, 0.2, fb, fb + 1.45), m));
            out.push((
                Shape::Sphere {
                    c: [body[0], body[1], fb + 1.56],
                    r: 0.11,
                },
                m,
            ));
            let shoulder = [body[0] - 0.18 * dir[0], body[1] - 0.18 * dir[1], fb + 1.35];
            out.push((
                Shape::Cylinder {
                    a: shoulder,
                    b: [foot[0], foot[1], grip],
                    r: 0.04,
                },
                m,
            ));
        }
    }
}

fn push_distractor(out: &mut Vec<(Shape, Surface)>, scene: &Scene, d: &Distractor) {
    let s = Surface::Distractor;
    let p = d.position();
    let f = scene.floor.z(p);
    match *d {
        Distractor::SignOnPole { facing_rad, .. } => {
            out.push((Shape::vertical_cylinder(p, 0.03, f, f + 2.1), s));
            let (dy, dx) = facing_rad.sin_cos();
            out.push((
                Shape::rectangle(
                    [p[0] + 0.04 * dx, p[1] + 0.04 * dy, f + 1.9],
                    [-dy, dx, 0.0],
                    0.21,
                    [0.0, 0.0, 1.0],
                    0.21,
                ),
                s,
            ));
        }
        Distractor::BackpackOnChair { yaw_rad, .. } => {
            let (sy, cy) = yaw_rad.sin_cos();
            let at = |x: f64, y: f64| [p[0] + cy * x - sy * y, p[1] + sy * x + cy * y];
            for (x, y) in [(0.19, 0.19), (0.19, -0.19), (-0.19, 0.19), (-0.19, -0.19)] {
                out.push((Shape::vertical_cylinder(at(x, y), 0.012, f, f + 0.43), s));
            }
            out.push((
                Shape::level_box(p, [0.42, 0.42, 0.03], yaw_rad, f + 0.43),
                s,
            ));
            out.push((
                Shape::level_box(at(-0.195, 0.0), [0.03, 0.42, 0.42], yaw_rad, f + 0.46),
                s,
            ));
            out.push((
                Shape::level_box(at(-0.09, 0.0), [0.18, 0.3, 0.42], yaw_rad, f + 0.46),
                s,
            ));
        }
        Distractor::Person { height_m, .. } => {
            out.push((Shape::vertical_cylinder(p, 0.2, f, f + height_m - 0.22), s));
            out.push((
                Shape::Sphere {
                    c: [p[0], p[1], f + height_m - 0.11],
                    r: 0.11,
                },
                s,
            ));
        }
        Distractor::Cone { .. } => {
            out.push((Shape::level_box(p, [0.38, 0.38, 0.03], 0.0, f), s));
            out.push((
                Shape::Cone {
                    xy: p,
                    z0: f + 0.03,
                    r0: 0.16,
                    z1: f + 0.7,
                    r1: 0.025,
                },
                s,
            ));
        }
    }
}

impl LidarSim {
    /// Height of the sensor's origin in the scene frame.
    fn origin(&self, scene: &Scene) -> V3 {
        let p = [self.pose.x, self.pose.y];
        [p[0], p[1], scene.floor.z(p) + self.height_m]
    }

    fn solids(&self, scene: &Scene) -> Solids {
        let mut out: Vec<(Shape, Surface)> = Vec::new();
        let fl = scene.floor;
        for w in &scene.walls {
            let (za, zb) = (fl.z(w.a), fl.z(w.b));
            out.push((
                Shape::polygon(vec![
                    [w.a[0], w.a[1], za - 0.05],
                    [w.b[0], w.b[1], zb - 0.05],
                    [w.b[0], w.b[1], zb + w.height_m],
                    [w.a[0], w.a[1], za + w.height_m],
                ]),
                Surface::Wall,
            ));
        }
        for c in &scene.columns {
            let f = fl.z(c.centre);
            out.push((
                Shape::vertical_cylinder(c.centre, c.radius_m, f - 0.05, f + c.height_m),
                Surface::Column,
            ));
        }
        for c in &scene.crates {
            let f = fl.z(c.centre);
            let mut size = c.size_m;
            size[2] += 0.05;
            out.push((
                Shape::level_box(c.centre, size, 0.0, f - 0.05),
                Surface::Crate,
            ));
        }
        for k in &scene.steps {
            let c = [(k.min[0] + k.max[0]) / 2.0, (k.min[1] + k.max[1]) / 2.0];
            let f = fl.z(c);
            out.push((
                Shape::level_box(
                    c,
                    [k.max[0] - k.min[0], k.max[1] - k.min[1], k.height_m + 0.3],
                    0.0,
                    f - 0.3,
                ),
                Surface::Step,
            ));
        }
        for r in &scene.ramps {
            let z = |x: f64, y: f64, top: bool| {
                fl.z([x, y])
                    + if top {
                        r.rise_m * (x - r.min[0]) / (r.max[0] - r.min[0])
                    } else {
                        -0.05
                    }
            };
            let (x0, y0, x1, y1) = (r.min[0], r.min[1], r.max[0], r.max[1]);
            out.push((
                Shape::polygon(vec![
                    [x0, y0, z(x0, y0, true)],
                    [x1, y0, z(x1, y0, true)],
                    [x1, y1, z(x1, y1, true)],
                    [x0, y1, z(x0, y1, true)],
                ]),
                Surface::Step,
            ));
            for y in [y0, y1] {
                out.push((
                    Shape::polygon(vec![
                        [x0, y, z(x0, y, false)],
                        [x1, y, z(x1, y, false)],
                        [x1, y, z(x1, y, true)],
                    ]),
                    Surface::Step,
                ));
            }
            out.push((
                Shape::polygon(vec![
                    [x1, y0, z(x1, y0, false)],
                    [x1, y1, z(x1, y1, false)],
                    [x1, y1, z(x1, y1, true)],
                    [x1, y0, z(x1, y0, true)],
                ]),
                Surface::Step,
            ));
        }
        for d in &scene.distractors {
            push_distractor(&mut out, scene, d);
        }
        if let Some(h) = scene.ceiling_m {
            out.push((
                Shape::rectangle(
                    [0.0, 0.0, h],
                    [1.0, 0.0, 0.0],
                    500.0,
                    [0.0, 1.0, 0.0],
                    500.0,
                ),
                Surface::Wall,
            ));
        }
        if let Some(v) = &self.vehicle {
            let o = self.origin(scene);
            let base = o[2] - self.height_m;
            let body = |x: [f64; 2], half: f64, top: f64| {
                let local = [(x[0] + x[1]) / 2.0, 0.0];
                Shape::level_box(
                    self.pose.to_scene(local),
                    [x[1] - x[0], 2.0 * half, top - base - 0.25],
                    self.pose.yaw,
                    base + 0.25,
                )
            };
            out.push((
                body(v.cabin_x_m, v.half_width_m, base + v.bonnet_height_m),
                Surface::Vehicle,
            ));
            out.push((
                body(v.cabin_x_m, v.roof_half_width_m, o[2] - v.roof_below_m),
                Surface::Vehicle,
            ));
            out.push((
                body(
                    [v.cabin_x_m[1], v.front_x_m],
                    v.half_width_m,
                    base + v.bonnet_height_m,
                ),
                Surface::Vehicle,
            ));
        }
        let reference = self.push_target(&mut out, scene, &scene.target, Surface::Target);
        let more = scene
            .more_tags
            .iter()
            .filter_map(|t| {
                let target = Target::Tag {
                    position: t.position,
                    rcs_m2: t.rcs_m2,
                };
                self.push_target(&mut out, scene, &target, Surface::MoreTag)
            })
            .collect();
        Solids {
            shapes: out,
            reference,
            more,
        }
    }

    /// A target's solids (labelled `surface`) and mount, standing as the scene's target does
    /// (height, mount, tilt, facing); returns its reference point, none without a target.
    fn push_target(
        &self,
        out: &mut Vec<(Shape, Surface)>,
        scene: &Scene,
        target: &Target,
        surface: Surface,
    ) -> Option<V3> {
        let pos = target.position()?;
        let centre = [pos[0], pos[1], scene.floor.z(pos) + scene.target_height_m];
        let f = scene.target_facing;
        let (dx, dy) = (f[0] - pos[0], f[1] - pos[1]);
        let l = dx.hypot(dy).max(1e-9);
        let z = [0.0, 0.0, 1.0];
        let towards = rotate([dx / l, dy / l, 0.0], z, scene.board_turn_rad);
        let side = [-towards[1], towards[0], 0.0];
        let (st, ct) = scene.board_tilt_rad.sin_cos();
        let normal = add_scaled([towards[0] * ct, towards[1] * ct, 0.0], z, st);
        let up = norm(cross(normal, side));
        let up = if up[2] < 0.0 {
            [-up[0], -up[1], -up[2]]
        } else {
            up
        };
        let half = self.board_size_m / 2.0;
        let behind = [-towards[0], -towards[1]];
        // A board `depth` in front of the reference point, its mount reaching up to its lower
        // edge 3 cm behind the board's rearmost edge (a tilted board leans over its mount; a
        // held pole that goes on up stays behind it).
        let board = |depth: f64, out: &mut Vec<(Shape, Surface)>| {
            let c = add_scaled(centre, normal, depth);
            out.push((Shape::rectangle(c, side, half, up, half), surface));
            let (low, high) = (add_scaled(c, up, -half), add_scaled(c, up, half));
            let ahead = |p: V3| p[0] * towards[0] + p[1] * towards[1];
            let back = (ahead(low) - ahead(high)).max(0.0);
            let foot = add_scaled(low, towards, -0.03 - back);
            push_mount(out, scene, [foot[0], foot[1]], low[2], behind);
        };
        match target {
            Target::Tag { .. } => board(0.0, out),
            Target::CornerReflector { .. } if self.corner_mount == CornerMount::Bare => {
                // Three orthogonal edges whose sum points at the radar: the opening faces it,
                // and the LiDAR sees the inner faces, never the apex.
                let axis = normal;
                let u = norm(cross(z, axis));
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
                let a = self.trihedral_edge_m;
                for i in 0..3 {
                    let (e1, e2) = (edges[i], edges[(i + 1) % 3]);
                    out.push((
                        Shape::polygon(vec![
                            centre,
                            add_scaled(centre, e1, a),
                            add_scaled(centre, e2, a),
                        ]),
                        Surface::Target,
                    ));
                }
                let foot = [pos[0] - 0.05 * towards[0], pos[1] - 0.05 * towards[1]];
                push_mount(out, scene, foot, centre[2] - 0.06, behind);
            }
            // Peršić et al.'s mounting: behind a radar-transparent foam board that the LiDAR
            // sees; the trihedral's aperture lies in the board, its apex edge/√3 behind.
            Target::CornerReflector { .. } => board(self.trihedral_edge_m / 3f64.sqrt(), out),
            Target::None => {}
        }
        Some(centre)
    }

    /// One scan of a scene in motion, `scene_at(t)` being the scene at time `t`: the sweep,
    /// stamped `stamp_s` as it passes azimuth 0 (straight ahead) and turning counter-clockwise
    /// once per `period_s` (as [`simulate`](Self::simulate) lays out its columns), reaches the
    /// target at its own time, and the scan shows the scene as it is then. Returns the scan and
    /// that time. The sweep crosses a 0.2 m board at 4 m in about 1 ms (0.8 mm at walking
    /// pace): the board is taken as standing still while it is swept.
    pub fn simulate_sweep(
        &self,
        scene_at: &dyn Fn(f64) -> Scene,
        stamp_s: f64,
        period_s: f64,
        seed: u64,
    ) -> (LidarScan, f64) {
        let mut t = stamp_s;
        for _ in 0..4 {
            let Some(p) = scene_at(t).target.position() else {
                break;
            };
            let q = self.pose.to_local(p);
            let az = q[1].atan2(q[0]).rem_euclid(TAU);
            t = stamp_s + az / TAU * period_s;
        }
        (self.simulate(&scene_at(t), seed), t)
    }

    /// Simulates one scan; `seed` fixes the phase, noise and dropouts.
    pub fn simulate(&self, scene: &Scene, seed: u64) -> LidarScan {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x11da_0000);
        let origin = self.origin(scene);
        let solids = self.solids(scene);
        let phase = if self.random_phase {
            rng.random_range(0.0..1.0)
        } else {
            0.0
        };
        let cols = self.head.columns.max(1);
        // Shapes a column can reach, from each shape's bounding circle seen from the sensor.
        let mut reach: Vec<Vec<usize>> = vec![Vec::new(); cols];
        for (k, (shape, _)) in solids.shapes.iter().enumerate() {
            let (c, r) = shape.bounds_xy();
            let (dx, dy) = (c[0] - origin[0], c[1] - origin[1]);
            let dist = dx.hypot(dy);
            let span = if dist <= r + 1e-6 {
                cols
            } else {
                let half = (r / dist).asin() + TAU / cols as f64;
                let centre = dy.atan2(dx) - self.pose.yaw;
                let first = ((centre - half) / TAU * cols as f64 - phase).ceil() as i64;
                let last = ((centre + half) / TAU * cols as f64 - phase).floor() as i64;
                for col in first..=last {
                    reach[col.rem_euclid(cols as i64) as usize].push(k);
                }
                continue;
            };
            for list in reach.iter_mut().take(span) {
                list.push(k);
            }
        }
        let (tilt_s, tilt_c) = scene.floor.direction_rad.sin_cos();
        let g = scene.floor.tilt_rad.tan();
        let mut points = Vec::new();
        let mut intensity = Vec::new();
        let mut surfaces = Vec::new();
        let mut target_beams = vec![false; self.head.beams()];
        let (cy, sy) = (self.pose.yaw.cos(), self.pose.yaw.sin());
        for (b, &el) in self.head.elevations_rad.iter().enumerate() {
            for (col, candidates) in reach.iter().enumerate() {
                let az = TAU * (col as f64 + phase) / cols as f64;
                let local = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                let d = [
                    cy * local[0] - sy * local[1],
                    sy * local[0] + cy * local[1],
                    local[2],
                ];
                let mut best = (f64::INFINITY, Surface::Floor);
                let den = d[2] - g * (tilt_c * d[0] + tilt_s * d[1]);
                if den.abs() > 1e-12 {
                    let t = (g * (tilt_c * origin[0] + tilt_s * origin[1]) - origin[2]) / den;
                    if t >= self.min_range_m {
                        best = (t, Surface::Floor);
                    }
                }
                for &k in candidates {
                    let (shape, s) = &solids.shapes[k];
                    if let Some(t) = shape.hit(origin, d)
                        && t >= self.min_range_m
                        && t < best.0
                    {
                        best = (t, *s);
                    }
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
                        Surface::Target | Surface::MoreTag => 200.0,
                        Surface::Mount | Surface::Column | Surface::Crate => 60.0,
                        Surface::Distractor | Surface::Vehicle => 80.0,
                        Surface::Wall | Surface::Step => 40.0,
                        Surface::Floor => 20.0,
                    } / (1.0 + 0.05 * t),
                );
                if s == Surface::Target {
                    target_beams[b] = true;
                }
                surfaces.push(s);
            }
        }
        let local = |p: V3| {
            let q = self.pose.to_local([p[0], p[1]]);
            [q[0], q[1], p[2] - origin[2]]
        };
        let target_xyz = solids.reference.map(local);
        let more_tags_xyz = solids.more.iter().map(|&p| local(p)).collect();
        LidarScan {
            cloud: PointCloud {
                points,
                intensity: Some(intensity),
                dropped_non_finite: 0,
                scans: 1,
            },
            surfaces,
            target_xyz,
            target_beams: target_beams.iter().filter(|b| **b).count(),
            more_tags_xyz,
        }
    }
}

/// The target's hits in a scan.
pub fn target_points(scan: &LidarScan) -> usize {
    scan.surfaces
        .iter()
        .filter(|s| **s == Surface::Target)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::dot;
    use crate::sim::scenes::{Floor, SceneKind};

    /// Culling shapes per column changes nothing: the same scan as testing every shape.
    #[test]
    fn column_culling_loses_no_hit() {
        let scene = Scene::station(
            SceneKind::Cluttered,
            Target::tag(6.0, 1.0),
            0.5,
            &[[0.0, 0.0]],
            4,
        )
        .with_floor(Floor {
            tilt_rad: 0.04,
            direction_rad: 0.5,
        });
        let sim = LidarSim::roof(Head::os1(32), 1.8);
        let scan = sim.simulate(&scene, 3);
        let solids = sim.solids(&scene);
        let origin = sim.origin(&scene);
        let mut checked = 0;
        for (p, s) in scan.cloud.points.iter().zip(&scan.surfaces).step_by(7) {
            let r = dot(*p, *p).sqrt();
            let d = [p[0] / r, p[1] / r, p[2] / r];
            let nearest = solids
                .shapes
                .iter()
                .filter_map(|(sh, su)| sh.hit(origin, d).map(|t| (t, *su)))
                .filter(|(t, _)| *t >= sim.min_range_m)
                .fold((f64::INFINITY, Surface::Floor), |a, b| {
                    if b.0 < a.0 { b } else { a }
                });
            if nearest.0.is_finite() && *s != Surface::Floor {
                assert_eq!(nearest.1, *s);
                checked += 1;
            }
        }
        assert!(checked > 500);
    }

    #[test]
    fn a_low_board_seen_over_the_bonnet_and_its_truth() {
        let scene = Scene::preset(SceneKind::Open, Target::tag(8.0, 0.5))
            .with_target_height(0.5)
            .with_mount(Mount::Tripod { leg_phase_rad: 0.3 });
        let sim = LidarSim::roof(Head::os1(128), 1.9);
        let scan = sim.simulate(&scene, 1);
        let t = scan.target_xyz.unwrap();
        assert!((t[2] + 1.4).abs() < 1e-9);
        // 0.35° beams and 0.35° columns put about 5 cm between samples at 8 m: four rings of
        // four points on a 20 cm board.
        let n = target_points(&scan);
        assert!((12..=25).contains(&n), "{n} points");
        assert!(
            (3..=5).contains(&scan.target_beams),
            "{} rings",
            scan.target_beams
        );
        for (p, s) in scan.cloud.points.iter().zip(&scan.surfaces) {
            if *s == Surface::Target {
                assert!((p[0] - t[0]).abs() < 0.1 && (p[1] - t[1]).abs() < 0.13);
                assert!((p[2] - t[2]).abs() < 0.11);
            }
        }
        assert!(scan.surfaces.contains(&Surface::Vehicle));
        assert!(scan.surfaces.contains(&Surface::Mount));
        let near = Scene::preset(SceneKind::Open, Target::tag(2.0, 0.0)).with_target_height(0.5);
        assert_eq!(
            target_points(&sim.simulate(&near, 1)),
            0,
            "hidden by the bonnet"
        );
    }
}
