//! `haptic teach` and `haptic workspace export|import`: places taught by
//! guiding a robot there, and the workspace as a file (a cell's taught
//! places kept across a reinstall, or copied to a twin cell).

use crate::api::Api;
use crate::config::refusals;
use crate::{Failure, WorkspaceOp, say};
use haptic_proto::api::PlaceRequest;
use haptic_proto::config::WorkspaceConfig;
use serde_json::Value;

/// `haptic teach`: the robot's pose now as a territory's level.
pub(crate) async fn teach(api: &Api, req: &PlaceRequest, json: bool) -> Result<(), Failure> {
    let taught = api.post("/api/v1/workspace/places", req).await?;
    if json {
        say!("{taught}");
    } else {
        let p: Vec<String> = (0..3)
            .map(|i| {
                taught["pose"]["position_m"][i]
                    .as_f64()
                    .map_or("?".into(), |v| format!("{v:.3}"))
            })
            .collect();
        let what = if taught["new_territory"] == true {
            "a new territory"
        } else if taught["new_level"] == true {
            "a new level"
        } else {
            "taught again"
        };
        say!(
            "{}/{} ({what}) at x {} y {} z {} m, from {}; configuration version {}",
            req.territory,
            req.level,
            p[0],
            p[1],
            p[2],
            req.robot,
            taught["written"]["version"]
        );
    }
    refusals(&taught["written"])
}

/// `haptic workspace export` or `import`.
pub(crate) async fn workspace(api: &Api, op: &WorkspaceOp, json: bool) -> Result<(), Failure> {
    match op {
        WorkspaceOp::Export { file } => {
            let (ws, etag) = api.get::<WorkspaceConfig>("/api/v1/workspace").await?;
            let text = serde_json::to_string_pretty(&ws).map_err(anyhow::Error::from)? + "\n";
            if file.as_os_str() == "-" {
                say!("{}", text.trim_end());
            } else {
                std::fs::write(file, text)
                    .map_err(|e| Failure::Usage(format!("writing {}: {e}", file.display())))?;
                let places: usize = ws.territories.iter().map(|t| t.levels.len()).sum();
                eprintln!(
                    "{} territories, {places} places written to {} (configuration {})",
                    ws.territories.len(),
                    file.display(),
                    etag.as_deref().unwrap_or("?")
                );
            }
            Ok(())
        }
        WorkspaceOp::Import { file, offset_m } => {
            let text = std::fs::read_to_string(file)
                .map_err(|e| Failure::Usage(format!("reading {}: {e}", file.display())))?;
            let mut ws: WorkspaceConfig = serde_json::from_str(&text)
                .map_err(|e| Failure::Usage(format!("{}: not a workspace: {e}", file.display())))?;
            if let Some(d) = offset_m {
                for l in ws.territories.iter_mut().flat_map(|t| &mut t.levels) {
                    for (p, d) in l.position_m.iter_mut().zip(d) {
                        *p += d;
                    }
                }
            }
            let (_, etag) = api.get::<Value>("/api/v1/workspace").await?;
            let etag = etag.ok_or_else(|| {
                Failure::Gateway(
                    "the gateway sent the workspace without its ETag: not writing blind".into(),
                )
            })?;
            let req = api
                .http
                .put(format!("{}/api/v1/workspace", api.base))
                .header("if-match", etag)
                .json(&ws);
            let written: Value = api.send(req).await?.json().await.unwrap_or(Value::Null);
            if json {
                say!("{written}");
            } else {
                say!(
                    "workspace of {} imported: configuration version {}",
                    file.display(),
                    written["version"]
                );
            }
            refusals(&written)
        }
    }
}
