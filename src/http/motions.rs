//! `/v1/motions`: upload (202 + task), list, read, delete, features, trajectories.

use axum::extract::{Multipart, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::{ApiError, ApiResult, CommonErrors, ErrorCode};
use super::extract::{Json, Path, Query};
use super::page::{LabelCount, MotionPage, PageParams};
use super::wire::{Motion, Task};
use super::AppState;
use crate::engine::{MotionFilter, MotionSort, NamedFile, Upload};

/// The multipart form of `POST /v1/motions`.
#[derive(Debug, ToSchema)]
#[allow(dead_code)]
pub struct UploadForm {
    /// One or more motion files (.amc, .bvh or .c3d); repeat the field for several.
    #[schema(value_type = Vec<String>, format = Binary, min_items = 1)]
    motion: Vec<Vec<u8>>,
    /// The ASF skeleton of the AMC files.
    #[schema(value_type = String, format = Binary, required = false)]
    skeleton: Vec<u8>,
    /// Or the id of a stored skeleton.
    #[schema(required = false)]
    skeleton_id: String,
    /// Display name (single-motion uploads only; default: the file name).
    #[schema(required = false)]
    name: String,
    /// Class label for every motion of the upload.
    #[schema(required = false)]
    label: String,
    /// Frame rate override (AMC files carry none; default 120 Hz), at most
    /// `limits.max_fps`.
    #[schema(required = false, exclusive_minimum = 0.0)]
    fps: f64,
    /// A joint map (TOML or JSON) naming the standard joints of a BVH skeleton.
    #[schema(required = false)]
    joint_map: String,
    /// Length unit of BVH or C3D files: m, cm, mm, in, ft or metres per
    /// unit (default: BVH guessed, C3D the file's POINT:UNITS).
    #[schema(
        required = false,
        pattern = "^\\s*(m|cm|mm|in|ft|[0-9]*\\.?[0-9]+([eE][-+]?[0-9]+)?)\\s*$"
    )]
    unit: String,
    /// C3D: the built-in marker map that turns the markers into the
    /// standard joints (default: the one whose markers the file has; when
    /// none has them all, 400 `missing_markers` lists what each lacks).
    #[schema(required = false)]
    marker_map: MarkerMapName,
    /// C3D: the longest gap in a marker's samples (seconds) filled by
    /// linear interpolation (default 0.1); longer gaps leave the joints
    /// that need the marker unknown there.
    #[schema(required = false, minimum = 0.0)]
    max_gap_s: f64,
}

/// A built-in marker map (`config/markermaps/`).
#[derive(Debug, ToSchema)]
#[allow(dead_code)]
pub enum MarkerMapName {
    /// Vicon Plug-in Gait (39 markers, lower and upper body).
    #[schema(rename = "plug-in-gait")]
    PlugInGait,
    /// The HDM05 / CMU Vicon marker set.
    #[schema(rename = "hdm05")]
    Hdm05,
}

fn multipart_err(e: axum::extract::multipart::MultipartError) -> ApiError {
    let code = if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ErrorCode::PayloadTooLarge
    } else {
        ErrorCode::InvalidMultipart
    };
    ApiError::new(code, e.body_text())
}

/// Upload motions.
///
/// Parses every file while the request waits: a file that does not parse
/// fails the whole request with 400 (its line in `details`) and nothing is
/// stored. Otherwise the files and the task are written to disk and synced,
/// and only then is the answer 202, with a task that computes kinematics
/// and features and stores the motions; follow it at `/v1/tasks/{id}`. A
/// task interrupted by a stop or a crash runs again at the next start.
/// Identical uploads are stored once (the task lists them as `duplicates`).
/// When the queue is full (`ingest.queue_capacity`) or too many bodies are
/// being read (`ingest.max_inflight_mb`), the answer is 503 with
/// Retry-After and nothing is kept; a full disk answers 507.
#[utoipa::path(
    post,
    path = "/v1/motions",
    tag = "motions",
    request_body(content = UploadForm, content_type = "multipart/form-data"),
    responses(
        (status = 202, description = "Accepted: the task storing the motions", body = Task,
            headers(("Location" = String, description = "The task: `/v1/tasks/{id}`"))),
        CommonErrors
    )
)]
pub async fn upload_motions(
    State(engine): State<AppState>,
    headers: HeaderMap,
    multipart: Result<Multipart, axum::extract::multipart::MultipartRejection>,
) -> Response {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if !ct.to_ascii_lowercase().starts_with("multipart/form-data") {
        return ApiError::new(
            ErrorCode::UnsupportedMediaType,
            "uploads are multipart/form-data with a `motion` file field",
        )
        .into_response();
    }
    let mut multipart = match multipart {
        Ok(m) => m,
        Err(r) => return ApiError::new(ErrorCode::InvalidMultipart, r.body_text()).into_response(),
    };
    // The body is read only within the in-flight budget: its declared
    // length, or the body limit when it declares none.
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or_else(|| {
            let cfg = engine.config();
            cfg.server
                .body_limit_mb
                .min(cfg.ingest.max_inflight_mb)
                .saturating_mul(1 << 20)
        });
    let _admission = match engine.admit(declared) {
        Ok(a) => a,
        Err(e) => return refuse(e.into(), multipart).await,
    };
    let up = match read_upload(&mut multipart).await {
        Ok(up) => up,
        Err(e) => return refuse(e, multipart).await,
    };
    match engine.ingest(up).await {
        Ok(task) => {
            let at = super::location("/v1/tasks", &task.id);
            (StatusCode::ACCEPTED, at, Json(Task::from(task))).into_response()
        }
        Err(e) => ApiError::from(e).into_response(),
    }
}

/// How long a refused upload's remaining body is read and thrown away.
const DISCARD_BUDGET: std::time::Duration = std::time::Duration::from_secs(30);

/// Answers an upload refused before its body was read to the end.
///
/// A client still sending its body would meet a closed connection (a
/// broken pipe) instead of the answer, so the rest of the body is read and
/// dropped chunk by chunk, never held: within the body limit
/// (`server.body_limit_mb`) and [`DISCARD_BUDGET`]. If the body does not end
/// in time, the answer says `Connection: close`.
async fn refuse(err: ApiError, mut multipart: Multipart) -> Response {
    let drained = tokio::time::timeout(DISCARD_BUDGET, async {
        loop {
            match multipart.next_field().await {
                Ok(Some(mut field)) => loop {
                    match field.chunk().await {
                        Ok(Some(_)) => {}
                        Ok(None) => break,
                        Err(_) => return false,
                    }
                },
                Ok(None) => return true,
                Err(_) => return false,
            }
        }
    })
    .await
    .unwrap_or(false);
    let mut res = err.into_response();
    if !drained {
        res.headers_mut().insert(
            header::CONNECTION,
            header::HeaderValue::from_static("close"),
        );
    }
    res
}

/// Reads the form fields of an upload (see [`UploadForm`]).
async fn read_upload(multipart: &mut Multipart) -> ApiResult<Upload> {
    let mut up = Upload::default();
    while let Some(field) = multipart.next_field().await.map_err(multipart_err)? {
        let name = field.name().unwrap_or("").to_string();
        let file_name = field.file_name().map(|s| s.to_string());
        let bytes = field.bytes().await.map_err(multipart_err)?.to_vec();
        let text = || {
            String::from_utf8(bytes.clone()).map_err(|_| {
                ApiError::new(
                    ErrorCode::InvalidField,
                    format!("field `{name}` is not UTF-8 text"),
                )
            })
        };
        match name.as_str() {
            "motion" => up.motions.push(NamedFile {
                name: file_name.unwrap_or_else(|| "motion".into()),
                bytes,
            }),
            "skeleton" => {
                up.skeleton = Some(NamedFile {
                    name: file_name.unwrap_or_else(|| "skeleton.asf".into()),
                    bytes,
                })
            }
            "skeleton_id" => up.skeleton_id = Some(text()?.trim().to_string()),
            "name" => up.name = Some(text()?.trim().to_string()),
            "label" => up.label = Some(text()?.trim().to_string()),
            "joint_map" => up.joint_map = Some(text()?),
            "fps" | "max_gap_s" => {
                let t = text()?;
                let v = Some(t.trim().parse().map_err(|_| {
                    ApiError::new(
                        ErrorCode::InvalidField,
                        format!("{name} \"{}\" is not a number", t.trim()),
                    )
                })?);
                if name == "fps" {
                    up.fps = v;
                } else {
                    up.max_gap_s = v;
                }
            }
            "marker_map" => up.marker_map = Some(text()?.trim().to_string()),
            "unit" => {
                let t = text()?;
                let t = t.trim();
                let f = crate::mocap::unit_factor(t).or_else(|| t.parse::<f64>().ok());
                up.unit = Some(f.ok_or_else(|| {
                    ApiError::new(
                        ErrorCode::InvalidField,
                        format!("unit \"{t}\" is not m, cm, mm, in, ft or a number"),
                    )
                })?);
            }
            other => {
                return Err(ApiError::new(
                    ErrorCode::InvalidField,
                    format!("unknown form field `{other}`"),
                ))
            }
        }
    }
    Ok(up)
}

/// Most characters of the search text `q` of `GET /v1/motions`.
pub const MAX_QUERY_CHARS: usize = 1024;

/// Filtering and order of `GET /v1/motions` (paged with [`PageParams`]).
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Only motions with this label.
    label: Option<String>,
    /// Only motions whose name or label contains this text, ignoring case
    /// (at most 1024 characters; blank: every motion).
    #[param(max_length = 1024)]
    q: Option<String>,
    /// `id` (default), `name`, `label` (unlabelled motions last),
    /// `duration` or `created`; equal keys in id order.
    #[param(inline)]
    sort: Option<MotionSortKey>,
    /// `asc` (default) or `desc`.
    #[param(inline)]
    order: Option<SortOrder>,
}

/// The order of `GET /v1/motions`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotionSortKey {
    /// Motion id.
    #[default]
    Id,
    /// Name, ignoring case.
    Name,
    /// Label, ignoring case.
    Label,
    /// Duration.
    Duration,
    /// When stored (`created_at`).
    Created,
}

/// Ascending or descending.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SortOrder {
    /// Smallest first.
    #[default]
    Asc,
    /// Largest first.
    Desc,
}

impl ListParams {
    /// The engine's filter, or 422 `invalid_field` for a `q` too long.
    fn filter(self) -> ApiResult<MotionFilter> {
        if let Some(q) = &self.q {
            let n = q.chars().count();
            if n > MAX_QUERY_CHARS {
                return Err(ApiError::new(
                    ErrorCode::InvalidField,
                    format!("q has {n} characters; at most {MAX_QUERY_CHARS}"),
                ));
            }
        }
        let q = self
            .q
            .map(|q| q.trim().to_string())
            .filter(|q| !q.is_empty());
        Ok(MotionFilter {
            label: self.label,
            q,
            sort: match self.sort.unwrap_or_default() {
                MotionSortKey::Id => MotionSort::Id,
                MotionSortKey::Name => MotionSort::Name,
                MotionSortKey::Label => MotionSort::Label,
                MotionSortKey::Duration => MotionSort::Duration,
                MotionSortKey::Created => MotionSort::Created,
            },
            descending: self.order == Some(SortOrder::Desc),
        })
    }
}

/// List motions (paged; by id unless `sort`; optionally by label or text).
///
/// Each page also carries the summed duration of every matching motion and
/// the catalogue's labels with their counts (for a label filter).
#[utoipa::path(get, path = "/v1/motions", tag = "motions", params(PageParams, ListParams),
    responses((status = 200, description = "A page of motions, in the order asked for", body = MotionPage), CommonErrors))]
pub async fn list_motions(
    State(engine): State<AppState>,
    Query(page): Query<PageParams>,
    Query(p): Query<ListParams>,
) -> ApiResult<Json<MotionPage>> {
    let page = page.checked()?;
    let filter = p.filter()?;
    let e = engine.clone();
    let l = engine
        .blocking(move || e.list_motions(page.offset, page.limit, &filter))
        .await??;
    Ok(Json(MotionPage {
        results: l.page.items.into_iter().map(Motion::from).collect(),
        offset: page.offset,
        limit: page.limit,
        total: l.page.total,
        total_duration_s: l.total_duration_s,
        labels: l
            .labels
            .into_iter()
            .map(|(label, n_motions)| LabelCount { label, n_motions })
            .collect(),
    }))
}

/// One motion's catalogue record.
#[utoipa::path(get, path = "/v1/motions/{id}", tag = "motions", params(("id" = String, Path, description = "Motion id")),
    responses((status = 200, description = "The motion", body = Motion), CommonErrors))]
pub async fn get_motion(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<Motion>> {
    Ok(Json(engine.motion(&id)?.into()))
}

/// Most characters of a motion's name or label (after trimming).
pub const MAX_TEXT_CHARS: usize = 1024;

/// The changes of `PATCH /v1/motions/{id}`: a field left out stays as it is.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionPatch {
    /// New class label (trimmed, not empty, at most 1024 characters); `null`
    /// removes the label.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<String>, min_length = 1, max_length = 1024, pattern = "\\S")]
    pub label: Option<Option<String>>,
    /// New display name (trimmed, not empty, at most 1024 characters).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = String, min_length = 1, max_length = 1024, pattern = "\\S")]
    pub name: Option<String>,
}

/// A field that is present, whatever its value (`null` included): so
/// `Option<Option<T>>` tells a `null` from an absent field, and a plain
/// `Option<T>` refuses `null`.
fn present<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// `text` trimmed, or 422 `invalid_field` when empty or too long.
fn checked_text(field: &str, text: &str) -> ApiResult<String> {
    let t = text.trim();
    if t.is_empty() {
        return Err(ApiError::new(
            ErrorCode::InvalidField,
            format!("{field} must not be empty"),
        ));
    }
    let n = t.chars().count();
    if n > MAX_TEXT_CHARS {
        return Err(ApiError::new(
            ErrorCode::InvalidField,
            format!("{field} has {n} characters; at most {MAX_TEXT_CHARS} are kept"),
        ));
    }
    Ok(t.to_string())
}

/// Rename or relabel a motion.
///
/// The change is on disk (the motion's sidecar record, then the catalogue)
/// before the answer, and kept by restarts and rebuilds from the stored
/// files; label filters and query hits (which carry the name) see it from
/// the answer on. A `label` of `null` removes the label; an empty name or
/// label is 422 `invalid_field`.
#[utoipa::path(patch, path = "/v1/motions/{id}", tag = "motions", params(("id" = String, Path, description = "Motion id")),
    request_body = MotionPatch,
    responses((status = 200, description = "The motion as changed", body = Motion), CommonErrors))]
pub async fn update_motion(
    State(engine): State<AppState>,
    Path(id): Path<String>,
    Json(b): Json<MotionPatch>,
) -> ApiResult<Json<Motion>> {
    let name = b
        .name
        .as_deref()
        .map(|n| checked_text("name", n))
        .transpose()?;
    let label = match b.label {
        None => None,
        Some(None) => Some(None),
        Some(Some(l)) => Some(Some(checked_text("label", &l)?)),
    };
    Ok(Json(engine.patch_motion(&id, name, label).await?.into()))
}

/// Delete a motion (its record, features and, unless shared, its file).
#[utoipa::path(delete, path = "/v1/motions/{id}", tag = "motions", params(("id" = String, Path, description = "Motion id")),
    responses((status = 204, description = "Deleted"), CommonErrors))]
pub async fn delete_motion(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    engine.delete(&id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Options of `GET /v1/motions/{id}/features`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FeatureParams {
    /// `native` (the file's rate, default) or `30` (the 30 Hz matrix of the index and templates).
    #[param(inline)]
    rate: Option<Rate>,
    /// `rows` (default: one integer per frame, bit i − 1 = Fi) or `matrix` (0/1 per feature per frame).
    #[param(inline)]
    format: Option<FeatureLayout>,
}

/// The frame rate of feature rows.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
pub enum Rate {
    /// The file's own rate.
    #[default]
    #[serde(rename = "native")]
    Native,
    /// 30 Hz, the rate of the index and the templates.
    #[serde(rename = "30")]
    Hz30,
}

/// How feature rows are written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FeatureLayout {
    /// One integer per frame, bit i − 1 = Fi.
    #[default]
    Rows,
    /// One 0/1 array per frame.
    Matrix,
}

/// Which points trajectories give.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JointChoice {
    /// The 22 standard joints.
    #[default]
    Standard,
    /// The standard joints and every bone or joint of the file.
    All,
}

/// A motion's relational features.
#[derive(Debug, Serialize, ToSchema)]
pub struct FeaturesView {
    /// The motion.
    pub motion_id: String,
    /// Frames per second of the rows.
    pub fps: f64,
    /// Number of frames.
    pub n_frames: usize,
    /// Feature ids (Table 1 numbering), in bit order.
    pub features: Vec<u8>,
    /// One integer per frame: bit i − 1 set = feature Fi on (when `format=rows`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rows: Option<Vec<u64>>,
    /// One 0/1 array per frame, in `features` order (when `format=matrix`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub matrix: Option<Vec<Vec<u8>>>,
}

/// The 39 relational features of a motion, per frame.
#[utoipa::path(get, path = "/v1/motions/{id}/features", tag = "motions",
    params(("id" = String, Path, description = "Motion id"), FeatureParams),
    responses((status = 200, description = "The feature matrix", body = FeaturesView), CommonErrors))]
pub async fn get_features(
    State(engine): State<AppState>,
    Path(id): Path<String>,
    Query(p): Query<FeatureParams>,
) -> ApiResult<Json<FeaturesView>> {
    let rate = (p.rate.unwrap_or_default() == Rate::Hz30).then_some(30.0);
    let matrix = p.format.unwrap_or_default() == FeatureLayout::Matrix;
    let e = engine.clone();
    let id2 = id.clone();
    let m = engine.blocking(move || e.features(&id2, rate)).await??;
    let ids: Vec<u8> = m.feature_ids().collect();
    let (rows, mat) = if matrix {
        (
            None,
            Some(
                m.rows()
                    .iter()
                    .map(|r| ids.iter().map(|&f| ((r >> (f - 1)) & 1) as u8).collect())
                    .collect(),
            ),
        )
    } else {
        (Some(m.rows().to_vec()), None)
    };
    Ok(Json(FeaturesView {
        motion_id: id,
        fps: m.fps(),
        n_frames: m.n_frames(),
        features: ids,
        rows,
        matrix: mat,
    }))
}

/// Options of `GET /v1/motions/{id}/trajectories`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryParams {
    /// `standard` (the 22 standard joints, default) or `all` (plus every bone / joint).
    #[param(inline)]
    joints: Option<JointChoice>,
    /// First frame of the page (the file's own rate, 0-based; default 0).
    /// At most `total_frames`.
    from_frame: Option<usize>,
    /// Frames in the page (default and at most `limits.max_response_frames`;
    /// more is 422 `limit_exceeded`). The page ends early at the motion's end.
    #[param(minimum = 1)]
    n_frames: Option<usize>,
}

/// Joint positions over time (metres, Y up): one page of frames.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrajectoriesView {
    /// Frames per second.
    pub fps: f64,
    /// Point names.
    pub joints: Vec<String>,
    /// `[frame][joint][x, y, z]`: frames `from_frame` to `from_frame + n_frames − 1`.
    pub positions: Vec<Vec<[f32; 3]>>,
    /// Index (into `joints`) of each point's parent, `null` for the root:
    /// the bones to draw. The 22 standard joints use the standard tree
    /// (hips and belly from the root, shoulders from the neck); the extra
    /// points of `joints=all` use the skeleton's own hierarchy.
    pub parents: Vec<Option<usize>>,
    /// First frame of this page.
    pub from_frame: usize,
    /// Frames in this page (the length of `positions`).
    pub n_frames: usize,
    /// Frames of the whole motion.
    pub total_frames: usize,
    /// `from_frame` of the next page, `null` on the last page.
    pub next_from_frame: Option<usize>,
    /// C3D motions only: the samples of this page that are not measured,
    /// as `[frame, point]` (frame at the native rate, point an index into
    /// `joints`): a joint whose markers are missing there, a marker absent
    /// there (and not filled). Their `positions` hold the nearest measured
    /// sample of the point, before, else after.
    pub unknown: Option<Vec<[usize; 2]>>,
}

/// Parent of each standard joint (index into [`crate::mocap::StandardJoint::ALL`]):
/// the tree the UI draws.
const STANDARD_PARENTS: [Option<usize>; 22] = [
    None,     // root
    Some(0),  // lhip
    Some(0),  // rhip
    Some(1),  // lknee
    Some(2),  // rknee
    Some(3),  // lankle
    Some(4),  // rankle
    Some(5),  // ltoes
    Some(6),  // rtoes
    Some(0),  // belly
    Some(9),  // chest
    Some(10), // neck
    Some(11), // head
    Some(12), // headtop
    Some(11), // lshoulder
    Some(11), // rshoulder
    Some(14), // lelbow
    Some(15), // relbow
    Some(16), // lwrist
    Some(17), // rwrist
    Some(18), // lfingers
    Some(19), // rfingers
];

/// Parents of the points of `tr`: the standard tree for the first 22, and
/// for every further point (named after its skeleton joint, perhaps with
/// `suffix`) the point of its skeleton parent.
fn point_parents(
    tr: &crate::mocap::Trajectories,
    skel: &crate::mocap::Skeleton,
    suffix: &str,
) -> Vec<Option<usize>> {
    let names = tr.names();
    let n_std = STANDARD_PARENTS.len().min(names.len());
    let mut out: Vec<Option<usize>> = STANDARD_PARENTS[..n_std].to_vec();
    let find = |joint: &str| -> Option<usize> {
        let suffixed = format!("{joint}{suffix}");
        (n_std..names.len())
            .find(|&k| names[k] == suffixed)
            .or_else(|| (n_std..names.len()).find(|&k| names[k] == joint))
            .or_else(|| (0..n_std).find(|&k| names[k] == joint))
    };
    for name in &names[n_std..] {
        let base = name.strip_suffix(suffix).unwrap_or(name);
        let parent = skel
            .joints
            .iter()
            .find(|j| j.name == base || j.name == *name)
            .and_then(|j| j.parent)
            .and_then(|p| find(&skel.joints[p].name));
        out.push(parent);
    }
    out
}

/// The serialised answer: the trajectories plus the parents and the page.
#[derive(Serialize)]
struct TrajectoriesOut<'a> {
    #[serde(flatten)]
    tr: &'a crate::mocap::Trajectories,
    parents: Vec<Option<usize>>,
    from_frame: usize,
    n_frames: usize,
    total_frames: usize,
    next_from_frame: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    unknown: Option<Vec<[usize; 2]>>,
}

/// Frames `from..to` of `m` as a motion of their own (forward kinematics is
/// per frame, so a page costs only its own frames).
fn frame_range(
    m: &crate::mocap::Motion,
    from: usize,
    to: usize,
) -> Result<crate::mocap::Motion, crate::engine::Error> {
    let nc = m.skeleton().n_channels();
    let values = m.values()[from * nc..to * nc].to_vec();
    crate::mocap::Motion::new(m.skeleton_arc().clone(), m.fps(), m.angle_unit(), values)
        .map_err(crate::engine::Error::Internal)
}

/// A motion's joint positions (forward kinematics of the stored file), one
/// page of frames at a time.
///
/// A page holds at most `limits.max_response_frames` frames; follow
/// `next_from_frame` until it is `null` for the whole motion. For a C3D
/// motion the joints are the marker map's, and `joints=all` adds every
/// marker under its label (metres, y up; no parent); `unknown` lists the
/// samples that were not measured.
#[utoipa::path(get, path = "/v1/motions/{id}/trajectories", tag = "motions",
    params(("id" = String, Path, description = "Motion id"), TrajectoryParams),
    responses((status = 200, description = "Joint positions of a page of frames", body = TrajectoriesView), CommonErrors))]
pub async fn get_trajectories(
    State(engine): State<AppState>,
    Path(id): Path<String>,
    Query(p): Query<TrajectoryParams>,
    fault: Option<axum::Extension<super::Fault>>,
) -> ApiResult<axum::response::Response> {
    let all = p.joints.unwrap_or_default() == JointChoice::All;
    let cap = engine.config().limits.max_response_frames;
    let want = match p.n_frames {
        None => cap,
        Some(0) => return Err(ApiError::new(ErrorCode::InvalidField, "n_frames must be at least 1")),
        Some(n) if n > cap => {
            return Err(crate::engine::Error::LimitExceeded {
                limit: "limits.max_response_frames",
                message: format!(
                    "n_frames {n} is more than the {cap} frames one page may hold; page with from_frame"
                ),
            }
            .into())
        }
        Some(n) => n,
    };
    let from = p.from_frame.unwrap_or(0);
    let rec = engine.motion(&id)?;
    if from > rec.n_frames {
        return Err(ApiError::new(
            ErrorCode::InvalidField,
            format!(
                "from_frame {from} is past the end of the motion ({} frames)",
                rec.n_frames
            ),
        ));
    }
    super::Fault::pause(fault.map(|f| f.0)).await;
    let e = engine.clone();
    let result = engine
        .cpu(move || -> Result<Vec<u8>, crate::engine::Error> {
            if rec.format == "c3d" {
                return c3d_page(&e, &rec, from, want, all);
            }
            let m = e.reload(&rec)?;
            let total = m.n_frames();
            let from = from.min(total);
            let to = from.saturating_add(want).min(total);
            let page = frame_range(&m, from, to)?;
            let jm = rec
                .joint_map
                .as_deref()
                .map(|t| crate::mocap::JointMap::parse(t, "joint_map"))
                .transpose()?;
            let tr = if all {
                crate::mocap::load::all_trajectories(&page, jm.as_ref())?
            } else {
                crate::mocap::load::standard_trajectories(&page, jm.as_ref())?.into_trajectories()
            };
            let suffix = match m.skeleton().format {
                crate::mocap::SkeletonFormat::Asf => "_bone",
                crate::mocap::SkeletonFormat::Bvh => "_joint",
            };
            let parents = point_parents(&tr, m.skeleton(), suffix);
            page_json(&tr, parents, from..to, total, None)
        })
        .await
        .and_then(|r| r);
    // Deleted while we read it (the catalogue lookup above came first): the
    // motion is gone, a 404 whether its file could still be read or not
    // (not the 500 of a stored file gone missing).
    if let Err(gone @ crate::engine::Error::NotFound { .. }) = engine.motion(&id) {
        return Err(gone.into());
    }
    let body = result?;
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

/// A page of a C3D motion's trajectories ([`get_trajectories`]): the 22
/// joints, then with `all` every marker.
fn c3d_page(
    e: &crate::engine::Engine,
    rec: &crate::store::MotionRecord,
    from: usize,
    want: usize,
    all: bool,
) -> Result<Vec<u8>, crate::engine::Error> {
    use crate::mocap::StandardJoint;
    let r = e.reload_c3d(rec)?;
    let total = r.joints.trajectories.n_frames();
    let from = from.min(total);
    let to = from.saturating_add(want).min(total);
    let mut tr = r
        .joints
        .trajectories
        .slice_frames(from, to)
        .into_trajectories();
    let mut parents = STANDARD_PARENTS.to_vec();
    let nj = StandardJoint::COUNT;
    let nm = r.markers.n_points();
    let mut unknown = Vec::new();
    for t in from..to {
        for j in 0..nj {
            if !r.joints.known[t * nj + j] {
                unknown.push([t, j]);
            }
        }
        if all {
            for k in 0..nm {
                if !r.present[t * nm + k] {
                    unknown.push([t, nj + k]);
                }
            }
        }
    }
    if all {
        tr.append_points(&r.markers.slice_frames(from, to));
        parents.extend(std::iter::repeat_n(None, nm));
    }
    page_json(&tr, parents, from..to, total, Some(unknown))
}

/// The JSON of a trajectories page: frames `page` of `total`.
fn page_json(
    tr: &crate::mocap::Trajectories,
    parents: Vec<Option<usize>>,
    page: std::ops::Range<usize>,
    total: usize,
    unknown: Option<Vec<[usize; 2]>>,
) -> Result<Vec<u8>, crate::engine::Error> {
    let out = TrajectoriesOut {
        tr,
        parents,
        from_frame: page.start,
        n_frames: page.len(),
        total_frames: total,
        next_from_frame: (page.end < total).then_some(page.end),
        unknown,
    };
    serde_json::to_vec(&out)
        .map_err(|e| crate::engine::Error::Internal(format!("serialising trajectories: {e}")))
}

/// One F-segment: a maximal run of 30 Hz frames with one feature vector of
/// the sub-index, as native frames, 30 Hz frames (`*_30`) and seconds.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Segment {
    /// The run's feature vector: bit i is the i-th feature of the
    /// sub-index's `features`.
    pub code: u32,
    /// First frame at the motion's native rate.
    pub start_frame: usize,
    /// Last frame (inclusive) at the native rate: the frame before the next
    /// segment's first, or the motion's last.
    pub end_frame: usize,
    /// First 30 Hz frame (an index into the 30 Hz features, curves and segments).
    pub start_frame_30: usize,
    /// Last 30 Hz frame (inclusive).
    pub end_frame_30: usize,
    /// Start in seconds (`start_frame / fps`).
    pub start_s: f64,
    /// End in seconds: the end of the last frame (`(end_frame + 1) / fps`).
    pub end_s: f64,
}

/// One sub-index's segmentation of a motion.
#[derive(Debug, Serialize, ToSchema)]
pub struct SubIndexSegments {
    /// `upper`, `lower` or `mix`.
    pub sub_index: String,
    /// Feature ids of the sub-index; bit i of a code is the i-th of these.
    pub features: Vec<u8>,
    /// The segments, in time order; together they cover every frame.
    pub segments: Vec<Segment>,
}

/// A motion's F-segmentation per sub-index (§5.1).
#[derive(Debug, Serialize, ToSchema)]
pub struct SegmentsView {
    /// The motion.
    pub motion_id: String,
    /// Native frame rate: the rate of `start_frame` and `end_frame`.
    pub fps: f64,
    /// Frames at the native rate.
    pub n_frames: usize,
    /// Rate of the `*_30` frames: the native rate over the decimation step
    /// round(fps / 30) (30 for 120 Hz motions).
    pub fps_30: f64,
    /// Frames at that rate.
    pub n_frames_30: usize,
    /// One entry per sub-index.
    pub sub_indices: Vec<SubIndexSegments>,
}

/// The F-segments of a motion in each sub-index: maximal runs of equal
/// feature vectors at 30 Hz (the index's segmentation), each with its
/// native frames, its 30 Hz frames and its times.
#[utoipa::path(get, path = "/v1/motions/{id}/segments", tag = "motions",
    params(("id" = String, Path, description = "Motion id")),
    responses((status = 200, description = "Segments per sub-index", body = SegmentsView), CommonErrors))]
pub async fn get_segments(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<SegmentsView>> {
    use crate::features::SubIndex;
    let e = engine.clone();
    let id2 = id.clone();
    let native = engine.blocking(move || e.features(&id2, None)).await??;
    let step = native.decimation_step(30.0);
    let m = native.decimate_to(30.0);
    let (fps, n) = (native.fps(), native.n_frames());
    let segment = |g: &crate::segment::Segment| {
        let (s30, len) = (g.start as usize, g.len as usize);
        let e30 = s30 + len.max(1) - 1;
        let start_frame = (s30 * step).min(n.saturating_sub(1));
        let end_frame = ((e30 + 1) * step - 1).min(n.saturating_sub(1));
        Segment {
            code: g.code,
            start_frame,
            end_frame,
            start_frame_30: s30,
            end_frame_30: e30,
            start_s: start_frame as f64 / fps,
            end_s: (end_frame + 1) as f64 / fps,
        }
    };
    let sub_indices = SubIndex::ALL
        .iter()
        .map(|s| {
            let p = crate::segment::BitProjection::sub_index(*s);
            let segs = crate::segment::segment_rows(m.rows(), &p);
            SubIndexSegments {
                sub_index: s.name().to_string(),
                features: (0..64u8)
                    .filter(|b| p.mask() >> b & 1 == 1)
                    .map(|b| b + 1)
                    .collect(),
                segments: segs.iter().map(&segment).collect(),
            }
        })
        .collect();
    Ok(Json(SegmentsView {
        motion_id: id,
        fps,
        n_frames: n,
        fps_30: m.fps(),
        n_frames_30: m.n_frames(),
        sub_indices,
    }))
}
