//! Holds the Rust structs against the `.msg` files that a ROS 2 user builds with colcon.
//!
//! Field names come from serde's derive (the struct's declaration order, which is the CDR order).
//! Field types are checked by encoding a payload straight from the parsed `.msg` text, with a
//! distinct value in every field, and requiring that the Rust struct decodes it and re-encodes
//! the very same bytes: a wrong width, a missing or extra field or a fixed array where a sequence
//! belongs all change the bytes.

use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt;

use serde::de::{DeserializeOwned, Visitor};
use serde::forward_to_deserialize_any;
use softmanip_msgs::{
    ActuatorCommand, Header, IntrinsicReward, MessageKind, ObjectState, RobotState, RosMessage,
    StepOutcome, Time, CDR_LE_HEADER,
};

#[derive(Debug, Clone, PartialEq)]
enum Arity {
    Single,
    Fixed(usize),
    Sequence,
}

#[derive(Debug, Clone)]
struct FieldDef {
    name: String,
    base: String,
    arity: Arity,
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "float32", "float64", "string",
];

/// Parses the fields of a `.msg` text (comments, blank lines and constants skipped), resolving
/// nested type names to `pkg/Name`.
fn parse_msg(text: &str, own_package: &str) -> Vec<FieldDef> {
    let mut fields = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let type_spec = parts.next().unwrap();
        let name_and_rest = parts.collect::<Vec<_>>().join(" ");
        let name = name_and_rest.split_whitespace().next().expect(raw);
        if name.contains('=') || name_and_rest.contains('=') {
            continue; // a constant: not part of the wire format
        }
        let (base, arity) = match type_spec.find('[') {
            None => (type_spec, Arity::Single),
            Some(open) => {
                let inside = &type_spec[open + 1..type_spec.len() - 1];
                let arity = if inside.is_empty() || inside.starts_with("<=") {
                    Arity::Sequence
                } else {
                    Arity::Fixed(inside.parse().expect(raw))
                };
                (&type_spec[..open], arity)
            }
        };
        let base = if PRIMITIVES.contains(&base) || base.starts_with("string<=") {
            base.split("<=").next().unwrap().to_owned()
        } else if base == "Header" {
            "std_msgs/Header".to_owned()
        } else if base.contains('/') {
            base.to_owned()
        } else {
            format!("{own_package}/{base}")
        };
        fields.push(FieldDef {
            name: name.to_owned(),
            base,
            arity,
        });
    }
    fields
}

/// Writes CDR straight from parsed definitions, with a fresh value in every primitive.
struct DefinitionEncoder<'a> {
    definitions: &'a HashMap<String, String>,
    body: Vec<u8>,
    counter: u64,
}

impl DefinitionEncoder<'_> {
    fn align(&mut self, alignment: usize) {
        while !self.body.len().is_multiple_of(alignment) {
            self.body.push(0);
        }
    }

    fn next(&mut self) -> u64 {
        self.counter += 1;
        self.counter
    }

    fn encode_struct(&mut self, type_name: &str) {
        let text = self
            .definitions
            .get(type_name)
            .unwrap_or_else(|| panic!("no definition for {type_name}"));
        let package = type_name.split('/').next().unwrap();
        for field in parse_msg(text, package) {
            match field.arity {
                Arity::Single => self.encode_value(&field.base),
                Arity::Fixed(n) => (0..n).for_each(|_| self.encode_value(&field.base)),
                Arity::Sequence => {
                    let len = 1 + self.next() % 4;
                    self.align(4);
                    self.body.extend((len as u32).to_le_bytes());
                    (0..len).for_each(|_| self.encode_value(&field.base));
                }
            }
        }
    }

    fn encode_value(&mut self, base: &str) {
        let k = self.next();
        match base {
            "bool" => self.body.push((k % 2) as u8),
            "byte" | "char" | "int8" | "uint8" => self.body.push(k as u8),
            "int16" | "uint16" => self.put(&(k as u16).to_le_bytes()),
            "int32" | "uint32" => self.put(&(k as u32).to_le_bytes()),
            "int64" | "uint64" => self.put(&k.to_le_bytes()),
            "float32" => self.put(&(k as f32 + 0.5).to_le_bytes()),
            "float64" => self.put(&(k as f64 + 0.25).to_le_bytes()),
            "string" => {
                let text = format!("s{k}");
                self.align(4);
                self.body.extend((text.len() as u32 + 1).to_le_bytes());
                self.body.extend(text.as_bytes());
                self.body.push(0);
            }
            nested => self.encode_struct(nested),
        }
    }

    fn put(&mut self, bytes: &[u8]) {
        self.align(bytes.len());
        self.body.extend(bytes);
    }
}

/// Field names as serde's derive declares them, in declaration order.
fn serde_field_names<T: DeserializeOwned>() -> Vec<&'static str> {
    let captured = RefCell::new(None);
    let _ = T::deserialize(NameProbe(&captured));
    captured.into_inner().expect("not a struct")
}

struct NameProbe<'a>(&'a RefCell<Option<Vec<&'static str>>>);

#[derive(Debug)]
struct Stop;
impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("probe stopped")
    }
}
impl std::error::Error for Stop {}
impl serde::de::Error for Stop {
    fn custom<T: fmt::Display>(_: T) -> Self {
        Stop
    }
}

impl<'de> serde::Deserializer<'de> for NameProbe<'_> {
    type Error = Stop;
    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Stop> {
        Err(Stop)
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Stop> {
        *self.0.borrow_mut() = Some(fields.to_vec());
        Err(Stop)
    }
    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf option
        unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier ignored_any
    }
}

fn msg_dir() -> std::path::PathBuf {
    crate::util::root().join("msgs/msg")
}

fn all_definitions<M: RosMessage>() -> HashMap<String, String> {
    let mut definitions: HashMap<String, String> = M::DEPENDENCIES
        .iter()
        .map(|dep| (dep.short_name.to_owned(), dep.definition.to_owned()))
        .collect();
    for entry in std::fs::read_dir(msg_dir()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_str().unwrap();
        definitions.insert(
            format!("softmanip_msgs/{name}"),
            std::fs::read_to_string(&path).unwrap(),
        );
    }
    definitions
}

fn field_names_of(definitions: &HashMap<String, String>, type_name: &str) -> Vec<String> {
    let package = type_name.split('/').next().unwrap();
    parse_msg(&definitions[type_name], package)
        .into_iter()
        .map(|field| field.name)
        .collect()
}

fn check_against_msg_file<M: RosMessage + fmt::Debug + PartialEq>() {
    let file = msg_dir().join(format!("{}.msg", M::NAME));
    let file_text = std::fs::read_to_string(&file).unwrap();
    assert_eq!(M::DEFINITION, file_text, "{} DEFINITION", M::NAME);

    let definitions = all_definitions::<M>();
    let own = format!("softmanip_msgs/{}", M::NAME);
    assert_eq!(
        serde_field_names::<M>(),
        field_names_of(&definitions, &own),
        "{}: struct fields differ from {}",
        M::NAME,
        file.display()
    );

    let mut encoder = DefinitionEncoder {
        definitions: &definitions,
        body: Vec::new(),
        counter: 0,
    };
    encoder.encode_struct(&own);
    let mut payload = CDR_LE_HEADER.to_vec();
    payload.extend(&encoder.body);
    let decoded = M::from_cdr(&payload)
        .unwrap_or_else(|err| panic!("{}: .msg-encoded payload does not decode: {err}", M::NAME));
    assert_eq!(
        decoded.to_cdr().unwrap(),
        payload,
        "{}: the struct re-encodes differently from {}: {decoded:?}",
        M::NAME,
        file.display()
    );
}

#[test]
fn builtin_types_match_their_definitions() {
    let definitions = all_definitions::<RobotState>();
    assert_eq!(
        serde_field_names::<Header>(),
        field_names_of(&definitions, "std_msgs/Header")
    );
    assert_eq!(
        serde_field_names::<Time>(),
        field_names_of(&definitions, "builtin_interfaces/Time")
    );
}

#[test]
fn robot_state_matches_msg() {
    check_against_msg_file::<RobotState>();
}

#[test]
fn object_state_matches_msg() {
    check_against_msg_file::<ObjectState>();
}

#[test]
fn actuator_command_matches_msg() {
    check_against_msg_file::<ActuatorCommand>();
}

#[test]
fn intrinsic_reward_matches_msg() {
    check_against_msg_file::<IntrinsicReward>();
}

#[test]
fn step_outcome_matches_msg() {
    check_against_msg_file::<StepOutcome>();
}

#[test]
fn every_msg_file_has_a_rust_type_and_is_in_cmake() {
    let cmake = std::fs::read_to_string(crate::util::root().join("msgs/CMakeLists.txt")).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(msg_dir())
        .unwrap()
        .map(|entry| {
            let path = entry.unwrap().path();
            path.file_stem().unwrap().to_str().unwrap().to_owned()
        })
        .collect();
    names.sort();
    let mut known: Vec<String> = MessageKind::ALL
        .iter()
        .filter_map(|kind| {
            kind.type_name()
                .strip_prefix("softmanip_msgs/msg/")
                .map(str::to_owned)
        })
        .collect();
    known.sort();
    assert_eq!(names, known);
    for name in names {
        assert!(
            cmake.contains(&format!("\"msg/{name}.msg\"")),
            "{name}.msg missing from CMakeLists.txt"
        );
    }
}
