//! Motion-template commands (issue 5, items 6–7; algorithms.md §7):
//!
//! ```text
//! relmo template learn --name NAME [--skeleton S.asf] CLIPS… --out NAME.mt.json
//! relmo template learn --name NAME --manifest clips.csv --out NAME.mt.json   # CSV path,skeleton
//! relmo classify --templates DIR [--skeleton S.asf] MOTION
//! relmo annotate --templates DIR [--skeleton S.asf] MOTION [--tau 0.1]
//! relmo classify|annotate --server URL MOTION_ID_OR_STORED_FILE …   (the server's templates; cli::client)
//! relmo retrieve --template T.mt.json [--skeleton S.asf] MOTIONS… [--tau 0.1]
//! relmo eval classify --manifest labels.csv
//! relmo eval retrieve --manifest labels.csv [--tau 0.05,0.1]
//! ```
//!
//! Every motion is reduced to its 30 Hz boolean feature matrix (the 39
//! features of Table 1, every k-th frame, k = round(fps / 30)). Hit frames
//! in the JSON output are 0-based native frames of the motion, with
//! seconds beside them and the 30 Hz frames of the Δ curves
//! (`start_frame_30`, `end_frame_30`).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use indicatif::ParallelProgressIterator;
use rayon::prelude::*;
use serde_json::json;

use super::MotionInput;
use crate::corpus::CorpusRow;
use crate::features::{FeatureMatrix, FeatureSet};
use crate::mocap::io::load_path;
use crate::mocap::load::LoadOptions;
use crate::templates::annotate::{
    annotate_classes, classify, open_set_label, retrieve, Competition, NativeFrames,
};
use crate::templates::eval::{
    evaluate_calibrated, evaluate_classification_with, evaluate_retrieval_with, Clip, EvalOptions,
};
use crate::templates::{
    calibrate, learn_template, HitParams, LearnOptions, Matcher, MotionTemplate, TemplateJson,
    DEFAULT_DELTA, TEMPLATE_FPS,
};

/// `relmo template …`.
#[derive(Debug, clap::Subcommand)]
pub enum TemplateCommand {
    /// Learn a class MT from example clips (reference-based iterative warping, §7.2).
    Learn(LearnArgs),
}

/// Arguments of `relmo template learn`.
#[derive(Debug, clap::Args)]
pub struct LearnArgs {
    /// Class name stored in the template.
    #[arg(long)]
    pub name: String,
    /// The training clips (.amc with --skeleton, or .bvh).
    pub clips: Vec<PathBuf>,
    /// A CSV manifest `path,skeleton` (paths relative to the manifest; a
    /// header line starting with `path` is skipped) instead of CLIPS.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// The ASF skeleton of AMC clips (when not given by the manifest).
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// Frame rate of AMC clips (default: the file's, else 120).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Also learn from the left/right mirrored clips.
    #[arg(long)]
    pub mirror: bool,
    /// Clips of other classes (a manifest, `path,skeleton` or `labels.csv`;
    /// rows labelled NAME are skipped): calibrate the template's own hit
    /// threshold τ_c by leave-one-performer-out cross-validation (stored as
    /// `"calibration"`). A `labels.csv` `--manifest` holding NAME gives its
    /// other classes as negatives by itself. Without negatives the template
    /// has `"calibration": null` and the fixed τ = 0.1 applies.
    #[arg(long)]
    pub negatives: Option<PathBuf>,
    /// Output file (JSON).
    #[arg(long, short = 'o')]
    pub out: PathBuf,
}

/// Arguments of `relmo classify`.
#[derive(Debug, clap::Args)]
pub struct ClassifyArgs {
    /// Folder of `*.json` templates (one class each; not with --server).
    #[arg(long, required_unless_present = "server", conflicts_with = "server")]
    pub templates: Option<PathBuf>,
    /// The motion. With --server: a stored motion's id, or a file the server stores.
    #[command(flatten)]
    pub input: MotionInput,
    /// With --server: rank only these stored templates (default: all).
    #[arg(long = "template-id", value_name = "ID", requires = "server")]
    pub template_ids: Vec<String>,
    /// Classify with a running server's templates instead of a local folder.
    #[command(flatten)]
    pub remote: super::client::ServerArgs,
    /// One threshold τ for every class (default: each template's own τ_c,
    /// 0.1 for an uncalibrated one). No class reaching its threshold gives
    /// `"label": null`.
    #[arg(long)]
    pub tau: Option<f64>,
    /// Give the lowest class reaching its threshold even when another
    /// class has a clearly lower cost (competition is on by default).
    #[arg(long)]
    pub no_competition: bool,
    /// Quantisation threshold δ.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
}

/// Arguments of `relmo annotate`.
#[derive(Debug, clap::Args)]
pub struct AnnotateArgs {
    /// Folder of `*.json` templates (one class each; not with --server).
    #[arg(long, required_unless_present = "server", conflicts_with = "server")]
    pub templates: Option<PathBuf>,
    /// The motion. With --server: a stored motion's id, or a file the server stores.
    #[command(flatten)]
    pub input: MotionInput,
    /// With --server: use only these stored templates (default: all).
    #[arg(long = "template-id", value_name = "ID", requires = "server")]
    pub template_ids: Vec<String>,
    /// Annotate with a running server's templates instead of a local folder.
    #[command(flatten)]
    pub remote: super::client::ServerArgs,
    /// Hit threshold τ on Δ_C for every class (default: each template's
    /// own τ_c, 0.1 for an uncalibrated one).
    #[arg(long)]
    pub tau: Option<f64>,
    /// Keep every hit below its threshold, even where another class has a
    /// clearly lower cost (competition is on by default).
    #[arg(long)]
    pub no_competition: bool,
    /// Quantisation threshold δ.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
    /// Leave the Δ curves out of the output.
    #[arg(long)]
    pub no_curves: bool,
}

/// Arguments of `relmo retrieve`.
#[derive(Debug, clap::Args)]
pub struct RetrieveArgs {
    /// The class template (JSON).
    #[arg(long)]
    pub template: PathBuf,
    /// The motions to search.
    pub motions: Vec<PathBuf>,
    /// A manifest in the `labels.csv` format (path,format,skeleton,…) instead of MOTIONS.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// The ASF skeleton of AMC motions (when not given by the manifest).
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// Hit threshold τ on Δ_C (default: the template's own τ_c, 0.1 when
    /// it has none).
    #[arg(long)]
    pub tau: Option<f64>,
    /// Quantisation threshold δ.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
}

/// `relmo eval …`.
#[derive(Debug, clap::Subcommand)]
pub enum EvalCommand {
    /// Leave-one-actor-out classification (MTs and a 1-NN DTW baseline).
    Classify(EvalArgs),
    /// Leave-one-actor-out retrieval: precision and recall per class at τ.
    Retrieve(EvalArgs),
}

/// Arguments of `relmo eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Labelled manifest in the `labels.csv` format; only rows whose file name
    /// starts with `HDM_<actor>_` are used, grouped by actor.
    #[arg(long, default_value = "../shared/data/labels.csv")]
    pub manifest: PathBuf,
    /// Thresholds τ for retrieval (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.05,0.1")]
    pub tau: Vec<f64>,
    /// Quantisation threshold δ.
    #[arg(long, default_value_t = DEFAULT_DELTA)]
    pub delta: f64,
    /// Also learn from mirrored clips.
    #[arg(long)]
    pub mirror: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The 30 Hz feature matrix of a loaded motion.
fn features_30(loaded: &crate::mocap::Loaded) -> FeatureMatrix {
    FeatureSet::standard()
        .compute_loaded(loaded)
        .decimate_to(TEMPLATE_FPS)
}

fn load_features(
    path: &Path,
    skeleton: Option<&Path>,
    fps: Option<f64>,
) -> anyhow::Result<FeatureMatrix> {
    let opts = LoadOptions {
        fps,
        ..LoadOptions::default()
    };
    let m = load_path(path, skeleton, &opts).with_context(|| path.display().to_string())?;
    Ok(features_30(&m))
}

/// Runs `relmo template …`.
pub fn run_template(cmd: &TemplateCommand) -> anyhow::Result<()> {
    match cmd {
        TemplateCommand::Learn(a) => run_learn(a),
    }
}

/// A clip of a manifest or the command line: path, skeleton, label and
/// group (the performer) when the manifest gives them.
struct ManifestClip {
    path: PathBuf,
    skeleton: Option<PathBuf>,
    label: Option<String>,
    group: String,
    fps: Option<f64>,
}

/// The AMC and BVH clips of a manifest ([`crate::corpus`]: `path,skeleton`
/// rows, or `labels.csv` rows). The group of a clip is its `subject`, else
/// its skeleton file, else the clip itself (a performer per file).
fn manifest_clips(m: &Path, skeleton: Option<&Path>) -> anyhow::Result<Vec<ManifestClip>> {
    let mut out = Vec::new();
    for r in crate::corpus::read(m)? {
        if !r.is_skeletal_motion() {
            continue;
        }
        let skel = r
            .skeleton
            .clone()
            .or_else(|| skeleton.map(Path::to_path_buf));
        let group = r
            .subject
            .clone()
            .or_else(|| skel.as_ref().map(|s| s.display().to_string()))
            .unwrap_or_else(|| r.path.display().to_string());
        out.push(ManifestClip {
            fps: r.fps_override(),
            path: r.path,
            skeleton: skel,
            label: r.label,
            group,
        });
    }
    Ok(out)
}

fn run_learn(a: &LearnArgs) -> anyhow::Result<()> {
    let mut inputs: Vec<ManifestClip> = Vec::new();
    let mut negatives: Vec<ManifestClip> = Vec::new();
    if let Some(m) = &a.manifest {
        let rows = manifest_clips(m, a.skeleton.as_deref())?;
        if rows.iter().any(|r| r.label.as_deref() == Some(&a.name)) {
            // a labelled manifest with this class: its rows are the
            // examples, the other classes' rows the negatives
            for r in rows {
                match r.label.as_deref() {
                    Some(l) if l == a.name => inputs.push(r),
                    Some(_) => negatives.push(r),
                    None => {}
                }
            }
        } else {
            inputs.extend(rows);
        }
    }
    if let Some(n) = &a.negatives {
        negatives.extend(
            manifest_clips(n, a.skeleton.as_deref())?
                .into_iter()
                .filter(|r| r.label.as_deref() != Some(&a.name)),
        );
    }
    inputs.extend(a.clips.iter().map(|c| {
        ManifestClip {
            path: c.clone(),
            skeleton: a.skeleton.clone(),
            label: None,
            group: a
                .skeleton
                .as_ref()
                .map_or_else(|| c.display().to_string(), |s| s.display().to_string()),
            fps: None,
        }
    }));
    if inputs.is_empty() {
        bail!("no training clips: give CLIPS or --manifest");
    }
    let load = |r: &ManifestClip| load_features(&r.path, r.skeleton.as_deref(), a.fps.or(r.fps));
    let clips: Vec<FeatureMatrix> = inputs.par_iter().map(load).collect::<anyhow::Result<_>>()?;
    let negs: Vec<FeatureMatrix> = negatives
        .par_iter()
        .map(load)
        .collect::<anyhow::Result<_>>()?;
    let opts = LearnOptions {
        add_mirrored: a.mirror,
        ..LearnOptions::default()
    };
    let (t, report) = learn_template(&a.name, &clips, &opts)?;
    let groups: Vec<&str> = inputs.iter().map(|r| r.group.as_str()).collect();
    let mut json = t.to_json();
    let class = crate::templates::calibrate::ClassExamples {
        name: &a.name,
        clips: &clips,
        groups: &groups,
    };
    match calibrate(&class, &negs, &opts, DEFAULT_DELTA)? {
        Ok(c) => {
            eprintln!(
                "{}: calibrated τ_c = {:.4} ({} folds, {} positives, {} negatives, F1 {:.3})",
                a.name, c.tau, c.folds, c.positives, c.negatives, c.f1
            );
            json.calibration = Some(c);
        }
        Err(why) => eprintln!("{}: {why}", a.name),
    }
    let text = serde_json::to_string_pretty(&json).expect("template serialises");
    std::fs::write(&a.out, text + "\n").with_context(|| a.out.display().to_string())?;
    eprintln!(
        "{}: {} columns from {} inputs, {} iterations, max error {:.5}",
        a.name,
        t.len(),
        report.n_inputs,
        report.iterations,
        report.max_errors.last().copied().unwrap_or(0.0)
    );
    Ok(())
}

/// Reads every `*.json` template of a folder, sorted by file name.
pub fn read_templates(dir: &Path) -> anyhow::Result<Vec<MotionTemplate>> {
    Ok(read_template_jsons(dir)?.into_iter().map(|t| t.0).collect())
}

/// Reads every `*.json` template of a folder as JSON (with its
/// calibration), sorted by file name.
fn read_template_jsons(dir: &Path) -> anyhow::Result<Vec<(MotionTemplate, TemplateJson)>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| dir.display().to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no *.json templates", dir.display());
    }
    files.iter().map(|f| read_template_json(f)).collect()
}

fn read_template_json(f: &Path) -> anyhow::Result<(MotionTemplate, TemplateJson)> {
    let text = std::fs::read_to_string(f).with_context(|| f.display().to_string())?;
    let j: TemplateJson = serde_json::from_str(&text)
        .map_err(|e| crate::templates::TemplateError::Json(e.to_string()))
        .with_context(|| f.display().to_string())?;
    let t = MotionTemplate::try_from(j.clone()).with_context(|| f.display().to_string())?;
    Ok((t, j))
}

/// The matchers of a folder's templates and each one's threshold: `tau`
/// when given, else its own calibrated τ_c (0.1 when it has none).
fn matchers(dir: &Path, delta: f64, tau: Option<f64>) -> anyhow::Result<(Vec<Matcher>, Vec<f64>)> {
    check_delta(delta)?;
    Ok(read_template_jsons(dir)?
        .iter()
        .map(|(t, j)| {
            (
                Matcher::new(&t.quantize(delta)),
                tau.unwrap_or_else(|| j.tau(delta)),
            )
        })
        .unzip())
}

fn check_delta(delta: f64) -> anyhow::Result<()> {
    if !(0.0..0.5).contains(&delta) {
        bail!("--delta {delta}: expected a number in [0, 0.5)");
    }
    Ok(())
}

fn check_tau(tau: f64) -> anyhow::Result<()> {
    if !(tau.is_finite() && tau >= 0.0) {
        bail!("--tau {tau}: expected a finite number ≥ 0");
    }
    Ok(())
}

fn print_json(v: &serde_json::Value) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer(&mut out, v)?;
    writeln!(out)?;
    Ok(())
}

/// JSON number for a cost (+∞ becomes null).
fn num(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// Runs `relmo classify`: prints `{"label", "ranking": [{"label", "cost", "tau"}]}`,
/// best first; `label` is null when no class reaches its threshold.
pub fn run_classify(a: &ClassifyArgs) -> anyhow::Result<()> {
    if let Some(t) = a.tau {
        check_tau(t)?;
    }
    if let Some(client) = a.remote.client()? {
        return super::client::run_classify(
            &a.input.motion,
            &a.template_ids,
            a.tau,
            !a.no_competition,
            &client,
        );
    }
    let dir = a
        .templates
        .as_deref()
        .context("--templates DIR is required")?;
    let (ms, taus) = matchers(dir, a.delta, a.tau)?;
    let f = features_30(&a.input.load()?);
    let ranking = classify(&ms, f.rows());
    let tau_of = |l: &str| {
        ms.iter()
            .position(|m| m.name() == l)
            .map_or(crate::templates::DEFAULT_TAU, |i| taus[i])
    };
    let comp = Competition::default();
    let label = open_set_label(&ranking, tau_of, (!a.no_competition).then_some(&comp))
        .map(|s| s.label.clone());
    let ranking: Vec<serde_json::Value> = ranking
        .iter()
        .map(|s| json!({"label": s.label, "cost": num(s.cost), "tau": tau_of(&s.label)}))
        .collect();
    print_json(&json!({ "label": label, "ranking": ranking }))
}

/// Runs `relmo annotate`: prints `{"curve_fps", "curves", "taus", "hits", "segments"}`;
/// hit frames are native frames of the motion, with seconds beside them.
pub fn run_annotate(a: &AnnotateArgs) -> anyhow::Result<()> {
    if let Some(t) = a.tau {
        check_tau(t)?;
    }
    if let Some(client) = a.remote.client()? {
        return super::client::run_annotate(
            &a.input.motion,
            &a.template_ids,
            a.tau,
            !a.no_competition,
            a.no_curves,
            &client,
        );
    }
    let dir = a
        .templates
        .as_deref()
        .context("--templates DIR is required")?;
    let (ms, taus) = matchers(dir, a.delta, a.tau)?;
    let motion = a.input.load()?;
    let f = features_30(&motion);
    let comp = Competition::default();
    let ann = annotate_classes(
        &ms,
        &taus,
        f.rows(),
        f.fps(),
        &HitParams::default(),
        (!a.no_competition).then_some(&comp),
        &crate::cancel::Cancel::never(),
    )?;
    let mut curves = serde_json::Map::new();
    if !a.no_curves {
        for (name, c) in &ann.curves {
            curves.insert(
                name.clone(),
                c.values.iter().map(|&v| num(v)).collect::<Vec<_>>().into(),
            );
        }
    }
    let clock = NativeFrames::new(motion.fps(), motion.n_frames());
    let hit = |h: &crate::templates::annotate::AnnotationHit| {
        let (s, e, s_s, e_s) = clock.range(h.start_frame, h.end_frame);
        json!({"label": h.label, "start_frame": s, "end_frame": e, "start_s": s_s, "end_s": e_s,
               "start_frame_30": h.start_frame, "end_frame_30": h.end_frame, "cost": h.cost})
    };
    let tau_map: serde_json::Map<String, serde_json::Value> = ms
        .iter()
        .zip(&taus)
        .map(|(m, &t)| (m.name().to_string(), json!(t)))
        .collect();
    print_json(&json!({
        "curve_fps": f.fps(),
        "native_fps": motion.fps(),
        "competitive": !a.no_competition,
        "taus": tau_map,
        "curves": curves,
        "hits": ann.hits.iter().map(hit).collect::<Vec<_>>(),
        "segments": ann.segments.iter().map(hit).collect::<Vec<_>>(),
    }))
}

/// Runs `relmo retrieve`: prints `{"tau", "hits": [{"file", "start_frame",
/// "end_frame", "start_s", "end_s", "cost"}]}` by cost (native frames).
pub fn run_retrieve(a: &RetrieveArgs) -> anyhow::Result<()> {
    if let Some(t) = a.tau {
        check_tau(t)?;
    }
    check_delta(a.delta)?;
    let (t, j) = read_template_json(&a.template)?;
    let tau = a.tau.unwrap_or_else(|| j.tau(a.delta));
    let m = Matcher::new(&t.quantize(a.delta));
    let mut files: Vec<(PathBuf, Option<PathBuf>, Option<f64>)> = Vec::new();
    if let Some(man) = &a.manifest {
        files.extend(
            manifest_clips(man, a.skeleton.as_deref())?
                .into_iter()
                .map(|c| (c.path, c.skeleton, c.fps)),
        );
    }
    files.extend(
        a.motions
            .iter()
            .map(|p| (p.clone(), a.skeleton.clone(), None)),
    );
    let feats: Vec<(FeatureMatrix, NativeFrames)> = files
        .par_iter()
        .map(|(p, s, fps)| {
            let opts = LoadOptions {
                fps: *fps,
                ..LoadOptions::default()
            };
            let mo = load_path(p, s.as_deref(), &opts).with_context(|| p.display().to_string())?;
            Ok((features_30(&mo), NativeFrames::new(mo.fps(), mo.n_frames())))
        })
        .collect::<anyhow::Result<_>>()?;
    let docs: Vec<&[u64]> = feats.iter().map(|f| f.0.rows()).collect();
    let params = HitParams::with_tau(tau);
    let hits = retrieve(&m, &docs, &params);
    let out: Vec<serde_json::Value> = hits
        .iter()
        .map(|h| {
            let (s, e, s_s, e_s) = feats[h.doc].1.range(h.hit.start_frame, h.hit.end_frame);
            json!({"file": files[h.doc].0.display().to_string(), "start_frame": s,
                   "end_frame": e, "start_s": s_s, "end_s": e_s, "cost": h.hit.cost})
        })
        .collect();
    print_json(&json!({ "tau": tau, "hits": out }))
}

/// The HDM05 actor of a file name `HDM_<actor>_…`.
fn hdm05_actor(path: &str) -> Option<String> {
    let file = Path::new(path).file_name()?.to_str()?;
    Some(file.strip_prefix("HDM_")?.split('_').next()?.to_string())
}

/// The labelled HDM05 clips of a manifest (rows with a label whose file
/// name starts with `HDM_<actor>_`), as 30 Hz features, grouped by actor.
pub fn load_labelled_hdm05(manifest: &Path) -> anyhow::Result<Vec<Clip>> {
    let clips = load_manifest_clips(manifest, &|r| hdm05_actor(&r.rel))?;
    if clips.is_empty() {
        bail!("{}: no labelled HDM_<actor>_ clips", manifest.display());
    }
    Ok(clips)
}

/// The "none of these" clips of a manifest: labelled AMC and BVH motions
/// that are not HDM05 clips and whose label is none of `classes` (group:
/// the manifest's `subject` column).
pub fn load_none_of_these(manifest: &Path, classes: &[String]) -> anyhow::Result<Vec<Clip>> {
    load_manifest_clips(manifest, &|r| {
        let label = r.label.as_deref().unwrap_or_default();
        (hdm05_actor(&r.rel).is_none() && !classes.iter().any(|c| c == label))
            .then(|| r.subject.clone().unwrap_or_default())
    })
}

/// The labelled AMC/BVH rows of a `labels.csv` manifest for which `group`
/// gives a group, as 30 Hz features.
fn load_manifest_clips(
    manifest: &Path,
    group: &dyn Fn(&CorpusRow) -> Option<String>,
) -> anyhow::Result<Vec<Clip>> {
    type Row = (PathBuf, Option<PathBuf>, String, String, Option<f64>);
    let rows: Vec<Row> = crate::corpus::read(manifest)?
        .into_iter()
        .filter_map(|r| {
            if !r.is_skeletal_motion() {
                return None;
            }
            let label = r.label.clone()?;
            let g = group(&r)?;
            Some((
                r.path.clone(),
                r.skeleton.clone(),
                label,
                g,
                r.fps_override(),
            ))
        })
        .collect();
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    let pb = super::progress::bar(rows.len() as u64, "clips");
    let clips = rows
        .par_iter()
        .map(|(p, s, label, actor, fps)| {
            Ok(Clip {
                name: p.display().to_string(),
                label: label.clone(),
                group: actor.clone(),
                features: load_features(p, s.as_deref(), *fps)?,
            })
        })
        .progress_with(pb.clone())
        .collect();
    pb.finish_and_clear();
    clips
}

/// Runs `relmo eval …`.
pub fn run_eval(cmd: &EvalCommand) -> anyhow::Result<()> {
    let (EvalCommand::Classify(a) | EvalCommand::Retrieve(a)) = cmd;
    check_delta(a.delta)?;
    for &t in &a.tau {
        check_tau(t)?;
    }
    let clips = load_labelled_hdm05(&a.manifest)?;
    let opts = EvalOptions {
        learn: LearnOptions {
            add_mirrored: a.mirror,
            ..LearnOptions::default()
        },
        delta: a.delta,
    };
    let classes: Vec<String> = {
        let mut v: Vec<String> = clips.iter().map(|c| c.label.clone()).collect();
        v.sort();
        v.dedup();
        v
    };
    let none = load_none_of_these(&a.manifest, &classes)?;
    let pb = super::progress::bar(4, "calibrated");
    pb.set_message("folds: each actor held out, then all actors");
    let cal = evaluate_calibrated(&clips, &none, &opts, &|done, _| {
        pb.set_position(done as u64)
    })?;
    pb.finish_and_clear();
    let mut out = std::io::stdout().lock();
    match cmd {
        EvalCommand::Classify(_) => {
            let pb = super::progress::bar(clips.len() as u64, "classify");
            pb.set_message("test clips, leave one actor out");
            let (mt, nn) = evaluate_classification_with(&clips, &opts, &|done, _| {
                pb.set_position(done as u64)
            })?;
            pb.finish_and_clear();
            if a.json {
                let j = |r: &crate::templates::eval::ClassificationResult| {
                    json!({"accuracy": r.accuracy(), "correct": r.correct, "total": r.total,
                           "classes": r.classes, "confusion": r.confusion,
                           "errors": r.predictions.iter().filter(|p| p.1 != p.2)
                               .map(|p| json!({"clip": p.0, "label": p.1, "predicted": p.2})).collect::<Vec<_>>()})
                };
                serde_json::to_writer(
                    &mut out,
                    &json!({"motion_templates": j(&mt), "nearest_neighbour_dtw": j(&nn),
                            "calibrated_open_set": open_set_json(&cal)}),
                )?;
                writeln!(out)?;
                return Ok(());
            }
            writeln!(
                out,
                "leave-one-actor-out classification, {} clips, {} classes",
                mt.total,
                mt.classes.len()
            )?;
            for (name, r) in [
                ("motion templates (min Δ_C)", &mt),
                ("1-NN classic DTW", &nn),
            ] {
                writeln!(
                    out,
                    "\n{name}: {}/{} correct, accuracy {:.3}",
                    r.correct,
                    r.total,
                    r.accuracy()
                )?;
                writeln!(
                    out,
                    "confusion (rows: true class, columns: predicted, in the order below):"
                )?;
                for (i, c) in r.classes.iter().enumerate() {
                    let cells: Vec<String> =
                        r.confusion[i].iter().map(|x| format!("{x:2}")).collect();
                    writeln!(out, "  {} {c}", cells.join(" "))?;
                }
                for p in r.predictions.iter().filter(|p| p.1 != p.2) {
                    writeln!(out, "  wrong: {} ({} → {})", p.0, p.1, p.2)?;
                }
            }
            write_open_set(&mut out, &cal)?;
        }
        EvalCommand::Retrieve(_) => {
            let pb = super::progress::bar(clips.len() as u64, "retrieve");
            pb.set_message("test clips, leave one actor out");
            let results = evaluate_retrieval_with(&clips, &a.tau, &opts, &|done, _| {
                pb.set_position(done as u64)
            })?;
            pb.finish_and_clear();
            if a.json {
                let v: Vec<serde_json::Value> = results
                    .iter()
                    .map(|r| {
                        json!({"tau": r.tau, "macro_precision": r.macro_precision(), "macro_recall": r.macro_recall(),
                               "classes": r.classes.iter().map(|c| json!({"class": c.class, "hits": c.hits,
                                   "relevant_hits": c.relevant_hits, "relevant_clips": c.relevant_clips,
                                   "found_clips": c.found_clips, "precision": c.precision(), "recall": c.recall()}))
                                   .collect::<Vec<_>>()})
                    })
                    .collect();
                let c = &cal.retrieval;
                let taus: Vec<serde_json::Value> = cal
                    .taus
                    .iter()
                    .map(|t| json!({"held_out": t.0, "class": t.1, "tau": t.2, "f1": t.3}))
                    .collect();
                serde_json::to_writer(
                    &mut out,
                    &json!({"fixed": v, "calibrated": {
                    "macro_precision": c.macro_precision(), "macro_recall": c.macro_recall(),
                    "classes": c.classes.iter().map(|c| json!({"class": c.class, "hits": c.hits,
                        "relevant_hits": c.relevant_hits, "relevant_clips": c.relevant_clips,
                        "found_clips": c.found_clips, "precision": c.precision(), "recall": c.recall()})).collect::<Vec<_>>(),
                    "taus": taus}}),
                )?;
                writeln!(out)?;
                return Ok(());
            }
            writeln!(out, "leave-one-actor-out retrieval, {} clips", clips.len())?;
            let mut all: Vec<&crate::templates::eval::RetrievalResult> = results.iter().collect();
            all.push(&cal.retrieval);
            for r in all {
                if r.tau.is_nan() {
                    writeln!(
                        out,
                        "\neach template's calibrated τ_c: macro precision {:.3}, macro recall {:.3}",
                        r.macro_precision(),
                        r.macro_recall()
                    )?;
                } else {
                    writeln!(
                        out,
                        "\nτ = {}: macro precision {:.3}, macro recall {:.3}",
                        r.tau,
                        r.macro_precision(),
                        r.macro_recall()
                    )?;
                }
                writeln!(
                    out,
                    "  {:<30} {:>5} {:>8} {:>9} {:>6}",
                    "class", "hits", "relevant", "precision", "recall"
                )?;
                for c in &r.classes {
                    writeln!(
                        out,
                        "  {:<30} {:>5} {:>8} {:>9.3} {:>6.3}",
                        c.class,
                        c.hits,
                        c.relevant_hits,
                        c.precision(),
                        c.recall()
                    )?;
                }
            }
            writeln!(out, "\nτ_c per held-out actor (calibration F1):")?;
            for t in &cal.taus {
                let f1 =
                    t.3.map_or("not calibrated".to_string(), |f| format!("F1 {f:.3}"));
                writeln!(out, "  {:<4} {:<30} τ_c = {:.4} ({f1})", t.0, t.1, t.2)?;
            }
            write_open_set(&mut out, &cal)?;
        }
    }
    Ok(())
}

/// The open-set figures of [`evaluate_calibrated`] as JSON.
fn open_set_json(cal: &crate::templates::eval::CalibratedReport) -> serde_json::Value {
    json!({
        "correct": cal.correct(), "rejected": cal.rejected(), "total": cal.classification.len(),
        "errors": cal.classification.iter().filter(|c| c.2.as_deref() != Some(c.1.as_str()))
            .map(|c| json!({"clip": c.0, "label": c.1, "given": c.2})).collect::<Vec<_>>(),
        "none_of_these": cal.none.iter().map(|n| json!({"clip": n.0, "templates": n.1, "given": n.2, "best_cost": num(n.3)})).collect::<Vec<_>>(),
    })
}

/// The open-set figures of [`evaluate_calibrated`] as text.
fn write_open_set(
    out: &mut impl Write,
    cal: &crate::templates::eval::CalibratedReport,
) -> anyhow::Result<()> {
    writeln!(
        out,
        "\nopen-set classification with each template's τ_c (competitive): {}/{} correct, {} answered none of these, {} given another class",
        cal.correct(),
        cal.classification.len(),
        cal.rejected(),
        cal.classification.len() - cal.correct() - cal.rejected()
    )?;
    for c in cal
        .classification
        .iter()
        .filter(|c| c.2.as_deref() != Some(c.1.as_str()))
    {
        writeln!(
            out,
            "  {}: {} → {}",
            c.0,
            c.1,
            c.2.as_deref().unwrap_or("none")
        )?;
    }
    let mut folds: Vec<&str> = cal.none.iter().map(|n| n.1.as_str()).collect();
    folds.dedup();
    let n = cal.none.len() / folds.len().max(1);
    writeln!(
        out,
        "\"none of these\" clips ({n}, no HDM05 class) given a class:"
    )?;
    for f in folds {
        let which = if f == "all" {
            "templates learnt on every actor".to_string()
        } else {
            format!("templates without {f}")
        };
        writeln!(out, "  {which:<32}: {}/{n}", cal.none_given_a_class(f))?;
    }
    for a in cal.none.iter().filter(|a| a.2.is_some()) {
        writeln!(
            out,
            "    {} ({}) → {} at {:.4}",
            a.0,
            a.1,
            a.2.as_deref().unwrap_or(""),
            a.3
        )?;
    }
    Ok(())
}
