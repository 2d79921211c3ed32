//! `haptic history` and `haptic watch`: stored and live events, in words
//! (local time) or as JSON (Unix seconds).

use crate::api::{Api, urlencode};
use crate::{Failure, say};
use anyhow::anyhow;
use haptic_proto::events::{EventKind, StoredEvent};
use serde_json::Value;

/// `haptic history`: the stored events of the last `since`.
pub(crate) async fn history(
    api: &Api,
    since: &str,
    robot: &Option<String>,
    kind: &[String],
    json: bool,
) -> Result<(), Failure> {
    let since_s = duration_s(since).map_err(Failure::Usage)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_err(|e| anyhow!(e))?
        .as_secs_f64();
    // Up to now: a busy gateway's new events do not keep the
    // paging going.
    let mut query = vec![
        ("since_s", format!("{}", (now - since_s).max(0.0))),
        ("until_s", format!("{now}")),
        ("limit", "1000".to_owned()),
    ];
    if let Some(r) = robot {
        query.push(("robot", r.clone()));
    }
    let kinds = kind
        .iter()
        .map(|k| kind_of(k))
        .collect::<Result<Vec<_>, _>>()?;
    // One kind is the gateway's filter; several are this side's
    // (over the same pages of every kind).
    if let [k] = kind {
        query.push(("kind", k.clone()));
    }
    let mut after: Option<i64> = None;
    loop {
        let mut q = query.clone();
        if let Some(a) = after {
            q.push(("after_id", a.to_string()));
        }
        let qs: String = q
            .iter()
            .map(|(k, v)| format!("{k}={}", urlencode(v)))
            .collect::<Vec<_>>()
            .join("&");
        let (page, _) = api
            .get::<haptic_proto::api::EventPage>(&format!("/api/v1/events?{qs}"))
            .await?;
        for e in &page.events {
            if kinds.is_empty() || kinds.contains(&e.event.kind()) {
                print_event(e, json)?;
            }
        }
        match page.next_after_id {
            Some(a) => after = Some(a),
            None => break,
        }
    }
    Ok(())
}

/// `haptic watch`: live events, until `count` of them or the stream ends.
pub(crate) async fn watch(
    api: &Api,
    robot: &Option<String>,
    kind: &[String],
    count: &Option<usize>,
    json: bool,
) -> Result<(), Failure> {
    let kinds = kind
        .iter()
        .map(|k| kind_of(k))
        .collect::<Result<Vec<_>, _>>()?;
    let mut r = api
        .send(api.http.get(format!("{}/api/v1/events/stream", api.base)))
        .await?;
    eprintln!("watching the events of {}", api.base);
    // Server-Sent Events: lines split on bytes (a character may span
    // two chunks), `data:` lines joined by newlines, the `event:`
    // name kept (the gateway says `lagged` when this client fell
    // behind and skipped events).
    let (mut buf, mut data, mut name, mut seen) =
        (Vec::<u8>::new(), String::new(), String::new(), 0usize);
    while let Some(chunk) = r.chunk().await.map_err(|e| api.unreachable(e))? {
        buf.extend_from_slice(&chunk);
        while let Some(i) = buf.iter().position(|b| *b == b'\n') {
            let raw: Vec<u8> = buf.drain(..=i).collect();
            let l = String::from_utf8_lossy(&raw[..i]);
            let l = l.trim_end_matches('\r');
            let field = |prefix: &str| {
                l.strip_prefix(prefix)
                    .map(|v| v.strip_prefix(' ').unwrap_or(v).to_owned())
            };
            if let Some(d) = field("data:") {
                if !data.is_empty() {
                    data.push('\n');
                }
                data.push_str(&d);
            } else if let Some(n) = field("event:") {
                name = n;
            } else if l.is_empty() {
                let text = std::mem::take(&mut data);
                let kind = std::mem::take(&mut name);
                if kind == "lagged" {
                    eprintln!(
                        "haptic: this client fell behind: events were skipped (see `haptic history`)"
                    );
                    continue;
                }
                if text.is_empty() {
                    continue;
                }
                let Ok(e) = serde_json::from_str::<StoredEvent>(&text) else {
                    continue;
                };
                let wanted = robot.as_ref().is_none_or(|r| &e.robot == r)
                    && (kinds.is_empty() || kinds.contains(&e.event.kind()));
                if wanted {
                    print_event(&e, json)?;
                    seen += 1;
                    if count.is_some_and(|c| seen >= c) {
                        return Ok(());
                    }
                }
            }
        }
    }
    Err(Failure::Unreachable(
        "the gateway closed the event stream".into(),
    ))
}

/// `90s`, `10m`, `2h`, `1d` in seconds.
pub(crate) fn duration_s(s: &str) -> Result<f64, String> {
    let (n, unit) = s.split_at(
        s.find(|c: char| !c.is_ascii_digit() && c != '.')
            .unwrap_or(s.len()),
    );
    let n: f64 = n
        .parse()
        .map_err(|_| format!("`{s}`: give a duration like 90s, 10m, 2h or 1d"))?;
    let k = match unit {
        "s" | "" => 1.0,
        "m" => 60.0,
        "h" => 3600.0,
        "d" => 86400.0,
        _ => return Err(format!("`{s}`: the unit is s, m, h or d")),
    };
    Ok(n * k)
}

pub(crate) fn kind_of(name: &str) -> Result<EventKind, Failure> {
    serde_json::from_value(Value::String(name.to_owned()))
        .map_err(|_| Failure::Usage(format!("`{name}` is not an event kind (command, emergency, goal, place, presence, reset, refusal, config, gap)")))
}

/// One event in words.
pub(crate) fn line(e: &StoredEvent) -> String {
    let detail = serde_json::to_value(&e.event)
        .ok()
        .and_then(|v| v.get("detail").cloned())
        .unwrap_or(Value::Null);
    let kind = serde_json::to_value(e.event.kind())
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default();
    let words = match &detail {
        Value::Object(m) => m
            .iter()
            .filter(|(k, _)| !["seq", "stamp_s"].contains(&k.as_str()))
            .map(|(k, v)| match v {
                Value::String(s) => format!("{k}={s}"),
                v => format!("{k}={v}"),
            })
            .collect::<Vec<_>>()
            .join(" "),
        _ => String::new(),
    };
    let robot = if e.robot.is_empty() { "-" } else { &e.robot };
    format!("{}  {robot:<12} {kind:<9} {words}", local_time(e.t_s))
}

/// A stamp as people read it: this machine's local time, to the
/// millisecond (`--json` keeps Unix seconds).
pub(crate) fn local_time(t_s: f64) -> String {
    let ms = (t_s * 1000.0).round();
    match chrono::DateTime::from_timestamp_millis(ms as i64) {
        Some(utc) if ms.is_finite() => utc
            .with_timezone(&chrono::Local)
            .format("%Y-%m-%d %H:%M:%S%.3f")
            .to_string(),
        _ => format!("{t_s:.3}"),
    }
}

pub(crate) fn print_event(e: &StoredEvent, json: bool) -> Result<(), Failure> {
    if json {
        say!("{}", serde_json::to_string(e).map_err(anyhow::Error::from)?);
    } else {
        say!("{}", line(e));
    }
    Ok(())
}
