//! `/v1/templates`, `/v1/annotations`, `/v1/classifications`: class motion
//! templates learnt from stored motions, and matching them (§5.3–5.4).

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{invalid_field, ApiResult, CommonErrors};
use super::extract::{Json, Path, Query};
use super::page::{PageParams, TemplatePage};
use super::queries::request_deadline;
use super::wire::{Annotation, Classification, ExampleRef, Template, TemplateHit, TemplateMatrix};
use super::AppState;

/// Learn a class template.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LearnBody {
    /// Class name (not blank).
    #[schema(min_length = 1, pattern = "\\S")]
    pub name: String,
    /// Example ranges of stored motions (two or more make a real template).
    #[schema(min_items = 1)]
    pub examples: Vec<ExampleRef>,
    /// Quantisation δ for matching, in [0, 0.5) (default 0.1).
    #[schema(minimum = 0.0, exclusive_maximum = 0.5)]
    pub delta: Option<f64>,
    /// Also learn from the left/right mirrored examples.
    #[serde(default)]
    pub mirrored: bool,
    /// Negatives for calibrating the template's own hit threshold τ_c
    /// (leave one performer out; stored as `template.calibration`):
    /// `labelled` = every stored motion labelled with another class;
    /// `none` (default) = no calibration, the fixed τ = 0.1 applies and
    /// `calibration_reason` says so.
    pub negatives: Option<Negatives>,
    /// Ranges of stored motions of other classes as further negatives.
    pub negative_examples: Option<Vec<ExampleRef>>,
}

/// Which stored motions calibrate a new template's τ_c.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Negatives {
    /// No calibration.
    #[default]
    None,
    /// Every stored motion labelled with another class.
    Labelled,
}

/// How retrieval chooses the frames it aligns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Preselect {
    /// Every stored frame (exact).
    #[default]
    None,
    /// Around ordered chains of the template's keyframes (§7.6).
    Keyframes,
}

/// A threshold τ given by a request: finite and ≥ 0 (the schema says so too).
pub(super) fn check_tau(tau: Option<f64>) -> ApiResult<Option<f64>> {
    match tau {
        Some(t) if !(t.is_finite() && t >= 0.0) => Err(invalid_field(format!(
            "tau {t} is not a cost threshold ≥ 0"
        ))),
        _ => Ok(tau),
    }
}

/// Learn a motion template from example ranges of stored motions (§7.2).
#[utoipa::path(post, path = "/v1/templates", tag = "templates", operation_id = "learn_template", request_body = LearnBody,
    responses((status = 201, description = "The learnt template", body = Template,
        headers(("Location" = String, description = "The template: `/v1/templates/{id}`"))), CommonErrors))]
pub async fn learn(
    State(engine): State<AppState>,
    Json(b): Json<LearnBody>,
) -> ApiResult<Response> {
    let labelled = b.negatives.unwrap_or_default() == Negatives::Labelled;
    let e = engine.clone();
    let rec = engine
        .cpu_cancellable(request_deadline(&engine), move |c| {
            let mut negatives: Vec<_> = b
                .negative_examples
                .unwrap_or_default()
                .into_iter()
                .map(Into::into)
                .collect();
            if labelled {
                negatives.extend(e.labelled_negatives(&b.name)?);
            }
            let examples = b.examples.into_iter().map(Into::into).collect();
            e.learn_template(&b.name, examples, b.delta, b.mirrored, negatives, c)
        })
        .await??;
    let at = super::location("/v1/templates", &rec.id);
    Ok((StatusCode::CREATED, at, Json(Template::from(rec))).into_response())
}

/// List templates (paged), by name, then id.
#[utoipa::path(get, path = "/v1/templates", tag = "templates", operation_id = "list_templates", params(PageParams),
    responses((status = 200, description = "A page of templates, by name, then id", body = TemplatePage), CommonErrors))]
pub async fn list(
    State(engine): State<AppState>,
    Query(page): Query<PageParams>,
) -> ApiResult<Json<TemplatePage>> {
    let page = page.checked()?;
    let listing = engine.list_templates(page.offset, page.limit)?;
    Ok(Json(TemplatePage::new(listing, page)))
}

/// One template.
#[utoipa::path(get, path = "/v1/templates/{id}", tag = "templates", operation_id = "get_template", params(("id" = String, Path, description = "Template id")),
    responses((status = 200, description = "The template", body = Template), CommonErrors))]
pub async fn get(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<Template>> {
    Ok(Json(engine.template(&id)?.into()))
}

/// Edit a template.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EditBody {
    /// New class name.
    pub name: Option<String>,
    /// New quantisation δ.
    pub delta: Option<f64>,
    /// New real-valued matrix and weights (validated: values in [0, 1],
    /// one per feature in each column, a weight > 0 per column). Its
    /// `calibration` is not taken: the stored one stays when the cells are
    /// unchanged and goes when they change.
    pub template: Option<TemplateMatrix>,
}

/// Edit a template's name, δ or matrix (validated).
#[utoipa::path(put, path = "/v1/templates/{id}", tag = "templates", operation_id = "edit_template", params(("id" = String, Path, description = "Template id")), request_body = EditBody,
    responses((status = 200, description = "The edited template", body = Template), CommonErrors))]
pub async fn edit(
    State(engine): State<AppState>,
    Path(id): Path<String>,
    Json(b): Json<EditBody>,
) -> ApiResult<Json<Template>> {
    Ok(Json(
        engine
            .update_template(&id, b.name, b.delta, b.template.map(Into::into))?
            .into(),
    ))
}

/// Delete a template.
#[utoipa::path(delete, path = "/v1/templates/{id}", tag = "templates", operation_id = "delete_template", params(("id" = String, Path, description = "Template id")),
    responses((status = 204, description = "Deleted"), CommonErrors))]
pub async fn delete(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    engine.delete_template(&id)?;
    Ok(StatusCode::NO_CONTENT)
}

/// Retrieval options.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RetrieveBody {
    /// Cost threshold τ ≥ 0 (default: the template's own τ_c, 0.1 when it has none).
    #[schema(minimum = 0.0)]
    pub tau: Option<f64>,
    /// Most hits, 1–100000 (default 100).
    #[schema(minimum = 1, maximum = 100_000)]
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub limit: Option<usize>,
    /// `none` (default): the subsequence DTW over every stored frame, exact.
    /// `keyframes`: only around ordered chains of the template's keyframes
    /// found through the index (algorithms.md §7.6) — much less work on a
    /// large store, but a performance lacking a keyframe can be missed.
    pub preselect: Option<Preselect>,
}

/// Hits of one template across all motions.
#[derive(Debug, Serialize, ToSchema)]
pub struct RetrieveResult {
    /// The threshold used.
    pub tau: f64,
    /// Hits, lowest cost first.
    pub hits: Vec<TemplateHit>,
    /// Server-side time in microseconds.
    pub took_us: u64,
    /// DP cells computed (template length × frames searched).
    pub cells_computed: u64,
    /// DP cells of a full retrieval over every stored frame.
    pub cells_total: u64,
}

/// Every hit of a template in the stored motions, by cost (§7.4–7.5).
#[utoipa::path(post, path = "/v1/templates/{id}/retrieve", tag = "templates", operation_id = "retrieve_template_hits", params(("id" = String, Path, description = "Template id")), request_body = RetrieveBody,
    responses((status = 200, description = "Hits, by cost", body = RetrieveResult), CommonErrors))]
pub async fn retrieve(
    State(engine): State<AppState>,
    Path(id): Path<String>,
    Json(b): Json<RetrieveBody>,
) -> ApiResult<Json<RetrieveResult>> {
    let t0 = std::time::Instant::now();
    let tau = check_tau(b.tau)?;
    let limit = super::error::check_limit(b.limit, 100, 100_000)?;
    let keyframes = b.preselect.unwrap_or_default() == Preselect::Keyframes;
    let e = engine.clone();
    let (tau, hits, cells_computed, cells_total) = engine
        .cpu_cancellable(request_deadline(&engine), move |c| {
            if keyframes {
                e.retrieve_keyframes(&id, tau, limit, c)
            } else {
                e.retrieve(&id, tau, limit, c)
            }
        })
        .await??;
    Ok(Json(RetrieveResult {
        tau,
        hits: hits.into_iter().map(TemplateHit::from).collect(),
        took_us: t0.elapsed().as_micros() as u64,
        cells_computed,
        cells_total,
    }))
}

/// Annotate a motion.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AnnotateBody {
    /// The motion.
    pub motion_id: String,
    /// Templates to use (default: all; none stored: no curves, no hits).
    #[schema(min_items = 1)]
    pub template_ids: Option<Vec<String>>,
    /// Cost threshold τ ≥ 0 for every class (default: each template's own
    /// τ_c, 0.1 for an uncalibrated one).
    #[schema(minimum = 0.0)]
    pub tau: Option<f64>,
    /// Keep a hit only where no other class has a clearly lower cost (a
    /// fifth lower) on an interval sharing half the shorter one's frames
    /// (default true). The Δ curves are the same either way.
    pub competitive: Option<bool>,
    /// Keep every n-th value of the curves, n ≥ 1 (default 1 = every 30 Hz
    /// frame).
    #[schema(minimum = 1)]
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub curve_step: Option<usize>,
}

impl AnnotateBody {
    /// Refuses what the schema refuses: τ < 0, a curve step of 0.
    pub(super) fn check(&self) -> ApiResult<()> {
        check_tau(self.tau)?;
        if self.curve_step == Some(0) {
            return Err(invalid_field("curve_step 0: keep every n-th value, n ≥ 1"));
        }
        Ok(())
    }
}

/// Δ curves (JSON arrays) and hits of a motion against chosen or all templates.
///
/// The same answer as a picture of the curves with τ and the hits:
/// `POST /v1/annotations.png` or `POST /v1/annotations.svg`.
#[utoipa::path(post, path = "/v1/annotations", tag = "templates", operation_id = "annotate_motion",
    request_body = AnnotateBody,
    responses((status = 200, description = "Curves and hits", body = Annotation), CommonErrors))]
pub async fn annotate(
    State(engine): State<AppState>,
    headers: axum::http::HeaderMap,
    Query(pq): Query<super::pictures::PictureQuery>,
    Json(b): Json<AnnotateBody>,
) -> ApiResult<axum::response::Response> {
    b.check()?;
    // `?format=png|svg` or `Accept: image/…` still answer the picture here
    // (curl); the spec has the picture operations for that.
    if let Some(format) = super::pictures::negotiate(&headers, pq.format.as_deref())? {
        return super::pictures::annotation_picture(engine, b, pq.width, format).await;
    }
    let competitive = b.competitive.unwrap_or(true);
    let e = engine.clone();
    let r = engine
        .cpu_cancellable(request_deadline(&engine), move |c| {
            e.annotate(
                &b.motion_id,
                b.template_ids.as_deref(),
                b.tau,
                competitive,
                b.curve_step.unwrap_or(1),
                c,
            )
        })
        .await??;
    Ok(Json(Annotation::from(r)).into_response())
}

/// Classify a motion (range).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ClassifyBody {
    /// The motion.
    pub motion_id: String,
    /// First native frame (default 0).
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub to_frame: Option<usize>,
    /// Or the start in seconds (≥ 0).
    #[schema(minimum = 0.0)]
    pub from_s: Option<f64>,
    /// Or the end in seconds (≥ 0).
    #[schema(minimum = 0.0)]
    pub to_s: Option<f64>,
    /// Templates to rank (default: all; none stored: an empty ranking and
    /// no label).
    #[schema(min_items = 1)]
    pub template_ids: Option<Vec<String>>,
    /// One threshold ≥ 0 for every class (default: each template's own
    /// τ_c, 0.1 for an uncalibrated one).
    #[schema(minimum = 0.0)]
    pub tau: Option<f64>,
    /// No label when another class, reaching its threshold or not, has a
    /// clearly lower cost (default true).
    pub competitive: Option<bool>,
}

/// The best class for a motion (range) — null when no class reaches its own
/// threshold — with the ranking of all classes.
#[utoipa::path(post, path = "/v1/classifications", tag = "templates", operation_id = "classify_motion", request_body = ClassifyBody,
    responses((status = 200, description = "The label (null: none of these) and the ranking, best first", body = Classification), CommonErrors))]
pub async fn classify(
    State(engine): State<AppState>,
    Json(b): Json<ClassifyBody>,
) -> ApiResult<Json<Classification>> {
    let tau = check_tau(b.tau)?;
    let example = crate::engine::templates::ExampleRef {
        motion_id: b.motion_id,
        from_frame: b.from_frame,
        to_frame: b.to_frame,
        from_s: b.from_s,
        to_s: b.to_s,
    };
    let e = engine.clone();
    let r = engine
        .cpu_cancellable(request_deadline(&engine), move |c| {
            e.classify(
                &example,
                b.template_ids.as_deref(),
                tau,
                b.competitive.unwrap_or(true),
                c,
            )
        })
        .await??;
    Ok(Json(r.into()))
}
