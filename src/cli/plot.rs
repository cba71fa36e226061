//! `relmo plot …`: pictures of features, templates, Δ curves and query hits
//! ([`crate::render`]); PNG or SVG by the extension of `--out`.
//!
//! ```text
//! relmo plot features [--skeleton S.asf] MOTION [--rate native|30] [--from F --to F] --out F.png
//! relmo plot template T.mt.json [--delta 0.1] --out T.svg
//! relmo plot annotate [--skeleton S.asf] MOTION --templates DIR_OR_FILE… [--tau 0.1] --out A.png
//! relmo plot hits HITS.json [--index DIR | --fps F] --out H.png
//! ```

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde_json::Value;

use super::MotionInput;
use crate::features::FeatureSet;
use crate::render::{self, CurveChart, ImageFormat, TimelineHit, TimelineRow};
use crate::templates::annotate::annotate;
use crate::templates::{HitParams, Matcher, MotionTemplate, DEFAULT_DELTA, TEMPLATE_FPS};

/// `relmo plot …`.
#[derive(Debug, clap::Subcommand)]
pub enum PlotCommand {
    /// A motion's feature matrix: features × time, black = on, grouped by sub-index.
    Features(FeaturesArgs),
    /// A motion template: real values in grey beside the quantised MT (the paper's Fig. 21).
    Template(TemplateArgs),
    /// Δ curves of class MTs over a motion with τ and the hits (the paper's Fig. 23).
    Annotate(AnnotateArgs),
    /// Query hits on a timeline, from the JSON printed by `relmo query` or answered by `POST /v1/queries`.
    Hits(HitsArgs),
}

/// Output options of every `relmo plot` command.
#[derive(Debug, Clone, clap::Args)]
pub struct OutArgs {
    /// Output file: `.png` or `.svg`.
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    /// Width in pixels (400–4000); the height follows from the content.
    #[arg(long, default_value_t = 1000)]
    pub width: u32,
    /// Title line (default: one describing the picture).
    #[arg(long)]
    pub title: Option<String>,
}

/// Arguments of `relmo plot features`.
#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The motion.
    #[command(flatten)]
    pub input: MotionInput,
    /// `native` (the file's rate) or `30` (the matrix of the index and templates).
    #[arg(long, default_value = "native")]
    pub rate: String,
    /// First native frame shown (default 0).
    #[arg(long)]
    pub from: Option<usize>,
    /// Last native frame shown, inclusive (default: the last).
    #[arg(long)]
    pub to: Option<usize>,
    /// Output.
    #[command(flatten)]
    pub out: OutArgs,
}

/// Arguments of `relmo plot template`.
#[derive(Debug, clap::Args)]
pub struct TemplateArgs {
    /// The template (JSON, as written by `relmo template learn`).
    pub template: PathBuf,
    /// Quantisation threshold δ of the right-hand panel.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
    /// Output.
    #[command(flatten)]
    pub out: OutArgs,
}

/// Arguments of `relmo plot annotate`.
#[derive(Debug, clap::Args)]
pub struct AnnotateArgs {
    /// The motion.
    #[command(flatten)]
    pub input: MotionInput,
    /// Template files (JSON) or folders of `*.json` templates; repeat for several.
    #[arg(long, required = true, num_args = 1..)]
    pub templates: Vec<PathBuf>,
    /// Hit threshold τ on Δ.
    #[arg(long, default_value_t = 0.1)]
    pub tau: f64,
    /// Quantisation threshold δ.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
    /// Output.
    #[command(flatten)]
    pub out: OutArgs,
}

/// Arguments of `relmo plot hits`.
#[derive(Debug, clap::Args)]
pub struct HitsArgs {
    /// The hits: `relmo query` output (`document`, native `start_frame`,
    /// `end_frame`, `score`) or the JSON of `POST /v1/queries` (`name`,
    /// `start_s`, `end_s`, `score`).
    pub hits: PathBuf,
    /// The index the query ran on: gives each document's frame rate and length.
    #[arg(long)]
    pub index: Option<PathBuf>,
    /// Frame rate of hits given in frames, when no --index (e.g. 120).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Output.
    #[command(flatten)]
    pub out: OutArgs,
}

/// Runs `relmo plot …`.
pub fn run(cmd: &PlotCommand) -> anyhow::Result<()> {
    match cmd {
        PlotCommand::Features(a) => plot_features(a),
        PlotCommand::Template(a) => plot_template(a),
        PlotCommand::Annotate(a) => plot_annotate(a),
        PlotCommand::Hits(a) => plot_hits(a),
    }
}

fn format_of(out: &OutArgs) -> anyhow::Result<ImageFormat> {
    ImageFormat::from_path(&out.out).with_context(|| {
        format!(
            "--out {}: the file name must end in .png or .svg",
            out.out.display()
        )
    })
}

fn options(out: &OutArgs) -> render::Options {
    render::Options {
        width: out.width,
        title: out.title.clone(),
    }
}

fn write(out: &OutArgs, format: ImageFormat, pic: &render::Picture) -> anyhow::Result<()> {
    let bytes = pic.encode(format)?;
    std::fs::write(&out.out, &bytes).with_context(|| out.out.display().to_string())?;
    eprintln!(
        "{}: {} × {} px, {} bytes",
        out.out.display(),
        pic.width(),
        pic.height(),
        bytes.len()
    );
    Ok(())
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

fn plot_features(a: &FeaturesArgs) -> anyhow::Result<()> {
    let format = format_of(&a.out)?;
    let rate30 = match a.rate.as_str() {
        "native" => false,
        "30" => true,
        other => bail!("--rate {other}: expected native or 30"),
    };
    let set = FeatureSet::standard();
    let m = set.compute_loaded(&a.input.load()?);
    let n = m.n_frames();
    if n == 0 {
        bail!("{}: the motion has no frames", a.input.motion.display());
    }
    let from = a.from.unwrap_or(0);
    let to = a.to.unwrap_or(n - 1);
    if from > to || to >= n {
        bail!(
            "--from {from} --to {to}: outside the motion's {n} frames (0..={})",
            n - 1
        );
    }
    let mut cut = m.frames(from, to);
    if rate30 {
        cut = cut.decimate_to(30.0);
    }
    let mut o = options(&a.out);
    if o.title.is_none() {
        o.title = Some(format!(
            "{}: relational features, frames {from}–{to} ({} frames at {} Hz)",
            file_name(&a.input.motion),
            cut.n_frames(),
            (cut.fps() * 100.0).round() / 100.0
        ));
    }
    let pic = render::feature_matrix_from(&cut, set, from as f64 / m.fps(), &o)?;
    write(&a.out, format, &pic)
}

fn read_template(path: &Path) -> anyhow::Result<MotionTemplate> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    MotionTemplate::from_json_str(&text).with_context(|| path.display().to_string())
}

fn plot_template(a: &TemplateArgs) -> anyhow::Result<()> {
    let format = format_of(&a.out)?;
    let t = read_template(&a.template)?;
    let pic = render::template(&t, a.delta, FeatureSet::standard(), &options(&a.out))?;
    write(&a.out, format, &pic)
}

fn plot_annotate(a: &AnnotateArgs) -> anyhow::Result<()> {
    let format = format_of(&a.out)?;
    if !(a.tau.is_finite() && a.tau >= 0.0) {
        bail!("--tau {}: expected a finite number ≥ 0", a.tau);
    }
    if !(0.0..0.5).contains(&a.delta) {
        bail!("--delta {}: expected a number in [0, 0.5)", a.delta);
    }
    let mut templates = Vec::new();
    for p in &a.templates {
        if p.is_dir() {
            templates.extend(super::templates::read_templates(p)?);
        } else {
            templates.push(read_template(p)?);
        }
    }
    let ms: Vec<Matcher> = templates
        .iter()
        .map(|t| Matcher::new(&t.quantize(a.delta)))
        .collect();
    let f = FeatureSet::standard()
        .compute_loaded(&a.input.load()?)
        .decimate_to(TEMPLATE_FPS);
    let ann = annotate(&ms, f.rows(), f.fps(), &HitParams::with_tau(a.tau));
    let chart = CurveChart::from_annotation(&ann, a.tau);
    let mut o = options(&a.out);
    if o.title.is_none() {
        o.title = Some(format!(
            "{}: Δ curves of {}, {} at τ = {}",
            file_name(&a.input.motion),
            render::count_noun(chart.series.len(), "template"),
            render::count_noun(chart.hits.len(), "hit"),
            a.tau
        ));
    }
    let pic = render::curves(&chart, &o)?;
    write(&a.out, format, &pic)
}

/// The rows of a hits timeline from query JSON (`relmo query` or the API).
fn timeline_rows(
    v: &Value,
    docs: &std::collections::HashMap<String, (f64, f64)>,
    fps: Option<f64>,
) -> anyhow::Result<Vec<TimelineRow>> {
    let hits = v
        .get("hits")
        .and_then(Value::as_array)
        .context("expected a JSON object with a \"hits\" array")?;
    let mut rows: Vec<(String, TimelineRow)> = Vec::new();
    for (i, h) in hits.iter().enumerate() {
        let s = |k: &str| h.get(k).and_then(Value::as_str);
        let f = |k: &str| h.get(k).and_then(Value::as_f64);
        let key = s("motion_id")
            .or(s("document"))
            .or(s("name"))
            .with_context(|| format!("hit {i}: no \"document\", \"motion_id\" or \"name\""))?
            .to_string();
        // `relmo query` names documents by path: the file name is enough.
        let label = match s("name") {
            Some(n) => n.to_string(),
            None => file_name(Path::new(&key)),
        };
        let doc = docs.get(&key).copied();
        let (start_s, end_s) = match (f("start_s"), f("end_s")) {
            (Some(a), Some(b)) => (a, b),
            _ => {
                let (a, b) = f("start_frame").zip(f("end_frame")).with_context(|| {
                    format!("hit {i}: no start_s/end_s or start_frame/end_frame")
                })?;
                let rate = doc.map(|d| d.0).or(fps).with_context(|| {
                    format!("hit {i} ({key}) is in frames: give --index (the documents' rates) or --fps")
                })?;
                if !(rate.is_finite() && rate > 0.0) {
                    bail!("--fps {rate}: expected a positive number");
                }
                (a / rate, (b + 1.0) / rate)
            }
        };
        let score = f("score").with_context(|| format!("hit {i}: no \"score\""))?;
        let pos = match rows.iter().position(|(k, _)| *k == key) {
            Some(p) => p,
            None => {
                rows.push((
                    key.clone(),
                    TimelineRow {
                        label,
                        duration_s: doc.map(|d| d.1),
                        hits: Vec::new(),
                    },
                ));
                rows.len() - 1
            }
        };
        rows[pos].1.hits.push(TimelineHit {
            start_s,
            end_s,
            score,
            rank: i + 1,
        });
    }
    Ok(rows.into_iter().map(|(_, r)| r).collect())
}

fn plot_hits(a: &HitsArgs) -> anyhow::Result<()> {
    let format = format_of(&a.out)?;
    let text = std::fs::read_to_string(&a.hits).with_context(|| a.hits.display().to_string())?;
    let v: Value = serde_json::from_str(&text).with_context(|| a.hits.display().to_string())?;
    let mut docs = std::collections::HashMap::new();
    if let Some(dir) = &a.index {
        let index = super::index::open_index(dir)?;
        for info in index.documents().values() {
            docs.insert(
                info.name.clone(),
                (info.fps, info.n_frames as f64 / info.fps),
            );
        }
    }
    let rows = timeline_rows(&v, &docs, a.fps).with_context(|| a.hits.display().to_string())?;
    let pic = render::hits_timeline(&rows, &options(&a.out))?;
    write(&a.out, format, &pic)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeline_rows_read_cli_and_api_query_json() {
        // `relmo query`: native frames, documents by path, rates from the index.
        let cli = serde_json::json!({"hits": [
            {"document": "/d/a.amc", "start_frame": 120, "end_frame": 239, "score": 0.9},
            {"document": "/d/b.bvh", "start_frame": 0, "end_frame": 29, "score": 0.5},
            {"document": "/d/a.amc", "start_frame": 600, "end_frame": 719, "score": 0.4},
        ]});
        let mut docs = std::collections::HashMap::new();
        docs.insert("/d/a.amc".to_string(), (120.0, 10.0));
        docs.insert("/d/b.bvh".to_string(), (30.0, 2.0));
        let rows = timeline_rows(&cli, &docs, None).unwrap();
        assert_eq!(rows.len(), 2, "one row per document, first-seen order");
        assert_eq!(rows[0].label, "a.amc");
        assert_eq!(rows[0].duration_s, Some(10.0));
        assert_eq!(rows[0].hits.len(), 2);
        assert_eq!((rows[0].hits[0].start_s, rows[0].hits[0].end_s), (1.0, 2.0));
        assert_eq!(rows[0].hits[1].rank, 3);
        assert_eq!((rows[1].hits[0].start_s, rows[1].hits[0].end_s), (0.0, 1.0));
        // Without an index, frames need --fps.
        let e = timeline_rows(&cli, &Default::default(), None).unwrap_err();
        assert!(e.to_string().contains("--fps"), "{e}");
        let rows = timeline_rows(&cli, &Default::default(), Some(60.0)).unwrap();
        assert_eq!(rows[0].hits[0].end_s, 4.0);
        assert_eq!(rows[0].duration_s, None);
        // The API's JSON: seconds and names.
        let api = serde_json::json!({"hits": [
            {"motion_id": "m1", "name": "walk", "start_frame": 0, "end_frame": 9, "start_s": 0.5, "end_s": 0.75, "score": 1.0},
        ]});
        let rows = timeline_rows(&api, &Default::default(), None).unwrap();
        assert_eq!(rows[0].label, "walk");
        assert_eq!(
            (rows[0].hits[0].start_s, rows[0].hits[0].end_s),
            (0.5, 0.75)
        );
        assert!(timeline_rows(&serde_json::json!({"x": 1}), &Default::default(), None).is_err());
        assert!(timeline_rows(
            &serde_json::json!({"hits": [{"document": "a"}]}),
            &Default::default(),
            Some(30.0)
        )
        .is_err());
    }
}
