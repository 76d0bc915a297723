//! A minimal JSON object writer into a reused `String`, for the run log's
//! messages (one allocation-free pass per message once the buffer has grown),
//! and the JSON Schema builders that describe them.

use std::fmt::Write as _;

use serde_json::{Map, Value, json};

/// Writes one JSON object at a time into a reused buffer.
///
/// Keys are written verbatim between quotes: static keys are plain ASCII and
/// names given by the user are escaped once with [`escape_key`].
#[derive(Debug, Default)]
pub(crate) struct JsonBuf {
    buf: String,
    /// Whether the object being written already has a member.
    has_member: bool,
}

impl JsonBuf {
    /// Clears the buffer and opens the top-level object.
    pub(crate) fn begin(&mut self) {
        self.buf.clear();
        self.buf.push('{');
        self.has_member = false;
    }

    /// Closes the top-level object and returns the message bytes.
    pub(crate) fn finish(&mut self) -> &[u8] {
        self.buf.push('}');
        self.buf.as_bytes()
    }

    fn key(&mut self, key: &str) {
        if self.has_member {
            self.buf.push(',');
        }
        self.has_member = true;
        self.buf.push('"');
        self.buf.push_str(key);
        self.buf.push_str("\":");
    }

    /// `"key": v`; non-finite values are written as `null`.
    pub(crate) fn num(&mut self, key: &str, v: f64) {
        self.key(key);
        push_f64(&mut self.buf, v);
    }

    /// `"key": n`.
    pub(crate) fn uint(&mut self, key: &str, n: u64) {
        self.key(key);
        let _ = write!(self.buf, "{n}");
    }

    /// `"key": b`.
    pub(crate) fn boolean(&mut self, key: &str, b: bool) {
        self.key(key);
        self.buf.push_str(if b { "true" } else { "false" });
    }

    /// `"key": {` — close with [`JsonBuf::close`].
    pub(crate) fn open(&mut self, key: &str) {
        self.key(key);
        self.buf.push('{');
        self.has_member = false;
    }

    /// Closes a nested object opened with [`JsonBuf::open`].
    pub(crate) fn close(&mut self) {
        self.buf.push('}');
        self.has_member = true;
    }

    /// `"key": {"x": v[0], "y": v[1], "z": v[2]}`.
    pub(crate) fn vec3(&mut self, key: &str, v: &[f64; 3]) {
        self.open(key);
        self.xyz(v);
        self.close();
    }

    /// `"x": v[0], "y": v[1], "z": v[2]` in the current object.
    pub(crate) fn xyz(&mut self, v: &[f64; 3]) {
        self.num("x", v[0]);
        self.num("y", v[1]);
        self.num("z", v[2]);
    }

    /// One member per name: `"name_i": values[i]`.
    pub(crate) fn named(&mut self, names: &[String], values: &[f64]) {
        for (name, &v) in names.iter().zip(values) {
            self.num(name, v);
        }
    }
}

/// Appends `v` as a JSON number that parses back to the same `f64`
/// (shortest round-trip form), or `null` when it is not finite.
fn push_f64(buf: &mut String, v: f64) {
    if !v.is_finite() {
        buf.push_str("null");
    } else if v == 0.0 || (1e-5..1e16).contains(&v.abs()) {
        // Plain decimal; `Display` never uses an exponent. Integral values
        // get a `.0` so that they read back as floats.
        let start = buf.len();
        let _ = write!(buf, "{v}");
        if !buf[start..].contains('.') {
            buf.push_str(".0");
        }
    } else {
        // `1e-7`, `1.5e20`: valid JSON, short for tiny or huge values.
        let _ = write!(buf, "{v:e}");
    }
}

/// The content of the JSON string literal of `name` (without the quotes).
pub(crate) fn escape_key(name: &str) -> String {
    let quoted = Value::String(name.to_owned()).to_string();
    quoted[1..quoted.len() - 1].to_owned()
}

/// A number property. JSON has no NaN: a non-finite value is written `null`
/// (documented in docs/run-log.md). The type stays the single string
/// `"number"`, as Foxglove's JSON Schema parser accepts no type arrays.
pub(crate) fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

/// A non-negative integer property.
pub(crate) fn integer(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

/// A boolean property.
pub(crate) fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

/// An object with exactly the given properties, all required.
pub(crate) fn object(description: &str, properties: Vec<(String, Value)>) -> Value {
    let required: Vec<Value> = properties.iter().map(|(k, _)| Value::String(k.clone())).collect();
    let properties: Map<String, Value> = properties.into_iter().collect();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

/// `{x, y, z}` numbers in `unit`.
pub(crate) fn vec3(description: &str, unit: &str) -> Value {
    object(description, ["x", "y", "z"].iter().map(|k| (k.to_string(), number(&format!("{k} ({unit})")))).collect())
}

/// A top-level schema: `object` with a title and the JSON Schema dialect.
pub(crate) fn top_level(title: &str, description: &str, properties: Vec<(String, Value)>) -> Value {
    let mut schema = object(description, properties);
    let map = schema.as_object_mut().expect("object() builds an object");
    map.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
    map.insert("title".into(), json!(title));
    schema
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for v in [0.0, -0.0, 1.0, 3.0, -1e15, -2.5, 0.1, 1e-7, -3.2e-12, 1e16, 1.2345678901234567e300, 123456.789, 1e-5]
        {
            let mut s = String::new();
            push_f64(&mut s, v);
            let back: Value = serde_json::from_str(&s).unwrap();
            assert!(back.is_f64(), "{s}");
            assert_eq!(back.as_f64().unwrap().to_bits(), v.to_bits(), "{s}");
        }
        let mut s = String::new();
        push_f64(&mut s, f64::NAN);
        assert_eq!(s, "null");
    }

    #[test]
    fn nested_objects() {
        let mut j = JsonBuf::default();
        j.begin();
        j.vec3("p", &[1.0, 2.0, 3.0]);
        j.boolean("b", true);
        j.open("o");
        j.uint("n", 7);
        j.close();
        let bytes = j.finish().to_vec();
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v, json!({"p": {"x": 1.0, "y": 2.0, "z": 3.0}, "b": true, "o": {"n": 7}}));
        assert_eq!(escape_key("a\"b"), "a\\\"b");
    }
}
