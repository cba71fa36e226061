//! OpenAPI links between operations (OpenAPI 3.1 §4.8.20): how the answer
//! of one call gives the id (or the body) of the next, so that readers of
//! the spec, SDK users and schemathesis' stateful phase can follow an
//! upload to its task, a task to its motions, a motion to the queries,
//! templates and pictures made from it.
//!
//! Each link names its target by `operationId` and fills its `id` path
//! parameter with a runtime expression on the response body. Two kinds of
//! link are left out on purpose:
//! * links that fill a JSON request body (a query by a motion, a template
//!   learnt from it): OpenAPI 3.1 allows any value there, but
//!   openapi-generator (7.26) refuses a spec whose link `requestBody` is not
//!   a string, and a runtime expression string cannot build the object
//!   these operations take;
//! * links that delete: a link is a suggested next step, and a stateful
//!   test that follows one would delete the fixture the other links need.

use utoipa::openapi::link::LinkBuilder;
use utoipa::openapi::{OpenApi, RefOr};

/// `(operation, status, link name, target operation, the runtime
/// expression of the target's `id`, description)`.
type LinkRow = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
);

fn links() -> Vec<LinkRow> {
    // runtime expressions on the response body
    const ID: &str = "$response.body#/id";
    const FIRST: &str = "$response.body#/results/0/id";
    vec![
        (
            "upload_motions",
            "202",
            "task",
            "get_task",
            ID,
            "The upload's task: poll it until `state` is `succeeded` or `failed`.",
        ),
        (
            "get_task",
            "200",
            "first_motion",
            "get_motion",
            "$response.body#/motion_ids/0",
            "The first motion the task stored.",
        ),
        (
            "list_tasks",
            "200",
            "first_task",
            "get_task",
            FIRST,
            "The first task of the page.",
        ),
        (
            "list_motions",
            "200",
            "first_motion",
            "get_motion",
            FIRST,
            "The first motion of the page.",
        ),
        (
            "get_motion",
            "200",
            "features",
            "get_features",
            ID,
            "The motion's feature matrix.",
        ),
        (
            "get_motion",
            "200",
            "segments",
            "get_segments",
            ID,
            "The motion's segments per sub-index.",
        ),
        (
            "get_motion",
            "200",
            "trajectories",
            "get_trajectories",
            ID,
            "The motion's joint trajectories.",
        ),
        (
            "get_motion",
            "200",
            "features_png",
            "render_feature_matrix_png",
            ID,
            "A picture of the motion's features.",
        ),
        (
            "get_motion",
            "200",
            "update",
            "update_motion",
            ID,
            "Rename or relabel the motion.",
        ),
        (
            "update_motion",
            "200",
            "motion",
            "get_motion",
            ID,
            "The motion as it is now.",
        ),
        (
            "learn_template",
            "201",
            "template",
            "get_template",
            ID,
            "The template learnt.",
        ),
        (
            "learn_template",
            "201",
            "retrieve",
            "retrieve_template_hits",
            ID,
            "The stored motions' parts that match the template.",
        ),
        (
            "learn_template",
            "201",
            "edit",
            "edit_template",
            ID,
            "Edit the template.",
        ),
        (
            "learn_template",
            "201",
            "image_png",
            "render_template_png",
            ID,
            "A picture of the template.",
        ),
        (
            "list_templates",
            "200",
            "first_template",
            "get_template",
            FIRST,
            "The first template of the page.",
        ),
        (
            "get_template",
            "200",
            "retrieve",
            "retrieve_template_hits",
            ID,
            "The stored motions' parts that match the template.",
        ),
        (
            "list_skeletons",
            "200",
            "first_skeleton",
            "get_skeleton",
            FIRST,
            "The first skeleton of the page.",
        ),
    ]
}

/// Adds [`links`] to the responses of `api` (a link whose operation or
/// response is not in the spec is a bug: it panics, and a unit test runs
/// this).
pub fn add(api: &mut OpenApi) {
    for (from, status, name, to, fill, description) in links() {
        let link = LinkBuilder::new()
            .parameter("id", fill)
            .operation_id(to)
            .description(description)
            .build();
        let op = super::examples::operations(api)
            .into_iter()
            .find_map(|(_, _, op)| (op.operation_id.as_deref() == Some(from)).then_some(op))
            .unwrap_or_else(|| panic!("no operation {from}"));
        let Some(RefOr::T(response)) = op.responses.responses.get_mut(status) else {
            panic!("{from} has no {status} response to link from");
        };
        response.links.insert(name.to_string(), RefOr::T(link));
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    /// Every link targets an operation of the spec, fills only parameters
    /// the target has and no body; every expression points into a property
    /// of the response's schema.
    #[test]
    fn every_link_fits_its_operations() {
        let api = super::super::openapi();
        let spec = serde_json::to_value(&api).unwrap();
        let mut ops = std::collections::HashMap::new();
        for item in spec["paths"].as_object().unwrap().values() {
            for op in item.as_object().unwrap().values() {
                if let Some(id) = op["operationId"].as_str() {
                    ops.insert(id.to_string(), op.clone());
                }
            }
        }
        let schemas = &spec["components"]["schemas"];
        let mut seen = HashSet::new();
        for (from, status, name, to, _, _) in super::links() {
            assert!(seen.insert((from, name)), "{from}: link {name} twice");
            let link = &ops[from]["responses"][status]["links"][name];
            let target = &ops[to];
            assert!(target.is_object(), "{from}.{name}: no operation {to}");
            if let Some(params) = link["parameters"].as_object() {
                let names: Vec<&str> = target["parameters"]
                    .as_array()
                    .map(|ps| ps.iter().filter_map(|p| p["name"].as_str()).collect())
                    .unwrap_or_default();
                for p in params.keys() {
                    assert!(
                        names.contains(&p.as_str()),
                        "{from}.{name}: {to} has no {p}"
                    );
                }
            }
            // openapi-generator refuses a link body that is not a string
            assert!(
                link["requestBody"].is_null(),
                "{from}.{name}: a link with a body"
            );
            // the first step of each `$response.body#/…` pointer is a
            // property of the response's schema
            let schema_ref = ops[from]["responses"][status]["content"]["application/json"]
                ["schema"]["$ref"]
                .as_str()
                .unwrap();
            let schema = &schemas[schema_ref.rsplit('/').next().unwrap()];
            let text = link.to_string();
            for expr in text.split("$response.body#/").skip(1) {
                let field: String = expr
                    .chars()
                    .take_while(|c| *c != '/' && *c != '"' && *c != '}')
                    .collect();
                assert!(
                    schema["properties"][&field].is_object(),
                    "{from}.{name}: the response has no {field}"
                );
            }
        }
    }
}
