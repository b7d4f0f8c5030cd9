//! GPS time ⇄ UTC calendar, leap seconds, week rollover and two-digit years: the one owner of
//! the calendar for every crate (podd's clocks and outputs, the codecs, podsim's devices).
//!
//! GPS time is the fusion timebase: `i64` nanoseconds since 1980-01-06T00:00:00 (GPS). UTC lags
//! GPS by the leap-second count (18 s since 2017). That count is learned from a device (NovAtel
//! TIME log's `utc_offset`, which is `-leap`) or configured; [`LeapSeconds`] remembers which, and
//! nothing here ever assumes a value silently.
//!
//! Instants carry their clock in their type: [`GpsNs`], [`HostNs`] (`CLOCK_MONOTONIC`) and
//! [`BoardNs`] (the trigger board's counter). Subtracting two instants of one clock gives a
//! duration in plain `i64` ns; two clocks never mix without a clock model in between.

/// Nanoseconds per second.
pub const NS_PER_S: i64 = 1_000_000_000;
/// Nanoseconds per day.
pub const NS_PER_DAY: i64 = 86_400 * NS_PER_S;
/// Nanoseconds per GPS week.
pub const NS_PER_WEEK: i64 = 7 * NS_PER_DAY;
/// Days from 1970-01-01 (Unix epoch) to 1980-01-06 (GPS epoch).
pub const GPS_EPOCH_UNIX_DAYS: i64 = 3657;
/// Unix time of the GPS epoch (1980-01-06T00:00:00Z), s.
pub const GPS_EPOCH_UNIX_S: i64 = GPS_EPOCH_UNIX_DAYS * 86_400;

/// Defines an instant newtype on one named clock: `i64` ns, ordered, with the arithmetic an
/// instant has (instant − instant = duration ns; instant ± duration ns = instant) and none that
/// would mix two clocks. A duration stays a plain `i64` with `_ns` in its name. There is no
/// `Display`: a caller prints `.ns()` (or `{:?}`), so no typed instant slips into a CSV column,
/// a log line another program parses, or a report in a new format.
macro_rules! instant_ns {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(
            Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default,
            serde::Serialize, serde::Deserialize,
        )]
        #[serde(transparent)]
        #[repr(transparent)]
        pub struct $name(pub i64);

        impl $name {
            /// The instant as `i64` ns on its clock (for arithmetic with other crates' raw
            /// times and for printing).
            pub const fn ns(self) -> i64 {
                self.0
            }
        }

        impl core::ops::Sub for $name {
            type Output = i64;
            /// The duration from `rhs` to `self`, ns.
            fn sub(self, rhs: $name) -> i64 {
                self.0 - rhs.0
            }
        }

        impl core::ops::Add<i64> for $name {
            type Output = $name;
            /// The instant `rhs` ns later.
            fn add(self, rhs: i64) -> $name {
                $name(self.0 + rhs)
            }
        }

        impl core::ops::Sub<i64> for $name {
            type Output = $name;
            /// The instant `rhs` ns earlier.
            fn sub(self, rhs: i64) -> $name {
                $name(self.0 - rhs)
            }
        }

        impl core::ops::AddAssign<i64> for $name {
            fn add_assign(&mut self, rhs: i64) {
                self.0 += rhs;
            }
        }

        impl core::ops::SubAssign<i64> for $name {
            fn sub_assign(&mut self, rhs: i64) {
                self.0 -= rhs;
            }
        }

    };
}

instant_ns!(
    /// An instant on GPS time: ns since 1980-01-06T00:00:00 GPS (the fusion timebase).
    GpsNs
);
instant_ns!(
    /// An instant on the host's `CLOCK_MONOTONIC`, ns (the drivers' read and wire stamps).
    HostNs
);
instant_ns!(
    /// An instant on the trigger board's free-running µs counter, unwrapped, in ns.
    BoardNs
);

/// Where the leap-second count came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "source", content = "seconds")]
pub enum LeapSeconds {
    /// Not known yet: UTC-only sources (NMEA) cannot be put on GPS time.
    Unknown,
    /// From the configuration file.
    Configured(i32),
    /// Reported by a device (NovAtel TIME log).
    FromDevice(i32),
}

impl LeapSeconds {
    /// The count, if known.
    pub fn seconds(self) -> Option<i32> {
        match self {
            LeapSeconds::Unknown => None,
            LeapSeconds::Configured(s) | LeapSeconds::FromDevice(s) => Some(s),
        }
    }

    /// Take a device report; a device value always wins over a configured one.
    pub fn learn_from_device(&mut self, seconds: i32) {
        *self = LeapSeconds::FromDevice(seconds);
    }
}

/// UTC dates (year, month; day 1, 00:00:00 UTC) from which GPS − UTC grew by one second, with
/// the count from then on (IERS Bulletin C; none announced after 2017-01-01 as of 2026).
const LEAP_SECOND_STEPS: [(i32, u32, i32); 18] = [
    (1981, 7, 1),
    (1982, 7, 2),
    (1983, 7, 3),
    (1985, 7, 4),
    (1988, 1, 5),
    (1990, 1, 6),
    (1991, 1, 7),
    (1992, 7, 8),
    (1993, 7, 9),
    (1994, 7, 10),
    (1996, 1, 11),
    (1997, 7, 12),
    (1999, 1, 13),
    (2006, 1, 14),
    (2009, 1, 15),
    (2012, 7, 16),
    (2015, 7, 17),
    (2017, 1, 18),
];

/// GPS − UTC at GPS time `gps_ns` from the built-in table of past leap seconds. Only for
/// labelling where a device or the configuration has not said yet (a viewer's timestamp): a
/// leap second announced after this table was written makes it one second wrong, so fusion
/// never uses it — it uses [`LeapSeconds`].
pub fn tabulated_leap_seconds(gps_ns: i64) -> i32 {
    let mut leap = 0;
    for &(year, month, count) in &LEAP_SECOND_STEPS {
        // The step's instant on GPS time (the count in force just after it).
        if gps_ns >= utc_to_gps_ns(year, month, 1, 0, count) {
            leap = count;
        }
    }
    leap
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's `days_from_civil`).
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Inverse of [`days_from_civil`]: (year, month, day).
pub fn civil_from_days(days: i64) -> (i32, u32, u32) {
    let z = days + 719_468;
    let era = if z >= 0 { z } else { z - 146_096 } / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    ((y + i64::from(m <= 2)) as i32, m, d)
}

/// GPS ns of a UTC date and time of day. `tod_ns` may reach into `[86400 s, 86401 s)` for a
/// positive leap second (`23:59:60.x`), which then lands one second after 23:59:59.x as it must.
pub fn utc_to_gps_ns(year: i32, month: u32, day: u32, tod_ns: i64, leap_s: i32) -> i64 {
    let days = days_from_civil(year, month, day) - GPS_EPOCH_UNIX_DAYS;
    days * NS_PER_DAY + tod_ns + i64::from(leap_s) * NS_PER_S
}

/// UTC (days since 1970-01-01, time-of-day ns) of a GPS time.
pub fn gps_to_utc(gps_ns: i64, leap_s: i32) -> (i64, i64) {
    let utc = gps_ns - i64::from(leap_s) * NS_PER_S + GPS_EPOCH_UNIX_DAYS * NS_PER_DAY;
    (utc.div_euclid(NS_PER_DAY), utc.rem_euclid(NS_PER_DAY))
}

/// Unix time (UTC, ns since 1970-01-01, leap seconds not counted) of a GPS time, with
/// `leap_s` = GPS − UTC.
pub fn gps_to_unix_ns(gps_ns: i64, leap_s: i32) -> i64 {
    gps_ns - i64::from(leap_s) * NS_PER_S + GPS_EPOCH_UNIX_DAYS * NS_PER_DAY
}

/// GPS time of a Unix time (UTC ns), with `leap_s` = GPS − UTC: the inverse of
/// [`gps_to_unix_ns`].
pub fn unix_to_gps_ns(unix_ns: i64, leap_s: i32) -> i64 {
    unix_ns + i64::from(leap_s) * NS_PER_S - GPS_EPOCH_UNIX_DAYS * NS_PER_DAY
}

/// GPS week and ns into the week (the week in full, never modulo 1024).
pub fn week_and_tow_ns(gps_ns: i64) -> (u32, i64) {
    (gps_ns.div_euclid(NS_PER_WEEK) as u32, gps_ns.rem_euclid(NS_PER_WEEK))
}

/// GPS ns from week and ns-of-week.
pub fn gps_ns_from_week(week: u32, tow_ns: i64) -> i64 {
    i64::from(week) * NS_PER_WEEK + tow_ns
}

/// Full GPS week from a week number transmitted modulo 1024 (legacy receivers), choosing the
/// rollover epoch that puts it nearest to `reference_gps_ns` (e.g. the host's build date or a
/// previous fix).
pub fn resolve_week_rollover(week_mod_1024: u16, reference_gps_ns: i64) -> u32 {
    let ref_week = reference_gps_ns.div_euclid(NS_PER_WEEK);
    let w = i64::from(week_mod_1024 % 1024);
    let base = ref_week - ref_week.rem_euclid(1024);
    let best = [base - 1024 + w, base + w, base + 1024 + w]
        .into_iter()
        .filter(|c| *c >= 0)
        .min_by_key(|c| (c - ref_week).abs())
        .unwrap_or(w);
    best as u32
}

/// Four-digit year from a two-digit NMEA year, choosing the century that puts it within 50 years
/// of `reference_year`.
pub fn resolve_two_digit_year(yy: u32, reference_year: i32) -> i32 {
    let yy = (yy % 100) as i32;
    let century = reference_year - reference_year.rem_euclid(100);
    [century - 100 + yy, century + yy, century + 100 + yy]
        .into_iter()
        .min_by_key(|y| (y - reference_year).abs())
        .unwrap_or(century + yy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_round_trip_and_epochs() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(GPS_EPOCH_UNIX_S, 315_964_800);
        let g = utc_to_gps_ns(2026, 12, 24, 3_600 * NS_PER_S + 7, 18);
        assert_eq!(unix_to_gps_ns(gps_to_unix_ns(g, 18), 18), g);
        // 2026-12-24T01:00:00.000000007Z is Unix 1 798 074 000 s + 7 ns.
        assert_eq!(gps_to_unix_ns(g, 18), 1_798_074_000 * NS_PER_S + 7);
        assert_eq!(week_and_tow_ns(gps_ns_from_week(2450, 5)), (2450, 5));
        assert_eq!(days_from_civil(1980, 1, 6), GPS_EPOCH_UNIX_DAYS);
        for d in [-1_000_000, -1, 0, 1, 3657, 20_000, 2_000_000] {
            let (y, m, dd) = civil_from_days(d);
            assert_eq!(days_from_civil(y, m, dd), d);
        }
        assert_eq!(civil_from_days(days_from_civil(2000, 2, 29)), (2000, 2, 29));
    }

    #[test]
    fn known_gps_weeks() {
        // GPS week 2048 began 2019-04-07 (the second rollover); 1024 began 1999-08-22.
        assert_eq!(utc_to_gps_ns(2019, 4, 7, 0, 0), 2048 * NS_PER_WEEK);
        assert_eq!(utc_to_gps_ns(1999, 8, 22, 0, 0), 1024 * NS_PER_WEEK);
        // 2017-01-01T00:00:00 UTC with 18 leap seconds = GPS week 1930, TOW 18 s
        // (the leap second of 2016-12-31 had just been inserted).
        let g = utc_to_gps_ns(2017, 1, 1, 0, 18);
        assert_eq!(g / NS_PER_WEEK, 1930);
        assert_eq!(g % NS_PER_WEEK, 18 * NS_PER_S);
    }

    #[test]
    fn tabulated_leap_seconds_follow_the_bulletin() {
        let at = |y, m, d, tod_s: i64, leap| utc_to_gps_ns(y, m, d, tod_s * NS_PER_S, leap);
        assert_eq!(tabulated_leap_seconds(0), 0);
        assert_eq!(tabulated_leap_seconds(at(1981, 6, 30, 86_399, 0)), 0);
        assert_eq!(tabulated_leap_seconds(at(1981, 7, 1, 0, 1)), 1);
        assert_eq!(tabulated_leap_seconds(at(2016, 12, 31, 86_399, 17)), 17);
        // 2016-12-31T23:59:60 UTC is GPS 1167264017 s: still 17 until its end.
        assert_eq!(tabulated_leap_seconds(1_167_264_017 * NS_PER_S), 17);
        assert_eq!(tabulated_leap_seconds(1_167_264_018 * NS_PER_S), 18);
        assert_eq!(tabulated_leap_seconds(at(2026, 12, 23, 0, 18)), 18);
    }

    #[test]
    fn leap_second_is_one_second_long() {
        // 2016-12-31T23:59:60.5 (leap count 17 still) sits between :59.5 (17) and 00:00:00.5 (18).
        let before = utc_to_gps_ns(2016, 12, 31, 86_399 * NS_PER_S + NS_PER_S / 2, 17);
        let leap = utc_to_gps_ns(2016, 12, 31, 86_400 * NS_PER_S + NS_PER_S / 2, 17);
        let after = utc_to_gps_ns(2017, 1, 1, NS_PER_S / 2, 18);
        assert_eq!(leap - before, NS_PER_S);
        assert_eq!(after - leap, NS_PER_S);
    }

    #[test]
    fn utc_back_and_forth() {
        let g = utc_to_gps_ns(2026, 12, 12, 12 * 3600 * NS_PER_S + 123_456_789, 18);
        let (days, tod) = gps_to_utc(g, 18);
        assert_eq!(civil_from_days(days), (2026, 12, 12));
        assert_eq!(tod, 12 * 3600 * NS_PER_S + 123_456_789);
    }

    #[test]
    fn instants_subtract_to_durations_and_shift_by_them() {
        let t = HostNs(5_000);
        assert_eq!(t + 250 - t, 250);
        assert_eq!((t - 1_000).ns(), 4_000);
        let mut g = GpsNs(NS_PER_S);
        g += 7;
        g -= 2;
        assert_eq!(g, GpsNs(NS_PER_S + 5));
        assert!(BoardNs(1) < BoardNs(2));
        assert_eq!(serde_json::to_string(&g).unwrap(), "1000000005");
    }

    #[test]
    fn week_rollover_and_years() {
        let reference = utc_to_gps_ns(2026, 12, 12, 0, 18); // week 2448
        assert_eq!(resolve_week_rollover((2448 % 1024) as u16, reference), 2448);
        assert_eq!(resolve_week_rollover(((2448 - 3) % 1024) as u16, reference), 2445);
        assert_eq!(resolve_week_rollover(((2448 + 5) % 1024) as u16, reference), 2453);
        assert_eq!(resolve_two_digit_year(26, 2026), 2026);
        assert_eq!(resolve_two_digit_year(99, 2026), 1999);
        assert_eq!(resolve_two_digit_year(70, 2026), 2070);
        assert_eq!(resolve_two_digit_year(5, 1998), 2005);
    }
}
