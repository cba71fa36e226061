//! `relmo-bench corpus build` on the repo's own stick fixture (AMC + ASF, and
//! the same motion written as BVH): the manifest lists files that the
//! readers parse with the frames it says, every file has its own SHA-256,
//! the corpus is as long as asked, and the same seed gives the same bytes.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use relmo::mocap::{io, LoadOptions};
use sha2::{Digest, Sha256};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures")
}

/// A source corpus: the stick as AMC (label walk) and as BVH (label kickLFront1Reps).
fn source(dir: &Path) -> f64 {
    std::fs::create_dir_all(dir.join("stick")).unwrap();
    std::fs::create_dir_all(dir.join("bvh")).unwrap();
    for f in ["stick.asf", "stick.amc"] {
        std::fs::copy(fixtures().join(f), dir.join("stick").join(f)).unwrap();
    }
    let m = io::load_files(
        &fixtures().join("stick.amc"),
        Some(&fixtures().join("stick.asf")),
        &LoadOptions::default(),
    )
    .unwrap()
    .value;
    std::fs::write(
        dir.join("bvh/stick.bvh"),
        relmo::mocap::bvh::write_bvh(&m).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.join("labels.csv"),
        format!(
            "path,format,skeleton,fps,frames,label,subject,source\n\
             stick/stick.asf,asf,,,,,,\n\
             stick/stick.amc,amc,stick/stick.asf,120,{n},walk,fixture,stick\n\
             bvh/stick.bvh,bvh,bvh/stick.bvh,120.0,{n},kickLFront1Reps,fixture,stick\n",
            n = m.n_frames()
        ),
    )
    .unwrap();
    2.0 * m.duration_s()
}

fn build(data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_relmo-bench"))
        .args(["corpus", "build", "--data"])
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// (path, format, skeleton, frames, label) of every motion row.
fn rows(out: &Path) -> Vec<(String, String, String, usize, String)> {
    let text = std::fs::read_to_string(out.join("labels.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "path,format,skeleton,fps,frames,label,subject,source"
    );
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .inspect(|c| assert_eq!(c.len(), 8, "{c:?}"))
        .filter(|c| c[1] != "asf")
        .map(|c| {
            assert_eq!(c[3], "120");
            (
                c[0].to_string(),
                c[1].to_string(),
                c[2].to_string(),
                c[4].parse().unwrap(),
                c[5].to_string(),
            )
        })
        .collect()
}

#[test]
fn a_corpus_is_built_from_the_fixture() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let src_s = source(&data);
    let out = tmp.path().join("corpus");
    let o = build(&data, &out, &["--scale", "8", "--seed", "3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = rows(&out);
    assert!(rows.len() >= 4, "{rows:?}");
    let mut hashes = HashSet::new();
    let mut seconds = 0.0;
    let (mut amc, mut bvh) = (0, 0);
    for (path, format, skel, frames, label) in &rows {
        let bytes = std::fs::read(out.join(path)).unwrap();
        assert!(
            hashes.insert(Sha256::digest(&bytes).to_vec()),
            "{path}: the same bytes as another file"
        );
        let skeleton = (format == "amc").then(|| out.join(skel));
        let m = io::load_files(
            &out.join(path),
            skeleton.as_deref(),
            &LoadOptions::default(),
        )
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .value;
        assert_eq!(m.n_frames(), *frames, "{path}");
        assert!((m.fps() - 120.0).abs() < 1e-3, "{path}: {}", m.fps());
        seconds += m.duration_s();
        match format.as_str() {
            "amc" => {
                amc += 1;
                assert!(["walk", ""].contains(&label.as_str()), "{label}");
            }
            _ => {
                bvh += 1;
                assert!(
                    ["kickLFront1Reps", "kickRFront1Reps", ""].contains(&label.as_str()),
                    "{label}"
                );
            }
        }
    }
    assert!(amc > 0 && bvh > 0, "{amc} AMC, {bvh} BVH");
    assert!(
        seconds >= 8.0 * src_s * 0.999,
        "{seconds} s of {src_s} s × 8"
    );

    // The same seed gives the same bytes; another seed other bytes.
    let again = tmp.path().join("again");
    assert!(build(&data, &again, &["--scale", "8", "--seed", "3"])
        .status
        .success());
    for (path, ..) in &rows {
        assert_eq!(
            std::fs::read(out.join(path)).unwrap(),
            std::fs::read(again.join(path)).unwrap(),
            "{path}"
        );
    }
    assert_eq!(
        std::fs::read(out.join("labels.csv")).unwrap(),
        std::fs::read(again.join("labels.csv")).unwrap()
    );

    // A corpus is not written over without --force; with it, it is replaced.
    let o = build(&data, &out, &["--scale", "8", "--seed", "4"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
    let o = build(&data, &out, &["--scale", "8", "--seed", "4", "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let other = self::rows(&out);
    let first = |r: &[(String, String, String, usize, String)]| {
        std::fs::read(out.join(&r[0].0)).map(|b| Sha256::digest(&b).to_vec())
    };
    assert!(!hashes.contains(&first(&other).unwrap()));
}
