//! Per-device counters and the once-a-second `HEALTH` / `CLOCK` reports (and systemd's
//! `STATUS=` line, which is `HEALTH`'s summary).

use std::collections::BTreeMap;

use crate::service::gpsd_json::{Clock, ClockSource, DeviceHealth, Health, iso8601_utc};
use podd_core::clock::SyncState;
use podd_core::fusion::engine::{Engine, ExposureEo};

/// Counters of one device.
#[derive(Debug, Clone, Default)]
pub struct DeviceCounters {
    /// Open and delivering (serial connected, CAN up, pulse input opened).
    pub up: bool,
    /// Events (serial reads, CAN frames, edges) since start.
    pub events: u64,
    /// Events at the last report (for the rate).
    events_at_report: u64,
    /// Rate over the last report interval, Hz.
    pub rate_hz: f64,
    /// Disconnects, bus errors, open failures, decode errors.
    pub errors: u64,
    /// Times the device was (re)opened.
    pub opens: u64,
    /// Last error text.
    pub last_error: Option<String>,
}

/// Counters of every device, by name.
#[derive(Debug, Clone, Default)]
pub struct HealthTracker {
    /// Per device.
    pub devices: BTreeMap<String, DeviceCounters>,
    /// EOs produced.
    pub eos: u64,
    /// Degraded EOs.
    pub degraded: u64,
    /// Degraded EOs per reason.
    pub degraded_reasons: BTreeMap<&'static str, u64>,
    last_report_ns: Option<i64>,
}

impl HealthTracker {
    /// The counters of `name` (created on first use).
    pub fn device(&mut self, name: &str) -> &mut DeviceCounters {
        self.devices.entry(name.to_string()).or_default()
    }

    /// Counts one EO (and, when degraded, its reasons).
    pub fn on_eo(&mut self, eo: &ExposureEo) {
        self.eos += 1;
        if eo.flags.degraded {
            self.degraded += 1;
            for r in eo.flags.reasons.names() {
                *self.degraded_reasons.entry(r).or_default() += 1;
            }
        }
    }

    /// Updates the rates at host time `now_ns` (call about once a second).
    pub fn update_rates(&mut self, now_ns: i64) {
        let dt = self.last_report_ns.map(|t| (now_ns - t) as f64 * 1e-9);
        for d in self.devices.values_mut() {
            if let Some(dt) = dt.filter(|&dt| dt > 0.0) {
                d.rate_hz = (d.events - d.events_at_report) as f64 / dt;
            }
            d.events_at_report = d.events;
        }
        self.last_report_ns = Some(now_ns);
    }

    /// The `HEALTH` report. `extra_errors` adds per-device error counts kept elsewhere (POS
    /// CRC failures).
    pub fn report(
        &self,
        engine: &Engine,
        now_ns: i64,
        clients: u64,
        dropped: u64,
        extra_errors: &BTreeMap<String, u64>,
    ) -> Health {
        let devices: Vec<DeviceHealth> = self
            .devices
            .iter()
            .map(|(name, d)| DeviceHealth {
                name: name.clone(),
                path: None,
                ok: d.up && d.rate_hz > 0.0,
                rate_hz: (d.rate_hz * 10.0).round() / 10.0,
                errors: d.errors + extra_errors.get(name).copied().unwrap_or(0),
            })
            .collect();
        let mut parts: Vec<String> = devices
            .iter()
            .map(|d| format!("{} {} {:.0}/s", d.name, if d.ok { "ok" } else { "DOWN" }, d.rate_hz))
            .collect();
        let why: Vec<String> =
            self.degraded_reasons.iter().map(|(r, n)| format!("{r} {n}")).collect();
        parts.push(if why.is_empty() {
            format!("eo {} ({} degraded)", self.eos, self.degraded)
        } else {
            format!("eo {} ({} degraded: {})", self.eos, self.degraded, why.join(", "))
        });
        let state = engine.host_clock().state(now_ns);
        parts.push(format!("clock {}", sync_name(state)));
        parts.push(format!("clients {clients} (dropped {dropped})"));
        Health {
            status: parts.join(", "),
            devices,
            eos: self.eos,
            degraded: self.degraded,
            degraded_reasons: self
                .degraded_reasons
                .iter()
                .map(|(r, n)| ((*r).to_string(), *n))
                .collect(),
            clients,
            dropped,
        }
    }
}

fn sync_name(s: SyncState) -> &'static str {
    match s {
        SyncState::Unsynced => "unsynced",
        SyncState::Coarse => "coarse",
        SyncState::Holdover => "holdover",
        SyncState::Locked => "locked",
    }
}

/// The `CLOCK` report at host time `now_ns` (CLOCK_MONOTONIC) / `now_unix_ns`
/// (CLOCK_REALTIME, taken at the same instant): the host clock model (state, host − GPS
/// offset, drift, σ), the trigger board's clock (drift once disciplined) and the system
/// clock against GPS-derived UTC.
pub fn clock_report(engine: &Engine, now_ns: i64, now_unix_ns: i64, leap_s: Option<i32>) -> Clock {
    let est = engine.host_to_gps(now_ns);
    let host = engine.host_clock();
    let mut sources = vec![ClockSource {
        name: "host".into(),
        state: host.state(now_ns),
        offset_ns: est.map(|e| now_ns - e.gps_ns),
        freq_ppb: host.pps().drift().map(|d| d * 1e9),
        sigma_ns: est.map(|e| e.sigma_ns),
    }];
    let board = engine.board_clock();
    sources.push(ClockSource {
        name: "trigger_board".into(),
        state: if board.drift().is_some() { SyncState::Locked } else { SyncState::Unsynced },
        offset_ns: None,
        freq_ppb: board.drift().map(|d| d * 1e9),
        sigma_ns: None,
    });
    if let (Some(e), Some(leap)) = (est, leap_s) {
        let utc_unix_ns = gps_to_unix_ns(e.gps_ns, leap);
        sources.push(ClockSource {
            name: "system".into(),
            state: e.state,
            offset_ns: Some(now_unix_ns - utc_unix_ns),
            freq_ppb: None,
            sigma_ns: Some(e.sigma_ns),
        });
    }
    Clock {
        time: est.zip(leap_s).map(|(e, l)| iso8601_utc(e.gps_ns, l)),
        leapseconds: leap_s,
        sources,
    }
}

/// GPS time → Unix time (UTC), ns.
pub fn gps_to_unix_ns(gps_ns: i64, leap_s: i32) -> i64 {
    use podd_core::clock::gps_time::{GPS_EPOCH_UNIX_DAYS, NS_PER_DAY, NS_PER_S};
    gps_ns - i64::from(leap_s) * NS_PER_S + GPS_EPOCH_UNIX_DAYS * NS_PER_DAY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gps_epoch_maps_to_its_unix_time() {
        // 1980-01-06T00:00:00Z is Unix 315 964 800 s (no leap seconds yet then).
        assert_eq!(gps_to_unix_ns(0, 0), 315_964_800_000_000_000);
        // 18 leap seconds later GPS is ahead of UTC by 18 s.
        assert_eq!(gps_to_unix_ns(18_000_000_000, 18), 315_964_800_000_000_000);
    }
}
