//! Pictures (PNG, SVG) of a motion's features, of a template, of annotation
//! curves and of query hits ([`crate::render`]).
//!
//! * `GET /v1/motions/{id}/features.png|.svg` (`rate`, a frame or time
//!   range, `width`);
//! * `GET /v1/templates/{id}/image.png|.svg` (`width`);
//! * `POST /v1/annotations.png|.svg` and `POST /v1/queries.png|.svg` (the
//!   body of `POST /v1/annotations` or `POST /v1/queries`, `width`): the
//!   curves or hits of the JSON answer as a picture.
//!
//! Each picture has operations of its own, one per format, whose 200 is
//! `type: string, format: binary` ([`PictureBytes`]), so that a generated
//! client returns the bytes. (For curl, `POST /v1/annotations` and `POST
//! /v1/queries` also answer a picture when asked with `?format=png|svg` or an
//! `Accept` header that prefers `image/png` or `image/svg+xml`
//! ([`negotiate`]); the spec leaves that out, since one operation with two
//! response shapes is what generators cannot handle.)
//!
//! Rendering runs on the engine's CPU pool; errors keep the JSON error shape.

use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::IntoParams;

use super::error::{ApiResult, CommonErrors};
use super::extract::{Json, Path, Query};
use super::queries::QueryBody;
use super::templates::AnnotateBody;
use super::AppState;
use crate::engine::query::QueryResult;
use crate::engine::{Error, Reason};
use crate::features::FeatureSet;
use crate::render::{
    self, CurveChart, CurveHit, CurveSeries, ImageFormat, RenderError, TimelineHit, TimelineRow,
};
use crate::templates::MotionTemplate;

use super::error::invalid_field as invalid;

fn render_err(e: RenderError) -> Error {
    match e {
        RenderError::Invalid(m) => Error::BadRequest {
            reason: Reason::InvalidField,
            message: m,
        },
        other => Error::Internal(other.to_string()),
    }
}

fn options(width: Option<u32>, title: Option<String>) -> render::Options {
    render::Options {
        width: width.unwrap_or(render::Options::default().width),
        title,
    }
}

fn picture_response(format: ImageFormat, bytes: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, format.content_type()),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        bytes,
    )
        .into_response()
}

/// Declares a picture operation twice: `$png` at `$path.png` answering
/// `image/png`, and `$svg` at `$path.svg` answering `image/svg+xml`, both
/// [`PictureBytes`] in the spec, each `$render(…, format).await`.
macro_rules! png_and_svg {
    (
        $method:ident $path:literal, $png:ident, $svg:ident,
        summary = $summary:literal, description = $description:literal,
        params($($params:tt)*), $(request_body = $body:ty,)?
        ok = $ok:literal,
        ($($arg:ident: $ty:ty),*) => $render:ident($($call:expr),*)
    ) => {
        png_and_svg!(@one $png, ImageFormat::Png, "image/png", "PNG", $method $path ".png",
            $summary, $description, ($($params)*), ($($body)?), $ok, ($($arg: $ty),*), $render($($call),*));
        png_and_svg!(@one $svg, ImageFormat::Svg, "image/svg+xml", "SVG", $method $path ".svg",
            $summary, $description, ($($params)*), ($($body)?), $ok, ($($arg: $ty),*), $render($($call),*));
    };
    (@one $name:ident, $format:expr, $ct:literal, $fmt:literal, $method:ident $path:literal $ext:literal,
        $summary:literal, $description:literal, ($($params:tt)*), ($($body:ty)?), $ok:literal,
        ($($arg:ident: $ty:ty),*), $render:ident($($call:expr),*)) => {
        #[doc = concat!($summary, " as ", $fmt, " (`", stringify!($method), " ", $path, $ext, "`).")]
        #[utoipa::path($method, path = concat!($path, $ext), tag = "pictures",
            summary = concat!($summary, " as ", $fmt), description = $description,
            params($($params)*), $(request_body = $body,)?
            responses((status = 200, description = $ok, body = inline(PictureBytes), content_type = $ct), CommonErrors))]
        pub async fn $name($($arg: $ty),*) -> ApiResult<Response> {
            $render($($call),*, $format).await
        }
    };
}

// The body of a picture answer in the spec, `type: string, format: binary`,
// which generated clients return as bytes (a bare `type: string` makes them
// decode a PNG as text).
/// The picture's bytes.
#[derive(utoipa::ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct PictureBytes(#[allow(dead_code)] Vec<u8>);

/// `?format=` and `?width=` of `POST /v1/annotations` and `POST /v1/queries`
/// (not in the spec: generated clients use the picture operations).
#[derive(Debug, Default, Deserialize)]
pub struct PictureQuery {
    /// `json` (default), `png` or `svg`; overrides the `Accept` header.
    pub format: Option<String>,
    /// Picture width in pixels (400–4000, default 1000).
    pub width: Option<u32>,
}

/// The picture format a request asks for, or `None` for JSON: `format`
/// (`json`, `png`, `svg`) wins; otherwise the `Accept` media range with the
/// highest q among `application/json`, `image/png` and `image/svg+xml`
/// (earlier wins ties; `*/*`, no header or only other types give JSON).
pub fn negotiate(headers: &HeaderMap, format: Option<&str>) -> ApiResult<Option<ImageFormat>> {
    if let Some(f) = format {
        return match f.to_ascii_lowercase().as_str() {
            "json" => Ok(None),
            other => ImageFormat::from_name(other)
                .map(Some)
                .ok_or_else(|| invalid(format!("format \"{f}\": expected json, png or svg"))),
        };
    }
    let accept = headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .collect::<Vec<_>>()
        .join(",");
    let mut best: Option<(f64, Option<ImageFormat>)> = None;
    for range in accept.split(',') {
        let mut parts = range.split(';');
        let media = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let q = parts
            .filter_map(|p| p.trim().strip_prefix("q=").map(str::to_string))
            .next()
            .and_then(|q| q.trim().parse::<f64>().ok())
            .unwrap_or(1.0);
        let choice = match media.as_str() {
            "application/json" => None,
            "image/png" => Some(ImageFormat::Png),
            "image/svg+xml" => Some(ImageFormat::Svg),
            _ => continue,
        };
        if q > 0.0 && best.is_none_or(|(bq, _)| q > bq) {
            best = Some((q, choice));
        }
    }
    Ok(best.and_then(|(_, c)| c))
}

/// Options of `GET /v1/motions/{id}/features.png|.svg`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct FeaturePictureParams {
    /// `native` (the file's rate, default) or `30`.
    #[param(inline)]
    pub rate: Option<super::motions::Rate>,
    /// First native frame (default 0).
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    pub to_frame: Option<usize>,
    /// Or the start time in seconds.
    pub from_s: Option<f64>,
    /// And the end time in seconds.
    pub to_s: Option<f64>,
    /// Picture width in pixels (400–4000, default 1000).
    #[param(minimum = 400, maximum = 4000)]
    pub width: Option<u32>,
}

/// The native frame range `from..=to` that `p` selects in `n` frames at `fps`.
fn frame_range(p: &FeaturePictureParams, n: usize, fps: f64) -> ApiResult<(usize, usize)> {
    if (p.from_frame.is_some() || p.to_frame.is_some()) && (p.from_s.is_some() || p.to_s.is_some())
    {
        return Err(invalid(
            "give frames (from_frame, to_frame) or seconds (from_s, to_s), not both",
        ));
    }
    let range = crate::engine::range::FrameRange {
        from_frame: p.from_frame,
        to_frame: p.to_frame,
        from_s: p.from_s,
        to_s: p.to_s,
    };
    Ok(range.resolve("the motion", n, fps)?)
}

async fn features_picture(
    engine: AppState,
    id: String,
    p: FeaturePictureParams,
    format: ImageFormat,
) -> ApiResult<Response> {
    let rate30 = p.rate.unwrap_or_default() == super::motions::Rate::Hz30;
    let rec = engine.motion(&id)?;
    let e = engine.clone();
    let id2 = id.clone();
    let m = engine.blocking(move || e.features(&id2, None)).await??;
    let (from, to) = frame_range(&p, m.n_frames(), m.fps())?;
    let bytes = engine
        .cpu(move || -> Result<Vec<u8>, Error> {
            let set = FeatureSet::standard();
            let mut cut = m.frames(from, to);
            if rate30 {
                cut = cut.decimate_to(30.0);
            }
            let title = format!(
                "{}: relational features, frames {from}–{to} ({} frames at {} Hz)",
                rec.name,
                cut.n_frames(),
                (cut.fps() * 100.0).round() / 100.0
            );
            let start_s = from as f64 / m.fps();
            let pic =
                render::feature_matrix_from(&cut, set, start_s, &options(p.width, Some(title)))
                    .map_err(render_err)?;
            pic.encode(format).map_err(render_err)
        })
        .await??;
    Ok(picture_response(format, bytes))
}

png_and_svg! {
    get "/v1/motions/{id}/features", render_feature_matrix_png, render_feature_matrix_svg,
    summary = "A motion's feature matrix",
    description = "Features × time, grouped by sub-index (black = on), of the whole motion or a frame or time range, at the native rate or 30 Hz.",
    params(("id" = String, Path, description = "Motion id"), FeaturePictureParams),
    ok = "The feature matrix (black = on)",
    (engine: State<AppState>, id: Path<String>, p: Query<FeaturePictureParams>) =>
        features_picture(engine.0, id.0, p.0)
}

/// `?width=` of the picture operations that take no other option.
#[derive(Debug, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct PictureWidth {
    /// Picture width in pixels (400–4000, default 1000).
    #[param(minimum = 400, maximum = 4000)]
    pub width: Option<u32>,
}

async fn template_picture(
    engine: AppState,
    id: String,
    p: PictureWidth,
    format: ImageFormat,
) -> ApiResult<Response> {
    let rec = engine.template(&id)?;
    let bytes = engine
        .cpu(move || -> Result<Vec<u8>, Error> {
            let t =
                MotionTemplate::try_from(rec.template.clone()).map_err(|e| Error::BadRequest {
                    reason: Reason::InvalidField,
                    message: e.to_string(),
                })?;
            let pic = render::template(
                &t,
                rec.delta,
                FeatureSet::standard(),
                &options(p.width, None),
            )
            .map_err(render_err)?;
            pic.encode(format).map_err(render_err)
        })
        .await??;
    Ok(picture_response(format, bytes))
}

png_and_svg! {
    get "/v1/templates/{id}/image", render_template_png, render_template_svg,
    summary = "A template",
    description = "The real-valued template in grey levels (black = 1) beside the quantised one (white 0, black 1, mid-grey don't care), like the paper's Fig. 21.",
    params(("id" = String, Path, description = "Template id"), PictureWidth),
    ok = "The template",
    (engine: State<AppState>, id: Path<String>, p: Query<PictureWidth>) =>
        template_picture(engine.0, id.0, p.0)
}

png_and_svg! {
    post "/v1/annotations", render_annotation_png, render_annotation_svg,
    summary = "The annotation of a motion",
    description = "The answer of `POST /v1/annotations` (same body) as a picture: one Δ curve per template (every 30 Hz frame; `curve_step` does not apply), the dashed τ and the hits, like the paper's Fig. 23.",
    params(PictureWidth), request_body = AnnotateBody,
    ok = "The Δ curves with τ and the hits",
    (engine: State<AppState>, p: Query<PictureWidth>, b: Json<AnnotateBody>) =>
        annotation_picture(engine.0, b.0, p.0.width)
}

png_and_svg! {
    post "/v1/queries", render_query_hits_png, render_query_hits_svg,
    summary = "The hits of a query",
    description = "The answer of `POST /v1/queries` (same body) as a picture: one row per motion (the motion of the best hit first), its length as a grey bar, the hits as bars labelled with their rank.",
    params(PictureWidth), request_body = QueryBody,
    ok = "The hits on a timeline",
    (engine: State<AppState>, p: Query<PictureWidth>, b: Json<QueryBody>) =>
        query_hits_picture(engine.0, b.0, p.0.width)
}

async fn query_hits_picture(
    engine: AppState,
    body: QueryBody,
    width: Option<u32>,
    format: ImageFormat,
) -> ApiResult<Response> {
    let result = super::queries::answer(&engine, body).await?;
    query_picture(engine, result, width, format).await
}

/// The picture of `POST /v1/annotations`: the Δ curves (every 30 Hz frame)
/// with τ and the hits
/// (`curve_step` does not apply).
pub async fn annotation_picture(
    engine: AppState,
    b: AnnotateBody,
    width: Option<u32>,
    format: ImageFormat,
) -> ApiResult<Response> {
    b.check()?;
    let AnnotateBody {
        motion_id,
        template_ids,
        tau,
        competitive,
        curve_step: _,
    } = b;
    let competitive = competitive.unwrap_or(true);
    let rec = engine.motion(&motion_id)?;
    let e = engine.clone();
    let bytes = engine
        .cpu_cancellable(
            super::queries::request_deadline(&engine),
            move |c| -> Result<Vec<u8>, Error> {
                let r = e.annotate(&motion_id, template_ids.as_deref(), tau, competitive, 1, c)?;
                // the chart draws one τ line: the request's, else the largest
                let tau = tau.unwrap_or_else(|| r.taus.values().copied().fold(0.0, f64::max));
                let chart = CurveChart {
                    fps: r.fps,
                    series: r
                        .curves
                        .iter()
                        .map(|(label, v)| CurveSeries {
                            label: label.clone(),
                            values: v.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect(),
                        })
                        .collect(),
                    tau,
                    hits: r
                        .hits
                        .iter()
                        .map(|h| CurveHit {
                            label: h.label.clone(),
                            start_frame: h.start_frame_30,
                            end_frame: h.end_frame_30,
                            cost: h.cost,
                        })
                        .collect(),
                };
                let title = format!(
                    "{}: Δ curves of {}, {} at τ = {tau}",
                    rec.name,
                    render::count_noun(chart.series.len(), "template"),
                    render::count_noun(chart.hits.len(), "hit")
                );
                let pic =
                    render::curves(&chart, &options(width, Some(title))).map_err(render_err)?;
                pic.encode(format).map_err(render_err)
            },
        )
        .await??;
    Ok(picture_response(format, bytes))
}

/// The picture of `POST /v1/queries`: the hits on a timeline, one row per
/// motion (the motion of the best hit first), ranks as labels.
pub async fn query_picture(
    engine: AppState,
    result: QueryResult,
    width: Option<u32>,
    format: ImageFormat,
) -> ApiResult<Response> {
    let e = engine.clone();
    let bytes = engine
        .cpu(move || -> Result<Vec<u8>, Error> {
            let mut rows: Vec<(String, TimelineRow)> = Vec::new();
            for (i, h) in result.hits.iter().enumerate() {
                let pos = match rows.iter().position(|(id, _)| *id == h.motion_id) {
                    Some(p) => p,
                    None => {
                        let duration_s = e.motion(&h.motion_id).ok().map(|m| m.duration_s);
                        rows.push((
                            h.motion_id.clone(),
                            TimelineRow {
                                label: h.name.clone(),
                                duration_s,
                                hits: Vec::new(),
                            },
                        ));
                        rows.len() - 1
                    }
                };
                rows[pos].1.hits.push(TimelineHit {
                    start_s: h.start_s,
                    end_s: h.end_s,
                    score: h.score,
                    rank: i + 1,
                });
            }
            let rows: Vec<TimelineRow> = rows.into_iter().map(|(_, r)| r).collect();
            let title = format!(
                "query: {} of {} in {}",
                result.hits.len(),
                render::count_noun(result.n_hits, "hit"),
                render::count_noun(rows.len(), "motion")
            );
            let pic =
                render::hits_timeline(&rows, &options(width, Some(title))).map_err(render_err)?;
            pic.encode(format).map_err(render_err)
        })
        .await??;
    Ok(picture_response(format, bytes))
}
