//! ROS 2 type hashes (REP-2011, `RIHS01_<sha256>`), computed from the
//! message definitions Stairway writes ([`super::msgs::definition`]), never
//! pasted: rmw_zenoh puts the hash in every data key and liveliness token,
//! and a subscriber matches it exactly.
//!
//! The hash is the SHA-256 of the type's description written in JSON: the
//! type and every type it uses, directly or not, sorted by name, each a name
//! and its fields; each field a name and a type (a type id, an array's or a
//! bounded sequence's capacity, a bounded string's capacity, and a nested
//! type's name). Members keep the order of
//! `type_description_interfaces/msg/TypeDescription`, default values are
//! left out, and `", "` and `": "` separate them on one line, as Python's
//! `json.dumps` writes them in `rosidl_generator_type_description`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

/// Why a definition could not be hashed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TypeHashError {
    /// A line that is neither a field, a constant nor a comment.
    #[error("{type_name}: line {line:?} is not a field")]
    Field {
        /// The message it is in.
        type_name: String,
        /// The line.
        line: String,
    },
    /// A field type that is neither a primitive nor a message in the definition.
    #[error("{type_name}: field {field:?} has type {field_type:?}, which the definition does not hold")]
    Unknown {
        /// The message it is in.
        type_name: String,
        /// The field.
        field: String,
        /// Its type.
        field_type: String,
    },
}

/// `type_description_interfaces/msg/FieldType`'s ids of the primitive and
/// string types; arrays add [`ARRAY`], bounded sequences [`BOUNDED_SEQUENCE`],
/// unbounded sequences [`UNBOUNDED_SEQUENCE`].
fn primitive_id(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

const NESTED_TYPE: u8 = 1;
const BOUNDED_STRING: u8 = 21;
const BOUNDED_WSTRING: u8 = 22;
const ARRAY: u8 = 48;
const BOUNDED_SEQUENCE: u8 = 96;
const UNBOUNDED_SEQUENCE: u8 = 144;

/// One field of a type description.
#[derive(Clone, Debug, PartialEq)]
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

/// A message's fields, by its full name (`pkg/msg/Type`).
type Messages = BTreeMap<String, Vec<Field>>;

/// `pkg/Type` or `pkg/msg/Type` as `pkg/msg/Type`; a bare `Type` is in
/// `package`, but for `Header`, which is `std_msgs`'.
fn full_name(name: &str, package: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [pkg, "msg", ty] => format!("{pkg}/msg/{ty}"),
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ if name == "Header" => "std_msgs/msg/Header".to_owned(),
        _ => format!("{package}/msg/{name}"),
    }
}

/// Parses one field's type: `float64`, `string<=10`, `Point[]`, `uint8[4]`, `int32[<=3]`.
fn field_type(spelled: &str, package: &str) -> (u8, u64, u64, String) {
    let (base, suffix) = match spelled.find('[') {
        Some(i) => (&spelled[..i], Some(spelled[i + 1..].trim_end_matches(']'))),
        None => (spelled, None),
    };
    let (mut id, string_capacity, nested) = match base.split_once("<=") {
        Some(("string", n)) => (BOUNDED_STRING, n.parse().unwrap_or(0), String::new()),
        Some(("wstring", n)) => (BOUNDED_WSTRING, n.parse().unwrap_or(0), String::new()),
        _ => match primitive_id(base) {
            Some(id) => (id, 0, String::new()),
            None => (NESTED_TYPE, 0, full_name(base, package)),
        },
    };
    let capacity = match suffix {
        None => 0,
        Some("") => {
            id += UNBOUNDED_SEQUENCE;
            0
        }
        Some(n) => match n.strip_prefix("<=") {
            Some(bound) => {
                id += BOUNDED_SEQUENCE;
                bound.parse().unwrap_or(0)
            }
            None => {
                id += ARRAY;
                n.parse().unwrap_or(0)
            }
        },
    };
    (id, capacity, string_capacity, nested)
}

/// The fields of one message's definition text.
fn parse_fields(type_name: &str, text: &str) -> Result<Vec<Field>, TypeHashError> {
    let package = type_name.split('/').next().unwrap_or("");
    let mut fields = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(spelled), Some(name)) = (words.next(), words.next()) else {
            return Err(TypeHashError::Field { type_name: type_name.to_owned(), line: raw.to_owned() });
        };
        // `TYPE NAME=VALUE` is a constant, not a field.
        if name.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            continue;
        }
        let (type_id, capacity, string_capacity, nested_type_name) = field_type(spelled, package);
        fields.push(Field { name: name.to_owned(), type_id, capacity, string_capacity, nested_type_name });
    }
    if fields.is_empty() {
        // rosidl gives an empty message one member, as C and C++ structs need one.
        let name = "structure_needs_at_least_one_member".to_owned();
        fields.push(Field { name, type_id: 3, capacity: 0, string_capacity: 0, nested_type_name: String::new() });
    }
    Ok(fields)
}

/// Splits a full `ros2msg` definition (the main type, then `MSG: pkg/Type`
/// sections between lines of `=`) into its messages.
fn parse_definition(type_name: &str, definition: &str) -> Result<Messages, TypeHashError> {
    let mut messages = Messages::new();
    let mut name = full_name(type_name, "");
    let mut text = String::new();
    for line in definition.lines() {
        if line.starts_with("====") {
            let fields = parse_fields(&name, &std::mem::take(&mut text))?;
            messages.insert(std::mem::take(&mut name), fields);
        } else if let Some(dep) = line.strip_prefix("MSG: ") {
            name = full_name(dep.trim(), "");
        } else {
            text.push_str(line);
            text.push('\n');
        }
    }
    if !name.is_empty() {
        let fields = parse_fields(&name, &text)?;
        messages.insert(name, fields);
    }
    Ok(messages)
}

fn write_description(out: &mut String, name: &str, fields: &[Field]) {
    let _ = write!(out, "{{\"type_name\": \"{name}\", \"fields\": [");
    for (k, f) in fields.iter().enumerate() {
        let comma = if k == 0 { "" } else { ", " };
        let _ = write!(
            out,
            "{comma}{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested_type_name
        );
    }
    out.push_str("]}");
}

/// The JSON that REP-2011 hashes, for `type_name` (`pkg/msg/Type`) with
/// its full definition.
pub fn hashable_json(type_name: &str, definition: &str) -> Result<String, TypeHashError> {
    let messages = parse_definition(type_name, definition)?;
    let main = full_name(type_name, "");
    // Every type it uses, directly or not (a BTreeSet: sorted by name).
    let mut used = std::collections::BTreeSet::new();
    let mut stack = vec![main.clone()];
    while let Some(name) = stack.pop() {
        let fields = messages.get(&name).ok_or_else(|| TypeHashError::Unknown {
            type_name: main.clone(),
            field: name.clone(),
            field_type: name.clone(),
        })?;
        for f in fields.iter().filter(|f| !f.nested_type_name.is_empty()) {
            if !messages.contains_key(&f.nested_type_name) {
                return Err(TypeHashError::Unknown {
                    type_name: name.clone(),
                    field: f.name.clone(),
                    field_type: f.nested_type_name.clone(),
                });
            }
            if used.insert(f.nested_type_name.clone()) {
                stack.push(f.nested_type_name.clone());
            }
        }
    }
    let mut out = String::from("{\"type_description\": ");
    write_description(&mut out, &main, &messages[&main]);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (k, name) in used.iter().enumerate() {
        if k > 0 {
            out.push_str(", ");
        }
        write_description(&mut out, name, &messages[name]);
    }
    out.push_str("]}");
    Ok(out)
}

/// The RIHS01 hash of `type_name` (`pkg/msg/Type`) with its full definition.
pub fn type_hash(type_name: &str, definition: &str) -> Result<String, TypeHashError> {
    let digest = Sha256::digest(hashable_json(type_name, definition)?.as_bytes());
    let mut out = String::from("RIHS01_");
    for b in digest {
        let _ = write!(out, "{b:02x}");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{definition, types};

    /// The hashes ROS 2 Jazzy publishes for these types (`ros2 topic info -v`;
    /// the same strings appear in rmw_zenoh's liveliness tokens and in
    /// independent ROS 2 client libraries' type tables).
    #[test]
    fn the_hashes_of_standard_messages_are_the_ones_jazzy_publishes() {
        let known = [
            (types::IMAGE, "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"),
            (types::OCCUPANCY_GRID, "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"),
            (types::MARKER_ARRAY, "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf"),
            (types::CAMERA_INFO, "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275"),
            (types::TF, "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
        ];
        for (name, want) in known {
            let text = definition(name).expect("a definition");
            assert_eq!(type_hash(name, &text).as_deref(), Ok(want), "{name}");
        }
    }

    #[test]
    fn the_json_has_rosidls_layout() {
        let json = hashable_json("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n").expect("json");
        assert_eq!(
            json,
            "{\"type_description\": {\"type_name\": \"builtin_interfaces/msg/Time\", \"fields\": [\
             {\"name\": \"sec\", \"type\": {\"type_id\": 6, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}, \
             {\"name\": \"nanosec\", \"type\": {\"type_id\": 7, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \
             \"referenced_type_descriptions\": []}"
        );
    }

    #[test]
    fn arrays_sequences_bounds_constants_and_defaults() {
        let text =
            "# a comment\nint32 LIMIT=3\nfloat64[9] k\nuint8[] data\nint16[<=4] few\nstring<=8 tag\nfloat64 w 1.0\n";
        let fields = parse_fields("pkg/msg/T", text).expect("fields");
        let ids: Vec<(u8, u64, u64)> = fields.iter().map(|f| (f.type_id, f.capacity, f.string_capacity)).collect();
        assert_eq!(ids, [(11 + 48, 9, 0), (3 + 144, 0, 0), (4 + 96, 4, 0), (21, 0, 8), (11, 0, 0)]);
        let empty = parse_fields("std_msgs/msg/Empty", "# nothing\n").expect("fields");
        assert_eq!(empty[0].name, "structure_needs_at_least_one_member");
    }

    #[test]
    fn a_type_the_definition_does_not_hold_is_named() {
        let e = type_hash("pkg/msg/T", "geometry_msgs/Point p\n").expect_err("no Point");
        assert!(e.to_string().contains("geometry_msgs/msg/Point"), "{e}");
    }
}
