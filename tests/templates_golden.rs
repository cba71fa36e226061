//! Issue 5, item 8: learning from the shared HDM05 clips reproduces the 11
//! golden class templates of `../shared/golden/templates/` (learnt by the
//! authors' toolbox): every real value to print precision (10 significant
//! digits) and every quantised cell exactly.
//!
//! Data: `RELMO_DATA_DIR` (default `<manifest>/../shared/data`); without it
//! the test prints a notice and passes, unless `CI=true`.

mod common;

use std::path::{Path, PathBuf};

use relmo::features::{FeatureMatrix, FeatureSet};
use relmo::templates::{learn_template, LearnOptions, MotionTemplate, DEFAULT_DELTA};

/// The 30 Hz features of one HDM05 clip (its actor's ASF from the file name).
fn features_30hz(data: &Path, clip: &Path) -> FeatureMatrix {
    let name = clip.file_name().unwrap().to_str().unwrap();
    let actor = name.split('_').nth(1).unwrap();
    let asf = data.join("hdm05").join(format!("HDM_{actor}.asf"));
    let traj = relmo::mocap::io::load_standard(clip, Some(&asf), None).unwrap();
    FeatureSet::standard().compute(&traj).decimate_to(30.0)
}

/// `<class>.real.csv` / `.quantized.csv`: row 1 weights, rows 2–40 F1–F39.
fn read_golden(path: &Path) -> (Vec<f64>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut rows = text.lines().map(|l| {
        l.split(',')
            .map(|x| x.trim().parse::<f64>().unwrap())
            .collect::<Vec<f64>>()
    });
    let w = rows.next().unwrap();
    (w, rows.collect())
}

fn class_clips(data: &Path, class: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(data.join("hdm05").join(class))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("amc")))
        .collect();
    v.sort_by(|a, b| a.file_name().unwrap().cmp(b.file_name().unwrap()));
    v
}

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300).max(1e-12)
}

#[test]
fn golden_templates_are_reproduced() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let golden = common::golden_dir(&data).join("templates");
    let mut classes: Vec<String> = std::fs::read_dir(&golden)
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().into_string().unwrap();
            n.strip_suffix(".real.csv").map(str::to_string)
        })
        .collect();
    classes.sort();
    assert_eq!(classes.len(), 11, "golden templates");
    let mut worst = 0.0f64;
    let (mut cells, mut cell_diffs) = (0usize, 0usize);
    for class in &classes {
        let clips: Vec<FeatureMatrix> = class_clips(&data, class)
            .iter()
            .map(|p| features_30hz(&data, p))
            .collect();
        assert_eq!(clips.len(), 6, "{class}: clips");
        let (t, report) = learn_template(class, &clips, &LearnOptions::default()).unwrap();
        let (gw, grows) = read_golden(&golden.join(format!("{class}.real.csv")));
        let (_, gq) = read_golden(&golden.join(format!("{class}.quantized.csv")));
        assert_eq!(
            t.len(),
            gw.len(),
            "{class}: template length (iterations {})",
            report.iterations
        );
        assert_eq!(grows.len(), 39);
        let q = t.quantize(DEFAULT_DELTA).to_template();
        let mut class_worst = 0.0f64;
        let mut class_cells = 0usize;
        for k in 0..t.len() {
            class_worst = class_worst.max(rel_diff(t.weights()[k], gw[k]));
            for (r, id) in (1..=39u8).enumerate() {
                class_worst = class_worst.max(rel_diff(t.get(id, k).unwrap(), grows[r][k]));
                cells += 1;
                if q.get(id, k).unwrap() != gq[r][k] {
                    class_cells += 1;
                }
            }
        }
        eprintln!(
            "{class}: K = {}, {} iterations, max relative difference {class_worst:.2e}, {class_cells} quantised cells differ",
            t.len(),
            report.iterations
        );
        worst = worst.max(class_worst);
        cell_diffs += class_cells;
    }
    eprintln!(
        "all: max relative difference {worst:.2e}; {cell_diffs} of {cells} quantised cells differ"
    );
    assert_eq!(cell_diffs, 0, "quantised cells differ");
    assert!(worst < 1e-9, "max relative difference {worst:e}");
}

#[test]
fn golden_json_round_trip() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let golden = common::golden_dir(&data).join("templates");
    let (w, rows) = read_golden(&golden.join("squat1Reps.real.csv"));
    let cols: Vec<Vec<f64>> = (0..w.len())
        .map(|k| rows.iter().map(|r| r[k]).collect())
        .collect();
    let t = MotionTemplate::new("squat1Reps", (1..=39).collect(), 30.0, cols, w).unwrap();
    let back = MotionTemplate::from_json_str(&t.to_json_string()).unwrap();
    assert_eq!(back, t);
}
