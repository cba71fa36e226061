//! The acceptance test for C3D: virtual Plug-in Gait markers,
//! attached rigidly to the bones of the shared HDM05 and CMU AMC clips,
//! written as C3D (Intel float, DEC integer, SGI float in turn), read back
//! through the shipped `plug-in-gait` marker map, give the same 39 features
//! as the clip's own joints on at least 97 % of frame × feature cells; and
//! with 5 % of the marker samples knocked out in gaps of 1–60 frames, a
//! joint is unknown exactly where a marker its rule names is missing, a
//! feature exactly where a joint it reads is (issue 19, item 3), and the
//! known cells agree as well.
//!
//! Marker placements (offsets in metres in a bone's rest frame, the
//! CMU/HDM05 T-pose: left +x, up +y, forward +z, carried by the bone's
//! world rotation from forward kinematics): from the Plug-in Gait marker
//! descriptions (Vicon, "Plug-in Gait Reference Guide") at typical adult
//! sizes; the pelvis markers from the hip joint centres by inverting Bell,
//! Pedersen & Brand (1990). The sizes are ours and were chosen before the
//! test ran, not fitted to it.

mod common;

use glam::{DQuat, DVec3};

use relmo::features::FeatureSet;
use relmo::mocap::c3d::write::{write_c3d, WriteOptions};
use relmo::mocap::c3d::{MarkerMotion, Processor};
use relmo::mocap::kinematics::pose_rotations;
use relmo::mocap::load::{load_c3d, standard_trajectories, C3dOptions, LoadOptions, Source};
use relmo::mocap::{io, MarkerJoints, MarkerMap, Motion, StandardJoint};

/// Where a marker sits: (label, bone, f, offset): on `bone`, at `f` of the
/// way from its start to its end, plus `offset` (rest frame, metres).
/// `"pelvis"` is the root with the anchor at the hip centres' midpoint and
/// offsets in units of the inter-ASIS distance.
type Place = (&'static str, &'static str, f64, [f64; 3]);

const LEFT: &[Place] = &[
    // Bell et al.: ASIS midpoint = HJC midpoint + 30 % IAD up + 14 % IAD forward; ASIS ±50 % IAD.
    ("LASI", "pelvis", 0.0, [0.5, 0.30, 0.14]),
    // PSIS (ours): 20 % IAD from the midline, a little higher, 65 % IAD behind the ASIS.
    ("LPSI", "pelvis", 0.0, [0.2, 0.35, -0.51]),
    ("LTHI", "lfemur", 0.5, [0.07, 0.0, 0.0]),
    // Lateral femoral epicondyle: (knee width 100 + marker 14) / 2 mm lateral.
    ("LKNE", "lfemur", 1.0, [0.057, 0.0, 0.0]),
    ("LTIB", "ltibia", 0.5, [0.06, 0.0, 0.0]),
    // Lateral malleolus: (ankle width 70 + 14) / 2 mm lateral.
    ("LANK", "ltibia", 1.0, [0.042, 0.0, 0.0]),
    // Calcaneus: behind and below the ankle.
    ("LHEE", "lfoot", 0.0, [0.0, -0.04, -0.06]),
    // 2nd metatarsal head, on the dorsum.
    ("LTOE", "lfoot", 1.0, [0.0, 0.015, 0.0]),
    ("LFHD", "head", 0.5, [0.06, 0.0, 0.08]),
    ("LBHD", "head", 0.5, [0.06, 0.0, -0.09]),
    // Acromio-clavicular joint, above the shoulder centre.
    ("LSHO", "lclavicle", 1.0, [0.0, 0.045, 0.0]),
    ("LUPA", "lhumerus", 0.5, [0.0, 0.0, -0.04]),
    // Lateral epicondyle (the elbow's axis is vertical in the T-pose).
    ("LELB", "lhumerus", 1.0, [0.0, 0.035, 0.0]),
    ("LFRM", "lradius", 0.5, [0.0, 0.0, -0.03]),
    // Wrist bar: radial (thumb, forward with the palm down) and ulnar styloids.
    ("LWRA", "lradius", 1.0, [0.0, 0.0, 0.025]),
    ("LWRB", "lradius", 1.0, [0.0, 0.0, -0.025]),
    // 2nd metacarpal head, on the back of the hand.
    ("LFIN", "lhand", 1.0, [0.0, 0.01, 0.0]),
];

const CENTRE: &[Place] = &[
    ("C7", "thorax", 1.0, [0.0, 0.02, -0.07]),
    ("CLAV", "thorax", 1.0, [0.0, -0.03, 0.06]),
    ("T10", "upperback", 1.0, [0.0, -0.02, -0.09]),
    ("STRN", "upperback", 1.0, [0.0, -0.03, 0.10]),
    ("RBAK", "upperback", 0.5, [-0.08, 0.0, -0.08]),
];

/// Every placement: the centre ones, the left ones and their mirror images.
fn places() -> Vec<(String, String, f64, [f64; 3])> {
    let mut v: Vec<_> = CENTRE
        .iter()
        .map(|&(l, b, f, o)| (l.to_string(), b.to_string(), f, o))
        .collect();
    for &(label, bone, f, o) in LEFT {
        v.push((label.to_string(), bone.to_string(), f, o));
        let rbone = match bone.strip_prefix('l') {
            Some(b) => format!("r{b}"),
            None => bone.to_string(),
        };
        let [x, y, z] = o;
        v.push((format!("R{}", &label[1..]), rbone, f, [-x, y, z]));
    }
    v
}

/// The virtual markers of `motion`, in mm with z up (the capture frame of
/// the Plug-in Gait map).
fn virtual_markers(motion: &Motion) -> MarkerMotion {
    let skel = motion.skeleton();
    let tr = motion.trajectories();
    let places = places();
    let labels = places.iter().map(|p| p.0.clone()).collect();
    let mut m = MarkerMotion::new(motion.fps(), labels, "mm", motion.n_frames());
    let find = |n: &str| skel.find(n).unwrap_or_else(|| panic!("bone {n}"));
    let point = |t: usize, j: usize| -> DVec3 {
        let p = tr.get(t, j);
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    };
    let (root, lhip, rhip) = (find("root"), find("lhipjoint"), find("rhipjoint"));
    let iad = (point(0, lhip) - point(0, rhip)).length() / 0.72;
    let to_rad = motion.angle_unit().to_radians();
    for t in 0..motion.n_frames() {
        let q: Vec<DQuat> = pose_rotations(skel, motion.frame(t), to_rad);
        for (k, (_, bone, f, o)) in places.iter().enumerate() {
            let o = DVec3::from_array(*o);
            let w = if bone == "pelvis" {
                (point(t, lhip) + point(t, rhip)) * 0.5 + q[root] * (o * iad)
            } else {
                let j = find(bone);
                let end = point(t, j);
                let start = skel.joints[j].parent.map_or(end, |p| point(t, p));
                start.lerp(end, *f) + q[j] * o
            };
            // relmo's (x, y up, z) → the capture's (x, −z, y up), in mm.
            let p = [w.x * 1000.0, -w.z * 1000.0, w.y * 1000.0];
            m.set(t, k, Some(p.map(|v| v as f32)));
        }
    }
    m
}

fn clips() -> Vec<(common::Row, Motion)> {
    let Some(data) = common::data_dir() else {
        return Vec::new();
    };
    common::motions(&data)
        .into_iter()
        .filter(|r| r.format == "amc")
        .map(|r| {
            let m = io::load_files(&r.path, r.skeleton.as_deref(), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{e}"))
                .value;
            (r, m)
        })
        .collect()
}

/// Reads a written file through `map`, filling gaps up to `max_gap_s`.
fn read(name: &str, bytes: &[u8], map: MarkerMap, max_gap_s: f64) -> MarkerJoints {
    let c3d = C3dOptions {
        marker_map: Some(map),
        max_gap_s,
    };
    load_c3d(Source { name, bytes }, &LoadOptions::default(), &c3d)
        .unwrap_or_else(|e| panic!("{e}"))
        .value
}

fn pig() -> MarkerMap {
    MarkerMap::by_name("plug-in-gait").unwrap()
}

#[test]
fn virtual_plug_in_gait_markers_give_the_clips_features() {
    let clips = clips();
    if clips.is_empty() {
        return;
    }
    let set = FeatureSet::standard();
    let ids: Vec<u8> = (1..=39).collect();
    let mut agree = vec![0usize; 40];
    let mut cells = 0usize;
    let mut worst = (1.0f64, String::new());
    for (i, (row, motion)) in clips.iter().enumerate() {
        let want = set.compute(&standard_trajectories(motion, None).unwrap());
        let markers = virtual_markers(motion);
        let o = match i % 3 {
            0 => WriteOptions::default(),
            1 => WriteOptions {
                processor: Processor::Dec,
                integer_scale: Some(1.0),
                analog_per_frame: 8,
                ..WriteOptions::default()
            },
            _ => WriteOptions {
                processor: Processor::Sgi,
                ..WriteOptions::default()
            },
        };
        let bytes = write_c3d(&markers, &o);
        let j = read(&row.rel, &bytes, pig(), 0.1);
        assert_eq!(j.n_unknown(), 0, "{}", row.rel);
        let got = set.compute(&j.trajectories);
        assert_eq!(got.n_frames(), want.n_frames());
        let mut clip_agree = 0usize;
        for t in 0..want.n_frames() {
            for &id in &ids {
                let same = want.get(t, id) == got.get(t, id);
                agree[id as usize] += usize::from(same);
                clip_agree += usize::from(same);
            }
        }
        cells += want.n_frames();
        let share = clip_agree as f64 / (want.n_frames() * 39) as f64;
        if share < worst.0 {
            worst = (share, row.rel.clone());
        }
    }
    let total: usize = agree.iter().sum();
    let overall = total as f64 / (cells * 39) as f64;
    eprintln!("synthetic Plug-in Gait markers, {} clips, {cells} frames: {:.2} % of frame × feature cells agree (worst clip {:.2} %, {})", clips.len(), overall * 100.0, worst.0 * 100.0, worst.1);
    for id in &ids {
        eprintln!(
            "  F{id}: {:.2} %",
            agree[*id as usize] as f64 / cells as f64 * 100.0
        );
    }
    assert!(overall >= 0.97, "{:.4}", overall);
}

#[test]
fn knocked_out_markers_make_exactly_their_joints_unknown() {
    let clips = clips();
    let map = pig();
    for (row, motion) in clips.iter().step_by(9) {
        let mut m = virtual_markers(motion);
        let mut rng = common::Rng(row.frames as u64);
        let total = m.n_frames() * m.n_markers();
        let mut gone = 0;
        while gone * 20 < total {
            let k = rng.below(m.n_markers());
            let len = 1 + rng.below(60);
            let start = rng.below(m.n_frames());
            for t in start..(start + len).min(m.n_frames()) {
                gone += usize::from(m.get(t, k).is_some());
                m.set(t, k, None);
            }
        }
        let bytes = write_c3d(&m, &WriteOptions::default());
        let uses: Vec<Vec<usize>> = StandardJoint::ALL
            .iter()
            .map(|&j| {
                map.joint_markers(j)
                    .iter()
                    .map(|l| m.index_of(l).unwrap())
                    .collect()
            })
            .collect();
        for max_gap_s in [0.0, 0.1] {
            let mut expect = m.clone();
            let filled = expect.fill_gaps((max_gap_s * m.fps() + 1e-9).floor() as usize);
            let j = read(&row.rel, &bytes, map.clone(), max_gap_s);
            assert_eq!(j.filled, filled, "{}", row.rel);
            for t in 0..m.n_frames() {
                for (ji, &sj) in StandardJoint::ALL.iter().enumerate() {
                    let want = uses[ji].iter().all(|&k| expect.get(t, k).is_some());
                    assert_eq!(
                        j.is_known(t, sj),
                        want,
                        "{} t{t} {sj} (max gap {max_gap_s} s)",
                        row.rel
                    );
                }
            }
            // Features of a motion with unknown joints: no panic, every
            // frame, a feature unknown exactly where a joint it reads is
            // (over the window of a velocity feature), and the known cells
            // agree with the clip's own features as without gaps.
            let set = FeatureSet::standard();
            let f = set.compute_marker_joints(&j);
            assert_eq!(f.n_frames(), m.n_frames());
            let n = m.n_frames();
            for def in set.features() {
                let need: Vec<StandardJoint> = StandardJoint::ALL
                    .into_iter()
                    .filter(|sj| def.quantity.joints().contains(*sj))
                    .collect();
                let w = def.quantity.window_ms().map_or(0, |ms| {
                    relmo::features::velocity::window_frames(ms, m.fps())
                });
                let bit = 1u64 << (def.id - 1);
                for t in 0..n {
                    let (lo, hi) = (t.saturating_sub(w), (t + w).min(n - 1));
                    let want = (lo..=hi).all(|u| need.iter().all(|&sj| j.is_known(u, sj)));
                    assert_eq!(
                        f.known_row(t) & bit != 0,
                        want,
                        "{} F{} t{t} (max gap {max_gap_s} s)",
                        row.rel,
                        def.id
                    );
                }
            }
            let clip = set.compute(&standard_trajectories(motion, None).unwrap());
            let (mut known, mut agree) = (0usize, 0usize);
            for t in 0..n {
                let k = f.known_row(t);
                known += k.count_ones() as usize;
                agree += (k & !(f.row(t) ^ clip.row(t))).count_ones() as usize;
            }
            let share = agree as f64 / known.max(1) as f64;
            eprintln!("{}: {gone} of {total} samples knocked out; max gap {max_gap_s} s: {filled} filled, {} of {} joint samples unknown, {} of {} feature cells unknown; {:.2} % of the known cells agree with the clip's", row.rel, j.n_unknown(), j.known.len(), f.n_unknown(), n * 39, share * 100.0);
            assert!(share >= 0.97, "{}: {share:.4}", row.rel);
        }
    }
}
