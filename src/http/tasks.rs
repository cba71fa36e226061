//! `/v1/tasks`: the state and progress of uploads.

use axum::extract::State;
use serde::Deserialize;
use utoipa::IntoParams;

use super::error::{ApiResult, CommonErrors};
use super::extract::{Json, Path, Query};
use super::AppState;
use crate::engine::TaskView;

/// One task: state, progress, stored motions, errors.
#[utoipa::path(get, path = "/v1/tasks/{id}", tag = "tasks", params(("id" = String, Path, description = "Task id")),
    responses((status = 200, description = "The task", body = TaskView), CommonErrors))]
pub async fn get_task(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<TaskView>> {
    Ok(Json(engine.tasks().get(&id)?))
}

/// Options of `GET /v1/tasks`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TaskListParams {
    /// How many of the newest tasks (default 50, at most 1000).
    limit: Option<usize>,
}

/// The newest tasks, newest first.
#[utoipa::path(get, path = "/v1/tasks", tag = "tasks", params(TaskListParams),
    responses((status = 200, description = "Tasks", body = Vec<TaskView>), CommonErrors))]
pub async fn list_tasks(
    State(engine): State<AppState>,
    Query(p): Query<TaskListParams>,
) -> ApiResult<Json<Vec<TaskView>>> {
    Ok(Json(
        engine.tasks().list(p.limit.unwrap_or(50).clamp(1, 1000)),
    ))
}
