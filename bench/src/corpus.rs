//! `relmo-bench corpus build|measure` (issue 16, item 6): a lab-scale corpus
//! made from the shared files, and the figures of a running server holding it.
//!
//! **build** writes `--hours H` (or `--scale K` times the shared corpus'
//! duration) of motion as AMC files (each group's ASF copied beside them) and
//! BVH files (the source's hierarchy, new MOTION values), every file at
//! 120 Hz, plus a `labels.csv` in the shared corpus' format, so that `relmo
//! ingest DIR --labels DIR/labels.csv` and `relmo-bench … --data DIR` take it
//! as a corpus. Every output file is one or several source clips of one
//! skeleton, each clip
//!
//! * resampled to 120 Hz with its duration scaled by a factor in 0.8–1.25
//!   (linear interpolation of the channels, angles unwrapped);
//! * mirrored for half of them: the values of every left joint go to its
//!   right counterpart (names `l…`/`r…`, `Left…`/`Right…`, `…_L`/`…_R`) and
//!   back, rotations about the two axes other than the lateral one change
//!   sign (exact when the skeleton is mirror-symmetric, which is checked: a
//!   skeleton that is not is never mirrored), the label follows (`kickLFront`
//!   becomes `kickRFront`);
//! * turned about the vertical (Y) axis by a random angle (the root's
//!   rotation recomposed and decomposed again in its own channel order) and
//!   moved by up to ±2 m;
//!
//! and the clips of one file are joined by 0.2 s transitions, each clip
//! starting where the previous one ended. A file's plan comes from `--seed`
//! and its number alone, so the output is the same bytes for the same
//! arguments whatever the threads do. AMC files carry their number in a
//! comment line, and every file's SHA-256 is checked to be new (the server
//! stores identical uploads once).
//!
//! Files are written one at a time per thread (rayon); only the parsed
//! shared clips stay in memory.
//!
//! **measure** runs against a server that holds such a corpus and prints TSV
//! lines `name, value, unit, note`: the query latency of exact, fuzzy,
//! adaptive and 1-mismatch queries at 1, 8 and 64 clients (with `/healthz`
//! as reference; the load generator of `relmo-bench http`), templates learnt
//! through the API from the shared HDM05 clips (uploaded for that), the
//! annotation of a 10-minute motion against them, and the retrieval of one
//! class over the whole store, full DP next to keyframe pre-selection.
//! `scripts/lab_scale.sh` runs the whole measurement around it.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

use relmo::mocap::{AngleUnit, Axis, Channel, LoadOptions, Motion, Skeleton, SkeletonFormat};

/// Frame rate of every output file.
const OUT_FPS: f64 = 120.0;
/// Frames of the transition between two clips of a file (0.2 s).
const TRANSITION: usize = 24;
/// Time-scale range (duration factor), drawn log-uniformly.
const SCALE_RANGE: (f64, f64) = (0.8, 1.25);
/// Largest random move of a file, metres along x and z.
const SHIFT_M: f64 = 2.0;

/// `relmo-bench corpus …`.
#[derive(Debug, clap::Subcommand)]
pub enum CorpusCommand {
    /// Build an augmented corpus (AMC + ASF and BVH at 120 Hz, with a labels.csv) from the shared files.
    Build(BuildArgs),
    /// Measure a running server that holds a corpus: queries at 1, 8, 64 clients, templates, annotation, retrieval (TSV).
    Measure(MeasureArgs),
}

/// Options of `relmo-bench corpus build`.
#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// Source corpus folder with a `labels.csv` (path,format,skeleton,fps,frames,label,subject,source).
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Output folder: new or empty (outside any git checkout; 60 hours take ~20 GB).
    #[arg(long)]
    pub out: PathBuf,
    /// Hours of motion to write (at 120 Hz: 432,000 frames an hour).
    #[arg(long, conflicts_with = "scale")]
    pub hours: Option<f64>,
    /// Times the duration of the source corpus (1, 4, 16, …; default 1).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Most source clips joined into one file.
    #[arg(long, default_value_t = 8)]
    pub max_concat: usize,
    /// Share of the files that hold one clip (the others join 2..=max-concat).
    #[arg(long, default_value_t = 0.5)]
    pub single_fraction: f64,
    /// Replace a corpus that this command built before in --out; also allows
    /// --out inside a git checkout.
    #[arg(long)]
    pub force: bool,
    /// Plan, check the disk and print the estimate; write nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// Options of `relmo-bench corpus measure`.
#[derive(Debug, clap::Args)]
pub struct MeasureArgs {
    /// The relmo server holding the corpus (http://HOST:PORT).
    #[arg(long, value_name = "URL")]
    pub server: String,
    /// The shared corpus (its HDM05 clips are uploaded to learn the templates).
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Seconds per latency measurement (per query type and client count).
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Minutes of the annotated motion (made from the HDM05 clips of one actor).
    #[arg(long, default_value_t = 10.0)]
    pub annotate_minutes: f64,
    /// The class retrieved over the whole store.
    #[arg(long, default_value = "kickLFront1Reps")]
    pub class: String,
    /// Runs of each annotation and retrieval (min and median are printed).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Seed of the annotated motion.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip the query latencies.
    #[arg(long)]
    pub no_queries: bool,
}

/// Runs `relmo-bench corpus …`.
pub fn run(cmd: &CorpusCommand) -> anyhow::Result<()> {
    match cmd {
        CorpusCommand::Build(a) => build(a),
        CorpusCommand::Measure(a) => measure(a),
    }
}

// ---------------------------------------------------------------------------
// Random numbers (SplitMix64: small, and the same everywhere)

struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x5eed_c0de_1234_5678)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
    fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

// ---------------------------------------------------------------------------
// Skeletons: what mirroring and turning need to know

/// The joint that mirrors `name`: `l…`/`r…` (CMU, HDM05), `Left…`/`Right…`,
/// `…_L`/`…_R`, `L…`/`R…` before a capital.
fn counterpart(skel: &Skeleton, i: usize) -> Option<usize> {
    let name = &skel.joints[i].name;
    let mut cands: Vec<String> = Vec::new();
    for (a, b) in [("Left", "Right"), ("left", "right"), ("LEFT", "RIGHT")] {
        if name.contains(a) {
            cands.push(name.replacen(a, b, 1));
        }
        if name.contains(b) {
            cands.push(name.replacen(b, a, 1));
        }
    }
    for (a, b) in [("_L", "_R"), ("_l", "_r"), (".L", ".R"), (".l", ".r")] {
        if let Some(s) = name.strip_suffix(a) {
            cands.push(format!("{s}{b}"));
        }
        if let Some(s) = name.strip_suffix(b) {
            cands.push(format!("{s}{a}"));
        }
    }
    let mut chars = name.chars();
    if let (Some(c), rest) = (chars.next(), chars.as_str()) {
        let swap = match c {
            'l' => Some('r'),
            'r' => Some('l'),
            'L' => Some('R'),
            'R' => Some('L'),
            _ => None,
        };
        if let Some(s) = swap {
            cands.push(format!("{s}{rest}"));
        }
    }
    cands
        .iter()
        .filter_map(|c| skel.find(c))
        .find(|&j| j != i && skel.joints[j].channels == skel.joints[i].channels)
}

/// The reflection of axis `a`.
fn reflect(a: usize) -> DMat3 {
    let mut d = DVec3::ONE;
    d[a] = -1.0;
    DMat3::from_diagonal(d)
}

/// What the augmentations need to know of a skeleton.
#[derive(Debug, Clone)]
struct Rig {
    /// Every joint's left/right counterpart (itself for joints on the midline).
    pair: Vec<usize>,
    /// The axis a mirroring negates (x or z); `None`: the skeleton is not mirrored.
    lateral: Option<usize>,
    /// Mean relative offset error of the mirror (0 = exactly symmetric).
    mirror_error: f64,
    /// The root's rotations in product order, (axis, absolute channel).
    root_rot: Option<[(Axis, usize); 3]>,
    /// The root's translation channels per axis (absolute).
    root_trans: [Option<usize>; 3],
    /// The root's constant frame (ASF `orientation`; identity for BVH).
    root_frame: DMat3,
    /// The root's constant position (ASF `position`; zero for BVH).
    root_base: DVec3,
    /// Whether each channel is a rotation (unwrapped when interpolating).
    is_rot: Vec<bool>,
    n_channels: usize,
}

impl Rig {
    fn new(skel: &Skeleton) -> Rig {
        let n = skel.joints.len();
        let pair: Vec<usize> = (0..n).map(|i| counterpart(skel, i).unwrap_or(i)).collect();
        let paired = (0..n).any(|i| pair[i] != i && pair[pair[i]] == i);
        let consistent = (0..n).all(|i| pair[pair[i]] == i);
        // Which lateral axis makes the rest pose symmetric: offsets of
        // counterparts mirrored, ASF axis frames too.
        let mut best: Option<(usize, f64)> = None;
        for a in [0usize, 2] {
            let s = reflect(a);
            let (mut err, mut count, mut frames_ok) = (0.0, 0usize, true);
            for (i, j) in skel.joints.iter().enumerate() {
                let p = &skel.joints[pair[i]];
                if skel.format == SkeletonFormat::Asf {
                    let want = s * j.axis * s;
                    let d = (0..3).map(|c| (p.axis.col(c) - want.col(c)).abs().max_element());
                    if d.fold(0.0, f64::max) > 1e-3 {
                        frames_ok = false;
                    }
                }
                let moved = j
                    .channels
                    .iter()
                    .any(|c| matches!(c, Channel::Translation(_)));
                if j.parent.is_none() || moved {
                    continue; // position channels replace the offset (BVH), the root sits anywhere
                }
                let len = j.offset.length();
                if len > 1e-9 {
                    err += (p.offset - s * j.offset).length() / len;
                    count += 1;
                }
            }
            let err = if count == 0 { 0.0 } else { err / count as f64 };
            if frames_ok && best.is_none_or(|(_, e)| err < e) {
                best = Some((a, err));
            }
        }
        let (lateral, mirror_error) = match best {
            Some((a, e)) if paired && consistent && e < 0.1 => (Some(a), e),
            Some((_, e)) => (None, e),
            None => (None, f64::NAN),
        };
        let root = &skel.joints[0];
        let root_rot = (root.rotations.len() == 3).then(|| {
            let r = &root.rotations;
            [0, 1, 2].map(|k| (r[k].0, root.first_channel + r[k].1))
        });
        let root_rot =
            root_rot.filter(|r| r[0].0 != r[1].0 && r[1].0 != r[2].0 && r[0].0 != r[2].0);
        let mut root_trans = [None; 3];
        for (k, c) in root.channels.iter().enumerate() {
            if let Channel::Translation(a) = c {
                root_trans[a.index()] = Some(root.first_channel + k);
            }
        }
        let asf = skel.format == SkeletonFormat::Asf;
        Rig {
            pair,
            lateral,
            mirror_error,
            root_rot,
            root_trans,
            root_frame: if asf { root.axis } else { DMat3::IDENTITY },
            root_base: if asf { root.offset } else { DVec3::ZERO },
            is_rot: skel
                .joints
                .iter()
                .flat_map(|j| j.channels.iter().map(|c| matches!(c, Channel::Rotation(_))))
                .collect(),
            n_channels: skel.n_channels(),
        }
    }
}

/// `d` wrapped into (−180°, 180°].
fn wrap_deg(d: f64) -> f64 {
    d - 360.0 * (d / 360.0).round()
}

/// Angles (radians) of `m = R_i(a)·R_j(b)·R_k(c)` for distinct axes i, j, k.
fn decompose(m: &DMat3, axes: [Axis; 3]) -> [f64; 3] {
    let (i, j, k) = (axes[0].index(), axes[1].index(), axes[2].index());
    let e = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    let r = |row: usize, col: usize| m.col(col)[row];
    let b = (e * r(i, k)).clamp(-1.0, 1.0).asin();
    let a = (-e * r(j, k)).atan2(r(k, k));
    let c = (-e * r(i, j)).atan2(r(i, i));
    [a, b, c]
}

fn compose(angles: [f64; 3], axes: [Axis; 3]) -> DMat3 {
    axes[0].mat(angles[0]) * axes[1].mat(angles[1]) * axes[2].mat(angles[2])
}

// ---------------------------------------------------------------------------
// The augmentations, on channel values in degrees, frame after frame

/// Frames of a clip of `n` frames at `fps` resampled to 120 Hz with its duration × `scale`.
fn out_frames(n: usize, fps: f64, scale: f64) -> usize {
    ((n as f64 * OUT_FPS / fps * scale).round() as usize).max(1)
}

/// Channel values in degrees (AMC motions may be in radians).
fn values_deg(m: &Motion, rig: &Rig) -> Vec<f64> {
    let mut v = m.values().to_vec();
    if m.angle_unit() == AngleUnit::Radians {
        let nc = rig.n_channels;
        for (k, x) in v.iter_mut().enumerate() {
            if rig.is_rot[k % nc] {
                *x = x.to_degrees();
            }
        }
    }
    v
}

fn resample(src: &[f64], fps: f64, rig: &Rig, scale: f64) -> Vec<f64> {
    let nc = rig.n_channels;
    let n = src.len() / nc.max(1);
    let n_out = out_frames(n, fps, scale);
    let mut out = Vec::with_capacity(n_out * nc);
    for i in 0..n_out {
        let u = i as f64 * fps / (OUT_FPS * scale);
        let a = (u.floor() as usize).min(n - 1);
        let b = (a + 1).min(n - 1);
        let w = (u - a as f64).clamp(0.0, 1.0);
        lerp_frame(
            &mut out,
            &src[a * nc..(a + 1) * nc],
            &src[b * nc..(b + 1) * nc],
            w,
            rig,
        );
    }
    out
}

/// Appends the frame `w` of the way from `fa` to `fb` (angles the short way round).
fn lerp_frame(out: &mut Vec<f64>, fa: &[f64], fb: &[f64], w: f64, rig: &Rig) {
    for k in 0..rig.n_channels {
        let d = if rig.is_rot[k] {
            wrap_deg(fb[k] - fa[k])
        } else {
            fb[k] - fa[k]
        };
        out.push(fa[k] + w * d);
    }
}

/// Left and right swapped, mirrored about the lateral axis.
fn mirror(values: &mut [f64], skel: &Skeleton, rig: &Rig) {
    let Some(a) = rig.lateral else { return };
    let nc = rig.n_channels;
    let mut src = vec![0.0; nc];
    for frame in values.chunks_exact_mut(nc) {
        src.copy_from_slice(frame);
        for (i, j) in skel.joints.iter().enumerate() {
            let p = &skel.joints[rig.pair[i]];
            for (k, c) in j.channels.iter().enumerate() {
                let v = src[j.first_channel + k];
                frame[p.first_channel + k] = match c {
                    Channel::Rotation(ax) if ax.index() != a => -v,
                    Channel::Translation(ax) if ax.index() == a => {
                        // the root's position is base + translation
                        let base = if j.parent.is_none() {
                            rig.root_base[a]
                        } else {
                            0.0
                        };
                        -(v + base) - base
                    }
                    _ => v,
                };
            }
        }
    }
}

/// Turned by `yaw` radians about the vertical axis (Y) through the origin.
fn turn(values: &mut [f64], rig: &Rig, yaw: f64) {
    let nc = rig.n_channels;
    let ry = DMat3::from_rotation_y(yaw);
    let c = rig.root_frame;
    let pre = c.transpose() * ry * c;
    for frame in values.chunks_exact_mut(nc) {
        if let Some(rot) = rig.root_rot {
            let axes = rot.map(|r| r.0);
            let old = rot.map(|r| frame[r.1]);
            let m = pre * compose(old.map(f64::to_radians), axes);
            let [a, b, g] = decompose(&m, axes);
            let pi = std::f64::consts::PI;
            // of the two equivalent triples, the one nearest the old angles
            let near = |s: [f64; 3]| {
                let s = s.map(f64::to_degrees);
                let s = [0, 1, 2].map(|k| old[k] + wrap_deg(s[k] - old[k]));
                let d: f64 = (0..3).map(|k| (s[k] - old[k]).abs()).sum();
                (d, s)
            };
            let (d1, s1) = near([a, b, g]);
            let (d2, s2) = near([a + pi, pi - b, g + pi]);
            let s = if d1 <= d2 { s1 } else { s2 };
            for k in 0..3 {
                frame[rot[k].1] = s[k];
            }
        }
        let t = rig.root_trans;
        let p = rig.root_base
            + DVec3::new(
                t[0].map_or(0.0, |i| frame[i]),
                t[1].map_or(0.0, |i| frame[i]),
                t[2].map_or(0.0, |i| frame[i]),
            );
        let q = ry * p - rig.root_base;
        for k in 0..3 {
            if let Some(i) = t[k] {
                frame[i] = q[k];
            }
        }
    }
}

/// The root's horizontal position (x, z) in a frame.
fn root_xz(frame: &[f64], rig: &Rig) -> [f64; 2] {
    [0, 2].map(|k| rig.root_trans[k].map_or(0.0, |i| frame[i]))
}

fn shift(values: &mut [f64], rig: &Rig, d: [f64; 2]) {
    for frame in values.chunks_exact_mut(rig.n_channels) {
        for (k, dk) in [(0, d[0]), (2, d[1])] {
            if let Some(i) = rig.root_trans[k] {
                frame[i] += dk;
            }
        }
    }
}

/// `TRANSITION` frames from the last frame of `out` to `next`.
fn transition(out: &mut Vec<f64>, next: &[f64], rig: &Rig) {
    let nc = rig.n_channels;
    let last = out[out.len() - nc..].to_vec();
    for t in 1..=TRANSITION {
        let w = t as f64 / (TRANSITION + 1) as f64;
        lerp_frame(out, &last, next, w, rig);
    }
}

// ---------------------------------------------------------------------------
// Sources, plans, rendering

/// One clip of the source corpus.
struct Source {
    rel: String,
    group: usize,
    /// Channel values in degrees.
    values: Vec<f64>,
    fps: f64,
    n_frames: usize,
    label: Option<String>,
    subject: String,
    bytes_per_frame: f64,
}

enum GroupKind {
    /// AMC motions of one ASF: its file name and bytes.
    Amc { asf_name: String, asf: Vec<u8> },
    /// BVH files with the same hierarchy: its text up to `MOTION`.
    Bvh { header: Vec<u8> },
}

/// Source clips that share a skeleton (and so can be joined).
struct Group {
    dir: String,
    kind: GroupKind,
    skeleton: Arc<Skeleton>,
    rig: Rig,
    metres_per_unit: f64,
}

struct Sources {
    groups: Vec<Group>,
    clips: Vec<Source>,
}

/// The label of a mirrored clip: `Left` ↔ `Right`, and an `L`/`R` after a
/// lower-case letter or digit when a capital, the end or `start`/`elbow`
/// follows (`kickLFront` → `kickRFront`, `grabHighR` → `grabHighL`,
/// `RepsLelbowStart` → `RepsRelbowStart`; `Reps` stays).
fn mirror_label(s: &str) -> String {
    let b: Vec<char> = s.chars().collect();
    let mut out = String::with_capacity(s.len() + 1);
    let mut i = 0;
    while i < b.len() {
        let rest: String = b[i..].iter().collect();
        if rest.starts_with("Left") {
            out.push_str("Right");
            i += 4;
            continue;
        }
        if rest.starts_with("Right") {
            out.push_str("Left");
            i += 5;
            continue;
        }
        let c = b[i];
        if (c == 'L' || c == 'R')
            && i > 0
            && (b[i - 1].is_ascii_lowercase() || b[i - 1].is_ascii_digit())
        {
            let after = &rest[1..];
            let next_ok = after.is_empty()
                || after.starts_with(|x: char| x.is_ascii_uppercase())
                || after.starts_with("start")
                || after.starts_with("elbow");
            if next_ok {
                out.push(if c == 'L' { 'R' } else { 'L' });
                i += 1;
                continue;
            }
        }
        out.push(c);
        i += 1;
    }
    out
}

/// `label`, `subject` and `fps` of every row of `labels.csv`, by path.
fn label_columns(data: &Path) -> anyhow::Result<HashMap<String, [String; 3]>> {
    let csv = data.join("labels.csv");
    let text =
        std::fs::read_to_string(&csv).with_context(|| format!("reading {}", csv.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| header.iter().position(|h| h.trim().eq_ignore_ascii_case(n));
    let cols = [col("label"), col("subject"), col("fps")];
    let mut out = HashMap::new();
    for line in lines {
        let c: Vec<&str> = line.split(',').collect();
        let get = |i: Option<usize>| i.and_then(|i| c.get(i)).unwrap_or(&"").trim().to_string();
        out.insert(
            c[0].trim().to_string(),
            [get(cols[0]), get(cols[1]), get(cols[2])],
        );
    }
    Ok(out)
}

/// The text of a BVH file before its `MOTION` line.
fn bvh_header(bytes: &[u8]) -> Option<Vec<u8>> {
    let mut at = 0;
    for line in bytes.split_inclusive(|&b| b == b'\n') {
        if line.trim_ascii_start().starts_with(b"MOTION") {
            return Some(bytes[..at].to_vec());
        }
        at += line.len();
    }
    None
}

fn dir_name(rel: &str) -> String {
    rel.trim_end_matches(".asf")
        .trim_end_matches(".ASF")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Reads and parses every motion of the source corpus, grouped by skeleton.
fn load_sources(data: &Path) -> anyhow::Result<Sources> {
    let files = crate::parse::corpus_files(data)?;
    let cols = label_columns(data)?;
    let loaded: Vec<(String, Option<PathBuf>, Motion, Vec<u8>)> = files
        .par_iter()
        .map(|(m, s, _)| {
            let rel = m
                .strip_prefix(data)
                .unwrap_or(m)
                .to_string_lossy()
                .replace('\\', "/");
            let fps = cols
                .get(&rel)
                .and_then(|c| c[2].parse::<f64>().ok())
                .filter(|_| s.is_some());
            let opts = LoadOptions {
                fps,
                ..LoadOptions::default()
            };
            let motion = relmo::mocap::io::load_files(m, s.as_deref(), &opts)
                .with_context(|| format!("loading {}", m.display()))?
                .value;
            let bytes = std::fs::read(m)?;
            Ok((rel, s.clone(), motion, bytes))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut groups: Vec<Group> = Vec::new();
    let mut keys: BTreeMap<Vec<u8>, usize> = BTreeMap::new();
    let mut clips = Vec::new();
    for (rel, skel_path, motion, bytes) in loaded {
        if motion.n_frames() < 2 {
            continue;
        }
        let (key, kind) = match &skel_path {
            Some(p) => {
                let asf = std::fs::read(p)?;
                let asf_name = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "skeleton.asf".into());
                let mut key = b"asf:".to_vec();
                key.extend_from_slice(p.to_string_lossy().as_bytes());
                (key, GroupKind::Amc { asf_name, asf })
            }
            None => {
                let header =
                    bvh_header(&bytes).with_context(|| format!("{rel}: no MOTION line"))?;
                let mut key = b"bvh:".to_vec();
                key.extend_from_slice(&header);
                (key, GroupKind::Bvh { header })
            }
        };
        let next = groups.len();
        let g = *keys.entry(key).or_insert(next);
        if g == next {
            let dir = match (&kind, &skel_path) {
                (GroupKind::Amc { .. }, Some(p)) => {
                    let r = p
                        .strip_prefix(data)
                        .unwrap_or(p)
                        .to_string_lossy()
                        .into_owned();
                    format!("amc-{}", dir_name(&r))
                }
                _ => {
                    let parent = Path::new(&rel)
                        .parent()
                        .and_then(|p| p.file_name())
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    format!("bvh-{}-{g}", dir_name(&parent))
                }
            };
            let skeleton = motion.skeleton_arc().clone();
            groups.push(Group {
                dir,
                kind,
                rig: Rig::new(&skeleton),
                metres_per_unit: skeleton.metres_per_unit,
                skeleton,
            });
        }
        let rig = &groups[g].rig;
        let [label, subject, _] = cols.get(&rel).cloned().unwrap_or_default();
        clips.push(Source {
            values: values_deg(&motion, rig),
            fps: motion.fps(),
            n_frames: motion.n_frames(),
            label: Some(label).filter(|l| !l.is_empty()),
            subject,
            bytes_per_frame: bytes.len() as f64 / motion.n_frames() as f64,
            group: g,
            rel,
        });
    }
    if clips.is_empty() {
        bail!("{}: no AMC or BVH motions in labels.csv", data.display());
    }
    Ok(Sources { groups, clips })
}

/// One clip of an output file.
#[derive(Debug, Clone, Copy)]
struct ClipPlan {
    src: usize,
    mirror: bool,
    scale: f64,
    /// Radians about Y.
    yaw: f64,
}

/// One output file.
#[derive(Debug, Clone)]
struct FilePlan {
    index: usize,
    group: usize,
    clips: Vec<ClipPlan>,
    /// Move of the first clip, file units along x and z.
    shift: [f64; 2],
    frames: usize,
}

fn plan_clip(rng: &mut Rng, src: &Sources, s: usize) -> ClipPlan {
    let rig = &src.groups[src.clips[s].group].rig;
    let (lo, hi) = SCALE_RANGE;
    ClipPlan {
        src: s,
        mirror: rig.lateral.is_some() && rng.unit() < 0.5,
        scale: (lo.ln() + (hi.ln() - lo.ln()) * rng.unit()).exp(),
        yaw: if rig.root_rot.is_some() {
            rng.range(0.0, std::f64::consts::TAU)
        } else {
            0.0
        },
    }
}

fn plan_file(rng: &mut Rng, src: &Sources, index: usize, group: usize, ids: &[usize]) -> FilePlan {
    let clips: Vec<ClipPlan> = ids.iter().map(|&s| plan_clip(rng, src, s)).collect();
    let frames = clips
        .iter()
        .map(|c| {
            let s = &src.clips[c.src];
            out_frames(s.n_frames, s.fps, c.scale)
        })
        .sum::<usize>()
        + TRANSITION * (clips.len() - 1);
    let mpu = src.groups[group].metres_per_unit.max(1e-9);
    FilePlan {
        index,
        group,
        clips,
        shift: [
            rng.range(-SHIFT_M, SHIFT_M) / mpu,
            rng.range(-SHIFT_M, SHIFT_M) / mpu,
        ],
        frames,
    }
}

/// Files until `target_frames`: rounds over every source clip, each
/// group's clips shuffled and cut into files of 1 or 2..=max_concat clips.
fn plan_corpus(src: &Sources, a: &BuildArgs, target_frames: usize) -> Vec<FilePlan> {
    let mut rng = Rng::new(a.seed);
    let mut plans: Vec<FilePlan> = Vec::new();
    let mut total = 0usize;
    loop {
        let mut round: Vec<(usize, Vec<usize>)> = Vec::new();
        for g in 0..src.groups.len() {
            let mut ids: Vec<usize> = (0..src.clips.len())
                .filter(|&i| src.clips[i].group == g)
                .collect();
            rng.shuffle(&mut ids);
            let mut pos = 0;
            while pos < ids.len() {
                let n = if a.max_concat < 2 || rng.unit() < a.single_fraction {
                    1
                } else {
                    2 + rng.below(a.max_concat - 1)
                };
                let end = (pos + n).min(ids.len());
                round.push((g, ids[pos..end].to_vec()));
                pos = end;
            }
        }
        rng.shuffle(&mut round);
        for (g, ids) in round {
            let mut file_rng = Rng::new(a.seed.wrapping_mul(0x1000_0000_01b3) ^ plans.len() as u64);
            let p = plan_file(&mut file_rng, src, plans.len(), g, &ids);
            total += p.frames;
            plans.push(p);
            if total >= target_frames {
                return plans;
            }
        }
    }
}

/// The channel values of a planned file (degrees, 120 Hz).
fn render(p: &FilePlan, src: &Sources) -> Vec<f64> {
    let g = &src.groups[p.group];
    let rig = &g.rig;
    let mut out: Vec<f64> = Vec::with_capacity(p.frames * rig.n_channels);
    for (k, c) in p.clips.iter().enumerate() {
        let s = &src.clips[c.src];
        let mut v = resample(&s.values, s.fps, rig, c.scale);
        if c.mirror {
            mirror(&mut v, &g.skeleton, rig);
        }
        turn(&mut v, rig, c.yaw);
        let d = if k == 0 {
            p.shift
        } else {
            let (a, b) = (
                root_xz(&out[out.len() - rig.n_channels..], rig),
                root_xz(&v, rig),
            );
            [a[0] - b[0], a[1] - b[1]]
        };
        shift(&mut v, rig, d);
        if k > 0 {
            transition(&mut out, &v[..rig.n_channels], rig);
        }
        out.extend_from_slice(&v);
    }
    out
}

/// `v` with up to 6 decimals, trailing zeros dropped (what the readers' fast path parses).
fn push_num(buf: &mut Vec<u8>, v: f64) {
    let scaled = if v.is_finite() {
        (v * 1e6).round()
    } else {
        0.0
    };
    if scaled.abs() >= 9e18 {
        buf.extend_from_slice(format!("{v:.6}").as_bytes());
        return;
    }
    let mut n = scaled as i64;
    if n < 0 {
        buf.push(b'-');
        n = -n;
    }
    let (int, mut frac) = (n / 1_000_000, n % 1_000_000);
    push_uint(buf, int as u64);
    if frac != 0 {
        let mut digits = 6;
        while frac % 10 == 0 {
            frac /= 10;
            digits -= 1;
        }
        buf.push(b'.');
        let mut tmp = [b'0'; 6];
        for d in tmp[..digits].iter_mut().rev() {
            *d = b'0' + (frac % 10) as u8;
            frac /= 10;
        }
        buf.extend_from_slice(&tmp[..digits]);
    }
}

fn push_uint(buf: &mut Vec<u8>, mut n: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    buf.extend_from_slice(&tmp[i..]);
}

/// The file's text: AMC (`:DEGREES`, a comment naming it) or BVH (the
/// group's hierarchy, new MOTION values).
fn file_bytes(g: &Group, values: &[f64], comment: &str) -> Vec<u8> {
    let nc = g.rig.n_channels;
    let n = values.len() / nc.max(1);
    let mut buf = Vec::with_capacity(values.len() * 10 + 4096);
    match &g.kind {
        GroupKind::Amc { .. } => {
            buf.extend_from_slice(format!("# {comment}\n:FULLY-SPECIFIED\n:DEGREES\n").as_bytes());
            let joints: Vec<_> = g
                .skeleton
                .joints
                .iter()
                .filter(|j| !j.channels.is_empty())
                .collect();
            for (t, frame) in values.chunks_exact(nc).enumerate() {
                push_uint(&mut buf, t as u64 + 1);
                buf.push(b'\n');
                for j in &joints {
                    buf.extend_from_slice(j.name.as_bytes());
                    for k in 0..j.channels.len() {
                        buf.push(b' ');
                        push_num(&mut buf, frame[j.first_channel + k]);
                    }
                    buf.push(b'\n');
                }
            }
        }
        GroupKind::Bvh { header } => {
            buf.extend_from_slice(header);
            buf.extend_from_slice(
                format!("MOTION\nFrames: {n}\nFrame Time: 0.008333333\n").as_bytes(),
            );
            for frame in values.chunks_exact(nc) {
                for (k, v) in frame.iter().enumerate() {
                    if k > 0 {
                        buf.push(b' ');
                    }
                    push_num(&mut buf, *v);
                }
                buf.push(b'\n');
            }
        }
    }
    buf
}

/// The folder of a file: `NNN/<group>`, NNN counting `chunk` files, so that
/// a sorted walk (`relmo ingest`) meets every group in every part of the
/// corpus; each such folder of AMC files has its ASF.
fn part_dir(p: &FilePlan, src: &Sources, chunk: usize) -> String {
    format!("{:03}/{}", p.index / chunk.max(1), src.groups[p.group].dir)
}

fn file_name(p: &FilePlan, src: &Sources, chunk: usize) -> String {
    let g = &src.groups[p.group];
    let first = &src.clips[p.clips[0].src];
    let stem = Path::new(&first.rel)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = match g.kind {
        GroupKind::Amc { .. } => "amc",
        GroupKind::Bvh { .. } => "bvh",
    };
    let what = if p.clips.len() == 1 {
        format!("{stem}{}", if p.clips[0].mirror { "_m" } else { "" })
    } else {
        format!("join{}_{stem}", p.clips.len())
    };
    format!("{}/c{:07}_{what}.{ext}", part_dir(p, src, chunk), p.index)
}

/// What a file is made of (the manifest's `source` column: no commas).
fn describe(p: &FilePlan, src: &Sources, seed: u64) -> String {
    let parts: Vec<String> = p
        .clips
        .iter()
        .map(|c| {
            format!(
                "{}{} x{:.3} yaw{:.0}",
                src.clips[c.src].rel,
                if c.mirror { " mirrored" } else { "" },
                c.scale,
                c.yaw.to_degrees()
            )
        })
        .collect();
    format!(
        "relmo bench corpus seed {seed} file {}: {}",
        p.index,
        parts.join(" + ")
    )
}

/// Label of a file: its clip's (mirrored with it), none for joined clips.
fn file_label(p: &FilePlan, src: &Sources) -> String {
    match p.clips.as_slice() {
        [c] => {
            let l = src.clips[c.src].label.clone().unwrap_or_default();
            if c.mirror {
                mirror_label(&l)
            } else {
                l
            }
        }
        _ => String::new(),
    }
}

fn inside_git_checkout(p: &Path) -> Option<PathBuf> {
    let mut cur = std::path::absolute(p).ok()?;
    loop {
        if cur.join(".git").exists() {
            return Some(cur);
        }
        if !cur.pop() {
            return None;
        }
    }
}

fn existing_ancestor(p: &Path) -> PathBuf {
    let mut cur = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    while !cur.exists() && cur.pop() {}
    cur
}

const MARKER: &str = "corpus.json";
/// The folder of the ASF files the manifest names.
const SKELETONS: &str = "skeletons";

fn build(a: &BuildArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    if !(a.single_fraction >= 0.0 && a.single_fraction <= 1.0) {
        bail!("--single-fraction {} is not in 0..=1", a.single_fraction);
    }
    if let Some(root) = inside_git_checkout(&a.out).filter(|_| !a.force) {
        bail!(
            "{} is inside the git checkout {}: put the corpus under /tmp or /work/tmp (or give --force)",
            a.out.display(),
            root.display()
        );
    }
    let src = load_sources(&a.data)?;
    let src_frames_120: f64 = src
        .clips
        .iter()
        .map(|c| c.n_frames as f64 * OUT_FPS / c.fps)
        .sum();
    let src_s = src_frames_120 / OUT_FPS;
    let target_s = match (a.hours, a.scale) {
        (Some(h), _) => h * 3600.0,
        (None, s) => s.unwrap_or(1.0) * src_s,
    };
    if !(target_s.is_finite() && target_s > 0.0) {
        bail!("--hours/--scale must be positive");
    }
    for g in &src.groups {
        let n = src
            .clips
            .iter()
            .filter(|c| src.groups[c.group].dir == g.dir)
            .count();
        let mirror = match g.rig.lateral {
            Some(ax) => format!(
                "mirrored about {} (offset asymmetry {:.1} %)",
                ["x", "y", "z"][ax],
                g.rig.mirror_error * 100.0
            ),
            None => format!(
                "not mirrored (not symmetric: {:.1} %)",
                g.rig.mirror_error * 100.0
            ),
        };
        eprintln!(
            "source {}: {n} clips, {}; {}",
            g.dir,
            mirror,
            if g.rig.root_rot.is_some() {
                "turned about Y"
            } else {
                "not turned (the root has no 3 rotations)"
            }
        );
    }
    let target_frames = (target_s * OUT_FPS).ceil() as usize;
    let plans = plan_corpus(&src, a, target_frames);
    let frames: usize = plans.iter().map(|p| p.frames).sum();
    let estimate: f64 = plans
        .iter()
        .flat_map(|p| {
            p.clips
                .iter()
                .map(|c| (c, p.frames as f64 / p.clips.len() as f64))
        })
        .map(|(c, f)| f * src.clips[c.src].bytes_per_frame)
        .sum::<f64>()
        * 1.05;
    let free = fs2::available_space(existing_ancestor(&a.out)).unwrap_or(u64::MAX);
    eprintln!(
        "plan: {} files, {frames} frames at 120 Hz ({:.2} h, {:.1}× the source's {:.1} min), ~{:.2} GB; {:.1} GB free",
        plans.len(),
        frames as f64 / OUT_FPS / 3600.0,
        frames as f64 / OUT_FPS / src_s,
        src_s / 60.0,
        estimate / 1e9,
        free as f64 / 1e9
    );
    if estimate + 2e9 > free as f64 {
        bail!(
            "not enough disk space under {}: the corpus needs ~{:.1} GB and 2 GB must stay free ({:.1} GB free)",
            existing_ancestor(&a.out).display(),
            estimate / 1e9,
            free as f64 / 1e9
        );
    }
    if a.dry_run {
        return Ok(());
    }
    if a.out.exists() && std::fs::read_dir(&a.out)?.next().is_some() {
        if a.force && a.out.join(MARKER).exists() {
            std::fs::remove_dir_all(&a.out)?;
        } else {
            bail!(
                "{} is not empty (a corpus built here before is replaced with --force)",
                a.out.display()
            );
        }
    }
    std::fs::create_dir_all(&a.out)?;
    let mut manifest = String::from("path,format,skeleton,fps,frames,label,subject,source\n");
    // some 20 parts or more, of 10 to 1000 files
    let chunk = (plans.len() / 20).clamp(10, 1000);
    let dirs: std::collections::BTreeSet<(String, usize)> = plans
        .iter()
        .map(|p| (part_dir(p, &src, chunk), p.group))
        .collect();
    // The manifest names one ASF per group (so `relmo ingest --labels`
    // batches a group's files across parts); the copy in every part's folder
    // is for an ingest without --labels, which looks beside the AMC.
    for g in &src.groups {
        if let GroupKind::Amc { asf_name, asf } = &g.kind {
            let dir = a.out.join(SKELETONS).join(&g.dir);
            std::fs::create_dir_all(&dir)?;
            std::fs::write(dir.join(asf_name), asf)?;
            manifest.push_str(&format!("{SKELETONS}/{}/{asf_name},asf,,,,,,\n", g.dir));
        }
    }
    for (dir, g) in &dirs {
        std::fs::create_dir_all(a.out.join(dir))?;
        if let GroupKind::Amc { asf_name, asf } = &src.groups[*g].kind {
            std::fs::write(a.out.join(dir).join(asf_name), asf)?;
        }
    }
    let hashes: Mutex<HashSet<[u8; 32]>> = Mutex::new(HashSet::new());
    let (done, bytes_done, frames_done) =
        (AtomicUsize::new(0), AtomicU64::new(0), AtomicU64::new(0));
    let last_report = Mutex::new(Instant::now());
    let rows: Vec<(usize, String)> = plans
        .par_iter()
        .map(|p| {
            let g = &src.groups[p.group];
            let values = render(p, &src);
            let name = file_name(p, &src, chunk);
            let desc = describe(p, &src, a.seed);
            let bytes = file_bytes(g, &values, &desc);
            let hash: [u8; 32] = Sha256::digest(&bytes).into();
            if !hashes.lock().expect("lock").insert(hash) {
                bail!("{name}: the same bytes as another file (seed {})", a.seed);
            }
            let path = a.out.join(&name);
            if let Some(d) = path.parent() {
                std::fs::create_dir_all(d)?;
            }
            std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
            let n = values.len() / g.rig.n_channels;
            let (fmt, skel) = match &g.kind {
                GroupKind::Amc { asf_name, .. } => {
                    ("amc", format!("{SKELETONS}/{}/{asf_name}", g.dir))
                }
                GroupKind::Bvh { .. } => ("bvh", name.clone()),
            };
            let first = &src.clips[p.clips[0].src];
            let row = format!(
                "{name},{fmt},{skel},120,{n},{},{},{desc}\n",
                file_label(p, &src),
                first.subject
            );
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            let b =
                bytes_done.fetch_add(bytes.len() as u64, Ordering::Relaxed) + bytes.len() as u64;
            let f = frames_done.fetch_add(n as u64, Ordering::Relaxed) + n as u64;
            let mut last = last_report.lock().expect("lock");
            if last.elapsed() > Duration::from_secs(10) || k == plans.len() {
                *last = Instant::now();
                eprintln!(
                    "build: {k}/{} files, {f} frames, {:.2} GB, {:.0} s",
                    plans.len(),
                    b as f64 / 1e9,
                    t0.elapsed().as_secs_f64()
                );
            }
            Ok((p.index, row))
        })
        .collect::<anyhow::Result<_>>()?;
    for (_, r) in &rows {
        manifest.push_str(r);
    }
    std::fs::write(a.out.join("labels.csv"), manifest)?;
    let bytes = bytes_done.load(Ordering::Relaxed);
    let secs = t0.elapsed().as_secs_f64();
    let summary = json!({
        // the marker and the comments of the generated files keep the name the
        // command had when it lived in `relmo` (the same bytes, --force knows them)
        "built_by": "relmo bench corpus build",
        "data": a.data.display().to_string(),
        "seed": a.seed,
        "hours_requested": a.hours,
        "scale_requested": a.scale,
        "files": plans.len(),
        "frames": frames,
        "fps": OUT_FPS,
        "hours": frames as f64 / OUT_FPS / 3600.0,
        "scale": frames as f64 / OUT_FPS / src_s,
        "bytes": bytes,
        "build_s": (secs * 10.0).round() / 10.0,
    });
    std::fs::write(
        a.out.join(MARKER),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    outln!(
        "corpus {}: {} files, {frames} frames at 120 Hz = {:.2} h ({:.1}× the source), {:.2} GB, built in {secs:.1} s",
        a.out.display(),
        plans.len(),
        frames as f64 / OUT_FPS / 3600.0,
        frames as f64 / OUT_FPS / src_s,
        bytes as f64 / 1e9
    );
    Ok(())
}

// ---------------------------------------------------------------------------
// measure

/// The DP work of annotating the long motion (`amc`, `asf`) with the
/// stored templates `ids` and of classifying its native frames
/// 1200..=1439, in this process on one core: each template as the server
/// stores it (GET, quantised at its δ), its Δ curve over the motion's 30 Hz
/// feature rows. Returns the fastest of `repeat` runs of each (seconds)
/// and the annotation's cells.
fn dp_work(
    http: &reqwest::blocking::Client,
    base: &str,
    ids: &[&str],
    amc: &[u8],
    asf: &[u8],
    repeat: usize,
) -> anyhow::Result<(f64, u64, f64)> {
    use relmo::templates::matching::MatchScratch;
    use relmo::templates::{Matcher, MotionTemplate};
    let mut matchers = Vec::new();
    for id in ids {
        let v: Value = http
            .get(format!("{base}/v1/templates/{id}"))
            .send()
            .and_then(|r| r.json())
            .with_context(|| format!("GET template {id}"))?;
        let t = MotionTemplate::from_json_str(&v["template"].to_string())
            .with_context(|| format!("template {id}"))?;
        let delta = v["delta"].as_f64().context("the template's delta")?;
        matchers.push(Matcher::new(&t.quantize(delta)));
    }
    use relmo::mocap::load::{load_motion, standard_trajectories, Source};
    let src = |name, bytes| Source { name, bytes };
    let motion = load_motion(
        src("long.amc", amc),
        Some(src("long.asf", asf)),
        &LoadOptions::default(),
    )?;
    let st = standard_trajectories(&motion.value, None)?;
    let rows = relmo::features::FeatureSet::standard()
        .compute(&st)
        .decimate_to(30.0);
    let rows = rows.rows();
    // native 1200..=1439 at 120 Hz: 30 Hz frames 300..=359
    let clip = &rows[300.min(rows.len())..360.min(rows.len())];
    let time = |rows: &[u64]| {
        let (mut scratch, mut curve) = (MatchScratch::default(), Default::default());
        (0..repeat)
            .map(|_| {
                let t = Instant::now();
                for mt in &matchers {
                    mt.curve_with(rows, &mut scratch, &mut curve);
                    std::hint::black_box(&curve);
                }
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let cells: u64 = matchers.iter().map(|m| (m.len() * rows.len()) as u64).sum();
    Ok((time(rows), cells, time(clip)))
}

/// A JSON POST with its wall time.
fn post(
    http: &reqwest::blocking::Client,
    url: &str,
    body: &Value,
) -> anyhow::Result<(u16, Value, f64)> {
    let t = Instant::now();
    let r = http
        .post(url)
        .json(body)
        .send()
        .with_context(|| format!("POST {url}"))?;
    let status = r.status().as_u16();
    let v: Value = r.json().unwrap_or(Value::Null);
    Ok((status, v, t.elapsed().as_secs_f64() * 1e3))
}

fn emit(name: &str, value: impl std::fmt::Display, unit: &str, note: &str) -> anyhow::Result<()> {
    outln!("{name}\t{value}\t{unit}\t{note}");
    Ok(())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Uploads the shared HDM05 clips (by actor and label) and returns motion ids by label.
fn upload_hdm05(
    client: &relmo::client::Client,
    data: &Path,
) -> anyhow::Result<BTreeMap<String, Vec<String>>> {
    use relmo::client::{UploadFile, UploadRequest};
    let cols = label_columns(data)?;
    let mut groups: BTreeMap<(PathBuf, String), Vec<PathBuf>> = BTreeMap::new();
    for (m, s, _) in crate::parse::corpus_files(data)? {
        let rel = m
            .strip_prefix(data)
            .unwrap_or(&m)
            .to_string_lossy()
            .replace('\\', "/");
        let Some([label, subject, _]) = cols.get(&rel) else {
            continue;
        };
        if let (Some(s), true) = (s, subject.starts_with("HDM05")) {
            groups.entry((s, label.clone())).or_default().push(m);
        }
    }
    let named = |p: &Path| -> anyhow::Result<UploadFile> {
        Ok(UploadFile {
            name: p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            bytes: std::fs::read(p)?,
        })
    };
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for ((skel, label), files) in groups {
        let req = UploadRequest {
            motions: files
                .iter()
                .map(|f| named(f))
                .collect::<anyhow::Result<_>>()?,
            skeleton: Some(named(&skel)?),
            label: Some(label.clone()),
            fps: None,
            marker_map: None,
        };
        let task = client.upload(&req)?;
        let done = client.wait_task(&task.id, Duration::from_millis(50), |_| {})?;
        let ids = out.entry(label).or_default();
        ids.extend(done.motion_ids);
        ids.extend(done.duplicates);
    }
    Ok(out)
}

/// A `minutes`-long AMC motion of one HDM05 actor's clips, joined.
fn long_motion(data: &Path, minutes: f64, seed: u64) -> anyhow::Result<(Vec<u8>, Vec<u8>, String)> {
    let src = load_sources(data)?;
    let g = src
        .groups
        .iter()
        .position(|g| g.dir.contains("HDM_bd"))
        .or_else(|| {
            src.groups
                .iter()
                .position(|g| matches!(g.kind, GroupKind::Amc { .. }))
        })
        .context("no AMC source to make the long motion of")?;
    let ids: Vec<usize> = (0..src.clips.len())
        .filter(|&i| src.clips[i].group == g)
        .collect();
    let mut rng = Rng::new(seed ^ 0x10_4e_60);
    let target = (minutes * 60.0 * OUT_FPS) as usize;
    let mut chosen = Vec::new();
    let mut frames = 0usize;
    while frames < target {
        let mut round = ids.clone();
        rng.shuffle(&mut round);
        for s in round {
            let c = &src.clips[s];
            frames += out_frames(c.n_frames, c.fps, 1.0) + TRANSITION;
            chosen.push(s);
            if frames >= target {
                break;
            }
        }
    }
    let p = plan_file(&mut rng, &src, 0, g, &chosen);
    let values = render(&p, &src);
    let group = &src.groups[g];
    let GroupKind::Amc { asf_name, asf } = &group.kind else {
        unreachable!("an AMC group")
    };
    let text = file_bytes(
        group,
        &values,
        &format!("relmo bench corpus: {minutes} minutes, seed {seed}"),
    );
    Ok((text, asf.clone(), asf_name.clone()))
}

fn measure(a: &MeasureArgs) -> anyhow::Result<()> {
    let client = relmo::client::Client::new(&a.server, None)?;
    let base = client.base_url().to_string();
    let http = reqwest::blocking::Client::builder()
        .no_proxy()
        .timeout(Duration::from_secs(1800))
        .build()?;
    client
        .health()
        .context("the server does not answer /healthz")?;
    let motions = client.motions()?;
    let store_frames: usize = motions.iter().map(|m| m.n_frames).sum();
    emit(
        "store motions",
        motions.len(),
        "",
        "before the measurement's own uploads",
    )?;
    emit("store frames", store_frames, "frames", "")?;

    if !a.no_queries {
        // the example: 1 s of a stored kick (the class asked for, else the longest labelled clip)
        let example = motions
            .iter()
            .filter(|m| m.n_frames >= 240)
            .find(|m| m.label.as_deref() == Some(a.class.as_str()))
            .or_else(|| {
                motions
                    .iter()
                    .filter(|m| m.label.is_some())
                    .max_by_key(|m| m.n_frames)
            })
            .or_else(|| motions.iter().max_by_key(|m| m.n_frames))
            .context("no stored motion to query with")?;
        let addr = {
            use std::net::ToSocketAddrs;
            let hostport = base
                .trim_start_matches("http://")
                .split('/')
                .next()
                .unwrap_or("");
            hostport
                .to_socket_addrs()?
                .next()
                .with_context(|| format!("{hostport}: no address"))?
        };
        let kinds: [(&str, Value); 4] = [
            ("exact", json!({"mode": "exact"})),
            ("fuzzy", json!({"mode": "fuzzy"})),
            ("adaptive", json!({"mode": "adaptive"})),
            ("1-mismatch", json!({"mode": "exact", "mismatches": 1})),
        ];
        let mut requests = vec![(
            "/healthz".to_string(),
            format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\n\r\n").into_bytes(),
        )];
        // the middle of the example, up to 2 s (enough segments for a mismatch)
        let dur = example.n_frames as f64 / OUT_FPS;
        let (from_s, to_s) = (dur * 0.25, (dur * 0.25 + 2.0).min(dur * 0.9));
        for (name, extra) in &kinds {
            let mut body = json!({
                "example": {"motion_id": example.id, "from_s": from_s, "to_s": to_s},
                "body_part": "lower",
                "limit": 50
            });
            for (k, v) in extra.as_object().expect("an object") {
                body[k] = v.clone();
            }
            let (status, v, ms) = post(&http, &format!("{base}/v1/queries"), &body)?;
            let what = format!(
                "{from_s:.2}–{to_s:.2} s of {} ({}), lower sub-index",
                example.name,
                example.label.as_deref().unwrap_or("-")
            );
            if status != 200 {
                emit(
                    &format!("query {name}"),
                    "–",
                    "",
                    &format!("{what}: status {status}: {}", v["message"]),
                )?;
                continue;
            }
            emit(
                &format!("query {name} hits"),
                v["n_hits"].as_u64().unwrap_or(0),
                "hits",
                &format!("{what}; first answer {ms:.1} ms"),
            )?;
            let text = body.to_string();
            requests.push((
                format!("query {name}"),
                format!(
                    "POST /v1/queries HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{text}",
                    text.len()
                )
                .into_bytes(),
            ));
        }
        let rt = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()?;
        for clients in [1usize, 8, 64] {
            for (name, req) in &requests {
                let r = rt.block_on(crate::http::measure(addr, req.clone(), clients, a.seconds))?;
                let note = format!(
                    "{clients} clients, {} requests, {:.0} req/s",
                    r.requests, r.per_s
                );
                emit(
                    &format!("{name} p50 @{clients}"),
                    format!("{:.3}", r.p50_ms),
                    "ms",
                    &note,
                )?;
                emit(
                    &format!("{name} p99 @{clients}"),
                    format!("{:.3}", r.p99_ms),
                    "ms",
                    &note,
                )?;
                emit(
                    &format!("{name} req/s @{clients}"),
                    format!("{:.0}", r.per_s),
                    "req/s",
                    "",
                )?;
            }
        }
    }

    // templates from the shared HDM05 clips
    let t = Instant::now();
    let by_label = upload_hdm05(&client, &a.data)?;
    emit(
        "upload shared HDM05 clips",
        format!("{:.2}", t.elapsed().as_secs_f64()),
        "s",
        &format!(
            "{} clips in {} classes, to learn templates from",
            by_label.values().map(Vec::len).sum::<usize>(),
            by_label.len()
        ),
    )?;
    let mut templates: Vec<(String, String)> = Vec::new();
    let mut learn_ms = Vec::new();
    for (label, ids) in &by_label {
        let body = json!({"name": label, "examples": ids.iter().map(|i| json!({"motion_id": i})).collect::<Vec<_>>()});
        let (status, v, ms) = post(&http, &format!("{base}/v1/templates"), &body)?;
        if status != 201 {
            bail!("learning {label}: status {status}: {v}");
        }
        templates.push((
            label.clone(),
            v["id"].as_str().unwrap_or_default().to_string(),
        ));
        learn_ms.push(ms);
    }
    let total: f64 = learn_ms.iter().sum();
    emit(
        "template learning",
        format!("{:.0}", median(&mut learn_ms)),
        "ms",
        &format!(
            "median of {} classes ({} examples each at most), {:.1} s in all",
            templates.len(),
            by_label.values().map(Vec::len).max().unwrap_or(0),
            total / 1e3
        ),
    )?;

    // annotation of a long motion
    let (amc, asf, asf_name) = long_motion(&a.data, a.annotate_minutes, a.seed)?;
    let t = Instant::now();
    let task = client.upload(&relmo::client::UploadRequest {
        motions: vec![relmo::client::UploadFile {
            name: format!("long_{}min_seed{}.amc", a.annotate_minutes, a.seed),
            bytes: amc.clone(),
        }],
        skeleton: Some(relmo::client::UploadFile {
            name: asf_name,
            bytes: asf.clone(),
        }),
        label: Some("annotate-long".into()),
        fps: None,
        marker_map: None,
    })?;
    let done = client.wait_task(&task.id, Duration::from_millis(50), |_| {})?;
    let long_id = done
        .motion_ids
        .first()
        .or(done.duplicates.first())
        .with_context(|| format!("the long motion was not stored: {:?}", done.errors))?
        .clone();
    emit(
        "upload long motion",
        format!("{:.2}", t.elapsed().as_secs_f64()),
        "s",
        &format!(
            "{:.0} min, {} frames, {:.1} MB",
            a.annotate_minutes,
            done.progress.frames,
            amc.len() as f64 / 1e6
        ),
    )?;
    let ids: Vec<&str> = templates.iter().map(|t| t.1.as_str()).collect();
    let mut ms = Vec::new();
    let mut hits = 0;
    for _ in 0..a.repeat.max(1) {
        let (status, v, t) = post(
            &http,
            &format!("{base}/v1/annotations"),
            &json!({"motion_id": long_id, "template_ids": ids}),
        )?;
        if status != 200 {
            bail!("annotation: status {status}: {v}");
        }
        hits = v["hits"].as_array().map_or(0, Vec::len);
        ms.push(t);
    }
    let min = ms.iter().copied().fold(f64::INFINITY, f64::min);
    // the same annotation without its curves (hits only)
    let mut hits_ms = Vec::new();
    for _ in 0..a.repeat.max(1) {
        let body =
            json!({"motion_id": long_id, "template_ids": ids, "curve_step": 1_000_000_000u64});
        let (status, v, t) = post(&http, &format!("{base}/v1/annotations"), &body)?;
        if status != 200 {
            bail!("annotation: status {status}: {v}");
        }
        hits_ms.push(t);
    }
    // a 2-second range of the long motion classified
    let mut classify_ms = Vec::new();
    for _ in 0..a.repeat.max(1) {
        let body = json!({"motion_id": long_id, "from_frame": 1200, "to_frame": 1439, "template_ids": ids});
        let (status, v, t) = post(&http, &format!("{base}/v1/classifications"), &body)?;
        if status != 200 {
            bail!("classification: status {status}: {v}");
        }
        classify_ms.push(t);
    }
    // their DP work, in this process in this run: the templates as the
    // server stores them against the same 30 Hz rows, one core
    let (dp_s, cells, clip_dp_s) = dp_work(&http, &base, &ids, &amc, &asf, a.repeat.max(1))?;
    emit(
        "annotation DP work",
        format!("{:.1}", dp_s * 1e3),
        "ms",
        &format!(
            "{cells} cells of subsequence DTW, in-process, one core, fastest of {} ({:.2e} cells/s); a 2-s clip vs the same templates {:.3} ms",
            a.repeat.max(1),
            cells as f64 / dp_s,
            clip_dp_s * 1e3
        ),
    )?;
    let hits_med = median(&mut hits_ms);
    let classify_med = median(&mut classify_ms);
    emit(
        "annotate long motion, hits only",
        format!("{hits_med:.1}"),
        "ms",
        &format!(
            "curve_step 1e9: {:.2}× the DP work; with every curve value (below) {:.2}×",
            hits_med / (dp_s * 1e3),
            median(&mut ms.clone()) / (dp_s * 1e3)
        ),
    )?;
    emit(
        "classify a 2-s range",
        format!("{classify_med:.2}"),
        "ms",
        &format!(
            "vs {} templates, median of {}; {:.1}× its DP work",
            ids.len(),
            a.repeat.max(1),
            classify_med / (clip_dp_s * 1e3)
        ),
    )?;
    emit(
        "annotate long motion",
        format!("{:.0}", median(&mut ms)),
        "ms",
        &format!(
            "{:.0} min vs {} templates, median of {} (min {min:.0} ms), {hits} hits",
            a.annotate_minutes,
            ids.len(),
            a.repeat.max(1)
        ),
    )?;

    // retrieval of one class over the whole store
    let Some((class, tid)) = templates
        .iter()
        .find(|t| t.0 == a.class)
        .or(templates.first())
        .cloned()
    else {
        bail!("no template learnt");
    };
    // the corpus, the shared clips and the long motion
    let all_frames: usize = client.motions()?.iter().map(|m| m.n_frames).sum();
    let mut full_hits: Vec<Value> = Vec::new();
    for (mode, body) in [
        ("full DP", json!({"limit": 100000})),
        (
            "keyframes",
            json!({"preselect": "keyframes", "limit": 100000}),
        ),
    ] {
        let mut ms = Vec::new();
        let mut last = Value::Null;
        let mut status = 0;
        for _ in 0..a.repeat.max(1) {
            let (s, v, t) = post(&http, &format!("{base}/v1/templates/{tid}/retrieve"), &body)?;
            status = s;
            ms.push(t);
            last = v;
            if s != 200 {
                break;
            }
        }
        let min = ms.iter().copied().fold(f64::INFINITY, f64::min);
        if status != 200 {
            emit(
                &format!("retrieve {mode}"),
                format!("{:.0}", median(&mut ms)),
                "ms",
                &format!("{class}: status {status}: {}", last["code"]),
            )?;
            continue;
        }
        let hits = last["hits"].as_array().cloned().unwrap_or_default();
        let cells = (
            last["cells_computed"].as_u64().unwrap_or(0),
            last["cells_total"].as_u64().unwrap_or(0),
        );
        let mut note = format!(
            "{class} over all {all_frames} stored frames: median of {} (min {min:.0} ms), {} hits, {:.3e} of {:.3e} DP cells",
            ms.len(),
            hits.len(),
            cells.0 as f64,
            cells.1 as f64
        );
        if mode == "full DP" {
            full_hits = hits;
        } else if !full_hits.is_empty() {
            let found = full_hits
                .iter()
                .filter(|f| {
                    hits.iter().any(|h| {
                        h["motion_id"] == f["motion_id"]
                            && h["start_frame"].as_u64() <= f["end_frame"].as_u64()
                            && f["start_frame"].as_u64() <= h["end_frame"].as_u64()
                    })
                })
                .count();
            note.push_str(&format!(
                "; finds {found} of the {} full-DP hits",
                full_hits.len()
            ));
        }
        emit(
            &format!("retrieve {mode}"),
            format!("{:.0}", median(&mut ms)),
            "ms",
            &note,
        )?;
        emit(
            &format!("retrieve {mode} server"),
            format!("{:.0}", last["took_us"].as_f64().unwrap_or(0.0) / 1e3),
            "ms",
            "took_us of the last run",
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use relmo::mocap::load::{load_amc, load_skeleton};
    use relmo::mocap::{Limits, Source as Src};

    fn stick() -> Motion {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures");
        relmo::mocap::io::load_files(
            &dir.join("stick.amc"),
            Some(&dir.join("stick.asf")),
            &LoadOptions::default(),
        )
        .unwrap()
        .value
    }

    fn points(m: &Motion) -> Vec<Vec<DVec3>> {
        let mut out = Vec::new();
        let to_rad = m.angle_unit().to_radians();
        for t in 0..m.n_frames() {
            let mut pts = vec![DVec3::ZERO; m.skeleton().n_joints()];
            relmo::mocap::kinematics::pose_points(m.skeleton(), m.frame(t), to_rad, &mut pts);
            out.push(pts);
        }
        out
    }

    fn with_values(m: &Motion, v: Vec<f64>) -> Motion {
        Motion::new(m.skeleton_arc().clone(), m.fps(), AngleUnit::Degrees, v).unwrap()
    }

    #[test]
    fn euler_angles_round_trip_in_every_order() {
        use Axis::{X, Y, Z};
        for axes in [
            [X, Y, Z],
            [X, Z, Y],
            [Y, X, Z],
            [Y, Z, X],
            [Z, X, Y],
            [Z, Y, X],
        ] {
            for angles in [[0.3, -0.4, 1.2], [-2.5, 1.0, 0.1], [3.0, -1.3, -2.9]] {
                let m = compose(angles, axes);
                let back = compose(decompose(&m, axes), axes);
                assert!(
                    (0..3).all(|c| (m.col(c) - back.col(c)).length() < 1e-12),
                    "{axes:?} {angles:?}"
                );
                let [a, b, c] = decompose(&m, axes);
                let pi = std::f64::consts::PI;
                let other = compose([a + pi, pi - b, c + pi], axes);
                assert!((0..3).all(|k| (m.col(k) - other.col(k)).length() < 1e-12));
            }
        }
    }

    #[test]
    fn turning_turns_every_point_about_y() {
        let m = stick();
        let rig = Rig::new(m.skeleton());
        let mut v = values_deg(&m, &rig);
        turn(&mut v, &rig, 0.7);
        let turned = with_values(&m, v);
        let ry = DMat3::from_rotation_y(0.7);
        for (a, b) in points(&m).iter().zip(points(&turned)) {
            for (p, q) in a.iter().zip(&b) {
                assert!((ry * *p - *q).length() < 1e-9, "{p} {q}");
            }
        }
    }

    #[test]
    fn mirroring_swaps_left_and_right_of_a_symmetric_skeleton() {
        let m = stick();
        let rig = Rig::new(m.skeleton());
        assert_eq!(rig.lateral, Some(0), "{rig:?}");
        let mut v = values_deg(&m, &rig);
        mirror(&mut v, m.skeleton(), &rig);
        let mirrored = with_values(&m, v);
        let s = reflect(0);
        let (a, b) = (points(&m), points(&mirrored));
        // the stick's lowerback leans 0.01 to the side: not exactly symmetric
        let mut worst: f64 = 0.0;
        for (fa, fb) in a.iter().zip(&b) {
            for (i, p) in fa.iter().enumerate() {
                worst = worst.max((s * *p - fb[rig.pair[i]]).length());
            }
        }
        assert!(worst < 0.05, "{worst}");
        assert_eq!(
            m.skeleton().joints[rig.pair[m.skeleton().find("lfemur").unwrap()]].name,
            "rfemur"
        );
    }

    #[test]
    fn labels_follow_the_mirror() {
        for (a, b) in [
            ("kickLFront1Reps", "kickRFront1Reps"),
            ("grabHighR", "grabHighL"),
            ("depositFloorR", "depositFloorL"),
            ("elbowToKnee1RepsLelbowStart", "elbowToKnee1RepsRelbowStart"),
            ("jogLeftCircle4StepsRstart", "jogRightCircle4StepsLstart"),
            ("sneak2StepsLStart", "sneak2StepsRStart"),
            ("squat1Reps", "squat1Reps"),
            ("hopBothLegs1hops", "hopBothLegs1hops"),
            ("walk", "walk"),
        ] {
            assert_eq!(mirror_label(a), b);
        }
    }

    #[test]
    fn numbers_are_written_as_the_reader_reads_them() {
        let mut b = Vec::new();
        for v in [
            0.0,
            -0.0,
            1.5,
            -2.25,
            17.0,
            1e-7,
            -1e-7,
            123456.654321,
            -0.1234567,
        ] {
            b.clear();
            push_num(&mut b, v);
            let s = std::str::from_utf8(&b).unwrap();
            let back: f64 = s.parse().unwrap();
            assert!((back - v).abs() <= 5e-7, "{v} → {s}");
        }
        b.clear();
        push_num(&mut b, -2.5);
        assert_eq!(b, b"-2.5");
    }

    #[test]
    fn a_written_amc_reads_back() {
        let m = stick();
        let rig = Rig::new(m.skeleton());
        let asf = std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/stick.asf"),
        )
        .unwrap();
        let g = Group {
            dir: "x".into(),
            kind: GroupKind::Amc {
                asf_name: "stick.asf".into(),
                asf: asf.clone(),
            },
            skeleton: m.skeleton_arc().clone(),
            metres_per_unit: m.skeleton().metres_per_unit,
            rig: rig.clone(),
        };
        let v = resample(&values_deg(&m, &rig), m.fps(), &rig, 1.1);
        let text = file_bytes(&g, &v, "test");
        let limits = Limits::default();
        let skel = load_skeleton(
            Src {
                name: "stick.asf",
                bytes: &asf,
            },
            &limits,
        )
        .unwrap();
        let back = load_amc(
            Src {
                name: "x.amc",
                bytes: &text,
            },
            skel.value,
            Vec::new(),
            &limits,
        )
        .unwrap()
        .value;
        assert_eq!(back.n_frames(), out_frames(m.n_frames(), m.fps(), 1.1));
        assert!(back
            .values()
            .iter()
            .zip(&v)
            .all(|(a, b)| (a - b).abs() < 1e-6));
    }
}
