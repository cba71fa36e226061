//! [`QueryPlan`]: how a query is evaluated, and the cost model that picks one.

use super::SubIndexSearcher;
use crate::index::query::{low_bits, CodeSet};
use crate::index::Mode;

/// How a query is evaluated (module docs). Every plan gives the same hits;
/// they differ in cost only, and the tests run each one against the scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QueryPlan {
    /// The cheapest plan by the cost model of [`SubIndexSearcher::plan`].
    #[default]
    Auto,
    /// The inverted lists L(v): candidates from the smallest (fuzzy) list,
    /// the other positions tested by lookup (exact: shifted intersection).
    Lists,
    /// Exact queries: candidates from the rarest consecutive code pair
    /// (other query types: as [`QueryPlan::Lists`]).
    Pairs,
    /// Bit columns: word-parallel shifted intersection (exact, fuzzy,
    /// k-mismatch); adaptive queries take the run starts of their pivot
    /// position from them.
    Bitmaps,
}

/// Relative cost of one pass of the bitmap plans over one word (64 ids),
/// in units of one list element handled by the list plans (a candidate
/// tested by lookup), measured with `relmo-bench index --plans` (README.md,
/// "Measured"); twice as much without AVX2 (the kernels' SSE2 build). It
/// only chooses between plans that give identical hits. The kernels' build is the crate-wide [`crate::simd::level`], so a
/// level forced or capped there is the one costed here.
fn word_cost() -> f64 {
    if crate::simd::level() >= crate::simd::Level::Avx2 {
        0.07
    } else {
        0.14
    }
}

impl SubIndexSearcher {
    /// The fuzzy list sizes |L(Vₙ)| of the positions, and `plan` with
    /// [`QueryPlan::Auto`] resolved by [`Self::plan`].
    pub(super) fn sizes_and_plan(
        &self,
        pos: &[CodeSet],
        plan: QueryPlan,
        mode: Mode,
    ) -> (Vec<usize>, QueryPlan) {
        let sizes: Vec<usize> = pos.iter().map(|s| self.fuzzy_list_len(s)).collect();
        let plan = match plan {
            QueryPlan::Auto => self.plan(pos, &sizes, mode),
            p => p,
        };
        (sizes, plan)
    }

    /// The plan [`QueryPlan::Auto`] picks, by a cost model in list elements: the
    /// list plans touch the candidates of their pivot list(s) (the k + 1
    /// smallest for k mismatches, the smallest otherwise); the bitmap plans
    /// do one pass over the id space's words per position and pattern bit
    /// (a set given by its codes is scattered from its lists instead).
    /// `sizes` are the fuzzy list lengths |L(Vₙ)|. Exact queries use
    /// [`QueryPlan::Pairs`].
    pub fn plan(&self, pos: &[CodeSet], sizes: &[usize], mode: Mode) -> QueryPlan {
        let words = self.columns.n_words() as f64;
        let full = low_bits(self.n_bits);
        // passes over the words: four pattern bits per pass, plus the AND
        let materialise = |n: usize| match &pos[n] {
            CodeSet::Pattern { care, .. } => {
                words * f64::from((care & full).count_ones().max(1).div_ceil(4) + 1)
            }
            CodeSet::Set(_) => sizes[n] as f64 / word_cost(),
        };
        let mut sorted: Vec<usize> = sizes.to_vec();
        sorted.sort_unstable();
        let (lists, bits) = match mode {
            Mode::Exact => return QueryPlan::Pairs,
            Mode::Fuzzy => {
                // the bitmap plan usually stops after the few most selective positions
                let mut order = order_by(sizes);
                order.truncate(3);
                let b: f64 = order.iter().map(|&n| materialise(n)).sum();
                (sorted[0] as f64, b)
            }
            Mode::Mismatch { k } => {
                let k = k.min(pos.len() - 1);
                let l: usize = sorted[..=k].iter().sum();
                let b: f64 = (0..pos.len())
                    .map(|n| materialise(n) + words * (k as f64 + 2.0))
                    .sum();
                (l as f64 * 1.5, b)
            }
            Mode::Adaptive => {
                let p = order_by(sizes)[0];
                (sorted[0] as f64, materialise(p) + words)
            }
        };
        if bits * word_cost() < lists {
            QueryPlan::Bitmaps
        } else {
            QueryPlan::Lists
        }
    }
}

/// Positions by increasing size, ties by position.
pub(super) fn order_by(sizes: &[usize]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&n| (sizes[n], n));
    order
}
