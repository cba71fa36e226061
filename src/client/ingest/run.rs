//! Running an ingest: skip what the server holds, upload the rest in
//! batches, wait for their tasks, and retry a rejected request without the
//! files it names.

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::sync::Mutex;

use super::super::{Client, ClientError, FileFailure, UploadFile, UploadRequest};
use super::{Failure, IngestError, IngestOptions, IngestPlan, Observer, PlannedFile, Summary};

/// Files sharing a skeleton, label and rate, with distinct base names (the
/// server reports errors by base name).
#[derive(Debug)]
struct Batch {
    skeleton: Option<PathBuf>,
    label: Option<String>,
    fps: Option<f64>,
    files: Vec<PlannedFile>,
}

fn base_name(s: &str) -> &str {
    s.rsplit(['/', '\\']).next().unwrap_or(s)
}

fn make_batches(files: Vec<PlannedFile>, size: usize) -> Vec<Batch> {
    let mut groups: Vec<Batch> = Vec::new();
    for f in files {
        let fits = |b: &Batch| {
            b.skeleton == f.skeleton
                && b.label == f.label
                && b.fps.map(f64::to_bits) == f.fps.map(f64::to_bits)
                && b.files.len() < size
                && b.files
                    .iter()
                    .all(|g| !base_name(&g.rel).eq_ignore_ascii_case(base_name(&f.rel)))
        };
        match groups.iter_mut().rev().find(|b| fits(b)) {
            Some(b) => b.files.push(f),
            None => groups.push(Batch {
                skeleton: f.skeleton.clone(),
                label: f.label.clone(),
                fps: f.fps,
                files: vec![f],
            }),
        }
    }
    groups
}

/// Strips a leading `name:line: ` or `name: ` (the server's messages repeat them).
fn strip_prefix(message: &str, name: &str, line: Option<usize>) -> String {
    let with_line = line.map(|l| format!("{name}:{l}: "));
    if let Some(p) = with_line.filter(|p| message.starts_with(p.as_str())) {
        return message[p.len()..].to_string();
    }
    message
        .strip_prefix(&format!("{name}: "))
        .unwrap_or(message)
        .to_string()
}

fn failure_of(rel: &str, f: &FileFailure) -> Failure {
    Failure {
        file: rel.to_string(),
        line: f.line,
        code: f.code.clone(),
        message: strip_prefix(&f.message, &f.file, f.line),
    }
}

#[derive(Default)]
struct Outcome {
    uploaded: usize,
    stored: usize,
    duplicates: usize,
    frames: usize,
    failures: Vec<Failure>,
}

fn run_batch(
    client: &Client,
    b: Batch,
    opts: &IngestOptions,
    obs: &dyn Observer,
) -> Result<Outcome, ClientError> {
    let mut out = Outcome::default();
    let fail_all =
        |out: &mut Outcome, files: &mut Vec<(PlannedFile, Vec<u8>)>, code: &str, message: &str| {
            for (f, _) in files.drain(..) {
                obs.log(&format!("failed: {}: {message}", f.rel));
                out.failures.push(Failure {
                    file: f.rel,
                    line: None,
                    code: code.to_string(),
                    message: message.to_string(),
                });
                obs.advance(1, 0);
            }
        };
    let mut files: Vec<(PlannedFile, Vec<u8>)> = Vec::new();
    for f in b.files {
        match std::fs::read(&f.path) {
            Ok(bytes) => files.push((f, bytes)),
            Err(e) => {
                out.failures.push(Failure {
                    file: f.rel,
                    line: None,
                    code: "unreadable_file".into(),
                    message: e.to_string(),
                });
                obs.advance(1, 0);
            }
        }
    }
    let skeleton = match &b.skeleton {
        None => None,
        Some(p) => match std::fs::read(p) {
            Ok(bytes) => Some(UploadFile {
                name: p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "skeleton.asf".into()),
                bytes,
            }),
            Err(e) => {
                let msg = format!("skeleton {}: {e}", p.display());
                fail_all(&mut out, &mut files, "unreadable_skeleton", &msg);
                return Ok(out);
            }
        },
    };
    while !files.is_empty() {
        let req = UploadRequest {
            motions: files
                .iter()
                .map(|(f, bytes)| UploadFile {
                    name: base_name(&f.rel).to_string(),
                    bytes: bytes.clone(),
                })
                .collect(),
            skeleton: skeleton.clone(),
            label: b.label.clone(),
            fps: b.fps,
            marker_map: opts.marker_map.clone(),
        };
        match client.upload(&req) {
            Ok(task) => {
                out.uploaded += files.len();
                let mut seen = task.progress;
                let done = client.wait_task(&task.id, opts.poll, |t| {
                    let (df, dn) = (
                        t.progress.frames.saturating_sub(seen.frames),
                        t.progress.done.saturating_sub(seen.done),
                    );
                    if df > 0 || dn > 0 {
                        obs.advance(dn, df);
                    }
                    seen = t.progress;
                })?;
                // Items the task never reached (it failed early) still count as finished here.
                obs.advance(files.len().saturating_sub(done.progress.done), 0);
                out.stored += done.motion_ids.len();
                out.duplicates += done.duplicates.len();
                out.frames += done.progress.frames;
                let by_name: HashMap<String, &str> = files
                    .iter()
                    .map(|(f, _)| (base_name(&f.rel).to_ascii_lowercase(), f.rel.as_str()))
                    .collect();
                for e in &done.errors {
                    let rel = by_name
                        .get(&e.file.to_ascii_lowercase())
                        .map(|s| s.to_string())
                        .unwrap_or_else(|| format!("(task {})", done.id));
                    let f = failure_of(&rel, e);
                    obs.log(&format!("failed: {f}"));
                    out.failures.push(f);
                }
                obs.log(&format!(
                    "task {}: {} files, {} stored, {} already present, {} frames",
                    done.id,
                    files.len(),
                    done.motion_ids.len(),
                    done.duplicates.len(),
                    done.progress.frames
                ));
                files.clear();
            }
            Err(e @ ClientError::Api { .. }) => {
                let ClientError::Api {
                    status,
                    ref code,
                    ref message,
                    ..
                } = e
                else {
                    unreachable!()
                };
                let per_file = e.file_errors();
                let mut removed = false;
                for fe in &per_file {
                    let skel_name = skeleton.as_ref().map(|s| s.name.as_str());
                    if let Some(i) = files
                        .iter()
                        .position(|(f, _)| base_name(&f.rel).eq_ignore_ascii_case(&fe.file))
                    {
                        let (f, _) = files.remove(i);
                        let fail = failure_of(&f.rel, fe);
                        obs.log(&format!("failed: {fail}"));
                        out.failures.push(fail);
                        obs.advance(1, 0);
                        removed = true;
                    } else if skel_name.is_some_and(|s| s.eq_ignore_ascii_case(&fe.file)) {
                        let msg = match fe.line {
                            Some(l) => format!(
                                "skeleton {}:{l}: {}",
                                fe.file,
                                strip_prefix(&fe.message, &fe.file, fe.line)
                            ),
                            None => format!(
                                "skeleton {}: {}",
                                fe.file,
                                strip_prefix(&fe.message, &fe.file, None)
                            ),
                        };
                        fail_all(&mut out, &mut files, &fe.code, &msg);
                        removed = true;
                    }
                }
                if !removed {
                    // Not tied to a file (a bad option, too large, unauthorised…): the whole batch fails.
                    let msg = format!("server answered {status} {code}: {message}");
                    fail_all(&mut out, &mut files, code, &msg);
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

/// Checks the server's catalogue, uploads what it lacks and waits for it.
///
/// Returns an error only when the server cannot be used at all (unreachable,
/// or answering nonsense); files that fail are listed in the summary.
pub fn run(
    client: &Client,
    plan: IngestPlan,
    opts: &IngestOptions,
    obs: &dyn Observer,
) -> Result<Summary, IngestError> {
    if opts.batch == 0 || opts.jobs == 0 {
        return Err(IngestError::Options(
            "--batch and --jobs must be at least 1".into(),
        ));
    }
    let stored: HashSet<String> = client
        .motions()?
        .into_iter()
        .map(|m| m.motion_blob)
        .collect();
    let mut summary = Summary {
        found: plan.files.len() + plan.failures.len(),
        failures: plan.failures,
        ..Summary::default()
    };
    let (present, todo): (Vec<_>, Vec<_>) = plan
        .files
        .into_iter()
        .partition(|f| stored.contains(&f.hash));
    summary.already_present = present.len();
    obs.start(todo.len(), present.len());
    let queue = Mutex::new(
        make_batches(todo, opts.batch)
            .into_iter()
            .collect::<VecDeque<_>>(),
    );
    let results = Mutex::new(Vec::new());
    let fatal: Mutex<Option<ClientError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..opts.jobs {
            s.spawn(|| loop {
                if fatal.lock().expect("lock").is_some() {
                    return;
                }
                let Some(b) = queue.lock().expect("lock").pop_front() else {
                    return;
                };
                match run_batch(client, b, opts, obs) {
                    Ok(o) => results.lock().expect("lock").push(o),
                    Err(e) => {
                        fatal.lock().expect("lock").get_or_insert(e);
                        return;
                    }
                }
            });
        }
    });
    if let Some(e) = fatal.into_inner().expect("lock") {
        return Err(e.into());
    }
    for o in results.into_inner().expect("lock") {
        summary.uploaded += o.uploaded;
        summary.stored += o.stored;
        summary.duplicates += o.duplicates;
        summary.frames += o.frames;
        summary.failures.extend(o.failures);
    }
    summary
        .failures
        .sort_by(|a, b| (&a.file, a.line).cmp(&(&b.file, b.line)));
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_share_skeleton_label_rate_and_have_distinct_names() {
        let f = |rel: &str, skel: Option<&str>, label: Option<&str>| PlannedFile {
            path: PathBuf::from(rel),
            rel: rel.into(),
            skeleton: skel.map(PathBuf::from),
            label: label.map(str::to_string),
            fps: None,
            hash: String::new(),
        };
        let files = vec![
            f("a/1.amc", Some("s.asf"), None),
            f("a/2.amc", Some("s.asf"), None),
            f("b/1.amc", Some("s.asf"), None), // same base name as a/1.amc
            f("c/3.amc", Some("t.asf"), None),
            f("a/4.amc", Some("s.asf"), None),
            f("a/5.amc", Some("s.asf"), Some("x")),
        ];
        let b = make_batches(files, 3);
        let names: Vec<Vec<&str>> = b
            .iter()
            .map(|b| b.files.iter().map(|f| f.rel.as_str()).collect())
            .collect();
        assert_eq!(
            names,
            vec![
                vec!["a/1.amc", "a/2.amc"],
                vec!["b/1.amc", "a/4.amc"],
                vec!["c/3.amc"],
                vec!["a/5.amc"],
            ]
        );
    }

    #[test]
    fn messages_lose_the_repeated_prefix() {
        assert_eq!(
            strip_prefix("x.amc:7: bad bone", "x.amc", Some(7)),
            "bad bone"
        );
        assert_eq!(strip_prefix("x.amc: no frames", "x.amc", None), "no frames");
        assert_eq!(strip_prefix("other", "x.amc", Some(3)), "other");
        let f = Failure {
            file: "d/x.amc".into(),
            line: Some(7),
            code: "parse_error".into(),
            message: "bad bone".into(),
        };
        assert_eq!(f.to_string(), "d/x.amc:7: bad bone");
    }
}
