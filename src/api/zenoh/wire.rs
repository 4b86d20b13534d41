//! JSON carried over Zenoh: the ingest attachment and the error answer.

use crate::session::manager::{ErrorCode, SessionError};
use serde::{Deserialize, Serialize};

/// Optional metadata of an ingest sample, as its attachment (UTF-8 JSON).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attachment {
    pub position: Option<i64>,
    /// Capture time (s), on a clock shared by both sensors.
    pub timestamp: Option<f64>,
    /// A publisher's retry key: the same key stores once per session.
    pub idempotency_key: Option<String>,
    /// Sample type of a raw radar payload (int16, float32, float64, complex64).
    pub dtype: Option<String>,
}

/// The same shape as the HTTP error body.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ErrorBody {
    pub error: ErrorInfo,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ErrorInfo {
    pub code: String,
    pub message: String,
}

impl ErrorBody {
    pub fn new(code: ErrorCode, message: impl Into<String>) -> ErrorBody {
        ErrorBody {
            error: ErrorInfo {
                code: code.as_str().to_string(),
                message: message.into(),
            },
        }
    }
}

impl From<SessionError> for ErrorBody {
    fn from(e: SessionError) -> ErrorBody {
        ErrorBody::new(e.code(), e.to_string())
    }
}
