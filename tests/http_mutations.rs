//! HTTP-level mutation harness: the real `relmo serve` binary on a temp data
//! dir is sent mutated real files, as uploads (`POST /v1/motions`) and as
//! query clips (`POST /v1/queries`), and the harness counts
//!
//! - server deaths (the process exited, or the connection was refused),
//! - 5xx answers (a 503 with `Retry-After` is backpressure, counted apart),
//! - hangs (a request over `RELMO_MUTATION_TIMEOUT_S`, default 60 s),
//! - lost motions: every upload answered 202 must end `succeeded`, or
//!   `failed` with per-file errors, account for each of its files, and every
//!   motion id its task reports must be listed by `GET /v1/motions` and
//!   readable through `/v1/motions/{id}`, `/features` and `/trajectories`,
//! - answers that show the server's file system paths.
//!
//! Sources: the repo's fixtures (stick.asf + stick.amc, the stick written as
//! BVH with its joint map, a Mixamo-named BVH generated here) and, when
//! present, every AMC (with its ASF) and BVH of the shared corpus
//! (`common::data_dir()`, read in place). Mutations: byte and bit flips,
//! chunk deletion, duplication and insertion, truncation, numbers replaced
//! by extreme values, the headers that declare sizes and rates (`Frames:`,
//! `Frame Time:`, `CHANNELS`, `:SAMPLES-PER-SECOND`, frame numbers, ASF
//! units, dofs, lengths), deep nesting, long lines, line endings and
//! encodings, splices of two files, garbage form fields (`fps`, `unit`,
//! `joint_map`, `label`, `name`, `skeleton_id`, unknown and repeated
//! fields, file names), skeleton/motion mismatches, and for query clips
//! garbage in every field of the query body.
//!
//! Deterministic: `RELMO_MUTATION_SEED` (default below) and
//! `RELMO_MUTATIONS=N` (default 300) inputs; `RELMO_MUTATION_ONLY=i,j` sends
//! only those inputs (after the same baseline), `RELMO_MUTATION_DRY=1` only
//! makes them, `RELMO_MUTATION_VERBOSE=1` prints every answer. A summary
//! line gives the counts.
//! Every input behind a finding is saved under `target/mutation-failures/`
//! with a `repro.sh` (curl against `$BASE`, the address of a running
//! `relmo serve`); the test fails on any death, 5xx, hang, loss or leak.
//!
//! Long run: `cargo build --release && RELMO_MUTATIONS=20000 cargo test
//! --release --test http_mutations -- --nocapture`.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use base64::Engine as _;
use serde_json::{json, Value};

const DEFAULT_SEED: u64 = 0x6d75_7461_7465_2121;

fn env_or<T: std::str::FromStr>(var: &str, default: T) -> T {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

// ---------------------------------------------------------------------------
// Deterministic randomness

/// SplitMix64: small, deterministic, so every run and failure reproduces.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn chance(&mut self, percent: usize) -> bool {
        self.below(100) < percent
    }
    fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
}

// ---------------------------------------------------------------------------
// Sources

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Amc,
    Bvh,
    Asf,
}

/// One unmutated motion file the inputs are made from.
struct Seed {
    name: String,
    bytes: Vec<u8>,
    kind: Kind,
    /// Index into [`Sources::skeletons`] (AMC).
    skeleton: Option<usize>,
    /// The joint map its upload needs (the stick written as BVH).
    joint_map: Option<Vec<u8>>,
}

struct Sources {
    seeds: Vec<Seed>,
    /// ASF files: name and bytes.
    skeletons: Vec<(String, Vec<u8>)>,
    /// The stick fixture's joint map (for joint-map mutations).
    stick_map: Vec<u8>,
    corpus: bool,
}

/// A BVH with a Mixamo-named hierarchy (found by the built-in `mixamo` map),
/// in centimetres at 120 Hz, with smooth made-up motion.
fn synth_bvh(frames: usize) -> String {
    // name, parent, offset (cm)
    let js: &[(&str, Option<usize>, [f64; 3])] = &[
        ("Hips", None, [0.0, 95.0, 0.0]),
        ("LeftUpLeg", Some(0), [9.0, -6.0, 0.0]),
        ("LeftLeg", Some(1), [0.0, -42.0, 0.0]),
        ("LeftFoot", Some(2), [0.0, -40.0, 0.0]),
        ("LeftToeBase", Some(3), [0.0, -6.0, 12.0]),
        ("LeftToe_End", Some(4), [0.0, 0.0, 6.0]),
        ("RightUpLeg", Some(0), [-9.0, -6.0, 0.0]),
        ("RightLeg", Some(6), [0.0, -42.0, 0.0]),
        ("RightFoot", Some(7), [0.0, -40.0, 0.0]),
        ("RightToeBase", Some(8), [0.0, -6.0, 12.0]),
        ("RightToe_End", Some(9), [0.0, 0.0, 6.0]),
        ("Spine", Some(0), [0.0, 10.0, 0.0]),
        ("Spine1", Some(11), [0.0, 12.0, 0.0]),
        ("Spine2", Some(12), [0.0, 12.0, 0.0]),
        ("Neck", Some(13), [0.0, 14.0, 0.0]),
        ("Head", Some(14), [0.0, 10.0, 2.0]),
        ("HeadTop_End", Some(15), [0.0, 18.0, 0.0]),
        ("LeftShoulder", Some(13), [4.0, 10.0, 0.0]),
        ("LeftArm", Some(17), [12.0, 0.0, 0.0]),
        ("LeftForeArm", Some(18), [28.0, 0.0, 0.0]),
        ("LeftHand", Some(19), [25.0, 0.0, 0.0]),
        ("LeftHandMiddle1", Some(20), [9.0, 0.0, 0.0]),
        ("RightShoulder", Some(13), [-4.0, 10.0, 0.0]),
        ("RightArm", Some(22), [-12.0, 0.0, 0.0]),
        ("RightForeArm", Some(23), [-28.0, 0.0, 0.0]),
        ("RightHand", Some(24), [-25.0, 0.0, 0.0]),
        ("RightHandMiddle1", Some(25), [-9.0, 0.0, 0.0]),
    ];
    fn write(
        out: &mut String,
        js: &[(&str, Option<usize>, [f64; 3])],
        i: usize,
        depth: usize,
        order: &mut Vec<usize>,
    ) {
        let pad = "\t".repeat(depth);
        let (name, parent, o) = js[i];
        let head = if parent.is_none() { "ROOT" } else { "JOINT" };
        let _ = writeln!(out, "{pad}{head} {name}\n{pad}{{");
        let _ = writeln!(out, "{pad}\tOFFSET {:.4} {:.4} {:.4}", o[0], o[1], o[2]);
        if parent.is_none() {
            let _ = writeln!(
                out,
                "{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            );
        } else {
            let _ = writeln!(out, "{pad}\tCHANNELS 3 Zrotation Xrotation Yrotation");
        }
        order.push(i);
        let children: Vec<usize> = (0..js.len()).filter(|&c| js[c].1 == Some(i)).collect();
        if children.is_empty() {
            let _ = writeln!(
                out,
                "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET 0.0000 3.0000 0.0000\n{pad}\t}}"
            );
        }
        for c in children {
            write(out, js, c, depth + 1, order);
        }
        let _ = writeln!(out, "{pad}}}");
    }
    let mut out = String::from("HIERARCHY\n");
    let mut order = Vec::new();
    write(&mut out, js, 0, 0, &mut order);
    let _ = writeln!(out, "MOTION\nFrames: {frames}\nFrame Time: 0.0083333");
    for f in 0..frames {
        let t = f as f64 / 120.0;
        let mut vals: Vec<f64> = vec![t * 40.0, 2.0 * (t * 7.0).sin(), 0.0];
        for (k, &j) in order.iter().enumerate() {
            let a = 25.0 * (t * 6.0 + k as f64).sin();
            let b = 10.0 * (t * 3.0 + 0.5 * j as f64).cos();
            vals.extend_from_slice(&[a, b, 0.3 * a]);
        }
        let line: Vec<String> = vals.iter().map(|v| format!("{v:.4}")).collect();
        let _ = writeln!(out, "{}", line.join(" "));
    }
    out
}

fn sources() -> Sources {
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let stick_map = std::fs::read(common::fixture("stick-bvh.jointmap.toml")).unwrap();
    let stick = relmo::mocap::io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &Default::default(),
    )
    .unwrap()
    .value;
    let stick_bvh = relmo::mocap::bvh::write_bvh(&stick).unwrap().into_bytes();
    let mut skeletons = vec![("stick.asf".to_string(), asf)];
    let mut seeds = vec![
        Seed {
            name: "stick.amc".into(),
            bytes: amc,
            kind: Kind::Amc,
            skeleton: Some(0),
            joint_map: None,
        },
        Seed {
            name: "stick.bvh".into(),
            bytes: stick_bvh,
            kind: Kind::Bvh,
            skeleton: None,
            joint_map: Some(stick_map.clone()),
        },
        Seed {
            name: "synth-mixamo.bvh".into(),
            bytes: synth_bvh(90).into_bytes(),
            kind: Kind::Bvh,
            skeleton: None,
            joint_map: None,
        },
    ];
    let mut corpus = false;
    if let Some(dir) = common::data_dir() {
        corpus = true;
        let mut skel_index: BTreeMap<PathBuf, usize> = BTreeMap::new();
        for row in common::motions(&dir) {
            let name = row.path.file_name().unwrap().to_string_lossy().to_string();
            let bytes = std::fs::read(&row.path).unwrap();
            let (kind, skeleton) = if row.format == "amc" {
                let sp = row.skeleton.clone().unwrap();
                let i = *skel_index.entry(sp.clone()).or_insert_with(|| {
                    let n = sp.file_name().unwrap().to_string_lossy().to_string();
                    skeletons.push((n, std::fs::read(&sp).unwrap()));
                    skeletons.len() - 1
                });
                (Kind::Amc, Some(i))
            } else {
                (Kind::Bvh, None)
            };
            seeds.push(Seed {
                name,
                bytes,
                kind,
                skeleton,
                joint_map: None,
            });
        }
    } else {
        eprintln!("notice: http_mutations runs on the repo's fixtures only (no shared corpus)");
    }
    Sources {
        seeds,
        skeletons,
        stick_map,
        corpus,
    }
}

// ---------------------------------------------------------------------------
// Mutations

const EXTREMES: &[&str] = &[
    "1e300",
    "-1e300",
    "1e-300",
    "-1e-300",
    "-1",
    "0",
    "-0",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "99999999999",
    "18446744073709551616",
    "4294967296",
    "2147483648",
    "1e309",
    "0x1F",
    "1,5",
    "+",
    "-",
    "",
    "1e",
    "9.9.9",
    "1e-320",
    "5e8",
];

/// Most bytes one mutation may add by repeating something.
const GROWTH: usize = 8 << 20;
/// Largest mutated file (the client builds every body in memory; the
/// server's 413 for big bodies is tested elsewhere).
const MAX_INPUT: usize = 24 << 20;

/// Finite but extreme values: they parse, so the task, the kinematics and
/// the features meet them.
const FINITE: &[&str] = &[
    "1e30", "-1e30", "1e15", "360000", "-720", "1e-30", "0", "3.4e38", "-3.5e38", "1e200", "7e-310",
];

const JUNK: &[&str] = &[
    " 1e308",
    " nan",
    " -",
    "\n",
    "{",
    "}",
    "(",
    ")",
    " 99999999999999999999",
    "\u{fffd}",
    " inf",
    "\r",
    " 0 0 0",
    "\t",
    ":",
    "\u{0}",
    " JOINT",
    "End Site",
    "MOTION\n",
    ":bonedata\n",
    "begin\n",
    "end\n",
    ":hierarchy\n",
    "#",
    "ROOT x\n",
    "CHANNELS 3",
    "Frames: 7\n",
];

fn line_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            out.push((s, i + 1));
            s = i + 1;
        }
    }
    if s < b.len() {
        out.push((s, b.len()));
    }
    out
}

/// Spans of number-looking tokens.
fn number_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    let num = |c: u8| c.is_ascii_digit() || matches!(c, b'.' | b'e' | b'E' | b'+' | b'-');
    while i < b.len() {
        let start_ok = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        let c = b[i];
        let starts = c.is_ascii_digit()
            || (matches!(c, b'-' | b'+' | b'.')
                && b.get(i + 1).is_some_and(|d| d.is_ascii_digit()));
        if start_ok && starts {
            let s = i;
            i += 1;
            while i < b.len() && num(b[i]) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// The first line whose trimmed start begins with `key` (ASCII
/// case-insensitive): its span and where the key ends.
fn find_line(b: &[u8], key: &str) -> Option<(usize, usize, usize)> {
    let k = key.as_bytes();
    for (s, e) in line_spans(b) {
        let line = &b[s..e];
        let lead = line
            .iter()
            .take_while(|c| **c == b' ' || **c == b'\t')
            .count();
        let rest = &line[lead..];
        if rest.len() >= k.len() && rest[..k.len()].eq_ignore_ascii_case(k) {
            return Some((s, e, s + lead + k.len()));
        }
    }
    None
}

/// Lines whose trimmed start begins with `key`.
fn lines_with(b: &[u8], key: &str) -> Vec<(usize, usize, usize)> {
    let k = key.as_bytes();
    line_spans(b)
        .into_iter()
        .filter_map(|(s, e)| {
            let line = &b[s..e];
            let lead = line
                .iter()
                .take_while(|c| **c == b' ' || **c == b'\t')
                .count();
            let rest = &line[lead..];
            (rest.len() >= k.len() && rest[..k.len()].eq_ignore_ascii_case(k)).then_some((
                s,
                e,
                s + lead + k.len(),
            ))
        })
        .collect()
}

/// Replaces the value after `key` on its first line (keeping the line end).
fn set_value(b: &[u8], key: &str, value: &str) -> Option<Vec<u8>> {
    let (_, e, k) = find_line(b, key)?;
    let mut end = e;
    while end > k && matches!(b[end - 1], b'\n' | b'\r') {
        end -= 1;
    }
    let mut v = b[..k].to_vec();
    v.push(b' ');
    v.extend_from_slice(value.as_bytes());
    v.extend_from_slice(&b[end..]);
    Some(v)
}

fn splice(v: &mut Vec<u8>, at: usize, what: &[u8]) {
    let at = at.min(v.len());
    v.splice(at..at, what.iter().copied());
}

fn big_number() -> String {
    "9".repeat(400)
}

fn extreme(rng: &mut Rng) -> String {
    if rng.chance(35) {
        return rng.pick(FINITE).to_string();
    }
    if rng.chance(5) {
        big_number()
    } else {
        rng.pick(EXTREMES).to_string()
    }
}

/// Numbers in `[from..]` replaced by extreme values, `n` of them.
fn numbers_to_extremes(v: &[u8], from: usize, n: usize, rng: &mut Rng) -> (Vec<u8>, String) {
    let spans: Vec<(usize, usize)> = number_spans(&v[from.min(v.len())..])
        .into_iter()
        .map(|(s, e)| (s + from, e + from))
        .collect();
    if spans.is_empty() {
        return (v.to_vec(), "no numbers".into());
    }
    let mut chosen: Vec<(usize, usize)> = (0..n).map(|_| *rng.pick(&spans)).collect();
    chosen.sort();
    chosen.dedup();
    let mut out = v.to_vec();
    let mut d = String::from("numbers→extremes");
    for &(s, e) in chosen.iter().rev() {
        let x = extreme(rng);
        let _ = write!(d, " @{s}={}", shorten(&x));
        out.splice(s..e, x.bytes());
    }
    (out, d)
}

fn shorten_to(s: &str, n: usize) -> String {
    if s.len() <= n {
        return s.to_string();
    }
    let mut k = n;
    while !s.is_char_boundary(k) {
        k -= 1;
    }
    format!("{}…", &s[..k])
}

fn shorten(s: &str) -> String {
    if s.len() > 24 {
        format!("{}({} bytes)", shorten_to(s, 12), s.len())
    } else {
        s.to_string()
    }
}

/// A chain of `d` nested BVH joints inserted after the root's CHANNELS.
fn bvh_deep(v: &[u8], d: usize, channels: bool) -> Vec<u8> {
    let at = find_line(v, "CHANNELS").map(|(_, e, _)| e).unwrap_or(0);
    let mut ins = String::new();
    for k in 0..d {
        let _ = write!(
            ins,
            "JOINT deep{k}\n{{\nOFFSET 0 1 0\nCHANNELS {}\n",
            if channels {
                "3 Zrotation Xrotation Yrotation"
            } else {
                "0"
            }
        );
    }
    ins.push_str("End Site\n{\nOFFSET 0 1 0\n}\n");
    ins.push_str(&"}\n".repeat(d));
    let mut out = v.to_vec();
    splice(&mut out, at, ins.as_bytes());
    out
}

/// A chain of `d` ASF bones hung below the root.
fn asf_deep(v: &[u8], d: usize) -> Vec<u8> {
    let Some((hs, _, _)) = find_line(v, ":hierarchy") else {
        return v.to_vec();
    };
    let mut bones = String::new();
    for k in 0..d {
        let _ = writeln!(
            bones,
            "begin\nid {}\nname deep{k}\ndirection 0 1 0\nlength 1\naxis 0 0 0 XYZ\ndof rx\nend",
            1000 + k
        );
    }
    let mut chain = String::from("root deep0\n");
    for k in 1..d {
        let _ = writeln!(chain, "deep{} deep{k}", k - 1);
    }
    let mut out = v[..hs].to_vec();
    out.extend_from_slice(bones.as_bytes());
    let tail = &v[hs..];
    // Before the hierarchy's last `end`.
    let ends = lines_with(tail, "end");
    let at = ends.last().map(|&(s, _, _)| s).unwrap_or(tail.len());
    out.extend_from_slice(&tail[..at]);
    out.extend_from_slice(chain.as_bytes());
    out.extend_from_slice(&tail[at..]);
    out
}

/// One generic mutation of `v`.
fn generic(v: &mut Vec<u8>, rng: &mut Rng, others: &[&[u8]]) -> String {
    let lines = line_spans(v);
    let len = v.len();
    match rng.below(16) {
        0 => {
            let n = 1 + rng.below(8);
            let mut d = String::from("flip");
            for _ in 0..n {
                if v.is_empty() {
                    break;
                }
                let at = rng.below(v.len());
                let val = rng.next() as u8;
                v[at] = val;
                let _ = write!(d, " {at}={val}");
            }
            d
        }
        1 => {
            if v.is_empty() {
                return "bitflip (empty)".into();
            }
            let at = rng.below(v.len());
            let bit = rng.below(8);
            v[at] ^= 1 << bit;
            format!("bitflip {at}.{bit}")
        }
        2 => {
            let s = rng.below(len + 1);
            let n = 1 + {
                let small = rng.chance(50);
                rng.below(if small { 16 } else { 4096 })
            };
            let e = (s + n).min(len);
            v.drain(s..e);
            format!("delete {s}..{e}")
        }
        3 => {
            let s = rng.below(len + 1);
            let n = 1 + {
                let small = rng.chance(50);
                rng.below(if small { 64 } else { 65536 })
            };
            let e = (s + n).min(len);
            let chunk = v[s..e].to_vec();
            let times = 1 + {
                let small = rng.chance(80);
                rng.below(if small { 2 } else { 16 })
            };
            let times = times.min((GROWTH / chunk.len().max(1)).max(1));
            let at = rng.below(len + 1);
            for _ in 0..times {
                splice(v, at, &chunk);
            }
            format!("duplicate {s}..{e} ×{times} at {at}")
        }
        4 => {
            let at = rng.below(len + 1);
            let j = *rng.pick(JUNK);
            splice(v, at, j.as_bytes());
            format!("insert {j:?} at {at}")
        }
        5 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(64);
            let r: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            splice(v, at, &r);
            format!("insert {n} random bytes at {at}")
        }
        6 => {
            let at = rng.below(len + 1);
            v.truncate(at);
            format!("truncate at {at}")
        }
        7 => {
            let n = 1 + rng.below(4);
            let (out, d) = numbers_to_extremes(v, 0, n, rng);
            *v = out;
            d
        }
        8 => {
            if lines.is_empty() {
                return "delete line (none)".into();
            }
            let i = rng.below(lines.len());
            let n = 1 + rng.below(3);
            let (s, _) = lines[i];
            let (_, e) = lines[(i + n - 1).min(lines.len() - 1)];
            v.drain(s..e);
            format!("delete {n} lines at {s}")
        }
        9 => {
            if lines.is_empty() {
                return "duplicate line (none)".into();
            }
            let (s, e) = *rng.pick(&lines);
            let times = *rng.pick(&[1usize, 2, 10, 1000, 20000]);
            let line = v[s..e].to_vec();
            let times = times.min((GROWTH / line.len().max(1)).max(1));
            let mut ins = Vec::with_capacity(line.len() * times);
            for _ in 0..times {
                ins.extend_from_slice(&line);
            }
            splice(v, e, &ins);
            format!("duplicate line at {s} ×{times}")
        }
        10 => {
            if lines.len() < 2 {
                return "swap (too few lines)".into();
            }
            let a = *rng.pick(&lines);
            let b = *rng.pick(&lines);
            let (x, y) = if a.0 <= b.0 { (a, b) } else { (b, a) };
            if x.1 > y.0 {
                return "swap (same line)".into();
            }
            let mut out = Vec::with_capacity(v.len());
            out.extend_from_slice(&v[..x.0]);
            out.extend_from_slice(&v[y.0..y.1]);
            out.extend_from_slice(&v[x.1..y.0]);
            out.extend_from_slice(&v[x.0..x.1]);
            out.extend_from_slice(&v[y.1..]);
            *v = out;
            format!("swap lines at {} and {}", x.0, y.0)
        }
        11 => {
            let at = lines.get(rng.below(lines.len().max(1))).map_or(0, |l| l.0);
            let n = *rng.pick(&[1000usize, 65536, 1 << 20, 3 << 20]);
            let (line, what) = match rng.below(4) {
                0 => ("1 ".repeat(n / 2), "numbers"),
                1 => ("a".repeat(n), "letters"),
                2 => ("7".repeat(n), "one huge number"),
                _ => (" ".repeat(n), "spaces"),
            };
            let mut ins = line.into_bytes();
            if rng.chance(70) {
                ins.push(b'\n');
            }
            splice(v, at, &ins);
            format!("long line of {n} {what} at {at}")
        }
        12 => {
            let at = rng.below(len + 1);
            let d = *rng.pick(&[100usize, 10_000, 200_000]);
            let c = *rng.pick(&["{\n", "{", "(", "[", "}\n"]);
            splice(v, at, c.repeat(d).as_bytes());
            format!("{d}× {c:?} at {at}")
        }
        13 => match rng.below(3) {
            0 => {
                let s: Vec<u8> = v
                    .iter()
                    .flat_map(|&c| {
                        if c == b'\n' {
                            vec![b'\r', b'\n']
                        } else {
                            vec![c]
                        }
                    })
                    .collect();
                *v = s;
                "LF → CRLF".into()
            }
            1 => {
                for c in v.iter_mut() {
                    if *c == b'\n' {
                        *c = b'\r';
                    }
                }
                "LF → CR".into()
            }
            _ => {
                v.retain(|&c| c != b'\n');
                "all LF removed".into()
            }
        },
        14 => match rng.below(3) {
            0 => {
                let mut out = vec![0xEF, 0xBB, 0xBF];
                out.extend_from_slice(v);
                *v = out;
                "UTF-8 BOM".into()
            }
            1 => {
                let mut out = vec![0xFF, 0xFE];
                for &c in v.iter() {
                    out.push(c);
                    out.push(0);
                }
                *v = out;
                "UTF-16LE".into()
            }
            _ => {
                let at = rng.below(len + 1);
                splice(v, at, &[0u8; 16]);
                format!("16 NUL at {at}")
            }
        },
        _ => {
            if others.is_empty() {
                return "splice (no other)".into();
            }
            let o = *rng.pick(others);
            let a = rng.below(len + 1);
            let b = rng.below(o.len() + 1);
            v.truncate(a);
            v.extend_from_slice(&o[b..]);
            format!("splice: own ..{a} + other {b}..")
        }
    }
}

/// One format-aware mutation; `None` when it does not apply.
fn targeted(v: &[u8], kind: Kind, rng: &mut Rng) -> Option<(Vec<u8>, String)> {
    match kind {
        Kind::Bvh => match rng.below(7) {
            0 => {
                let x = *rng.pick(&[
                    "1000000",
                    "999999",
                    "800000",
                    "1000001",
                    "4294967296",
                    "18446744073709551615",
                    "-1",
                    "0",
                    "1e9",
                    "NaN",
                    "",
                    "120000000",
                ]);
                set_value(v, "Frames:", x).map(|o| (o, format!("Frames: {x}")))
            }
            1 => {
                let x = *rng.pick(&[
                    "1e-300", "0", "-0.0083", "NaN", "inf", "1e300", "5e-9", "0.0001", "0.00049",
                    "0.0005", "1", "2", "1.0001", "-inf", "1e-320",
                ]);
                set_value(v, "Frame Time:", x).map(|o| (o, format!("Frame Time: {x}")))
            }
            2 => {
                let ls = lines_with(v, "CHANNELS");
                if ls.is_empty() {
                    return None;
                }
                let (_, e, k) = *rng.pick(&ls);
                let x = *rng.pick(&["0", "7", "1000000", "-1", "4294967296", "2", "64"]);
                // Replace the count only: the first token after the key.
                let mut s = k;
                while s < e && v[s] == b' ' {
                    s += 1;
                }
                let mut t = s;
                while t < e && !v[t].is_ascii_whitespace() {
                    t += 1;
                }
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[t..]);
                Some((o, format!("CHANNELS count at {s} → {x}")))
            }
            3 => {
                let d = *rng.pick(&[64usize, 199, 200, 201, 1000, 5000, 100_000]);
                let ch = rng.chance(50);
                Some((
                    bvh_deep(v, d, ch),
                    format!("{d} nested joints (channels: {ch})"),
                ))
            }
            4 => {
                let ls = lines_with(v, "OFFSET");
                let &(s, _, _) = ls.get(rng.below(ls.len().max(1)))?;
                let (o, d) = numbers_to_extremes(v, s, 1 + rng.below(3), rng);
                Some((o, format!("OFFSET: {d}")))
            }
            5 => {
                let (s, _, _) = find_line(v, "MOTION")?;
                let (o, d) = numbers_to_extremes(v, s, 1 + rng.below(4), rng);
                Some((o, format!("MOTION values: {d}")))
            }
            _ => {
                // Frames: claims many more lines than there are.
                let (_, _, k) = find_line(v, "Frames:")?;
                let end = v[k..]
                    .iter()
                    .position(|&c| c == b'\n')
                    .map_or(v.len(), |p| k + p);
                let n: usize = String::from_utf8_lossy(&v[k..end]).trim().parse().ok()?;
                let x = (n * *rng.pick(&[2usize, 100, 10_000])).to_string();
                set_value(v, "Frames:", &x).map(|o| (o, format!("Frames: {n} → {x}")))
            }
        },
        Kind::Amc => match rng.below(5) {
            0 => {
                let x = *rng.pick(&[
                    "1e300", "1e-300", "0", "-1", "NaN", "inf", "5e8", "2000", "2000.001", "0.999",
                    "1", "120", "abc", "",
                ]);
                if let Some(o) = set_value(v, ":SAMPLES-PER-SECOND", x) {
                    return Some((o, format!(":SAMPLES-PER-SECOND {x} (replaced)")));
                }
                let at = find_line(v, ":FULLY-SPECIFIED").map_or(0, |l| l.0);
                let mut o = v.to_vec();
                splice(&mut o, at, format!(":SAMPLES-PER-SECOND {x}\n").as_bytes());
                Some((o, format!(":SAMPLES-PER-SECOND {x} (inserted)")))
            }
            1 => {
                let frames: Vec<(usize, usize)> = line_spans(v)
                    .into_iter()
                    .filter(|&(s, e)| {
                        let t = String::from_utf8_lossy(&v[s..e]);
                        let t = t.trim();
                        !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit())
                    })
                    .collect();
                let x = *rng.pick(&[
                    "0",
                    "4294967296",
                    "999999999",
                    "1000000",
                    "18446744073709551615",
                    "-5",
                    "1e3",
                    "2",
                ]);
                if frames.is_empty() || rng.chance(30) {
                    let mut o = v.to_vec();
                    o.extend_from_slice(format!("\n{x}\n").as_bytes());
                    return Some((o, format!("frame number {x} appended")));
                }
                let (s, e) = *rng.pick(&frames);
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.push(b'\n');
                o.extend_from_slice(&v[e..]);
                Some((o, format!("frame number at {s} → {x}")))
            }
            2 => {
                let (s, e, _) = find_line(v, ":DEGREES")?;
                let x = *rng.pick(&[":RADIANS\n", "", ":DEGREES\n:RADIANS\n", ":GRADIANS\n"]);
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[e..]);
                Some((o, format!(":DEGREES → {x:?}")))
            }
            3 => {
                let ls = line_spans(v);
                if ls.is_empty() {
                    return None;
                }
                let (_, e) = *rng.pick(&ls);
                let mut end = e;
                while end > 0 && matches!(v[end - 1], b'\n' | b'\r') {
                    end -= 1;
                }
                let x = *rng.pick(&[" 1 2 3 4 5", " 1e300", " nan", "\nunknownbone 1 2 3", " x"]);
                let mut o = v[..end].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[end..]);
                Some((o, format!("line ending at {end} + {x:?}")))
            }
            _ => {
                let (o, d) = numbers_to_extremes(v, 0, 1 + rng.below(6), rng);
                Some((o, format!("values: {d}")))
            }
        },
        Kind::Asf => match rng.below(8) {
            0 => {
                let x = extreme(rng);
                let key = *rng.pick(&["length", "mass", "angle"]);
                let x = if key == "angle" {
                    rng.pick(&["rad", "deg", "grad", "", "1e300"]).to_string()
                } else {
                    x
                };
                set_value(v, key, &x).map(|o| (o, format!(":units {key} {}", shorten(&x))))
            }
            1 => {
                let d = *rng.pick(&[50usize, 199, 200, 201, 1000, 5000, 50_000]);
                Some((asf_deep(v, d), format!("{d} chained bones")))
            }
            2 => {
                let ls = lines_with(v, "dof");
                let &(s, e, _) = ls.get(rng.below(ls.len().max(1)))?;
                let n = *rng.pick(&[4usize, 100, 1000, 100_000]);
                let x = if rng.chance(30) {
                    "dof tx ty tz l rx ry rz\n".to_string()
                } else {
                    format!("dof{}\n", " rx".repeat(n))
                };
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[e..]);
                Some((o, format!("dof line at {s} → {}", shorten(&x))))
            }
            3 => {
                let key = *rng.pick(&["length", "direction", "axis", "position", "orientation"]);
                let ls = lines_with(v, key);
                let &(s, _, _) = ls.get(rng.below(ls.len().max(1)))?;
                let (o, d) = numbers_to_extremes(v, s, 1, rng);
                Some((o, format!("{key}: {d}")))
            }
            4 => {
                let ls = lines_with(v, "end");
                let &(s, _, _) = ls.last()?;
                let x = *rng.pick(&[
                    "lfemur lfemur\n",
                    "ltibia lfemur\n",
                    "root root\n",
                    "nobody lfemur\n",
                    "lfemur nobody\n",
                    "root\n",
                ]);
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[s..]);
                Some((o, format!("hierarchy line {x:?}")))
            }
            5 => {
                // Duplicate a bone block (same name twice).
                let b = lines_with(v, "begin");
                let e = lines_with(v, "end");
                let &(s, _, _) = b.get(1 + rng.below(b.len().saturating_sub(1).max(1)))?;
                let &(_, ee, _) = e.iter().find(|l| l.0 > s)?;
                let block = v[s..ee].to_vec();
                let mut o = v.to_vec();
                splice(&mut o, ee, &block);
                Some((o, format!("bone block at {s} duplicated")))
            }
            6 => {
                let ls = lines_with(v, "limits");
                let &(s, e, _) = ls.get(rng.below(ls.len().max(1)))?;
                let x = *rng.pick(&[
                    "limits (1e300 -1e300)\n",
                    "limits (nan nan)\n",
                    "limits (\n",
                    "limits ()\n",
                    "limits (-inf inf)\n",
                ]);
                let mut o = v[..s].to_vec();
                o.extend_from_slice(x.as_bytes());
                o.extend_from_slice(&v[e..]);
                Some((o, format!("limits at {s} → {x:?}")))
            }
            _ => {
                let (o, d) = numbers_to_extremes(v, 0, 1 + rng.below(4), rng);
                Some((o, d))
            }
        },
    }
}

/// 1–3 stacked mutations of `b`: generic ones and format-aware ones.
fn mutate(b: &[u8], kind: Kind, rng: &mut Rng, others: &[&[u8]]) -> (Vec<u8>, String) {
    let n = if rng.chance(70) { 1 } else { 2 + rng.below(2) };
    let mut v = b.to_vec();
    let mut d = Vec::new();
    for _ in 0..n {
        let t = if rng.chance(45) {
            targeted(&v, kind, rng)
        } else {
            None
        };
        match t {
            Some((o, what)) => {
                v = o;
                d.push(what);
            }
            None => d.push(generic(&mut v, rng, others)),
        }
        if v.len() > MAX_INPUT {
            v.truncate(MAX_INPUT);
            d.push(format!("cut to {MAX_INPUT} bytes"));
        }
    }
    (v, d.join("; "))
}

// ---------------------------------------------------------------------------
// Inputs

#[derive(Clone)]
struct Part {
    field: String,
    file: Option<String>,
    bytes: Vec<u8>,
}

impl Part {
    fn file(field: &str, name: &str, bytes: Vec<u8>) -> Part {
        Part {
            field: field.into(),
            file: Some(name.into()),
            bytes,
        }
    }
    fn text(field: &str, value: impl Into<Vec<u8>>) -> Part {
        Part {
            field: field.into(),
            file: None,
            bytes: value.into(),
        }
    }
}

#[derive(Clone)]
enum Request {
    Upload(Vec<Part>),
    Query { query: String, body: Vec<u8> },
}

#[derive(Clone)]
struct Input {
    index: usize,
    req: Request,
    desc: String,
}

impl Input {
    fn n_motions(&self) -> usize {
        match &self.req {
            Request::Upload(parts) => parts.iter().filter(|p| p.field == "motion").count(),
            Request::Query { .. } => 0,
        }
    }
    fn kind(&self) -> &'static str {
        match self.req {
            Request::Upload(_) => "upload",
            Request::Query { .. } => "query",
        }
    }
}

/// What a generator needs of the live server: stored skeleton ids per
/// [`Sources::skeletons`] entry, and stored motions.
#[derive(Default)]
struct Stored {
    skeleton_ids: Vec<Option<String>>,
    motions: Vec<(String, usize)>,
}

fn garbage_value(field: &str, rng: &mut Rng, src: &Sources, stored: &Stored) -> Vec<u8> {
    let s: String = match field {
        "fps" => rng
            .pick(&[
                "",
                "abc",
                "NaN",
                "nan",
                "inf",
                "-inf",
                "-1",
                "0",
                "1e300",
                "1e-300",
                "0.5",
                "1",
                "2000",
                "2000.0001",
                "120",
                "30",
                "99999999999",
                "1e309",
                " 60 ",
                "\u{0}",
                "60;drop",
                "1_000",
                "0x78",
                "\u{661}\u{662}\u{660}",
                "0.99999",
                "-0",
            ])
            .to_string(),
        "unit" => rng
            .pick(&[
                "m",
                "cm",
                "mm",
                "in",
                "ft",
                "",
                "0",
                "-1",
                "NaN",
                "inf",
                "1e300",
                "1e-300",
                "furlong",
                "0.01",
                "1e-9",
                "-0",
                "CM",
                "1e-320",
                "99999999999",
            ])
            .to_string(),
        "joint_map" => match rng.below(6) {
            0 => {
                let (v, _) = mutate(&src.stick_map, Kind::Asf, rng, &[]);
                return v;
            }
            1 => {
                let mut t = String::from("name = \"big\"\n[joints]\n");
                for k in 0..*rng.pick(&[100usize, 10_000, 100_000]) {
                    let _ = writeln!(t, "j{k} = \"bone{k}\"");
                }
                t
            }
            2 => {
                return (0..1 + rng.below(200)).map(|_| rng.next() as u8).collect();
            }
            3 => {
                let mut t = String::from_utf8(src.stick_map.clone()).unwrap();
                let u = *rng.pick(&["1e300", "-1", "0", "\"furlong\"", "\"nan\"", "1e-300"]);
                t = t.replace("unit = \"cm\"", &format!("unit = {u}"));
                t
            }
            _ => rng
                .pick(&[
                    "{",
                    "[",
                    "{}",
                    "{\"joints\": 5}",
                    "{\"name\":\"x\",\"joints\":{\"root\":\"nope\"}}",
                    "[joints]\nroot = \"nope\"\n",
                    "unit = 1e300\n[joints]\n",
                    "[joints]\nroot = \"Hips\"\nroot = \"Hips\"\n",
                    "[joints]\nnotajoint = \"Hips\"\n",
                    "",
                    "\u{0}",
                    "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
                ])
                .to_string(),
        },
        "label" | "name" => match rng.below(10) {
            0 => "x".repeat(100_000),
            1 => return vec![0xff, 0xfe, 0x00, 0x41],
            _ => rng
                .pick(&[
                    "",
                    "\u{0}",
                    "../../etc/passwd",
                    "ünïcødé 🕺",
                    "a\r\nb",
                    "<script>alert(1)</script>",
                    "' OR 1=1 --",
                    " ",
                    "walk",
                ])
                .to_string(),
        },
        "skeleton_id" => match rng.below(5) {
            0 => stored
                .skeleton_ids
                .iter()
                .flatten()
                .nth(rng.below(stored.skeleton_ids.len()))
                .cloned()
                .unwrap_or_default(),
            1 => (0..32)
                .map(|_| format!("{:02x}", rng.next() as u8))
                .collect(),
            2 => "x".repeat(10_000),
            _ => rng
                .pick(&["", "../../blobs", "s0", "\u{0}", "%2e%2e%2f", "m0"])
                .to_string(),
        },
        _ => "garbage".into(),
    };
    s.into_bytes()
}

/// The parts of an unmutated upload of `seed`.
fn seed_parts(src: &Sources, i: usize, bytes: Vec<u8>) -> Vec<Part> {
    let s = &src.seeds[i];
    let mut parts = vec![Part::file("motion", &s.name, bytes)];
    if let Some(k) = s.skeleton {
        let (n, b) = &src.skeletons[k];
        parts.push(Part::file("skeleton", n, b.clone()));
    }
    if let Some(m) = &s.joint_map {
        parts.push(Part::text("joint_map", m.clone()));
    }
    parts
}

fn others_of<'a>(src: &'a Sources, kind: Kind, rng: &mut Rng) -> Vec<&'a [u8]> {
    let same: Vec<&[u8]> = src
        .seeds
        .iter()
        .filter(|s| s.kind == kind)
        .map(|s| s.bytes.as_slice())
        .collect();
    if same.is_empty() {
        return same;
    }
    (0..2).map(|_| *rng.pick(&same)).collect()
}

fn gen_upload(index: usize, src: &Sources, stored: &Stored, rng: &mut Rng) -> Input {
    let si = rng.below(src.seeds.len());
    let seed = &src.seeds[si];
    let mode = rng.below(100);
    let mut desc = format!("upload of {}: ", seed.name);
    let mut parts;
    if mode < 55 {
        // The motion mutated.
        let others = others_of(src, seed.kind, rng);
        let (m, d) = mutate(&seed.bytes, seed.kind, rng, &others);
        desc += &format!("motion {d}");
        parts = seed_parts(src, si, m);
    } else if mode < 68 {
        // The skeleton mutated (AMC), or the joint map (BVH).
        parts = seed_parts(src, si, seed.bytes.clone());
        match seed.skeleton {
            Some(k) => {
                let others: Vec<&[u8]> = src.skeletons.iter().map(|s| s.1.as_slice()).collect();
                let (b, d) = mutate(&src.skeletons[k].1, Kind::Asf, rng, &others);
                desc += &format!("skeleton {} {d}", src.skeletons[k].0);
                parts.retain(|p| p.field != "skeleton");
                parts.push(Part::file("skeleton", &src.skeletons[k].0, b));
            }
            None => {
                parts.retain(|p| p.field != "joint_map");
                parts.push(Part::text(
                    "joint_map",
                    garbage_value("joint_map", rng, src, stored),
                ));
                desc += "garbage joint_map";
            }
        }
    } else if mode < 84 {
        // Garbage form fields, the files lightly mutated or not.
        let bytes = if rng.chance(30) {
            let (m, d) = mutate(&seed.bytes, seed.kind, rng, &[]);
            desc += &format!("motion {d}; ");
            m
        } else {
            seed.bytes.clone()
        };
        parts = seed_parts(src, si, bytes);
        let fields = ["fps", "unit", "joint_map", "label", "name", "skeleton_id"];
        let n = 1 + rng.below(3);
        for _ in 0..n {
            let f = *rng.pick(&fields);
            let v = garbage_value(f, rng, src, stored);
            let _ = write!(desc, "{f}={:?} ", shorten(&String::from_utf8_lossy(&v)));
            if f == "joint_map" {
                parts.retain(|p| p.field != "joint_map");
            }
            parts.push(Part::text(f, v));
        }
        if rng.chance(10) {
            parts.push(Part::text("evil", "1"));
            desc += "unknown field; ";
        }
        if rng.chance(10) {
            let f = rng.pick(&["fps", "label", "unit"]).to_string();
            parts.push(Part::text(&f, "30"));
            parts.push(Part::text(&f, "60"));
            desc += &format!("{f} twice; ");
        }
        if rng.chance(15) {
            let n = rng
                .pick(&[
                    "",
                    "../../../etc/passwd.amc",
                    "a\"b.amc",
                    "x.AMC",
                    "noext",
                    "ü.bvh",
                    "a\r\nContent-Type: text/plain\r\n\r\n.amc",
                ])
                .to_string();
            let n = if rng.chance(20) {
                format!("{}.bvh", "n".repeat(10_000))
            } else {
                n
            };
            if let Some(p) = parts.iter_mut().find(|p| p.field == "motion") {
                desc += &format!("file name {:?}; ", shorten(&n));
                p.file = Some(n);
            }
        }
    } else {
        // Skeleton / motion mismatches, several files.
        parts = seed_parts(src, si, seed.bytes.clone());
        let other_skel = rng.below(src.skeletons.len());
        match rng.below(11) {
            0 => {
                parts.retain(|p| p.field != "skeleton");
                let (n, b) = &src.skeletons[other_skel];
                parts.push(Part::file("skeleton", n, b.clone()));
                desc += &format!("with skeleton {n}");
            }
            1 => {
                parts.retain(|p| p.field != "skeleton");
                desc += "without its skeleton";
            }
            2 => {
                parts.retain(|p| p.field != "skeleton");
                let b = src.seeds.iter().find(|s| s.kind == Kind::Bvh).unwrap();
                parts.push(Part::file("skeleton", "skel.asf", b.bytes.clone()));
                desc += "a BVH as its skeleton";
            }
            3 => {
                let (n, b) = &src.skeletons[other_skel];
                parts.push(Part::file("skeleton", n, b.clone()));
                desc += &format!("an extra skeleton {n}");
            }
            4 => {
                let ext = *rng.pick(&[".bvh", ".amc", ".asf", "", ".c3d", ".AMC"]);
                let stem = seed
                    .name
                    .rsplit_once('.')
                    .map_or(seed.name.as_str(), |x| x.0);
                let n = format!("{stem}{ext}");
                if let Some(p) = parts.iter_mut().find(|p| p.field == "motion") {
                    p.file = Some(n.clone());
                }
                desc += &format!("named {n}");
            }
            5 => {
                let (n, b) = &src.skeletons[other_skel];
                parts.retain(|p| p.field != "motion");
                parts.push(Part::file("motion", n, b.clone()));
                desc += "an ASF as the motion";
            }
            6 => {
                parts.retain(|p| p.field != "motion");
                desc += "no motion";
            }
            7 => {
                parts.retain(|p| p.field != "skeleton");
                let id = stored
                    .skeleton_ids
                    .get(other_skel)
                    .cloned()
                    .flatten()
                    .unwrap_or_else(|| "s-unknown".into());
                parts.push(Part::text("skeleton_id", id.clone()));
                desc += &format!("skeleton_id {id} (of {})", src.skeletons[other_skel].0);
            }
            8 => {
                // Several files: some mutated, same skeleton.
                let n = 2 + rng.below(4);
                let same: Vec<usize> = (0..src.seeds.len())
                    .filter(|&j| {
                        src.seeds[j].skeleton == seed.skeleton
                            && src.seeds[j].joint_map.is_none() == seed.joint_map.is_none()
                    })
                    .collect();
                for k in 0..n {
                    let j = *rng.pick(&same);
                    let s = &src.seeds[j];
                    let (b, d) = if rng.chance(50) {
                        mutate(&s.bytes, s.kind, rng, &[])
                    } else {
                        (s.bytes.clone(), "clean".into())
                    };
                    let name = format!("f{k}-{}", s.name);
                    let _ = write!(desc, "+ {name} {d}; ");
                    parts.push(Part::file("motion", &name, b));
                }
            }
            9 => {
                // A BVH with another skeleton's joint map.
                let b = rng.below(src.seeds.len());
                let s = &src.seeds[b];
                parts = vec![
                    Part::file("motion", &s.name, s.bytes.clone()),
                    Part::text("joint_map", src.stick_map.clone()),
                ];
                if let Some(k) = s.skeleton {
                    parts.push(Part::file(
                        "skeleton",
                        &src.skeletons[k].0,
                        src.skeletons[k].1.clone(),
                    ));
                }
                desc = format!("upload of {} with the stick's joint map", s.name);
            }
            _ => {
                let (n, b) = &src.skeletons[other_skel];
                parts.push(Part::file("skeleton", n, b.clone()));
                let id = stored
                    .skeleton_ids
                    .iter()
                    .flatten()
                    .next()
                    .cloned()
                    .unwrap_or_default();
                parts.push(Part::text("skeleton_id", id));
                desc += "two skeletons and a skeleton_id";
            }
        }
    }
    if rng.chance(8) {
        // A frame-rate override on top.
        let v = garbage_value("fps", rng, src, stored);
        let _ = write!(desc, "; fps={:?}", String::from_utf8_lossy(&v));
        parts.push(Part::text("fps", v));
    }
    // Field order is shuffled sometimes (skeleton after the motion etc.).
    if rng.chance(20) && parts.len() > 1 {
        let a = rng.below(parts.len());
        let b = rng.below(parts.len());
        parts.swap(a, b);
    }
    // A label keeps the catalogue readable.
    if !parts.iter().any(|p| p.field == "label") {
        parts.push(Part::text("label", format!("mut{index}")));
    }
    Input {
        index,
        req: Request::Upload(parts),
        desc,
    }
}

fn gen_query(index: usize, src: &Sources, stored: &Stored, rng: &mut Rng) -> Input {
    let si = rng.below(src.seeds.len());
    let seed = &src.seeds[si];
    let mut desc = format!("query clip of {}: ", seed.name);
    let mut ex = serde_json::Map::new();
    if rng.chance(6) && !stored.motions.is_empty() {
        let (id, n) = rng.pick(&stored.motions).clone();
        ex.insert("motion_id".into(), json!(id));
        desc = format!("query of stored {id} ({n} frames): ");
    } else {
        let bytes = if rng.chance(80) {
            let others = others_of(src, seed.kind, rng);
            let (b, d) = mutate(&seed.bytes, seed.kind, rng, &others);
            desc += &d;
            b
        } else {
            desc += "clean";
            seed.bytes.clone()
        };
        let mut b64 = base64::engine::general_purpose::STANDARD.encode(&bytes);
        if rng.chance(4) {
            b64.insert(rng.below(b64.len() + 1), '!');
            desc += "; bad base64";
        }
        let mut clip = serde_json::Map::new();
        let name = if rng.chance(10) {
            let n = rng
                .pick(&["x.amc", "x.bvh", "x.asf", "x", "", "../x.bvh", "X.BVH"])
                .to_string();
            let _ = write!(desc, "; file_name {n:?}");
            n
        } else {
            seed.name.clone()
        };
        clip.insert("file_name".into(), json!(name));
        clip.insert("content_base64".into(), json!(b64));
        let own = seed
            .skeleton
            .and_then(|k| stored.skeleton_ids.get(k).cloned().flatten());
        let sid = match rng.below(20) {
            0..=13 => own,
            14..=16 => stored
                .skeleton_ids
                .get(rng.below(stored.skeleton_ids.len()))
                .cloned()
                .flatten(),
            17 => Some(
                String::from_utf8_lossy(&garbage_value("skeleton_id", rng, src, stored)).into(),
            ),
            _ => None,
        };
        if let Some(s) = sid {
            let _ = write!(desc, "; skeleton_id {}", shorten(&s));
            clip.insert("skeleton_id".into(), json!(s));
        }
        if let Some(m) = &seed.joint_map {
            if rng.chance(90) {
                clip.insert("joint_map".into(), json!(String::from_utf8_lossy(m)));
            }
        }
        if rng.chance(8) {
            let m = garbage_value("joint_map", rng, src, stored);
            desc += "; garbage joint_map";
            clip.insert("joint_map".into(), json!(String::from_utf8_lossy(&m)));
        }
        if rng.chance(10) {
            let fps = [
                json!(0),
                json!(-1),
                json!(1e300),
                json!(1e-300),
                json!(2000.5),
                json!(0.5),
                json!(30),
                json!(1e308),
                json!(-0.0),
                json!("60"),
                json!(null),
                json!(u64::MAX),
            ];
            let f = rng.pick(&fps).clone();
            let _ = write!(desc, "; fps {f}");
            clip.insert("fps".into(), f);
        }
        ex.insert("clip".into(), Value::Object(clip));
    }
    // Most queries keep their other fields sane, so the clip is what is tested.
    let garbage = rng.chance(50);
    let ranges = [
        json!(0),
        json!(3),
        json!(1_000_000),
        json!(u64::MAX),
        json!(-1),
        json!(1.5),
    ];
    let secs = [
        json!(0.0),
        json!(0.1),
        json!(1e300),
        json!(-1e300),
        json!(1e-300),
        json!(-1),
        json!(1e20),
    ];
    for (key, pool) in [
        ("from_frame", &ranges[..]),
        ("to_frame", &ranges[..]),
        ("from_s", &secs[..]),
        ("to_s", &secs[..]),
    ] {
        if garbage && rng.chance(10) {
            let v = rng.pick(pool).clone();
            let _ = write!(desc, "; {key} {v}");
            ex.insert(key.into(), v);
        }
    }
    let mut body = serde_json::Map::new();
    body.insert("example".into(), Value::Object(ex));
    if garbage && rng.chance(50) {
        let m = *rng.pick(&["exact", "fuzzy", "adaptive", "bogus"]);
        body.insert("mode".into(), json!(m));
        let _ = write!(desc, "; mode {m}");
        if m != "adaptive" && rng.chance(40) {
            let k = *rng.pick(&[1usize, 2, 5, 100, 1_000_000]);
            body.insert("mismatches".into(), json!(k));
            let _ = write!(desc, "; mismatches {k}");
        }
    }
    if garbage && rng.chance(20) {
        body.insert("rank".into(), json!(*rng.pick(&["dtw", "length", "x"])));
        desc += "; rank";
    }
    if garbage && rng.chance(20) {
        let l = rng
            .pick(&[json!(0), json!(1), json!(10_000), json!(u64::MAX)])
            .clone();
        let _ = write!(desc, "; limit {l}");
        body.insert("limit".into(), l);
    }
    if garbage && rng.chance(16) {
        if rng.chance(50) {
            let f = rng
                .pick(&[
                    json!([1, 2, 3]),
                    json!([0]),
                    json!([40]),
                    json!([]),
                    json!([u32::MAX]),
                ])
                .clone();
            let _ = write!(desc, "; features {f}");
            body.insert("features".into(), f);
        } else {
            let p = *rng.pick(&["legs", "upper+lower", "arms", "nose", "", "+"]);
            let _ = write!(desc, "; body_part {p:?}");
            body.insert("body_part".into(), json!(p));
        }
    }
    let mut bytes = serde_json::to_vec(&Value::Object(body)).unwrap();
    if rng.chance(4) {
        let d = generic(&mut bytes, rng, &[]);
        bytes.truncate(MAX_INPUT * 2);
        let _ = write!(desc, "; JSON body {d}");
    }
    let query = if rng.chance(4) {
        let f = *rng.pick(&["png", "svg", "json", "gif"]);
        let w = *rng.pick(&[0u64, 400, 1000, 4000, 100_000, u32::MAX as u64]);
        let _ = write!(desc, "; ?format={f}&width={w}");
        format!("?format={f}&width={w}")
    } else {
        String::new()
    };
    Input {
        index,
        req: Request::Query { query, body: bytes },
        desc,
    }
}

// ---------------------------------------------------------------------------
// The server and the client

struct Server {
    child: std::process::Child,
    base: String,
    dir: PathBuf,
    log: Arc<Mutex<std::collections::VecDeque<String>>>,
    peak_hwm_kib: u64,
}

impl Server {
    fn start(dir: &Path) -> Server {
        let (child, base, log) = common::spawn_server_logged(dir, &[], 300);
        Server {
            child,
            base,
            dir: dir.to_path_buf(),
            log,
            peak_hwm_kib: 0,
        }
    }
    /// `Some(status)` when the process has exited.
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }
    fn sample(&mut self) {
        if let Some(s) = common::proc_status(self.child.id()) {
            self.peak_hwm_kib = self.peak_hwm_kib.max(s.hwm_kib);
        }
    }
    fn log_tail(&self, n: usize) -> String {
        let l = self.log.lock().unwrap();
        let skip = l.len().saturating_sub(n);
        l.iter().skip(skip).cloned().collect::<Vec<_>>().join("\n")
    }
    fn restart(&mut self) {
        self.sample();
        let _ = self.child.kill();
        let _ = self.child.wait();
        let peak = self.peak_hwm_kib;
        *self = Server::start(&self.dir.clone());
        self.peak_hwm_kib = peak;
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Answer {
    status: u16,
    retry_after: bool,
    body: Vec<u8>,
}

enum Outcome {
    Answer(Answer),
    Hang,
    Dead(String),
    Transport(String),
}

fn send(c: &reqwest::blocking::Client, srv: &mut Server, input: &Input) -> Outcome {
    let r = match &input.req {
        Request::Upload(parts) => {
            let refs: Vec<(&str, Option<&str>, Vec<u8>)> = parts
                .iter()
                .map(|p| (p.field.as_str(), p.file.as_deref(), p.bytes.clone()))
                .collect();
            let (ct, body) = common::multipart(&refs);
            c.post(format!("{}/v1/motions", srv.base))
                .header("content-type", ct)
                .body(body)
                .send()
        }
        Request::Query { query, body } => c
            .post(format!("{}/v1/queries{query}", srv.base))
            .header("content-type", "application/json")
            .body(body.clone())
            .send(),
    };
    let r = r.and_then(|r| {
        let status = r.status().as_u16();
        let retry_after = r.headers().contains_key("retry-after");
        r.bytes().map(|b| Answer {
            status,
            retry_after,
            body: b.to_vec(),
        })
    });
    match r {
        Ok(a) => Outcome::Answer(a),
        Err(e) => {
            // Give a dying process a moment to be reaped.
            for _ in 0..50 {
                if let Some(st) = srv.exited() {
                    return Outcome::Dead(format!("{st}"));
                }
                if !e.is_timeout() {
                    std::thread::sleep(Duration::from_millis(10));
                } else {
                    break;
                }
            }
            if e.is_timeout() {
                Outcome::Hang
            } else if e.is_connect() {
                Outcome::Dead("connection refused while the process runs".into())
            } else {
                Outcome::Transport(format!("{e:?}"))
            }
        }
    }
}

// ---------------------------------------------------------------------------
// The harness

struct Pending {
    task: String,
    input: Input,
}

#[derive(Default)]
struct Stats {
    inputs: usize,
    uploads: usize,
    queries: usize,
    by_code: BTreeMap<u16, usize>,
    backpressure_503: usize,
    deaths: usize,
    fivexx: usize,
    hangs: usize,
    transport: usize,
    lost: usize,
    leaks: usize,
    malformed_errors: usize,
    accepted: usize,
    tasks_succeeded: usize,
    tasks_failed: usize,
    motions_checked: usize,
    probes: usize,
}

struct Harness {
    c: reqwest::blocking::Client,
    srv: Server,
    stats: Stats,
    findings: Vec<String>,
    out: PathBuf,
    seed: u64,
    pending: Vec<Pending>,
    baseline: HashSet<String>,
    task_timeout: Duration,
    verbose: bool,
}

fn failures_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target"))
        .join("mutation-failures")
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// Writes `input` under `dir` with a `repro.sh`.
fn save_input(dir: &Path, input: &Input, what: &str) {
    std::fs::create_dir_all(dir).unwrap();
    let mut sh = String::from("#!/bin/sh\n# Reproduces one input of tests/http_mutations.rs against a running\n# relmo serve: BASE=http://127.0.0.1:8080 sh repro.sh\nset -e\ncd \"$(dirname \"$0\")\"\n: \"${BASE:=http://127.0.0.1:8080}\"\n");
    match &input.req {
        Request::Upload(parts) => {
            let mut args = Vec::new();
            for (i, p) in parts.iter().enumerate() {
                let f = format!("part{i}-{}.bin", p.field);
                std::fs::write(dir.join(&f), &p.bytes).unwrap();
                match &p.file {
                    Some(n) => args.push(format!(
                        "-F {}",
                        sh_quote(&format!(
                            "{}=@{f};filename={}",
                            p.field,
                            n.replace(['"', ';', '\r', '\n'], "_")
                        ))
                    )),
                    None => args.push(format!("-F {}", sh_quote(&format!("{}=<{f}", p.field)))),
                }
            }
            let _ = writeln!(
                sh,
                "curl -sS -i -X POST \"$BASE/v1/motions\" {}",
                args.join(" ")
            );
        }
        Request::Query { query, body } => {
            std::fs::write(dir.join("body.json"), body).unwrap();
            let _ = writeln!(
                sh,
                "curl -sS -i -X POST \"$BASE/v1/queries{query}\" -H 'content-type: application/json' --data-binary @body.json"
            );
        }
    }
    std::fs::write(dir.join("repro.sh"), sh).unwrap();
    std::fs::write(
        dir.join("finding.txt"),
        format!("input {}: {}\n\n{what}\n", input.index, input.desc),
    )
    .unwrap();
}

impl Harness {
    fn finding(&mut self, kind: &str, input: Option<&Input>, what: String) {
        let mut line = format!("FINDING {kind}");
        if let Some(i) = input {
            let dir = self.out.join(format!(
                "{:x}-{:06}-{}-{kind}",
                self.seed,
                i.index,
                i.kind()
            ));
            let log = self.srv.log_tail(40);
            save_input(
                &dir,
                i,
                &format!("{what}\n\nserver log (last lines):\n{log}"),
            );
            let _ = write!(
                line,
                " at input {} ({}): {}\n  {what}\n  saved: {}",
                i.index,
                i.kind(),
                i.desc,
                dir.display()
            );
        } else {
            let _ = write!(line, ": {what}");
        }
        eprintln!("{line}");
        self.findings.push(line);
    }

    fn restart_after_death(&mut self) {
        assert!(
            self.stats.deaths <= 25,
            "more than 25 server deaths: giving up\n{}",
            self.findings.join("\n")
        );
        self.srv.restart();
    }

    fn get(&mut self, path: &str) -> Result<(u16, Value), String> {
        let url = format!("{}{path}", self.srv.base);
        match self.c.get(&url).send().and_then(|r| {
            let s = r.status().as_u16();
            r.bytes().map(|b| (s, b))
        }) {
            Ok((s, b)) => {
                self.check_leak(&b, path);
                Ok((s, serde_json::from_slice(&b).unwrap_or(Value::Null)))
            }
            Err(e) => Err(format!("GET {path}: {e}")),
        }
    }

    fn check_leak(&mut self, body: &[u8], what: &str) {
        let dir = self.srv.dir.to_string_lossy().to_string();
        if !dir.is_empty() && String::from_utf8_lossy(body).contains(&dir) {
            self.stats.leaks += 1;
            self.finding(
                "path_leak",
                None,
                format!(
                    "{what}: the answer shows the data dir: {}",
                    String::from_utf8_lossy(&body[..body.len().min(400)])
                ),
            );
        }
    }

    fn run_input(&mut self, input: Input) {
        self.stats.inputs += 1;
        match input.req {
            Request::Upload(_) => self.stats.uploads += 1,
            Request::Query { .. } => self.stats.queries += 1,
        }
        let out = send(&self.c, &mut self.srv, &input);
        self.srv.sample();
        match out {
            Outcome::Answer(a) => {
                *self.stats.by_code.entry(a.status).or_default() += 1;
                if self.verbose {
                    eprintln!(
                        "  #{} {} {}: {} → {}",
                        input.index,
                        input.kind(),
                        a.status,
                        shorten_to(&input.desc, 160),
                        shorten_to(&String::from_utf8_lossy(&a.body), 200)
                    );
                }
                self.check_leak(&a.body, &format!("input {}", input.index));
                let text = String::from_utf8_lossy(&a.body[..a.body.len().min(600)]).to_string();
                if a.status == 503 && a.retry_after {
                    self.stats.backpressure_503 += 1;
                } else if a.status >= 500 {
                    self.stats.fivexx += 1;
                    let log = self.srv.log_tail(10);
                    self.finding(
                        "5xx",
                        Some(&input),
                        format!("{} {text}\n  log: {log}", a.status),
                    );
                } else if a.status == 408 {
                    self.stats.hangs += 1;
                    self.finding("hang", Some(&input), format!("408 {text}"));
                } else if a.status >= 400 {
                    let v: Value = serde_json::from_slice(&a.body).unwrap_or(Value::Null);
                    if !v["code"].is_string() {
                        self.stats.malformed_errors += 1;
                    }
                } else if a.status == 202 {
                    let v: Value = serde_json::from_slice(&a.body).unwrap_or(Value::Null);
                    match v["id"].as_str() {
                        Some(id) => {
                            self.stats.accepted += 1;
                            self.pending.push(Pending {
                                task: id.to_string(),
                                input: input.clone(),
                            });
                        }
                        None => {
                            self.stats.lost += 1;
                            self.finding(
                                "lost",
                                Some(&input),
                                format!("202 without a task id: {text}"),
                            );
                        }
                    }
                } else if a.status == 200 && matches!(input.req, Request::Query { .. }) {
                    let q = matches!(&input.req, Request::Query { query, .. } if query.contains("png") || query.contains("svg"));
                    if !q {
                        let v: Value = serde_json::from_slice(&a.body).unwrap_or(Value::Null);
                        if !v["hits"].is_array() {
                            self.stats.malformed_errors += 1;
                        }
                    }
                }
            }
            Outcome::Hang => {
                self.stats.hangs += 1;
                self.finding("hang", Some(&input), "no answer within the timeout".into());
                let healthy = self
                    .c
                    .get(format!("{}/healthz", self.srv.base))
                    .timeout(Duration::from_secs(10))
                    .send()
                    .is_ok_and(|r| r.status().is_success());
                if !healthy {
                    self.finding(
                        "hang",
                        None,
                        "the server no longer answers /healthz: restarted".into(),
                    );
                    self.srv.restart();
                }
            }
            Outcome::Dead(st) => {
                self.stats.deaths += 1;
                let log = self.srv.log_tail(30);
                self.finding(
                    "death",
                    Some(&input),
                    format!("server exited: {st}\n  log:\n{log}"),
                );
                self.restart_after_death();
            }
            Outcome::Transport(e) => {
                self.stats.transport += 1;
                self.finding("transport", Some(&input), e);
            }
        }
        // A server that died after answering (in a task).
        if let Some(st) = self.srv.exited() {
            self.stats.deaths += 1;
            let log = self.srv.log_tail(30);
            self.finding(
                "death",
                Some(&input),
                format!("server exited after the answer (a task?): {st}\n  log:\n{log}"),
            );
            self.restart_after_death();
        }
    }

    fn wait_task(&mut self, id: &str) -> Result<Value, String> {
        let start = Instant::now();
        let mut restarts = 0;
        loop {
            match self.get(&format!("/v1/tasks/{id}")) {
                Ok((200, t)) => {
                    if t["state"] == "succeeded" || t["state"] == "failed" {
                        return Ok(t);
                    }
                }
                Ok((s, t)) => return Err(format!("GET /v1/tasks/{id}: {s} {t}")),
                Err(e) => {
                    if let Some(st) = self.srv.exited() {
                        self.stats.deaths += 1;
                        let log = self.srv.log_tail(30);
                        self.finding(
                            "death",
                            None,
                            format!("server exited while task {id} ran: {st}\n  log:\n{log}"),
                        );
                        restarts += 1;
                        if restarts > 3 {
                            return Err(format!("task {id}: the server keeps dying"));
                        }
                        self.restart_after_death();
                    } else {
                        return Err(e);
                    }
                }
            }
            if start.elapsed() > self.task_timeout {
                return Err(format!(
                    "task {id} did not finish within {:?}",
                    self.task_timeout
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn list_all(&mut self) -> Result<BTreeMap<String, Value>, String> {
        let mut out = BTreeMap::new();
        let mut offset = 0;
        loop {
            let (s, p) = self.get(&format!("/v1/motions?limit=1000&offset={offset}"))?;
            if s != 200 {
                return Err(format!("GET /v1/motions: {s} {p}"));
            }
            let rs = p["results"].as_array().cloned().unwrap_or_default();
            if rs.is_empty() {
                return Ok(out);
            }
            offset += rs.len();
            for m in rs {
                if let Some(id) = m["id"].as_str() {
                    out.insert(id.to_string(), m.clone());
                }
            }
        }
    }

    /// Every pending task ends well, and every motion it reports is listed
    /// and readable; then the mutated motions are deleted again (the
    /// baseline stays) so that the store stays small.
    fn drain(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        let mut reported: Vec<(String, Input)> = Vec::new();
        for p in pending {
            let n = p.input.n_motions();
            let t = match self.wait_task(&p.task) {
                Ok(t) => t,
                Err(e) => {
                    self.stats.lost += 1;
                    self.finding("lost", Some(&p.input), e);
                    continue;
                }
            };
            self.check_leak(t.to_string().as_bytes(), &format!("task {}", p.task));
            let ids: Vec<String> = t["motion_ids"]
                .as_array()
                .into_iter()
                .flatten()
                .chain(t["duplicates"].as_array().into_iter().flatten())
                .filter_map(|v| v.as_str().map(String::from))
                .collect();
            let errors = t["errors"].as_array().cloned().unwrap_or_default();
            let ok = match t["state"].as_str() {
                Some("succeeded") => {
                    self.stats.tasks_succeeded += 1;
                    errors.is_empty() && ids.len() == n
                }
                _ => {
                    self.stats.tasks_failed += 1;
                    !errors.is_empty()
                        && errors
                            .iter()
                            .all(|e| e["file"].as_str().is_some_and(|f| !f.is_empty()))
                        && ids.len() + errors.len() >= n
                }
            };
            if !ok {
                self.stats.lost += 1;
                self.finding(
                    "lost",
                    Some(&p.input),
                    format!(
                        "task {} of {n} files does not account for them: {t}",
                        p.task
                    ),
                );
            }
            for id in ids {
                reported.push((id, p.input.clone()));
            }
        }
        if reported.is_empty() {
            return;
        }
        let listed = match self.list_all() {
            Ok(l) => l,
            Err(e) => {
                self.stats.lost += 1;
                self.finding("lost", None, format!("listing failed: {e}"));
                return;
            }
        };
        let mut checked = BTreeSet::new();
        for (id, input) in &reported {
            if !checked.insert(id.clone()) {
                continue;
            }
            self.stats.motions_checked += 1;
            if !listed.contains_key(id) {
                self.stats.lost += 1;
                self.finding("lost", Some(input), format!("motion {id} is not listed"));
                continue;
            }
            if let Err(e) = self.check_motion(id) {
                self.stats.lost += 1;
                self.finding("lost", Some(input), e);
                continue;
            }
            self.probe_motion(id, input);
        }
        for id in checked {
            if self.baseline.contains(&id) {
                continue;
            }
            let url = format!("{}/v1/motions/{id}", self.srv.base);
            match self.c.delete(url).send() {
                Ok(r) if r.status().as_u16() == 204 || r.status().as_u16() == 404 => {}
                Ok(r) => {
                    let s = r.status().as_u16();
                    if s >= 500 {
                        self.stats.fivexx += 1;
                    }
                    let b = r.text().unwrap_or_default();
                    self.finding("delete", None, format!("DELETE {id}: {s} {b}"));
                }
                Err(e) => self.finding("delete", None, format!("DELETE {id}: {e}")),
            }
        }
    }

    /// Reads a stored motion in more ways: its 30 Hz matrix, segments, all
    /// trajectories, sometimes its picture, and a query by its example. A
    /// 5xx, hang or death is a finding of the upload that stored it.
    fn probe_motion(&mut self, id: &str, input: &Input) {
        let h = id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
        });
        let mut r = Rng(self.seed ^ h);
        let mut reqs: Vec<(String, Option<Value>)> = vec![
            (
                format!("/v1/motions/{id}/features?rate=30&format=matrix"),
                None,
            ),
            (format!("/v1/motions/{id}/segments"), None),
            (format!("/v1/motions/{id}/trajectories?joints=all"), None),
        ];
        if r.chance(20) {
            reqs.push((format!("/v1/motions/{id}/features.png"), None));
        }
        let mode = *r.pick(&["exact", "fuzzy", "adaptive"]);
        let mut q = json!({"example": {"motion_id": id}, "mode": mode});
        if r.chance(25) {
            q["rank"] = json!("dtw");
        }
        if r.chance(20) {
            q["body_part"] = json!(*r.pick(&["legs", "arms", "torso", "upper+lower"]));
        }
        reqs.push(("/v1/queries".into(), Some(q)));
        for (path, body) in reqs {
            self.stats.probes += 1;
            let url = format!("{}{path}", self.srv.base);
            let what = match &body {
                Some(b) => format!("POST {path} {b}"),
                None => format!("GET {path}"),
            };
            let rb = match &body {
                Some(b) => self.c.post(url).json(b),
                None => self.c.get(url),
            };
            let res = rb.send().and_then(|r| {
                let s = r.status().as_u16();
                r.bytes().map(|b| (s, b))
            });
            self.srv.sample();
            match res {
                Ok((s, b)) => {
                    self.check_leak(&b, &path);
                    if s >= 500 {
                        self.stats.fivexx += 1;
                        let log = self.srv.log_tail(10);
                        let text = String::from_utf8_lossy(&b[..b.len().min(600)]).to_string();
                        self.finding(
                            "5xx",
                            Some(input),
                            format!("reading stored {id}: {what}: {s} {text}\n  log: {log}"),
                        );
                    }
                }
                Err(e) => {
                    std::thread::sleep(Duration::from_millis(200));
                    if let Some(st) = self.srv.exited() {
                        self.stats.deaths += 1;
                        let log = self.srv.log_tail(30);
                        self.finding(
                            "death",
                            Some(input),
                            format!(
                                "reading stored {id}: {what}: server exited: {st}\n  log:\n{log}"
                            ),
                        );
                        self.restart_after_death();
                        return;
                    } else if e.is_timeout() {
                        self.stats.hangs += 1;
                        self.finding(
                            "hang",
                            Some(input),
                            format!("reading stored {id}: {what}: {e}"),
                        );
                    } else {
                        self.stats.transport += 1;
                        self.finding(
                            "transport",
                            Some(input),
                            format!("reading stored {id}: {what}: {e}"),
                        );
                    }
                }
            }
        }
    }

    fn check_motion(&mut self, id: &str) -> Result<(), String> {
        let (s, m) = self.get(&format!("/v1/motions/{id}"))?;
        if s != 200 {
            return Err(format!("GET /v1/motions/{id}: {s} {m}"));
        }
        let (s, f) = self.get(&format!("/v1/motions/{id}/features"))?;
        if s != 200 {
            return Err(format!("GET /v1/motions/{id}/features: {s} {f}"));
        }
        let rows = f["rows"].as_array().map_or(0, |r| r.len());
        if f["n_frames"] != m["n_frames"] || rows as u64 != f["n_frames"].as_u64().unwrap_or(0) {
            return Err(format!(
                "features of {id}: n_frames {} / {} rows, the record says {}",
                f["n_frames"], rows, m["n_frames"]
            ));
        }
        let (s, t) = self.get(&format!("/v1/motions/{id}/trajectories"))?;
        if s != 200 || !t["positions"].is_array() {
            return Err(format!(
                "GET /v1/motions/{id}/trajectories: {s} {}",
                shorten(&t.to_string())
            ));
        }
        Ok(())
    }
}

/// The baseline: every seed uploaded clean (must succeed); gives the
/// stored skeleton ids the query clips and `skeleton_id` fields use.
fn upload_baseline(h: &mut Harness, src: &Sources) -> Stored {
    let mut stored = Stored {
        skeleton_ids: vec![None; src.skeletons.len()],
        motions: Vec::new(),
    };
    let mut tasks = Vec::new();
    for (i, s) in src.seeds.iter().enumerate() {
        let mut parts = seed_parts(src, i, s.bytes.clone());
        parts.push(Part::text("label", "baseline"));
        let input = Input {
            index: usize::MAX,
            req: Request::Upload(parts),
            desc: format!("baseline upload of {}", s.name),
        };
        match send(&h.c, &mut h.srv, &input) {
            Outcome::Answer(a) if a.status == 202 => {
                let v: Value = serde_json::from_slice(&a.body).unwrap();
                tasks.push((v["id"].as_str().unwrap().to_string(), i));
            }
            Outcome::Answer(a) => panic!(
                "baseline upload of {} answered {}: {}",
                s.name,
                a.status,
                String::from_utf8_lossy(&a.body)
            ),
            _ => panic!("baseline upload of {} failed", s.name),
        }
    }
    for (t, i) in tasks {
        let v = h.wait_task(&t).unwrap();
        assert_eq!(
            v["state"], "succeeded",
            "baseline {}: {v}",
            src.seeds[i].name
        );
        let id = v["motion_ids"][0]
            .as_str()
            .or(v["duplicates"][0].as_str())
            .unwrap()
            .to_string();
        let (_, m) = h.get(&format!("/v1/motions/{id}")).unwrap();
        if let (Some(k), Some(sid)) = (src.seeds[i].skeleton, m["skeleton_id"].as_str()) {
            stored.skeleton_ids[k] = Some(sid.to_string());
        }
        stored
            .motions
            .push((id.clone(), m["n_frames"].as_u64().unwrap_or(0) as usize));
        h.baseline.insert(id);
    }
    stored
}

/// Input `i` of the run with `seed`: each from its own stream, so that one
/// can be made again alone (`RELMO_MUTATION_ONLY=i`).
fn generate(i: usize, seed: u64, src: &Sources, stored: &Stored) -> Input {
    let mut r = Rng(seed ^ (i as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    if r.chance(60) {
        gen_upload(i, src, stored, &mut r)
    } else {
        gen_query(i, src, stored, &mut r)
    }
}

/// `0..n`, or the indices of `RELMO_MUTATION_ONLY` (comma-separated).
fn indices(n: usize) -> Vec<usize> {
    match std::env::var("RELMO_MUTATION_ONLY") {
        Ok(v) => v.split(',').filter_map(|x| x.trim().parse().ok()).collect(),
        Err(_) => (0..n).collect(),
    }
}

#[test]
fn mutated_uploads_and_query_clips_never_kill_5xx_hang_or_lose() {
    let n: usize = env_or("RELMO_MUTATIONS", 300);
    let seed: u64 = env_or("RELMO_MUTATION_SEED", DEFAULT_SEED);
    let timeout_s: u64 = env_or("RELMO_MUTATION_TIMEOUT_S", 60);
    let src = sources();
    if std::env::var_os("RELMO_MUTATION_DRY").is_some() {
        // Only make the inputs (checks the generator; no server).
        let stored = Stored {
            skeleton_ids: (0..src.skeletons.len())
                .map(|k| Some(format!("s{k}")))
                .collect(),
            motions: vec![("m0".into(), 10)],
        };
        let (mut total, mut max) = (0usize, 0usize);
        for i in indices(n) {
            let size = match generate(i, seed, &src, &stored).req {
                Request::Upload(p) => p.iter().map(|p| p.bytes.len()).sum(),
                Request::Query { body, .. } => body.len(),
            };
            total += size;
            max = max.max(size);
        }
        eprintln!("http_mutations dry run: {n} inputs, {total} bytes, largest {max}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let t0 = Instant::now();
    let mut h = Harness {
        c: reqwest::blocking::Client::builder()
            .timeout(Duration::from_secs(timeout_s))
            .build()
            .unwrap(),
        srv: Server::start(dir.path()),
        stats: Stats::default(),
        findings: Vec::new(),
        out: failures_dir(),
        seed,
        pending: Vec::new(),
        baseline: HashSet::new(),
        task_timeout: Duration::from_secs(env_or("RELMO_MUTATION_TASK_TIMEOUT_S", 300)),
        verbose: std::env::var_os("RELMO_MUTATION_VERBOSE").is_some(),
    };
    let stored = upload_baseline(&mut h, &src);
    eprintln!(
        "http_mutations: {} seeds ({} skeletons, corpus: {}), baseline stored in {:.1} s; {n} inputs, seed {seed:#x}",
        src.seeds.len(),
        src.skeletons.len(),
        src.corpus,
        t0.elapsed().as_secs_f64()
    );
    let progress_every = (n / 20).max(100);
    for i in indices(n) {
        let input = generate(i, seed, &src, &stored);
        h.run_input(input);
        if h.pending.len() >= 16 || (i + 1) % 25 == 0 {
            h.drain();
        }
        if (i + 1) % progress_every == 0 {
            eprintln!(
                "  {} / {n} inputs, {:.0} s, {} findings",
                i + 1,
                t0.elapsed().as_secs_f64(),
                h.findings.len()
            );
        }
    }
    h.drain();
    h.srv.sample();
    let s = &h.stats;
    let ok2: usize = s.by_code.range(200..300).map(|(_, n)| n).sum();
    let c4: Vec<String> = s
        .by_code
        .range(400..500)
        .map(|(c, n)| format!("{c}:{n}"))
        .collect();
    let summary = format!(
        "http_mutations summary: inputs={} (uploads {}, queries {}) 2xx={ok2} (202 {}, tasks succeeded {} failed {}) 4xx={{{}}} 5xx={} 503+Retry-After={} deaths={} hangs={} transport={} lost={} leaks={} malformed_bodies={} motions_checked={} probes={} peak_rss={} MiB wall={:.1} s seed={seed:#x} corpus={}",
        s.inputs,
        s.uploads,
        s.queries,
        s.accepted,
        s.tasks_succeeded,
        s.tasks_failed,
        c4.join(" "),
        s.fivexx,
        s.backpressure_503,
        s.deaths,
        s.hangs,
        s.transport,
        s.lost,
        s.leaks,
        s.malformed_errors,
        s.motions_checked,
        s.probes,
        h.srv.peak_hwm_kib / 1024,
        t0.elapsed().as_secs_f64(),
        src.corpus,
    );
    eprintln!("{summary}");
    let bad = s.deaths + s.fivexx + s.hangs + s.transport + s.lost + s.leaks;
    assert!(
        bad == 0,
        "{summary}\n{} findings (inputs saved under {}):\n{}",
        h.findings.len(),
        h.out.display(),
        h.findings.join("\n")
    );
}

/// Found by this harness (seed 2, input 14057; default seed, input 15756:
/// `unit=furlong` before a 3 MiB `joint_map`): an upload whose *first*
/// field is refused (here `fps=abc`, 422) while a large motion file follows
/// is answered and the connection closed before the body is read, so a
/// client still sending (reqwest/hyper, which `relmo ingest` uses too) gets
/// a broken pipe instead of the answer. curl, which waits for
/// `100 Continue`, sees the 422. Every early refusal of `upload_motions`
/// (a bad `fps`/`unit`/non-UTF-8 text field, an unknown field, and the
/// in-flight admission: `limit_exceeded` and its 503 + Retry-After) meets
/// the same fate.
#[test]
fn an_upload_refused_at_its_first_field_is_answered_to_a_client_still_sending() {
    let dir = tempfile::tempdir().unwrap();
    let (child, base, _log) =
        common::spawn_server_logged(dir.path(), &[("RELMO__INGEST__MAX_INFLIGHT_MB", "4")], 50);
    let _srv = Server {
        child,
        base: base.clone(),
        dir: dir.path().to_path_buf(),
        log: _log,
        peak_hwm_kib: 0,
    };
    let c = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap();
    let big = "1 2 3 4 5 6\n".repeat(3 << 18).into_bytes(); // 9 MiB
    let small = "1 2 3 4 5 6\n".repeat(1 << 18).into_bytes(); // 3 MiB
    type Parts<'a> = Vec<(&'a str, Option<&'a str>, Vec<u8>)>;
    let cases: Vec<(&str, Parts, u16)> = vec![
        (
            "bad fps first",
            vec![
                ("fps", None, b"abc".to_vec()),
                ("motion", Some("x.bvh"), small.clone()),
            ],
            422,
        ),
        (
            "unknown field first",
            vec![
                ("evil", None, b"1".to_vec()),
                ("motion", Some("x.bvh"), small.clone()),
            ],
            422,
        ),
        (
            "larger than the in-flight budget",
            vec![("motion", Some("x.bvh"), big)],
            422,
        ),
    ];
    let mut failures = Vec::new();
    for (what, parts, want) in &cases {
        let (ct, body) = common::multipart(parts);
        for round in 0..5 {
            match c
                .post(format!("{base}/v1/motions"))
                .header("content-type", ct.clone())
                .body(body.clone())
                .send()
            {
                Ok(r) if r.status().as_u16() == *want => {}
                Ok(r) => failures.push(format!("{what} #{round}: {} not {want}", r.status())),
                Err(e) => failures.push(format!("{what} #{round}: no answer: {e:?}")),
            }
        }
    }
    // The in-flight budget taken by a body still being sent (3 of 4 MiB):
    // the next 3 MiB upload gets 503 + Retry-After before its body is read.
    let addr = base.trim_start_matches("http://").to_string();
    let mut hold = std::net::TcpStream::connect(&addr).unwrap();
    use std::io::Write as _;
    hold.write_all(
        format!(
            "POST /v1/motions HTTP/1.1\r\nHost: {addr}\r\nContent-Type: multipart/form-data; boundary=b\r\nContent-Length: {}\r\n\r\n--b\r\n",
            3 << 20
        )
        .as_bytes(),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (ct, body) = common::multipart(&[("motion", Some("x.bvh"), small.clone())]);
    for round in 0..5 {
        match c
            .post(format!("{base}/v1/motions"))
            .header("content-type", ct.clone())
            .body(body.clone())
            .send()
        {
            Ok(r) if r.status().as_u16() == 503 && r.headers().contains_key("retry-after") => {}
            Ok(r) => failures.push(format!("budget taken #{round}: {} not 503", r.status())),
            Err(e) => failures.push(format!("budget taken #{round}: no answer: {e:?}")),
        }
    }
    drop(hold);
    // A guard, not reproduced yet: refused mid-body (a non-UTF-8
    // `joint_map` after a 1.5 MiB motion, a label after it), the client has
    // sent everything and reads the 422, which does not say `connection:
    // close`, so the connection may go back to its pool while the server
    // closes it. Once in 60,000 inputs the request after such a refusal got
    // no answer (hyper's IncompleteMessage: seed 0x6d75746174652121, input
    // 13812 after input 13811); replays did not repeat it.
    let motion = "1 2 3 4 5 6\n".repeat(1 << 17).into_bytes();
    let (ct, body) = common::multipart(&[
        ("motion", Some("x.bvh"), motion),
        ("joint_map", None, vec![b'z', 0xff, 0xfe]),
        ("label", None, b"after".to_vec()),
    ]);
    let mut reuse_failures = 0;
    for _ in 0..40 {
        let r = c
            .post(format!("{base}/v1/motions"))
            .header("content-type", ct.clone())
            .body(body.clone())
            .send();
        if let Ok(r) = r {
            let _ = r.bytes();
        }
        let (ct2, next) = common::multipart(&common::stick_upload());
        if let Err(e) = c
            .post(format!("{base}/v1/motions"))
            .header("content-type", ct2)
            .body(next)
            .send()
        {
            reuse_failures += 1;
            if reuse_failures == 1 {
                failures.push(format!("a request after a mid-body refusal: {e:?}"));
            }
        }
    }
    if reuse_failures > 0 {
        failures.push(format!(
            "{reuse_failures} of 40 requests after a mid-body refusal got no answer"
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
