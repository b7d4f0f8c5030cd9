//! Public KLV test vectors (`shared/testdata/klv/`, read in place) against the figures of their
//! authors' decoders, and jMISB's per-tag byte vectors.
//!
//! * `klvdata_DynamicOnlyMISMMSPacketData.bin` / `klvdata_DynamicConstantMISMMSPacketData.bin`:
//!   klvdata's two ST 0601 packets (the first valid, the second with a stored checksum 0xAA43
//!   that does not match its bytes). The expected values are what klvdata 0.0.3 and pymisb 2.0.2
//!   print for these files, run on this machine (`klvdata.StreamParser(data)` →
//!   `item.value.value`; pymisb's `pymisb.klvdata.streamparser.StreamParser` prints the same
//!   numbers, and its `packet_checksum` computes 0xC850 and 0x3E1E).
//! * `jmisb_0903.bin`: jMISB's `api/src/test/resources/0903.bin`; its
//!   `VmtiLocalSetFactoryTest` expects 5 messages, each with exactly the outer identifiers
//!   PrecisionTimeStamp, SystemName, VersionNumber, FrameNumber, FrameWidth, FrameHeight,
//!   SourceSensor, VTargetSeries, AlgorithmSeries and OntologySeries.
//! * Per-tag vectors: the bytes and values of jMISB's `st0601/*Test.java` and
//!   `st0903/vtarget/TargetLocationTest.java`, `st1201/FpEncoderTest.java` (facts, not code).
//! * ST 1107: KWIVER's `arrows/klv/tests/test_klv_1107.cxx` set bytes and expected values, and
//!   its CRC-16-CCITT vectors (`test_klv_checksum.cxx`).

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use podd_testkit::testdata;
use protocols::klv::framer::Framer;
use protocols::klv::imapb::Imapb;
use protocols::klv::st0601::{self, UasDatalink};
use protocols::klv::{ChecksumVerdict, Error, checksum16, st0903};

/// The KLV vectors folder of the real captures.
fn klv_dir() -> PathBuf {
    testdata().join("klv")
}

fn read(name: &str) -> Vec<u8> {
    let p = klv_dir().join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("test vector missing at {}: {e}", p.display()))
}

fn close(got: Option<f64>, want: f64, tol: f64, what: &str) {
    let g = got.unwrap_or_else(|| panic!("{what}: absent"));
    assert!((g - want).abs() <= tol, "{what}: {g} vs {want} (tol {tol})");
}

/// klvdata's / pymisb's figures for the dynamic tags both klvdata packets carry.
fn check_dynamic(p: &UasDatalink) {
    // 2009-01-12 22:08:22 UTC per klvdata's DateTimeElementParser; bytes 00 04 60 50 58 4E 01 80.
    assert_eq!(p.precision_time_stamp_us, Some(1_231_798_102_000_000));
    let t = 1e-9;
    close(p.platform_heading_deg, 159.97436484321355, t, "heading");
    close(p.platform_pitch_deg, -0.4315317239905987, t, "pitch");
    close(p.platform_roll_deg, 3.4058656575212893, t, "roll");
    close(p.sensor_latitude_deg, 60.176822966978335, t, "sensor lat");
    close(p.sensor_longitude_deg, 128.42675904204452, t, "sensor lon");
    close(p.sensor_true_altitude_m, 14190.719462882427, t, "sensor alt");
    close(p.sensor_horizontal_fov_deg, 144.5712977798123, t, "hfov");
    close(p.sensor_vertical_fov_deg, 152.64362554360267, t, "vfov");
    close(p.sensor_relative_azimuth_deg, 160.71921143697557, t, "rel az");
    close(p.sensor_relative_elevation_deg, -168.79232483394085, t, "rel el");
    close(p.slant_range_m, 68590.98329874477, t, "slant range");
    close(p.target_width_m, 722.8198672465096, t, "target width");
    close(p.frame_center_latitude_deg, -10.542388633146132, t, "fc lat");
    close(p.frame_center_longitude_deg, 29.15789012292302, t, "fc lon");
    close(p.frame_center_elevation_m, 3216.0372320134275, t, "fc elev");
}

#[test]
fn klvdata_valid_packet_decodes_to_klvdata_values_and_reencodes_bit_for_bit() {
    let raw = read("klvdata_DynamicOnlyMISMMSPacketData.bin");
    let d = st0601::decode(&raw).expect("decode");
    assert_eq!(d.checksum, ChecksumVerdict::Valid);
    let p = &d.set;
    check_dynamic(p);
    close(p.sensor_relative_roll_deg, 0.0, 0.0, "rel roll");
    assert_eq!(p.uas_ls_version, Some(6)); // klvdata: UASLSVersionNumber 6.0
    assert!(p.mission_id.is_none() && p.security.is_none() && p.unknown.is_empty());
    assert_eq!(p.to_bytes(), raw, "re-encoding differs");
}

#[test]
fn klvdata_bad_checksum_packet_is_reported_and_reencodes_with_the_right_checksum() {
    let raw = read("klvdata_DynamicConstantMISMMSPacketData.bin");
    let d = st0601::decode(&raw).expect("decode");
    // klvdata/pymisb packet_checksum: 0x3E1E; the packet stores 0xAA43.
    assert_eq!(d.checksum, ChecksumVerdict::Mismatch { stored: 0xAA43, computed: 0x3E1E });
    let p = &d.set;
    check_dynamic(p);
    close(p.sensor_relative_roll_deg, 176.86543764939194, 1e-9, "rel roll");
    assert_eq!(p.mission_id.as_deref(), Some("Mission 12"));
    assert_eq!(p.platform_designation.as_deref(), Some("Predator"));
    assert_eq!(p.image_source_sensor.as_deref(), Some("EO Nose"));
    assert_eq!(p.image_coordinate_system.as_deref(), Some("Geodetic WGS84"));
    assert_eq!(p.uas_ls_version, Some(6));
    // Tag 48 as klvdata splits it: 01=01 (UNCLASSIFIED), 02=07, 03='//USA', 0c=07,
    // 0d=00 55 00 53 00 41 (UTF-16BE "USA"), 16=00 0a.
    let s = p.security.as_ref().expect("security LS");
    assert_eq!(s.classification, Some(1));
    assert_eq!(s.classifying_country_coding_method, Some(7));
    assert_eq!(s.classifying_country.as_deref(), Some("//USA"));
    assert_eq!(s.object_country_coding_method, Some(7));
    assert_eq!(s.object_country_codes.as_deref(), Some("USA"));
    assert_eq!(s.version, Some(10));
    // Tag 94 (MIIS core identifier) is not decoded here: kept raw, 34 bytes.
    assert_eq!(p.unknown.len(), 1);
    assert_eq!((p.unknown[0].tag, p.unknown[0].value.len()), (94, 34));
    let again = p.to_bytes();
    assert_eq!(again.len(), raw.len());
    assert_eq!(again[..raw.len() - 2], raw[..raw.len() - 2], "re-encoding differs");
    assert_eq!(again[raw.len() - 2..], [0x3E, 0x1E]);
    assert!(st0601::decode(&again).unwrap().checksum.is_valid());
}

#[test]
fn checksum_matches_the_st0601_running_sum() {
    // Whole-packet sums through the checksum's length byte, as klvdata computes them.
    let good = read("klvdata_DynamicOnlyMISMMSPacketData.bin");
    assert_eq!(checksum16(&good[..good.len() - 2]), 0xC850);
    let bad = read("klvdata_DynamicConstantMISMMSPacketData.bin");
    assert_eq!(checksum16(&bad[..bad.len() - 2]), 0x3E1E);
}

#[test]
fn jmisb_0903_bin_has_five_vmti_packets_with_jmisbs_outer_tags_and_reencodes() {
    let raw = read("jmisb_0903.bin");
    let mut f = Framer::default();
    f.feed(&raw);
    f.finish();
    let mut packets = Vec::new();
    while let Some(p) = f.poll() {
        assert_eq!(p.key, st0903::KEY);
        packets.push(p.bytes);
    }
    assert_eq!(packets.len(), 5, "jMISB testNumberMessages expects 5");
    assert_eq!(f.stats().skipped_bytes, 0);
    let mut ids = Vec::new();
    for (i, pkt) in packets.iter().enumerate() {
        let d = st0903::decode(pkt).unwrap_or_else(|e| panic!("packet {i}: {e}"));
        assert_eq!(d.checksum, ChecksumVerdict::Valid, "packet {i}");
        let s = &d.set;
        // jMISB's outer identifiers: 2, 3, 4, 7, 8, 9, 10, 101, 102, 103 and nothing else.
        assert!(s.precision_time_stamp_us.is_some());
        assert!(s.system_name.is_some() && s.version.is_some() && s.frame_number.is_some());
        assert!(s.frame_width_px.is_some() && s.frame_height_px.is_some());
        assert!(s.source_sensor.is_some() && s.targets.is_some());
        assert!(s.total_targets.is_none() && s.reported_targets.is_none());
        assert!(s.horizontal_fov_deg.is_none() && s.vertical_fov_deg.is_none());
        let unknown: Vec<u64> = s.unknown.iter().map(|r| r.tag).collect();
        assert_eq!(unknown, [102, 103], "packet {i}");
        // Values read off the bytes (hexdump of the file): e.g. packet 0 is
        // 03 18 "Example Targeting System", 04 01 04, 07 01 01, 08 02 03e8, 09 02 0258,
        // 0a 07 "EO Nose", 65 2c <two VTarget packs>.
        assert_eq!(s.system_name.as_deref(), Some("Example Targeting System"));
        assert_eq!(s.version, Some(4));
        assert_eq!(s.frame_number, Some(1)); // 07 01 01 in all five
        assert_eq!((s.frame_width_px, s.frame_height_px), (Some(1000), Some(600)));
        assert_eq!(s.source_sensor.as_deref(), Some("EO Nose"));
        let targets = s.targets.as_ref().unwrap();
        assert_eq!(targets.len(), 2);
        for t in targets {
            ids.push(t.id);
            // Every pack: 01 centroid, 02 top-left, 03 bottom-right, 05 confidence, 6b (107,
            // VObject series) empty.
            assert!(t.centroid_pixel.is_some() && t.bbox_top_left_pixel.is_some());
            assert!(t.bbox_bottom_right_pixel.is_some() && t.confidence_pct.is_some());
            assert_eq!(t.unknown.len(), 1);
            assert_eq!((t.unknown[0].tag, t.unknown[0].value.len()), (107, 0));
            let (tl, br) = (t.bbox_top_left_pixel.unwrap(), t.bbox_bottom_right_pixel.unwrap());
            // (jMISB's example data has top-left after bottom-right in some packs.)
            assert!(tl <= 1000 * 600 && br <= 1000 * 600, "bbox {tl}, {br} outside the frame");
        }
        assert_eq!(&s.to_bytes(), pkt, "packet {i} re-encoding differs");
    }
    assert_eq!(ids, (0..10).collect::<Vec<_>>());
    let t0 = &st0903::decode(&packets[0]).unwrap().set.targets.unwrap()[0];
    // 15 00 | 01 03 05ea12 | 02 03 08127a | 03 03 063fd6 | 05 01 0f | 6b 00
    assert_eq!(t0.centroid_pixel, Some(0x05EA12));
    assert_eq!(t0.bbox_top_left_pixel, Some(0x08127A));
    assert_eq!(t0.bbox_bottom_right_pixel, Some(0x063FD6));
    assert_eq!(t0.confidence_pct, Some(15));
}

/// One jMISB ST 0601 per-tag vector: `value` encodes to `bytes`, and `bytes` decode to `value`
/// within `tol` (jMISB's own delta, or half a step when jMISB states none).
struct TagVector {
    tag: u64,
    bytes: &'static [u8],
    value: f64,
    tol: f64,
}

const fn v(tag: u64, bytes: &'static [u8], value: f64, tol: f64) -> TagVector {
    TagVector { tag, bytes, value, tol }
}

#[test]
fn jmisb_st0601_per_tag_vectors() {
    let table = [
        // PlatformHeadingAngleTest
        v(5, &[0x00, 0x00], 0.0, 0.0),
        v(5, &[0xFF, 0xFF], 360.0, 0.0),
        v(5, &[0x71, 0xC2], 159.9744, 0.0028),
        // PlatformPitchAngleTest (delta 0.000305)
        v(6, &[0x80, 0x01], -20.0, 0.0),
        v(6, &[0x7F, 0xFF], 20.0, 0.0),
        v(6, &[0xFD, 0x3D], -0.4315251, 0.000305),
        // PlatformRollAngleTest (delta 0.0007625)
        v(7, &[0x80, 0x01], -50.0, 0.0),
        v(7, &[0x08, 0xB8], 3.405814, 0.0007625),
        // SensorLatitudeTest / SensorLongitudeTest
        v(13, &[0x80, 0x00, 0x00, 0x01], -90.0, 0.0),
        v(13, &[0x7F, 0xFF, 0xFF, 0xFF], 90.0, 0.0),
        v(13, &[0x55, 0x95, 0xB6, 0x6D], 60.1768229669783, 42e-9),
        v(14, &[0x80, 0x00, 0x00, 0x01], -180.0, 0.0),
        v(14, &[0x5B, 0x53, 0x60, 0xC4], 128.426759042045, 84e-9),
        // SensorTrueAltitudeTest
        v(15, &[0x00, 0x00], -900.0, 0.0),
        v(15, &[0xFF, 0xFF], 19000.0, 0.0),
        v(15, &[0xC2, 0x21], 14190.72, 0.01),
        // HorizontalFovTest
        v(16, &[0xFF, 0xFF], 180.0, 0.0),
        v(16, &[0xCD, 0x9C], 144.5713, 0.0001),
        // SensorRelativeAzimuthTest / SensorRelativeElevationTest
        v(18, &[0xFF, 0xFF, 0xFF, 0xFF], 360.0, 0.0),
        v(18, &[0x72, 0x4A, 0x0A, 0x20], 160.719211474396, 42e-9),
        v(19, &[0x80, 0x00, 0x00, 0x01], -180.0, 0.0),
        v(19, &[0x87, 0xF8, 0x4B, 0x86], -168.792324833941, 42e-9),
        // SlantRangeTest / GroundRangeTest
        v(21, &[0xFF, 0xFF, 0xFF, 0xFF], 5_000_000.0, 0.0),
        v(21, &[0x03, 0x83, 0x09, 0x26], 68590.98329874477, 0.0006),
        v(57, &[0xB3, 0x8E, 0xAC, 0xF1], 3506979.03160634, 0.0006),
        // CornerOffsetTest
        v(26, &[0x80, 0x01], -0.075, 0.0),
        v(27, &[0x7F, 0xFF], 0.075, 0.0),
        v(26, &[0xC0, 0x6E], -0.037249367, 1.2e-6),
        // TargetErrorEstimateCe90Test
        v(45, &[0xFF, 0xFF], 4095.0, 0.0),
        v(45, &[0x1A, 0x95], 425.215152, 0.00001),
        // PlatformGroundSpeedTest
        v(56, &[0x8C], 140.0, 0.0),
        // PlatformPitchAngleFullTest / PlatformRollAngleFullTest
        v(90, &[0x80, 0x00, 0x00, 0x01], -90.0, 0.0),
        v(90, &[0xFF, 0x62, 0xE2, 0xF2], -0.43152510208614414, 21e-9),
        v(91, &[0x04, 0xD8, 0x04, 0xDF], 3.4058139815022304, 21e-9),
    ];
    for TagVector { tag, bytes, value, tol } in table {
        let m = st0601::mapping(tag).unwrap();
        let got = m.from_wire(bytes);
        assert!(
            (got - value).abs() <= tol.max(1e-9),
            "tag {tag}: {bytes:02x?} → {got}, jMISB {value}"
        );
        let wire = m.to_wire(value).unwrap();
        assert_eq!(&wire.to_be_bytes()[8 - bytes.len()..], bytes, "tag {tag}: {value} encodes");
        // And through a whole packet: decoded into the tag's field, re-encoded bit for bit.
        let mut pkt = st0601::KEY.to_vec();
        pkt.push((2 + bytes.len() + 4) as u8);
        pkt.extend_from_slice(&[tag as u8, bytes.len() as u8]);
        pkt.extend_from_slice(bytes);
        pkt.extend_from_slice(&[0x01, 0x02]);
        let sum = checksum16(&pkt);
        pkt.extend_from_slice(&sum.to_be_bytes());
        let d = st0601::decode(&pkt).unwrap();
        assert!(d.checksum.is_valid());
        assert_eq!(d.set.mapped_value(tag), Some(got), "tag {tag}");
        assert_eq!(d.set.to_bytes(), pkt, "tag {tag}");
    }
    // Error values (jMISB: 0x8000 / 0x80000000 is "out of range", shown as +∞; NaN here).
    for (tag, bytes) in
        [(6u64, &[0x80u8, 0x00][..]), (13, &[0x80, 0, 0, 0]), (90, &[0x80, 0, 0, 0])]
    {
        let m = st0601::mapping(tag).unwrap();
        assert!(m.from_wire(bytes).is_nan(), "tag {tag}");
        assert_eq!(&m.to_wire(f64::INFINITY).unwrap().to_be_bytes()[8 - bytes.len()..], bytes);
        assert_eq!(&m.to_wire(f64::NAN).unwrap().to_be_bytes()[8 - bytes.len()..], bytes);
    }
}

#[test]
fn jmisb_precision_time_stamp_vector() {
    // PrecisionTimeStampTest: 00 04 59 f4 a6 aa 4a a8 = 1224807209913000 µs (2008-10-24 00:13:29.913).
    let mut pkt = st0601::KEY.to_vec();
    let items = [0x02, 0x08, 0x00, 0x04, 0x59, 0xF4, 0xA6, 0xAA, 0x4A, 0xA8];
    pkt.push((items.len() + 4) as u8);
    pkt.extend_from_slice(&items);
    pkt.extend_from_slice(&[0x01, 0x02]);
    let sum = checksum16(&pkt);
    pkt.extend_from_slice(&sum.to_be_bytes());
    let d = st0601::decode(&pkt).unwrap();
    assert!(d.checksum.is_valid());
    assert_eq!(d.set.precision_time_stamp_us, Some(1_224_807_209_913_000));
    assert_eq!(d.set.to_bytes(), pkt);
}

#[test]
fn jmisb_location_pack_and_imapb_vectors() {
    // st0903/vtarget/TargetLocationTest: LocationPack(-10.5423886331461, 29.157890122923, 3216.0)
    // → 27 ba 93 02 34 4a 1a df 10 14; with σ (0.1, 3.0, 649.9) → + 00 03 00 60 51 3c;
    // with ρ (-1.0, 0.0, 0.5) → + 00 00 40 00 60 00 (from LocationPackTest's values).
    let loc = [0x27, 0xBA, 0x93, 0x02, 0x34, 0x4A, 0x1A, 0xDF, 0x10, 0x14];
    let sig = [0x00, 0x03, 0x00, 0x60, 0x51, 0x3C];
    let rho = [0x00, 0x00, 0x40, 0x00, 0x60, 0x00];
    let [lat, lon, hae, s, r] = st0903::location_mappings();
    let mut out = Vec::new();
    lat.encode(-10.5423886331461, &mut out);
    lon.encode(29.157890122923, &mut out);
    hae.encode(3216.0, &mut out);
    assert_eq!(out, loc);
    out.clear();
    for x in [0.1, 3.0, 649.9] {
        s.encode(x, &mut out);
    }
    assert_eq!(out, sig);
    out.clear();
    for x in [-1.0, 0.0, 0.5] {
        r.encode(x, &mut out);
    }
    assert_eq!(out, rho);
    // Decoding within jMISB's deltas (lat/lon 0.0001, HAE 0.02, σ 0.03, ρ 0.001).
    assert!((lat.decode_f64(&loc[0..4]).unwrap() + 10.5423886331461).abs() < 1e-4);
    assert!((lon.decode_f64(&loc[4..8]).unwrap() - 29.157890122923).abs() < 1e-4);
    assert!((hae.decode_f64(&loc[8..10]).unwrap() - 3216.0).abs() < 0.02);
    assert!((s.decode_f64(&sig[4..6]).unwrap() - 649.9).abs() < 0.03);
    assert!((r.decode_f64(&rho[4..6]).unwrap() - 0.5).abs() < 0.001);
    // st1201/FpEncoderTest: IMAPB(0, 1e9, 8 bytes), π → 00 00 00 06 48 7e 7c 06; +∞ → C8…,
    // NaN → D0…; out of range (IMAPB(-100, 100, 4)): −500 → E0 00 00 00.
    let m = Imapb::new(0.0, 1e9, 8).unwrap();
    #[allow(clippy::approx_constant)] // jMISB's value, not π
    let jmisb_pi = 3.14159;
    out.clear();
    m.encode(jmisb_pi, &mut out);
    assert_eq!(out, [0x00, 0x00, 0x00, 0x06, 0x48, 0x7E, 0x7C, 0x06]);
    assert!((m.decode_f64(&out).unwrap() - jmisb_pi).abs() <= m.precision());
    out.clear();
    m.encode(f64::INFINITY, &mut out);
    assert_eq!(out[0], 0xC8);
    assert_eq!(m.decode_f64(&out).unwrap(), f64::INFINITY);
    out.clear();
    m.encode(f64::NAN, &mut out);
    assert_eq!(out[0], 0xD0);
    assert!(m.decode_f64(&out).unwrap().is_nan());
    let m = Imapb::new(-100.0, 100.0, 4).unwrap();
    out.clear();
    m.encode(-500.0, &mut out);
    assert_eq!(out, [0xE0, 0, 0, 0]);
}

#[test]
fn jmisb_vtarget_series_vector() {
    // st0903/VTargetSeriesTest: two packs, id 1 with priority (tag 4) 27, id 2 with HAE
    // (tag 12) 2a 94 = 10000.0 m, centroid row (19) 872, column (20) 1137.
    let series = [
        4, 0x01, 0x04, 0x01, 0x1B, 13, 0x02, 0x0C, 0x02, 0x2A, 0x94, 0x13, 0x02, 0x03, 0x68, 0x14,
        0x02, 0x04, 0x71,
    ];
    let mut body = vec![0x65, series.len() as u8];
    body.extend_from_slice(&series);
    let mut pkt = st0903::KEY.to_vec();
    pkt.push((body.len() + 4) as u8);
    pkt.extend_from_slice(&body);
    pkt.extend_from_slice(&[0x01, 0x02]);
    let sum = checksum16(&pkt);
    pkt.extend_from_slice(&sum.to_be_bytes());
    let d = st0903::decode(&pkt).unwrap();
    let t = d.set.targets.as_ref().unwrap();
    assert_eq!(t.len(), 2);
    assert_eq!(t[0].id, 1);
    assert_eq!((t[0].unknown[0].tag, t[0].unknown[0].value.as_slice()), (4, &[27u8][..]));
    assert_eq!(t[1].id, 2);
    assert_eq!((t[1].centroid_row_px, t[1].centroid_column_px), (Some(872), Some(1137)));
    let hae = Imapb::new(-900.0, 19_000.0, 2).unwrap();
    assert!((hae.decode_f64(&t[1].unknown[0].value).unwrap() - 10000.0).abs() <= hae.precision());
    assert_eq!(d.set.to_bytes(), pkt);
}

#[test]
fn strict_decoding_errors() {
    let raw = read("klvdata_DynamicOnlyMISMMSPacketData.bin");
    // Wrong key.
    let mut k = raw.clone();
    k[15] = 1;
    assert!(matches!(st0601::decode(&k), Err(Error::WrongKey { .. })));
    // Every truncation is an error, never a panic.
    for n in 0..raw.len() {
        assert!(st0601::decode(&raw[..n]).is_err(), "truncated to {n} decoded");
    }
    // Trailing bytes.
    let mut t = raw.clone();
    t.push(0);
    assert_eq!(st0601::decode(&t), Err(Error::TrailingBytes(1)));
    // A wrong-length value: heading (tag 5) with 3 bytes.
    let mut p = st0601::KEY.to_vec();
    let items = [0x05, 0x03, 0x00, 0x00, 0x00];
    p.push(items.len() as u8);
    p.extend_from_slice(&items);
    assert!(matches!(st0601::decode(&p), Err(Error::BadLength { tag: 5, .. })));
    // Duplicate tag.
    let mut p = st0601::KEY.to_vec();
    let items = [0x41, 0x01, 0x13, 0x41, 0x01, 0x13];
    p.push(items.len() as u8);
    p.extend_from_slice(&items);
    assert_eq!(st0601::decode(&p), Err(Error::DuplicateTag(65)));
    // Checksum not last.
    let mut p = st0601::KEY.to_vec();
    let items = [0x01, 0x02, 0x00, 0x00, 0x41, 0x01, 0x13];
    p.push(items.len() as u8);
    p.extend_from_slice(&items);
    assert_eq!(st0601::decode(&p), Err(Error::ChecksumNotLast));
    // No checksum: decoded, verdict Missing.
    let mut p = st0601::KEY.to_vec();
    p.extend_from_slice(&[3, 0x41, 0x01, 0x13]);
    assert_eq!(st0601::decode(&p).unwrap().checksum, ChecksumVerdict::Missing);
}

/// KWIVER's `arrows/klv/tests/test_klv_1107.cxx`: the ST 1107 local set bytes and the values
/// KWIVER's reader expects (facts; KWIVER's test has the bare set, so it is wrapped here in the
/// key, length and checksum).
const KWIVER_1107_ITEMS: &[u8] = &[
    0x01, 0x03, 0x0A, 0x0B, 0x00, 0x02, 0x03, 0x0A, 0x0C, 0x00, 0x03, 0x03, 0x0A, 0x0D,
    0x00, //
    0x04, 0x03, 0x0A, 0x0B, 0x00, 0x05, 0x03, 0x0A, 0x0C, 0x00, 0x06, 0x03, 0x0A, 0x0D,
    0x00, //
    0x07, 0x02, 0x42, 0x00, 0x08, 0x02, 0x42, 0x00, 0x09, 0x02, 0x42, 0x00, //
    0x0A, 0x02, 0x43, 0x00, 0x0B, 0x02, 0x43, 0x00, 0x0C, 0x02, 0x43, 0x00, //
    0x0D, 0x02, 0x44, 0x00, 0x0E, 0x02, 0x45, 0x00, 0x0F, 0x02, 0x46, 0x00, //
    0x10, 0x01, 0x70, 0x11, 0x01, 0x71, 0x12, 0x01, 0x72, //
    0x13, 0x02, 0x30, 0x00, 0x14, 0x02, 0x31, 0x00, 0x15, 0x01, 0x20, //
    0x16, 0x04, 0x3F, 0x80, 0x00, 0x00, 0x17, 0x04, 0x40, 0x00, 0x00, 0x00, //
    0x18, 0x04, 0x40, 0x40, 0x00, 0x00, 0x19, 0x04, 0x40, 0x80, 0x00, 0x00, //
    0x1A, 0x04, 0x40, 0xA0, 0x00, 0x00, 0x1B, 0x04, 0x40, 0xC0, 0x00, 0x00, //
    0x1C, 0x04, 0x40, 0xE0, 0x00, 0x00, 0x1D, 0x04, 0x41, 0x00, 0x00, 0x00, //
    0x1E, 0x04, 0x41, 0x10, 0x00, 0x00, 0x1F, 0x04, 0x41, 0x20, 0x00, 0x00, //
    0x20, 0x00, 0x21, 0x00, //
    0x22, 0x02, 0x02, 0xD0, 0x23, 0x02, 0x04, 0x38, 0x24, 0x01, 0x40, 0x25, 0x01, 0x60, //
    0x26, 0x01, 0x01, 0x27, 0x04, 0x41, 0x30, 0x00, 0x00, 0x28, 0x04, 0x41, 0x40, 0x00,
    0x00, //
    0x29, 0x04, 0x41, 0x50, 0x00, 0x00, 0x2A, 0x04, 0x41, 0x60, 0x00, 0x00, //
    0x2B, 0x08, 0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x2C, 0x01, 0x04, //
    0x2E, 0x01, 0x25, 0x2F, 0x02, 0x01, 0x00,
];

#[test]
fn kwiver_st1107_vector_decodes_to_kwivers_values_and_reencodes_bit_for_bit() {
    use protocols::klv::st1107::{self, Imapped};
    let mut pkt = st1107::KEY.to_vec();
    protocols::klv::ber::write_length(KWIVER_1107_ITEMS.len() + 4, &mut pkt);
    pkt.extend_from_slice(KWIVER_1107_ITEMS);
    pkt.extend_from_slice(&[45, 2]);
    let crc = st1107::crc16_ccitt(&pkt);
    pkt.extend_from_slice(&crc.to_be_bytes());
    let d = st1107::decode(&pkt).expect("decode");
    assert!(d.checksum.is_valid());
    let s = &d.set;
    let im = |v: f64, n: u8| Some(Imapped::new(v, n));
    assert_eq!(
        s.sensor_ecef_position_m,
        [im(-831506944.0, 3), im(-831441408.0, 3), im(-831375872.0, 3)]
    );
    assert_eq!(s.sensor_ecef_velocity_m_s, [im(-19858.0, 3), im(-19856.0, 3), im(-19854.0, 3)]);
    assert_eq!(s.sensor_absolute_azimuth_semicircles, im(1.03125, 2));
    assert_eq!(s.sensor_absolute_pitch_semicircles, im(0.03125, 2));
    assert_eq!(s.sensor_absolute_roll_semicircles, im(0.03125, 2));
    assert_eq!(s.sensor_absolute_rate_semicircles_s, [im(0.046875, 2); 3]);
    assert_eq!(s.boresight_offset_m, [im(244.0, 2), im(252.0, 2), im(260.0, 2)]);
    assert_eq!(
        s.boresight_delta_angle_semicircles,
        [im(0.1875, 1), im(0.19140625, 1), im(0.1953125, 1)]
    );
    assert_eq!(s.principal_point_offset_y_mm, im(-1.0, 2));
    assert_eq!(s.principal_point_offset_x_mm, im(-0.5, 2));
    assert_eq!(s.effective_focal_length_mm, im(4096.0, 1));
    assert_eq!(s.radial_distortion, [Some(1.0), Some(2.0), Some(3.0), Some(4.0)]);
    assert_eq!(s.tangential_distortion, [Some(5.0), Some(6.0), Some(7.0)]);
    assert_eq!(
        (s.differential_scale, s.skewness, s.slant_range_m),
        (Some(8.0), Some(9.0), Some(10.0))
    );
    assert_eq!((s.image_rows, s.image_columns), (Some(720), Some(1080)));
    let px = s.pixel_size_x_mm.unwrap().value;
    let py = s.pixel_size_y_mm.unwrap().value;
    assert!((px - 0.0626).abs() < 1e-12 && (py - 0.09385).abs() < 1e-12, "{px} {py}");
    assert_eq!(s.slant_range_pedigree, Some(1)); // measured
    assert_eq!((s.line_coordinate, s.sample_coordinate), (Some(11.0), Some(12.0)));
    assert_eq!((s.lrf_divergence, s.radial_distortion_valid_range_mm), (Some(13.0), Some(14.0)));
    assert_eq!(s.precision_time_stamp_us, Some(0x0001_0203_0405_0607));
    assert_eq!(s.document_version, Some(4));
    assert_eq!(s.leap_seconds, Some(37));
    assert_eq!(s.effective_focal_length_extended_mm, im(1024.0, 2));
    // SDCC-FLP (32) and the generalized transformation LS (33): kept raw (both empty here).
    let raw: Vec<(u64, usize)> = s.unknown.iter().map(|r| (r.tag, r.value.len())).collect();
    assert_eq!(raw, [(32, 0), (33, 0)]);
    assert_eq!(s.to_bytes(), pkt, "re-encoding differs");
    // A flipped byte makes the CRC fail.
    let mut bad = pkt.clone();
    bad[20] ^= 0x01;
    assert!(matches!(
        st1107::decode(&bad).map(|d| d.checksum),
        Ok(ChecksumVerdict::Mismatch { .. }) | Err(_)
    ));
}

#[test]
fn crc16_ccitt_matches_the_misp_handbook_vectors() {
    // KWIVER's test_klv_checksum.cxx, citing the MISP Motion Imagery Handbook p. 126.
    use protocols::klv::st1107::crc16_ccitt;
    assert_eq!(crc16_ccitt(&[]), 0x1D0F);
    assert_eq!(crc16_ccitt(b"A"), 0x9479);
    assert_eq!(crc16_ccitt(&[0x03, 0x05, 0x0B]), 0x06C2);
    assert_eq!(crc16_ccitt(&[b'A'; 256]), 0xE938);
    assert_eq!(crc16_ccitt(b"123456789"), 0xE5CC);
}
