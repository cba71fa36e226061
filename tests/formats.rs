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

// ---- Input limits (issue 15): checked before anything is allocated. ----

use relmo::mocap::{amc, asf, Limits};

/// A one-joint BVH: 3 channels, `frames` lines of values.
fn tiny_bvh(frames_decl: &str, frame_time: &str, frames: usize) -> String {
    let mut s = format!(
        "HIERARCHY\nROOT a\n{{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n End Site\n {{\n  OFFSET 0 1 0\n }}\n}}\nMOTION\nFrames: {frames_decl}\nFrame Time: {frame_time}\n"
    );
    for t in 0..frames {
        s.push_str(&format!("{t} 2 3\n"));
    }
    s
}

fn limit_of(e: &relmo::mocap::ParseError) -> Option<&'static str> {
    e.kind.limit_key()
}

#[test]
fn bvh_frame_rate_outside_the_limits_is_refused_at_its_line() {
    let e = bvh::parse_bvh(tiny_bvh("2", "1e-300", 2).as_bytes(), "walk.bvh", None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "walk.bvh:13: frame time 1e-300 s is 1e300 Hz, above limits.max_fps = 2000"
    );
    assert_eq!(limit_of(&e), Some("limits.max_fps"));
    // 5e8 Hz cost 48 s and 1 GB in the feature computation before.
    let e = bvh::parse_bvh(tiny_bvh("2", "2e-9", 2).as_bytes(), "w.bvh", None).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_fps"), "{e}");
    // The smallest positive double: 1/dt is infinite.
    let e = bvh::parse_bvh(tiny_bvh("2", "5e-324", 2).as_bytes(), "w.bvh", None).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_fps"), "{e}");
    let e = bvh::parse_bvh(tiny_bvh("2", "10", 2).as_bytes(), "w.bvh", None).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.min_fps"), "{e}");
    assert!(
        e.to_string().contains("0.1 Hz, below limits.min_fps = 1"),
        "{e}"
    );
    // The bounds themselves are accepted (1/0.0005 is not exactly 2000).
    for dt in ["0.0005", "1", "0.0333333", "0.00833333"] {
        let p = bvh::parse_bvh(tiny_bvh("2", dt, 2).as_bytes(), "w.bvh", None).unwrap();
        assert_eq!(p.value.n_frames(), 2);
    }
    // Configured limits move the bounds.
    let l = Limits {
        max_fps: 100.0,
        ..Limits::default()
    };
    let e =
        bvh::parse_bvh_with(tiny_bvh("2", "0.005", 2).as_bytes(), "w.bvh", None, &l).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("200 Hz, above limits.max_fps = 100"),
        "{e}"
    );
}

#[test]
fn amc_frame_rate_outside_the_limits_is_refused_at_its_line() {
    for (rate, key) in [
        ("1e300", "limits.max_fps"),
        ("5e8", "limits.max_fps"),
        ("2000.1", "limits.max_fps"),
        ("0.5", "limits.min_fps"),
        ("1e-300", "limits.min_fps"),
    ] {
        let (line, kind, msg) = parse_kind(amc_err(|s| {
            s.replacen(
                ":DEGREES",
                &format!(":DEGREES\n:SAMPLES-PER-SECOND {rate}"),
                1,
            )
        }));
        assert_eq!(kind.limit_key(), Some(key), "{msg}");
        assert_eq!(line, 4, "{msg}");
        assert!(msg.starts_with("bad.amc:4: :SAMPLES-PER-SECOND "), "{msg}");
    }
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read_to_string(common::fixture("stick.amc"))
        .unwrap()
        .replacen(":DEGREES", ":DEGREES\n:SAMPLES-PER-SECOND 2000", 1);
    let p = load_motion(
        Source {
            name: "ok.amc",
            bytes: amc.as_bytes(),
        },
        Some(Source {
            name: "stick.asf",
            bytes: &asf,
        }),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(p.value.fps(), 2000.0);
}

#[test]
fn fps_overrides_outside_the_limits_are_refused() {
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let bvh_text = tiny_bvh("2", "0.01", 2);
    for (fps, key) in [
        (5e8, "limits.max_fps"),
        (f64::INFINITY, "limits.max_fps"),
        (0.1, "limits.min_fps"),
        (-3.0, "limits.min_fps"),
    ] {
        let opts = LoadOptions {
            fps: Some(fps),
            ..Default::default()
        };
        let e = load_motion(
            Source {
                name: "o.amc",
                bytes: &amc,
            },
            Some(Source {
                name: "stick.asf",
                bytes: &asf,
            }),
            &opts,
        )
        .unwrap_err();
        assert_eq!(e.limit_key(), Some(key), "{e}");
        assert!(e.to_string().starts_with("o.amc: the fps override"), "{e}");
        let e = load_motion(
            Source {
                name: "o.bvh",
                bytes: bvh_text.as_bytes(),
            },
            None,
            &opts,
        )
        .unwrap_err();
        assert_eq!(e.limit_key(), Some(key), "{e}");
    }
    assert!(relmo::mocap::load::check_fps_override("x", f64::NAN, &Limits::default()).is_err());
    let opts = LoadOptions {
        fps: Some(60.0),
        ..Default::default()
    };
    let p = load_motion(
        Source {
            name: "o.bvh",
            bytes: bvh_text.as_bytes(),
        },
        None,
        &opts,
    )
    .unwrap();
    assert_eq!(p.value.fps(), 60.0);
}

#[test]
fn bvh_declared_frames_beyond_the_limits_are_refused_before_reserving() {
    let e = bvh::parse_bvh(
        tiny_bvh("1000000000000", "0.01", 2).as_bytes(),
        "big.bvh",
        None,
    )
    .unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_frames"), "{e}");
    assert_eq!(e.line, 12, "{e}");
    assert_eq!(
        e.to_string(),
        "big.bvh:12: \"Frames:\" declares 1000000000000 frames, more than limits.max_frames = 1000000"
    );
    // Frames × channels: 3 channels, 2 joints (6 coordinates) per frame.
    let l = Limits {
        max_values: 60,
        ..Limits::default()
    };
    let e =
        bvh::parse_bvh_with(tiny_bvh("11", "0.01", 11).as_bytes(), "v.bvh", None, &l).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_values"), "{e}");
    assert!(
        e.to_string().contains("more than limits.max_values = 60"),
        "{e}"
    );
    let p = bvh::parse_bvh_with(tiny_bvh("10", "0.01", 10).as_bytes(), "v.bvh", None, &l).unwrap();
    assert_eq!(p.value.n_frames(), 10);
}

#[test]
fn bvh_values_beyond_the_limits_stop_reading_at_the_limit() {
    // Declares 3 frames but holds 1000: reading stops at the 4th frame's line.
    let l = Limits {
        max_frames: 3,
        ..Limits::default()
    };
    let e =
        bvh::parse_bvh_with(tiny_bvh("3", "0.01", 1000).as_bytes(), "m.bvh", None, &l).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_frames"), "{e}");
    assert_eq!(e.line, 17, "{e}");
    // All the values on one line: stops inside that line.
    let mut one_line = tiny_bvh("3", "0.01", 0);
    one_line.push_str(&"1 ".repeat(100_000));
    one_line.push('\n');
    let e = bvh::parse_bvh_with(one_line.as_bytes(), "m.bvh", None, &l).unwrap_err();
    assert_eq!(
        (limit_of(&e), e.line),
        (Some("limits.max_frames"), 14),
        "{e}"
    );
    // Within the limits, a file holding more than it declares still reads (with a warning).
    let p = bvh::parse_bvh_with(tiny_bvh("2", "0.01", 3).as_bytes(), "m.bvh", None, &l).unwrap();
    assert_eq!((p.value.n_frames(), p.warnings.len()), (3, 1));
}

#[test]
fn amc_frames_and_values_beyond_the_limits_stop_reading_at_the_limit() {
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let skel = asf::parse_asf(&asf, "stick.asf").unwrap().value;
    let (nc, nj) = (skel.n_channels(), skel.n_joints());
    let skel = std::sync::Arc::new(skel);
    let l = Limits {
        max_frames: 5,
        ..Limits::default()
    };
    let e = amc::parse_amc_with(&amc, "s.amc", skel.clone(), &l).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_frames"), "{e}");
    // The 6th frame's number line: 3 header lines, 30 lines per frame.
    assert_eq!(e.line, 4 + 5 * 30, "{e}");
    // Frames × channels.
    let l = Limits {
        max_values: nc.max(3 * nj) * 7,
        ..Limits::default()
    };
    let e = amc::parse_amc_with(&amc, "s.amc", skel.clone(), &l).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_values"), "{e}");
    assert!(e.to_string().contains("more than 7 frames"), "{e}");
    let l = Limits {
        max_frames: 12,
        ..Limits::default()
    };
    assert_eq!(
        amc::parse_amc_with(&amc, "s.amc", skel, &l)
            .unwrap()
            .value
            .n_frames(),
        12
    );
}

/// A chain of `n` nested BVH joints under the root.
fn deep_bvh(n: usize) -> String {
    let mut s = String::from(
        "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 0..n {
        s.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n"));
    }
    for _ in 0..n {
        s.push_str("}\n");
    }
    s.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n");
    s
}

#[test]
fn deep_bvh_nesting_is_refused_at_the_limit() {
    // 199 joints under the root: depth 200, the limit.
    let p = bvh::parse_bvh(deep_bvh(199).as_bytes(), "d.bvh", Some(1.0)).unwrap();
    assert_eq!(p.value.skeleton().n_joints(), 200);
    let e = bvh::parse_bvh(deep_bvh(200).as_bytes(), "d.bvh", Some(1.0)).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_depth"), "{e}");
    assert_eq!(e.line, 6 + 3 * 199 + 1, "{e}");
    assert!(
        e.to_string()
            .ends_with("joint \"j199\" is 201 joints deep, above limits.max_depth = 200"),
        "{e}"
    );
    // Very deep nesting (no recursion anywhere): the joint limit comes first.
    let e = bvh::parse_bvh(deep_bvh(100_000).as_bytes(), "d.bvh", Some(1.0)).unwrap_err();
    assert!(limit_of(&e).is_some(), "{e}");
    let unlimited = Limits::unlimited();
    let p =
        bvh::parse_bvh_with(deep_bvh(20_000).as_bytes(), "d.bvh", Some(1.0), &unlimited).unwrap();
    assert_eq!(p.value.trajectories().get(0, 20_000), [0.0, 20_000.0, 0.0]);
}

#[test]
fn bvh_joints_beyond_the_limit_are_refused() {
    let mut s = String::from(
        "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 0..1000 {
        s.push_str(&format!(" JOINT j{i} {{ OFFSET 0 1 0 }}\n"));
    }
    s.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n");
    let e = bvh::parse_bvh(s.as_bytes(), "j.bvh", Some(1.0)).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_joints"), "{e}");
    assert_eq!(e.line, 5 + 1000, "{e}");
    let l = Limits {
        max_joints: 1001,
        ..Limits::default()
    };
    assert!(bvh::parse_bvh_with(s.as_bytes(), "j.bvh", Some(1.0), &l).is_ok());
}

/// An ASF with `n` bones: a chain (`chain`) or all children of the root.
fn many_bones_asf(n: usize, chain: bool) -> String {
    let mut s = String::from(":units\n  length 1\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n:bonedata\n");
    for i in 0..n {
        s.push_str(&format!(
            "  begin\n    name b{i}\n    direction 0 1 0\n    length 1\n    axis 0 0 0 XYZ\n  end\n"
        ));
    }
    s.push_str(":hierarchy\n  begin\n");
    for i in 0..n {
        let parent = if chain && i > 0 {
            format!("b{}", i - 1)
        } else {
            "root".into()
        };
        s.push_str(&format!("    {parent} b{i}\n"));
    }
    s.push_str("  end\n");
    s
}

#[test]
fn asf_bones_beyond_the_limit_are_refused() {
    // 999 bones and the root: 1000 joints, the limit.
    let p = asf::parse_asf(many_bones_asf(999, false).as_bytes(), "m.asf").unwrap();
    assert_eq!(p.value.n_joints(), 1000);
    let e = asf::parse_asf(many_bones_asf(1000, false).as_bytes(), "m.asf").unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_joints"), "{e}");
    assert_eq!(e.line, 10 + 999 * 6, "{e}");
    // load_skeleton takes the configured limits.
    let l = Limits {
        max_joints: 10,
        ..Limits::default()
    };
    let text = many_bones_asf(10, false);
    let e = relmo::mocap::load::load_skeleton(
        Source {
            name: "m.asf",
            bytes: text.as_bytes(),
        },
        &l,
    )
    .unwrap_err();
    assert_eq!(e.limit_key(), Some("limits.max_joints"), "{e}");
}

#[test]
fn deep_asf_hierarchies_are_refused_at_the_limit() {
    let p = asf::parse_asf(many_bones_asf(199, true).as_bytes(), "d.asf").unwrap();
    assert_eq!(p.value.n_joints(), 200);
    let text = many_bones_asf(200, true);
    let e = asf::parse_asf(text.as_bytes(), "d.asf").unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_depth"), "{e}");
    // The hierarchy line that made b199 the 201st joint of the chain.
    let line = text.lines().position(|l| l.trim() == "b198 b199").unwrap() + 1;
    assert_eq!(e.line, line, "{e}");
}

#[test]
fn positions_count_as_values_too() {
    // 999 bones without dof: 6 channels but 3 × 1000 coordinates per frame.
    let asf_text = many_bones_asf(999, false);
    let skel = std::sync::Arc::new(asf::parse_asf(asf_text.as_bytes(), "p.asf").unwrap().value);
    let mut amc_text = String::from(":FULLY-SPECIFIED\n:DEGREES\n");
    for t in 1..=40_001 {
        amc_text.push_str(&format!("{t}\nroot 0 0 0 0 0 0\n"));
    }
    let e = amc::parse_amc(amc_text.as_bytes(), "p.amc", skel).unwrap_err();
    assert_eq!(limit_of(&e), Some("limits.max_values"), "{e}");
    assert!(e.to_string().contains("more than 40000 frames"), "{e}");
}

#[test]
fn limit_errors_become_limit_exceeded_file_errors() {
    let e = load_motion(
        Source {
            name: "walk.bvh",
            bytes: tiny_bvh("2", "1e-300", 2).as_bytes(),
        },
        None,
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert_eq!(e.limit_key(), Some("limits.max_fps"));
    use relmo::engine::Reason;
    let f = relmo::engine::FileError::from_mocap("walk.bvh", &e);
    assert_eq!((f.reason, f.line), (Reason::LimitExceeded, Some(13)));
    let e = load_motion(
        Source {
            name: "walk.bvh",
            bytes: b"HIERARCHY\n",
        },
        None,
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert_eq!(e.limit_key(), None);
    assert_eq!(
        relmo::engine::FileError::from_mocap("walk.bvh", &e).reason,
        Reason::ParseError
    );
}

/// Found by tests/fuzz_readers.rs: an AMC without a complete frame gave an
/// error with line 0 (no line in its message).
#[test]
fn amc_without_frames_names_a_line() {
    for edit in [
        (|_: &str| String::new()) as fn(&str) -> String,
        |s: &str| s[..s.find("\n1\n").unwrap() + 1].to_string(),
    ] {
        let (line, _, msg) = parse_kind(amc_err(edit));
        assert!(
            line >= 1 && msg.starts_with(&format!("bad.amc:{line}: ")),
            "{msg}"
        );
    }
}
