//! NMEA decode errors: which field of a checksum-valid sentence failed, and why.

/// Why a field of a checksum-valid sentence could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeErrorKind {
    /// Not a decimal number of the expected form.
    #[error("malformed number")]
    BadNumber,
    /// A number outside the field's range (minutes ≥ 60, latitude > 90°, …).
    #[error("value out of range")]
    OutOfRange,
    /// Not `hhmmss[.sss]`.
    #[error("malformed time")]
    BadTime,
    /// Not a valid calendar date.
    #[error("malformed date")]
    BadDate,
    /// Hemisphere letter missing, wrong, or given without a value.
    #[error("bad hemisphere letter")]
    BadHemisphere,
    /// A unit letter other than the one the sentence defines.
    #[error("unexpected unit letter")]
    BadUnit,
    /// A one-letter field holding something else.
    #[error("bad indicator character")]
    BadChar,
    /// More repeated fields than the sentence allows.
    #[error("too many fields")]
    TooManyFields,
    /// The address field is not 3–15 ASCII letters or digits.
    #[error("malformed address field")]
    BadAddress,
    /// The line is not `$…*hh` / `!…*hh` (only from [`super::parse_sentence`]).
    #[error("not a sentence")]
    NotASentence,
    /// The checksum does not match (only from [`super::parse_sentence`]).
    #[error("checksum mismatch")]
    Checksum,
}

/// A decode failure and the 1-based index of the field it happened in (0: the address).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("field {field}: {kind}")]
pub struct DecodeError {
    /// Field index: 1 is the first field after the address.
    pub field: u8,
    /// What was wrong.
    pub kind: DecodeErrorKind,
}
