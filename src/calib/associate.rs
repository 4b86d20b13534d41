//! Which LiDAR board is which radar tag, when several stand in view at once.
//!
//! Before any extrinsic is known, a rigid motion keeps every distance between two fiducials and
//! the turning sense of every three (no mirror): the tags' pairwise distances seen by the radar
//! are matched against the boards' seen by the LiDAR. Two tags alone are a mirror pair (one
//! distance, either order), and a symmetric layout (an equilateral triangle) matches several
//! ways: such cases are reported as ambiguous, not guessed. Once an extrinsic is solved, each tag
//! is mapped into the LiDAR frame and takes the nearest board.

use super::Extrinsic;
use serde::{Deserialize, Serialize};

/// Most fiducials of one frame the distance match enumerates (8 boards for 6 tags is 20 160
/// assignments).
pub const MAX_TAGS: usize = 6;
pub const MAX_BOARDS: usize = 8;

/// One tag's board.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Match {
    /// Index into the radar points.
    pub tag: usize,
    /// Index into the LiDAR points.
    pub board: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Association {
    pub matches: Vec<Match>,
    /// Largest |radar distance − LiDAR distance| over the matched pairs (m), or, matched through
    /// an extrinsic, the largest distance from a mapped tag to its board.
    pub worst_m: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum AssociationError {
    #[error(
        "{tags} tags and {boards} boards: at least as many boards as tags, and 1–{MAX_TAGS} tags with at most {MAX_BOARDS} boards, are needed"
    )]
    Sizes { tags: usize, boards: usize },
    #[error(
        "no assignment of boards to tags keeps the tags' distances within {tolerance_m} m (closest: {closest_m:.3} m off)"
    )]
    NoConsistentAssignment { tolerance_m: f64, closest_m: f64 },
    #[error(
        "{count} assignments keep the tags' distances within {tolerance_m} m (best {best_m:.3} m, next {next_m:.3} m off): the layout cannot tell the tags apart; place them at unequal distances from each other, three or more"
    )]
    Ambiguous {
        count: usize,
        tolerance_m: f64,
        best_m: f64,
        next_m: f64,
    },
    #[error("tag {tag}: {boards} boards within {gate_m} m of where the extrinsic puts it")]
    Gate {
        tag: usize,
        boards: usize,
        gate_m: f64,
    },
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Twice the signed area of (a, b, c): positive counter-clockwise.
fn turn(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// How far assignment `to` (tag i → board to[i]) is from a rigid motion: the largest distance
/// mismatch, or infinity when a triangle the tolerance cannot flatten turns the other way.
fn mismatch(radar: &[[f64; 2]], lidar: &[[f64; 2]], to: &[usize], tolerance_m: f64) -> f64 {
    let n = radar.len();
    let mut worst = 0.0f64;
    for i in 0..n {
        for j in i + 1..n {
            let e = (dist(radar[i], radar[j]) - dist(lidar[to[i]], lidar[to[j]])).abs();
            worst = worst.max(e);
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let (r, l) = (
                    turn(radar[i], radar[j], radar[k]),
                    turn(lidar[to[i]], lidar[to[j]], lidar[to[k]]),
                );
                // A point moved by the tolerance changes twice the area by up to the tolerance
                // times the longest side: beyond that the sense is measured, not noise.
                let side = dist(radar[i], radar[j])
                    .max(dist(radar[j], radar[k]))
                    .max(dist(radar[i], radar[k]));
                let sure = 2.0 * tolerance_m * side;
                if r.abs() > sure && l.abs() > sure && r.signum() != l.signum() {
                    return f64::INFINITY;
                }
            }
        }
    }
    worst
}

/// Every injective map of `n` tags into `m` boards.
fn assignments(n: usize, m: usize, f: &mut impl FnMut(&[usize])) {
    fn go(
        n: usize,
        m: usize,
        cur: &mut Vec<usize>,
        used: &mut [bool],
        f: &mut impl FnMut(&[usize]),
    ) {
        if cur.len() == n {
            f(cur);
            return;
        }
        for b in 0..m {
            if !used[b] {
                used[b] = true;
                cur.push(b);
                go(n, m, cur, used, f);
                cur.pop();
                used[b] = false;
            }
        }
    }
    go(n, m, &mut Vec::with_capacity(n), &mut vec![false; m], f);
}

/// Matches the tags the radar found (its frame) with the boards the LiDAR found (its frame)
/// without an extrinsic: the one assignment whose distances all agree within `tolerance_m`
/// (about 3σ of a distance: √2 × 3 × the larger sensor's position error) and whose triangles
/// turn the same way. None or several such assignments are errors saying which.
pub fn by_distances(
    radar: &[[f64; 2]],
    lidar: &[[f64; 2]],
    tolerance_m: f64,
) -> Result<Association, AssociationError> {
    let (n, m) = (radar.len(), lidar.len());
    if n == 0 || n > MAX_TAGS || m < n || m > MAX_BOARDS {
        return Err(AssociationError::Sizes { tags: n, boards: m });
    }
    let mut within: Vec<(f64, Vec<usize>)> = Vec::new();
    let mut closest = f64::INFINITY;
    assignments(n, m, &mut |to| {
        let e = mismatch(radar, lidar, to, tolerance_m);
        closest = closest.min(e);
        if e <= tolerance_m {
            within.push((e, to.to_vec()));
        }
    });
    within.sort_by(|a, b| a.0.total_cmp(&b.0));
    match within.len() {
        0 => Err(AssociationError::NoConsistentAssignment {
            tolerance_m,
            closest_m: closest,
        }),
        1 => {
            let (worst_m, to) = within.swap_remove(0);
            Ok(Association {
                matches: to
                    .into_iter()
                    .enumerate()
                    .map(|(tag, board)| Match { tag, board })
                    .collect(),
                worst_m,
            })
        }
        count => Err(AssociationError::Ambiguous {
            count,
            tolerance_m,
            best_m: within[0].0,
            next_m: within[1].0,
        }),
    }
}

/// Matches each tag, mapped into the LiDAR frame by `extrinsic` (p_L = R p_R + t), with the one
/// board within `gate_m` of it.
pub fn by_extrinsic(
    radar: &[[f64; 2]],
    lidar: &[[f64; 2]],
    extrinsic: &Extrinsic,
    gate_m: f64,
) -> Result<Association, AssociationError> {
    let mut matches = Vec::with_capacity(radar.len());
    let mut worst_m = 0.0f64;
    for (tag, &p) in radar.iter().enumerate() {
        let q = extrinsic.apply(p);
        let near: Vec<(usize, f64)> = lidar
            .iter()
            .enumerate()
            .map(|(b, &l)| (b, dist(q, l)))
            .filter(|&(_, d)| d <= gate_m)
            .collect();
        match near.as_slice() {
            [(board, d)] => {
                worst_m = worst_m.max(*d);
                matches.push(Match { tag, board: *board });
            }
            _ => {
                return Err(AssociationError::Gate {
                    tag,
                    boards: near.len(),
                    gate_m,
                });
            }
        }
    }
    Ok(Association { matches, worst_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moved(p: &[[f64; 2]], e: &Extrinsic) -> Vec<[f64; 2]> {
        p.iter().map(|&q| e.apply(q)).collect()
    }

    const E: Extrinsic = Extrinsic {
        x_m: 1.2,
        y_m: -0.4,
        yaw_rad: 0.7,
    };

    #[test]
    fn turn_is_twice_the_signed_area() {
        assert_eq!(turn([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]), 1.0);
        assert_eq!(turn([0.0, 0.0], [0.0, 1.0], [1.0, 0.0]), -1.0);
        // (3, 1) × (1, 5) = 3·5 − 1·1.
        assert_eq!(turn([1.0, 2.0], [4.0, 3.0], [2.0, 7.0]), 14.0);
    }

    #[test]
    fn a_scalene_triangle_is_matched_whatever_order_the_lidar_lists_it() {
        let radar = [[4.0, 1.0], [7.5, -2.0], [11.0, 3.0]];
        let mut lidar = moved(&radar, &E);
        lidar.reverse();
        lidar.push([20.0, 20.0]);
        let a = by_distances(&radar, &lidar, 0.05).unwrap();
        let to: Vec<usize> = a.matches.iter().map(|m| m.board).collect();
        assert_eq!(to, vec![2, 1, 0]);
        assert!(a.worst_m < 1e-9);
    }

    #[test]
    fn the_mirror_image_is_refused_by_the_turning_sense() {
        // The triangle's mirror has the same distances; only a reflection maps onto it.
        let radar = [[4.0, 1.0], [7.5, -2.0], [11.0, 3.0]];
        let mirror: Vec<[f64; 2]> = radar.iter().map(|p| [p[0], -p[1]]).collect();
        let e = by_distances(&radar, &mirror, 0.05).unwrap_err();
        assert!(
            matches!(e, AssociationError::NoConsistentAssignment { .. }),
            "{e}"
        );
    }

    #[test]
    fn two_tags_and_an_equilateral_triangle_are_ambiguous() {
        let two = [[4.0, 1.0], [8.0, -1.0]];
        let e = by_distances(&two, &moved(&two, &E), 0.05).unwrap_err();
        assert!(
            matches!(e, AssociationError::Ambiguous { count: 2, .. }),
            "{e}"
        );
        let h = 3f64.sqrt() / 2.0 * 4.0;
        let tri = [[5.0, 0.0], [9.0, 0.0], [7.0, h]];
        let e = by_distances(&tri, &moved(&tri, &E), 0.05).unwrap_err();
        // Three rotations of the triangle keep its sense; the mirrors do not.
        assert!(
            matches!(e, AssociationError::Ambiguous { count: 3, .. }),
            "{e}"
        );
    }

    #[test]
    fn distances_within_the_tolerance_match_and_beyond_it_do_not() {
        let radar = [[4.0, 1.0], [7.5, -2.0], [11.0, 3.0]];
        let mut lidar = moved(&radar, &E);
        lidar[1][0] += 0.03;
        assert!(by_distances(&radar, &lidar, 0.05).is_ok());
        let e = by_distances(&radar, &lidar, 0.01).unwrap_err();
        assert!(
            matches!(e, AssociationError::NoConsistentAssignment { .. }),
            "{e}"
        );
        assert!(matches!(
            by_distances(&radar, &lidar[..2], 0.05),
            Err(AssociationError::Sizes { tags: 3, boards: 2 })
        ));
    }

    /// The turning sense counts only beyond what the tolerance can flip: twice the area over
    /// 2 × tolerance × the longest side (1.0 here, for 0.05 m and 10 m).
    #[test]
    fn a_flat_triangle_s_sense_is_noise_and_a_measured_one_is_not() {
        let noisy = [[0.0, 0.0], [10.0, 0.0], [3.0, 0.05]];
        let flipped = [[0.0, 0.0], [10.0, 0.0], [3.0, -0.05]];
        // Twice the area 0.5 either way: within the tolerance's reach, so matched.
        assert!(by_distances(&noisy, &flipped, 0.05).is_ok());
        let measured = [[0.0, 0.0], [10.0, 0.0], [3.0, 0.2]];
        let mirror = [[0.0, 0.0], [10.0, 0.0], [3.0, -0.2]];
        // Twice the area 2.0: a mirror, refused.
        let e = by_distances(&measured, &mirror, 0.05).unwrap_err();
        assert!(
            matches!(e, AssociationError::NoConsistentAssignment { .. }),
            "{e}"
        );
    }

    #[test]
    fn sizes_beyond_the_enumeration_are_refused() {
        let p = |n: usize| {
            (0..n)
                .map(|i| [i as f64, (i * i) as f64])
                .collect::<Vec<_>>()
        };
        for (tags, boards) in [
            (0, 3),
            (MAX_TAGS + 1, MAX_BOARDS),
            (3, MAX_BOARDS + 1),
            (3, 2),
        ] {
            assert_eq!(
                by_distances(&p(tags), &p(boards), 0.05),
                Err(AssociationError::Sizes { tags, boards })
            );
        }
        assert!(by_distances(&p(MAX_TAGS), &p(MAX_BOARDS), 0.05).is_ok());
    }

    #[test]
    fn the_extrinsic_takes_the_board_in_the_gate_and_refuses_two() {
        let radar = [[4.0, 1.0], [8.0, -1.0]];
        let mut lidar = moved(&radar, &E);
        lidar.swap(0, 1);
        let a = by_extrinsic(&radar, &lidar, &E, 0.2).unwrap();
        assert_eq!(a.matches[0].board, 1);
        assert_eq!(a.matches[1].board, 0);
        lidar.push([lidar[0][0] + 0.1, lidar[0][1]]);
        let e = by_extrinsic(&radar, &lidar, &E, 0.2).unwrap_err();
        assert!(
            matches!(
                e,
                AssociationError::Gate {
                    tag: 1,
                    boards: 2,
                    ..
                }
            ),
            "{e}"
        );
    }
}
