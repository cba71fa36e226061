//! Adaptive fuzzy hits, algorithms.md §6.4: chains of maximal runs.

use super::plan::order_by;
use super::{QueryPlan, SubIndexHit, SubIndexSearcher};
use crate::index::bitmaps;
use crate::index::query::{CodeSet, FuzzyQuery};
use crate::index::rank::LengthScorer;
use crate::index::Mode;

impl SubIndexSearcher {
    /// Adaptive fuzzy hits (algorithms.md §6.4, \[25\], \[26\]): segment indices
    /// i_0 < i_1 < … < i_{N+1} of one document such that block n, segments
    /// i_n … i_{n+1} − 1, is a **maximal run** of consecutive segments with
    /// codes in Vₙ. Reported as (first segment i_0, last segment
    /// i_{N+1} − 1) and the merged ("adaptive") frame range.
    ///
    /// With V_n ∩ V_{n+1} = ∅ (every query built from an example) this is
    /// exactly the (mem) definition of §6.4 with each hit reported at the
    /// start of its first run and extended to the end of its last run.
    /// **General case (V_n ∩ V_{n+1} ≠ ∅), our choice:** blocks stay maximal
    /// runs of their own set, so block n + 1 must start where the run of
    /// Vₙ ends (segment i_{n+1} − 1 in Vₙ, segment i_{n+1} not in Vₙ). This
    /// keeps hits disjoint and uniquely determined by any one of their blocks;
    /// splits that cut a run of Vₙ early in favour of V_{n+1} are not
    /// reported.
    ///
    /// Algorithm: take the position p with the smallest fuzzy list; its
    /// maximal intervals of consecutive ids are the candidate blocks
    /// (step 2 of §6.4) — [`QueryPlan::Lists`]: the ids of L(V_p) whose
    /// predecessor is not in V_p, without sorting the union;
    /// [`QueryPlan::Bitmaps`]: the set bits of L(V_p) & ¬(L(V_p) shifted by one),
    /// in order. Each is extended to the left for p − 1 … 0 and to the right
    /// for p + 1 … N, each block a maximal run found by lookup (the linear
    /// merge of step 4, done from the pivot in both directions).
    pub fn adaptive(&self, q: &FuzzyQuery) -> Vec<SubIndexHit> {
        self.adaptive_with(q, QueryPlan::Auto)
    }

    /// [`Self::adaptive`] with a given plan.
    pub fn adaptive_with(&self, q: &FuzzyQuery, plan: QueryPlan) -> Vec<SubIndexHit> {
        self.adaptive_within(q, plan, None)
    }

    /// [`Self::adaptive_with`] keeping only the hits that hold at least one
    /// segment of `allowed` (a bitmap over the ids, e.g.
    /// [`Self::window_filter`] with windows of one segment).
    pub(crate) fn adaptive_within(
        &self,
        q: &FuzzyQuery,
        plan: QueryPlan,
        allowed: Option<&[u64]>,
    ) -> Vec<SubIndexHit> {
        let mut out = Vec::new();
        let scorer = LengthScorer::new(q.durations());
        let sorted = self.adaptive_each(q.positions(), plan, allowed, |first, last, bounds| {
            out.push(self.hit(first, last, self.adaptive_score(&scorer, q, bounds)));
        });
        if !sorted {
            out.sort_unstable_by_key(|h| (h.doc, h.first_segment));
        }
        out
    }

    /// The adaptive hit set as ascending (first, last) global segment ids.
    pub fn adaptive_spans(&self, pos: &[CodeSet], plan: QueryPlan) -> Vec<(u32, u32)> {
        if pos.is_empty() {
            return Vec::new();
        }
        let (_, plan) = self.sizes_and_plan(pos, plan, Mode::Adaptive);
        if plan == QueryPlan::Bitmaps {
            return self.adaptive_spans_bitmaps(pos);
        }
        let mut out = Vec::new();
        if !self.adaptive_each(pos, plan, None, |first, last, _| out.push((first, last))) {
            out.sort_unstable();
        }
        out
    }

    /// The adaptive hits, word-parallel: a chain of maximal runs is followed
    /// for every run start of V_0 at once — the runs of L(V_n) holding a
    /// live start end one bit before (L(V_n) + live) & ¬L(V_n)
    /// ([`bitmaps::run_ends`]); the live starts of block n + 1 are those
    /// bits that start a run of V_{n+1}. That gives the ends of all complete
    /// chains; the same on the reversed bitmaps with the positions in
    /// reverse order gives their starts. A chain is determined by its start
    /// and by its end, and a later start has a later end (maximal runs of
    /// one set are ordered), so the i-th start and the i-th end make the
    /// i-th hit.
    fn adaptive_spans_bitmaps(&self, pos: &[CodeSet]) -> Vec<(u32, u32)> {
        self.adaptive_spans_and_sets(pos).0
    }

    /// [`Self::adaptive_spans_bitmaps`] and the bitmaps L(Vₙ) it built
    /// (each with a zero word past the id space).
    fn adaptive_spans_and_sets(&self, pos: &[CodeSet]) -> (Vec<(u32, u32)>, Vec<Vec<u64>>) {
        // one zero word past the id space takes the carry of a run that ends
        // at the last id, and in reverse the start at id 0
        let words = self.columns.n_words() + 1;
        let mut fwd: Vec<Vec<u64>> = Vec::with_capacity(pos.len());
        for set in pos {
            let mut m = vec![0u64; words];
            self.admissible_into(set, &mut m);
            fwd.push(m);
        }
        let Some(ends) = chain_ends(&fwd) else {
            return (Vec::new(), fwd);
        };
        let rev: Vec<Vec<u64>> = fwd
            .iter()
            .rev()
            .map(|m| {
                // and one zero word past the reversed ids for the id "−1"
                let mut r = vec![0u64; words + 1];
                bitmaps::reversed(m, &mut r[..words]);
                r
            })
            .collect();
        let Some(starts) = chain_ends(&rev) else {
            return (Vec::new(), fwd);
        };
        let bits = (words * 64) as u32;
        let mut firsts = Vec::new();
        // reversed bit r is id bits − 1 − r, the id before the chain's
        // start, so the start is bits − r
        bitmaps::for_each_one(&starts, |r| firsts.push(bits - r));
        firsts.reverse();
        let mut lasts = Vec::with_capacity(firsts.len());
        bitmaps::for_each_one(&ends, |e| lasts.push(e - 1));
        debug_assert_eq!(lasts.len(), firsts.len());
        (firsts.into_iter().zip(lasts).collect(), fwd)
    }

    /// Calls `f(first, last, block bounds)` for every adaptive hit; returns
    /// whether the calls came in increasing order of `first`.
    fn adaptive_each(
        &self,
        pos: &[CodeSet],
        plan: QueryPlan,
        allowed: Option<&[u64]>,
        mut f: impl FnMut(u32, u32, &[u32]),
    ) -> bool {
        let keep = |first: u32, last: u32| allowed.is_none_or(|a| bitmaps::any_in(a, first, last));
        if pos.is_empty() {
            return true;
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Adaptive);
        let mut bounds = vec![0u32; pos.len() + 1]; // block starts, then one past the end
        if plan == QueryPlan::Bitmaps {
            // the hits word-parallel, then each one's blocks by bit scans:
            // block n runs from its start to the next id outside L(Vₙ)
            let (spans, sets) = self.adaptive_spans_and_sets(pos);
            for (first, last) in spans {
                if !keep(first, last) {
                    continue;
                }
                let mut cur = first;
                for (n, m) in sets.iter().enumerate() {
                    bounds[n] = cur;
                    cur = bitmaps::next_zero(m, cur + 1);
                }
                bounds[pos.len()] = cur;
                debug_assert_eq!(cur, last + 1);
                f(first, last, &bounds);
            }
            return true;
        }
        let p = order_by(&sizes)[0];
        let set = &pos[p];
        let mut from_run = |a: u32| {
            let mut b = a;
            while self.member(b + 1, set) {
                b += 1;
            }
            if let Some((first, last)) = self.chain(pos, p, a, b, &mut bounds) {
                if keep(first, last) {
                    f(first, last, &bounds);
                }
            }
        };
        // every maximal run of V_p exactly once: from the ids of L(V_p) that
        // start a run (their predecessor is not in V_p), in any order
        let mut n_lists = 0;
        self.for_each_list(set, |i| {
            n_lists += 1;
            for &a in self.list_at(i) {
                if a > 0 && self.member(a - 1, set) {
                    continue;
                }
                from_run(a);
            }
        });
        n_lists <= 1
    }

    /// Extends the maximal run [a, b] of V_p to a chain of maximal runs for
    /// all positions; fills `bounds` with the block starts (global ids) and
    /// one past the last block.
    fn chain(
        &self,
        pos: &[CodeSet],
        p: usize,
        a: u32,
        b: u32,
        bounds: &mut [u32],
    ) -> Option<(u32, u32)> {
        bounds[p] = a;
        let mut start = a;
        for n in (0..p).rev() {
            let set = &pos[n];
            // block n ends at start − 1 and is maximal there: start ∉ Vₙ
            if start == 0 || !self.member(start - 1, set) || set.contains(self.code(start)) {
                return None;
            }
            let mut s = start - 1;
            while s > 0 && self.member(s - 1, set) {
                s -= 1;
            }
            start = s;
            bounds[n] = s;
        }
        let mut end = b;
        for (n, set) in pos.iter().enumerate().skip(p + 1) {
            // block n starts at end + 1 and is maximal there: end ∉ Vₙ
            if !self.member(end + 1, set) || set.contains(self.code(end)) {
                return None;
            }
            bounds[n] = end + 1;
            let mut e = end + 1;
            while self.member(e + 1, set) {
                e += 1;
            }
            end = e;
        }
        bounds[pos.len()] = end + 1;
        Some((start, end))
    }

    fn adaptive_score(&self, scorer: &LengthScorer, q: &FuzzyQuery, bounds: &[u32]) -> f64 {
        let d = q.durations();
        if d.is_empty() {
            return 1.0;
        }
        let last = bounds[d.len()] - 1;
        let end_frame = self.starts[last as usize] + self.lens[last as usize];
        let frame = |n: usize| {
            if n == d.len() {
                end_frame
            } else {
                self.starts[bounds[n] as usize]
            }
        };
        scorer.score((0..d.len()).map(|n| frame(n + 1) - frame(n)))
    }
}

/// The bits just after the last block of every complete chain of maximal
/// runs of `m[0]`, `m[1]`, … (see `adaptive_spans_bitmaps`); `None` when
/// there is none.
fn chain_ends(m: &[Vec<u64>]) -> Option<Vec<u64>> {
    let words = m.first()?.len();
    let mut alive = vec![0u64; words];
    bitmaps::run_starts(&m[0], &mut alive);
    let mut next = vec![0u64; words];
    let mut starts = vec![0u64; words];
    for (n, mn) in m.iter().enumerate() {
        if !bitmaps::run_ends(mn, &alive, &mut next) {
            return None;
        }
        if let Some(following) = m.get(n + 1) {
            bitmaps::run_starts(following, &mut starts);
            for ((a, &x), &r) in alive.iter_mut().zip(&next).zip(&starts) {
                *a = x & r;
            }
        }
    }
    Some(next)
}
