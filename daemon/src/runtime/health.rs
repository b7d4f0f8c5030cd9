//! Per-device counters and the once-a-second `HEALTH` / `CLOCK` reports (and systemd's
//! `STATUS=` line, which is `HEALTH`'s summary).

use podd_core::clock::HostNs;
use std::collections::BTreeMap;

use super::timing::{LatencyWindow, SyncMonitor};
use crate::service::config::DeviceId;
use crate::service::gpsd_json::{Clock, ClockSource, DeviceHealth, Health, iso8601_utc};
use podd_core::clock::SyncState;
use podd_core::fusion::engine::{Engine, ExposureEo};
use protocols::time::LeapSeconds;

/// A part of a device that must deliver on its own (an encoder node or the trigger board on
/// the gimbal bus): the device is not ok while one of them is silent.
#[derive(Debug, Clone)]
pub struct Part {
    /// Host time of its last useful message (CLOCK_MONOTONIC ns).
    pub last_ns: Option<i64>,
    /// Silent for longer than this: not delivering, ns.
    pub stale_after_ns: i64,
}

/// Counters of one device.
#[derive(Debug, Clone)]
pub struct DeviceCounters {
    /// Open (serial connected, CAN up, pulse input opened).
    pub up: bool,
    /// Raw events (serial reads, CAN frames, edges) since start.
    pub events: u64,
    /// Valid, useful messages since start: decoded POS logs, checksum-valid NMEA sentences,
    /// encoder positions and trigger-board reports, PPS edges in their role.
    pub useful: u64,
    /// Useful messages at the last report (for the rate).
    useful_at_report: u64,
    /// Useful messages per second over the last report interval, Hz.
    pub rate_hz: f64,
    /// Host time of the last useful message (CLOCK_MONOTONIC ns).
    pub last_useful_ns: Option<i64>,
    /// No useful message for longer than this: the device is not delivering, ns.
    pub stale_after_ns: i64,
    /// Parts that must each deliver (by name, e.g. `azimuth encoder`).
    pub parts: BTreeMap<&'static str, Part>,
    /// Disconnects, bus errors, open failures, decode and checksum errors.
    pub errors: u64,
    /// Times the device was (re)opened.
    pub opens: u64,
    /// Last error text.
    pub last_error: Option<String>,
    /// Delay from the data's own time to the loop handling it ([`super::timing`]).
    pub latency: LatencyWindow,
    /// SYNC regularity (the gimbal bus, when a SYNC period is configured).
    pub sync: Option<SyncMonitor>,
}

/// How long this device may stay silent before HEALTH calls it down: 3 s for a 1 Hz GNSS
/// receiver, 2.5 s for a PPS input (2.5 periods), 1 s for the POS and the gimbal bus (≥ 50 Hz
/// streams) and the zoom camera (the daemon raises it to five poll periods for a slow poll).
pub fn stale_after_ns(id: &DeviceId) -> i64 {
    match id {
        DeviceId::Gnss => 3_000_000_000,
        DeviceId::Pps(_) | DeviceId::Gpio(..) => 2_500_000_000,
        DeviceId::Pos | DeviceId::Can | DeviceId::Camera => 1_000_000_000,
    }
}

impl DeviceCounters {
    fn new(id: &DeviceId) -> Self {
        DeviceCounters {
            up: false,
            events: 0,
            useful: 0,
            useful_at_report: 0,
            rate_hz: 0.0,
            last_useful_ns: None,
            stale_after_ns: stale_after_ns(id),
            parts: BTreeMap::new(),
            errors: 0,
            opens: 0,
            last_error: None,
            latency: LatencyWindow::default(),
            sync: None,
        }
    }

    /// One useful message at host time `host_ns`.
    pub fn useful_at(&mut self, host_ns: i64) {
        self.useful += 1;
        self.last_useful_ns = Some(self.last_useful_ns.map_or(host_ns, |t| t.max(host_ns)));
    }

    /// A part's useful message at `host_ns` (unknown parts are ignored).
    pub fn part_at(&mut self, part: &str, host_ns: i64) {
        if let Some(p) = self.parts.get_mut(part) {
            p.last_ns = Some(p.last_ns.map_or(host_ns, |t| t.max(host_ns)));
        }
    }

    /// Whether the device delivers at `now_ns`, and if not, why: open, a useful message within
    /// its staleness bound, and every part too.
    pub fn verdict(&self, now_ns: i64) -> (bool, Option<String>) {
        let age_s = |t: i64| (now_ns - t) as f64 * 1e-9;
        if !self.up {
            return (false, Some(self.last_error.clone().unwrap_or_else(|| "not open".into())));
        }
        match self.last_useful_ns {
            None => return (false, Some("no valid message yet".into())),
            Some(t) if now_ns - t > self.stale_after_ns => {
                return (false, Some(format!("no valid message for {:.1} s", age_s(t))));
            }
            _ => {}
        }
        for (name, p) in &self.parts {
            match p.last_ns {
                None => return (false, Some(format!("{name} silent"))),
                Some(t) if now_ns - t > p.stale_after_ns => {
                    return (false, Some(format!("{name} silent for {:.1} s", age_s(t))));
                }
                _ => {}
            }
        }
        (true, None)
    }
}

/// Counters of every device.
#[derive(Debug, Clone, Default)]
pub struct HealthTracker {
    /// Per device, in [`DeviceId`] order (POS, GNSS, CAN, PPS inputs, GPIO lines).
    pub devices: BTreeMap<DeviceId, DeviceCounters>,
    /// EOs produced.
    pub eos: u64,
    /// Degraded EOs.
    pub degraded: u64,
    /// Degraded EOs per reason.
    pub degraded_reasons: BTreeMap<&'static str, u64>,
    /// Host time the last EO was produced.
    pub last_eo_ns: Option<i64>,
    last_report_ns: Option<i64>,
}

/// EOs stopped for longer than this after they had been flowing: HEALTH says so (2 s: four
/// periods of a 2 Hz camera, fifty of a 25 Hz one).
pub const EO_STALE_NS: i64 = 2_000_000_000;

impl HealthTracker {
    /// The counters of `id` (created on first use).
    pub fn device(&mut self, id: &DeviceId) -> &mut DeviceCounters {
        self.devices.entry(id.clone()).or_insert_with(|| DeviceCounters::new(id))
    }

    /// Counts one EO (and, when degraded, its reasons), produced at host time `now_ns`.
    pub fn on_eo(&mut self, eo: &ExposureEo, now_ns: i64) {
        self.eos += 1;
        self.last_eo_ns = Some(now_ns);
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
                d.rate_hz = (d.useful - d.useful_at_report) as f64 / dt;
            }
            d.useful_at_report = d.useful;
            d.latency.roll();
            if let Some(m) = &mut d.sync {
                m.roll();
            }
        }
        self.last_report_ns = Some(now_ns);
    }

    /// The `HEALTH` report. `extra_errors` adds per-device error counts kept elsewhere (POS
    /// CRC failures); `path` names each device's `DEVICES` path.
    pub fn report(
        &self,
        engine: &Engine,
        now_ns: i64,
        clients: u64,
        dropped: u64,
        extra_errors: &BTreeMap<DeviceId, u64>,
        path: impl Fn(&DeviceId) -> Option<String>,
    ) -> Health {
        let devices: Vec<DeviceHealth> = self
            .devices
            .iter()
            .map(|(id, d)| {
                let (ok, reason) = d.verdict(now_ns);
                DeviceHealth {
                    name: id.to_string(),
                    path: path(id),
                    ok,
                    rate_hz: (d.rate_hz * 10.0).round() / 10.0,
                    errors: d.errors + extra_errors.get(id).copied().unwrap_or(0),
                    reason,
                    latency: d.latency.last(),
                    sync: d.sync.as_ref().and_then(SyncMonitor::last),
                    camera: None,
                }
            })
            .collect();
        let mut parts: Vec<String> = devices
            .iter()
            .map(|d| match &d.reason {
                None => format!("{} ok {:.0}/s", d.name, d.rate_hz),
                Some(r) => format!("{} DOWN ({r})", d.name),
            })
            .collect();
        let why: Vec<String> =
            self.degraded_reasons.iter().map(|(r, n)| format!("{r} {n}")).collect();
        parts.push(if why.is_empty() {
            format!("eo {} ({} degraded)", self.eos, self.degraded)
        } else {
            format!("eo {} ({} degraded: {})", self.eos, self.degraded, why.join(", "))
        });
        if let Some(t) = self.last_eo_ns.filter(|t| now_ns - t > EO_STALE_NS) {
            parts.push(format!("NO EO for {:.1} s", (now_ns - t) as f64 * 1e-9));
        }
        if engine.pos_time_holding(HostNs(now_ns)) {
            parts.push("POS TIME JUMP (EOs degraded)".into());
        }
        let state = engine.host_clock().state(HostNs(now_ns));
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
            klv: None,
            recording: None,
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
/// clock against GPS-derived UTC. `leap` is the leap-second count in use and where it came from.
pub fn clock_report(engine: &Engine, now_ns: i64, now_unix_ns: i64, leap: LeapSeconds) -> Clock {
    let leap_s = leap.seconds();
    let est = engine.host_to_gps(HostNs(now_ns));
    let host = engine.host_clock();
    let mut sources = vec![ClockSource {
        name: "host".into(),
        state: host.state(HostNs(now_ns)),
        offset_ns: est.map(|e| now_ns - e.gps_ns.ns()),
        freq_ppb: host.pps().drift().map(|d| d * 1e9),
        sigma_ns: est.map(|e| e.sigma_ns),
    }];
    if let Some(grid) = host.sync_grid() {
        let g = grid.to_gps(now_ns);
        sources.push(ClockSource {
            name: "sync_grid".into(),
            state: g.map_or(SyncState::Unsynced, |e| e.state),
            offset_ns: g.map(|e| now_ns - e.gps_ns.ns()),
            freq_ppb: None,
            sigma_ns: g.map(|e| e.sigma_ns),
        });
    }
    let board = engine.board_clock();
    sources.push(ClockSource {
        name: "trigger_board".into(),
        state: if board.drift().is_some() { SyncState::Locked } else { SyncState::Unsynced },
        offset_ns: None,
        freq_ppb: board.drift().map(|d| d * 1e9),
        sigma_ns: None,
    });
    if let (Some(e), Some(leap)) = (est, leap_s) {
        let utc_unix_ns = protocols::time::gps_to_unix_ns(e.gps_ns.ns(), leap);
        sources.push(ClockSource {
            name: "system".into(),
            state: e.state,
            offset_ns: Some(now_unix_ns - utc_unix_ns),
            freq_ppb: None,
            sigma_ns: Some(e.sigma_ns),
        });
    }
    Clock {
        time: est.zip(leap_s).map(|(e, l)| iso8601_utc(e.gps_ns.ns(), l)),
        leapseconds: leap_s,
        leapsource: match leap {
            LeapSeconds::Unknown => None,
            LeapSeconds::Configured(_) => Some("configured".into()),
            LeapSeconds::FromDevice(_) => Some("device".into()),
        },
        sources,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn raw_bytes_without_a_valid_message_are_not_ok() {
        // Random bytes on the POS port: reads arrive, nothing decodes.
        let mut h = HealthTracker::default();
        let d = h.device(&DeviceId::Pos);
        d.up = true;
        d.events = 716;
        assert_eq!(d.verdict(5 * S), (false, Some("no valid message yet".into())));
        d.useful_at(4 * S);
        assert_eq!(d.verdict(4 * S + S / 2), (true, None));
        // Then the logs stop (garbage only): down after 1 s.
        assert_eq!(d.verdict(5 * S), (true, None));
        let (ok, why) = d.verdict(6 * S + 1);
        assert!(!ok && why.as_deref() == Some("no valid message for 2.0 s"), "{why:?}");
    }

    #[test]
    fn a_one_hertz_receiver_never_flaps() {
        // A 1 Hz GNSS with 0.3 s of read jitter, reported at any phase: always ok.
        let mut h = HealthTracker::default();
        let d = h.device(&DeviceId::Gnss);
        d.up = true;
        for k in 0..40i64 {
            let sentence_at = k * S + (k % 3) * 300_000_000;
            d.useful_at(sentence_at);
            for phase in [0, 250, 500, 750] {
                let now = sentence_at + phase * 1_000_000;
                assert_eq!(d.verdict(now), (true, None), "k {k} phase {phase} ms");
            }
        }
    }

    #[test]
    fn a_silent_encoder_takes_the_bus_down_by_name() {
        let mut h = HealthTracker::default();
        let d = h.device(&DeviceId::Can);
        d.up = true;
        for (name, stale) in [("azimuth encoder", S), ("elevation encoder", S)] {
            d.parts.insert(name, Part { last_ns: None, stale_after_ns: stale });
        }
        let mut t = 0;
        while t < 10 * S {
            d.useful_at(t);
            d.part_at("elevation encoder", t);
            if t < 7 * S {
                d.part_at("azimuth encoder", t);
            }
            t += 5_000_000;
        }
        let (ok, why) = d.verdict(10 * S);
        assert!(!ok, "the bus still carries elevation frames, but azimuth is silent");
        assert_eq!(why.as_deref(), Some("azimuth encoder silent for 3.0 s"));
    }

    /// Devices are keyed by their id: a PPS input gets a PPS input's staleness (2.5 s, not the
    /// POS's 1 s) from its kind, not from its name's spelling, and HEALTH shows its name and
    /// its `DEVICES` path in id order.
    #[test]
    fn devices_are_keyed_by_id_and_reported_by_name_in_id_order() {
        let mut h = HealthTracker::default();
        let pps = DeviceId::Pps("/dev/pps1".into());
        for id in [pps.clone(), DeviceId::Can, DeviceId::Pos] {
            let d = h.device(&id);
            d.up = true;
            d.useful_at(S);
        }
        assert_eq!(h.device(&pps).verdict(S + 2 * S), (true, None));
        assert!(!h.device(&DeviceId::Pos).verdict(S + 2 * S).0);
        let engine = podd_core::fusion::engine::Engine::new(test_engine_config()).unwrap();
        let extra = BTreeMap::from([(DeviceId::Pos, 3)]);
        let r = h.report(&engine, S, 0, 0, &extra, |id| match id {
            DeviceId::Pps(p) => Some(p.display().to_string()),
            _ => None,
        });
        let names: Vec<_> = r.devices.iter().map(|d| d.name.as_str()).collect();
        assert_eq!(names, ["pos", "can", "pps:/dev/pps1"]);
        assert_eq!(r.devices[2].path.as_deref(), Some("/dev/pps1"));
        assert_eq!(r.devices[0].errors, 3);
    }

    #[test]
    fn eos_that_stop_are_said_in_the_status() {
        let h = HealthTracker { last_eo_ns: Some(S), eos: 10, ..Default::default() };
        let engine = podd_core::fusion::engine::Engine::new(test_engine_config()).unwrap();
        let r = h.report(&engine, S + EO_STALE_NS / 2, 0, 0, &BTreeMap::new(), |_| None);
        assert!(!r.status.contains("NO EO"), "{}", r.status);
        let r = h.report(&engine, 5 * S, 0, 0, &BTreeMap::new(), |_| None);
        assert!(r.status.contains("NO EO for 4.0 s"), "{}", r.status);
    }

    fn test_engine_config() -> podd_core::fusion::engine::EngineConfig {
        let c = crate::service::config::parse(
            include_str!("../../podd.example.toml"),
            "podd.example.toml",
        )
        .unwrap();
        c.engine_config()
    }

    #[test]
    fn gps_epoch_maps_to_its_unix_time() {
        // 1980-01-06T00:00:00Z is Unix 315 964 800 s (no leap seconds yet then).
        assert_eq!(protocols::time::gps_to_unix_ns(0, 0), 315_964_800_000_000_000);
        // 18 leap seconds later GPS is ahead of UTC by 18 s.
        assert_eq!(protocols::time::gps_to_unix_ns(18_000_000_000, 18), 315_964_800_000_000_000);
    }

    #[test]
    fn the_clock_report_says_where_the_leap_seconds_came_from() {
        let engine = podd_core::fusion::engine::Engine::new(test_engine_config()).unwrap();
        let json = |leap| serde_json::to_value(clock_report(&engine, S, 0, leap)).unwrap();
        let c = json(LeapSeconds::Unknown);
        assert!(c.get("leapseconds").is_none() && c.get("leapsource").is_none(), "{c}");
        let c = json(LeapSeconds::Configured(18));
        assert_eq!(
            (c["leapseconds"].as_i64(), c["leapsource"].as_str()),
            (Some(18), Some("configured"))
        );
        let mut leap = LeapSeconds::Configured(17);
        leap.learn_from_device(18);
        let c = json(leap);
        assert_eq!(
            (c["leapseconds"].as_i64(), c["leapsource"].as_str()),
            (Some(18), Some("device"))
        );
    }
}
