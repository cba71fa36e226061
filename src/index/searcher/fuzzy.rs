//! Fuzzy hits, algorithms.md §6.3: admissible sets per position.

use super::plan::order_by;
use super::{QueryPlan, SubIndexHit, SubIndexSearcher};
use crate::index::bitmaps;
use crate::index::query::{CodeSet, FuzzyQuery};
use crate::index::Mode;

impl SubIndexSearcher {
    /// Fuzzy hits, algorithms.md §6.3: H(V) = ⋂ₙ (L(Vₙ) − n) with
    /// L(Vₙ) = ⋃_{v∈Vₙ} L(v); database segment k + n has a code in Vₙ for
    /// every n. See [`Self::fuzzy_ids`] for the plans.
    pub fn fuzzy(&self, q: &FuzzyQuery) -> Vec<SubIndexHit> {
        self.fuzzy_with(q, QueryPlan::Auto)
    }

    /// [`Self::fuzzy`] with a given plan.
    pub fn fuzzy_with(&self, q: &FuzzyQuery, plan: QueryPlan) -> Vec<SubIndexHit> {
        self.window_hits(q, &self.fuzzy_ids(q.positions(), plan, None))
    }

    /// The fuzzy hit set H(V) as ascending global ids of first segments.
    /// [`QueryPlan::Lists`] (and `Pairs`): from the smallest fuzzy list, one list
    /// L(v) at a time (no k-way merge), the other positions tested by
    /// lookup, most selective first, the surviving ids sorted at the end;
    /// [`QueryPlan::Bitmaps`]: L(Vₙ) as bitmaps from the bit columns, ANDed
    /// shifted by n, most selective first, block by block with a block left
    /// as soon as nothing in it is left (the bit columns' `and_terms`).
    /// `allowed` restricts the first segments as in [`Self::exact_ids`].
    pub fn fuzzy_ids(&self, pos: &[CodeSet], plan: QueryPlan, allowed: Option<&[u64]>) -> Vec<u32> {
        if pos.is_empty() {
            return Vec::new();
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Fuzzy);
        if plan == QueryPlan::Bitmaps {
            return self.fuzzy_ids_bitmaps(pos, &sizes, allowed);
        }
        let order = order_by(&sizes);
        let p = order[0];
        let mut ids = Vec::new();
        self.for_each_list(&pos[p], |i| {
            for &x in self.list_at(i) {
                let Some(k) = x.checked_sub(p as u32) else {
                    continue;
                };
                if allowed.is_none_or(|a| bitmaps::test(a, k))
                    && order[1..]
                        .iter()
                        .all(|&n| self.member(k + n as u32, &pos[n]))
                {
                    ids.push(k);
                }
            }
        });
        ids.sort_unstable();
        ids
    }

    pub(super) fn fuzzy_ids_bitmaps(
        &self,
        pos: &[CodeSet],
        sizes: &[usize],
        allowed: Option<&[u64]>,
    ) -> Vec<u32> {
        let words = self.columns.n_words();
        let order = order_by(sizes);
        // sets given by their codes are scattered into bitmaps; patterns
        // are read from the columns
        let mats: Vec<Vec<u64>> = order
            .iter()
            .filter(|&&n| matches!(pos[n], CodeSet::Set(_)))
            .map(|&n| {
                let mut m = vec![0u64; words + 1];
                self.admissible_into(&pos[n], &mut m);
                m
            })
            .collect();
        let mut mats = mats.iter();
        let mut terms = Vec::with_capacity(pos.len());
        for &n in &order {
            let term = match &pos[n] {
                CodeSet::Pattern { care, value } => {
                    self.columns.pattern_term(self.n_bits, *care, *value, n)
                }
                CodeSet::Set(_) => mats.next().map(|m| bitmaps::Term::bitmap(m, n)),
            };
            let Some(term) = term else {
                return Vec::new();
            };
            terms.push(term);
        }
        // the bitmap and the block buffer in one allocation
        let mut words_and_scratch = vec![0u64; words + bitmaps::scratch_words(words)];
        let (acc, scratch) = words_and_scratch.split_at_mut(words);
        let assign = match allowed {
            Some(a) => {
                acc.copy_from_slice(&a[..words]);
                false
            }
            None => true,
        };
        if !bitmaps::and_terms(&terms, acc, scratch, assign) {
            return Vec::new();
        }
        bitmaps::ids_of(acc)
    }

    /// L(V) as a bitmap over the ids into `out[..n_words]`, the padding
    /// after it zeroed.
    pub(super) fn admissible_into(&self, set: &CodeSet, out: &mut [u64]) {
        match set {
            CodeSet::Pattern { care, value } => {
                self.columns.pattern_into(self.n_bits, *care, *value, out);
            }
            CodeSet::Set(_) => {
                out.fill(0);
                self.for_each_list(set, |i| {
                    for &id in self.list_at(i) {
                        out[id as usize / 64] |= 1 << (id % 64);
                    }
                });
            }
        }
    }
}
