//! Evaluating a [`FeatureSet`] on a motion: the real-valued quantities
//! ([`FeatureSet::compute_raw`]) and the boolean features after hysteresis
//! ([`FeatureSet::compute`]), both at the motion's native rate (algorithms.md §2–4).

use super::generic::{Positions, Scratch};
use super::hysteresis;
use super::matrix::FeatureMatrix;
use super::set::{FeatureDef, FeatureSet};
use super::units::BodyUnits;
use crate::mocap::StandardTrajectories;

/// The real-valued quantity behind each feature, per frame, in the motion's
/// own units (lengths, degrees, lengths per second) — the `--raw` output.
/// For F25/F26 it is min(toe speed, ankle speed); F36 repeats F35's quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFeatures {
    fps: f64,
    n_frames: usize,
    ids: Vec<u8>,
    /// Feature-major: `values[k * n_frames + t]` for the k-th feature of `ids`.
    values: Vec<f64>,
    units: BodyUnits,
}

impl RawFeatures {
    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Frame rate.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The feature ids, ascending (the column order).
    pub fn ids(&self) -> &[u8] {
        &self.ids
    }

    /// The body units the thresholds were scaled with (frame 0, §1.3).
    pub fn body_units(&self) -> &BodyUnits {
        &self.units
    }

    /// All frames of feature `id`, or `None` when the set has no such feature.
    pub fn column(&self, id: u8) -> Option<&[f64]> {
        let k = self.ids.iter().position(|&i| i == id)?;
        Some(&self.values[k * self.n_frames..(k + 1) * self.n_frames])
    }

    /// Feature `id` at frame `t` (`None` for an unknown id or frame).
    pub fn get(&self, t: usize, id: u8) -> Option<f64> {
        self.column(id)?.get(t).copied()
    }
}

/// Evaluates every feature of `set`, calling `each(def, values)` in id order
/// with the quantity over all frames. The buffer is reused across features;
/// a feature whose quantity equals the previous one's (F36 after F35) reuses it.
fn for_each_quantity(set: &FeatureSet, pos: &Positions, mut each: impl FnMut(&FeatureDef, &[f64])) {
    let mut scratch = Scratch::default();
    let mut buf = vec![0.0; pos.n_frames()];
    let mut prev: Option<&FeatureDef> = None;
    for def in set.features() {
        if prev.is_none_or(|p| p.quantity != def.quantity) {
            def.quantity.evaluate(pos, &mut scratch, &mut buf);
        }
        each(def, &buf);
        prev = Some(def);
    }
}

impl FeatureSet {
    /// The boolean features of `motion` after hysteresis (§4), at its native
    /// rate: bit id − 1 of row t is feature `id` at frame t. Thresholds are
    /// scaled by the body units of frame 0 (§1.3). Deterministic: fixed
    /// evaluation order, `f64` throughout, no fast-math.
    pub fn compute(&self, motion: &StandardTrajectories) -> FeatureMatrix {
        let pos = Positions::new(motion);
        let units = BodyUnits::measure(motion);
        let mut rows = vec![0u64; pos.n_frames()];
        for_each_quantity(self, &pos, |def, values| {
            let scale = def.unit.scale(&units);
            let on = def.on.scaled(scale);
            let stay = def.stay.scaled(scale);
            let bit = 1u64 << (def.id - 1);
            hysteresis::run(values, on, stay, |t, s| {
                if s {
                    rows[t] |= bit;
                }
            });
        });
        FeatureMatrix::from_rows(motion.fps(), rows, self.mask(), self.mirror_permutation())
    }

    /// The real-valued quantity of every feature of `motion`, per frame
    /// (before thresholds and hysteresis).
    pub fn compute_raw(&self, motion: &StandardTrajectories) -> RawFeatures {
        let pos = Positions::new(motion);
        let n = pos.n_frames();
        let mut values = Vec::with_capacity(n * self.len());
        let mut ids = Vec::with_capacity(self.len());
        for_each_quantity(self, &pos, |def, v| {
            ids.push(def.id);
            values.extend_from_slice(v);
        });
        RawFeatures {
            fps: motion.fps(),
            n_frames: n,
            ids,
            values,
            units: BodyUnits::measure(motion),
        }
    }

    /// The on and stay tests of feature `id` in the motion's own units
    /// (thresholds × body unit), for reports that compare raw values with thresholds.
    pub fn scaled_tests(
        &self,
        id: u8,
        units: &BodyUnits,
    ) -> Option<(hysteresis::Test, hysteresis::Test)> {
        let def = self.feature(id)?;
        let s = def.unit.scale(units);
        Some((def.on.scaled(s), def.stay.scaled(s)))
    }
}
