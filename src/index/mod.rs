//! The inverted-list index and query-by-example (seed chapter §5.2;
//! algorithms.md §6): F-segments of every document per sub-index, one
//! inverted list per feature vector that occurs, and exact, fuzzy, adaptive
//! fuzzy and k-mismatch hits by shifted list intersection, ranked by
//! segment-length agreement.
//!
//! # Brief overview
//!
//! * [`InvertedIndex`] (`lists`): the writer of one sub-index — segment
//!   tables and roaring lists L(v) over global segment ids; documents are
//!   added incrementally and removed exactly from the lists they touch.
//! * [`MotionIndex`] (`motion_index`): the documents plus one
//!   [`InvertedIndex`] per sub-index (upper F1–F14, lower F15–F26, mix
//!   F27–F39); [`MotionIndex::to_bytes`] / [`MotionIndex::from_bytes`]
//!   (`codec`, versioned, checksummed) serialise it.
//! * [`Searcher`] / [`SubIndexSearcher`] (`searcher`): immutable query
//!   snapshots with the hit algorithms: [`SubIndexSearcher::exact`]
//!   (Eq. (1.7)), [`SubIndexSearcher::fuzzy`], [`SubIndexSearcher::adaptive`]
//!   (§6.4), [`SubIndexSearcher::mismatch`] (§6.5), each under a [`QueryPlan`]:
//!   the lists, pair lists for exact queries, or bit columns (`bitmaps`)
//!   for broad ones — chosen by a cost model, identical hits.
//!   [`Searcher::matches`] answers a query over several sub-indices as a
//!   semi-join; [`Searcher::search_top`] ranks and keeps the best N.
//! * [`Query`] (`query`): [`FuzzyQuery`] per sub-index, built from an
//!   example clip and a [`FeatureMask`] (feature ids, [`BodyPart`]s or
//!   sub-indices) or from explicit [`PartialVector`]s; several sub-indices
//!   are combined by [`combine_and`] on frame intervals (§6.6).
//! * [`rank`]: segment-length score and DTW re-ranking (§6.7).
//! * [`scan`]: the same hit sets by linear scans (tests' oracle, benchmark
//!   baseline).
//! * [`combine_and`] (`combine`): several parts' hits AND-combined on frame
//!   intervals; the rank key and the selection of the best.
//!
//! ```
//! use relmo::features::{FeatureMatrix, MirrorPermutation};
//! use relmo::index::{FeatureMask, MotionIndex, Mode, Query};
//! // a 30 Hz "motion" that lifts the right foot (F17) twice
//! let f17 = 1u64 << 16;
//! let rows = vec![0, 0, f17, f17, 0, 0, f17, 0];
//! let m = FeatureMatrix::from_rows(30.0, rows, (1 << 39) - 1, MirrorPermutation::standard());
//! let mut index = MotionIndex::standard();
//! let doc = index.add_motion("walk", &m).unwrap();
//! let searcher = index.searcher();
//! let example = [0, f17, 0];
//! let q = Query::from_example(searcher.layout(), &example, FeatureMask(f17), Mode::Adaptive).unwrap();
//! let hits = searcher.search(&q).unwrap();
//! assert_eq!(hits.len(), 2);
//! // ranked by segment-length agreement: frames 4..=7 (blocks 2, 1, 1) beat 0..=5 (2, 2, 2)
//! assert_eq!((hits[0].doc, hits[0].start_frame, hits[0].end_frame), (doc, 4, 7));
//! assert_eq!((hits[1].start_frame, hits[1].end_frame), (0, 5));
//! ```
//!
//! **Architecture invariant**: the index does no IO; bad bytes and bad
//! queries are errors, never panics.

mod bitmaps;
mod codec;
mod combine;
mod error;
mod query;
pub mod rank;
pub mod scan;
mod searcher;
mod writer;

pub use codec::{FORMAT_VERSION, OLDEST_SUPPORTED_VERSION};
pub use combine::combine_and;
pub use error::{IndexError, QueryError};
pub use query::{
    BodyPart, CodeSet, DtwRerank, FeatureMask, FuzzyQuery, Mode, PartialVector, Query, QueryPart,
};
pub use searcher::{
    DocSpan, IndexHit, QueryPlan, Searcher, SegmentRange, SubIndexHit, SubIndexSearcher, GAP,
};
pub use writer::lists::{DocSegments, InvertedIndex};
pub use writer::{DocInfo, IndexDelta, MotionIndex, MAX_SUB_INDICES};

/// A document id (assigned by [`MotionIndex`], stable across removals).
pub type DocId = u32;
