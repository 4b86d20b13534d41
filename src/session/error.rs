//! The one vocabulary of error codes both doors answer with: HTTP maps each to its status in
//! `api::http::error`, Zenoh publishes it on `…/error`; a bad input gets the same code through
//! either.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Not a request this API can read (a query, a header, a cursor, a Zenoh key's payload).
    MalformedRequest,
    Unauthorized,
    Forbidden,
    /// No such session (or detection, solution, route).
    NotFound,
    /// A Zenoh key under a session that names no operation.
    UnknownKey,
    MethodNotAllowed,
    Conflict,
    /// Another replica holds the session's station lease now.
    LeaseLost,
    PayloadTooLarge,
    UnsupportedMediaType,
    /// JSON that does not parse or does not fit its schema.
    InvalidBody,
    /// Zenoh sample metadata that is not the attachment's JSON.
    InvalidAttachment,
    InvalidConfig,
    InvalidFrame,
    InvalidScan,
    ShapeMismatch,
    UnsupportedDtype,
    FiducialNotFound,
    DegeneratePairs,
    RequestTimeout,
    Internal,
    Unavailable,
}

impl ErrorCode {
    pub const ALL: [ErrorCode; 22] = [
        ErrorCode::MalformedRequest,
        ErrorCode::Unauthorized,
        ErrorCode::Forbidden,
        ErrorCode::NotFound,
        ErrorCode::UnknownKey,
        ErrorCode::MethodNotAllowed,
        ErrorCode::Conflict,
        ErrorCode::LeaseLost,
        ErrorCode::PayloadTooLarge,
        ErrorCode::UnsupportedMediaType,
        ErrorCode::InvalidBody,
        ErrorCode::InvalidAttachment,
        ErrorCode::InvalidConfig,
        ErrorCode::InvalidFrame,
        ErrorCode::InvalidScan,
        ErrorCode::ShapeMismatch,
        ErrorCode::UnsupportedDtype,
        ErrorCode::FiducialNotFound,
        ErrorCode::DegeneratePairs,
        ErrorCode::RequestTimeout,
        ErrorCode::Internal,
        ErrorCode::Unavailable,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            ErrorCode::MalformedRequest => "malformed_request",
            ErrorCode::Unauthorized => "unauthorized",
            ErrorCode::Forbidden => "forbidden",
            ErrorCode::NotFound => "not_found",
            ErrorCode::UnknownKey => "unknown_key",
            ErrorCode::MethodNotAllowed => "method_not_allowed",
            ErrorCode::Conflict => "conflict",
            ErrorCode::LeaseLost => "lease_lost",
            ErrorCode::PayloadTooLarge => "payload_too_large",
            ErrorCode::UnsupportedMediaType => "unsupported_media_type",
            ErrorCode::InvalidBody => "invalid_body",
            ErrorCode::InvalidAttachment => "invalid_attachment",
            ErrorCode::InvalidConfig => "invalid_config",
            ErrorCode::InvalidFrame => "invalid_frame",
            ErrorCode::InvalidScan => "invalid_scan",
            ErrorCode::ShapeMismatch => "shape_mismatch",
            ErrorCode::UnsupportedDtype => "unsupported_dtype",
            ErrorCode::FiducialNotFound => "fiducial_not_found",
            ErrorCode::DegeneratePairs => "degenerate_pairs",
            ErrorCode::RequestTimeout => "request_timeout",
            ErrorCode::Internal => "internal",
            ErrorCode::Unavailable => "unavailable",
        }
    }
}

impl From<&crate::store::StoreError> for ErrorCode {
    fn from(e: &crate::store::StoreError) -> ErrorCode {
        use crate::store::StoreError as S;
        match e {
            S::SessionNotFound(_) => ErrorCode::NotFound,
            S::SessionExists(_) => ErrorCode::Conflict,
            S::InvalidCursor(_) => ErrorCode::MalformedRequest,
            S::LeaseLost(_) => ErrorCode::LeaseLost,
            S::Backend(_) | S::Corrupt(_) => ErrorCode::Unavailable,
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_serializes_as_its_name_once() {
        let names: std::collections::HashSet<&str> =
            ErrorCode::ALL.iter().map(|c| c.as_str()).collect();
        assert_eq!(names.len(), ErrorCode::ALL.len());
        for c in ErrorCode::ALL {
            assert_eq!(serde_json::to_value(c).unwrap(), c.as_str());
        }
    }

    /// Metrics' `code` label and the replay's lines print a code: as the wire names it.
    #[test]
    fn every_code_prints_as_its_wire_name() {
        for c in ErrorCode::ALL {
            assert_eq!(c.to_string(), c.as_str());
        }
    }
}
