//! What stays put while the tag is carried from position to position.
//!
//! A station's scenery (a backpack on a chair, a cone, a kerb's edge, a sign) is where it was at
//! every position, while the board and its mount move. Crossed by one ring, some of these are the
//! board's equal in every check of its shape, but the scans taken while the board stood
//! elsewhere show them in the same place: [`Scenery`] holds those scans' returns as occupied
//! cells, and the detector takes no seed from a surface they cover.

use std::collections::{HashMap, HashSet};

/// Cell edge (m): a board's returns lie within ±3σ = 7.5 cm of its face (2.5 cm range noise),
/// so a return counts as scenery within one cell of an occupied one (0.1–0.2 m), and a board
/// standing 0.3 m clear of everything (the clearance the detector asks) is never covered.
pub const CELL_M: f64 = 0.1;

/// Cells held at most: a 10-scan dwell of a 128-beam head occupies ~200 000 cells within the
/// detector's reach, so this holds a station's few positions and bounds a session's memory.
pub const MAX_CELLS: usize = 2_000_000;

/// A board's mount and whoever holds it (a pole held at arm's length, the person 0.8 m away
/// and 0.4 m wide) stand within this of its centre.
pub const MOUNT_CLEARANCE_M: f64 = 1.2;

/// Returns farther than this are not kept: the detector looks for the board within it.
const MAX_RANGE_M: f64 = 40.0;

type Cell = (i32, i32, i32);

#[derive(Debug, Clone, Default)]
pub struct Scenery {
    cells: HashSet<Cell>,
    dwells: usize,
}

fn cell(p: &[f64; 3]) -> Cell {
    (
        (p[0] / CELL_M).floor() as i32,
        (p[1] / CELL_M).floor() as i32,
        (p[2] / CELL_M).floor() as i32,
    )
}

impl Scenery {
    pub fn new() -> Scenery {
        Scenery::default()
    }

    /// Adds a dwell's scans, taken with the board centred at `board` (x, y in the LiDAR frame):
    /// the cells returned in at least half of the scans, except within
    /// [`MOUNT_CLEARANCE_M`] of the board horizontally, where it stood with its mount and
    /// holder. Someone walking through a cell fills it for a few scans of a 10 Hz dwell; what
    /// stands still fills it in nearly all. Returns false, adding nothing, when the cells would
    /// pass [`MAX_CELLS`].
    pub fn add_dwell<S, P>(&mut self, scans: S, board: [f64; 2]) -> bool
    where
        S: IntoIterator<Item = P>,
        P: IntoIterator<Item = [f64; 3]>,
    {
        let mut seen: HashMap<Cell, u32> = HashMap::new();
        let mut n = 0u32;
        let mut this: HashSet<Cell> = HashSet::new();
        for scan in scans {
            n += 1;
            this.clear();
            this.extend(
                scan.into_iter()
                    .filter(|p| {
                        p.iter().all(|v| v.is_finite())
                            && p[0].hypot(p[1]) <= MAX_RANGE_M
                            && (p[0] - board[0]).hypot(p[1] - board[1]) > MOUNT_CLEARANCE_M
                    })
                    .map(|p| cell(&p)),
            );
            for c in &this {
                *seen.entry(*c).or_default() += 1;
            }
        }
        let new: Vec<Cell> = seen
            .into_iter()
            .filter(|(c, k)| 2 * k >= n && !self.cells.contains(c))
            .map(|(c, _)| c)
            .collect();
        if self.cells.len() + new.len() > MAX_CELLS {
            return false;
        }
        self.cells.extend(new);
        self.dwells += 1;
        true
    }

    /// Adds another scenery's cells, within [`MAX_CELLS`] (false, adding nothing, past it).
    pub fn absorb(&mut self, other: &Scenery) -> bool {
        let new = other.cells.difference(&self.cells).count();
        if self.cells.len() + new > MAX_CELLS {
            return false;
        }
        self.cells.extend(other.cells.iter().copied());
        self.dwells += other.dwells;
        true
    }

    /// Dwells added.
    pub fn dwells(&self) -> usize {
        self.dwells
    }

    pub fn cells(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Whether a return at `p` lies in or beside an occupied cell.
    pub fn covers(&self, p: &[f64; 3]) -> bool {
        let (x, y, z) = cell(p);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| (-1..=1).any(|dz| self.cells.contains(&(x + dx, y + dy, z + dz))))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covers_what_stood_still_and_not_where_the_board_stood() {
        let mut s = Scenery::new();
        // A backpack's face 6 m out, the board and its mount at (4, 1), and someone walking
        // past at 3 m, one cell on per scan.
        let scans: Vec<Vec<[f64; 3]>> = (0..10)
            .map(|k| {
                let mut pts: Vec<[f64; 3]> =
                    (0..20).map(|i| [6.0, 0.01 * i as f64, -1.0]).collect();
                pts.extend((0..20).map(|i| [4.0, 1.0 + 0.01 * i as f64, -1.0]));
                pts.push([3.05, -2.0 + 0.25 * k as f64, -1.0]);
                pts.push([f64::NAN, 0.0, 0.0]);
                pts
            })
            .collect();
        assert!(s.add_dwell(scans.iter().map(|p| p.iter().copied()), [4.0, 1.1]));
        assert_eq!(s.dwells(), 1);
        // Range noise moves the returns by centimetres: still covered.
        assert!(s.covers(&[6.04, 0.1, -1.03]));
        // The board's old place is free, and a board 0.3 m in front of the backpack is not
        // covered; nor is the walker's trail.
        assert!(!s.covers(&[4.0, 1.1, -1.0]));
        assert!(!s.covers(&[5.7, 0.1, -1.0]));
        assert!(!s.covers(&[3.05, -1.0, -1.0]));
        let mut t = Scenery::new();
        assert!(t.absorb(&s));
        assert_eq!((t.cells(), t.dwells()), (s.cells(), 1));
    }
}
