//! Zero-copy field splitting and exact number parsing for NMEA payloads.
//!
//! Every parser takes one field as a byte slice and returns `Ok(None)` for an empty field (NMEA's
//! "null field"), `Ok(Some(v))` for a well-formed value and `Err` for anything else. Nothing here
//! allocates.
//!
//! Decimal numbers are converted exactly: a field with at most 15 significant digits and at most
//! 22 decimals is an integer mantissa that `f64` holds exactly, divided once by an exact power of
//! ten, so the result is the correctly rounded value of the printed digits (Clinger's fast path).
//! Longer fields fall back to the standard library's correctly rounded `str::parse::<f64>`.

use super::error::DecodeErrorKind;
use super::time::{NmeaDate, UtcTime};

/// Exact powers of ten representable in `f64` (10^0 … 10^22).
const POW10_F64: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Powers of ten as integers (10^0 … 10^18).
const POW10_U64: [u64; 19] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
    10_000_000_000_000_000,
    100_000_000_000_000_000,
    1_000_000_000_000_000_000,
];

/// Largest integer below which every integer is exactly representable in `f64`.
const F64_EXACT_INT: u64 = 1 << 53;

/// Splits a payload (the bytes between the address field's comma and the `*`) at commas.
///
/// Yields every field, including empty ones; an empty payload yields one empty field, like the
/// NMEA grammar (`$GPHDT,*hh` has one null field).
#[derive(Debug, Clone)]
pub struct FieldIter<'a> {
    rest: &'a [u8],
    done: bool,
}

impl<'a> FieldIter<'a> {
    /// Iterator over the comma-separated fields of `payload`.
    pub fn new(payload: &'a [u8]) -> Self {
        FieldIter { rest: payload, done: false }
    }

    /// Whether [`Iterator::next`] would yield another field.
    #[inline]
    pub fn has_more(&self) -> bool {
        !self.done
    }

    /// The next field, or an empty slice once the fields are exhausted (a missing trailing field
    /// reads as a null field, which is how receivers that omit trailing fields behave).
    #[inline]
    pub fn next_or_empty(&mut self) -> &'a [u8] {
        self.next().unwrap_or(&[])
    }
}

impl<'a> Iterator for FieldIter<'a> {
    type Item = &'a [u8];

    #[inline]
    fn next(&mut self) -> Option<&'a [u8]> {
        if self.done {
            return None;
        }
        let r = self.rest;
        let mut i = 0;
        while i < r.len() {
            if r[i] == b',' {
                self.rest = &r[i + 1..];
                return Some(&r[..i]);
            }
            i += 1;
        }
        self.done = true;
        Some(r)
    }
}

/// Number of fields in a payload (commas + 1).
pub fn count_fields(payload: &[u8]) -> usize {
    payload.iter().filter(|&&b| b == b',').count() + 1
}

/// Digits and decimals of an unsigned decimal field, as an integer mantissa.
struct Decimal {
    mantissa: u64,
    /// Number of digits after the decimal point.
    decimals: usize,
    /// Total significant-or-not digits read (int + frac).
    digits: usize,
}

/// Scans `[0-9]*(\.[0-9]*)?` with at least one digit. `None` if malformed or more than 19
/// digits (which would overflow the mantissa).
#[inline]
fn scan_decimal(f: &[u8]) -> Option<Decimal> {
    let mut mantissa: u64 = 0;
    let mut digits = 0usize;
    let mut decimals = 0usize;
    let mut seen_dot = false;
    for &b in f {
        match b {
            b'0'..=b'9' => {
                if digits == 19 {
                    return None;
                }
                mantissa = mantissa * 10 + u64::from(b - b'0');
                digits += 1;
                if seen_dot {
                    decimals += 1;
                }
            }
            b'.' if !seen_dot => seen_dot = true,
            _ => return None,
        }
    }
    if digits == 0 {
        return None;
    }
    Some(Decimal { mantissa, decimals, digits })
}

/// True if `f` is `[+-]?[0-9]*(\.[0-9]*)?` with at least one digit (used before the slow path).
fn is_plain_decimal(f: &[u8]) -> bool {
    let body = match f.first() {
        Some(b'+' | b'-') => &f[1..],
        _ => f,
    };
    let mut dots = 0;
    let mut digits = 0;
    for &b in body {
        match b {
            b'0'..=b'9' => digits += 1,
            b'.' => dots += 1,
            _ => return false,
        }
    }
    digits > 0 && dots <= 1
}

/// Parses a signed decimal real (`-12.5`, `+0.31`, `278.161`, `.5`, `5.`). No exponents, no
/// `inf`/`nan`: NMEA has none.
#[inline]
pub fn parse_f64(f: &[u8]) -> Result<Option<f64>, DecodeErrorKind> {
    if f.is_empty() {
        return Ok(None);
    }
    let (neg, body) = match f[0] {
        b'-' => (true, &f[1..]),
        b'+' => (false, &f[1..]),
        _ => (false, f),
    };
    if let Some(d) = scan_decimal(body)
        && d.mantissa < F64_EXACT_INT
        && d.decimals < POW10_F64.len()
    {
        let v = d.mantissa as f64 / POW10_F64[d.decimals];
        return Ok(Some(if neg { -v } else { v }));
    }
    slow_f64(f).map(Some)
}

/// Correctly rounded conversion of a long decimal field through the standard library.
#[cold]
fn slow_f64(f: &[u8]) -> Result<f64, DecodeErrorKind> {
    if !is_plain_decimal(f) {
        return Err(DecodeErrorKind::BadNumber);
    }
    // Every byte is ASCII here, so this cannot fail; map it anyway rather than unwrap.
    let s = core::str::from_utf8(f).map_err(|_| DecodeErrorKind::BadNumber)?;
    s.parse::<f64>().map_err(|_| DecodeErrorKind::BadNumber)
}

/// Parses an unsigned decimal integer that must fit `max`.
#[inline]
pub fn parse_uint(f: &[u8], max: u64) -> Result<Option<u64>, DecodeErrorKind> {
    if f.is_empty() {
        return Ok(None);
    }
    if f.len() > 19 {
        return Err(DecodeErrorKind::BadNumber);
    }
    let mut v: u64 = 0;
    for &b in f {
        if !b.is_ascii_digit() {
            return Err(DecodeErrorKind::BadNumber);
        }
        v = v * 10 + u64::from(b - b'0');
    }
    if v > max {
        return Err(DecodeErrorKind::OutOfRange);
    }
    Ok(Some(v))
}

/// `u8` field.
#[inline]
pub fn parse_u8(f: &[u8]) -> Result<Option<u8>, DecodeErrorKind> {
    Ok(parse_uint(f, u64::from(u8::MAX))?.map(|v| v as u8))
}

/// `u16` field.
#[inline]
pub fn parse_u16(f: &[u8]) -> Result<Option<u16>, DecodeErrorKind> {
    Ok(parse_uint(f, u64::from(u16::MAX))?.map(|v| v as u16))
}

/// Signed integer field (`-05`, `+00`, `12`) that must fit `i16`.
pub fn parse_i16(f: &[u8]) -> Result<Option<i16>, DecodeErrorKind> {
    let (neg, body) = match f.first() {
        None => return Ok(None),
        Some(b'-') => (true, &f[1..]),
        Some(b'+') => (false, &f[1..]),
        Some(_) => (false, f),
    };
    if body.is_empty() {
        return Err(DecodeErrorKind::BadNumber);
    }
    let v = parse_uint(body, 32768)?.unwrap_or(0) as i32;
    let v = if neg { -v } else { v };
    i16::try_from(v).map(Some).map_err(|_| DecodeErrorKind::OutOfRange)
}

/// A one-character field (status, mode, unit letters). Must be a single printable byte.
#[inline]
pub fn parse_char(f: &[u8]) -> Result<Option<char>, DecodeErrorKind> {
    match f {
        [] => Ok(None),
        [b] if b.is_ascii_graphic() => Ok(Some(char::from(*b))),
        _ => Err(DecodeErrorKind::BadChar),
    }
}

/// Latitude or longitude in NMEA `(d)ddmm.mmmm` form plus its hemisphere letter, as signed
/// decimal degrees (north and east positive).
///
/// gpsd computes `m = 100·modf(x/100, &d); deg = d + m/60` on the `atof` of the field. This
/// splits the digits instead, without any intermediate rounding: the field is an integer `M`
/// with `k` decimals, `deg = ⌊M / (100·10^k)⌋`, `min·10^k = M mod (100·10^k)`, and the result is
/// `deg + (min·10^k) / (60·10^k)` with one correctly rounded division and one addition, so it
/// differs from the exact value of the printed digits by at most one unit in the last place
/// (gpsd's formula can be a few units off; both agree far beyond gpsd's 9 printed decimals).
///
/// `max_deg` is 90 for latitude, 180 for longitude; `pos`/`neg` the hemisphere letters.
pub fn parse_latlon(
    value: &[u8],
    hemi: &[u8],
    max_deg: u64,
    pos: u8,
    neg: u8,
) -> Result<Option<f64>, DecodeErrorKind> {
    if value.is_empty() && hemi.is_empty() {
        return Ok(None);
    }
    let sign = match hemi {
        [h] if *h == pos => 1.0,
        [h] if *h == neg => -1.0,
        _ => return Err(DecodeErrorKind::BadHemisphere),
    };
    let d = scan_decimal(value).ok_or(DecodeErrorKind::BadNumber)?;
    let deg_mag = if d.decimals <= 15 && d.digits <= 18 {
        let unit = POW10_U64[d.decimals];
        let deg = d.mantissa / (100 * unit);
        let min_scaled = d.mantissa % (100 * unit);
        if min_scaled >= 60 * unit {
            return Err(DecodeErrorKind::OutOfRange);
        }
        if deg > max_deg || (deg == max_deg && min_scaled != 0) {
            return Err(DecodeErrorKind::OutOfRange);
        }
        // 60·10^15 < 2^53 and min_scaled < 60·10^k, so both operands are exact.
        deg as f64 + min_scaled as f64 / (60 * unit) as f64
    } else {
        // Absurdly many digits: fall back to gpsd's formula on a correctly rounded parse.
        let x = slow_f64(value)?;
        let d = (x / 100.0).trunc();
        let m = x - d * 100.0;
        if !(0.0..60.0).contains(&m) || d > max_deg as f64 {
            return Err(DecodeErrorKind::OutOfRange);
        }
        d + m / 60.0
    };
    Ok(Some(sign * deg_mag))
}

/// Two ASCII digits at `f[i..i+2]`, or `None`.
#[inline]
fn two_digits(f: &[u8], i: usize) -> Option<u8> {
    let a = f.get(i)?.wrapping_sub(b'0');
    let b = f.get(i + 1)?.wrapping_sub(b'0');
    if a < 10 && b < 10 { Some(a * 10 + b) } else { None }
}

/// UTC time of day `hhmmss[.s…]`. Seconds may be 60 (a positive leap second, `235960`).
/// Up to nine decimals are kept (nanoseconds); further digits are checked and truncated.
pub fn parse_time(f: &[u8]) -> Result<Option<UtcTime>, DecodeErrorKind> {
    if f.is_empty() {
        return Ok(None);
    }
    let bad = DecodeErrorKind::BadTime;
    let hour = two_digits(f, 0).ok_or(bad)?;
    let minute = two_digits(f, 2).ok_or(bad)?;
    let second = two_digits(f, 4).ok_or(bad)?;
    if hour > 23 || minute > 59 || second > 60 {
        return Err(DecodeErrorKind::OutOfRange);
    }
    let mut nanos: u32 = 0;
    match f.get(6) {
        None => {}
        Some(b'.') => {
            let frac = &f[7..];
            let mut scale = 100_000_000u32;
            for &b in frac {
                if !b.is_ascii_digit() {
                    return Err(bad);
                }
                nanos += u32::from(b - b'0') * scale;
                scale /= 10;
            }
        }
        Some(_) => return Err(bad),
    }
    Ok(Some(UtcTime { hour, minute, second, nanos }))
}

/// RMC date `ddmmyy` (two-digit year, kept as given).
pub fn parse_ddmmyy(f: &[u8]) -> Result<Option<NmeaDate>, DecodeErrorKind> {
    if f.is_empty() {
        return Ok(None);
    }
    if f.len() != 6 {
        return Err(DecodeErrorKind::BadDate);
    }
    let day = two_digits(f, 0).ok_or(DecodeErrorKind::BadDate)?;
    let month = two_digits(f, 2).ok_or(DecodeErrorKind::BadDate)?;
    let yy = two_digits(f, 4).ok_or(DecodeErrorKind::BadDate)?;
    NmeaDate::new_two_digit(yy, month, day).map(Some)
}

/// Checksum of the bytes between `$`/`!` and `*`: XOR of all of them.
pub fn xor_checksum(body: &[u8]) -> u8 {
    body.iter().fold(0u8, |a, &b| a ^ b)
}

/// Value of one hexadecimal digit (either case), or `None`.
#[inline]
pub fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        b'a'..=b'f' => Some(b - b'a' + 10),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_fields_including_empty_ones() {
        let v: Vec<&[u8]> = FieldIter::new(b"a,,bc,").collect();
        assert_eq!(v, vec![&b"a"[..], b"", b"bc", b""]);
        let v: Vec<&[u8]> = FieldIter::new(b"").collect();
        assert_eq!(v, vec![&b""[..]]);
    }

    #[test]
    fn floats_are_correctly_rounded() {
        for s in ["278.161", "-31.442", "0.9", "+0.31", "-0.30", "1127.630", ".5", "5.", "0"] {
            assert_eq!(parse_f64(s.as_bytes()).unwrap(), Some(s.parse::<f64>().unwrap()), "{s}");
        }
        let long = "3.14159265358979323846264338327950288";
        assert_eq!(parse_f64(long.as_bytes()).unwrap(), Some(long.parse::<f64>().unwrap()));
        assert_eq!(parse_f64(b"").unwrap(), None);
        for bad in ["1e5", "inf", "1.2.3", "-", ".", "1,2", "nan", "+-1"] {
            assert!(parse_f64(bad.as_bytes()).is_err(), "{bad}");
        }
    }

    #[test]
    fn latitude_from_minutes_by_hand() {
        // 41° 34.49795459' N = 41 + 34.49795459/60 = 41.574965909833…
        let v = parse_latlon(b"4134.49795459", b"N", 90, b'N', b'S').unwrap().unwrap();
        assert!((v - 41.574_965_909_833_33).abs() < 1e-13, "{v}");
        let v = parse_latlon(b"09345.03431408", b"W", 180, b'E', b'W').unwrap().unwrap();
        assert!((v + 93.750_571_901_333_33).abs() < 1e-13, "{v}");
        assert_eq!(parse_latlon(b"", b"", 90, b'N', b'S').unwrap(), None);
        assert!(parse_latlon(b"4160.0", b"N", 90, b'N', b'S').is_err());
        assert!(parse_latlon(b"9100.0", b"N", 90, b'N', b'S').is_err());
        assert!(parse_latlon(b"4100.0", b"", 90, b'N', b'S').is_err());
        assert!(parse_latlon(b"4100.0", b"E", 90, b'N', b'S').is_err());
    }

    #[test]
    fn times_including_leap_second() {
        let t = parse_time(b"235960.25").unwrap().unwrap();
        assert_eq!((t.hour, t.minute, t.second, t.nanos), (23, 59, 60, 250_000_000));
        assert_eq!(t.tod_ns(), 86_400_250_000_000);
        let t = parse_time(b"132819.6").unwrap().unwrap();
        assert_eq!(t.nanos, 600_000_000);
        assert!(parse_time(b"246000").is_err());
        assert!(parse_time(b"235961").is_err());
        assert!(parse_time(b"2359").is_err());
        assert!(parse_time(b"235959x").is_err());
    }
}
