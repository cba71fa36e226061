//! `relmo reindex`, `relmo backup`, `relmo restore`: the store's files as the
//! source of truth.
//!
//! A store is its `blobs/` folder (uploads, sidecar records, task files);
//! `db/` is derived. So a consistent backup is a copy of `blobs/`, taken in
//! an order that never copies a record without the blob it names (records
//! and tasks first, then the blobs: a blob is written before its record and
//! removed after it), with every blob checked against its hash on the way.
//! It can be taken while the server runs. A restore copies a backup into an
//! empty data directory and rebuilds the database from it.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::config::Config;
use crate::store::sha256_hex;

/// Where the store is: `--config` and `--data-dir`.
#[derive(Debug, clap::Args)]
pub struct StoreArgs {
    /// A configuration file (TOML) layered over the defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Data directory; overrides store.data_dir.
    #[arg(long)]
    data_dir: Option<PathBuf>,
}

impl StoreArgs {
    fn config(&self) -> anyhow::Result<Config> {
        let mut cfg = Config::load(self.config.as_deref())?;
        if let Some(d) = &self.data_dir {
            cfg.store.data_dir = d.clone();
        }
        Ok(cfg)
    }
}

/// Arguments of `relmo reindex`.
#[derive(Debug, clap::Args)]
pub struct ReindexArgs {
    #[command(flatten)]
    store: StoreArgs,
}

/// Arguments of `relmo backup`.
#[derive(Debug, clap::Args)]
pub struct BackupArgs {
    #[command(flatten)]
    store: StoreArgs,
    /// The folder to write the backup to (must not exist, or be empty).
    out: PathBuf,
}

/// Arguments of `relmo restore`.
#[derive(Debug, clap::Args)]
pub struct RestoreArgs {
    #[command(flatten)]
    store: StoreArgs,
    /// A folder written by `relmo backup`.
    backup: PathBuf,
}

fn print_report(r: &crate::store::RebuildReport, secs: f64) -> anyhow::Result<()> {
    outln!(
        "rebuilt the database from the stored files: {} motions ({} frames), {} skeletons, {} templates in {:.2} s",
        r.motions,
        r.frames,
        r.skeletons,
        r.templates,
        secs
    );
    for (file, why) in &r.skipped {
        outln!("skipped {file}: {why}");
    }
    if !r.skipped.is_empty() {
        outln!("{} item(s) skipped", r.skipped.len());
    }
    Ok(())
}

/// Rebuilds the whole database from `DATA_DIR/blobs` alone (server
/// stopped: sled allows one process per store). Works with `db/` missing
/// or damaged; the old database is kept as `db.previous/`.
pub fn reindex(args: &ReindexArgs) -> anyhow::Result<()> {
    let cfg = args.store.config()?;
    if !cfg.store.data_dir.join("blobs").is_dir() {
        bail!(
            "{}: no blobs/ folder: not a relmo data directory",
            cfg.store.data_dir.display()
        );
    }
    let t0 = std::time::Instant::now();
    let r = crate::engine::rebuild(&cfg)
        .with_context(|| format!("rebuilding the store at {}", cfg.store.data_dir.display()))?;
    print_report(&r, t0.elapsed().as_secs_f64())
}

fn is_empty_dir(p: &Path) -> bool {
    match std::fs::read_dir(p) {
        Ok(mut d) => d.next().is_none(),
        Err(_) => !p.exists(),
    }
}

/// Copies the files of one folder (not recursive, no temporaries); with
/// `check`, each file must be named by the SHA-256 of its bytes.
fn copy_folder(
    from: &Path,
    to: &Path,
    check: bool,
    skipped: &mut Vec<String>,
) -> anyhow::Result<usize> {
    if !from.is_dir() {
        return Ok(0);
    }
    std::fs::create_dir_all(to).with_context(|| to.display().to_string())?;
    let mut names: Vec<_> = std::fs::read_dir(from)?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().map(|t| t.is_file()).unwrap_or(false))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    names.sort();
    let mut n = 0;
    for name in names {
        let bytes = match std::fs::read(from.join(&name)) {
            Ok(b) => b,
            // Removed since the listing (a delete): nothing to copy.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(e).with_context(|| from.join(&name).display().to_string()),
        };
        if check && sha256_hex(&bytes) != name {
            skipped.push(format!(
                "{}: damaged (its bytes do not match its name)",
                from.join(&name).display()
            ));
            continue;
        }
        let dst = to.join(&name);
        std::fs::write(&dst, &bytes).with_context(|| dst.display().to_string())?;
        std::fs::File::open(&dst)?.sync_all()?;
        n += 1;
    }
    std::fs::File::open(to)?.sync_all()?;
    Ok(n)
}

/// Copies `src` (a `blobs/` folder) to `dst`: records and tasks, then the
/// blob folders. Returns (files copied, damaged blobs skipped).
fn copy_blobs(src: &Path, dst: &Path) -> anyhow::Result<(usize, Vec<String>)> {
    let mut skipped = Vec::new();
    let mut n = copy_folder(
        &src.join("records"),
        &dst.join("records"),
        false,
        &mut skipped,
    )?;
    n += copy_folder(&src.join("tasks"), &dst.join("tasks"), false, &mut skipped)?;
    let mut dirs: Vec<String> = std::fs::read_dir(src)
        .with_context(|| src.display().to_string())?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|d| d.len() == 2 && d.bytes().all(|b| b.is_ascii_hexdigit()))
        .collect();
    dirs.sort();
    for d in dirs {
        n += copy_folder(&src.join(&d), &dst.join(&d), true, &mut skipped)?;
    }
    Ok((n, skipped))
}

/// Writes a consistent copy of the store's files to `out` (the server may
/// be running).
pub fn backup(args: &BackupArgs) -> anyhow::Result<()> {
    let cfg = args.store.config()?;
    let src = cfg.store.data_dir.join("blobs");
    if !src.is_dir() {
        bail!(
            "{}: no blobs/ folder: not a relmo data directory",
            cfg.store.data_dir.display()
        );
    }
    if !is_empty_dir(&args.out) {
        bail!(
            "{}: exists and is not empty; give a new folder",
            args.out.display()
        );
    }
    let (n, skipped) = copy_blobs(&src, &args.out.join("blobs"))?;
    let manifest = serde_json::json!({
        "relmo_backup": 1,
        "created_at": crate::store::now_s(),
        "store_format": crate::store::FORMAT_VERSION,
        "files": n,
        "skipped": skipped,
    });
    std::fs::write(
        args.out.join("MANIFEST.json"),
        serde_json::to_vec_pretty(&manifest)?,
    )?;
    outln!("backed up {n} files to {}", args.out.display());
    for s in &skipped {
        outln!("skipped {s}");
    }
    Ok(())
}

/// Restores a backup into an empty data directory and rebuilds its database.
pub fn restore(args: &RestoreArgs) -> anyhow::Result<()> {
    let cfg = args.store.config()?;
    let from = args.backup.join("blobs");
    if !args.backup.join("MANIFEST.json").is_file() || !from.is_dir() {
        bail!(
            "{}: not a backup written by relmo backup",
            args.backup.display()
        );
    }
    let dir = &cfg.store.data_dir;
    if !is_empty_dir(dir) {
        bail!(
            "{}: exists and is not empty; restore into a new data directory",
            dir.display()
        );
    }
    let (n, skipped) = copy_blobs(&from, &dir.join("blobs"))?;
    for s in &skipped {
        outln!("skipped {s}");
    }
    outln!("restored {n} files into {}", dir.display());
    let t0 = std::time::Instant::now();
    let r = crate::engine::rebuild(&cfg)?;
    print_report(&r, t0.elapsed().as_secs_f64())
}
