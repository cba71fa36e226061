//! Exact hits, Eq. (1.7): shifted intersection of the lists, pair lists,
//! or the bitmap plan on singleton sets.

use super::build::pair_key;
use super::{QueryPlan, SubIndexHit, SubIndexSearcher};
use crate::index::bitmaps;
use crate::index::query::CodeSet;

impl SubIndexSearcher {
    /// Exact hits, seed chapter Eq. (1.7): H(v) = ⋂ₙ (L(vₙ) − n)
    /// (algorithms.md §6.3). A hit k covers segments k … k + N of one
    /// document (the gap ids keep chains inside documents). `durations`
    /// (query frames per position) gives the score; pass `&[]` for none.
    /// The plan is chosen by [`QueryPlan::Auto`]; see [`Self::exact_ids`].
    pub fn exact(&self, codes: &[u32], durations: &[u32]) -> Vec<SubIndexHit> {
        self.exact_with(codes, durations, QueryPlan::Auto)
    }

    /// [`Self::exact`] with a given plan.
    pub fn exact_with(
        &self,
        codes: &[u32],
        durations: &[u32],
        plan: QueryPlan,
    ) -> Vec<SubIndexHit> {
        let n = codes.len();
        // durations of another length than the query give no score
        let d = if durations.len() == n { durations } else { &[] };
        self.scored_windows(&self.exact_ids(codes, plan, None), n, d)
    }

    /// The exact hit set H(v) as the ascending global ids of the first
    /// segments. [`QueryPlan::Lists`]: shifted intersection of the sorted lists,
    /// smallest first, with galloping search; [`QueryPlan::Pairs`] (and `Auto`
    /// for N ≥ 1): candidates from the smallest pair list L(vₙ, vₙ₊₁) − n,
    /// the other positions tested by lookup; [`QueryPlan::Bitmaps`]: the fuzzy
    /// bitmap plan on singleton sets.
    ///
    /// `allowed` (a bitmap over the ids, see [`Self::window_filter`])
    /// restricts the first segments; hits outside it are not reported.
    pub fn exact_ids(&self, codes: &[u32], plan: QueryPlan, allowed: Option<&[u64]>) -> Vec<u32> {
        if codes.is_empty() {
            return Vec::new();
        }
        let mut ids = match plan {
            QueryPlan::Bitmaps => {
                let sets: Vec<CodeSet> = codes.iter().map(|&c| CodeSet::single(c)).collect();
                let sizes: Vec<usize> = codes.iter().map(|&c| self.list(c).len()).collect();
                return self.fuzzy_ids_bitmaps(&sets, &sizes, allowed);
            }
            QueryPlan::Pairs | QueryPlan::Auto if codes.len() >= 2 => self.exact_ids_pairs(codes),
            _ => self.exact_ids_lists(codes),
        };
        if let Some(a) = allowed {
            ids.retain(|&k| bitmaps::test(a, k));
        }
        ids
    }

    fn exact_ids_lists(&self, codes: &[u32]) -> Vec<u32> {
        let lists: Vec<&[u32]> = codes.iter().map(|&c| self.list(c)).collect();
        let mut order: Vec<usize> = (0..lists.len()).collect();
        order.sort_by_key(|&n| lists[n].len());
        let p = order[0];
        let mut h: Vec<u32> = lists[p]
            .iter()
            .filter_map(|&x| x.checked_sub(p as u32))
            .collect();
        for &n in &order[1..] {
            if h.is_empty() {
                break;
            }
            retain_shifted(&mut h, lists[n], n as u32);
        }
        h
    }

    fn exact_ids_pairs(&self, codes: &[u32]) -> Vec<u32> {
        // the rarest pair; any pair that does not occur means no hit
        let mut best: Option<(usize, &[u32])> = None;
        for n in 0..codes.len() - 1 {
            let list = self.pair_list(codes[n], codes[n + 1]);
            if list.is_empty() {
                return Vec::new();
            }
            if best.is_none_or(|(_, b)| list.len() < b.len()) {
                best = Some((n, list));
            }
        }
        let Some((p, list)) = best else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for &x in list {
            let Some(k) = x.checked_sub(p as u32) else {
                continue;
            };
            // codes[m] is never GAP here (every code is in an occurring pair)
            let ok = codes
                .iter()
                .enumerate()
                .all(|(m, &c)| m == p || m == p + 1 || self.code(k + m as u32) == c);
            if ok {
                out.push(k);
            }
        }
        out
    }

    /// The pair list of (a, b): the sorted ids k with w_k = a and
    /// w_{k+1} = b (empty when the pair does not occur).
    pub(crate) fn pair_list(&self, a: u32, b: u32) -> &[u32] {
        match self.pair_keys.binary_search(&pair_key(a, b)) {
            Ok(i) => {
                &self.pair_postings
                    [self.pair_offsets[i] as usize..self.pair_offsets[i + 1] as usize]
            }
            Err(_) => &[],
        }
    }
}

/// Keeps the h ∈ `h` (sorted) with h + shift ∈ `list` (sorted), by galloping.
fn retain_shifted(h: &mut Vec<u32>, list: &[u32], shift: u32) {
    let mut lo = 0;
    let mut w = 0;
    for r in 0..h.len() {
        let Some(target) = h[r].checked_add(shift) else {
            break;
        };
        lo = gallop(list, lo, target);
        if lo == list.len() {
            break;
        }
        if list[lo] == target {
            h[w] = h[r];
            w += 1;
        }
    }
    h.truncate(w);
}

/// First index ≥ `lo` with list[i] ≥ target (exponential, then binary search).
#[inline]
pub(super) fn gallop(list: &[u32], lo: usize, target: u32) -> usize {
    if lo >= list.len() || list[lo] >= target {
        return lo;
    }
    // invariant: list[prev] < target; the answer lies in (prev, hi]
    let (mut prev, mut step) = (lo, 1);
    let mut hi = lo + 1;
    while hi < list.len() && list[hi] < target {
        prev = hi;
        step *= 2;
        hi = lo + step;
    }
    let hi = hi.min(list.len());
    prev + 1 + list[prev + 1..hi].partition_point(|&x| x < target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gallop_finds_lower_bounds() {
        let l = [1, 3, 5, 7, 9, 11, 13, 15, 17];
        for lo in 0..l.len() {
            for t in 0..20 {
                let want = lo + l[lo..].partition_point(|&x| x < t);
                assert_eq!(gallop(&l, lo, t), want, "lo {lo} t {t}");
            }
        }
        assert_eq!(gallop(&[], 0, 5), 0);
    }
}
