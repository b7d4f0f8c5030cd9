//! What the fusion loop publishes besides EOs: TPV + ATT (and, for `nmea` watchers, pseudo-NMEA)
//! from the POS solutions (rate-limited), TOFF and PPS, and the chrony SOCK samples.

use crate::service::chrony::{Leap, SockSample};
use crate::service::gpsd_json::{Att, Message, TimeOffset, Tpv};
use podd_core::clock::HostNs;
use podd_core::fusion::engine::{Engine, Input, PosSample, PosSigma};
use podd_core::pipeline::DecodedLog;

use protocols::time::gps_to_unix_ns;

/// Turns decoded POS logs into TPV + ATT at most `rate_hz` times a second (of GPS time).
#[derive(Debug, Clone)]
pub struct PosPublisher {
    device: String,
    min_interval_ns: i64,
    last_gps_ns: Option<i64>,
    sigma: Option<PosSigma>,
    sigma_max_age_ns: i64,
    undulation_m: Option<f64>,
}

/// What one POS solution gives the socket.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PosOut {
    /// TPV then ATT.
    pub messages: Vec<Message>,
    /// Pseudo-NMEA sentences (each with CR LF), when asked for.
    pub sentences: Vec<String>,
}

impl PosPublisher {
    /// A publisher naming `device` in its messages; `rate_hz` 0 publishes every solution.
    /// An INSSTDEV older than `sigma_max_age_ns` is not used for the error estimates.
    pub fn new(device: &str, rate_hz: f64, sigma_max_age_ns: i64) -> Self {
        let min_interval_ns = if rate_hz > 0.0 { (1e9 / rate_hz).round() as i64 } else { 0 };
        Self {
            device: device.to_string(),
            min_interval_ns,
            last_gps_ns: None,
            sigma: None,
            sigma_max_age_ns,
            undulation_m: None,
        }
    }

    /// What to publish for one decoded log (nothing, or TPV then ATT, and the pseudo-NMEA
    /// sentences when `nmea`). The geoid separation (TPV `geoidSep`, `altMSL`; GGA altitude)
    /// is the POS's own undulation when it logs one (INSPVAX, BESTPOS), else `gnss_geoid_m`,
    /// the GNSS receiver's on the same pod (its GGA), else unknown.
    pub fn on_log(
        &mut self,
        log: &DecodedLog,
        leap_s: Option<i32>,
        gnss_geoid_m: Option<f64>,
        nmea: bool,
        out: &mut PosOut,
    ) {
        if let Some(u) = log.log.geoid_undulation_m() {
            self.undulation_m = Some(u);
        }
        let geoid = self.undulation_m.or(gnss_geoid_m);
        for i in &log.inputs {
            match i {
                Input::PosSigma(s) => self.sigma = Some(*s),
                Input::Pos { sample, .. } => self.solution(sample, leap_s, geoid, nmea, out),
                _ => {}
            }
        }
    }

    fn solution(
        &mut self,
        s: &PosSample,
        leap_s: Option<i32>,
        geoid: Option<f64>,
        nmea: bool,
        out: &mut PosOut,
    ) {
        if self
            .last_gps_ns
            .is_some_and(|t| s.gps_ns.ns() - t < self.min_interval_ns && s.gps_ns.ns() >= t)
        {
            return;
        }
        self.last_gps_ns = Some(s.gps_ns.ns());
        let sigma =
            self.sigma.as_ref().filter(|x| (s.gps_ns - x.gps_ns).abs() <= self.sigma_max_age_ns);
        out.messages.push(Message::Tpv(Tpv::from_pos(&self.device, s, leap_s, sigma, None, geoid)));
        out.messages.push(Message::Att(Att::from_pos(&self.device, s, leap_s)));
        if nmea {
            out.sentences.extend(super::nmea_out::pseudo_nmea(s, sigma, leap_s, geoid));
        }
    }
}

/// A host instant on both clocks: CLOCK_MONOTONIC and CLOCK_REALTIME read back to back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostInstant {
    /// CLOCK_MONOTONIC, ns.
    pub mono_ns: i64,
    /// CLOCK_REALTIME, ns since the Unix epoch.
    pub unix_ns: i64,
}

impl HostInstant {
    /// Now (the tighter of two back-to-back readings, via `drivers::clock::sample_offset`).
    pub fn now() -> Self {
        let s = drivers::clock::sample_offset(3);
        let mono_ns = s.mid_mono_ns();
        HostInstant { mono_ns, unix_ns: mono_ns + s.offset_ns() }
    }
}

/// The chrony sample for `at`: GPS time of the instant through the engine's host clock, as
/// UTC, against CLOCK_REALTIME. None while the host clock is unsynchronised or the leap
/// seconds are unknown.
pub fn chrony_sample(engine: &Engine, at: HostInstant, leap_s: Option<i32>) -> Option<SockSample> {
    let est = engine.host_to_gps(HostNs(at.mono_ns))?;
    let leap = leap_s?;
    Some(SockSample::from_gps(est.gps_ns.ns(), at.unix_ns, leap, Leap::Normal))
}

/// log2 of a σ in seconds, rounded up (gpsd's `precision`).
fn precision(sigma_ns: f64) -> i32 {
    (sigma_ns.max(1.0) * 1e-9).log2().ceil() as i32
}

/// `TOFF`: the POS time (host clock mapped to GPS, as UTC) against CLOCK_REALTIME at `at`.
pub fn toff(
    device: &str,
    engine: &Engine,
    at: HostInstant,
    leap_s: Option<i32>,
) -> Option<Message> {
    let est = engine.host_to_gps(HostNs(at.mono_ns))?;
    let real = gps_to_unix_ns(est.gps_ns.ns(), leap_s?);
    Some(Message::Toff(TimeOffset::new(device, real, at.unix_ns, precision(est.sigma_ns))))
}

/// `PPS`: a host PPS edge at `edge_mono_ns`, labelled with the nearest GPS second.
pub fn pps(
    device: &str,
    engine: &Engine,
    edge_mono_ns: i64,
    at: HostInstant,
    leap_s: Option<i32>,
) -> Option<Message> {
    let est = engine.host_to_gps(HostNs(edge_mono_ns))?;
    let second = (est.gps_ns.ns() as f64 / 1e9).round() as i64 * 1_000_000_000;
    let real = gps_to_unix_ns(second, leap_s?);
    let clock = at.unix_ns - (at.mono_ns - edge_mono_ns);
    Some(Message::Pps(TimeOffset::new(device, real, clock, precision(est.sigma_ns))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_is_log2_of_sigma_seconds() {
        // 1 µs → 2^-19.93 → −19; 1 ms → −9.97 → −9.
        assert_eq!(precision(1_000.0), -19);
        assert_eq!(precision(1_000_000.0), -9);
    }
}
