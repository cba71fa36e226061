//! `relmo-bench`: the benchmarks of relmo, outside the `relmo` binary
//! (issue 20, item 1). Each subcommand prints the figures that README.md's
//! "Measured" and "Lab scale" tables quote; run them in release mode:
//!
//! ```text
//! cargo run --release -p relmo-bench -- parse|features|templates|index|http [--data DIR]
//! cargo run --release -p relmo-bench -- corpus build --out DIR --scale 4
//! cargo run --release -p relmo-bench -- corpus measure --server URL
//! ```
//!
//! They use only relmo's public library API. Correctness is the tests'
//! business (`tests/index_queries.rs` compares every query type and plan
//! with the brute-force scans, on the shared corpus too); these programs
//! measure.

/// `println!` that hands write errors (a closed pipe: `relmo-bench … | head`)
/// back to the caller instead of panicking; `main` treats a broken pipe as
/// success.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

mod corpus;
mod http;
mod index;
mod keyframes;
mod parse;
mod templates;

use clap::{Parser, Subcommand};

/// relmo-bench: throughput and latency of relmo on a corpus.
#[derive(Debug, Parser)]
#[command(name = "relmo-bench", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Parse + forward kinematics throughput, AMC and BVH separately; C3D parse and parse +
    /// marker map (the corpus's C3D files, and a synthetic Plug-in Gait file) (frames/s per core).
    Parse(parse::CorpusArgs),
    /// The 39 features on trajectories, and the whole parse → FK → features path (frames/s per core).
    Features(parse::CorpusArgs),
    /// Motion templates: subsequence-DTW cells/s per core, full-DP retrieval time, keyframe fraction and recall.
    Templates(templates::BenchTemplatesArgs),
    /// The inverted-list index on an augmented corpus: build time, size, query latency vs a linear scan.
    Index(index::BenchIndexArgs),
    /// The server over HTTP on loopback: queries/s and latency with 1, 8, 64 clients vs /healthz.
    Http(http::BenchHttpArgs),
    /// A lab-scale corpus (`build`: the shared files augmented to --hours or --scale) and a running server's figures on it (`measure`).
    #[command(subcommand)]
    Corpus(corpus::CorpusCommand),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Parse(a) => parse::parse(a),
        Command::Features(a) => parse::features(a),
        Command::Templates(a) => templates::run_bench(a),
        Command::Index(a) => index::bench_index(a),
        Command::Http(a) => http::run(a),
        Command::Corpus(c) => corpus::run(c),
    };
    relmo::cli::exit_code("relmo-bench", result)
}
