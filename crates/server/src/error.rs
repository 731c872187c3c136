//! One error type for every route: a status and a message, answered as `{"error": "..."}`.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::de::DeserializeOwned;

use crate::AppState;

/// What went wrong, with the HTTP status it answers with. Bad input is a 4xx naming what is
/// wrong; a 5xx is a bug or an I/O failure on the server's side.
#[derive(Clone, Debug, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub message: String,
}

impl ApiError {
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            message: message.into(),
        }
    }
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, message)
    }
    pub fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, message)
    }
    pub fn too_many(message: impl Into<String>) -> Self {
        Self::new(StatusCode::TOO_MANY_REQUESTS, message)
    }
    pub fn too_large(message: impl Into<String>) -> Self {
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, message)
    }
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, message)
    }
    pub fn unauthorized(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, message)
    }
    /// The same error with `what: ` before its message.
    pub fn prefixed(self, what: &str) -> Self {
        Self::new(self.status, format!("{what}: {}", self.message))
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// What a client is told of a 5xx: the details go to the log only.
pub const INTERNAL_MESSAGE: &str =
    "internal error: the server logged the details under this response's x-request-id";

impl ApiError {
    /// The message for the client: the error's own for a 4xx; for a 5xx (logged here, with
    /// the request's span) [`INTERNAL_MESSAGE`].
    pub fn public_message(&self) -> &str {
        if self.status.is_server_error() {
            tracing::error!(status = self.status.as_u16(), "{}", self.message);
            INTERNAL_MESSAGE
        } else {
            &self.message
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let msg = self.public_message().to_string();
        (self.status, Json(serde_json::json!({ "error": msg }))).into_response()
    }
}

/// The hint added to a JSON syntax error when the text holds a word JSON has no number for.
pub fn nan_hint(text: &str) -> &'static str {
    let words = ["NaN", "nan", "Infinity", "infinity", "inf", "Inf"];
    if text
        .split(|c: char| !c.is_ascii_alphanumeric())
        .any(|w| words.contains(&w))
    {
        " (NaN and Infinity are not JSON numbers: every number must be finite)"
    } else {
        ""
    }
}

/// Parses a JSON body into `T`, with serde's message (line, column, what was expected).
pub fn parse_json<T: DeserializeOwned>(what: &str, text: &str) -> Result<T, ApiError> {
    serde_json::from_str(text)
        .map_err(|e| ApiError::bad_request(format!("{what}: invalid JSON: {e}{}", nan_hint(text))))
}

/// The request body as UTF-8 text, within the server's body limit (413 beyond it).
pub struct TextBody(pub String);

impl FromRequest<AppState> for TextBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        // a deadline for the whole body, not only between its pieces: a client trickling
        // bytes cannot hold the connection
        let secs = state.limits().body_timeout_s.max(1);
        let read = Bytes::from_request(req, state);
        let bytes = tokio::time::timeout(std::time::Duration::from_secs(secs), read)
            .await
            .map_err(|_| {
                ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    format!("request body: not received within {secs} s (this server's limit)"),
                )
            })?;
        let bytes = bytes.map_err(|r| {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::too_large(format!(
                    "request body too large: the limit is {} bytes",
                    state.limits().max_body_bytes
                ))
            } else {
                ApiError::new(r.status(), format!("request body: {}", r.body_text()))
            }
        })?;
        String::from_utf8(bytes.to_vec())
            .map(TextBody)
            .map_err(|e| ApiError::bad_request(format!("request body is not UTF-8: {e}")))
    }
}

/// A JSON request body read with [`parse_json`]: errors are `{"error": ...}` 400s, not axum's
/// plain-text rejections.
pub struct JsonBody<T>(pub T);

impl<T: DeserializeOwned> FromRequest<AppState> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let TextBody(text) = TextBody::from_request(req, state).await?;
        parse_json("request body", &text).map(JsonBody)
    }
}
