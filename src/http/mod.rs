//! The HTTP API (axum): [`app`] builds the router that tests call in-process
//! and [`serve`] runs it on a socket with graceful shutdown.
//!
//! One module per resource: [`motions`], [`tasks`], [`meta`] (feature set,
//! health, metrics). Routes are declared with utoipa-axum, so every route is
//! in the OpenAPI spec ([`openapi`]); [`error`] alone picks status codes.

pub mod error;
mod extract;
pub mod meta;
pub mod motions;
pub mod pictures;
pub mod queries;
pub mod tasks;
pub mod templates;
pub mod ui;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderName, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::Router;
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
use error::ApiError;

/// Shared state of the handlers.
pub type AppState = Arc<Engine>;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "relmo",
        description = "Relational motion retrieval for 3D motion capture (Müller & Röder): upload ASF/AMC and BVH motions, get their relational features, query by example, learn motion templates.",
        license(name = "MIT OR Apache-2.0", identifier = "MIT OR Apache-2.0")
    ),
    tags(
        (name = "motions", description = "Upload, list, read and delete motions"),
        (name = "tasks", description = "Long-running work started by uploads"),
        (name = "queries", description = "Query by example or by feature progression (inverted-list index)"),
        (name = "templates", description = "Class motion templates: learn, edit, annotate, classify, retrieve"),
        (name = "pictures", description = "PNG and SVG pictures of features and templates (annotations and queries answer pictures with ?format=png|svg or Accept)"),
        (name = "meta", description = "The feature set, health and metrics")
    )
)]
struct ApiDoc;

/// Every API route, declared once: the router and the spec both come from here.
fn api_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(motions::upload_motions, motions::list_motions))
        .routes(routes!(motions::get_motion, motions::delete_motion))
        .routes(routes!(motions::get_features))
        .routes(routes!(motions::get_trajectories))
        .routes(routes!(motions::get_segments))
        .routes(routes!(queries::run_query))
        .routes(routes!(templates::learn, templates::list))
        .routes(routes!(templates::get, templates::edit, templates::delete))
        .routes(routes!(templates::retrieve))
        .routes(routes!(templates::annotate))
        .routes(routes!(templates::classify))
        .routes(routes!(pictures::features_png))
        .routes(routes!(pictures::features_svg))
        .routes(routes!(pictures::template_png))
        .routes(routes!(pictures::template_svg))
        .routes(routes!(tasks::get_task))
        .routes(routes!(tasks::list_tasks))
        .routes(routes!(meta::feature_set))
        .routes(routes!(meta::healthz))
        .routes(routes!(meta::readyz))
        .routes(routes!(meta::metrics))
}

/// The router and its OpenAPI document.
pub fn router(engine: AppState) -> (Router, utoipa::openapi::OpenApi) {
    api_routes().with_state(engine).split_for_parts()
}

/// The OpenAPI document (what `openapi/openapi.json` holds).
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_routes().into_openapi()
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
                "/v1/queries" | "/v1/annotations" | "/v1/classifications"
            ) || (path.starts_with("/v1/templates/") && path.ends_with("/retrieve"));
            !reads
        }
        _ => true,
    }
}

async fn api_key(State(engine): State<AppState>, req: Request, next: Next) -> Response {
    let key = &engine.config().server.api_key;
    let write = is_write(req.method(), req.uri().path());
    if write && !key.is_empty() {
        let given = req.headers().get("x-api-key").and_then(|v| v.to_str().ok());
        if given != Some(key.as_str()) {
            return ApiError::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "this write needs the header x-api-key",
            )
            .into_response();
        }
    }
    next.run(req).await
}

async fn count_responses(State(engine): State<AppState>, req: Request, next: Next) -> Response {
    let res = next.run(req).await;
    engine.metrics().http_response(res.status().as_u16());
    res
}

async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "this route does not take that method",
    )
}

/// The whole application: API routes, Swagger UI at `/docs`, the spec at
/// `/openapi.json`, and the tower-http layers (request ids, tracing, gzip,
/// body limit, timeout, CORS, API key for writes).
pub fn app(engine: AppState) -> Router {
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
            .allow_methods([Method::GET, Method::POST, Method::PUT, Method::DELETE])
            .allow_headers([
                axum::http::header::CONTENT_TYPE,
                HeaderName::from_static("x-api-key"),
            ])
    };
    let limit = (cfg.body_limit_mb as usize).saturating_mul(1 << 20);
    api.merge(SwaggerUi::new("/docs").url("/openapi.json", spec))
        .merge(ui::routes())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(middleware::from_fn_with_state(engine.clone(), api_key))
        .layer(DefaultBodyLimit::max(limit))
        .layer(CompressionLayer::new().gzip(true))
        .layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, Duration::from_secs(cfg.request_timeout_s)))
        .layer(cors)
        .layer(middleware::from_fn_with_state(engine, count_responses))
        .layer(PropagateRequestIdLayer::new(request_id.clone()))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &axum::http::Request<_>| {
            let id = req.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
            tracing::info_span!("request", method = %req.method(), uri = %req.uri(), request_id = %id)
        }))
        .layer(SetRequestIdLayer::new(request_id, Counter::default()))
}

/// Serves `app` on `listener` until Ctrl-C or SIGTERM, then drains requests
/// and flushes the store.
pub async fn serve(engine: AppState, listener: tokio::net::TcpListener) -> std::io::Result<()> {
    let app = app(engine.clone());
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown_signal())
        .await?;
    if let Err(e) = engine.shutdown() {
        tracing::error!(error = %e, "flushing the store at shutdown failed");
    }
    tracing::info!("relmo stopped; store flushed");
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
    tracing::info!("shutting down: draining requests");
}
