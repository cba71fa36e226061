//! Planning an ingest: the walk of DIR, each AMC's skeleton, label and
//! rate, and the hash of every file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::labels::{canonical, label_of, read_labels};
use super::{Failure, IngestError, IngestOptions, IngestPlan, LabelSource, PlannedFile};
use crate::store::sha256_hex;

fn ext_lower(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> IngestError + '_ {
    move |source| IngestError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Every file under `dir`, sorted, not following symbolic links to folders.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), IngestError> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .collect::<Result<_, _>>()
        .map_err(io_err(dir))?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let ft = e.file_type().map_err(io_err(&e.path()))?;
        if ft.is_dir() {
            walk(&e.path(), out)?;
        } else {
            out.push(e.path());
        }
    }
    Ok(())
}

/// The ASF for `amc`: in its folder or the nearest parent up to `root`.
fn find_skeleton(
    amc: &Path,
    root: &Path,
    asfs: &BTreeMap<PathBuf, Vec<PathBuf>>,
) -> Result<PathBuf, String> {
    let stem = amc
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mut dir = amc.parent();
    while let Some(d) = dir {
        if let Some(cands) = asfs.get(d) {
            if cands.len() == 1 {
                return Ok(cands[0].clone());
            }
            let best = cands
                .iter()
                .filter_map(|c| {
                    let s = c.file_stem()?.to_string_lossy().to_ascii_lowercase();
                    stem.starts_with(&s).then_some((s.len(), c))
                })
                .max_by_key(|(n, _)| *n);
            return match best {
                Some((_, c)) => Ok(c.clone()),
                None => Err(format!(
                    "{} skeletons in {} and none named like the file; give --skeleton or a --labels CSV",
                    cands.len(),
                    d.display()
                )),
            };
        }
        if d == root {
            break;
        }
        dir = d.parent();
    }
    Err(
        "no .asf skeleton in its folder or a parent folder; give --skeleton or a --labels CSV"
            .into(),
    )
}

fn rel_of(path: &Path, root: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// Finds, describes and hashes the motion files under `dir`.
pub fn plan(dir: &Path, opts: &IngestOptions) -> Result<IngestPlan, IngestError> {
    if let Some(f) = opts.fps {
        if !(f.is_finite() && f > 0.0) {
            return Err(IngestError::Options(format!(
                "--fps {f} is not a frame rate"
            )));
        }
    }
    let meta = std::fs::metadata(dir).map_err(io_err(dir))?;
    if !meta.is_dir() {
        return Err(IngestError::Options(format!(
            "{} is not a folder",
            dir.display()
        )));
    }
    let mut all = Vec::new();
    walk(dir, &mut all)?;
    let mut asfs: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    for p in all.iter().filter(|p| ext_lower(p) == "asf") {
        if let Some(d) = p.parent() {
            asfs.entry(d.to_path_buf()).or_default().push(p.clone());
        }
    }
    let labels = match &opts.labels {
        LabelSource::Csv(csv) => Some(read_labels(csv)?),
        _ => None,
    };
    let mut plan = IngestPlan::default();
    let mut pending = Vec::new();
    for p in all
        .iter()
        .filter(|p| matches!(ext_lower(p).as_str(), "amc" | "bvh" | "c3d"))
    {
        let rel = rel_of(p, dir);
        let is_amc = ext_lower(p) == "amc";
        let row = labels
            .as_ref()
            .and_then(|l| l.get(&canonical(p)))
            .cloned()
            .unwrap_or_default();
        let label = label_of(&opts.labels, &row, p, dir);
        let skeleton = if !is_amc {
            None
        } else if let Some(s) = &opts.skeleton {
            Some(s.clone())
        } else if let Some(s) = &row.skeleton {
            Some(s.clone())
        } else {
            match find_skeleton(p, dir, &asfs) {
                Ok(s) => Some(s),
                Err(message) => {
                    plan.failures.push(Failure {
                        file: rel,
                        line: None,
                        code: "no_skeleton".into(),
                        message,
                    });
                    continue;
                }
            }
        };
        pending.push(PlannedFile {
            path: p.clone(),
            rel,
            skeleton,
            label,
            fps: if is_amc { row.fps.or(opts.fps) } else { None },
            hash: String::new(),
        });
    }
    // Reading and hashing is most of planning a large folder: on every
    // core, in the folder's order.
    use rayon::prelude::*;
    let hashed: Vec<Result<PlannedFile, Failure>> = pending
        .into_par_iter()
        .map(|mut f| match std::fs::read(&f.path) {
            Ok(bytes) => {
                f.hash = sha256_hex(&bytes);
                Ok(f)
            }
            Err(e) => Err(Failure {
                file: f.rel,
                line: None,
                code: "unreadable_file".into(),
                message: e.to_string(),
            }),
        })
        .collect();
    for h in hashed {
        match h {
            Ok(f) => plan.files.push(f),
            Err(failure) => plan.failures.push(failure),
        }
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path, text: &str) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    #[test]
    fn skeletons_labels_and_hashes_are_planned() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        // HDM05-like: actor ASFs one folder up, several of them.
        touch(&r.join("hdm/HDM_bd.asf"), "a");
        touch(&r.join("hdm/HDM_bk.asf"), "b");
        touch(&r.join("hdm/kick/HDM_bk_kick_001_120.amc"), "1");
        touch(&r.join("hdm/kick/HDM_xx_kick_001_120.AMC"), "2");
        // CMU-like: one ASF beside the AMC.
        touch(&r.join("cmu/walk/12.asf"), "c");
        touch(&r.join("cmu/walk/02_01.amc"), "3");
        touch(&r.join("bvh/bow.bvh"), "4");
        touch(&r.join("c3d/trial.C3D"), "5");
        touch(&r.join("notes.txt"), "x");
        let opts = IngestOptions {
            labels: LabelSource::FromDir,
            ..IngestOptions::default()
        };
        let p = plan(r, &opts).unwrap();
        let rels: Vec<&str> = p.files.iter().map(|f| f.rel.as_str()).collect();
        assert_eq!(
            rels,
            [
                "bvh/bow.bvh",
                "c3d/trial.C3D",
                "cmu/walk/02_01.amc",
                "hdm/kick/HDM_bk_kick_001_120.amc"
            ]
        );
        assert_eq!(p.files[0].skeleton, None);
        assert_eq!(p.files[0].label.as_deref(), Some("bvh"));
        assert_eq!(p.files[1].skeleton, None);
        assert_eq!(p.files[1].fps, None);
        assert_eq!(p.files[2].skeleton, Some(r.join("cmu/walk/12.asf")));
        assert_eq!(p.files[3].skeleton, Some(r.join("hdm/HDM_bk.asf")));
        assert_eq!(p.files[3].label.as_deref(), Some("kick"));
        assert_eq!(p.files[3].hash, sha256_hex(b"1"));
        assert_eq!(p.failures.len(), 1);
        assert_eq!(p.failures[0].file, "hdm/kick/HDM_xx_kick_001_120.AMC");
        assert_eq!(p.failures[0].code, "no_skeleton");
    }

    #[test]
    fn a_labels_csv_gives_label_skeleton_and_rate() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        touch(&r.join("a/x.amc"), "1");
        touch(&r.join("s/actor.asf"), "s");
        touch(&r.join("b.bvh"), "2");
        touch(
            &r.join("labels.csv"),
            "path,format,skeleton,fps,frames,label\n\
             a/x.amc,amc,s/actor.asf,60,10,jump\n\
             b.bvh,bvh,b.bvh,30.0,5,bow\n\
             s/actor.asf,asf,,,,\n",
        );
        let opts = IngestOptions {
            labels: LabelSource::Csv(r.join("labels.csv")),
            ..IngestOptions::default()
        };
        let p = plan(r, &opts).unwrap();
        assert!(p.failures.is_empty(), "{:?}", p.failures);
        assert_eq!(p.files.len(), 2);
        let (x, b) = (&p.files[0], &p.files[1]);
        assert_eq!(
            (x.rel.as_str(), x.label.as_deref(), x.fps),
            ("a/x.amc", Some("jump"), Some(60.0))
        );
        assert_eq!(x.skeleton, Some(r.join("s/actor.asf")));
        // BVH: the file carries its rate; its own path in the skeleton column is not an ASF.
        assert_eq!(
            (b.label.as_deref(), b.fps, b.skeleton.clone()),
            (Some("bow"), None, None)
        );

        touch(&r.join("bad.csv"), "file,label\nx,y\n");
        let e = plan(
            r,
            &IngestOptions {
                labels: LabelSource::Csv(r.join("bad.csv")),
                ..IngestOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("bad.csv:1: header"), "{e}");
        touch(&r.join("bad2.csv"), "path,fps\na/x.amc,fast\n");
        let e = plan(
            r,
            &IngestOptions {
                labels: LabelSource::Csv(r.join("bad2.csv")),
                ..IngestOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("bad2.csv:2: fps \"fast\""), "{e}");
    }
}
