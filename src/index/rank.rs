//! Ranking (algorithms.md §6.7, seed chapter §5.2): index hits are unordered
//! sets; these scores order them.
//!
//! * [`length_score`]: agreement of segment lengths. A hit matches the query
//!   block by block, so the query's durations ℓ_n (frames of position n) are
//!   compared with the hit's block durations ℓ′_n. **Our formula** (the
//!   papers' is not known, §6.7): the mean log ratio
//!   c = (1/(N+1)) Σₙ |ln(ℓ′ₙ/ℓₙ)|, reported as score = exp(−c) ∈ (0, 1]:
//!   1 for identical durations, 0.5 when every block is twice (or half) as
//!   long. A uniform time scaling by s scores 1/s (or s), so slower and
//!   faster performances are penalised symmetrically.
//! * [`dtw_score`]: optional re-ranking (\[10\] (mem)): classic DTW between
//!   the query's 30 Hz frames and the hit's frames on the selected features,
//!   local cost = Hamming distance / number of selected features, steps
//!   (1,0), (0,1), (1,1), total cost divided by n + m; score = 1 − cost.
//!   [`dtw_score_with_cancel`] is the same score checking a cancellation
//!   token between rows.

use crate::cancel::{Cancelled, Every};

/// Segment-length agreement exp(−mean |ln(ℓ′ₙ/ℓₙ)|) (module docs); 1 when
/// `query` is empty. `hit` yields ℓ′_0 … ℓ′_N (extra or missing items are
/// ignored / counted as a perfect match).
pub fn length_score(query: &[u32], hit: impl IntoIterator<Item = u32>) -> f64 {
    let table = ln_table();
    mean_log_ratio_score(
        query.iter().map(|&l| ln_in(table, l.max(1))),
        query.len(),
        hit,
    )
}

/// [`length_score`] of one query against many hits: the logs of the
/// query's durations taken once (the same arithmetic in the same order, so
/// the same scores to the bit).
#[derive(Debug, Clone)]
pub(crate) struct LengthScorer {
    ln_query: Vec<f64>,
}

impl LengthScorer {
    /// The scorer of the query durations ℓ_0 … ℓ_N.
    pub(crate) fn new(query: &[u32]) -> LengthScorer {
        LengthScorer {
            ln_query: query.iter().map(|&l| ln(l.max(1))).collect(),
        }
    }

    /// [`length_score`] of the hit durations ℓ′_0 … ℓ′_N.
    pub(crate) fn score(&self, hit: impl IntoIterator<Item = u32>) -> f64 {
        mean_log_ratio_score(self.ln_query.iter().copied(), self.ln_query.len(), hit)
    }
}

/// exp(−(1/n) Σ |ln ℓ′ − ln ℓ|) from the query's logs `ln_query` (n of
/// them) and the hit's durations; 1 when n = 0.
#[inline]
fn mean_log_ratio_score(
    ln_query: impl Iterator<Item = f64>,
    n: usize,
    hit: impl IntoIterator<Item = u32>,
) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let table = ln_table();
    let mut sum = 0.0;
    for (lq, h) in ln_query.zip(hit) {
        sum += (ln_in(table, h.max(1)) - lq).abs();
    }
    (-sum / n as f64).exp()
}

/// ln(x), tabulated for the short durations that dominate (ranking scores
/// every hit, so this is on the hot path).
#[inline]
fn ln(x: u32) -> f64 {
    ln_in(ln_table(), x)
}

/// ln(x) from `table` ([`ln_table`]) where it holds x.
#[inline]
fn ln_in(table: &[f64], x: u32) -> f64 {
    match table.get(x as usize) {
        Some(&v) => v,
        None => (x as f64).ln(),
    }
}

/// ln(i) for i < 1024 (ln 0 read as ln 1).
fn ln_table() -> &'static [f64] {
    const N: usize = 1024;
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| (0..N).map(|i| (i.max(1) as f64).ln()).collect())
}

/// The normalised DTW cost of two frame sequences on the bits of `mask`
/// (module docs), in [0, 1]; 1 when either is empty or the mask is empty.
/// O(n·m) time, O(m) memory.
pub fn dtw_cost(a: &[u64], b: &[u64], mask: u64) -> f64 {
    match dtw_cost_ticking(a, b, mask, |_| Ok(())) {
        Ok(c) => c,
        Err(_) => unreachable!("never cancelled"),
    }
}

/// [`dtw_cost`] counting its cells in `every` (one tick per row of the
/// table), which checks a cancellation token once per budget; the same
/// cost to the bit.
pub fn dtw_cost_with_cancel(
    a: &[u64],
    b: &[u64],
    mask: u64,
    every: &mut Every<'_>,
) -> Result<f64, Cancelled> {
    dtw_cost_ticking(a, b, mask, |cells| every.tick(cells))
}

/// 1 − [`dtw_cost_with_cancel`].
pub fn dtw_score_with_cancel(
    query: &[u64],
    hit: &[u64],
    mask: u64,
    every: &mut Every<'_>,
) -> Result<f64, Cancelled> {
    Ok(1.0 - dtw_cost_with_cancel(query, hit, mask, every)?)
}

#[inline(always)]
fn dtw_cost_ticking(
    a: &[u64],
    b: &[u64],
    mask: u64,
    mut tick: impl FnMut(u64) -> Result<(), Cancelled>,
) -> Result<f64, Cancelled> {
    let bits = mask.count_ones();
    if a.is_empty() || b.is_empty() || bits == 0 {
        return Ok(1.0);
    }
    let cost = |x: u64, y: u64| ((x ^ y) & mask).count_ones();
    let m = b.len();
    let mut prev = vec![u32::MAX; m];
    let mut cur = vec![0u32; m];
    for (i, &x) in a.iter().enumerate() {
        tick(m as u64)?;
        for j in 0..m {
            let c = cost(x, b[j]);
            let best = if i == 0 && j == 0 {
                0
            } else {
                let up = prev[j];
                let left = if j > 0 { cur[j - 1] } else { u32::MAX };
                let diag = if j > 0 { prev[j - 1] } else { u32::MAX };
                up.min(left).min(diag)
            };
            cur[j] = best.saturating_add(c);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    Ok(prev[m - 1] as f64 / (bits as f64 * (a.len() + m) as f64))
}

/// 1 − [`dtw_cost`]: 1 for identical sequences.
pub fn dtw_score(query: &[u64], hit: &[u64], mask: u64) -> f64 {
    1.0 - dtw_cost(query, hit, mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_score_is_one_for_equal_and_half_for_doubled_durations() {
        assert_eq!(length_score(&[3, 5], [3, 5]), 1.0);
        assert!((length_score(&[3, 5], [6, 10]) - 0.5).abs() < 1e-12);
        assert!((length_score(&[6, 10], [3, 5]) - 0.5).abs() < 1e-12);
        assert_eq!(length_score(&[], [1]), 1.0);
        let s = length_score(&[4, 4], [4, 8]);
        assert!((s - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn dtw_is_zero_on_time_warps_and_counts_bit_differences() {
        let q = [0b00, 0b01, 0b11];
        let warped = [0b00, 0b00, 0b01, 0b01, 0b01, 0b11];
        assert_eq!(dtw_cost(&q, &warped, 0b11), 0.0);
        assert_eq!(dtw_score(&q, &q, 0b11), 1.0);
        // one frame differing in one of two bits, path length 2 + 2
        assert!((dtw_cost(&[0b00, 0b01], &[0b00, 0b11], 0b11) - 1.0 / 8.0).abs() < 1e-12);
        // bits outside the mask are ignored
        assert_eq!(dtw_cost(&[0b10], &[0b00], 0b01), 0.0);
        assert_eq!(dtw_cost(&[], &[1], 1), 1.0);
    }

    #[test]
    fn cancellable_dtw_is_the_same_and_stops() {
        let q = [0b00, 0b01, 0b11, 0b10];
        let h = [0b00, 0b11, 0b01, 0b01, 0b11];
        let live = crate::cancel::Cancel::new();
        let got = dtw_score_with_cancel(&q, &h, 0b11, &mut live.every(3)).unwrap();
        assert_eq!(got.to_bits(), dtw_score(&q, &h, 0b11).to_bits());
        live.cancel();
        assert!(dtw_score_with_cancel(&q, &h, 0b11, &mut live.every(3)).is_err());
    }
}
