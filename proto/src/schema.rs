//! Configuration documents declared once: every key with its type, its
//! default, its documented range and its description on one line, from
//! which [`section!`](crate::section) generates the serde struct, its
//! `Default`, the range check naming the dotted path of each bad value, and
//! the JSON Schema the gateway serves (which the dashboard reads for its
//! field names, labels and limits).
//!
//! ```
//! haptic_proto::section! {
//!     /// The tare.
//!     pub struct Tare {
//!         /// A stillness window, s.
//!         pub window_s: f64 = 0.1; haptic_proto::schema::above(0.0, 10.0),
//!     }
//! }
//! let mut problems = Vec::new();
//! haptic_proto::schema::check_doc(&Tare { window_s: 0.0 }, "tare", &mut problems);
//! assert_eq!(problems[0].to_string(), "tare.window_s: must be in (0, 10], got 0");
//! ```
//!
//! Cross-field rules (a release threshold below the contact threshold, a
//! gesture area on the shell, ...) are the sensing core's validation; what
//! is here is what a value must be on its own.

use serde::Serialize;
use serde_json::{Value as Json, json};
use std::fmt;

/// One thing wrong with a document, with the dotted path of the field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldProblem {
    pub field: String,
    pub message: String,
}

impl fmt::Display for FieldProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

/// Problems on one line: `a.b: why; c: why`.
pub fn joined(problems: &[FieldProblem]) -> String {
    problems
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// `text` cut to at most `max` characters (with `…` when cut): what a node
/// writes into a bounded field always fits it.
pub fn clip(text: String, max: usize) -> String {
    if text.chars().count() <= max {
        return text;
    }
    let mut cut: String = text.chars().take(max.saturating_sub(1)).collect();
    cut.push('…');
    cut
}

/// The documented range of a value: numbers (each component of a vector),
/// the length of a list, the length of a string.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limit {
    /// Lower bound of a number (or of each component).
    pub min: f64,
    /// The lower bound itself is not allowed.
    pub min_open: bool,
    pub max: f64,
    /// A vector must not be the zero vector (a direction).
    pub nonzero: bool,
    /// Number of items of a list.
    pub items: (usize, usize),
    /// Number of characters of a string.
    pub chars: (usize, usize),
    /// Said after the range when a value is outside it.
    pub why: Option<&'static str>,
    /// A string of [`KEY_CHARS`] only (ids and names that become key
    /// chunks, file names, URL segments).
    pub key_chars: bool,
    /// A [`payload!`](macro@crate::payload) field that is `#[serde(flatten)]`:
    /// its own fields are named at the level of the struct holding it.
    pub flat: bool,
    /// The field's name on the wire, where `#[serde(rename)]` makes it
    /// differ from the Rust one.
    pub wire_name: Option<&'static str>,
}

/// What [`Limit::key_chars`] allows: ASCII letters, digits, `_` and `-`.
pub const KEY_CHARS: &str = "A-Za-z0-9_-";

/// No bound but finiteness (numbers) and sizes that fit any real document.
pub const fn any() -> Limit {
    Limit {
        min: f64::MIN,
        min_open: false,
        max: f64::MAX,
        nonzero: false,
        items: (0, 1024),
        chars: (0, 4096),
        why: None,
        key_chars: false,
        flat: false,
        wire_name: None,
    }
}

/// A `#[serde(flatten)]` field of a [`payload!`](macro@crate::payload): checked
/// with its own limits, its fields named as the holder's.
pub const fn flat() -> Limit {
    Limit {
        flat: true,
        ..any()
    }
}

/// `lo <= x <= hi`.
pub const fn range(lo: f64, hi: f64) -> Limit {
    Limit {
        min: lo,
        max: hi,
        ..any()
    }
}

/// `lo < x <= hi`.
pub const fn above(lo: f64, hi: f64) -> Limit {
    Limit {
        min: lo,
        min_open: true,
        max: hi,
        ..any()
    }
}

/// A direction: components within `[-1000, 1000]`, not all zero.
pub const fn direction() -> Limit {
    Limit {
        nonzero: true,
        ..range(-1000.0, 1000.0)
    }
}

/// A string of `lo..=hi` characters.
pub const fn chars(lo: usize, hi: usize) -> Limit {
    Limit {
        chars: (lo, hi),
        ..any()
    }
}

impl Limit {
    /// The same, for a list of `lo..=hi` items (the bounds above apply to
    /// each item).
    pub const fn items(self, lo: usize, hi: usize) -> Limit {
        Limit {
            items: (lo, hi),
            ..self
        }
    }

    /// The same, with the reason a value outside it is refused.
    pub const fn because(self, why: &'static str) -> Limit {
        Limit {
            why: Some(why),
            ..self
        }
    }

    /// The same, for a string of [`KEY_CHARS`] only.
    pub const fn key_chars(self) -> Limit {
        Limit {
            key_chars: true,
            ..self
        }
    }

    /// The same, for a field renamed on the wire (`#[serde(rename)]`).
    pub const fn wire_name(self, name: &'static str) -> Limit {
        Limit {
            wire_name: Some(name),
            ..self
        }
    }

    /// The range in words, for the documentation: `[-2, 2]`, `(0, 150]`,
    /// `1 to 64 characters of `A-Za-z0-9_-``, `[-100000, 100000], 1 to 192
    /// items`.
    pub fn in_words(&self) -> String {
        let mut parts = Vec::new();
        if self.bounded_below() || self.bounded_above() {
            parts.push(self.describe());
        }
        if self.chars != any().chars {
            let (lo, hi) = self.chars;
            parts.push(match self.key_chars {
                true => format!("{lo} to {hi} characters of `{KEY_CHARS}`"),
                false => format!("{lo} to {hi} characters"),
            });
        }
        if self.items != any().items {
            parts.push(format!("{} to {} items", self.items.0, self.items.1));
        }
        match parts.is_empty() {
            true => "any".into(),
            false => parts.join(", "),
        }
    }

    /// The JSON Schema `pattern` of a string within this limit:
    /// `^[A-Za-z0-9_-]{1,64}$` for an id.
    pub fn pattern(&self) -> String {
        let (lo, hi) = self.chars;
        let class = if self.key_chars { KEY_CHARS } else { "\\s\\S" };
        format!("^[{class}]{{{lo},{hi}}}$")
    }

    fn bounded_below(&self) -> bool {
        self.min > f64::MIN
    }

    fn bounded_above(&self) -> bool {
        self.max < f64::MAX
    }

    /// `(0, 10]`, `[0, 1]`, `at least 0`, ...
    fn describe(&self) -> String {
        match (self.bounded_below(), self.bounded_above()) {
            (true, true) => format!(
                "{}{}, {}]",
                if self.min_open { "(" } else { "[" },
                Num(self.min),
                Num(self.max)
            ),
            (true, false) if self.min_open => format!("above {}", Num(self.min)),
            (true, false) => format!("at least {}", Num(self.min)),
            (false, true) => format!("at most {}", Num(self.max)),
            (false, false) => "finite".into(),
        }
    }

    fn number_problem(&self, x: f64) -> Option<String> {
        let low = if self.min_open {
            x <= self.min
        } else {
            x < self.min
        };
        if !x.is_finite() || low || x > self.max {
            let mut m = if self.bounded_below() || self.bounded_above() {
                format!("must be in {}, got {}", self.describe(), Num(x))
            } else {
                format!("must be finite, got {}", Num(x))
            };
            if let Some(why) = self.why {
                m.push_str(": ");
                m.push_str(why);
            }
            return Some(m);
        }
        None
    }

    fn number_schema(&self, integer: bool) -> Json {
        let mut s = json!({ "type": if integer { "integer" } else { "number" } });
        if self.bounded_below() {
            let key = if self.min_open {
                "exclusiveMinimum"
            } else {
                "minimum"
            };
            s[key] = json!(self.min);
        }
        if self.bounded_above() {
            s["maximum"] = json!(self.max);
        }
        if let Some(why) = self.why {
            s["description"] = json!(why);
        }
        s
    }
}

/// A number as people write it: `0.5`, `25`, `1e308`.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && a.is_finite() && !(1e-4..1e6).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// A value a configuration document may hold: how it is checked against its
/// [`Limit`] and how it is described in JSON Schema.
pub trait Value {
    /// Adds a [`FieldProblem`] naming `path` for each thing wrong with `self`.
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>);
    /// The JSON Schema of values of this type within `limit`.
    fn schema(limit: &Limit) -> Json;
}

/// Checks a whole document (a [`section!`](crate::section) struct), naming
/// fields under `path` (empty for the root).
pub fn check_doc<T: Value>(doc: &T, path: &str, problems: &mut Vec<FieldProblem>) {
    doc.check(path, &any(), problems);
}

/// The JSON Schema of a whole document.
pub fn doc_schema<T: Value>() -> Json {
    T::schema(&any())
}

/// `a.b` (or `b` at the root).
pub fn join(path: &str, field: &str) -> String {
    if path.is_empty() {
        field.to_owned()
    } else {
        format!("{path}.{field}")
    }
}

fn problem(problems: &mut Vec<FieldProblem>, path: &str, message: String) {
    problems.push(FieldProblem {
        field: path.to_owned(),
        message,
    });
}

impl Value for f64 {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        if let Some(m) = limit.number_problem(*self) {
            problem(problems, path, m);
        }
    }
    fn schema(limit: &Limit) -> Json {
        limit.number_schema(false)
    }
}

macro_rules! integer_value {
    ($($t:ty),*) => {$(
        impl Value for $t {
            fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
                // Integers are exact up to 2^53 as f64, far beyond any bound
                // a document declares.
                if let Some(m) = limit.number_problem(*self as f64) {
                    problem(problems, path, m);
                }
            }
            fn schema(limit: &Limit) -> Json {
                let mut s = limit.number_schema(true);
                if !limit.bounded_below() {
                    s["minimum"] = json!(<$t>::MIN);
                }
                if !limit.bounded_above() {
                    s["maximum"] = json!(<$t>::MAX);
                }
                s
            }
        }
    )*};
}
integer_value!(u32, u64, usize);

impl Value for bool {
    fn check(&self, _: &str, _: &Limit, _: &mut Vec<FieldProblem>) {}
    fn schema(_: &Limit) -> Json {
        json!({ "type": "boolean" })
    }
}

impl Value for String {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        let n = self.chars().count();
        let (lo, hi) = limit.chars;
        if n < lo || n > hi {
            problem(
                problems,
                path,
                format!("must have {lo} to {hi} characters, has {n}"),
            );
        } else if limit.key_chars
            && let Some(bad) = self
                .chars()
                .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            problem(
                problems,
                path,
                format!("may hold only ASCII letters, digits, `_` and `-`, not {bad:?}"),
            );
        }
    }
    fn schema(limit: &Limit) -> Json {
        let mut s =
            json!({ "type": "string", "minLength": limit.chars.0, "maxLength": limit.chars.1 });
        if limit.key_chars {
            s["pattern"] = json!(limit.pattern());
        }
        s
    }
}

impl<const N: usize> Value for [f64; N] {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        if let Some(m) = self.iter().find_map(|x| limit.number_problem(*x)) {
            problem(problems, path, format!("{m} (each component of {self:?})"));
        } else if limit.nonzero && self.iter().all(|x| x.abs() < 1e-9) {
            problem(problems, path, "must not be the zero vector".into());
        }
    }
    fn schema(limit: &Limit) -> Json {
        let mut s = json!({
            "type": "array",
            "items": f64::schema(limit),
            "minItems": N,
            "maxItems": N,
        });
        if limit.nonzero {
            // Not every component within 1e-9 of zero: the check above.
            s["not"] = json!({
                "type": "array",
                "items": { "type": "number", "exclusiveMinimum": -1e-9, "exclusiveMaximum": 1e-9 },
            });
            s["description"] = json!("a direction: not the zero vector");
        }
        s
    }
}

impl<T: Value> Value for Vec<T> {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        let (lo, hi) = limit.items;
        if self.len() < lo || self.len() > hi {
            problem(
                problems,
                path,
                format!("must have {lo} to {hi} items, has {}", self.len()),
            );
        }
        for (i, item) in self.iter().enumerate() {
            item.check(&format!("{path}[{i}]"), limit, problems);
        }
    }
    fn schema(limit: &Limit) -> Json {
        json!({
            "type": "array",
            "items": T::schema(limit),
            "minItems": limit.items.0,
            "maxItems": limit.items.1,
        })
    }
}

impl<T: Value> Value for Option<T> {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        if let Some(v) = self {
            v.check(path, limit, problems);
        }
    }
    fn schema(limit: &Limit) -> Json {
        json!({ "anyOf": [T::schema(limit), { "type": "null" }] })
    }
}

/// The wire names of a unit-variant enum's variants, for its schema.
pub fn enum_schema<T: Serialize>(variants: &[T], description: &str) -> Json {
    let names: Vec<Json> = variants
        .iter()
        .filter_map(|v| serde_json::to_value(v).ok())
        .collect();
    json!({ "type": "string", "enum": names, "description": description })
}

/// The schema of an object with these properties (name, description,
/// schema, default): what [`section!`](crate::section) generates.
pub fn object_schema(
    name: &str,
    description: &str,
    fields: Vec<(&str, String, Json, Json)>,
) -> Json {
    let mut properties = serde_json::Map::new();
    for (field, doc, mut schema, default) in fields {
        // The field's meaning first, then what its type adds (a direction
        // is not the zero vector, why a bound is where it is).
        let what = schema["description"].as_str().map(str::to_owned);
        let text = match (doc.is_empty(), what) {
            // A section's own description as its field's doc: said once.
            (false, Some(w)) if doc.contains(&w) => doc,
            (false, Some(w)) if w.contains(&doc) => w,
            (false, Some(w)) => format!("{doc} ({w})"),
            (false, None) => doc,
            (true, Some(w)) => w,
            (true, None) => String::new(),
        };
        if !text.is_empty() {
            schema["description"] = json!(text);
        }
        // Objects have their defaults on their own fields; null is no
        // default (a required field).
        if !default.is_null() && !default.is_object() {
            schema["default"] = default;
        }
        properties.insert(field.to_owned(), schema);
    }
    json!({
        "title": name,
        "description": description,
        "type": "object",
        "additionalProperties": false,
        "properties": properties,
    })
}

/// A JSON Schema as an OpenAPI schema object, for the gateway's document.
pub fn openapi(schema: &Json) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
    serde_json::from_value(schema.clone()).unwrap_or_else(|_| {
        // Not reachable for the schemas built here (a test converts every
        // one); an empty schema accepts anything rather than failing the
        // whole document.
        utoipa::openapi::RefOr::T(utoipa::openapi::schema::Schema::default())
    })
}

/// Doc-comment lines as one description.
pub fn doc_text(lines: &[&str]) -> String {
    lines
        .iter()
        .map(|l| l.trim())
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Declares a configuration section: every field with its type, default,
/// [`Limit`] and doc comment, in one place. Generates the struct (serde,
/// every key optional with the declared default, unknown keys refused), its
/// `Default`, and its [`Value`] implementation (the range check of every
/// field, recursively, and the JSON Schema).
///
/// With `required;` before the struct, every key must be given (a request
/// body, say): the schema lists them all as required, and the default is
/// only a starting point for code.
#[macro_export]
macro_rules! section {
    (
        required;
        $(#[doc = $sdoc:literal])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $fvis:vis $field:ident : $ty:ty = $default:expr ; $limit:expr
            ),* $(,)?
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Debug, Clone, PartialEq, ::serde::Serialize, ::serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        $vis struct $name {
            $( $(#[doc = $doc])* $fvis $field: $ty, )*
        }
        $crate::section!(@impl [$($sdoc),*], $name, { $( [$($doc),*] $field : $ty = $default ; $limit ; true ),* });
    };
    (
        $(#[doc = $sdoc:literal])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $fvis:vis $field:ident : $ty:ty = $default:expr ; $limit:expr
            ),* $(,)?
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Debug, Clone, PartialEq, ::serde::Serialize, ::serde::Deserialize)]
        #[serde(default, deny_unknown_fields)]
        $vis struct $name {
            $( $(#[doc = $doc])* $fvis $field: $ty, )*
        }
        $crate::section!(@impl [$($sdoc),*], $name, { $( [$($doc),*] $field : $ty = $default ; $limit ; false ),* });
    };
    // The Default, the range check and the schema; `$required` per key.
    (@impl [$($sdoc:literal),*], $name:ident, { $( [$($doc:literal),*] $field:ident : $ty:ty = $default:expr ; $limit:expr ; $required:expr ),* }) => {
        impl ::core::default::Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $crate::schema::Value for $name {
            fn check(
                &self,
                path: &str,
                _limit: &$crate::schema::Limit,
                problems: &mut ::std::vec::Vec<$crate::schema::FieldProblem>,
            ) {
                $(
                    $crate::schema::Value::check(
                        &self.$field,
                        &$crate::schema::join(path, stringify!($field)),
                        &$limit,
                        problems,
                    );
                )*
            }

            fn schema(_limit: &$crate::schema::Limit) -> ::serde_json::Value {
                let default = <$name as ::core::default::Default>::default();
                let required: ::std::vec::Vec<&str> = [$( ($required, stringify!($field)) ),*]
                    .into_iter()
                    .filter_map(|(required, field)| required.then_some(field))
                    .collect();
                let mut s = $crate::schema::object_schema(
                    stringify!($name),
                    &$crate::schema::doc_text(&[$($sdoc),*]),
                    vec![$(
                        (
                            stringify!($field),
                            $crate::schema::doc_text(&[$($doc),*]),
                            <$ty as $crate::schema::Value>::schema(&$limit),
                            if $required {
                                ::serde_json::Value::Null
                            } else {
                                ::serde_json::to_value(&default.$field)
                                    .unwrap_or(::serde_json::Value::Null)
                            },
                        ),
                    )*],
                );
                if !required.is_empty() {
                    s["required"] = ::serde_json::json!(required);
                }
                s
            }
        }

        impl $crate::__utoipa::PartialSchema for $name {
            fn schema() -> $crate::__utoipa::openapi::RefOr<$crate::__utoipa::openapi::schema::Schema> {
                $crate::schema::openapi(&$crate::schema::doc_schema::<$name>())
            }
        }

        impl $crate::__utoipa::ToSchema for $name {}
    };
}

/// A key given, read as its own type (not as an `Option`, which would take
/// `null` for absent): see [`partial_section!`](crate::partial_section).
#[doc(hidden)]
pub fn given_key<'de, D: serde::Deserializer<'de>, T: serde::Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// A count, which JSON (and JSON Schema, whose integers include `12.0`) may
/// write as a whole float: `12` and `12.0` are 12; `12.5` or `-1` is not a
/// count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize)]
#[serde(transparent)]
pub struct Count(pub usize);

impl<'de> serde::Deserialize<'de> for Count {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let x = <f64 as serde::Deserialize>::deserialize(d)?;
        if x.fract() == 0.0 && (0.0..=u32::MAX as f64).contains(&x) {
            Ok(Count(x as usize))
        } else {
            Err(serde::de::Error::custom(format!(
                "a count must be a whole number from 0, got {x}"
            )))
        }
    }
}

impl Value for Count {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        self.0.check(path, limit, problems);
    }
    fn schema(limit: &Limit) -> Json {
        usize::schema(limit)
    }
}

/// Declares a section some of whose keys must be given (a virtual touch's
/// point, say) and the rest take their default: a key written without
/// `= default` is required; a key given is read as its type, so `null` is
/// refused where the type has none. Keys may carry `#[serde(...)]`
/// attributes for their serialization after their doc comment
/// (`skip_serializing_if`). Otherwise as [`section!`](crate::section): unknown keys
/// refused, the range check of every key, the JSON Schema with the
/// required keys and the defaults of the others.
#[macro_export]
macro_rules! partial_section {
    (
        $(#[doc = $sdoc:literal])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $(#[serde($($fserde:tt)*)])*
                $fvis:vis $field:ident : $ty:ty $(= $default:expr)? ; $limit:expr
            ),* $(,)?
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Debug, Clone, PartialEq, ::serde::Serialize)]
        $vis struct $name {
            $( $(#[doc = $doc])* $(#[serde($($fserde)*)])* $fvis $field: $ty, )*
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> ::core::result::Result<Self, D::Error> {
                // A key absent is `None`; a key given is read as its type
                        // (so `null` is refused where the type has no null).
                        #[derive(::serde::Deserialize)]
                        #[serde(deny_unknown_fields)]
                        struct Keys {
                    $(
                        #[serde(default, deserialize_with = "haptic_proto::schema::given_key")]
                        $field: ::core::option::Option<$ty>,
                    )*
                }
                let keys = <Keys as ::serde::Deserialize>::deserialize(d)?;
                Ok($name {
                    $( $field: match keys.$field {
                        ::core::option::Option::Some(v) => v,
                        ::core::option::Option::None => $crate::partial_section!(@missing D, $field $(, $default)?),
                    }, )*
                })
            }
        }

        $crate::section!(@impl [$($sdoc),*], $name, { $(
            [$($doc),*] $field : $ty = $crate::partial_section!(@default $($default)?) ; $limit ;
                $crate::partial_section!(@required $($default)?)
        ),* });
    };
    (@missing $d:ident, $field:ident) => {
        return ::core::result::Result::Err(<$d::Error as ::serde::de::Error>::missing_field(stringify!($field)))
    };
    (@missing $d:ident, $field:ident, $default:expr) => { $default };
    (@default) => { ::core::default::Default::default() };
    (@default $default:expr) => { $default };
    (@required) => { true };
    (@required $default:expr) => { false };
}

/// Implements [`Value`] for types whose every value serde accepts is
/// valid (unit-variant enums): no check. The schema is the type's OpenAPI
/// one (`any_value!(A, B)`, for `utoipa::ToSchema` types), or lists the
/// variants' wire names (`any_value!(T = [T::A, T::B], "what it is")`).
#[macro_export]
macro_rules! any_value {
    ($t:ty = $variants:expr, $description:literal) => {
        $crate::any_value!(@impl $t, $crate::schema::enum_schema(&$variants, $description));
    };
    ($($t:ty),* $(,)?) => {$(
        $crate::any_value!(@impl $t, $crate::payload::openapi_json::<$t>());
    )*};
    (@impl $t:ty, $schema:expr) => {
        impl $crate::schema::Value for $t {
            fn check(
                &self,
                _: &str,
                _: &$crate::schema::Limit,
                _: &mut ::std::vec::Vec<$crate::schema::FieldProblem>,
            ) {
            }
            fn schema(_: &$crate::schema::Limit) -> ::serde_json::Value {
                $schema
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::section! {
        /// A test section.
        pub struct Inner {
            /// A rate, Hz.
            pub rate_hz: f64 = 100.0; above(0.0, 1000.0).because("faster is pointless"),
            pub name: String = "a".into(); chars(1, 8),
        }
    }

    crate::section! {
        pub struct Outer {
            pub inner: Inner = Inner::default(); any(),
            pub dirs: Vec<[f64; 3]> = vec![[1.0, 0.0, 0.0]]; direction().items(1, 2),
            pub count: u32 = 3; range(1.0, 9.0),
            pub note: Option<String> = None; chars(1, 4),
        }
    }

    #[test]
    fn every_bad_value_is_named_by_its_path_with_its_range() {
        let mut doc = Outer::default();
        let mut p = Vec::new();
        check_doc(&doc, "", &mut p);
        assert!(p.is_empty(), "{p:?}");
        doc.inner.rate_hz = f64::INFINITY;
        doc.inner.name = String::new();
        doc.dirs = vec![[0.0; 3], [1.0, 2e3, 0.0], [1.0, 0.0, 0.0]];
        doc.count = 0;
        doc.note = Some("toolong".into());
        check_doc(&doc, "", &mut p);
        let text: Vec<String> = p.iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "inner.rate_hz: must be in (0, 1000], got inf: faster is pointless",
                "inner.name: must have 1 to 8 characters, has 0",
                "dirs: must have 1 to 2 items, has 3",
                "dirs[0]: must not be the zero vector",
                "dirs[1]: must be in [-1000, 1000], got 2000 (each component of [1.0, 2000.0, 0.0])",
                "count: must be in [1, 9], got 0",
                "note: must have 1 to 4 characters, has 7",
            ]
        );
    }

    #[test]
    fn unknown_keys_are_refused_and_missing_ones_take_their_default() {
        let doc: Outer = serde_json::from_str(r#"{"inner":{"name":"b"}}"#).unwrap();
        assert_eq!(doc.inner.rate_hz, 100.0);
        assert_eq!(doc.count, 3);
        let err = serde_json::from_str::<Outer>(r#"{"inner":{"rate":1}}"#).unwrap_err();
        assert!(err.to_string().contains("unknown field `rate`"), "{err}");
    }

    #[test]
    fn the_schema_carries_types_ranges_defaults_and_descriptions() {
        let s = doc_schema::<Outer>();
        assert_eq!(s["additionalProperties"], false);
        let rate = &s["properties"]["inner"]["properties"]["rate_hz"];
        assert_eq!(rate["type"], "number");
        assert_eq!(rate["exclusiveMinimum"], 0.0);
        assert_eq!(rate["maximum"], 1000.0);
        assert_eq!(rate["default"], 100.0);
        assert_eq!(rate["description"], "A rate, Hz. (faster is pointless)");
        let dirs = &s["properties"]["dirs"];
        assert_eq!(dirs["maxItems"], 2);
        assert_eq!(dirs["items"]["minItems"], 3);
        assert_eq!(dirs["items"]["items"]["minimum"], -1000.0);
        assert_eq!(s["properties"]["count"]["type"], "integer");
        assert_eq!(
            s["properties"]["note"]["anyOf"][1]["type"], "null",
            "{}",
            s["properties"]["note"]
        );
    }
}
