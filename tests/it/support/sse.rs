//! A minimal Server-Sent Events reader over a reqwest body stream.

use serde_json::Value;
use std::time::Duration;
use tokio::time::timeout;

use reqwest::Response;

pub struct SseReader {
    response: Response,
    buffer: String,
}

/// One event: its id, its name and its data.
#[derive(Debug)]
pub struct SseEvent {
    pub id: Option<String>,
    pub event: Option<String>,
    pub data: String,
}

impl SseReader {
    pub fn new(response: Response) -> SseReader {
        SseReader {
            response,
            buffer: String::new(),
        }
    }

    pub async fn next(&mut self) -> Option<SseEvent> {
        loop {
            if let Some(end) = self.buffer.find("\n\n") {
                let block: String = self.buffer.drain(..end + 2).collect();
                let mut e = SseEvent {
                    id: None,
                    event: None,
                    data: String::new(),
                };
                for line in block.lines() {
                    if let Some(v) = line.strip_prefix("id:") {
                        e.id = Some(v.trim().to_owned());
                    } else if let Some(v) = line.strip_prefix("event:") {
                        e.event = Some(v.trim().to_owned());
                    } else if let Some(v) = line.strip_prefix("data:") {
                        e.data.push_str(v.trim_start());
                    }
                }
                if e.event.is_some() || !e.data.is_empty() {
                    return Some(e);
                }
                continue;
            }
            let chunk = self.response.chunk().await.ok()??;
            self.buffer.push_str(&String::from_utf8_lossy(&chunk));
        }
    }
}

const WAIT: Duration = Duration::from_secs(10);

/// The data of the next event `pick` accepts (by its name and its data).
pub async fn wait_sse(sse: &mut SseReader, pick: impl Fn(&str, &Value) -> bool) -> Value {
    timeout(WAIT, async {
        loop {
            let e = sse.next().await.expect("the stream ended");
            let data: Value = serde_json::from_str(&e.data).unwrap_or(Value::Null);
            if pick(e.event.as_deref().unwrap_or(""), &data) {
                return data;
            }
        }
    })
    .await
    .expect("the awaited stream event did not come")
}
