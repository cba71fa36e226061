//! Real-data suite on the shared corpus (`RELMO_DATA_DIR`, default
//! `../shared/data`): every file reads, golden joint positions are
//! reproduced, bone lengths hold on every frame, AMC = BVH round trips.
//! Skipped with a notice when the corpus is absent, a failure under `CI=true`.

mod common;

use relmo::mocap::load::{all_trajectories, LoadOptions};
use relmo::mocap::{bvh, io, Trajectories};

fn load(row: &common::Row) -> relmo::mocap::Parsed<relmo::mocap::Motion> {
    let opts = LoadOptions {
        fps: Some(row.fps),
        ..Default::default()
    };
    io::load_files(&row.path, row.skeleton.as_deref(), &opts).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_shared_motion_reads_with_its_documented_frame_count() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let rows = common::motions(&data);
    assert!(
        rows.len() >= 100,
        "only {} motions in labels.csv",
        rows.len()
    );
    for row in &rows {
        let p = load(row);
        let m = &p.value;
        if row.rel.ends_with("golf_01.amc") {
            // Correction 11: the last frame is truncated; it is dropped with a warning.
            assert_eq!(m.n_frames(), row.frames - 1, "{}", row.rel);
            assert_eq!(p.warnings.len(), 1, "{}: {:?}", row.rel, p.warnings);
        } else {
            assert_eq!(m.n_frames(), row.frames, "{}", row.rel);
            assert!(p.warnings.is_empty(), "{}: {:?}", row.rel, p.warnings);
        }
        assert!(
            (m.fps() - row.fps).abs() < 1e-3 * row.fps,
            "{}: fps {}",
            row.rel,
            m.fps()
        );
    }
}

fn golden_positions(path: &std::path::Path) -> (f64, Trajectories) {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let names: Vec<String> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap().to_string())
        .collect();
    let frames: Vec<Vec<[f32; 3]>> = v["positions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            f.as_array()
                .unwrap()
                .iter()
                .map(|p| {
                    let p = p.as_array().unwrap();
                    [
                        p[0].as_f64().unwrap() as f32,
                        p[1].as_f64().unwrap() as f32,
                        p[2].as_f64().unwrap() as f32,
                    ]
                })
                .collect()
        })
        .collect();
    (
        v["fps"].as_f64().unwrap(),
        Trajectories::from_frames(v["fps"].as_f64().unwrap(), names, &frames),
    )
}

#[test]
fn golden_joint_positions_are_reproduced() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let golden = common::golden_dir(&data).join("positions");
    let cases = [
        (
            "HDM_bd_squat1Reps_001_120.json",
            "hdm05/squat1Reps/HDM_bd_squat1Reps_001_120.amc",
            Some("hdm05/HDM_bd.asf"),
            1.0,
        ),
        (
            "02_01.json",
            "cmu/02_walk/02_01.amc",
            Some("cmu/02_walk/12.asf"),
            1.0,
        ),
        // The golden BVH positions are in the file's unit (cm); ours are metres.
        (
            "dataset-1_walk_normal_001.json",
            "bvh/bandai-namco-1/dataset-1_walk_normal_001.bvh",
            None,
            100.0,
        ),
    ];
    for (gold, motion, skel, to_gold_unit) in cases {
        let (fps, want) = golden_positions(&golden.join(gold));
        let m = io::load_files(
            &data.join(motion),
            skel.map(|s| data.join(s)).as_deref(),
            &LoadOptions::default(),
        )
        .unwrap()
        .value;
        let mut got = all_trajectories(&m, None).unwrap();
        assert_eq!(got.names(), want.names(), "{gold}: point names");
        assert!(
            (m.fps() - fps).abs() < 1e-9,
            "{gold}: fps {} vs {fps}",
            m.fps()
        );
        got.map_positions(|p| p.map(|x| (x as f64 * to_gold_unit) as f32));
        let md = common::max_diff_by_name(&got, &want);
        // f32 storage: 3e-7 m at the scale of a lab (positions up to ~5 m).
        let tol = 1e-6 * to_gold_unit;
        assert!(md < tol, "{gold}: max difference {md} (tolerance {tol})");
    }
}

#[test]
fn forward_kinematics_keeps_bone_lengths_on_every_frame_of_every_file() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mut total = 0;
    for row in common::motions(&data) {
        let m = load(&row).value;
        total += common::assert_bone_lengths(&m, &m.trajectories(), &row.rel);
    }
    assert!(total > 1_000_000, "checked only {total} bone-frames");
}

#[test]
fn real_amc_written_as_bvh_gives_the_same_positions() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for row in common::motions(&data)
        .iter()
        .filter(|r| r.format == "amc")
        .step_by(9)
    {
        let m = load(row).value;
        let b = bvh::parse_bvh(bvh::write_bvh(&m).unwrap().as_bytes(), "x.bvh", Some(0.01))
            .unwrap()
            .value;
        let (ta, tb) = (m.trajectories(), b.trajectories());
        let skel = m.skeleton();
        for (i, j) in skel.joints.iter().enumerate() {
            let target = match skel.joints.iter().position(|c| c.parent == Some(i)) {
                _ if j.parent.is_none() => "root".to_string(),
                Some(c) => skel.joints[c].name.clone(),
                None => format!("{}_end", j.name),
            };
            let jb = b.skeleton().find(&target).unwrap();
            for t in 0..m.n_frames() {
                let (p, q) = (ta.get(t, i), tb.get(t, jb));
                let d = (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0f32, f32::max);
                assert!(
                    d < 5e-6,
                    "{}: bone {} frame {t}: {p:?} vs {q:?}",
                    row.rel,
                    j.name
                );
            }
        }
    }
}
