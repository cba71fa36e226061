//! Server configuration, layered: the compiled-in `config/default.toml` →
//! an optional file → `RELMO__SECTION__KEY` environment variables → flags
//! (applied by the caller). Every key is documented in `config/default.toml`.

use std::path::{Path, PathBuf};

use figment::providers::{Env, Format, Toml};
use figment::Figment;
use serde::{Deserialize, Serialize};

/// The defaults, compiled in.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

/// All settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// HTTP server.
    pub server: ServerConfig,
    /// Storage.
    pub store: StoreConfig,
    /// Upload processing.
    pub ingest: IngestConfig,
    /// Sizes checked before anything is allocated.
    pub limits: LimitsConfig,
    /// Logging.
    pub log: LogConfig,
}

/// `[server]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// Listen address, `HOST:PORT`.
    pub addr: String,
    /// Largest request body in MiB.
    pub body_limit_mb: u64,
    /// Request timeout in seconds.
    pub request_timeout_s: u64,
    /// CORS origins; empty = CORS off.
    pub cors_origins: Vec<String>,
    /// API key for writes; empty = none.
    pub api_key: String,
    /// Seconds to receive a request's headers.
    pub header_read_timeout_s: u64,
    /// Seconds an idle keep-alive connection stays open.
    pub idle_timeout_s: u64,
    /// Most open connections.
    pub max_connections: usize,
}

/// `[store]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreConfig {
    /// Data directory (sled store + raw uploads).
    pub data_dir: PathBuf,
    /// Free MiB the data directory must keep; below, writes get 507.
    pub min_free_mb: u64,
}

/// `[ingest]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IngestConfig {
    /// CPU pool threads; 0 = one per core.
    pub threads: usize,
    /// Most motion files per upload request.
    pub max_files_per_request: usize,
    /// Most upload tasks queued or running.
    pub queue_capacity: usize,
    /// Tasks ingested at once.
    pub workers: usize,
    /// Most MiB of request bodies read and parsed at once.
    pub max_inflight_mb: u64,
    /// Retry-After seconds when the queue is full.
    pub retry_after_s: u64,
    /// Seconds SIGTERM waits for running ingest tasks.
    pub shutdown_grace_s: u64,
}

/// `[limits]`: every size a file or request declares is checked against
/// these before anything is allocated (config keys `limits.*`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Lowest frame rate (Hz) in a file or the `fps` field.
    pub min_fps: f64,
    /// Highest frame rate (Hz).
    pub max_fps: f64,
    /// Most frames per motion file.
    pub max_frames: usize,
    /// Most numbers (frames × channels) per motion file.
    pub max_values: usize,
    /// Most joints in a skeleton.
    pub max_joints: usize,
    /// Deepest joint chain.
    pub max_depth: usize,
    /// Most 3D points a C3D file may declare.
    pub max_c3d_points: usize,
    /// Largest C3D parameter section, bytes.
    pub max_c3d_parameter_bytes: usize,
    /// Longest template example, seconds.
    pub max_example_s: f64,
    /// Most examples per template.
    pub max_examples_per_template: usize,
    /// Most DTW cells per request.
    pub max_dp_cells: u64,
    /// Most trajectory frames per response.
    pub max_response_frames: usize,
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// `text` or `json`.
    pub format: String,
    /// tracing filter directive.
    pub filter: String,
}

/// A configuration that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("configuration: {0}")]
pub struct ConfigError(String);

impl Config {
    /// The compiled-in defaults, then `file` (if any), then the
    /// `RELMO__SECTION__KEY` environment variables.
    pub fn load(file: Option<&Path>) -> Result<Config, ConfigError> {
        let mut fig = Figment::from(Toml::string(DEFAULT_TOML));
        if let Some(f) = file {
            if !f.is_file() {
                return Err(ConfigError(format!("{}: no such file", f.display())));
            }
            fig = fig.merge(Toml::file(f));
        }
        fig = fig.merge(Env::prefixed("RELMO__").split("__"));
        Config::from_figment(fig)
    }

    /// The compiled-in defaults alone.
    pub fn defaults() -> Config {
        Config::from_figment(Figment::from(Toml::string(DEFAULT_TOML)))
            .expect("config/default.toml is valid")
    }

    fn from_figment(fig: Figment) -> Result<Config, ConfigError> {
        let c: Config = fig.extract().map_err(|e| ConfigError(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Checks values that the types alone do not.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.server.addr.parse::<std::net::SocketAddr>().is_err() {
            return Err(ConfigError(format!(
                "server.addr \"{}\" is not HOST:PORT",
                self.server.addr
            )));
        }
        if self.server.body_limit_mb == 0 {
            return Err(ConfigError(
                "server.body_limit_mb must be at least 1".into(),
            ));
        }
        if self.server.request_timeout_s == 0 {
            return Err(ConfigError(
                "server.request_timeout_s must be at least 1".into(),
            ));
        }
        if !matches!(self.log.format.as_str(), "text" | "json") {
            return Err(ConfigError(format!(
                "log.format \"{}\" is not \"text\" or \"json\"",
                self.log.format
            )));
        }
        let l = &self.limits;
        if !(l.min_fps.is_finite()
            && l.min_fps > 0.0
            && l.max_fps.is_finite()
            && l.max_fps >= l.min_fps)
        {
            return Err(ConfigError(format!(
                "limits.min_fps {} and limits.max_fps {} must be positive with min ≤ max",
                l.min_fps, l.max_fps
            )));
        }
        if !(l.max_example_s.is_finite() && l.max_example_s > 0.0) {
            return Err(ConfigError("limits.max_example_s must be positive".into()));
        }
        for (key, v) in [
            ("limits.max_frames", l.max_frames),
            ("limits.max_values", l.max_values),
            ("limits.max_joints", l.max_joints),
            ("limits.max_depth", l.max_depth),
            ("limits.max_c3d_points", l.max_c3d_points),
            ("limits.max_c3d_parameter_bytes", l.max_c3d_parameter_bytes),
            (
                "limits.max_examples_per_template",
                l.max_examples_per_template,
            ),
            ("limits.max_response_frames", l.max_response_frames),
            ("ingest.queue_capacity", self.ingest.queue_capacity),
            ("ingest.workers", self.ingest.workers),
            ("server.max_connections", self.server.max_connections),
        ] {
            if v == 0 {
                return Err(ConfigError(format!("{key} must be at least 1")));
            }
        }
        if l.max_dp_cells == 0 || self.ingest.max_inflight_mb == 0 {
            return Err(ConfigError(
                "limits.max_dp_cells and ingest.max_inflight_mb must be at least 1".into(),
            ));
        }
        if self.ingest.max_files_per_request == 0 {
            return Err(ConfigError(
                "ingest.max_files_per_request must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

impl From<&LimitsConfig> for crate::mocap::Limits {
    /// The limits the mocap readers check.
    fn from(l: &LimitsConfig) -> crate::mocap::Limits {
        crate::mocap::Limits {
            min_fps: l.min_fps,
            max_fps: l.max_fps,
            max_frames: l.max_frames,
            max_values: l.max_values,
            max_joints: l.max_joints,
            max_depth: l.max_depth,
            max_c3d_points: l.max_c3d_points,
            max_c3d_parameter_bytes: l.max_c3d_parameter_bytes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    // figment's Jail fixes the closure's error type (figment::Error, large).
    #[allow(clippy::result_large_err)]
    fn defaults_parse_and_layers_override_in_order() {
        let d = Config::defaults();
        assert_eq!(d.server.addr, "127.0.0.1:8080");
        assert_eq!(d.store.data_dir, PathBuf::from("./data"));
        figment::Jail::expect_with(|jail| {
            jail.create_file(
                "c.toml",
                "[server]\naddr = \"127.0.0.1:9000\"\nbody_limit_mb = 7\n",
            )?;
            jail.set_env("RELMO__SERVER__ADDR", "127.0.0.1:9100");
            let c = Config::load(Some(Path::new("c.toml"))).unwrap();
            assert_eq!(c.server.addr, "127.0.0.1:9100");
            assert_eq!(c.server.body_limit_mb, 7);
            jail.set_env("RELMO__LOG__FORMAT", "xml");
            let e = Config::load(None).unwrap_err();
            assert!(e.to_string().contains("log.format"), "{e}");
            jail.set_env("RELMO__LOG__FORMAT", "json");
            jail.set_env("RELMO__SERVER__NOSUCHKEY", "1");
            assert!(Config::load(None).is_err());
            Ok(())
        });
        assert!(Config::load(Some(Path::new("/nonexistent/relmo.toml"))).is_err());
    }
}
