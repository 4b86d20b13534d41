//! `api/openapi.yaml` must be exactly what the code generates, and must describe every route
//! the router serves: each documented operation is probed on the real `app()`, which must route
//! it, and must refuse every undocumented method of a documented path.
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
        ("/v1/sessions/{id}/events", &["get"]),
        ("/v1/sessions/{id}/detections/{n}/map", &["get"]),
        ("/v1/sessions/{id}/coverage", &["get"]),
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
        20,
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

/// The document against the router itself, not against a list: every documented (path,
/// method) reaches a handler of `app()` (not the no-route fallback, not 405), every other
/// method of those paths is 405, a path under none of them is the no-route 404, and
/// `/openapi.json` serves the checked-in document with `/docs` its viewer.
#[tokio::test]
async fn the_router_serves_exactly_the_documented_operations() {
    use axum::body::Body;
    use axum::http::{Request, StatusCode};
    use caltag::api::http::{AppState, app};
    use caltag::session::manager::Manager;
    use caltag::store::sqlite::SqliteStore;
    use http_body_util::BodyExt;
    use std::sync::Arc;
    use tower::ServiceExt;

    let dir = std::env::temp_dir().join(format!("caltag-openapi-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = Arc::new(SqliteStore::open(&dir).await.unwrap());
    let app = app(AppState::new(Arc::new(Manager::new(store, 1)), 1 << 20));
    let call = |method: &str, uri: String| {
        let app = app.clone();
        let req = Request::builder()
            .method(method)
            .uri(uri)
            .body(Body::empty())
            .unwrap();
        async move {
            let resp = app.oneshot(req).await.unwrap();
            let status = resp.status();
            let bytes = resp.into_body().collect().await.unwrap().to_bytes();
            (status, bytes)
        }
    };
    let no_route = |status: StatusCode, body: &[u8]| {
        status == StatusCode::NOT_FOUND
            && serde_json::from_slice::<serde_json::Value>(body)
                .is_ok_and(|v| v["error"]["message"] == "no such route")
    };

    let doc: serde_json::Value =
        serde_json::to_value(caltag::api::http::openapi::ApiDoc::openapi_doc()).unwrap();
    let all = ["get", "post", "put", "patch", "delete"];
    for (template, item) in doc["paths"].as_object().unwrap() {
        let path = template
            .replace("{id}", "nosuchsession")
            .replace("{k}", "1")
            .replace("{n}", "1");
        for m in all {
            let (status, body) = call(&m.to_uppercase(), path.clone()).await;
            let text = String::from_utf8_lossy(&body);
            if item[m].is_object() {
                assert!(
                    !no_route(status, &body) && status != StatusCode::METHOD_NOT_ALLOWED,
                    "documented {m} {template} is not routed: {status} {text}"
                );
            } else {
                assert_eq!(
                    status,
                    StatusCode::METHOD_NOT_ALLOWED,
                    "undocumented {m} {template} answered {status} {text}"
                );
                let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
                assert_eq!(
                    v["error"]["code"], "method_not_allowed",
                    "{m} {template}: {v}"
                );
            }
        }
        let (status, body) = call("GET", format!("{path}/undocumented/x")).await;
        assert!(no_route(status, &body), "{path}/undocumented/x: {status}");
    }

    let (status, body) = call("GET", "/openapi.json".into()).await;
    assert_eq!(status, StatusCode::OK);
    let served: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(served, doc, "/openapi.json is not the generated document");
    // …and the generated document is api/openapi.yaml (checked_in_openapi_matches_the_code).
    let (status, body) = call("GET", "/docs/".into()).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        String::from_utf8_lossy(&body).contains("swagger"),
        "/docs/ is no Swagger UI"
    );
}
