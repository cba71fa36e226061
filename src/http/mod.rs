//! The HTTP API (axum): [`app`] builds the router that tests call in-process
//! and [`serve`] runs it on a socket with graceful shutdown.
//!
//! One module per resource: [`motions`], [`tasks`], [`skeletons`],
//! [`templates`], [`queries`], [`pictures`], [`meta`] (feature set, health,
//! metrics); every list answers the paged shape of [`page`]. Routes are declared with utoipa-axum, so every route is
//! in the OpenAPI spec ([`openapi`]); [`error`] alone picks status codes.

mod conn;
pub mod error;
mod examples;
mod extract;
mod links;
pub mod meta;
pub mod motions;
pub mod page;
pub mod pictures;
pub mod queries;
mod rules;
pub mod skeletons;
pub mod tasks;
pub mod templates;
pub mod ui;
pub mod wire;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderName, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::Router;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::cors::CorsLayer;
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

use crate::engine::Engine;
use error::{ApiError, ErrorCode};

/// Shared state of the handlers.
pub type AppState = Arc<Engine>;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "relmo",
        description = "Relational motion retrieval for 3D motion capture (Müller & Röder): upload ASF/AMC and BVH motions, get their relational features, query by example, learn motion templates. Licensed MIT OR Apache-2.0."
    ),
    modifiers(&NoLicenseObject),
    tags(
        (name = "motions", description = "Upload, list, read, rename or relabel, and delete motions"),
        (name = "tasks", description = "Long-running work started by uploads"),
        (name = "skeletons", description = "The stored ASF skeletons, for `skeleton_id` in AMC uploads"),
        (name = "queries", description = "Query by example or by feature progression (inverted-list index)"),
        (name = "templates", description = "Class motion templates: learn, edit, annotate, classify, retrieve"),
        (name = "pictures", description = "PNG and SVG pictures of a motion's features, a template, an annotation and a query's hits: one operation per picture and format, answering the image's bytes"),
        (name = "meta", description = "The feature set, health and metrics")
    )
)]
struct ApiDoc;

/// Leaves `info.license` out of the spec (the licence is named in the
/// description instead): utoipa fills it from Cargo.toml as an SPDX
/// `identifier`, which Swagger UI shows as a link to spdx.org (another host
/// on the offline `/docs`), and openapi-generator refuses a licence that has
/// neither an identifier nor a URL.
struct NoLicenseObject;

impl utoipa::Modify for NoLicenseObject {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        openapi.info.license = None;
    }
}

/// Every API route, declared once: the router and the spec both come from here.
fn api_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(motions::upload_motions, motions::list_motions))
        .routes(routes!(
            motions::get_motion,
            motions::update_motion,
            motions::delete_motion
        ))
        .routes(routes!(motions::get_features))
        .routes(routes!(motions::get_trajectories))
        .routes(routes!(motions::get_segments))
        .routes(routes!(queries::run_query))
        .routes(routes!(templates::learn, templates::list))
        .routes(routes!(templates::get, templates::edit, templates::delete))
        .routes(routes!(templates::retrieve))
        .routes(routes!(templates::annotate))
        .routes(routes!(templates::classify))
        .routes(routes!(pictures::render_feature_matrix_png))
        .routes(routes!(pictures::render_feature_matrix_svg))
        .routes(routes!(pictures::render_template_png))
        .routes(routes!(pictures::render_template_svg))
        .routes(routes!(pictures::render_annotation_png))
        .routes(routes!(pictures::render_annotation_svg))
        .routes(routes!(pictures::render_query_hits_png))
        .routes(routes!(pictures::render_query_hits_svg))
        .routes(routes!(tasks::get_task))
        .routes(routes!(tasks::list_tasks))
        .routes(routes!(skeletons::list_skeletons))
        .routes(routes!(skeletons::get_skeleton))
        .routes(routes!(meta::feature_set))
        .routes(routes!(meta::healthz))
        .routes(routes!(meta::readyz))
        .routes(routes!(meta::metrics))
}

/// The router and its OpenAPI document.
pub fn router(engine: AppState) -> (Router, utoipa::openapi::OpenApi) {
    let (router, mut api) = api_routes().with_state(engine).split_for_parts();
    complete(&mut api);
    (router, api)
}

/// The OpenAPI document (what `openapi/openapi.json` holds).
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut api = api_routes().into_openapi();
    complete(&mut api);
    api
}

/// What the derived spec cannot say: the rules between fields, the links
/// between operations, the examples.
fn complete(api: &mut utoipa::openapi::OpenApi) {
    rules::add(api);
    links::add(api);
    examples::add(api);
}

/// The `Location` header of a resource created or accepted at
/// `{collection}/{id}` (ids are ASCII letters and digits; one that could not
/// be a header value gets no header rather than a panic).
pub(crate) fn location(
    collection: &str,
    id: &str,
) -> axum::response::AppendHeaders<Option<(HeaderName, HeaderValue)>> {
    let v = HeaderValue::from_str(&format!("{collection}/{id}")).ok();
    axum::response::AppendHeaders(v.map(|v| (axum::http::header::LOCATION, v)))
}

#[derive(Clone, Default)]
struct Counter(Arc<AtomicU64>);

impl MakeRequestId for Counter {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        let n = self.0.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("req-{n}"))
            .ok()
            .map(RequestId::new)
    }
}

/// Whether a request changes the store (and so needs the API key when one is
/// configured). Queries, annotations, classifications and retrievals are
/// POSTs that only read: they stay open like GETs.
fn is_write(method: &Method, path: &str) -> bool {
    match *method {
        Method::GET | Method::HEAD | Method::OPTIONS => false,
        Method::POST => {
            let reads = matches!(
                path,
                "/v1/queries"
                    | "/v1/queries.png"
                    | "/v1/queries.svg"
                    | "/v1/annotations"
                    | "/v1/annotations.png"
                    | "/v1/annotations.svg"
                    | "/v1/classifications"
            ) || (path.starts_with("/v1/templates/") && path.ends_with("/retrieve"));
            !reads
        }
        _ => true,
    }
}

/// Whether `given` is `key`, in time that depends on neither's bytes nor on
/// where they differ: both are hashed to fixed-size SHA-256 digests, which
/// are compared by folding every byte's XOR (no early return, no length
/// comparison of the secrets themselves).
fn key_matches(given: &[u8], key: &[u8]) -> bool {
    use sha2::{Digest, Sha256};
    let a = Sha256::digest(given);
    let b = Sha256::digest(key);
    let diff = a
        .iter()
        .zip(b.iter())
        .fold(0u8, |acc, (x, y)| acc | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// The API key check. It is a route layer: it runs only for requests that
/// matched a route and method, so a wrong method is 405 and an unknown path
/// 404 whatever the key.
async fn api_key(State(engine): State<AppState>, req: Request, next: Next) -> Response {
    let key = &engine.config().server.api_key;
    let write = is_write(req.method(), req.uri().path());
    if write && !key.is_empty() {
        let given = req
            .headers()
            .get("x-api-key")
            .map(|v| v.as_bytes())
            .unwrap_or(b"");
        if !key_matches(given, key.as_bytes()) {
            return ApiError::new(
                ErrorCode::Unauthorized,
                "this write needs the header x-api-key",
            )
            .into_response();
        }
    }
    next.run(req).await
}

/// 413 from the declared `Content-Length` alone, before a byte of the body
/// is read (chunked bodies meet [`DefaultBodyLimit`] while they stream).
async fn declared_length_limit(State(limit): State<u64>, req: Request, next: Next) -> Response {
    let declared = req
        .headers()
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    if let Some(n) = declared.filter(|&n| n > limit) {
        return ApiError::new(ErrorCode::PayloadTooLarge,
            format!(
                "the request body declares {n} bytes; at most {limit} are accepted (server.body_limit_mb)"
            ),
        )
        .into_response();
    }
    next.run(req).await
}

/// The answer to a handler that panicked ([`CatchPanicLayer`]): the panic
/// message goes to the log, never to the client.
fn panic_response(err: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let msg = err
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| err.downcast_ref::<&str>().copied())
        .unwrap_or("(a panic payload that is not a string)");
    tracing::error!(panic = %msg, "a request handler panicked");
    error::internal().into_response()
}

/// Options of [`app_with`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AppOptions {
    /// Honour the test-only header `x-relmo-fault` (see [`Fault`]). Off in
    /// production: [`app`] turns it on only when the environment variable
    /// `RELMO_FAULTS=1` is set when the app is built (at start-up).
    pub faults: bool,
}

impl AppOptions {
    /// The options from the environment (`RELMO_FAULTS=1`: faults on).
    pub fn from_env() -> AppOptions {
        AppOptions {
            faults: std::env::var("RELMO_FAULTS").is_ok_and(|v| v == "1"),
        }
    }
}

/// A fault asked for with the test-only header `x-relmo-fault`, honoured
/// only with [`AppOptions::faults`] (tests of failure paths; never set in
/// production):
/// - `panic`: the request panics before its handler runs (the 500 of
///   [`CatchPanicLayer`]);
/// - `pause-ms=N`: handlers that have a race to test wait N ms (at most
///   10 000) at the racy point (trajectories: between the catalogue lookup
///   and reading the motion's file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Panic in the request.
    Panic,
    /// Pause at the racy point of a handler.
    PauseMs(u64),
}

impl Fault {
    fn parse(v: &str) -> Option<Fault> {
        let v = v.trim();
        if v == "panic" {
            return Some(Fault::Panic);
        }
        let ms = v.strip_prefix("pause-ms=")?.parse::<u64>().ok()?;
        Some(Fault::PauseMs(ms.min(10_000)))
    }

    /// Waits when the fault asks for a pause.
    pub(crate) async fn pause(fault: Option<Fault>) {
        if let Some(Fault::PauseMs(ms)) = fault {
            tokio::time::sleep(Duration::from_millis(ms)).await;
        }
    }
}

async fn inject_faults(mut req: Request, next: Next) -> Response {
    let fault = req
        .headers()
        .get("x-relmo-fault")
        .and_then(|v| v.to_str().ok())
        .and_then(Fault::parse);
    if let Some(f) = fault {
        if f == Fault::Panic {
            panic!(
                "relmo test fault: x-relmo-fault: panic (at {})",
                std::env::temp_dir().join("relmo-fault").display()
            );
        }
        req.extensions_mut().insert(f);
    }
    next.run(req).await
}

async fn count_responses(State(engine): State<AppState>, req: Request, next: Next) -> Response {
    let res = next.run(req).await;
    engine.metrics().http_response(res.status().as_u16());
    res
}

async fn not_found() -> ApiError {
    ApiError::new(ErrorCode::NotFound, "no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(
        ErrorCode::MethodNotAllowed,
        "this route does not take that method",
    )
}

/// Swagger UI at `/docs` on `/openapi.json`, air-gapped: the vendored
/// files only, and its online validator (which would send the spec's URL to
/// validator.swagger.io and show its badge) off. Operation ids are shown:
/// they are the method names of generated SDKs.
fn docs(spec: utoipa::openapi::OpenApi) -> SwaggerUi {
    let config = utoipa_swagger_ui::Config::default()
        .validator_url("none")
        .display_operation_id(true);
    SwaggerUi::new("/docs")
        .url("/openapi.json", spec)
        .config(config)
}

/// The whole application: API routes, Swagger UI at `/docs`, the spec at
/// `/openapi.json`, and the tower-http layers (request ids, tracing, gzip,
/// body limits, timeout, panics as 500, CORS, API key for writes). Test-only
/// faults follow `RELMO_FAULTS` ([`AppOptions::from_env`]).
pub fn app(engine: AppState) -> Router {
    app_with(engine, AppOptions::from_env())
}

/// [`app`] with explicit options.
pub fn app_with(engine: AppState, opts: AppOptions) -> Router {
    let cfg = engine.config().server.clone();
    let (api, spec) = router(engine.clone());
    let request_id = HeaderName::from_static("x-request-id");
    let cors = if cfg.cors_origins.is_empty() {
        CorsLayer::new()
    } else {
        let origins: Vec<HeaderValue> = cfg
            .cors_origins
            .iter()
            .filter_map(|o| HeaderValue::from_str(o).ok())
            .collect();
        CorsLayer::new()
            .allow_origin(origins)
            .allow_methods([
                Method::GET,
                Method::POST,
                Method::PUT,
                Method::PATCH,
                Method::DELETE,
            ])
            .allow_headers([
                axum::http::header::CONTENT_TYPE,
                HeaderName::from_static("x-api-key"),
            ])
    };
    let limit = (cfg.body_limit_mb as usize).saturating_mul(1 << 20);
    let mut app = api
        .route_layer(middleware::from_fn_with_state(engine.clone(), api_key))
        .merge(docs(spec))
        .merge(ui::routes())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed);
    if opts.faults {
        app = app.layer(middleware::from_fn(inject_faults));
    }
    app.layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(limit as u64, declared_length_limit))
        .layer(CompressionLayer::new().gzip(true))
        .layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, Duration::from_secs(cfg.request_timeout_s)))
        .layer(CatchPanicLayer::custom(panic_response))
        .layer(cors)
        .layer(middleware::from_fn_with_state(engine, count_responses))
        .layer(PropagateRequestIdLayer::new(request_id.clone()))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &axum::http::Request<_>| {
            let id = req.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
            tracing::info_span!("request", method = %req.method(), uri = %req.uri(), request_id = %id)
        }))
        .layer(SetRequestIdLayer::new(request_id, Counter::default()))
}

/// How long a shutdown waits for open requests before it closes their
/// connections.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(5);

/// Serves `app` on `listener` until Ctrl-C or SIGTERM, then drains requests
/// (at most [`SHUTDOWN_GRACE`]) and shuts the engine down.
///
/// Connections are HTTP/1.1 with keep-alive. One that has not sent a whole
/// request head within `server.header_read_timeout_s` of its opening (or of
/// the first byte of a later request) is closed, as is one idle between
/// requests for `server.idle_timeout_s`. At most `server.max_connections`
/// are served at once; more wait in the kernel's accept queue.
pub async fn serve(engine: AppState, listener: tokio::net::TcpListener) -> std::io::Result<()> {
    serve_until(engine, listener, shutdown_signal()).await
}

/// [`serve`] until `signal` completes instead of Ctrl-C or SIGTERM (tests).
pub async fn serve_until(
    engine: AppState,
    listener: tokio::net::TcpListener,
    signal: impl std::future::Future<Output = ()> + Send,
) -> std::io::Result<()> {
    conn::serve_connections(
        app(engine.clone()),
        &engine.config().server,
        listener,
        signal,
    )
    .await;
    // Running upload tasks finish their current item within
    // `ingest.shutdown_grace_s`; the rest stays queued and resumes.
    engine.drain().await;
    if let Err(e) = engine.shutdown() {
        tracing::error!(error = %e, "shutting the engine down failed");
    }
    tracing::info!("relmo stopped");
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutdown signal received");
}
