//! A session's recent LiDAR scans, so that each upload is detected on its dwell, not alone.
//!
//! A still board is crossed by the same rings in every scan of a fixed head, but each scan
//! samples other azimuths with other noise: the detector's fill, width and curvature tests are
//! built for the dwell, and one scan of a board 9 m away leaves a look-alike about as likely as
//! the board. Scans belong to one dwell when they carry the same explicit `position`, or, for
//! uploads without one, when they lie within `lidar_merge_window_s` of each other; either way a
//! dwell ends when the tag is carried on: once its board is found, when the newest scan no
//! longer shows it there; before, when a connected run of cells changed between consecutive
//! scans. Held in memory only: detections are stored, scans never are, so a restart or a
//! takeover starts each dwell afresh.

use crate::lidar::{PointCloud, Scenery};
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

/// Largest merged cloud: a 10-scan dwell of a 128-beam head is 1.3 M points.
pub const MAX_DWELL_POINTS: usize = 3_000_000;

/// Points held over all sessions (12 bytes each); the least recently used dwells go first.
pub const HELD_POINTS_BUDGET: usize = 12_000_000;

/// Where a dwell's board was found, and how many points a scan puts on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    pub centre_m: [f64; 3],
    pub points_per_scan: f64,
    pub size_m: f64,
}

impl Board {
    pub fn of(d: &crate::lidar::LidarDetection, size_m: f64) -> Board {
        Board {
            centre_m: [d.x_m, d.y_m, d.z_m],
            points_per_scan: d.points_per_scan,
            size_m,
        }
    }

    /// Whether `points` (one scan) still return from here: at least a quarter of the board's
    /// points per scan within a board's size of its centre. A board carried away leaves its
    /// place empty in the next scan while the earlier scans still show it there.
    pub fn still_there(&self, points: &[[f64; 3]]) -> bool {
        let [x, y, z] = self.centre_m;
        let near = points
            .iter()
            .filter(|p| {
                (p[0] - x).hypot(p[1] - y) <= self.size_m && (p[2] - z).abs() <= self.size_m
            })
            .count();
        near as f64 >= 0.25 * self.points_per_scan
    }
}

/// Change detection between consecutive scans, for a dwell that has not found its board yet (a
/// found board ends its dwell when it is no longer there, see [`Board::still_there`]): 0.2 m cells
/// within 15 m of the sensor. A cell has changed when it is occupied in one scan and neither it
/// nor a neighbour is in the other, so range noise and the scans' differing azimuths do not
/// count; and only changed cells beside another changed cell count, since a thin pole crossed by
/// sparse rings flickers one cell at a time while a tag and its mount carried in or out change a
/// connected run of cells.
const CELL_M: f64 = 0.2;
const CHANGE_RANGE_M: f64 = 15.0;
const CLUSTERED_CHANGES: usize = 3;

type Cell = (i32, i32, i32);
type Cells = std::collections::HashSet<Cell>;

fn cells(points: &[[f64; 3]]) -> Cells {
    points
        .iter()
        .filter(|p| p[0].hypot(p[1]) <= CHANGE_RANGE_M)
        .map(|p| {
            (
                (p[0] / CELL_M).floor() as i32,
                (p[1] / CELL_M).floor() as i32,
                (p[2] / CELL_M).floor() as i32,
            )
        })
        .collect()
}

fn neighbours(c: Cell) -> impl Iterator<Item = Cell> {
    (-1..=1).flat_map(move |i| {
        (-1..=1).flat_map(move |j| (-1..=1).map(move |k| (c.0 + i, c.1 + j, c.2 + k)))
    })
}

/// Whether a connected run of cells changed between two scans.
fn scene_changed(before: &Cells, after: &Cells) -> bool {
    let unmatched = |a: &Cells, b: &Cells| -> Vec<Cell> {
        a.iter()
            .copied()
            .filter(|&c| !neighbours(c).any(|n| b.contains(&n)))
            .collect()
    };
    let changed: Cells = unmatched(before, after)
        .into_iter()
        .chain(unmatched(after, before))
        .collect();
    changed
        .iter()
        .filter(|&&c| neighbours(c).any(|n| n != c && changed.contains(&n)))
        .count()
        >= CLUSTERED_CHANGES
}

/// How many scans merge, and how far apart in time unplaced ones may lie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DwellRule {
    /// Most scans merged, this one included; 1 detects each scan alone.
    pub scans: usize,
    /// Uploads without a position: how far apart in time two scans of one dwell may lie (s).
    pub window_s: f64,
}

struct Held {
    t_s: f64,
    idempotency_key: Option<String>,
    dropped_non_finite: usize,
    points: Arc<[[f32; 3]]>,
}

#[derive(Default)]
struct Dwell {
    position: Option<i64>,
    scans: VecDeque<Held>,
    used: u64,
    /// Occupied cells of the newest scan, to see what changed in the next.
    cells: Option<Cells>,
    /// Where the dwell's last detection found the board.
    board: Option<Board>,
    /// The session's finished dwells whose board was found: what stood still while it moved.
    scenery: Arc<Scenery>,
}

impl Dwell {
    /// Points held, a scenery cell counted as one.
    fn points(&self) -> usize {
        self.scans.iter().map(|h| h.points.len()).sum::<usize>() + self.scenery.cells()
    }

    /// Ends the dwell, keeping its newest `keep` scans; what it held, with where its board was
    /// found, is handed back to go into the scenery.
    fn end(&mut self, keep: usize) -> Option<Ended> {
        let board = self.board.take();
        let n = self.scans.len().saturating_sub(keep);
        let scans: Vec<Arc<[[f32; 3]]>> = self.scans.drain(..n).map(|h| h.points).collect();
        board
            .filter(|_| !scans.is_empty())
            .map(|b| Ended { scans, board: b })
    }
}

/// A finished dwell whose board was found.
struct Ended {
    scans: Vec<Arc<[[f32; 3]]>>,
    board: Board,
}

impl Ended {
    /// Its scenery, built outside the cache's lock (a 10-scan dwell of a 128-beam head is
    /// 1.3 M points to bin).
    fn scenery(&self) -> Scenery {
        let mut s = Scenery::new();
        s.add_dwell(
            self.scans.iter().map(|scan| {
                scan.iter()
                    .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
            }),
            [self.board.centre_m[0], self.board.centre_m[1]],
        );
        s
    }
}

/// A dwell's merged cloud and the session's scenery to detect it with.
pub struct Merged {
    pub cloud: PointCloud,
    pub scenery: Arc<Scenery>,
}

#[derive(Default)]
struct Inner {
    sessions: HashMap<String, Dwell>,
    held_points: usize,
    tick: u64,
}

pub struct DwellCache {
    inner: Mutex<Inner>,
    budget: usize,
}

impl Default for DwellCache {
    fn default() -> Self {
        DwellCache::new(HELD_POINTS_BUDGET)
    }
}

impl DwellCache {
    pub fn new(budget_points: usize) -> DwellCache {
        DwellCache {
            inner: Mutex::new(Inner::default()),
            budget: budget_points,
        }
    }

    /// Adds `cloud` to `session`'s dwell and returns the cloud to detect: the earlier scans of
    /// the dwell followed by this one, with the session's scenery (a dwell this upload ends goes
    /// into it first). A retry (an idempotency key already held) is not added twice. Runs on a
    /// DSP thread: it copies up to [`MAX_DWELL_POINTS`] points.
    pub fn merge(
        &self,
        session: &str,
        cloud: PointCloud,
        position: Option<i64>,
        t_s: f64,
        idempotency_key: Option<&str>,
        rule: DwellRule,
    ) -> Merged {
        if rule.scans <= 1 || cloud.points.len() > MAX_DWELL_POINTS {
            let scenery = self.scenery(session);
            return Merged { cloud, scenery };
        }
        let held = Held {
            t_s,
            idempotency_key: idempotency_key.map(str::to_string),
            dropped_non_finite: cloud.dropped_non_finite,
            points: cloud
                .points
                .iter()
                .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
                .collect(),
        };
        let new_cells = cells(&cloud.points);
        let (earlier, ended, mut scenery) = {
            let Ok(mut inner) = self.inner.lock() else {
                return Merged {
                    cloud,
                    scenery: Arc::default(),
                };
            };
            inner.tick += 1;
            let tick = inner.tick;
            let mut dwell = inner.sessions.remove(session).unwrap_or_default();
            let before = dwell.points();
            let retry = idempotency_key.is_some()
                && dwell
                    .scans
                    .iter()
                    .any(|h| h.idempotency_key.as_deref() == idempotency_key);
            let moved = match dwell.board {
                Some(b) => !b.still_there(&cloud.points),
                None => dwell
                    .cells
                    .as_ref()
                    .is_some_and(|before| scene_changed(before, &new_cells)),
            };
            let mut ended = None;
            if dwell.position != position || moved {
                ended = dwell.end(0);
                dwell.position = position;
            }
            dwell.cells = Some(new_cells);
            if position.is_none() {
                dwell.scans.retain(|h| (h.t_s - t_s).abs() <= rule.window_s);
            }
            let mut earlier = Vec::new();
            if !retry {
                // The latest held scans that fit beside this one; older ones leave the dwell.
                let room = MAX_DWELL_POINTS - held.points.len();
                let (mut total, mut fit) = (0, 0);
                for h in dwell.scans.iter().rev().take(rule.scans - 1) {
                    if total + h.points.len() > room {
                        break;
                    }
                    total += h.points.len();
                    fit += 1;
                }
                while dwell.scans.len() > fit {
                    dwell.scans.pop_front();
                }
                earlier = dwell
                    .scans
                    .iter()
                    .map(|h| (h.points.clone(), h.dropped_non_finite))
                    .collect();
                dwell.scans.push_back(held);
            }
            dwell.used = tick;
            let after = dwell.points();
            inner.held_points = inner.held_points + after - before;
            let scenery = dwell.scenery.clone();
            inner.sessions.insert(session.to_string(), dwell);
            evict(&mut inner, self.budget, session);
            (earlier, ended, scenery)
        };
        if let Some(e) = ended {
            scenery = self.add_scenery(session, &e);
        }
        if earlier.is_empty() {
            return Merged { cloud, scenery };
        }
        let n = earlier.iter().map(|(p, _)| p.len()).sum::<usize>() + cloud.points.len();
        let mut points = Vec::with_capacity(n);
        let mut dropped = cloud.dropped_non_finite;
        for (held, d) in &earlier {
            points.extend(
                held.iter()
                    .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]),
            );
            dropped += d;
        }
        points.extend_from_slice(&cloud.points);
        Merged {
            cloud: PointCloud {
                points,
                intensity: None,
                dropped_non_finite: dropped,
                scans: earlier.len() + 1,
            },
            scenery,
        }
    }

    /// `session`'s scenery as it stands.
    pub fn scenery(&self, session: &str) -> Arc<Scenery> {
        self.inner
            .lock()
            .ok()
            .and_then(|i| i.sessions.get(session).map(|d| d.scenery.clone()))
            .unwrap_or_default()
    }

    /// Bins a finished dwell and adds it to its session's scenery (nothing once the session's
    /// cells reach [`crate::lidar::scenery::MAX_CELLS`]); returns the scenery.
    fn add_scenery(&self, session: &str, ended: &Ended) -> Arc<Scenery> {
        let part = ended.scenery();
        let Ok(mut inner) = self.inner.lock() else {
            return Arc::default();
        };
        let Some(d) = inner.sessions.get_mut(session) else {
            return Arc::default();
        };
        let before = d.points();
        Arc::make_mut(&mut d.scenery).absorb(&part);
        let after = d.points();
        let scenery = d.scenery.clone();
        inner.held_points = inner.held_points + after - before;
        evict(&mut inner, self.budget, session);
        scenery
    }

    /// Where the latest detection of `session`'s dwell found the board (`None`: not found).
    pub fn found(&self, session: &str, board: Option<Board>) {
        if let Ok(mut inner) = self.inner.lock()
            && let Some(d) = inner.sessions.get_mut(session)
        {
            d.board = board;
        }
    }

    /// Ends `session`'s dwell before its newest scan (the fiducial moved): only that scan stays,
    /// and the rest goes into the scenery, which is returned.
    pub fn restart(&self, session: &str) -> Arc<Scenery> {
        let ended = {
            let Ok(mut inner) = self.inner.lock() else {
                return Arc::default();
            };
            let Some(d) = inner.sessions.get_mut(session) else {
                return Arc::default();
            };
            let before = d.points();
            let ended = d.end(1);
            let gone = before - d.points();
            let scenery = d.scenery.clone();
            inner.held_points -= gone;
            match ended {
                Some(e) => e,
                None => return scenery,
            }
        };
        self.add_scenery(session, &ended)
    }

    /// Drops a deleted session's scans.
    pub fn forget(&self, session: &str) {
        if let Ok(mut inner) = self.inner.lock()
            && let Some(d) = inner.sessions.remove(session)
        {
            inner.held_points -= d.points();
        }
    }

    /// Points held now, over all sessions.
    pub fn held_points(&self) -> usize {
        self.inner.lock().map_or(0, |i| i.held_points)
    }
}

/// Drops the least recently used sessions other than `keep` until the held points fit.
fn evict(inner: &mut Inner, budget: usize, keep: &str) {
    while inner.held_points > budget {
        let Some(oldest) = inner
            .sessions
            .iter()
            .filter(|(k, _)| k.as_str() != keep)
            .min_by_key(|(_, d)| d.used)
            .map(|(k, _)| k.clone())
        else {
            break;
        };
        if let Some(d) = inner.sessions.remove(&oldest) {
            inner.held_points -= d.points();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(n: usize, x: f64) -> PointCloud {
        PointCloud::new(vec![[x, 0.0, 0.0]; n], None).unwrap()
    }

    const TEN: DwellRule = DwellRule {
        scans: 10,
        window_s: 1.0,
    };

    #[test]
    fn an_explicit_position_merges_its_scans_and_a_new_one_starts_afresh() {
        let c = DwellCache::default();
        for k in 0..12 {
            let m = c
                .merge("s", scan(100, 1.0), Some(3), k as f64, None, TEN)
                .cloud;
            assert_eq!(m.scans, (k + 1).min(10));
            assert_eq!(m.points.len(), 100 * m.scans);
            assert_eq!(m.points.last(), Some(&[1.0, 0.0, 0.0]));
        }
        assert_eq!(c.held_points(), 1000);
        let m = c.merge("s", scan(100, 2.0), Some(4), 12.0, None, TEN).cloud;
        assert_eq!((m.scans, m.points.len()), (1, 100));
        assert_eq!(c.held_points(), 100);
        let other = c.merge("t", scan(50, 1.0), Some(4), 0.0, None, TEN).cloud;
        assert_eq!(other.scans, 1, "sessions never share a dwell");
    }

    #[test]
    fn without_a_position_only_scans_within_the_window_merge() {
        let c = DwellCache::default();
        for k in 0..5 {
            c.merge("s", scan(10, 1.0), None, 0.1 * k as f64, None, TEN);
        }
        let m = c.merge("s", scan(10, 1.0), None, 1.05, None, TEN).cloud;
        assert_eq!(
            m.scans, 5,
            "the scan at 0 s is 1.05 s away, outside the 1 s window"
        );
        let m = c.merge("s", scan(10, 1.0), None, 9.0, None, TEN).cloud;
        assert_eq!(m.scans, 1);
        let m = c.merge("s", scan(10, 1.0), Some(0), 9.1, None, TEN).cloud;
        assert_eq!(
            m.scans, 1,
            "an explicit position never merges unplaced scans"
        );
    }

    #[test]
    fn a_retry_is_not_merged_twice_and_one_scan_rules_turn_merging_off() {
        let c = DwellCache::default();
        c.merge("s", scan(10, 1.0), Some(0), 0.0, Some("k1"), TEN);
        c.merge("s", scan(10, 1.0), Some(0), 0.1, Some("k2"), TEN);
        let again = c
            .merge("s", scan(10, 1.0), Some(0), 0.1, Some("k2"), TEN)
            .cloud;
        assert_eq!(again.scans, 1);
        assert_eq!(c.held_points(), 20);
        let one = DwellRule {
            scans: 1,
            window_s: 1.0,
        };
        assert_eq!(
            c.merge("s", scan(10, 1.0), Some(0), 0.2, None, one)
                .cloud
                .scans,
            1
        );
        assert_eq!(c.held_points(), 20);
    }

    #[test]
    fn points_are_bounded_per_dwell_and_over_all_sessions() {
        let c = DwellCache::new(2_500);
        let big = MAX_DWELL_POINTS / 3 + 1;
        let cache = DwellCache::default();
        for k in 0..4 {
            let m = cache
                .merge("s", scan(big, 1.0), Some(0), k as f64, None, TEN)
                .cloud;
            assert!(m.points.len() <= MAX_DWELL_POINTS, "{}", m.points.len());
        }
        assert_eq!(cache.held_points(), 2 * big);
        // Three scans of a third of the budget each fill it exactly, and all three merge.
        let thirds = DwellCache::default();
        for k in 0..3 {
            let m = thirds
                .merge(
                    "s",
                    scan(MAX_DWELL_POINTS / 3, 1.0),
                    Some(0),
                    k as f64,
                    None,
                    TEN,
                )
                .cloud;
            assert_eq!(m.scans, k + 1);
        }
        assert_eq!(thirds.held_points(), MAX_DWELL_POINTS);
        // A scan of the dwell's whole budget is held; one point more is detected alone.
        for (n, held) in [
            (MAX_DWELL_POINTS, MAX_DWELL_POINTS),
            (MAX_DWELL_POINTS + 1, 0),
        ] {
            let alone = DwellCache::default();
            let m = alone
                .merge("s", scan(n, 1.0), Some(0), 0.0, None, TEN)
                .cloud;
            assert_eq!((m.points.len(), alone.held_points()), (n, held));
        }
        for (k, s) in ["a", "b", "c"].into_iter().enumerate() {
            c.merge(s, scan(1_000, 1.0), Some(0), k as f64, None, TEN);
        }
        assert_eq!(c.held_points(), 2_000, "the least recently used dwell went");
        let exact = DwellCache::new(2_000);
        for (k, s) in ["a", "b"].into_iter().enumerate() {
            exact.merge(s, scan(1_000, 1.0), Some(0), k as f64, None, TEN);
        }
        assert_eq!(
            exact.held_points(),
            2_000,
            "a budget met exactly keeps both"
        );
        let a = c.merge("a", scan(10, 1.0), Some(0), 5.0, None, TEN).cloud;
        assert_eq!(a.scans, 1, "session a's scans were dropped for the budget");
        c.forget("b");
        c.forget("c");
        assert_eq!(c.held_points(), 10);
    }

    #[test]
    fn an_unplaced_dwell_goes_on_while_its_board_stays_and_ends_when_it_is_carried_off() {
        let c = DwellCache::default();
        // A board 4 m out on its mast, scanned at 10 Hz without a position.
        let scene = |board_x: f64| -> PointCloud {
            let p = (0..20)
                .map(|i| [board_x, 1.0 + 0.01 * i as f64, -1.0 + 0.05 * i as f64])
                .collect();
            PointCloud::new(p, None).unwrap()
        };
        for k in 0..3 {
            c.merge("s", scene(4.0), None, 0.1 * k as f64, None, TEN);
        }
        c.found(
            "s",
            Some(Board {
                centre_m: [4.0, 1.1, -0.5],
                points_per_scan: 20.0,
                size_m: 0.6,
            }),
        );
        let m = c.merge("s", scene(4.0), None, 0.3, None, TEN);
        assert_eq!(m.cloud.scans, 4, "the board is still there");
        let m = c.merge("s", scene(7.0), None, 0.4, None, TEN);
        assert_eq!(m.cloud.scans, 1, "the board was carried 3 m on");
        assert_eq!(m.scenery.dwells(), 1);
    }

    #[test]
    fn a_merged_cloud_holds_every_scan_s_points_and_counts_every_scan_s_no_returns() {
        // An organised scan keeps a NaN point for each beam with no return: fewer when the
        // hall's far door closes between two scans.
        let with_gaps = |n: usize, gaps: usize| {
            let mut p = vec![[3.0, 0.5, -0.2]; n];
            p.extend(vec![[f64::NAN; 3]; gaps]);
            PointCloud::new(p, None).unwrap()
        };
        let c = DwellCache::default();
        c.merge("s", with_gaps(50, 2), Some(0), 0.0, None, TEN);
        let m = c
            .merge("s", with_gaps(200, 1), Some(0), 0.1, None, TEN)
            .cloud;
        assert_eq!((m.scans, m.points.len(), m.dropped_non_finite), (2, 250, 3));
    }

    #[test]
    fn the_dwells_used_longest_ago_go_first() {
        // Sixteen bays of a depot in turn; the budget holds eight dwells of 1000 points.
        let c = DwellCache::new(8_500);
        let bays: Vec<String> = (0..16).map(|k| format!("bay-{k}")).collect();
        for (k, s) in bays.iter().enumerate() {
            c.merge(s, scan(1_000, 1.0), Some(0), k as f64, None, TEN);
        }
        assert_eq!(c.held_points(), 8_000);
        for s in &bays[8..] {
            let before = c.held_points();
            c.forget(s);
            assert_eq!(before - c.held_points(), 1_000, "{s} was used last");
        }
        assert_eq!(c.held_points(), 0);
    }

    #[test]
    fn a_restart_keeps_the_newest_scan_and_a_moved_board_is_not_still_there() {
        let c = DwellCache::default();
        for k in 0..4 {
            c.merge("s", scan(10, 1.0), Some(0), k as f64, None, TEN);
        }
        assert_eq!(c.held_points(), 40);
        c.restart("s");
        assert_eq!(c.held_points(), 10);
        assert_eq!(
            c.merge("s", scan(10, 1.0), Some(0), 5.0, None, TEN)
                .cloud
                .scans,
            2
        );
        let board = Board {
            centre_m: [5.0, 0.0, 0.0],
            points_per_scan: 8.0,
            size_m: 0.2,
        };
        let at = |x: f64, n: usize| vec![[x, 0.05, 0.02]; n];
        assert!(board.still_there(&at(5.0, 2)));
        assert!(!board.still_there(&at(5.0, 1)));
        assert!(
            !board.still_there(&at(6.0, 8)),
            "the board was carried 1 m on"
        );
    }

    #[test]
    fn a_board_left_of_the_sensor_and_below_it_is_still_there_and_not_at_its_mirror_place() {
        // A 0.5 m board on a 1.3 m tripod 6 m out and 2 m left, seen from a LiDAR 1.9 m up.
        let board = Board {
            centre_m: [6.0, 2.0, -0.6],
            points_per_scan: 40.0,
            size_m: 0.5,
        };
        let face = |y: f64, z: f64| -> Vec<[f64; 3]> {
            (0..40)
                .map(|i| {
                    let (u, v) = ((i % 8) as f64 / 7.0 - 0.5, (i / 8) as f64 / 4.0 - 0.5);
                    [6.0, y + 0.5 * u, z + 0.5 * v]
                })
                .collect()
        };
        assert!(board.still_there(&face(2.0, -0.6)));
        assert!(
            !board.still_there(&face(-2.0, -0.6)),
            "a board 2 m right of the sensor is another place"
        );
        assert!(
            !board.still_there(&face(2.0, 0.6)),
            "a face 1.2 m higher is another object"
        );
    }

    #[test]
    fn a_finished_dwell_with_its_board_found_becomes_the_scenery() {
        let c = DwellCache::default();
        // A backpack 6 m out; the board 4 m out at position 0.
        let scene = |board_x: f64| -> PointCloud {
            let mut p: Vec<[f64; 3]> = (0..20).map(|i| [6.0, 0.01 * i as f64, -1.0]).collect();
            p.extend((0..20).map(|i| [board_x, 1.0 + 0.01 * i as f64, -1.0]));
            PointCloud::new(p, None).unwrap()
        };
        for k in 0..3 {
            let m = c.merge("s", scene(4.0), Some(0), k as f64, None, TEN);
            assert!(m.scenery.is_empty(), "no dwell has ended yet");
        }
        let board = Board {
            centre_m: [4.0, 1.1, -1.0],
            points_per_scan: 20.0,
            size_m: 0.2,
        };
        c.found("s", Some(board));
        // The tag goes to position 1: position 0's dwell is the scenery, its board's place
        // left out.
        let m = c.merge("s", scene(8.0), Some(1), 3.0, None, TEN);
        assert_eq!(m.scenery.dwells(), 1);
        assert!(m.scenery.covers(&[6.0, 0.1, -1.0]));
        assert!(!m.scenery.covers(&[4.0, 1.1, -1.0]));
        assert_eq!(
            c.held_points(),
            40 + m.scenery.cells(),
            "cells count against the budget"
        );
        // Found at position 1, then carried on within it: the restart adds the earlier scans.
        c.found(
            "s",
            Some(Board {
                centre_m: [8.0, 1.1, -1.0],
                ..board
            }),
        );
        c.merge("s", scene(8.0), Some(1), 4.0, None, TEN);
        let s = c.restart("s");
        assert_eq!(s.dwells(), 2);
        assert!(
            !s.covers(&[4.0, 1.1, -1.0]),
            "neither dwell saw anything standing at 4 m"
        );
        assert!(s.covers(&[6.0, 0.1, -1.0]));
        // A dwell whose board was never found adds nothing.
        c.merge("s", scene(8.0), Some(2), 5.0, None, TEN);
        assert_eq!(c.scenery("s").dwells(), 2);
        c.forget("s");
        assert_eq!(c.held_points(), 0);
    }

    #[test]
    fn a_carried_mast_changes_the_scene_and_flickering_sparse_hits_do_not() {
        // A hall floor sampled at other azimuths in each scan, and a thin pole 11 m away whose
        // three rings (0.4 m apart) hit it in one scan and pass beside it in the next, or hit
        // it 0.2 m higher up.
        let floor = |phase: f64| -> Vec<[f64; 3]> {
            (0..400)
                .flat_map(|i| {
                    (0..40)
                        .map(move |j| [0.1 * i as f64 * 0.25 + phase, -2.0 + 0.1 * j as f64, -1.0])
                })
                .filter(|p| p[0] < 14.0)
                .collect()
        };
        let pole = |z0: Option<f64>| -> Vec<[f64; 3]> {
            z0.map_or(Vec::new(), |z0| {
                (0..3).map(|k| [11.0, 1.0, z0 + 0.4 * k as f64]).collect()
            })
        };
        let mast = |[x, y]: [f64; 2]| -> Vec<[f64; 3]> {
            (0..20).map(|k| [x, y, -1.0 + 0.05 * k as f64]).collect()
        };
        let scene = |phase: f64, z0: Option<f64>, at: [f64; 2]| {
            let mut p = floor(phase);
            p.extend(pole(z0));
            p.extend(mast(at));
            cells(&p)
        };
        let a = scene(0.0, Some(-0.5), [5.0, -1.1]);
        assert!(
            !scene_changed(&a, &scene(0.013, Some(-0.5), [5.0, -1.1])),
            "other azimuths, same scene"
        );
        assert!(
            !scene_changed(&a, &scene(0.0, Some(-0.3), [5.0, -1.1])),
            "the pole's hits moved up"
        );
        assert!(
            !scene_changed(&a, &scene(0.0, None, [5.0, -1.1])),
            "the pole was missed"
        );
        assert!(
            scene_changed(&a, &scene(0.0, Some(-0.5), [6.0, -1.1])),
            "the mast was carried 1 m on"
        );
        assert!(
            scene_changed(&a, &scene(0.0, Some(-0.5), [5.0, 0.9])),
            "the mast was carried 2 m to the side"
        );
    }

    #[test]
    fn a_board_one_ring_tall_carried_aside_changes_the_scene_and_range_noise_does_not() {
        // A 16-ring LiDAR 1 m above a hall floor seen out to 10 m: 2° between rings is 0.49 m
        // at 14 m, so a 0.5 m board there is one ring of points (0.05 m apart) and its mast two
        // single hits.
        let floor = |z: f64| -> Vec<[f64; 3]> {
            (0..80)
                .flat_map(|i| {
                    (0..40).map(move |j| [2.0 + 0.1 * i as f64, -2.0 + 0.1 * j as f64, z])
                })
                .collect()
        };
        let board = |y: f64| -> Vec<[f64; 3]> {
            let mut p: Vec<[f64; 3]> = (0..10)
                .map(|k| [14.0, y - 0.25 + 0.05 * k as f64, 0.3])
                .collect();
            p.extend([[14.0, y, -0.2], [14.0, y, -0.7]]);
            p
        };
        let scene = |z_floor: f64, y_board: f64| {
            let mut p = floor(z_floor);
            p.extend(board(y_board));
            cells(&p)
        };
        let a = scene(-1.0, 1.2);
        assert!(
            scene_changed(&a, &scene(-1.0, 2.2)),
            "the board was carried 1 m to the side"
        );
        // The floor lies on a cell boundary (z = −1.0 m): 1 cm of range noise moves every hit
        // into the cell below, or the one above.
        assert!(
            !scene_changed(&cells(&floor(-1.01)), &cells(&floor(-0.99))),
            "the floor read 2 cm apart"
        );
        assert!(!scene_changed(&a, &scene(-0.99, 1.2)), "the same scene");
    }
}
