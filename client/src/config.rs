//! `haptic config get|set`: the shared configuration, read by dotted key
//! and written back whole with its ETag (never blind).

use crate::api::Api;
use crate::{ConfigOp, Failure, say};
use haptic_proto::config::SharedConfig;
use serde_json::Value;

/// `haptic config get` or `set`.
pub(crate) async fn config(api: &Api, op: &ConfigOp, json: bool) -> Result<(), Failure> {
    match op {
        ConfigOp::Get { key } => {
            let (config, etag) = api.get::<Value>("/api/v1/config").await?;
            let shown = match key {
                Some(k) => at_key(&config, k)
                    .ok_or_else(|| Failure::Usage(format!("no key `{k}` in the configuration")))?
                    .clone(),
                None => config,
            };
            if !json && let Some(e) = etag {
                eprintln!("version {e}");
            }
            say!(
                "{}",
                serde_json::to_string_pretty(&shown).map_err(anyhow::Error::from)?
            );
        }
        ConfigOp::Set { assignments } => {
            let (mut config, etag) = api.get::<Value>("/api/v1/config").await?;
            for (k, v) in assignments {
                let value =
                    serde_json::from_str::<Value>(v).unwrap_or_else(|_| Value::String(v.clone()));
                let slot = at_key_mut(&mut config, k)
                    .ok_or_else(|| Failure::Usage(format!("no key `{k}` in the configuration")))?;
                *slot = value;
            }
            // Typed here first: a value of the wrong type is named
            // before anything is sent.
            let typed: SharedConfig = serde_json::from_value(config)
                .map_err(|e| Failure::Usage(format!("not a configuration: {e}")))?;
            let etag = etag.ok_or_else(|| {
                Failure::Gateway(
                    "the gateway sent the configuration without its ETag: not writing blind".into(),
                )
            })?;
            let req = api
                .http
                .put(format!("{}/api/v1/config", api.base))
                .header("if-match", etag)
                .json(&typed);
            let r = api.send(req).await?;
            let written: Value = r.json().await.unwrap_or(Value::Null);
            if json {
                say!("{written}");
            } else {
                say!("configuration version {}", written["version"]);
            }
            refusals(&written)?;
        }
    }
    Ok(())
}

/// A configuration write stored, but what a robot refused it does not
/// run: said per robot, and exit 1.
pub(crate) fn refusals(written: &Value) -> Result<(), Failure> {
    let refused: Vec<String> = written["acknowledged"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(_, a)| a["accepted"] != true)
        .map(|(robot, a)| {
            format!(
                "robot `{robot}` refused it: {}",
                a["reason"].as_str().unwrap_or("no reason given")
            )
        })
        .collect();
    if refused.is_empty() {
        Ok(())
    } else {
        Err(Failure::Refused(refused.join("; ")))
    }
}

fn at_key<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.').try_fold(v, |v, k| match v {
        Value::Array(a) => a.get(k.parse::<usize>().ok()?),
        _ => v.get(k),
    })
}

fn at_key_mut<'a>(v: &'a mut Value, key: &str) -> Option<&'a mut Value> {
    key.split('.').try_fold(v, |v, k| match v {
        Value::Array(a) => a.get_mut(k.parse::<usize>().ok()?),
        _ => v.get_mut(k),
    })
}
