//! The gateway's HTTP API as the client calls it: a refusal's problem
//! document becomes a [`Failure`] naming the field, by exit code.

use crate::Failure;
use haptic_proto::api::Problem;
use serde_json::Value;

/// The gateway's HTTP API, with the token when one is given.
pub(crate) struct Api {
    pub(crate) http: reqwest::Client,
    pub(crate) base: String,
    pub(crate) token: Option<String>,
}

impl Api {
    pub(crate) fn unreachable(&self, e: reqwest::Error) -> Failure {
        Failure::Unreachable(format!("the gateway at {} is unreachable: {e}", self.base))
    }

    /// Sends `req`; a write a standby gateway refuses (503 naming the
    /// cell's active gateway) is sent once more, to the active one.
    pub(crate) async fn send(
        &self,
        req: reqwest::RequestBuilder,
    ) -> Result<reqwest::Response, Failure> {
        let req = match &self.token {
            Some(t) => req.bearer_auth(t),
            None => req,
        };
        let again = req.try_clone();
        let mut r = req.send().await.map_err(|e| self.unreachable(e))?;
        if let (Some(active), Some(again)) = (active_gateway(&r), again) {
            let mut request = again
                .build()
                .map_err(|e| Failure::Usage(format!("the request: {e}")))?;
            let url = request.url_mut();
            if url.set_scheme(active.scheme()).is_ok()
                && url.set_host(active.host_str()).is_ok()
                && url.set_port(active.port_or_known_default()).is_ok()
            {
                eprintln!(
                    "{} is a standby: sending to the cell's active gateway, {}",
                    self.base,
                    active.as_str().trim_end_matches('/')
                );
                r = self
                    .http
                    .execute(request)
                    .await
                    .map_err(|e| self.unreachable(e))?;
            }
        }
        if r.status().is_success() {
            return Ok(r);
        }
        Err(failure(r).await)
    }

    pub(crate) async fn get<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
    ) -> Result<(T, Option<String>), Failure> {
        let r = self
            .send(self.http.get(format!("{}{path}", self.base)))
            .await?;
        let etag = r
            .headers()
            .get("etag")
            .and_then(|v| v.to_str().ok())
            .map(str::to_owned);
        let body = r
            .json::<T>()
            .await
            .map_err(|e| Failure::Gateway(format!("{path}: an answer that is not ours: {e}")))?;
        Ok((body, etag))
    }

    pub(crate) async fn post<B: serde::Serialize>(
        &self,
        path: &str,
        body: &B,
    ) -> Result<Value, Failure> {
        let r = self
            .send(self.http.post(format!("{}{path}", self.base)).json(body))
            .await?;
        Ok(r.json::<Value>().await.unwrap_or(Value::Null))
    }
}

/// A path segment or query value, percent-encoded.
/// The cell's active gateway a standby's refusal names.
fn active_gateway(r: &reqwest::Response) -> Option<reqwest::Url> {
    if r.status() != reqwest::StatusCode::SERVICE_UNAVAILABLE {
        return None;
    }
    let url = r.headers().get("haptic-active-gateway")?.to_str().ok()?;
    reqwest::Url::parse(url).ok()
}

pub(crate) fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            b => format!("%{b:02X}"),
        })
        .collect()
}

/// What a response that is not a success says: a 4xx is refused, a 5xx
/// the gateway's failure, each with its problem's title, status, field
/// and detail.
pub(crate) async fn failure(r: reqwest::Response) -> Failure {
    let status = r.status();
    let text = r.text().await.unwrap_or_default();
    let why = match serde_json::from_str::<Problem>(&text) {
        Ok(p) => match &p.field {
            Some(f) if !f.is_empty() => {
                format!("{} ({}): {f}: {}", p.title, p.status, p.detail)
            }
            _ => format!("{} ({}): {}", p.title, p.status, p.detail),
        },
        Err(_) => format!("HTTP {status}: {text}"),
    };
    if status.is_server_error() {
        Failure::Gateway(why)
    } else {
        Failure::Refused(why)
    }
}
