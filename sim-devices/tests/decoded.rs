//! The emitted byte streams, decoded with the `protocols` decoders, against the truth:
//! POS Gauss–Markov statistics, serial byte timing, NMEA rates, CAN encoder values.
#![allow(clippy::unwrap_used)]

mod common;

use common::Csv;
use podsim::world::World;
use protocols::canopen::encoder::EncoderAxisConfig;
use protocols::novatel::framer::{Event, Framer};
use protocols::novatel::messages::Message;

/// Tower crane with every POS error τ = 12 ms, so 120 s hold 10 000 τ (σ_τ/τ ≈ 1.4 %).
fn short_tau() -> podsim::scenario::Scenario {
    let mut s = common::builtin("tower-crane");
    for g in [
        &mut s.pos.errors.north_m,
        &mut s.pos.errors.east_m,
        &mut s.pos.errors.down_m,
        &mut s.pos.errors.roll_deg,
        &mut s.pos.errors.pitch_deg,
        &mut s.pos.errors.heading_deg,
    ] {
        g.tau_s = 0.012;
    }
    s
}

fn decode_pos(bytes: &[u8]) -> Vec<(protocols::novatel::header::Header, Message)> {
    let mut f = Framer::new();
    f.feed(bytes);
    let mut out = Vec::new();
    while let Some(ev) = f.poll() {
        match ev {
            Event::Frame(fr) => {
                let m = Message::decode(fr.header(), fr.body()).expect("decodes");
                out.push((*fr.header(), m));
            }
            other => panic!("clean stream has no {other:?}"),
        }
    }
    out
}

#[test]
fn decoded_pos_errors_are_gauss_markov_and_bytes_are_timed_at_the_baud() {
    let tmp = tempfile::tempdir().unwrap();
    let s = short_tau();
    let w = World::new(s.clone());
    podsim::emit::emit(w.clone(), 120_000_000_000, tmp.path()).unwrap();
    let bytes = std::fs::read(tmp.path().join("pos.bin")).unwrap();
    let frames = decode_pos(&bytes);

    // Errors = decoded − truth, per axis.
    let mut err: Vec<[f64; 6]> = Vec::new();
    let mut counts = std::collections::HashMap::<&str, usize>::new();
    for (h, m) in &frames {
        *counts.entry(m.name()).or_default() += 1;
        if let Message::InsPvaS(p) = m {
            let t = p.gps_time_ns().unwrap();
            assert_eq!(t, h.gps_time_ns(), "header and body times agree");
            let tr = w.truth(t).body;
            let (mr, nr) = tr.geodetic.radii_m();
            let dn = (p.lat_deg - tr.geodetic.lat_rad.to_degrees()).to_radians()
                * (mr + tr.geodetic.h_m);
            let de = (p.lon_deg - tr.geodetic.lon_rad.to_degrees()).to_radians()
                * (nr + tr.geodetic.h_m)
                * tr.geodetic.lat_rad.cos();
            let dd = -(p.height_m - tr.geodetic.h_m);
            let a = tr.angles;
            let dh = (p.azimuth_deg - a.azimuth_deg + 540.0).rem_euclid(360.0) - 180.0;
            err.push([dn, de, dd, p.roll_deg - a.roll_deg, p.pitch_deg - a.pitch_deg, dh]);
        }
    }
    assert_eq!(counts["INSPVAS"], 120 * 200);
    assert_eq!(counts["INSSTDEVS"], 120);
    assert_eq!(counts["TIME"], 120);
    // The TIME log tells the leap seconds: UTC offset −18 s, and its UTC agrees with the header.
    for (h, m) in &frames {
        if let Message::Time(t) = m {
            assert_eq!(t.utc_offset_s, -18.0);
            let u = podsim::gps_time::gps_ns_to_utc(h.gps_time_ns(), 18);
            assert_eq!(
                (t.utc_hour as u32, t.utc_min as u32, t.utc_ms),
                (u.hour, u.minute, u.second * 1000)
            );
        }
    }
    assert!(
        (counts["MARK1PVA"] as i64 - 3000).abs() <= 1 && counts["MARK1TIME"] == counts["MARK1PVA"]
    );
    let e = &s.pos.errors;
    let sig = [
        e.north_m.sigma,
        e.east_m.sigma,
        e.down_m.sigma,
        e.roll_deg.sigma,
        e.pitch_deg.sigma,
        e.heading_deg.sigma,
    ];
    for k in 0..6 {
        let x: Vec<f64> = err.iter().map(|v| v[k]).collect();
        let (_, sd, rho) = common::stats(&x);
        let tau = -0.005 / rho.ln();
        eprintln!("decoded axis {k}: σ {sd:.6} (spec {}), τ {tau:.5} s (spec 0.012)", sig[k]);
        assert!((sd / sig[k] - 1.0).abs() < 0.05, "axis {k}: σ {sd} vs {}", sig[k]);
        assert!((tau / 0.012 - 1.0).abs() < 0.05, "axis {k}: τ {tau}");
    }

    // Byte timing: frames back to back on the line never faster than 460800 baud, the last byte
    // at start + len × 10 / baud, and every solution out 1–3 ms after its epoch at the earliest.
    let c = Csv::read(&tmp.path().join("pos.times.csv"));
    assert_eq!(c.rows.len(), frames.len());
    let host0 = s.transports.host_start_ns;
    let start = w.start_gps_ns;
    let mut prev_end = i64::MIN;
    let mut off = 0;
    let mut rx_delay = Vec::new();
    for row in &c.rows {
        rx_delay.push((c.i64(row, "rx_host_ns") - c.i64(row, "last_byte_host_ns")) as f64);
        let len = c.i64(row, "byte_len");
        assert_eq!(c.i64(row, "byte_offset"), off);
        off += len;
        let (a, b) = (c.i64(row, "start_host_ns"), c.i64(row, "last_byte_host_ns"));
        assert_eq!(b - a, (len * 10 * 1_000_000_000 + 460_799) / 460_800);
        assert!(a >= prev_end, "line never overlaps");
        prev_end = b;
        let ready_host = c.i64(row, "ready_gps_ns") - start + host0;
        assert!(a >= ready_host);
        if c.str(row, "message") == "INSPVAS" {
            let lat = ready_host - (c.i64(row, "gps_time_ns") - start + host0);
            assert!((1_000_000..=3_000_000).contains(&lat), "latency {lat}");
        }
    }
    assert_eq!(off as usize, bytes.len());
    // Host read = last byte + 60 µs + Exp(mean 40 µs): minimum ≥ 60 µs, mean ≈ 100 µs, σ ≈ 40 µs.
    let (m, sd, _) = common::stats(&rx_delay);
    assert!(rx_delay.iter().all(|d| *d >= 60_000.0));
    assert!((m - 100_000.0).abs() < 2_000.0 && (sd - 40_000.0).abs() < 2_000.0, "{m} {sd}");
}

#[test]
fn decoded_nmea_and_can() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::builtin("tower-crane");
    let w = World::new(s.clone());
    podsim::emit::emit(w.clone(), 10_000_000_000, tmp.path()).unwrap();

    // NMEA: every sentence passes the checksum and decodes; 4 per second; bursts 50–300 ms late.
    let text = std::fs::read(tmp.path().join("gnss.nmea")).unwrap();
    let mut f = protocols::nmea::Framer::new();
    f.feed(&text);
    let mut n = 0;
    let mut gga = 0;
    let mut sky = 0;
    while let Some(ev) = f.poll() {
        match ev {
            protocols::nmea::Event::Sentence { message, .. } => {
                // GSA/GSV (the modelled sky) vary in number with the geometry.
                if matches!(message.sentence_type, "GSA" | "GSV") {
                    sky += 1;
                    continue;
                }
                n += 1;
                if let protocols::nmea::Body::Gga(g) = message.body {
                    gga += 1;
                    assert_eq!(g.fix_quality, Some(4));
                    // MSL altitude = antenna h − N: POS 90 m − lever arm z (−0.35 m up) + 12.5 m.
                    let alt = g.alt_msl_m.unwrap();
                    assert!((alt - (90.0 + 0.35 + 12.5)).abs() < 0.2, "{alt}");
                }
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!((n, gga), (40, 10));
    assert!(sky >= 10 * 4, "GSA ×2 and GSV ≥ ×2 a fix: {sky}");
    let c = Csv::read(&tmp.path().join("gnss.times.csv"));
    for row in c.rows.iter().filter(|r| c.str(r, "message") == "GGA") {
        let late = c.i64(row, "ready_gps_ns") - c.i64(row, "gps_time_ns");
        assert!((50_000_000..=300_000_000).contains(&late));
    }

    // CAN: decode each encoder TPDO in can.log and compare with the truth counts.
    let log = std::fs::read_to_string(tmp.path().join("can.log")).unwrap();
    let truth = Csv::read(&tmp.path().join("truth/encoders.csv"));
    let mut decoded = Vec::new();
    let mut exposures = 0;
    for rec in protocols::candump::parse_lines(&log) {
        let rec = rec.1.unwrap();
        for node in [17u8, 18] {
            let cfg = EncoderAxisConfig { node, ..EncoderAxisConfig::default() };
            if rec.frame.id() == u32::from(cfg.cob_id()) {
                decoded.push((node, cfg.position_counts(rec.frame.data()).unwrap()));
            }
        }
        if let Ok(Some(protocols::trigger::TriggerMessage::Exposure(_))) =
            protocols::trigger::TriggerMessage::decode(16, &rec.frame)
        {
            exposures += 1;
        }
    }
    assert_eq!(decoded.len(), truth.rows.len());
    for ((node, count), row) in decoded.iter().zip(&truth.rows) {
        assert_eq!(i64::from(*node), truth.i64(row, "node"));
        assert_eq!(*count, truth.i64(row, "count"));
    }
    assert!((exposures as i64 - 250).abs() <= 1);
}

/// RMC speed and course are the antenna's (the GNSS receiver measures its antenna), not the
/// POS point's: in helicopter-orbit's turn (≈ 0.05 rad/s) the lever arm's rotation turns the
/// antenna's course by ≈ 0.036° from the POS point's — several times RMC's 0.01° resolution.
/// Truth here: the antenna position from the world's truth and the scenario's lever arm,
/// differenced over ±1 ms.
#[test]
fn rmc_speed_and_course_are_the_antennas() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::builtin("helicopter-orbit");
    let w = World::new(s.clone());
    podsim::emit::emit(w.clone(), 10_000_000_000, tmp.path()).unwrap();
    let lever = nalgebra::Vector3::from(s.gnss.antenna_lever_arm_m);
    let ant = |t: i64| {
        let b = w.truth(t).body;
        b.ecef_m + b.geodetic.r_ecef_ned() * b.r_ned_frd * lever
    };
    let times = Csv::read(&tmp.path().join("gnss.times.csv"));
    let epochs: Vec<i64> = times
        .rows
        .iter()
        .filter(|r| times.str(r, "message") == "RMC")
        .map(|r| times.i64(r, "gps_time_ns"))
        .collect();
    let mut f = protocols::nmea::Framer::new();
    f.feed(&std::fs::read(tmp.path().join("gnss.nmea")).unwrap());
    let (mut n, mut apart) = (0, 0);
    while let Some(ev) = f.poll() {
        let protocols::nmea::Event::Sentence { message, .. } = ev else { continue };
        let protocols::nmea::Body::Rmc(r) = message.body else { continue };
        let t = epochs[n];
        n += 1;
        let h = 1_000_000;
        let r_ned_ecef = w.truth(t).body.geodetic.r_ecef_ned().transpose();
        let v = r_ned_ecef * (ant(t + h) - ant(t - h)) / (2.0 * h as f64 * 1e-9);
        let course = v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
        let speed = v.x.hypot(v.y);
        let got = r.course_deg.unwrap();
        assert!((got - course).abs() < 0.006, "RMC course {got}° vs antenna {course}°");
        assert!((r.speed_mps.unwrap() - speed).abs() < 0.01, "RMC speed vs antenna {speed}");
        let p = w.truth(t).body.vel_ned_mps;
        apart += usize::from((p.y.atan2(p.x).to_degrees().rem_euclid(360.0) - course).abs() > 0.02);
    }
    assert_eq!(n, epochs.len());
    assert!(apart * 2 > n, "the POS point's course is too close to tell ({apart} of {n} apart)");
}
