//! Small helpers to write one JSON object per line fast: a fixed prefix of keys written by hand,
//! then the fields of a `Serialize` struct spliced in, without building an intermediate map.

use serde::Serialize;

/// Builds one JSON line in a reusable buffer. Keys are unique within a line: a field spliced in
/// by [`Line::flatten`] whose name the line already has is renamed (see there), so a parser
/// that rejects or drops duplicate keys reads every value.
#[derive(Debug, Default)]
pub struct Line {
    buf: Vec<u8>,
    scratch: Vec<u8>,
    /// Byte ranges in `buf` of the keys written so far (without their quotes).
    keys: Vec<(usize, usize)>,
    renamed: Vec<u8>,
}

impl Line {
    /// Start a new object.
    pub fn begin(&mut self) -> &mut Self {
        self.buf.clear();
        self.buf.push(b'{');
        self.keys.clear();
        self
    }

    fn has_key(&self, k: &[u8]) -> bool {
        self.keys.iter().any(|&(a, b)| &self.buf[a..b] == k)
    }

    /// The serialized value of key `k`, if the line has it.
    fn value_of(&self, k: &[u8]) -> Option<&[u8]> {
        let i = self.keys.iter().position(|&(a, b)| &self.buf[a..b] == k)?;
        let start = self.keys[i].1 + 2;
        // Up to the `,"` before the next key, or the end of what is written.
        let end = self.keys.get(i + 1).map_or(self.buf.len(), |&(a, _)| a - 2);
        Some(&self.buf[start..end])
    }

    /// Writes the key `prefix` + `k` (already JSON-escaped, as serde_json writes it).
    fn key_bytes(&mut self, prefix: &[u8], k: &[u8]) {
        if !self.keys.is_empty() {
            self.buf.push(b',');
        }
        self.buf.push(b'"');
        let a = self.buf.len();
        self.buf.extend_from_slice(prefix);
        self.buf.extend_from_slice(k);
        self.keys.push((a, self.buf.len()));
        self.buf.extend_from_slice(b"\":");
    }

    fn key(&mut self, k: &str) {
        debug_assert!(!self.has_key(k.as_bytes()), "key {k} written twice");
        self.key_bytes(b"", k.as_bytes());
    }

    /// A string field (escaped).
    pub fn str(&mut self, k: &str, v: &str) -> &mut Self {
        self.key(k);
        // serde_json never fails on a str into a Vec.
        let _ = serde_json::to_writer(&mut self.buf, v);
        self
    }

    /// An integer field.
    pub fn int(&mut self, k: &str, v: i64) -> &mut Self {
        self.key(k);
        // serde_json writes integers with itoa, no allocation.
        let _ = serde_json::to_writer(&mut self.buf, &v);
        self
    }

    /// A bool field.
    pub fn bool(&mut self, k: &str, v: bool) -> &mut Self {
        self.key(k);
        self.buf.extend_from_slice(if v { b"true" } else { b"false" });
        self
    }

    /// Any serializable value under a key.
    pub fn value<T: Serialize + ?Sized>(&mut self, k: &str, v: &T) -> &mut Self {
        self.key(k);
        if serde_json::to_writer(&mut self.buf, v).is_err() {
            self.buf.extend_from_slice(b"null");
        }
        self
    }

    /// Splice in the fields of a value that serializes as a JSON object (other values are put
    /// under the key `value`). A field whose name the line already has is dropped when its value
    /// is the same (an undecoded CAN frame's `id` and `data`, a NovAtel body's `week` equal to
    /// the header's), and otherwise written as `prefix` + name (a CANopen EMCY's
    /// manufacturer bytes `data` beside the frame's: `emcy_data`; a MARKxPVA body's `week`
    /// when it differs from the header's: `body_week`), prefixed again until the name is free.
    pub fn flatten<T: Serialize + ?Sized>(&mut self, v: &T, prefix: &str) -> &mut Self {
        self.scratch.clear();
        if serde_json::to_writer(&mut self.scratch, v).is_err() {
            return self;
        }
        let s = std::mem::take(&mut self.scratch);
        let mark = (self.buf.len(), self.keys.len());
        if s.len() < 2 || s[0] != b'{' || !self.splice(&s, prefix.as_bytes()) {
            // Not an object (or not one this scanner reads): the whole value under `value`.
            self.buf.truncate(mark.0);
            self.keys.truncate(mark.1);
            let k: &[u8] = if self.has_key(b"value") { b"body_value" } else { b"value" };
            self.key_bytes(b"", k);
            self.buf.extend_from_slice(&s);
        }
        self.scratch = s;
        self
    }

    /// Copies the members of the serialized object `s` into the line, renaming taken keys;
    /// false if `s` is not a well-formed object.
    fn splice(&mut self, s: &[u8], prefix: &[u8]) -> bool {
        let mut i = 1;
        loop {
            match s.get(i) {
                Some(b'}') if i + 1 == s.len() => return true,
                Some(b'"') => {}
                _ => return false,
            }
            let Some(k_end) = string_end(s, i) else { return false };
            if s.get(k_end) != Some(&b':') {
                return false;
            }
            let Some(v_end) = value_end(s, k_end + 1) else { return false };
            let key = &s[i + 1..k_end - 1];
            let value = &s[k_end + 1..v_end];
            i = v_end + usize::from(s.get(v_end) == Some(&b','));
            if self.value_of(key) == Some(value) {
                continue;
            }
            let mut renamed = std::mem::take(&mut self.renamed);
            renamed.clear();
            renamed.extend_from_slice(key);
            while self.has_key(&renamed) {
                renamed.splice(0..0, prefix.iter().copied());
                if prefix.is_empty() {
                    renamed.splice(0..0, *b"_");
                }
            }
            self.key_bytes(b"", &renamed);
            self.renamed = renamed;
            self.buf.extend_from_slice(value);
        }
    }

    /// Close the object and the line; the bytes to write.
    pub fn end(&mut self) -> &[u8] {
        self.buf.extend_from_slice(b"}\n");
        &self.buf
    }
}

/// The index just past the JSON string starting at `s[i] == '"'`.
fn string_end(s: &[u8], i: usize) -> Option<usize> {
    let mut j = i + 1;
    while j < s.len() {
        match s[j] {
            b'\\' => j += 2,
            b'"' => return Some(j + 1),
            _ => j += 1,
        }
    }
    None
}

/// The index just past the JSON value starting at `s[i]` (compact serde_json output): the
/// next `,` or `}` outside strings and nested arrays/objects.
fn value_end(s: &[u8], mut i: usize) -> Option<usize> {
    let mut depth = 0usize;
    while i < s.len() {
        match s[i] {
            b'"' => {
                i = string_end(s, i)?;
                continue;
            }
            b'[' | b'{' => depth += 1,
            b']' | b'}' if depth > 0 => depth -= 1,
            b',' | b'}' if depth == 0 => return Some(i),
            _ => {}
        }
        i += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct B {
        lat_deg: f64,
        name: &'static str,
    }

    #[test]
    fn builds_valid_json() {
        let mut l = Line::default();
        let out = l
            .begin()
            .str("proto", "x\"y")
            .int("id", -5)
            .flatten(&B { lat_deg: 1.5, name: "n" }, "b_")
            .end()
            .to_vec();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["proto"], "x\"y");
        assert_eq!(v["id"], -5);
        assert_eq!(v["lat_deg"], 1.5);
        assert_eq!(v["name"], "n");
        let out =
            l.begin().flatten(&B { lat_deg: 0.0, name: "" }, "b_").bool("ok", true).end().to_vec();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["ok"], true);
        let out = l.begin().flatten(&3u8, "b_").end().to_vec();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["value"], 3);
    }

    #[derive(Serialize)]
    struct Body {
        week: u32,
        same: i64,
        data: &'static str,
        nested: serde_json::Value,
        r#ok: bool,
    }

    #[test]
    fn a_taken_key_is_renamed_with_the_prefix_or_dropped_when_equal() {
        let mut l = Line::default();
        let body = Body {
            week: 2100,
            same: 7,
            data: "a,\"}b",
            nested: serde_json::json!({"week": [1, {"x": ","}], "s": "}"}),
            r#ok: true,
        };
        let out = l
            .begin()
            .int("week", 2099)
            .int("same", 7)
            .str("data", "0102")
            .bool("body_ok", false)
            .flatten(&body, "body_")
            .end()
            .to_vec();
        let text = String::from_utf8(out).unwrap();
        // Python's json.loads(…, object_pairs_hook=…) style: every key once.
        let mut keys = Vec::new();
        let v: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
        for k in v.keys() {
            keys.push(k.clone());
        }
        assert_eq!(text.matches("\"week\":").count(), 2, "{text}"); // top level + nested
        assert_eq!(v["week"], 2099);
        assert_eq!(v["body_week"], 2100);
        assert_eq!(v["data"], "0102");
        assert_eq!(v["body_data"], "a,\"}b");
        assert_eq!(v["nested"]["week"][1]["x"], ",");
        assert_eq!(v["body_ok"], false);
        assert_eq!(v["ok"], true);
        // The same value under the same key is not repeated.
        assert_eq!(v["same"], 7);
        assert_eq!(text.matches("same").count(), 1, "{text}");
        assert_eq!(keys.len(), 8, "{text}");
        assert_eq!(text.matches("\"body_").count(), 3, "{text}");
    }
}
