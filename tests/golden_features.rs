//! The 39 features against the golden reference files of `../shared/golden`
//! (issue 3, item 8): bit for bit, allowing only the golden README's rare
//! flips where the real value sits within float rounding of a threshold.
//!
//! Data: `RELMO_DATA_DIR` (default `<manifest>/../shared/data`), golden files
//! in `<data>/../golden`. Missing data: a notice and a pass, unless `CI=true`.

mod common;

use std::path::{Path, PathBuf};

use relmo::features::{FeatureMatrix, FeatureSet, RawFeatures, Test};
use relmo::mocap::StandardTrajectories;

fn golden_dir() -> Option<PathBuf> {
    let g = common::golden_dir(&common::data_dir()?);
    if !g.is_dir() && std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but the golden folder {} is missing", g.display());
    }
    g.is_dir().then_some(g)
}

/// Reads a golden positions JSON (`{"fps", "joints", "positions"}`); the
/// first 22 joints are the standard ones in canonical order.
fn load_positions_json(path: &Path) -> StandardTrajectories {
    let text = std::fs::read_to_string(path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let fps = v["fps"].as_f64().unwrap();
    let names: Vec<&str> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let std_names = relmo::mocap::standard_names();
    assert_eq!(
        &names[..22],
        std_names
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .as_slice()
    );
    let frames: Vec<[[f32; 3]; 22]> = v["positions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|frame| {
            let mut f = [[0.0f32; 3]; 22];
            for (j, p) in frame.as_array().unwrap().iter().take(22).enumerate() {
                for a in 0..3 {
                    f[j][a] = p[a].as_f64().unwrap() as f32;
                }
            }
            f
        })
        .collect();
    StandardTrajectories::from_frames(fps, &frames)
}

/// Golden feature CSV `frame,F1..F39` → rows of bits.
fn load_bits_csv(path: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let expected: String = std::iter::once("frame".to_string())
        .chain((1..=39).map(|i| format!("F{i}")))
        .collect::<Vec<_>>()
        .join(",");
    assert_eq!(header, expected, "{}", path.display());
    lines
        .enumerate()
        .map(|(t, line)| {
            let mut cells = line.split(',');
            assert_eq!(cells.next().unwrap().parse::<usize>().unwrap(), t);
            cells.enumerate().fold(0u64, |row, (i, c)| match c {
                "1" => row | 1 << i,
                "0" => row,
                other => panic!("{}: bad cell {other}", path.display()),
            })
        })
        .collect()
}

fn load_raw_csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .skip(1)
                .map(|c| c.parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

/// Relative distance of `v` from the nearest threshold of `on`/`stay`.
fn nearest_threshold(v: f64, on: Test, stay: Test) -> (f64, f64) {
    let ths = |t: Test| match t {
        Test::Gt(x) | Test::Ge(x) | Test::Lt(x) | Test::Le(x) => vec![x],
        Test::Within(a, b) => vec![a, b],
    };
    ths(on)
        .into_iter()
        .chain(ths(stay))
        .map(|th| (th, (v - th).abs() / th.abs().max(1e-12)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// Compares computed bits with golden bits. Every mismatch is reported with
/// its raw value and the nearest threshold; returns the mismatches that are
/// *not* tolerable (raw value farther than `rel_tol` from a threshold, or more
/// than `max_per_feature` frames of one feature).
fn compare(
    label: &str,
    got: &FeatureMatrix,
    want: &[u64],
    raw: &RawFeatures,
    rel_tol: f64,
    max_per_feature: usize,
) -> Vec<String> {
    let set = FeatureSet::standard();
    let mut bad = Vec::new();
    assert_eq!(got.n_frames(), want.len(), "{label}: frame count");
    for id in 1..=39u8 {
        let bit = 1u64 << (id - 1);
        let frames: Vec<usize> = (0..want.len())
            .filter(|&t| (got.row(t) ^ want[t]) & bit != 0)
            .collect();
        if frames.is_empty() {
            continue;
        }
        let (on, stay) = set.scaled_tests(id, raw.body_units()).unwrap();
        let mut tolerable = frames.len() <= max_per_feature;
        for &t in &frames {
            let v = raw.get(t, id).unwrap();
            let (th, rel) = nearest_threshold(v, on, stay);
            // a flip may also come from the hysteresis state of the previous frame
            let prev_close =
                t > 0 && nearest_threshold(raw.get(t - 1, id).unwrap(), on, stay).1 <= rel_tol;
            eprintln!(
                "{label}: F{id} frame {t}: got {} want {}; raw {v:.9e}, nearest threshold {th:.9e} (rel {rel:.2e})",
                got.get(t, id) as u8,
                (want[t] & bit != 0) as u8
            );
            if rel > rel_tol && !prev_close {
                tolerable = false;
            }
        }
        if !tolerable {
            bad.push(format!("{label}: F{id} differs at frames {frames:?}"));
        }
    }
    bad
}

const POSITION_CASES: [(&str, &str); 3] = [
    (
        "HDM_bd_squat1Reps_001_120.json",
        "features/hdm05/squat1Reps/HDM_bd_squat1Reps_001_120.amc.csv",
    ),
    ("02_01.json", "features/cmu/02_walk/02_01.amc.csv"),
    (
        "dataset-1_walk_normal_001.json",
        "features/bvh/bandai-namco-1/dataset-1_walk_normal_001.bvh.csv",
    ),
];

#[test]
fn golden_positions_reproduce_golden_bits() {
    let Some(golden) = golden_dir() else { return };
    let set = FeatureSet::standard();
    let mut bad = Vec::new();
    for (json, csv) in POSITION_CASES {
        let motion = load_positions_json(&golden.join("positions").join(json));
        let want = load_bits_csv(&golden.join(csv));
        let got = set.compute(&motion);
        let raw = set.compute_raw(&motion);
        bad.extend(compare(json, &got, &want, &raw, 1e-5, 2));
    }
    assert!(bad.is_empty(), "mismatches:\n{}", bad.join("\n"));
}

#[test]
fn body_units_match_the_golden_json() {
    let Some(golden) = golden_dir() else { return };
    for (json, _) in POSITION_CASES {
        let path = golden.join("positions").join(json);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let u = relmo::features::BodyUnits::measure(&load_positions_json(&path));
        let bu = &v["body_units"];
        for (name, got) in [
            ("hl", u.hl),
            ("hlL", u.hl_left),
            ("sw", u.sw),
            ("hw", u.hw),
            ("cl", u.cl),
            ("bl", u.bl),
        ] {
            let want = bu[name].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-6 * want.abs(),
                "{json}: {name} = {got}, golden {want}"
            );
        }
    }
}

#[test]
fn raw_values_match_the_golden_raw_csv() {
    let Some(golden) = golden_dir() else { return };
    let motion = load_positions_json(&golden.join("positions/HDM_bd_squat1Reps_001_120.json"));
    let want = load_raw_csv(&golden.join("features-raw-HDM_bd_squat1Reps_001_120.csv"));
    let raw = FeatureSet::standard().compute_raw(&motion);
    assert_eq!(raw.n_frames(), want.len());
    let mut worst = Vec::new();
    for id in 1..=39u8 {
        let col = raw.column(id).unwrap();
        for (t, row) in want.iter().enumerate() {
            let (g, w) = (col[t], row[id as usize - 1]);
            // the CSV has 6 significant digits; angles near 0 and values near 0 get an absolute floor
            let scale = match id {
                7 | 8 | 20 | 21 | 27..=30 | 32 => 1e-2,
                _ => 1e-5,
            };
            let tol = 1e-4 * w.abs() + scale;
            if (g - w).abs() > tol {
                worst.push(format!("F{id} frame {t}: computed {g}, golden {w}"));
            }
        }
    }
    assert!(
        worst.is_empty(),
        "{} raw mismatches, first: {:?}",
        worst.len(),
        &worst[..worst.len().min(20)]
    );
}

fn golden_feature_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            golden_feature_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "csv") {
            out.push(p);
        }
    }
}

/// Loads a corpus motion the way `relmo features` does; AMC at the rate of
/// `labels.csv` (120 Hz, the backflip 60 Hz), BVH at its own `Frame Time`.
fn load_corpus_motion(data: &Path, rel: &str) -> StandardTrajectories {
    let row = relmo::corpus::read(&data.join("labels.csv"))
        .unwrap()
        .into_iter()
        .find(|r| r.rel == rel)
        .unwrap_or_else(|| panic!("{rel} not in labels.csv"));
    relmo::mocap::io::load_standard_with(&row.path, row.skeleton.as_deref(), &row.load_options())
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The one corpus file whose last frame is truncated (algorithms.md correction 11).
const TRUNCATED: &str = "cmu/golf/golf_01.amc";

#[test]
fn every_golden_feature_file_is_reproduced() {
    let Some(golden) = golden_dir() else { return };
    let data = common::data_dir().unwrap();
    let mut files = Vec::new();
    golden_feature_files(&golden.join("features"), &mut files);
    files.sort();
    assert!(
        files.len() >= 100,
        "only {} golden feature files",
        files.len()
    );
    let set = FeatureSet::standard();
    let mut bad = Vec::new();
    let mut exact = 0;
    for csv in &files {
        let rel = csv
            .strip_prefix(golden.join("features"))
            .unwrap()
            .to_string_lossy()
            .to_string();
        let rel = rel.strip_suffix(".csv").unwrap().to_string();
        let motion = load_corpus_motion(&data, &rel);
        let want = load_bits_csv(csv);
        let got = set.compute(&motion);
        let (got, raw, want) = if got.n_frames() + 1 == want.len() && rel == TRUNCATED {
            // Correction 11: the loader drops the truncated last frame. The
            // golden file keeps it, with the bones missing from it carried over
            // from the frame before (checked by hand: that reproduces the golden
            // file exactly). Every frame we keep must match.
            let keep = got.n_frames();
            eprintln!("{rel}: truncated last frame dropped; comparing frames 0..{keep}");
            let rows = got.rows()[..keep].to_vec();
            let m = FeatureMatrix::from_rows(
                got.fps(),
                rows,
                got.feature_mask(),
                set.mirror_permutation(),
            );
            (m, set.compute_raw(&motion), want[..keep].to_vec())
        } else if got.n_frames() != want.len() {
            bad.push(format!(
                "{rel}: {} frames, golden {}",
                got.n_frames(),
                want.len()
            ));
            continue;
        } else {
            let raw = set.compute_raw(&motion);
            (got, raw, want)
        };
        let b = compare(&rel, &got, &want, &raw, 1e-5, 2);
        if b.is_empty() && got.rows() == want.as_slice() {
            exact += 1;
        }
        bad.extend(b);
    }
    eprintln!(
        "{exact} of {} golden feature files reproduced exactly",
        files.len()
    );
    assert!(
        bad.is_empty(),
        "{} intolerable mismatches:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
