//! Camera trigger board: a free-running µs clock with a rate error (ppm) that fires exposures at
//! the frame rate *on its own clock*, latches every PPS edge, and reports both over CAN.
//!
//! Board clock: `board_ns(gps) = offset + (gps − start) · (1 + ppm·10⁻⁶)`; exposure k is fired
//! when the board clock reaches `k · 10⁹/fps`, so in GPS time at
//! `start + (k · 10⁹/fps − offset) / (1 + ppm·10⁻⁶)` plus edge jitter. Reports carry the board
//! clock latched at the edge, truncated to whole µs.

use rand::{Rng, rngs::StdRng};
use rand_distr::StandardNormal;

use crate::scenario::Scenario;

/// One exposure, with its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Exposure number from 0 (also the board's frame counter).
    pub index: u64,
    /// True GPS time of the strobe edge = exposure start, ns.
    pub start_gps_ns: i64,
    /// True mid-exposure GPS time, ns.
    pub mid_gps_ns: i64,
    /// Exposure length, ns.
    pub exposure_ns: i64,
    /// Board clock latched at the edge, µs.
    pub board_us: u64,
    /// Whether the trigger pulse was lost (fault): no strobe, no mark, no board report.
    pub missed: bool,
}

/// A PPS edge as latched by the board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardPps {
    /// PPS counter.
    pub counter: u64,
    /// True GPS time of the edge, ns.
    pub gps_ns: i64,
    /// Board clock latched, µs.
    pub board_us: u64,
}

/// The board model.
#[derive(Debug, Clone)]
pub struct TriggerModel {
    start_gps_ns: i64,
    rate: f64,
    offset_ns: f64,
    period_board_ns: f64,
    exposure_ns: i64,
    jitter_ns: f64,
    next_k: u64,
    rng: StdRng,
}

impl TriggerModel {
    /// Build from the scenario.
    pub fn new(s: &Scenario, rng: StdRng) -> Self {
        Self {
            start_gps_ns: s.start_gps_ns(),
            rate: 1.0 + s.can.trigger.clock_ppm * 1e-6,
            offset_ns: s.can.trigger.clock_offset_us * 1e3,
            period_board_ns: 1e9 / s.camera.fps,
            exposure_ns: (s.camera.exposure_us * 1e3).round() as i64,
            jitter_ns: s.can.trigger.jitter_ns,
            next_k: 0,
            rng,
        }
    }

    /// Board clock at a GPS time, ns (unquantised).
    pub fn board_ns(&self, gps_ns: i64) -> f64 {
        self.offset_ns + (gps_ns - self.start_gps_ns) as f64 * self.rate
    }

    /// Board clock at a GPS time, whole µs as latched.
    pub fn board_us(&self, gps_ns: i64) -> u64 {
        (self.board_ns(gps_ns) / 1e3).floor().max(0.0) as u64
    }

    /// Exposures whose strobe edge falls before `until_gps_ns`, in order. `missed(gps_ns)` tells
    /// whether a missing-trigger fault drops this pulse.
    pub fn step(
        &mut self,
        until_gps_ns: i64,
        mut missed: impl FnMut(i64, &mut StdRng) -> bool,
    ) -> Vec<Exposure> {
        let mut out = Vec::new();
        loop {
            let board_t = self.next_k as f64 * self.period_board_ns;
            let nominal = self.start_gps_ns as f64 + (board_t - self.offset_ns) / self.rate;
            let j: f64 = self.rng.sample(StandardNormal);
            let edge = (nominal + self.jitter_ns * j).round() as i64;
            if edge >= until_gps_ns {
                break;
            }
            let m = missed(edge, &mut self.rng);
            out.push(Exposure {
                index: self.next_k,
                start_gps_ns: edge,
                mid_gps_ns: edge + self.exposure_ns / 2,
                exposure_ns: self.exposure_ns,
                board_us: self.board_us(edge),
                missed: m,
            });
            self.next_k += 1;
        }
        out
    }
}
