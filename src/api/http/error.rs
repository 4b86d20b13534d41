//! Every error the HTTP API answers, and the one place that maps them to status codes.

use crate::session::error::ErrorCode;
use crate::store::StoreError;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: ErrorCode,
    pub message: String,
    /// Extra context, e.g. the recorded detection behind a `fiducial_not_found`.
    pub detail: Option<serde_json::Value>,
}

/// The one map from an error code to its HTTP status.
pub fn status_of(code: ErrorCode) -> StatusCode {
    use ErrorCode as C;
    match code {
        C::MalformedRequest | C::InvalidAttachment => StatusCode::BAD_REQUEST,
        C::Unauthorized => StatusCode::UNAUTHORIZED,
        C::Forbidden => StatusCode::FORBIDDEN,
        C::NotFound | C::UnknownKey => StatusCode::NOT_FOUND,
        C::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
        C::Conflict | C::LeaseLost => StatusCode::CONFLICT,
        C::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
        C::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
        C::InvalidBody
        | C::InvalidConfig
        | C::InvalidFrame
        | C::InvalidScan
        | C::ShapeMismatch
        | C::UnsupportedDtype
        | C::FiducialNotFound
        | C::DegeneratePairs => StatusCode::UNPROCESSABLE_ENTITY,
        C::RequestTimeout => StatusCode::REQUEST_TIMEOUT,
        C::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        C::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
    }
}

impl ApiError {
    pub fn new(code: ErrorCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status: status_of(code),
            code,
            message: message.into(),
            detail: None,
        }
    }
    pub fn malformed(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::MalformedRequest, m)
    }
    pub fn unauthorized(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Unauthorized, m)
    }
    pub fn forbidden(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Forbidden, m)
    }
    pub fn not_found(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::NotFound, m)
    }
    pub fn method_not_allowed(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::MethodNotAllowed, m)
    }
    pub fn conflict(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Conflict, m)
    }
    pub fn unsupported_media(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::UnsupportedMediaType, m)
    }
    pub fn unprocessable(code: ErrorCode, m: impl Into<String>) -> ApiError {
        ApiError::new(code, m)
    }
    pub fn too_large(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::PayloadTooLarge, m)
    }
    pub fn timeout(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::RequestTimeout, m)
    }
    pub fn internal(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Internal, m)
    }
    pub fn unavailable(m: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Unavailable, m)
    }
}

impl ApiError {
    pub fn with_detail(mut self, detail: serde_json::Value) -> ApiError {
        self.detail = Some(detail);
        self
    }
}

impl From<crate::session::manager::SessionError> for ApiError {
    fn from(e: crate::session::manager::SessionError) -> ApiError {
        use crate::session::manager::SessionError as E;
        let code = e.code();
        match e {
            E::Store(e) => e.into(),
            E::Unprocessable {
                message, detail, ..
            } => ApiError {
                detail,
                ..ApiError::new(code, message)
            },
            E::Unavailable => ApiError::new(code, "shutting down"),
            e => ApiError::new(code, e.to_string()),
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        let code = ErrorCode::from(&e);
        match e {
            StoreError::SessionNotFound(id) => {
                ApiError::new(code, format!("session {id} not found"))
            }
            StoreError::Backend(m) | StoreError::Corrupt(m) => {
                crate::telemetry::store_error();
                ApiError::new(code, format!("storage: {m}"))
            }
            e => ApiError::new(code, e.to_string()),
        }
    }
}

/// The body of every error answer.
#[derive(Debug, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: ErrorInfo,
}

#[derive(Debug, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorInfo {
    /// Stable, machine-readable, the same over Zenoh: malformed_request, unauthorized,
    /// forbidden, not_found, method_not_allowed, conflict, lease_lost, payload_too_large,
    /// unsupported_media_type, invalid_body, invalid_config, invalid_frame, invalid_scan,
    /// shape_mismatch, unsupported_dtype, fiducial_not_found, degenerate_pairs,
    /// request_timeout, internal, unavailable (Zenoh only: unknown_key, invalid_attachment).
    pub code: String,
    /// For a person: what is wrong and, where it helps, what to do.
    pub message: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<serde_json::Value>,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: ErrorInfo {
                code: self.code.as_str().to_string(),
                message: self.message,
                detail: self.detail,
            },
        };
        let mut response = (self.status, Json(body)).into_response();
        // Overload and shutdown are worth a retry; say when.
        if self.status == StatusCode::SERVICE_UNAVAILABLE {
            response.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from_static("1"),
            );
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The statuses README's error table promises each code (the contract clients code
    /// against); Zenoh-only codes keep the status of their HTTP kin.
    #[test]
    fn every_code_has_the_documented_status() {
        let documented: &[(u16, &[&str])] = &[
            (400, &["malformed_request", "invalid_attachment"]),
            (401, &["unauthorized"]),
            (403, &["forbidden"]),
            (404, &["not_found", "unknown_key"]),
            (405, &["method_not_allowed"]),
            (408, &["request_timeout"]),
            (409, &["conflict", "lease_lost"]),
            (413, &["payload_too_large"]),
            (415, &["unsupported_media_type"]),
            (
                422,
                &[
                    "invalid_config",
                    "invalid_body",
                    "invalid_frame",
                    "invalid_scan",
                    "shape_mismatch",
                    "unsupported_dtype",
                    "fiducial_not_found",
                    "degenerate_pairs",
                ],
            ),
            (500, &["internal"]),
            (503, &["unavailable"]),
        ];
        for code in ErrorCode::ALL {
            let want = documented
                .iter()
                .find(|(_, codes)| codes.contains(&code.as_str()))
                .map(|(s, _)| *s)
                .unwrap_or_else(|| panic!("{} is not in the documented table", code.as_str()));
            assert_eq!(status_of(code).as_u16(), want, "{}", code.as_str());
            let e = ApiError::new(code, "m");
            assert_eq!((e.status, e.code), (status_of(code), code));
            let r = e.into_response();
            assert_eq!(r.status().as_u16(), want);
            // Only overload and shutdown say when to retry.
            assert_eq!(
                r.headers().get("retry-after").map(|v| v.to_str().unwrap()),
                (want == 503).then_some("1"),
                "{}",
                code.as_str()
            );
        }
    }

    #[test]
    fn session_and_store_errors_keep_their_code_message_and_detail() {
        use crate::session::manager::SessionError;
        let e: ApiError = SessionError::Unprocessable {
            code: ErrorCode::FiducialNotFound,
            message: "no board".into(),
            detail: Some(serde_json::json!({"detection": 7})),
        }
        .into();
        assert_eq!(
            (e.status.as_u16(), e.code, e.message.as_str()),
            (422, ErrorCode::FiducialNotFound, "no board")
        );
        assert_eq!(e.detail, Some(serde_json::json!({"detection": 7})));
        let e: ApiError = SessionError::Unavailable.into();
        assert_eq!(
            (e.status.as_u16(), e.message.as_str()),
            (503, "shutting down")
        );
        let e: ApiError = StoreError::SessionNotFound("s1".into()).into();
        assert_eq!(
            (e.code, e.message.as_str()),
            (ErrorCode::NotFound, "session s1 not found")
        );
        let e: ApiError = StoreError::Backend("disk gone".into()).into();
        assert_eq!(
            (e.status.as_u16(), e.message.as_str()),
            (503, "storage: disk gone")
        );
        let e = ApiError::not_found("x").with_detail(serde_json::json!(1));
        assert_eq!(
            (e.status.as_u16(), e.detail),
            (404, Some(serde_json::json!(1)))
        );
        for (e, status) in [
            (ApiError::malformed("m"), 400),
            (ApiError::unauthorized("m"), 401),
            (ApiError::forbidden("m"), 403),
            (ApiError::method_not_allowed("m"), 405),
            (ApiError::conflict("m"), 409),
            (ApiError::unsupported_media("m"), 415),
            (ApiError::unprocessable(ErrorCode::InvalidScan, "m"), 422),
            (ApiError::too_large("m"), 413),
            (ApiError::timeout("m"), 408),
            (ApiError::internal("m"), 500),
            (ApiError::unavailable("m"), 503),
        ] {
            assert_eq!((e.status.as_u16(), e.message.as_str()), (status, "m"));
        }
    }
}
