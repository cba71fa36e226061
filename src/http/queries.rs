//! `POST /v1/queries`: query by example (a stored motion's frame or time
//! range, or an uploaded clip) or by an explicit feature progression.

use axum::extract::State;
use base64::Engine as _;
use serde::Deserialize;
use utoipa::ToSchema;

use super::error::{ApiResult, CommonErrors};
use super::extract::{Json, Query};
use super::AppState;
use crate::cancel::Cancel;
use crate::engine::query::{Example, PreparedQuery, QueryRequest, QueryResult};
use crate::engine::{faults, Engine, Error};
use crate::index::{FeatureMask, Mode, PartialVector};

/// A clip sent with the query instead of a stored motion.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ClipBody {
    /// File name (its extension tells the format: .bvh, or .amc with `skeleton_id`).
    pub file_name: String,
    /// The file's bytes, base64.
    pub content_base64: String,
    /// The stored ASF skeleton of an AMC clip.
    pub skeleton_id: Option<String>,
    /// Joint map (TOML or JSON) of a BVH clip.
    pub joint_map: Option<String>,
    /// Frame-rate override.
    pub fps: Option<f64>,
}

/// The example of a query by example.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ExampleBody {
    /// A stored motion…
    pub motion_id: Option<String>,
    /// …or an uploaded clip.
    pub clip: Option<ClipBody>,
    /// First native frame of the example (default 0).
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub to_frame: Option<usize>,
    /// Or the start time in seconds.
    pub from_s: Option<f64>,
    /// And the end time in seconds.
    pub to_s: Option<f64>,
}

/// A query.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct QueryBody {
    /// Query by example…
    pub example: Option<ExampleBody>,
    /// …or by an explicit progression of partial feature vectors, each like
    /// `"F17=1,F20=0"` (unlisted features are don't-care).
    pub progression: Option<Vec<String>>,
    /// Features compared (Table 1 ids, 1–39); default all 39.
    #[schema(min_items = 1, inline, value_type = Option<Vec<FeatureId>>)]
    pub features: Option<Vec<u32>>,
    /// Or a body part / sub-index: left-arm, right-arm, arms, left-leg,
    /// right-leg, legs, torso, upper, lower, mix, all (joined with `+`).
    pub body_part: Option<String>,
    /// `exact`, `fuzzy` or `adaptive` (default).
    pub mode: Option<QueryMode>,
    /// Query positions allowed to fail (exact and fuzzy modes).
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub mismatches: Option<usize>,
    /// `length` (segment-length agreement, default) or `dtw` (frame-level DTW on the selected features).
    pub rank: Option<Rank>,
    /// Most hits returned, 1–10000 (default 50).
    #[schema(minimum = 1, maximum = 10_000)]
    #[serde(default, deserialize_with = "super::wire::int::opt")]
    pub limit: Option<usize>,
}

/// A feature id of Table 1.
#[derive(ToSchema)]
#[schema(minimum = 1, maximum = 39)]
#[allow(dead_code)]
pub struct FeatureId(u32);

/// How hits must match (§5–§6).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum QueryMode {
    /// The query's feature sequence exactly (§5).
    Exact,
    /// Each position among a set of allowed vectors (§6.1).
    Fuzzy,
    /// Fuzzy with the database's segments merged where the mask makes them
    /// equal (§6.3–6.4).
    #[default]
    Adaptive,
}

/// How hits are ranked.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Rank {
    /// Segment-length agreement.
    #[default]
    Length,
    /// Frame-level DTW on the selected features.
    Dtw,
}

/// The deadline of CPU work started by a request: `server.request_timeout_s`
/// (the request's own timeout drops it then too; this stops work that
/// nobody awaits any more even if it was handed on).
pub(crate) fn request_deadline(engine: &Engine) -> Option<std::time::Duration> {
    Some(std::time::Duration::from_secs(
        engine.config().server.request_timeout_s,
    ))
}

/// Where a query is answered.
enum Stage {
    /// Here, already (small).
    Done(QueryResult),
    /// On the CPU pool.
    Pool(PreparedQuery),
}

use super::error::invalid_field as invalid;

/// Run a query.
///
/// Example: `{"example": {"motion_id": "m…", "from_s": 1.0, "to_s": 2.5},
/// "body_part": "legs", "mode": "adaptive"}`. Hits carry the motion, native
/// frames, seconds and a score (higher is better), best first.
///
/// The same answer as a picture of the hits on a timeline:
/// `POST /v1/queries.png` or `POST /v1/queries.svg`.
#[utoipa::path(post, path = "/v1/queries", tag = "queries", request_body = QueryBody,
    responses((status = 200, description = "Hits, best first", body = super::wire::QueryResult), CommonErrors))]
pub async fn run_query(
    State(engine): State<AppState>,
    headers: axum::http::HeaderMap,
    Query(pq): Query<super::pictures::PictureQuery>,
    Json(body): Json<QueryBody>,
) -> ApiResult<axum::response::Response> {
    use axum::response::IntoResponse;
    // `?format=png|svg` or `Accept: image/…` still answer the picture here
    // (curl); the spec has the picture operations for that.
    let picture = super::pictures::negotiate(&headers, pq.format.as_deref())?;
    let result = answer(&engine, body).await?;
    match picture {
        Some(format) => super::pictures::query_picture(engine, result, pq.width, format).await,
        None => Ok(Json(super::wire::QueryResult::from(result)).into_response()),
    }
}

/// The hits of a query (JSON or picture alike).
pub(crate) async fn answer(engine: &AppState, body: QueryBody) -> ApiResult<QueryResult> {
    let mask = match (&body.features, &body.body_part) {
        (Some(_), Some(_)) => return Err(invalid("give `features` or `body_part`, not both")),
        (Some(ids), None) => FeatureMask::from_ids(ids).map_err(|e| invalid(e.to_string()))?,
        (None, Some(p)) => FeatureMask::parse(p).map_err(|e| invalid(e.to_string()))?,
        (None, None) => FeatureMask::ALL,
    };
    let k = body.mismatches.unwrap_or(0);
    let mode = match (body.mode.unwrap_or_default(), k) {
        (QueryMode::Exact, 0) => Mode::Exact,
        (QueryMode::Fuzzy, 0) => Mode::Fuzzy,
        (QueryMode::Exact | QueryMode::Fuzzy, k) => Mode::Mismatch { k },
        (QueryMode::Adaptive, 0) => Mode::Adaptive,
        (QueryMode::Adaptive, _) => {
            return Err(invalid(
                "mismatches apply to exact and fuzzy queries, not adaptive ones",
            ))
        }
    };
    let dtw_rerank = body.rank.unwrap_or_default() == Rank::Dtw;
    let limit = super::error::check_limit(body.limit, 50, 10_000)?;
    let progression = match &body.progression {
        Some(steps) => steps
            .iter()
            .map(|s| PartialVector::parse(s).map_err(|e| invalid(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    let example = match (body.example, progression.is_empty()) {
        (Some(_), false) => return Err(invalid("give an `example` or a `progression`, not both")),
        (None, true) => return Err(invalid("a query needs an `example` or a `progression`")),
        (None, false) => None,
        (Some(ex), true) => Some(example_of(engine, ex).await?),
    };
    let req = QueryRequest {
        example,
        progression,
        mask,
        mode,
        dtw_rerank,
        limit,
    };
    // A small query runs right here (well under 0.1 ms); a large one, or one
    // with DTW re-ranking, on the CPU pool so it never holds up this worker,
    // stopped when the client goes away or the deadline passes. A panic here
    // is caught as on the pool: 500, and the server goes on.
    let stage =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<Stage, Error> {
            let prepared = engine.prepare_query(&req)?;
            Ok(if prepared.is_small() {
                Stage::Done(engine.run_query(prepared, &Cancel::never())?)
            } else {
                Stage::Pool(prepared)
            })
        }))
        .map_err(|p| faults::contained("query", engine.metrics().cpu(), p))??;
    Ok(match stage {
        Stage::Done(r) => r,
        Stage::Pool(prepared) => {
            let e = engine.clone();
            engine
                .cpu_cancellable(request_deadline(engine), move |c| e.run_query(prepared, c))
                .await??
        }
    })
}

async fn example_of(engine: &AppState, ex: ExampleBody) -> ApiResult<Example> {
    let (fps, n) = match (&ex.motion_id, &ex.clip) {
        (Some(id), None) => {
            let m = engine.motion(id)?;
            (m.fps, m.n_frames)
        }
        (None, Some(_)) => (0.0, 0),
        _ => return Err(invalid("an example is either a `motion_id` or a `clip`")),
    };
    let range = crate::engine::range::FrameRange {
        from_frame: ex.from_frame,
        to_frame: ex.to_frame,
        from_s: ex.from_s,
        to_s: ex.to_s,
    };
    let clip_features = match ex.clip {
        None => None,
        Some(c) => {
            // Parsing a clip holds its bytes, motion and trajectories: it
            // shares the in-flight budget with uploads (503 when spent).
            let _admission = engine.admit(c.content_base64.len() as u64)?;
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(c.content_base64.as_bytes())
                .map_err(|e| invalid(format!("clip.content_base64: {e}")))?;
            let e = engine.clone();
            let fm = engine
                .cpu(move || -> Result<crate::features::FeatureMatrix, Error> {
                    use crate::mocap::{LoadOptions, MocapFormat, SkeletonSource, Source};
                    let joint_map = c
                        .joint_map
                        .as_deref()
                        .map(|t| crate::mocap::JointMap::parse(t, "joint_map"))
                        .transpose()?;
                    let skeleton = match &c.skeleton_id {
                        Some(sid) => Some(e.stored_skeleton(sid)?.1),
                        None => None,
                    };
                    let opts = LoadOptions {
                        // A clip with a stored skeleton is its AMC motion.
                        format: skeleton.as_ref().map(|_| MocapFormat::Amc),
                        fps: c.fps,
                        joint_map,
                        limits: (&e.config().limits).into(),
                        ..Default::default()
                    };
                    let src = Source {
                        name: &c.file_name,
                        bytes: &bytes,
                    };
                    let skeleton = skeleton
                        .as_ref()
                        .map_or(SkeletonSource::None, SkeletonSource::Parsed);
                    let loaded = crate::mocap::load(src, skeleton, &opts)?;
                    if loaded.format == MocapFormat::C3d {
                        return Err(crate::mocap::Error::Format {
                            file: c.file_name.clone(),
                            message: "a C3D file holds markers, not a skeleton's motion; it is read with a marker map".into(),
                        }
                        .into());
                    }
                    Ok(crate::features::FeatureSet::standard().compute_loaded(&loaded))
                })
                .await??;
            Some(fm)
        }
    };
    let (n, fps) = clip_features
        .as_ref()
        .map_or((n, fps), |f| (f.n_frames(), f.fps()));
    let (from, to) = range.resolve("the example", n, fps)?;
    let (from, to) = (Some(from), Some(to));
    Ok(match (ex.motion_id, clip_features) {
        (Some(motion_id), _) => Example::Stored {
            motion_id,
            from,
            to,
        },
        (None, Some(features)) => Example::Clip { features, from, to },
        (None, None) => unreachable!("checked above"),
    })
}
