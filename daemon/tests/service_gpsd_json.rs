//! gpsd JSON protocol, sans IO: request parsing and the objects' wire form.
#![allow(clippy::unwrap_used)]

use podd::service::gpsd_json::*;
use podd_core::fusion::engine::{ExposureEo, PosSample, PosSigma, SampleQuality};
use podd_testkit::fixtures::{GPS_2017_NS, diagonal_covariance, eo_fixture, pos_fixture};
use serde_json::Value;

fn pos() -> PosSample {
    PosSample {
        lat_rad: 47.5_f64.to_radians(),
        lon_rad: (-8.25_f64).to_radians(),
        height_m: 488.5,
        azimuth_rad: (-10.0_f64).to_radians(),
        ..pos_fixture(GPS_2017_NS + 1_234_000_000)
    }
}

fn json(m: &Message) -> Value {
    let line = m.to_line();
    assert!(line.ends_with("}\r\n"), "{line:?}");
    assert!(!line.contains("null"), "{line}");
    serde_json::from_str(&line).unwrap()
}

#[test]
fn parses_the_requests_gpsd_clients_send() {
    // gpspipe -w and the Python client's first request.
    let r = parse_request_line("?WATCH={\"enable\":true,\"json\":true};\r\n");
    assert_eq!(r.len(), 1);
    let Ok(Request::Watch(Some(a))) = &r[0] else { panic!("{r:?}") };
    assert_eq!((a.enable, a.json), (Some(true), Some(true)));
    assert_eq!(parse_request_line("?POLL;"), vec![Ok(Request::Poll)]);
    assert_eq!(parse_request_line("?DEVICES;"), vec![Ok(Request::Devices)]);
    assert_eq!(parse_request_line("?VERSION;\n"), vec![Ok(Request::Version)]);
    assert_eq!(parse_request_line("?WATCH;"), vec![Ok(Request::Watch(None))]);
    // Several commands on a line, a `;` inside a JSON string.
    let r = parse_request_line("?VERSION;?WATCH={\"enable\":false,\"device\":\"a;b\"};?POLL;");
    assert_eq!(r.len(), 3, "{r:?}");
    let Ok(Request::Watch(Some(a))) = &r[1] else { panic!("{r:?}") };
    assert_eq!(a.device.as_deref(), Some("a;b"));
    assert_eq!(r[2], Ok(Request::Poll));
    // Unknown watch keys are ignored, as gpsd does.
    assert!(matches!(
        parse_request_line("?WATCH={\"enable\":true,\"foo\":1};")[0],
        Ok(Request::Watch(_))
    ));
    assert!(parse_request_line("\r\n").is_empty());
}

#[test]
fn locate_request() {
    let r = parse_request_line("?LOCATE={\"frame\":12,\"u\":100.5,\"v\":20};");
    assert_eq!(r, vec![Ok(Request::Locate(LocateArgs { frame: 12, u: 100.5, v: 20.0 }))]);
    assert_eq!(parse_request_line("?LOCATE;"), vec![Err(RequestError::MissingArgument("LOCATE"))]);
    let r = parse_request_line("?LOCATE={\"frame\":-1,\"u\":1,\"v\":2};");
    assert!(matches!(&r[0], Err(RequestError::BadArgument { command: "LOCATE", .. })), "{r:?}");
}

#[test]
fn detect_request() {
    let r = parse_request_line(r#"?DETECT={"frame":12,"id":3,"u":100.5,"v":20,"sigma_px":1.5};"#);
    let d =
        podd_core::track::Detection { frame: 12, id: Some(3), u: 100.5, v: 20.0, sigma_px: 1.5 };
    assert_eq!(r, vec![Ok(Request::Detect(d))]);
    // The id is optional.
    let r = parse_request_line(r#"?DETECT={"frame":12,"u":1,"v":2,"sigma_px":1};"#);
    assert!(matches!(&r[0], Ok(Request::Detect(d)) if d.id.is_none()), "{r:?}");
    assert_eq!(parse_request_line("?DETECT;"), vec![Err(RequestError::MissingArgument("DETECT"))]);
    for bad in [r#"{"frame":1,"u":1,"v":2}"#, r#"{"frame":1,"u":1,"v":2,"sigma_px":1,"x":0}"#] {
        let r = parse_request_line(&format!("?DETECT={bad};"));
        assert!(matches!(&r[0], Err(RequestError::BadArgument { command: "DETECT", .. })), "{r:?}");
    }
}

#[test]
fn garbage_gets_gpsd_style_errors() {
    let e = parse_request_line("?FOO;");
    assert_eq!(e, vec![Err(RequestError::Unknown("FOO".into()))]);
    assert_eq!(
        Message::error(e[0].as_ref().unwrap_err()).to_line(),
        "{\"class\":\"ERROR\",\"message\":\"Unrecognized request 'FOO'\"}\r\n"
    );
    assert!(matches!(parse_request_line("hello")[0], Err(RequestError::NotARequest(_))));
    let r = parse_request_line("?WATCH={\"enable\":tru");
    assert!(matches!(&r[0], Err(RequestError::BadArgument { command: "WATCH", .. })), "{r:?}");
    // Binary junk does not panic and is reported.
    let junk: String = (0u8..=255).map(char::from).collect();
    assert!(!parse_request_line(&junk).is_empty());
    assert!(parse_request_line("?\u{00e9}\u{00e9};").iter().all(|r| r.is_err()));
}

#[test]
fn iso8601_times() {
    assert_eq!(iso8601_utc(0, 0), "1980-01-06T00:00:00.000Z");
    assert_eq!(iso8601_utc(GPS_2017_NS, 18), "2017-01-01T00:00:00.000Z");
    assert_eq!(iso8601_utc(GPS_2017_NS + 1_234_567_890, 18), "2017-01-01T00:00:01.234Z");
    assert_eq!(iso8601_utc(GPS_2017_NS - 1, 18), "2016-12-31T23:59:59.999Z");
}

#[test]
fn tpv_from_pos_sample() {
    let sigma = PosSigma {
        gps_ns: podd_core::clock::GpsNs(0),
        position_ned_m: [0.03, 0.04, 0.05],
        attitude_rad: [0.0; 3],
    };
    let t =
        Tpv::from_pos("/dev/ttyUSB0", &pos(), Some(18), Some(&sigma), Some(1000.0), Some(47.25));
    let v = json(&Message::Tpv(t));
    assert_eq!(v["class"], "TPV");
    assert_eq!(v["device"], "/dev/ttyUSB0");
    assert_eq!(v["mode"], 3);
    assert_eq!(v["time"], "2017-01-01T00:00:01.234Z");
    assert_eq!(v["leapseconds"], 18);
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} missing in {v}"));
    assert!((f("lat") - 47.5).abs() < 1e-12);
    assert!((f("lon") + 8.25).abs() < 1e-12);
    assert_eq!(f("altHAE"), 488.5);
    assert_eq!(f("altMSL"), 488.5 - 47.25);
    // v_N 3, v_E 4, v_D −1 m/s: 5 m/s at atan2(4, 3) = 53.130102354°, climbing 1 m/s.
    assert!((f("speed") - 5.0).abs() < 1e-12);
    assert!((f("track") - 53.130_102_354_155_98).abs() < 1e-9);
    assert_eq!(f("climb"), 1.0);
    assert_eq!((f("velN"), f("velE"), f("velD")), (3.0, 4.0, -1.0));
    // 95 %: 1.96σ per axis; eph 2.4477·√((0.03² + 0.04²)/2).
    assert!((f("epx") - 1.96 * 0.04).abs() < 1e-12);
    assert!((f("epy") - 1.96 * 0.03).abs() < 1e-12);
    assert!((f("epv") - 1.96 * 0.05).abs() < 1e-12);
    assert!((f("eph") - 2.4477 * 0.035355339059327376).abs() < 1e-9);
    assert!((f("ept") - 1.96e-6).abs() < 1e-15);
}

#[test]
fn tpv_without_fix_or_leap_seconds_omits_fields() {
    let mut p = pos();
    p.status_ok = false;
    let v = json(&Message::Tpv(Tpv::from_pos("x", &p, None, None, Some(1.0), None)));
    assert_eq!(v["mode"], 1);
    for k in ["time", "lat", "lon", "altHAE", "altMSL", "ept", "eph"] {
        assert!(v.get(k).is_none(), "{k} present in {v}");
    }
    let mut p = pos();
    p.lat_rad = f64::NAN;
    let v = json(&Message::Tpv(Tpv::from_pos("x", &p, Some(18), None, None, None)));
    assert!(v.get("lat").is_none() && v.get("lon").is_some(), "{v}");
}

#[test]
fn att_from_pos_sample() {
    let v = json(&Message::Att(Att::from_pos("/dev/ttyUSB0", &pos(), Some(18))));
    assert_eq!(v["class"], "ATT");
    assert_eq!(v["time"], "2017-01-01T00:00:01.234Z");
    // Azimuth −10° is heading 350°.
    assert!((v["heading"].as_f64().unwrap() - 350.0).abs() < 1e-9);
    assert!((v["pitch"].as_f64().unwrap() + 2.25).abs() < 1e-12);
    assert!((v["roll"].as_f64().unwrap() - 1.5).abs() < 1e-12);
}

fn eo() -> ExposureEo {
    let mut e = eo_fixture(42, GPS_2017_NS + 500_000_000);
    e.exposure.sigma_ns = 2000.0;
    e.camera_ecef_m = [4_300_000.0, 600_000.0, 4_600_000.0];
    e.ecef_from_cam_wxyz = [1.0, 0.0, 0.0, 0.0];
    e.covariance = diagonal_covariance([0.02, 0.03, 0.04, 1e-4, 2e-4, 3e-4].map(|s: f64| s * s));
    e.pos = pos();
    e.gimbal_rad = [0.5, -0.25];
    e.flags.elevation = SampleQuality::Extrapolated(3000);
    e
}

#[test]
fn eo_class_and_tpv_from_eo() {
    let v = json(&Message::Eo(Box::new(Eo::from_eo("pod", &eo(), Some(18)))));
    assert_eq!(v["class"], "EO");
    assert_eq!(v["frame"], 42);
    assert_eq!(v["time"], "2017-01-01T00:00:00.500Z");
    assert_eq!(v["time_state"], "locked");
    assert_eq!(v["sigma_ned_m"], serde_json::json!([0.02, 0.03, 0.04]));
    assert!((v["sigma_att_deg"][2].as_f64().unwrap() - 3e-4_f64.to_degrees()).abs() < 1e-12);
    assert!((v["gimbal_deg"][0].as_f64().unwrap() - 0.5_f64.to_degrees()).abs() < 1e-12);
    assert_eq!(v["flags"]["elevation"]["kind"], "extrapolated");
    assert_eq!(v["degraded"], false);

    let t = json(&Message::Tpv(Tpv::from_eo("pod", &eo(), Some(18))));
    // The TPV is at mid-exposure, not at the POS sample's own time.
    assert_eq!(t["time"], "2017-01-01T00:00:00.500Z");
    assert!((t["epy"].as_f64().unwrap() - 1.96 * 0.02).abs() < 1e-12);
    assert!((t["ept"].as_f64().unwrap() - 1.96 * 2e-6).abs() < 1e-15);
}

#[test]
fn version_watch_devices_pps() {
    let v = json(&Message::Version(Version::default()));
    assert_eq!(
        (v["class"].as_str(), v["proto_major"].as_u64(), v["proto_minor"].as_u64()),
        (Some("VERSION"), Some(3), Some(14))
    );
    // gpsd 3.22's json_watch_read (checked against gpsd itself: `?WATCH={"enable":true}` there
    // answers `"json":false` and streams nothing): enable defaults to true, json/nmea/raw keep
    // their value, pps/scaled/split24/timing/device reset.
    let mut w = Watch::default();
    w.apply(&WatchArgs { enable: Some(true), ..WatchArgs::default() });
    assert!(w.enable && !w.json, "json does not follow enable");
    assert!(!w.wants(&Message::Tpv(Tpv::default())));
    w.apply(&WatchArgs { json: Some(true), pps: Some(true), ..WatchArgs::default() });
    assert!(w.enable && w.json && w.pps, "no enable: enabled");
    let v = json(&Message::Watch(w.clone()));
    assert_eq!(v["enable"], true);
    assert!(w.wants(&Message::Tpv(Tpv::default())));
    // gpsmon's request: raw 2 (json kept from before), pps.
    w.apply(&WatchArgs { raw: Some(2), pps: Some(true), ..WatchArgs::default() });
    assert_eq!((w.enable, w.json, w.raw, w.pps), (true, true, 2, true));
    w.apply(&WatchArgs { nmea: Some(true), ..WatchArgs::default() });
    assert_eq!((w.nmea, w.raw, w.pps), (true, 2, false), "raw kept, pps reset");
    assert!(w.raw_for("/dev/x", RawKind::Sentence) && w.raw_for("/dev/x", RawKind::Binary));
    assert!(w.raw_for("/dev/x", RawKind::PseudoNmea) && !w.raw_for("/dev/x", RawKind::Packet));
    w.apply(&WatchArgs {
        raw: Some(1),
        nmea: Some(false),
        json: Some(true),
        ..WatchArgs::default()
    });
    assert!(w.raw_for("/dev/x", RawKind::Packet) && !w.raw_for("/dev/x", RawKind::Binary));
    assert!(w.raw_for("/dev/x", RawKind::Sentence) && !w.raw_for("/dev/x", RawKind::PseudoNmea));
    assert!(!w.wants(&Message::Pps(TimeOffset::default())), "PPS only with pps:true");
    w.apply(&WatchArgs { device: Some("/dev/ttyS1".into()), ..WatchArgs::default() });
    let from = |d: &str| Message::Tpv(Tpv { device: d.into(), ..Tpv::default() });
    assert!(w.wants(&from("/dev/ttyS1")) && !w.wants(&from("/dev/ttyUSB0")), "device filter");
    assert!(w.raw_for("/dev/ttyS1", RawKind::Sentence) && !w.raw_for("/dev/x", RawKind::Sentence));
    assert_eq!(json(&Message::Watch(w.clone()))["device"], "/dev/ttyS1");
    w.apply(&WatchArgs::default());
    assert!(w.wants(&from("/dev/ttyUSB0")), "device resets to every device");
    w.apply(&WatchArgs { enable: Some(false), ..WatchArgs::default() });
    assert!(!w.wants(&Message::Tpv(Tpv::default())));
    assert!(!w.raw_for("/dev/x", RawKind::Sentence), "nothing raw when disabled");
    assert_eq!(hexdump_line(&[0xaa, 0x44, 0x12, 0x1c]), "aa44121c\r\n");

    let d = Device {
        path: "/dev/ttyUSB0".into(),
        driver: Some("NovAtel".into()),
        bps: Some(230400),
        ..Device::default()
    };
    let v = json(&Message::Devices(Devices { devices: vec![Tagged::new("DEVICE", d)] }));
    assert_eq!(v["devices"][0]["class"], "DEVICE");
    assert_eq!(v["devices"][0]["bps"], 230400);

    let p =
        TimeOffset::new("/dev/pps0", 1_483_228_800_000_000_000, 1_483_228_799_999_999_000 - 1, -20);
    let v = json(&Message::Pps(p));
    assert_eq!((v["real_sec"].as_i64(), v["real_nsec"].as_i64()), (Some(1_483_228_800), Some(0)));
    assert_eq!(
        (v["clock_sec"].as_i64(), v["clock_nsec"].as_i64()),
        (Some(1_483_228_799), Some(999_998_999))
    );
}
