//! `relmo features`: the relational features of a motion as CSV
//! (issue 3, item 7) and `relmo learn-threshold` (item 6, algorithms.md
//! §8). The features benchmark is `relmo-bench features` (`bench/`).
//!
//! ```text
//! relmo features [--skeleton S.asf] MOTION [--rate native|30] [--raw] [--feature-set FILE]
//! relmo learn-threshold --feature 17 --positive CLIP[@ASF][:FROM-TO]… --negative CLIP…
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::MotionInput;
use crate::features::learn::{learn_threshold, Side};
use crate::features::{BodyUnits, FeatureSet, Test};
use crate::mocap::StandardTrajectories;

/// Output frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Rate {
    /// The file's own rate (features are always computed at this rate).
    Native,
    /// Decimated to 30 Hz after hysteresis: every k-th frame, k = round(fs/30) (§5).
    #[value(name = "30")]
    Hz30,
}

/// Arguments of `relmo features`.
#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The motion (and its skeleton, joint map, rate and unit overrides).
    #[command(flatten)]
    pub input: MotionInput,
    /// Output rate; with 30 the frame column counts 30 Hz rows.
    #[arg(long, value_enum, default_value = "native")]
    pub rate: Rate,
    /// Print the real-valued quantity behind each feature instead of 0/1
    /// (metres, degrees, metres per second; before thresholds and hysteresis).
    #[arg(long)]
    pub raw: bool,
    /// A feature set in the TOML format of `relmo::features::set` (default: Table 1).
    #[arg(long)]
    pub feature_set: Option<PathBuf>,
}

/// Arguments of `relmo learn-threshold` (a separate subcommand: clap cannot mix
/// it with the required MOTION positional of `relmo features`).
#[derive(Debug, clap::Args)]
pub struct LearnThresholdArgs {
    /// The feature whose quantity to threshold (its id in the set, Table 1 numbering).
    #[arg(long)]
    pub feature: u8,
    /// Clips where the feature should be on: `MOTION[@SKELETON.asf][:FROM-TO]`
    /// (frames 0-based, inclusive, native rate).
    #[arg(long, required = true, num_args = 1..)]
    pub positive: Vec<String>,
    /// Clips where the feature should be off, same syntax.
    #[arg(long, required = true, num_args = 1..)]
    pub negative: Vec<String>,
    /// The ASF skeleton for AMC clips that do not name one with `@`.
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// Frame rate for AMC clips (default: the file's, else 120).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Hysteresis margin as a fraction of the threshold.
    #[arg(long, default_value_t = 0.2)]
    pub margin: f64,
    /// A feature set in TOML (default: Table 1).
    #[arg(long)]
    pub feature_set: Option<PathBuf>,
}

fn load_feature_set(path: Option<&Path>) -> anyhow::Result<std::borrow::Cow<'static, FeatureSet>> {
    Ok(match path {
        None => std::borrow::Cow::Borrowed(FeatureSet::standard()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            std::borrow::Cow::Owned(
                FeatureSet::from_toml(&text).with_context(|| format!("{}", p.display()))?,
            )
        }
    })
}

/// Runs `relmo features`: prints the features of one motion as CSV `frame,F1,…` to stdout.
pub fn run(args: &FeaturesArgs) -> anyhow::Result<()> {
    let set = load_feature_set(args.feature_set.as_deref())?;
    let traj = args.input.load_standard()?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    write_csv(&set, &traj, args.rate, args.raw, &mut out)?;
    out.flush()?;
    Ok(())
}

/// Writes the CSV of `relmo features` for `traj` to `out`: header `frame,F<id>…`
/// in id order, one row per frame (per 30 Hz row with [`Rate::Hz30`]).
pub fn write_csv(
    set: &FeatureSet,
    traj: &StandardTrajectories,
    rate: Rate,
    raw: bool,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let ids: Vec<u8> = set.features().iter().map(|f| f.id).collect();
    write!(out, "frame")?;
    for id in &ids {
        write!(out, ",F{id}")?;
    }
    writeln!(out)?;
    let step = match rate {
        Rate::Native => 1,
        Rate::Hz30 => {
            let k = (traj.fps() / 30.0).round();
            if k.is_finite() && k >= 1.0 {
                k as usize
            } else {
                1
            }
        }
    };
    if raw {
        let r = set.compute_raw(traj);
        let cols: Vec<&[f64]> = ids.iter().map(|&id| r.column(id).unwrap_or(&[])).collect();
        for (row, t) in (0..r.n_frames()).step_by(step).enumerate() {
            write!(out, "{row}")?;
            for c in &cols {
                write!(out, ",{}", c[t])?;
            }
            writeln!(out)?;
        }
    } else {
        let m = set.compute(traj);
        let m = if step > 1 { m.decimate_to(30.0) } else { m };
        let mut line = String::with_capacity(8 + 2 * ids.len());
        for (t, bits) in m.iter().enumerate() {
            line.clear();
            line.push_str(&t.to_string());
            for id in &ids {
                line.push_str(if bits & (1 << (id - 1)) != 0 {
                    ",1"
                } else {
                    ",0"
                });
            }
            line.push('\n');
            out.write_all(line.as_bytes())?;
        }
    }
    Ok(())
}

/// A clip argument `MOTION[@SKELETON][:FROM-TO]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipSpec {
    /// The motion file.
    pub motion: PathBuf,
    /// Its ASF skeleton, if named.
    pub skeleton: Option<PathBuf>,
    /// Inclusive 0-based frame range, if given.
    pub frames: Option<(usize, usize)>,
}

impl ClipSpec {
    /// Parses `MOTION[@SKELETON][:FROM-TO]`.
    pub fn parse(spec: &str) -> anyhow::Result<ClipSpec> {
        let (rest, frames) = match spec.rsplit_once(':') {
            Some((head, range))
                if range.contains('-') && range.chars().all(|c| c.is_ascii_digit() || c == '-') =>
            {
                let (a, b) = range.split_once('-').unwrap_or((range, range));
                let (a, b): (usize, usize) = (
                    a.parse()
                        .with_context(|| format!("clip {spec}: bad frame range {range}"))?,
                    b.parse()
                        .with_context(|| format!("clip {spec}: bad frame range {range}"))?,
                );
                if a > b {
                    bail!("clip {spec}: frame range {range} is empty");
                }
                (head, Some((a, b)))
            }
            _ => (spec, None),
        };
        let (motion, skeleton) = match rest.split_once('@') {
            Some((m, s)) => (PathBuf::from(m), Some(PathBuf::from(s))),
            None => (PathBuf::from(rest), None),
        };
        Ok(ClipSpec {
            motion,
            skeleton,
            frames,
        })
    }
}

/// The feature's quantity over the frames of `spec`, divided by the clip's
/// own body unit (so clips of different actors can be pooled).
fn clip_values(
    set: &FeatureSet,
    id: u8,
    spec: &str,
    default_skeleton: Option<&Path>,
    fps: Option<f64>,
) -> anyhow::Result<Vec<f64>> {
    let clip = ClipSpec::parse(spec)?;
    let skeleton = clip.skeleton.as_deref().or(default_skeleton);
    let opts = crate::mocap::LoadOptions {
        fps,
        ..Default::default()
    };
    let traj = crate::mocap::io::load_standard_with(&clip.motion, skeleton, &opts)
        .with_context(|| format!("clip {spec}"))?;
    let def = set
        .feature(id)
        .with_context(|| format!("feature {id} is not in the set"))?;
    let raw = set.compute_raw(&traj);
    let col = raw.column(id).unwrap_or(&[]);
    let scale = def.unit.scale(&BodyUnits::measure(&traj));
    let (from, to) = clip.frames.unwrap_or((0, col.len().saturating_sub(1)));
    if from >= col.len() {
        bail!(
            "clip {spec}: frame {from} is beyond its {} frames",
            col.len()
        );
    }
    Ok(col[from..=to.min(col.len() - 1)]
        .iter()
        .map(|v| v / scale)
        .collect())
}

/// Runs `relmo learn-threshold`: prints the best separating threshold
/// and a proposed on/stay pair in the feature's unit.
pub fn run_learn_threshold(args: &LearnThresholdArgs) -> anyhow::Result<()> {
    let set = load_feature_set(args.feature_set.as_deref())?;
    let def = set
        .feature(args.feature)
        .with_context(|| format!("feature {} is not in the set", args.feature))?;
    let collect = |specs: &[String]| -> anyhow::Result<Vec<f64>> {
        let mut all = Vec::new();
        for s in specs {
            all.extend(clip_values(
                &set,
                args.feature,
                s,
                args.skeleton.as_deref(),
                args.fps,
            )?);
        }
        Ok(all)
    };
    let pos = collect(&args.positive)?;
    let neg = collect(&args.negative)?;
    let Some(l) = learn_threshold(&pos, &neg, args.margin) else {
        bail!(
            "feature {}: no finite values among the positive or negative frames",
            args.feature
        );
    };
    let op = if l.side == Side::Above { ">=" } else { "<=" };
    let current = describe(def.on, def.stay);
    outln!(
        "feature {} ({}), kind {}, unit {}: {} positive and {} negative frames",
        def.id,
        def.name,
        def.kind,
        def.unit,
        pos.len(),
        neg.len()
    );
    outln!(
        "best threshold {:.6} {} (positive {} it): balanced accuracy {:.4}, true-positive rate {:.4}, true-negative rate {:.4}",
        l.threshold,
        def.unit,
        if l.side == Side::Above { "above" } else { "below" },
        l.balanced_accuracy,
        l.true_positive_rate,
        l.true_negative_rate
    );
    outln!("current: {current}");
    outln!(
        "proposed (our design, margin {}): test = \"{op}\"\non = {:.6}\nstay = {:.6}\nunit = \"{}\"",
        args.margin, l.on, l.stay, def.unit
    );
    Ok(())
}

fn describe(on: Test, stay: Test) -> String {
    let one = |t: Test| match t {
        Test::Gt(x) => format!("> {x}"),
        Test::Ge(x) => format!(">= {x}"),
        Test::Lt(x) => format!("< {x}"),
        Test::Le(x) => format!("<= {x}"),
        Test::Within(a, b) => format!("in [{a}, {b}]"),
    };
    format!("on {}, stay {}", one(on), one(stay))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_specs() {
        let c = ClipSpec::parse("a/b.amc@a/s.asf:10-20").unwrap();
        assert_eq!(c.motion, PathBuf::from("a/b.amc"));
        assert_eq!(c.skeleton, Some(PathBuf::from("a/s.asf")));
        assert_eq!(c.frames, Some((10, 20)));
        let c = ClipSpec::parse("walk.bvh").unwrap();
        assert_eq!((c.skeleton, c.frames), (None, None));
        assert!(ClipSpec::parse("x.bvh:20-10").is_err());
    }

    #[test]
    fn csv_header_and_rows() {
        let frame = [[0.0f32; 3]; 22];
        let traj = StandardTrajectories::from_frames(120.0, &vec![frame; 9]);
        let mut out = Vec::new();
        write_csv(FeatureSet::standard(), &traj, Rate::Hz30, false, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].starts_with("frame,F1,F2,") && lines[0].ends_with(",F39"));
        assert_eq!(lines.len(), 1 + 3, "rows 0, 4, 8");
        assert_eq!(lines[1].split(',').count(), 40);
    }

    #[derive(clap::Parser)]
    struct Wrapper {
        #[command(subcommand)]
        cmd: WrapperCmd,
    }
    #[derive(clap::Subcommand)]
    enum WrapperCmd {
        Features(FeaturesArgs),
        LearnThreshold(LearnThresholdArgs),
    }

    #[test]
    fn command_line_shapes() {
        use clap::Parser;
        let w = Wrapper::try_parse_from([
            "relmo", "features", "m.amc", "-s", "s.asf", "--rate", "30", "--raw",
        ])
        .unwrap();
        let WrapperCmd::Features(a) = w.cmd else {
            panic!("features")
        };
        assert!(a.raw && a.rate == Rate::Hz30);
        let w = Wrapper::try_parse_from([
            "relmo",
            "learn-threshold",
            "--feature",
            "17",
            "--positive",
            "a.amc:1-5",
            "b.amc",
            "--negative",
            "c.amc",
        ])
        .unwrap();
        let WrapperCmd::LearnThreshold(l) = w.cmd else {
            panic!("learn-threshold")
        };
        assert_eq!((l.feature, l.positive.len(), l.negative.len()), (17, 2, 1));
    }
}
