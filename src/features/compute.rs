//! Evaluating a [`FeatureSet`] on a motion: the real-valued quantities
//! ([`FeatureSet::compute_raw`]) and the boolean features after hysteresis
//! ([`FeatureSet::compute`]), both at the motion's native rate (algorithms.md §2–4).

use super::generic::{Positions, QuantityScratch};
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
    let mut scratch = QuantityScratch::default();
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
        self.compute_with_units(motion, &BodyUnits::measure(motion))
    }

    /// [`FeatureSet::compute`] with thresholds scaled by given body units
    /// instead of those of frame 0 (e.g. [`BodyUnits::mirrored`], or units
    /// measured once per actor).
    pub fn compute_with_units(
        &self,
        motion: &StandardTrajectories,
        units: &BodyUnits,
    ) -> FeatureMatrix {
        let pos = Positions::new(motion);
        let units = *units;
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

    /// [`FeatureSet::compute`] of a motion with gaps: `joints_known[t]` has
    /// bit [`crate::mocap::StandardJoint::index`] set when that joint was
    /// measured at frame `t` (one word per frame).
    ///
    /// The rule (issue 19): a feature is unknown at frame t when a joint its
    /// quantity reads ([`Quantity::joints`](super::Quantity::joints)) is
    /// unknown there — for a velocity quantity (window w frames,
    /// [`super::velocity::window_frames`]) anywhere in frames t − w ..= t + w,
    /// which holds every frame the §2 estimator reads at t. Hysteresis
    /// (§4) restarts at every unknown cell, as before frame 0: the first
    /// known frame after a gap is decided by the on-test alone, so a known
    /// cell never depends on the held positions of a gap. Unknown cells are
    /// 0 in the rows and clear in [`FeatureMatrix::known`]. With every joint
    /// known this is exactly [`FeatureSet::compute`].
    ///
    /// # Panics
    /// When `joints_known` has not one word per frame.
    pub fn compute_with_known(
        &self,
        motion: &StandardTrajectories,
        joints_known: &[u32],
    ) -> FeatureMatrix {
        let n = motion.n_frames();
        assert_eq!(joints_known.len(), n, "one known word per frame");
        let all = (1u32 << crate::mocap::StandardJoint::COUNT) - 1;
        if joints_known.iter().all(|&k| k & all == all) {
            return self.compute(motion);
        }
        let pos = Positions::new(motion);
        let units = BodyUnits::measure(motion);
        let mut rows = vec![0u64; n];
        let mut known = vec![0u64; n];
        let mut cell = vec![false; n];
        for_each_quantity(self, &pos, |def, values| {
            let need = def.quantity.joints().0;
            let w = def
                .quantity
                .window_ms()
                .map_or(0, |ms| super::velocity::window_frames(ms, motion.fps()));
            known_cells(joints_known, need, w, &mut cell);
            let scale = def.unit.scale(&units);
            let on = def.on.scaled(scale);
            let stay = def.stay.scaled(scale);
            let bit = 1u64 << (def.id - 1);
            let mut state = false;
            for t in 0..n {
                if !cell[t] {
                    state = false;
                    continue;
                }
                known[t] |= bit;
                state = if state {
                    stay.holds(values[t])
                } else {
                    on.holds(values[t])
                };
                if state {
                    rows[t] |= bit;
                }
            }
        });
        FeatureMatrix::from_rows(motion.fps(), rows, self.mask(), self.mirror_permutation())
            .with_known(known)
    }

    /// The features of a motion read by [`crate::mocap::load()`]: from its
    /// standard joints' `f64` positions, or, for C3D, with the markers'
    /// known bits ([`FeatureSet::compute_marker_joints`]).
    pub fn compute_loaded(&self, loaded: &crate::mocap::Loaded) -> FeatureMatrix {
        match loaded.markers() {
            Some(j) => self.compute_marker_joints(j),
            None => self.compute(loaded.standard()),
        }
    }

    /// The features of standard joints computed from C3D markers
    /// ([`FeatureSet::compute_with_known`] with their known bits).
    pub fn compute_marker_joints(&self, j: &crate::mocap::MarkerJoints) -> FeatureMatrix {
        let nj = crate::mocap::StandardJoint::COUNT;
        let words: Vec<u32> = j
            .known
            .chunks_exact(nj)
            .map(|k| {
                k.iter()
                    .enumerate()
                    .fold(0u32, |w, (i, &b)| w | (u32::from(b) << i))
            })
            .collect();
        self.compute_with_known(&j.trajectories, &words)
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

/// `out[t]`: every joint of `need` is known in frames t − w ..= t + w
/// (clamped to the motion). A sliding count of the frames lacking one.
fn known_cells(joints_known: &[u32], need: u32, w: usize, out: &mut [bool]) {
    let n = joints_known.len();
    let bad = |t: usize| usize::from(joints_known[t] & need != need);
    // frames lacking a joint in the window [lo, hi) as it slides
    let mut count = 0usize;
    let (mut lo, mut hi) = (0usize, 0usize);
    for (t, o) in out.iter_mut().enumerate().take(n) {
        let (a, b) = (t.saturating_sub(w), (t + w + 1).min(n));
        while hi < b {
            count += bad(hi);
            hi += 1;
        }
        while lo < a {
            count -= bad(lo);
            lo += 1;
        }
        *o = count == 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::generic::plane_normal;
    use crate::features::SubIndex;
    use crate::mocap::StandardJoint::{self, *};

    /// A hand-built standing pose (correction 5): facing +Z, left = +X, Y up,
    /// arms hanging, feet together, limbs straight; metres.
    fn standing() -> [[f32; 3]; 22] {
        let mut f = [[0.0f32; 3]; 22];
        let mut put = |j: StandardJoint, p: [f32; 3]| f[j.index()] = p;
        put(Root, [0.0, 1.0, 0.0]);
        put(LHip, [0.1, 0.95, 0.0]);
        put(RHip, [-0.1, 0.95, 0.0]);
        put(LKnee, [0.1, 0.5, 0.0]);
        put(RKnee, [-0.1, 0.5, 0.0]);
        put(LAnkle, [0.1, 0.08, 0.0]);
        put(RAnkle, [-0.1, 0.08, 0.0]);
        put(LToes, [0.1, 0.0, 0.15]);
        put(RToes, [-0.1, 0.0, 0.15]);
        put(Belly, [0.0, 1.15, 0.0]);
        put(Chest, [0.0, 1.35, 0.0]);
        put(Neck, [0.0, 1.5, 0.0]);
        put(Head, [0.0, 1.6, 0.0]);
        put(HeadTop, [0.0, 1.75, 0.0]);
        put(LShoulder, [0.2, 1.45, 0.0]);
        put(RShoulder, [-0.2, 1.45, 0.0]);
        put(LElbow, [0.2, 1.15, 0.0]);
        put(RElbow, [-0.2, 1.15, 0.0]);
        put(LWrist, [0.2, 0.88, 0.0]);
        put(RWrist, [-0.2, 0.88, 0.0]);
        put(LFingers, [0.2, 0.78, 0.0]);
        put(RFingers, [-0.2, 0.78, 0.0]);
        f
    }

    #[test]
    fn the_standard_set_is_table_1() {
        let set = FeatureSet::standard();
        assert_eq!(set.len(), 39);
        assert_eq!(set.mask(), (1u64 << 39) - 1);
        for s in SubIndex::ALL {
            assert_eq!(set.sub_index_mask(s), s.standard_mask(), "{s:?}");
        }
        assert_eq!(
            set.mirror_permutation(),
            crate::features::MirrorPermutation::standard()
        );
        assert_eq!(
            set.features().iter().map(|f| f.id).collect::<Vec<_>>(),
            (1..=39).collect::<Vec<_>>()
        );
    }

    #[test]
    fn plane_orientations_on_the_standing_pose() {
        let f = standing();
        let p = |j: StandardJoint| f[j.index()].map(|v| v as f64);
        let z = |n: [f64; 3]| {
            assert!(n[0].abs() < 1e-9 && n[1].abs() < 1e-9, "{n:?}");
            n[2].signum()
        };
        assert_eq!(
            z(plane_normal(p(Neck), p(RHip), p(LHip))),
            1.0,
            "F1 forward"
        );
        assert_eq!(
            z(plane_normal(p(Root), p(LHip), p(LAnkle))),
            -1.0,
            "F15 backward"
        );
        assert_eq!(
            z(plane_normal(p(Root), p(RAnkle), p(RHip))),
            -1.0,
            "F16 backward"
        );
        assert_eq!(
            z(plane_normal(p(LAnkle), p(Neck), p(RAnkle))),
            1.0,
            "F31 forward"
        );
        assert_eq!(
            z(plane_normal(p(RHip), p(LHip), p(Neck))),
            1.0,
            "F35 forward"
        );
    }

    #[test]
    fn all_quiet_on_a_still_standing_clip() {
        let clip = StandardTrajectories::from_frames(120.0, &vec![standing(); 60]);
        let m = FeatureSet::standard().compute(&clip);
        assert_eq!(m.n_frames(), 60);
        for t in 0..60 {
            assert_eq!(m.row(t), 0, "frame {t}: {:039b}", m.row(t));
        }
        let raw = FeatureSet::standard().compute_raw(&clip);
        assert_eq!(raw.get(0, 20), Some(180.0));
        assert_eq!(raw.get(0, 27), Some(180.0));
        assert_eq!(raw.get(30, 39), Some(0.0));
    }

    #[test]
    fn raising_the_right_wrist_above_the_neck_switches_f3() {
        // cl = ‖neck − chest‖ = 0.15: on at d ≥ 0.03, off only when d < 0.
        let ys = [
            0.88, 1.2, 1.45, 1.52, 1.54, 1.6, 1.52, 1.5, 1.49, 1.52, 1.54,
        ];
        let want = [0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 1];
        let frames: Vec<_> = ys
            .iter()
            .map(|&y| {
                let mut f = standing();
                f[RWrist.index()] = [-0.2, y, 0.0];
                f
            })
            .collect();
        let m = FeatureSet::standard().compute(&StandardTrajectories::from_frames(120.0, &frames));
        let got: Vec<u8> = (0..ys.len()).map(|t| m.get(t, 3) as u8).collect();
        assert_eq!(got, want);
        assert!(
            (0..ys.len()).all(|t| !m.get(t, 4)),
            "F4 (left hand) stays off"
        );
    }

    #[test]
    fn mirrored_quantities_of_left_right_pairs() {
        // pairs whose definitions are literal mirror images of each other
        let set = FeatureSet::standard();
        for (a, b) in [
            (3, 4),
            (5, 6),
            (7, 8),
            (11, 12),
            (13, 14),
            (17, 18),
            (20, 21),
            (25, 26),
            (27, 28),
            (29, 30),
            (33, 34),
        ] {
            let qa = &set.feature(a).unwrap().quantity;
            let qb = &set.feature(b).unwrap().quantity;
            assert_eq!(&qa.mirrored(), qb, "F{a} vs F{b}");
            assert_eq!(&qb.mirrored(), qa, "F{b} vs F{a}");
        }
    }

    /// A moving clip: the standing pose with every joint swinging on its
    /// own phase, so every quantity varies.
    fn moving(n: usize) -> Vec<[[f32; 3]; 22]> {
        (0..n)
            .map(|t| {
                let mut f = standing();
                for (j, p) in f.iter_mut().enumerate() {
                    let a = t as f32 * 0.07 + j as f32;
                    p[0] += 0.15 * a.sin();
                    p[1] += 0.1 * (1.3 * a).cos();
                    p[2] += 0.2 * (0.7 * a).sin();
                }
                f
            })
            .collect()
    }

    /// `Quantity::joints` against perturbation: a joint belongs to a
    /// feature's set exactly when moving it (jittered, frozen, or dropped far
    /// below the others) changes the feature's quantity somewhere.
    #[test]
    fn the_joints_of_each_feature_are_those_that_change_it() {
        let set = FeatureSet::standard();
        let base = moving(40);
        let raw0 = set.compute_raw(&StandardTrajectories::from_frames(120.0, &base));
        let mut changes = [0u32; 40];
        for j in StandardJoint::ALL {
            let perturbed: [Vec<[[f32; 3]; 22]>; 3] = [
                base.iter()
                    .enumerate()
                    .map(|(t, f)| {
                        let mut f = *f;
                        f[j.index()][0] += 0.3 * (t as f32 * 1.7).sin();
                        f[j.index()][2] += 0.3 * (t as f32 * 0.9).cos();
                        f
                    })
                    .collect(),
                base.iter()
                    .map(|f| {
                        let mut f = *f;
                        f[j.index()] = base[0][j.index()];
                        f
                    })
                    .collect(),
                base.iter()
                    .map(|f| {
                        let mut f = *f;
                        f[j.index()][1] -= 5.0;
                        f
                    })
                    .collect(),
            ];
            for p in &perturbed {
                let raw = set.compute_raw(&StandardTrajectories::from_frames(120.0, p));
                for id in 1..=39u8 {
                    let (a, b) = (raw0.column(id).unwrap(), raw.column(id).unwrap());
                    if a.iter().zip(b).any(|(x, y)| x.to_bits() != y.to_bits()) {
                        changes[id as usize] |= 1 << j.index();
                    }
                }
            }
        }
        for def in set.features() {
            assert_eq!(
                def.quantity.joints().0,
                changes[def.id as usize],
                "F{}: {:022b} vs {:022b}",
                def.id,
                def.quantity.joints().0,
                changes[def.id as usize]
            );
        }
    }

    /// The known rule, brute force: a cell is known when every joint of
    /// its feature is known at the frame, or for a velocity feature over
    /// the whole window around it; known cells after a gap restart the
    /// hysteresis, so they equal the features of the known stretch alone
    /// when it is at the start.
    #[test]
    fn unknown_joints_make_exactly_the_rule_s_cells_unknown() {
        let set = FeatureSet::standard();
        let n = 90;
        let clip = StandardTrajectories::from_frames(120.0, &moving(n));
        let all = (1u32 << 22) - 1;
        assert_eq!(
            set.compute_with_known(&clip, &vec![all; n]),
            set.compute(&clip),
            "all known is compute"
        );
        let mut known = vec![all; n];
        let mut seed = 7u64;
        for _ in 0..12 {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let j = (seed >> 33) as usize % 22;
            let t0 = (seed >> 13) as usize % n;
            let len = 1 + (seed >> 50) as usize % 6;
            for k in known.iter_mut().skip(t0).take(len) {
                *k &= !(1 << j);
            }
        }
        let m = set.compute_with_known(&clip, &known);
        let full = set.compute(&clip);
        assert!(m.n_unknown() > 0);
        for def in set.features() {
            let need = def.quantity.joints().0;
            let w = def
                .quantity
                .window_ms()
                .map_or(0, |ms| crate::features::velocity::window_frames(ms, 120.0));
            let bit = 1u64 << (def.id - 1);
            for t in 0..n {
                let lo = t.saturating_sub(w);
                let hi = (t + w).min(n - 1);
                let want = (lo..=hi).all(|u| known[u] & need == need);
                assert_eq!(m.known_row(t) & bit != 0, want, "F{} frame {t}", def.id);
                if !want {
                    assert_eq!(m.row(t) & bit, 0, "an unknown cell is 0");
                }
            }
            // Known from frame 0 to the first unknown cell: as without gaps.
            let first = (0..n).find(|&t| m.known_row(t) & bit == 0).unwrap_or(n);
            for t in 0..first {
                assert_eq!(m.row(t) & bit, full.row(t) & bit, "F{} frame {t}", def.id);
            }
        }
    }

    #[test]
    fn shared_quantities_and_raw_columns() {
        let clip = StandardTrajectories::from_frames(120.0, &vec![standing(); 3]);
        let raw = FeatureSet::standard().compute_raw(&clip);
        assert_eq!(raw.column(35), raw.column(36));
        assert_eq!(raw.ids().len(), 39);
        assert_eq!(raw.column(40), None);
        let empty = StandardTrajectories::from_frames(120.0, &[]);
        assert_eq!(FeatureSet::standard().compute(&empty).n_frames(), 0);
    }
}
