//! The documents against the code: each check fails naming what is missing
//! where, so that a document cannot drift from what it describes.
//!
//! - ARCHITECTURE.md's codemap names every `.rs` file under each crate's
//!   `src/`, and every file it names exists;
//! - its `tests/` entry names every test module, support module and Python
//!   file (the one test list);
//! - docs/http-api.md's route table is the gateway's OpenAPI document's
//!   (method, path, summary), generated;
//! - docs/configuration.md's key tables are the declared configurations'
//!   (key, type, default, range, description), generated.
//!
//! The generated blocks sit between `<!-- NAME:begin -->` and
//! `<!-- NAME:end -->`; with `HAPTIC_TIDY_BLESS=1` the tests rewrite them
//! instead of comparing (see docs/testing.md). Pure file reading and calls
//! into the crates: no process, no network.

use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// The crates whose `src/` the codemap must cover.
const CRATES: [&str; 7] = [
    "proto", "core", "runtime", "node", "gateway", "demo", "client",
];

/// What the test list must cover, under `tests/`: (folder, recursive, only
/// `.rs` files).
const TEST_DIRS: [(&str, bool, bool); 3] = [
    ("src", true, true),
    ("it", true, true),
    ("python", false, false),
];

/// Extensions of files a folder's codemap entry may name besides `.rs`
/// and `.py` (its assets, its Python's data).
const OTHER_FILES: [&str; 7] = ["toml", "txt", "js", "css", "html", "svg", "json5"];

fn read(rel: &str) -> String {
    let path = crate::support::root().join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {rel}: {e}"))
}

/// Fails with every problem, one a line, or passes when there is none.
fn report(what: &str, problems: &[String]) {
    assert!(
        problems.is_empty(),
        "{what}: {} problem(s):\n- {}",
        problems.len(),
        problems.join("\n- ")
    );
}

// ---------------------------------------------------------------------------
// The codemap

/// One top-level folder of the codemap and what it names, relative to it.
#[derive(Debug, Default)]
struct Block {
    /// `proto`, `tests`, ...
    dir: String,
    /// Every path named: entries (`src/lib.rs`, `src/ros2/`) and the files
    /// their descriptions name (`mod.rs` under `src/ros2/`).
    named: BTreeSet<String>,
}

/// The codemap: the first `text` block after `## Codemap`.
fn codemap(architecture: &str) -> &str {
    let start = architecture
        .find("## Codemap")
        .expect("ARCHITECTURE.md has no `## Codemap` section");
    let rest = &architecture[start..];
    let open = rest
        .find("```text\n")
        .expect("ARCHITECTURE.md's codemap has no ```text block")
        + "```text\n".len();
    let len = rest[open..]
        .find("\n```")
        .expect("ARCHITECTURE.md's codemap block is not closed");
    &rest[open..open + len]
}

/// The file names a description mentions: words ending in `.rs` or `.py`
/// anywhere, and, in a folder's own entry, names of its other files
/// (`app.js`, `requirements.txt`). Globs (`it/*.rs`) name nothing.
fn mentioned(text: &str, folder_entry: bool) -> Vec<String> {
    let is_word = |c: char| c.is_ascii_alphanumeric() || "_./*-".contains(c);
    text.split(|c: char| !is_word(c))
        .map(|w| w.trim_end_matches('.'))
        .filter(|w| !w.is_empty() && !w.contains('*') && !w.starts_with('.'))
        .filter(|w| {
            let Some((stem, ext)) = w.rsplit_once('.') else {
                return false;
            };
            !stem.is_empty()
                && (ext == "rs"
                    || ext == "py"
                    || (folder_entry && !w.contains('/') && OTHER_FILES.contains(&ext)))
        })
        .map(str::to_owned)
        .collect()
}

/// The codemap's folders: a line at column 0 starts one (`proto/  ...`), a
/// line indented by two spaces an entry of it (`  src/lib.rs  ...`),
/// deeper lines continue the entry's description.
fn blocks(codemap: &str) -> Vec<Block> {
    struct Entry {
        path: String,
        text: String,
    }
    fn close(block: &mut Block, entry: Option<Entry>) {
        let Some(e) = entry else { return };
        let folder = e.path.ends_with('/');
        let base = if folder {
            e.path.clone()
        } else {
            match e.path.rsplit_once('/') {
                Some((dir, _)) => format!("{dir}/"),
                None => String::new(),
            }
        };
        for name in mentioned(&e.text, folder && !e.path.is_empty()) {
            block.named.insert(format!("{base}{name}"));
        }
        if !e.path.is_empty() {
            block.named.insert(e.path);
        }
    }
    let mut out = Vec::new();
    let mut block: Option<Block> = None;
    let mut entry: Option<Entry> = None;
    for line in codemap.lines() {
        let indent = line.len() - line.trim_start().len();
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        let (first, rest) = trimmed.split_once(' ').unwrap_or((trimmed, ""));
        if indent == 0 {
            if let Some(mut b) = block.take() {
                close(&mut b, entry.take());
                out.push(b);
            }
            block = Some(Block {
                dir: first.trim_end_matches('/').to_owned(),
                named: BTreeSet::new(),
            });
            // The folder's own description: names relative to the folder.
            entry = Some(Entry {
                path: String::new(),
                text: rest.to_owned(),
            });
        } else if indent == 2 {
            if let Some(b) = block.as_mut() {
                close(b, entry.take());
            }
            entry = Some(Entry {
                path: first.to_owned(),
                text: rest.to_owned(),
            });
        } else if let Some(e) = entry.as_mut() {
            e.text.push(' ');
            e.text.push_str(trimmed);
        }
    }
    if let Some(mut b) = block.take() {
        close(&mut b, entry.take());
        out.push(b);
    }
    out
}

/// The files under `dir` (relative to the workspace root), relative to
/// `base`, sorted: `.rs` files only when `rs_only`, into subfolders when
/// `recursive`.
fn files(base: &Path, dir: &str, recursive: bool, rs_only: bool, out: &mut Vec<String>) {
    let full = base.join(dir);
    let mut entries: Vec<_> = std::fs::read_dir(&full)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", full.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("a UTF-8 file name");
        if name.starts_with('.') || name == "__pycache__" {
            continue;
        }
        let rel = format!("{dir}/{name}");
        if path.is_dir() {
            if recursive {
                files(base, &rel, recursive, rs_only, out);
            }
        } else if !rs_only || name.ends_with(".rs") {
            out.push(rel);
        }
    }
}

/// Problems of the codemap's folder `dir`: files under `scan` it does not
/// name, and names it gives that do not exist.
fn codemap_problems(dir: &str, scan: &[(&str, bool, bool)], problems: &mut Vec<String>) {
    let architecture = read("ARCHITECTURE.md");
    let blocks = blocks(codemap(&architecture));
    let Some(block) = blocks.iter().find(|b| b.dir == dir) else {
        problems.push(format!(
            "ARCHITECTURE.md's codemap has no `{dir}/` folder (a line `{dir}/  what it is` at column 0)"
        ));
        return;
    };
    let base = crate::support::root().join(dir);
    for name in &block.named {
        if !base.join(name).exists() {
            problems.push(format!(
                "ARCHITECTURE.md's codemap names `{dir}/{name}`, which does not exist"
            ));
        }
    }
    let mut found = Vec::new();
    for (sub, recursive, rs_only) in scan {
        files(&base, sub, *recursive, *rs_only, &mut found);
    }
    for file in found {
        if !block.named.contains(&file) {
            problems.push(format!(
                "`{dir}/{file}` is not named in ARCHITECTURE.md's codemap: add it under `{dir}/` with one line on what it holds"
            ));
        }
    }
}

#[test]
fn the_codemap_names_every_source_file_and_only_files_that_exist() {
    let mut problems = Vec::new();
    for krate in CRATES {
        codemap_problems(krate, &[("src", true, true)], &mut problems);
    }
    report(
        "ARCHITECTURE.md's codemap against the crates' src/",
        &problems,
    );
}

#[test]
fn the_test_list_names_every_test_module_and_python_file() {
    let mut problems = Vec::new();
    codemap_problems("tests", &TEST_DIRS, &mut problems);
    report(
        "the test list (ARCHITECTURE.md's codemap, `tests/`) against tests/",
        &problems,
    );
}

#[test]
fn the_codemap_parser_reads_entries_folders_and_their_files() {
    let map = "proto/   the wire: keys.rs is in src\n  src/lib.rs   the root,\n               see mod.rs.\n  src/ros2/    mod.rs (a), cdr.rs; it/*.rs\n  assets/      app.js, style.css, e.g. this\nnext/  x\n";
    let b = blocks(map);
    let names: Vec<_> = b[0].named.iter().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "assets/",
            "assets/app.js",
            "assets/style.css",
            "keys.rs",
            "src/lib.rs",
            "src/mod.rs",
            "src/ros2/",
            "src/ros2/cdr.rs",
            "src/ros2/mod.rs"
        ]
    );
    assert_eq!(b[1].dir, "next");
}

// ---------------------------------------------------------------------------
// Generated blocks

/// The text between `<!-- NAME:begin -->` and `<!-- NAME:end -->` in the
/// document `rel` is `generated`; with `HAPTIC_TIDY_BLESS=1` it is made so.
fn generated_block(
    rel: &str,
    name: &str,
    generated: &str,
    source: &str,
    problems: &mut Vec<String>,
) {
    let text = read(rel);
    let begin = format!("<!-- {name}:begin -->\n");
    let end = format!("<!-- {name}:end -->");
    let (Some(b), Some(e)) = (text.find(&begin), text.find(&end)) else {
        problems.push(format!(
            "{rel} has no generated block: the lines `<!-- {name}:begin -->` and `<!-- {name}:end -->`"
        ));
        return;
    };
    let start = b + begin.len();
    if e < start {
        problems.push(format!("{rel}: `{end}` comes before `{begin}`"));
        return;
    }
    let current = &text[start..e];
    if current == generated {
        return;
    }
    if std::env::var("HAPTIC_TIDY_BLESS").as_deref() == Ok("1") {
        let blessed = format!("{}{generated}{}", &text[..start], &text[e..]);
        std::fs::write(crate::support::root().join(rel), blessed)
            .unwrap_or_else(|err| panic!("cannot write {rel}: {err}"));
        return;
    }
    let have: BTreeSet<&str> = current.lines().collect();
    let want: BTreeSet<&str> = generated.lines().collect();
    let mut why = Vec::new();
    for line in want.difference(&have) {
        why.push(format!("  missing: {line}"));
    }
    for line in have.difference(&want) {
        why.push(format!("  not in {source}: {line}"));
    }
    if why.is_empty() {
        why.push("  the same lines in another order".into());
    }
    problems.push(format!(
        "{rel}'s `{name}` block differs from {source}:\n{}\n  (HAPTIC_TIDY_BLESS=1 cargo nextest run -p haptic-tests tidy rewrites it)",
        why.join("\n")
    ));
}

/// A table cell: one line, no column separator.
fn cell(text: &str) -> String {
    text.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace('|', "\\|")
}

// ---------------------------------------------------------------------------
// The HTTP routes

const METHODS: [&str; 5] = ["get", "put", "post", "patch", "delete"];

/// What an operation is: its summary, else its description, else what its
/// first success answer is.
fn operation_summary(op: &Value) -> String {
    for key in ["summary", "description"] {
        if let Some(s) = op[key].as_str().filter(|s| !s.trim().is_empty()) {
            return cell(s);
        }
    }
    op["responses"]
        .as_object()
        .and_then(|r| {
            r.iter()
                .find(|(code, _)| code.starts_with('2'))
                .and_then(|(_, answer)| answer["description"].as_str())
        })
        .map(cell)
        .unwrap_or_default()
}

/// The route table of the OpenAPI document `doc`, in its order.
fn route_table(doc: &Value) -> String {
    let mut out = String::from("| method | path | what |\n|---|---|---|\n");
    let paths = doc["paths"].as_object().expect("the document has paths");
    for (path, item) in paths {
        for method in METHODS {
            if let Some(op) = item.get(method) {
                out.push_str(&format!(
                    "| `{}` | `{path}` | {} |\n",
                    method.to_uppercase(),
                    operation_summary(op)
                ));
            }
        }
    }
    out
}

#[test]
fn the_range_table_is_the_declared_ranges() {
    let mut problems = Vec::new();
    generated_block(
        "docs/deployment.md",
        "ranges",
        &haptic_proto::ranges::markdown_table(),
        "the range table (haptic_proto::ranges::markdown_table())",
        &mut problems,
    );
    report("docs/deployment.md against the named ranges", &problems);
}

#[test]
fn the_key_table_is_the_declared_keys() {
    let mut problems = Vec::new();
    generated_block(
        "docs/deployment.md",
        "keys",
        &haptic_proto::keys::markdown_table(),
        "the key table (haptic_proto::keys::markdown_table())",
        &mut problems,
    );
    report("docs/deployment.md against the key table", &problems);
}

#[test]
fn the_route_table_is_the_openapi_documents() {
    let doc = haptic_gateway::http::openapi();
    let mut problems = Vec::new();
    generated_block(
        "docs/http-api.md",
        "routes",
        &route_table(&doc),
        "the gateway's OpenAPI document (haptic_gateway::http::openapi())",
        &mut problems,
    );
    report("docs/http-api.md against the OpenAPI document", &problems);
}

// ---------------------------------------------------------------------------
// The configuration keys

/// A number as people write it: `0.5`, `25`, `1e308`.
fn number(v: &Value) -> String {
    match (v.as_u64(), v.as_i64(), v.as_f64()) {
        (Some(u), _, _) => u.to_string(),
        (_, Some(i), _) => i.to_string(),
        (_, _, Some(x)) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{x:.0}"),
        (_, _, Some(x)) => x.to_string(),
        _ => v.to_string(),
    }
}

/// The schema of an optional value's value (`anyOf` [T, null]), or `None`.
fn optional(s: &Value) -> Option<&Value> {
    match s["anyOf"].as_array().map(Vec::as_slice) {
        Some([t, null]) if null["type"] == "null" => Some(t),
        _ => None,
    }
}

fn is_table(s: &Value) -> bool {
    s["type"] == "object" && s["properties"].is_object()
}

/// A list of tables (items an object, or tagged objects).
fn table_items(s: &Value) -> Option<&Value> {
    let items = &s["items"];
    (s["type"] == "array" && (is_table(items) || items["oneOf"].is_array())).then_some(items)
}

fn type_name(s: &Value) -> String {
    if let Some(t) = optional(s) {
        return format!("{}, optional", type_name(t));
    }
    if s["oneOf"].is_array() {
        return "tagged table".into();
    }
    match s["type"].as_str() {
        Some("array") => {
            let item = type_name(&s["items"]);
            match (s["minItems"].as_u64(), s["maxItems"].as_u64()) {
                (Some(lo), Some(hi)) if lo == hi => format!("[{item}; {lo}]"),
                _ => format!("list of {item}"),
            }
        }
        Some("object") => "table".into(),
        Some(t) => t.into(),
        None => "any".into(),
    }
}

fn range_text(s: &Value) -> String {
    if let Some(t) = optional(s) {
        return range_text(t);
    }
    let mut parts = Vec::new();
    if let Some(names) = s["enum"].as_array() {
        let names: Vec<String> = names
            .iter()
            .map(|n| {
                format!(
                    "`{}`",
                    n.as_str().map_or_else(|| n.to_string(), str::to_owned)
                )
            })
            .collect();
        parts.push(format!("one of {}", names.join(", ")));
    }
    let low = match (s.get("minimum"), s.get("exclusiveMinimum")) {
        (Some(m), _) => Some(format!("[{}", number(m))),
        (_, Some(m)) => Some(format!("({}", number(m))),
        _ => None,
    };
    match (low, s.get("maximum")) {
        (Some(lo), Some(hi)) => parts.push(format!("{lo}, {}]", number(hi))),
        (Some(lo), None) => parts.push(format!("{lo}, ∞)")),
        (None, Some(hi)) => parts.push(format!("(-∞, {}]", number(hi))),
        (None, None) => {}
    }
    if let (Some(lo), Some(hi)) = (s.get("minLength"), s.get("maxLength")) {
        parts.push(format!("{}–{} characters", number(lo), number(hi)));
    }
    if let Some(p) = s["pattern"].as_str() {
        parts.push(format!("`{p}`"));
    }
    if s["type"] == "array" {
        let fixed = s["minItems"] == s["maxItems"] && s["minItems"].is_u64();
        if !fixed && let (Some(lo), Some(hi)) = (s.get("minItems"), s.get("maxItems")) {
            parts.push(format!("{}–{} items", number(lo), number(hi)));
        }
        if table_items(s).is_none() {
            // A list of vectors: their range already says "each".
            let each = range_text(&s["items"]);
            if each.starts_with("each ") {
                parts.push(each);
            } else if !each.is_empty() {
                parts.push(format!("each {each}"));
            }
        }
    }
    if s.get("not").is_some() {
        parts.push("not the zero vector".into());
    }
    parts.join("; ")
}

fn default_text(s: &Value) -> String {
    match s.get("default") {
        // An optional value's default is its absence.
        None if optional(s).is_some() => "absent".into(),
        None => String::new(),
        Some(Value::Null) => "absent".into(),
        Some(Value::Array(items)) if items.iter().any(Value::is_object) => {
            format!("{} item(s)", items.len())
        }
        Some(v) => {
            let text = match v {
                Value::Number(_) => number(v),
                _ => v.to_string(),
            };
            format!("`{text}`")
        }
    }
}

/// Rows of the table of `schema`'s keys under `prefix`.
fn key_rows(prefix: &str, schema: &Value, out: &mut Vec<String>) {
    let Some(props) = schema["properties"].as_object() else {
        return;
    };
    for (key, s) in props {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        out.push(format!(
            "| `{path}` | {} | {} | {} | {} |",
            cell(&type_name(s)),
            cell(&default_text(s)),
            cell(&range_text(s)),
            cell(s["description"].as_str().unwrap_or(""))
        ));
        let inner = optional(s).unwrap_or(s);
        if is_table(inner) {
            key_rows(&path, inner, out);
        } else if let Some(items) = table_items(inner) {
            match items["oneOf"].as_array() {
                Some(kinds) => {
                    for kind in kinds {
                        let tag = kind["properties"]["kind"]["enum"][0]
                            .as_str()
                            .unwrap_or("?");
                        let mut fields = kind.clone();
                        if let Some(p) = fields["properties"].as_object_mut() {
                            p.remove("kind");
                        }
                        key_rows(&format!("{path}[kind={tag}]"), &fields, out);
                    }
                }
                None => key_rows(&format!("{path}[]"), items, out),
            }
        }
    }
}

fn key_table(schema: &Value) -> String {
    let mut rows = Vec::new();
    key_rows("", schema, &mut rows);
    let mut out =
        String::from("| key | type | default | range | description |\n|---|---|---|---|---|\n");
    for row in rows {
        out.push_str(&row);
        out.push('\n');
    }
    out
}

#[test]
fn the_configuration_tables_are_the_declared_keys() {
    use haptic_proto::schema::doc_schema;
    let mut problems = Vec::new();
    generated_block(
        "docs/configuration.md",
        "config:node",
        &key_table(&doc_schema::<haptic_core::config::NodeConfig>()),
        "the node's declared configuration (haptic_core::config::NodeConfig)",
        &mut problems,
    );
    generated_block(
        "docs/configuration.md",
        "config:gateway",
        &key_table(&doc_schema::<haptic_gateway::config::GatewayConfig>()),
        "the gateway's declared configuration (haptic_gateway::config::GatewayConfig)",
        &mut problems,
    );
    report(
        "docs/configuration.md against the declared configurations",
        &problems,
    );
}

#[test]
fn key_tables_name_nested_listed_and_tagged_keys_with_their_ranges() {
    let schema = serde_json::json!({
        "type": "object",
        "properties": {
            "rate_hz": { "type": "number", "exclusiveMinimum": 0.0, "maximum": 1000.0, "default": 100.0, "description": "A rate | Hz." },
            "inner": { "type": "object", "description": "Inner.", "properties": {
                "name": { "anyOf": [{ "type": "string", "minLength": 1, "maxLength": 8 }, { "type": "null" }] },
                "path": { "type": "array", "minItems": 2, "maxItems": 9, "items": { "type": "array", "items": { "type": "number", "minimum": -1.0, "maximum": 1.0 }, "minItems": 2, "maxItems": 2 } }
            }},
            "parts": { "type": "array", "minItems": 1, "maxItems": 4, "default": [{ "kind": "box" }], "items": { "oneOf": [
                { "type": "object", "properties": { "kind": { "type": "string", "enum": ["box"] }, "min_m": { "type": "array", "items": { "type": "number", "minimum": -2.0, "maximum": 2.0 }, "minItems": 3, "maxItems": 3 } } }
            ]}}
        }
    });
    assert_eq!(
        key_table(&schema),
        "| key | type | default | range | description |\n|---|---|---|---|---|\n\
         | `rate_hz` | number | `100` | (0, 1000] | A rate \\| Hz. |\n\
         | `inner` | table |  |  | Inner. |\n\
         | `inner.name` | string, optional | absent | 1–8 characters |  |\n\
         | `inner.path` | list of [number; 2] |  | 2–9 items; each [-1, 1] |  |\n\
         | `parts` | list of tagged table | 1 item(s) | 1–4 items |  |\n\
         | `parts[kind=box].min_m` | [number; 3] |  | each [-2, 2] |  |\n"
    );
}
