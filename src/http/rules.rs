//! The rules between fields that the server checks and that a derived
//! schema cannot say, added to the OpenAPI document's component schemas as
//! JSON Schema (`not`, `oneOf`, `allOf`), so that clients and test
//! generators know them too. Each rule here is checked by the handler that
//! takes the schema, with a 422 `invalid_field` naming the fields.
//!
//! What JSON Schema cannot relate stays in the operation's description:
//! two query parameters (OpenAPI parameters are independent), a range
//! against the stored motion's length, the content of an uploaded file.
//! The multipart upload's rules (`name` only with one `motion`; `skeleton`
//! or `skeleton_id`, not both) are left out too: schemathesis 4.32's
//! coverage phase fails on a `not` over binary parts, and the upload's
//! answers are widened for it in `tests/schemathesis.toml` anyway.

use serde_json::{json, Value};
use utoipa::openapi::{OpenApi, RefOr, Schema};

/// `fields` are all given, none as `null` (the server reads a `null` as
/// an absent field).
fn present(fields: &[&str]) -> Value {
    let props: serde_json::Map<String, Value> = fields
        .iter()
        .map(|f| (f.to_string(), json!({"not": {"type": "null"}})))
        .collect();
    json!({"required": fields, "properties": props})
}

/// A bound given twice: as a frame and in seconds.
fn one_unit_per_bound() -> Value {
    json!({"not": {"anyOf": [present(&["from_frame", "from_s"]), present(&["to_frame", "to_s"])]}})
}

/// Exactly one of two fields, said with `not` alone: neither both nor
/// none (each absent or `null`). Not as a `oneOf` of `required` lists:
/// openapi-generator merges the `required` of every branch into the model,
/// so a generated client could not build the value at all.
fn one_of(a: &str, b: &str) -> Value {
    json!({"allOf": [
        {"not": present(&[a, b])},
        {"not": {"properties": {a: {"type": "null"}, b: {"type": "null"}}}}
    ]})
}

/// Not both of two fields.
fn not_both(a: &str, b: &str) -> Value {
    json!({"not": present(&[a, b])})
}

/// The rules, per component schema: each a list of JSON Schemas the value
/// must all match (an `allOf` beside the derived properties).
fn rules() -> Vec<(&'static str, Vec<Value>)> {
    vec![
        ("ExampleRef", vec![one_unit_per_bound()]),
        ("ClassifyBody", vec![one_unit_per_bound()]),
        (
            "ExampleBody",
            vec![one_unit_per_bound(), one_of("motion_id", "clip")],
        ),
        (
            "QueryBody",
            vec![
                one_of("example", "progression"),
                not_both("features", "body_part"),
                // k mismatches apply to exact and fuzzy queries only.
                json!({"not": {
                    "required": ["mode", "mismatches"],
                    "properties": {
                        "mode": {"const": "adaptive"},
                        "mismatches": {"type": "integer", "minimum": 1}
                    }
                }}),
            ],
        ),
    ]
}

/// Adds [`rules`] to `api`'s component schemas (as an `allOf` key of the
/// schema object, beside its derived `properties`).
pub fn add(api: &mut OpenApi) {
    let Some(components) = api.components.as_mut() else {
        return;
    };
    for (name, rules) in rules() {
        let Some(RefOr::T(Schema::Object(obj))) = components.schemas.get_mut(name) else {
            panic!("schema {name} has rules but is not an object schema of the spec");
        };
        obj.extensions
            .get_or_insert_with(Default::default)
            .insert("allOf".into(), Value::Array(rules));
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_rule_names_fields_of_its_schema() {
        let api = super::super::openapi();
        let schemas = &api.components.as_ref().unwrap().schemas;
        let spec = serde_json::to_value(schemas).unwrap();
        for (name, rules) in super::rules() {
            let props = spec[name]["properties"].as_object().unwrap();
            let text = serde_json::to_string(&rules).unwrap();
            for field in text.split("\"required\":[").skip(1) {
                let list = &field[..field.find(']').unwrap()];
                for f in list.split(',') {
                    let f = f.trim_matches('"');
                    assert!(
                        props.contains_key(f),
                        "{name}: rule names {f}, not a property"
                    );
                }
            }
        }
    }
}
