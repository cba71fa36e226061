//! `relmo serve`: the HTTP server; `relmo openapi`: its spec.

use std::path::PathBuf;

use anyhow::Context;

use crate::config::Config;
use crate::engine::Engine;

/// Arguments of `relmo serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// A configuration file (TOML) layered over the defaults of config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Data directory (sled store and raw uploads); overrides store.data_dir.
    #[arg(long)]
    data_dir: Option<PathBuf>,
    /// Listen address HOST:PORT; overrides server.addr.
    #[arg(long)]
    addr: Option<String>,
}

/// Loads the layered configuration: defaults → --config → RELMO__… → flags.
pub fn load_config(args: &ServeArgs) -> anyhow::Result<Config> {
    let mut cfg = Config::load(args.config.as_deref())?;
    if let Some(d) = &args.data_dir {
        cfg.store.data_dir = d.clone();
    }
    if let Some(a) = &args.addr {
        cfg.server.addr = a.clone();
    }
    cfg.validate()?;
    Ok(cfg)
}

fn init_tracing(cfg: &Config) {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(&cfg.log.filter));
    use std::io::IsTerminal;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let _ = if cfg.log.format == "json" {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

/// Runs the server until Ctrl-C or SIGTERM.
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let cfg = load_config(args)?;
    init_tracing(&cfg);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("relmo-http")
        .build()?;
    rt.block_on(async move {
        let addr = cfg.server.addr.clone();
        let data = cfg.store.data_dir.clone();
        let engine = Engine::open(cfg).with_context(|| format!("opening the store at {}", data.display()))?;
        let listener = tokio::net::TcpListener::bind(&addr).await.with_context(|| format!("binding {addr}"))?;
        tracing::info!(addr = %listener.local_addr()?, data_dir = %data.display(), "relmo serving; API docs at /docs");
        crate::http::serve(engine, listener).await?;
        Ok(())
    })
}

/// Prints the OpenAPI document (what openapi/openapi.json holds).
pub fn print_openapi() -> anyhow::Result<()> {
    let spec = crate::http::openapi().to_pretty_json()?;
    outln!("{spec}");
    Ok(())
}
