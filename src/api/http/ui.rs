//! The station dashboard: static pages and their script, compiled into the binary (no CDN, no
//! build step: a plant network without internet serves them as they are). The pages hold no
//! data; the script reads it through the `/v1` routes with the station's token, so the pages
//! themselves need none.

use axum::extract::Path;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};

use super::error::ApiError;

const INDEX: &str = include_str!("ui/index.html");
const SESSION: &str = include_str!("ui/session.html");
const APP_JS: &str = include_str!("ui/app.js");
const APP_CSS: &str = include_str!("ui/app.css");

/// Scripts and styles only from this origin, no inline script, no framing by other sites.
const CSP: &str = "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; \
                   script-src 'self'; connect-src 'self'; frame-ancestors 'none'";

fn page(body: &'static str, media: &'static str) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    r
}

/// `/ui`: the station's sessions, newest first.
pub async fn index() -> Response {
    page(INDEX, "text/html; charset=utf-8")
}

/// `/ui/sessions/{id}`: one session, live. The id is read by the script from the address.
pub async fn session(Path(_id): Path<String>) -> Response {
    page(SESSION, "text/html; charset=utf-8")
}

/// `/ui/assets/{file}`: the script and the style sheet.
pub async fn asset(Path(file): Path<String>) -> Response {
    match file.as_str() {
        "app.js" => page(APP_JS, "text/javascript; charset=utf-8"),
        "app.css" => page(APP_CSS, "text/css; charset=utf-8"),
        _ => ApiError::not_found(format!("no asset `{file}`")).into_response(),
    }
}
