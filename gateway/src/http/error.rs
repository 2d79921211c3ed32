//! The API's one error type, rendered as an RFC 9457 problem document
//! (`application/problem+json`), and the extractors whose rejections are
//! problem documents too.

use axum::Json;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts, Query, Request};
use axum::http::request::Parts;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use haptic_proto::api::Problem;
use haptic_proto::schema::FieldProblem;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An error of the API.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    title: &'static str,
    detail: String,
    /// For an invalid request or configuration: the dotted path of the field.
    field: Option<String>,
    /// `Retry-After`, s: for a 503 that passes.
    retry_after_s: Option<u32>,
}

impl ApiError {
    pub fn new(status: StatusCode, title: &'static str, detail: impl Into<String>) -> ApiError {
        ApiError {
            status,
            title,
            detail: detail.into(),
            field: None,
            retry_after_s: None,
        }
    }

    /// Says when to try again (`Retry-After`).
    pub fn with_retry_after(mut self, seconds: u32) -> ApiError {
        self.retry_after_s = Some(seconds);
        self
    }

    /// Names the field a validation problem is about.
    pub fn with_field(mut self, field: impl Into<String>) -> ApiError {
        self.field = Some(field.into());
        self
    }

    pub fn not_found(what: String) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, "not found", what)
    }

    pub fn bad_query(detail: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, "bad query", detail)
    }

    /// 422 naming the first bad field, all of them in the detail.
    pub fn invalid(title: &'static str, problems: &[FieldProblem]) -> ApiError {
        let detail = haptic_proto::schema::joined(problems);
        let e = ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, title, detail);
        match problems.first() {
            Some(p) => e.with_field(p.field.clone()),
            None => e,
        }
    }

    /// A failure of the gateway itself: logged in full, shown only as
    /// "see the log".
    pub fn internal(e: impl std::fmt::Display) -> ApiError {
        tracing::error!("internal error: {e}");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error",
            "see the gateway's log",
        )
    }

    pub fn status(&self) -> StatusCode {
        self.status
    }
}

/// The problem document of an error.
pub fn problem_response(
    status: StatusCode,
    title: &str,
    detail: String,
    field: Option<String>,
) -> Response {
    let body = Problem {
        kind: "about:blank".into(),
        title: title.into(),
        status: status.as_u16(),
        detail,
        field,
    };
    match serde_json::to_vec(&body) {
        Ok(json) => (status, [(header::CONTENT_TYPE, PROBLEM_JSON)], json).into_response(),
        Err(_) => status.into_response(),
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut r = problem_response(self.status, self.title, self.detail, self.field);
        if let Some(s) = self.retry_after_s {
            r.headers_mut()
                .insert(header::RETRY_AFTER, header::HeaderValue::from(s));
        }
        r
    }
}

/// `Json` whose rejections are problem documents naming what is wrong:
/// 400 malformed JSON, 413 too large, 415 not JSON, 422 not the expected
/// shape (the field named when serde says which).
#[derive(Debug)]
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(ApiJson(v)),
            Err(rejection) => Err(json_rejection(&rejection)),
        }
    }
}

fn json_rejection(r: &JsonRejection) -> ApiError {
    let title = match r {
        JsonRejection::JsonDataError(_) => "invalid request body",
        JsonRejection::JsonSyntaxError(_) => "malformed JSON",
        JsonRejection::MissingJsonContentType(_) => "not JSON",
        _ if r.status() == StatusCode::PAYLOAD_TOO_LARGE => "request body too large",
        _ => "bad request body",
    };
    // serde_json names the path of a bad field ("node.recognition: unknown
    // field `x`" comes out as "... at line 1 column 40"): keep its text.
    ApiError::new(r.status(), title, r.body_text())
}

/// `Query` whose rejections are problem documents.
#[derive(Debug)]
pub struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match Query::<T>::from_request_parts(parts, state).await {
            Ok(Query(v)) => Ok(ApiQuery(v)),
            Err(r) => Err(query_rejection(&r)),
        }
    }
}

fn query_rejection(r: &QueryRejection) -> ApiError {
    ApiError::bad_query(r.body_text())
}

/// The problems an operation can answer with, declared once per family of
/// handlers and named in each one's `responses(...)`; what every
/// operation can answer (400, 401, 403, 408, 413, 415, 422) is added to
/// the document by `openapi::finish`. Only the document uses these types.
pub mod problems {
    use haptic_proto::api::Problem;
    use utoipa::IntoResponses;

    /// An operation on one robot, `/api/v1/robots/{id}…`.
    #[derive(Debug, IntoResponses)]
    pub enum OneRobot {
        /// no such robot
        #[response(status = 404, content_type = "application/problem+json")]
        NotFound(Problem),
    }

    /// A request sent to a robot over Zenoh.
    #[derive(Debug, IntoResponses)]
    pub enum Sent {
        #[response(
            status = 502,
            description = "the request could not be sent to the robot on Zenoh (or, for a question, its answer could not be read)",
            content_type = "application/problem+json"
        )]
        Unsent(Problem),
    }

    /// A change of the shared configuration: stored, then pushed to the
    /// robots.
    #[derive(Debug, IntoResponses)]
    pub enum ConfigWrite {
        /// If-Match is not the current version
        #[response(status = 412, content_type = "application/problem+json")]
        Stale(Problem),
        /// the configuration could not be stored
        #[response(status = 503, content_type = "application/problem+json")]
        Unstored(Problem),
        /// the disk is full: nothing was stored
        #[response(status = 507, content_type = "application/problem+json")]
        DiskFull(Problem),
    }

    /// A write of a whole document, or a patch of one: made from a version.
    #[derive(Debug, IntoResponses)]
    pub enum VersionNeeded {
        /// If-Match is missing
        #[response(status = 428, content_type = "application/problem+json")]
        Missing(Problem),
    }

    /// A read of the history.
    #[derive(Debug, IntoResponses)]
    pub enum HistoryRead {
        /// the history cannot be read
        #[response(status = 503, content_type = "application/problem+json")]
        Unreadable(Problem),
    }
}
