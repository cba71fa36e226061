//! The C3D reader (`mocap::c3d`): round trips through the writer in every
//! processor format, integer and float, with gaps and analog data; errors
//! with byte offsets and limits; the shared Qualisys file.

mod common;

use relmo::mocap::c3d::write::{write_c3d, WriteOptions};
use relmo::mocap::c3d::{parse_c3d, parse_c3d_with, MarkerMotion, Processor};
use relmo::mocap::{ErrorKind, Limits};

/// A small motion: `n` markers on circles, with a few gaps.
fn sample(n_markers: usize, n_frames: usize) -> MarkerMotion {
    let labels = (0..n_markers).map(|i| format!("MK{i}")).collect();
    let mut m = MarkerMotion::new(120.0, labels, "mm", n_frames);
    for t in 0..n_frames {
        for k in 0..n_markers {
            let a = t as f32 * 0.05 + k as f32;
            let gap = (t + 3 * k) % 17 == 0;
            let p = [
                100.0 * a.cos() + 10.0 * k as f32,
                100.0 * a.sin(),
                900.0 + t as f32,
            ];
            m.set(t, k, (!gap).then_some(p));
        }
    }
    m
}

fn options(processor: Processor, integer: bool, analog: u16) -> WriteOptions {
    WriteOptions {
        processor,
        integer_scale: integer.then_some(0.1),
        analog_per_frame: analog,
        ..WriteOptions::default()
    }
}

#[test]
fn every_processor_and_format_round_trips() {
    let m = sample(7, 50);
    for p in [Processor::Intel, Processor::Dec, Processor::Sgi] {
        for integer in [false, true] {
            for analog in [0, 13] {
                let bytes = write_c3d(&m, &options(p, integer, analog));
                let r =
                    parse_c3d(&bytes, "t.c3d").unwrap_or_else(|e| panic!("{p:?} {integer}: {e}"));
                assert!(r.warnings.is_empty(), "{:?}", r.warnings);
                let back = r.value;
                assert_eq!(back.processor, Some(p));
                assert_eq!(back.integer, integer);
                assert_eq!(back.analog_per_frame, analog as usize);
                assert_eq!(back.labels(), m.labels());
                assert_eq!(back.n_frames(), m.n_frames());
                assert_eq!(back.fps(), 120.0);
                assert_eq!(back.units(), "mm");
                // Integer data are quantised to the 0.1 mm scale.
                let tol = if integer { 0.05 + 1e-3 } else { 0.0 };
                for t in 0..m.n_frames() {
                    for k in 0..m.n_markers() {
                        match (m.get(t, k), back.get(t, k)) {
                            (None, None) => {}
                            (Some(a), Some(b)) => {
                                for i in 0..3 {
                                    assert!(
                                        (a[i] - b[i]).abs() <= tol,
                                        "{p:?} {integer} t{t} m{k}: {a:?} {b:?}"
                                    );
                                }
                            }
                            (a, b) => panic!("{p:?} {integer} t{t} m{k}: {a:?} vs {b:?}"),
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn more_than_255_markers_and_65535_frames_use_labels2_and_trial_fields() {
    let m = sample(300, 3);
    let back = parse_c3d(&write_c3d(&m, &WriteOptions::default()), "w.c3d")
        .unwrap()
        .value;
    assert_eq!(back.labels(), m.labels());
    let m = sample(1, 70_000);
    let o = WriteOptions {
        first_frame: 5,
        ..WriteOptions::default()
    };
    let back = parse_c3d(&write_c3d(&m, &o), "l.c3d").unwrap().value;
    assert_eq!(back.n_frames(), 70_000);
    assert_eq!(back.first_frame(), 5);
    assert_eq!(back.get(69_999, 0), m.get(69_999, 0));
}

#[test]
fn a_truncated_data_section_keeps_whole_frames_with_a_warning() {
    let m = sample(4, 20);
    let bytes = write_c3d(&m, &WriteOptions::default());
    let cut = &bytes[..bytes.len() - 16 * 4 * 3 - 5];
    let r = parse_c3d(cut, "cut.c3d").unwrap();
    assert_eq!(r.value.n_frames(), 16);
    assert_eq!(r.warnings.len(), 1);
    assert!(
        r.warnings[0].message.contains("16 of its 20 frames"),
        "{}",
        r.warnings[0]
    );
}

#[test]
fn errors_name_the_file_and_the_byte() {
    let bytes = write_c3d(&sample(3, 5), &WriteOptions::default());
    let mut b = bytes.clone();
    b[1] = 0x51;
    let e = parse_c3d(&b, "k.c3d").unwrap_err();
    assert_eq!(
        e.to_string(),
        "k.c3d: byte 1: expected the C3D key 0x50, found 0x51"
    );
    let mut b = bytes.clone();
    b[512 + 3] = 99;
    let e = parse_c3d(&b, "p.c3d").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("p.c3d: byte 515: expected a processor type"),
        "{e}"
    );
    let e = parse_c3d(&bytes[..100], "s.c3d").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("s.c3d: byte 100: expected a 512-byte C3D header"),
        "{e}"
    );
    // A parameter whose dimensions promise more data than the section holds.
    let mut b = bytes.clone();
    let at = find(&b, b"USED") + 4 + 2; // type, ndims follow the offset word
    b[at + 1] = 3;
    b[at + 2] = 255;
    b[at + 3] = 255;
    b[at + 4] = 255;
    let e = parse_c3d(&b, "d.c3d").unwrap_err();
    assert!(matches!(e.kind, ErrorKind::AtByte { .. }), "{e}");
    assert!(e.to_string().contains("bytes of parameter data"), "{e}");
}

fn find(hay: &[u8], needle: &[u8]) -> usize {
    hay.windows(needle.len()).position(|w| w == needle).unwrap()
}

#[test]
fn declared_sizes_beyond_the_limits_are_refused_before_allocation() {
    let bytes = write_c3d(&sample(30, 10), &WriteOptions::default());
    let l = Limits {
        max_c3d_points: 29,
        ..Limits::default()
    };
    let e = parse_c3d_with(&bytes, "a.c3d", &l).unwrap_err();
    assert_eq!(e.kind.limit_key(), Some("limits.max_c3d_points"));
    assert!(
        e.to_string()
            .starts_with("a.c3d: byte 2: the header declares 30 points"),
        "{e}"
    );
    let l = Limits {
        max_frames: 9,
        ..Limits::default()
    };
    let e = parse_c3d_with(&bytes, "a.c3d", &l).unwrap_err();
    assert_eq!(e.kind.limit_key(), Some("limits.max_frames"));
    let l = Limits {
        max_c3d_parameter_bytes: 511,
        ..Limits::default()
    };
    let e = parse_c3d_with(&bytes, "a.c3d", &l).unwrap_err();
    assert_eq!(e.kind.limit_key(), Some("limits.max_c3d_parameter_bytes"));
    // An absurd frame count in the TRIAL fields: a limit error, no allocation.
    let mut b = bytes.clone();
    let at = find(&b, b"ACTUAL_END_FIELD") + 16 + 2 + 1 + 2; // offset, type, ndims, dim
    b[at + 2] = 0xff;
    b[at + 3] = 0x7f;
    let e = parse_c3d(&b, "huge.c3d").unwrap_err();
    assert_eq!(e.kind.limit_key(), Some("limits.max_frames"), "{e}");
    assert!(e.to_string().contains("declares 2147418122 frames"), "{e}");
}

#[test]
fn the_shared_qualisys_file_reads() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let bytes = std::fs::read(data.join("c3d/Qualisys.c3d")).unwrap();
    let r = parse_c3d(&bytes, "Qualisys.c3d").unwrap();
    let m = r.value;
    assert_eq!(m.processor, Some(Processor::Intel));
    assert!(!m.integer);
    assert_eq!(m.n_markers(), 55);
    assert_eq!(m.n_frames(), 340);
    assert_eq!(m.fps(), 200.0);
    assert_eq!(m.labels()[0], "L_IAS");
    assert_eq!(m.units(), "mm");
    eprintln!(
        "Qualisys.c3d: {} gaps of {} samples; warnings {:?}",
        m.n_gaps(),
        m.n_frames() * m.n_markers(),
        r.warnings
    );
}

/// Against ezc3d (`scripts/c3d_oracle.py`): runs when `RELMO_C3D_ORACLE`
/// names the script's JSON dump of a file in the shared corpus.
#[test]
fn oracle_ezc3d_agrees() {
    let Ok(json) = std::env::var("RELMO_C3D_ORACLE") else {
        eprintln!("notice: RELMO_C3D_ORACLE not set; skipping the ezc3d comparison");
        return;
    };
    let Some(data) = common::data_dir() else {
        return;
    };
    let dump: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let name = dump["file"].as_str().unwrap();
    let bytes = std::fs::read(data.join("c3d").join(name)).unwrap();
    let m = parse_c3d(&bytes, name).unwrap().value;
    assert_eq!(dump["rate"].as_f64(), Some(m.fps()));
    assert_eq!(dump["units"].as_str(), Some(m.units()));
    let labels: Vec<&str> = dump["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap().trim())
        .collect();
    assert_eq!(labels, m.labels());
    let frames = dump["frames"].as_array().unwrap();
    assert_eq!(frames.len(), m.n_frames());
    let (mut max_diff, mut both, mut validity_differs) = (0.0f64, 0usize, 0usize);
    for (t, f) in frames.iter().enumerate() {
        for (k, p) in f.as_array().unwrap().iter().enumerate() {
            match (p.as_array(), m.get(t, k)) {
                (Some(e), Some(r)) => {
                    both += 1;
                    for i in 0..3 {
                        max_diff = max_diff.max((e[i].as_f64().unwrap() - r[i] as f64).abs());
                    }
                }
                (None, None) => {}
                _ => validity_differs += 1,
            }
        }
    }
    eprintln!("ezc3d vs relmo on {name}: {both} samples valid in both, max |difference| {max_diff:e} {}, validity differs in {validity_differs}", m.units());
    assert_eq!(validity_differs, 0);
    assert!(max_diff <= 1e-3, "{max_diff}");
}
