//! POS (GNSS/INS) model: truth + first-order Gauss–Markov errors per axis, output latency.
//!
//! Epochs fall on whole multiples of the output period in GPS time. The reported position is the
//! truth displaced by the north/east/down error processes (m); the reported roll, pitch and
//! azimuth are the truth's NovAtel angles plus the roll/pitch/heading processes (deg). Each log is
//! ready `latency ~ U(min, max)` after its epoch, but never before the log output ahead of it (a
//! receiver computes and sends in epoch order, so a long draw holds the next log). Event marks (camera strobes) are latched at the
//! strobe's GPS time and reported with the pose interpolated there.

use nalgebra::Vector3;
use rand::{Rng, rngs::StdRng};
use rand_distr::StandardNormal;

use super::{Timed, trigger::Exposure, uniform};
use crate::attitude::NovatelAngles;
use crate::faults::FaultSchedule;
use crate::gauss_markov::GaussMarkov;
use crate::geodesy::Geodetic;
use crate::scenario::{FaultKind, Scenario};
use crate::world::World;

/// One navigation solution as the POS reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosSolution {
    /// True epoch, GPS ns.
    pub epoch_gps_ns: i64,
    /// Time the POS stamps on it (epoch, or shifted by a time-jump fault), GPS ns.
    pub reported_gps_ns: i64,
    /// Reported position (ellipsoidal height).
    pub geodetic: Geodetic,
    /// Geoid undulation reported alongside, m.
    pub undulation_m: f64,
    /// Reported velocity north, east, up, m/s.
    pub vel_neu_mps: [f64; 3],
    /// Reported attitude.
    pub angles: NovatelAngles,
    /// The error realisation: north, east, down (m), roll, pitch, heading (deg).
    pub errors: [f64; 6],
    /// Reported 1σ: latitude, longitude, height (m), vel n/e/u (m/s), roll, pitch, azimuth (deg).
    pub stdev: [f64; 9],
}

/// What the POS sends.
#[derive(Debug, Clone, PartialEq)]
pub enum PosMessage {
    /// Position/velocity/attitude solution (INSPVAX-class).
    Solution(PosSolution),
    /// Standard deviations (INSSTDEV-class) at an epoch.
    Stdev(PosSolution),
    /// Receiver time and UTC offset (TIME-class log), once a second with the stdev log.
    Time {
        /// The epoch it describes, GPS ns (as reported: shifted by a time-jump fault).
        reported_gps_ns: i64,
    },
    /// Event-mark time (MARKxTIME-class) of a strobe latched at `mark_gps_ns`.
    MarkTime {
        /// Exposure index (truth bookkeeping; not on the wire).
        exposure: u64,
        /// GPS time of the strobe edge as the POS measured it, ns.
        mark_gps_ns: i64,
    },
    /// Event mark with the solution there (MARKxPVA-class).
    Mark {
        /// Exposure index (truth bookkeeping; not on the wire).
        exposure: u64,
        /// GPS time of the strobe edge as the POS measured it, ns.
        mark_gps_ns: i64,
        /// Solution at the mark.
        solution: PosSolution,
    },
}

/// The POS model.
#[derive(Debug)]
pub struct PosModel {
    period_ns: i64,
    next_epoch_ns: i64,
    stdev_every: u64,
    epoch_count: u64,
    latency_ms: (f64, f64),
    gm: [GaussMarkov; 6],
    vel_sigma: f64,
    stdev: [f64; 9],
    event_marks: bool,
    pending_marks: std::collections::VecDeque<Exposure>,
    /// Ready time of the last message output: a receiver computes and sends in epoch order, so
    /// a message whose latency draw would put it before an earlier one waits for it.
    last_ready_ns: i64,
    rng: StdRng,
}

impl PosModel {
    /// Build from the scenario.
    pub fn new(s: &Scenario, rng: StdRng) -> Self {
        let e = &s.pos.errors;
        let period_ns = (1e9 / s.pos.rate_hz).round() as i64;
        let start = s.start_gps_ns();
        let stdev_every = if s.pos.stdev_rate_hz > 0.0 {
            (s.pos.rate_hz / s.pos.stdev_rate_hz).round().max(1.0) as u64
        } else {
            0
        };
        Self {
            period_ns,
            next_epoch_ns: start.div_euclid(period_ns) * period_ns
                + if start.rem_euclid(period_ns) == 0 { 0 } else { period_ns },
            stdev_every,
            epoch_count: 0,
            latency_ms: (s.pos.latency_min_ms, s.pos.latency_max_ms),
            gm: [
                GaussMarkov::new(e.north_m.sigma, e.north_m.tau_s),
                GaussMarkov::new(e.east_m.sigma, e.east_m.tau_s),
                GaussMarkov::new(e.down_m.sigma, e.down_m.tau_s),
                GaussMarkov::new(e.roll_deg.sigma, e.roll_deg.tau_s),
                GaussMarkov::new(e.pitch_deg.sigma, e.pitch_deg.tau_s),
                GaussMarkov::new(e.heading_deg.sigma, e.heading_deg.tau_s),
            ],
            vel_sigma: e.velocity_sigma_mps,
            stdev: [
                e.north_m.sigma,
                e.east_m.sigma,
                e.down_m.sigma,
                e.velocity_sigma_mps,
                e.velocity_sigma_mps,
                e.velocity_sigma_mps,
                e.roll_deg.sigma,
                e.pitch_deg.sigma,
                e.heading_deg.sigma,
            ],
            event_marks: s.pos.event_marks,
            pending_marks: Default::default(),
            last_ready_ns: i64::MIN,
            rng,
        }
    }

    /// Output period, ns.
    pub fn period_ns(&self) -> i64 {
        self.period_ns
    }

    fn solution(
        &mut self,
        world: &World,
        t_ns: i64,
        errors: [f64; 6],
        faults: &FaultSchedule,
    ) -> PosSolution {
        let truth = world.truth(t_ns).body;
        let geodetic = truth.geodetic.offset_ned(&Vector3::new(errors[0], errors[1], errors[2]));
        let mut geodetic = geodetic;
        // offset_ned moves along the tangent plane; keep the down error exact in height.
        geodetic.h_m = truth.geodetic.h_m - errors[2];
        let mut vn = || self.vel_sigma * self.rng.sample::<f64, _>(StandardNormal);
        let v = truth.vel_ned_mps;
        let vel_neu_mps = [v.x + vn(), v.y + vn(), -v.z + vn()];
        let angles = NovatelAngles {
            roll_deg: truth.angles.roll_deg + errors[3],
            pitch_deg: truth.angles.pitch_deg + errors[4],
            azimuth_deg: (truth.angles.azimuth_deg + errors[5]).rem_euclid(360.0),
        };
        let jump = faults
            .active(FaultKind::PosTimeJump, None, t_ns)
            .and_then(|f| f.jump_s)
            .map_or(0, |s| (s * 1e9).round() as i64);
        PosSolution {
            epoch_gps_ns: t_ns,
            reported_gps_ns: t_ns + jump,
            geodetic,
            undulation_m: world.scenario.site.geoid_undulation_m,
            vel_neu_mps,
            angles,
            errors,
            stdev: self.stdev,
        }
    }

    /// All messages whose epoch (or mark) is before `until_gps_ns`, sorted by ready time.
    /// `exposures` are the strobes of the same window (missed ones are skipped).
    pub fn step(
        &mut self,
        world: &World,
        until_gps_ns: i64,
        exposures: &[Exposure],
        faults: &FaultSchedule,
    ) -> Vec<Timed<PosMessage>> {
        let mut out = Vec::new();
        if self.event_marks {
            self.pending_marks.extend(exposures.iter().filter(|e| !e.missed).copied());
        }
        while self.next_epoch_ns < until_gps_ns {
            let t = self.next_epoch_ns;
            // Marks latched since the previous epoch use the error state of that epoch.
            while let Some(m) = self.pending_marks.front().copied().filter(|m| m.start_gps_ns < t) {
                self.pending_marks.pop_front();
                let errors = self.current_errors();
                let solution = self.solution(world, m.start_gps_ns, errors, faults);
                let lat = uniform(&mut self.rng, self.latency_ms.0, self.latency_ms.1);
                // Reported once the next epoch is computed.
                let ready = (t + (lat * 1e6).round() as i64).max(self.last_ready_ns);
                self.last_ready_ns = ready;
                out.push(Timed {
                    ready_gps_ns: ready,
                    value: PosMessage::MarkTime { exposure: m.index, mark_gps_ns: m.start_gps_ns },
                });
                out.push(Timed {
                    ready_gps_ns: ready,
                    value: PosMessage::Mark {
                        exposure: m.index,
                        mark_gps_ns: m.start_gps_ns,
                        solution,
                    },
                });
            }
            let mut errors = [0.0; 6];
            for (e, gm) in errors.iter_mut().zip(self.gm.iter_mut()) {
                *e = gm.sample_at(t, &mut self.rng);
            }
            let sol = self.solution(world, t, errors, faults);
            let lat = uniform(&mut self.rng, self.latency_ms.0, self.latency_ms.1);
            let ready = (t + (lat * 1e6).round() as i64).max(self.last_ready_ns);
            self.last_ready_ns = ready;
            out.push(Timed { ready_gps_ns: ready, value: PosMessage::Solution(sol) });
            if self.stdev_every > 0 && self.epoch_count.is_multiple_of(self.stdev_every) {
                out.push(Timed { ready_gps_ns: ready, value: PosMessage::Stdev(sol) });
                out.push(Timed {
                    ready_gps_ns: ready,
                    value: PosMessage::Time { reported_gps_ns: sol.reported_gps_ns },
                });
            }
            self.epoch_count += 1;
            self.next_epoch_ns += self.period_ns;
        }
        // Marks after the window's last epoch wait in `pending_marks` for the next epoch.
        out.sort_by_key(|m| m.ready_gps_ns);
        out
    }

    fn current_errors(&self) -> [f64; 6] {
        let mut e = [0.0; 6];
        for (x, gm) in e.iter_mut().zip(self.gm.iter()) {
            *x = gm.current().unwrap_or(0.0);
        }
        e
    }
}
