//! A backlog of uploads that nobody waits for: the `relmo serve` binary is
//! sent thousands of small distinct uploads as fast as several client
//! threads can, without waiting for their tasks. A 503 with `Retry-After`
//! (the ingest queue is full) is counted, and the thread that got it waits
//! the time it asks for and sends the same upload again. The server's
//! memory and threads are sampled from `/proc/<pid>/status` every 100 ms.
//!
//! Invariants (both tests): every 202 becomes a task that succeeds with
//! exactly one stored motion, and the catalogue holds exactly the accepted
//! distinct variants, nothing more, nothing less.
//!
//! - `a_small_backlog_loses_nothing` (default): 300 uploads, 2 threads, an
//!   ingest queue of 4 so that uploads are refused and retried.
//! - `a_10000_upload_backlog_stays_under_1_gib` (`#[ignore]`): 10,000
//!   uploads, 4 threads, asserts peak RSS ≤ 1 GiB and reports peak RSS,
//!   RSS after the backlog drained, after 30 s idle and after a fresh start
//!   on the same store, peak threads and the drain time. Run it in release:
//!   `cargo test --release --test backlog -- --ignored --nocapture`
//!   (`RELMO_BACKLOG_UPLOADS`, `RELMO_BACKLOG_THREADS`,
//!   `RELMO_BACKLOG_FRAMES` change the figures).

mod common;

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

fn env_or<T: std::str::FromStr>(var: &str, default: T) -> T {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Samples a process every 100 ms until stopped: peak RSS (sampled),
/// the kernel's high-water mark and peak threads.
struct Sampler {
    stop: Arc<AtomicBool>,
    peak_rss: Arc<AtomicU64>,
    hwm: Arc<AtomicU64>,
    peak_threads: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Sampler {
    fn start(pid: u32) -> Sampler {
        let stop = Arc::new(AtomicBool::new(false));
        let peak_rss = Arc::new(AtomicU64::new(0));
        let hwm = Arc::new(AtomicU64::new(0));
        let peak_threads = Arc::new(AtomicU64::new(0));
        let (s, r, h, t) = (
            stop.clone(),
            peak_rss.clone(),
            hwm.clone(),
            peak_threads.clone(),
        );
        let handle = std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                if let Some(p) = common::proc_status(pid) {
                    r.fetch_max(p.rss_kib, Ordering::Relaxed);
                    h.fetch_max(p.hwm_kib, Ordering::Relaxed);
                    t.fetch_max(p.threads, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        Sampler {
            stop,
            peak_rss,
            hwm,
            peak_threads,
            handle: Some(handle),
        }
    }
    fn finish(mut self) -> (u64, u64, u64) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            h.join().unwrap();
        }
        (
            self.peak_rss.load(Ordering::Relaxed),
            self.hwm.load(Ordering::Relaxed),
            self.peak_threads.load(Ordering::Relaxed),
        )
    }
}

struct Server {
    child: std::process::Child,
    base: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

/// One upload of variant `n`: the stick's ASF and `v{n}.amc`.
fn upload_body(asf: &[u8], n: usize, frames: usize) -> (String, Vec<u8>) {
    common::multipart(&[
        ("skeleton", Some("stick.asf"), asf.to_vec()),
        (
            "motion",
            Some(&format!("v{n}.amc")),
            common::stick_variant(n, frames),
        ),
        ("label", None, b"backlog".to_vec()),
    ])
}

#[derive(Debug, Default)]
struct Report {
    uploads: usize,
    accepted: usize,
    rejected_503: usize,
    fire_s: f64,
    drain_s: f64,
    peak_rss_kib: u64,
    hwm_kib: u64,
    peak_threads: u64,
    rss_drained_kib: u64,
    rss_idle_kib: Option<u64>,
    rss_restart_kib: Option<u64>,
    baseline_rss_kib: u64,
}

/// Fires `n` uploads from `threads` threads, waits for all tasks, checks
/// the invariants and measures.
fn backlog(
    n: usize,
    threads: usize,
    frames: usize,
    idle: Option<Duration>,
    env: &[(&str, &str)],
) -> Report {
    let dir = tempfile::tempdir().unwrap();
    let (child, base) = common::spawn_server_with(dir.path(), env);
    let srv = Server { child, base };
    let pid = srv.child.id();
    std::thread::sleep(Duration::from_millis(300));
    let baseline_rss_kib = common::proc_status(pid).unwrap().rss_kib;
    let sampler = Sampler::start(pid);
    let asf = Arc::new(std::fs::read(common::fixture("stick.asf")).unwrap());
    let next = Arc::new(AtomicUsize::new(0));
    let rejected = Arc::new(AtomicUsize::new(0));
    let accepted: Arc<Mutex<Vec<(usize, String)>>> = Arc::new(Mutex::new(Vec::new()));
    let failures: Arc<Mutex<Vec<String>>> = Arc::new(Mutex::new(Vec::new()));
    let t0 = Instant::now();
    let workers: Vec<_> = (0..threads)
        .map(|_| {
            let (base, asf, next, rejected, accepted, failures) = (
                srv.base.clone(),
                asf.clone(),
                next.clone(),
                rejected.clone(),
                accepted.clone(),
                failures.clone(),
            );
            std::thread::spawn(move || {
                let c = reqwest::blocking::Client::builder()
                    .timeout(Duration::from_secs(120))
                    .build()
                    .unwrap();
                // The variant to send again after a 503's Retry-After.
                let mut retry: Option<usize> = None;
                loop {
                    let v = match retry.take() {
                        Some(v) => v,
                        None => {
                            let v = next.fetch_add(1, Ordering::Relaxed);
                            if v >= n {
                                return;
                            }
                            v
                        }
                    };
                    let (ct, body) = upload_body(&asf, v, frames);
                    let r = c
                        .post(format!("{base}/v1/motions"))
                        .header("content-type", ct)
                        .body(body)
                        .send();
                    let r = match r {
                        Ok(r) => r,
                        Err(e) => {
                            failures.lock().unwrap().push(format!("v{v}: {e}"));
                            continue;
                        }
                    };
                    let status = r.status().as_u16();
                    let after: Option<u64> = r
                        .headers()
                        .get("retry-after")
                        .and_then(|h| h.to_str().ok())
                        .and_then(|s| s.trim().parse().ok());
                    let body: Value = r.json().unwrap_or(Value::Null);
                    match status {
                        202 => accepted
                            .lock()
                            .unwrap()
                            .push((v, body["id"].as_str().unwrap_or("").to_string())),
                        503 => {
                            rejected.fetch_add(1, Ordering::Relaxed);
                            match after {
                                Some(s) => {
                                    // This thread waits as asked; the
                                    // others keep firing.
                                    std::thread::sleep(Duration::from_secs(s.max(1)));
                                    retry = Some(v);
                                }
                                None => failures
                                    .lock()
                                    .unwrap()
                                    .push(format!("v{v}: 503 without Retry-After: {body}")),
                            }
                        }
                        s => failures
                            .lock()
                            .unwrap()
                            .push(format!("v{v}: answered {s}: {body}")),
                    }
                }
            })
        })
        .collect();
    for w in workers {
        w.join().unwrap();
    }
    let fire_s = t0.elapsed().as_secs_f64();
    let failures = std::mem::take(&mut *failures.lock().unwrap());
    assert!(
        failures.is_empty(),
        "{} uploads failed, e.g.:\n{}",
        failures.len(),
        failures[..failures.len().min(10)].join("\n")
    );
    let mut accepted = std::mem::take(&mut *accepted.lock().unwrap());
    accepted.sort();
    // Every upload is accepted in the end (503s were retried).
    let variants: BTreeSet<usize> = accepted.iter().map(|a| a.0).collect();
    assert_eq!(
        variants.len(),
        n,
        "not every upload was accepted after retries"
    );
    assert_eq!(accepted.len(), n, "a variant was accepted twice");

    // Drain: every task ends, each with its motion stored.
    let c = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap();
    let get = |url: String| -> (u16, Value) {
        let r = c.get(url).send().expect("the server answers");
        (r.status().as_u16(), r.json().unwrap_or(Value::Null))
    };
    let t1 = Instant::now();
    let mut bad = Vec::new();
    for (v, id) in &accepted {
        assert!(!id.is_empty(), "202 for v{v} without a task id");
        loop {
            let (s, t) = get(format!("{}/v1/tasks/{id}", srv.base));
            assert_eq!(s, 200, "task {id} of v{v}: {t}");
            match t["state"].as_str() {
                Some("succeeded") => {
                    let stored = t["motion_ids"].as_array().map_or(0, |a| a.len());
                    if stored != 1 {
                        bad.push(format!("v{v}: task {id} stored {stored} motions: {t}"));
                    }
                    break;
                }
                Some("failed") => {
                    bad.push(format!("v{v}: task {id} failed: {t}"));
                    break;
                }
                _ => {
                    assert!(
                        t1.elapsed() < Duration::from_secs(1800),
                        "the backlog did not drain in 30 min (task {id}: {t})"
                    );
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }
    let drain_s = t1.elapsed().as_secs_f64();
    let rss_drained_kib = common::proc_status(pid).unwrap().rss_kib;
    assert!(
        bad.is_empty(),
        "{} acknowledged uploads not stored, e.g.:\n{}",
        bad.len(),
        bad[..bad.len().min(10)].join("\n")
    );
    // The catalogue holds exactly the accepted variants.
    let mut names = BTreeSet::new();
    let mut offset = 0;
    let total;
    loop {
        let (s, p) = get(format!(
            "{}/v1/motions?limit=1000&offset={offset}",
            srv.base
        ));
        assert_eq!(s, 200, "{p}");
        let rs = p["results"].as_array().cloned().unwrap_or_default();
        if rs.is_empty() {
            total = p["total"].as_u64().unwrap_or(0) as usize;
            break;
        }
        offset += rs.len();
        for m in rs {
            names.insert(m["name"].as_str().unwrap_or("").to_string());
        }
    }
    let want: BTreeSet<String> = variants.iter().map(|v| format!("v{v}.amc")).collect();
    assert_eq!(total, n, "catalogue total");
    assert_eq!(names.len(), n, "catalogue names");
    assert!(names == want, "the catalogue is not the accepted variants");
    let rss_idle_kib = idle.map(|d| {
        std::thread::sleep(d);
        common::proc_status(pid).unwrap().rss_kib
    });
    let (peak_rss_kib, hwm_kib, peak_threads) = sampler.finish();
    assert!(
        srv.child.id() == pid && common::proc_status(pid).is_some(),
        "the server is gone"
    );
    // What this catalogue costs at rest: a fresh start on the same store.
    let rss_restart_kib = idle.map(|_| {
        drop(srv);
        let (child, base) = common::spawn_server_with(dir.path(), env);
        let srv = Server { child, base };
        let start = Instant::now();
        while get(format!("{}/readyz", srv.base)).0 != 200 {
            assert!(start.elapsed() < Duration::from_secs(120), "not ready");
            std::thread::sleep(Duration::from_millis(100));
        }
        let (s, p) = get(format!("{}/v1/motions?limit=1", srv.base));
        assert_eq!((s, p["total"].as_u64()), (200, Some(n as u64)), "{p}");
        std::thread::sleep(Duration::from_secs(5));
        common::proc_status(srv.child.id()).unwrap().rss_kib
    });
    Report {
        uploads: n,
        accepted: accepted.len(),
        rejected_503: rejected.load(Ordering::Relaxed),
        fire_s,
        drain_s,
        peak_rss_kib,
        hwm_kib,
        peak_threads,
        rss_drained_kib,
        rss_idle_kib,
        rss_restart_kib,
        baseline_rss_kib,
    }
}

fn print(r: &Report, threads: usize, frames: usize) {
    println!(
        "backlog: {} uploads ({frames} frames each) from {threads} threads: accepted {}, 503 + Retry-After {} (retried); \
         fired in {:.1} s, drained {:.1} s later; RSS: start {:.0} MiB, peak {:.0} MiB (VmHWM {:.0} MiB), \
         after drain {:.0} MiB, after idle {}, fresh start on the same store {}; peak threads {}",
        r.uploads,
        r.accepted,
        r.rejected_503,
        r.fire_s,
        r.drain_s,
        mib(r.baseline_rss_kib),
        mib(r.peak_rss_kib),
        mib(r.hwm_kib),
        mib(r.rss_drained_kib),
        r.rss_idle_kib
            .map_or("-".to_string(), |k| format!("{:.0} MiB", mib(k))),
        r.rss_restart_kib
            .map_or("-".to_string(), |k| format!("{:.0} MiB", mib(k))),
        r.peak_threads,
    );
}

#[test]
fn a_small_backlog_loses_nothing() {
    // A short queue, so that 503 + Retry-After and the retries happen.
    let r = backlog(
        300,
        2,
        60,
        None,
        &[
            ("RELMO__INGEST__QUEUE_CAPACITY", "4"),
            ("RELMO__INGEST__RETRY_AFTER_S", "1"),
        ],
    );
    print(&r, 2, 60);
}

#[test]
#[ignore = "10,000 uploads: run in release with --ignored --nocapture"]
fn a_10000_upload_backlog_stays_under_1_gib() {
    let n = env_or("RELMO_BACKLOG_UPLOADS", 10_000);
    let threads = env_or("RELMO_BACKLOG_THREADS", 4);
    let frames = env_or("RELMO_BACKLOG_FRAMES", 120);
    let r = backlog(n, threads, frames, Some(Duration::from_secs(30)), &[]);
    print(&r, threads, frames);
    assert!(
        r.hwm_kib.max(r.peak_rss_kib) <= 1 << 20,
        "peak RSS {:.0} MiB > 1 GiB",
        mib(r.hwm_kib.max(r.peak_rss_kib))
    );
}
