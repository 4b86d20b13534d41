//! `api/openapi.yaml` must be exactly what the code generates, and must describe every route
//! the router serves.
#![cfg(feature = "service")]

use std::path::Path;

#[test]
fn checked_in_openapi_matches_the_code() {
    let generated = caltag::api::http::openapi::yaml();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("api/openapi.yaml");
    if std::env::var_os("CALTAG_UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        on_disk == generated,
        "api/openapi.yaml differs from the code's document; regenerate it with \
         `CALTAG_UPDATE_OPENAPI=1 cargo test --test openapi` and review the diff"
    );
}

#[test]
fn the_document_is_openapi_3_1_and_lists_every_route() {
    let doc: serde_json::Value =
        serde_json::to_value(caltag::api::http::openapi::ApiDoc::openapi_doc()).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    let paths = doc["paths"].as_object().unwrap();
    for (route, methods) in [
        ("/healthz", &["get"][..]),
        ("/readyz", &["get"]),
        ("/metrics", &["get"]),
        ("/v1/sessions", &["get", "post"]),
        ("/v1/sessions/{id}", &["get", "delete"]),
        ("/v1/sessions/{id}/radar", &["post"]),
        ("/v1/sessions/{id}/lidar", &["post"]),
        ("/v1/sessions/{id}/detections", &["get"]),
        ("/v1/sessions/{id}/correspondences", &["get"]),
        (
            "/v1/sessions/{id}/correspondences/{k}",
            &["patch", "delete"],
        ),
        ("/v1/sessions/{id}/solve", &["post"]),
        ("/v1/sessions/{id}/extrinsics", &["get"]),
        ("/v1/sessions/{id}/extrinsics/yaml", &["get"]),
        ("/v1/sessions/{id}/extrinsics/urdf", &["get"]),
        ("/v1/sessions/{id}/extrinsics/tf", &["get"]),
        ("/v1/sessions/{id}/extrinsics/tf-params", &["get"]),
        ("/v1/sessions/{id}/extrinsics/autoware", &["get"]),
    ] {
        let item = paths
            .get(route)
            .unwrap_or_else(|| panic!("{route} missing"));
        for m in methods {
            let op = &item[*m];
            assert!(op.is_object(), "{m} {route} missing");
            // Every operation documents its errors with the one error body.
            let responses = op["responses"].as_object().unwrap();
            for (status, r) in responses {
                if status.starts_with('4') || status.starts_with('5') {
                    let schema = &r["content"]["application/json"]["schema"]["$ref"];
                    assert_eq!(
                        schema, "#/components/schemas/ErrorBody",
                        "{m} {route} {status}"
                    );
                }
            }
        }
    }
    assert_eq!(
        paths.len(),
        17,
        "a route in the document is not in this list"
    );
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    for s in [
        "RadarConfig",
        "LidarConfig",
        "SolveOptions",
        "Solution",
        "TagOutcome",
        "LidarOutcome",
    ] {
        assert!(schemas.contains_key(s), "schema {s} missing");
    }
}
