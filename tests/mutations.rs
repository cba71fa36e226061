//! Robustness: thousands of mutated files (truncated, bytes flipped, lines
//! deleted or duplicated, garbage inserted) never panic the parsers or
//! forward kinematics; each gives either a motion or a typed error.
//! Runs on the repo's fixtures always, and on the shared corpus when present.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use relmo::mocap::load::{load_motion, standard_trajectories, LoadOptions, Source};

/// SplitMix64: a small deterministic generator, so failures reproduce.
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
}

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

/// One random mutation of `b`, and its description.
fn mutate(b: &[u8], rng: &mut Rng) -> (Vec<u8>, String) {
    let mut v = b.to_vec();
    let lines = line_spans(b);
    match rng.below(7) {
        0 => {
            let at = rng.below(v.len() + 1);
            v.truncate(at);
            (v, format!("truncate at {at}"))
        }
        1 => {
            let n = 1 + rng.below(8);
            let mut d = String::from("flip");
            for _ in 0..n {
                let at = rng.below(v.len());
                let val = rng.next() as u8;
                if let Some(x) = v.get_mut(at) {
                    *x = val;
                }
                d += &format!(" {at}={val}");
            }
            (v, d)
        }
        2 | 3 => {
            let (s, e) = lines[rng.below(lines.len())];
            v.drain(s..e);
            (v, format!("delete line at {s}"))
        }
        4 => {
            let (s, e) = lines[rng.below(lines.len())];
            let copy = v[s..e].to_vec();
            v.splice(e..e, copy);
            (v, format!("duplicate line at {s}"))
        }
        5 => {
            let at = rng.below(v.len() + 1);
            let junk: &[&[u8]] = &[
                b" 1e308",
                b" nan",
                b"-",
                b"\n",
                b"{",
                b"}",
                b" 99999999999999999999",
                b"\xff\xfe",
                b" inf",
                b"\r",
                b" 0 0 0",
            ];
            let j = junk[rng.below(junk.len())];
            v.splice(at..at, j.iter().copied());
            (
                v,
                format!("insert {:?} at {at}", String::from_utf8_lossy(j)),
            )
        }
        _ => {
            // Swap two lines.
            let a = lines[rng.below(lines.len())];
            let b2 = lines[rng.below(lines.len())];
            let (x, y) = if a.0 <= b2.0 { (a, b2) } else { (b2, a) };
            if x.1 > y.0 {
                return (v, "no-op swap".into());
            }
            let mut out = Vec::with_capacity(v.len());
            out.extend_from_slice(&v[..x.0]);
            out.extend_from_slice(&v[y.0..y.1]);
            out.extend_from_slice(&v[x.1..y.0]);
            out.extend_from_slice(&v[x.0..x.1]);
            out.extend_from_slice(&v[y.1..]);
            (out, format!("swap lines at {} and {}", x.0, y.0))
        }
    }
}

/// Parses and runs FK; returns true for a motion, false for an error. Panics propagate.
fn try_load(motion: (&str, &[u8]), skeleton: Option<(&str, &[u8])>) -> bool {
    let r = load_motion(
        Source {
            name: motion.0,
            bytes: motion.1,
        },
        skeleton.map(|(n, b)| Source { name: n, bytes: b }),
        &LoadOptions::default(),
    );
    match r {
        Ok(p) => {
            let tr = p.value.trajectories();
            assert_eq!(tr.n_frames(), p.value.n_frames());
            // Standard joints may be missing after a mutation: that must be an error, not a panic.
            let _ = standard_trajectories(&p.value, None);
            true
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            false
        }
    }
}

/// A named file and its bytes.
type Named = (String, Vec<u8>);

/// A motion file and, for AMC, its skeleton.
type Pair = (String, Vec<u8>, Option<Named>);

/// Mutates each (motion, skeleton) pair `n` times (the motion, or the skeleton
/// for AMC on every third round) and checks that nothing panics.
fn run(pairs: &[Pair], n: usize, seed: u64) -> (usize, usize) {
    let mut rng = Rng(seed);
    let (mut ok, mut err) = (0, 0);
    for round in 0..n {
        let (mname, mbytes, skel) = &pairs[round % pairs.len()];
        let mutate_skel = skel.is_some() && round % 3 == 2;
        let (desc, res) = if mutate_skel {
            let (sname, sbytes) = skel.as_ref().unwrap();
            let (mutated, desc) = mutate(sbytes, &mut rng);
            let r = catch_unwind(AssertUnwindSafe(|| {
                try_load((mname, mbytes), Some((sname, &mutated)))
            }));
            (format!("{sname}: {desc}"), r)
        } else {
            let (mutated, desc) = mutate(mbytes, &mut rng);
            let s = skel.as_ref().map(|(n, b)| (n.as_str(), b.as_slice()));
            let r = catch_unwind(AssertUnwindSafe(|| try_load((mname, &mutated), s)));
            (format!("{mname}: {desc}"), r)
        };
        match res {
            Ok(true) => ok += 1,
            Ok(false) => err += 1,
            Err(_) => panic!("round {round} (seed {seed}) panicked: {desc}"),
        }
    }
    (ok, err)
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

#[test]
fn mutated_fixtures_never_panic() {
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let asf = ("stick.asf".to_string(), read(&fx.join("stick.asf")));
    let amc = read(&fx.join("stick.amc"));
    let m = load_motion(
        Source {
            name: "stick.amc",
            bytes: &amc,
        },
        Some(Source {
            name: "stick.asf",
            bytes: &asf.1,
        }),
        &LoadOptions::default(),
    )
    .unwrap()
    .value;
    let bvh = relmo::mocap::bvh::write_bvh(&m).unwrap().into_bytes();
    let pairs = vec![
        ("stick.amc".to_string(), amc, Some(asf)),
        ("stick.bvh".to_string(), bvh, None),
    ];
    let (ok, err) = run(&pairs, 3000, 0x5eed);
    // Both outcomes occur: mutations that keep a valid file, and ones that break it.
    assert!(ok > 100 && err > 100, "ok {ok}, err {err}");
}

#[test]
fn mutated_real_files_never_panic() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mut rows = common::motions(&data);
    // The smallest files of each format keep the run short; every subject's ASF is in.
    rows.sort_by_key(|r| std::fs::metadata(&r.path).unwrap().len());
    let mut pairs = Vec::new();
    let mut seen_skel = std::collections::HashSet::new();
    for r in &rows {
        let fresh_skel = r
            .skeleton
            .as_ref()
            .is_some_and(|s| seen_skel.insert(s.clone()));
        if pairs.len() < 12 || fresh_skel {
            let skel = r
                .skeleton
                .as_ref()
                .map(|s| (s.display().to_string(), read(s)));
            pairs.push((r.path.display().to_string(), read(&r.path), skel));
        }
    }
    assert!(pairs.iter().any(|p| p.2.is_none()) && pairs.iter().any(|p| p.2.is_some()));
    let (ok, err) = run(&pairs, 4000, 0xc0ffee);
    assert!(ok > 100 && err > 100, "ok {ok}, err {err}");
}
