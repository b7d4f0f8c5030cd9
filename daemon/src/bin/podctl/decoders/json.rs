//! Small helpers to write one JSON object per line fast: a fixed prefix of keys written by hand,
//! then the fields of a `Serialize` struct written straight after them, without building an
//! intermediate map or an intermediate text.
//!
//! Numbers and strings are formatted by serde_json's own compact formatter (itoa for integers,
//! its shortest round-trip float formatting, its string escaping), so a line is byte for byte
//! what `serde_json::to_writer` of the same values prints.

use serde::Serialize;
use serde::ser::{self, Impossible};
use serde_json::ser::{CompactFormatter, Formatter};

/// Builds one JSON line in a reusable buffer. Keys are unique within a line: a field spliced in
/// by [`Line::flatten`] whose name the line already has is renamed (see there), so a parser
/// that rejects or drops duplicate keys reads every value.
#[derive(Debug, Default)]
pub(crate) struct Line {
    buf: Vec<u8>,
    scratch: Vec<u8>,
    /// Byte ranges in `buf` of the keys written so far (without their quotes).
    keys: Vec<(usize, usize)>,
    renamed: Vec<u8>,
}

impl Line {
    /// Start a new object.
    pub(crate) fn begin(&mut self) -> &mut Self {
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
    pub(crate) fn str(&mut self, k: &str, v: &str) -> &mut Self {
        self.key(k);
        write_str(&mut self.buf, v);
        self
    }

    /// An integer field.
    pub(crate) fn int(&mut self, k: &str, v: i64) -> &mut Self {
        self.key(k);
        // serde_json's formatter (itoa); writing into a Vec never fails.
        write_i64(&mut self.buf, v);
        self
    }

    /// A bool field.
    pub(crate) fn bool(&mut self, k: &str, v: bool) -> &mut Self {
        self.key(k);
        self.buf.extend_from_slice(if v { b"true" } else { b"false" });
        self
    }

    /// Any serializable value under a key.
    pub(crate) fn value<T: Serialize + ?Sized>(&mut self, k: &str, v: &T) -> &mut Self {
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
    ///
    /// A struct (the codecs' message bodies) is written field by field straight into the line;
    /// anything else is serialized whole first and then copied member by member, with the same
    /// result.
    pub(crate) fn flatten<T: Serialize + ?Sized>(&mut self, v: &T, prefix: &str) -> &mut Self {
        let mark = (self.buf.len(), self.keys.len());
        match v.serialize(Flat { line: self, prefix: prefix.as_bytes(), taken: mark.1 }) {
            Ok(()) => return self,
            Err(e) => {
                self.buf.truncate(mark.0);
                self.keys.truncate(mark.1);
                if e == FlatError::Failed {
                    // serde_json could not serialize it: nothing is written, as before.
                    return self;
                }
            }
        }
        self.flatten_text(v, prefix)
    }

    /// [`Line::flatten`] of a value that is not a struct: serialized whole, then its members
    /// copied (or the whole value under `value`).
    fn flatten_text<T: Serialize + ?Sized>(&mut self, v: &T, prefix: &str) -> &mut Self {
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

    /// Writes the member `key: value` (value already serialized) with the renaming rule of
    /// [`Line::flatten`].
    fn member(&mut self, key: &[u8], value: &[u8], prefix: &[u8]) {
        if self.value_of(key) == Some(value) {
            return;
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
            self.member(key, value, prefix);
        }
    }

    /// Close the object and the line; the bytes to write.
    pub(crate) fn end(&mut self) -> &[u8] {
        self.buf.extend_from_slice(b"}\n");
        &self.buf
    }
}

/// `v` as a JSON string, escaped exactly as serde_json escapes it (`"`, `\` and the control
/// characters below U+0020); a string with none of those is copied as is.
fn write_str(buf: &mut Vec<u8>, v: &str) {
    if !needs_escape(v.as_bytes()) {
        buf.reserve(v.len() + 2);
        buf.push(b'"');
        buf.extend_from_slice(v.as_bytes());
        buf.push(b'"');
    } else {
        // serde_json never fails on a str into a Vec.
        let _ = serde_json::to_writer(&mut *buf, v);
    }
}

/// `v` in decimal as itoa (and so serde_json) prints it; below 1000 without itoa's buffer copy.
fn write_u64(buf: &mut Vec<u8>, v: u64) {
    if v < 10 {
        buf.push(b'0' + v as u8);
    } else if v < 100 {
        buf.extend_from_slice(&[b'0' + (v / 10) as u8, b'0' + (v % 10) as u8]);
    } else if v < 1000 {
        let (h, t, o) = (v / 100, v / 10 % 10, v % 10);
        buf.extend_from_slice(&[b'0' + h as u8, b'0' + t as u8, b'0' + o as u8]);
    } else {
        let _ = CompactFormatter.write_u64(buf, v);
    }
}

/// `v` in decimal as itoa prints it (`-` then the magnitude).
fn write_i64(buf: &mut Vec<u8>, v: i64) {
    if v < 0 {
        buf.push(b'-');
    }
    write_u64(buf, v.unsigned_abs());
}

/// Whether `s` may hold a byte serde_json escapes (`"`, `\`, below 0x20); eight bytes at a
/// time. It never misses one (a false alarm only sends the string to serde_json's escaper).
fn needs_escape(s: &[u8]) -> bool {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    // Exact "some byte is zero" / "some byte is below 0x20" tests on eight bytes.
    let special = |w: u64| {
        let zero = |v: u64| v.wrapping_sub(LO) & !v & HI;
        (w.wrapping_sub(LO * 0x20) & !w & HI) | zero(w ^ (LO * 0x22)) | zero(w ^ (LO * 0x5C)) != 0
    };
    let word = |i: usize| {
        let mut w = [0u8; 8];
        w.copy_from_slice(&s[i..i + 8]);
        u64::from_le_bytes(w)
    };
    let n = s.len();
    if n < 8 {
        // Short (most keys and enum names): the bytes in a word padded with 'a', which is not
        // special.
        let mut w = [b'a'; 8];
        for (d, &b) in w.iter_mut().zip(s) {
            *d = b;
        }
        return special(u64::from_le_bytes(w));
    }
    let mut i = 0;
    while i + 8 <= n {
        if special(word(i)) {
            return true;
        }
        i += 8;
    }
    // The last, overlapping word covers the tail.
    i < n && special(word(n - 8))
}

/// A one-bit signature of a key for [`FlatStruct::collides`]: two equal keys have the same.
fn key_sig(k: &[u8]) -> u64 {
    let (first, last) = (k.first().copied().unwrap_or(0), k.last().copied().unwrap_or(0));
    1 << ((k.len() ^ usize::from(first) ^ (usize::from(last) << 1)) & 63)
}

/// Why [`Flat`] did not write a value.
#[derive(Debug, PartialEq, Eq)]
enum FlatError {
    /// Not a struct: [`Line::flatten`] takes the general path.
    NotStruct,
    /// serde_json failed on a field (e.g. a map with non-string keys).
    Failed,
}

impl std::fmt::Display for FlatError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FlatError::NotStruct => "not a struct",
            FlatError::Failed => "serialization failed",
        })
    }
}

impl std::error::Error for FlatError {}

impl ser::Error for FlatError {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        FlatError::Failed
    }
}

/// The serializer behind [`Line::flatten`]: takes a struct (or a newtype around one, or an
/// untagged enum's variant) and writes its fields as members of the line; refuses anything else
/// with [`FlatError::NotStruct`] before writing a byte.
struct Flat<'a> {
    line: &'a mut Line,
    prefix: &'a [u8],
    /// How many of the line's keys were there before the flatten: a field can only collide with
    /// one of those or with a renamed field (the struct's own names are distinct).
    taken: usize,
}

/// A struct being written by [`Flat`].
struct FlatStruct<'a> {
    line: &'a mut Line,
    prefix: &'a [u8],
    taken: usize,
    /// Keys renamed so far (index into `line.keys`), which later fields may collide with.
    renamed: Vec<usize>,
    /// The [`key_sig`]s of the keys a field may collide with, or-ed.
    sig: u64,
}

impl FlatStruct<'_> {
    fn collides(&self, k: &[u8]) -> bool {
        if self.sig & key_sig(k) == 0 {
            return false;
        }
        let l = &*self.line;
        l.keys[..self.taken].iter().any(|&(a, b)| &l.buf[a..b] == k)
            || self.renamed.iter().any(|&i| {
                let (a, b) = l.keys[i];
                &l.buf[a..b] == k
            })
    }
}

impl FlatStruct<'_> {
    /// A field whose key needs escaping or may be taken: its key and value serialized apart,
    /// then written by [`Line::member`]'s renaming rule.
    fn field_slow<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), FlatError> {
        let mut k = Vec::new();
        write_str(&mut k, key);
        let mut v = std::mem::take(&mut self.line.scratch);
        v.clear();
        let r = value.serialize(&mut serde_json::Serializer::new(&mut v));
        if r.is_ok() {
            let before = self.line.keys.len();
            self.line.member(&k[1..k.len() - 1], &v, self.prefix);
            if self.line.keys.len() > before {
                self.renamed.push(before);
                let (a, b) = self.line.keys[before];
                self.sig |= key_sig(&self.line.buf[a..b]);
            }
        }
        self.line.scratch = v;
        r.map_err(|_| FlatError::Failed)
    }
}

impl ser::SerializeStruct for FlatStruct<'_> {
    type Ok = ();
    type Error = FlatError;

    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), FlatError> {
        let kb = key.as_bytes();
        if needs_escape(kb) || self.collides(kb) {
            return self.field_slow(key, value);
        }
        let line = &mut *self.line;
        line.buf.reserve(kb.len() + 4);
        if !line.keys.is_empty() {
            line.buf.push(b',');
        }
        line.buf.push(b'"');
        let a = line.buf.len();
        line.buf.extend_from_slice(kb);
        line.keys.push((a, line.buf.len()));
        line.buf.extend_from_slice(b"\":");
        // Anything the fast writer does not take sends the whole value to the text path.
        value.serialize(Json { buf: &mut line.buf }).map_err(|_| FlatError::NotStruct)
    }

    fn end(self) -> Result<(), FlatError> {
        Ok(())
    }
}

/// serde_json's compact JSON of a value, written straight into a buffer: the same bytes (its
/// formatter for numbers, its escaping for strings, `null` for non-finite floats, `{"variant":…}`
/// for data-carrying enum variants). Maps, byte strings and 128-bit integers are refused with
/// [`FlatError::NotStruct`], which sends the whole value to serde_json itself.
struct Json<'b> {
    buf: &'b mut Vec<u8>,
}

/// A sequence, tuple, struct or variant being written by [`Json`]; `close` is what ends it.
struct JsonCompound<'b> {
    buf: &'b mut Vec<u8>,
    first: bool,
    close: &'static [u8],
}

impl JsonCompound<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), FlatError> {
        if !self.first {
            self.buf.push(b',');
        }
        self.first = false;
        v.serialize(Json { buf: self.buf })
    }

    fn field<T: Serialize + ?Sized>(&mut self, k: &str, v: &T) -> Result<(), FlatError> {
        if !self.first {
            self.buf.push(b',');
        }
        self.first = false;
        write_str(self.buf, k);
        self.buf.push(b':');
        v.serialize(Json { buf: self.buf })
    }

    fn close(self) -> Result<(), FlatError> {
        self.buf.extend_from_slice(self.close);
        Ok(())
    }
}

macro_rules! compound_impls {
    ($($tr:ident, $f:ident;)*) => {$(
        impl ser::$tr for JsonCompound<'_> {
            type Ok = ();
            type Error = FlatError;
            fn $f<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), FlatError> {
                self.element(v)
            }
            fn end(self) -> Result<(), FlatError> {
                self.close()
            }
        }
    )*};
}
compound_impls! {
    SerializeSeq, serialize_element;
    SerializeTuple, serialize_element;
    SerializeTupleStruct, serialize_field;
    SerializeTupleVariant, serialize_field;
}

impl ser::SerializeStruct for JsonCompound<'_> {
    type Ok = ();
    type Error = FlatError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        k: &'static str,
        v: &T,
    ) -> Result<(), FlatError> {
        self.field(k, v)
    }
    fn end(self) -> Result<(), FlatError> {
        self.close()
    }
}

impl ser::SerializeStructVariant for JsonCompound<'_> {
    type Ok = ();
    type Error = FlatError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        k: &'static str,
        v: &T,
    ) -> Result<(), FlatError> {
        self.field(k, v)
    }
    fn end(self) -> Result<(), FlatError> {
        self.close()
    }
}

macro_rules! json_ints {
    ($($f:ident($t:ty) => $w:ident;)*) => {$(
        fn $f(self, v: $t) -> Result<(), FlatError> {
            $w(self.buf, v.into());
            Ok(())
        }
    )*};
}

impl<'b> Json<'b> {
    fn open(self, open: &[u8], close: &'static [u8]) -> JsonCompound<'b> {
        self.buf.extend_from_slice(open);
        JsonCompound { buf: self.buf, first: true, close }
    }

    /// `{"variant":` before a variant's content (closed by one more `}`).
    fn variant_key(&mut self, variant: &str) {
        self.buf.push(b'{');
        write_str(self.buf, variant);
        self.buf.push(b':');
    }
}

impl<'b> ser::Serializer for Json<'b> {
    type Ok = ();
    type Error = FlatError;
    type SerializeSeq = JsonCompound<'b>;
    type SerializeTuple = JsonCompound<'b>;
    type SerializeTupleStruct = JsonCompound<'b>;
    type SerializeTupleVariant = JsonCompound<'b>;
    type SerializeMap = Impossible<(), FlatError>;
    type SerializeStruct = JsonCompound<'b>;
    type SerializeStructVariant = JsonCompound<'b>;

    fn serialize_bool(self, v: bool) -> Result<(), FlatError> {
        self.buf.extend_from_slice(if v { b"true" } else { b"false" });
        Ok(())
    }

    json_ints! {
        serialize_i8(i8) => write_i64; serialize_i16(i16) => write_i64;
        serialize_i32(i32) => write_i64; serialize_i64(i64) => write_i64;
        serialize_u8(u8) => write_u64; serialize_u16(u16) => write_u64;
        serialize_u32(u32) => write_u64; serialize_u64(u64) => write_u64;
    }

    fn serialize_f32(self, v: f32) -> Result<(), FlatError> {
        if v.is_finite() {
            let _ = CompactFormatter.write_f32(self.buf, v);
        } else {
            self.buf.extend_from_slice(b"null");
        }
        Ok(())
    }

    fn serialize_f64(self, v: f64) -> Result<(), FlatError> {
        if v.is_finite() {
            let _ = CompactFormatter.write_f64(self.buf, v);
        } else {
            self.buf.extend_from_slice(b"null");
        }
        Ok(())
    }

    fn serialize_char(self, v: char) -> Result<(), FlatError> {
        write_str(self.buf, v.encode_utf8(&mut [0; 4]));
        Ok(())
    }

    fn serialize_str(self, v: &str) -> Result<(), FlatError> {
        write_str(self.buf, v);
        Ok(())
    }

    fn serialize_bytes(self, _: &[u8]) -> Result<(), FlatError> {
        Err(FlatError::NotStruct)
    }

    fn collect_str<T: std::fmt::Display + ?Sized>(self, v: &T) -> Result<(), FlatError> {
        // The text straight into the buffer (no String), escaped afterwards if it must be.
        let start = self.buf.len();
        self.buf.push(b'"');
        std::io::Write::write_fmt(&mut *self.buf, format_args!("{v}"))
            .map_err(|_| FlatError::Failed)?;
        if needs_escape(&self.buf[start + 1..]) {
            let text =
                String::from_utf8(self.buf.split_off(start + 1)).map_err(|_| FlatError::Failed)?;
            self.buf.truncate(start);
            write_str(self.buf, &text);
        } else {
            self.buf.push(b'"');
        }
        Ok(())
    }

    fn serialize_none(self) -> Result<(), FlatError> {
        self.serialize_unit()
    }

    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), FlatError> {
        v.serialize(self)
    }

    fn serialize_unit(self) -> Result<(), FlatError> {
        self.buf.extend_from_slice(b"null");
        Ok(())
    }

    fn serialize_unit_struct(self, _: &'static str) -> Result<(), FlatError> {
        self.serialize_unit()
    }

    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<(), FlatError> {
        self.serialize_str(variant)
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), FlatError> {
        v.serialize(self)
    }

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        mut self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), FlatError> {
        self.variant_key(variant);
        v.serialize(Json { buf: self.buf })?;
        self.buf.push(b'}');
        Ok(())
    }

    fn serialize_seq(self, _: Option<usize>) -> Result<JsonCompound<'b>, FlatError> {
        Ok(self.open(b"[", b"]"))
    }

    fn serialize_tuple(self, _: usize) -> Result<JsonCompound<'b>, FlatError> {
        Ok(self.open(b"[", b"]"))
    }

    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<JsonCompound<'b>, FlatError> {
        Ok(self.open(b"[", b"]"))
    }

    fn serialize_tuple_variant(
        mut self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<JsonCompound<'b>, FlatError> {
        self.variant_key(variant);
        Ok(self.open(b"[", b"]}"))
    }

    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_i128(self, _: i128) -> Result<(), FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_u128(self, _: u128) -> Result<(), FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_struct(self, _: &'static str, _: usize) -> Result<JsonCompound<'b>, FlatError> {
        Ok(self.open(b"{", b"}"))
    }

    fn serialize_struct_variant(
        mut self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<JsonCompound<'b>, FlatError> {
        self.variant_key(variant);
        Ok(self.open(b"{", b"}}"))
    }
}

macro_rules! not_struct {
    ($($f:ident($($t:ty),*);)*) => {
        $(fn $f(self, $(_: $t),*) -> Result<(), FlatError> { Err(FlatError::NotStruct) })*
    };
}

impl<'a> ser::Serializer for Flat<'a> {
    type Ok = ();
    type Error = FlatError;
    type SerializeSeq = Impossible<(), FlatError>;
    type SerializeTuple = Impossible<(), FlatError>;
    type SerializeTupleStruct = Impossible<(), FlatError>;
    type SerializeTupleVariant = Impossible<(), FlatError>;
    type SerializeMap = Impossible<(), FlatError>;
    type SerializeStruct = FlatStruct<'a>;
    type SerializeStructVariant = Impossible<(), FlatError>;

    not_struct! {
        serialize_bool(bool); serialize_i8(i8); serialize_i16(i16); serialize_i32(i32);
        serialize_i64(i64); serialize_i128(i128); serialize_u8(u8); serialize_u16(u16);
        serialize_u32(u32); serialize_u64(u64); serialize_u128(u128); serialize_f32(f32);
        serialize_f64(f64); serialize_char(char); serialize_str(&str); serialize_bytes(&[u8]);
        serialize_none(); serialize_unit(); serialize_unit_struct(&'static str);
        serialize_unit_variant(&'static str, u32, &'static str);
    }

    fn serialize_some<T: Serialize + ?Sized>(self, _: &T) -> Result<(), FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), FlatError> {
        // serde_json writes a newtype struct as its content.
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, FlatError> {
        Err(FlatError::NotStruct)
    }

    fn serialize_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStruct, FlatError> {
        let l = &*self.line;
        let sig = l.keys[..self.taken].iter().fold(0, |m, &(a, b)| m | key_sig(&l.buf[a..b]));
        Ok(FlatStruct {
            line: self.line,
            prefix: self.prefix,
            taken: self.taken,
            renamed: Vec::new(),
            sig,
        })
    }

    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, FlatError> {
        Err(FlatError::NotStruct)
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

    #[test]
    fn the_escape_scan_finds_every_byte_serde_json_escapes() {
        for len in 1..20 {
            for pos in 0..len {
                for b in 0..=255u8 {
                    let mut v = vec![b'a'; len];
                    v[pos] = b;
                    let special = b < 0x20 || b == b'"' || b == b'\\';
                    assert_eq!(needs_escape(&v), special, "byte {b:#x} at {pos} of {len}");
                }
            }
        }
        let mut out = Vec::new();
        write_str(&mut out, "tab\there \"q\" \\ é");
        assert_eq!(out, serde_json::to_vec("tab\there \"q\" \\ é").unwrap());
    }

    #[derive(Serialize)]
    struct Odd {
        #[serde(rename = "we\"ird")]
        weird: f32,
        week: u32,
        body_week: u32,
        list: Vec<Option<f64>>,
        #[serde(skip_serializing_if = "Option::is_none")]
        none: Option<u8>,
        nan: f64,
    }

    #[test]
    fn a_struct_written_field_by_field_is_what_the_text_path_writes() {
        let odd = Odd {
            weird: 0.1,
            week: 7,
            body_week: 8,
            list: vec![Some(1e-7), None, Some(-0.0)],
            none: None,
            nan: f64::NAN,
        };
        let body = Body {
            week: 2100,
            same: 7,
            data: "x",
            nested: serde_json::json!({"a": [1.5]}),
            r#ok: false,
        };
        let mut fast = Line::default();
        let mut text = Line::default();
        for prefix in ["body_", ""] {
            let a = fast.begin().int("week", 6).int("same", 7).flatten(&odd, prefix).end().to_vec();
            let b = text
                .begin()
                .int("week", 6)
                .int("same", 7)
                .flatten_text(&odd, prefix)
                .end()
                .to_vec();
            assert_eq!(String::from_utf8(a).unwrap(), String::from_utf8(b).unwrap());
            let a = fast.begin().str("data", "y").flatten(&body, prefix).end().to_vec();
            let b = text.begin().str("data", "y").flatten_text(&body, prefix).end().to_vec();
            assert_eq!(String::from_utf8(a).unwrap(), String::from_utf8(b).unwrap());
        }
    }

    #[derive(Serialize)]
    enum Kinds {
        Unit,
        New(f32),
        Tuple(u8, Option<i16>),
        Struct { a: char, b: (), c: [u64; 2] },
    }

    #[derive(Serialize)]
    struct Unit;

    #[derive(Serialize)]
    struct Nested {
        kinds: Vec<Kinds>,
        unit: Unit,
        tuple: (i8, &'static str, bool),
        infinite: f32,
        text: &'static str,
    }

    #[derive(Serialize)]
    struct WithMap {
        x: f64,
        map: std::collections::BTreeMap<u8, f64>,
    }

    #[test]
    fn the_fast_writer_prints_what_serde_json_prints() {
        let v = Nested {
            kinds: vec![
                Kinds::Unit,
                Kinds::New(1.0e-3),
                Kinds::Tuple(255, None),
                Kinds::Tuple(0, Some(-32768)),
                Kinds::Struct { a: '\u{1}', b: (), c: [u64::MAX, 0] },
            ],
            unit: Unit,
            tuple: (-128, "\u{7f}é\\", true),
            infinite: f32::NEG_INFINITY,
            text: "a\nb",
        };
        let mut fast = Vec::new();
        v.serialize(Json { buf: &mut fast }).unwrap();
        assert_eq!(String::from_utf8(fast).unwrap(), serde_json::to_string(&v).unwrap());
        // A map (integer keys: serde_json quotes them) sends the value to serde_json whole.
        let m = WithMap { x: 0.5, map: [(1, 2.5), (3, f64::NAN)].into_iter().collect() };
        let mut l = Line::default();
        let out = String::from_utf8(l.begin().flatten(&m, "b_").end().to_vec()).unwrap();
        assert_eq!(out, r#"{"x":0.5,"map":{"1":2.5,"3":null}}"#.to_string() + "\n");
    }

    #[test]
    fn integers_are_what_serde_json_prints() {
        let mut edges: Vec<i64> = (-1100..1100).collect();
        edges.extend([i64::MIN, i64::MIN + 1, i64::MAX, -9999, 9999, 10_000, 1 << 40]);
        for v in edges {
            let mut out = Vec::new();
            write_i64(&mut out, v);
            assert_eq!(out, serde_json::to_vec(&v).unwrap(), "{v}");
        }
        for v in [0, 9, 10, 99, 100, 999, 1000, u64::MAX] {
            let mut out = Vec::new();
            write_u64(&mut out, v);
            assert_eq!(out, serde_json::to_vec(&v).unwrap(), "{v}");
        }
    }
}
