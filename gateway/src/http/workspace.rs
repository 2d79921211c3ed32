//! The workspace: read it and write it whole (a file exported from one
//! cell, imported into another), and teach a place by guiding a robot there.
//! Every write goes through the configuration's one write path (validated,
//! every robot's reach and envelope checked, stored, in the history with
//! who wrote it, pushed).

use super::AppState;
use super::config::{IfMatch, apply};
use super::error::problems::{ConfigWrite, VersionNeeded};
use super::error::{ApiError, ApiJson};
use crate::people::Person;
use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use haptic_proto::api::{self, ConfigWritten, PlaceRequest, PlaceTaught};
use haptic_proto::config::{TaughtPlace, WorkspaceConfig};
use haptic_runtime::wall_clock_s;

#[utoipa::path(
    get,
    path = "/api/v1/workspace",
    responses((status = 200, description = "the workspace section of the shared configuration: territories, levels (with who taught each), gesture actions", body = WorkspaceConfig,
        headers(("ETag" = String, description = "the configuration's version, for If-Match"))))
)]
pub async fn get_workspace(State(s): State<AppState>) -> Result<Response, ApiError> {
    let store = s.store.lock().map_err(ApiError::internal)?;
    let etag = HeaderValue::from_str(&store.etag()).map_err(ApiError::internal)?;
    Ok((
        [(header::ETAG, etag)],
        Json(store.config().workspace.clone()),
    )
        .into_response())
}

#[utoipa::path(
    put,
    path = "/api/v1/workspace",
    request_body(content = WorkspaceConfig, description = "the whole workspace section (an exported file); the node section is left as it is"),
    params(("If-Match" = String, Header, description = "the ETag read (or `*`)")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "stored and pushed; the robots' acknowledgements", body = ConfigWritten,
            headers(("ETag" = String, description = "the new version"))),
        (status = 422, description = "refused: a bad field, or a place new or moved outside an online robot's reach (naming the field, the robot and its bounds)", body = api::Problem, content_type = "application/problem+json"),
        ConfigWrite,
        VersionNeeded,
    )
)]
pub async fn put_workspace(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    ApiJson(doc): ApiJson<serde_json::Value>,
) -> Result<Response, ApiError> {
    let workspace: WorkspaceConfig = serde_path_to_error::deserialize(doc).map_err(|e| {
        let path = e.path().to_string();
        let problem = haptic_proto::schema::FieldProblem {
            field: if path == "." {
                "workspace".into()
            } else {
                format!("workspace.{path}")
            },
            message: e.into_inner().to_string(),
        };
        ApiError::invalid("invalid workspace", &[problem])
    })?;
    let change = Some("workspace replaced".to_owned());
    apply(
        &s,
        &headers,
        IfMatch::Required,
        &person,
        change,
        |current| {
            let mut new = current.clone();
            new.workspace = workspace;
            Ok(new)
        },
    )
    .await
    .map(|(headers, written)| (headers, Json(written)).into_response())
}

#[utoipa::path(
    post,
    path = "/api/v1/workspace/places",
    request_body(content = PlaceRequest, description = "the robot whose pose to take, and the territory and level to save it as"),
    params(("If-Match" = Option<String>, Header, description = "optional: the configuration's ETag, to teach only on that version")),
    security(("bearer" = [])),
    responses(
        (status = 201, description = "taught, stored and pushed: the pose taken, who taught it, the robots' acknowledgements", body = PlaceTaught,
            headers(("ETag" = String, description = "the configuration's new version"))),
        (status = 404, description = "no such robot", body = api::Problem, content_type = "application/problem+json"),
        (status = 409, description = "the robot cannot be taught from now: offline, stopped (emergency latched), moving to a goal, still stopping, or not guided (push it to the place first)", body = api::Problem, content_type = "application/problem+json"),
        (status = 422, description = "refused: a bad field, the pose outside an online robot's reach, or a place that does not fit the workspace (naming it)", body = api::Problem, content_type = "application/problem+json"),
        ConfigWrite,
    )
)]
pub async fn teach_place(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    ApiJson(req): ApiJson<PlaceRequest>,
) -> Result<Response, ApiError> {
    api::check(&req).map_err(|p| ApiError::invalid("invalid place", &p))?;
    s.known(&req.robot)?;
    let now = wall_clock_s();
    let pose = s
        .book
        .lock()
        .map_err(ApiError::internal)?
        .teach_pose(&req.robot, now)
        .map_err(|why| ApiError::new(StatusCode::CONFLICT, "cannot teach from this robot", why))?;
    let taught = TaughtPlace {
        by: person.name.clone(),
        at_s: now,
        robot: req.robot.clone(),
    };
    let mut changed = None;
    let [x, y, z] = pose.position_m;
    let change = Some(format!(
        "place {}/{} taught from {} at x {x:.3} y {y:.3} z {z:.3} m",
        req.territory, req.level, req.robot
    ));
    let (etag, written) = apply(
        &s,
        &headers,
        IfMatch::WhenGiven,
        &person,
        change,
        |current| {
            let mut new = current.clone();
            let t = crate::places::teach(&mut new.workspace, &req, pose, taught.clone())
                .map_err(|p| ApiError::invalid("place refused", &[p]))?;
            changed = Some(t);
            Ok(new)
        },
    )
    .await?;
    let t = changed.ok_or_else(|| ApiError::internal("no place taught"))?;
    tracing::info!(
        person = %person.name,
        robot = %req.robot,
        territory = %req.territory,
        level = %req.level,
        position_m = ?pose.position_m,
        "place taught"
    );
    Ok((
        StatusCode::CREATED,
        etag,
        Json(PlaceTaught {
            territory: req.territory,
            level: req.level,
            pose,
            taught,
            new_territory: t.new_territory,
            new_level: t.new_level,
            written,
        }),
    )
        .into_response())
}
