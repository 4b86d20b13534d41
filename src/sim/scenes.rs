//! Scene descriptions shared by the radar and LiDAR simulators: one scene yields a matched
//! radar frame, LiDAR scan and ground truth. Coordinates are the scene frame (metres, x
//! forward, y left, z up); sensors sit at 2D poses in it.

use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A 2D pose: position and yaw (rad, counter-clockwise) of a sensor frame in the scene frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 { x, y, yaw }
    }

    /// Scene point → this frame's coordinates.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// This frame's coordinates → scene point.
    pub fn to_scene(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }
}

/// A vertical planar wall between two floor points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    pub a: [f64; 2],
    pub b: [f64; 2],
    pub height_m: f64,
    /// Radar cross-section per metre of wall (m²/m), spread over scatterers along it.
    pub rcs_per_m: f64,
}

/// A vertical cylinder (pole, column).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Column {
    pub centre: [f64; 2],
    pub radius_m: f64,
    pub height_m: f64,
    pub rcs_m2: f64,
}

/// An axis-aligned box standing on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Crate {
    pub centre: [f64; 2],
    pub size_m: [f64; 3],
    pub rcs_m2: f64,
}

/// A compact radar scatterer with no LiDAR footprint of its own (e.g. a metal fitting).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointScatterer {
    pub position: [f64; 2],
    pub rcs_m2: f64,
}

/// The calibration target on its tripod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Target {
    /// The CalTag board (about 20 × 20 cm) facing the radar; `position` is its centre.
    Tag {
        position: [f64; 2],
        /// RCS when ON (m²).
        rcs_m2: f64,
    },
    /// A trihedral corner reflector behind a radar-transparent foam board; `position` is its
    /// apex, the radar's phase centre.
    CornerReflector {
        position: [f64; 2],
        rcs_m2: f64,
    },
    None,
}

impl Target {
    pub fn tag(x: f64, y: f64) -> Self {
        Target::Tag {
            position: [x, y],
            rcs_m2: 0.5,
        }
    }

    /// A trihedral of 10 cm edge at 24 GHz: 4π a⁴ / (3 λ²) ≈ 2.7 m².
    pub fn corner(x: f64, y: f64) -> Self {
        Target::CornerReflector {
            position: [x, y],
            rcs_m2: 2.7,
        }
    }

    pub fn position(&self) -> Option<[f64; 2]> {
        match *self {
            Target::Tag { position, .. } | Target::CornerReflector { position, .. } => {
                Some(position)
            }
            Target::None => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneKind {
    /// Outdoors: weak, distant clutter only.
    Open,
    /// Indoor hall: a wall beside the region of interest and one behind it.
    Indoor,
    /// Indoor with strong metal: elevator gates and columns 10–20 dB above a corner reflector.
    Cluttered,
}

impl FromStr for SceneKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "open" => Ok(SceneKind::Open),
            "indoor" => Ok(SceneKind::Indoor),
            "cluttered" => Ok(SceneKind::Cluttered),
            _ => Err(format!("unknown scene '{s}' (open, indoor, cluttered)")),
        }
    }
}

/// What holds the board (or the corner reflector's foam board) up. Dimensions are those of
/// common station gear; every mount stands plumb on the floor below the target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Mount {
    /// A 3 cm mast straight down to the floor, 3 cm behind the board.
    Mast,
    /// A photo tripod: three 2.4 cm legs splayed 0.35 m from the centre down to the floor, a
    /// 7 cm hub 0.45 m up (lower under a low board) and a 3 cm centre column up to the board.
    Tripod { leg_phase_rad: f64 },
    /// A light stand: three 2 cm legs splayed 0.45 m from a collar 0.6 m up (lower under a low
    /// board), a 3.5 cm tube from just below the collar up to the board.
    LightStand { leg_phase_rad: f64 },
    /// A 4 cm mast on a round cast base 0.5 m across and 6 cm thick.
    MastOnBase,
    /// A 3 cm pole from the floor to a hand 1.1 m up, held at arm's length by a person (0.4 m wide body,
    /// head above) standing 0.8 m from the pole, `bearing_rad` off straight behind the board.
    HandHeld { bearing_rad: f64 },
}

/// Things that are not the fiducial but could pass for it at a glance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Distractor {
    /// A 0.42 m square sign, its centre 1.9 m up, on a 6 cm post.
    SignOnPole { position: [f64; 2], facing_rad: f64 },
    /// A 0.3 × 0.18 × 0.42 m backpack on the seat of a chair (seat 0.45 m up, backrest).
    BackpackOnChair { position: [f64; 2], yaw_rad: f64 },
    /// A person: a 0.4 m wide body up to the neck and a 0.22 m head, `height_m` tall.
    Person { position: [f64; 2], height_m: f64 },
    /// A 0.7 m traffic cone on a 0.38 m square base.
    Cone { position: [f64; 2] },
}

impl Distractor {
    pub fn position(&self) -> [f64; 2] {
        match *self {
            Distractor::SignOnPole { position, .. }
            | Distractor::BackpackOnChair { position, .. }
            | Distractor::Person { position, .. }
            | Distractor::Cone { position } => position,
        }
    }

    /// Radius of the floor footprint (m).
    pub fn footprint_m(&self) -> f64 {
        match self {
            Distractor::SignOnPole { .. } => 0.25,
            Distractor::BackpackOnChair { .. } => 0.35,
            Distractor::Person { .. } => 0.25,
            Distractor::Cone { .. } => 0.27,
        }
    }

    /// Radar cross-section at 24 GHz (m²): a metal sign, a chair with a bag, a person, a
    /// plastic cone.
    pub fn rcs_m2(&self) -> f64 {
        match self {
            Distractor::SignOnPole { .. } => 3.0,
            Distractor::BackpackOnChair { .. } => 0.5,
            Distractor::Person { .. } => 1.0,
            Distractor::Cone { .. } => 0.05,
        }
    }
}

/// A raised level area with a vertical edge: a kerb and its pavement, a platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    pub min: [f64; 2],
    pub max: [f64; 2],
    pub height_m: f64,
}

/// A ramp rising along +x from `min[0]` (floor level) to `max[0]` (`rise_m` up), with
/// vertical side walls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ramp {
    pub min: [f64; 2],
    pub max: [f64; 2],
    pub rise_m: f64,
}

/// The floor plane through the scene origin: it rises `tilt_rad` towards `direction_rad`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Floor {
    pub tilt_rad: f64,
    pub direction_rad: f64,
}

impl Floor {
    /// Height of the floor under the scene point `p`.
    pub fn z(&self, p: [f64; 2]) -> f64 {
        let (s, c) = self.direction_rad.sin_cos();
        self.tilt_rad.tan() * (p[0] * c + p[1] * s)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub kind: SceneKind,
    pub walls: Vec<Wall>,
    pub columns: Vec<Column>,
    pub crates: Vec<Crate>,
    pub points: Vec<PointScatterer>,
    pub target: Target,
    /// Height of the target's centre above the floor (m).
    pub target_height_m: f64,
    pub mount: Mount,
    /// The board leans back from vertical by this angle (negative: forward), and is turned
    /// this far about the vertical away from facing `target_facing` (rad).
    pub board_tilt_rad: f64,
    pub board_turn_rad: f64,
    /// Scene point the target's face (board) or opening (trihedral) is turned towards: the
    /// radar's position.
    pub target_facing: [f64; 2],
    pub floor: Floor,
    pub steps: Vec<Step>,
    pub ramps: Vec<Ramp>,
    pub distractors: Vec<Distractor>,
    /// A hall's ceiling this high above the scene origin's floor (m); none outdoors.
    pub ceiling_m: Option<f64>,
    /// Further tags standing in the scene with `target`, each at its own modulation frequency.
    #[serde(default)]
    pub more_tags: Vec<SceneTag>,
    /// The target tag's velocity in the scene's plane (m/s): carried through the view. A radar
    /// frame sees it at `target`'s position (the frame's middle) moving at this velocity.
    #[serde(default)]
    pub target_velocity_mps: [f64; 2],
}

/// A further CalTag board, on its own tripod like `target`, modulating at its own frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneTag {
    pub position: [f64; 2],
    /// RCS when ON (m²).
    pub rcs_m2: f64,
    /// Nominal f_m (Hz): its entry in the radar config's `tags`.
    pub modulation_hz: f64,
    /// This tag's oscillator error (ppm): it runs at f_m (1 + ppm·10⁻⁶).
    pub oscillator_ppm: f64,
    /// Its velocity in the scene's plane (m/s), as `Scene::target_velocity_mps`.
    #[serde(default)]
    pub velocity_mps: [f64; 2],
}

impl SceneTag {
    /// A board like [`Target::tag`]'s, at `modulation_hz`, its oscillator exact.
    pub fn new(x: f64, y: f64, modulation_hz: f64) -> Self {
        SceneTag {
            position: [x, y],
            rcs_m2: 0.5,
            modulation_hz,
            oscillator_ppm: 0.0,
            velocity_mps: [0.0, 0.0],
        }
    }
}

impl Scene {
    /// Moves the target's facing point, e.g. to the radar's position.
    pub fn facing(mut self, p: [f64; 2]) -> Scene {
        self.target_facing = p;
        self
    }

    pub fn with_mount(mut self, mount: Mount) -> Scene {
        self.mount = mount;
        self
    }

    pub fn with_target_height(mut self, h: f64) -> Scene {
        self.target_height_m = h;
        self
    }

    /// Leans the board back by `tilt` and turns it by `turn` away from facing the radar.
    pub fn with_board_pose(mut self, tilt: f64, turn: f64) -> Scene {
        self.board_tilt_rad = tilt;
        self.board_turn_rad = turn;
        self
    }

    pub fn with_floor(mut self, floor: Floor) -> Scene {
        self.floor = floor;
        self
    }

    /// A calibration station as it is found: the preset's hall (with a 6 m ceiling and a
    /// loading ramp) or yard (with a kerb), and a sign on a post, a backpack on a chair, a person and a
    /// traffic cone standing about the field of view (seeded), clear of the sight lines from
    /// `sensors` to the target. The target stands on a photo tripod, its centre `height_m`
    /// above the floor.
    pub fn station(
        kind: SceneKind,
        target: Target,
        height_m: f64,
        sensors: &[[f64; 2]],
        seed: u64,
    ) -> Scene {
        let places: Vec<[f64; 2]> = target.position().into_iter().collect();
        let mut s = Scene::station_for(kind, &places, height_m, sensors, seed);
        s.target = target;
        s
    }

    /// The station of [`Scene::station`] laid out once for every place the tag will stand at,
    /// its distractors clear of each place and of its sight lines, so that the same seed gives
    /// the same hall whichever place the tag is carried to (set `target` for each). Without a
    /// target.
    pub fn station_for(
        kind: SceneKind,
        places: &[[f64; 2]],
        height_m: f64,
        sensors: &[[f64; 2]],
        seed: u64,
    ) -> Scene {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x57a7_1011);
        let mut s = Scene::preset(kind, Target::None)
            .with_target_height(height_m)
            .with_mount(Mount::Tripod {
                leg_phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
            });
        match kind {
            SceneKind::Open => s.steps.push(Step {
                min: [-6.0, 8.0],
                max: [30.0, 11.0],
                height_m: 0.15,
            }),
            SceneKind::Indoor | SceneKind::Cluttered => {
                s.ramps.push(Ramp {
                    min: [12.0, -10.5],
                    max: [18.0, -7.5],
                    rise_m: 0.9,
                });
                s.ceiling_m = Some(6.0);
            }
        }
        let mut placed: Vec<Distractor> = Vec::new();
        for k in 0..4 {
            for _ in 0..2000 {
                let r: f64 = rng.random_range(2.0..13.0);
                let a: f64 = rng.random_range(-65f64..65.0).to_radians();
                let p = [r * a.cos(), r * a.sin()];
                let d = match k {
                    0 => Distractor::SignOnPole {
                        position: p,
                        facing_rad: a + std::f64::consts::PI + rng.random_range(-0.6..0.6),
                    },
                    1 => Distractor::BackpackOnChair {
                        position: p,
                        yaw_rad: rng.random_range(0.0..std::f64::consts::TAU),
                    },
                    2 => Distractor::Person {
                        position: p,
                        height_m: rng.random_range(1.6..1.9),
                    },
                    _ => Distractor::Cone { position: p },
                };
                let room = d.footprint_m() + 0.5;
                let clear_of_target = places.iter().all(|t| {
                    (t[0] - p[0]).hypot(t[1] - p[1]) > room + 0.7
                        && sensors.iter().all(|q| segment_distance(p, *q, *t) > room)
                });
                let clear_of_others = placed.iter().all(|o| {
                    let q = o.position();
                    (q[0] - p[0]).hypot(q[1] - p[1]) > room + o.footprint_m() + 0.3
                });
                if clear_of_target && clear_of_others && s.is_clear(p, room) {
                    placed.push(d);
                    break;
                }
            }
        }
        for d in &placed {
            s.points.push(PointScatterer {
                position: d.position(),
                rcs_m2: d.rcs_m2(),
            });
        }
        s.distractors = placed;
        s
    }

    /// Stands further tags in the scene beside `target`.
    pub fn with_more_tags(mut self, tags: Vec<SceneTag>) -> Scene {
        self.more_tags = tags;
        self
    }

    /// The preset scenes. Their region of interest is 1–15 m ahead of the origin within ±50°.
    pub fn preset(kind: SceneKind, target: Target) -> Scene {
        let mut s = Scene {
            kind,
            walls: Vec::new(),
            columns: Vec::new(),
            crates: Vec::new(),
            points: Vec::new(),
            target,
            target_height_m: 1.0,
            mount: Mount::Mast,
            board_tilt_rad: 0.0,
            board_turn_rad: 0.0,
            target_facing: [0.0, 0.0],
            floor: Floor::default(),
            steps: Vec::new(),
            ramps: Vec::new(),
            distractors: Vec::new(),
            ceiling_m: None,
            more_tags: Vec::new(),
            target_velocity_mps: [0.0, 0.0],
        };
        match kind {
            SceneKind::Open => {
                // A treeline and parked objects far beyond the region of interest.
                for i in 0..14 {
                    let a = -1.2 + 2.4 * i as f64 / 13.0;
                    let r = 28.0 + 9.0 * ((i * 7) % 5) as f64 / 4.0;
                    s.points.push(PointScatterer {
                        position: [r * f64::cos(a), r * f64::sin(a)],
                        rcs_m2: 0.3 + 0.2 * (i % 4) as f64,
                    });
                }
                s.columns.push(Column {
                    centre: [22.0, -14.0],
                    radius_m: 0.15,
                    height_m: 4.0,
                    rcs_m2: 1.0,
                });
                // A sign post and a bollard: thin, pole-like distractors for the LiDAR.
                s.columns.push(Column {
                    centre: [6.0, -6.5],
                    radius_m: 0.04,
                    height_m: 2.2,
                    rcs_m2: 0.3,
                });
                s.columns.push(Column {
                    centre: [11.0, 7.0],
                    radius_m: 0.1,
                    height_m: 0.9,
                    rcs_m2: 0.5,
                });
            }
            SceneKind::Indoor | SceneKind::Cluttered => {
                s.walls.push(Wall {
                    a: [0.0, 9.0],
                    b: [22.0, 9.0],
                    height_m: 3.5,
                    rcs_per_m: 1.5,
                });
                s.walls.push(Wall {
                    a: [20.0, -12.0],
                    b: [20.0, 9.0],
                    height_m: 3.5,
                    rcs_per_m: 3.0,
                });
                s.crates.push(Crate {
                    centre: [17.0, 6.5],
                    size_m: [1.2, 0.8, 1.0],
                    rcs_m2: 3.0,
                });
                s.crates.push(Crate {
                    centre: [4.0, 6.0],
                    size_m: [0.4, 0.3, 0.5],
                    rcs_m2: 1.0,
                });
                s.columns.push(Column {
                    centre: [8.0, 5.5],
                    radius_m: 0.03,
                    height_m: 1.8,
                    rcs_m2: 0.2,
                });
                if kind == SceneKind::Cluttered {
                    // Elevator gates: a metal wall segment on the right of the region.
                    s.walls.push(Wall {
                        a: [3.5, -3.0],
                        b: [10.5, -3.0],
                        height_m: 2.5,
                        rcs_per_m: 60.0,
                    });
                    for (x, y, rcs) in [(5.5, 2.2, 40.0), (9.5, -1.2, 60.0), (13.0, 2.8, 50.0)] {
                        s.columns.push(Column {
                            centre: [x, y],
                            radius_m: 0.25,
                            height_m: 3.5,
                            rcs_m2: rcs,
                        });
                    }
                    for (x, y, rcs) in [(3.0, -1.8, 25.0), (7.5, 3.5, 30.0), (11.5, -4.5, 80.0)] {
                        s.points.push(PointScatterer {
                            position: [x, y],
                            rcs_m2: rcs,
                        });
                    }
                }
            }
        }
        s
    }

    /// True when the sight line from `from` to `to` passes at least `margin` metres from every
    /// obstacle (so a target of half-width `margin` at `to` is wholly visible from `from`).
    pub fn has_clear_view(&self, from: [f64; 2], to: [f64; 2], margin: f64) -> bool {
        let walls = self
            .walls
            .iter()
            .all(|w| segments_distance(from, to, w.a, w.b) >= margin);
        let columns = self
            .columns
            .iter()
            .all(|c| segment_distance(c.centre, from, to) >= c.radius_m + margin);
        let crates = self.crates.iter().all(|c| {
            let (hx, hy) = (c.size_m[0] / 2.0, c.size_m[1] / 2.0);
            let k = [
                [c.centre[0] - hx, c.centre[1] - hy],
                [c.centre[0] + hx, c.centre[1] - hy],
                [c.centre[0] + hx, c.centre[1] + hy],
                [c.centre[0] - hx, c.centre[1] + hy],
            ];
            (0..4).all(|i| segments_distance(from, to, k[i], k[(i + 1) % 4]) >= margin)
        });
        walls && columns && crates
    }

    /// True when `p` is at least `clearance` metres from every obstacle's footprint.
    pub fn is_clear(&self, p: [f64; 2], clearance: f64) -> bool {
        let dist =
            |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        self.walls
            .iter()
            .all(|w| segment_distance(p, w.a, w.b) >= clearance)
            && self
                .columns
                .iter()
                .all(|c| dist(p, c.centre) >= c.radius_m + clearance)
            && self.crates.iter().all(|c| {
                (p[0] - c.centre[0]).abs() >= c.size_m[0] / 2.0 + clearance
                    || (p[1] - c.centre[1]).abs() >= c.size_m[1] / 2.0 + clearance
            })
            && self.points.iter().all(|q| dist(p, q.position) >= clearance)
            && self
                .steps
                .iter()
                .map(|k| (k.min, k.max))
                .chain(self.ramps.iter().map(|k| (k.min, k.max)))
                .all(|(lo, hi)| {
                    p[0] < lo[0] - clearance
                        || p[0] > hi[0] + clearance
                        || p[1] < lo[1] - clearance
                        || p[1] > hi[1] + clearance
                })
            && self
                .distractors
                .iter()
                .all(|d| dist(p, d.position()) >= d.footprint_m() + clearance)
    }
}

/// Distance between segments ab and cd in the plane (0 when they cross).
/// `n` (≥ 2) places spread evenly over ±`span_deg` of a radar's boresight at 3–10 m, the ranges
/// interleaved (place k at the (7k mod n)-th range) so that azimuth and range do not go
/// together: (azimuth rad, range m) in the radar's frame. The geometry array self-calibration
/// needs (wide azimuths) and its narrow counterpart.
pub fn fan(n: usize, span_deg: f64) -> Vec<(f64, f64)> {
    let last = (n.max(2) - 1) as f64;
    (0..n)
        .map(|k| {
            let az = (-span_deg + 2.0 * span_deg * k as f64 / last).to_radians();
            let r = 3.0 + 7.0 * ((k * 7) % n) as f64 / last;
            (az, r)
        })
        .collect()
}

pub fn segments_distance(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> f64 {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 * o2 < 0.0 && o3 * o4 < 0.0 {
        return 0.0;
    }
    segment_distance(a, c, d)
        .min(segment_distance(b, c, d))
        .min(segment_distance(c, a, b))
        .min(segment_distance(d, a, b))
}

pub fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trips_and_rotates_counter_clockwise() {
        let pose = Pose2::new(1.0, -2.0, 0.3);
        let p = [4.0, 5.0];
        let q = pose.to_scene(pose.to_local(p));
        assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
        let left = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2).to_local([0.0, 1.0]);
        assert!((left[0] - 1.0).abs() < 1e-12 && left[1].abs() < 1e-12);
    }
}
