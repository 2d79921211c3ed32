//! `--set key=value` on the command line: one dotted key, one TOML value.

use super::ConfigError;

/// Applies `a.b.c=value` to a TOML table: the value is TOML (`30`,
/// `[0.0, 0.0, 0.1]`, `"text"`); a bare word counts as a string.
pub fn apply(root: &mut toml::Table, item: &str) -> Result<(), ConfigError> {
    let bad = |message: &str| ConfigError::Override {
        item: item.to_owned(),
        message: message.to_owned(),
    };
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| bad("expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad("the key is empty or has an empty part"));
    }
    let value = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_owned()));
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().ok_or_else(|| bad("empty key"))?;
    let mut table = root;
    for part in parts {
        let entry = table
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(&format!("`{part}` is not a table")))?;
    }
    table.insert(last.to_owned(), value);
    Ok(())
}
