//! The feature set, health, readiness and metrics.

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, CommonErrors, ErrorCode};
use super::extract::Json;
use super::AppState;
use crate::features::FeatureSet;

/// One feature of the set.
#[derive(Debug, Serialize, ToSchema)]
pub struct FeatureView {
    /// Feature number (Table 1).
    pub id: u8,
    /// Short name.
    pub name: String,
    /// What it tests.
    pub description: String,
    /// `upper`, `lower` or `mix`.
    pub sub_index: String,
    /// The left/right mirror partner's id (its own when symmetric).
    pub mirror: u8,
    /// The generic quantity.
    pub kind: String,
    /// The quantity, its joints and windows, as the feature-set format writes it.
    pub quantity: String,
    /// Threshold that switches it on.
    pub on: String,
    /// Threshold that keeps it on.
    pub stay: String,
    /// Unit of both thresholds.
    pub unit: String,
}

/// The feature set.
#[derive(Debug, Serialize, ToSchema)]
pub struct FeatureSetView {
    /// Number of features.
    pub n_features: usize,
    /// The features, by id.
    pub features: Vec<FeatureView>,
}

/// The relational feature set (ids, names, joints, thresholds, sub-index).
#[utoipa::path(get, path = "/v1/features", tag = "meta",
    responses((status = 200, description = "The feature set", body = FeatureSetView), CommonErrors))]
pub async fn feature_set() -> ApiResult<Json<FeatureSetView>> {
    let set = FeatureSet::standard();
    let features = set
        .features()
        .iter()
        .map(|f| FeatureView {
            id: f.id,
            name: f.name.clone(),
            description: f.description.clone(),
            sub_index: f.sub_index.name().to_string(),
            mirror: f.mirror,
            kind: f.kind.clone(),
            quantity: format!("{:?}", f.quantity),
            on: format!("{:?}", f.on),
            stay: format!("{:?}", f.stay),
            unit: format!("{:?}", f.unit),
        })
        .collect();
    Ok(Json(FeatureSetView {
        n_features: set.len(),
        features,
    }))
}

/// Liveness.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok`.
    pub status: String,
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "meta", responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: the store is open and checked.
#[utoipa::path(get, path = "/readyz", tag = "meta",
    responses((status = 200, description = "Ready", body = Health), (status = 503, description = "Not ready", body = super::error::ErrorBody)))]
pub async fn readyz(State(engine): State<AppState>) -> ApiResult<Json<Health>> {
    if engine.is_ready() {
        Ok(Json(Health {
            status: "ready".into(),
        }))
    } else {
        Err(ApiError::new(ErrorCode::NotReady, "the store is not open"))
    }
}

/// Prometheus metrics (text format 0.0.4).
#[utoipa::path(get, path = "/metrics", tag = "meta",
    responses((status = 200, description = "Metrics", body = String, content_type = "text/plain")))]
pub async fn metrics(State(engine): State<AppState>) -> impl IntoResponse {
    let text = engine.metrics().render(engine.store().n_motions());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}
