//! Issue 5, item 8 (data-free part): quantisation, c^Q on gray columns,
//! template JSON validation, self-retrieval with zero cost, and the
//! property test that the bit-packed subsequence DTW equals the
//! straightforward float implementation of algorithms.md §7.4.

use proptest::prelude::*;
use relmo::features::{FeatureMatrix, MirrorPermutation};
use relmo::templates::matching::reference_curve;
use relmo::templates::{
    extract_hits, learn_template, quantize_value, HitParams, LearnOptions, Matcher, MotionTemplate,
    Quantized, QuantizedTemplate,
};

fn matrix(rows: Vec<u64>, n_features: u8) -> FeatureMatrix {
    let mask = (1u64 << n_features) - 1;
    FeatureMatrix::from_rows(30.0, rows, mask, MirrorPermutation::identity())
}

#[test]
fn quantisation_thresholds() {
    assert_eq!(quantize_value(0.05, 0.1), Quantized::Zero);
    assert_eq!(quantize_value(0.1, 0.1), Quantized::Zero);
    assert_eq!(quantize_value(0.5, 0.1), Quantized::Gray);
    assert_eq!(quantize_value(0.11, 0.1), Quantized::Gray);
    assert_eq!(quantize_value(0.95, 0.1), Quantized::One);
    assert_eq!(quantize_value(0.9, 0.1), Quantized::One);
    let t = MotionTemplate::new(
        "q",
        vec![3, 7, 9],
        30.0,
        vec![vec![0.05, 0.5, 0.95]],
        vec![1.0],
    )
    .unwrap();
    let q = t.quantize(0.1);
    assert_eq!(q.ones(), &[1 << 8]);
    assert_eq!(q.care(), &[(1 << 2) | (1 << 8)]);
    assert_eq!(
        q.to_template().column(0).unwrap(),
        &[0.0, 0.5, 1.0],
        "values 0, 0.5, 1"
    );
}

#[test]
fn all_gray_column_costs_nothing() {
    let q = QuantizedTemplate::from_masks(
        "gray",
        (1..=39).collect(),
        vec![0, 1],
        vec![0, 1],
        vec![1.0, 1.0],
    )
    .unwrap();
    let m = Matcher::new(&q);
    for row in [0u64, u64::MAX, 0x5555_5555_5555, 1 << 38] {
        assert_eq!(m.cost(0, row), 0.0);
    }
    // The second column is consistent (F1 = 1): a frame without F1 costs
    // 1 mismatch of 1 consistent bit, / n = 2, × (1 + 1) / 2.
    assert_eq!(m.cost(1, 0), 0.5);
    assert_eq!(m.cost(1, 1), 0.0);
}

#[test]
fn bad_template_json_is_an_error_not_a_panic() {
    let cases = [
        "",
        "{}",
        "[1,2]",
        r#"{"name":"x","features":[1],"fps":30,"matrix":[],"weights":[]}"#,
        r#"{"name":"x","features":[1],"fps":30,"matrix":[[0.5,0.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[1],"fps":30,"matrix":[[1.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[1],"fps":30,"matrix":[[0.5]],"weights":[0]}"#,
        r#"{"name":"x","features":[1],"fps":30,"matrix":[[0.5]],"weights":[1,1]}"#,
        r#"{"name":"x","features":[0],"fps":30,"matrix":[[0.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[65],"fps":30,"matrix":[[0.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[2,2],"fps":30,"matrix":[[0.5,0.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[1],"fps":-1,"matrix":[[0.5]],"weights":[1]}"#,
        r#"{"name":"x","features":[1],"fps":30,"matrix":[[0.5]],"weights":[1],"extra":1}"#,
        r#"{"name":"x","features":[300],"fps":30,"matrix":[[0.5]],"weights":[1]}"#,
    ];
    for c in cases {
        let e = MotionTemplate::from_json_str(c);
        assert!(e.is_err(), "{c} was accepted");
        let msg = e.unwrap_err().to_string();
        assert!(msg.starts_with("template"), "{msg}");
    }
    let ok =
        r#"{"name":"x","features":[1,5],"fps":30,"matrix":[[0.5,1],[0,0.25]],"weights":[1,0.8]}"#;
    let t = MotionTemplate::from_json_str(ok).unwrap();
    assert_eq!((t.len(), t.n_features()), (2, 2));
    assert_eq!(
        MotionTemplate::from_json_str(&t.to_json_string()).unwrap(),
        t
    );
}

#[test]
fn editing_operations() {
    let t = MotionTemplate::new(
        "a",
        vec![1, 2, 3],
        30.0,
        vec![vec![0.0, 0.5, 1.0], vec![0.2, 0.4, 0.6]],
        vec![1.0, 2.0],
    )
    .unwrap();
    let r = t.restrict(&[3, 1]).unwrap();
    assert_eq!(r.column(1).unwrap(), &[0.6, 0.2]);
    assert!(t.restrict(&[4]).is_err());
    let c = t.crop(1..2).unwrap();
    assert_eq!((c.len(), c.weights()), (1, &[2.0][..]));
    assert!(t.crop(1..1).is_err() && t.crop(0..3).is_err());
    let cat = t.concat(&c).unwrap();
    assert_eq!(cat.len(), 3);
    assert!(t.concat(&r).is_err());
    let mut e = t.clone();
    e.set(2, 0, 0.9).unwrap();
    assert_eq!(e.get(2, 0), Some(0.9));
    assert!(e.set(2, 5, 0.5).is_err() && e.set(9, 0, 0.5).is_err() && e.set(2, 0, 2.0).is_err());
    let other = MotionTemplate::new(
        "b",
        vec![3, 4],
        30.0,
        vec![vec![0.0, 1.0], vec![1.0, 0.0]],
        vec![1.0, 1.0],
    )
    .unwrap();
    let comb = t.combine(&other).unwrap();
    assert_eq!(comb.features(), &[1, 2, 3, 4]);
    assert_eq!(comb.column(0).unwrap(), &[0.0, 0.5, 0.5, 1.0]);
    assert_eq!(comb.weights(), &[1.0, 1.5]);
    assert!(t.combine(&c).is_err());
}

/// A deterministic clip with some structure (runs of constant rows).
fn clip(seed: u64, len: usize) -> Vec<u64> {
    let mut x = seed;
    let mut rows = Vec::with_capacity(len);
    let mut cur = 0u64;
    for t in 0..len {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        if t % 3 == 0 {
            cur ^= 1 << ((x >> 33) % 39);
        }
        rows.push(cur);
    }
    rows
}

#[test]
fn a_template_of_one_clip_finds_it_with_zero_cost() {
    let rows = clip(7, 80);
    let fm = matrix(rows.clone(), 39);
    for inputs in [vec![fm.clone()], vec![fm.clone(), fm.clone()]] {
        let (t, _) = learn_template("self", &inputs, &LearnOptions::default()).unwrap();
        assert_eq!(t.len(), 80);
        let m = Matcher::new(&t.quantize(0.1));
        // Embed the clip in other material.
        let mut doc = clip(99, 50);
        doc.extend_from_slice(&rows);
        doc.extend(clip(123, 40));
        let c = m.curve(&doc);
        assert_eq!(c.values[50 + 79], 0.0);
        assert_eq!(c.starts[50 + 79], 50);
        let hits = extract_hits(&c, &HitParams::default());
        assert_eq!(hits[0].cost, 0.0);
        assert_eq!(hits[0].start_frame, 50);
    }
}

fn template_strategy() -> impl Strategy<Value = (QuantizedTemplate, Vec<u64>)> {
    (1usize..=14, 1usize..=10, 0usize..=40).prop_flat_map(|(k, f, m)| {
        let features: Vec<u8> = (1..=f as u8).map(|i| i * 3).collect();
        let fmask: u64 = features.iter().fold(0, |a, &id| a | 1 << (id - 1));
        (
            Just(features),
            prop::collection::vec((any::<u64>(), any::<u64>(), 0.2f64..3.4), k),
            prop::collection::vec(any::<u64>(), m),
        )
            .prop_map(move |(features, cols, rows)| {
                let (mut ones, mut care, mut w) = (vec![], vec![], vec![]);
                for (o, c, wt) in cols {
                    // Sparse rows so that ties and zero costs happen.
                    let c = c & (c >> 7) & fmask;
                    ones.push(o & c);
                    care.push(c);
                    w.push(wt);
                }
                let q = QuantizedTemplate::from_masks("p", features, ones, care, w).unwrap();
                let rows = rows.into_iter().map(|r| r & (r >> 3) & fmask).collect();
                (q, rows)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn bit_packed_dp_equals_the_float_reference((q, rows) in template_strategy()) {
        let fast = Matcher::new(&q).curve(&rows);
        let slow = reference_curve(&q, &rows);
        prop_assert_eq!(fast.values.len(), slow.values.len());
        for j in 0..rows.len() {
            let (a, b) = (fast.values[j], slow.values[j]);
            prop_assert!(a == b || (a.is_infinite() && b.is_infinite()), "frame {}: {} vs {}", j, a, b);
            if a.is_finite() {
                prop_assert_eq!(fast.starts[j], slow.starts[j], "start of frame {}", j);
            }
        }
        // Hits agree as well.
        let p = HitParams::with_tau(0.3);
        prop_assert_eq!(extract_hits(&fast, &p), extract_hits(&slow, &p));
    }
}
