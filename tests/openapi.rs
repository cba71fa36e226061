//! `openapi/openapi.json` is generated from the routes and committed. This
//! test fails when it is stale, and rewrites it so that the diff shows the
//! change (commit the new file).

#[test]
fn committed_openapi_spec_is_current() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let want = relmo::http::openapi().to_pretty_json().unwrap() + "\n";
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    if have != want {
        std::fs::write(&path, &want).unwrap();
        panic!("openapi/openapi.json was stale and has been rewritten; review and commit it");
    }
    // Every operation documents its responses with a description (openapi-generator needs them).
    let v: serde_json::Value = serde_json::from_str(&want).unwrap();
    for (path, ops) in v["paths"].as_object().unwrap() {
        for (method, op) in ops.as_object().unwrap() {
            for (status, r) in op["responses"].as_object().unwrap() {
                assert!(
                    r["description"].as_str().is_some_and(|d| !d.is_empty()),
                    "{method} {path} {status} lacks a description"
                );
            }
        }
    }
    let problems = sdk_problems(&v);
    assert!(problems.is_empty(), "{problems:#?}");
}

/// The SDK check finds what it should in a spec made to break each rule.
#[test]
fn the_sdk_check_finds_each_problem() {
    let bad = serde_json::json!({"paths": {"/v1/things": {
        "get": {"operationId": "list", "tags": ["things"], "responses": {"200": {"content": {
            "application/json": {"schema": {"type": "object"}},
            "image/png": {"schema": {"type": "string"}}}}}},
        "post": {"operationId": "list", "tags": ["things"], "responses": {"201": {}}}
    }}});
    let problems = sdk_problems(&bad);
    for want in [
        "image/png is not declared binary",
        "has several shapes",
        "operationId \"list\" is not a snake_case verb_noun",
        "operationId \"list\" is used twice",
    ] {
        assert!(
            problems.iter().any(|p| p.contains(want)),
            "{want:?} not in {problems:#?}"
        );
    }
}

/// What openapi-generator needs to produce a working method per operation
/// (`tests/sdk/` runs a generated Python client against a server in CI):
/// - every image response is `type: string, format: binary` (a bare string
///   makes the Python client decode a PNG as UTF-8, and refuse SVG);
/// - an operation's success answers have one media type (a generator keeps
///   only the first, so a JSON-or-picture operation breaks one of them);
/// - the API's operation ids are unique snake_case verb_noun names (the
///   SDK's method names), not `list`, `get`, `delete`.
fn sdk_problems(v: &serde_json::Value) -> Vec<String> {
    let mut problems = Vec::new();
    let mut ids = std::collections::BTreeSet::new();
    for (path, ops) in v["paths"].as_object().unwrap() {
        for (method, op) in ops.as_object().unwrap() {
            for (status, r) in op["responses"].as_object().unwrap() {
                let content = r["content"].as_object().cloned().unwrap_or_default();
                for (media, c) in &content {
                    if media.starts_with("image/")
                        && !(c["schema"]["type"] == "string" && c["schema"]["format"] == "binary")
                    {
                        problems.push(format!(
                            "{method} {path} {status} {media} is not declared binary: {}",
                            c["schema"]
                        ));
                    }
                }
                if status.starts_with('2') && content.len() > 1 {
                    problems.push(format!(
                        "{method} {path} {status} has several shapes: {:?}",
                        content.keys().collect::<Vec<_>>()
                    ));
                }
            }
            let id = op["operationId"].as_str().unwrap_or_default().to_string();
            let words: Vec<&str> = id.split('_').collect();
            let snake = words.len() >= 2
                && words.iter().all(|w| {
                    !w.is_empty()
                        && w.chars()
                            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
                });
            // The meta operations keep their conventional names (healthz, …).
            if op["tags"][0] != "meta" && !snake {
                problems.push(format!(
                    "{method} {path}: operationId {id:?} is not a snake_case verb_noun"
                ));
            }
            if !ids.insert(id.clone()) {
                problems.push(format!("operationId {id:?} is used twice"));
            }
        }
    }
    problems
}

/// The upload's `marker_map` enum is the set of built-in marker maps.
#[test]
fn the_marker_map_enum_is_the_built_in_maps() {
    let spec: serde_json::Value =
        serde_json::from_str(&relmo::http::openapi().to_json().unwrap()).unwrap();
    let names: Vec<String> = spec["components"]["schemas"]["MarkerMapName"]["enum"]
        .as_array()
        .expect("MarkerMapName is an enum")
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, relmo::mocap::MarkerMap::builtin_names());
}
