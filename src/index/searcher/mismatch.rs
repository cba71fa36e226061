//! k-mismatch fuzzy hits, algorithms.md §6.5.

use super::plan::order_by;
use super::{QueryPlan, SubIndexHit, SubIndexSearcher, GAP};
use crate::index::bitmaps;
use crate::index::query::{CodeSet, FuzzyQuery};
use crate::index::Mode;

impl SubIndexSearcher {
    /// k-mismatch fuzzy hits (algorithms.md §6.5): windows of N + 1
    /// consecutive segments of one document where at most `k` positions n
    /// have a code outside Vₙ. (Exact queries are the case of singleton
    /// sets.) Returns nothing when `k ≥ N + 1` (every window would match;
    /// [`crate::index::Query::validate`] rejects that). See [`Self::mismatch_ids`].
    pub fn mismatch(&self, q: &FuzzyQuery, k: usize) -> Vec<SubIndexHit> {
        self.mismatch_with(q, k, QueryPlan::Auto)
    }

    /// [`Self::mismatch`] with a given plan.
    pub fn mismatch_with(&self, q: &FuzzyQuery, k: usize, plan: QueryPlan) -> Vec<SubIndexHit> {
        self.window_hits(q, &self.mismatch_ids(q.positions(), k, plan, None))
    }

    /// The k-mismatch hit set as ascending ids of first segments.
    /// [`QueryPlan::Lists`] (and `Pairs`): candidates from the k + 1 smallest
    /// fuzzy lists — by the pigeonhole principle every hit matches at least
    /// one of any k + 1 positions — verified by lookup; [`QueryPlan::Bitmaps`]:
    /// per id, the misses over all positions counted in k + 1 bit-sliced
    /// saturating counters, windows touching a gap id excluded.
    /// `allowed` restricts the first segments as in [`Self::exact_ids`].
    pub fn mismatch_ids(
        &self,
        pos: &[CodeSet],
        k: usize,
        plan: QueryPlan,
        allowed: Option<&[u64]>,
    ) -> Vec<u32> {
        let n_pos = pos.len();
        if n_pos == 0 || k >= n_pos {
            return Vec::new();
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Mismatch { k });
        if plan == QueryPlan::Bitmaps {
            return self.mismatch_ids_bitmaps(pos, k, allowed);
        }
        let order = order_by(&sizes);
        let mut ids: Vec<u32> = Vec::new();
        for &n in &order[..=k] {
            self.for_each_list(&pos[n], |i| {
                'cand: for &x in self.list_at(i) {
                    let Some(start) = x.checked_sub(n as u32) else {
                        continue;
                    };
                    if allowed.is_some_and(|a| !bitmaps::test(a, start)) {
                        continue;
                    }
                    let mut misses = 0;
                    for (m, set) in pos.iter().enumerate() {
                        let c = self.code(start + m as u32);
                        if c == GAP {
                            continue 'cand;
                        }
                        if !set.contains(c) {
                            misses += 1;
                            if misses > k {
                                continue 'cand;
                            }
                        }
                    }
                    ids.push(start);
                }
            });
        }
        // a window matching several of the k + 1 positions is found once per match
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    fn mismatch_ids_bitmaps(&self, pos: &[CodeSet], k: usize, allowed: Option<&[u64]>) -> Vec<u32> {
        let words = self.columns.n_words();
        let mut m = vec![0u64; words + pos.len() / 64 + 2];
        // windows whose N + 1 ids all hold segments (inside one document)
        let mut window = match allowed {
            Some(a) => a[..words].to_vec(),
            None => vec![!0u64; words],
        };
        self.columns.valid_into(&mut m);
        for n in 0..pos.len() {
            if !bitmaps::and_shifted(&mut window, &m, n) {
                return Vec::new();
            }
        }
        // ge[j]: "at least j + 1 misses"
        let mut ge = vec![0u64; (k + 1) * words];
        for (n, set) in pos.iter().enumerate() {
            self.admissible_into(set, &mut m);
            bitmaps::shifted_words(&m, n, words, |w, x| {
                let miss = !x & window[w];
                for j in (1..=k).rev() {
                    ge[j * words + w] |= ge[(j - 1) * words + w] & miss;
                }
                ge[w] |= miss;
            });
        }
        let over = &ge[k * words..];
        for (w, x) in window.iter_mut().enumerate() {
            *x &= !over[w];
        }
        bitmaps::ids_of(&window)
    }
}
