//! ROS 2 `.msg` definitions: the parser (the subset ROS messages use) and
//! the RIHS01 type hash computed from them.
//!
//! The hash is the one `rosidl_generator_type_description` computes and
//! rmw_zenoh puts in every key: SHA-256 of the JSON of the type description
//! (the type, then every type it references, sorted by name; default values
//! left out), written as Python's `json.dumps` writes it (`", "` and
//! `": "`).

use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A field's element type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Base {
    /// `bool`, `float64`, `string`, ...: the name.
    Primitive(&'static str),
    /// `string<=N`.
    BoundedString(u64),
    /// Another message, `pkg/msg/Type`.
    Nested(String),
}

/// Whether a field is one value or several.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    One,
    /// `T[N]`.
    Fixed(u64),
    /// `T[<=N]`.
    Bounded(u64),
    /// `T[]`.
    Unbounded,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub base: Base,
    pub arity: Arity,
}

/// One message type, `pkg/msg/Type`, and its fields (constants are not
/// kept: they are not part of the hash or of the data).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgDef {
    pub name: String,
    pub fields: Vec<Field>,
}

/// What is wrong with a definition, and where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdlError {
    #[error("{msg} line {line}: {message}")]
    Syntax {
        msg: String,
        line: usize,
        message: String,
    },
    #[error("{msg} refers to `{missing}`, which is not defined")]
    Missing { msg: String, missing: String },
}

/// The primitive types and their type ids (`type_description_interfaces`
/// FieldType); `byte` is an octet.
const PRIMITIVES: [(&str, u8); 16] = [
    ("int8", 2),
    ("uint8", 3),
    ("int16", 4),
    ("uint16", 5),
    ("int32", 6),
    ("uint32", 7),
    ("int64", 8),
    ("uint64", 9),
    ("float32", 10),
    ("float64", 11),
    ("float128", 12),
    ("char", 13),
    ("bool", 15),
    ("byte", 16),
    ("octet", 16),
    ("string", 17),
];

const NESTED_ID: u8 = 1;
const BOUNDED_STRING_ID: u8 = 21;

fn valid_field_name(n: &str) -> bool {
    let mut chars = n.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && n.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !n.ends_with('_')
        && !n.contains("__")
}

fn valid_type_chunk(n: &str) -> bool {
    n.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Parses the `.msg` text of `name` (`pkg/msg/Type`).
pub fn parse(name: &str, text: &str) -> Result<MsgDef, IdlError> {
    let package = name.split('/').next().unwrap_or_default();
    let mut fields = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let err = |message: String| IdlError::Syntax {
            msg: name.to_owned(),
            line: i + 1,
            message,
        };
        let line = raw.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(ty), Some(rest)) = (parts.next(), parts.next()) else {
            return Err(err(format!("`{line}`: a field is `TYPE NAME`")));
        };
        // A constant: `TYPE NAME=VALUE`.
        if rest.contains('=') || line[ty.len()..].trim_start().contains('=') {
            continue;
        }
        if !valid_field_name(rest) {
            return Err(err(format!(
                "`{rest}` is not a field name (lower case letters, digits, single underscores)"
            )));
        }
        let (elem, arity) = match ty.split_once('[') {
            None => (ty, Arity::One),
            Some((elem, bound)) => {
                let bound = bound
                    .strip_suffix(']')
                    .ok_or_else(|| err(format!("`{ty}`: an array type ends with `]`")))?;
                let number = |s: &str| {
                    s.parse::<u64>()
                        .ok()
                        .filter(|n| *n > 0)
                        .ok_or_else(|| err(format!("`{ty}`: `{s}` is not a positive size")))
                };
                let arity = if bound.is_empty() {
                    Arity::Unbounded
                } else if let Some(n) = bound.strip_prefix("<=") {
                    Arity::Bounded(number(n)?)
                } else {
                    Arity::Fixed(number(bound)?)
                };
                (elem, arity)
            }
        };
        let base = if let Some(n) = elem.strip_prefix("string<=") {
            Base::BoundedString(
                n.parse::<u64>()
                    .ok()
                    .filter(|n| *n > 0)
                    .ok_or_else(|| err(format!("`{elem}`: `{n}` is not a positive bound")))?,
            )
        } else if let Some((p, _)) = PRIMITIVES.iter().find(|(p, _)| *p == elem) {
            Base::Primitive(p)
        } else {
            let (pkg, ty_name) = match elem.split_once('/') {
                Some((p, t)) => (p, t),
                None => (package, elem),
            };
            if !valid_type_chunk(pkg) || !valid_type_chunk(ty_name) {
                return Err(err(format!("`{elem}` is not a type")));
            }
            Base::Nested(format!("{pkg}/msg/{ty_name}"))
        };
        fields.push(Field {
            name: rest.to_owned(),
            base,
            arity,
        });
    }
    Ok(MsgDef {
        name: name.to_owned(),
        fields,
    })
}

/// A set of message definitions, by name.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    defs: BTreeMap<String, MsgDef>,
}

impl Registry {
    /// Parses `(name, text)` pairs; every nested type must be among them.
    pub fn new<'a>(
        sources: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Registry, IdlError> {
        let mut defs = BTreeMap::new();
        for (name, text) in sources {
            defs.insert(name.to_owned(), parse(name, text)?);
        }
        for d in defs.values() {
            for f in &d.fields {
                if let Base::Nested(n) = &f.base
                    && !defs.contains_key(n)
                {
                    return Err(IdlError::Missing {
                        msg: d.name.clone(),
                        missing: n.clone(),
                    });
                }
            }
        }
        Ok(Registry { defs })
    }

    pub fn get(&self, name: &str) -> Option<&MsgDef> {
        self.defs.get(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.defs.keys().map(String::as_str)
    }

    /// The RIHS01 hash of `name`, `RIHS01_<64 hex digits>`; `None` for a
    /// type not in the registry.
    pub fn rihs01(&self, name: &str) -> Option<String> {
        let json = self.type_description_json(name)?;
        let digest = Sha256::digest(json.as_bytes());
        let mut s = String::from("RIHS01_");
        for b in digest {
            let _ = write!(s, "{b:02x}");
        }
        Some(s)
    }

    /// The type description, as the hash reads it.
    pub fn type_description_json(&self, name: &str) -> Option<String> {
        let root = self.get(name)?;
        let mut referenced = BTreeMap::new();
        self.collect(root, &mut referenced);
        referenced.remove(name);
        let mut out = String::from("{\"type_description\": ");
        describe(root, &mut out);
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, d) in referenced.values().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            describe(d, &mut out);
        }
        out.push_str("]}");
        Some(out)
    }

    fn collect<'a>(&'a self, d: &'a MsgDef, into: &mut BTreeMap<&'a str, &'a MsgDef>) {
        for f in &d.fields {
            if let Base::Nested(n) = &f.base
                && let Some(nested) = self.get(n)
                && into.insert(n.as_str(), nested).is_none()
            {
                self.collect(nested, into);
            }
        }
    }
}

/// `{"type_name": ..., "fields": [...]}`; an empty message has the one
/// `uint8 structure_needs_at_least_one_member` field IDL gives it.
fn describe(d: &MsgDef, out: &mut String) {
    let _ = write!(out, "{{\"type_name\": \"{}\", \"fields\": [", d.name);
    let placeholder = [Field {
        name: "structure_needs_at_least_one_member".into(),
        base: Base::Primitive("uint8"),
        arity: Arity::One,
    }];
    let fields: &[Field] = if d.fields.is_empty() {
        &placeholder
    } else {
        &d.fields
    };
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let (increment, capacity) = match f.arity {
            Arity::One => (0, 0),
            Arity::Fixed(n) => (48, n),
            Arity::Bounded(n) => (96, n),
            Arity::Unbounded => (144, 0),
        };
        let (id, string_capacity, nested) = match &f.base {
            Base::Primitive(p) => (
                PRIMITIVES
                    .iter()
                    .find(|(q, _)| q == p)
                    .map_or(0, |(_, id)| *id),
                0,
                "",
            ),
            Base::BoundedString(n) => (BOUNDED_STRING_ID, *n, ""),
            Base::Nested(n) => (NESTED_ID, 0, n.as_str()),
        };
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {capacity}, \"string_capacity\": {string_capacity}, \"nested_type_name\": \"{nested}\"}}}}",
            f.name,
            u32::from(id) + increment,
        );
    }
    out.push_str("]}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_arrays_bounds_constants_and_defaults_parse() {
        let d = parse(
            "p/msg/T",
            "# a comment\nuint8 DEBUG=1\nint32 A = 2\nfloat64 x 0.5  # default\nstring<=10 s\nfloat64[3] v\nVector3[] vs\nstd_msgs/Header[<=4] hs\n",
        )
        .unwrap();
        let names: Vec<&str> = d.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "s", "v", "vs", "hs"]);
        assert_eq!(d.fields[1].base, Base::BoundedString(10));
        assert_eq!(d.fields[2].arity, Arity::Fixed(3));
        assert_eq!(d.fields[3].base, Base::Nested("p/msg/Vector3".into()));
        assert_eq!(d.fields[3].arity, Arity::Unbounded);
        assert_eq!(d.fields[4].base, Base::Nested("std_msgs/msg/Header".into()));
        assert_eq!(d.fields[4].arity, Arity::Bounded(4));
    }

    #[test]
    fn mistakes_are_named_with_their_line() {
        let e = parse("p/msg/T", "float64 x\nfloat64 Bad\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "p/msg/T line 2: `Bad` is not a field name (lower case letters, digits, single underscores)"
        );
        let e = parse("p/msg/T", "float64[0] x\n").unwrap_err();
        assert!(e.to_string().contains("not a positive size"), "{e}");
        let e = parse("p/msg/T", "float64\n").unwrap_err();
        assert!(e.to_string().contains("a field is `TYPE NAME`"), "{e}");
        let e = Registry::new([("p/msg/T", "Missing m\n")]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "p/msg/T refers to `p/msg/Missing`, which is not defined"
        );
    }
}
