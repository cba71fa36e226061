//! The `relmo serve` binary stopped at any moment: an upload answered 202
//! is never lost. SIGTERM right after a 202, SIGKILL rounds mid-ingest, and
//! full-disk episodes with restarts (on a size-limited tmpfs, as root).
//! No corpus needed: the motions are variants of the repo's stick fixture.
//!
//! `RELMO_CRASH_ROUNDS` (default 5) sets the SIGKILL and SIGTERM rounds,
//! `RELMO_DISK_EPISODES` (default 3) the full-disk episodes.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn rounds(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Server {
    child: Child,
    base: String,
}

/// The small disk keeps 2 MiB free, not the default 64.
const SMALL_FREE: &[(&str, &str)] = &[("RELMO__STORE__MIN_FREE_MB", "2")];

impl Server {
    fn start(data_dir: &Path) -> Server {
        Server::start_with(data_dir, &[])
    }

    fn start_with(data_dir: &Path, env: &[(&str, &str)]) -> Server {
        let (child, base) = common::spawn_server_with(data_dir, env);
        Server { child, base }
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
        assert!(ok.success());
    }

    fn wait_exit(&mut self, within: Duration) -> std::process::ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st;
            }
            assert!(start.elapsed() < within, "the server did not stop");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn client() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap()
}

fn get(c: &reqwest::blocking::Client, url: String) -> (u16, Value) {
    let r = c.get(url).send().unwrap();
    (r.status().as_u16(), r.json().unwrap_or(Value::Null))
}

/// An upload of `n` distinct stick variants `first..first + n`.
fn form(first: usize, n: usize, frames: usize) -> reqwest::blocking::multipart::Form {
    let mut f = reqwest::blocking::multipart::Form::new().part(
        "skeleton",
        reqwest::blocking::multipart::Part::bytes(
            std::fs::read(common::fixture("stick.asf")).unwrap(),
        )
        .file_name("stick.asf"),
    );
    for i in first..first + n {
        f = f.part(
            "motion",
            reqwest::blocking::multipart::Part::bytes(common::stick_variant(i, frames))
                .file_name(format!("v{i}.amc")),
        );
    }
    f
}

fn upload(
    c: &reqwest::blocking::Client,
    base: &str,
    first: usize,
    n: usize,
    frames: usize,
) -> (u16, Value) {
    match c
        .post(format!("{base}/v1/motions"))
        .multipart(form(first, n, frames))
        .send()
    {
        Ok(r) => (r.status().as_u16(), r.json().unwrap_or(Value::Null)),
        // The server died mid-request: not acknowledged.
        Err(_) => (0, Value::Null),
    }
}

fn wait_task(c: &reqwest::blocking::Client, base: &str, id: &str) -> Value {
    let start = Instant::now();
    loop {
        let (s, t) = get(c, format!("{base}/v1/tasks/{id}"));
        assert_eq!(
            s, 200,
            "acknowledged task {id} is unknown after a restart: {t}"
        );
        if t["state"] == "succeeded" || t["state"] == "failed" {
            return t;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "task {id} never finished: {t}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn catalogue(c: &reqwest::blocking::Client, base: &str) -> BTreeSet<String> {
    let (s, p) = get(c, format!("{base}/v1/motions?limit=1000"));
    assert_eq!(s, 200, "{p}");
    p["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap().to_string())
        .collect()
}

/// After the last restart: every acknowledged task finished and stored
/// exactly its files; the catalogue holds all of them, each whole.
fn check_nothing_lost(c: &reqwest::blocking::Client, base: &str, acked: &[(String, usize, usize)]) {
    for (task, _, _) in acked {
        wait_task(c, base, task);
    }
    let names = catalogue(c, base);
    for (task, first, n) in acked {
        let t = wait_task(c, base, task);
        assert_eq!(t["state"], "succeeded", "{t}");
        let stored =
            t["motion_ids"].as_array().unwrap().len() + t["duplicates"].as_array().unwrap().len();
        assert_eq!(stored, *n, "task {task} reports {stored} of {n} items: {t}");
        for i in *first..first + n {
            assert!(
                names.contains(&format!("v{i}.amc")),
                "acknowledged v{i}.amc lost (task {task})"
            );
        }
    }
    let (_, p) = get(c, format!("{base}/v1/motions?limit=1000"));
    for m in p["results"].as_array().unwrap() {
        let id = m["id"].as_str().unwrap();
        let (s, f) = get(c, format!("{base}/v1/motions/{id}/features"));
        assert_eq!(s, 200, "{id}: {f}");
        assert_eq!(f["n_frames"], m["n_frames"]);
    }
}

#[test]
fn sigterm_right_after_a_202_for_8_files_stores_all_8() {
    let dir = tempfile::tempdir().unwrap();
    let c = client();
    let mut s = Server::start(dir.path());
    let (code, t) = upload(&c, &s.base, 0, 8, 3000);
    assert_eq!(code, 202, "{t}");
    s.signal("TERM");
    assert!(s.wait_exit(Duration::from_secs(30)).success());
    drop(s);
    let s = Server::start(dir.path());
    check_nothing_lost(
        &c,
        &s.base,
        &[(t["id"].as_str().unwrap().to_string(), 0, 8)],
    );
    let t = wait_task(&c, &s.base, t["id"].as_str().unwrap());
    assert_eq!(t["motion_ids"].as_array().unwrap().len(), 8, "{t}");
}

/// Rounds of uploads stopped by `sig` at a random moment; task ids are
/// never reused.
fn crash_rounds(sig: &str, n_rounds: usize) {
    let dir = tempfile::tempdir().unwrap();
    let c = client();
    let mut acked: Vec<(String, usize, usize)> = Vec::new();
    let mut next = 0usize;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    for round in 0..n_rounds {
        let mut s = Server::start(dir.path());
        // Three uploads of 6 files each, then the signal after a random delay.
        for _ in 0..3 {
            let (code, t) = upload(&c, &s.base, next, 6, 1500);
            assert!(code == 202 || code == 503, "round {round}: {code} {t}");
            if code == 202 {
                let id = t["id"].as_str().unwrap().to_string();
                assert!(
                    acked.iter().all(|(a, _, _)| *a != id),
                    "task id {id} reused"
                );
                acked.push((id, next, 6));
                next += 6;
            }
        }
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        std::thread::sleep(Duration::from_millis(seed % 150));
        s.signal(sig);
        s.wait_exit(Duration::from_secs(30));
    }
    let s = Server::start(dir.path());
    check_nothing_lost(&c, &s.base, &acked);
}

#[test]
fn sigkill_rounds_mid_ingest_lose_nothing_acknowledged() {
    crash_rounds("KILL", rounds("RELMO_CRASH_ROUNDS", 5));
}

#[test]
fn sigterm_rounds_mid_ingest_lose_nothing_acknowledged() {
    crash_rounds("TERM", rounds("RELMO_CRASH_ROUNDS", 5));
}

/// A tmpfs of `mib` MiB mounted on a new folder, unmounted when dropped.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(mib: usize) -> Option<SmallDisk> {
        let dir = tempfile::tempdir().unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mib}m"), "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        ok.then_some(SmallDisk { dir })
    }

    fn resize(&self, mib: usize) {
        let ok = Command::new("mount")
            .args(["-o", &format!("remount,size={mib}m")])
            .arg(self.dir.path())
            .status()
            .unwrap();
        assert!(ok.success());
    }

    fn path(&self) -> PathBuf {
        self.dir.path().to_path_buf()
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

/// Every file under `dir` with its bytes' hash (to see that an open changed nothing).
fn snapshot(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name() != Some(std::ffi::OsStr::new("filler")) {
                let b = std::fs::read(&p).unwrap();
                out.push((p, relmo::store::sha256_hex(&b)));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn full_disk_episodes_with_restarts_lose_nothing_acknowledged() {
    let Some(disk) = SmallDisk::mount(24) else {
        if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
            panic!("CI=true but a tmpfs cannot be mounted here (run as root): the full-disk test must run");
        }
        eprintln!("\n!!! NOTICE: full-disk test SKIPPED: mounting a tmpfs needs root !!!\n");
        return;
    };
    let data = disk.path().join("store");
    let c = client();
    let mut acked: Vec<(String, usize, usize)> = Vec::new();
    let mut labels = std::collections::BTreeMap::new();
    let mut next = 0usize;
    let episodes = rounds("RELMO_DISK_EPISODES", 3);
    let mut size = 24;
    for episode in 0..episodes {
        let mut s = Server::start_with(&data, SMALL_FREE);
        // Fill the disk with uploads until the server says it is full.
        let mut full = false;
        for _ in 0..400 {
            let (code, t) = upload(&c, &s.base, next, 4, 1200);
            match code {
                202 => {
                    acked.push((t["id"].as_str().unwrap().to_string(), next, 4));
                    next += 4;
                }
                507 => {
                    assert_eq!(t["code"], "insufficient_storage", "{t}");
                    full = true;
                    break;
                }
                503 => std::thread::sleep(Duration::from_millis(50)),
                other => panic!("episode {episode}: upload answered {other}: {t}"),
            }
        }
        assert!(full, "episode {episode}: the disk never filled");
        // A relabel on the nearly full disk: answered 200 (then kept) or
        // 507 (then nothing changed).
        let first = first_motion(&c, &s.base);
        relabel(
            &c,
            &s.base,
            &first,
            &format!("near-full-{episode}"),
            &mut labels,
        );
        // Another program fills the rest of the disk while the server runs:
        // a relabel is refused with 507 and changes nothing.
        let filler = disk.path().join("filler");
        let _ = Command::new("dd")
            .args(["if=/dev/zero", "bs=64k"])
            .arg(format!("of={}", filler.display()))
            .stderr(Stdio::null())
            .status();
        let code = relabel(&c, &s.base, &first, &format!("full-{episode}"), &mut labels);
        assert_eq!(
            code, 507,
            "episode {episode}: a relabel on a full disk answered {code}"
        );
        // Stop it (both ways) and restart on the full disk: it must refuse
        // to open and change nothing.
        s.signal(if episode % 2 == 0 { "TERM" } else { "KILL" });
        s.wait_exit(Duration::from_secs(30));
        drop(s);
        let before = snapshot(&data);
        let out = Command::new(env!("CARGO_BIN_EXE_relmo"))
            .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
            .arg(&data)
            .envs(SMALL_FREE.iter().copied())
            .output()
            .unwrap();
        assert!(!out.status.success(), "the server started on a full disk");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("min_free_mb"), "unclear refusal: {err}");
        assert_eq!(snapshot(&data), before, "a refused start changed the store");
        // Grow the disk and restart: everything acknowledged is there.
        std::fs::remove_file(&filler).unwrap();
        size += 16;
        disk.resize(size);
        let s = Server::start_with(&data, SMALL_FREE);
        check_nothing_lost(&c, &s.base, &acked);
        for (id, label) in &labels {
            let (code, m) = get(&c, format!("{}/v1/motions/{id}", s.base));
            assert_eq!(code, 200, "{m}");
            assert_eq!(m["label"], *label, "episode {episode}: motion {id}'s label");
        }
    }
}

/// The id of the catalogue's first motion.
fn first_motion(c: &reqwest::blocking::Client, base: &str) -> String {
    let (code, p) = get(c, format!("{base}/v1/motions?limit=1"));
    assert_eq!(code, 200, "{p}");
    p["results"][0]["id"].as_str().unwrap().to_string()
}

/// PATCHes motion `id`'s label; on 200 records it in `labels` (what every
/// later restart must show), on 507 checks that nothing changed. Returns
/// the status.
fn relabel(
    c: &reqwest::blocking::Client,
    base: &str,
    id: &str,
    label: &str,
    labels: &mut std::collections::BTreeMap<String, Value>,
) -> u16 {
    let (_, before) = get(c, format!("{base}/v1/motions/{id}"));
    let r = c
        .patch(format!("{base}/v1/motions/{id}"))
        .json(&serde_json::json!({ "label": label }))
        .send()
        .unwrap();
    let code = r.status().as_u16();
    let body: Value = r.json().unwrap();
    match code {
        200 => {
            assert_eq!(body["label"], label, "{body}");
            labels.insert(id.to_string(), Value::from(label));
        }
        507 => {
            assert_eq!(body["code"], "insufficient_storage", "{body}");
            let (_, after) = get(c, format!("{base}/v1/motions/{id}"));
            assert_eq!(
                after["label"], before["label"],
                "a refused relabel changed the label"
            );
        }
        other => panic!("a relabel answered {other}: {body}"),
    }
    code
}
