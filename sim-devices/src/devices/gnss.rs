//! GNSS receiver model: fixes at 1–10 Hz with Gauss–Markov position errors, NMEA bursts
//! 50–300 ms after each fix epoch, PPS edges at the top of every GPS second with jitter, and
//! outages (no fix, no PPS).

use nalgebra::Vector3;
use rand::{Rng, rngs::StdRng};
use rand_distr::StandardNormal;

use super::{Timed, uniform};
use crate::faults::FaultSchedule;
use crate::gauss_markov::GaussMarkov;
use crate::geodesy::Geodetic;
use crate::gps_time::{NS_PER_S, UtcTime, gps_ns_to_utc};
use crate::scenario::{FaultKind, Scenario};
use crate::world::World;

/// One fix's values, as the NMEA sentences carry them.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssFix {
    /// Fix epoch, GPS ns.
    pub epoch_gps_ns: i64,
    /// Same epoch in UTC.
    pub utc: UtcTime,
    /// Whether there is a fix (false during an outage: empty fields, quality 0, status V).
    pub valid: bool,
    /// Antenna position (with errors), ellipsoidal height.
    pub geodetic: Geodetic,
    /// Geoid undulation, m (GGA altitude = h − N).
    pub undulation_m: f64,
    /// GGA fix quality (4 RTK fixed when valid).
    pub quality: u8,
    /// Satellites used.
    pub satellites: u32,
    /// HDOP.
    pub hdop: f64,
    /// Speed over ground, knots.
    pub speed_knots: f64,
    /// Course over ground, deg true.
    pub course_deg: f64,
    /// GST 1σ: latitude, longitude, altitude, m.
    pub sigma_m: [f64; 3],
    /// Which sentences to send, in order.
    pub sentences: Vec<String>,
    /// Talker id.
    pub talker: String,
}

/// A PPS edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PpsEdge {
    /// The GPS second it marks, ns.
    pub second_gps_ns: i64,
    /// Actual edge time with jitter, GPS ns.
    pub edge_gps_ns: i64,
}

/// The receiver model.
#[derive(Debug)]
pub struct GnssModel {
    period_ns: i64,
    next_fix_ns: i64,
    next_pps_ns: i64,
    delay_ms: (f64, f64),
    gm: [GaussMarkov; 3],
    pps_jitter_ns: f64,
    leap: i32,
    spec: crate::scenario::GnssSpec,
    rng: StdRng,
}

impl GnssModel {
    /// Build from the scenario.
    pub fn new(s: &Scenario, rng: StdRng) -> Self {
        let g = &s.gnss;
        let period_ns = (1e9 / g.rate_hz).round() as i64;
        let start = s.start_gps_ns();
        let ceil = |p: i64| start.div_euclid(p) * p + if start.rem_euclid(p) == 0 { 0 } else { p };
        Self {
            period_ns,
            next_fix_ns: ceil(period_ns),
            next_pps_ns: ceil(NS_PER_S),
            delay_ms: (g.delay_min_ms, g.delay_max_ms),
            gm: [
                GaussMarkov::new(g.horizontal_error.sigma, g.horizontal_error.tau_s),
                GaussMarkov::new(g.horizontal_error.sigma, g.horizontal_error.tau_s),
                GaussMarkov::new(g.vertical_error.sigma, g.vertical_error.tau_s),
            ],
            pps_jitter_ns: g.pps_jitter_ns,
            leap: s.leap_seconds,
            spec: g.clone(),
            rng,
        }
    }

    /// Fixes and PPS edges before `until_gps_ns`.
    pub fn step(
        &mut self,
        world: &World,
        until_gps_ns: i64,
        faults: &FaultSchedule,
    ) -> (Vec<Timed<GnssFix>>, Vec<PpsEdge>) {
        let mut fixes = Vec::new();
        while self.next_fix_ns < until_gps_ns {
            let t = self.next_fix_ns;
            let lever = Vector3::from(self.spec.antenna_lever_arm_m);
            let ant_ecef = |t: i64| {
                let b = world.truth(t).body;
                b.geodetic.to_ecef() + b.geodetic.r_ecef_ned() * b.r_ned_frd * lever
            };
            let ant = Geodetic::from_ecef(&ant_ecef(t));
            // RMC speed and course are the antenna's: the POS point's velocity plus the lever
            // arm's rotation (central difference over ±5 ms, in NED at the antenna).
            let h_ns = 5_000_000;
            let v = ant.r_ecef_ned().transpose() * (ant_ecef(t + h_ns) - ant_ecef(t - h_ns))
                / (2.0 * h_ns as f64 * 1e-9);
            let mut e = [0.0; 3];
            for (x, gm) in e.iter_mut().zip(self.gm.iter_mut()) {
                *x = gm.sample_at(t, &mut self.rng);
            }
            let mut geodetic = ant.offset_ned(&Vector3::new(e[0], e[1], 0.0));
            geodetic.h_m = ant.h_m - e[2];
            let valid = faults.active(FaultKind::GnssOutage, None, t).is_none();
            let speed = (v.x * v.x + v.y * v.y).sqrt();
            let delay = uniform(&mut self.rng, self.delay_ms.0, self.delay_ms.1);
            fixes.push(Timed {
                ready_gps_ns: t + (delay * 1e6).round() as i64,
                value: GnssFix {
                    epoch_gps_ns: t,
                    utc: gps_ns_to_utc(t, self.leap),
                    valid,
                    geodetic,
                    undulation_m: world.scenario.site.geoid_undulation_m,
                    quality: if valid { 4 } else { 0 },
                    satellites: if valid { self.spec.satellites } else { 0 },
                    hdop: self.spec.hdop,
                    speed_knots: speed * 3600.0 / 1852.0,
                    course_deg: v.y.atan2(v.x).to_degrees().rem_euclid(360.0),
                    sigma_m: [
                        self.spec.horizontal_error.sigma,
                        self.spec.horizontal_error.sigma,
                        self.spec.vertical_error.sigma,
                    ],
                    sentences: self.spec.sentences.clone(),
                    talker: self.spec.talker.clone(),
                },
            });
            self.next_fix_ns += self.period_ns;
        }
        fixes.sort_by_key(|f| f.ready_gps_ns);
        let mut pps = Vec::new();
        while self.next_pps_ns < until_gps_ns {
            let s = self.next_pps_ns;
            let j: f64 = self.rng.sample(StandardNormal);
            if faults.active(FaultKind::GnssOutage, None, s).is_none() {
                pps.push(PpsEdge {
                    second_gps_ns: s,
                    edge_gps_ns: s + (self.pps_jitter_ns * j).round() as i64,
                });
            }
            self.next_pps_ns += NS_PER_S;
        }
        (fixes, pps)
    }
}
