//! GPS time ⇄ UTC calendar conversions for the scenario's clock and the devices' UTC fields
//! (all absolute times are `i64` ns since the GPS epoch), on the calendar of
//! [`protocols::time`].
//!
//! UTC = GPS − leap seconds, with the leap-second count taken from the scenario, never assumed.

pub use protocols::time::{NS_PER_S, week_and_tow_ns};
use protocols::time::{civil_from_days, days_from_civil};

/// Nanoseconds in a GPS week.
pub const WEEK_NS: i64 = protocols::time::NS_PER_WEEK;

/// A UTC calendar instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtcTime {
    /// Year.
    pub year: i64,
    /// Month 1..=12.
    pub month: u32,
    /// Day 1..=31.
    pub day: u32,
    /// Hour.
    pub hour: u32,
    /// Minute.
    pub minute: u32,
    /// Second.
    pub second: u32,
    /// Nanoseconds within the second.
    pub nanos: u32,
}

/// Parse `YYYY-MM-DDTHH:MM:SS` (optionally with a trailing `Z`) as UTC, giving GPS ns.
pub fn parse_utc_to_gps_ns(s: &str, leap_seconds: i32) -> Option<i64> {
    let s = s.trim().trim_end_matches('Z');
    let (date, time) = s.split_once('T')?;
    let mut d = date.split('-');
    let y: i32 = d.next()?.parse().ok()?;
    let mo: u32 = d.next()?.parse().ok()?;
    let da: u32 = d.next()?.parse().ok()?;
    let mut t = time.split(':');
    let h: i64 = t.next()?.parse().ok()?;
    let mi: i64 = t.next()?.parse().ok()?;
    let se: i64 = t.next()?.parse().ok()?;
    if !(1..=12).contains(&mo) || !(1..=31).contains(&da) || h > 23 || mi > 59 || se > 59 {
        return None;
    }
    let unix = days_from_civil(y, mo, da) * 86_400 + h * 3600 + mi * 60 + se;
    Some(protocols::time::unix_to_gps_ns(unix * NS_PER_S, leap_seconds))
}

/// UTC calendar time of a GPS time.
pub fn gps_ns_to_utc(gps_ns: i64, leap_seconds: i32) -> UtcTime {
    let unix_ns = protocols::time::gps_to_unix_ns(gps_ns, leap_seconds);
    let secs = unix_ns.div_euclid(NS_PER_S);
    let nanos = unix_ns.rem_euclid(NS_PER_S) as u32;
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (year, month, day) = civil_from_days(days);
    UtcTime {
        year: i64::from(year),
        month,
        day,
        hour: (sod / 3600) as u32,
        minute: (sod % 3600 / 60) as u32,
        second: (sod % 60) as u32,
        nanos,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gps_epoch_is_zero() {
        assert_eq!(parse_utc_to_gps_ns("1980-01-06T00:00:00", 0), Some(0));
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(civil_from_days(days_from_civil(2024, 2, 29)), (2024, 2, 29));
    }

    #[test]
    fn known_week() {
        // 2017-01-01T00:00:00 UTC was GPS week 1930, day 0, with 18 leap seconds: tow 18 s.
        let g = parse_utc_to_gps_ns("2017-01-01T00:00:00Z", 18).unwrap();
        assert_eq!(week_and_tow_ns(g), (1930, 18 * NS_PER_S));
        let u = gps_ns_to_utc(g, 18);
        assert_eq!((u.year, u.month, u.day, u.hour, u.minute, u.second), (2017, 1, 1, 0, 0, 0));
    }
}
