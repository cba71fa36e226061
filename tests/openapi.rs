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
}
