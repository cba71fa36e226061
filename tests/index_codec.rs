//! The index byte format (issue 4, item 2): round trips, versions, and
//! damaged bytes, which must give errors and never panics.

use proptest::prelude::*;
use relmo::index::{
    FeatureMask, IndexError, Mode, MotionIndex, Query, FORMAT_VERSION, OLDEST_SUPPORTED_VERSION,
};

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Rewrites the checksum so that damage inside the body reaches the decoder.
fn reseal(bytes: &mut [u8]) {
    let n = bytes.len();
    let sum = fnv1a(&bytes[20..n - 8]);
    bytes[n - 8..].copy_from_slice(&sum.to_le_bytes());
}

fn index_of(docs: &[Vec<u64>], drop: &[bool]) -> MotionIndex {
    let mut ix = MotionIndex::standard();
    for (i, rows) in docs.iter().enumerate() {
        let d = ix
            .add_rows_30hz(&format!("m{i}.bvh"), 30.0, rows.len() as u32, 1, rows)
            .unwrap();
        if drop.get(i) == Some(&true) {
            ix.remove(d);
        }
    }
    ix
}

fn rows() -> impl Strategy<Value = Vec<Vec<u64>>> {
    prop::collection::vec(
        prop::collection::vec(0u64..(1 << 39), 0..40).prop_map(|v| {
            // few distinct values so that segments are longer than one frame
            v.into_iter().map(|x| x & 0x40_2010_0c03).collect()
        }),
        0..5,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn round_trip_preserves_the_index_and_its_answers(
        docs in rows(),
        drop in prop::collection::vec(any::<bool>(), 5),
    ) {
        let ix = index_of(&docs, &drop);
        let bytes = ix.to_bytes();
        let back = MotionIndex::from_bytes(&bytes).unwrap();
        prop_assert_eq!(&back, &ix);
        prop_assert_eq!(back.to_bytes(), bytes);
        if let Some(ex) = docs.iter().find(|d| !d.is_empty()) {
            let s1 = ix.searcher();
            let s2 = back.searcher();
            let q = Query::from_example(s1.layout(), &ex[..ex.len().min(8)], FeatureMask::ALL, Mode::Adaptive).unwrap();
            prop_assert_eq!(s1.search(&q).unwrap(), s2.search(&q).unwrap());
        }
    }

    /// Issue 16: the index persisted one record per document. Re-adding the
    /// records of the documents left (in id order, as the engine does at
    /// open) gives the same documents and the same answers as the index
    /// that wrote them, compacted; any damage is an error, never a panic.
    #[test]
    fn document_records_rebuild_the_index_and_its_answers(
        docs in rows(),
        drop in prop::collection::vec(any::<bool>(), 5),
        edit in (any::<prop::sample::Index>(), any::<u8>()),
    ) {
        let ix = index_of(&docs, &drop);
        let mut back = MotionIndex::standard();
        for (&d, info) in ix.documents() {
            let bytes = ix.document_bytes(d).unwrap();
            prop_assert_eq!(MotionIndex::document_id(&bytes).unwrap(), d);
            prop_assert_eq!(back.insert_document(&info.name, &bytes).unwrap(), d);
            // the same record twice is refused
            prop_assert!(back.insert_document(&info.name, &bytes).is_err());
            let (i, b) = edit;
            let mut bad = bytes.clone();
            let at = i.index(bad.len());
            if bad[at] != b {
                bad[at] = b;
                let mut other = MotionIndex::standard();
                prop_assert!(other.insert_document("x", &bad).is_err());
            }
        }
        let mut compacted = ix.clone();
        compacted.compact();
        prop_assert_eq!(back.documents(), ix.documents());
        prop_assert_eq!(back.parts(), compacted.parts());
        if let Some(ex) = docs.iter().find(|d| !d.is_empty()) {
            let q = Query::from_example(ix.searcher().layout(), &ex[..ex.len().min(8)], FeatureMask::ALL, Mode::Adaptive).unwrap();
            prop_assert_eq!(ix.searcher().search(&q).unwrap(), back.searcher().search(&q).unwrap());
        }
    }

    #[test]
    fn damaged_bodies_are_errors_not_panics(
        docs in rows(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
        cut in any::<prop::sample::Index>(),
    ) {
        let ix = index_of(&docs, &[]);
        let good = ix.to_bytes();
        // any change without resealing fails the checksum (or the header)
        let mut bad = good.clone();
        let (i, b) = edits[0];
        let at = i.index(bad.len());
        if bad[at] != b {
            bad[at] = b;
            prop_assert!(MotionIndex::from_bytes(&bad).is_err());
        }
        // truncation
        let n = cut.index(good.len());
        prop_assert!(MotionIndex::from_bytes(&good[..n]).is_err());
        // resealed body damage reaches the decoder: an error, or an index
        // that is self-consistent enough to search
        let mut bad = good.clone();
        if bad.len() > 28 {
            for (i, b) in &edits {
                let at = 20 + i.index(bad.len() - 28);
                bad[at] = *b;
            }
            reseal(&mut bad);
            if let Ok(ix) = MotionIndex::from_bytes(&bad) {
                let s = ix.searcher();
                let q = Query::from_example(s.layout(), &[0, 1, 3], FeatureMask::ALL, Mode::Fuzzy).unwrap();
                let _ = s.search(&q).unwrap();
            }
        }
    }
}

#[test]
fn header_errors_name_the_problem() {
    let ix = index_of(&[vec![1, 1, 2, 3]], &[]);
    let good = ix.to_bytes();
    assert_eq!(&good[..8], b"RELMOIX\0");
    let mut v = good.clone();
    v[8..12].copy_from_slice(&99u32.to_le_bytes());
    assert_eq!(
        MotionIndex::from_bytes(&v),
        Err(IndexError::IncompatibleVersion {
            found: 99,
            oldest: OLDEST_SUPPORTED_VERSION,
            newest: FORMAT_VERSION
        })
    );
    let mut v = good.clone();
    v[0] = b'X';
    assert!(
        matches!(MotionIndex::from_bytes(&v), Err(IndexError::Corrupt(m)) if m.contains("magic"))
    );
    let mut v = good.clone();
    let n = v.len();
    v[n - 1] ^= 1;
    assert!(
        matches!(MotionIndex::from_bytes(&v), Err(IndexError::Corrupt(m)) if m.contains("checksum"))
    );
    assert!(MotionIndex::from_bytes(&[]).is_err());
    let mut v = good.clone();
    v.push(0);
    assert!(
        matches!(MotionIndex::from_bytes(&v), Err(IndexError::Corrupt(m)) if m.contains("length"))
    );
}

#[test]
fn inconsistent_lists_are_detected_behind_a_valid_checksum() {
    // two documents with the same lower codes; swapping two code bytes in
    // the segment table leaves the checksum to us and the lists disagreeing
    let f15 = 1u64 << 14;
    let ix = index_of(&[vec![0, 0, f15, f15, 0]], &[]);
    let mut bytes = ix.to_bytes();
    // find the lower sub-index's segment table: codes 0, 1, 0 with lengths 2, 2, 1
    let pat = [0u8, 2, 1, 2, 0, 1];
    let at = bytes
        .windows(pat.len())
        .position(|w| w == pat)
        .expect("segment table bytes");
    bytes[at + 2] = 0; // code 1 → 0: now adjacent equal codes
    reseal(&mut bytes);
    let err = MotionIndex::from_bytes(&bytes).unwrap_err();
    assert!(matches!(err, IndexError::Corrupt(_)), "{err}");
}
