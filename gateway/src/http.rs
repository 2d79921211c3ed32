//! The HTTP API (axum): robots, their state and history, a live event
//! stream, and write requests (goals, resets, virtual touches) behind a
//! bearer token. Every error is a JSON problem document (RFC 9457).
//!
//! ```text
//! GET  /healthz, /readyz, /metrics
//! GET  /api/v1/robots                      every robot, with presence
//! GET  /api/v1/robots/{id}                 one robot's state, place, goal
//! GET  /api/v1/events?robot&kind&since_s&until_s&after_id&limit
//! GET  /api/v1/events/stream               Server-Sent Events, `id:` = event id,
//!                                          resumes after `Last-Event-ID`
//! GET  /api/v1/robots/{id}/live            Server-Sent Events, not stored: the
//!                                          robot's force, contacts, commands, pose
//!                                          (decimated, see `live`)
//! POST /api/v1/robots/{id}/goal            {"territory":..,"level":..,"by":..}   (token)
//! POST /api/v1/robots/{id}/reset           {"by":..,"reason":..}                 (token)
//! POST /api/v1/robots/{id}/touch           {"touch":{"kind":"slap",..}}          (token)
//! GET  /api/v1/config                      the shared configuration, with its ETag
//! PUT  /api/v1/config                      replace it (token, If-Match required)
//! PATCH /api/v1/config                     merge-patch it (token, If-Match required)
//! GET  /, /assets/{file}                   the dashboard (see `dashboard`)
//! ```

use crate::history::{Filter, History, StoredEvent};
use crate::robots::RobotBook;
use crate::sse::Frame;
use axum::extract::rejection::JsonRejection;
use axum::extract::{FromRequest, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use haptic_proto::msg::Reply;
use haptic_proto::touch::VirtualTouch;
use haptic_runtime::wall_clock_s;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, oneshot};

/// A request the HTTP layer hands to the Zenoh side.
#[derive(Debug)]
pub enum Outbound {
    Goal {
        robot: String,
        goal: haptic_proto::msg::Goal,
    },
    Touch {
        robot: String,
        touch: VirtualTouch,
    },
    Reset {
        robot: String,
        by: String,
        reason: String,
        reply: oneshot::Sender<Reply>,
    },
    /// Push a node configuration to every online robot; the reply maps each
    /// robot to its answer.
    Config {
        update: Box<haptic_proto::msg::ConfigUpdate>,
        robots: Vec<String>,
        reply: oneshot::Sender<std::collections::BTreeMap<String, Reply>>,
    },
}

/// What the handlers share.
#[derive(Debug, Clone)]
pub struct AppState {
    pub book: Arc<Mutex<RobotBook>>,
    pub history: Arc<Mutex<History>>,
    pub events: broadcast::Sender<StoredEvent>,
    pub outbound: mpsc::Sender<Outbound>,
    /// Write requests need `Authorization: Bearer <token>`; `None` refuses
    /// them all.
    pub token: Option<Arc<str>>,
    /// Turns true when the gateway shuts down: live streams end then.
    pub closing: tokio::sync::watch::Receiver<bool>,
    pub store: Arc<Mutex<crate::store::ConfigStore>>,
    /// Every robot's live view, decimated, as event-stream frames; lagging
    /// clients skip.
    pub live: broadcast::Sender<Frame>,
    /// The history events again, each formatted once for every stream
    /// client (see `sse`).
    pub sse: broadcast::Sender<Frame>,
}

/// The one error type of the API, rendered as `application/problem+json`.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    title: &'static str,
    detail: String,
    /// For an invalid configuration: the dotted path of the field.
    field: Option<String>,
}

impl ApiError {
    pub fn new(status: StatusCode, title: &'static str, detail: impl Into<String>) -> ApiError {
        ApiError {
            status,
            title,
            detail: detail.into(),
            field: None,
        }
    }

    /// Names the field a validation problem is about.
    pub fn with_field(mut self, field: impl Into<String>) -> ApiError {
        self.field = Some(field.into());
        self
    }

    fn not_found(what: String) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, "not found", what)
    }

    fn internal(e: impl std::fmt::Display) -> ApiError {
        // The details of a 5xx are logged, not shown.
        tracing::error!("internal error: {e}");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error",
            "see the gateway's log",
        )
    }
}

/// An RFC 9457 problem document: every error of the API.
#[derive(Serialize, utoipa::ToSchema)]
struct Problem {
    #[serde(rename = "type")]
    kind: String,
    title: String,
    status: u16,
    detail: String,
    /// An extension member: the dotted path of the invalid field (422).
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<String>,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = Problem {
            kind: "about:blank".into(),
            title: self.title.into(),
            status: self.status.as_u16(),
            detail: self.detail,
            field: self.field,
        };
        let json = serde_json::to_vec(&body).unwrap_or_default();
        (
            self.status,
            [(header::CONTENT_TYPE, "application/problem+json")],
            json,
        )
            .into_response()
    }
}

/// `Json` whose rejections are problem documents naming what is wrong.
#[derive(Debug)]
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(ApiJson(v)),
            Err(rejection) => Err(ApiError::new(
                rejection.status(),
                "bad request body",
                rejection_detail(&rejection),
            )),
        }
    }
}

fn rejection_detail(r: &JsonRejection) -> String {
    r.body_text()
}

/// 404 unless the gateway knows the robot.
fn known(s: &AppState, id: &str) -> Result<(), ApiError> {
    match s.book.lock().map_err(ApiError::internal)?.robot(id) {
        Some(_) => Ok(()),
        None => Err(ApiError::not_found(format!("no robot `{id}`"))),
    }
}

fn authorize(state: &AppState, headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(token) = &state.token else {
        return Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "no API token is configured: write requests are disabled",
        ));
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    // Compare without an early exit on the first differing byte.
    let ok = given.is_some_and(|g| {
        g.len() == token.len()
            && g.bytes()
                .zip(token.bytes())
                .fold(0u8, |acc, (a, b)| acc | (a ^ b))
                == 0
    });
    if ok {
        Ok(())
    } else {
        Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "a valid bearer token is required",
        ))
    }
}

/// The OpenAPI document's frame; the paths come from the handlers.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(title = "haptic gateway", version = "1", description = "Robots, their events and the shared workspace configuration."),
    components(schemas(Problem)),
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

/// The router, and the OpenAPI 3.1 document generated from the same
/// handlers (served at `/api/v1/openapi.json`).
pub fn app(state: AppState, max_body_bytes: usize, timeout: Duration) -> Router {
    use utoipa::OpenApi as _;
    use utoipa_axum::router::OpenApiRouter;
    use utoipa_axum::routes;
    let (router, doc) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics))
        .routes(routes!(robots))
        .routes(routes!(robot))
        .routes(routes!(goal))
        .routes(routes!(reset))
        .routes(routes!(touch))
        .routes(routes!(get_config, put_config, patch_config))
        .routes(routes!(events))
        .routes(routes!(stream))
        .routes(routes!(live))
        .split_for_parts();
    let doc = Arc::new(doc);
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
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            timeout,
        ))
        .with_state(state)
}

#[utoipa::path(get, path = "/healthz", responses((status = 200, description = "the process is alive")))]
async fn healthz() -> Json<serde_json::Value> {
    Json(serde_json::json!({ "status": "ok" }))
}

#[utoipa::path(get, path = "/api/v1/robots", responses((status = 200, description = "every robot known, with presence, state, territory, level and goal")))]
async fn robots(State(s): State<AppState>) -> Result<Response, ApiError> {
    let book = s.book.lock().map_err(ApiError::internal)?;
    let list: Vec<_> = book.robots().cloned().collect();
    Ok(Json(serde_json::json!({ "robots": list })).into_response())
}

#[utoipa::path(get, path = "/api/v1/robots/{id}", params(("id" = String, Path, description = "robot id")), responses((status = 200, description = "the robot"), (status = 404, body = Problem)))]
async fn robot(State(s): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let book = s.book.lock().map_err(ApiError::internal)?;
    match book.robot(&id) {
        Some(v) => Ok(Json(v.clone()).into_response()),
        None => Err(ApiError::not_found(format!("no robot `{id}`"))),
    }
}

/// A goal request: a territory and one of its levels.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct GoalRequest {
    territory: String,
    level: String,
    by: String,
}

#[utoipa::path(post, path = "/api/v1/robots/{id}/goal", params(("id" = String, Path, description = "robot id")), request_body = GoalRequest, security(("bearer" = [])), responses((status = 202, description = "sent; body has the goal id"), (status = 400, body = Problem), (status = 401, body = Problem), (status = 404, body = Problem), (status = 413, body = Problem), (status = 409, body = Problem)))]
async fn goal(
    State(s): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiJson(req): ApiJson<GoalRequest>,
) -> Result<Response, ApiError> {
    authorize(&s, &headers)?;
    let now = wall_clock_s();
    let actions = {
        let mut book = s.book.lock().map_err(ApiError::internal)?;
        if book.robot(&id).is_none() {
            return Err(ApiError::not_found(format!("no robot `{id}`")));
        }
        book.request(&id, &req.territory, &req.level, &req.by, now)
            .map_err(|e| ApiError::new(StatusCode::CONFLICT, "goal refused", e.to_string()))?
    };
    let mut goal_id = None;
    for a in actions {
        match a {
            crate::robots::Action::SendGoal { robot, goal } => {
                goal_id = Some(goal.goal_id.clone());
                s.outbound
                    .send(Outbound::Goal { robot, goal })
                    .await
                    .map_err(ApiError::internal)?;
            }
            crate::robots::Action::Record(e) => record(&s, &e),
        }
    }
    Ok((
        StatusCode::ACCEPTED,
        Json(serde_json::json!({ "goal_id": goal_id })),
    )
        .into_response())
}

/// Stores and announces an event (the HTTP side's own events).
pub fn record(s: &AppState, e: &crate::robots::HistoryEvent) {
    let stored = s
        .history
        .lock()
        .map_err(|e| e.to_string())
        .and_then(|h| h.append(e).map_err(|e| e.to_string()));
    match stored {
        Ok(stored) => {
            let _ = s.sse.send(sse_frame(&stored));
            let _ = s.events.send(stored);
        }
        Err(err) => tracing::error!("recording an event: {err}"),
    }
}

/// Who resets a latched emergency stop, and why (kept in the history).
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct ResetBody {
    by: String,
    reason: String,
}

#[utoipa::path(post, path = "/api/v1/robots/{id}/reset", params(("id" = String, Path, description = "robot id")), request_body = ResetBody, security(("bearer" = [])), responses((status = 200, description = "cleared"), (status = 400, body = Problem), (status = 401, body = Problem), (status = 404, body = Problem), (status = 413, body = Problem), (status = 409, body = Problem, description = "refused, e.g. the shell is pressed"), (status = 504, body = Problem)))]
async fn reset(
    State(s): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<ResetBody>,
) -> Result<Response, ApiError> {
    authorize(&s, &headers)?;
    known(&s, &id)?;
    let (tx, rx) = oneshot::channel();
    s.outbound
        .send(Outbound::Reset {
            robot: id.clone(),
            by: body.by,
            reason: body.reason,
            reply: tx,
        })
        .await
        .map_err(ApiError::internal)?;
    let reply = tokio::time::timeout(Duration::from_secs(3), rx)
        .await
        .map_err(|_| {
            ApiError::new(
                StatusCode::GATEWAY_TIMEOUT,
                "no answer",
                format!("robot `{id}` did not answer"),
            )
        })?
        .map_err(ApiError::internal)?;
    if reply.accepted {
        Ok(Json(reply).into_response())
    } else {
        Err(ApiError::new(
            StatusCode::CONFLICT,
            "reset refused",
            reply.reason.unwrap_or_default(),
        ))
    }
}

/// A virtual touch for a simulated robot (kinds: press, slap, stroke,
/// overload; the fields of `proto::touch::VirtualTouch`).
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct TouchBody {
    #[schema(value_type = Object)]
    touch: VirtualTouch,
}

#[utoipa::path(post, path = "/api/v1/robots/{id}/touch", params(("id" = String, Path, description = "robot id")), request_body = TouchBody, security(("bearer" = [])), responses((status = 202, description = "sent to the simulated armor"), (status = 400, body = Problem), (status = 401, body = Problem), (status = 404, body = Problem), (status = 413, body = Problem)))]
async fn touch(
    State(s): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<TouchBody>,
) -> Result<Response, ApiError> {
    authorize(&s, &headers)?;
    known(&s, &id)?;
    s.outbound
        .send(Outbound::Touch {
            robot: id,
            touch: body.touch,
        })
        .await
        .map_err(ApiError::internal)?;
    Ok(StatusCode::ACCEPTED.into_response())
}

/// History filters and paging.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
struct EventQuery {
    robot: Option<String>,
    kind: Option<String>,
    since_s: Option<f64>,
    until_s: Option<f64>,
    after_id: Option<i64>,
    limit: Option<usize>,
}

#[utoipa::path(get, path = "/api/v1/events", params(EventQuery), responses((status = 200, description = "events oldest first, and `next_after_id` when there may be more"), (status = 400, body = Problem)))]
async fn events(
    State(s): State<AppState>,
    q: Result<Query<EventQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) =
        q.map_err(|r| ApiError::new(StatusCode::BAD_REQUEST, "bad query", r.body_text()))?;
    let limit = q.limit.unwrap_or(100);
    if limit == 0 || limit > 1000 {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad query",
            "limit must be within 1..1000",
        ));
    }
    let filter = Filter {
        robot: q.robot,
        kind: q.kind,
        since_s: q.since_s,
        until_s: q.until_s,
        after_id: q.after_id,
        limit,
    };
    let events = s
        .history
        .lock()
        .map_err(ApiError::internal)?
        .query(&filter)
        .map_err(ApiError::internal)?;
    let next = (events.len() == limit)
        .then(|| events.last().map(|e| e.id))
        .flatten();
    Ok(Json(serde_json::json!({ "events": events, "next_after_id": next })).into_response())
}

/// A history event as an event-stream frame: `id:` its id, `event:` its kind.
pub fn sse_frame(e: &StoredEvent) -> Frame {
    let json = serde_json::to_string(e).unwrap_or_default();
    Frame::new(Some(e.id), Some(&e.robot), e.kind.as_str(), &json)
}

#[utoipa::path(get, path = "/api/v1/events/stream", params(("Last-Event-ID" = Option<i64>, Header, description = "resume after this event id")), responses((status = 200, description = "text/event-stream of events; `id:` is the event id, `event:` its kind, `data:` the event as in /api/v1/events; `lagged` if this client fell more than 4096 events behind (it may resume with Last-Event-ID); a `: keep-alive` comment every 15 s")))]
async fn stream(State(s): State<AppState>, headers: HeaderMap) -> Result<Response, ApiError> {
    // Subscribe first, then read the backlog: nothing falls in between; the
    // live part skips what the backlog already gave.
    let live = s.sse.subscribe();
    let after = headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<i64>().ok());
    let backlog = match after {
        Some(id) => s
            .history
            .lock()
            .map_err(ApiError::internal)?
            .query(&Filter {
                after_id: Some(id),
                limit: 10_000,
                ..Filter::default()
            })
            .map_err(ApiError::internal)?,
        None => Vec::new(),
    };
    let last = backlog.last().map(|e| e.id).or(after).unwrap_or(i64::MIN);
    let backlog = backlog.iter().map(|e| sse_frame(e).bytes).collect();
    let frames = crate::sse::follow(backlog, live, s.closing.clone(), move |f| {
        f.id.is_some_and(|id| id > last)
    });
    Ok(crate::sse::response(frames))
}

#[utoipa::path(get, path = "/api/v1/robots/{id}/live", params(("id" = String, Path, description = "robot id")), responses((status = 200, description = "text/event-stream, not stored and not resumable: `sample` (at most 50 Hz: the last force, the peak |F| and |d|F|/dt| of the window, its last contact), `command` (each recognized command with the recognizer's force and rate), `state` (10 Hz: position, motion, goal position), `lagged` (this client fell behind and skipped some); a `: keep-alive` comment every 15 s", body = crate::live::LiveMsg), (status = 404, body = Problem)))]
async fn live(State(s): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    known(&s, &id)?;
    // A broadcast channel: a slow browser lags and skips, it never holds up
    // the gateway or the other clients.
    let frames = crate::sse::follow(
        Vec::new(),
        s.live.subscribe(),
        s.closing.clone(),
        move |f| f.robot.as_deref() == Some(id.as_str()),
    );
    Ok(crate::sse::response(frames))
}

#[utoipa::path(get, path = "/metrics", responses((status = 200, description = "Prometheus text format")))]
async fn metrics(State(s): State<AppState>) -> Result<Response, ApiError> {
    let book = s.book.lock().map_err(ApiError::internal)?;
    let (online, total) = book
        .robots()
        .fold((0, 0), |(on, all), r| (on + usize::from(r.online), all + 1));
    let body = format!(
        "# HELP haptic_robots Robots known to the gateway.\n# TYPE haptic_robots gauge\nhaptic_robots {total}\n\
         # HELP haptic_robots_online Robots whose node is online.\n# TYPE haptic_robots_online gauge\nhaptic_robots_online {online}\n\
         # HELP haptic_event_stream_clients Live event stream clients.\n# TYPE haptic_event_stream_clients gauge\nhaptic_event_stream_clients {}\n",
        s.sse.receiver_count()
    );
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body).into_response())
}

#[utoipa::path(get, path = "/api/v1/config", responses((status = 200, description = "the shared configuration; ETag header")))]
async fn get_config(State(s): State<AppState>) -> Result<Response, ApiError> {
    let store = s.store.lock().map_err(ApiError::internal)?;
    Ok(([(header::ETAG, store.etag())], Json(store.config().clone())).into_response())
}

/// Checks `If-Match` against the current version.
fn precondition(headers: &HeaderMap, etag: &str) -> Result<(), ApiError> {
    match headers.get(header::IF_MATCH).and_then(|v| v.to_str().ok()) {
        None => Err(ApiError::new(
            StatusCode::PRECONDITION_REQUIRED,
            "precondition required",
            "send If-Match with the ETag of the configuration you edited",
        )),
        Some(given) if given.trim() == etag || given.trim() == "*" => Ok(()),
        Some(given) => Err(ApiError::new(
            StatusCode::PRECONDITION_FAILED,
            "stale configuration",
            format!(
                "the configuration changed since {given} (now {etag}): reload it and apply your edit again"
            ),
        )),
    }
}

#[utoipa::path(put, path = "/api/v1/config", request_body(content = Object, description = "the whole shared configuration: workspace and node"), params(("If-Match" = String, Header, description = "the ETag read")), security(("bearer" = [])), responses((status = 200, description = "stored and pushed; body lists the robots' acknowledgements"), (status = 400, body = Problem), (status = 401, body = Problem), (status = 404, body = Problem), (status = 413, body = Problem), (status = 412, body = Problem), (status = 422, body = Problem), (status = 428, body = Problem)))]
async fn put_config(
    State(s): State<AppState>,
    headers: HeaderMap,
    ApiJson(new): ApiJson<crate::store::SharedConfig>,
) -> Result<Response, ApiError> {
    authorize(&s, &headers)?;
    apply_config(&s, &headers, |_| Ok(new)).await
}

#[utoipa::path(patch, path = "/api/v1/config", request_body(content = Object, description = "an RFC 7386 merge patch"), params(("If-Match" = String, Header, description = "the ETag read")), security(("bearer" = [])), responses((status = 200, description = "stored and pushed"), (status = 400, body = Problem), (status = 401, body = Problem), (status = 404, body = Problem), (status = 413, body = Problem), (status = 412, body = Problem), (status = 422, body = Problem), (status = 428, body = Problem)))]
async fn patch_config(
    State(s): State<AppState>,
    headers: HeaderMap,
    ApiJson(patch): ApiJson<serde_json::Value>,
) -> Result<Response, ApiError> {
    authorize(&s, &headers)?;
    apply_config(&s, &headers, |current| {
        let mut doc = serde_json::to_value(current).map_err(ApiError::internal)?;
        crate::store::merge_patch(&mut doc, &patch);
        serde_json::from_value(doc).map_err(|e| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid configuration",
                e.to_string(),
            )
        })
    })
    .await
}

/// The common path of PUT and PATCH: precondition, validation,
/// persistence, the new workspace, and the push to the robots.
async fn apply_config(
    s: &AppState,
    headers: &HeaderMap,
    make: impl FnOnce(&crate::store::SharedConfig) -> Result<crate::store::SharedConfig, ApiError>,
) -> Result<Response, ApiError> {
    let (etag, node, version) = {
        let mut store = s.store.lock().map_err(ApiError::internal)?;
        precondition(headers, &store.etag())?;
        let new = make(store.config())?;
        let workspace = store.replace(new).map_err(|e| match &e {
            crate::store::StoreError::Invalid { field, .. } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid configuration",
                e.to_string(),
            )
            .with_field(field.clone()),
            other => ApiError::internal(other),
        })?;
        s.book
            .lock()
            .map_err(ApiError::internal)?
            .set_workspace(workspace);
        (store.etag(), store.config().node.clone(), store.version())
    };
    let robots: Vec<String> = {
        let book = s.book.lock().map_err(ApiError::internal)?;
        book.robots()
            .filter(|r| r.online)
            .map(|r| r.id.clone())
            .collect()
    };
    let by = "http".to_owned();
    let update = haptic_proto::msg::ConfigUpdate {
        schema: haptic_proto::SCHEMA_VERSION,
        by: by.clone(),
        config: node,
    };
    let (tx, rx) = oneshot::channel();
    s.outbound
        .send(Outbound::Config {
            update: Box::new(update),
            robots,
            reply: tx,
        })
        .await
        .map_err(ApiError::internal)?;
    let acks = tokio::time::timeout(Duration::from_secs(5), rx)
        .await
        .ok()
        .and_then(Result::ok)
        .unwrap_or_default();
    record(
        s,
        &crate::robots::HistoryEvent {
            robot: String::new(),
            kind: crate::robots::EventKind::Config,
            t_s: wall_clock_s(),
            detail: serde_json::json!({ "version": version, "acknowledged": acks }),
        },
    );
    Ok((
        [(header::ETAG, etag.clone())],
        Json(serde_json::json!({ "version": version, "etag": etag, "acknowledged": acks })),
    )
        .into_response())
}

/// Ready while the history answers and the gateway is not shutting down.
#[utoipa::path(get, path = "/readyz", responses((status = 200, description = "ready"), (status = 503, body = Problem)))]
async fn readyz(State(s): State<AppState>) -> Result<Response, ApiError> {
    if *s.closing.borrow() {
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not ready",
            "shutting down",
        ));
    }
    let probe = s
        .history
        .lock()
        .map_err(ApiError::internal)?
        .query(&Filter {
            limit: 1,
            ..Filter::default()
        });
    match probe {
        Ok(_) => Ok(Json(serde_json::json!({ "status": "ready" })).into_response()),
        Err(e) => Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not ready",
            e.to_string(),
        )),
    }
}
