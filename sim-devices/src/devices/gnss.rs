//! GNSS receiver model: fixes at 1–10 Hz with Gauss–Markov position errors, NMEA bursts
//! 50–300 ms after each fix epoch, PPS edges at the top of every GPS second with jitter, and
//! outages (no fix, no PPS).
//!
//! With GSA or GSV among the sentences the receiver also sees a sky ([`sky_view`]): nominal
//! GPS (24 satellites, 6 planes at 55°, 26 560 km) and Galileo (24, 3 planes at 56°,
//! 29 600 km) constellations on circular orbits, seen from the antenna above a 5° mask; it
//! uses the highest `satellites` of them, and GGA's satellite count and HDOP, GSA's DOPs are
//! that geometry's.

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
    /// Satellites in view (empty unless GSA or GSV is sent, and during an outage).
    pub sky: Vec<SatView>,
    /// PDOP, HDOP, VDOP of the used satellites (None without a sky).
    pub dop: Option<[f64; 3]>,
    /// Talker id.
    pub talker: String,
}

/// A constellation of [`sky_view`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Constellation {
    /// GPS (NMEA talker GP, ids 1–32).
    Gps,
    /// Galileo (talker GA, ids 1–36).
    Galileo,
}

/// One satellite as the receiver sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatView {
    /// Its constellation.
    pub constellation: Constellation,
    /// Satellite id within it (NMEA id).
    pub id: u16,
    /// Elevation, deg.
    pub elevation_deg: f64,
    /// Azimuth, deg from true north, [0, 360).
    pub azimuth_deg: f64,
    /// C/N0, dB-Hz (30 at the horizon to 50 at the zenith).
    pub snr_dbhz: f64,
    /// Used in the fix.
    pub used: bool,
}

/// Elevation mask, deg.
pub const ELEVATION_MASK_DEG: f64 = 5.0;
const EARTH_RATE_RAD_S: f64 = 7.292_115_146_7e-5;

/// The satellites above the mask from `antenna` at `gps_ns`, the highest `used` of them
/// marked used, with the used geometry's (PDOP, HDOP, VDOP) (None with fewer than four).
pub fn sky_view(antenna: &Geodetic, gps_ns: i64, used: usize) -> (Vec<SatView>, Option<[f64; 3]>) {
    // (constellation, planes, per plane, inclination deg, radius m, period s)
    let shells = [
        (Constellation::Gps, 6u16, 4u16, 55.0f64, 26_559_700.0f64, 43_082.0f64),
        (Constellation::Galileo, 3, 8, 56.0, 29_600_000.0, 50_680.0),
    ];
    let t = gps_ns as f64 * 1e-9;
    let ant = antenna.to_ecef();
    let r_ned = antenna.r_ecef_ned();
    let mut sats = Vec::new();
    for (c, planes, per, inc, radius, period) in shells {
        let inc = inc.to_radians();
        for p in 0..planes {
            let raan = f64::from(p) * std::f64::consts::TAU / f64::from(planes);
            for k in 0..per {
                let u = f64::from(k) * std::f64::consts::TAU / f64::from(per)
                    + f64::from(p) * 15f64.to_radians()
                    + std::f64::consts::TAU * t / period;
                let eci = Vector3::new(
                    raan.cos() * u.cos() - raan.sin() * u.sin() * inc.cos(),
                    raan.sin() * u.cos() + raan.cos() * u.sin() * inc.cos(),
                    u.sin() * inc.sin(),
                ) * radius;
                let th = EARTH_RATE_RAD_S * t;
                let ecef = Vector3::new(
                    th.cos() * eci.x + th.sin() * eci.y,
                    -th.sin() * eci.x + th.cos() * eci.y,
                    eci.z,
                );
                let los = r_ned.transpose() * (ecef - ant);
                let el = (-los.z).atan2(los.x.hypot(los.y)).to_degrees();
                if el < ELEVATION_MASK_DEG {
                    continue;
                }
                sats.push(SatView {
                    constellation: c,
                    id: p * per + k + 1,
                    elevation_deg: el,
                    azimuth_deg: los.y.atan2(los.x).to_degrees().rem_euclid(360.0),
                    snr_dbhz: 30.0 + 20.0 * el.to_radians().sin(),
                    used: false,
                });
            }
        }
    }
    let mut order: Vec<usize> = (0..sats.len()).collect();
    order.sort_by(|&a, &b| sats[b].elevation_deg.total_cmp(&sats[a].elevation_deg));
    for &i in order.iter().take(used) {
        sats[i].used = true;
    }
    // DOPs from the unit line-of-sight vectors (north, east, down) and a clock column.
    let mut g = nalgebra::Matrix4::<f64>::zeros();
    let mut n = 0;
    for s in sats.iter().filter(|s| s.used) {
        let (el, az) = (s.elevation_deg.to_radians(), s.azimuth_deg.to_radians());
        let row = nalgebra::Vector4::new(el.cos() * az.cos(), el.cos() * az.sin(), -el.sin(), 1.0);
        g += row * row.transpose();
        n += 1;
    }
    let dop = (n >= 4).then(|| g.try_inverse()).flatten().map(|q| {
        [
            (q[(0, 0)] + q[(1, 1)] + q[(2, 2)]).sqrt(),
            (q[(0, 0)] + q[(1, 1)]).sqrt(),
            q[(2, 2)].sqrt(),
        ]
    });
    (sats, dop)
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
            let wants_sky = self.spec.sentences.iter().any(|s| s == "GSA" || s == "GSV");
            let (sky, dop) = if wants_sky && valid {
                sky_view(&ant, t, self.spec.satellites as usize)
            } else {
                (Vec::new(), None)
            };
            let used = sky.iter().filter(|s| s.used).count() as u32;
            fixes.push(Timed {
                ready_gps_ns: t + (delay * 1e6).round() as i64,
                value: GnssFix {
                    epoch_gps_ns: t,
                    utc: gps_ns_to_utc(t, self.leap),
                    valid,
                    geodetic,
                    undulation_m: world.scenario.site.geoid_undulation_m,
                    quality: if valid { 4 } else { 0 },
                    satellites: match (valid, dop) {
                        (false, _) => 0,
                        (true, Some(_)) => used,
                        (true, None) => self.spec.satellites,
                    },
                    hdop: dop.map_or(self.spec.hdop, |d| d[1]),
                    speed_knots: speed * 3600.0 / 1852.0,
                    course_deg: v.y.atan2(v.x).to_degrees().rem_euclid(360.0),
                    sigma_m: [
                        self.spec.horizontal_error.sigma,
                        self.spec.horizontal_error.sigma,
                        self.spec.vertical_error.sigma,
                    ],
                    sentences: self.spec.sentences.clone(),
                    sky,
                    dop,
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
