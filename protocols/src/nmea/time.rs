//! UTC time of day and dates as NMEA prints them, and the two-digit-year resolver.

use super::error::DecodeErrorKind;
use serde::{Serialize, Serializer};

/// Nanoseconds in one second.
const NS_PER_S: i64 = 1_000_000_000;

/// A UTC time of day as printed by the receiver (`hhmmss.sss`).
///
/// `second` may be 60 during a positive leap second. Serialises as `"hh:mm:ss.sss"` (three
/// decimals, truncated, never rounded up into the next second).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct UtcTime {
    /// 0–23.
    pub hour: u8,
    /// 0–59.
    pub minute: u8,
    /// 0–60 (60 only in a leap second).
    pub second: u8,
    /// 0–999 999 999: the printed decimals (beyond nine, truncated).
    pub nanos: u32,
}

impl UtcTime {
    /// Builds a time, checking the ranges (second 60 allowed).
    pub fn new(hour: u8, minute: u8, second: u8, nanos: u32) -> Option<Self> {
        (hour < 24 && minute < 60 && second <= 60 && nanos < 1_000_000_000).then_some(UtcTime {
            hour,
            minute,
            second,
            nanos,
        })
    }

    /// Nanoseconds since 00:00:00 of the UTC day. A leap second `23:59:60.x` maps to
    /// `86 400 s + x`, past the end of the ordinary day, so the time stays monotonic.
    pub fn tod_ns(&self) -> i64 {
        (i64::from(self.hour) * 3600 + i64::from(self.minute) * 60 + i64::from(self.second))
            * NS_PER_S
            + i64::from(self.nanos)
    }

    /// The time of day for `tod_ns` nanoseconds after midnight (`0 ≤ tod_ns < 86 400 s`; a value
    /// in `[86 400 s, 86 401 s)` is taken as the leap second 23:59:60). `None` outside.
    pub fn from_tod_ns(tod_ns: i64) -> Option<Self> {
        if !(0..86_401 * NS_PER_S).contains(&tod_ns) {
            return None;
        }
        let nanos = (tod_ns % NS_PER_S) as u32;
        let s = tod_ns / NS_PER_S;
        if s >= 86_400 {
            return Some(UtcTime { hour: 23, minute: 59, second: 60, nanos });
        }
        Some(UtcTime {
            hour: (s / 3600) as u8,
            minute: (s / 60 % 60) as u8,
            second: (s % 60) as u8,
            nanos,
        })
    }
}

/// Up to 32 ASCII characters built without the `fmt` machinery (a decode prints one time and one
/// date per sentence).
struct Digits {
    buf: [u8; 32],
    n: usize,
}

impl Digits {
    fn new() -> Self {
        Digits { buf: [0; 32], n: 0 }
    }

    /// `v` in decimal, zero-padded to at least `width` digits: what `{:0width$}` prints.
    fn padded(&mut self, v: u32, width: usize) -> &mut Self {
        let (mut d, mut k, mut x) = ([0u8; 10], 0, v);
        loop {
            d[k] = b'0' + (x % 10) as u8;
            k += 1;
            x /= 10;
            if x == 0 {
                break;
            }
        }
        for _ in k..width {
            self.byte(b'0');
        }
        for i in (0..k).rev() {
            self.byte(d[i]);
        }
        self
    }

    fn byte(&mut self, b: u8) -> &mut Self {
        self.buf[self.n] = b;
        self.n += 1;
        self
    }

    fn write_to(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(core::str::from_utf8(&self.buf[..self.n]).map_err(|_| core::fmt::Error)?)
    }
}

impl core::fmt::Display for UtcTime {
    /// `hh:mm:ss.sss` (`{:02}:{:02}:{:02}.{:03}` of hour, minute, second and milliseconds).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut d = Digits::new();
        d.padded(self.hour.into(), 2).byte(b':').padded(self.minute.into(), 2).byte(b':');
        d.padded(self.second.into(), 2).byte(b'.').padded(self.nanos / 1_000_000, 3);
        d.write_to(f)
    }
}

impl Serialize for UtcTime {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A calendar date as the sentence carried it.
///
/// RMC prints two-digit years (`ddmmyy`); ZDA prints four. A two-digit year is kept as given
/// (`century_known == false`, `year` 0–99) until [`NmeaDate::resolve_century`] places it against
/// a reference year. Serialises as `"YYYY-MM-DD"`, or `"YY-MM-DD"` while the century is unknown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NmeaDate {
    /// Full year when `century_known`, else the two printed digits (0–99).
    pub year: u16,
    /// 1–12.
    pub month: u8,
    /// 1–31 (checked against the month; February 29 only in leap years when the year is known).
    pub day: u8,
    /// Whether `year` is a full year.
    pub century_known: bool,
}

fn is_leap(y: u16) -> bool {
    (y.is_multiple_of(4) && !y.is_multiple_of(100)) || y.is_multiple_of(400)
}

fn days_in_month(year: Option<u16>, month: u8) -> u8 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        // Unknown century: 29 is possible (2000 is a leap year and so is every yy%4 == 0).
        2 => match year {
            Some(y) if !is_leap(y) => 28,
            _ => 29,
        },
        _ => 0,
    }
}

impl NmeaDate {
    /// A date with a full year.
    pub fn new(year: u16, month: u8, day: u8) -> Result<Self, DecodeErrorKind> {
        if !(1..=12).contains(&month) || day == 0 || day > days_in_month(Some(year), month) {
            return Err(DecodeErrorKind::BadDate);
        }
        Ok(NmeaDate { year, month, day, century_known: true })
    }

    /// A date with a two-digit year, kept as given.
    pub fn new_two_digit(yy: u8, month: u8, day: u8) -> Result<Self, DecodeErrorKind> {
        let leapish = if yy.is_multiple_of(4) { None } else { Some(1901) };
        if yy > 99 || !(1..=12).contains(&month) || day == 0 || day > days_in_month(leapish, month)
        {
            return Err(DecodeErrorKind::BadDate);
        }
        Ok(NmeaDate { year: u16::from(yy), month, day, century_known: false })
    }

    /// Places a two-digit year in the century window `[reference_year − 50, reference_year + 49]`
    /// (the year nearest the reference). Full years are returned unchanged. The reference is the
    /// best independent knowledge of "now": a GPS-derived date, a file's capture date, the host
    /// clock. `None` if the result has no February 29 that the date needs.
    pub fn resolve_century(self, reference_year: u16) -> Option<Self> {
        if self.century_known {
            return Some(self);
        }
        // The century nearest the reference (a tie goes to the earlier one: the window is
        // [reference − 50, reference + 50)), on the one calendar.
        let year =
            crate::time::resolve_two_digit_year(u32::from(self.year), i32::from(reference_year));
        let year = u16::try_from(year).ok()?;
        NmeaDate::new(year, self.month, self.day).ok()
    }

    /// Days since 1970-01-01 (proleptic Gregorian) when the year is known.
    pub fn days_since_unix_epoch(&self) -> Option<i64> {
        if !self.century_known {
            return None;
        }
        Some(crate::time::days_from_civil(
            i32::from(self.year),
            u32::from(self.month),
            u32::from(self.day),
        ))
    }
}

impl core::fmt::Display for NmeaDate {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // `{:04}-{:02}-{:02}`, or `{:02}-{:02}-{:02}` while the century is unknown.
        let mut d = Digits::new();
        d.padded(self.year.into(), if self.century_known { 4 } else { 2 }).byte(b'-');
        d.padded(self.month.into(), 2).byte(b'-').padded(self.day.into(), 2);
        d.write_to(f)
    }
}

impl Serialize for NmeaDate {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// UTC nanoseconds since the Unix epoch for a date and time (leap second as 86 400 s + x, i.e.
/// equal to the first instant of the next day, as POSIX time counts it).
pub fn unix_ns(date: &NmeaDate, time: &UtcTime) -> Option<i64> {
    Some(date.days_since_unix_epoch()? * 86_400 * NS_PER_S + time.tod_ns())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_is_what_the_format_strings_print() {
        for (h, m, sec, nanos) in [
            (0u8, 0u8, 0u8, 0u32),
            (23, 59, 60, 999_999_999),
            (7, 5, 3, 40_000_000),
            (255, 100, 9, u32::MAX),
        ] {
            let t = UtcTime { hour: h, minute: m, second: sec, nanos };
            let want = format!("{:02}:{:02}:{:02}.{:03}", h, m, sec, nanos / 1_000_000);
            assert_eq!(t.to_string(), want);
        }
        for (year, month, day, known) in [
            (2024u16, 2u8, 29u8, true),
            (7, 1, 1, false),
            (99, 12, 31, false),
            (u16::MAX, 255, 0, true),
            (5, 3, 4, true),
        ] {
            let d = NmeaDate { year, month, day, century_known: known };
            let want = if known {
                format!("{year:04}-{month:02}-{day:02}")
            } else {
                format!("{year:02}-{month:02}-{day:02}")
            };
            assert_eq!(d.to_string(), want);
        }
    }

    #[test]
    fn century_window_is_nearest_to_reference() {
        let d = NmeaDate::new_two_digit(20, 3, 18).unwrap();
        assert_eq!(d.resolve_century(2026).unwrap().year, 2020);
        assert_eq!(d.resolve_century(1990).unwrap().year, 2020);
        assert_eq!(d.resolve_century(1969).unwrap().year, 1920);
        let d = NmeaDate::new_two_digit(99, 12, 31).unwrap();
        assert_eq!(d.resolve_century(2026).unwrap().year, 1999);
        assert_eq!(d.resolve_century(2050).unwrap().year, 2099);
        // 29 Feb 00: 2000 is a leap year, 1900 and 2100 are not.
        let d = NmeaDate::new_two_digit(0, 2, 29).unwrap();
        assert_eq!(d.resolve_century(2026).unwrap().year, 2000);
        assert!(d.resolve_century(2120).is_none());
        assert!(NmeaDate::new_two_digit(1, 2, 29).is_err());
    }

    #[test]
    fn unix_days_by_hand() {
        // 2020-03-18: 18 339 days after 1970-01-01 (date -d 2020-03-18 +%s / 86400).
        assert_eq!(NmeaDate::new(2020, 3, 18).unwrap().days_since_unix_epoch(), Some(18_339));
        assert_eq!(NmeaDate::new(1970, 1, 1).unwrap().days_since_unix_epoch(), Some(0));
        assert_eq!(NmeaDate::new(2000, 3, 1).unwrap().days_since_unix_epoch(), Some(11_017));
    }

    #[test]
    fn tod_round_trip_and_format() {
        let t = UtcTime::new(13, 28, 19, 600_000_000).unwrap();
        assert_eq!(t.to_string(), "13:28:19.600");
        assert_eq!(UtcTime::from_tod_ns(t.tod_ns()), Some(t));
        let leap = UtcTime::new(23, 59, 60, 5).unwrap();
        assert_eq!(UtcTime::from_tod_ns(leap.tod_ns()), Some(leap));
        assert_eq!(leap.to_string(), "23:59:60.000");
    }
}
