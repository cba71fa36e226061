//! [`FeatureMatrix`]: the boolean features of a motion, one bit-packed `u64`
//! per frame (bit i − 1 = feature Fi, algorithms.md §5.3), plus the frame
//! rate; its decimation to 30 Hz (§5.2), sub-index masks (§3, §6.1) and the
//! left/right mirror permutation (§3).

/// A sub-index of the feature set (algorithms.md §3, §6.1; [BONN-spec]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SubIndex {
    /// AK_upper, F1–F14 in Table 1.
    Upper,
    /// AK_lower, F15–F26.
    Lower,
    /// AK_mix, F27–F39.
    Mix,
}

impl SubIndex {
    /// All sub-indices, in Table 1 order.
    pub const ALL: [SubIndex; 3] = [SubIndex::Upper, SubIndex::Lower, SubIndex::Mix];

    /// The name used in feature-set files: `"upper"`, `"lower"`, `"mix"`.
    pub fn name(self) -> &'static str {
        match self {
            SubIndex::Upper => "upper",
            SubIndex::Lower => "lower",
            SubIndex::Mix => "mix",
        }
    }

    /// Parses [`SubIndex::name`].
    pub fn from_name(name: &str) -> Option<SubIndex> {
        SubIndex::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The bits of this sub-index in the standard 39-feature set:
    /// upper = F1–F14, lower = F15–F26, mix = F27–F39.
    pub fn standard_mask(self) -> u64 {
        match self {
            SubIndex::Upper => bits(1..=14),
            SubIndex::Lower => bits(15..=26),
            SubIndex::Mix => bits(27..=39),
        }
    }
}

fn bits(ids: std::ops::RangeInclusive<u32>) -> u64 {
    ids.fold(0, |m, i| m | 1 << (i - 1))
}

/// The standard set's left/right pairs (algorithms.md §3): 1↔2, 3↔4, 5↔6, 7↔8,
/// 11↔12, 13↔14, 15↔16, 17↔18, 20↔21, 25↔26, 27↔28, 29↔30, 33↔34, 35↔36.
/// The other features map to themselves.
pub const STANDARD_MIRROR_PAIRS: [(u8, u8); 14] = [
    (1, 2),
    (3, 4),
    (5, 6),
    (7, 8),
    (11, 12),
    (13, 14),
    (15, 16),
    (17, 18),
    (20, 21),
    (25, 26),
    (27, 28),
    (29, 30),
    (33, 34),
    (35, 36),
];

/// A permutation of the 64 feature bits that maps each feature to its
/// left/right mirror partner (an involution for a valid feature set).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MirrorPermutation {
    /// `target[i]` is the bit that bit `i` moves to.
    target: [u8; 64],
}

impl MirrorPermutation {
    /// The identity (every feature its own mirror).
    pub fn identity() -> MirrorPermutation {
        let mut target = [0u8; 64];
        for (i, t) in target.iter_mut().enumerate() {
            *t = i as u8;
        }
        MirrorPermutation { target }
    }

    /// The permutation swapping the given pairs of feature ids (1-based, ≤ 64).
    /// Pairs with an id out of range are ignored.
    pub fn from_pairs(pairs: &[(u8, u8)]) -> MirrorPermutation {
        let mut p = MirrorPermutation::identity();
        for &(a, b) in pairs {
            if (1..=64).contains(&a) && (1..=64).contains(&b) {
                p.target[a as usize - 1] = b - 1;
                p.target[b as usize - 1] = a - 1;
            }
        }
        p
    }

    /// The standard set's permutation ([`STANDARD_MIRROR_PAIRS`]).
    pub fn standard() -> MirrorPermutation {
        MirrorPermutation::from_pairs(&STANDARD_MIRROR_PAIRS)
    }

    /// The mirror partner of feature `id` (1-based).
    pub fn partner(&self, id: u8) -> u8 {
        if (1..=64).contains(&id) {
            self.target[id as usize - 1] + 1
        } else {
            id
        }
    }

    /// Applies the permutation to one frame's bits.
    #[inline]
    pub fn apply(&self, row: u64) -> u64 {
        let mut out = 0u64;
        let mut rest = row;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            out |= 1 << self.target[i];
            rest &= rest - 1;
        }
        out
    }

    /// Applies the permutation to every row of `rows`.
    pub fn apply_all(&self, rows: &[u64]) -> Vec<u64> {
        rows.iter().map(|&r| self.apply(r)).collect()
    }
}

/// The standard set's mirror permutation applied to one frame's bits.
pub fn mirror_standard(row: u64) -> u64 {
    MirrorPermutation::standard().apply(row)
}

/// Boolean features of a motion after hysteresis: one `u64` per frame with
/// bit i − 1 = feature Fi (algorithms.md §5.3), at the rate [`FeatureMatrix::fps`].
///
/// A motion with gaps (C3D markers missing) also has a *known* word per
/// frame in the rows' bit layout ([`FeatureMatrix::known`]): bit i − 1 clear
/// means Fi is unknown at that frame, a don't-care bit (its row bit is 0).
/// Without it every defined feature is known everywhere.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMatrix {
    fps: f64,
    rows: Vec<u64>,
    mask: u64,
    mirror: MirrorPermutation,
    /// `None`: every cell known; else one word per row.
    known: Option<Vec<u64>>,
}

/// The decimated frames t (native frame t · `step`) of the native frames
/// `from..=to`, as (first, last): those whose native frame lies in the
/// range, and at least one, the last t · step ≤ `to`
/// ([`FeatureMatrix::decimated_rows`]).
pub fn decimated_span(from: usize, to: usize, step: usize) -> (usize, usize) {
    let step = step.max(1);
    (from.div_ceil(step).min(to / step), to / step)
}

impl FeatureMatrix {
    /// Frames `from..=to` as a matrix of their own (same rate, mask and
    /// mirror permutation).
    ///
    /// # Panics
    /// When the range is not inside the matrix (callers check it first and
    /// report their own error).
    pub fn frames(&self, from: usize, to: usize) -> FeatureMatrix {
        FeatureMatrix {
            fps: self.fps,
            rows: self.rows[from..=to].to_vec(),
            mask: self.mask,
            mirror: self.mirror,
            known: self.known.as_ref().map(|k| k[from..=to].to_vec()),
        }
    }

    /// A matrix from per-frame rows. `mask` has one bit per defined feature;
    /// `mirror` is the set's left/right permutation.
    pub fn from_rows(
        fps: f64,
        rows: Vec<u64>,
        mask: u64,
        mirror: MirrorPermutation,
    ) -> FeatureMatrix {
        FeatureMatrix {
            fps,
            rows,
            mask,
            mirror,
            known: None,
        }
    }

    /// The matrix with a known word per row (bit i − 1 set: Fi known at
    /// that frame). Row bits of unknown cells are cleared, so equal
    /// knowledge gives equal rows; when every defined feature is known
    /// everywhere the matrix keeps no words (as [`FeatureMatrix::from_rows`]).
    ///
    /// # Panics
    /// When `known` has not one word per row (a programming error).
    pub fn with_known(mut self, known: Vec<u64>) -> FeatureMatrix {
        assert_eq!(known.len(), self.rows.len(), "one known word per row");
        let mask = self.mask;
        if known.iter().all(|k| k & mask == mask) {
            self.known = None;
            return self;
        }
        for (r, k) in self.rows.iter_mut().zip(&known) {
            *r &= k;
        }
        self.known = Some(known.into_iter().map(|k| k & mask).collect());
        self
    }

    /// The known words, one per row, `None` when every cell is known.
    pub fn known(&self) -> Option<&[u64]> {
        self.known.as_deref()
    }

    /// Frame `t`'s known bits (the feature mask when every cell is known).
    ///
    /// # Panics
    /// When `t ≥ n_frames()`.
    #[inline]
    pub fn known_row(&self, t: usize) -> u64 {
        match &self.known {
            Some(k) => k[t],
            None => {
                assert!(t < self.rows.len(), "frame {t} out of range");
                self.mask
            }
        }
    }

    /// Number of unknown cells (frame × defined feature).
    pub fn n_unknown(&self) -> usize {
        self.known.as_ref().map_or(0, |k| {
            k.iter()
                .map(|w| (self.mask & !w).count_ones() as usize)
                .sum()
        })
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.rows.len()
    }

    /// Frame rate of the rows.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The bits of every defined feature (bit i − 1 for Fi).
    pub fn feature_mask(&self) -> u64 {
        self.mask
    }

    /// The feature ids (1-based) of the set, ascending.
    pub fn feature_ids(&self) -> impl Iterator<Item = u8> + '_ {
        (1..=64u8).filter(|i| self.mask & (1 << (i - 1)) != 0)
    }

    /// Frame `t`'s bits.
    ///
    /// # Panics
    /// When `t ≥ n_frames()`.
    #[inline]
    pub fn row(&self, t: usize) -> u64 {
        self.rows[t]
    }

    /// All rows.
    pub fn rows(&self) -> &[u64] {
        &self.rows
    }

    /// Feature `feature_id` (1-based, Table 1 numbering) at frame `t`;
    /// `false` for an id outside 1..=64.
    ///
    /// # Panics
    /// When `t ≥ n_frames()`.
    #[inline]
    pub fn get(&self, t: usize, feature_id: u8) -> bool {
        (1..=64).contains(&feature_id) && self.rows[t] & (1 << (feature_id - 1)) != 0
    }

    /// Iterates over the rows.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = u64> + '_ {
        self.rows.iter().copied()
    }

    /// Plain decimation to about `target_fps` (algorithms.md §5.2): keeps
    /// rows 0, k, 2k, … with k = max(1, round(fps / target_fps)); the new rate
    /// is fps / k. 120 Hz → 30 Hz keeps rows 0, 4, 8, …; 60 Hz uses k = 2;
    /// 30 Hz (and anything slower) is returned unchanged.
    pub fn decimate_to(&self, target_fps: f64) -> FeatureMatrix {
        let k = self.decimation_step(target_fps);
        FeatureMatrix {
            fps: self.fps / k as f64,
            rows: self.rows.iter().step_by(k).copied().collect(),
            mask: self.mask,
            mirror: self.mirror,
            known: self
                .known
                .as_ref()
                .map(|w| w.iter().step_by(k).copied().collect()),
        }
    }

    /// The rows of [`FeatureMatrix::decimate_to`]`(target_fps)` whose native
    /// frame lies in `from..=to` — native frames t · k, as the index
    /// decimates its documents (§5.2) — and at least one (the last t · k ≤
    /// `to`). `from..=to` must lie inside the matrix.
    pub fn decimated_rows(&self, from: usize, to: usize, target_fps: f64) -> Vec<u64> {
        let k = self.decimation_step(target_fps);
        let (first, _) = decimated_span(from, to, k);
        self.rows[first * k..=to]
            .iter()
            .step_by(k)
            .copied()
            .collect()
    }

    /// The k of [`FeatureMatrix::decimate_to`]: round(fps / target), at least 1.
    pub fn decimation_step(&self, target_fps: f64) -> usize {
        let k = (self.fps / target_fps).round();
        if k.is_finite() && k >= 1.0 {
            k as usize
        } else {
            1
        }
    }

    /// The features of the left/right mirrored motion: every row permuted by
    /// the set's mirror permutation (algorithms.md §3).
    pub fn mirrored(&self) -> FeatureMatrix {
        FeatureMatrix {
            fps: self.fps,
            rows: self.mirror.apply_all(&self.rows),
            mask: self.mask,
            mirror: self.mirror,
            known: self.known.as_ref().map(|k| self.mirror.apply_all(k)),
        }
    }

    /// The rows restricted to the bits of `mask` (e.g. a sub-index).
    pub fn masked(&self, mask: u64) -> Vec<u64> {
        self.rows.iter().map(|r| r & mask).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_masks_partition_39_features() {
        let [u, l, m] = SubIndex::ALL.map(SubIndex::standard_mask);
        assert_eq!(
            (u.count_ones(), l.count_ones(), m.count_ones()),
            (14, 12, 13)
        );
        assert_eq!(u & l, 0);
        assert_eq!(l & m, 0);
        assert_eq!(u | l | m, (1u64 << 39) - 1);
        assert_eq!(u, 0x3fff);
        assert_eq!(SubIndex::from_name("mix"), Some(SubIndex::Mix));
        assert_eq!(SubIndex::from_name("Mix"), None);
    }

    #[test]
    fn mirror_permutation_is_an_involution_with_the_section_3_pairs() {
        let p = MirrorPermutation::standard();
        for id in 1..=64u8 {
            assert_eq!(p.partner(p.partner(id)), id);
        }
        for (a, b) in STANDARD_MIRROR_PAIRS {
            assert_eq!(p.partner(a), b);
            assert_eq!(mirror_standard(1 << (a - 1)), 1 << (b - 1));
        }
        for id in [9u8, 10, 19, 22, 23, 24, 31, 32, 37, 38, 39] {
            assert_eq!(p.partner(id), id);
        }
        let mut x = 0x1234_5678_9abc_u64 & ((1 << 39) - 1);
        for _ in 0..100 {
            assert_eq!(p.apply(p.apply(x)), x);
            assert_eq!(p.apply(x).count_ones(), x.count_ones());
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407)
                & ((1 << 39) - 1);
        }
    }

    #[test]
    fn decimation_keeps_every_kth_row() {
        let rows: Vec<u64> = (0..10).collect();
        let m = FeatureMatrix::from_rows(120.0, rows.clone(), 1, MirrorPermutation::identity());
        let d = m.decimate_to(30.0);
        assert_eq!(d.rows(), &[0, 4, 8]);
        assert_eq!(d.fps(), 30.0);
        let m60 = FeatureMatrix::from_rows(60.0, rows.clone(), 1, MirrorPermutation::identity());
        assert_eq!(m60.decimate_to(30.0).rows(), &[0, 2, 4, 6, 8]);
        let m30 =
            FeatureMatrix::from_rows(30.00003, rows.clone(), 1, MirrorPermutation::identity());
        assert_eq!(m30.decimate_to(30.0).rows(), rows.as_slice());
        let m24 = FeatureMatrix::from_rows(24.0, rows.clone(), 1, MirrorPermutation::identity());
        assert_eq!(m24.decimate_to(30.0).n_frames(), 10);
    }

    #[test]
    fn known_words_follow_slicing_decimation_and_mirroring() {
        let m = FeatureMatrix::from_rows(
            120.0,
            vec![0b111; 8],
            0b111,
            MirrorPermutation::from_pairs(&[(1, 2)]),
        );
        assert_eq!(
            m.clone().with_known(vec![0b111; 8]),
            m,
            "all known: no words"
        );
        let known = vec![0b111, 0b110, 0b111, 0b111, 0b011, 0b111, 0b111, 0b101];
        let k = m.clone().with_known(known.clone());
        assert_eq!(k.known(), Some(known.as_slice()));
        assert_eq!(k.row(1), 0b110, "an unknown bit is cleared");
        assert_eq!(k.n_unknown(), 3);
        assert_eq!(k.known_row(4), 0b011);
        assert_eq!(m.known_row(4), 0b111);
        assert_eq!(k.frames(3, 5).known(), Some(&known[3..=5]));
        assert_eq!(k.decimate_to(30.0).known(), Some(&[0b111, 0b011][..]));
        // F1 ↔ F2: the known bits move with their features.
        assert_eq!(k.mirrored().known_row(1), 0b101);
        assert_eq!(k.mirrored().known_row(7), 0b110);
    }

    #[test]
    fn get_reads_table_1_numbering() {
        let m = FeatureMatrix::from_rows(30.0, vec![0b101], 0b111, MirrorPermutation::identity());
        assert!(m.get(0, 1) && !m.get(0, 2) && m.get(0, 3));
        assert!(!m.get(0, 0) && !m.get(0, 65));
        assert_eq!(m.feature_ids().collect::<Vec<_>>(), vec![1, 2, 3]);
    }
}
