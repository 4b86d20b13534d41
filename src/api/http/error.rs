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
