//! `relmo index build` and `relmo query` end to end (issue 4, item 6), on
//! files of the shared corpus.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn relmo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_relmo"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("relmo-index-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A manifest of a few labelled motions (AMC and BVH), written beside the
/// test's temp folder with absolute paths.
fn manifest(data: &Path, dir: &Path) -> (PathBuf, Vec<common::Row>) {
    let rows: Vec<common::Row> = common::motions(data)
        .into_iter()
        .filter(|r| {
            r.label.starts_with("kickLFront")
                || r.label.starts_with("squat")
                || (r.format == "bvh" && r.label == "walk")
        })
        .collect();
    let mut text = String::from("path,skeleton\n");
    for r in &rows {
        let skel = r
            .skeleton
            .as_ref()
            .map(|s| s.display().to_string())
            .unwrap_or_default();
        text.push_str(&format!("{},{}\n", r.path.display(), skel));
    }
    let m = dir.join("manifest.csv");
    std::fs::write(&m, text).unwrap();
    (m, rows)
}

#[test]
fn build_then_query_finds_the_example_itself() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = temp_dir("roundtrip");
    let (m, rows) = manifest(&data, &dir);
    let out = dir.join("ix");
    let (ok, stdout, stderr) = run(relmo().args(["index", "build", "--out"]).arg(&out).arg(&m));
    assert!(ok, "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(summary["documents"], rows.len());
    assert!(out.join("index.bin").is_file() && out.join("documents.json").is_file());
    let table: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("documents.json")).unwrap()).unwrap();
    assert_eq!(table.as_array().unwrap().len(), rows.len());

    let kick = rows
        .iter()
        .filter(|r| r.label.starts_with("kickLFront"))
        .max_by_key(|r| r.frames)
        .unwrap();
    // the middle half of the clip, aligned to the 30 Hz grid (step 4 at 120 Hz)
    let from = kick.frames / 4 / 4 * 4;
    let to = from + kick.frames / 2 / 4 * 4 - 1;
    for (mode, sel) in [
        ("adaptive", vec!["--features", "17,18,20,21"]),
        ("adaptive", vec!["--body-part", "legs"]),
        // with whole sub-indices a fuzzy query is exact (with don't cares, the
        // database's finer segmentation need not match one segment per position)
        ("fuzzy", vec!["--features", "upper"]),
        ("exact", vec!["--features", "mix", "--mismatches", "1"]),
        ("exact", vec!["--features", "lower"]),
    ] {
        let mut cmd = relmo();
        cmd.args(["query", "--index"])
            .arg(&out)
            .arg("--example")
            .arg(&kick.path);
        cmd.arg("--skeleton").arg(kick.skeleton.as_ref().unwrap());
        cmd.args(["--from", &from.to_string(), "--to", &to.to_string()]);
        cmd.args(["--mode", mode, "--limit", "100000"]);
        cmd.args(&sel);
        let (ok, stdout, stderr) = run(&mut cmd);
        assert!(ok, "{mode} {sel:?}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert!(v["took_us"].is_u64());
        let hits = v["hits"].as_array().unwrap();
        let me = kick.path.display().to_string();
        // the clip's own frames lie inside one hit on its document
        let found = hits.iter().any(|h| {
            h["document"] == me.as_str()
                && h["start_frame"].as_u64().unwrap() <= from as u64
                && h["end_frame"].as_u64().unwrap() >= to as u64
        });
        assert!(
            found,
            "{mode} {sel:?}: the example is not among {} hits",
            hits.len()
        );
        for h in hits {
            let s = h["score"].as_f64().unwrap();
            assert!(s > 0.0 && s <= 1.0);
            assert!(h["start_frame"].as_u64() <= h["end_frame"].as_u64());
        }
        let scores: Vec<f64> = hits.iter().map(|h| h["score"].as_f64().unwrap()).collect();
        assert!(scores.windows(2).all(|w| w[0] >= w[1]), "sorted by score");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_inputs_are_errors_with_messages() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = temp_dir("errors");
    let (m, rows) = manifest(&data, &dir);
    let out = dir.join("ix");
    assert!(run(relmo().args(["index", "build", "--out"]).arg(&out).arg(&m)).0);
    let amc = rows.iter().find(|r| r.format == "amc").unwrap();
    // AMC without a skeleton
    let (ok, _, err) = run(relmo()
        .args(["index", "build", "--out"])
        .arg(dir.join("x"))
        .arg(&amc.path));
    assert!(!ok && err.contains("--skeleton"), "{err}");
    let query = |extra: &[&str]| {
        let mut cmd = relmo();
        cmd.args(["query", "--index"])
            .arg(&out)
            .arg("--example")
            .arg(&amc.path);
        cmd.arg("--skeleton").arg(amc.skeleton.as_ref().unwrap());
        cmd.args(extra);
        run(&mut cmd)
    };
    let (ok, _, err) = query(&["--features", "40"]);
    assert!(!ok && err.contains("feature 40"), "{err}");
    let (ok, _, err) = query(&["--body-part", "tail"]);
    assert!(!ok && err.contains("tail"), "{err}");
    let (ok, _, err) = query(&["--mode", "exact", "--features", "17"]);
    assert!(!ok && err.contains("exact mode"), "{err}");
    let (ok, _, err) = query(&["--mode", "adaptive", "--mismatches", "1"]);
    assert!(!ok && err.contains("--mismatches"), "{err}");
    let (ok, _, err) = query(&["--from", "10", "--to", "999999"]);
    assert!(!ok && err.contains("999999"), "{err}");
    // a damaged index file
    let bin = out.join("index.bin");
    let mut bytes = std::fs::read(&bin).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x55;
    std::fs::write(&bin, &bytes).unwrap();
    let (ok, _, err) = query(&[]);
    assert!(!ok && err.contains("corrupt index"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
