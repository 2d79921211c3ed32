//! The HTTP API (axum): robots, their state and history, live event
//! streams, write requests (goals, resets, virtual touches) behind a bearer
//! token, and the shared configuration. Every error is a problem document
//! (RFC 9457, `application/problem+json`), and the OpenAPI 3.1 document
//! served at `/api/v1/openapi.json` is generated from these handlers: every
//! response each one can give is in it, with its media type.
//!
//! ```text
//! GET  /healthz, /readyz, /metrics
//! GET  /api/v1/whoami                      the token's holder and role
//! GET  /api/v1/robots                      every robot, with presence
//! GET  /api/v1/robots/{id}                 one robot's state, place, goal
//! GET  /api/v1/events?robot&kind&since_s&until_s&after_id&limit
//! GET  /api/v1/events/stream               Server-Sent Events, `id:` = event id,
//!                                          resumes after `Last-Event-ID`
//! GET  /api/v1/robots/{id}/live            Server-Sent Events, not stored: the
//!                                          robot's force, contacts, commands, pose
//! POST /api/v1/robots/{id}/goal            {"territory":..,"level":..,"by":..}   (operator)
//! POST /api/v1/robots/{id}/reset           {"by":..,"reason":..}                 (operator)
//! POST /api/v1/robots/{id}/touch           {"touch":{"kind":"slap",..}}          (operator)
//! GET  /api/v1/config                      the shared configuration, with its ETag
//! PUT  /api/v1/config                      replace it (admin, If-Match required)
//! PATCH /api/v1/config                     merge-patch it (admin, If-Match required)
//! GET  /api/v1/gestures                    the taught gestures
//! POST /api/v1/gestures                    teach one: {"name","territory","level",
//!                                          "demonstrations":[{"samples":[..]}]}  (admin)
//! DELETE /api/v1/gestures/{name}           forget one                            (admin)
//! ```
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
//! - `robots`, `events`, `config`, `gestures`, `health`: the handlers, by
//!   concern.

pub mod auth;
mod config;
pub mod error;
mod events;
pub use events::sse_frame;
mod gestures;
mod health;
mod openapi;
mod robots;
pub mod serve;

use crate::history::History;
use crate::outbound::Outbound;
use crate::people::People;
use crate::robots::{Action, Record, RobotBook};
use crate::sse::Frame;
use crate::store::ConfigStore;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use error::ApiError;
use haptic_proto::events::{ConfigRecord, EventDetail, StoredEvent};
use haptic_proto::msg::Reply;
use haptic_proto::touch::TouchRate;
use std::collections::BTreeMap;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, watch};

/// Who sends the configuration when the gateway pushes it by itself.
const GATEWAY_PUSH: &str = "gateway";

/// Why the configuration is pushed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Push {
    /// A person wrote it through the API: always recorded.
    Write,
    /// The gateway brings a robot up to date by itself: recorded only when
    /// taken.
    Own,
}

/// What the handlers share.
#[derive(Debug, Clone)]
pub struct AppState {
    pub book: Arc<Mutex<RobotBook>>,
    pub history: Arc<History>,
    /// Every history event as it is stored (or streamed unstored).
    pub events: broadcast::Sender<StoredEvent>,
    /// The same, each formatted once for every stream client (see `sse`).
    pub sse: broadcast::Sender<Frame>,
    /// Every robot's live view, decimated, as event-stream frames; lagging
    /// clients skip.
    pub live: broadcast::Sender<Frame>,
    pub outbound: Outbound,
    /// Goals as ROS 2 poses, for the robots a ROS motion stack drives.
    pub goal_poses: Option<Arc<crate::ros2::GoalPoses>>,
    /// Whose bearer token is which (see `auth`).
    pub people: Arc<People>,
    /// Requests without a token may read.
    pub anonymous_reads: bool,
    /// Virtual touches of the last second, per robot.
    pub touch_rates: Arc<Mutex<HashMap<String, TouchRate>>>,
    /// Turns true when the gateway shuts down: live streams end then.
    pub closing: watch::Receiver<bool>,
    pub store: Arc<Mutex<ConfigStore>>,
    /// How long a request to a robot waits for its answer.
    pub robot_answer: Duration,
}

impl AppState {
    /// Carries out the book's actions: events are recorded first, then
    /// goals sent, so that a goal's `sent` precedes its node's answer in the
    /// history.
    pub async fn carry_out(&self, actions: Vec<Action>) -> Result<(), String> {
        let mut goals = Vec::new();
        for a in actions {
            match a {
                Action::Record(r) => self.history.record(r),
                Action::SendGoal { robot, goal } => goals.push((robot, goal)),
                Action::PushConfig { robot } => {
                    // Not awaited: the dispatcher goes on while the robot
                    // answers (goals for it wait for that answer).
                    let me = self.clone();
                    tokio::spawn(async move {
                        me.sync_config(vec![robot], GATEWAY_PUSH, Push::Own).await
                    });
                }
            }
        }
        for (robot, goal) in goals {
            if let Some(g) = &self.goal_poses {
                g.sent(&robot, &goal);
            }
            self.outbound.goal(&robot, &goal).await?;
        }
        Ok(())
    }

    /// Sends the current shared configuration to `robots`, tells the book
    /// each answer, and records them in the history: what each robot said,
    /// by robot.
    pub async fn sync_config(
        &self,
        robots: Vec<String>,
        by: &str,
        push: Push,
    ) -> BTreeMap<String, Reply> {
        let Ok((sensing, version)) = self
            .store
            .lock()
            .map(|s| (s.config().node.clone(), s.version()))
        else {
            return BTreeMap::new();
        };
        let answers = self
            .outbound
            .push_config(robots, &sensing, version, by, self.robot_answer)
            .await;
        let now = haptic_runtime::wall_clock_s();
        let mut acknowledged = BTreeMap::new();
        if let Ok(mut book) = self.book.lock() {
            for (robot, answer) in answers {
                book.config_answer(&robot, version, answer.as_ref().ok(), now);
                let reply = answer.unwrap_or_else(|e| Reply::refused(e.to_string()));
                acknowledged.insert(robot, reply);
            }
        }
        // A write is always recorded; the gateway's own pushes (to robots
        // coming online, or retried) only when they were taken, so that a
        // robot refusing every retry does not fill the history.
        if push == Push::Write || acknowledged.values().any(|r| r.accepted) {
            self.history.record(Record {
                robot: String::new(),
                t_s: now,
                event: EventDetail::Config(ConfigRecord {
                    version,
                    acknowledged: acknowledged.clone(),
                }),
            });
        }
        acknowledged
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
        .routes(routes!(events::events))
        .routes(routes!(events::stream))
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
