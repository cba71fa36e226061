//! `/v1/tasks`: the state and progress of uploads.

use axum::extract::State;

use super::error::{ApiResult, CommonErrors};
use super::extract::{Json, Path, Query};
use super::page::{PageParams, TaskPage};
use super::wire::Task;
use super::AppState;

/// One task: state, progress, stored motions, errors.
#[utoipa::path(get, path = "/v1/tasks/{id}", tag = "tasks", params(("id" = String, Path, description = "Task id")),
    responses((status = 200, description = "The task", body = Task), CommonErrors))]
pub async fn get_task(
    State(engine): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<Task>> {
    Ok(Json(engine.tasks().get(&id)?.into()))
}

/// List tasks (paged), newest first.
#[utoipa::path(get, path = "/v1/tasks", tag = "tasks", params(PageParams),
    responses((status = 200, description = "A page of tasks, newest first", body = TaskPage), CommonErrors))]
pub async fn list_tasks(
    State(engine): State<AppState>,
    Query(page): Query<PageParams>,
) -> ApiResult<Json<TaskPage>> {
    let page = page.checked()?;
    let listing = engine.tasks().list(page.offset, page.limit);
    Ok(Json(TaskPage::new(listing, page)))
}
