//! Relational features (seed chapter §4; algorithms.md §1–5): per-frame
//! boolean relations between body points that capture *what* a motion is
//! rather than how it was performed.
//!
//! # Brief overview
//!
//! A [`FeatureSet`] is a list of boolean features, each a generic relational
//! quantity ([`Quantity`], §2: plane distances, angles, velocities along a
//! plane normal, speeds, touch distances, whole-body extents) compared with an
//! on/stay pair of thresholds in body-relative units ([`BodyUnits`], §1.3)
//! through a hysteresis state machine ([`hysteresis`], §4).
//! [`FeatureSet::standard`] is the 39-feature set of Table 1 (§3), shipped as
//! data in `config/features/table1.toml` and compiled in; other sets are read
//! with [`FeatureSet::from_toml`] (format in [`set`]).
//!
//! [`FeatureSet::compute`] turns [`StandardTrajectories`](crate::mocap::StandardTrajectories)
//! into a [`FeatureMatrix`] (one bit-packed `u64` per frame, bit i − 1 =
//! Fi) at the native rate; [`FeatureMatrix::decimate_to`] gives the 30 Hz
//! matrices of the index and the motion templates (§5). [`learn`] proposes
//! thresholds from labelled examples (chapter §4.3, our design, §8).
//!
//! ```
//! use relmo::features::{FeatureSet, SubIndex};
//! let set = FeatureSet::standard();
//! assert_eq!(set.len(), 39);
//! assert_eq!(set.sub_index_mask(SubIndex::Lower), SubIndex::Lower.standard_mask());
//! ```
//!
//! **Architecture invariant**: feature numbers equal Table 1; computing is
//! pure, deterministic and does no IO.

mod compute;
pub mod generic;
pub mod hysteresis;
pub mod learn;
mod matrix;
pub mod set;
mod units;
pub mod velocity;

pub use compute::RawFeatures;
pub use generic::{JointSet, Part, Positions, Quantity};
pub use hysteresis::Test;
pub use matrix::{
    decimated_span, mirror_standard, FeatureMatrix, MirrorPermutation, SubIndex,
    STANDARD_MIRROR_PAIRS,
};
pub use set::{FeatureDef, FeatureSet, FeatureSetError};
pub use units::{BodyLength, BodyUnits, Dimension, Unit};

/// The standard 39-feature set of Table 1 in the [`set`] format
/// (`config/features/table1.toml`), compiled in.
pub const TABLE1_TOML: &str = include_str!("../../config/features/table1.toml");

/// Number of features in the standard set.
pub const N_STANDARD_FEATURES: usize = 39;
