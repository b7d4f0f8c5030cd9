//! Camera trigger board: a free-running µs clock with a rate error (ppm) that fires exposures at
//! the frame rate *on its own clock*, latches every PPS edge, and reports both over CAN.
//!
//! Board clock: `board_ns(gps) = offset + (gps − start) · (1 + ppm·10⁻⁶)`; exposure k is fired
//! when the board clock reaches `k · 10⁹/fps`, so in GPS time at
//! `start + (k · 10⁹/fps − offset) / (1 + ppm·10⁻⁶)` plus edge jitter. Reports carry the board
//! clock latched at the edge, truncated to whole µs.
//!
//! A `trigger_reboot` fault stops the board for its window (no exposure fires); at the window's
//! end the board boots again: its clock restarts at 0 (`board_ns(gps) = (gps − end) · (1 +
//! ppm·10⁻⁶)`) and its frame counter at 0, while the camera's exposure index (truth) goes on.

use rand::{Rng, rngs::StdRng};
use rand_distr::StandardNormal;

use crate::scenario::{FaultKind, Scenario};

/// One exposure, with its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Exposure number from 0: the camera's, over the whole run (truth).
    pub index: u64,
    /// The board's frame counter: `index` until the board reboots, from 0 after each boot.
    pub board_counter: u64,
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
    /// `trigger_reboot` windows, GPS ns `[start, end)`, in time order.
    reboots: Vec<(i64, i64)>,
    /// The board's current epoch: GPS start, clock offset (ns), exposure index at its start.
    epoch: (i64, f64, u64),
    /// Reboots already entered.
    next_reboot: usize,
    rng: StdRng,
}

impl TriggerModel {
    /// Build from the scenario.
    pub fn new(s: &Scenario, rng: StdRng) -> Self {
        let start = s.start_gps_ns();
        let mut reboots: Vec<(i64, i64)> = s
            .faults
            .iter()
            .filter(|f| f.kind == FaultKind::TriggerReboot)
            .map(|f| {
                let a = start + (f.at_s * 1e9).round() as i64;
                (a, a + (f.duration_s * 1e9).round() as i64)
            })
            .collect();
        reboots.sort_unstable();
        let offset_ns = s.can.trigger.clock_offset_us * 1e3;
        Self {
            reboots,
            epoch: (start, offset_ns, 0),
            next_reboot: 0,
            start_gps_ns: start,
            rate: 1.0 + s.can.trigger.clock_ppm * 1e-6,
            offset_ns: s.can.trigger.clock_offset_us * 1e3,
            period_board_ns: 1e9 / s.camera.fps,
            exposure_ns: (s.camera.exposure_us * 1e3).round() as i64,
            jitter_ns: s.can.trigger.jitter_ns,
            next_k: 0,
            rng,
        }
    }

    /// Board clock at a GPS time, ns (unquantised), since the board's last boot.
    pub fn board_ns(&self, gps_ns: i64) -> f64 {
        match self.reboots.iter().rev().find(|r| r.1 <= gps_ns) {
            Some(&(_, end)) => (gps_ns - end) as f64 * self.rate,
            None => self.offset_ns + (gps_ns - self.start_gps_ns) as f64 * self.rate,
        }
    }

    /// Whether the board is running (not inside a reboot window) at a GPS time.
    pub fn running(&self, gps_ns: i64) -> bool {
        !self.reboots.iter().any(|&(a, b)| (a..b).contains(&gps_ns))
    }

    /// GPS times the board boots again (ends of its reboot windows).
    pub fn boot_times(&self) -> impl Iterator<Item = i64> + '_ {
        self.reboots.iter().map(|r| r.1)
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
            let (epoch_gps, epoch_offset, k0) = self.epoch;
            let board_t = (self.next_k - k0) as f64 * self.period_board_ns;
            let nominal = epoch_gps as f64 + (board_t - epoch_offset) / self.rate;
            if let Some(&(start, end)) = self.reboots.get(self.next_reboot)
                && nominal >= start as f64
            {
                // The board goes down before this edge and boots at `end`: a new epoch.
                self.epoch = (end, 0.0, self.next_k);
                self.next_reboot += 1;
                continue;
            }
            let j: f64 = self.rng.sample(StandardNormal);
            let edge = (nominal + self.jitter_ns * j).round() as i64;
            if edge >= until_gps_ns {
                break;
            }
            let m = missed(edge, &mut self.rng);
            out.push(Exposure {
                index: self.next_k,
                board_counter: self.next_k - k0,
                start_gps_ns: edge,
                mid_gps_ns: edge + self.exposure_ns / 2,
                exposure_ns: self.exposure_ns,
                // Latched in this epoch's clock: the first pulse after a boot is timed at the
                // boot instant, and its jitter can put the true edge a few hundred ns before it;
                // the board cannot latch a time from before it booted (nor from the old epoch).
                board_us: ((epoch_offset + (edge - epoch_gps) as f64 * self.rate) / 1e3)
                    .floor()
                    .max(0.0) as u64,
                missed: m,
            });
            self.next_k += 1;
        }
        out
    }
}
