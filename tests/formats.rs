//! Format and kinematics tests on the repo's own fixtures (no shared corpus needed).

mod common;

use std::process::Command;

use relmo::mocap::load::{load_motion, standard_trajectories, LoadOptions, Source};
use relmo::mocap::{bvh, io, ErrorKind, JointMap, Motion, SkeletonFormat};

fn stick() -> Motion {
    let p = io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &LoadOptions::default(),
    )
    .unwrap();
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    p.value
}

#[test]
fn stick_fixture_reads_with_defaults_and_keeps_bone_lengths() {
    let m = stick();
    assert_eq!(m.n_frames(), 12);
    assert_eq!(m.fps(), 120.0);
    assert_eq!(m.skeleton().n_joints(), 31);
    assert_eq!(m.skeleton().format, SkeletonFormat::Asf);
    let n = common::assert_bone_lengths(&m, &m.trajectories(), "stick");
    assert_eq!(n, 30 * 12);
}

/// The same pose written as BVH gives the same positions for every ASF bone end.
#[test]
fn amc_written_as_bvh_gives_the_same_positions() {
    let m = stick();
    let text = bvh::write_bvh(&m).unwrap();
    let b = bvh::parse_bvh(text.as_bytes(), "stick.bvh", Some(0.01))
        .unwrap()
        .value;
    assert_eq!(b.n_frames(), m.n_frames());
    let ta = m.trajectories();
    let tb = b.trajectories();
    let skel = m.skeleton();
    let mut checked = 0;
    for (i, j) in skel.joints.iter().enumerate() {
        // The end of ASF bone j is the BVH joint of any child bone, or j's End Site.
        let target = skel
            .joints
            .iter()
            .position(|c| c.parent == Some(i))
            .map(|c| skel.joints[c].name.clone())
            .unwrap_or_else(|| format!("{}_end", j.name));
        let target = if j.parent.is_none() {
            "root".to_string()
        } else {
            target
        };
        let jb = b
            .skeleton()
            .find(&target)
            .unwrap_or_else(|| panic!("no BVH point {target}"));
        for t in 0..m.n_frames() {
            let (p, q) = (ta.get(t, i), tb.get(t, jb));
            for k in 0..3 {
                assert!(
                    (p[k] - q[k]).abs() < 2e-6,
                    "bone {} frame {t}: {p:?} vs {q:?}",
                    j.name
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 31 * 12);
    // Through a user joint map, the standard joints agree too.
    let map = JointMap::parse(
        &std::fs::read_to_string(common::fixture("stick-bvh.jointmap.toml")).unwrap(),
        "map",
    )
    .unwrap();
    let opts = LoadOptions {
        joint_map: Some(map),
        ..Default::default()
    };
    let b2 = load_motion(
        Source {
            name: "stick.bvh",
            bytes: text.as_bytes(),
        },
        None,
        &opts,
    )
    .unwrap()
    .value;
    let sa = standard_trajectories(&m, None).unwrap();
    let sb = standard_trajectories(&b2, opts.joint_map.as_ref()).unwrap();
    assert!(common::max_diff_by_name(sa.as_trajectories(), sb.as_trajectories()) < 2e-6);
}

fn amc_err(edit: impl Fn(&str) -> String) -> relmo::mocap::Error {
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = String::from_utf8(std::fs::read(common::fixture("stick.amc")).unwrap()).unwrap();
    let amc = edit(&amc);
    load_motion(
        Source {
            name: "bad.amc",
            bytes: amc.as_bytes(),
        },
        Some(Source {
            name: "stick.asf",
            bytes: &asf,
        }),
        &LoadOptions::default(),
    )
    .unwrap_err()
}

fn parse_kind(e: relmo::mocap::Error) -> (usize, ErrorKind, String) {
    let msg = e.to_string();
    match e {
        relmo::mocap::Error::Parse(p) => (p.line, p.kind, msg),
        other => panic!("expected a parse error, got {other}"),
    }
}

#[test]
fn malformed_amc_gives_typed_located_errors() {
    let (line, kind, msg) = parse_kind(amc_err(|s| s.replacen("ltibia 50", "ltibia 50 7", 1)));
    assert_eq!(
        kind,
        ErrorKind::WrongValueCount {
            bone: "ltibia".into(),
            expected: 1,
            found: 2
        }
    );
    assert_eq!(line, 7);
    assert_eq!(msg, "bad.amc:7: bone \"ltibia\" has 2 values, expected 1");

    let (_, kind, _) = parse_kind(amc_err(|s| s.replacen("ltibia 50", "lshin 50", 1)));
    assert_eq!(
        kind,
        ErrorKind::UnknownBone {
            name: "lshin".into()
        }
    );

    let (_, kind, _) = parse_kind(amc_err(|s| s.replacen("ltibia 50", "ltibia nan", 1)));
    assert!(matches!(kind, ErrorKind::NonFinite { .. }));

    let (_, kind, _) = parse_kind(amc_err(|s| s.replacen("ltibia 50", "ltibia 5x0", 1)));
    assert!(matches!(kind, ErrorKind::InvalidNumber { .. }));

    let (_, kind, _) = parse_kind(amc_err(|s| {
        s.replacen("ltibia 50\r\n", "ltibia 50\r\nLTIBIA 50\r\n", 1)
    }));
    assert_eq!(
        kind,
        ErrorKind::DuplicateBone {
            name: "ltibia".into()
        }
    );

    // An interior frame without a bone is an error naming the bone and frame.
    let (line, kind, _) = parse_kind(amc_err(|s| s.replacen("ltibia 50\r\n", "", 1)));
    assert_eq!(line, 4);
    assert!(
        matches!(kind, ErrorKind::IncompleteFrame { frame: 1, ref missing } if missing.contains("ltibia")),
        "{kind:?}"
    );

    let e = load_motion(
        Source {
            name: "x.amc",
            bytes: b"1\nroot 0 0 0 0 0 0\n",
        },
        None,
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, relmo::mocap::Error::MissingSkeleton { .. }),
        "{e}"
    );
}

#[test]
fn truncated_last_amc_frame_is_dropped_with_a_warning() {
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let cut = &amc[..amc.len() - 40];
    let p = load_motion(
        Source {
            name: "cut.amc",
            bytes: cut,
        },
        Some(Source {
            name: "stick.asf",
            bytes: &asf,
        }),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(p.value.n_frames(), 11);
    assert_eq!(p.warnings.len(), 1);
    assert!(
        p.warnings[0].message.contains("last frame"),
        "{}",
        p.warnings[0]
    );
    assert_eq!(
        p.value.trajectories().get(10, 0),
        stick().trajectories().get(10, 0)
    );
    // Cut at a line boundary inside the last frame: the same.
    let at_line = &amc[..amc.len()
        - 1
        - amc[..amc.len() - 1]
            .iter()
            .rev()
            .position(|&b| b == b'\n')
            .unwrap()];
    let p = load_motion(
        Source {
            name: "cut.amc",
            bytes: at_line,
        },
        Some(Source {
            name: "stick.asf",
            bytes: &asf,
        }),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!((p.value.n_frames(), p.warnings.len()), (11, 1));
}

#[test]
fn case_insensitive_names_and_extensions() {
    let asf = std::fs::read_to_string(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read_to_string(common::fixture("stick.amc"))
        .unwrap()
        .replace("lfemur", "LFemur")
        .replace("root ", "ROOT ");
    let p = load_motion(
        Source {
            name: "STICK.AMC",
            bytes: amc.as_bytes(),
        },
        Some(Source {
            name: "STICK.ASF",
            bytes: asf.as_bytes(),
        }),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(p.value.trajectories(), stick().trajectories());
}

fn relmo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cli_positions_prints_standard_joints_as_json() {
    let amc = common::fixture("stick.amc");
    let asf = common::fixture("stick.asf");
    let out = relmo(&[
        "positions",
        "--skeleton",
        asf.to_str().unwrap(),
        amc.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["fps"], 120.0);
    let names: Vec<&str> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        relmo::mocap::StandardJoint::ALL.map(|j| j.name()).to_vec()
    );
    let pos = v["positions"].as_array().unwrap();
    assert_eq!(pos.len(), 12);
    let lib = standard_trajectories(&stick(), None).unwrap();
    for (t, frame) in pos.iter().enumerate() {
        for (j, p) in frame.as_array().unwrap().iter().enumerate() {
            let p: Vec<f32> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect();
            assert_eq!(p, lib.as_trajectories().get(t, j).to_vec());
        }
    }
    let out = relmo(&[
        "positions",
        "--all",
        "-s",
        asf.to_str().unwrap(),
        amc.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    // Six bones (ltoes, rtoes, lwrist, rwrist, lfingers, rfingers) are the standard point of the same name.
    assert_eq!(names.len(), 22 + 30 - 6);
    assert!(
        names.contains(&"head_bone")
            && names.contains(&"lclavicle_bone")
            && names.contains(&"lthumb")
    );
}

#[test]
fn cli_reports_errors_with_file_and_line() {
    let out = relmo(&["positions", common::fixture("stick.amc").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("stick.amc: an AMC motion needs its ASF skeleton"),
        "{err}"
    );
}
