//! Issue 15, item 8: the crate-wide SIMD dispatch (`relmo::simd`) seen from
//! the public API. Every level this CPU has gives the portable level's
//! answers: the searcher, whose plan choice depends on the level and whose
//! bitmap plans run the dispatched bitmap kernels, and the DTW. (The unit
//! tests beside each kernel compare the kernels themselves and check that a
//! forced level reaches the build that runs.)

use proptest::prelude::*;
use relmo::index::{
    CodeSet, DocId, FuzzyQuery, InvertedIndex, Mode, QueryPlan, SubIndexHit, SubIndexSearcher,
};
use relmo::segment::{segment_codes, BitProjection};
use relmo::simd::{available, detected, with_level, Level};
use relmo::templates::{Matcher, QuantizedTemplate};

const BITS: u32 = 8;

/// splitmix64 from one seed.
fn rng(seed: u64) -> impl FnMut() -> u64 {
    let mut x = seed;
    move || {
        x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// Documents of random 8-bit frames, `skew` bits of each frame forced to
/// zero now and then (so patterns of every selectivity occur).
fn index(seed: u64, docs: &[usize], skew: u32) -> InvertedIndex {
    let mut r = rng(seed);
    let mut index = InvertedIndex::new(BitProjection::new((1 << BITS) - 1).unwrap());
    for (d, &n) in docs.iter().enumerate() {
        let frames: Vec<u32> = (0..n)
            .map(|_| {
                let x = r();
                let c = (x & 0xff) as u32;
                if x >> 40 & 1 == 1 {
                    c & !((1 << skew) - 1)
                } else {
                    c
                }
            })
            .collect();
        index
            .add_segments(d as DocId * 2 + 1, segment_codes(&frames))
            .unwrap();
    }
    index
}

fn set_strategy() -> impl Strategy<Value = CodeSet> {
    prop_oneof![
        (0u32..256).prop_map(CodeSet::single),
        (0u32..256, 0u32..256).prop_map(|(c, v)| CodeSet::pattern(c, v)),
        prop::collection::vec(0u32..256, 0..6).prop_map(CodeSet::set),
    ]
}

/// Every query type the plans serve, Auto and Bitmaps plans, with the
/// plans Auto picks.
type Answers = Vec<(Vec<SubIndexHit>, Option<QueryPlan>)>;

fn answers(s: &SubIndexSearcher, q: &[CodeSet], k: usize) -> Answers {
    let fq = FuzzyQuery::new(q.to_vec());
    let sizes: Vec<usize> = q.iter().map(|c| s.fuzzy_list_len(c)).collect();
    let plan = |mode| Some(s.plan(q, &sizes, mode));
    let mut out = Vec::new();
    for p in [QueryPlan::Auto, QueryPlan::Bitmaps] {
        out.push((s.fuzzy_with(&fq, p), plan(Mode::Fuzzy)));
        out.push((s.adaptive_with(&fq, p), plan(Mode::Adaptive)));
        out.push((s.mismatch_with(&fq, k, p), plan(Mode::Mismatch { k })));
    }
    out
}

/// The hits alone (plans may differ between levels, hits may not).
fn hits(a: &Answers) -> Vec<&Vec<SubIndexHit>> {
    a.iter().map(|(h, _)| h).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The searcher's hits at every level equal the portable level's.
    #[test]
    fn searcher_hits_at_every_level_equal_the_portable_ones(
        seed in any::<u64>(),
        docs in prop::collection::vec(0usize..3000, 1..5),
        skew in 0u32..8,
        q in prop::collection::vec(set_strategy(), 1..4),
        k in 0usize..3,
    ) {
        let s = index(seed, &docs, skew).searcher();
        let want = with_level(Level::Portable, || answers(&s, &q, k));
        for l in available() {
            let got = with_level(l, || answers(&s, &q, k));
            prop_assert_eq!(hits(&got), hits(&want), "level {}", l);
        }
    }

    /// The DTW's curve at every level equals the portable level's, bit for
    /// bit.
    #[test]
    fn dtw_at_every_level_equals_the_portable_one(
        ids in prop::collection::btree_set(1u8..=64, 1..40),
        cols in prop::collection::vec((any::<u64>(), any::<u64>(), 0.2f64..3.4), 1..40),
        rows in prop::collection::vec(any::<u64>(), 0..200),
    ) {
        let fmask = ids.iter().fold(0u64, |a, &id| a | 1 << (id - 1));
        let care: Vec<u64> = cols.iter().map(|c| c.1 & c.1.rotate_left(9) & fmask).collect();
        let ones = cols.iter().zip(&care).map(|(c, &m)| c.0 & m).collect();
        let w = cols.iter().map(|c| c.2).collect();
        let q = QuantizedTemplate::from_masks("r", ids.into_iter().collect(), ones, care, w).unwrap();
        let rows: Vec<u64> = rows.into_iter().map(|r| r & fmask).collect();
        let m = Matcher::new(&q);
        let bits = || {
            let c = m.curve(&rows);
            (c.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), c.starts)
        };
        let want = with_level(Level::Portable, bits);
        for l in available() {
            prop_assert_eq!(&with_level(l, bits), &want, "level {}", l);
        }
    }
}

/// The forced level reaches the searcher's cost model: with AVX2 a word
/// pass is costed at half the portable price, so some queries switch from
/// the list plans to the bitmap plans (with the same hits). One 8-bit
/// pattern over uniform codes matches about 1 in 256 segments, between the
/// two break-even points.
#[test]
fn a_forced_level_changes_the_searchers_plans_not_its_hits() {
    let s = index(7, &[30_000, 12_345], 0).searcher();
    let mut switched = 0;
    for v in 0..256u32 {
        let q = [CodeSet::pattern(0xff, v)];
        let sizes = [s.fuzzy_list_len(&q[0])];
        let plans: Vec<QueryPlan> = available()
            .map(|l| with_level(l, || s.plan(&q, &sizes, Mode::Fuzzy)))
            .collect();
        let want = with_level(Level::Portable, || answers(&s, &q, 0));
        for l in available() {
            assert_eq!(
                hits(&with_level(l, || answers(&s, &q, 0))),
                hits(&want),
                "{l}"
            );
        }
        if plans.windows(2).any(|p| p[0] != p[1]) {
            assert_eq!(plans[0], QueryPlan::Lists, "code {v}");
            switched += 1;
        }
    }
    if detected() >= Level::Avx2 {
        assert!(switched > 0, "no plan depends on the forced level");
    } else {
        assert_eq!(switched, 0);
    }
    eprintln!(
        "levels compared: {:?}; {switched} of 256 queries switch plans",
        available().collect::<Vec<_>>()
    );
}
