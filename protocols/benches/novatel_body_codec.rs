//! Issue 19 trial: the hot NovAtel log bodies (INSPVAS, MARK1PVA, INSPVAX, INSSTDEV(S),
//! MARK1TIME, BESTPOS) decoded two ways in one run, today's `body!` macro codec through
//! `Message::decode` and binrw-derived twins of the same structs defined here, on the same body
//! bytes (real captures plus one body per log encoded by the crate's own encoder). Before any
//! timing, both paths are checked to decode identical field values for every body.

#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::io::Cursor;

use binrw::{BinRead, BinWrite, binrw};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use podd_testkit::capture;
use protocols::novatel::enums::{ClockStatus, InsStatus, PositionType, SolutionStatus};
use protocols::novatel::framer::{EventRef, Framer};
use protocols::novatel::header::Header;
use protocols::novatel::messages::{
    BestPos, InsPva, InsPvaX, InsStdDev, MarkTime, Message, StationId,
};

// ---- binrw twins: same fields, same types, same order as the library's `body!` structs ----

/// Twin of `InsPva` (INSPVA(S), MARKxPVA), 88 bytes.
#[binrw]
#[brw(little)]
#[derive(Debug, Clone, Copy)]
struct InsPvaB {
    week: u32,
    seconds: f64,
    lat_deg: f64,
    lon_deg: f64,
    height_m: f64,
    north_vel_mps: f64,
    east_vel_mps: f64,
    up_vel_mps: f64,
    roll_deg: f64,
    pitch_deg: f64,
    azimuth_deg: f64,
    #[br(map = |x: u32| InsStatus::from_raw(x))]
    #[bw(map = |s: &InsStatus| s.raw())]
    ins_status: InsStatus,
}

/// Twin of `InsPvaX` (INSPVAX), 126 bytes.
#[binrw]
#[brw(little)]
#[derive(Debug, Clone, Copy)]
struct InsPvaXB {
    #[br(map = |x: u32| InsStatus::from_raw(x))]
    #[bw(map = |s: &InsStatus| s.raw())]
    ins_status: InsStatus,
    #[br(map = |x: u32| PositionType::from_raw(x))]
    #[bw(map = |s: &PositionType| s.raw())]
    pos_type: PositionType,
    lat_deg: f64,
    lon_deg: f64,
    height_m: f64,
    undulation_m: f32,
    north_vel_mps: f64,
    east_vel_mps: f64,
    up_vel_mps: f64,
    roll_deg: f64,
    pitch_deg: f64,
    azimuth_deg: f64,
    lat_sigma_m: f32,
    lon_sigma_m: f32,
    height_sigma_m: f32,
    north_vel_sigma_mps: f32,
    east_vel_sigma_mps: f32,
    up_vel_sigma_mps: f32,
    roll_sigma_deg: f32,
    pitch_sigma_deg: f32,
    azimuth_sigma_deg: f32,
    ext_sol_status: u32,
    time_since_update_s: u16,
}

/// Twin of `InsStdDev` (INSSTDEV(S)), 52 bytes.
#[binrw]
#[brw(little)]
#[derive(Debug, Clone, Copy)]
struct InsStdDevB {
    lat_sigma_m: f32,
    lon_sigma_m: f32,
    height_sigma_m: f32,
    north_vel_sigma_mps: f32,
    east_vel_sigma_mps: f32,
    up_vel_sigma_mps: f32,
    roll_sigma_deg: f32,
    pitch_sigma_deg: f32,
    azimuth_sigma_deg: f32,
    ext_sol_status: u32,
    time_since_update_s: u16,
    reserved1: u16,
    reserved2: u32,
    reserved3: u32,
}

/// Twin of `MarkTime` (MARKxTIME), 40 bytes.
#[binrw]
#[brw(little)]
#[derive(Debug, Clone, Copy)]
struct MarkTimeB {
    mark_week: u32,
    mark_seconds: f64,
    offset_s: f64,
    offset_std_s: f64,
    utc_offset_s: f64,
    #[br(map = |x: u32| ClockStatus::from_raw(x))]
    #[bw(map = |s: &ClockStatus| s.raw())]
    clock_status: ClockStatus,
}

/// Twin of `BestPos` (BESTPOS), 72 bytes.
#[binrw]
#[brw(little)]
#[derive(Debug, Clone, Copy)]
struct BestPosB {
    #[br(map = |x: u32| SolutionStatus::from_raw(x))]
    #[bw(map = |s: &SolutionStatus| s.raw())]
    sol_status: SolutionStatus,
    #[br(map = |x: u32| PositionType::from_raw(x))]
    #[bw(map = |s: &PositionType| s.raw())]
    pos_type: PositionType,
    lat_deg: f64,
    lon_deg: f64,
    height_m: f64,
    undulation_m: f32,
    datum_id: u32,
    lat_sigma_m: f32,
    lon_sigma_m: f32,
    height_sigma_m: f32,
    #[br(map = |x: [u8; 4]| StationId(x))]
    #[bw(map = |s: &StationId| s.0)]
    stn_id: StationId,
    diff_age_s: f32,
    sol_age_s: f32,
    num_svs: u8,
    num_soln_svs: u8,
    num_soln_l1_svs: u8,
    num_soln_multi_svs: u8,
    reserved: u8,
    ext_sol_status: u8,
    galileo_beidou_sig_mask: u8,
    gps_glonass_sig_mask: u8,
}

/// A body decoded by the binrw twins; the id dispatch mirrors `Message::decode` so both paths
/// do the same work (response check, match on the id, one struct read).
#[derive(Debug, Clone, Copy)]
enum Twin {
    InsPva(InsPvaB),
    InsPvaX(InsPvaXB),
    InsStdDev(InsStdDevB),
    MarkTime(MarkTimeB),
    BestPos(BestPosB),
    Other,
}

fn decode_twin(header: &Header, body: &[u8]) -> binrw::BinResult<Twin> {
    if header.is_response() {
        return Ok(Twin::Other);
    }
    let mut r = Cursor::new(body);
    Ok(match header.message_id {
        507 | 508 | 1067 | 1068 | 1118 | 1119 => Twin::InsPva(InsPvaB::read_le(&mut r)?),
        1465 => Twin::InsPvaX(InsPvaXB::read_le(&mut r)?),
        2051 | 2052 => Twin::InsStdDev(InsStdDevB::read_le(&mut r)?),
        231 | 1130 | 616 | 1075 | 1076 => Twin::MarkTime(MarkTimeB::read_le(&mut r)?),
        42 => Twin::BestPos(BestPosB::read_le(&mut r)?),
        _ => Twin::Other,
    })
}

// ---- the equality check: twin -> library struct, field by field ----

fn twin_to_message(id: u16, t: Twin) -> Message {
    match t {
        Twin::InsPva(b) => {
            let p = InsPva {
                week: b.week,
                seconds: b.seconds,
                lat_deg: b.lat_deg,
                lon_deg: b.lon_deg,
                height_m: b.height_m,
                north_vel_mps: b.north_vel_mps,
                east_vel_mps: b.east_vel_mps,
                up_vel_mps: b.up_vel_mps,
                roll_deg: b.roll_deg,
                pitch_deg: b.pitch_deg,
                azimuth_deg: b.azimuth_deg,
                ins_status: b.ins_status,
            };
            match id {
                507 => Message::InsPva(p),
                508 => Message::InsPvaS(p),
                1067 => Message::Mark1Pva(p),
                1068 => Message::Mark2Pva(p),
                1118 => Message::Mark3Pva(p),
                1119 => Message::Mark4Pva(p),
                _ => unreachable!("InsPva twin for id {id}"),
            }
        }
        Twin::InsPvaX(b) => Message::InsPvaX(InsPvaX {
            ins_status: b.ins_status,
            pos_type: b.pos_type,
            lat_deg: b.lat_deg,
            lon_deg: b.lon_deg,
            height_m: b.height_m,
            undulation_m: b.undulation_m,
            north_vel_mps: b.north_vel_mps,
            east_vel_mps: b.east_vel_mps,
            up_vel_mps: b.up_vel_mps,
            roll_deg: b.roll_deg,
            pitch_deg: b.pitch_deg,
            azimuth_deg: b.azimuth_deg,
            lat_sigma_m: b.lat_sigma_m,
            lon_sigma_m: b.lon_sigma_m,
            height_sigma_m: b.height_sigma_m,
            north_vel_sigma_mps: b.north_vel_sigma_mps,
            east_vel_sigma_mps: b.east_vel_sigma_mps,
            up_vel_sigma_mps: b.up_vel_sigma_mps,
            roll_sigma_deg: b.roll_sigma_deg,
            pitch_sigma_deg: b.pitch_sigma_deg,
            azimuth_sigma_deg: b.azimuth_sigma_deg,
            ext_sol_status: b.ext_sol_status,
            time_since_update_s: b.time_since_update_s,
        }),
        Twin::InsStdDev(b) => {
            let s = InsStdDev {
                lat_sigma_m: b.lat_sigma_m,
                lon_sigma_m: b.lon_sigma_m,
                height_sigma_m: b.height_sigma_m,
                north_vel_sigma_mps: b.north_vel_sigma_mps,
                east_vel_sigma_mps: b.east_vel_sigma_mps,
                up_vel_sigma_mps: b.up_vel_sigma_mps,
                roll_sigma_deg: b.roll_sigma_deg,
                pitch_sigma_deg: b.pitch_sigma_deg,
                azimuth_sigma_deg: b.azimuth_sigma_deg,
                ext_sol_status: b.ext_sol_status,
                time_since_update_s: b.time_since_update_s,
                reserved1: b.reserved1,
                reserved2: b.reserved2,
                reserved3: b.reserved3,
            };
            match id {
                2051 => Message::InsStdDev(s),
                2052 => Message::InsStdDevS(s),
                _ => unreachable!("InsStdDev twin for id {id}"),
            }
        }
        Twin::MarkTime(b) => {
            let t = MarkTime {
                mark_week: b.mark_week,
                mark_seconds: b.mark_seconds,
                offset_s: b.offset_s,
                offset_std_s: b.offset_std_s,
                utc_offset_s: b.utc_offset_s,
                clock_status: b.clock_status,
            };
            match id {
                231 => Message::MarkTime(t),
                1130 => Message::Mark1Time(t),
                616 => Message::Mark2Time(t),
                1075 => Message::Mark3Time(t),
                1076 => Message::Mark4Time(t),
                _ => unreachable!("MarkTime twin for id {id}"),
            }
        }
        Twin::BestPos(b) => Message::BestPos(BestPos {
            sol_status: b.sol_status,
            pos_type: b.pos_type,
            lat_deg: b.lat_deg,
            lon_deg: b.lon_deg,
            height_m: b.height_m,
            undulation_m: b.undulation_m,
            datum_id: b.datum_id,
            lat_sigma_m: b.lat_sigma_m,
            lon_sigma_m: b.lon_sigma_m,
            height_sigma_m: b.height_sigma_m,
            stn_id: b.stn_id,
            diff_age_s: b.diff_age_s,
            sol_age_s: b.sol_age_s,
            num_svs: b.num_svs,
            num_soln_svs: b.num_soln_svs,
            num_soln_l1_svs: b.num_soln_l1_svs,
            num_soln_multi_svs: b.num_soln_multi_svs,
            reserved: b.reserved,
            ext_sol_status: b.ext_sol_status,
            galileo_beidou_sig_mask: b.galileo_beidou_sig_mask,
            gps_glonass_sig_mask: b.gps_glonass_sig_mask,
        }),
        Twin::Other => Message::Unknown { id },
    }
}

fn twin_encode(t: &Twin) -> Vec<u8> {
    let mut w = Cursor::new(Vec::new());
    match t {
        Twin::InsPva(b) => b.write_le(&mut w),
        Twin::InsPvaX(b) => b.write_le(&mut w),
        Twin::InsStdDev(b) => b.write_le(&mut w),
        Twin::MarkTime(b) => b.write_le(&mut w),
        Twin::BestPos(b) => b.write_le(&mut w),
        Twin::Other => Ok(()),
    }
    .unwrap();
    w.into_inner()
}

/// Panics unless both paths decode every body to the same field values: the `Debug` text of
/// the library struct (exact for floats, NaN and −0 included) and the re-encoded bytes (NaN
/// payloads included) must match, and the bytes must be the body's first `LEN` bytes.
fn check_equal(log: &str, set: &[(Header, Vec<u8>)]) {
    for (i, (h, body)) in set.iter().enumerate() {
        let m = Message::decode(h, body).unwrap_or_else(|e| panic!("{log} #{i}: macro: {e}"));
        let t = decode_twin(h, body).unwrap_or_else(|e| panic!("{log} #{i}: binrw: {e}"));
        assert!(!matches!(m, Message::Unknown { .. }), "{log} #{i}: not a body this bench times");
        let tm = twin_to_message(h.message_id, t);
        assert_eq!(format!("{m:?}"), format!("{tm:?}"), "{log} #{i}: field values differ");
        let mut macro_bytes = Vec::new();
        m.encode(&mut macro_bytes);
        let twin_bytes = twin_encode(&t);
        assert_eq!(macro_bytes, twin_bytes, "{log} #{i}: re-encoded bytes differ");
        assert_eq!(&macro_bytes[..], &body[..m.body_len()], "{log} #{i}: not the body's bytes");
    }
}

// ---- the bodies: real captures + one synthetic body per log ----

/// Bodies of one log with the headers that announce them.
type Bodies = Vec<(Header, Vec<u8>)>;

/// Captures read in place under `PODD_TESTDATA` (or `../shared/testdata`).
const CAPTURES: &[&str] = &[
    "novatel/novatel_oem7_driver_ins1.gps",
    "novatel/novatel_oem7_driver_ins2.gps",
    "novatel/novatel_oem7_driver_bestpos.gps",
    "novatel/novatel_span_driver_propak6-ins-ppp.tcpstream.gps",
    "novatel/novatel_span_driver_propak6-span-fix.tcpstream.gps",
    "novatel/swri_novatel_gps_driver_corrimudata.tcpstream.gps",
    "novatel/swri_novatel_gps_driver_bestpos-bestvel-psrdop2-sync.tcpstream.gps",
    "novatel/gavlab_novatel_ParsingData.GPS",
];

/// Every CRC-checked, non-response frame of the captures with one of `ids`: (header, body).
fn real_bodies(ids: &[u16]) -> Bodies {
    let mut out = Vec::new();
    for rel in CAPTURES {
        let data = std::fs::read(capture(rel)).unwrap();
        let mut f = Framer::new();
        f.feed(&data);
        f.finish();
        while let Some(e) = f.poll_ref() {
            if let EventRef::Frame(fr) = e
                && ids.contains(&fr.header().message_id)
                && !fr.header().is_response()
            {
                out.push((*fr.header(), fr.body().to_vec()));
            }
        }
    }
    out
}

/// A short header announcing `msg` (the decoders read only its id and message type).
fn synthetic(msg: &Message) -> (Header, Vec<u8>) {
    let mut body = Vec::new();
    msg.encode(&mut body);
    let [lo, hi] = msg.id().to_le_bytes();
    let len = u8::try_from(body.len()).unwrap();
    let h = Header::parse(&[0xAA, 0x44, 0x13, len, lo, hi, 0xD9, 0x06, 0, 0, 0, 0]).unwrap();
    (h, body)
}

/// The sail-car-log MARK1PVAA (testdata `sail-car-log_MARK1PVAA_single_line.asc`), as values.
fn mark_pva() -> InsPva {
    InsPva {
        week: 1753,
        seconds: 238_273.050_000_025,
        lat_deg: 37.856_359_728,
        lon_deg: -122.494_864_165,
        height_m: 110.390_118_713,
        north_vel_mps: 16.041_177_523,
        east_vel_mps: -24.789_919_285,
        up_vel_mps: -1.752_024_973,
        roll_deg: -3.954_175_540,
        pitch_deg: 4.393_638_450,
        azimuth_deg: 32.292_000_751,
        ins_status: InsStatus::from_raw(3), // INS_SOLUTION_GOOD
    }
}

/// The body sets, one per bench group: (group name, bodies).
fn body_sets() -> Vec<(&'static str, Bodies)> {
    let pva = mark_pva();
    let pvax = InsPvaX {
        ins_status: InsStatus::from_raw(3),
        pos_type: PositionType::from_raw(56), // INS_RTKFIXED
        lat_deg: pva.lat_deg,
        lon_deg: pva.lon_deg,
        height_m: 142.52,
        undulation_m: -32.13,
        north_vel_mps: pva.north_vel_mps,
        east_vel_mps: pva.east_vel_mps,
        up_vel_mps: pva.up_vel_mps,
        roll_deg: pva.roll_deg,
        pitch_deg: pva.pitch_deg,
        azimuth_deg: pva.azimuth_deg,
        lat_sigma_m: 0.012,
        lon_sigma_m: 0.011,
        height_sigma_m: 0.025,
        north_vel_sigma_mps: 0.004,
        east_vel_sigma_mps: 0.004,
        up_vel_sigma_mps: 0.006,
        roll_sigma_deg: 0.008,
        pitch_sigma_deg: 0.008,
        azimuth_sigma_deg: 0.021,
        ext_sol_status: 0x0000_0002,
        time_since_update_s: 0,
    };
    let stdev = InsStdDev {
        lat_sigma_m: 0.012,
        lon_sigma_m: 0.011,
        height_sigma_m: 0.025,
        north_vel_sigma_mps: 0.004,
        east_vel_sigma_mps: 0.004,
        up_vel_sigma_mps: 0.006,
        roll_sigma_deg: 0.008,
        pitch_sigma_deg: 0.008,
        azimuth_sigma_deg: 0.021,
        ext_sol_status: 0x0000_0002,
        time_since_update_s: 0,
        reserved1: 0,
        reserved2: 0,
        reserved3: 0,
    };
    // MARK1TIME example of the OEM7 manual: week 1358, 422621.000000500 s.
    let mark_time = MarkTime {
        mark_week: 1358,
        mark_seconds: 422_621.000_000_500,
        offset_s: -0.000_000_001_465,
        offset_std_s: 0.000_000_000_123,
        utc_offset_s: -18.0,
        clock_status: ClockStatus::from_raw(0), // VALID
    };
    let bestpos = BestPos {
        sol_status: SolutionStatus::from_raw(0), // SOL_COMPUTED
        pos_type: PositionType::from_raw(50),    // NARROW_INT
        lat_deg: pva.lat_deg,
        lon_deg: pva.lon_deg,
        height_m: 142.52,
        undulation_m: -32.13,
        datum_id: 61, // WGS84
        lat_sigma_m: 0.012,
        lon_sigma_m: 0.011,
        height_sigma_m: 0.025,
        stn_id: StationId(*b"0\0\0\0"),
        diff_age_s: 1.0,
        sol_age_s: 0.0,
        num_svs: 21,
        num_soln_svs: 18,
        num_soln_l1_svs: 18,
        num_soln_multi_svs: 16,
        reserved: 0,
        ext_sol_status: 0x02,
        galileo_beidou_sig_mask: 0x00,
        gps_glonass_sig_mask: 0x33,
    };

    let with = |mut real: Bodies, msgs: &[Message]| {
        real.extend(msgs.iter().map(synthetic));
        real
    };
    vec![
        ("inspvas", with(real_bodies(&[508]), &[Message::InsPvaS(pva)])),
        ("mark1pva", with(Vec::new(), &[Message::Mark1Pva(pva)])),
        ("inspvax", with(real_bodies(&[1465]), &[Message::InsPvaX(pvax)])),
        ("insstdev", with(real_bodies(&[2051, 2052]), &[Message::InsStdDevS(stdev)])),
        ("mark1time", with(Vec::new(), &[Message::Mark1Time(mark_time)])),
        ("bestpos", with(real_bodies(&[42]), &[Message::BestPos(bestpos)])),
    ]
}

fn bench(c: &mut Criterion) {
    let sets = body_sets();
    // Run once before any timing: both paths must decode every body to the same values.
    for (log, set) in &sets {
        check_equal(log, set);
        eprintln!("{log}: {} bodies ({} real), binrw == macro", set.len(), set.len() - 1);
    }

    for (log, set) in &sets {
        let bytes: usize = set.iter().map(|(_, b)| b.len()).sum();
        let mut g = c.benchmark_group(*log);
        g.throughput(Throughput::Bytes(bytes as u64));
        g.bench_function("macro", |b| {
            b.iter(|| {
                for (h, body) in set {
                    black_box(&Message::decode(black_box(h), black_box(body)));
                }
            })
        });
        g.bench_function("binrw", |b| {
            b.iter(|| {
                for (h, body) in set {
                    black_box(&decode_twin(black_box(h), black_box(body)));
                }
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
