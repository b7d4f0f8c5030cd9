//! NMEA on the client socket, both ways, as gpsd does it.
//!
//! * [`GnssReports`]: the GNSS receiver's NMEA stream → its sentences as received (for `nmea` and
//!   `raw` watchers) and, per fix cycle, a `TPV` (GGA, RMC, GSA fix type, GST errors) and a `SKY`
//!   (GSV satellites, GSA used satellites and DOPs). The cycle's end is learnt the way gpsd
//!   learns it: the sentence type that came last before the time of day changed ends every
//!   later cycle; until one is known, a cycle is reported when the next one begins.
//! * [`pseudo_nmea`]: the sentences gpsd's `nmea_tpv_dump` makes for a binary receiver (GGA,
//!   RMC, ZDA, GST), here from a POS solution. The POS logs carry no satellites, so no GSA/GSV.

use std::collections::BTreeMap;

use podd_core::fusion::engine::{PosSample, PosSigma};
use protocols::nmea::encode::encode_to_string;
use protocols::nmea::{
    Body, Event, Framer, Gga, Gsa, Gst, Message as Nmea, NmeaDate, Rmc, SatInView, UtcTime, Zda,
};
use protocols::time::{civil_from_days, gps_to_utc};

use crate::service::gpsd_json::{K95_1D, K95_2D, Message, Sky, SkySat, Tpv, iso8601_unix_ns};

/// What one chunk of GNSS bytes gives the socket.
#[derive(Debug, Clone, PartialEq)]
pub enum GnssOut {
    /// A checksum-valid sentence as received, with CR LF.
    Sentence(String),
    /// A TPV or SKY for the cycle that ended.
    Report(Box<Message>),
}

/// gpsd's PRN numbering for an NMEA satellite id: (PRN, gnssid, svid). `talker` picks the
/// constellation (GP GPS, GL GLONASS, GA Galileo, GB/BD BeiDou, GQ/QZ QZSS); GN and unknown
/// talkers use the NMEA id ranges (1–32 GPS, 33–64 SBAS, 65–96 GLONASS).
pub fn gpsd_prn(talker: &str, id: u16) -> (u16, Option<u8>, Option<u16>) {
    match talker {
        "GA" if (1..=36).contains(&id) => (300 + id, Some(2), Some(id)),
        "GB" | "BD" if (1..=63).contains(&id) => (400 + id, Some(3), Some(id)),
        "GQ" | "QZ" if (193..=202).contains(&id) => (id, Some(5), Some(id - 192)),
        "GQ" | "QZ" if (1..=10).contains(&id) => (192 + id, Some(5), Some(id)),
        _ => match id {
            1..=32 => (id, Some(0), Some(id)),
            33..=64 => (id, Some(1), Some(id + 87)),
            65..=96 => (id, Some(6), Some(id - 64)),
            _ => (id, None, None),
        },
    }
}

/// The constellation talker of an NMEA 4.11 GSA system id.
fn system_talker(id: u8) -> Option<&'static str> {
    Some(match id {
        1 => "GP",
        2 => "GL",
        3 => "GA",
        4 => "GB",
        5 => "GQ",
        _ => return None,
    })
}

/// gpsd's TPV `status` of a GGA fix quality (0 → none, 1 fix, 2 DGPS, 4 RTK fixed → 3,
/// 5 RTK float → 4, 6 dead reckoning → 5, 7 manual → 7, 8 simulated → 8; 3, a PPS fix, → 1).
fn status_of_quality(q: u8) -> Option<u8> {
    Some(match q {
        1 | 3 => 1,
        2 => 2,
        4 => 3,
        5 => 4,
        6 => 5,
        7 => 7,
        8 => 8,
        _ => return None,
    })
}

#[derive(Debug, Default)]
struct Cycle {
    tod_ns: Option<i64>,
    gga: Option<Gga>,
    rmc: Option<Rmc>,
    gst: Option<Gst>,
    gsa: Vec<(String, Gsa)>,
    gsv: Vec<(String, SatInView)>,
    reported: bool,
}

/// Turns a GNSS receiver's NMEA into sentences, TPV and SKY (see the module doc).
#[derive(Debug)]
pub struct GnssReports {
    device: String,
    counts: SentenceCounts,
    framer: Framer,
    cycle: Cycle,
    last_type: Option<String>,
    cycle_ender: Option<String>,
    date: Option<NmeaDate>,
    reference_year: u16,
    geoid_sep_m: Option<f64>,
}

/// Sentences a [`GnssReports`] has seen since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SentenceCounts {
    /// Checksum-valid sentences that decoded.
    pub valid: u64,
    /// Lines rejected (bad or missing checksum, garbage, too long) or whose fields did not
    /// decode.
    pub errors: u64,
}

impl GnssReports {
    /// The sentence counts since start.
    pub fn counts(&self) -> SentenceCounts {
        self.counts
    }

    /// Reports naming `device`; two-digit RMC years are placed nearest `reference_year`.
    pub fn new(device: &str, reference_year: u16) -> Self {
        GnssReports {
            device: device.to_string(),
            counts: SentenceCounts::default(),
            framer: Framer::new(),
            cycle: Cycle::default(),
            last_type: None,
            cycle_ender: None,
            date: None,
            reference_year,
            geoid_sep_m: None,
        }
    }

    /// The geoid separation of the receiver's latest GGA, m.
    pub fn geoid_sep_m(&self) -> Option<f64> {
        self.geoid_sep_m
    }

    /// Feeds bytes read from the receiver; appends what they complete to `out`. `leap_s`
    /// fills TPV's `leapseconds`.
    pub fn on_bytes(&mut self, bytes: &[u8], leap_s: Option<i32>, out: &mut Vec<GnssOut>) {
        self.framer.feed(bytes);
        while let Some(ev) = self.framer.poll() {
            let (raw, msg) = match ev {
                Event::Sentence { raw, message } => {
                    self.counts.valid += 1;
                    (raw, Some(message))
                }
                Event::Invalid { raw, .. } => {
                    self.counts.errors += 1;
                    (raw, None)
                }
                Event::Rejected { .. } => {
                    self.counts.errors += 1;
                    continue;
                }
            };
            out.push(GnssOut::Sentence(format!("{raw}\r\n")));
            let Some(mut m) = msg else { continue };
            m.resolve_century(self.reference_year);
            let ty = m.sentence_type.to_string();
            if let Some(tod) = m.utc_tod_ns
                && self.cycle.tod_ns.is_some_and(|t| t != tod)
            {
                // A new cycle: the previous sentence's type ended the last one.
                if self.cycle_ender.is_none() {
                    self.cycle_ender = self.last_type.clone();
                }
                let old = std::mem::take(&mut self.cycle);
                Self::report(&self.device, &old, self.date, leap_s, out);
            }
            let c = &mut self.cycle;
            if let Some(tod) = m.utc_tod_ns {
                c.tod_ns = Some(tod);
            }
            match m.body {
                Body::Gga(g) => {
                    self.geoid_sep_m = g.geoid_sep_m.or(self.geoid_sep_m);
                    c.gga = Some(g);
                }
                Body::Rmc(r) => {
                    if let Some(d) = r.date.filter(|d| d.century_known) {
                        self.date = Some(d);
                    }
                    c.rmc = Some(r);
                }
                Body::Zda(z) => {
                    if let Some(d) = z.date {
                        self.date = Some(d);
                    }
                }
                Body::Gst(g) => c.gst = Some(g),
                Body::Gsa(g) => c.gsa.push((m.talker.to_string(), g)),
                Body::Gsv(g) => {
                    c.gsv.extend(g.sats.as_slice().iter().map(|s| (m.talker.to_string(), *s)))
                }
                _ => {}
            }
            if self.cycle_ender.as_deref() == Some(ty.as_str()) {
                Self::report(&self.device, &self.cycle, self.date, leap_s, out);
                self.cycle.reported = true;
            }
            self.last_type = Some(ty);
        }
    }

    fn report(
        device: &str,
        c: &Cycle,
        date: Option<NmeaDate>,
        leap_s: Option<i32>,
        out: &mut Vec<GnssOut>,
    ) {
        if c.reported {
            return;
        }
        let time = c
            .tod_ns
            .and_then(UtcTime::from_tod_ns)
            .zip(date)
            .and_then(|(t, d)| protocols::nmea::time::unix_ns(&d, &t))
            .map(iso8601_unix_ns);
        if let Some(t) = tpv(device, c, time.clone(), leap_s) {
            out.push(GnssOut::Report(Box::new(Message::Tpv(t))));
        }
        if let Some(s) = sky(device, c, time) {
            out.push(GnssOut::Report(Box::new(Message::Sky(s))));
        }
    }
}

fn tpv(device: &str, c: &Cycle, time: Option<String>, leap_s: Option<i32>) -> Option<Tpv> {
    if c.gga.is_none() && c.rmc.is_none() {
        return None;
    }
    let gga = c.gga.unwrap_or_default();
    let rmc = c.rmc.unwrap_or_default();
    let no_fix = gga.fix_quality == Some(0) || rmc.status == Some('V');
    let gsa_mode = c.gsa.iter().filter_map(|(_, g)| g.fix_type).max();
    let lat = gga.lat_deg.or(rmc.lat_deg);
    let lon = gga.lon_deg.or(rmc.lon_deg);
    let mode = if no_fix || lat.is_none() {
        1
    } else if let Some(m) = gsa_mode.filter(|m| (1..=3).contains(m)) {
        m
    } else if gga.alt_msl_m.is_some() {
        3
    } else {
        2
    };
    let base =
        Tpv { device: device.to_string(), mode, time, leapseconds: leap_s, ..Tpv::default() };
    if mode == 1 {
        return Some(base);
    }
    let alt = (mode == 3).then_some(()).and(gga.alt_msl_m);
    let gst = c.gst.unwrap_or_default();
    let k1 = |s: Option<f64>| s.map(|s| K95_1D * s);
    let eph =
        gst.lat_sigma_m.zip(gst.lon_sigma_m).map(|(a, b)| K95_2D * ((a * a + b * b) / 2.0).sqrt());
    Some(Tpv {
        status: gga.fix_quality.and_then(status_of_quality).or(Some(1)),
        lat,
        lon,
        alt_msl: alt,
        geoid_sep: gga.geoid_sep_m,
        alt_hae: alt.zip(gga.geoid_sep_m).map(|(a, g)| a + g),
        speed: rmc.speed_mps,
        track: rmc.course_deg,
        epy: k1(gst.lat_sigma_m),
        epx: k1(gst.lon_sigma_m),
        epv: k1(gst.alt_sigma_m).filter(|_| mode == 3),
        eph,
        ..base
    })
}

fn sky(device: &str, c: &Cycle, time: Option<String>) -> Option<Sky> {
    if c.gsv.is_empty() && c.gsa.is_empty() {
        return None;
    }
    let mut used = std::collections::BTreeSet::new();
    for (talker, g) in &c.gsa {
        let t = g.system_id.and_then(system_talker).unwrap_or(talker.as_str());
        used.extend(g.sat_ids.as_slice().iter().map(|&id| gpsd_prn(t, id).0));
    }
    // One entry per satellite (NMEA 4.10 receivers repeat a satellite per signal).
    let mut sats: BTreeMap<u16, SkySat> = BTreeMap::new();
    for (talker, s) in &c.gsv {
        let Some(id) = s.id else { continue };
        let (prn, gnssid, svid) = gpsd_prn(talker, id);
        let ss = s.snr_dbhz.map(f64::from);
        let e = sats.entry(prn).or_insert(SkySat {
            prn,
            el: s.elevation_deg.map(f64::from),
            az: s.azimuth_deg.map(f64::from),
            ss,
            used: used.contains(&prn),
            gnssid,
            svid,
        });
        if ss > e.ss {
            e.ss = ss;
        }
    }
    let dop = |f: fn(&Gsa) -> Option<f64>| c.gsa.iter().find_map(|(_, g)| f(g));
    let satellites: Vec<SkySat> = sats.into_values().collect();
    let u_sat = if satellites.is_empty() {
        used.len()
    } else {
        satellites.iter().filter(|s| s.used).count()
    };
    Some(Sky {
        device: device.to_string(),
        time,
        hdop: dop(|g| g.hdop),
        vdop: dop(|g| g.vdop),
        pdop: dop(|g| g.pdop),
        n_sat: satellites.len() as u32,
        u_sat: u_sat as u32,
        satellites,
    })
}

/// The pseudo-NMEA sentences (GGA, RMC, ZDA, and GST when the σ is fresh) gpsd would make for
/// a binary receiver's solution, talker `GP` as gpsd writes them. `leap_s` None: no time or
/// date fields (GPS time cannot be told as UTC), so no ZDA. `geoid_sep_m`: for GGA's MSL
/// altitude (None: altitude fields empty). Quality 1 / status `A` / mode `A` for a good INS
/// solution, 0 / `V` / `N` (and no position) otherwise.
pub fn pseudo_nmea(
    s: &PosSample,
    sigma: Option<&PosSigma>,
    leap_s: Option<i32>,
    geoid_sep_m: Option<f64>,
) -> Vec<String> {
    let utc = leap_s.map(|l| gps_to_utc(s.gps_ns.ns(), l));
    let utc_time = utc.and_then(|(_, tod)| UtcTime::from_tod_ns(tod));
    let date = utc.and_then(|(days, _)| {
        let (y, m, d) = civil_from_days(days);
        NmeaDate::new(u16::try_from(y).ok()?, m as u8, d as u8).ok()
    });
    let ok = s.status_ok && s.lat_rad.is_finite() && s.lon_rad.is_finite();
    let lat = ok.then(|| s.lat_rad.to_degrees());
    let lon = ok.then(|| s.lon_rad.to_degrees());
    let [n, e, _] = s.vel_ned_mps;
    let mut bodies = vec![
        Body::Gga(Gga {
            utc_time,
            lat_deg: lat,
            lon_deg: lon,
            fix_quality: Some(u8::from(ok)),
            alt_msl_m: geoid_sep_m.filter(|_| ok).map(|g| s.height_m - g),
            geoid_sep_m: geoid_sep_m.filter(|_| ok),
            ..Gga::default()
        }),
        Body::Rmc(Rmc {
            utc_time,
            status: Some(if ok { 'A' } else { 'V' }),
            lat_deg: lat,
            lon_deg: lon,
            speed_mps: ok.then(|| n.hypot(e)),
            course_deg: ok.then(|| e.atan2(n).to_degrees().rem_euclid(360.0)),
            date,
            mode: Some(if ok { 'A' } else { 'N' }),
            ..Rmc::default()
        }),
    ];
    if utc_time.is_some() {
        bodies.push(Body::Zda(Zda { utc_time, date, zone_hours: Some(0), zone_minutes: Some(0) }));
    }
    if let Some(sg) = sigma.filter(|_| ok) {
        let [sn, se, sd] = sg.position_ned_m;
        bodies.push(Body::Gst(Gst {
            utc_time,
            range_rms_m: None,
            semi_major_sigma_m: Some(sn.max(se)),
            semi_minor_sigma_m: Some(sn.min(se)),
            orientation_deg: Some(if sn >= se { 0.0 } else { 90.0 }),
            lat_sigma_m: Some(sn),
            lon_sigma_m: Some(se),
            alt_sigma_m: Some(sd),
        }));
    }
    // A body that cannot be printed (a non-finite value) is left out, as gpsd leaves out
    // what it does not know.
    bodies.into_iter().filter_map(|b| encode_to_string(&Nmea::new("GP", b)).ok()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(r: &mut GnssReports, text: &str) -> Vec<GnssOut> {
        let mut out = Vec::new();
        r.on_bytes(text.as_bytes(), Some(18), &mut out);
        out
    }

    fn sentence(talker: &str, body: Body<'_>) -> String {
        encode_to_string(&Nmea::new(talker, body)).unwrap()
    }

    fn cycle(sec: u8) -> String {
        let t = UtcTime::new(12, 0, sec, 0);
        let mut s = sentence(
            "GN",
            Body::Gga(Gga {
                utc_time: t,
                lat_deg: Some(47.5),
                lon_deg: Some(8.25),
                fix_quality: Some(4),
                num_sats: Some(3),
                hdop: Some(0.9),
                alt_msl_m: Some(400.0),
                geoid_sep_m: Some(48.5),
                ..Gga::default()
            }),
        );
        let mut ids = protocols::nmea::SatIds::default();
        ids.push(5);
        ids.push(12);
        s += &sentence(
            "GN",
            Body::Gsa(Gsa {
                selection_mode: Some('A'),
                fix_type: Some(3),
                sat_ids: ids,
                pdop: Some(1.5),
                hdop: Some(0.9),
                vdop: Some(1.2),
                system_id: Some(1),
                tdop: None,
            }),
        );
        let mut sats = protocols::nmea::GsvSats::default();
        for (id, el) in [(5, 60), (12, 30), (20, 8)] {
            sats.push(SatInView {
                id: Some(id),
                elevation_deg: Some(el),
                azimuth_deg: Some(100),
                snr_dbhz: Some(40),
            });
        }
        s += &sentence(
            "GP",
            Body::Gsv(protocols::nmea::Gsv {
                num_msgs: Some(1),
                msg_num: Some(1),
                sats_in_view: Some(3),
                sats,
                signal_id: None,
            }),
        );
        let d = NmeaDate::new(2026, 12, 23).unwrap();
        s += &sentence(
            "GN",
            Body::Rmc(Rmc {
                utc_time: t,
                status: Some('A'),
                lat_deg: Some(47.5),
                lon_deg: Some(8.25),
                speed_mps: Some(2.0),
                course_deg: Some(90.0),
                date: Some(d),
                mode: Some('R'),
                ..Rmc::default()
            }),
        );
        s
    }

    #[test]
    fn a_cycle_gives_sentences_then_tpv_and_sky_once_its_end_is_learnt() {
        let mut r = GnssReports::new("/dev/gnss", 2026);
        let first = feed(&mut r, &cycle(0));
        // Four sentences passed through; no report before the cycle end is known.
        assert_eq!(first.len(), 4);
        assert!(first.iter().all(|o| matches!(o, GnssOut::Sentence(s) if s.ends_with("\r\n"))));
        // The next GGA (new time) closes cycle 0: TPV + SKY of 12:00:00.
        let second = feed(&mut r, &cycle(1));
        let reports: Vec<_> = second
            .iter()
            .filter_map(|o| match o {
                GnssOut::Report(m) => Some((**m).clone()),
                _ => None,
            })
            .collect();
        // Cycle 0 on the GGA of cycle 1, then cycle 1 on its RMC (the learnt cycle ender).
        assert_eq!(reports.len(), 4, "{reports:?}");
        let Message::Tpv(t) = &reports[0] else { panic!("{reports:?}") };
        assert_eq!(t.time.as_deref(), Some("2026-12-23T12:00:00.000Z"));
        assert_eq!((t.mode, t.status), (3, Some(3)));
        assert_eq!((t.alt_msl, t.geoid_sep, t.alt_hae), (Some(400.0), Some(48.5), Some(448.5)));
        // RMC prints knots to 3 decimals: 0.0005 kn ≈ 0.26 mm/s.
        assert!((t.speed.unwrap() - 2.0).abs() < 3e-4 && t.track == Some(90.0), "{t:?}");
        let Message::Sky(s) = &reports[1] else { panic!("{reports:?}") };
        assert_eq!((s.n_sat, s.u_sat), (3, 2));
        assert_eq!((s.hdop, s.vdop, s.pdop), (Some(0.9), Some(1.2), Some(1.5)));
        assert!(s.satellites.iter().any(|x| x.prn == 5 && x.used && x.el == Some(60.0)));
        assert!(s.satellites.iter().any(|x| x.prn == 20 && !x.used));
        let Message::Tpv(t1) = &reports[2] else { panic!() };
        assert_eq!(t1.time.as_deref(), Some("2026-12-23T12:00:01.000Z"));
    }

    #[test]
    fn galileo_ids_map_to_gpsd_prns() {
        assert_eq!(gpsd_prn("GA", 11), (311, Some(2), Some(11)));
        assert_eq!(gpsd_prn("GN", 70), (70, Some(6), Some(6)));
        assert_eq!(gpsd_prn("GP", 7), (7, Some(0), Some(7)));
    }

    #[test]
    fn pseudo_nmea_sentences_decode_back_with_valid_checksums() {
        let s = PosSample {
            gps_ns: podd_core::clock::GpsNs(1_450_000_000 * 1_000_000_000),
            lat_rad: (-33.5f64).to_radians(),
            lon_rad: 151.25f64.to_radians(),
            height_m: 100.0,
            vel_ned_mps: [0.0, 3.0, 0.0],
            roll_rad: 0.0,
            pitch_rad: 0.0,
            azimuth_rad: 0.0,
            status_ok: true,
        };
        let sg = PosSigma {
            gps_ns: s.gps_ns,
            position_ned_m: [0.02, 0.03, 0.05],
            attitude_rad: [0.0; 3],
        };
        let lines = pseudo_nmea(&s, Some(&sg), Some(18), Some(22.0));
        assert_eq!(lines.len(), 4);
        for l in &lines {
            let m = protocols::nmea::parse_sentence(l).unwrap();
            match m.body {
                Body::Gga(g) => {
                    assert!((g.lat_deg.unwrap() + 33.5).abs() < 1e-7);
                    assert_eq!(g.alt_msl_m, Some(78.0));
                }
                Body::Rmc(r) => assert_eq!(r.course_deg, Some(90.0)),
                Body::Zda(z) => assert!(z.date.is_some()),
                Body::Gst(g) => assert_eq!(g.lon_sigma_m, Some(0.03)),
                other => panic!("{other:?}"),
            }
        }
        // Without leap seconds there is no UTC: no ZDA, empty time fields.
        let lines = pseudo_nmea(&s, None, None, None);
        assert_eq!(lines.len(), 2);
        assert!(lines[0].starts_with("$GPGGA,,"), "{}", lines[0]);
    }
}
