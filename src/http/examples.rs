//! Request and response examples of every operation, added to the OpenAPI
//! document: Swagger UI shows them, generators put them in SDK docs, and
//! schemathesis' examples phase sends them.
//!
//! The examples are real: `openapi/examples.json` holds a server's answers
//! on the repo's stick fixture, written by `scripts/openapi_examples.py`
//! (long arrays cut to a few items). CI checks each against its schema
//! (`tests/openapi_examples.py`); a unit test here checks that every
//! operation has them. Error answers get one example per status, made
//! here from the code table.

use serde_json::{json, Value};
use utoipa::openapi::path::{Operation, ParameterBuilder};
use utoipa::openapi::{OpenApi, RefOr};

use super::error::ErrorCode;

/// The captured examples: `{operationId: {"request", "responses": {status:
/// body}}}` and `_ids` (the fixture's ids for path parameters).
const EXAMPLES: &str = include_str!("../../openapi/examples.json");

/// One error body per error status, with a code of that status.
fn error_example(status: &str) -> Option<Value> {
    let (code, message, details) = match status {
        "400" => (
            ErrorCode::ParseError,
            "walk.amc: line 12: expected a frame number, found \"root\"",
            json!({"files": [{"file": "walk.amc", "line": 12, "code": "parse_error",
                "message": "walk.amc: line 12: expected a frame number, found \"root\""}]}),
        ),
        "401" => (
            ErrorCode::Unauthorized,
            "this write needs the API key (Authorization: Bearer …)",
            Value::Null,
        ),
        "404" => (
            ErrorCode::NotFound,
            "motion \"m0000000000000000\" not found",
            Value::Null,
        ),
        "409" => (
            ErrorCode::Conflict,
            "the skeleton is used by stored motions",
            Value::Null,
        ),
        "413" => (
            ErrorCode::PayloadTooLarge,
            "the body is larger than server.body_limit_mb (256 MiB)",
            Value::Null,
        ),
        "415" => (
            ErrorCode::UnsupportedMediaType,
            "expected content-type application/json",
            Value::Null,
        ),
        "422" => (
            ErrorCode::InvalidField,
            "limit 0 is not in 1..=1000",
            Value::Null,
        ),
        "500" => (
            ErrorCode::Internal,
            "internal error; see the server log",
            Value::Null,
        ),
        "503" => (
            ErrorCode::Overloaded,
            "the upload queue is full; retry later",
            Value::Null,
        ),
        "507" => (
            ErrorCode::InsufficientStorage,
            "the disk of the store is full; nothing of this request was kept",
            Value::Null,
        ),
        _ => return None,
    };
    Some(json!({"code": code, "message": message, "details": details}))
}

/// Which captured id a path's `{id}` is (by the path's collection).
fn id_kind(path: &str) -> Option<&'static str> {
    [
        ("/v1/motions/", "motion"),
        ("/v1/templates/", "template"),
        ("/v1/tasks/", "task"),
        ("/v1/skeletons/", "skeleton"),
    ]
    .into_iter()
    .find(|(p, _)| path.starts_with(p))
    .map(|(_, k)| k)
}

/// The operations of `api` with their paths and methods (also what
/// `links.rs` finds its operations in).
pub(super) fn operations(api: &mut OpenApi) -> Vec<(String, &'static str, &mut Operation)> {
    let mut out = Vec::new();
    for (path, item) in api.paths.paths.iter_mut() {
        for (method, op) in [
            ("get", item.get.as_mut()),
            ("put", item.put.as_mut()),
            ("post", item.post.as_mut()),
            ("delete", item.delete.as_mut()),
            ("patch", item.patch.as_mut()),
        ] {
            if let Some(op) = op {
                out.push((path.clone(), method, op));
            }
        }
    }
    out
}

/// Adds the examples to `api` (an example whose operation, status or
/// content is not in the spec is a bug: it panics, and a unit test runs
/// this).
pub fn add(api: &mut OpenApi) {
    let all: Value = serde_json::from_str(EXAMPLES).expect("openapi/examples.json is JSON");
    let ids = &all["_ids"];
    for (path, method, op) in operations(api) {
        let id = op.operation_id.clone().unwrap_or_default();
        let ex = &all[id.as_str()];
        if let (Some(RefOr::T(body)), Some(request)) = (op.request_body.as_mut(), ex.get("request"))
        {
            for content in body.content.values_mut() {
                if let RefOr::T(content) = content {
                    content.example = Some(request.clone());
                }
            }
        }
        for (status, response) in op.responses.responses.iter_mut() {
            let RefOr::T(response) = response else {
                continue;
            };
            let example = ex["responses"]
                .get(status)
                .cloned()
                .or_else(|| error_example(status));
            if let (Some(example), Some(RefOr::T(content))) =
                (example, response.content.get_mut("application/json"))
            {
                content.example = Some(example);
            }
        }
        // The fixture's ids; a delete gets an id of no stored resource, so
        // that a client (or schemathesis) trying the example deletes nothing.
        if let (Some(kind), Some(params)) = (id_kind(&path), op.parameters.as_mut()) {
            for p in params.iter_mut() {
                let RefOr::T(param) = p else { continue };
                if param.name != "id" {
                    continue;
                }
                let example = if method == "delete" {
                    json!(format!("{kind}-example"))
                } else {
                    ids[kind].clone()
                };
                *param = ParameterBuilder::from(param.clone())
                    .example(Some(example))
                    .build();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    /// Every operation that takes a body has a request example, every
    /// JSON answer a response example, and every captured example belongs
    /// to an operation of the spec.
    #[test]
    fn every_operation_has_its_examples() {
        let api = super::super::openapi();
        let spec = serde_json::to_value(&api).unwrap();
        let all: serde_json::Value = serde_json::from_str(super::EXAMPLES).unwrap();
        let mut ids = Vec::new();
        for (path, item) in spec["paths"].as_object().unwrap() {
            for (method, op) in item.as_object().unwrap() {
                let id = op["operationId"].as_str().unwrap();
                ids.push(id.to_string());
                if let Some(content) = op["requestBody"]["content"].as_object() {
                    for (ct, c) in content {
                        assert!(
                            !c["example"].is_null(),
                            "{method} {path}: no {ct} request example"
                        );
                    }
                }
                for (status, r) in op["responses"].as_object().unwrap() {
                    if let Some(c) = r["content"].get("application/json") {
                        assert!(
                            !c["example"].is_null(),
                            "{id} {status}: no response example"
                        );
                    }
                }
                if let Some(params) = op["parameters"].as_array() {
                    for p in params.iter().filter(|p| p["in"] == "path") {
                        assert!(!p["example"].is_null(), "{id}: no example of {}", p["name"]);
                    }
                }
            }
        }
        for key in all
            .as_object()
            .unwrap()
            .keys()
            .filter(|k| !k.starts_with('_'))
        {
            assert!(
                ids.contains(key),
                "examples.json has {key}, which is no operation"
            );
        }
    }
}
