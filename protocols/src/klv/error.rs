//! The error type of the KLV codecs.

/// Errors of the KLV codecs. Every decoding failure is one of these; none panics.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    /// The input ended inside a field.
    #[error("truncated {what}: {need} bytes needed, {have} left")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Bytes the field needs.
        need: usize,
        /// Bytes that were left.
        have: usize,
    },
    /// A BER long-form length with a byte count of 0 (indefinite) or more than 8.
    #[error("BER length with {0} length bytes (1 to 8 allowed)")]
    BadBerLength(usize),
    /// A BER-OID tag that does not fit in a `u64` or is not minimally encoded.
    #[error("BER-OID tag not minimal or wider than 64 bits")]
    BadTag,
    /// The packet's key is not the Universal Label this decoder reads.
    #[error("key {found:02x?} is not the {expected} key")]
    WrongKey {
        /// The set the decoder expected.
        expected: &'static str,
        /// The key that was found.
        found: [u8; 16],
    },
    /// Bytes after the end of the packet's value.
    #[error("{0} bytes after the end of the packet")]
    TrailingBytes(usize),
    /// A tag's value has a length the standard does not allow.
    #[error("tag {tag}: value of {len} bytes, the standard allows {allowed}")]
    BadLength {
        /// The tag.
        tag: u64,
        /// The length found.
        len: usize,
        /// What the standard allows.
        allowed: &'static str,
    },
    /// A tag occurs twice in one set.
    #[error("tag {0} appears twice in one set")]
    DuplicateTag(u64),
    /// A tag's value is not valid (e.g. a string that is not UTF-8).
    #[error("tag {tag}: {reason}")]
    BadValue {
        /// The tag.
        tag: u64,
        /// Why.
        reason: &'static str,
    },
    /// The checksum item (ST 0601/0903 tag 1, ST 1107 tag 45) is not the last item.
    #[error("the checksum is not the last item of the packet")]
    ChecksumNotLast,
}
