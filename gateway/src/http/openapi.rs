//! The finishing touches of the OpenAPI document, applied to the document
//! utoipa generates from the handlers, so that it promises exactly what the
//! API does:
//!
//! - the responses any operation can give are documented on each: 408 when
//!   a request takes longer than the configured limit; for a request with a
//!   body, 400 (malformed JSON), 413 (too large), 415 (not JSON) and 422
//!   (not the expected document, or a value out of its documented range);
//!   for a write, 401 without a valid bearer token and 403 without the role;
//!   for any /api/ read, 401 for a token that is not valid. All problem
//!   documents.
//! - an optional header or query parameter is absent or a value, never
//!   `null` (utoipa marks `Option` headers nullable).
//! - the schemas declared with `haptic_proto::section!` (and virtual
//!   touches) are served exactly as declared: utoipa's own schema types
//!   would drop keywords they do not model (`not`, ...).
//! - the body of `PATCH /api/v1/config` is a merge patch of the shared
//!   configuration (`SharedConfigPatch`, derived from its schema: every key
//!   optional, `null` removes it, unknown keys refused), not any object.

use serde_json::{Value, json};

/// The document as served.
pub fn finish(doc: &utoipa::openapi::OpenApi) -> Value {
    let mut v = serde_json::to_value(doc).unwrap_or_else(|_| json!({}));
    declared_schemas(&mut v);
    common_responses(&mut v);
    no_null_parameters(&mut v);
    id_parameters(&mut v);
    merge_patch_body(&mut v);
    v
}

/// The schemas we declare ourselves, by their component name.
fn declared_schemas(v: &mut Value) {
    use haptic_proto::schema::doc_schema;
    let declared = [
        (
            "SharedConfig",
            doc_schema::<haptic_proto::config::SharedConfig>(),
        ),
        (
            "VirtualTouch",
            doc_schema::<haptic_proto::touch::VirtualTouch>(),
        ),
        (
            "GoalRequest",
            doc_schema::<haptic_proto::api::GoalRequest>(),
        ),
        ("ResetBody", doc_schema::<haptic_proto::api::ResetBody>()),
        (
            "WorkspaceConfig",
            doc_schema::<haptic_proto::config::WorkspaceConfig>(),
        ),
        (
            "PlaceRequest",
            doc_schema::<haptic_proto::api::PlaceRequest>(),
        ),
        (
            "TaughtPlace",
            doc_schema::<haptic_proto::config::TaughtPlace>(),
        ),
    ];
    for (name, schema) in declared {
        v["components"]["schemas"][name] = schema;
    }
}

/// Robot ids (path `id`, query `robot`) and gesture names (path `name`)
/// as [`haptic_proto::ranges`] declares them: their lengths and alphabet,
/// so the document's pattern is the rule the gateway and the nodes check.
fn id_parameters(v: &mut Value) {
    use haptic_proto::ranges::{GESTURE_NAME, ID};
    use haptic_proto::schema::Value as _;
    for op in operations(v) {
        let Some(parameters) = op.get_mut("parameters").and_then(Value::as_array_mut) else {
            continue;
        };
        for p in parameters {
            let limit = match (p["in"].as_str(), p["name"].as_str()) {
                (Some("path"), Some("id")) | (Some("query"), Some("robot")) => ID,
                (Some("path"), Some("name")) => GESTURE_NAME,
                _ => continue,
            };
            p["schema"] = String::schema(&limit);
        }
    }
}

fn problem(why: &str) -> Value {
    json!({
        "description": why,
        "content": { super::error::PROBLEM_JSON: { "schema": { "$ref": "#/components/schemas/Problem" } } },
    })
}

fn operations(v: &mut Value) -> impl Iterator<Item = &mut Value> {
    v["paths"]
        .as_object_mut()
        .into_iter()
        .flat_map(|paths| paths.values_mut())
        .flat_map(|item| {
            item.as_object_mut()
                .into_iter()
                .flat_map(|ops| ops.iter_mut())
                .filter(|(method, _)| {
                    ["get", "put", "post", "patch", "delete"].contains(&method.as_str())
                })
                .map(|(_, op)| op)
        })
}

fn common_responses(v: &mut Value) {
    for op in operations(v) {
        let has_body = op.get("requestBody").is_some();
        let secured = op
            .get("security")
            .and_then(Value::as_array)
            .is_some_and(|s| !s.is_empty());
        let Some(responses) = op["responses"].as_object_mut() else {
            continue;
        };
        let mut add = |code: &str, why: &str| {
            responses.entry(code).or_insert_with(|| problem(why));
        };
        add(
            "408",
            "the request took longer than the gateway's limit (http.request_timeout_s)",
        );
        if has_body {
            add("400", "the body is not well-formed JSON");
            add(
                "413",
                "the body is larger than the gateway's limit (http.max_body_bytes)",
            );
            add("415", "the body is not JSON (its Content-Type)");
            add(
                "422",
                "the body is not the expected document, or a value is out of its documented range; `field` names it",
            );
        }
        if secured {
            add(
                "401",
                "a valid bearer token is required (the token given is not valid, or none was given)",
            );
            add(
                "403",
                "the token's holder does not have the role this needs",
            );
            // A write sent to a standby (or, for those that store, a store
            // that failed): merged into the operation's own 503.
            let standby = "this gateway is a standby: the cell's active gateway takes writes (its URL in the Haptic-Active-Gateway header when known; Retry-After says when to try again)";
            match responses.get_mut("503") {
                Some(r) => {
                    let own = r["description"].as_str().unwrap_or_default().to_owned();
                    r["description"] = Value::String(format!("{own}; or {standby}"));
                }
                None => {
                    responses.insert("503".into(), problem(standby));
                }
            }
        }
    }
    // Every /api/ read needs a viewer: anyone without a token unless
    // `http.anonymous_reads = false`, and a token given must be valid.
    if let Some(paths) = v["paths"].as_object_mut() {
        for (path, item) in paths.iter_mut() {
            if !path.starts_with("/api/") || path == "/api/v1/openapi.json" {
                continue;
            }
            if let Some(r) = item
                .get_mut("get")
                .and_then(|op| op["responses"].as_object_mut())
            {
                r.entry("401").or_insert_with(|| {
                    problem("the bearer token given is not valid (or none was given where reads need one)")
                });
            }
        }
    }
}

fn no_null_parameters(v: &mut Value) {
    for op in operations(v) {
        let Some(params) = op.get_mut("parameters").and_then(Value::as_array_mut) else {
            continue;
        };
        for p in params {
            if p["required"] == true {
                continue;
            }
            if let Some(types) = p["schema"]["type"].as_array() {
                let kept: Vec<Value> = types.iter().filter(|t| *t != "null").cloned().collect();
                p["schema"]["type"] = match kept.as_slice() {
                    [one] => one.clone(),
                    _ => Value::Array(kept),
                };
            }
        }
    }
}

/// The schema of a merge patch of `schema`: objects keep their properties,
/// each optional and each possibly `null` (which removes it); anything else
/// is replaced whole, so it keeps its own schema.
fn patch_of(schema: &Value) -> Value {
    // An optional object (`anyOf` [object, null]) is merged key by key too.
    for alt in ["anyOf", "oneOf"] {
        if let Some(members) = schema[alt].as_array() {
            let mut out = schema.clone();
            out[alt] = Value::Array(members.iter().map(patch_of).collect());
            if let Some(o) = out.as_object_mut() {
                o.remove("default");
            }
            return out;
        }
    }
    if schema["type"] == "object"
        && let Some(props) = schema["properties"].as_object()
    {
        let properties: serde_json::Map<String, Value> = props
            .iter()
            .map(|(k, p)| {
                (
                    k.clone(),
                    json!({ "anyOf": [patch_of(p), { "type": "null" }] }),
                )
            })
            .collect();
        let mut out = json!({
            "type": "object",
            "additionalProperties": false,
            "properties": properties,
        });
        if let Some(d) = schema.get("description") {
            out["description"] = d.clone();
        }
        return out;
    }
    let mut s = schema.clone();
    if let Some(o) = s.as_object_mut() {
        o.remove("default");
    }
    s
}

fn merge_patch_body(v: &mut Value) {
    let Some(shared) = v["components"]["schemas"].get("SharedConfig").cloned() else {
        return;
    };
    let mut patch = patch_of(&shared);
    patch["description"] = json!(
        "An RFC 7396 merge patch of the shared configuration: the keys given replace theirs (objects are merged key by key, `null` removes a key, which then takes its default)."
    );
    v["components"]["schemas"]["SharedConfigPatch"] = patch;
    let body = &mut v["paths"]["/api/v1/config"]["patch"]["requestBody"]["content"]["application/merge-patch+json"]
        ["schema"];
    if body.is_object() {
        *body = json!({ "$ref": "#/components/schemas/SharedConfigPatch" });
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn every_operation_documents_its_common_problems_and_patches_are_typed() {
        let v = super::super::openapi();
        let reset = &v["paths"]["/api/v1/robots/{id}/reset"]["post"]["responses"];
        for code in [
            "400", "401", "404", "408", "409", "413", "415", "422", "502", "504",
        ] {
            assert!(
                reset[code]["content"]["application/problem+json"].is_object(),
                "reset: {code}"
            );
        }
        let robots = &v["paths"]["/api/v1/robots"]["get"]["responses"];
        assert!(robots.get("403").is_none() && robots.get("415").is_none());
        assert!(robots["401"].is_object());
        assert!(reset["403"].is_object());
        let last = &v["paths"]["/api/v1/events/stream"]["get"]["parameters"][0];
        assert_eq!(last["name"], "Last-Event-ID");
        assert_eq!(last["schema"]["type"], "integer", "{last}");
        let patch = &v["components"]["schemas"]["SharedConfigPatch"];
        let force = &patch["properties"]["node"]["anyOf"][0]["properties"]["recognition"]["anyOf"]
            [0]["properties"]["emergency_force_n"]["anyOf"];
        assert_eq!(force[0]["maximum"], 150.0, "{force}");
        assert_eq!(force[1]["type"], "null");
        let touch = &v["components"]["schemas"]["VirtualTouch"]["oneOf"][0];
        assert!(
            touch["properties"]["direction"]["anyOf"][0]["not"].is_object(),
            "{touch}"
        );
        assert_eq!(
            v["paths"]["/api/v1/config"]["patch"]["requestBody"]["content"]["application/merge-patch+json"]
                ["schema"]["$ref"],
            "#/components/schemas/SharedConfigPatch"
        );
    }

    #[test]
    fn ids_and_names_in_paths_follow_the_declared_rule() {
        use haptic_proto::ranges::{GESTURE_NAME, ID};
        let mut v = super::super::openapi();
        let mut seen = 0;
        for op in super::operations(&mut v) {
            // No operation without parameters grew a `null` list.
            assert!(op.get("parameters").is_none_or(|p| p.is_array()), "{op}");
            for p in op["parameters"].as_array().into_iter().flatten() {
                let want = match (p["in"].as_str(), p["name"].as_str()) {
                    (Some("path"), Some("id")) | (Some("query"), Some("robot")) => ID,
                    (Some("path"), Some("name")) => GESTURE_NAME,
                    _ => continue,
                };
                assert_eq!(p["schema"]["pattern"], want.pattern().as_str(), "{p}");
                seen += 1;
            }
        }
        assert!(
            seen >= 7,
            "robot ids and gesture names in {seen} parameters"
        );
    }
}
