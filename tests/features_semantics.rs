//! The 39 features on real motions (issue 3, item 8): symmetry and
//! invariance laws, and what the features should say about labelled HDM05
//! clips (read algorithms.md corrections 4–8 first).
//!
//! Data: `RELMO_DATA_DIR` (default `<manifest>/../shared/data`). Missing
//! data: a notice and a pass, unless `CI=true`.

mod common;

use std::path::Path;

use relmo::features::{BodyUnits, FeatureMatrix, FeatureSet};
use relmo::mocap::StandardTrajectories;

/// A named rigid or similarity transform of positions.
type Transform = Box<dyn Fn([f32; 3]) -> [f32; 3]>;

/// The AMC and BVH motions of `labels.csv` whose path starts with `prefix`,
/// loaded (AMC at the labelled rate), sorted by path.
fn motions(data: &Path, prefix: &str) -> Vec<(String, StandardTrajectories)> {
    let mut out = Vec::new();
    for row in relmo::corpus::read(&data.join("labels.csv")).unwrap() {
        if !row.rel.starts_with(prefix) || !row.is_skeletal_motion() {
            continue;
        }
        let m = relmo::mocap::io::load_standard_with(
            &row.path,
            row.skeleton.as_deref(),
            &row.load_options(),
        )
        .unwrap_or_else(|e| panic!("{}: {e}", row.rel));
        out.push((row.rel, m));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(!out.is_empty(), "no motion under {prefix}");
    out
}

fn features(m: &StandardTrajectories) -> FeatureMatrix {
    FeatureSet::standard().compute(m)
}

/// Maximal runs `(first, last)` of frames where feature `id` is on.
fn runs(m: &FeatureMatrix, id: u8) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for t in 0..=m.n_frames() {
        let on = t < m.n_frames() && m.get(t, id);
        match (on, start) {
            (true, None) => start = Some(t),
            (false, Some(s)) => {
                out.push((s, t - 1));
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// Compares two feature matrices bit for bit, allowing a difference at frame
/// t only where `want` switches within one frame of t (t−1 → t or t → t+1).
/// Returns a description of every other difference.
fn differences_beyond_switching_slack(
    label: &str,
    got: &FeatureMatrix,
    want: &FeatureMatrix,
) -> Vec<String> {
    differences_in(label, got, want, 1..=39)
}

fn differences_in(
    label: &str,
    got: &FeatureMatrix,
    want: &FeatureMatrix,
    ids: impl IntoIterator<Item = u8>,
) -> Vec<String> {
    assert_eq!(got.n_frames(), want.n_frames(), "{label}");
    let n = want.n_frames();
    let mut bad = Vec::new();
    let mut slack_used = 0;
    for id in ids {
        for t in 0..n {
            if got.get(t, id) == want.get(t, id) {
                continue;
            }
            let switch_before = t > 0 && want.get(t - 1, id) != want.get(t, id);
            let switch_after = t + 1 < n && want.get(t + 1, id) != want.get(t, id);
            if switch_before || switch_after {
                slack_used += 1;
            } else {
                bad.push(format!(
                    "{label}: F{id} frame {t}: got {} want {}",
                    got.get(t, id),
                    want.get(t, id)
                ));
            }
        }
    }
    if slack_used > 0 {
        eprintln!("{label}: {slack_used} differences at switching points (allowed)");
    }
    bad
}

/// One clip of every HDM05 class in the corpus, a CMU walk and a BVH walk.
const LAW_CLIPS: [&str; 13] = [
    "hdm05/depositFloorR/HDM_bd_depositFloorR_001_120.amc",
    "hdm05/elbowToKnee1RepsLelbowStart/HDM_bd_elbowToKnee1RepsLelbowStart_001_120.amc",
    "hdm05/grabHighR/HDM_bd_grabHighR_001_120.amc",
    "hdm05/hopBothLegs1hops/HDM_bd_hopBothLegs1hops_001_120.amc",
    "hdm05/jogLeftCircle4StepsRstart/HDM_bd_jogLeftCircle4StepsRstart_001_120.amc",
    "hdm05/kickLFront1Reps/HDM_bd_kickLFront1Reps_001_120.amc",
    "hdm05/lieDownFloor/HDM_bd_lieDownFloor_001_120.amc",
    "hdm05/rotateArmsBothBackward1Reps/HDM_bd_rotateArmsBothBackward1Reps_001_120.amc",
    "hdm05/sneak2StepsLStart/HDM_bd_sneak2StepsLStart_001_120.amc",
    "hdm05/squat1Reps/HDM_bd_squat1Reps_001_120.amc",
    "hdm05/throwBasketball/HDM_bd_throwBasketball_001_120.amc",
    "cmu/02_walk/02_01.amc",
    "bvh/bandai-namco-1/dataset-1_walk_normal_001.bvh",
];

fn law_clips(data: &Path) -> Vec<(String, StandardTrajectories)> {
    LAW_CLIPS
        .iter()
        .flat_map(|p| motions(data, p).into_iter().filter(move |(q, _)| q == p))
        .collect()
}

#[test]
fn mirroring_a_motion_permutes_its_features() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = FeatureSet::standard();
    let mut bad = Vec::new();
    for (name, m) in law_clips(&data) {
        let units = BodyUnits::measure(&m);
        let want = set.compute_with_units(&m, &units).mirrored();
        // hl is the *right* humerus and hlL the left one: measured on the
        // mirror image they swap, which moves every hl threshold by the arms'
        // length difference. The mirror law holds with the original's units.
        let got = set.compute_with_units(&m.mirrored(), &units);
        let mu = BodyUnits::measure(&m.mirrored());
        assert!(
            (mu.hl - units.mirrored().hl).abs() < 1e-9 * units.hl,
            "{name}"
        );
        bad.extend(differences_in(&name, &got, &want, 3..=39));
        // F1/F2 are not exactly mirror-symmetric *by definition* (§3, the
        // toolbox's): both measure the wrist relative to lhip, so the mirror
        // of F1 measures relative to rhip, and they differ by the hips'
        // relative velocity along the forward normal (pelvis yaw). They must
        // still agree on most frames.
        for id in [1u8, 2] {
            let agree = (0..got.n_frames())
                .filter(|&t| got.get(t, id) == want.get(t, id))
                .count();
            let frac = agree as f64 / got.n_frames() as f64;
            eprintln!("{name}: F{id} mirror agreement {:.1} %", 100.0 * frac);
            if frac < 0.85 {
                bad.push(format!(
                    "{name}: F{id} agrees with its mirror on only {:.1} % of frames",
                    100.0 * frac
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} differences:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn rotating_about_y_translating_and_scaling_leave_features_unchanged() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mut bad = Vec::new();
    for (name, m) in law_clips(&data) {
        let want = features(&m);
        let (s, c) = (0.7f64.sin(), 0.7f64.cos());
        let transforms: [(&str, Transform); 4] = [
            (
                "rotate 0.7 rad about y",
                Box::new(move |[x, y, z]| {
                    let (x, z) = (x as f64, z as f64);
                    [(c * x + s * z) as f32, y, (-s * x + c * z) as f32]
                }),
            ),
            (
                "translate",
                Box::new(|[x, y, z]| [x + 3.25, y + 0.5, z - 2.0]),
            ),
            (
                "scale 2.54",
                Box::new(|[x, y, z]| [x * 2.54, y * 2.54, z * 2.54]),
            ),
            (
                "rotate 2 rad, translate, scale 0.5",
                Box::new(|[x, y, z]| {
                    let (s, c) = (2f64.sin(), 2f64.cos());
                    let (x, z) = (x as f64, z as f64);
                    [
                        ((c * x + s * z) * 0.5 - 1.0) as f32,
                        y * 0.5 + 0.25,
                        ((-s * x + c * z) * 0.5 + 4.0) as f32,
                    ]
                }),
            ),
        ];
        for (what, f) in &transforms {
            let mut moved = m.clone();
            moved.map_positions(f);
            bad.extend(differences_beyond_switching_slack(
                &format!("{name} ({what})"),
                &features(&moved),
                &want,
            ));
        }
    }
    assert!(
        bad.is_empty(),
        "{} differences:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn knees_are_bent_mid_squat() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/squat1Reps/") {
        let f = features(&m);
        let mid = f.n_frames() / 2;
        assert!(
            f.get(mid, 20) && f.get(mid, 21),
            "{name}: F20/F21 off at frame {mid}"
        );
        // standing at the start (correction 7: standing knees of 140–150° are not "bent")
        assert!(
            !f.get(0, 20) && !f.get(0, 21),
            "{name}: knees bent at frame 0"
        );
        // correction 6: the arms are held forward for the whole clip
        assert!(
            (0..f.n_frames()).all(|t| f.get(t, 27) && f.get(t, 28)),
            "{name}: F27/F28 not always on"
        );
    }
}

#[test]
fn left_front_kick_raises_the_left_foot_only() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/kickLFront1Reps/") {
        let f = features(&m);
        assert_eq!(
            runs(&f, 18).len(),
            1,
            "{name}: F18 should switch on exactly once"
        );
        assert!(
            runs(&f, 17).is_empty(),
            "{name}: F17 should never switch on"
        );
    }
}

#[test]
fn a_two_footed_hop_raises_neither_foot() {
    // correction 4: F17/F18 measure the toes against the lowest joint
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/hopBothLegs1hops/") {
        let f = features(&m);
        assert!(
            runs(&f, 17).is_empty() && runs(&f, 18).is_empty(),
            "{name}: F17/F18 on in a two-footed hop"
        );
        assert!(
            !runs(&f, 39).is_empty(),
            "{name}: the root should be fast (F39) somewhere"
        );
    }
}

#[test]
fn both_hands_above_the_neck_while_rotating_the_arms() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/rotateArmsBothBackward1Reps/") {
        let f = features(&m);
        assert!(
            (0..f.n_frames()).any(|t| f.get(t, 3) && f.get(t, 4)),
            "{name}: never F3 and F4 together"
        );
    }
}

#[test]
fn feet_alternate_behind_each_other_while_jogging() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/jogLeftCircle4StepsRstart/") {
        let f = features(&m);
        assert!(
            (0..f.n_frames()).all(|t| !(f.get(t, 15) && f.get(t, 16))),
            "{name}: F15 and F16 on together"
        );
        let mut starts: Vec<(usize, u8)> = runs(&f, 15).into_iter().map(|r| (r.0, 15)).collect();
        starts.extend(runs(&f, 16).into_iter().map(|r| (r.0, 16)));
        starts.sort();
        assert!(
            starts.len() >= 4,
            "{name}: only {} F15/F16 runs",
            starts.len()
        );
        assert!(
            starts.windows(2).all(|w| w[0].1 != w[1].1),
            "{name}: F15/F16 do not alternate: {starts:?}"
        );
    }
}

#[test]
fn lying_on_the_floor_at_the_end_of_lie_down() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/lieDownFloor/") {
        let f = features(&m);
        let last = f.n_frames() - 1;
        assert!(
            f.get(last, 32),
            "{name}: spine not horizontal (F32) at the end"
        );
        assert!(
            f.get(last, 37),
            "{name}: Y-extent not small (F37) at the end"
        );
        assert!(
            !f.get(0, 32) && !f.get(0, 37),
            "{name}: lying already at frame 0"
        );
    }
}

#[test]
fn grabbing_high_with_the_right_hand() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/grabHighR/") {
        let f = features(&m);
        assert!(
            !runs(&f, 3).is_empty(),
            "{name}: right hand never above the neck (F3)"
        );
        assert!(
            runs(&f, 4).is_empty(),
            "{name}: left hand above the neck (F4)"
        );
        assert!(
            !runs(&f, 5).is_empty(),
            "{name}: right hand never moving up (F5)"
        );
        assert!(runs(&f, 6).is_empty(), "{name}: left hand moving up (F6)");
    }
}

#[test]
fn depositing_on_the_floor_lowers_the_right_hand_and_bends_the_knees() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/depositFloorR/") {
        let f = features(&m);
        assert!(
            !runs(&f, 33).is_empty(),
            "{name}: right hand never lowered (F33)"
        );
        assert!(
            !runs(&f, 20).is_empty() || !runs(&f, 21).is_empty(),
            "{name}: no knee ever bent"
        );
        assert!(!f.get(0, 33), "{name}: right hand lowered at frame 0");
    }
}

#[test]
fn left_elbow_to_right_knee_rotates_the_shoulders_right() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/elbowToKnee1RepsLelbowStart/") {
        let f = features(&m);
        assert!(
            !runs(&f, 8).is_empty(),
            "{name}: left elbow never bent (F8)"
        );
        assert!(
            !runs(&f, 35).is_empty(),
            "{name}: shoulders never rotated right (F35)"
        );
        assert!(
            runs(&f, 36).is_empty(),
            "{name}: shoulders rotated left (F36)"
        );
    }
}

#[test]
fn decimation_to_30_hz_keeps_every_fourth_row() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for (name, m) in motions(&data, "hdm05/squat1Reps/HDM_bd") {
        let f = features(&m);
        let d = f.decimate_to(30.0);
        assert_eq!(d.fps(), 30.0, "{name}");
        assert_eq!(d.n_frames(), f.n_frames().div_ceil(4));
        for (i, row) in d.iter().enumerate() {
            assert_eq!(row, f.row(4 * i));
        }
    }
}
