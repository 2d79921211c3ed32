//! The HTTP API (axum): robots, their state and history, live event
//! streams, write requests (goals, resets, virtual touches) behind a bearer
//! token, and the shared configuration. Every error is a problem document
//! (RFC 9457, `application/problem+json`), and the OpenAPI 3.1 document
//! served at `/api/v1/openapi.json` is generated from these handlers: every
//! response each one can give is in it, with its media type.
//!
//! The routes, with what each answers, are the OpenAPI document's; its
//! table is rendered into `docs/http-api.md` (the tidy test keeps it
//! equal).
//!
//! Roles (see [`auth`]): every `/api/` read needs a viewer (anyone without
//! a token, unless `http.anonymous_reads = false`), goals, resets and
//! touches an operator, the configuration an admin; `by` in a body is a
//! comment, the history records the token's holder.
//!
//! ```text
//! GET  /, /assets/{file}                   the dashboard (see `dashboard`)
//! ```
//!
//! - [`error`]: the one error type and the extractors that reject with it;
//! - `robots`, `events`, `config`, `gestures`, `workspace`, `session`,
//!   `health`: the handlers, by concern.

pub mod auth;
mod config;
pub mod error;
mod events;
mod foxglove;
pub use events::sse_frame;
mod gestures;
mod health;
mod openapi;
mod robots;
pub mod serve;
mod session;
#[cfg(test)]
mod tests;
mod workspace;

use crate::cell::Cell;
use crate::people::People;
use crate::runtime::sse::Frame;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use error::ApiError;
use haptic_proto::events::StoredEvent;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, watch};

/// What the handlers share.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The cell: its robots, history, configuration and link to the robots.
    pub cell: Cell,
    /// Every history event as it is stored (or streamed unstored).
    pub events: broadcast::Sender<StoredEvent>,
    /// The same, each formatted once for every stream client (see `sse`).
    pub sse: broadcast::Sender<Frame>,
    /// Every robot's live view, decimated, as event-stream frames; lagging
    /// clients skip.
    pub live: broadcast::Sender<Frame>,
    /// Whose bearer token is which (see `auth`), as the tokens file says
    /// now (`runtime::tokens` reads it again while the gateway runs).
    pub people: watch::Receiver<Arc<People>>,
    /// Requests without a token may read.
    pub anonymous_reads: bool,
    /// Browser sessions, taken for their token on reads (see `session`).
    pub sessions: Arc<std::sync::Mutex<crate::people::Sessions>>,
    /// The session cookie is `Secure` (the listener serves HTTPS).
    pub secure_cookies: bool,
    /// The streams' own budget, apart from the connections'.
    pub streams: Arc<serve::StreamBudget>,
    /// Turns true when the gateway shuts down: live streams end then.
    pub closing: watch::Receiver<bool>,
    /// When the lease was last renewed (with a shared store).
    pub lease_renewed: Option<crate::runtime::lease::Renewed>,
    /// Where the gateway's Foxglove server answers (on loopback when it
    /// listens on every address), for `GET /api/v1/foxglove`; `None`: not
    /// served.
    pub foxglove: Option<std::net::SocketAddr>,
}

impl std::ops::Deref for AppState {
    type Target = Cell;

    fn deref(&self) -> &Cell {
        &self.cell
    }
}

impl AppState {
    /// This gateway's role now: the lease's, except that an active one
    /// whose last renewal is older than the lease (resumed after a hang,
    /// before its claiming task ran) counts as a standby already.
    pub fn role_now(&self) -> crate::lease::Role {
        match self.role.borrow().clone() {
            crate::lease::Role::Active { .. }
                if self.lease_renewed.as_ref().is_some_and(|r| r.lapsed()) =>
            {
                crate::lease::Role::Standby {
                    leader: None,
                    why: "its lease was not renewed in time".into(),
                }
            }
            role => role,
        }
    }

    /// A slot for a stream from `client` (a request that came another way
    /// than the listener, a handler test's, counts as unspecified).
    fn stream_slot(
        &self,
        client: Option<axum::Extension<serve::ClientAddr>>,
    ) -> Result<serve::StreamSlot, ApiError> {
        let ip = client.map_or(std::net::IpAddr::from([0, 0, 0, 0]), |c| c.0.0);
        self.streams.take(ip)
    }

    /// What ends a stream opened with `key` (the request's token, if any).
    fn stream_ends(&self, key: Option<crate::people::Key>) -> crate::runtime::sse::Ends {
        crate::runtime::sse::Ends {
            closing: self.closing.clone(),
            access: key.map(|k| (self.people.clone(), k)),
        }
    }

    /// 404 unless the gateway knows the robot.
    fn known(&self, id: &str) -> Result<(), ApiError> {
        let book = self.book.lock().map_err(ApiError::internal)?;
        match book.robot(id) {
            Some(_) => Ok(()),
            None => Err(ApiError::not_found(format!("no robot `{id}`"))),
        }
    }
}

/// The OpenAPI document's frame; the paths come from the handlers.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "haptic gateway",
        version = "2",
        description = "Robots, their events and the shared workspace configuration. Errors are RFC 9457 problem documents (application/problem+json)."
    ),
    components(schemas(
        haptic_proto::api::Problem,
        haptic_proto::events::EventDetail,
        haptic_proto::events::EventKind
    )),
    modifiers(&BearerAuth)
)]
struct ApiDoc;

/// Declares the bearer token scheme the write routes require.
struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The OpenAPI document and the router of its operations.
fn api() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    use utoipa::OpenApi as _;
    use utoipa_axum::router::OpenApiRouter;
    use utoipa_axum::routes;
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(health::healthz))
        .routes(routes!(health::readyz))
        .routes(routes!(health::metrics))
        .routes(routes!(health::whoami))
        .routes(routes!(session::open, session::close))
        .routes(routes!(robots::robots))
        .routes(routes!(robots::robot))
        .routes(routes!(robots::goal))
        .routes(routes!(robots::reset))
        .routes(routes!(robots::touch))
        .routes(routes!(robots::live))
        .routes(routes!(
            config::get_config,
            config::put_config,
            config::patch_config
        ))
        .routes(routes!(gestures::list, gestures::create))
        .routes(routes!(gestures::delete))
        .routes(routes!(workspace::get_workspace, workspace::put_workspace))
        .routes(routes!(workspace::teach_place))
        .routes(routes!(events::events))
        .routes(routes!(events::stream))
        .routes(routes!(foxglove::foxglove))
        .split_for_parts()
}

/// The OpenAPI 3.1 document of the API, as served.
pub fn openapi() -> serde_json::Value {
    openapi::finish(&api().1)
}

/// The router, serving the OpenAPI document generated from the same
/// handlers at `/api/v1/openapi.json`.
pub fn app(state: AppState, max_body_bytes: usize, timeout: Duration) -> Router {
    let (router, doc) = api();
    let doc = Arc::new(openapi::finish(&doc));
    router
        .route(
            "/api/v1/openapi.json",
            get(move || {
                let doc = doc.clone();
                async move { Json(doc.as_ref().clone()) }
            }),
        )
        .merge(crate::dashboard::routes())
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "not found", "no such route") })
        .layer(axum::extract::DefaultBodyLimit::max(max_body_bytes))
        // Who is asking, before any body is read.
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::authenticate,
        ))
        .layer(axum::middleware::from_fn(move |req, next| {
            time_limit(timeout, req, next)
        }))
        .with_state(state)
}

/// Answers 408 (a problem document) when a handler takes longer than
/// `limit` to answer; a stream, once answered, is not cut.
async fn time_limit(
    limit: Duration,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(r) => r,
        Err(_) => ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "too slow",
            format!("the request took longer than {limit:?}"),
        )
        .into_response(),
    }
}
