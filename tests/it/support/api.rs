//! A typed client of the gateway's HTTP API: each call answers with the
//! `haptic_proto::api` view the OpenAPI document promises (a body that is
//! not that view fails the test, naming the route), or with the problem
//! the gateway refused it with.

use haptic_proto::api::{
    ConfigWritten, EventPage, GestureList, GestureTaught, GoalAccepted, PlaceTaught, Problem,
    RobotList, RobotView, WhoAmI,
};
use haptic_proto::config::{SharedConfig, WorkspaceConfig};
use haptic_proto::msg::Reply;
use reqwest::{Client, RequestBuilder, StatusCode};
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use std::time::Duration;

/// Each request waits at most this.
const WAIT: Duration = Duration::from_secs(10);

/// A refused request: its status and problem document.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    pub status: StatusCode,
    pub problem: Problem,
}

/// The gateway's HTTP API at `base`, as one caller (a bearer token, or
/// anonymous).
#[derive(Debug, Clone)]
pub struct Api {
    http: Client,
    base: String,
    token: Option<String>,
}

impl Api {
    /// Anonymous, at `base` (`http://127.0.0.1:port`).
    pub fn new(base: impl Into<String>) -> Api {
        Api {
            http: Client::new(),
            base: base.into(),
            token: None,
        }
    }

    /// The same API, as the holder of `token`.
    pub fn as_holder(&self, token: &str) -> Api {
        Api {
            token: Some(token.to_owned()),
            ..self.clone()
        }
    }

    fn request(&self, method: reqwest::Method, path: &str) -> RequestBuilder {
        let r = self
            .http
            .request(method, format!("{}{path}", self.base))
            .timeout(WAIT);
        match &self.token {
            Some(t) => r.bearer_auth(t),
            None => r,
        }
    }

    /// Sends `r`: a 2xx body as `T`, anything else as the problem.
    async fn call<T: DeserializeOwned>(&self, what: &str, r: RequestBuilder) -> Result<T, Refused> {
        let answer = r.send().await.unwrap_or_else(|e| panic!("{what}: {e}"));
        let status = answer.status();
        let body = answer
            .bytes()
            .await
            .unwrap_or_else(|e| panic!("{what}: reading the body: {e}"));
        let text = || String::from_utf8_lossy(&body).into_owned();
        if status.is_success() {
            // A 202 without a body is `()`.
            let body: &[u8] = if body.is_empty() { b"null" } else { &body };
            return Ok(serde_json::from_slice(body).unwrap_or_else(|e| {
                panic!(
                    "{what}: {status} is not the promised view ({e}): {}",
                    text()
                )
            }));
        }
        let problem = serde_json::from_slice(&body)
            .unwrap_or_else(|e| panic!("{what}: {status} is not a problem ({e}): {}", text()));
        Err(Refused { status, problem })
    }

    async fn get<T: DeserializeOwned>(&self, path: &str) -> Result<T, Refused> {
        self.call(
            &format!("GET {path}"),
            self.request(reqwest::Method::GET, path),
        )
        .await
    }

    async fn post<T: DeserializeOwned>(&self, path: &str, body: &Value) -> Result<T, Refused> {
        let r = self.request(reqwest::Method::POST, path).json(body);
        self.call(&format!("POST {path}"), r).await
    }

    /// `GET /api/v1/robots`.
    pub async fn robots(&self) -> RobotList {
        self.get("/api/v1/robots").await.expect("the robot list")
    }

    /// `GET /api/v1/robots/{id}`.
    pub async fn robot(&self, id: &str) -> Result<RobotView, Refused> {
        self.get(&format!("/api/v1/robots/{id}")).await
    }

    /// `GET /api/v1/events?{query}`.
    pub async fn events(&self, query: &str) -> EventPage {
        self.get(&format!("/api/v1/events?{query}"))
            .await
            .expect("a page of the history")
    }

    /// `GET /api/v1/config`.
    pub async fn config(&self) -> SharedConfig {
        self.get("/api/v1/config")
            .await
            .expect("the shared configuration")
    }

    /// The version in `GET /api/v1/config`'s ETag.
    pub async fn config_version(&self) -> u64 {
        let r = self
            .request(reqwest::Method::GET, "/api/v1/config")
            .send()
            .await
            .expect("GET /api/v1/config");
        let etag = r.headers()["etag"].to_str().expect("an ETag").to_owned();
        etag.trim_matches('"')
            .parse()
            .unwrap_or_else(|e| panic!("the ETag {etag} is not a version: {e}"))
    }

    /// `GET /api/v1/whoami`.
    pub async fn whoami(&self) -> Result<WhoAmI, Refused> {
        self.get("/api/v1/whoami").await
    }

    /// `POST /api/v1/robots/{id}/goal` for `territory`'s `level`.
    pub async fn goal(
        &self,
        id: &str,
        territory: &str,
        level: &str,
    ) -> Result<GoalAccepted, Refused> {
        let body = json!({ "territory": territory, "level": level, "by": "dave" });
        self.post(&format!("/api/v1/robots/{id}/goal"), &body).await
    }

    /// `POST /api/v1/robots/{id}/reset`.
    pub async fn reset(&self, id: &str) -> Result<Reply, Refused> {
        let body = json!({ "by": "carol", "reason": "checked" });
        self.post(&format!("/api/v1/robots/{id}/reset"), &body)
            .await
    }

    /// `POST /api/v1/robots/{id}/touch` with a virtual touch.
    pub async fn touch(&self, id: &str, touch: &Value) -> Result<(), Refused> {
        self.post(&format!("/api/v1/robots/{id}/touch"), touch)
            .await
    }

    /// `GET /api/v1/gestures`.
    pub async fn gestures(&self) -> GestureList {
        self.get("/api/v1/gestures")
            .await
            .expect("the taught gestures")
    }

    /// `POST /api/v1/gestures`: teaches the gesture `request` describes.
    pub async fn teach(&self, request: &Value) -> Result<GestureTaught, Refused> {
        self.post("/api/v1/gestures", request).await
    }

    /// `DELETE /api/v1/gestures/{name}`.
    pub async fn forget(&self, name: &str) -> Result<ConfigWritten, Refused> {
        let path = format!("/api/v1/gestures/{name}");
        let r = self.request(reqwest::Method::DELETE, &path);
        self.call(&format!("DELETE {path}"), r).await
    }

    /// `PATCH /api/v1/config` with a merge patch, on version `if_match`.
    pub async fn patch_config(
        &self,
        patch: &Value,
        if_match: &str,
    ) -> Result<ConfigWritten, Refused> {
        let r = self
            .request(reqwest::Method::PATCH, "/api/v1/config")
            .header("If-Match", if_match)
            .header("content-type", "application/merge-patch+json")
            .body(patch.to_string());
        self.call("PATCH /api/v1/config", r).await
    }

    /// `POST /api/v1/workspace/places`: teaches the place `request` names
    /// from its robot's pose.
    pub async fn teach_place(&self, request: &Value) -> Result<PlaceTaught, Refused> {
        self.post("/api/v1/workspace/places", request).await
    }

    /// `GET /api/v1/workspace`, with its ETag.
    pub async fn workspace(&self) -> (WorkspaceConfig, String) {
        let r = self
            .request(reqwest::Method::GET, "/api/v1/workspace")
            .send()
            .await
            .expect("GET /api/v1/workspace");
        let etag = r.headers()["etag"].to_str().expect("an ETag").to_owned();
        (r.json().await.expect("the workspace"), etag)
    }

    /// `PUT /api/v1/workspace` on version `if_match`.
    pub async fn put_workspace(
        &self,
        workspace: &Value,
        if_match: &str,
    ) -> Result<ConfigWritten, Refused> {
        let r = self
            .request(reqwest::Method::PUT, "/api/v1/workspace")
            .header("If-Match", if_match)
            .json(workspace);
        self.call("PUT /api/v1/workspace", r).await
    }

    /// `POST /api/v1/robots/{id}/goal` at a cruise speed of `max_speed_mps`.
    pub async fn goal_at(
        &self,
        id: &str,
        territory: &str,
        level: &str,
        max_speed_mps: f64,
    ) -> Result<GoalAccepted, Refused> {
        let body = json!({ "territory": territory, "level": level, "by": "dave", "max_speed_mps": max_speed_mps });
        self.post(&format!("/api/v1/robots/{id}/goal"), &body).await
    }
}
