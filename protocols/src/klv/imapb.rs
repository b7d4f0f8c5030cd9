//! MISB ST 1201 IMAPB: a real number in `[a, b]` mapped onto an `L`-byte unsigned integer.
//!
//! With `bPow = ceil(log2(b − a))`, `dPow = 8L − 1`, `sF = 2^(dPow − bPow)`, `sR = 2^(bPow − dPow)`
//! and `zOffset = sF·a − floor(sF·a)` when `a < 0 < b` (else 0):
//!
//! * forward: `y = floor(sF·(x − a) + zOffset)`,
//! * reverse: `x = sR·(y − zOffset) + a`.
//!
//! So the precision (one step) is `sR`, and an encode→decode round trip loses at most one step
//! (the forward map truncates). Values with the top bit set are ST 1201's special values: the
//! encoder writes `0xC8…` for +∞, `0xE8…` for −∞, `0xD0…` for NaN, `0xE0…` below `a` and `0xE1…`
//! above `b`; `0x80 00…` is the normal value `2^dPow` (reachable when `b − a` is a power of two).
//! An integer that maps above `b` (no conforming encoder writes one) decodes as
//! [`ImapbValue::AboveMaximum`].

use super::error::Error;

/// One IMAPB mapping `[a, b]` → `len` bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imapb {
    a: f64,
    b: f64,
    len: usize,
    s_f: f64,
    s_r: f64,
    z_offset: f64,
}

/// What a decoded IMAPB field holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImapbValue {
    /// A mapped value in `[a, b]`.
    Value(f64),
    /// +∞ (`0xC8`).
    PositiveInfinity,
    /// −∞ (`0xE8`).
    NegativeInfinity,
    /// Below the range (`0xE0`).
    BelowMinimum,
    /// Above the range (`0xE1`).
    AboveMaximum,
    /// A quiet or signalling NaN, or a reserved / user-defined pattern.
    NotANumber,
}

impl ImapbValue {
    /// As an `f64`: the value, ±∞, NaN, and the range's ends for below/above range.
    pub fn to_f64(self, m: &Imapb) -> f64 {
        match self {
            Self::Value(v) => v,
            Self::PositiveInfinity => f64::INFINITY,
            Self::NegativeInfinity => f64::NEG_INFINITY,
            Self::BelowMinimum => m.a,
            Self::AboveMaximum => m.b,
            Self::NotANumber => f64::NAN,
        }
    }
}

impl Imapb {
    /// The mapping of `[a, b]` onto `len` bytes; `None` unless `a < b`, both finite, and
    /// `len` is 1..=8.
    pub fn new(a: f64, b: f64, len: usize) -> Option<Self> {
        if !(a.is_finite() && b.is_finite() && a < b && (1..=8).contains(&len)) {
            return None;
        }
        let b_pow = (b - a).log2().ceil();
        let d_pow = (8 * len - 1) as f64;
        let s_f = (d_pow - b_pow).exp2();
        let s_r = (b_pow - d_pow).exp2();
        let z_offset = if a < 0.0 && b > 0.0 { s_f * a - (s_f * a).floor() } else { 0.0 };
        Some(Self { a, b, len, s_f, s_r, z_offset })
    }

    /// The field length in bytes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always `false`: a field has at least one byte.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// One step of the mapping (`sR`): the decoded value is within one step below the encoded one.
    pub fn precision(&self) -> f64 {
        self.s_r
    }

    /// The range `[a, b]`.
    pub fn range(&self) -> (f64, f64) {
        (self.a, self.b)
    }

    /// Appends the `len` bytes encoding `x` to `out` (special values for NaN, ±∞ and out of range).
    pub fn encode(&self, x: f64, out: &mut Vec<u8>) {
        let special = |hi: u8, out: &mut Vec<u8>| {
            out.push(hi);
            out.extend(std::iter::repeat_n(0, self.len - 1));
        };
        if x.is_nan() {
            special(0xD0, out);
        } else if x == f64::INFINITY {
            special(0xC8, out);
        } else if x == f64::NEG_INFINITY {
            special(0xE8, out);
        } else if x < self.a.min(self.reverse(0.0)) {
            // (Integer 0 decodes to a − sR·zOffset, a little below a when zOffset > 0: values
            // down to it are still the normal 0, so that a decoded 0 re-encodes as 0.)
            special(0xE0, out);
        } else if x > self.b {
            special(0xE1, out);
        } else {
            // In range, y ≤ 2^(8·len − 1): it fits in len bytes.
            let top = ((8 * self.len - 1) as f64).exp2();
            let mut y = (self.s_f * (x - self.a) + self.z_offset).floor().clamp(0.0, top);
            // The floor, computed in floating point, can land one step off the exact one: keep
            // the largest y whose reverse map is ≤ x, so a decoded value re-encodes to its bytes.
            if y < top && self.reverse(y + 1.0) <= x {
                y += 1.0;
            } else if y > 0.0 && self.reverse(y) > x {
                y -= 1.0;
            }
            let y = y as u64;
            out.extend_from_slice(&y.to_be_bytes()[8 - self.len..]);
        }
    }

    fn reverse(&self, y: f64) -> f64 {
        self.s_r * (y - self.z_offset) + self.a
    }

    /// Decodes a field of exactly `len` bytes.
    pub fn decode(&self, bytes: &[u8]) -> Result<ImapbValue, Error> {
        if bytes.len() != self.len {
            return Err(Error::BadLength { tag: 0, len: bytes.len(), allowed: "the IMAPB length" });
        }
        let hi = bytes[0];
        let rest_zero = bytes[1..].iter().all(|&b| b == 0);
        if hi & 0x80 == 0 || (hi == 0x80 && rest_zero) {
            let y = bytes.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
            let x = self.reverse(y as f64);
            // A non-conforming encoder can write an integer that maps above b: that is the
            // value out of range, not a value (and re-encoding it gives the 0xE1 flag).
            return Ok(if x > self.b { ImapbValue::AboveMaximum } else { ImapbValue::Value(x) });
        }
        Ok(match hi {
            0xE0 => ImapbValue::BelowMinimum,
            0xE1 => ImapbValue::AboveMaximum,
            _ => match hi & 0xF8 {
                0xC8 => ImapbValue::PositiveInfinity,
                0xE8 => ImapbValue::NegativeInfinity,
                _ => ImapbValue::NotANumber,
            },
        })
    }

    /// Decodes to an `f64` (see [`ImapbValue::to_f64`]).
    pub fn decode_f64(&self, bytes: &[u8]) -> Result<f64, Error> {
        self.decode(bytes).map(|v| v.to_f64(self))
    }
}
