//! `/v1/skeletons`: the stored ASF skeletons, to pick the `skeleton_id` of
//! an AMC upload (BVH files carry their own skeleton; they are not stored
//! apart).

use axum::extract::State;
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiResult, CommonErrors};
use super::extract::{Json, Path, Query};
use super::page::{PageParams, SkeletonPage};
use super::AppState;
use crate::engine::SkeletonInfo;

/// A stored skeleton.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SkeletonView {
    /// Skeleton id: the `skeleton_id` of an AMC upload.
    pub id: String,
    /// The ASF `:name`, or the file name.
    pub name: String,
    /// File name at upload.
    pub file_name: String,
    /// `asf` (the only format stored as a skeleton of its own).
    pub format: String,
    /// Bones, the root included.
    pub n_joints: usize,
    /// Of the 22 standard joints, those its bones give (all 22 for a
    /// skeleton whose motions can be stored); `null` when its stored file
    /// does not read.
    pub n_standard_joints: Option<usize>,
    /// The standard joints its bones do not give (empty: none missing);
    /// `null` when its stored file does not read.
    pub missing_standard_joints: Option<Vec<String>>,
    /// Catalogued motions that use it.
    pub n_motions: usize,
    /// Seconds since the Unix epoch when it was stored.
    pub created_at: u64,
}

impl From<SkeletonInfo> for SkeletonView {
    fn from(s: SkeletonInfo) -> SkeletonView {
        let all = crate::mocap::StandardJoint::COUNT;
        SkeletonView {
            id: s.record.id,
            name: s.record.name,
            file_name: s.record.file_name,
            format: "asf".into(),
            n_joints: s.record.n_joints,
            n_standard_joints: s
                .missing_standard_joints
                .as_ref()
                .map(|m| all.saturating_sub(m.len())),
            missing_standard_joints: s.missing_standard_joints,
            n_motions: s.n_motions,
            created_at: s.record.created_at,
        }
    }
}

/// List stored skeletons (paged), by name, then id.
#[utoipa::path(get, path = "/v1/skeletons", tag = "skeletons", params(PageParams),
    responses((status = 200, description = "A page of skeletons, by name, then id", body = SkeletonPage), CommonErrors))]
pub async fn list_skeletons(
    State(engine): State<AppState>,
    Query(page): Query<PageParams>,
) -> ApiResult<Json<SkeletonPage>> {
    let page = page.checked()?;
    let e = engine.clone();
    let listing = engine
        .blocking(move || e.list_skeletons(page.offset, page.limit))
        .await??;
    Ok(Json(SkeletonPage::new(listing, page)))
}

/// One stored skeleton.
#[utoipa::path(get, path = "/v1/skeletons/{id}", tag = "skeletons", params(("id" = String, Path, description = "Skeleton id")),
    responses((status = 200, description = "The skeleton", body = SkeletonView), CommonErrors))]
pub async fn get_skeleton(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<SkeletonView>> {
    let e = engine.clone();
    let info = engine.blocking(move || e.skeleton(&id)).await??;
    Ok(Json(info.into()))
}
