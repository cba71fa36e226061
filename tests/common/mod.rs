//! Shared helpers for the integration tests.
//!
//! Real-data tests read the shared corpus from `RELMO_DATA_DIR` (default:
//! `../shared/data` beside the checkout) and its golden outputs from
//! `<data>/../golden`. Without the folder they print a notice and pass —
//! except under `CI=true`, where a missing corpus is a failure.
#![allow(dead_code)]

pub mod app;

use std::path::{Path, PathBuf};

/// The shared corpus folder, or `None` (after a notice) when it is absent.
///
/// # Panics
/// When the folder is absent and `CI=true`.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("RELMO_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    if dir.join("labels.csv").is_file() {
        return Some(dir);
    }
    if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
        panic!(
            "CI=true but the shared corpus is missing at {} (set RELMO_DATA_DIR)",
            dir.display()
        );
    }
    eprintln!(
        "notice: shared corpus not found at {}; skipping real-data test",
        dir.display()
    );
    None
}

/// The golden outputs beside the corpus.
pub fn golden_dir(data: &Path) -> PathBuf {
    data.join("../golden")
}

/// One row of `labels.csv`.
#[derive(Debug, Clone)]
pub struct Row {
    pub path: PathBuf,
    pub format: String,
    pub skeleton: Option<PathBuf>,
    pub fps: f64,
    pub frames: usize,
    pub label: String,
    pub rel: String,
}

/// The AMC and BVH rows of `labels.csv` ([`relmo::corpus`]).
pub fn motions(data: &Path) -> Vec<Row> {
    relmo::corpus::read(&data.join("labels.csv"))
        .expect("labels.csv")
        .into_iter()
        .filter(|r| r.is_skeletal_motion())
        .map(|r| Row {
            format: r.format.expect("a motion").name().to_string(),
            fps: r.fps.expect("labels.csv has an fps column"),
            frames: r.frames.expect("labels.csv has a frames column"),
            label: r.label.unwrap_or_default(),
            path: r.path,
            skeleton: r.skeleton,
            rel: r.rel,
        })
        .collect()
}

/// Checks that forward kinematics kept every bone's length on every frame:
/// ASF |end(b) − end(parent)| = |direction·length|; BVH |p(j) − p(parent)| =
/// |t(j)| with position channels replacing the OFFSET. Joints with
/// translation or length channels on ASF bones are skipped. Returns the
/// number of (frame, bone) pairs checked.
pub fn assert_bone_lengths(
    m: &relmo::mocap::Motion,
    tr: &relmo::mocap::Trajectories,
    what: &str,
) -> usize {
    use relmo::mocap::{Channel, SkeletonFormat};
    let skel = m.skeleton();
    let scale = skel.metres_per_unit;
    let mut n = 0;
    for (ji, j) in skel.joints.iter().enumerate() {
        let Some(p) = j.parent else { continue };
        let has_trans = j
            .channels
            .iter()
            .any(|c| !matches!(c, Channel::Rotation(_)));
        if skel.format == SkeletonFormat::Asf && has_trans {
            continue;
        }
        for t in 0..m.n_frames() {
            let mut off = j.offset;
            if skel.format == SkeletonFormat::Bvh {
                for (k, c) in j.channels.iter().enumerate() {
                    if let Channel::Translation(a) = c {
                        off[a.index()] = m.frame(t)[j.first_channel + k];
                    }
                }
            }
            let want = off.length() * scale;
            let a = tr.get(t, ji);
            let b = tr.get(t, p);
            let d = ((a[0] as f64 - b[0] as f64).powi(2)
                + (a[1] as f64 - b[1] as f64).powi(2)
                + (a[2] as f64 - b[2] as f64).powi(2))
            .sqrt();
            let tol =
                2e-6 + 1e-6 * want + 1e-7 * (a[0].abs().max(a[1].abs()).max(a[2].abs()) as f64);
            assert!(
                (d - want).abs() <= tol,
                "{what}: frame {t}, bone \"{}\": length {d} m, expected {want} m",
                j.name
            );
            n += 1;
        }
    }
    n
}

/// Largest coordinate difference between two trajectories over the points
/// of `a` whose names `b` also has (metres).
pub fn max_diff_by_name(a: &relmo::mocap::Trajectories, b: &relmo::mocap::Trajectories) -> f64 {
    assert_eq!(a.n_frames(), b.n_frames());
    let mut md = 0.0f64;
    for (ja, name) in a.names().iter().enumerate() {
        let Some(jb) = b.index_of(name) else { continue };
        for t in 0..a.n_frames() {
            let (p, q) = (a.get(t, ja), b.get(t, jb));
            for k in 0..3 {
                md = md.max((p[k] as f64 - q[k] as f64).abs());
            }
        }
    }
    md
}

/// Starts the real `relmo serve` binary on 127.0.0.1:0 with its store in
/// `data_dir`, waits for the address it logs (`addr=…`) and returns the
/// child and its base URL (`http://IP:PORT`).
pub fn spawn_server(data_dir: &Path) -> (std::process::Child, String) {
    spawn_server_with(data_dir, &[])
}

/// [`spawn_server`] with extra environment variables (e.g. config keys).
pub fn spawn_server_with(data_dir: &Path, env: &[(&str, &str)]) -> (std::process::Child, String) {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
        .arg(data_dir)
        .envs(env.iter().copied())
        .env("RELMO__LOG__FILTER", "info")
        .env_remove("RUST_LOG")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("the relmo binary starts");
    let stderr = child.stderr.take().expect("piped stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(i) = line.find("addr=") {
                let addr: String = line[i + 5..]
                    .chars()
                    .take_while(|c| !c.is_whitespace())
                    .collect();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("the server printed its address");
    (child, format!("http://{addr}"))
}

/// SplitMix64, so that failures reproduce.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// A file of the repo's own fixtures (`tests/fixtures/`).
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// The upload form fields of the stick fixture: `motion` (stick.amc) and
/// `skeleton` (stick.asf).
pub fn stick_upload() -> Vec<(&'static str, Option<&'static str>, Vec<u8>)> {
    vec![
        (
            "motion",
            Some("stick.amc"),
            std::fs::read(fixture("stick.amc")).unwrap(),
        ),
        (
            "skeleton",
            Some("stick.asf"),
            std::fs::read(fixture("stick.asf")).unwrap(),
        ),
    ]
}

/// The upload form fields of a stick variant ([`stick_variant`]: `n` makes
/// its bytes its own, `frames` frames) with its skeleton and `label`.
pub fn stick_variant_upload(
    n: usize,
    frames: usize,
    label: &str,
) -> Vec<(&'static str, Option<&'static str>, Vec<u8>)> {
    vec![
        ("motion", Some("stick.amc"), stick_variant(n, frames)),
        (
            "skeleton",
            Some("stick.asf"),
            std::fs::read(fixture("stick.asf")).unwrap(),
        ),
        ("label", None, label.as_bytes().to_vec()),
    ]
}

/// A `multipart/form-data` body of `(field, file name, bytes)` parts, and
/// its content type.
pub fn multipart(parts: &[(&str, Option<&str>, Vec<u8>)]) -> (String, Vec<u8>) {
    let boundary = "relmo-test-boundary-7d1f";
    let mut body = Vec::new();
    for (field, file, bytes) in parts {
        body.extend_from_slice(format!("--{boundary}\r\n").as_bytes());
        match file {
            Some(f) => body.extend_from_slice(
                format!("Content-Disposition: form-data; name=\"{field}\"; filename=\"{f}\"\r\nContent-Type: application/octet-stream\r\n\r\n").as_bytes(),
            ),
            None => body.extend_from_slice(format!("Content-Disposition: form-data; name=\"{field}\"\r\n\r\n").as_bytes()),
        }
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

/// The stick fixture's AMC made distinct and longer: a comment with `n`
/// (so every variant has its own bytes, hence its own blob and id) and its
/// frames repeated up to `frames` frames.
pub fn stick_variant(n: usize, frames: usize) -> Vec<u8> {
    let text = std::fs::read_to_string(fixture("stick.amc")).unwrap();
    let mut header = String::new();
    let mut blocks: Vec<Vec<&str>> = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
            blocks.push(Vec::new());
        } else if let Some(b) = blocks.last_mut() {
            b.push(line);
        } else {
            header.push_str(line);
            header.push('\n');
        }
    }
    let mut out = format!("# variant {n}\n{header}");
    for f in 0..frames.max(1) {
        out.push_str(&format!("{}\n", f + 1));
        for l in &blocks[f % blocks.len()] {
            out.push_str(l);
            out.push('\n');
        }
    }
    out.into_bytes()
}

/// A process's memory and thread count from `/proc/<pid>/status` (Linux).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProcStatus {
    /// Resident set size now (`VmRSS`), KiB.
    pub rss_kib: u64,
    /// Peak resident set size (`VmHWM`), KiB.
    pub hwm_kib: u64,
    /// Threads now (`Threads`).
    pub threads: u64,
}

/// [`ProcStatus`] of process `pid`, or `None` when it is gone (or not Linux).
pub fn proc_status(pid: u32) -> Option<ProcStatus> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let mut s = ProcStatus::default();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        let (Some(key), Some(val)) = (it.next(), it.next()) else {
            continue;
        };
        let Ok(v) = val.parse::<u64>() else { continue };
        match key {
            "VmRSS:" => s.rss_kib = v,
            "VmHWM:" => s.hwm_kib = v,
            "Threads:" => s.threads = v,
            _ => {}
        }
    }
    Some(s)
}

/// [`spawn_server_with`] that also keeps the server's last `keep` stderr
/// lines (its log: panics, 5xx causes), for reports when it dies or errs.
pub fn spawn_server_logged(
    data_dir: &Path,
    env: &[(&str, &str)],
    keep: usize,
) -> (
    std::process::Child,
    String,
    std::sync::Arc<std::sync::Mutex<std::collections::VecDeque<String>>>,
) {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
        .arg(data_dir)
        .envs(env.iter().copied())
        .env("RELMO__LOG__FILTER", "info")
        .env_remove("RUST_LOG")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("the relmo binary starts");
    let stderr = child.stderr.take().expect("piped stderr");
    let log = std::sync::Arc::new(std::sync::Mutex::new(std::collections::VecDeque::new()));
    let log2 = log.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(i) = line.find("addr=") {
                let addr: String = line[i + 5..]
                    .chars()
                    .take_while(|c| !c.is_whitespace())
                    .collect();
                let _ = tx.send(addr);
            }
            let mut l = log2.lock().unwrap();
            if l.len() >= keep.max(1) {
                l.pop_front();
            }
            l.push_back(line);
        }
    });
    let addr = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("the server printed its address");
    (child, format!("http://{addr}"), log)
}

/// A C3D file (Intel float, 100 Hz, mm, z up) with every marker of the
/// built-in marker map `map`, written with the library's writer: each
/// marker at its own place, swinging with its own phase (`seed` shifts
/// them all, so every seed gives other bytes). `gaps`: markers knocked
/// out for a while — the map's first three markers for frames 10..50 (0.4 s,
/// longer than the default gap filling), its fourth for frames 5..7.
pub fn c3d_file(map: &str, frames: usize, seed: u64, gaps: bool) -> Vec<u8> {
    use relmo::mocap::c3d::write::{write_c3d, WriteOptions};
    use relmo::mocap::c3d::MarkerMotion;
    let map = relmo::mocap::MarkerMap::by_name(map).expect("a built-in map");
    let labels: Vec<String> = map.markers().iter().map(|s| s.to_string()).collect();
    let mut m = MarkerMotion::new(100.0, labels.clone(), "mm", frames);
    let s = seed as f64;
    for t in 0..frames {
        let tt = t as f64 / 100.0;
        for k in 0..labels.len() {
            let kf = k as f64;
            let p = [
                (k % 7) as f64 * 90.0 + 300.0 * (1.3 * tt + 0.7 * kf + s).sin(),
                (k / 7) as f64 * 70.0 + 200.0 * (0.9 * tt + 1.1 * kf + 0.5 * s).cos(),
                700.0 + kf * 25.0 + 150.0 * (2.1 * tt + 0.3 * kf).sin(),
            ];
            let gone =
                gaps && ((k < 3 && (10..50).contains(&t)) || (k == 3 && (5..7).contains(&t)));
            m.set(t, k, (!gone).then_some(p.map(|v| v as f32)));
        }
    }
    write_c3d(&m, &WriteOptions::default())
}
