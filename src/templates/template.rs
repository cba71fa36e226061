//! [`MotionTemplate`]: the real-valued f × K class template of seed §5.3
//! (algorithms.md §7.1–7.2), its quantised form [`QuantizedTemplate`]
//! (§7.3, seed §5.4 with δ = 0.1), editing operations and the JSON form.

use serde::{Deserialize, Serialize};

use super::TemplateError;
use crate::features::FeatureMatrix;

/// Default quantisation threshold δ (algorithms.md §7.3; seed §5.4 "we used δ = 0.1").
pub const DEFAULT_DELTA: f64 = 0.1;

/// The frame rate of every template relmo learns (algorithms.md §7.1).
pub const TEMPLATE_FPS: f64 = 30.0;

/// A motion template (MT, seed §5.3): an f × K matrix with entries in [0, 1]
/// (row r = feature `features()[r]`, column k = aligned time step k) and one
/// weight per column (≈ the mean number of original 30 Hz frames the
/// column stands for, algorithms.md §7.2).
///
/// Entry (r, k) is the weighted fraction of the training clips in which
/// feature `features()[r]` is on at aligned time k.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionTemplate {
    name: String,
    features: Vec<u8>,
    fps: f64,
    /// Column-major: column k is `values[k * f .. (k + 1) * f]`.
    values: Vec<f64>,
    weights: Vec<f64>,
}

/// The JSON form of a [`MotionTemplate`]:
/// `{"name", "features": [ids], "fps": 30, "matrix": [[f values] per column], "weights": [K values]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateJson {
    /// Class name.
    pub name: String,
    /// Feature ids (Table 1 numbering), one per matrix row.
    pub features: Vec<u8>,
    /// Frame rate of the columns (30).
    pub fps: f64,
    /// One inner array per column, each with one value per feature.
    pub matrix: Vec<Vec<f64>>,
    /// One weight per column.
    pub weights: Vec<f64>,
    /// The calibrated hit threshold τ_c and how it was found
    /// ([`Calibration`](super::calibrate::Calibration), issue 18), or null:
    /// then the fixed τ = 0.1 applies. Additive: no cell depends on it, and
    /// [`MotionTemplate`] does not keep it (editing a template's cells
    /// invalidates it).
    #[serde(default)]
    pub calibration: Option<super::calibrate::Calibration>,
}

impl TemplateJson {
    /// The hit threshold of the template: its τ_c when calibrated at
    /// quantisation `delta`, else the fixed [`DEFAULT_TAU`](super::calibrate::DEFAULT_TAU).
    pub fn tau(&self, delta: f64) -> f64 {
        self.calibration
            .as_ref()
            .filter(|c| c.delta == delta && c.tau.is_finite() && c.tau >= 0.0)
            .map_or(super::calibrate::DEFAULT_TAU, |c| c.tau)
    }
}

fn check_features(features: &[u8]) -> Result<(), TemplateError> {
    if features.is_empty() {
        return Err(TemplateError::Invalid("template has no features".into()));
    }
    let mut seen = 0u64;
    for &id in features {
        if !(1..=64).contains(&id) {
            return Err(TemplateError::Invalid(format!(
                "feature id {id} is out of range (1..=64)"
            )));
        }
        if seen & (1 << (id - 1)) != 0 {
            return Err(TemplateError::Invalid(format!(
                "feature id {id} appears twice"
            )));
        }
        seen |= 1 << (id - 1);
    }
    Ok(())
}

fn check_weight(k: usize, w: f64) -> Result<(), TemplateError> {
    if !(w.is_finite() && w > 0.0) {
        return Err(TemplateError::Invalid(format!(
            "weight of column {k} is {w}, expected a finite number > 0"
        )));
    }
    Ok(())
}

fn check_value(k: usize, id: u8, v: f64) -> Result<(), TemplateError> {
    if !(0.0..=1.0).contains(&v) {
        return Err(TemplateError::Invalid(format!(
            "value {v} at column {k}, feature {id} is outside [0, 1]"
        )));
    }
    Ok(())
}

impl MotionTemplate {
    /// A template from its parts, validated: ids unique in 1..=64, at least
    /// one column, every column with one value in [0, 1] per feature, every
    /// weight finite and > 0, `fps` finite and > 0.
    pub fn new(
        name: impl Into<String>,
        features: Vec<u8>,
        fps: f64,
        columns: Vec<Vec<f64>>,
        weights: Vec<f64>,
    ) -> Result<MotionTemplate, TemplateError> {
        check_features(&features)?;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(TemplateError::Invalid(format!(
                "fps is {fps}, expected a finite number > 0"
            )));
        }
        if columns.is_empty() {
            return Err(TemplateError::Invalid("template has no columns".into()));
        }
        if weights.len() != columns.len() {
            return Err(TemplateError::Invalid(format!(
                "{} weights for {} columns",
                weights.len(),
                columns.len()
            )));
        }
        let f = features.len();
        let mut values = Vec::with_capacity(f * columns.len());
        for (k, col) in columns.iter().enumerate() {
            if col.len() != f {
                return Err(TemplateError::Invalid(format!(
                    "column {k} has {} values, expected {f} (one per feature)",
                    col.len()
                )));
            }
            for (&v, &id) in col.iter().zip(&features) {
                check_value(k, id, v)?;
            }
            values.extend_from_slice(col);
        }
        for (k, &w) in weights.iter().enumerate() {
            check_weight(k, w)?;
        }
        Ok(MotionTemplate {
            name: name.into(),
            features,
            fps,
            values,
            weights,
        })
    }

    /// Internal constructor for already valid parts (column-major values).
    pub(crate) fn from_parts(
        name: String,
        features: Vec<u8>,
        fps: f64,
        values: Vec<f64>,
        weights: Vec<f64>,
    ) -> MotionTemplate {
        debug_assert_eq!(values.len(), features.len() * weights.len());
        MotionTemplate {
            name,
            features,
            fps,
            values,
            weights,
        }
    }

    /// The template of a single clip: its boolean feature matrix as 0/1
    /// values over the matrix's features, every weight 1 (algorithms.md §7.1).
    pub fn from_feature_matrix(
        name: impl Into<String>,
        matrix: &FeatureMatrix,
    ) -> Result<MotionTemplate, TemplateError> {
        let features: Vec<u8> = matrix.feature_ids().collect();
        check_features(&features)?;
        if matrix.n_frames() == 0 {
            return Err(TemplateError::Invalid(
                "feature matrix has no frames".into(),
            ));
        }
        let values = bool_columns(matrix.rows(), &features);
        Ok(MotionTemplate {
            name: name.into(),
            features,
            fps: matrix.fps(),
            values,
            weights: vec![1.0; matrix.n_frames()],
        })
    }

    /// Class name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Renames the template.
    pub fn set_name(&mut self, name: impl Into<String>) {
        self.name = name.into();
    }

    /// Feature ids of the rows (Table 1 numbering).
    pub fn features(&self) -> &[u8] {
        &self.features
    }

    /// Number of features f (rows).
    pub fn n_features(&self) -> usize {
        self.features.len()
    }

    /// Number of columns K.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Length of the weight-expanded template that matching runs on
    /// ([`QuantizedTemplate::expanded`]: Σ max(1, round(w_k))), computed
    /// without expanding; saturates at `u64::MAX`. For size limits.
    pub fn expanded_len(&self) -> u64 {
        expanded_len(&self.weights)
    }

    /// `true` when the template has no columns (never for a validated one).
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Frame rate of the columns.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Column weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Column `k` (one value per feature, in [`MotionTemplate::features`] order),
    /// or `None` when `k ≥ len()`.
    pub fn column(&self, k: usize) -> Option<&[f64]> {
        let f = self.features.len();
        self.values.get(k * f..(k + 1) * f)
    }

    /// All values, column-major.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The value of feature `feature_id` at column `k`, or `None` when the
    /// template lacks the feature or the column.
    pub fn get(&self, feature_id: u8, k: usize) -> Option<f64> {
        let r = self.features.iter().position(|&id| id == feature_id)?;
        self.column(k).map(|c| c[r])
    }

    /// Sets the value of feature `feature_id` at column `k` (manual editing,
    /// seed §5.3: "an MT can easily be edited").
    pub fn set(&mut self, feature_id: u8, k: usize, value: f64) -> Result<(), TemplateError> {
        let r = self
            .features
            .iter()
            .position(|&id| id == feature_id)
            .ok_or_else(|| {
                TemplateError::Invalid(format!("template has no feature {feature_id}"))
            })?;
        if k >= self.len() {
            return Err(TemplateError::Invalid(format!(
                "column {k} is out of range (template has {} columns)",
                self.len()
            )));
        }
        check_value(k, feature_id, value)?;
        let f = self.features.len();
        self.values[k * f + r] = value;
        Ok(())
    }

    /// Sets the weight of column `k`.
    pub fn set_weight(&mut self, k: usize, weight: f64) -> Result<(), TemplateError> {
        if k >= self.len() {
            return Err(TemplateError::Invalid(format!(
                "column {k} is out of range (template has {} columns)",
                self.len()
            )));
        }
        check_weight(k, weight)?;
        self.weights[k] = weight;
        Ok(())
    }

    /// The template restricted to the given features (in the order given),
    /// seed §5.3 "restricted". Every id must be one of the template's.
    pub fn restrict(&self, feature_ids: &[u8]) -> Result<MotionTemplate, TemplateError> {
        check_features(feature_ids)?;
        let rows: Vec<usize> = feature_ids
            .iter()
            .map(|&id| {
                self.features
                    .iter()
                    .position(|&x| x == id)
                    .ok_or_else(|| TemplateError::Invalid(format!("template has no feature {id}")))
            })
            .collect::<Result<_, _>>()?;
        let f = self.features.len();
        let mut values = Vec::with_capacity(rows.len() * self.len());
        for k in 0..self.len() {
            values.extend(rows.iter().map(|&r| self.values[k * f + r]));
        }
        Ok(MotionTemplate {
            name: self.name.clone(),
            features: feature_ids.to_vec(),
            fps: self.fps,
            values,
            weights: self.weights.clone(),
        })
    }

    /// Columns `range` (0-based, half-open) of the template.
    pub fn crop(&self, range: std::ops::Range<usize>) -> Result<MotionTemplate, TemplateError> {
        if range.start >= range.end || range.end > self.len() {
            return Err(TemplateError::Invalid(format!(
                "crop range {}..{} is empty or outside 0..{}",
                range.start,
                range.end,
                self.len()
            )));
        }
        let f = self.features.len();
        Ok(MotionTemplate {
            name: self.name.clone(),
            features: self.features.clone(),
            fps: self.fps,
            values: self.values[range.start * f..range.end * f].to_vec(),
            weights: self.weights[range].to_vec(),
        })
    }

    /// `self` followed in time by `other` (seed §5.3 "extended"): both need
    /// the same features in the same order and the same frame rate.
    pub fn concat(&self, other: &MotionTemplate) -> Result<MotionTemplate, TemplateError> {
        if self.features != other.features {
            return Err(TemplateError::Invalid(format!(
                "cannot concatenate \"{}\" and \"{}\": their features differ",
                self.name, other.name
            )));
        }
        if self.fps != other.fps {
            return Err(TemplateError::Invalid(format!(
                "cannot concatenate templates at {} and {} fps",
                self.fps, other.fps
            )));
        }
        let mut t = self.clone();
        t.values.extend_from_slice(&other.values);
        t.weights.extend_from_slice(&other.weights);
        Ok(t)
    }

    /// Combines two templates of the same length on the same time axis
    /// (seed §5.3 "combined with other MTs"), **our definition**: the result
    /// has the union of both feature sets (ascending ids); a feature that only
    /// one template has keeps its row; a feature both have gets the mean of
    /// the two rows; the weights are the means of the two weight vectors.
    ///
    /// The intended use is joining templates learnt on different feature
    /// sets (say an upper-body and a lower-body MT) from the same aligned
    /// clips. Templates of different lengths are refused; crop or relearn first.
    pub fn combine(&self, other: &MotionTemplate) -> Result<MotionTemplate, TemplateError> {
        if self.len() != other.len() {
            return Err(TemplateError::Invalid(format!(
                "cannot combine \"{}\" ({} columns) and \"{}\" ({} columns): lengths differ",
                self.name,
                self.len(),
                other.name,
                other.len()
            )));
        }
        if self.fps != other.fps {
            return Err(TemplateError::Invalid(format!(
                "cannot combine templates at {} and {} fps",
                self.fps, other.fps
            )));
        }
        let mut ids: Vec<u8> = self.features.clone();
        ids.extend(
            other
                .features
                .iter()
                .filter(|id| !self.features.contains(id)),
        );
        ids.sort_unstable();
        let (fa, fb) = (self.n_features(), other.n_features());
        let mut values = Vec::with_capacity(ids.len() * self.len());
        for k in 0..self.len() {
            for &id in &ids {
                let a = self.features.iter().position(|&x| x == id);
                let b = other.features.iter().position(|&x| x == id);
                values.push(match (a, b) {
                    (Some(a), Some(b)) => {
                        (self.values[k * fa + a] + other.values[k * fb + b]) / 2.0
                    }
                    (Some(a), None) => self.values[k * fa + a],
                    (None, Some(b)) => other.values[k * fb + b],
                    (None, None) => unreachable!("id comes from one of the two"),
                });
            }
        }
        let weights = self
            .weights
            .iter()
            .zip(&other.weights)
            .map(|(a, b)| (a + b) / 2.0)
            .collect();
        Ok(MotionTemplate {
            name: self.name.clone(),
            features: ids,
            fps: self.fps,
            values,
            weights,
        })
    }

    /// The quantised MT with threshold δ (algorithms.md §7.3, seed §5.4):
    /// entries ≤ δ → 0, entries ≥ 1 − δ → 1, the rest → 0.5 ("gray").
    pub fn quantize(&self, delta: f64) -> QuantizedTemplate {
        let f = self.features.len();
        let mut ones = Vec::with_capacity(self.len());
        let mut care = Vec::with_capacity(self.len());
        for k in 0..self.len() {
            let (mut o, mut c) = (0u64, 0u64);
            for (r, &id) in self.features.iter().enumerate() {
                let bit = 1u64 << (id - 1);
                match quantize_value(self.values[k * f + r], delta) {
                    Quantized::Zero => c |= bit,
                    Quantized::One => {
                        c |= bit;
                        o |= bit
                    }
                    Quantized::Gray => {}
                }
            }
            ones.push(o);
            care.push(c);
        }
        QuantizedTemplate {
            name: self.name.clone(),
            features: self.features.clone(),
            fps: self.fps,
            ones,
            care,
            weights: self.weights.clone(),
        }
    }

    /// The JSON form ([`TemplateJson`]).
    pub fn to_json(&self) -> TemplateJson {
        TemplateJson {
            name: self.name.clone(),
            features: self.features.clone(),
            fps: self.fps,
            matrix: (0..self.len())
                .map(|k| self.column(k).expect("k < len").to_vec())
                .collect(),
            weights: self.weights.clone(),
            calibration: None,
        }
    }

    /// The JSON text of [`MotionTemplate::to_json`] (pretty-printed).
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&self.to_json()).expect("template serialises")
    }

    /// Parses and validates the JSON form; never panics on bad input.
    pub fn from_json_str(text: &str) -> Result<MotionTemplate, TemplateError> {
        let j: TemplateJson =
            serde_json::from_str(text).map_err(|e| TemplateError::Json(e.to_string()))?;
        MotionTemplate::try_from(j)
    }
}

impl TryFrom<TemplateJson> for MotionTemplate {
    type Error = TemplateError;
    fn try_from(j: TemplateJson) -> Result<MotionTemplate, TemplateError> {
        MotionTemplate::new(j.name, j.features, j.fps, j.matrix, j.weights)
    }
}

/// The 0/1 values of boolean rows over `features`, column-major.
pub(crate) fn bool_columns(rows: &[u64], features: &[u8]) -> Vec<f64> {
    let mut values = Vec::with_capacity(rows.len() * features.len());
    for &row in rows {
        values.extend(features.iter().map(|&id| ((row >> (id - 1)) & 1) as f64));
    }
    values
}

/// One quantised MT entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantized {
    /// Consistently off (value ≤ δ).
    Zero,
    /// Consistently on (value ≥ 1 − δ).
    One,
    /// Inconsistent, "don't care" (0.5).
    Gray,
}

impl Quantized {
    /// The numeric value: 0, 1 or 0.5.
    pub fn value(self) -> f64 {
        match self {
            Quantized::Zero => 0.0,
            Quantized::One => 1.0,
            Quantized::Gray => 0.5,
        }
    }
}

/// Quantises one MT entry with δ (algorithms.md §7.3): ≤ δ → 0, ≥ 1 − δ → 1,
/// else gray. For δ ≥ 0.5 the toolbox's order of assignment makes "≤ δ" win,
/// and so does this function.
pub fn quantize_value(v: f64, delta: f64) -> Quantized {
    if v <= delta {
        Quantized::Zero
    } else if v >= 1.0 - delta {
        Quantized::One
    } else {
        Quantized::Gray
    }
}

/// A quantised MT (seed §5.4): per column a ones mask (bits of the features
/// that are 1), a care mask (bits of the consistent, non-gray features) and
/// the column weight. Bits are feature-matrix bits (bit id − 1 = Fid), so a
/// column compares with a [`FeatureMatrix`] row by `(ones ^ row) & care`.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantizedTemplate {
    name: String,
    features: Vec<u8>,
    fps: f64,
    ones: Vec<u64>,
    care: Vec<u64>,
    weights: Vec<f64>,
}

impl QuantizedTemplate {
    /// A quantised template from masks; `ones` must lie inside `care`, and
    /// `care` inside the features' bits.
    pub fn from_masks(
        name: impl Into<String>,
        features: Vec<u8>,
        ones: Vec<u64>,
        care: Vec<u64>,
        weights: Vec<f64>,
    ) -> Result<QuantizedTemplate, TemplateError> {
        check_features(&features)?;
        let all = features.iter().fold(0u64, |m, &id| m | 1 << (id - 1));
        if ones.len() != care.len() || care.len() != weights.len() || care.is_empty() {
            return Err(TemplateError::Invalid(format!(
                "{} ones masks, {} care masks and {} weights: expected the same number ≥ 1",
                ones.len(),
                care.len(),
                weights.len()
            )));
        }
        for k in 0..care.len() {
            if ones[k] & !care[k] != 0 || care[k] & !all != 0 {
                return Err(TemplateError::Invalid(format!(
                    "column {k}: masks use bits outside the template's features"
                )));
            }
            check_weight(k, weights[k])?;
        }
        Ok(QuantizedTemplate {
            name: name.into(),
            features,
            fps: TEMPLATE_FPS,
            ones,
            care,
            weights,
        })
    }

    /// Class name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Feature ids.
    pub fn features(&self) -> &[u8] {
        &self.features
    }

    /// Frame rate of the columns.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Number of columns K.
    pub fn len(&self) -> usize {
        self.care.len()
    }

    /// [`QuantizedTemplate::expanded`]'s length, without expanding.
    pub fn expanded_len(&self) -> u64 {
        expanded_len(&self.weights)
    }

    /// `true` when there are no columns.
    pub fn is_empty(&self) -> bool {
        self.care.is_empty()
    }

    /// Per column: bits of the features quantised to 1.
    pub fn ones(&self) -> &[u64] {
        &self.ones
    }

    /// Per column: bits of the consistent (non-gray) features.
    pub fn care(&self) -> &[u64] {
        &self.care
    }

    /// Column weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Entry of feature `feature_id` at column `k`.
    pub fn get(&self, feature_id: u8, k: usize) -> Option<Quantized> {
        if !self.features.contains(&feature_id) || k >= self.len() {
            return None;
        }
        let bit = 1u64 << (feature_id - 1);
        Some(if self.care[k] & bit == 0 {
            Quantized::Gray
        } else if self.ones[k] & bit != 0 {
            Quantized::One
        } else {
            Quantized::Zero
        })
    }

    /// The values 0 / 0.5 / 1 as a real template (weights kept).
    pub fn to_template(&self) -> MotionTemplate {
        let mut values = Vec::with_capacity(self.len() * self.features.len());
        for k in 0..self.len() {
            for &id in &self.features {
                values.push(self.get(id, k).expect("valid").value());
            }
        }
        MotionTemplate::from_parts(
            self.name.clone(),
            self.features.clone(),
            self.fps,
            values,
            self.weights.clone(),
        )
    }

    /// Expands the template by its weights (algorithms.md §7.2.4 "expand",
    /// applied before matching, §7.4): column k is repeated
    /// max(1, round(w_k)) times, each copy with weight w_k / round(w_k).
    pub fn expanded(&self) -> QuantizedTemplate {
        let mut t = QuantizedTemplate {
            name: self.name.clone(),
            features: self.features.clone(),
            fps: self.fps,
            ones: Vec::with_capacity(self.len()),
            care: Vec::with_capacity(self.len()),
            weights: Vec::with_capacity(self.len()),
        };
        for k in 0..self.len() {
            let r = round_half_away(self.weights[k]).max(1.0);
            let w = self.weights[k] / r;
            for _ in 0..r as usize {
                t.ones.push(self.ones[k]);
                t.care.push(self.care[k]);
                t.weights.push(w);
            }
        }
        t
    }
}

/// Σ max(1, round(w)) over `weights`, saturating.
fn expanded_len(weights: &[f64]) -> u64 {
    weights.iter().fold(0u64, |a, &w| {
        // `as` saturates: a huge or infinite weight gives u64::MAX
        a.saturating_add(round_half_away(w).max(1.0) as u64)
    })
}

/// MATLAB's `round`: halves away from zero (Rust's `f64::round` does the same).
#[inline]
pub(crate) fn round_half_away(x: f64) -> f64 {
    x.round()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expanded_len_is_the_length_of_the_expanded_template() {
        let t = MotionTemplate::new(
            "t",
            vec![1, 2],
            30.0,
            vec![vec![0.0, 1.0]; 6],
            vec![0.2, 0.5, 1.49, 1.5, 2.5, 7.0],
        )
        .unwrap();
        let q = t.quantize(0.1);
        assert_eq!(q.expanded().len() as u64, q.expanded_len());
        assert_eq!(t.expanded_len(), 1 + 1 + 1 + 2 + 3 + 7);
        let mut huge = t.clone();
        huge.set_weight(0, 1e300).unwrap();
        assert_eq!(huge.expanded_len(), u64::MAX);
    }
}
