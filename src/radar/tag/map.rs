//! A small picture of what the detector searched: one tag's range–Doppler region, pooled to
//! at most [`MAX_ROWS`] × [`MAX_COLS`] cells, with the search region and the harmonics found.
//! Kept beside each stored radar detection for the station dashboard.

use super::{TagDetector, TagOutcome, TagWorkspace};
use crate::radar::spectrum::bin_frequency;
use serde::{Deserialize, Serialize};

/// Range rows and Doppler columns at most: 64 × 64 cells of one decimal keep a map's JSON
/// near 25 KB, under the 64 KB a stored detection may spend on its view.
pub const MAX_ROWS: usize = 64;
pub const MAX_COLS: usize = 64;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct RegionMap {
    /// The tag's index in the radar config.
    pub tag: usize,
    pub modulation_hz: f64,
    /// Each row's beat frequency (Hz), ascending: both harmonics' bands of the tag (a pooled
    /// row's is its bins' mean).
    pub beat_hz: Vec<f64>,
    /// The tag range a row's beat would mean were it the upper harmonic, (f_b − f_m) in metres
    /// (the lower harmonic's band reads negative for real sampling).
    pub range_m: Vec<f64>,
    /// Each column's Doppler frequency (Hz), ascending over [−1/(2T_r), 1/(2T_r)).
    pub doppler_hz: Vec<f64>,
    /// Power summed over antennas in dB above the map's median, `[row][column]`, 0.1 dB steps;
    /// a pooled cell is its cells' maximum.
    pub power_db: Vec<Vec<f32>>,
    /// Where the upper harmonic was searched.
    pub search: SearchOutline,
    /// The harmonics found (none when the tag was not found).
    pub harmonics: Vec<MapMark>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct SearchOutline {
    /// Beat frequencies searched for the upper harmonic (Hz): [low, high].
    pub beat_hz: [f64; 2],
    /// Doppler intervals searched (Hz), each [low, high], ascending: the tag's lane less the
    /// clutter band around zero.
    pub doppler_hz: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct MapMark {
    /// `upper` or `lower`.
    pub harmonic: String,
    pub beat_hz: f64,
    pub doppler_hz: f64,
    pub power_db: f64,
}

impl TagDetector {
    /// Tag `t`'s map from the frame last passed through [`range_doppler`](Self::range_doppler)
    /// with `ws` (detect and detect_all do), marked with its outcome there.
    pub fn region_map(&self, ws: &mut TagWorkspace, t: usize, outcome: &TagOutcome) -> RegionMap {
        let c = &self.config;
        let nc = self.coarse_fft.len();
        let nfft = self.range_fft.nfft();
        let region = &self.regions[t];
        let f_m = c.tags[t].modulation_hz;
        let prf = 1.0 / c.chirp_interval_s;
        // Columns in ascending Doppler: the FFT's negative half (from bin nc/2) first.
        let order: Vec<usize> = (nc / 2..nc).chain(0..nc / 2).collect();
        let mut rows: Vec<Vec<f32>> = Vec::with_capacity(region.own.len());
        for &bi in &region.own {
            let mut row = vec![0f32; nc];
            self.add_coarse_row(&ws.spec, &mut ws.dop_buf, &mut ws.dop_scratch, bi, &mut row);
            rows.push(order.iter().map(|&j| row[j]).collect());
        }
        let beats: Vec<f64> = region
            .own
            .iter()
            .map(|&bi| bin_frequency(self.bins[bi], nfft, c.sample_rate_hz))
            .collect();
        let dopplers: Vec<f64> = order.iter().map(|&j| bin_frequency(j, nc, prf)).collect();
        let row_groups = groups(rows.len(), MAX_ROWS);
        let col_groups = groups(nc, MAX_COLS);
        let mut all: Vec<f32> = rows.iter().flatten().copied().collect();
        let median = if all.is_empty() {
            1.0
        } else {
            let mid = all.len() / 2;
            *all.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1
        };
        let median = median.max(f32::MIN_POSITIVE);
        let power_db = row_groups
            .iter()
            .map(|rg| {
                col_groups
                    .iter()
                    .map(|cg| {
                        let v = rg
                            .clone()
                            .flat_map(|r| cg.clone().map(move |k| (r, k)))
                            .map(|(r, k)| rows[r][k])
                            .fold(0f32, f32::max);
                        let db = 10.0 * (v / median).max(1e-10).log10();
                        (db.clamp(-50.0, 150.0) * 10.0).round() / 10.0
                    })
                    .collect()
            })
            .collect();
        let mean = |v: &[f64], g: &std::ops::Range<usize>| {
            v[g.clone()].iter().sum::<f64>() / g.len() as f64
        };
        let beat_hz: Vec<f64> = row_groups.iter().map(|g| mean(&beats, g)).collect();
        let range_m = beat_hz
            .iter()
            .map(|b| (b - f_m) * c.metres_per_hz() - c.range_bias_m)
            .collect();
        let doppler_hz = col_groups.iter().map(|g| mean(&dopplers, g)).collect();
        let df = c.sample_rate_hz / nfft as f64;
        let upper_beats = region
            .upper
            .iter()
            .map(|&bi| bin_frequency(self.bins[bi], nfft, c.sample_rate_hz));
        let (lo, hi) = upper_beats.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), b| {
            (lo.min(b), hi.max(b))
        });
        let harmonics = match outcome {
            TagOutcome::Found(d) => [("upper", Some(d.upper_cell)), ("lower", d.lower_cell)]
                .into_iter()
                .filter_map(|(h, cell)| {
                    cell.map(|cell| MapMark {
                        harmonic: h.into(),
                        beat_hz: cell.beat_hz,
                        doppler_hz: cell.doppler_hz,
                        power_db: cell.power_db - 10.0 * (median as f64).log10(),
                    })
                })
                .collect(),
            TagOutcome::NotFound(_) => Vec::new(),
        };
        RegionMap {
            tag: t,
            modulation_hz: f_m,
            beat_hz,
            range_m,
            doppler_hz,
            power_db,
            search: SearchOutline {
                beat_hz: [lo - df / 2.0, hi + df / 2.0],
                doppler_hz: self.searched_doppler(t),
            },
            harmonics,
        }
    }

    /// The runs of searched fine Doppler bins as ascending [low, high] intervals (Hz).
    fn searched_doppler(&self, t: usize) -> Vec<[f64; 2]> {
        let c = &self.config;
        let nd = c.processing.doppler_fft_size;
        let prf = 1.0 / c.chirp_interval_s;
        let step = prf / nd as f64;
        let mask = &self.regions[t].doppler;
        let mut out: Vec<[f64; 2]> = Vec::new();
        let mut open: Option<f64> = None;
        let ascending = (nd / 2..nd).chain(0..nd / 2);
        let mut last = 0.0;
        for j in ascending {
            let f = bin_frequency(j, nd, prf);
            match (mask[j], open) {
                (true, None) => open = Some(f),
                (false, Some(start)) => {
                    out.push([start - step / 2.0, last + step / 2.0]);
                    open = None;
                }
                _ => {}
            }
            last = f;
        }
        if let Some(start) = open {
            out.push([start - step / 2.0, last + step / 2.0]);
        }
        out
    }
}

/// `n` indices cut into at most `max` contiguous groups of near-equal size.
fn groups(n: usize, max: usize) -> Vec<std::ops::Range<usize>> {
    let g = n.div_ceil(max.max(1)).max(1);
    (0..n).step_by(g).map(|s| s..(s + g).min(n)).collect()
}

#[cfg(test)]
mod tests {
    use super::groups;

    #[test]
    fn groups_cover_every_index_once_within_the_limit() {
        for (n, max) in [
            (0, 64),
            (1, 64),
            (64, 64),
            (65, 64),
            (128, 64),
            (200, 64),
            (7, 3),
        ] {
            let g = groups(n, max);
            assert!(g.len() <= max, "{n} {max}");
            let flat: Vec<usize> = g.iter().flat_map(|r| r.clone()).collect();
            assert_eq!(flat, (0..n).collect::<Vec<_>>());
        }
    }
}
