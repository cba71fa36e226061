//! The `relmo` command line: one module per subcommand. The benchmarks are
//! not here: they are the workspace crate `bench/` (`relmo-bench`).
//!
//! `anyhow` lives here and in `main.rs` only; the library layers return typed errors.

/// `println!` that hands write errors (a closed pipe: `relmo … | head`) back
/// to the caller instead of panicking; `main` treats a broken pipe as success.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

mod client;
pub mod features;
mod index;
mod plot;
mod positions;
mod progress;
mod serve;
mod store;
mod templates;

use clap::{Parser, Subcommand};

// For the benchmarks (`bench/`, relmo-bench templates): the labelled HDM05
// clips of a `labels.csv`, read as `relmo eval` reads them.
pub use templates::load_labelled_hdm05;

/// relmo: relational motion retrieval for 3D motion capture.
#[derive(Debug, Parser)]
#[command(name = "relmo", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the HTTP server (embedded sled store under ./data by default).
    Serve(serve::ServeArgs),
    /// Print the server's OpenAPI document (JSON).
    Openapi,
    /// Rebuild the whole database from DATA_DIR/blobs alone (server stopped); bad items are skipped and listed.
    Reindex(store::ReindexArgs),
    /// Copy the store's files to a folder, consistently (the server may run).
    Backup(store::BackupArgs),
    /// Restore a backup into an empty data directory and rebuild its database.
    Restore(store::RestoreArgs),
    /// Print the joint positions of a motion as JSON (forward kinematics).
    Positions(positions::PositionsArgs),
    /// Print the 39 relational features of a motion as CSV (frame,F1,…,F39).
    Features(features::FeaturesArgs),
    /// Propose an on/stay threshold pair for one feature from positive and negative examples.
    LearnThreshold(features::LearnThresholdArgs),
    /// Build an inverted-list index of motion files.
    #[command(subcommand)]
    Index(index::IndexCommand),
    /// Query an index by example (JSON hits).
    Query(index::QueryArgs),
    /// Motion templates: learn a class MT from example clips.
    #[command(subcommand)]
    Template(templates::TemplateCommand),
    /// Rank all class MTs of a folder for one motion (JSON, best first).
    Classify(templates::ClassifyArgs),
    /// Annotate a motion with the class MTs of a folder (Δ curves and hits, JSON).
    Annotate(templates::AnnotateArgs),
    /// Find all hits of one class MT in many motions (JSON, by cost).
    Retrieve(templates::RetrieveArgs),
    /// Leave-one-actor-out evaluation of MT classification and retrieval.
    #[command(subcommand)]
    Eval(templates::EvalCommand),
    /// Pictures (PNG or SVG): feature matrices, templates, Δ curves, query hits.
    #[command(subcommand)]
    Plot(plot::PlotCommand),
    /// Upload a folder of motions to a running server (resumable, with progress).
    Ingest(client::IngestArgs),
}

/// Runs the command line and maps errors to exit codes (1: the work failed, 2: usage).
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Serve(a) => serve::run(a),
        Command::Openapi => serve::print_openapi(),
        Command::Reindex(a) => store::reindex(a),
        Command::Backup(a) => store::backup(a),
        Command::Restore(a) => store::restore(a),
        Command::Positions(a) => positions::run(a),
        Command::Features(a) => features::run(a),
        Command::LearnThreshold(a) => features::run_learn_threshold(a),
        Command::Index(c) => index::run(c),
        Command::Query(a) => index::run_query(a),
        Command::Template(c) => templates::run_template(c),
        Command::Classify(a) => templates::run_classify(a),
        Command::Annotate(a) => templates::run_annotate(a),
        Command::Retrieve(a) => templates::run_retrieve(a),
        Command::Eval(c) => templates::run_eval(c),
        Command::Plot(c) => plot::run(c),
        Command::Ingest(a) => client::run_ingest(a),
    };
    exit_code("relmo", result)
}

/// The exit status of a command's result: success, also when the reader of
/// its output went away (a broken pipe, e.g. `| head`); otherwise the
/// error's chain on stderr after `{program}: error:`, and failure. The
/// `relmo` and `relmo-bench` binaries both end with it.
pub fn exit_code(program: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            if let Some(io) = e.downcast_ref::<std::io::Error>() {
                if io.kind() == std::io::ErrorKind::BrokenPipe {
                    return std::process::ExitCode::SUCCESS;
                }
            }
            eprintln!("{program}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Options shared by every command that reads one motion.
#[derive(Debug, Clone, clap::Args)]
pub struct MotionInput {
    /// The motion file (.amc with --skeleton, .bvh, or .c3d markers).
    pub motion: std::path::PathBuf,
    /// The ASF skeleton of an AMC motion.
    #[arg(long, short = 's')]
    pub skeleton: Option<std::path::PathBuf>,
    /// A joint map (TOML or JSON) naming the standard joints of a BVH skeleton.
    #[arg(long)]
    pub joint_map: Option<std::path::PathBuf>,
    /// Frame rate to use instead of the file's (AMC files carry none; default 120).
    #[arg(long)]
    pub fps: Option<f64>,
    /// BVH length unit: m, cm, mm, in, ft or metres per unit (default: guessed from the skeleton;
    /// for C3D: the file's POINT:UNITS).
    #[arg(long)]
    pub unit: Option<String>,
    /// C3D: the marker map, a built-in name (plug-in-gait, hdm05) or a TOML file
    /// (default: the built-in map that fits the labels).
    #[arg(long)]
    pub marker_map: Option<std::path::PathBuf>,
    /// C3D: longest marker gap filled by linear interpolation, seconds.
    #[arg(long, default_value_t = 0.1)]
    pub max_gap: f64,
}

impl MotionInput {
    /// Load options from the flags.
    pub fn options(&self) -> anyhow::Result<relmo_mocap::LoadOptions> {
        let joint_map = self
            .joint_map
            .as_deref()
            .map(relmo_mocap::io::read_joint_map)
            .transpose()?;
        let metres_per_unit = match &self.unit {
            None => None,
            Some(u) => Some(match relmo_mocap::unit_factor(u) {
                Some(f) => f,
                None => u
                    .parse::<f64>()
                    .ok()
                    .filter(|f| f.is_finite() && *f > 0.0)
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "--unit {u}: expected m, cm, mm, in, ft or a positive number"
                        )
                    })?,
            }),
        };
        let c3d = relmo_mocap::C3dOptions {
            marker_map: self
                .marker_map
                .as_deref()
                .map(relmo_mocap::io::read_marker_map)
                .transpose()?,
            max_gap_s: self.max_gap,
        };
        Ok(relmo_mocap::LoadOptions {
            fps: self.fps,
            metres_per_unit,
            joint_map,
            c3d,
            ..Default::default()
        })
    }

    /// Reads the motion ([`relmo_mocap::load()`]: skeleton files through
    /// forward kinematics and the joint map, C3D through the marker map),
    /// printing the readers' warnings, and for C3D a summary of its gaps, to
    /// stderr.
    pub fn load(&self) -> anyhow::Result<relmo_mocap::Loaded> {
        let opts = self.options()?;
        let loaded = relmo_mocap::io::load_path(&self.motion, self.skeleton.as_deref(), &opts)?;
        for w in &loaded.warnings {
            eprintln!("{w}");
        }
        if let Some(j) = loaded.markers() {
            eprintln!(
                "{}: marker map {}, {} marker samples filled, {} of {} joint samples unknown",
                self.motion.display(),
                j.map,
                j.filled,
                j.n_unknown(),
                j.known.len()
            );
        }
        Ok(loaded)
    }

    /// The standard joints of the motion ([`MotionInput::load`]).
    pub fn load_standard(&self) -> anyhow::Result<relmo_mocap::StandardTrajectories> {
        Ok(self.load()?.into_standard())
    }
}

use crate::mocap as relmo_mocap;
