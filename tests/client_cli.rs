//! The CLI's client mode against the real server binary: `relmo ingest`
//! (catalogue afterwards, failures with file and line, exit code, resuming
//! without uploading again) and `relmo query|annotate|classify --server`
//! (the same answers as the API gives directly).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use relmo::store::sha256_hex;
use serde_json::{json, Value};

struct Server {
    child: Child,
    base: String,
    _dir: tempfile::TempDir,
}

impl Server {
    fn start() -> Server {
        let dir = tempfile::tempdir().unwrap();
        let (child, base) = common::spawn_server(&dir.path().join("store"));
        Server {
            child,
            base,
            _dir: dir,
        }
    }

    fn get(&self, path: &str) -> Value {
        let r = http().get(format!("{}{path}", self.base)).send().unwrap();
        assert!(r.status().is_success(), "GET {path}: {}", r.status());
        r.json().unwrap()
    }

    fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = http()
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .unwrap();
        (r.status().as_u16(), r.json().unwrap())
    }

    /// Every catalogue record.
    fn motions(&self) -> Vec<Value> {
        let page = self.get("/v1/motions?limit=1000");
        let results = page["results"].as_array().unwrap().clone();
        assert_eq!(page["total"].as_u64().unwrap() as usize, results.len());
        results
    }

    fn n_tasks(&self) -> usize {
        self.get("/v1/tasks?limit=1000")["total"].as_u64().unwrap() as usize
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn http() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder()
        .no_proxy()
        .timeout(Duration::from_secs(120))
        .build()
        .unwrap()
}

fn relmo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(args)
        .env_remove("RELMO_API_KEY")
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json_out(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}\nstderr: {}",
            stdout(o),
            stderr(o)
        )
    })
}

/// `in/stick/{stick.asf, stick.amc, stick_changed.amc, broken.amc}`:
/// a copy with one changed value (other content) and one with a bad line 7.
fn fixture_folder(root: &Path) -> PathBuf {
    let dir = root.join("in");
    let stick = dir.join("stick");
    std::fs::create_dir_all(&stick).unwrap();
    std::fs::copy(common::fixture("stick.asf"), stick.join("stick.asf")).unwrap();
    std::fs::copy(common::fixture("stick.amc"), stick.join("stick.amc")).unwrap();
    let amc = std::fs::read_to_string(common::fixture("stick.amc")).unwrap();
    let lines: Vec<&str> = amc.split('\n').collect();
    assert!(
        lines[4].starts_with("root "),
        "line 5 of stick.amc: {}",
        lines[4]
    );
    assert!(
        lines[6].starts_with("ltibia"),
        "line 7 of stick.amc: {}",
        lines[6]
    );
    let mut changed = lines.clone();
    let root_line = lines[4].replacen("root 0 17", "root 0 18", 1);
    assert_ne!(root_line, lines[4]);
    changed[4] = &root_line;
    std::fs::write(stick.join("stick_changed.amc"), changed.join("\n")).unwrap();
    let mut broken = lines.clone();
    let bad = format!("{} 7", lines[6].trim_end_matches('\r'));
    broken[6] = &bad;
    std::fs::write(stick.join("broken.amc"), broken.join("\n")).unwrap();
    dir
}

#[test]
fn ingest_a_folder_report_the_bad_file_and_resume_without_uploading() {
    let server = Server::start();
    let tmp = tempfile::tempdir().unwrap();
    let dir = fixture_folder(tmp.path());
    let dir_s = dir.to_str().unwrap();

    // Batches of two: broken.amc and stick.amc share a request, which the
    // server rejects for broken.amc; stick.amc must still be stored.
    let o = relmo(&[
        "ingest",
        dir_s,
        "--server",
        &server.base,
        "--label-from-dir",
        "--batch",
        "2",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "stderr: {}", stderr(&o));
    assert!(
        stderr(&o).contains("1 of 3 files failed"),
        "stderr: {}",
        stderr(&o)
    );
    let s = json_out(&o);
    assert_eq!(s["found"], 3, "{s}");
    assert_eq!(s["stored"], 2, "{s}");
    assert_eq!(s["already_present"], 0, "{s}");
    assert_eq!(s["uploaded"], 2, "{s}");
    assert_eq!(s["failed"], 1, "{s}");
    assert_eq!(s["frames"], 24, "two motions of 12 frames: {s}");
    let f = &s["failures"][0];
    assert_eq!(f["file"], "stick/broken.amc", "{s}");
    assert_eq!(f["line"], 7, "{s}");
    assert_eq!(f["code"], "parse_error", "{s}");
    assert_eq!(
        f["message"], "bone \"ltibia\" has 2 values, expected 1",
        "{s}"
    );

    // The catalogue holds exactly the two good files, by content, with the folder's label.
    let mut got: Vec<(String, String, String)> = server
        .motions()
        .iter()
        .map(|m| {
            (
                m["name"].as_str().unwrap().to_string(),
                m["motion_blob"].as_str().unwrap().to_string(),
                m["label"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect();
    got.sort();
    let want: Vec<(String, String, String)> = ["stick.amc", "stick_changed.amc"]
        .iter()
        .map(|n| {
            (
                n.to_string(),
                sha256_hex(&std::fs::read(dir.join("stick").join(n)).unwrap()),
                "stick".to_string(),
            )
        })
        .collect();
    assert_eq!(got, want);
    assert_ne!(want[0].1, want[1].1, "the changed copy has other content");

    // Re-run (human summary): nothing is uploaded again, no task is created,
    // the bad file is reported again with its file and line.
    let tasks_before = server.n_tasks();
    let o = relmo(&[
        "ingest",
        dir_s,
        "--server",
        &server.base,
        "--label-from-dir",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(1), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("stored 0, already present 2, failed 1"),
        "{out}"
    );
    assert!(
        out.contains("(0 uploaded, 2 skipped before upload"),
        "{out}"
    );
    assert!(
        out.contains("failed: stick/broken.amc:7: bone \"ltibia\" has 2 values, expected 1"),
        "{out}"
    );
    // --quiet (and a non-terminal stderr): plain log lines, no bar.
    assert!(
        stderr(&o).contains("ingest: 1 files to upload, 2 already stored on the server"),
        "{}",
        stderr(&o)
    );
    assert_eq!(server.n_tasks(), tasks_before, "no upload reached a task");
    assert_eq!(server.motions().len(), 2);

    // Without the bad file the same folder ingests cleanly (exit 0).
    std::fs::remove_file(dir.join("stick/broken.amc")).unwrap();
    let o = relmo(&["ingest", dir_s, "--server", &server.base, "--json"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let s = json_out(&o);
    assert_eq!(
        (
            s["found"].as_u64(),
            s["stored"].as_u64(),
            s["already_present"].as_u64(),
            s["failed"].as_u64()
        ),
        (Some(2), Some(0), Some(2), Some(0)),
        "{s}"
    );

    // ---- query / annotate / classify --server on the stored motions
    let id = server
        .motions()
        .iter()
        .find(|m| m["name"] == "stick.amc")
        .unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let o = relmo(&[
        "query",
        "--server",
        &server.base,
        "--motion",
        &id,
        "--mode",
        "exact",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let q = json_out(&o);
    let hits = q["hits"].as_array().unwrap();
    assert!(
        hits.iter()
            .any(|h| h["motion_id"] == id.as_str() && h["start_frame"] == 0),
        "the example finds itself: {q}"
    );
    // The same as the API answers to the body the flags stand for.
    let (st, direct) = server.post(
        "/v1/queries",
        &json!({"example": {"motion_id": id}, "mode": "exact", "limit": 20}),
    );
    assert_eq!(st, 200);
    assert_eq!(q["hits"], direct["hits"]);
    // A local file the server stores is resolved to its motion.
    let stick_amc = dir.join("stick/stick.amc");
    let o = relmo(&[
        "query",
        "--server",
        &server.base,
        "--example",
        stick_amc.to_str().unwrap(),
        "--mode",
        "exact",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    assert_eq!(json_out(&o)["hits"], direct["hits"]);
    assert!(
        stderr(&o).contains(&format!("is stored as motion {id}")),
        "{}",
        stderr(&o)
    );
    // --features by ids and by name go to `features` / `body_part`.
    for (flag, body) in [
        (
            "1,2,3",
            json!({"example": {"motion_id": id}, "features": [1, 2, 3], "limit": 20, "mode": "adaptive"}),
        ),
        (
            "legs",
            json!({"example": {"motion_id": id}, "body_part": "legs", "limit": 20, "mode": "adaptive"}),
        ),
    ] {
        let o = relmo(&[
            "query",
            "--server",
            &server.base,
            "--motion",
            &id,
            "--features",
            flag,
        ]);
        assert!(o.status.success(), "{flag}: {}", stderr(&o));
        let (_, direct) = server.post("/v1/queries", &body);
        assert_eq!(json_out(&o)["hits"], direct["hits"], "{flag}");
    }
    // A bad value is the server's error, with its code.
    let o = relmo(&[
        "query",
        "--server",
        &server.base,
        "--motion",
        &id,
        "--body-part",
        "tail",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("invalid_field"), "{}", stderr(&o));

    // Learn a template through the API, then classify and annotate through the CLI.
    let (st, t) = server.post(
        "/v1/templates",
        &json!({"name": "stick", "examples": [{"motion_id": id}]}),
    );
    assert_eq!(st, 201, "{t}");
    let tid = t["id"].as_str().unwrap().to_string();
    let o = relmo(&[
        "classify",
        "--server",
        &server.base,
        stick_amc.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let c = json_out(&o);
    assert_eq!(c["ranking"][0]["label"], "stick", "{c}");
    assert_eq!(c["ranking"][0]["template_id"], tid.as_str(), "{c}");
    let (_, direct) = server.post("/v1/classifications", &json!({"motion_id": id}));
    assert_eq!(c, direct);
    let o = relmo(&[
        "annotate",
        "--server",
        &server.base,
        &id,
        "--no-curves",
        "--tau",
        "0.2",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let a = json_out(&o);
    assert!(a.get("curves").is_none(), "{a}");
    let (_, direct) = server.post("/v1/annotations", &json!({"motion_id": id, "tau": 0.2}));
    assert!(direct.get("curves").is_some());
    assert_eq!(a["hits"], direct["hits"]);
    // An unknown motion id: the server's not_found.
    let o = relmo(&["classify", "--server", &server.base, "m0000000000000000"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("not_found"), "{}", stderr(&o));
}

#[test]
fn client_mode_errors_are_clear() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = fixture_folder(tmp.path());
    let dir_s = dir.to_str().unwrap();
    let o = relmo(&["ingest", dir_s, "--server", "https://lab.example:8080"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("only http:// servers are supported"),
        "{}",
        stderr(&o)
    );
    // Nothing listens on port 9 of loopback.
    let o = relmo(&["ingest", dir_s, "--server", "http://127.0.0.1:9"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("does not answer"), "{}", stderr(&o));
    let o = relmo(&[
        "ingest",
        "/nonexistent/folder",
        "--server",
        "http://127.0.0.1:9",
    ]);
    assert_eq!(o.status.code(), Some(1));
    // Usage errors: --motion needs --server; --index and --server exclude each other.
    let o = relmo(&["query", "--motion", "m1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = relmo(&[
        "query",
        "--server",
        "http://127.0.0.1:9",
        "--index",
        "x",
        "--motion",
        "m1",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = relmo(&["classify", "m1"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "--templates or --server: {}",
        stderr(&o)
    );
}

/// One HDM05 actor (bd) of the shared corpus, linked into a temporary folder
/// in its corpus layout, labelled through labels.csv.
#[test]
fn ingest_one_hdm05_actor_of_the_real_corpus() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let rows: Vec<common::Row> = common::motions(&data)
        .into_iter()
        .filter(|r| r.rel.starts_with("hdm05/") && r.rel.contains("/HDM_bd_"))
        .collect();
    assert!(rows.len() >= 10, "{} bd clips", rows.len());
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("hdm05");
    for r in &rows {
        let dst = tmp.path().join(&r.rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::os::unix::fs::symlink(&r.path, &dst).unwrap();
    }
    std::os::unix::fs::symlink(data.join("hdm05/HDM_bd.asf"), root.join("HDM_bd.asf")).unwrap();

    let server = Server::start();
    let labels = data.join("labels.csv");
    let o = relmo(&[
        "ingest",
        root.to_str().unwrap(),
        "--server",
        &server.base,
        "--labels",
        labels.to_str().unwrap(),
        "--batch",
        "5",
        "--json",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let s = json_out(&o);
    assert_eq!(s["found"].as_u64().unwrap() as usize, rows.len(), "{s}");
    assert_eq!(s["stored"].as_u64().unwrap() as usize, rows.len(), "{s}");
    let frames: usize = rows.iter().map(|r| r.frames).sum();
    assert_eq!(s["frames"].as_u64().unwrap() as usize, frames, "{s}");

    let motions = server.motions();
    assert_eq!(motions.len(), rows.len());
    for r in &rows {
        let name = r.path.file_name().unwrap().to_str().unwrap();
        let m = motions
            .iter()
            .find(|m| m["name"] == name)
            .unwrap_or_else(|| panic!("{name} is stored"));
        assert_eq!(m["label"], r.label.as_str(), "{name}");
        assert_eq!(m["n_frames"].as_u64().unwrap() as usize, r.frames, "{name}");
        assert_eq!(
            m["motion_blob"],
            sha256_hex(&std::fs::read(&r.path).unwrap()).as_str()
        );
    }

    // Resuming uploads nothing.
    let o = relmo(&[
        "ingest",
        root.to_str().unwrap(),
        "--server",
        &server.base,
        "--labels",
        labels.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let s = json_out(&o);
    assert_eq!(s["uploaded"], 0, "{s}");
    assert_eq!(
        s["already_present"].as_u64().unwrap() as usize,
        rows.len(),
        "{s}"
    );

    // The server's index finds an ingested clip from itself.
    let id = |name_part: &str| {
        motions
            .iter()
            .find(|m| m["name"].as_str().unwrap().contains(name_part))
            .unwrap()["id"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let kick = id("HDM_bd_kickLFront1Reps_001");
    let o = relmo(&[
        "query",
        "--server",
        &server.base,
        "--motion",
        &kick,
        "--body-part",
        "legs",
    ]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let q = json_out(&o);
    assert!(
        q["hits"]
            .as_array()
            .unwrap()
            .iter()
            .any(|h| h["motion_id"] == kick.as_str()),
        "{q}"
    );

    // Two classes learnt through the API from their two bd clips each; classify one of them.
    for class in ["kickLFront1Reps", "squat1Reps"] {
        let examples: Vec<Value> = motions
            .iter()
            .filter(|m| m["label"] == class)
            .map(|m| json!({"motion_id": m["id"]}))
            .collect();
        assert_eq!(examples.len(), 2, "{class}");
        let (st, t) = server.post(
            "/v1/templates",
            &json!({"name": class, "examples": examples}),
        );
        assert_eq!(st, 201, "{t}");
    }
    let o = relmo(&["classify", "--server", &server.base, &kick]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let c = json_out(&o);
    assert_eq!(c["ranking"][0]["label"], "kickLFront1Reps", "{c}");
    assert_eq!(c["ranking"].as_array().unwrap().len(), 2, "{c}");
}
