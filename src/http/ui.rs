//! The browser UI: the plain HTML/JS/CSS files of `ui/`, embedded in the
//! binary at compile time and served at `/` (the page) and `/ui/*` (its
//! assets). Nothing is fetched from anywhere else, so the UI works on an
//! air-gapped network and from the binary alone.
//!
//! Every response carries its content type, `Cache-Control: no-cache` (the
//! browser keeps the file but revalidates it) and a weak `ETag` (the first
//! 16 bytes of the file's SHA-256, hex; weak because the gzip layer may
//! change the bytes on the wire); `If-None-Match` is answered 304.
//! These routes are not part of the OpenAPI document.

use std::sync::OnceLock;

use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use sha2::{Digest, Sha256};

use super::error::{ApiError, ErrorCode};

/// One embedded file.
struct Asset {
    /// Path under `ui/` (what follows `/ui/` in the URL).
    path: &'static str,
    /// `Content-Type` header value.
    mime: &'static str,
    /// The file's bytes.
    body: &'static [u8],
}

macro_rules! asset {
    ($path:literal, $mime:literal) => {
        Asset {
            path: $path,
            mime: $mime,
            body: include_bytes!(concat!("../../ui/", $path)),
        }
    };
}

/// Every file the UI consists of.
const ASSETS: &[Asset] = &[
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("js/app.js", "text/javascript; charset=utf-8"),
    asset!("js/api.js", "text/javascript; charset=utf-8"),
    asset!("js/library.js", "text/javascript; charset=utf-8"),
    asset!("js/relax.js", "text/javascript; charset=utf-8"),
    asset!("js/editor.js", "text/javascript; charset=utf-8"),
    asset!("js/player.js", "text/javascript; charset=utf-8"),
    asset!("js/plots.js", "text/javascript; charset=utf-8"),
    asset!("js/util.js", "text/javascript; charset=utf-8"),
];

/// The ETag of each asset, in [`ASSETS`] order, computed once.
fn etags() -> &'static [String] {
    static TAGS: OnceLock<Vec<String>> = OnceLock::new();
    TAGS.get_or_init(|| {
        ASSETS
            .iter()
            .map(|a| {
                let d = Sha256::digest(a.body);
                let hex: String = d[..16].iter().map(|b| format!("{b:02x}")).collect();
                format!("W/\"{hex}\"")
            })
            .collect()
    })
}

/// The paths of the embedded files (relative to `ui/`), for tests and tools.
pub fn asset_paths() -> impl Iterator<Item = &'static str> {
    ASSETS.iter().map(|a| a.path)
}

fn respond(i: usize, headers: &HeaderMap) -> Response {
    let a = &ASSETS[i];
    let tag = &etags()[i];
    let matches = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            // Weak comparison (RFC 9110 §8.8.3.2): the W/ prefix does not count.
            let bare = |t: &str| t.trim().trim_start_matches("W/").to_string();
            v.split(',')
                .any(|t| bare(t) == bare(tag) || t.trim() == "*")
        })
        .unwrap_or(false);
    let etag = HeaderValue::from_str(tag).expect("hex etag is a valid header");
    let cache = HeaderValue::from_static("no-cache");
    if matches {
        return (
            StatusCode::NOT_MODIFIED,
            [(header::ETAG, etag), (header::CACHE_CONTROL, cache)],
        )
            .into_response();
    }
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(a.mime)),
            (header::ETAG, etag),
            (header::CACHE_CONTROL, cache),
            (
                header::X_CONTENT_TYPE_OPTIONS,
                HeaderValue::from_static("nosniff"),
            ),
        ],
        a.body,
    )
        .into_response()
}

async fn index(headers: HeaderMap) -> Response {
    respond(0, &headers)
}

async fn asset(Path(path): Path<String>, headers: HeaderMap) -> Response {
    match ASSETS.iter().position(|a| a.path == path) {
        Some(i) => respond(i, &headers),
        None => {
            ApiError::new(ErrorCode::NotFound, format!("no UI file \"{path}\"")).into_response()
        }
    }
}

/// The UI's routes: `/` and `/ui/{*path}` (GET and HEAD).
pub fn routes() -> Router {
    Router::new()
        .route("/", get(index))
        .route("/ui/{*path}", get(asset))
}
