//! Every query type of the index against a brute-force scan of the feature
//! sequences (issue 4, item 5): identical hit sets, on random data and on
//! the shared corpus. New query tests go here; serialisation tests live in
//! `index_codec.rs`, CLI tests in `index_cli.rs`.

mod common;

use std::collections::BTreeSet;

use proptest::prelude::*;
use relmo::features::{FeatureMatrix, FeatureSet, MirrorPermutation, SubIndex};
use relmo::index::{
    rank::length_score, scan, BodyPart, CodeSet, DocId, FeatureMask, FuzzyQuery, InvertedIndex,
    Mode, MotionIndex, PartialVector, Query, QueryPlan, SubIndexHit,
};

/// Every evaluation plan: each must give the scan's hits.
const PLANS: [QueryPlan; 4] = [
    QueryPlan::Auto,
    QueryPlan::Lists,
    QueryPlan::Pairs,
    QueryPlan::Bitmaps,
];
use relmo::segment::{feature_sequence, segment_codes, segment_rows, BitProjection, Segment};

// ---------------------------------------------------------------------------
// sub-index level: random documents over a 3-bit alphabet

const BITS: u32 = 3;

fn docs_strategy() -> impl Strategy<Value = Vec<Vec<u32>>> {
    prop::collection::vec(prop::collection::vec(0u32..(1 << BITS), 0..50), 1..6)
}

fn set_strategy() -> impl Strategy<Value = CodeSet> {
    prop_oneof![
        (0u32..8).prop_map(CodeSet::single),
        (0u32..8, 0u32..8).prop_map(|(c, v)| CodeSet::pattern(c, v)),
        prop::collection::vec(0u32..8, 0..4).prop_map(CodeSet::set),
    ]
}

struct Db {
    index: InvertedIndex,
    segs: Vec<(DocId, Vec<Segment>)>,
}

impl Db {
    fn new(frames: &[Vec<u32>], removed: &[bool]) -> Db {
        let mut index = InvertedIndex::new(BitProjection::new((1 << BITS) - 1).unwrap());
        let mut segs = Vec::new();
        for (d, f) in frames.iter().enumerate() {
            let s = segment_codes(f);
            index.add_segments(d as DocId * 3 + 1, s.clone()).unwrap();
            segs.push((d as DocId * 3 + 1, s));
        }
        for (d, &r) in removed.iter().enumerate().take(frames.len()) {
            if r {
                assert!(index.remove_document(d as DocId * 3 + 1));
                segs.retain(|(id, _)| *id != d as DocId * 3 + 1);
            }
        }
        Db { index, segs }
    }

    fn seqs(&self) -> Vec<(DocId, Vec<u32>)> {
        self.segs
            .iter()
            .map(|(d, s)| (*d, feature_sequence(s)))
            .collect()
    }

    fn seg(&self, doc: DocId, i: u32) -> Segment {
        self.segs.iter().find(|(d, _)| *d == doc).unwrap().1[i as usize]
    }

    /// The length score of a hit, exp(−mean |ln(ℓ′/ℓ)|), written out.
    fn length_score(&self, h: &SubIndexHit, durations: &[u32]) -> f64 {
        let mean: f64 = (h.first_segment..=h.last_segment)
            .zip(durations)
            .map(|(i, &l)| (self.seg(h.doc, i).len as f64 / l as f64).ln().abs())
            .sum::<f64>()
            / durations.len() as f64;
        (-mean).exp()
    }
}

fn scan_with(
    seqs: &[(DocId, Vec<u32>)],
    f: impl Fn(&[(DocId, &[u32])]) -> Vec<scan::ScanHit>,
) -> Vec<scan::ScanHit> {
    let refs: Vec<(DocId, &[u32])> = seqs.iter().map(|(d, w)| (*d, w.as_slice())).collect();
    f(&refs)
}

/// Checks hit set equality and each hit's frame range against the segments.
fn check(db: &Db, got: &[SubIndexHit], want: Vec<scan::ScanHit>) -> Result<(), TestCaseError> {
    let mut g: Vec<scan::ScanHit> = got
        .iter()
        .map(|h| (h.doc, h.first_segment, h.last_segment))
        .collect();
    g.sort_unstable();
    prop_assert_eq!(&g, &want);
    for h in got {
        prop_assert_eq!(h.start_frame, db.seg(h.doc, h.first_segment).start);
        prop_assert_eq!(h.end_frame, db.seg(h.doc, h.last_segment).end());
        prop_assert!(h.score > 0.0 && h.score <= 1.0);
    }
    Ok(())
}

/// The blocks (segment ranges) of an adaptive hit, walking naively.
fn adaptive_blocks(w: &[u32], q: &[CodeSet], first: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut pos = first;
    for set in q {
        let mut end = pos;
        while end + 1 < w.len() && set.contains(w[end + 1]) {
            end += 1;
        }
        out.push((pos, end));
        pos = end + 1;
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn exact_hits_equal_the_scan(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        pick in (0usize..6, 0usize..50, 1usize..5),
        random in prop::collection::vec(0u32..8, 1..4),
        use_random in any::<bool>(),
    ) {
        let db = Db::new(&frames, &removed);
        let seqs = db.seqs();
        // a query taken from the data (so hits exist) or random
        let v: Vec<u32> = match seqs.get(pick.0 % seqs.len().max(1)) {
            Some((_, w)) if !use_random && w.len() > pick.1 => {
                w[pick.1..(pick.1 + pick.2).min(w.len())].to_vec()
            }
            _ => random,
        };
        let durations: Vec<u32> = (0..v.len() as u32).map(|i| i % 3 + 1).collect();
        let s = db.index.searcher();
        let want = scan_with(&seqs, |d| scan::exact(d, &v));
        for plan in PLANS {
            check(&db, &s.exact_with(&v, &durations, plan), want.clone())?;
        }
        let got = s.exact(&v, &durations);
        for h in &got {
            prop_assert!((h.score - db.length_score(h, &durations)).abs() < 1e-12);
        }
    }

    #[test]
    fn fuzzy_hits_equal_the_scan(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        q in prop::collection::vec(set_strategy(), 1..5),
    ) {
        let db = Db::new(&frames, &removed);
        let want = scan_with(&db.seqs(), |d| scan::fuzzy(d, &q));
        for plan in PLANS {
            let got = db.index.searcher().fuzzy_with(&FuzzyQuery::new(q.clone()), plan);
            check(&db, &got, want.clone())?;
        }
    }

    #[test]
    fn window_hits_equal_one_window_hit_at_a_time(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        q in prop::collection::vec(set_strategy(), 1..5),
        shuffle in any::<u64>(),
    ) {
        let db = Db::new(&frames, &removed);
        let durations: Vec<u32> = (0..q.len() as u32).map(|i| i % 4 + 1).collect();
        let fq = FuzzyQuery::new(q.clone()).with_durations(durations.clone()).unwrap();
        let part = db.index.searcher();
        let mut ids = part.fuzzy_ids(&q, QueryPlan::Auto, None);
        // ascending as every hit set comes, then in a scrambled order
        for round in 0..2 {
            let last = q.len() as u32 - 1;
            let want: Vec<SubIndexHit> = ids.iter().map(|&k| part.window_hit(&fq, k, k + last)).collect();
            let got = part.window_hits(&fq, &ids);
            prop_assert_eq!(&got, &want, "round {}", round);
            for h in &got {
                prop_assert!((h.score - db.length_score(h, &durations)).abs() < 1e-12);
            }
            let n = ids.len().max(1) as u64;
            ids.sort_by_key(|&k| ((u64::from(k) * 0x9e37_79b9) ^ shuffle) % (n * 7 + 1));
        }
    }

    /// The `allowed` filter of a part answered after others: by brute
    /// force, every window of `n_pos` segments (cut at its document's end)
    /// whose frames meet one of the ranges. Ranges sorted as hits come, and
    /// scrambled; overlapping, nested and touching; of removed and unknown
    /// documents.
    #[test]
    fn window_filter_marks_every_window_meeting_a_range(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        picks in prop::collection::vec((0u32..8, 0u32..60, 0u32..12), 0..12),
        n_pos in 1usize..5,
        sort in any::<bool>(),
    ) {
        let db = Db::new(&frames, &removed);
        let part = db.index.searcher();
        // documents are 3d + 1; frames inside each document
        let mut ranges: Vec<(DocId, u32, u32)> = picks
            .iter()
            .filter_map(|&(d, f, len)| {
                let n = frames.get(d as usize).map_or(10, |f| f.len() as u32);
                (n > 0).then(|| (d * 3 + 1, f % n, (f % n + len).min(n - 1)))
            })
            .collect();
        if sort {
            ranges.sort_unstable();
        }
        let got = part.window_filter(&ranges, n_pos);
        let got: BTreeSet<u32> = (0..got.len() as u32 * 64)
            .filter(|&k| got[k as usize / 64] >> (k % 64) & 1 == 1)
            .collect();
        let mut want = BTreeSet::new();
        for (doc, segs) in &db.segs {
            let base = part.span(*doc).unwrap().base;
            for k in 0..segs.len() {
                let last = (k + n_pos - 1).min(segs.len() - 1);
                let (start, end) = (segs[k].start, segs[last].end());
                if ranges.iter().any(|&(d, f, l)| d == *doc && f <= end && l >= start) {
                    want.insert(base + k as u32);
                }
            }
        }
        prop_assert_eq!(got, want);
    }

    #[test]
    fn mismatch_hits_equal_the_scan(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        q in prop::collection::vec(set_strategy(), 1..6),
        k in 0usize..5,
    ) {
        let db = Db::new(&frames, &removed);
        let k = k % q.len();
        let want = scan_with(&db.seqs(), |d| scan::mismatch(d, &q, k));
        for plan in PLANS {
            let got = db.index.searcher().mismatch_with(&FuzzyQuery::new(q.clone()), k, plan);
            check(&db, &got, want.clone())?;
        }
    }

    #[test]
    fn adaptive_hits_equal_the_scan(
        frames in docs_strategy(),
        removed in prop::collection::vec(any::<bool>(), 6),
        q in prop::collection::vec(set_strategy(), 1..5),
        durations in prop::collection::vec(1u32..6, 5),
    ) {
        let db = Db::new(&frames, &removed);
        let fq = FuzzyQuery::new(q.clone()).with_durations(durations[..q.len()].to_vec()).unwrap();
        let seqs = db.seqs();
        let want = scan_with(&seqs, |d| scan::adaptive(d, &q));
        for plan in PLANS {
            check(&db, &db.index.searcher().adaptive_with(&fq, plan), want.clone())?;
        }
        let got = db.index.searcher().adaptive(&fq);
        for h in &got {
            let w = &seqs.iter().find(|(d, _)| *d == h.doc).unwrap().1;
            let blocks = adaptive_blocks(w, &q, h.first_segment as usize);
            prop_assert_eq!(blocks.last().unwrap().1 as u32, h.last_segment);
            let lens = blocks.iter().map(|&(a, b)| {
                db.seg(h.doc, b as u32).end() + 1 - db.seg(h.doc, a as u32).start
            });
            let want = length_score(fq.durations(), lens);
            prop_assert!((h.score - want).abs() < 1e-12);
        }
    }

    /// Long documents over one bit and queries of 60–120 positions taken from
    /// them: shifts past a 64-id word in every plan.
    #[test]
    fn long_queries_equal_the_scan_in_every_plan(
        frames in prop::collection::vec(prop::collection::vec(0u32..2, 0..600), 1..4),
        pick in (0usize..4, 0usize..200, 60usize..120),
        k in 0usize..4,
    ) {
        let db = Db::new(&frames, &[]);
        let seqs = db.seqs();
        let (_, w) = &seqs[pick.0 % seqs.len()];
        prop_assume!(w.len() >= pick.2);
        let from = pick.1 % (w.len() - pick.2 + 1);
        let v = w[from..from + pick.2].to_vec();
        let q: Vec<CodeSet> = v.iter().map(|&c| CodeSet::pattern(1, c)).collect();
        let s = db.index.searcher();
        let fq = FuzzyQuery::new(q.clone());
        let exact = scan_with(&seqs, |d| scan::exact(d, &v));
        prop_assert!(!exact.is_empty());
        let fuzzy = scan_with(&seqs, |d| scan::fuzzy(d, &q));
        let mism = scan_with(&seqs, |d| scan::mismatch(d, &q, k));
        let adaptive = scan_with(&seqs, |d| scan::adaptive(d, &q));
        for plan in PLANS {
            check(&db, &s.exact_with(&v, &[], plan), exact.clone())?;
            check(&db, &s.fuzzy_with(&fq, plan), fuzzy.clone())?;
            check(&db, &s.mismatch_with(&fq, k, plan), mism.clone())?;
            check(&db, &s.adaptive_with(&fq, plan), adaptive.clone())?;
        }
    }

    /// With disjoint consecutive sets, the maximal-run hits are exactly the
    /// (mem) definition of §6.4: some split into blocks exists, each block
    /// ⊂ Vₙ, reported once per maximal first run.
    #[test]
    fn adaptive_hits_with_disjoint_sets_match_the_block_definition(
        frames in docs_strategy(),
        bits in prop::collection::vec(0u32..4, 1..5),
        care in 1u32..8,
    ) {
        // consecutive positions differ on the cared bits → disjoint sets
        let mut q: Vec<CodeSet> = Vec::new();
        for b in bits {
            let set = CodeSet::pattern(care, b);
            if q.last() != Some(&set) {
                q.push(set);
            }
        }
        let db = Db::new(&frames, &[]);
        let seqs = db.seqs();
        let mut want = BTreeSet::new();
        for (doc, w) in &seqs {
            // every split: DP over (position, segment) — a block of ≥ 1
            // segments in Vₙ; record (run start of the first block, end)
            for k in 0..w.len() {
                let mut reach = vec![BTreeSet::from([k])]; // block starts per n
                for set in &q {
                    let mut next = BTreeSet::new();
                    for &s in reach.last().unwrap() {
                        let mut e = s;
                        while e < w.len() && set.contains(w[e]) {
                            e += 1;
                            next.insert(e);
                        }
                    }
                    reach.push(next);
                }
                for &end in reach.last().unwrap() {
                    // report at the run start, extended to the run end
                    let mut a = k;
                    while a > 0 && q[0].contains(w[a - 1]) {
                        a -= 1;
                    }
                    let mut e = end - 1;
                    while e + 1 < w.len() && q[q.len() - 1].contains(w[e + 1]) {
                        e += 1;
                    }
                    want.insert((*doc, a as u32, e as u32));
                }
            }
        }
        let got: BTreeSet<_> = db
            .index
            .searcher()
            .adaptive(&FuzzyQuery::new(q.clone()))
            .iter()
            .map(|h| (h.doc, h.first_segment, h.last_segment))
            .collect();
        prop_assert_eq!(got, want);
    }
}

// ---------------------------------------------------------------------------
// motion-index level: several sub-indices, masks, explicit queries, AND

/// Frame intervals of a query by brute force: each part scanned on feature
/// sequences segmented here from the raw rows, then all overlapping pairs
/// intersected.
fn oracle(
    docs: &[(DocId, Vec<u64>)],
    layout: &[BitProjection],
    q: &Query,
) -> BTreeSet<(DocId, u32, u32)> {
    let mut acc: Option<BTreeSet<(DocId, u32, u32)>> = None;
    for part in &q.parts {
        let p = &layout[part.sub_index];
        let segs: Vec<(DocId, Vec<Segment>)> = docs
            .iter()
            .map(|(d, rows)| (*d, segment_rows(rows, p)))
            .collect();
        let seqs: Vec<(DocId, Vec<u32>)> = segs
            .iter()
            .map(|(d, s)| (*d, feature_sequence(s)))
            .collect();
        let refs: Vec<(DocId, &[u32])> = seqs.iter().map(|(d, w)| (*d, w.as_slice())).collect();
        let pos = part.query.positions();
        let hits = match q.mode {
            Mode::Exact => scan::exact(&refs, &part.query.as_exact(p.n_bits()).unwrap()),
            Mode::Fuzzy => scan::fuzzy(&refs, pos),
            Mode::Adaptive => scan::adaptive(&refs, pos),
            Mode::Mismatch { k } => scan::mismatch(&refs, pos, k),
        };
        let frames: BTreeSet<(DocId, u32, u32)> = hits
            .iter()
            .map(|&(d, a, b)| {
                let s = &segs.iter().find(|(id, _)| *id == d).unwrap().1;
                (d, s[a as usize].start, s[b as usize].end())
            })
            .collect();
        acc = Some(match acc {
            None => frames,
            Some(prev) => {
                let mut out = BTreeSet::new();
                for &(d, a, b) in &prev {
                    for &(e, c, f) in &frames {
                        if d == e && a.max(c) <= b.min(f) {
                            out.insert((d, a.max(c), b.min(f)));
                        }
                    }
                }
                out
            }
        });
    }
    acc.unwrap_or_default()
}

fn search_set(index: &MotionIndex, q: &Query) -> BTreeSet<(DocId, u32, u32)> {
    let hits = index.searcher().search(q).unwrap();
    let set: BTreeSet<_> = hits
        .iter()
        .map(|h| (h.doc, h.start_frame, h.end_frame))
        .collect();
    assert_eq!(set.len(), hits.len(), "duplicate hits");
    assert!(
        hits.windows(2).all(|w| w[0].score >= w[1].score),
        "ranked by score"
    );
    set
}

/// Six features in three sub-indices: F3, F4 (upper), F17, F18, F20 (lower), F29 (mix).
const SOME: [u32; 6] = [3, 4, 17, 18, 20, 29];

fn rows_strategy() -> impl Strategy<Value = Vec<Vec<u64>>> {
    prop::collection::vec(
        prop::collection::vec(0u64..64, 0..80).prop_map(|v| {
            v.into_iter()
                .map(|b| {
                    SOME.iter()
                        .enumerate()
                        .fold(0u64, |r, (i, &f)| r | ((b >> i) & 1) << (f - 1))
                })
                .collect()
        }),
        1..5,
    )
}

fn build(docs: &[Vec<u64>]) -> (MotionIndex, Vec<(DocId, Vec<u64>)>) {
    let mut index = MotionIndex::standard();
    let mut out = Vec::new();
    for (i, rows) in docs.iter().enumerate() {
        let doc = index
            .add_rows_30hz(&format!("doc{i}"), 120.0, rows.len() as u32 * 4, 4, rows)
            .unwrap();
        out.push((doc, rows.clone()));
    }
    (index, out)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn example_queries_with_masks_equal_the_scan(
        docs in rows_strategy(),
        pick in (0usize..5, 0usize..80, 1usize..30),
        mask_bits in 1u64..64,
        mode in 0usize..4,
    ) {
        let (index, rows) = build(&docs);
        let layout = index.layout();
        let (_, src) = &rows[pick.0 % rows.len()];
        if src.is_empty() {
            return Ok(());
        }
        let a = pick.1 % src.len();
        let example = &src[a..(a + pick.2).min(src.len())];
        let ids: Vec<u32> = SOME.iter().enumerate().filter(|(i, _)| mask_bits >> i & 1 == 1).map(|(_, &f)| f).collect();
        let mask = FeatureMask::from_ids(&ids).unwrap();
        let mode = [Mode::Fuzzy, Mode::Adaptive, Mode::Mismatch { k: 1 }, Mode::Exact][mode];
        let q = match Query::from_example(&layout, example, mask, mode) {
            Ok(q) => q,
            Err(_) => {
                // exact needs whole sub-indices; mismatch needs ≥ 2 positions
                let q = Query::from_example(&layout, example, mask, Mode::Adaptive).unwrap();
                let expected_error = matches!(mode, Mode::Exact | Mode::Mismatch { .. });
                prop_assert!(expected_error);
                q
            }
        };
        prop_assert_eq!(search_set(&index, &q), oracle(&rows, &layout, &q));
        // the best `limit` hits are the first `limit` of the whole ranking
        let s = index.searcher();
        let all = s.search(&q).unwrap();
        // the ranking is the unranked evaluation's hits in rank order: score
        // descending, then document, start, end (one-part queries are
        // ranked on their segment hits, not through `matches`)
        let mut want = s.matches(&q, QueryPlan::Auto).unwrap();
        want.sort_by(|a, b| {
            b.score
                .total_cmp(&a.score)
                .then((a.doc, a.start_frame, a.end_frame).cmp(&(b.doc, b.start_frame, b.end_frame)))
        });
        let strip = |h: &relmo::index::IndexHit| (h.doc, h.start_frame, h.end_frame, h.score, h.segments);
        prop_assert_eq!(
            all.iter().map(strip).collect::<Vec<_>>(),
            want.iter().map(strip).collect::<Vec<_>>()
        );
        for limit in [0, 1, 3, all.len(), all.len() + 1] {
            let (top, total) = s.search_top(&q, limit).unwrap();
            prop_assert_eq!(total, all.len());
            prop_assert_eq!(&top[..], &all[..limit.min(all.len())]);
        }
    }

    #[test]
    fn whole_sub_index_exact_queries_find_their_example(
        docs in rows_strategy(),
        pick in (0usize..5, 0usize..80, 1usize..30),
        sub in 0usize..3,
    ) {
        let (index, rows) = build(&docs);
        let layout = index.layout();
        let (doc, src) = &rows[pick.0 % rows.len()];
        if src.is_empty() {
            return Ok(());
        }
        let a = pick.1 % src.len();
        let b = (a + pick.2).min(src.len());
        let mask = FeatureMask::sub_index(SubIndex::ALL[sub]);
        let q = Query::from_example(&layout, &src[a..b], mask, Mode::Exact).unwrap();
        let got = search_set(&index, &q);
        prop_assert_eq!(&got, &oracle(&rows, &layout, &q));
        // the example itself lies inside one of the hits
        prop_assert!(got.iter().any(|&(d, s, e)| d == *doc && s <= a as u32 && e >= b as u32 - 1));
    }

    #[test]
    fn explicit_queries_equal_the_scan(
        docs in rows_strategy(),
        steps in prop::collection::vec((0u64..64, 0u64..64), 1..4),
        mode in 0usize..3,
    ) {
        let (index, rows) = build(&docs);
        let layout = index.layout();
        let spread = |b: u64| SOME.iter().enumerate().fold(0u64, |r, (i, &f)| r | ((b >> i) & 1) << (f - 1));
        let steps: Vec<PartialVector> = steps.iter().map(|&(c, v)| PartialVector::new(spread(c), spread(v))).collect();
        let mode = [Mode::Fuzzy, Mode::Adaptive, Mode::Mismatch { k: 1 }][mode];
        let Ok(q) = Query::explicit(&layout, &steps, mode) else { return Ok(()) };
        prop_assert_eq!(search_set(&index, &q), oracle(&rows, &layout, &q));
    }

    #[test]
    fn removing_documents_equals_never_adding_them(
        docs in rows_strategy(),
        drop in prop::collection::vec(any::<bool>(), 5),
        compact in any::<bool>(),
        mask_bits in 1u64..64,
    ) {
        let (mut index, rows) = build(&docs);
        let mut kept = Vec::new();
        for (i, (doc, r)) in rows.iter().enumerate() {
            if drop[i] {
                prop_assert!(index.remove(*doc));
            } else {
                kept.push((*doc, r.clone()));
            }
        }
        if compact {
            index.compact();
        }
        let layout = index.layout();
        let Some((_, src)) = rows.first() else { return Ok(()) };
        if src.is_empty() {
            return Ok(());
        }
        let ids: Vec<u32> = SOME.iter().enumerate().filter(|(i, _)| mask_bits >> i & 1 == 1).map(|(_, &f)| f).collect();
        let q = Query::from_example(&layout, &src[..src.len().min(20)], FeatureMask::from_ids(&ids).unwrap(), Mode::Adaptive).unwrap();
        prop_assert_eq!(search_set(&index, &q), oracle(&kept, &layout, &q));
    }
}

#[test]
fn native_frame_ranges_follow_the_decimation_step() {
    let f17 = 1u64 << 16;
    let rows: Vec<u64> = [0, 0, 1, 1, 1, 0, 0].iter().map(|&b| b * f17).collect();
    // 10 native frames at 120 Hz → rows 0, 4, 8
    let native: Vec<u64> = (0..26).map(|t| rows[t / 4]).collect();
    let m = FeatureMatrix::from_rows(120.0, native, (1 << 39) - 1, MirrorPermutation::standard());
    let mut index = MotionIndex::standard();
    let doc = index.add_motion("m", &m).unwrap();
    assert_eq!(index.documents()[&doc].step, 4);
    assert_eq!(index.documents()[&doc].n_frames_30, 7);
    let s = index.searcher();
    let q = Query::from_example(s.layout(), &[f17], FeatureMask(f17), Mode::Adaptive).unwrap();
    let hits = s.search(&q).unwrap();
    assert_eq!(hits.len(), 1);
    assert_eq!((hits[0].start_frame, hits[0].end_frame), (2, 4));
    assert_eq!(
        (hits[0].native_start_frame, hits[0].native_end_frame),
        (8, 19)
    );
    // the last segment is clipped at the native end
    let q = Query::from_example(s.layout(), &[0], FeatureMask(f17), Mode::Adaptive).unwrap();
    let last = s
        .search(&q)
        .unwrap()
        .into_iter()
        .max_by_key(|h| h.start_frame)
        .unwrap();
    assert_eq!((last.native_start_frame, last.native_end_frame), (20, 25));
}

// ---------------------------------------------------------------------------
// the shared corpus

/// One part's hits under a plan, as (document, first, last segment).
fn part_hits(
    s: &relmo::index::SubIndexSearcher,
    q: &FuzzyQuery,
    mode: Mode,
    plan: QueryPlan,
) -> Vec<scan::ScanHit> {
    let hits = match mode {
        Mode::Exact => s.exact_with(&q.as_exact(s.n_bits()).unwrap(), q.durations(), plan),
        Mode::Fuzzy => s.fuzzy_with(q, plan),
        Mode::Adaptive => s.adaptive_with(q, plan),
        Mode::Mismatch { k } => s.mismatch_with(q, k, plan),
    };
    hits.iter()
        .map(|h| (h.doc, h.first_segment, h.last_segment))
        .collect()
}

#[test]
fn real_data_queries_equal_the_scan() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = FeatureSet::standard();
    let mut index = MotionIndex::standard();
    let mut docs: Vec<(DocId, Vec<u64>)> = Vec::new();
    for row in common::motions(&data) {
        let st = relmo::mocap::io::load_standard(&row.path, row.skeleton.as_deref(), None)
            .unwrap_or_else(|e| panic!("{}: {e}", row.rel));
        let m = set.compute(&st);
        let doc = index.add_motion(&row.rel, &m).unwrap();
        docs.push((doc, m.decimate_to(30.0).rows().to_vec()));
    }
    let layout = index.layout();
    let searcher = index.searcher();
    let mut masks: Vec<(String, FeatureMask)> = BodyPart::ALL
        .iter()
        .map(|&p| (p.name().to_string(), FeatureMask::body_part(p)))
        .collect();
    for s in SubIndex::ALL {
        masks.push((s.name().into(), FeatureMask::sub_index(s)));
    }
    masks.push((
        "kick F17,18,20,21".into(),
        FeatureMask::from_ids(&[17, 18, 20, 21]).unwrap(),
    ));
    masks.push((
        "jump F3,4,25,26".into(),
        FeatureMask::from_ids(&[3, 4, 25, 26]).unwrap(),
    ));
    masks.push(("all".into(), FeatureMask::ALL));
    let (mut n_queries, mut n_hits) = (0, 0);
    // every 7th motion, a 2 s clip from its middle, as the example
    for (doc, rows) in docs.iter().step_by(7) {
        let mid = rows.len() / 2;
        let clip = &rows[mid.saturating_sub(30)..(mid + 30).min(rows.len())];
        for (name, mask) in &masks {
            for mode in [
                Mode::Exact,
                Mode::Fuzzy,
                Mode::Adaptive,
                Mode::Mismatch { k: 1 },
                Mode::Mismatch { k: 3 },
            ] {
                let Ok(q) = Query::from_example(&layout, clip, *mask, mode) else {
                    continue;
                };
                let hits = searcher.search(&q).unwrap();
                let got: BTreeSet<_> = hits
                    .iter()
                    .map(|h| (h.doc, h.start_frame, h.end_frame))
                    .collect();
                let want = oracle(&docs, &layout, &q);
                assert_eq!(got, want, "doc {doc}, mask {name}, mode {mode:?}");
                // the parts as a semi-join under every plan, and the best 50
                // as the head of the ranking (the checks `relmo bench index`
                // made on every query, issue 20)
                for plan in PLANS {
                    let m: BTreeSet<_> = searcher
                        .matches(&q, plan)
                        .unwrap()
                        .iter()
                        .map(|h| (h.doc, h.start_frame, h.end_frame))
                        .collect();
                    assert_eq!(m, want, "doc {doc}, mask {name}, mode {mode:?}, {plan:?}");
                }
                let (top, total) = searcher.search_top(&q, 50).unwrap();
                assert_eq!(total, hits.len(), "doc {doc}, mask {name}, mode {mode:?}");
                assert_eq!(
                    top[..],
                    hits[..hits.len().min(50)],
                    "doc {doc}, mask {name}, mode {mode:?}: top 50"
                );
                // every evaluation plan finds the same segments on every part
                for part in &q.parts {
                    let s = searcher.part(part.sub_index).unwrap();
                    let lists = part_hits(s, &part.query, mode, QueryPlan::Lists);
                    for plan in PLANS {
                        let h = part_hits(s, &part.query, mode, plan);
                        assert_eq!(h, lists, "doc {doc}, mask {name}, mode {mode:?}, {plan:?}");
                    }
                }
                if mode == Mode::Adaptive && mask.0 != FeatureMask::ALL.0 {
                    // the example's own position is found
                    let a = (mid.saturating_sub(30)) as u32;
                    assert!(
                        got.iter().any(|&(d, s, e)| d == *doc
                            && s <= a
                            && e + 1 >= a + clip.len() as u32),
                        "doc {doc}, mask {name}: the example itself is not a hit"
                    );
                }
                n_queries += 1;
                n_hits += hits.len();
            }
        }
    }
    assert!(n_queries > 100);
    eprintln!(
        "real data: {} documents, {n_queries} queries, {n_hits} hits, all equal to the scan",
        docs.len()
    );
}

#[test]
fn fuzzy_query_durations_must_fit() {
    let q = FuzzyQuery::exact(&[1, 2]);
    assert!(q.clone().with_durations(vec![1]).is_none());
    assert!(q.clone().with_durations(vec![1, 0]).is_none());
    assert!(q.with_durations(vec![1, 2]).is_some());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]

    /// DTW re-ranking keeps the hit set and scores each hit by DTW between
    /// the example and the hit's own rows (taken here from the raw rows, so
    /// the index's reconstruction of frames from segments is checked too).
    #[test]
    fn dtw_rerank_scores_hits_by_their_raw_rows(
        docs in rows_strategy(),
        pick in (0usize..5, 0usize..80, 1usize..20),
        mask_bits in 1u64..64,
    ) {
        let (index, rows) = build(&docs);
        let layout = index.layout();
        let (_, src) = &rows[pick.0 % rows.len()];
        if src.is_empty() {
            return Ok(());
        }
        let a = pick.1 % src.len();
        let example = src[a..(a + pick.2).min(src.len())].to_vec();
        let ids: Vec<u32> = SOME.iter().enumerate().filter(|(i, _)| mask_bits >> i & 1 == 1).map(|(_, &f)| f).collect();
        let mask = FeatureMask::from_ids(&ids).unwrap();
        let q = Query::from_example(&layout, &example, mask, Mode::Adaptive).unwrap();
        let plain = search_set(&index, &q);
        let q = q.with_dtw_rerank(example.clone(), mask);
        let hits = index.searcher().search(&q).unwrap();
        let set: BTreeSet<_> = hits.iter().map(|h| (h.doc, h.start_frame, h.end_frame)).collect();
        prop_assert_eq!(set, plain);
        prop_assert!(hits.windows(2).all(|w| w[0].score >= w[1].score));
        for h in &hits {
            let raw = &rows.iter().find(|(d, _)| *d == h.doc).unwrap().1;
            let seg = &raw[h.start_frame as usize..=h.end_frame as usize];
            prop_assert_eq!(h.score, relmo::index::rank::dtw_score(&example, seg, mask.0));
        }
    }
}

// ---------------------------------------------------------------------------
// AND on frame intervals

fn hit_strategy() -> impl Strategy<Value = Vec<(DocId, u32, u32, u8)>> {
    prop::collection::vec((0u32..3, 0u32..200, 0u32..40, 1u8..5), 0..60)
}

/// Hits whose segment range in sub-index `slot` records their position in
/// `v` (so the test can tell which pair an AND hit came from).
fn to_hits(v: &[(DocId, u32, u32, u8)], slot: usize) -> Vec<relmo::index::IndexHit> {
    v.iter()
        .enumerate()
        .map(|(i, &(doc, s, len, score))| {
            let mut segments: [Option<relmo::index::SegmentRange>; relmo::index::MAX_SUB_INDICES] =
                Default::default();
            segments[slot] = Some(relmo::index::SegmentRange {
                first: i as u32,
                last: i as u32,
            });
            relmo::index::IndexHit {
                doc,
                start_frame: s,
                end_frame: s + len,
                native_start_frame: 0,
                native_end_frame: 0,
                segments,
                score: score as f64 / 4.0,
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Every overlapping pair once, by brute force over all pairs: the
    /// intersection, the product of the scores, the best score per interval
    /// and among equal scores the first pair, with the segments of both.
    #[test]
    fn and_combination_equals_all_overlapping_pairs(a in hit_strategy(), b in hit_strategy()) {
        let (ha, hb) = (to_hits(&a, 0), to_hits(&b, 1));
        type Best = (f64, u32, u32);
        let mut want: std::collections::BTreeMap<(DocId, u32, u32), Best> = Default::default();
        for (i, x) in ha.iter().enumerate() {
            for (j, y) in hb.iter().enumerate() {
                if x.doc == y.doc && x.start_frame <= y.end_frame && y.start_frame <= x.end_frame {
                    let k = (x.doc, x.start_frame.max(y.start_frame), x.end_frame.min(y.end_frame));
                    let cand = (x.score * y.score, i as u32, j as u32);
                    let e = want.entry(k).or_insert(cand);
                    if cand.0 > e.0 {
                        *e = cand;
                    }
                }
            }
        }
        let got: Vec<((DocId, u32, u32), Best)> = relmo::index::combine_and(&ha, &hb)
            .iter()
            .map(|h| {
                let (sa, sb) = (h.segments[0].unwrap(), h.segments[1].unwrap());
                ((h.doc, h.start_frame, h.end_frame), (h.score, sa.first, sb.first))
            })
            .collect();
        let want: Vec<((DocId, u32, u32), Best)> = want.into_iter().collect();
        prop_assert_eq!(got, want);
    }
}

/// One change of an index: documents added (their 30 Hz rows: runs of
/// random 39-bit rows) and documents removed (indices into those present).
fn change_strategy() -> impl Strategy<Value = (Vec<Vec<u64>>, Vec<usize>)> {
    let doc = prop::collection::vec((any::<u64>(), 1usize..6), 0..40).prop_map(|runs| {
        runs.into_iter()
            .flat_map(|(r, n)| std::iter::repeat_n(r & ((1u64 << 39) - 1), n))
            .collect::<Vec<u64>>()
    });
    (
        prop::collection::vec(
            prop_oneof![doc, rows_strategy().prop_map(|d| d[0].clone())],
            0..4,
        ),
        prop::collection::vec(0usize..64, 0..3),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, .. ProptestConfig::default() })]

    /// A snapshot updated by the delta of each change (documents added,
    /// removed, both) is the snapshot built anew from the changed index,
    /// array for array; after a compaction the update refuses or is equal.
    #[test]
    fn updated_snapshots_equal_snapshots_built_anew(
        changes in prop::collection::vec(change_strategy(), 1..6),
        compact_at in prop::option::of(0usize..6),
    ) {
        let mut index = MotionIndex::standard();
        let mut snapshot = index.searcher();
        let mut present: Vec<DocId> = Vec::new();
        for (step, (adds, removes)) in changes.iter().enumerate() {
            for rows in adds {
                let doc = index
                    .add_rows_30hz("d", 120.0, rows.len() as u32 * 4, 4, rows)
                    .unwrap();
                present.push(doc);
            }
            for &r in removes {
                if !present.is_empty() {
                    let doc = present.remove(r % present.len());
                    prop_assert!(index.remove(doc));
                }
            }
            let compacted = compact_at == Some(step);
            if compacted {
                index.compact();
            }
            let fresh = index.searcher();
            let delta = index.delta_since(&snapshot).unwrap();
            match snapshot.updated(&delta) {
                Some(updated) => prop_assert_eq!(&updated, &fresh),
                None => prop_assert!(compacted, "an update without compaction was refused"),
            }
            snapshot = fresh;
        }
    }
}
