//! A fuzz harness for every reader, written with proptest (no nightly
//! toolchain, so no cargo-fuzz): the repo's own fixtures are mutated by byte
//! flips, insertions (keywords of the format, random bytes, a token repeated
//! thousands of times for deep nesting), deletions, numbers replaced by
//! extreme values (1e300, -0, NaN, 1e-300, huge integers, …), duplicated,
//! deleted and swapped lines, copied ranges and truncation, then read.
//!
//! Readers: ASF, AMC, BVH, C3D (`src/mocap`; C3D with the Plug-in Gait
//! marker map, seeds written by `mocap::c3d::write` in every processor format), the feature-set TOML
//! (`features::FeatureSet::from_toml`), the template JSON
//! (`templates::MotionTemplate::from_json_str`) and the joint-map TOML/JSON
//! (`mocap::JointMap::parse`). What a reader accepts is also used: motions
//! go through forward kinematics and the 39 features, feature sets are
//! computed on the stick motion, templates are quantised, joint maps
//! resolved, so a value that passes a reader but breaks what follows (a
//! frame rate of 1e300) is found too.
//!
//! Asserted for every input:
//! - no panic (proptest catches it and shrinks the input);
//! - no hang: each read (and its use) takes under [`SLOW`]; a watchdog
//!   aborts the run after [`HANG`], saving the input to
//!   `target/fuzz-hang-<reader>.bin`;
//! - bounded memory: the peak of live bytes allocated by the read and the
//!   largest single allocation stay under [`mem_bound`] (a counting global
//!   allocator);
//! - every error says where: mocap errors are `file:line: …` with a line of
//!   the input, joint-map errors name the file and a line; feature-set and
//!   template errors (whose readers take no file name) name a line or the
//!   feature.
//!
//! `RELMO_FUZZ_CASES=N` sets the cases per reader (default 1000, about two
//! seconds in a debug build); long runs:
//! `RELMO_FUZZ_CASES=200000 cargo test --release --test fuzz_readers`.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

use relmo::features::FeatureSet;
use relmo::mocap::load::{standard_trajectories, LoadOptions};
use relmo::mocap::{
    amc, asf, bvh, io, JointMap, Motion, ParseError, Skeleton, StandardTrajectories,
};
use relmo::templates::{learn_template, LearnOptions, MotionTemplate};

// ---- A counting allocator: live and peak bytes of this thread. ----

struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    static BIGGEST: Cell<usize> = const { Cell::new(0) };
    /// The reader and input being read on this thread, saved if it asks
    /// for more than [`HARD_CAP`].
    static CURRENT: std::cell::RefCell<Option<(&'static str, Vec<u8>)>> =
        const { std::cell::RefCell::new(None) };
}

/// More live bytes than this on one thread is refused (the run aborts with
/// "memory allocation of N bytes failed") before the machine runs out; the
/// input is saved to `target/fuzz-oom-<reader>.bin` first.
const HARD_CAP: usize = 768 << 20;

/// Whether an allocation of `size` bytes stays under [`HARD_CAP`]; if not,
/// saves the input being read and says so.
fn admit(size: usize) -> bool {
    let live = LIVE.try_with(|l| l.get()).unwrap_or(0).max(0) as usize;
    if live.saturating_add(size) <= HARD_CAP {
        return true;
    }
    let _ = CURRENT.try_with(|c| {
        if let Ok(mut c) = c.try_borrow_mut() {
            if let Some((reader, input)) = c.take() {
                let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join(format!("target/fuzz-oom-{reader}.bin"));
                let _ = std::fs::write(&path, &input);
                eprintln!(
                    "fuzz_readers: the {reader} reader asks for {size} bytes ({live} live); input saved to {}",
                    path.display()
                );
            }
        }
    });
    false
}

fn on_alloc(size: usize) {
    let _ = LIVE.try_with(|l| {
        let v = l.get() + size as isize;
        l.set(v);
        let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
    });
    let _ = BIGGEST.try_with(|b| b.set(b.get().max(size)));
}

fn on_free(size: usize) {
    let _ = LIVE.try_with(|l| l.set(l.get() - size as isize));
}

// SAFETY: forwards to the system allocator; the bookkeeping allocates nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            on_alloc(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !admit(layout.size()) {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            on_alloc(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        on_free(layout.size());
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() && !admit(new_size - layout.size()) {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            on_free(layout.size());
            on_alloc(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Peak live bytes above the start and the largest single allocation of `f`.
fn measured<T>(f: impl FnOnce() -> T) -> (T, usize, usize) {
    let base = LIVE.with(|l| l.get());
    PEAK.with(|p| p.set(base));
    BIGGEST.with(|b| b.set(0));
    let out = f();
    let peak = PEAK.with(|p| p.get()) - base;
    (out, peak.max(0) as usize, BIGGEST.with(|b| b.get()))
}

/// Most bytes a read of `n` input bytes (and its use) may allocate.
fn mem_bound(n: usize) -> usize {
    (64 << 20) + 256 * n
}

/// A read slower than this fails the case.
const SLOW: Duration = Duration::from_secs(10);
/// A read slower than this aborts the run (a hang never returns).
const HANG: Duration = Duration::from_secs(60);

// ---- The watchdog. ----

type Running = HashMap<&'static str, (Instant, Vec<u8>)>;

fn running() -> &'static Mutex<Running> {
    static RUNNING: OnceLock<Mutex<Running>> = OnceLock::new();
    RUNNING.get_or_init(|| {
        std::thread::spawn(|| loop {
            std::thread::sleep(Duration::from_millis(500));
            let r = running().lock().unwrap_or_else(|e| e.into_inner());
            for (reader, (t0, input)) in r.iter() {
                if t0.elapsed() > HANG {
                    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                        .join(format!("target/fuzz-hang-{reader}.bin"));
                    let _ = std::fs::write(&path, input);
                    eprintln!(
                        "fuzz_readers: the {reader} reader hangs (over {HANG:?}); input saved to {}",
                        path.display()
                    );
                    std::process::abort();
                }
            }
        });
        Mutex::new(HashMap::new())
    })
}

/// Runs `f` on `input` under the watchdog, timing and measuring it.
fn guarded<T>(
    reader: &'static str,
    input: &[u8],
    f: impl FnOnce() -> T,
) -> Result<T, TestCaseError> {
    /// Takes the input off the watchdog's list, even when `f` panics.
    struct Done(&'static str);
    impl Drop for Done {
        fn drop(&mut self) {
            let _ = CURRENT.try_with(|c| c.try_borrow_mut().map(|mut c| *c = None));
            running()
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .remove(self.0);
        }
    }
    running()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(reader, (Instant::now(), input.to_vec()));
    CURRENT.with(|c| *c.borrow_mut() = Some((reader, input.to_vec())));
    let done = Done(reader);
    let t0 = Instant::now();
    let (out, peak, biggest) = measured(f);
    let took = t0.elapsed();
    drop(done);
    let bound = mem_bound(input.len());
    prop_assert!(took < SLOW, "{reader}: {took:?} for {} bytes", input.len());
    prop_assert!(
        peak <= bound && biggest <= bound,
        "{reader}: peak {peak} bytes, largest allocation {biggest} bytes for {} input bytes",
        input.len()
    );
    Ok(out)
}

// ---- Mutations. ----

/// Numbers that break naive readers.
const EXTREMES: &[&str] = &[
    "1e300",
    "-1e300",
    "1e-300",
    "-1e-300",
    "0",
    "-0",
    "0.0",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "5e-324",
    "2.2250738585072014e-308",
    "1.7976931348623157e308",
    "1e309",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967295",
    "4294967296",
    "1000000000000",
    "1000000",
    "99999999999999999999999999999",
    "0.0005",
    "0.00049999",
    "2000.0001",
    "0.999",
    "2e-9",
    "5e8",
    "-1",
    "65",
    "255",
    "256",
    "0x10",
    "1_000",
    "+5",
    ".",
    "-",
    "1e",
    "",
    "00000000000000000000000000001",
    "3.4028236e38",
];

/// What a format's mutations insert (`tokens`) and which lines hold the
/// numbers worth replacing by extreme values (`keys`).
struct Dict {
    tokens: &'static [&'static str],
    keys: &'static [&'static str],
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(Index, u8),
    SetByte(Index, u8),
    Insert(Index, Vec<u8>),
    InsertToken(Index, Index),
    Repeat(Index, Index, usize),
    Delete(Index, usize),
    Number(Index, Index),
    KeyNumber(Index, Index, Index),
    DupLine(Index, usize),
    DeleteLine(Index),
    SwapLines(Index, Index),
    CopyRange(Index, usize, Index),
    Truncate(Index),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        2 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::SetByte(i, b)),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(i, v)| Mutation::Insert(i, v)),
        3 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Mutation::InsertToken(i, t)),
        1 => (any::<Index>(), any::<Index>(), prop_oneof![1usize..64, 64usize..6000])
            .prop_map(|(i, t, n)| Mutation::Repeat(i, t, n)),
        2 => (any::<Index>(), 1usize..64).prop_map(|(i, n)| Mutation::Delete(i, n)),
        4 => (any::<Index>(), any::<Index>()).prop_map(|(i, v)| Mutation::Number(i, v)),
        3 => (any::<Index>(), any::<Index>(), any::<Index>())
            .prop_map(|(k, i, v)| Mutation::KeyNumber(k, i, v)),
        2 => (any::<Index>(), 1usize..40).prop_map(|(i, n)| Mutation::DupLine(i, n)),
        1 => any::<Index>().prop_map(Mutation::DeleteLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => (any::<Index>(), 1usize..4000, any::<Index>())
            .prop_map(|(f, n, t)| Mutation::CopyRange(f, n, t)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
    ]
}

/// Byte ranges of the number-like tokens of `s`.
fn numbers(s: &[u8]) -> Vec<(usize, usize)> {
    let num = |b: u8| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E');
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let starts = (s[i].is_ascii_digit() || s[i] == b'-' || s[i] == b'.')
            && (i == 0 || !s[i - 1].is_ascii_alphanumeric() && s[i - 1] != b'_');
        if starts {
            let j = i + s[i..].iter().take_while(|&&b| num(b)).count();
            if s[i..j].iter().any(u8::is_ascii_digit) {
                out.push((i, j));
            }
            i = j.max(i + 1);
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the lines of `s`, newlines included.
fn lines(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in s.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < s.len() {
        out.push((start, s.len()));
    }
    out
}

fn apply(buf: &mut Vec<u8>, m: &Mutation, dict: &Dict) {
    let tokens = dict.tokens;
    let at = |i: &Index, len: usize| i.index(len + 1);
    match m {
        Mutation::Flip(i, bit) if !buf.is_empty() => {
            let k = i.index(buf.len());
            buf[k] ^= 1 << bit;
        }
        Mutation::SetByte(i, b) if !buf.is_empty() => {
            let k = i.index(buf.len());
            buf[k] = *b;
        }
        Mutation::Insert(i, v) => {
            let k = at(i, buf.len());
            buf.splice(k..k, v.iter().copied());
        }
        Mutation::InsertToken(i, t) => {
            let k = at(i, buf.len());
            let tok = tokens[t.index(tokens.len())].as_bytes();
            buf.splice(k..k, tok.iter().copied());
        }
        Mutation::Repeat(i, t, n) => {
            let k = at(i, buf.len());
            let tok = tokens[t.index(tokens.len())].as_bytes();
            let rep: Vec<u8> = tok.repeat(*n);
            buf.splice(k..k, rep);
        }
        Mutation::Delete(i, n) if !buf.is_empty() => {
            let k = i.index(buf.len());
            let e = (k + n).min(buf.len());
            buf.drain(k..e);
        }
        Mutation::Number(i, v) => {
            let nums = numbers(buf);
            if !nums.is_empty() {
                let (s, e) = nums[i.index(nums.len())];
                let val = EXTREMES[v.index(EXTREMES.len())].as_bytes();
                buf.splice(s..e, val.iter().copied());
            }
        }
        Mutation::KeyNumber(k, i, v) => {
            // A number on a line holding one of the format's keys (a frame
            // rate, a count, a window): where extreme values matter most.
            let key = dict.keys[k.index(dict.keys.len())].as_bytes();
            let hits: Vec<(usize, usize)> = lines(buf)
                .into_iter()
                .filter(|&(s, e)| buf[s..e].windows(key.len()).any(|w| w == key))
                .collect();
            if !hits.is_empty() {
                let (s, e) = hits[i.index(hits.len())];
                if let Some(&(ns, ne)) = numbers(&buf[s..e]).first() {
                    let val = EXTREMES[v.index(EXTREMES.len())].as_bytes();
                    buf.splice(s + ns..s + ne, val.iter().copied());
                }
            }
        }
        Mutation::DupLine(i, n) => {
            let ls = lines(buf);
            if !ls.is_empty() {
                let (s, e) = ls[i.index(ls.len())];
                let line = buf[s..e].to_vec();
                let rep = line.repeat(*n);
                buf.splice(e..e, rep);
            }
        }
        Mutation::DeleteLine(i) => {
            let ls = lines(buf);
            if !ls.is_empty() {
                let (s, e) = ls[i.index(ls.len())];
                buf.drain(s..e);
            }
        }
        Mutation::SwapLines(a, b) => {
            let ls = lines(buf);
            if ls.len() > 1 {
                let (x, y) = (a.index(ls.len()), b.index(ls.len()));
                let (x, y) = (x.min(y), x.max(y));
                if x != y {
                    let (xs, xe) = ls[x];
                    let (ys, ye) = ls[y];
                    let mut out = buf[..xs].to_vec();
                    out.extend_from_slice(&buf[ys..ye]);
                    out.extend_from_slice(&buf[xe..ys]);
                    out.extend_from_slice(&buf[xs..xe]);
                    out.extend_from_slice(&buf[ye..]);
                    *buf = out;
                }
            }
        }
        Mutation::CopyRange(f, n, t) if !buf.is_empty() => {
            let s = f.index(buf.len());
            let e = (s + n).min(buf.len());
            let piece = buf[s..e].to_vec();
            let k = at(t, buf.len());
            buf.splice(k..k, piece);
        }
        Mutation::Truncate(i) => {
            let k = i.index(buf.len() + 1);
            buf.truncate(k);
        }
        _ => {}
    }
}

/// A seed (chosen by index) with 1–8 mutations applied (mostly 1 or 2, so
/// that many inputs are still accepted and reach what follows the reader).
fn mutated(seeds: &'static [Vec<u8>], dict: &'static Dict) -> impl Strategy<Value = Vec<u8>> {
    (
        any::<Index>(),
        prop_oneof![
            3 => prop::collection::vec(mutation(), 1..3),
            1 => prop::collection::vec(mutation(), 3..9),
        ],
    )
        .prop_map(move |(s, ms)| {
            let mut buf = seeds[s.index(seeds.len())].clone();
            for m in &ms {
                apply(&mut buf, m, dict);
            }
            buf
        })
}

fn cases() -> u32 {
    std::env::var("RELMO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// Runs `check` on `cases()` mutated inputs and prints the figures.
fn fuzz(
    reader: &'static str,
    seeds: &'static [Vec<u8>],
    dict: &'static Dict,
    check: impl Fn(&[u8]) -> Result<bool, TestCaseError>,
) {
    let n = cases();
    let mut runner = TestRunner::new(Config {
        cases: n,
        failure_persistence: None,
        max_shrink_iters: 4096,
        ..Config::default()
    });
    // Every seed itself is read and accepted.
    for s in seeds {
        let accepted = check(s).unwrap_or_else(|e| panic!("{reader}: a seed fails: {e}"));
        assert!(accepted, "{reader}: a seed is refused");
    }
    let t0 = Instant::now();
    let stats = Mutex::new((0usize, 0usize, 0usize));
    let result = runner.run(&mutated(seeds, dict), |input| {
        let r = check(&input);
        let mut s = stats.lock().unwrap();
        s.0 += 1;
        s.1 += input.len();
        s.2 += usize::from(matches!(r, Ok(true)));
        r.map(|_| ())
    });
    let (count, bytes, accepted) = *stats.lock().unwrap();
    eprintln!(
        "fuzz_readers: {reader}: {count} inputs ({} KB on average, {accepted} accepted) in {:.1} s",
        bytes / count.max(1) / 1024,
        t0.elapsed().as_secs_f64()
    );
    if let Err(e) = result {
        panic!("{reader}: {e}");
    }
}

// ---- Where errors must point. ----

/// A mocap parse error: `file:line: …`, the line within the input.
fn located(e: &ParseError, file: &str, input: &[u8]) -> Result<(), TestCaseError> {
    let msg = e.to_string();
    let n_lines = lines(input).len().max(1);
    prop_assert!(
        e.line >= 1 && e.line <= n_lines + 1,
        "no line (or line {} of {n_lines}): {msg}",
        e.line
    );
    prop_assert!(
        msg.starts_with(&format!("{file}:{}: ", e.line)),
        "does not start with {file}:{}: {msg}",
        e.line
    );
    Ok(())
}

// ---- Seeds. ----

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(common::fixture(name)).unwrap()
}

fn stick_motion() -> &'static Motion {
    static M: OnceLock<Motion> = OnceLock::new();
    M.get_or_init(|| {
        io::load_files(
            &common::fixture("stick.amc"),
            Some(&common::fixture("stick.asf")),
            &LoadOptions::default(),
        )
        .unwrap()
        .value
    })
}

fn stick_skeleton() -> Arc<Skeleton> {
    stick_motion().skeleton_arc().clone()
}

fn stick_bvh_map() -> &'static JointMap {
    static M: OnceLock<JointMap> = OnceLock::new();
    M.get_or_init(|| {
        let text = String::from_utf8(fixture("stick-bvh.jointmap.toml")).unwrap();
        JointMap::parse(&text, "stick-bvh.jointmap.toml").unwrap()
    })
}

/// Features of a motion the readers accepted: forward kinematics, the
/// standard joints (when the map finds them) and Table 1.
/// Without the standard joints, the features are computed on still points
/// at the motion's rate (what depends on the rate, e.g. the velocity
/// windows, is what a reader must keep sane).
fn use_motion(m: &Motion, map: Option<&JointMap>) {
    let _ = m.trajectories();
    let st = standard_trajectories(m, map).unwrap_or_else(|_| {
        StandardTrajectories::from_frames(m.fps(), &vec![[[0.0; 3]; 22]; m.n_frames()])
    });
    let f = FeatureSet::standard().compute(&st);
    assert_eq!(f.n_frames(), m.n_frames());
}

const BVH_SMALL: &str = "HIERARCHY\nROOT Hips {\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT Leg { OFFSET 0 -1 0 CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site { OFFSET 0 -1 0 }\n }\n}\nMOTION\nFrames: 3\nFrame Time: 0.0083333\n0 1 0 0 0 0\n10 20 30\n0 1 0 5 5 5 1 2\n3\n0 1 0 0 0 0 0 0 0\n";

const BVH_TOKENS: &[&str] = &[
    "{",
    "}",
    "{ }",
    "ROOT a",
    "JOINT j",
    "End Site",
    "OFFSET 0 0 0",
    "OFFSET",
    "CHANNELS 3",
    "CHANNELS 6",
    "CHANNELS",
    "Xposition",
    "Zrotation",
    "MOTION",
    "Frames:",
    "Frames: 1000000000000",
    "Frame Time:",
    "Frame Time: 1e-300",
    "HIERARCHY",
    "\n",
    "\r\n",
    " ",
    "\t",
    "\0",
    "\r",
    "#",
    ":",
    "JOINT j {",
    "End Site {",
    "}\n",
    "1e300 ",
    "nan ",
    "\u{feff}",
    "é",
];

const ASF_TOKENS: &[&str] = &[
    ":units",
    ":root",
    ":bonedata",
    ":hierarchy",
    ":name",
    ":version",
    ":skin",
    ":documentation",
    "begin",
    "end",
    "begin\n",
    "end\n",
    "name",
    "name b",
    "id",
    "direction",
    "direction 0 1 0",
    "length",
    "length 1e300",
    "axis",
    "axis 0 0 0 XYZ",
    "XYZ",
    "ZYX",
    "XXY",
    "dof",
    "dof rx ry rz",
    "dof l",
    "rx",
    "ry",
    "tx",
    "l",
    "limits",
    "(",
    ")",
    "(-inf inf)",
    "(1 2)",
    "order",
    "order TX TY TZ RX RY RZ",
    "position",
    "orientation",
    "angle rad",
    "angle deg",
    "mass",
    "root",
    "lfemur",
    "ltibia",
    "root lfemur",
    "lfemur ltibia",
    "\n",
    "\r\n",
    " ",
    "\t",
    "\0",
    "#",
    "\u{feff}",
];

const AMC_TOKENS: &[&str] = &[
    ":FULLY-SPECIFIED",
    ":DEGREES",
    ":RADIANS",
    ":SAMPLES-PER-SECOND",
    ":SAMPLES-PER-SECOND 1e300",
    ":SAMPLES-PER-SECOND 5e8",
    ":",
    "root",
    "root 0 0 0 0 0 0",
    "lfemur",
    "ltibia 50",
    "LTIBIA",
    "1",
    "13",
    "0",
    "99999999999999999999",
    "4294967296",
    "\n",
    "\r\n",
    " ",
    "\t",
    "\0",
    "#",
    "\n1\n",
    "-",
    "\u{feff}",
];

const TOML_TOKENS: &[&str] = &[
    "[",
    "]",
    "[[feature]]",
    "[[feature]]\n",
    "[joints]",
    "=",
    "\"",
    "'",
    "'''",
    "\"\"\"",
    "{",
    "}",
    ",",
    "\n",
    "#",
    "id = 1",
    "id",
    "kind",
    "kind = \"move\"",
    "kind = \"fast\"",
    "window_ms",
    "window_ms = 1e300",
    "window_ms = 1e9",
    "joints",
    "threshold",
    "test = \"in\"",
    "on",
    "stay",
    "on = [1, 2]",
    "unit",
    "unit = \"hlL/s\"",
    "mirror",
    "mirror = 0",
    "sub_index",
    "plane",
    "point",
    "origin",
    "\"rwrist\"",
    "\"nosuch\"",
    "root",
    "= [",
    "[[",
    "]]",
    "inf",
    "nan",
    "1979-05-27",
    "true",
    "\\u0000",
    "\\",
    "\r\n",
    "\t",
    "\0",
    "\u{feff}",
    "é",
];

const JSON_TOKENS: &[&str] = &[
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "\"",
    "null",
    "true",
    "false",
    "1e999",
    "-1e999",
    "1e300",
    "\"fps\"",
    "\"fps\": 1e300",
    "\"matrix\"",
    "\"weights\"",
    "\"features\"",
    "\"name\"",
    "\"unit\"",
    "\"joints\"",
    "[[",
    "]]",
    "[0.5, 0.5]",
    "\"\\u0000\"",
    "\\",
    "\n",
    " ",
    "\0",
    "\u{feff}",
    "é",
    "{\"a\":",
    "99999999999999999999",
];

static BVH: Dict = Dict {
    tokens: BVH_TOKENS,
    keys: &["Frames", "Frame Time", "CHANNELS", "OFFSET"],
};
static ASF: Dict = Dict {
    tokens: ASF_TOKENS,
    keys: &[
        "length",
        "axis",
        "direction",
        "limits",
        "position",
        "orientation",
    ],
};
static AMC: Dict = Dict {
    tokens: AMC_TOKENS,
    keys: &[":SAMPLES-PER-SECOND", "root", "\n1"],
};
static FEATURE_SET: Dict = Dict {
    tokens: TOML_TOKENS,
    keys: &["window_ms", "id =", "on =", "stay =", "mirror"],
};
static TEMPLATE: Dict = Dict {
    tokens: JSON_TOKENS,
    keys: &["\"fps\"", "\"features\"", "\"weights\"", "\"matrix\""],
};

fn leak<T>(v: T) -> &'static T {
    Box::leak(Box::new(v))
}

/// A C3D error: a parse error `file: byte N: …` with N within the input, or
/// a marker-map error naming the file.
fn c3d_located(e: &relmo::mocap::Error, file: &str, input: &[u8]) -> Result<(), TestCaseError> {
    let msg = e.to_string();
    match e {
        relmo::mocap::Error::Parse(p) => {
            prop_assert_eq!(p.line, 0, "{}", msg);
            let rest = msg.strip_prefix(&format!("{file}: byte "));
            let at: Option<usize> = rest.and_then(|r| r.split(':').next()?.parse().ok());
            prop_assert!(
                at.is_some_and(|n| n <= input.len()),
                "no byte offset within the input: {}",
                msg
            );
        }
        relmo::mocap::Error::Format { .. } | relmo::mocap::Error::MissingMarkers { .. } => {
            prop_assert!(msg.starts_with(&format!("{file}: ")), "{}", msg);
        }
        _ => prop_assert!(false, "unexpected error kind: {}", msg),
    }
    Ok(())
}

const C3D_TOKENS: &[&str] = &[
    "POINT",
    "LABELS",
    "LABELS2",
    "SCALE",
    "RATE",
    "USED",
    "UNITS",
    "TRIAL",
    "ACTUAL_END_FIELD",
    "\u{ff}",
    "\u{7f}",
    "\0\0",
    "\u{ff}\u{ff}\u{ff}\u{7f}",
    "P",
    "LASI",
];

static C3D: Dict = Dict {
    tokens: C3D_TOKENS,
    keys: &["POINT"],
};

// ---- The readers. ----

#[test]
fn fuzz_c3d() {
    use relmo::mocap::c3d::write::{write_c3d, WriteOptions};
    use relmo::mocap::c3d::{MarkerMotion, Processor};
    use relmo::mocap::load::{load_c3d, C3dOptions, Source};
    let map = relmo::mocap::MarkerMap::by_name("plug-in-gait").unwrap();
    let labels: Vec<String> = map.markers().iter().map(|s| s.to_string()).collect();
    let mut m = MarkerMotion::new(100.0, labels, "mm", 12);
    for t in 0..m.n_frames() {
        for k in 0..m.n_markers() {
            let p = [
                k as f32 * 37.0 - 500.0,
                (k % 7) as f32 * 50.0 + t as f32,
                100.0 + k as f32 * 30.0,
            ];
            m.set(t, k, ((t + k) % 11 != 0).then_some(p));
        }
    }
    let seeds = leak(vec![
        write_c3d(&m, &WriteOptions::default()),
        write_c3d(
            &m,
            &WriteOptions {
                processor: Processor::Dec,
                integer_scale: Some(0.5),
                analog_per_frame: 6,
                ..WriteOptions::default()
            },
        ),
        write_c3d(
            &m,
            &WriteOptions {
                processor: Processor::Sgi,
                ..WriteOptions::default()
            },
        ),
    ]);
    let c3d = C3dOptions {
        marker_map: Some(map),
        ..C3dOptions::default()
    };
    fuzz("c3d", seeds, &C3D, |input| {
        guarded("c3d", input, || -> Result<bool, TestCaseError> {
            let src = Source {
                name: "fuzz.c3d",
                bytes: input,
            };
            match load_c3d(src, &LoadOptions::default(), &c3d) {
                Err(e) => c3d_located(&e, "fuzz.c3d", input).map(|()| false),
                Ok(j) => {
                    let f = FeatureSet::standard().compute(&j.value.trajectories);
                    prop_assert_eq!(f.n_frames(), j.value.trajectories.n_frames());
                    Ok(true)
                }
            }
        })?
    });
}

#[test]
fn fuzz_asf() {
    let seeds = leak(vec![fixture("stick.asf")]);
    let amc_bytes = fixture("stick.amc");
    fuzz("asf", seeds, &ASF, |input| {
        guarded("asf", input, || -> Result<bool, TestCaseError> {
            match asf::parse_asf(input, "fuzz.asf") {
                Err(e) => located(&e, "fuzz.asf", input).map(|()| false),
                Ok(p) => {
                    // The stick motion on whatever skeleton came out.
                    let skel = Arc::new(p.value);
                    match amc::parse_amc(&amc_bytes, "stick.amc", skel) {
                        Ok(m) => {
                            use_motion(&m.value, None);
                            Ok(true)
                        }
                        Err(e) => located(&e, "stick.amc", &amc_bytes).map(|()| true),
                    }
                }
            }
        })?
    });
}

#[test]
fn fuzz_amc() {
    let amc = fixture("stick.amc");
    let text = String::from_utf8(amc.clone()).unwrap();
    let with_rate = text.replacen(":DEGREES", ":DEGREES\n:SAMPLES-PER-SECOND 120", 1);
    let seeds = leak(vec![amc, with_rate.into_bytes()]);
    let skel = stick_skeleton();
    fuzz("amc", seeds, &AMC, |input| {
        guarded("amc", input, || -> Result<bool, TestCaseError> {
            match amc::parse_amc(input, "fuzz.amc", skel.clone()) {
                Err(e) => located(&e, "fuzz.amc", input).map(|()| false),
                Ok(m) => {
                    use_motion(&m.value, None);
                    Ok(true)
                }
            }
        })?
    });
}

#[test]
fn fuzz_bvh() {
    let stick = bvh::write_bvh(stick_motion()).unwrap().into_bytes();
    let seeds = leak(vec![stick, BVH_SMALL.as_bytes().to_vec()]);
    let map = stick_bvh_map();
    fuzz("bvh", seeds, &BVH, |input| {
        guarded("bvh", input, || -> Result<bool, TestCaseError> {
            match bvh::parse_bvh(input, "fuzz.bvh", None) {
                Err(e) => located(&e, "fuzz.bvh", input).map(|()| false),
                Ok(m) => {
                    use_motion(&m.value, Some(map));
                    Ok(true)
                }
            }
        })?
    });
}

#[test]
fn fuzz_feature_set_toml() {
    let table1 = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/features/table1.toml"),
    )
    .unwrap();
    let seeds = leak(vec![table1]);
    let st = standard_trajectories(stick_motion(), None).unwrap();
    fuzz("feature-set", seeds, &FEATURE_SET, |input| {
        guarded("feature-set", input, || -> Result<bool, TestCaseError> {
            let text = String::from_utf8_lossy(input);
            match FeatureSet::from_toml(&text) {
                Err(e) => {
                    // The reader takes no file name: a syntax error names
                    // its line, the others the feature (or the id) at fault.
                    let msg = e.to_string();
                    let ok = match e {
                        relmo::features::FeatureSetError::Syntax(_) => msg.contains("line"),
                        _ => msg.starts_with("feature "),
                    };
                    prop_assert!(ok, "unlocated feature-set error: {msg}");
                    Ok(false)
                }
                Ok(set) => {
                    let f = set.compute(&st);
                    prop_assert_eq!(f.n_frames(), st.n_frames());
                    Ok(true)
                }
            }
        })?
    });
}

#[test]
fn fuzz_template_json() {
    let st = standard_trajectories(stick_motion(), None).unwrap();
    let a = FeatureSet::standard().compute(&st);
    let b = FeatureSet::standard().compute(&st.slice_frames(2, st.n_frames()));
    let (t, _) = learn_template("stick", &[a, b], &LearnOptions::default()).unwrap();
    let seeds = leak(vec![t.to_json_string().into_bytes()]);
    fuzz("template", seeds, &TEMPLATE, |input| {
        guarded("template", input, || -> Result<bool, TestCaseError> {
            let text = String::from_utf8_lossy(input);
            match MotionTemplate::from_json_str(&text) {
                Err(e) => {
                    // No file name either: syntax errors name line and column.
                    let msg = e.to_string();
                    let ok = match e {
                        relmo::templates::TemplateError::Json(_) => msg.contains("line"),
                        _ => msg.starts_with("template: "),
                    };
                    prop_assert!(ok, "unlocated template error: {msg}");
                    Ok(false)
                }
                Ok(t) => {
                    let q = t.quantize(0.1);
                    prop_assert_eq!(q.len(), t.len());
                    let back = MotionTemplate::from_json_str(&t.to_json_string());
                    prop_assert!(back.is_ok(), "{:?}", back.err());
                    Ok(true)
                }
            }
        })?
    });
}

#[test]
fn fuzz_joint_map() {
    let toml_text = fixture("stick-bvh.jointmap.toml");
    let table: toml::Table = toml::from_str(std::str::from_utf8(&toml_text).unwrap()).unwrap();
    let json_text = serde_json::to_string_pretty(&table).unwrap().into_bytes();
    let seeds = leak(vec![toml_text, json_text]);
    let stick_bvh = bvh::parse_bvh(
        bvh::write_bvh(stick_motion()).unwrap().as_bytes(),
        "stick.bvh",
        None,
    )
    .unwrap()
    .value;
    let dict = leak(Dict {
        tokens: leak([TOML_TOKENS, JSON_TOKENS].concat()).as_slice(),
        keys: &["unit", "root", "\"", "="],
    });
    fuzz("joint-map", seeds, dict, |input| {
        guarded("joint-map", input, || -> Result<bool, TestCaseError> {
            let text = String::from_utf8_lossy(input);
            match JointMap::parse(&text, "fuzz.map") {
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(
                        msg.starts_with("fuzz.map: joint map: ") && msg.contains("line"),
                        "unlocated joint-map error: {msg}"
                    );
                    Ok(false)
                }
                Ok(map) => {
                    use_motion(&stick_bvh, Some(&map));
                    Ok(true)
                }
            }
        })?
    });
}

// ---- The harness itself. ----

#[test]
fn the_harness_finds_numbers_and_lines() {
    assert_eq!(
        numbers(b"a 1.5 -2e3 x9 .5 - 7"),
        vec![(2, 5), (6, 10), (14, 16), (19, 20)]
    );
    assert_eq!(lines(b"one\ntwo\nthree"), vec![(0, 4), (4, 8), (8, 13)]);
    assert!(mem_bound(0) > 0 && cases() > 0);
}
