//! Robots: their views, goals, resets, virtual touches and live streams.

use super::AppState;
use super::error::problems::{OneRobot, Sent};
use super::error::{ApiError, ApiJson};
use crate::cell::{AskError, TouchError};
use crate::people::Person;
use axum::Json;
use axum::extract::{Extension, Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use haptic_proto::api::{
    self, GoalAccepted, GoalRequest, ResetBody, RobotList, RobotView, TouchBody,
};
use haptic_proto::msg::Reply;
use haptic_runtime::wall_clock_s;

#[utoipa::path(
    get,
    path = "/api/v1/robots",
    responses((status = 200, description = "every robot the gateway has seen online, with presence, state, territory, level and goal", body = RobotList))
)]
pub async fn robots(State(s): State<AppState>) -> Result<Json<RobotList>, ApiError> {
    let book = s.book.lock().map_err(ApiError::internal)?;
    Ok(Json(RobotList {
        robots: book.robots().cloned().collect(),
    }))
}

#[utoipa::path(
    get,
    path = "/api/v1/robots/{id}",
    params(("id" = String, Path, description = "robot id")),
    responses(
        (status = 200, description = "the robot", body = RobotView),
        OneRobot,
    )
)]
pub async fn robot(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<RobotView>, ApiError> {
    let book = s.book.lock().map_err(ApiError::internal)?;
    match book.robot(&id) {
        Some(v) => Ok(Json(v.clone())),
        None => Err(ApiError::not_found(format!("no robot `{id}`"))),
    }
}

#[utoipa::path(
    post,
    path = "/api/v1/robots/{id}/goal",
    params(("id" = String, Path, description = "robot id")),
    request_body = GoalRequest,
    security(("bearer" = [])),
    responses(
        (status = 202, description = "sent; its progress comes as goal events", body = GoalAccepted),
        OneRobot,
        (status = 409, description = "refused: offline, emergency latched, touched, unknown place, or already there", body = api::Problem, content_type = "application/problem+json"),
        Sent,
    )
)]
pub async fn goal(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Extension(person): Extension<Person>,
    ApiJson(req): ApiJson<GoalRequest>,
) -> Result<Response, ApiError> {
    api::check(&req).map_err(|p| ApiError::invalid("invalid goal request", &p))?;
    s.known(&id)?;
    // The authenticated name is who asked; `by` is the request's comment.
    tracing::info!(robot = %id, person = %person.name, comment = %req.by, "goal requested");
    let actions = {
        let mut book = s.book.lock().map_err(ApiError::internal)?;
        book.request(
            &id,
            &req.territory,
            &req.level,
            &person.name,
            req.max_speed_mps,
            wall_clock_s(),
        )
        .map_err(|e| ApiError::new(StatusCode::CONFLICT, "goal refused", e.to_string()))?
    };
    let goal_id = actions.iter().find_map(|a| match a {
        crate::robots::Action::SendGoal { goal, .. } => Some(goal.goal_id.clone()),
        _ => None,
    });
    s.carry_out(actions)
        .await
        .map_err(|e| ApiError::new(StatusCode::BAD_GATEWAY, "not sent", e.to_string()))?;
    let goal_id = goal_id.ok_or_else(|| ApiError::internal("a goal request sent no goal"))?;
    Ok((StatusCode::ACCEPTED, Json(GoalAccepted { goal_id })).into_response())
}

#[utoipa::path(
    post,
    path = "/api/v1/robots/{id}/reset",
    params(("id" = String, Path, description = "robot id")),
    request_body = ResetBody,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "cleared", body = Reply),
        OneRobot,
        (status = 409, description = "refused by the robot: no emergency latched, the shell is still pressed, the sensor still at fault", body = api::Problem, content_type = "application/problem+json"),
        Sent,
        (status = 504, description = "no answer within robot_answer_s (3 s by default): the request expires unapplied", body = api::Problem, content_type = "application/problem+json"),
    )
)]
pub async fn reset(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Extension(person): Extension<Person>,
    ApiJson(body): ApiJson<ResetBody>,
) -> Result<Json<Reply>, ApiError> {
    api::check(&body).map_err(|p| ApiError::invalid("invalid reset request", &p))?;
    s.known(&id)?;
    tracing::info!(robot = %id, person = %person.name, comment = %body.by, "reset requested");
    let reply = s
        .reset(&id, person.name, body.reason)
        .await
        .map_err(|e| match e {
            AskError::Timeout { .. } => {
                ApiError::new(StatusCode::GATEWAY_TIMEOUT, "no answer", e.to_string())
            }
            AskError::Failed { .. } => {
                ApiError::new(StatusCode::BAD_GATEWAY, "not asked", e.to_string())
            }
        })?;
    if reply.accepted {
        Ok(Json(reply))
    } else {
        Err(ApiError::new(
            StatusCode::CONFLICT,
            "reset refused",
            reply.reason.unwrap_or_else(|| "refused".into()),
        ))
    }
}

#[utoipa::path(
    post,
    path = "/api/v1/robots/{id}/touch",
    params(("id" = String, Path, description = "robot id")),
    request_body = TouchBody,
    security(("bearer" = [])),
    responses(
        (status = 202, description = "sent to the simulated armor"),
        OneRobot,
        (status = 429, description = "more than 20 virtual touches in the last second for this robot", body = api::Problem, content_type = "application/problem+json"),
        Sent,
    )
)]
pub async fn touch(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Extension(person): Extension<Person>,
    ApiJson(body): ApiJson<TouchBody>,
) -> Result<StatusCode, ApiError> {
    api::check_at(&body.touch, "touch").map_err(|p| ApiError::invalid("invalid touch", &p))?;
    s.known(&id)?;
    tracing::debug!(robot = %id, person = %person.name, kind = body.touch.kind(), "virtual touch");
    s.touch(&id, body.touch, wall_clock_s())
        .await
        .map_err(|e| match e {
            TouchError::TooMany(_) => ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "too many touches",
                e.to_string(),
            ),
            TouchError::Send(_) => {
                ApiError::new(StatusCode::BAD_GATEWAY, "not sent", e.to_string())
            }
        })?;
    Ok(StatusCode::ACCEPTED)
}

/// One message of a Server-Sent-Events stream, as a client reads it.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)] // documentation only: the streams write frames by hand
pub struct SseMessage {
    /// The message's kind (`event:`).
    event: String,
    /// Its JSON (`data:`), one line.
    data: String,
    /// The stored event's id (`id:`), on the history stream.
    id: Option<String>,
}

#[utoipa::path(
    get,
    path = "/api/v1/robots/{id}/live",
    params(("id" = String, Path, description = "robot id")),
    responses(
        (status = 200, description = "text/event-stream, not stored and not resumable: `sample` (at most 50 Hz: the last force, the peak |F| and |d|F|/dt| of the window, its last contact), `command` (each recognized command with the recognizer's force and rate), `state` (10 Hz: position, motion, goal position), `lagged` (this client fell behind and skipped some); a `: keep-alive` comment every 15 s. `data` is a LiveMsg.", body = SseMessage, content_type = "text/event-stream"),
        OneRobot,
        (status = 503, description = "every stream slot is taken (`http.max_streams`, or `http.max_streams_per_client` from this address; with Retry-After)", body = api::Problem, content_type = "application/problem+json"),
    )
)]
pub async fn live(
    State(s): State<AppState>,
    key: Option<Extension<crate::people::Key>>,
    client: Option<Extension<super::serve::ClientAddr>>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    s.known(&id)?;
    let slot = s.stream_slot(client)?;
    // A broadcast channel: a slow browser lags and skips, it never holds up
    // the gateway or the other clients.
    let frames = crate::runtime::sse::follow(
        Vec::new(),
        s.live.subscribe(),
        s.stream_ends(key.map(|k| k.0)),
        // The stream holds its slot until it ends.
        move |f| {
            let _slot = &slot;
            f.robot.as_deref() == Some(id.as_str())
        },
    );
    Ok(crate::runtime::sse::response(frames))
}
