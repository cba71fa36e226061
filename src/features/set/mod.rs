//! Feature sets: the boolean relational features of a set, each a generic
//! quantity of [`super::generic`] tested against an on/stay threshold pair
//! in a body unit (algorithms.md §3, §4), sorted by id, with their
//! sub-indices and left/right mirror partners.
//!
//! A set is data: [`FeatureSet::from_toml`] reads and validates its TOML
//! form (`format.rs`, documented there and in [`FeatureSet::from_toml`]);
//! the standard 39-feature set, `config/features/table1.toml`, is written in
//! it ([`FeatureSet::standard`]).

mod error;
mod format;

pub use error::FeatureSetError;

use super::generic::Quantity;
use super::hysteresis::Test;
use super::matrix::{MirrorPermutation, SubIndex};
use super::units::Unit;

/// One boolean feature: a generic quantity, tested against an on/stay pair
/// of thresholds in a body unit, with hysteresis (algorithms.md §3, §4).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureDef {
    /// Feature number (Table 1 numbering for the standard set), 1..=64.
    pub id: u8,
    /// Short name, e.g. `rhand_above_neck`.
    pub name: String,
    /// Free-text description.
    pub description: String,
    /// The sub-index the feature belongs to.
    pub sub_index: SubIndex,
    /// The id of the left/right mirror partner (its own id when symmetric).
    pub mirror: u8,
    /// The kind name as written in the file.
    pub kind: String,
    /// The real-valued quantity.
    pub quantity: Quantity,
    /// The strict test that switches the feature on, in `unit`s.
    pub on: Test,
    /// The lax test that keeps it on, in `unit`s.
    pub stay: Test,
    /// The thresholds' unit.
    pub unit: Unit,
}

/// A validated set of boolean relational features, sorted by id.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSet {
    /// The set's name.
    pub name: String,
    /// Free-text description.
    pub description: String,
    features: Vec<FeatureDef>,
    mirror: MirrorPermutation,
}

impl FeatureSet {
    /// The standard 39-feature set of Table 1 (algorithms.md §3), parsed once
    /// from the compiled-in `config/features/table1.toml`.
    pub fn standard() -> &'static FeatureSet {
        static STANDARD: std::sync::OnceLock<FeatureSet> = std::sync::OnceLock::new();
        STANDARD.get_or_init(|| {
            FeatureSet::from_toml(super::TABLE1_TOML)
                .expect("config/features/table1.toml is valid (checked by the tests)")
        })
    }

    /// The features, sorted by id.
    pub fn features(&self) -> &[FeatureDef] {
        &self.features
    }

    /// The feature with id `id`.
    pub fn feature(&self, id: u8) -> Option<&FeatureDef> {
        self.features.iter().find(|f| f.id == id)
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// Whether the set has no features (never true for a validated set).
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// The bits of all features (bit id − 1).
    pub fn mask(&self) -> u64 {
        self.features.iter().fold(0, |m, f| m | 1 << (f.id - 1))
    }

    /// The bits of the features in sub-index `s`.
    pub fn sub_index_mask(&self, s: SubIndex) -> u64 {
        self.features
            .iter()
            .filter(|f| f.sub_index == s)
            .fold(0, |m, f| m | 1 << (f.id - 1))
    }

    /// The left/right mirror permutation of the set's feature bits.
    pub fn mirror_permutation(&self) -> MirrorPermutation {
        self.mirror
    }
}
