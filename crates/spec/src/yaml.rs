//! A YAML front end that keeps every node's position, and a serde `Deserializer` over it.
//!
//! Why not hand the text straight to a serde YAML crate: our specs use `kind:`-tagged components
//! (`{kind: navigate_to, tolerance_m: 0.1, ...}`), and serde's internally tagged enums buffer their
//! content before deserializing it, which throws away the line and column of every error inside a
//! component: the very place users make mistakes. Here the tree keeps a [`Mark`] on every node, and
//! `deserialize_enum` reads the `kind:` key itself, so an error anywhere carries the file position
//! and the field path (`reset[1].tolerance_m`). The same tree answers "where is field X" for the
//! semantic checks that run after parsing.
//!
//! Scalars follow the YAML 1.2 core schema (null/~, true/false, ints incl. 0x/0o, floats incl.
//! .inf/.nan); quoted scalars are always strings. Anchors and aliases are supported, duplicate
//! keys are errors, and only single-document files are accepted.

use std::collections::HashMap;
use std::fmt;

use saphyr_parser::{Event, Parser, ScalarStyle};
use serde::de::{self, DeserializeSeed, IntoDeserializer, Visitor};

/// A position in the source: 1-based line and column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Mark {
    pub line: usize,
    pub column: usize,
}

/// One element of a field path: a mapping key or a sequence index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Seg {
    Key(String),
    Index(usize),
}

/// A field path such as `scene.objects[0].mass_kg`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Path(pub Vec<Seg>);

impl Path {
    pub fn root() -> Self {
        Path(Vec::new())
    }
    pub fn key(&self, k: &str) -> Self {
        let mut v = self.0.clone();
        v.push(Seg::Key(k.to_string()));
        Path(v)
    }
    pub fn index(&self, i: usize) -> Self {
        let mut v = self.0.clone();
        v.push(Seg::Index(i));
        Path(v)
    }
    /// Parses `a.b[2].c` (the form this type prints).
    pub fn parse(s: &str) -> Self {
        let mut segs = Vec::new();
        for part in s.split('.').filter(|p| !p.is_empty()) {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if !name.is_empty() {
                segs.push(Seg::Key(name.to_string()));
            }
            while let Some(end) = rest.find(']') {
                if let Ok(i) = rest[1..end].parse() {
                    segs.push(Seg::Index(i));
                }
                rest = &rest[end + 1..];
            }
        }
        Path(segs)
    }
}

impl fmt::Display for Path {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return write!(f, "(document)");
        }
        let mut first = true;
        for s in &self.0 {
            match s {
                Seg::Key(k) => {
                    if !first {
                        write!(f, ".")?;
                    }
                    write!(f, "{k}")?;
                }
                Seg::Index(i) => write!(f, "[{i}]")?,
            }
            first = false;
        }
        Ok(())
    }
}

/// A parsed YAML node with its position.
#[derive(Clone, Debug)]
pub struct Node {
    pub mark: Mark,
    pub value: Value,
}

#[derive(Clone, Debug)]
pub enum Value {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<Node>),
    /// Keys are kept as nodes so errors can point at them; order is the file's order.
    Map(Vec<(Node, Node)>),
}

impl Value {
    fn describe(&self) -> String {
        match self {
            Value::Null => "null".into(),
            Value::Bool(b) => format!("boolean `{b}`"),
            Value::Int(i) => format!("integer `{i}`"),
            Value::Float(x) => format!("float `{x}`"),
            Value::Str(s) => format!("string {s:?}"),
            Value::Seq(_) => "a sequence".into(),
            Value::Map(_) => "a mapping".into(),
        }
    }
}

impl Node {
    /// The node at `path`, if it exists in the tree.
    pub fn get(&self, path: &Path) -> Option<&Node> {
        let mut cur = self;
        for seg in &path.0 {
            cur = match (seg, &cur.value) {
                (Seg::Key(k), Value::Map(entries)) => {
                    &entries.iter().find(|(key, _)| key.as_str() == Some(k.as_str()))?.1
                }
                (Seg::Index(i), Value::Seq(items)) => items.get(*i)?,
                _ => return None,
            };
        }
        Some(cur)
    }

    /// The deepest existing node along `path`: where to point an error about a missing field.
    pub fn locate(&self, path: &Path) -> Mark {
        let mut cur = self;
        for seg in &path.0 {
            let next = match (seg, &cur.value) {
                (Seg::Key(k), Value::Map(entries)) => {
                    entries.iter().find(|(key, _)| key.as_str() == Some(k.as_str())).map(|(_, v)| v)
                }
                (Seg::Index(i), Value::Seq(items)) => items.get(*i),
                _ => None,
            };
            match next {
                Some(n) => cur = n,
                None => break,
            }
        }
        cur.mark
    }

    pub fn as_str(&self) -> Option<&str> {
        match &self.value {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }
}

/// An error in a YAML document: where, which field, what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct YamlError {
    pub mark: Option<Mark>,
    pub path: Path,
    pub message: String,
    /// For a missing field: its name, appended to the path of the mapping that lacks it.
    missing: Option<&'static str>,
}

impl fmt::Display for YamlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.message)
    }
}
impl std::error::Error for YamlError {}

impl de::Error for YamlError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        YamlError { mark: None, path: Path::root(), message: msg.to_string(), missing: None }
    }
    fn unknown_field(field: &str, expected: &'static [&'static str]) -> Self {
        Self::custom(format_args!("unknown field `{field}`, expected one of: {}", expected.join(", ")))
    }
    fn unknown_variant(variant: &str, expected: &'static [&'static str]) -> Self {
        Self::custom(format_args!("unknown kind `{variant}`, expected one of: {}", expected.join(", ")))
    }
    fn missing_field(field: &'static str) -> Self {
        let mut e = Self::custom(format_args!("missing required field `{field}`"));
        e.missing = Some(field);
        e
    }
}

impl YamlError {
    /// Gives the error a place if it has none yet (the innermost place wins).
    fn locate(mut self, mark: Mark, path: &Path) -> Self {
        if self.mark.is_none() {
            self.mark = Some(mark);
            self.path = match self.missing {
                Some(field) => path.key(field),
                None => path.clone(),
            };
        }
        self
    }
}

/// Parses one YAML document into a [`Node`] tree.
pub fn parse(text: &str) -> Result<Node, YamlError> {
    let mut parser = Parser::new_from_str(text);
    let mut stack: Vec<Building> = Vec::new();
    let mut anchors: HashMap<usize, Node> = HashMap::new();
    let mut root: Option<Node> = None;
    let mut documents = 0usize;
    while let Some(ev) = parser.next_event() {
        let (event, span) = ev.map_err(|e| YamlError {
            mark: Some(Mark { line: e.marker().line(), column: e.marker().col() + 1 }),
            path: path_at_line(text, e.marker().line()),
            message: format!("YAML syntax error: {}", e.info()),
            missing: None,
        })?;
        let mark = Mark { line: span.start.line(), column: span.start.col() + 1 };
        let finished: Option<(Node, usize)> = match event {
            Event::StreamStart | Event::StreamEnd | Event::DocumentEnd | Event::Nothing => None,
            Event::DocumentStart(_) => {
                documents += 1;
                if documents > 1 {
                    return Err(YamlError {
                        mark: Some(mark),
                        path: Path::root(),
                        message: "a spec file holds one YAML document; found a second `---`".into(),
                        missing: None,
                    });
                }
                None
            }
            Event::Alias(id) => match anchors.get(&id) {
                Some(n) => Some((Node { mark, value: n.value.clone() }, 0)),
                None => {
                    return Err(YamlError {
                        mark: Some(mark),
                        path: Path::root(),
                        message: "alias to an unknown anchor".into(),
                        missing: None,
                    })
                }
            },
            Event::Scalar(text, style, anchor, tag) => {
                let tagged_str = tag.as_ref().is_some_and(|t| t.suffix == "str");
                let value = if style != ScalarStyle::Plain || tagged_str {
                    Value::Str(text.into_owned())
                } else {
                    resolve_plain(&text)
                };
                Some((Node { mark, value }, anchor))
            }
            Event::SequenceStart(anchor, _) => {
                stack.push(Building::Seq { mark, anchor, items: Vec::new() });
                None
            }
            Event::MappingStart(anchor, _) => {
                stack.push(Building::Map { mark, anchor, entries: Vec::new(), key: None });
                None
            }
            Event::SequenceEnd => match stack.pop() {
                Some(Building::Seq { mark, anchor, items }) => Some((Node { mark, value: Value::Seq(items) }, anchor)),
                _ => unreachable_structure(mark)?,
            },
            Event::MappingEnd => match stack.pop() {
                Some(Building::Map { mark, anchor, entries, .. }) => {
                    Some((Node { mark, value: Value::Map(entries) }, anchor))
                }
                _ => unreachable_structure(mark)?,
            },
        };
        if let Some((node, anchor)) = finished {
            if anchor != 0 {
                anchors.insert(anchor, node.clone());
            }
            match stack.split_last_mut() {
                None => root = Some(node),
                Some((Building::Seq { items, .. }, _)) => items.push(node),
                Some((Building::Map { entries, key, .. }, outer)) => match key.take() {
                    None => {
                        if !matches!(node.value, Value::Str(_) | Value::Int(_) | Value::Bool(_)) {
                            return Err(YamlError {
                                mark: Some(node.mark),
                                path: path_of_stack(outer),
                                message: format!("mapping keys must be plain names, found {}", node.value.describe()),
                                missing: None,
                            });
                        }
                        let name = key_text(&node);
                        if entries.iter().any(|(k, _)| key_text(k) == name) {
                            return Err(YamlError {
                                mark: Some(node.mark),
                                path: path_of_stack(outer).key(&name),
                                message: format!("duplicate key `{name}`"),
                                missing: None,
                            });
                        }
                        *key = Some(node);
                    }
                    Some(k) => entries.push((k, node)),
                },
            }
        }
    }
    Ok(root.unwrap_or(Node { mark: Mark { line: 1, column: 1 }, value: Value::Null }))
}

/// The block-style field path that encloses `line`, read from the indentation of the lines
/// before it. The parser reports syntax errors before it emits the events around them, so this
/// is how a syntax error gets a field path.
fn path_at_line(text: &str, line: usize) -> Path {
    let mut stack: Vec<(usize, Seg)> = Vec::new();
    for raw in text.lines().take(line.saturating_sub(1)) {
        let trimmed = raw.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with("---") {
            continue;
        }
        let mut indent = raw.len() - trimmed.len();
        let mut rest = trimmed;
        if rest == "-" || rest.starts_with("- ") {
            while stack.last().is_some_and(|(i, _)| *i > indent) {
                stack.pop();
            }
            let next = match stack.last() {
                Some((i, Seg::Index(n))) if *i == indent => n + 1,
                _ => 0,
            };
            if matches!(stack.last(), Some((i, Seg::Index(_))) if *i == indent) {
                stack.pop();
            }
            stack.push((indent, Seg::Index(next)));
            rest = rest[1..].trim_start();
            indent += trimmed.len() - rest.len();
            if rest.is_empty() {
                continue;
            }
        } else {
            while stack.last().is_some_and(|(i, _)| *i >= indent) {
                stack.pop();
            }
        }
        if let Some((key, value)) = rest.split_once(':') {
            let value = value.trim();
            let open_flow = value.chars().filter(|c| matches!(c, '[' | '{')).count()
                > value.chars().filter(|c| matches!(c, ']' | '}')).count();
            let is_block_parent = value.is_empty() || value.starts_with('#') || value.starts_with('&') || open_flow;
            if is_block_parent && !key.starts_with(['{', '[', '"', '\'']) {
                stack.push((indent, Seg::Key(key.trim().to_string())));
            }
        }
    }
    Path(stack.into_iter().map(|(_, s)| s).collect())
}

/// The field path the parser was inside when it stopped.
fn path_of_stack(stack: &[Building]) -> Path {
    let mut p = Path::root();
    for b in stack {
        match b {
            Building::Seq { items, .. } => p = p.index(items.len().saturating_sub(1)),
            Building::Map { entries, key, .. } => {
                if let Some(k) = key.as_ref().or(entries.last().map(|(k, _)| k)) {
                    p = p.key(&key_text(k));
                }
            }
        }
    }
    p
}

fn unreachable_structure(mark: Mark) -> Result<Option<(Node, usize)>, YamlError> {
    Err(YamlError { mark: Some(mark), path: Path::root(), message: "malformed YAML structure".into(), missing: None })
}

fn key_text(n: &Node) -> String {
    match &n.value {
        Value::Str(s) => s.clone(),
        Value::Int(i) => i.to_string(),
        Value::Bool(b) => b.to_string(),
        other => other.describe(),
    }
}

enum Building {
    Seq { mark: Mark, anchor: usize, items: Vec<Node> },
    Map { mark: Mark, anchor: usize, entries: Vec<(Node, Node)>, key: Option<Node> },
}

fn resolve_plain(s: &str) -> Value {
    match s {
        "" | "~" | "null" | "Null" | "NULL" => return Value::Null,
        "true" | "True" | "TRUE" => return Value::Bool(true),
        "false" | "False" | "FALSE" => return Value::Bool(false),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => return Value::Float(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => return Value::Float(f64::NEG_INFINITY),
        ".nan" | ".NaN" | ".NAN" => return Value::Float(f64::NAN),
        _ => {}
    }
    if let Some(hex) = s.strip_prefix("0x") {
        if let Ok(i) = i64::from_str_radix(hex, 16) {
            return Value::Int(i);
        }
    }
    if let Some(oct) = s.strip_prefix("0o") {
        if let Ok(i) = i64::from_str_radix(oct, 8) {
            return Value::Int(i);
        }
    }
    let numeric_start = s.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '+' || c == '.');
    if numeric_start {
        if let Ok(i) = s.parse::<i64>() {
            return Value::Int(i);
        }
        if s.chars().any(|c| c.is_ascii_digit()) {
            if let Ok(x) = s.parse::<f64>() {
                return Value::Float(x);
            }
        }
    }
    Value::Str(s.to_string())
}

// ------------------------------------------------------------------------------------------------
// serde Deserializer over the tree
// ------------------------------------------------------------------------------------------------

/// Deserializes `T` from a node; errors carry the position and field path of the offending node.
pub fn from_node<'de, T: de::Deserialize<'de>>(node: &'de Node) -> Result<T, YamlError> {
    T::deserialize(NodeDe { node, path: Path::root() })
}

struct NodeDe<'a> {
    node: &'a Node,
    path: Path,
}

impl<'a> NodeDe<'a> {
    fn err(&self, msg: impl fmt::Display) -> YamlError {
        YamlError { mark: Some(self.node.mark), path: self.path.clone(), message: msg.to_string(), missing: None }
    }
    fn invalid(&self, expected: &str) -> YamlError {
        self.err(format!("expected {expected}, found {}", self.node.value.describe()))
    }
    fn here<T>(&self, r: Result<T, YamlError>) -> Result<T, YamlError> {
        r.map_err(|e| e.locate(self.node.mark, &self.path))
    }
    fn float(&self) -> Result<f64, YamlError> {
        match self.node.value {
            Value::Int(i) => Ok(i as f64),
            Value::Float(x) => Ok(x),
            _ => Err(self.invalid("a number")),
        }
    }
    fn int(&self) -> Result<i64, YamlError> {
        match self.node.value {
            Value::Int(i) => Ok(i),
            _ => Err(self.invalid("an integer")),
        }
    }
}

macro_rules! de_int {
    ($name:ident, $visit:ident, $t:ty) => {
        fn $name<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
            let i = self.int()?;
            let x = <$t>::try_from(i)
                .map_err(|_| self.err(format!("integer {i} is out of range for {}", stringify!($t))))?;
            self.here(v.$visit(x))
        }
    };
}

impl<'de> de::Deserializer<'de> for NodeDe<'de> {
    type Error = YamlError;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        let r = match &self.node.value {
            Value::Null => v.visit_unit(),
            Value::Bool(b) => v.visit_bool(*b),
            Value::Int(i) => v.visit_i64(*i),
            Value::Float(x) => v.visit_f64(*x),
            Value::Str(s) => v.visit_borrowed_str(s),
            Value::Seq(items) => v.visit_seq(SeqAccess { items, i: 0, path: self.path.clone() }),
            Value::Map(entries) => v.visit_map(MapAccess { entries, i: 0, skip: None, path: self.path.clone() }),
        };
        self.here(r)
    }

    fn deserialize_bool<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match self.node.value {
            Value::Bool(b) => self.here(v.visit_bool(b)),
            _ => Err(self.invalid("true or false")),
        }
    }
    de_int!(deserialize_i8, visit_i8, i8);
    de_int!(deserialize_i16, visit_i16, i16);
    de_int!(deserialize_i32, visit_i32, i32);
    de_int!(deserialize_i64, visit_i64, i64);
    de_int!(deserialize_u8, visit_u8, u8);
    de_int!(deserialize_u16, visit_u16, u16);
    de_int!(deserialize_u32, visit_u32, u32);
    de_int!(deserialize_u64, visit_u64, u64);

    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        let x = self.float()?;
        self.here(v.visit_f32(x as f32))
    }
    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        let x = self.float()?;
        self.here(v.visit_f64(x))
    }
    fn deserialize_char<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        self.deserialize_str(v)
    }
    fn deserialize_str<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Str(s) => self.here(v.visit_borrowed_str(s)),
            _ => Err(self.invalid("a string")),
        }
    }
    fn deserialize_string<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        self.deserialize_str(v)
    }
    fn deserialize_bytes<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        self.deserialize_str(v)
    }
    fn deserialize_byte_buf<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        self.deserialize_str(v)
    }
    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match self.node.value {
            Value::Null => self.here(v.visit_none()),
            _ => {
                let mark = self.node.mark;
                let path = self.path.clone();
                v.visit_some(self).map_err(|e| e.locate(mark, &path))
            }
        }
    }
    fn deserialize_unit<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match self.node.value {
            Value::Null => self.here(v.visit_unit()),
            _ => Err(self.invalid("null")),
        }
    }
    fn deserialize_unit_struct<V: Visitor<'de>>(self, _name: &'static str, v: V) -> Result<V::Value, YamlError> {
        self.deserialize_unit(v)
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(self, _name: &'static str, v: V) -> Result<V::Value, YamlError> {
        let mark = self.node.mark;
        let path = self.path.clone();
        v.visit_newtype_struct(self).map_err(|e| e.locate(mark, &path))
    }
    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Seq(items) => self.here(v.visit_seq(SeqAccess { items, i: 0, path: self.path.clone() })),
            _ => Err(self.invalid("a sequence")),
        }
    }
    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, v: V) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Seq(items) if items.len() == len => {
                self.here(v.visit_seq(SeqAccess { items, i: 0, path: self.path.clone() }))
            }
            Value::Seq(items) => {
                Err(self.err(format!("expected a sequence of {len} numbers, found {} items", items.len())))
            }
            _ => Err(self.invalid(&format!("a sequence of {len} items"))),
        }
    }
    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        v: V,
    ) -> Result<V::Value, YamlError> {
        self.deserialize_tuple(len, v)
    }
    fn deserialize_map<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Map(entries) => {
                self.here(v.visit_map(MapAccess { entries, i: 0, skip: None, path: self.path.clone() }))
            }
            _ => Err(self.invalid("a mapping")),
        }
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, YamlError> {
        self.deserialize_map(v)
    }

    /// Enums are written either as a plain name (`loss: huber`) or, for components, as a mapping
    /// whose `kind:` key names the variant and whose other keys are the variant's fields.
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Str(_) => {
                let (mark, path) = (self.node.mark, self.path.clone());
                v.visit_enum(UnitEnum { de: self }).map_err(|e| e.locate(mark, &path))
            }
            Value::Map(entries) => {
                let Some(idx) = entries.iter().position(|(k, _)| k.as_str() == Some("kind")) else {
                    return Err(self.err("missing required field `kind`"));
                };
                let access = KindEnum {
                    tag: NodeDe { node: &entries[idx].1, path: self.path.key("kind") },
                    entries,
                    skip: idx,
                    mark: self.node.mark,
                    path: self.path.clone(),
                };
                self.here(v.visit_enum(access))
            }
            _ => Err(self.invalid("a name or a mapping with `kind:`")),
        }
    }
    fn deserialize_identifier<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        match &self.node.value {
            Value::Str(s) => self.here(v.visit_borrowed_str(s)),
            Value::Int(i) => self.here(v.visit_string(i.to_string())),
            Value::Bool(b) => self.here(v.visit_string(b.to_string())),
            _ => Err(self.invalid("a name")),
        }
    }
    fn deserialize_ignored_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, YamlError> {
        v.visit_unit()
    }
}

struct SeqAccess<'a> {
    items: &'a [Node],
    i: usize,
    path: Path,
}

impl<'de> de::SeqAccess<'de> for SeqAccess<'de> {
    type Error = YamlError;
    fn next_element_seed<T: DeserializeSeed<'de>>(&mut self, seed: T) -> Result<Option<T::Value>, YamlError> {
        let Some(node) = self.items.get(self.i) else { return Ok(None) };
        let path = self.path.index(self.i);
        self.i += 1;
        seed.deserialize(NodeDe { node, path }).map(Some)
    }
    fn size_hint(&self) -> Option<usize> {
        Some(self.items.len() - self.i)
    }
}

struct MapAccess<'a> {
    entries: &'a [(Node, Node)],
    i: usize,
    /// An entry to pass over: the `kind` key of a tagged component.
    skip: Option<usize>,
    path: Path,
}

impl<'de> de::MapAccess<'de> for MapAccess<'de> {
    type Error = YamlError;
    fn next_key_seed<K: DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, YamlError> {
        if self.skip == Some(self.i) {
            self.i += 1;
        }
        let Some((key, _)) = self.entries.get(self.i) else { return Ok(None) };
        let path = self.path.key(&key_text(key));
        seed.deserialize(NodeDe { node: key, path }).map(Some)
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, YamlError> {
        let (key, value) = &self.entries[self.i];
        self.i += 1;
        seed.deserialize(NodeDe { node: value, path: self.path.key(&key_text(key)) })
    }
}

struct UnitEnum<'a> {
    de: NodeDe<'a>,
}

impl<'de> de::EnumAccess<'de> for UnitEnum<'de> {
    type Error = YamlError;
    type Variant = UnitOnly;
    fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, UnitOnly), YamlError> {
        let mark = self.de.node.mark;
        let path = self.de.path.clone();
        let v = seed.deserialize(self.de).map_err(|e| e.locate(mark, &path))?;
        Ok((v, UnitOnly { mark, path }))
    }
}

struct UnitOnly {
    mark: Mark,
    path: Path,
}

impl<'de> de::VariantAccess<'de> for UnitOnly {
    type Error = YamlError;
    fn unit_variant(self) -> Result<(), YamlError> {
        Ok(())
    }
    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, _seed: T) -> Result<T::Value, YamlError> {
        Err(self.needs_fields())
    }
    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, _v: V) -> Result<V::Value, YamlError> {
        Err(self.needs_fields())
    }
    fn struct_variant<V: Visitor<'de>>(self, _fields: &'static [&'static str], _v: V) -> Result<V::Value, YamlError> {
        Err(self.needs_fields())
    }
}

impl UnitOnly {
    fn needs_fields(&self) -> YamlError {
        YamlError {
            mark: Some(self.mark),
            path: self.path.clone(),
            message: "this kind has settings: write it as a mapping with `kind:` and its fields".into(),
            missing: None,
        }
    }
}

struct KindEnum<'a> {
    tag: NodeDe<'a>,
    entries: &'a [(Node, Node)],
    skip: usize,
    mark: Mark,
    path: Path,
}

impl<'de> de::EnumAccess<'de> for KindEnum<'de> {
    type Error = YamlError;
    type Variant = KindVariant<'de>;
    fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, KindVariant<'de>), YamlError> {
        let tag_mark = self.tag.node.mark;
        let tag_path = self.tag.path.clone();
        let v = seed.deserialize(self.tag).map_err(|e| e.locate(tag_mark, &tag_path))?;
        Ok((v, KindVariant { entries: self.entries, skip: self.skip, mark: self.mark, path: self.path }))
    }
}

/// The fields of a `kind:`-tagged component: its mapping without the `kind` key.
struct KindVariant<'a> {
    entries: &'a [(Node, Node)],
    skip: usize,
    mark: Mark,
    path: Path,
}

impl<'de> de::VariantAccess<'de> for KindVariant<'de> {
    type Error = YamlError;
    fn unit_variant(self) -> Result<(), YamlError> {
        match self.entries.iter().enumerate().find(|(i, _)| *i != self.skip) {
            None => Ok(()),
            Some((_, (k, _))) => Err(YamlError {
                mark: Some(k.mark),
                path: self.path.key(&key_text(k)),
                message: format!("unknown field `{}`: this kind takes no settings", key_text(k)),
                missing: None,
            }),
        }
    }
    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, _seed: T) -> Result<T::Value, YamlError> {
        Err(YamlError {
            mark: Some(self.mark),
            path: self.path,
            message: "newtype variants are not used in specs".into(),
            missing: None,
        })
    }
    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, _v: V) -> Result<V::Value, YamlError> {
        Err(YamlError {
            mark: Some(self.mark),
            path: self.path,
            message: "tuple variants are not used in specs".into(),
            missing: None,
        })
    }
    fn struct_variant<V: Visitor<'de>>(self, _fields: &'static [&'static str], v: V) -> Result<V::Value, YamlError> {
        let access = MapAccess { entries: self.entries, i: 0, skip: Some(self.skip), path: self.path.clone() };
        v.visit_map(access).map_err(|e| e.locate(self.mark, &self.path))
    }
}

impl<'de> IntoDeserializer<'de, YamlError> for NodeDe<'de> {
    type Deserializer = Self;
    fn into_deserializer(self) -> Self {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn syntax_error_carries_the_path_it_was_in() {
        let text = "a:\n  b:\n    - name: x\n      kind: y\n     shape: z\n";
        let e = parse(text).unwrap_err();
        assert_eq!(e.path.to_string(), "a.b[0]", "{e:?}");
        let text = "a:\n  - x: 1\n  - y:\n      z: [1, 2\n";
        let e = parse(text).unwrap_err();
        assert_eq!(e.path.to_string(), "a[1].y.z", "{e:?}");
    }
}
