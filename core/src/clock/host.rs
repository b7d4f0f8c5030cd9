//! The host clock model: host `CLOCK_MONOTONIC` → GPS time.
//!
//! Two sources, used in this order of preference:
//! 1. PPS edges stamped on the host clock (a `/dev/ppsN` or GPIO input), each labelled with its
//!    GPS second using the best estimate available at the time (the PPS fit itself when locked,
//!    otherwise the envelope). µs-level.
//! 2. The lower envelope of POS (or NMEA) message arrival delay. Sub-ms.
//!
//! `to_gps` answers from whichever has the smaller σ, so a short PPS outage stays in holdover
//! while it beats the envelope and falls back to the envelope (state `Coarse`) after that.

use super::envelope::{EnvelopeClock, EnvelopeConfig};
use super::pps::{PpsClock, PpsConfig};
use super::{SyncState, TimeEstimate, label_second};

/// Host clock model.
#[derive(Debug, Clone)]
pub struct HostClock {
    pps: PpsClock,
    envelope: EnvelopeClock,
    unlabelled_edges: u64,
}

impl HostClock {
    /// A model with no data yet.
    pub fn new(pps: PpsConfig, envelope: EnvelopeConfig) -> Self {
        Self {
            pps: PpsClock::new(pps),
            envelope: EnvelopeClock::new(envelope),
            unlabelled_edges: 0,
        }
    }

    /// A message carrying device GPS time arrived at `host_rx_ns` (start of frame).
    pub fn on_message(&mut self, host_rx_ns: i64, gps_ns: i64) {
        self.envelope.on_message(host_rx_ns, gps_ns);
    }

    /// A PPS edge was stamped at `host_ns`. Returns whether it could be labelled and was accepted.
    pub fn on_pps(&mut self, host_ns: i64) -> bool {
        let Some(coarse) = self.to_gps(host_ns) else {
            self.unlabelled_edges += 1;
            return false;
        };
        match label_second(coarse.gps_ns, coarse.sigma_ns) {
            Some(sec) => self.pps.on_edge(host_ns, sec),
            None => {
                self.unlabelled_edges += 1;
                false
            }
        }
    }

    /// GPS time of host time `host_ns`, from the better source.
    pub fn to_gps(&self, host_ns: i64) -> Option<TimeEstimate> {
        let p = self.pps.to_gps(host_ns);
        let e = self.envelope.to_gps(host_ns);
        match (p, e) {
            (Some(p), Some(e)) => Some(if p.sigma_ns <= e.sigma_ns { p } else { e }),
            (p, e) => p.or(e),
        }
    }

    /// Current state at host time `host_ns`.
    pub fn state(&self, host_ns: i64) -> SyncState {
        self.to_gps(host_ns).map_or(SyncState::Unsynced, |e| e.state)
    }

    /// The PPS part (for status reports).
    pub fn pps(&self) -> &PpsClock {
        &self.pps
    }

    /// The envelope part (for status reports).
    pub fn envelope(&self) -> &EnvelopeClock {
        &self.envelope
    }

    /// PPS edges that could not be labelled (no coarse time yet, or too ambiguous).
    pub fn unlabelled_edges(&self) -> u64 {
        self.unlabelled_edges
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GPS0: i64 = 1_350_000_000_000_000_000;
    const HOST0: i64 = 80_000_000_000;

    /// Host clock 12 ppm fast; true host reading at GPS time `g`.
    fn host_at(g: i64) -> i64 {
        HOST0 + ((g - GPS0) as f64 * (1.0 + 12e-6)) as i64
    }

    #[test]
    fn pps_takes_over_then_holdover_then_envelope() {
        let env = EnvelopeConfig { latency_min_ns: 3_000_000, ..Default::default() };
        let mut c = HostClock::new(PpsConfig::default(), env);
        assert_eq!(c.state(HOST0), SyncState::Unsynced);
        // 100 Hz POS messages with 3..5 ms latency; PPS every second with 1 µs of jitter.
        for k in 0..2000i64 {
            let g = GPS0 + k * 10_000_000;
            c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 2_000_000), g);
            if k % 100 == 0 {
                assert!(c.on_pps(host_at(g) + (k % 3) * 500), "edge {k} rejected");
            }
        }
        let g = GPS0 + 19_995_000_000;
        let e = c.to_gps(host_at(g)).unwrap();
        assert_eq!(e.state, SyncState::Locked);
        assert!((e.gps_ns - g).abs() < 3_000, "locked error {}", e.gps_ns - g);
        // Messages continue but PPS stops: holdover first, envelope (Coarse) once holdover σ is worse.
        for k in 2000..40_000i64 {
            let g = GPS0 + k * 10_000_000;
            c.on_message(host_at(g) + 3_000_000 + (k * 7919 % 2_000_000), g);
        }
        let g5 = GPS0 + 25_000_000_000;
        assert_eq!(c.to_gps(host_at(g5)).unwrap().state, SyncState::Holdover);
        let g_late = GPS0 + 399_000_000_000;
        let late = c.to_gps(host_at(g_late)).unwrap();
        assert_eq!(late.state, SyncState::Coarse);
        assert!((late.gps_ns - g_late).abs() < 500_000, "coarse error {}", late.gps_ns - g_late);
    }
}
