//! Property tests of the KLV codecs: decoders never panic on arbitrary bytes or on truncated and
//! damaged packets; the framer finds every packet between garbage whatever the chunking; and
//! encode → decode round trips stay within each tag's quantisation for random in-range values.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use podd_testkit::testdata;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use protocols::klv::framer::Framer;
use protocols::klv::imapb::Imapb;
use protocols::klv::set::{RawItem, Reader};
use protocols::klv::st0102::SecurityLocalSet;
use protocols::klv::st0601::{self, UasDatalink};
use protocols::klv::st0903::{self, TargetLocation, VTarget, VTracker, VelocityPack, VmtiLocalSet};
use protocols::klv::st1107::{self, Imapped, MetricGeopositioning};
use protocols::klv::{ber, checksum16};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..ProptestConfig::default()
    }
}

/// The KLV vectors folder of the real captures.
fn klv_dir() -> PathBuf {
    testdata().join("klv")
}

fn vectors() -> Vec<Vec<u8>> {
    let mut v = Vec::new();
    for n in
        ["klvdata_DynamicOnlyMISMMSPacketData.bin", "klvdata_DynamicConstantMISMMSPacketData.bin"]
    {
        v.push(std::fs::read(klv_dir().join(n)).expect("test vector"));
    }
    let vmti = std::fs::read(klv_dir().join("jmisb_0903.bin")).expect("test vector");
    let mut f = Framer::default();
    f.feed(&vmti);
    f.finish();
    while let Some(p) = f.poll() {
        v.push(p.bytes);
    }
    assert_eq!(v.len(), 7);
    v
}

/// Every decoder on `bytes`: none may panic.
fn decode_all(bytes: &[u8]) {
    let _ = st0601::decode(bytes);
    let _ = st0903::decode(bytes);
    let _ = st1107::decode(bytes);
    let _ = SecurityLocalSet::decode(bytes);
    let _ = SecurityLocalSet::decode_items(bytes);
    let _ = VmtiLocalSet::decode_items(bytes);
    // As the value of ST 0601 tag 74 (the nested VMTI), and as a VTarget series.
    for tag in [74u8, 101] {
        let mut v = vec![tag];
        ber::write_length(bytes.len(), &mut v);
        v.extend_from_slice(bytes);
        let _ = VmtiLocalSet::decode_items(&v);
        let mut p = st0601::KEY.to_vec();
        ber::write_length(v.len(), &mut p);
        p.extend_from_slice(&v);
        let _ = st0601::decode(&p);
    }
    let _ = Reader::new(bytes).count();
    let _ = ber::read_length(bytes);
    let _ = ber::read_oid(bytes);
    for key in [st0601::KEY, st0903::KEY, st1107::KEY] {
        let mut p = key.to_vec();
        ber::write_length(bytes.len(), &mut p);
        p.extend_from_slice(bytes);
        let _ = st0601::decode(&p);
        let _ = st0903::decode(&p);
        let _ = st1107::decode(&p);
    }
}

fn mapped_range(tag: u64) -> (f64, f64) {
    match st0601::mapping(tag).unwrap() {
        st0601::Mapping::Unsigned { min, max, .. } => (min, max),
        st0601::Mapping::Signed { range, .. } => (-range, range),
    }
}

fn mapped_tags() -> Vec<u64> {
    st0601::KNOWN_TAGS.iter().copied().filter(|&t| st0601::mapping(t).is_some()).collect()
}

fn set_field(p: &mut UasDatalink, tag: u64, v: f64) {
    *p.mapped_value_mut(tag).unwrap_or_else(|| panic!("tag {tag} has no field")) = Some(v);
}

fn text() -> impl Strategy<Value = String> {
    "[ -~]{1,40}|[\u{00E0}-\u{00FF}\u{4E00}-\u{4E20}]{1,20}"
}

prop_compose! {
    fn uas_packet()(
        fractions in prop::collection::vec(0.0f64..=1.0, 50),
        present in prop::collection::vec(any::<bool>(), 50),
        t in any::<u64>(),
        strings in prop::collection::vec(prop::option::of(text()), 5),
        flag in prop::option::of(any::<u8>()),
        security in any::<bool>(),
        unknown in prop::collection::btree_map(92u64..300, prop::collection::vec(any::<u8>(), 0..40), 0..4),
    ) -> UasDatalink {
        let mut p = UasDatalink {
            precision_time_stamp_us: Some(t),
            mission_id: strings[0].clone(),
            platform_tail_number: strings[1].clone(),
            platform_designation: strings[2].clone(),
            image_source_sensor: strings[3].clone(),
            image_coordinate_system: strings[4].clone(),
            generic_flag_data: flag,
            security: security.then(|| SecurityLocalSet::unclassified(14, "DEU")),
            uas_ls_version: Some(st0601::UAS_LS_VERSION),
            unknown: unknown.into_iter().map(|(tag, value)| RawItem { tag, value }).collect(),
            ..UasDatalink::default()
        };
        for (i, tag) in mapped_tags().into_iter().enumerate() {
            if present[i] {
                let (lo, hi) = mapped_range(tag);
                set_field(&mut p, tag, lo + fractions[i] * (hi - lo));
            }
        }
        p
    }
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn decoders_never_panic_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        decode_all(&bytes);
    }

    #[test]
    fn truncated_or_damaged_vectors_never_panic(
        which in 0usize..7,
        cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
    ) {
        let v = &vectors()[which];
        let n = cut.index(v.len());
        // A truncated packet is always an error.
        prop_assert!(st0601::decode(&v[..n]).is_err() && st0903::decode(&v[..n]).is_err());
        prop_assert!(st1107::decode(&v[..n]).is_err());
        let mut d = v.clone();
        for (at, x) in &flips {
            let i = at.index(d.len());
            d[i] ^= x;
        }
        decode_all(&d);
        decode_all(&d[..n]);
    }

    #[test]
    fn st0601_round_trip_within_quantisation(p in uas_packet()) {
        let bytes = p.to_bytes();
        let d = st0601::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(d.checksum.is_valid());
        let q = &d.set;
        for tag in mapped_tags() {
            let m = st0601::mapping(tag).unwrap();
            match (p.mapped_value(tag), q.mapped_value(tag)) {
                (Some(a), Some(b)) => prop_assert!(
                    (a - b).abs() <= m.step() / 2.0 * (1.0 + 1e-9) + 1e-12,
                    "tag {}: {} → {} (step {})", tag, a, b, m.step()
                ),
                (None, None) => {}
                (a, b) => prop_assert!(false, "tag {}: {:?} → {:?}", tag, a, b),
            }
        }
        prop_assert_eq!(q.precision_time_stamp_us, p.precision_time_stamp_us);
        prop_assert_eq!(&q.mission_id, &p.mission_id);
        prop_assert_eq!(&q.platform_designation, &p.platform_designation);
        prop_assert_eq!(&q.image_source_sensor, &p.image_source_sensor);
        prop_assert_eq!(&q.security, &p.security);
        prop_assert_eq!(q.generic_flag_data, p.generic_flag_data);
        prop_assert_eq!(&q.unknown, &p.unknown);
        // The decoded packet re-encodes bit for bit.
        prop_assert_eq!(q.to_bytes(), bytes);
    }

    #[test]
    fn st0601_out_of_range_values_saturate_or_use_the_reserved_value(
        tag_i in any::<prop::sample::Index>(),
        over in prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1e12, 1e12]),
    ) {
        let tags = mapped_tags();
        let tag = tags[tag_i.index(tags.len())];
        let mut p = UasDatalink::default();
        set_field(&mut p, tag, over);
        let d = st0601::decode(&p.to_bytes()).unwrap();
        let got = d.set.mapped_value(tag);
        match st0601::mapping(tag).unwrap() {
            st0601::Mapping::Signed { .. } => prop_assert!(got.unwrap().is_nan()),
            st0601::Mapping::Unsigned { min, max, .. } => {
                if over.is_nan() {
                    prop_assert!(got.is_none());
                } else {
                    prop_assert_eq!(got, Some(if over > 0.0 { max } else { min }));
                }
            }
        }
    }

    #[test]
    fn framer_finds_every_packet_between_garbage_whatever_the_chunking(
        packets in prop::collection::vec(uas_packet(), 1..5),
        garbage in prop::collection::vec(prop::collection::vec(0x07u8..=0xFF, 0..60), 6),
        chunk in 1usize..64,
    ) {
        let mut stream = Vec::new();
        let mut want = Vec::new();
        let mut junk = 0;
        for (i, p) in packets.iter().enumerate() {
            stream.extend_from_slice(&garbage[i]);
            junk += garbage[i].len();
            let b = p.to_bytes();
            stream.extend_from_slice(&b);
            want.push(b);
        }
        stream.extend_from_slice(&garbage[5]);
        junk += garbage[5].len();
        let mut f = Framer::default();
        let mut got = Vec::new();
        for c in stream.chunks(chunk) {
            f.feed(c);
            while let Some(p) = f.poll() {
                got.push(p.bytes);
            }
        }
        f.finish();
        while let Some(p) = f.poll() {
            got.push(p.bytes);
        }
        prop_assert_eq!(got, want);
        prop_assert_eq!(f.stats().skipped_bytes as usize, junk);
    }

    #[test]
    fn framer_never_panics_and_only_hands_out_whole_klv_triplets(
        bytes in prop::collection::vec(prop::sample::select(vec![0x06u8, 0x0E, 0x2B, 0x34, 0x02, 0x0B, 0x01, 0x0E, 0x03, 0x00, 0x05, 0x81, 0xFF]), 0..600),
        chunk in 1usize..50,
    ) {
        let mut f = Framer::default();
        for c in bytes.chunks(chunk) {
            f.feed(c);
            while let Some(p) = f.poll() {
                let (len, n) = ber::read_length(&p.bytes[16..]).unwrap();
                prop_assert_eq!(p.bytes.len(), 16 + n + len);
                decode_all(&p.bytes);
            }
        }
    }

    #[test]
    fn imapb_round_trip_within_one_step(
        a in -1e6f64..1e6,
        width in 1e-3f64..1e7,
        len in 1usize..=8,
        frac in 0.0f64..=1.0,
    ) {
        let b = a + width;
        let m = Imapb::new(a, b, len).unwrap();
        let x = (a + frac * width).min(b);
        let mut out = Vec::new();
        m.encode(x, &mut out);
        prop_assert_eq!(out.len(), len);
        let y = m.decode_f64(&out).unwrap();
        // The forward map truncates: the decoded value is at most one step below (and float
        // noise above) the encoded one.
        let eps = 1e-9 * (a.abs() + b.abs() + 1.0);
        prop_assert!(y <= x + eps && y >= x - m.precision() - eps, "{} → {} (step {})", x, y, m.precision());
    }

    #[test]
    fn ber_lengths_and_tags_round_trip(v in any::<u64>(), l in 0usize..(1 << 40)) {
        let mut out = Vec::new();
        ber::write_oid(v, &mut out);
        prop_assert_eq!(ber::read_oid(&out).unwrap(), (v, out.len()));
        out.clear();
        ber::write_length(l, &mut out);
        prop_assert_eq!(out.len(), ber::length_size(l));
        prop_assert_eq!(ber::read_length(&out).unwrap(), (l, out.len()));
    }

    #[test]
    fn st0903_round_trip_within_precision(
        targets in prop::collection::vec((0u64..1 << 20, 1u64..1 << 24, -90.0f64..=90.0, -180.0f64..=180.0, -900.0f64..=19000.0, prop::option::of((0.0f64..650.0, -1.0f64..=1.0))), 0..6),
        frame in any::<u32>(),
    ) {
        let s = VmtiLocalSet {
            precision_time_stamp_us: Some(1_766_534_400_000_000),
            system_name: Some("podd".into()),
            version: Some(st0903::VERSION),
            frame_number: Some(u64::from(frame)),
            frame_width_px: Some(6000),
            frame_height_px: Some(4000),
            source_sensor: Some("EO".into()),
            horizontal_fov_deg: Some(40.0),
            targets: Some(targets.iter().map(|&(id, px, lat, lon, hae, sr)| VTarget {
                id,
                centroid_pixel: Some(px),
                location: Some(TargetLocation {
                    latitude_deg: lat, longitude_deg: lon, hae_m: hae,
                    sigma_m: sr.map(|(s, _)| [s, s / 2.0, s]),
                    rho: sr.map(|(_, r)| [r, 0.0, -r]),
                }),
                ..VTarget::default()
            }).collect()),
            ..VmtiLocalSet::default()
        };
        let bytes = s.to_bytes();
        let d = st0903::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(d.checksum.is_valid());
        let [mlat, mlon, mhae, msig, mrho] = st0903::location_mappings();
        let got = d.set.targets.as_ref().unwrap();
        prop_assert_eq!(got.len(), targets.len());
        let near = |a: f64, b: f64, m: &Imapb| b <= a + 1e-9 && b >= a - m.precision() - 1e-9;
        for (g, &(id, px, lat, lon, hae, sr)) in got.iter().zip(&targets) {
            prop_assert_eq!((g.id, g.centroid_pixel), (id, Some(px)));
            let l = g.location.unwrap();
            prop_assert!(near(lat, l.latitude_deg, &mlat) && near(lon, l.longitude_deg, &mlon));
            prop_assert!(near(hae, l.hae_m, &mhae));
            if let Some((sg, r)) = sr {
                prop_assert!(near(sg, l.sigma_m.unwrap()[0], &msig));
                prop_assert!(near(r, l.rho.unwrap()[0], &mrho));
            }
        }
        prop_assert_eq!(d.set.to_bytes(), bytes);
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// A VMTI set with VTrackers and velocity packs nested in ST 0601 tag 74: decoded within
    /// one IMAPB step below each value, everything else exact, and re-encoded bit for bit.
    #[test]
    fn vmti_nested_in_st0601_round_trips(
        targets in prop::collection::vec((
            1u64..1 << 40,
            prop::option::of(1u64..1 << 21),
            0u8..=100,
            0u64..=0xFFFF,
            (-90.0f64..=90.0, -180.0f64..=180.0, -900.0f64..=19000.0),
            (0.0f64..650.0, -1.0f64..=1.0),
            (any::<[u8; 16]>(), 0u8..=3, any::<u64>(), any::<u64>()),
            (-900.0f64..=900.0, -900.0f64..=900.0, 0.0f64..650.0, -1.0f64..=1.0),
        ), 0..5),
        t in any::<u64>(),
    ) {
        let set = VmtiLocalSet {
            precision_time_stamp_us: Some(t),
            system_name: Some("podd".into()),
            version: Some(st0903::VERSION),
            total_targets: Some(targets.len() as u64),
            reported_targets: Some(targets.len() as u64),
            frame_number: Some(t & 0xFFFF_FFFF),
            frame_width_px: Some(1920),
            frame_height_px: Some(1080),
            source_sensor: Some("EO".into()),
            horizontal_fov_deg: Some(12.5),
            vertical_fov_deg: Some(7.0),
            targets: Some(targets.iter().map(|&(id, px, conf, hist, (la, lo, h), (sg, r), (uuid, st, t0, t1), (ve, vn, vs, vr))| VTarget {
                id,
                centroid_pixel: px,
                confidence_pct: Some(conf),
                history: Some(hist),
                location: Some(TargetLocation {
                    latitude_deg: la, longitude_deg: lo, hae_m: h,
                    sigma_m: Some([sg, sg / 2.0, 0.5]), rho: Some([r, 0.0, 0.0]),
                }),
                tracker: Some(VTracker {
                    track_id: Some(uuid),
                    detection_status: Some(st),
                    start_time_us: Some(t0),
                    end_time_us: Some(t1),
                    algorithm: Some("podd".into()),
                    velocity: Some(VelocityPack { enu_mps: [ve, vn, 0.0], sigma_mps: Some([vs, vs, 0.0]), rho: Some([vr, 0.0, 0.0]) }),
                    ..VTracker::default()
                }),
                ..VTarget::default()
            }).collect()),
            ..VmtiLocalSet::default()
        };
        let p = UasDatalink { precision_time_stamp_us: Some(t), vmti: Some(set.clone()), ..UasDatalink::default() };
        let bytes = p.to_bytes();
        let d = st0601::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(d.checksum.is_valid());
        prop_assert_eq!(d.set.to_bytes(), bytes.clone());
        let got = d.set.vmti.clone().unwrap();
        prop_assert_eq!(got.frame_number, set.frame_number);
        let [mlat, mlon, mhae, msig, mrho] = st0903::location_mappings();
        let [mvel, mvsig, mvrho] = st0903::velocity_mappings();
        let near = |a: f64, b: f64, m: &Imapb| b <= a + 1e-9 && b >= a - m.precision() - 1e-9;
        let want = set.targets.unwrap();
        let have = got.targets.clone().unwrap();
        prop_assert_eq!(have.len(), want.len());
        for (g, w) in have.iter().zip(&want) {
            prop_assert_eq!((g.id, g.centroid_pixel, g.confidence_pct, g.history), (w.id, w.centroid_pixel, w.confidence_pct, w.history));
            let (gl, wl) = (g.location.unwrap(), w.location.unwrap());
            prop_assert!(near(wl.latitude_deg, gl.latitude_deg, &mlat) && near(wl.longitude_deg, gl.longitude_deg, &mlon) && near(wl.hae_m, gl.hae_m, &mhae));
            prop_assert!(near(wl.sigma_m.unwrap()[0], gl.sigma_m.unwrap()[0], &msig) && near(wl.rho.unwrap()[0], gl.rho.unwrap()[0], &mrho));
            let (gt, wt) = (g.tracker.as_ref().unwrap(), w.tracker.as_ref().unwrap());
            prop_assert_eq!((gt.track_id, gt.detection_status, gt.start_time_us, gt.end_time_us, &gt.algorithm), (wt.track_id, wt.detection_status, wt.start_time_us, wt.end_time_us, &wt.algorithm));
            let (gv, wv) = (gt.velocity.unwrap(), wt.velocity.unwrap());
            prop_assert!(near(wv.enu_mps[0], gv.enu_mps[0], &mvel) && near(wv.enu_mps[1], gv.enu_mps[1], &mvel));
            prop_assert!(near(wv.sigma_mps.unwrap()[0], gv.sigma_mps.unwrap()[0], &mvsig) && near(wv.rho.unwrap()[0], gv.rho.unwrap()[0], &mvrho));
        }
        // The nested set alone, and the standalone packet of the same set, decode to the same.
        let mut items = Vec::new();
        got.encode_items(&mut items);
        let standalone = st0903::decode(&got.to_bytes()).unwrap();
        prop_assert!(standalone.checksum.is_valid());
        prop_assert_eq!(VmtiLocalSet::decode_items(&items).unwrap(), standalone.set);
    }
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn st1107_round_trip_within_one_imapb_step(
        fractions in prop::collection::vec(0.0f64..=1.0, 30),
        lens in prop::collection::vec(1u8..=8, 30),
        floats in prop::collection::vec(prop::option::of(any::<f32>().prop_filter("finite", |f| f.is_finite())), 14),
        wide in any::<f64>().prop_filter("finite", |f| f.is_finite()),
        rows in any::<u16>(),
        leap in any::<i64>(),
        version in any::<u64>(),
        raw in prop::collection::vec(any::<u8>(), 0..30),
    ) {
        let mut s = MetricGeopositioning {
            image_rows: Some(rows),
            image_columns: Some(rows / 2),
            slant_range_pedigree: Some(2),
            precision_time_stamp_us: Some(1_766_534_400_000_000),
            document_version: Some(version),
            leap_seconds: Some(leap),
            unknown: vec![RawItem { tag: 32, value: raw }],
            ..MetricGeopositioning::default()
        };
        let imap_tags: Vec<u64> = st1107::KNOWN_TAGS.iter().copied().filter(|&t| st1107::imapb_range(t).is_some()).collect();
        for (i, &tag) in imap_tags.iter().enumerate() {
            let (a, b) = st1107::imapb_range(tag).unwrap();
            *s.imapped_mut(tag).unwrap() = Some(Imapped::new(a + fractions[i] * (b - a), lens[i]));
        }
        let float_tags: Vec<u64> = st1107::KNOWN_TAGS.iter().copied().filter(|&t| s.float(t).is_none() && st1107::imapb_range(t).is_none() && ![34, 35, 38, 43, 44, 46].contains(&t)).collect();
        prop_assert_eq!(float_tags.len(), 14);
        for (i, &tag) in float_tags.iter().enumerate() {
            *s.float_mut(tag).unwrap() = floats[i].map(f64::from);
        }
        s.slant_range_m = Some(wide);
        let bytes = s.to_bytes();
        let d = st1107::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(d.checksum.is_valid());
        let q = &d.set;
        for &tag in &imap_tags {
            let (x, y) = (s.imapped(tag).unwrap(), q.imapped(tag).unwrap());
            prop_assert_eq!(x.bytes, y.bytes);
            let m = st1107::imapb(tag, usize::from(x.bytes)).unwrap();
            let eps = 1e-12 * (x.value.abs() + 1.0);
            prop_assert!(y.value <= x.value + eps && y.value >= x.value - m.precision() - eps,
                "tag {}: {} → {} ({} bytes, step {})", tag, x.value, y.value, x.bytes, m.precision());
        }
        for &tag in &float_tags {
            prop_assert_eq!(q.float(tag), s.float(tag), "tag {}", tag);
        }
        prop_assert_eq!(q.slant_range_m, Some(wide));
        prop_assert_eq!((q.image_rows, q.leap_seconds, q.document_version), (Some(rows), Some(leap), Some(version)));
        prop_assert_eq!(&q.unknown, &s.unknown);
        prop_assert_eq!(q.to_bytes(), bytes);
    }
}

#[test]
fn checksum16_of_odd_lengths_adds_the_last_byte_as_a_high_byte() {
    assert_eq!(checksum16(&[0x12, 0x34, 0x56]), 0x1234 + 0x5600);
    assert_eq!(checksum16(&[0xFF, 0xFF, 0x00, 0x02]), 0x0001);
}

#[test]
fn st1107_keeps_repeated_sdcc_packs_where_they_were() {
    // An SDCC-FLP pack (tag 32) applies to the items just before it: two of them, each after
    // the items it covers, must come back in place. (Their content is kept raw, not parsed.)
    let items: &[u8] = &[
        0x01, 0x03, 0x0A, 0x0B, 0x00, 0x02, 0x03, 0x0A, 0x0C, 0x00, 0x03, 0x03, 0x0A, 0x0D,
        0x00, //
        0x20, 0x05, 0x03, 0x4A, 0x10, 0x20, 0x30, //
        0x07, 0x02, 0x42, 0x00, 0x08, 0x02, 0x42, 0x00, //
        0x20, 0x04, 0x02, 0x4A, 0x01, 0x02, //
        0x2B, 0x08, 0x00, 0x06, 0x46, 0xA7, 0x57, 0x65, 0x40, 0x00,
    ];
    let mut pkt = st1107::KEY.to_vec();
    ber::write_length(items.len() + 4, &mut pkt);
    pkt.extend_from_slice(items);
    pkt.extend_from_slice(&[45, 2]);
    let crc = st1107::crc16_ccitt(&pkt);
    pkt.extend_from_slice(&crc.to_be_bytes());
    let d = st1107::decode(&pkt).unwrap();
    assert!(d.checksum.is_valid());
    assert_eq!(d.set.item_order, [1, 2, 3, 32, 7, 8, 32, 43]);
    assert_eq!(d.set.unknown.iter().map(|r| r.tag).collect::<Vec<_>>(), [32, 32]);
    assert_eq!(d.set.to_bytes(), pkt);
    // Other tags may not repeat.
    let mut dup = st1107::KEY.to_vec();
    dup.extend_from_slice(&[6, 0x26, 0x01, 0x01, 0x26, 0x01, 0x02]);
    assert!(st1107::decode(&dup).is_err());
}

#[test]
fn imapb_integers_above_the_range_decode_as_above_maximum() {
    // Found by the `klv` fuzz target: ST 1107 tag 6 (velocity, IMAPB ±25000 m/s) in 2 bytes
    // with 7F 2B, an integer that maps above 25000. It decodes as "above maximum" (25000) and
    // re-encodes stably.
    let items = [0x06, 0x02, 0x7F, 0x2B, 0x0E, 0x01, 0x29, 0x35, 0x03, 0x01, 0x01, 0x86];
    let mut pkt = st1107::KEY.to_vec();
    ber::write_length(items.len(), &mut pkt);
    pkt.extend_from_slice(&items);
    let d = st1107::decode(&pkt).unwrap();
    assert_eq!(d.set.sensor_ecef_velocity_m_s[2].map(|v| v.value), Some(25e3));
    let again = d.set.to_bytes();
    assert_eq!(st1107::decode(&again).unwrap().set.to_bytes(), again);
    let m = st1107::imapb(6, 2).unwrap();
    assert_eq!(m.decode(&[0x7F, 0x2B]).unwrap(), protocols::klv::imapb::ImapbValue::AboveMaximum);
}
