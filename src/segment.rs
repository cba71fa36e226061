//! F-segmentation (seed chapter §5.1; algorithms.md §5.3): a motion's
//! 30 Hz feature matrix cut into maximal runs of equal feature vectors.
//!
//! # Brief overview
//!
//! For a feature function F of f bits (a sub-index: upper 14, lower 12, mix
//! 13 bits), every frame t gets the code c(t) = Σᵢ Fᵢ(t)·2^{i−1}, where Fᵢ is
//! the i-th feature *of the set* ([`BitProjection::pack`] turns a 39-bit row
//! of a [`FeatureMatrix`](crate::features::FeatureMatrix) into it). The
//! F-segments are the maximal runs of constant code ([`segment_codes`],
//! [`segment_rows`]); each [`Segment`] stores its code, start frame and
//! length. The list of run codes is the feature sequence F\[D\] of the
//! chapter's Eq. (1.4): adjacent codes always differ.
//!
//! Each motion is its own document, so segments never cross motions: call
//! the functions once per motion.
//!
//! ```
//! use relmo::segment::{segment_codes, Segment};
//! let segs = segment_codes(&[3, 3, 1, 1, 1, 3]);
//! assert_eq!(segs, vec![
//!     Segment { code: 3, start: 0, len: 2 },
//!     Segment { code: 1, start: 2, len: 3 },
//!     Segment { code: 3, start: 5, len: 1 },
//! ]);
//! ```
//!
//! Principal types: [`Segment`], [`BitProjection`].

use crate::features::SubIndex;

/// One F-segment: a maximal run of frames with the same code.
/// Frames are 0-based indices into the (30 Hz) matrix that was segmented.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Segment {
    /// The feature vector of every frame of the run, packed to the set's bits.
    pub code: u32,
    /// First frame of the run.
    pub start: u32,
    /// Number of frames (≥ 1).
    pub len: u32,
}

impl Segment {
    /// Last frame of the run (inclusive).
    #[inline]
    pub fn end(&self) -> u32 {
        self.start + self.len - 1
    }
}

/// The projection of a 64-bit feature row onto the bits of a feature set
/// (e.g. a sub-index), packed so that the set's i-th feature (in increasing
/// Table 1 order) becomes bit i − 1 of the code (algorithms.md §5.3).
///
/// ```
/// use relmo::features::SubIndex;
/// use relmo::segment::BitProjection;
/// let lower = BitProjection::sub_index(SubIndex::Lower); // F15–F26
/// let row = 1u64 << 14 | 1 << 16; // F15 and F17
/// assert_eq!(lower.pack(row), 0b101);
/// assert_eq!(lower.unpack(0b101), row);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BitProjection {
    mask: u64,
    /// `mask` is one run of consecutive bits starting at `shift`.
    contiguous: bool,
    shift: u32,
}

/// Largest number of bits a projection may keep: codes are `u32`, and the
/// index reserves `u32::MAX` as a sentinel.
pub const MAX_CODE_BITS: u32 = 31;

impl BitProjection {
    /// The projection onto the bits of `mask`, or `None` when `mask` is empty
    /// or has more than [`MAX_CODE_BITS`] bits.
    pub fn new(mask: u64) -> Option<BitProjection> {
        let n = mask.count_ones();
        if n == 0 || n > MAX_CODE_BITS {
            return None;
        }
        let shift = mask.trailing_zeros();
        let contiguous = (mask >> shift).wrapping_add(1) & (mask >> shift) == 0;
        Some(BitProjection {
            mask,
            contiguous,
            shift,
        })
    }

    /// The projection onto a standard sub-index ([`SubIndex::standard_mask`]).
    pub fn sub_index(s: SubIndex) -> BitProjection {
        BitProjection::new(s.standard_mask()).expect("standard sub-index masks have 12–14 bits")
    }

    /// The row bits kept.
    pub fn mask(&self) -> u64 {
        self.mask
    }

    /// Number of code bits f.
    pub fn n_bits(&self) -> u32 {
        self.mask.count_ones()
    }

    /// The code of a row: its `mask` bits, packed (a software `pext`).
    #[inline]
    pub fn pack(&self, row: u64) -> u32 {
        if self.contiguous {
            return ((row & self.mask) >> self.shift) as u32;
        }
        let (mut out, mut m, mut k) = (0u32, self.mask, 0);
        while m != 0 {
            let i = m.trailing_zeros();
            out |= (((row >> i) & 1) as u32) << k;
            k += 1;
            m &= m - 1;
        }
        out
    }

    /// The row bits of a code (inverse of [`BitProjection::pack`] on `mask`;
    /// code bits beyond f are ignored).
    #[inline]
    pub fn unpack(&self, code: u32) -> u64 {
        if self.contiguous {
            return ((code as u64) << self.shift) & self.mask;
        }
        let (mut out, mut m, mut k) = (0u64, self.mask, 0);
        while m != 0 {
            let i = m.trailing_zeros();
            out |= (((code >> k) & 1) as u64) << i;
            k += 1;
            m &= m - 1;
        }
        out
    }
}

/// The F-segments of a code sequence: maximal runs of equal codes, in order.
/// Linear time; an empty input gives no segments.
pub fn segment_codes(codes: &[u32]) -> Vec<Segment> {
    let mut out = Vec::new();
    segment_iter(codes.iter().copied(), |s| out.push(s));
    out
}

/// The F-segments of feature rows under a projection (`rows` is one motion's
/// 30 Hz matrix, [`FeatureMatrix::rows`](crate::features::FeatureMatrix::rows)).
pub fn segment_rows(rows: &[u64], projection: &BitProjection) -> Vec<Segment> {
    let mut out = Vec::new();
    segment_iter(rows.iter().map(|&r| projection.pack(r)), |s| out.push(s));
    out
}

fn segment_iter(codes: impl Iterator<Item = u32>, mut emit: impl FnMut(Segment)) {
    let mut cur: Option<Segment> = None;
    for (t, c) in codes.enumerate() {
        match &mut cur {
            Some(s) if s.code == c => s.len += 1,
            _ => {
                if let Some(s) = cur.take() {
                    emit(s);
                }
                cur = Some(Segment {
                    code: c,
                    start: t as u32,
                    len: 1,
                });
            }
        }
    }
    if let Some(s) = cur {
        emit(s);
    }
}

/// The feature sequence F\[D\] (Eq. (1.4)): the codes of the segments.
pub fn feature_sequence(segments: &[Segment]) -> Vec<u32> {
    segments.iter().map(|s| s.code).collect()
}

/// Expands segments back to one code per frame (inverse of [`segment_codes`]
/// for segments that tile `0..n` in order).
pub fn expand(segments: &[Segment]) -> Vec<u32> {
    let mut out = Vec::with_capacity(segments.iter().map(|s| s.len as usize).sum());
    for s in segments {
        out.extend(std::iter::repeat_n(s.code, s.len as usize));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn walk_example_of_eq_1_4_has_ten_segments() {
        // (F^r, F^l) per frame, F^r = bit 0; runs of Fig. 15.
        let frames = [3, 3, 2, 3, 3, 1, 1, 3, 2, 2, 3, 1, 3, 2];
        let seq = feature_sequence(&segment_codes(&frames));
        assert_eq!(seq, vec![3, 2, 3, 1, 3, 2, 3, 1, 3, 2]);
        assert!(seq.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn projection_packs_in_feature_order() {
        let p = BitProjection::new(0b1010_0100).unwrap();
        assert_eq!(p.n_bits(), 3);
        assert_eq!(p.pack(0b1000_0100), 0b101);
        assert_eq!(p.pack(0b0010_0000), 0b010);
        assert_eq!(p.unpack(0b111), 0b1010_0100);
        assert!(BitProjection::new(0).is_none());
        assert!(BitProjection::new(u64::MAX).is_none());
        let mix = BitProjection::sub_index(SubIndex::Mix);
        assert_eq!(mix.n_bits(), 13);
        assert_eq!(mix.pack(1 << 26), 1);
        assert_eq!(mix.pack(1 << 38), 1 << 12);
    }

    proptest! {
        #[test]
        fn segments_tile_and_are_maximal(codes in prop::collection::vec(0u32..4, 0..200)) {
            let segs = segment_codes(&codes);
            prop_assert_eq!(expand(&segs), codes.clone());
            for w in segs.windows(2) {
                prop_assert_ne!(w[0].code, w[1].code);
                prop_assert_eq!(w[0].end() + 1, w[1].start);
            }
        }

        #[test]
        fn pack_matches_a_bitwise_reference(mask in 1u64..(1 << 40), row in any::<u64>()) {
            let Some(p) = BitProjection::new(mask) else { return Ok(()) };
            let mut want = 0u32;
            let mut k = 0;
            for i in 0..64 {
                if mask >> i & 1 == 1 {
                    want |= ((row >> i & 1) as u32) << k;
                    k += 1;
                }
            }
            prop_assert_eq!(p.pack(row), want);
            prop_assert_eq!(p.unpack(want), row & mask);
        }
    }
}
