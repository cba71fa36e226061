//! Queries as types (algorithms.md §6.3–6.6, seed chapter §5.2): admissible
//! code sets per position ([`CodeSet`], [`FuzzyQuery`]), feature selection
//! ([`FeatureMask`], [`BodyPart`]), the paper's "manually specified geometric
//! progressions" ([`PartialVector`]), and a whole query over several
//! sub-indices ([`Query`], [`Mode`]).
//!
//! **From an example.** [`Query::from_example`] takes the example's 30 Hz
//! feature rows and a mask. For every sub-index the mask touches, each frame
//! is projected to the selected bits of that sub-index, consecutive equal
//! projections are merged (the example's segmentation under the *selected*
//! features), and every run becomes one position whose admissible set fixes
//! the selected bits and leaves the others as don't care (the toolbox's 0.5
//! entries, algorithms.md §6.3). Consecutive positions therefore have
//! disjoint sets (V_n ∩ V_{n+1} = ∅), the case §6.4 is written for. The
//! run lengths are kept as the query durations ℓ_n for ranking (§6.7).
//!
//! **Several sub-indices.** A mask spanning several sub-indices is answered
//! per sub-index and the hits are combined on frame intervals by AND
//! (algorithms.md §6.6, see [`super::combine`]).

use crate::features::SubIndex;
use crate::segment::{segment_codes, BitProjection};

use super::error::QueryError;

/// The admissible feature vectors V_n of one query position, as codes of a
/// sub-index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CodeSet {
    /// Every code c with `c & care == value`: the selected bits fixed, the
    /// others don't care. `care` with every code bit set is one vector.
    Pattern {
        /// Bits that must match.
        care: u32,
        /// Their values (`value & !care == 0`).
        value: u32,
    },
    /// An explicit set of codes, sorted and without duplicates.
    Set(Vec<u32>),
}

impl CodeSet {
    /// Exactly one code.
    pub fn single(code: u32) -> CodeSet {
        CodeSet::Pattern {
            care: u32::MAX,
            value: code,
        }
    }

    /// The codes with bits `care` equal to those of `value` (bits of `value`
    /// outside `care` are ignored).
    pub fn pattern(care: u32, value: u32) -> CodeSet {
        CodeSet::Pattern {
            care,
            value: value & care,
        }
    }

    /// An explicit set of codes.
    pub fn set(codes: impl IntoIterator<Item = u32>) -> CodeSet {
        let mut v: Vec<u32> = codes.into_iter().collect();
        v.sort_unstable();
        v.dedup();
        CodeSet::Set(v)
    }

    /// Whether `code` is admissible.
    #[inline]
    pub fn contains(&self, code: u32) -> bool {
        match self {
            CodeSet::Pattern { care, value } => code & care == *value,
            CodeSet::Set(v) => v.binary_search(&code).is_ok(),
        }
    }

    /// The one code this set admits among the codes of `n_bits` bits, when it
    /// admits exactly one; `None` otherwise.
    pub(crate) fn as_single(&self, n_bits: u32) -> Option<u32> {
        let full = low_bits(n_bits);
        match self {
            CodeSet::Pattern { care, value } => {
                (care & full == full && value & !full == 0).then_some(*value)
            }
            CodeSet::Set(v) => match v.as_slice() {
                [c] if c & !full == 0 => Some(*c),
                _ => None,
            },
        }
    }
}

/// The mask of the low `n` bits of a `u32`.
pub(crate) fn low_bits(n: u32) -> u32 {
    if n >= 32 {
        u32::MAX
    } else {
        (1u32 << n) - 1
    }
}

/// A fuzzy query V = (V_0 … V_N) on one sub-index: one admissible set per
/// position, and optionally the query's duration ℓ_n (30 Hz frames) of each
/// position for the segment-length ranking (§6.7).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FuzzyQuery {
    positions: Vec<CodeSet>,
    durations: Vec<u32>,
}

impl FuzzyQuery {
    /// A query without durations (every hit scores 1).
    pub fn new(positions: Vec<CodeSet>) -> FuzzyQuery {
        FuzzyQuery {
            positions,
            durations: Vec::new(),
        }
    }

    /// An exact query v = (v_0 … v_N): one code per position.
    pub fn exact(codes: &[u32]) -> FuzzyQuery {
        FuzzyQuery::new(codes.iter().map(|&c| CodeSet::single(c)).collect())
    }

    /// Adds durations (frames ≥ 1 per position); `None` when the lengths
    /// differ or a duration is 0.
    pub fn with_durations(mut self, durations: Vec<u32>) -> Option<FuzzyQuery> {
        if durations.len() != self.positions.len() || durations.contains(&0) {
            return None;
        }
        self.durations = durations;
        Some(self)
    }

    /// The query from a sub-index's rows under `selected` row bits (see the
    /// module docs): runs of equal projections become positions.
    /// `selected` is intersected with the projection's bits.
    pub fn from_rows(rows_30hz: &[u64], projection: &BitProjection, selected: u64) -> FuzzyQuery {
        let care = projection.pack(selected & projection.mask());
        let codes: Vec<u32> = rows_30hz
            .iter()
            .map(|&r| projection.pack(r) & care)
            .collect();
        let segs = segment_codes(&codes);
        let full = care == low_bits(projection.n_bits());
        FuzzyQuery {
            positions: segs
                .iter()
                .map(|s| {
                    if full {
                        CodeSet::single(s.code)
                    } else {
                        CodeSet::pattern(care, s.code)
                    }
                })
                .collect(),
            durations: segs.iter().map(|s| s.len).collect(),
        }
    }

    /// The admissible sets.
    pub fn positions(&self) -> &[CodeSet] {
        &self.positions
    }

    /// The durations, empty when unknown.
    pub fn durations(&self) -> &[u32] {
        &self.durations
    }

    /// Number of positions N + 1.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no positions.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The exact query of this one, when every position admits one code.
    pub fn as_exact(&self, n_bits: u32) -> Result<Vec<u32>, usize> {
        self.positions
            .iter()
            .enumerate()
            .map(|(i, p)| p.as_single(n_bits).ok_or(i))
            .collect()
    }
}

/// Which hits a query asks for (algorithms.md §6.3–6.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Exact hits, Eq. (1.5)–(1.7): every position a single vector, one
    /// database segment per position.
    Exact,
    /// Fuzzy hits, §6.3: database segment k + n has a code in V_n.
    Fuzzy,
    /// Adaptive fuzzy hits, §6.4: position n absorbs a maximal run of
    /// consecutive database segments with codes in V_n.
    Adaptive,
    /// Fuzzy hits where at most `k` positions fail (§6.5). Exact queries
    /// are fuzzy queries with one vector per position.
    Mismatch {
        /// Number of positions allowed to fail (less than N + 1).
        k: usize,
    },
}

/// Body parts for feature selection. Which features each covers (Table 1
/// numbering, algorithms.md §3) — every feature that is about that part:
///
/// | part | features |
/// |---|---|
/// | right arm | F1, F3, F5, F7, F11, F13 (upper); F27, F33 (mix) |
/// | left arm | F2, F4, F6, F8, F12, F14 (upper); F28, F34 (mix) |
/// | arms | both arms + F9, F10 (hands apart / approaching) |
/// | right leg | F15, F17, F20, F25 (lower); F29 (mix) |
/// | left leg | F16, F18, F21, F26 (lower); F30 (mix) |
/// | legs | both legs + F19, F22, F23, F24 (feet apart, crossed, moving together / apart) |
/// | torso | F31, F32, F35, F36, F37, F38, F39 (root, spine, shoulders, body extents, root speed) |
///
/// Arms and legs thus span two sub-indices (upper or lower, and mix): such
/// masks are answered per sub-index and combined by AND.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyPart {
    /// Right arm.
    RightArm,
    /// Left arm.
    LeftArm,
    /// Both arms and the hand-pair features.
    Arms,
    /// Right leg.
    RightLeg,
    /// Left leg.
    LeftLeg,
    /// Both legs and the foot-pair features.
    Legs,
    /// Root, spine, shoulders and whole-body features.
    Torso,
}

impl BodyPart {
    /// All parts.
    pub const ALL: [BodyPart; 7] = [
        BodyPart::RightArm,
        BodyPart::LeftArm,
        BodyPart::Arms,
        BodyPart::RightLeg,
        BodyPart::LeftLeg,
        BodyPart::Legs,
        BodyPart::Torso,
    ];

    /// The name used on the command line: `right-arm`, `left-arm`, `arms`,
    /// `right-leg`, `left-leg`, `legs`, `torso`.
    pub fn name(self) -> &'static str {
        match self {
            BodyPart::RightArm => "right-arm",
            BodyPart::LeftArm => "left-arm",
            BodyPart::Arms => "arms",
            BodyPart::RightLeg => "right-leg",
            BodyPart::LeftLeg => "left-leg",
            BodyPart::Legs => "legs",
            BodyPart::Torso => "torso",
        }
    }

    /// The feature ids (Table 1 numbering), ascending.
    pub fn feature_ids(self) -> &'static [u8] {
        match self {
            BodyPart::RightArm => &[1, 3, 5, 7, 11, 13, 27, 33],
            BodyPart::LeftArm => &[2, 4, 6, 8, 12, 14, 28, 34],
            BodyPart::Arms => &[
                1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 27, 28, 33, 34,
            ],
            BodyPart::RightLeg => &[15, 17, 20, 25, 29],
            BodyPart::LeftLeg => &[16, 18, 21, 26, 30],
            BodyPart::Legs => &[15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 29, 30],
            BodyPart::Torso => &[31, 32, 35, 36, 37, 38, 39],
        }
    }
}

/// A selection of features (bit i − 1 = Fi), the don't-care complement of a
/// query built from an example.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FeatureMask(pub u64);

impl FeatureMask {
    /// All 39 features of the standard set.
    pub const ALL: FeatureMask = FeatureMask((1 << 39) - 1);

    /// The features with these ids (1..=39).
    pub fn from_ids(ids: &[u32]) -> Result<FeatureMask, QueryError> {
        let mut m = 0u64;
        for &id in ids {
            if !(1..=39).contains(&id) {
                return Err(QueryError::UnknownFeature { id });
            }
            m |= 1 << (id - 1);
        }
        if m == 0 {
            return Err(QueryError::EmptyMask);
        }
        Ok(FeatureMask(m))
    }

    /// The features of a body part.
    pub fn body_part(part: BodyPart) -> FeatureMask {
        FeatureMask(
            part.feature_ids()
                .iter()
                .fold(0, |m, &id| m | 1 << (id - 1)),
        )
    }

    /// The features of a standard sub-index.
    pub fn sub_index(s: SubIndex) -> FeatureMask {
        FeatureMask(s.standard_mask())
    }

    /// Parses a comma-separated list of feature ids (`15,16,F17`) or a name:
    /// a body part ([`BodyPart::name`]), a sub-index (`upper`, `lower`,
    /// `mix`) or `all`. Names may be joined with `+` (`left-arm+torso`).
    pub fn parse(text: &str) -> Result<FeatureMask, QueryError> {
        let t = text.trim();
        if t.is_empty() {
            return Err(QueryError::EmptyMask);
        }
        let b = t.as_bytes();
        let numeric = b[0].is_ascii_digit()
            || (matches!(b[0], b'F' | b'f') && b.get(1).is_some_and(u8::is_ascii_digit));
        if numeric {
            let mut ids = Vec::new();
            for tok in t.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                let num = tok.trim_start_matches(['F', 'f']);
                let id = num.parse::<u32>().map_err(|_| {
                    QueryError::BadVector(format!("feature {tok:?} is not a number like 17 or F17"))
                })?;
                ids.push(id);
            }
            return FeatureMask::from_ids(&ids);
        }
        let mut m = 0;
        for name in t.split('+').map(str::trim) {
            let lower = name.to_ascii_lowercase();
            m |= if lower == "all" {
                FeatureMask::ALL.0
            } else if let Some(s) = SubIndex::from_name(&lower) {
                s.standard_mask()
            } else if let Some(p) = BodyPart::ALL.into_iter().find(|p| p.name() == lower) {
                FeatureMask::body_part(p).0
            } else {
                return Err(QueryError::UnknownBodyPart {
                    name: name.to_string(),
                });
            };
        }
        Ok(FeatureMask(m))
    }
}

/// One step of an explicit query: each feature 0, 1 or don't care.
/// `care` holds the specified features (bit i − 1 = Fi), `value` their values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PartialVector {
    /// Specified features.
    pub care: u64,
    /// Their values (`value & !care == 0`).
    pub value: u64,
}

impl PartialVector {
    /// A partial vector (value bits outside `care` are dropped).
    pub fn new(care: u64, value: u64) -> PartialVector {
        PartialVector {
            care,
            value: value & care,
        }
    }

    /// Parses `F17=1,F20=0` (separators `,` or spaces; the `F` is optional).
    pub fn parse(text: &str) -> Result<PartialVector, QueryError> {
        let (mut care, mut value) = (0u64, 0u64);
        for tok in text
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
        {
            let (f, v) = tok.split_once('=').ok_or_else(|| {
                QueryError::BadVector(format!("{tok:?} is not of the form F17=1"))
            })?;
            let id: u32 = f
                .trim()
                .trim_start_matches(['F', 'f'])
                .parse()
                .map_err(|_| QueryError::BadVector(format!("{f:?} is not a feature like F17")))?;
            if !(1..=39).contains(&id) {
                return Err(QueryError::UnknownFeature { id });
            }
            let bit = 1u64 << (id - 1);
            match v.trim() {
                "1" => value |= bit,
                "0" => {}
                "x" | "*" | "?" => continue,
                other => {
                    return Err(QueryError::BadVector(format!(
                        "F{id}={other}: the value must be 0, 1 or x"
                    )))
                }
            }
            care |= bit;
        }
        Ok(PartialVector { care, value })
    }
}

/// One sub-index's share of a [`Query`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QueryPart {
    /// Which sub-index (position in the index layout).
    pub sub_index: usize,
    /// The fuzzy query on its codes.
    pub query: FuzzyQuery,
}

/// Frame-level DTW re-ranking on the selected features (§6.7, \[10\] (mem)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DtwRerank {
    /// The query's 30 Hz rows (all bits; only `mask` is compared).
    pub rows: Vec<u64>,
    /// The features compared.
    pub mask: u64,
}

/// A query over an index of several sub-indices: the parts are answered
/// separately and combined by AND on frame intervals.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Query {
    /// One fuzzy query per sub-index involved.
    pub parts: Vec<QueryPart>,
    /// The kind of hits.
    pub mode: Mode,
    /// Optional DTW re-ranking.
    pub rerank: Option<DtwRerank>,
}

impl Query {
    /// The query of an example clip under a feature mask (module docs):
    /// `layout` is the index's sub-index projections, `rows_30hz` the
    /// example's 30 Hz rows. With [`Mode::Exact`] (or a mismatch query meant
    /// as exact) every touched sub-index must be selected whole, else
    /// [`QueryError::NotExact`].
    pub fn from_example(
        layout: &[BitProjection],
        rows_30hz: &[u64],
        mask: FeatureMask,
        mode: Mode,
    ) -> Result<Query, QueryError> {
        if mask.0 == 0 {
            return Err(QueryError::EmptyMask);
        }
        if rows_30hz.is_empty() {
            return Err(QueryError::Empty);
        }
        let parts: Vec<QueryPart> = layout
            .iter()
            .enumerate()
            .filter(|(_, p)| p.mask() & mask.0 != 0)
            .map(|(i, p)| QueryPart {
                sub_index: i,
                query: FuzzyQuery::from_rows(rows_30hz, p, mask.0),
            })
            .collect();
        if parts.is_empty() {
            return Err(QueryError::EmptyMask);
        }
        let q = Query {
            parts,
            mode,
            rerank: None,
        };
        q.validate(layout)?;
        Ok(q)
    }

    /// An explicit query: a sequence of partial vectors. For each sub-index
    /// the vectors are projected to its bits; steps that leave it entirely
    /// unspecified are dropped there and consecutive equal projections are
    /// merged. No durations: every hit scores 1 before re-ranking.
    pub fn explicit(
        layout: &[BitProjection],
        steps: &[PartialVector],
        mode: Mode,
    ) -> Result<Query, QueryError> {
        let mut parts = Vec::new();
        for (i, p) in layout.iter().enumerate() {
            let mut pos: Vec<CodeSet> = Vec::new();
            for s in steps {
                let care = p.pack(s.care & p.mask());
                if care == 0 {
                    continue;
                }
                let full = care == low_bits(p.n_bits());
                let value = p.pack(s.value & p.mask()) & care;
                let set = if full {
                    CodeSet::single(value)
                } else {
                    CodeSet::pattern(care, value)
                };
                if pos.last() != Some(&set) {
                    pos.push(set);
                }
            }
            if !pos.is_empty() {
                parts.push(QueryPart {
                    sub_index: i,
                    query: FuzzyQuery::new(pos),
                });
            }
        }
        if parts.is_empty() {
            return Err(QueryError::Empty);
        }
        let q = Query {
            parts,
            mode,
            rerank: None,
        };
        q.validate(layout)?;
        Ok(q)
    }

    /// Adds DTW re-ranking against the example rows on `mask`.
    pub fn with_dtw_rerank(mut self, rows_30hz: Vec<u64>, mask: FeatureMask) -> Query {
        self.rerank = Some(DtwRerank {
            rows: rows_30hz,
            mask: mask.0,
        });
        self
    }

    /// Checks the query against an index layout: known sub-indices,
    /// non-empty parts, exactness in [`Mode::Exact`], k < N + 1 for mismatch.
    pub fn validate(&self, layout: &[BitProjection]) -> Result<(), QueryError> {
        if self.parts.is_empty() {
            return Err(QueryError::Empty);
        }
        for part in &self.parts {
            let Some(p) = layout.get(part.sub_index) else {
                return Err(QueryError::UnknownSubIndex {
                    index: part.sub_index,
                    n: layout.len(),
                });
            };
            if part.query.is_empty() {
                return Err(QueryError::Empty);
            }
            match self.mode {
                Mode::Exact => {
                    if let Err(position) = part.query.as_exact(p.n_bits()) {
                        return Err(QueryError::NotExact {
                            sub_index: part.sub_index,
                            position,
                        });
                    }
                }
                Mode::Mismatch { k } if k >= part.query.len() => {
                    return Err(QueryError::TooManyMismatches {
                        mismatches: k,
                        sub_index: part.sub_index,
                        n_positions: part.query.len(),
                    });
                }
                _ => {}
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_parts_partition_into_sensible_sets() {
        let [r, l] = [BodyPart::RightArm, BodyPart::LeftArm].map(FeatureMask::body_part);
        assert_eq!(r.0 & l.0, 0);
        let arms = FeatureMask::body_part(BodyPart::Arms).0;
        assert_eq!(arms, r.0 | l.0 | 1 << 8 | 1 << 9);
        let legs = FeatureMask::body_part(BodyPart::Legs).0;
        let torso = FeatureMask::body_part(BodyPart::Torso).0;
        assert_eq!(arms & legs, 0);
        assert_eq!(torso & (arms | legs), 0);
        assert_eq!(arms | legs | torso, FeatureMask::ALL.0);
        // mirror partners stay on the mirrored side
        use crate::features::MirrorPermutation;
        let p = MirrorPermutation::standard();
        assert_eq!(p.apply(r.0), l.0);
        assert_eq!(p.apply(legs), legs);
    }

    #[test]
    fn masks_parse_ids_and_names() {
        assert_eq!(FeatureMask::parse("15,16,F17").unwrap().0, 0b111 << 14);
        assert_eq!(
            FeatureMask::parse("lower").unwrap(),
            FeatureMask::sub_index(SubIndex::Lower)
        );
        assert_eq!(
            FeatureMask::parse("left-arm+torso").unwrap().0,
            FeatureMask::body_part(BodyPart::LeftArm).0 | FeatureMask::body_part(BodyPart::Torso).0
        );
        assert_eq!(
            FeatureMask::parse("40"),
            Err(QueryError::UnknownFeature { id: 40 })
        );
        assert!(matches!(
            FeatureMask::parse("tail"),
            Err(QueryError::UnknownBodyPart { .. })
        ));
        assert!(FeatureMask::parse("1,x").is_err());
        assert_eq!(FeatureMask::parse(""), Err(QueryError::EmptyMask));
    }

    #[test]
    fn partial_vectors_parse() {
        let v = PartialVector::parse("F17=1, F20=0 21=x").unwrap();
        assert_eq!(v.care, 1 << 16 | 1 << 19);
        assert_eq!(v.value, 1 << 16);
        assert!(PartialVector::parse("F17").is_err());
        assert!(PartialVector::parse("F17=2").is_err());
        assert_eq!(
            PartialVector::parse("F0=1"),
            Err(QueryError::UnknownFeature { id: 0 })
        );
    }

    #[test]
    fn example_queries_merge_runs_of_the_selected_bits() {
        let lower = BitProjection::sub_index(SubIndex::Lower);
        // F17 pattern 0,0,1,1,1,0 with F15 flickering underneath
        let rows: Vec<u64> = [0, 1, 2, 3, 2, 1]
            .iter()
            .map(|&b: &u64| (b & 1) << 14 | (b >> 1) << 16)
            .collect();
        let q = FuzzyQuery::from_rows(&rows, &lower, 1 << 16);
        assert_eq!(q.durations(), &[2, 3, 1]);
        assert_eq!(q.positions()[1], CodeSet::pattern(0b100, 0b100));
        assert!(q.positions()[1].contains(0b101));
        assert!(!q.positions()[1].contains(0b001));
        let full = FuzzyQuery::from_rows(&rows, &lower, lower.mask());
        assert_eq!(full.len(), 6);
        assert_eq!(full.as_exact(12), Ok(vec![0, 1, 4, 5, 4, 1]));
        assert_eq!(q.as_exact(12), Err(0));
    }

    #[test]
    fn explicit_queries_split_by_sub_index() {
        let layout = SubIndex::ALL.map(BitProjection::sub_index);
        let steps = [
            PartialVector::parse("F3=1,F17=1").unwrap(),
            PartialVector::parse("F3=1,F17=0").unwrap(),
            PartialVector::parse("F17=1").unwrap(),
        ];
        let q = Query::explicit(&layout, &steps, Mode::Adaptive).unwrap();
        assert_eq!(q.parts.len(), 2);
        assert_eq!(q.parts[0].sub_index, 0);
        assert_eq!(q.parts[0].query.len(), 1); // F3=1, F3=1 merged; step 3 unspecified
        assert_eq!(q.parts[1].query.len(), 3);
        assert_eq!(
            Query::explicit(&layout, &[PartialVector::new(0, 0)], Mode::Fuzzy),
            Err(QueryError::Empty)
        );
        assert!(matches!(
            Query::explicit(&layout, &steps, Mode::Exact),
            Err(QueryError::NotExact { .. })
        ));
        assert!(matches!(
            Query::explicit(&layout, &steps, Mode::Mismatch { k: 1 }),
            Err(QueryError::TooManyMismatches { sub_index: 0, .. })
        ));
    }
}
