//! Pairing when several tags stand in view at once.
//!
//! Each radar frame finds every configured tag (told apart by modulation frequency); each LiDAR
//! scan finds every board, unlabelled. A position holds one correspondence per tag. Which board
//! is which tag comes from what both sensors see at the same time: the tags' pairwise distances
//! and turning sense ([`associate::by_distances`]). Where the layout cannot tell (two tags, a
//! symmetric triangle), the extrinsic solved on the correspondences it could tell maps the tag
//! into the LiDAR frame and takes the one board near it ([`associate::by_extrinsic`]); with no
//! such extrinsic the correspondence keeps its radar side and says why it has no board.
//!
//! Explicit positions group each tag's sightings by `position`; the boards of a position are
//! the places its scans keep finding one. Unplaced uploads are cut into still segments per tag
//! (radar) and into tracks per board (LiDAR); wherever a set of tags and boards are still at
//! once, the distances match them, and a tag's segment takes the board it matched for longest.

use crate::calib::associate::{self, AssociationError};
use crate::calib::{Extrinsic, Pair, kabsch};
use crate::session::pairing::{
    ByPosition, Correspondence, Losses, Matched, MatchedBy, PairingSource, Segment, SideAggregate,
    aggregate_sightings, attribute_losses, kept, median, segments, stable, streams,
};
use crate::store::model::{DetectionRecord, PairingConfig, Sighting};
use std::collections::HashMap;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn centre(pts: &[[f64; 2]]) -> [f64; 2] {
    [
        median(pts.iter().map(|p| p[0]).collect()),
        median(pts.iter().map(|p| p[1]).collect()),
    ]
}

/// Every correspondence of a session whose radar config holds `tags` tags: explicit positions
/// first, then automatic ones in time order (numbered from after the largest explicit one).
pub(crate) fn pair(
    by_pos: ByPosition,
    unplaced: &[&DetectionRecord],
    cfg: &PairingConfig,
    tags: usize,
    losses: &mut Losses,
) -> Vec<Correspondence> {
    let mut placed: Vec<Placed> = by_pos
        .into_iter()
        .map(|(position, (r, l, lost))| Placed::new(position, &r, &l, lost, cfg, tags))
        .collect();
    let (all_radar, all_lidar) = streams(unplaced);
    let mut auto = Automatic::new(&kept(&all_radar), &kept(&all_lidar), cfg, tags);
    // The extrinsic of what the distances matched, for what they could not.
    let matched: Vec<Pair> = placed
        .iter()
        .flat_map(Placed::pairs)
        .chain(auto.pairs())
        .collect();
    // Too few matched tags for the extrinsic is said too: it tells the station what to add.
    let unresolved = placed.iter().any(Placed::unresolved) || auto.unresolved();
    if unresolved {
        match kabsch::kabsch(&matched) {
            Ok(e) => {
                for p in &mut placed {
                    p.by_extrinsic(&e, cfg.association_gate_m);
                }
                auto.by_extrinsic(&e, cfg.association_gate_m);
            }
            Err(e) => {
                let why = format!("no extrinsic from the matched positions: {e}");
                for p in &mut placed {
                    p.note(&why);
                }
                auto.note(&why);
            }
        }
    }
    let mut out: Vec<Correspondence> = placed.into_iter().flat_map(Placed::finish).collect();
    let next = out.iter().map(|c| c.position + 1).max().unwrap_or(0);
    let mut found = auto.finish();
    attribute_losses(&mut found, &all_radar, &all_lidar, cfg, losses);
    out.extend(number(found, next));
    out
}

/// Automatic correspondences (sorted by their span) numbered by placement: a correspondence
/// joins the placement before it when their times overlap and it holds no other of its tag.
fn number(found: Vec<(Correspondence, [f64; 2])>, first: i64) -> Vec<Correspondence> {
    let mut out = Vec::with_capacity(found.len());
    let mut group: Option<(f64, Vec<usize>)> = None;
    let mut position = first - 1;
    for (mut c, span) in found {
        let joins = group
            .as_ref()
            .is_some_and(|(end, tags)| span[0] < *end && !tags.contains(&c.tag));
        if joins {
            if let Some((end, tags)) = group.as_mut() {
                *end = end.max(span[1]);
                tags.push(c.tag);
            }
        } else {
            position += 1;
            group = Some((span[1], vec![c.tag]));
        }
        c.position = position;
        out.push(c);
    }
    out
}

/// Groups sightings of unlabelled boards by place: each joins the nearest group whose centre
/// lies within `tolerance_m`. Groups found in fewer than half as many uploads as the most
/// found are a distractor's flicker, not a board that stood there.
fn board_groups<'a>(sightings: &[Sighting<'a>], tolerance_m: f64) -> Vec<Vec<Sighting<'a>>> {
    let mut groups: Vec<Vec<Sighting>> = Vec::new();
    for s in sightings {
        let near = groups
            .iter()
            .enumerate()
            .map(|(k, g)| {
                let pts: Vec<[f64; 2]> = g.iter().map(|q| q.xy_m).collect();
                (k, dist(centre(&pts), s.xy_m))
            })
            .filter(|&(_, d)| d <= tolerance_m)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match near {
            Some((k, _)) => groups[k].push(*s),
            None => groups.push(vec![*s]),
        }
    }
    let most = groups.iter().map(Vec::len).max().unwrap_or(0);
    groups.retain(|g| 2 * g.len() >= most);
    groups
}

fn xy(a: &SideAggregate) -> [f64; 2] {
    [a.x_m, a.y_m]
}

/// One explicit position: each tag's radar aggregate, the boards' aggregates, and which board
/// is which tag.
struct Placed {
    position: i64,
    lost: crate::session::pairing::LostCounts,
    radar: Vec<Option<SideAggregate>>,
    boards: Vec<SideAggregate>,
    /// tag → (board, how matched)
    matched: Vec<Option<(usize, Matched)>>,
    /// Why the tags without a board have none.
    problem: Option<String>,
}

impl Placed {
    fn new(
        position: i64,
        radar: &[&DetectionRecord],
        lidar: &[&DetectionRecord],
        lost: crate::session::pairing::LostCounts,
        cfg: &PairingConfig,
        tags: usize,
    ) -> Placed {
        let sightings: Vec<Sighting> = radar.iter().flat_map(|r| r.detail.sightings()).collect();
        let radar_aggs: Vec<Option<SideAggregate>> = (0..tags)
            .map(|t| {
                let mine: Vec<Sighting> = sightings
                    .iter()
                    .filter(|s| s.tag == Some(t))
                    .copied()
                    .collect();
                aggregate_sightings(radar.len(), &mine)
            })
            .collect();
        let boards: Vec<Sighting> = lidar.iter().flat_map(|r| r.detail.sightings()).collect();
        let boards: Vec<SideAggregate> = board_groups(&boards, cfg.still_tolerance_m)
            .iter()
            .filter_map(|g| aggregate_sightings(lidar.len(), g))
            .collect();
        let mut p = Placed {
            position,
            lost,
            matched: vec![None; tags],
            radar: radar_aggs,
            boards,
            problem: None,
        };
        p.by_distances(cfg.association_tolerance_m);
        p
    }

    fn found_tags(&self) -> Vec<(usize, [f64; 2])> {
        self.radar
            .iter()
            .enumerate()
            .filter_map(|(t, a)| a.as_ref().map(|a| (t, xy(a))))
            .collect()
    }

    fn by_distances(&mut self, tolerance_m: f64) {
        let tags = self.found_tags();
        if tags.is_empty() || self.boards.is_empty() {
            return;
        }
        let radar: Vec<[f64; 2]> = tags.iter().map(|t| t.1).collect();
        let lidar: Vec<[f64; 2]> = self.boards.iter().map(xy).collect();
        match associate::by_distances(&radar, &lidar, tolerance_m) {
            Ok(a) => {
                for m in a.matches {
                    self.matched[tags[m.tag].0] = Some((
                        m.board,
                        Matched {
                            by: MatchedBy::Distances,
                            worst_m: a.worst_m,
                        },
                    ));
                }
            }
            Err(e) => self.problem = Some(e.to_string()),
        }
    }

    fn unresolved(&self) -> bool {
        !self.boards.is_empty()
            && self
                .found_tags()
                .iter()
                .any(|(t, _)| self.matched[*t].is_none())
    }

    fn pairs(&self) -> Vec<Pair> {
        self.matched
            .iter()
            .enumerate()
            .filter_map(|(t, m)| {
                let (b, _) = m.as_ref()?;
                Some(Pair {
                    radar: xy(self.radar[t].as_ref()?),
                    lidar: xy(&self.boards[*b]),
                })
            })
            .collect()
    }

    fn by_extrinsic(&mut self, e: &Extrinsic, gate_m: f64) {
        if !self.unresolved() {
            return;
        }
        let tags: Vec<(usize, [f64; 2])> = self
            .found_tags()
            .into_iter()
            .filter(|(t, _)| self.matched[*t].is_none())
            .collect();
        let taken: Vec<usize> = self.matched.iter().flatten().map(|m| m.0).collect();
        let free: Vec<usize> = (0..self.boards.len())
            .filter(|b| !taken.contains(b))
            .collect();
        let radar: Vec<[f64; 2]> = tags.iter().map(|t| t.1).collect();
        let lidar: Vec<[f64; 2]> = free.iter().map(|&b| xy(&self.boards[b])).collect();
        match associate::by_extrinsic(&radar, &lidar, e, gate_m) {
            Ok(a) => {
                for m in a.matches {
                    let d = dist(e.apply(radar[m.tag]), lidar[m.board]);
                    self.matched[tags[m.tag].0] = Some((
                        free[m.board],
                        Matched {
                            by: MatchedBy::Extrinsic,
                            worst_m: d,
                        },
                    ));
                }
            }
            Err(err) => self.note(&format!(
                "by the extrinsic of the other positions: {}",
                gate_reason(&err, &tags)
            )),
        }
    }

    fn note(&mut self, what: &str) {
        if self.unresolved() {
            append_problem(&mut self.problem, what);
        }
    }

    fn finish(self) -> Vec<Correspondence> {
        let base = Correspondence {
            position: self.position,
            tag: 0,
            source: PairingSource::Explicit,
            radar: None,
            lidar: None,
            lost: self.lost,
            excluded: false,
            matched: None,
            unmatched: None,
            t_start_s: None,
            t_end_s: None,
            stop_id: None,
        };
        let mut out: Vec<Correspondence> = Vec::new();
        for (t, radar) in self.radar.iter().enumerate() {
            let Some(radar) = radar else { continue };
            let m = self.matched[t].clone();
            out.push(Correspondence {
                tag: t,
                radar: Some(radar.clone()),
                lidar: m.as_ref().map(|(b, _)| self.boards[*b].clone()),
                unmatched: match (&m, self.boards.is_empty()) {
                    (Some(_), _) => None,
                    (None, true) => None,
                    (None, false) => self.problem.clone(),
                },
                matched: m.map(|(_, how)| how),
                ..base.clone()
            });
        }
        if out.is_empty() {
            // No tag found here: the position still shows what the LiDAR saw and what was lost.
            out.push(Correspondence {
                lidar: self.boards.first().cloned(),
                ..base
            });
        }
        out
    }
}

/// A tag's reason, named by the config's index rather than the list's.
fn gate_reason(e: &AssociationError, tags: &[(usize, [f64; 2])]) -> String {
    match e {
        AssociationError::Gate {
            tag,
            boards,
            gate_m,
        } => format!(
            "tag {}: {boards} unmatched boards within {gate_m} m of where it maps",
            tags.get(*tag).map_or(*tag, |t| t.0)
        ),
        other => other.to_string(),
    }
}

/// A tag's still segment in the radar stream.
struct RadarSegment {
    tag: usize,
    seg: Segment,
    /// The board track it matched, with how.
    board: Option<(usize, Matched)>,
    problem: Option<String>,
}

/// Unplaced uploads: still segments per tag, tracks per board, and their matches.
struct Automatic<'d> {
    radar: Vec<(f64, &'d DetectionRecord)>,
    lidar: Vec<(f64, &'d DetectionRecord)>,
    segments: Vec<RadarSegment>,
    tracks: Vec<Segment>,
    cfg: PairingConfig,
}

/// Cuts the boards' sightings, scan by scan, into tracks: each sighting continues the nearest
/// open track within `still_tolerance_m` (one sighting per track and scan), and a track that
/// `break_frames` consecutive scans miss ends. A track is a board standing still somewhere.
fn board_tracks(lidar: &[(f64, &DetectionRecord)], cfg: &PairingConfig) -> Vec<Segment> {
    struct Track {
        pts: Vec<(f64, [f64; 2])>,
        missed: usize,
    }
    let close = |t: Track| {
        let xy: Vec<[f64; 2]> = t.pts.iter().map(|p| p.1).collect();
        Segment {
            t_start_s: t.pts[0].0,
            t_end_s: t.pts[t.pts.len() - 1].0,
            centre_m: centre(&xy),
            members: t.pts.len(),
        }
    };
    let mut open: Vec<Track> = Vec::new();
    let mut done: Vec<Track> = Vec::new();
    for &(t, d) in lidar {
        let mut used = vec![false; open.len()];
        for s in d.detail.sightings() {
            let near = open
                .iter()
                .enumerate()
                .filter(|(k, _)| !used[*k])
                .map(|(k, tr)| {
                    let xy: Vec<[f64; 2]> = tr.pts.iter().map(|p| p.1).collect();
                    (k, dist(centre(&xy), s.xy_m))
                })
                .filter(|&(_, d)| d <= cfg.still_tolerance_m)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match near {
                Some((k, _)) => {
                    used[k] = true;
                    open[k].pts.push((t, s.xy_m));
                    open[k].missed = 0;
                }
                None => {
                    open.push(Track {
                        pts: vec![(t, s.xy_m)],
                        missed: 0,
                    });
                    used.push(true);
                }
            }
        }
        let mut still = Vec::with_capacity(open.len());
        for (k, mut tr) in open.into_iter().enumerate() {
            if !used[k] {
                tr.missed += 1;
            }
            if tr.missed >= cfg.break_frames {
                done.push(tr);
            } else {
                still.push(tr);
            }
        }
        open = still;
    }
    done.extend(open);
    done.sort_by(|a, b| a.pts[0].0.total_cmp(&b.pts[0].0));
    // A board missed by a few scans in a row (a dark pass, a person walking by) ends its track;
    // the next one at the same place within the merge window is the same stop.
    let mut merged: Vec<Track> = Vec::new();
    for tr in done {
        let xy: Vec<[f64; 2]> = tr.pts.iter().map(|p| p.1).collect();
        let (c, start) = (centre(&xy), tr.pts[0].0);
        let same = merged.iter_mut().rev().find(|m| {
            let end = m.pts[m.pts.len() - 1].0;
            let mxy: Vec<[f64; 2]> = m.pts.iter().map(|p| p.1).collect();
            end <= start
                && start - end <= cfg.lidar_merge_window_s
                && dist(centre(&mxy), c) <= cfg.still_tolerance_m
        });
        match same {
            Some(m) => m.pts.extend(tr.pts),
            None => merged.push(tr),
        }
    }
    let mut out: Vec<Segment> = merged.into_iter().map(close).collect();
    out.sort_by(|a, b| a.t_start_s.total_cmp(&b.t_start_s));
    out
}

fn overlap(a: &Segment, b: &Segment) -> f64 {
    a.t_end_s.min(b.t_end_s) - a.t_start_s.max(b.t_start_s)
}

impl<'d> Automatic<'d> {
    fn new(
        radar: &[(f64, &'d DetectionRecord)],
        lidar: &[(f64, &'d DetectionRecord)],
        cfg: &PairingConfig,
        tags: usize,
    ) -> Automatic<'d> {
        let mut segs: Vec<RadarSegment> = Vec::new();
        for tag in 0..tags {
            let pts: Vec<(f64, [f64; 2])> = radar
                .iter()
                .flat_map(|(t, d)| {
                    d.detail
                        .sightings()
                        .into_iter()
                        .filter(|s| s.tag == Some(tag))
                        .map(|s| (*t, s.xy_m))
                        .collect::<Vec<_>>()
                })
                .collect();
            segs.extend(
                segments(&pts, cfg)
                    .into_iter()
                    .filter(|s| stable(s, cfg))
                    .map(|seg| RadarSegment {
                        tag,
                        seg,
                        board: None,
                        problem: None,
                    }),
            );
        }
        let tracks: Vec<Segment> = board_tracks(lidar, cfg)
            .into_iter()
            .filter(|s| stable(s, cfg))
            .collect();
        let mut a = Automatic {
            radar: radar.to_vec(),
            lidar: lidar.to_vec(),
            segments: segs,
            tracks,
            cfg: cfg.clone(),
        };
        a.by_distances();
        a
    }

    /// Matches wherever the set of still tags and still boards stays the same: each such span
    /// is one distance match, and a segment takes the track it matched for longest (a track
    /// another segment of overlapping time took for longer is not taken twice).
    fn by_distances(&mut self) {
        let mut bounds: Vec<f64> = self
            .segments
            .iter()
            .map(|s| &s.seg)
            .chain(&self.tracks)
            .flat_map(|s| [s.t_start_s, s.t_end_s])
            .collect();
        bounds.sort_by(f64::total_cmp);
        bounds.dedup();
        let active = |s: &Segment, a: f64, b: f64| s.t_start_s <= a + 1e-9 && s.t_end_s >= b - 1e-9;
        // (segment, track) → (time matched, worst mismatch)
        let mut votes: HashMap<(usize, usize), (f64, f64)> = HashMap::new();
        for w in bounds.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b <= a {
                continue;
            }
            let rs: Vec<usize> = (0..self.segments.len())
                .filter(|&i| active(&self.segments[i].seg, a, b))
                .collect();
            let ls: Vec<usize> = (0..self.tracks.len())
                .filter(|&j| active(&self.tracks[j], a, b))
                .collect();
            if rs.is_empty() || ls.is_empty() {
                continue;
            }
            let radar: Vec<[f64; 2]> = rs.iter().map(|&i| self.segments[i].seg.centre_m).collect();
            let lidar: Vec<[f64; 2]> = ls.iter().map(|&j| self.tracks[j].centre_m).collect();
            match associate::by_distances(&radar, &lidar, self.cfg.association_tolerance_m) {
                Ok(m) => {
                    for x in m.matches {
                        let v = votes.entry((rs[x.tag], ls[x.board])).or_insert((0.0, 0.0));
                        v.0 += b - a;
                        v.1 = v.1.max(m.worst_m);
                    }
                }
                Err(e) => {
                    for &i in &rs {
                        self.segments[i].problem = Some(e.to_string());
                    }
                }
            }
        }
        let mut ranked: Vec<((usize, usize), (f64, f64))> = votes.into_iter().collect();
        ranked.sort_by(|a, b| b.1.0.total_cmp(&a.1.0).then(a.0.cmp(&b.0)));
        for ((i, j), (_, worst)) in ranked {
            if self.segments[i].board.is_some() || self.taken(i, j) {
                continue;
            }
            self.segments[i].board = Some((
                j,
                Matched {
                    by: MatchedBy::Distances,
                    worst_m: worst,
                },
            ));
        }
    }

    /// Whether another segment overlapping segment `i` in time already took track `j`.
    fn taken(&self, i: usize, j: usize) -> bool {
        self.segments.iter().enumerate().any(|(k, s)| {
            k != i
                && s.board.as_ref().is_some_and(|b| b.0 == j)
                && overlap(&s.seg, &self.segments[i].seg) > 0.0
        })
    }

    fn unresolved(&self) -> bool {
        self.segments.iter().any(|s| s.board.is_none())
    }

    /// Adds `what` to the reason of each segment the distances could not match (not to one
    /// that no board stood still with: the extrinsic would not have helped it).
    fn note(&mut self, what: &str) {
        for s in &mut self.segments {
            if s.board.is_none() && s.problem.is_some() {
                append_problem(&mut s.problem, what);
            }
        }
    }

    /// The segments' centres with their tracks', as the extrinsic's pairs.
    fn pairs(&self) -> Vec<Pair> {
        self.segments
            .iter()
            .filter_map(|s| {
                let (j, _) = s.board.as_ref()?;
                Some(Pair {
                    radar: s.seg.centre_m,
                    lidar: self.tracks[*j].centre_m,
                })
            })
            .collect()
    }

    fn by_extrinsic(&mut self, e: &Extrinsic, gate_m: f64) {
        for i in 0..self.segments.len() {
            if self.segments[i].board.is_some() {
                continue;
            }
            let seg = self.segments[i].seg.clone();
            let free: Vec<usize> = (0..self.tracks.len())
                .filter(|&j| overlap(&seg, &self.tracks[j]) > 0.0 && !self.taken(i, j))
                .collect();
            let lidar: Vec<[f64; 2]> = free.iter().map(|&j| self.tracks[j].centre_m).collect();
            match associate::by_extrinsic(&[seg.centre_m], &lidar, e, gate_m) {
                Ok(a) => {
                    let j = free[a.matches[0].board];
                    self.segments[i].board = Some((
                        j,
                        Matched {
                            by: MatchedBy::Extrinsic,
                            worst_m: a.worst_m,
                        },
                    ));
                }
                Err(err) => {
                    let s = &mut self.segments[i];
                    let why = gate_reason(&err, &[(s.tag, seg.centre_m)]);
                    append_problem(
                        &mut s.problem,
                        &format!("by the extrinsic of the other positions: {why}"),
                    );
                }
            }
        }
    }

    /// The sightings of one fiducial near `at` in the uploads of `stream` within `[t0, t1]`,
    /// and how many uploads that span holds.
    fn within<'s>(
        stream: &'s [(f64, &'d DetectionRecord)],
        (t0, t1): (f64, f64),
        at: [f64; 2],
        tag: Option<usize>,
        tolerance_m: f64,
    ) -> (usize, Vec<Sighting<'d>>, Vec<i64>) {
        let mut frames = 0;
        let mut found = Vec::new();
        let mut ids = Vec::new();
        for &(t, d) in stream {
            // Both ends of the span are some sensor's frame times: keep the frame at an end
            // despite rounding in the client's timestamps.
            if t < t0 - 1e-6 || t > t1 + 1e-6 {
                continue;
            }
            frames += 1;
            let best = d
                .detail
                .sightings()
                .into_iter()
                .filter(|s| s.tag == tag && dist(s.xy_m, at) <= tolerance_m)
                .min_by(|a, b| dist(a.xy_m, at).total_cmp(&dist(b.xy_m, at)));
            if let Some(s) = best {
                found.push(s);
                ids.push(d.id);
            }
        }
        (frames, found, ids)
    }

    /// Each segment's correspondence with the span its stop covers: with its track when
    /// matched and both were still together for `dwell_s` with `min_frames` each, else its
    /// radar side alone saying why.
    fn finish(self) -> Vec<(Correspondence, [f64; 2])> {
        let cfg = &self.cfg;
        let tol = cfg.still_tolerance_m;
        let mut out = Vec::new();
        for s in &self.segments {
            let seg = &s.seg;
            let alone = |why: Option<String>| {
                let (frames, found, ids) = Self::within(
                    &self.radar,
                    (seg.t_start_s, seg.t_end_s),
                    seg.centre_m,
                    Some(s.tag),
                    tol,
                );
                (
                    Correspondence {
                        position: 0,
                        tag: s.tag,
                        source: PairingSource::Automatic,
                        radar: aggregate_sightings(frames, &found),
                        lidar: None,
                        lost: Default::default(),
                        excluded: false,
                        matched: None,
                        unmatched: why,
                        t_start_s: Some(seg.t_start_s),
                        t_end_s: Some(seg.t_end_s),
                        stop_id: ids.iter().min().copied(),
                    },
                    [seg.t_start_s, seg.t_end_s],
                )
            };
            let Some((j, how)) = &s.board else {
                let why = s
                    .problem
                    .clone()
                    .unwrap_or_else(|| "no board stood still at the same time".into());
                out.push(alone(Some(why)));
                continue;
            };
            let track = &self.tracks[*j];
            let (t0, t1) = (
                seg.t_start_s.max(track.t_start_s),
                seg.t_end_s.min(track.t_end_s),
            );
            let (rf, rfound, rids) =
                Self::within(&self.radar, (t0, t1), seg.centre_m, Some(s.tag), tol);
            let (lf, lfound, lids) = Self::within(&self.lidar, (t0, t1), track.centre_m, None, tol);
            let (ra, la) = (
                aggregate_sightings(rf, &rfound),
                aggregate_sightings(lf, &lfound),
            );
            let enough =
                |a: &Option<SideAggregate>| a.as_ref().is_some_and(|a| a.found >= cfg.min_frames);
            if t1 - t0 < cfg.dwell_s || !enough(&ra) || !enough(&la) {
                out.push(alone(Some(format!(
                    "its board was still with it for {:.2} s with {} and {} found detections \
                     (pairing.dwell_s {} s, pairing.min_frames {})",
                    (t1 - t0).max(0.0),
                    ra.as_ref().map_or(0, |a| a.found),
                    la.as_ref().map_or(0, |a| a.found),
                    cfg.dwell_s,
                    cfg.min_frames
                ))));
                continue;
            }
            out.push((
                Correspondence {
                    position: 0,
                    tag: s.tag,
                    source: PairingSource::Automatic,
                    radar: ra,
                    lidar: la,
                    lost: Default::default(),
                    excluded: false,
                    matched: Some(how.clone()),
                    unmatched: None,
                    t_start_s: Some(t0),
                    t_end_s: Some(t1),
                    stop_id: rids.iter().chain(&lids).min().copied(),
                },
                [
                    seg.t_start_s.min(track.t_start_s),
                    seg.t_end_s.max(track.t_end_s),
                ],
            ));
        }
        out
    }
}

/// `what` after a problem already stated ("first; then").
fn append_problem(problem: &mut Option<String>, what: &str) {
    *problem = Some(match problem.take() {
        Some(p) => format!("{p}; {what}"),
        None => what.to_string(),
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::LidarDetection;
    use crate::radar::TagOutcome;
    use crate::session::pairing::pair as pair_all;
    use crate::store::model::{
        DetectionDetail, FrameMeta, LidarBoards, Override, RadarTags, Sensor,
    };
    use rand::{Rng, SeedableRng};

    /// The LiDAR from the radar: p_L = R p_R + t.
    const E: Extrinsic = Extrinsic {
        x_m: 1.9,
        y_m: -0.3,
        yaw_rad: 0.12,
    };

    /// Tag t at placement p in the radar frame: scalene triangles over the field of view.
    fn place(p: usize, t: usize) -> [f64; 2] {
        let (r, a) = ([3.0, 7.0, 11.5][t], [-30.0f64, 0.0, 30.0][(t + p) % 3]);
        let a = (a + 7.0 * p as f64).to_radians();
        [r * a.cos(), r * a.sin()]
    }

    /// A frame's outcome for a tag that was not there: nothing rose above the threshold.
    fn tag_not_found() -> TagOutcome {
        TagOutcome::NotFound(crate::radar::tag::NotFound::NothingAboveThreshold {
            peak_db: 3.0,
            threshold_db: 12.0,
        })
    }

    fn board(xy: [f64; 2]) -> LidarDetection {
        crate::session::pairing::tests::board_at(xy[0], xy[1], 1)
    }

    fn record(
        id: i64,
        sensor: Sensor,
        t: f64,
        position: Option<i64>,
        detail: DetectionDetail,
    ) -> DetectionRecord {
        DetectionRecord {
            id,
            session_id: "s".into(),
            sensor,
            position,
            timestamp_s: Some(t),
            received_at_s: 1e9 + id as f64,
            xy_m: None,
            detail,
            frame: FrameMeta::default(),
            idempotency_key: None,
        }
    }

    /// Uploads of a station: per placement, `frames` radar frames and LiDAR scans over `still_s`
    /// (10 Hz each), `tags` tags standing still; the boards listed in a random order per scan,
    /// with 3 mm radar and 8 mm LiDAR noise; then `move_s` with nothing still.
    struct Walk {
        rng: rand_pcg::Pcg64,
        out: Vec<DetectionRecord>,
        t: f64,
    }

    impl Walk {
        fn new(seed: u64) -> Walk {
            Walk {
                rng: rand_pcg::Pcg64::seed_from_u64(seed),
                out: Vec::new(),
                t: 100.0,
            }
        }

        fn noisy(&mut self, p: [f64; 2], s: f64) -> [f64; 2] {
            [
                p[0] + s * self.rng.random_range(-1.7..1.7),
                p[1] + s * self.rng.random_range(-1.7..1.7),
            ]
        }

        fn placement(
            &mut self,
            p: usize,
            tags: &[usize],
            position: Option<i64>,
            still_s: f64,
            extra: Option<[f64; 2]>,
        ) {
            let n = (still_s * 10.0) as usize;
            for k in 0..n {
                let id = self.out.len() as i64 + 1;
                let outcomes: Vec<TagOutcome> = (0..3)
                    .map(|t| {
                        if tags.contains(&t) {
                            let q = self.noisy(place(p, t), 0.003);
                            crate::session::pairing::tests::tag_found(q)
                        } else {
                            tag_not_found()
                        }
                    })
                    .collect();
                let t = self.t + k as f64 * 0.1;
                self.out.push(record(
                    id,
                    Sensor::Radar,
                    t,
                    position,
                    DetectionDetail::RadarTags(RadarTags { tags: outcomes }),
                ));
                let mut boards: Vec<LidarDetection> = tags
                    .iter()
                    .map(|&t| {
                        let q = E.apply(place(p, t));
                        board(self.noisy(q, 0.008))
                    })
                    .collect();
                // A distractor seen as a board in one scan of five.
                if let Some(x) = extra
                    && k % 5 == 0
                {
                    boards.push(board(x));
                }
                let turn = self.rng.random_range(0..boards.len().max(1));
                boards.rotate_left(turn);
                if self.rng.random_bool(0.5) {
                    boards.reverse();
                }
                self.out.push(record(
                    id + 1,
                    Sensor::Lidar,
                    t + 0.03,
                    position,
                    DetectionDetail::LidarBoards(LidarBoards { boards }),
                ));
            }
            self.t += still_s;
        }

        fn carry(&mut self, move_s: f64) {
            self.t += move_s;
        }
    }

    fn cfg() -> PairingConfig {
        PairingConfig::default()
    }

    /// Every matched correspondence's board is where the truth puts its tag.
    fn check_boards(c: &[Correspondence]) {
        for k in c {
            if let (Some(r), Some(l)) = (&k.radar, &k.lidar) {
                let mapped = E.apply([r.x_m, r.y_m]);
                // 8 mm LiDAR and 3 mm radar noise (uniform, σ ≈ 5.6 and 2.1 mm) over ≥ 20
                // uploads: a medians' error of a few mm; a wrong board is ≥ 2 m off.
                assert!(
                    dist(mapped, [l.x_m, l.y_m]) < 0.02,
                    "position {} tag {}: board {:?}, tag maps to {mapped:?}",
                    k.position,
                    k.tag,
                    [l.x_m, l.y_m]
                );
            }
        }
    }

    #[test]
    fn explicit_positions_of_three_tags_match_by_distances() {
        let mut w = Walk::new(1);
        for p in 0..3 {
            w.placement(p, &[0, 1, 2], Some(p as i64), 2.0, Some([4.0, 4.0]));
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 9, "{c:#?}");
        for (k, x) in c.iter().enumerate() {
            assert_eq!((x.position, x.tag), ((k / 3) as i64, k % 3));
            assert_eq!(x.matched.as_ref().map(|m| m.by), Some(MatchedBy::Distances));
            assert!(x.unmatched.is_none());
            assert_eq!(x.radar.as_ref().unwrap().found, 20);
            assert_eq!(x.lidar.as_ref().unwrap().found, 20);
        }
        check_boards(&c);
    }

    #[test]
    fn two_tags_alone_are_ambiguous_and_the_extrinsic_of_three_resolves_them() {
        let mut w = Walk::new(2);
        w.placement(0, &[0, 2], Some(0), 2.0, None);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 2);
        for x in &c {
            assert!(x.lidar.is_none());
            let why = x.unmatched.as_deref().unwrap();
            assert!(
                why.contains("assignments keep the tags' distances"),
                "{why}"
            );
            // Nothing matched yet to solve an extrinsic from: the station learns what it lacks.
            assert!(
                why.ends_with(
                    "; no extrinsic from the matched positions: 0 correspondence(s): at least 3 are needed"
                ),
                "{why}"
            );
        }
        // Two placements of three tags give the extrinsic; the two-tag one follows from it.
        w.placement(1, &[0, 1, 2], Some(1), 2.0, None);
        w.placement(2, &[0, 1, 2], Some(2), 2.0, None);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 8);
        for x in c.iter().filter(|x| x.position == 0) {
            assert_eq!(
                x.matched.as_ref().map(|m| m.by),
                Some(MatchedBy::Extrinsic),
                "{x:#?}"
            );
            assert!(x.matched.as_ref().unwrap().worst_m < 0.02);
        }
        check_boards(&c);
    }

    /// A placement whose board for one tag the LiDAR never saw: once the other placements
    /// give the extrinsic, the gate finds no board where that tag maps, and the reason names
    /// the tag by its index in the config (2), not by its place among the unmatched ones.
    #[test]
    fn a_board_missing_where_the_extrinsic_maps_its_tag_is_named_by_the_tag() {
        let mut w = Walk::new(4);
        w.placement(1, &[0, 1, 2], Some(1), 2.0, None);
        w.placement(2, &[0, 1, 2], Some(2), 2.0, None);
        w.placement(3, &[0, 2], Some(3), 2.0, None);
        let gone = E.apply(place(3, 2));
        for r in w.out.iter_mut().filter(|r| r.position == Some(3)) {
            if let DetectionDetail::LidarBoards(b) = &mut r.detail {
                b.boards.retain(|d| dist([d.x_m, d.y_m], gone) > 0.5);
                assert_eq!(b.boards.len(), 1);
            }
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        let x = c
            .iter()
            .find(|x| (x.position, x.tag) == (3, 2))
            .unwrap_or_else(|| panic!("{c:#?}"));
        assert!(x.lidar.is_none(), "{x:#?}");
        let why = x.unmatched.as_deref().unwrap();
        assert!(
            why.contains(&format!(
                "by the extrinsic of the other positions: tag 2: 0 unmatched boards within {} m of where it maps",
                cfg().association_gate_m
            )),
            "{why}"
        );
    }

    #[test]
    fn a_walk_without_positions_pairs_every_tag_at_every_stop() {
        let mut w = Walk::new(3);
        for p in 0..3 {
            w.placement(p, &[0, 1, 2], None, 3.0, Some([4.0, 4.0]));
            w.carry(2.0);
        }
        let (c, losses) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(losses, Losses::default());
        assert_eq!(c.len(), 9, "{c:#?}");
        let mut keys: Vec<(i64, usize)> = c.iter().map(|x| (x.position, x.tag)).collect();
        keys.sort();
        assert_eq!(
            keys,
            (0..9).map(|k| ((k / 3) as i64, k % 3)).collect::<Vec<_>>()
        );
        for x in &c {
            assert_eq!(x.source, PairingSource::Automatic);
            assert_eq!(
                x.matched.as_ref().map(|m| m.by),
                Some(MatchedBy::Distances),
                "{x:#?}"
            );
            let (r, l) = (x.radar.as_ref().unwrap(), x.lidar.as_ref().unwrap());
            // The whole 3 s still, less the frames before each stream's segment is stable.
            assert!(r.found >= 25 && l.found >= 25, "{} {}", r.found, l.found);
            // The radar and its board truly of the same place (placement = position here).
            let p = x.position as usize;
            assert!(dist([r.x_m, r.y_m], place(p, x.tag)) < 0.01);
        }
        check_boards(&c);
    }

    #[test]
    fn one_tag_of_a_position_is_excluded_alone() {
        let mut w = Walk::new(4);
        for p in 0..3 {
            w.placement(p, &[0, 1, 2], Some(p as i64), 1.0, None);
        }
        let (c, _) = pair_all(
            &w.out,
            &[(1, 2, Override::Excluded), (2, 0, Override::Dropped)],
            &cfg(),
            3,
        );
        assert_eq!(c.len(), 8);
        let excluded: Vec<(i64, usize)> = c
            .iter()
            .filter(|x| x.excluded)
            .map(|x| (x.position, x.tag))
            .collect();
        assert_eq!(excluded, vec![(1, 2)]);
        assert!(!c.iter().any(|x| (x.position, x.tag) == (2, 0)));
    }

    fn lidar_stream(out: &[DetectionRecord]) -> Vec<(f64, &DetectionRecord)> {
        out.iter()
            .filter(|d| d.sensor == Sensor::Lidar)
            .map(|d| (d.timestamp_s.unwrap(), d))
            .collect()
    }

    /// Takes the board at `at` out of the LiDAR scans numbered `scans` (someone in front of it).
    fn hide_board(out: &mut [DetectionRecord], at: [f64; 2], scans: std::ops::Range<usize>) {
        for (scan, d) in out
            .iter_mut()
            .filter(|d| d.sensor == Sensor::Lidar)
            .enumerate()
        {
            if scans.contains(&scan)
                && let DetectionDetail::LidarBoards(b) = &mut d.detail
            {
                b.boards.retain(|q| dist([q.x_m, q.y_m], at) > 0.1);
            }
        }
    }

    /// Someone stood in front of tag 1's board for the first half of a placed position's 20
    /// scans: seen in half of them it is a board that stood there, not a flicker, and pairs.
    #[test]
    fn a_board_hidden_for_half_a_position_still_pairs_with_its_tag() {
        let mut w = Walk::new(14);
        w.placement(0, &[0, 1, 2], Some(0), 2.0, None);
        hide_board(&mut w.out, E.apply(place(0, 1)), 0..10);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 3, "{c:#?}");
        for x in &c {
            assert_eq!(x.matched.as_ref().map(|m| m.by), Some(MatchedBy::Distances));
            let want = if x.tag == 1 { 10 } else { 20 };
            assert_eq!(x.lidar.as_ref().map(|l| l.found), Some(want), "{x:#?}");
        }
        check_boards(&c);
    }

    /// The tags switched off at a placed position (flat batteries): the radar found none of
    /// them, the LiDAR saw the boards. The position is still listed, with what the LiDAR saw.
    #[test]
    fn a_position_whose_tags_were_off_shows_the_lidar_s_board() {
        let mut w = Walk::new(15);
        w.placement(0, &[0, 1, 2], Some(0), 2.0, None);
        for r in w.out.iter_mut().filter(|r| r.sensor == Sensor::Radar) {
            r.detail = DetectionDetail::RadarTags(RadarTags {
                tags: (0..3).map(|_| tag_not_found()).collect(),
            });
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 1, "{c:#?}");
        let x = &c[0];
        assert!(x.radar.is_none() && x.unmatched.is_none(), "{x:#?}");
        let l = x.lidar.as_ref().unwrap_or_else(|| panic!("{x:#?}"));
        assert_eq!(l.found, 20);
        assert!(
            (0..3).any(|t| dist([l.x_m, l.y_m], E.apply(place(0, t))) < 0.02),
            "{l:#?}"
        );
    }

    /// The vote weighs how long a segment and a track matched, not how many spans the other
    /// stops' boundaries cut that time into: tag 1's board hidden 104–105 s of an 8 s stop
    /// leaves tracks of 4 s before and 3 s after, and tag 2's radar segment cut at 106.5 s
    /// (a few frames of multipath) cuts the later one in two. Tag 1 takes the earlier track.
    #[test]
    fn a_segment_takes_the_track_it_matched_longest_however_the_spans_are_cut() {
        let seg = |t0: f64, t1: f64, at: [f64; 2]| Segment {
            t_start_s: t0,
            t_end_s: t1,
            centre_m: at,
            members: 0,
        };
        let tag = |tag: usize, seg: Segment| RadarSegment {
            tag,
            seg,
            board: None,
            problem: None,
        };
        let r: Vec<[f64; 2]> = (0..3).map(|t| place(0, t)).collect();
        let l: Vec<[f64; 2]> = r.iter().map(|&p| E.apply(p)).collect();
        let mut a = Automatic {
            radar: Vec::new(),
            lidar: Vec::new(),
            segments: vec![
                tag(0, seg(100.0, 108.0, r[0])),
                tag(1, seg(100.0, 108.0, r[1])),
                tag(2, seg(100.0, 106.5, r[2])),
                tag(2, seg(106.5, 108.0, r[2])),
            ],
            tracks: vec![
                seg(100.0, 108.0, l[0]),
                seg(100.0, 104.0, l[1]),
                seg(105.0, 108.0, l[1]),
                seg(100.0, 108.0, l[2]),
            ],
            cfg: cfg(),
        };
        a.by_distances();
        let boards: Vec<Option<usize>> = a
            .segments
            .iter()
            .map(|s| s.board.as_ref().map(|b| b.0))
            .collect();
        assert_eq!(boards, [Some(0), Some(1), Some(3), Some(3)]);
    }

    /// A session whose scans are each detected alone (`lidar_merge_window_s` 0): no merge
    /// rejoins broken tracks, so the tracks themselves must follow each board scan to scan,
    /// bridge a scan that missed it (fewer than `break_frames`), and end at two.
    #[test]
    fn without_a_merge_window_tracks_follow_each_board_and_bridge_one_missed_scan() {
        let cfg = PairingConfig {
            lidar_merge_window_s: 0.0,
            ..cfg()
        };
        for (missed, want) in [(10..11, vec![29]), (10..12, vec![10, 18])] {
            let mut w = Walk::new(16);
            w.placement(0, &[0, 1, 2], None, 3.0, None);
            let hidden = E.apply(place(0, 1));
            hide_board(&mut w.out, hidden, missed.clone());
            let tracks = board_tracks(&lidar_stream(&w.out), &cfg);
            let (at_hidden, rest): (Vec<&Segment>, Vec<&Segment>) =
                tracks.iter().partition(|t| dist(t.centre_m, hidden) < 0.02);
            let members: Vec<usize> = at_hidden.iter().map(|t| t.members).collect();
            assert_eq!(members, want, "scans {missed:?} missed: {tracks:#?}");
            assert_eq!(rest.len(), 2, "{tracks:#?}");
            assert!(rest.iter().all(|t| t.members == 30), "{tracks:#?}");
        }
    }

    /// Tag 1's board missed by one scan of a walk's stop (someone's arm in front of it): the
    /// stop's LiDAR side counts that scan among its frames but finds nothing in it, rather
    /// than the nearest other board.
    #[test]
    fn a_scan_that_missed_a_board_counts_as_a_frame_without_it() {
        let mut w = Walk::new(18);
        w.placement(0, &[0, 1, 2], None, 3.0, None);
        hide_board(&mut w.out, E.apply(place(0, 1)), 10..11);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 3, "{c:#?}");
        for x in &c {
            let (r, l) = (x.radar.as_ref().unwrap(), x.lidar.as_ref().unwrap());
            let hidden = usize::from(x.tag == 1);
            assert!(r.frames >= 25 && l.frames >= 25, "{x:#?}");
            assert_eq!((r.found, l.found + hidden), (r.frames, l.frames), "{x:#?}");
        }
        check_boards(&c);
    }

    #[test]
    fn a_board_missed_by_a_few_scans_keeps_its_track() {
        let mut w = Walk::new(6);
        w.placement(0, &[0, 1, 2], None, 3.0, None);
        let hidden = E.apply(place(0, 1));
        hide_board(&mut w.out, hidden, 10..14);
        let tracks = board_tracks(&lidar_stream(&w.out), &cfg());
        assert_eq!(tracks.len(), 3, "{tracks:#?}");
        let t = tracks
            .iter()
            .find(|t| dist(t.centre_m, hidden) < 0.02)
            .unwrap();
        assert_eq!(t.members, 26);
    }

    /// Without positions: a stop of two tags (their one distance fits either assignment), then
    /// two stops of three. The extrinsic of the three-tag stops tells the two apart.
    #[test]
    fn a_walk_s_two_tag_stop_is_resolved_by_the_extrinsic_of_its_three_tag_stops() {
        let mut w = Walk::new(8);
        w.placement(0, &[0, 2], None, 3.0, None);
        w.carry(2.0);
        for p in 1..3 {
            w.placement(p, &[0, 1, 2], None, 3.0, None);
            w.carry(2.0);
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 8, "{c:#?}");
        let first: Vec<&Correspondence> = c.iter().filter(|x| x.position == 0).collect();
        assert_eq!(first.len(), 2, "{c:#?}");
        for x in first {
            let m = x.matched.as_ref().unwrap_or_else(|| panic!("{x:#?}"));
            assert_eq!(m.by, MatchedBy::Extrinsic);
            // 8 mm LiDAR, 3 mm radar noise over 30 uploads: a medians' error of a few mm.
            assert!(m.worst_m < 0.02, "{x:#?}");
        }
        check_boards(&c);
    }

    /// A walk whose first stop held two tags (either assignment keeps their one distance):
    /// alone, nothing matched gives an extrinsic, and its reason says so; a three-tag stop
    /// after it matches 3 tags, whose extrinsic resolves the two.
    #[test]
    fn a_walk_s_lone_two_tag_stop_says_it_lacks_an_extrinsic() {
        let mut w = Walk::new(12);
        w.placement(0, &[0, 2], None, 3.0, None);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 2, "{c:#?}");
        for x in &c {
            assert!(x.lidar.is_none(), "{x:#?}");
            let why = x.unmatched.as_deref().unwrap();
            assert!(
                why.contains("assignments keep the tags' distances")
                    && why.ends_with(
                        "; no extrinsic from the matched positions: 0 correspondence(s): at least 3 are needed"
                    ),
                "{why}"
            );
        }
        w.carry(2.0);
        w.placement(1, &[0, 1, 2], None, 3.0, None);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 5, "{c:#?}");
        for x in c.iter().filter(|x| x.position == 0) {
            assert_eq!(x.matched.as_ref().map(|m| m.by), Some(MatchedBy::Extrinsic));
            assert!(x.unmatched.is_none(), "{x:#?}");
        }
        check_boards(&c);
    }

    /// A station places three positions, then the operator walks the tags without numbering
    /// them: the walk's stops take the positions after the placed ones, so no position holds
    /// a tag twice.
    #[test]
    fn a_walk_after_explicit_positions_is_numbered_after_them() {
        let mut w = Walk::new(13);
        for p in 0..3 {
            w.placement(p, &[0, 1, 2], Some(p as i64), 2.0, None);
        }
        w.carry(2.0);
        for p in 3..5 {
            w.placement(p, &[0, 1, 2], None, 3.0, None);
            w.carry(2.0);
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        let mut keys: Vec<(i64, usize, PairingSource)> =
            c.iter().map(|x| (x.position, x.tag, x.source)).collect();
        keys.sort_by_key(|k| (k.0, k.1));
        let want: Vec<(i64, usize, PairingSource)> = (0..15)
            .map(|k| {
                let p = (k / 3) as i64;
                let source = if p < 3 {
                    PairingSource::Explicit
                } else {
                    PairingSource::Automatic
                };
                (p, k % 3, source)
            })
            .collect();
        assert_eq!(keys, want, "{c:#?}");
        assert!(c.iter().all(|x| x.lidar.is_some() && x.unmatched.is_none()));
        check_boards(&c);
    }

    /// A walk's two-tag stop, then three-tag stops; while the third stood, someone stood
    /// on tag 0's first mark and the LiDAR took them for a board in one scan in five. That
    /// track lies where tag 0 maps but at another time: the extrinsic still finds tag 0 one
    /// board, its own.
    #[test]
    fn the_extrinsic_takes_only_boards_still_at_the_same_time() {
        let mut w = Walk::new(17);
        w.placement(0, &[0, 2], None, 3.0, None);
        w.carry(2.0);
        w.placement(1, &[0, 1, 2], None, 3.0, None);
        w.carry(2.0);
        w.placement(2, &[0, 1, 2], None, 3.0, Some(E.apply(place(0, 0))));
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        let first: Vec<&Correspondence> = c.iter().filter(|x| x.position == 0).collect();
        assert_eq!(first.len(), 2, "{c:#?}");
        for x in first {
            let m = x.matched.as_ref().unwrap_or_else(|| panic!("{x:#?}"));
            assert_eq!(m.by, MatchedBy::Extrinsic);
        }
        check_boards(&c);
    }

    /// The LiDAR saw scans but no board at the only stop: nothing to associate with, which is
    /// what the reason says (not the association's complaint about 3 tags and 0 boards).
    #[test]
    fn a_stop_without_boards_says_none_stood_still() {
        let mut w = Walk::new(9);
        w.placement(0, &[0, 1, 2], None, 3.0, None);
        for r in w.out.iter_mut() {
            if let DetectionDetail::LidarBoards(b) = &mut r.detail {
                b.boards.clear();
            }
        }
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 3, "{c:#?}");
        for x in &c {
            assert!(x.lidar.is_none(), "{x:#?}");
            assert_eq!(
                x.unmatched.as_deref(),
                Some("no board stood still at the same time")
            );
        }
    }

    /// The LiDAR's clock 2.5 s behind the radar's, stops of 3 s: each stop's boards and tags
    /// share 0.37 s (4 uploads of each, enough frames), under the 1 s dwell: no pair, and the
    /// reason says so. At 1.5 s behind they share 1.37 s: every tag paired with its board.
    #[test]
    fn a_board_still_with_its_tag_for_less_than_a_dwell_pairs_nothing() {
        for (offset, paired) in [(2.5, false), (1.5, true)] {
            let mut w = Walk::new(10);
            for p in 0..2 {
                w.placement(p, &[0, 1, 2], None, 3.0, None);
                w.carry(2.0);
            }
            for r in w.out.iter_mut().filter(|r| r.sensor == Sensor::Lidar) {
                r.timestamp_s = r.timestamp_s.map(|t| t + offset);
            }
            let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
            assert_eq!(c.len(), 6, "offset {offset} s: {c:#?}");
            for x in &c {
                assert_eq!(x.lidar.is_some(), paired, "offset {offset} s: {x:#?}");
                if !paired {
                    let why = x.unmatched.as_deref().unwrap();
                    assert!(
                        why.starts_with("its board was still with it for 0.37 s with 4 and 4"),
                        "{why}"
                    );
                }
            }
            check_boards(&c);
        }
    }

    /// Automatic correspondences are numbered by placement: one joins the placement before it
    /// only when their spans overlap and it brings a tag the placement lacks.
    #[test]
    fn a_placement_gathers_its_tags_overlapping_in_time_and_no_others() {
        let at = |tag: usize, span: [f64; 2]| {
            (
                Correspondence {
                    position: -1,
                    tag,
                    source: PairingSource::Automatic,
                    radar: None,
                    lidar: None,
                    lost: Default::default(),
                    excluded: false,
                    matched: None,
                    unmatched: None,
                    t_start_s: Some(span[0]),
                    t_end_s: Some(span[1]),
                    stop_id: None,
                },
                span,
            )
        };
        type Found = Vec<(Correspondence, [f64; 2])>;
        let cases: [(Found, Vec<i64>); 5] = [
            // Tags 0 and 1 still together: one placement.
            (vec![at(0, [0.0, 3.0]), at(1, [0.2, 3.1])], vec![4, 4]),
            // Tag 1 alone after tag 0 left: two placements.
            (vec![at(0, [0.0, 3.0]), at(1, [5.0, 8.0])], vec![4, 5]),
            // Tag 1 set down in the frame tag 0 was lifted: never still together for any
            // time, two placements.
            (vec![at(0, [0.0, 3.0]), at(1, [3.0, 6.0])], vec![4, 5]),
            // Tag 0 twice, overlapping (a stop cut in two): two placements.
            (vec![at(0, [0.0, 3.0]), at(0, [2.0, 5.0])], vec![4, 5]),
            // Three tags, the third overlapping the placement's growing end only.
            (
                vec![at(0, [0.0, 3.0]), at(1, [2.0, 6.0]), at(2, [5.0, 8.0])],
                vec![4, 4, 4],
            ),
        ];
        for (found, want) in cases {
            let got: Vec<i64> = number(found, 4).iter().map(|c| c.position).collect();
            assert_eq!(got, want);
        }
    }

    /// Tag 1's board hidden from the LiDAR for a second in a 6 s stop (someone walked past):
    /// its board has two tracks at one place, 20 and 30 scans long. The tag pairs with the one
    /// it shared more time with, the later one (so not by the tracks' order).
    #[test]
    fn a_board_hidden_mid_stop_pairs_its_tag_with_the_longer_track() {
        let mut w = Walk::new(11);
        w.placement(0, &[0, 1, 2], None, 6.0, None);
        let hidden = E.apply(place(0, 1));
        hide_board(&mut w.out, hidden, 20..30);
        let tracks = board_tracks(&lidar_stream(&w.out), &cfg());
        let at_hidden: Vec<usize> = tracks
            .iter()
            .filter(|t| dist(t.centre_m, hidden) < 0.02)
            .map(|t| t.members)
            .collect();
        assert_eq!(at_hidden, [20, 30], "{tracks:#?}");
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        let x = c.iter().find(|x| x.tag == 1).unwrap();
        // The later track's last scan (5.93 s) falls past the radar's last frame (5.9 s): 29.
        assert_eq!(x.lidar.as_ref().map(|l| l.found), Some(29), "{x:#?}");
        check_boards(&c);
    }

    /// A LiDAR publishing at 1 Hz sees each board still on 5 scans over 4 s (a stable track),
    /// but the radar found the tags only for 1.5 s of it: the 1.4 s both were still hold one
    /// scan of each board, under `pairing.min_frames` (3), against 15 radar frames. No pair,
    /// and the reason gives both counts.
    #[test]
    fn a_stop_with_too_few_scans_of_its_board_pairs_nothing_and_says_why() {
        let mut w = Walk::new(7);
        w.placement(0, &[0, 1, 2], None, 5.0, None);
        let (mut scan, mut frame) = (0, 0);
        w.out.retain(|d| {
            if d.sensor == Sensor::Lidar {
                scan += 1;
                (scan - 1) % 10 == 0
            } else {
                frame += 1;
                (13..=27).contains(&frame)
            }
        });
        assert_eq!(lidar_stream(&w.out).len(), 5);
        let (c, _) = pair_all(&w.out, &[], &cfg(), 3);
        assert_eq!(c.len(), 3, "{c:#?}");
        for x in &c {
            assert!(x.lidar.is_none(), "{x:#?}");
            let why = x.unmatched.as_deref().unwrap();
            assert!(
                why.contains(
                    "with 15 and 1 found detections (pairing.dwell_s 1 s, pairing.min_frames 3)"
                ),
                "{why}"
            );
        }
    }

    #[test]
    fn board_tracks_follow_each_board_and_end_when_it_leaves() {
        let mut w = Walk::new(5);
        w.placement(0, &[0, 1, 2], None, 2.0, None);
        w.carry(1.0);
        w.placement(1, &[0, 1, 2], None, 2.0, None);
        let tracks = board_tracks(&lidar_stream(&w.out), &cfg());
        assert_eq!(tracks.len(), 6, "{tracks:#?}");
        for tr in &tracks {
            assert_eq!(tr.members, 20);
            let p = usize::from(tr.t_start_s > 102.5);
            assert!((0..3).any(|t| dist(tr.centre_m, E.apply(place(p, t))) < 0.01));
        }
    }
}
