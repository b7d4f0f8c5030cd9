//! `podctl export --format klv|ts` of a recording (a 6 s podsim tower-crane run through the
//! pipeline into the recorder, as the live path records it), read back by independent tools:
//!
//! * `--format klv`: klvdata and pymisb (protocols/tests/klv_decoders.py) decode every packet
//!   with a valid checksum, one per non-degraded recorded EO, the time stamp and names as podd
//!   wrote them;
//! * `--format ts`: ffprobe (FFmpeg, Debian) lists one data stream, KLV, registration `KLVA`;
//!   `ffmpeg -map 0:d -c copy -f data -` gives back exactly the bytes of `--format klv`; every
//!   packet's PTS equals `floor(mid_gps_ns · 9 / 10⁵) mod 2³³` of its exposure, so the packets
//!   are one frame period (3600 ticks at 25 fps) apart;
//! * `--format ts-sync` (stream type 0x15, metadata AU cells): the same with ffprobe/ffmpeg;
//! * `podctl decode --format klv|ts` (and `auto`) reads every export back: one line per packet,
//!   checksum valid, time stamp, names and PTS as exported, also with garbage around and between
//!   the packets; it reads the public vectors (klvdata's packets with klvdata's values and the
//!   wrong checksum reported, jMISB's five ST 0903 packets) and ends quietly on a closed pipe;
//! * scripts/klv-video.sh muxes a `testsrc` H.264 video with the `ts-sync` export: ffprobe lists
//!   both streams, each exposure's video frame and KLV packet share a PTS, the KLV is unchanged.
#![allow(clippy::unwrap_used)]

mod klv_common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use podd::export::klv::KlvSource;
use podd::klv::packet::misp_time_us;
use podd::klv::ts::pts_of_gps_ns;
use podd::record::live::RecordingPipeline;
use podd::record::writer::{Recorder, RecorderConfig};
use podd_core::pipeline::Pipeline;
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;
use serde_json::{Value, json};

const DURATION_S: i64 = 6;

/// The example configuration with the tower-crane camera and ground (50 m ellipsoidal).
fn config_toml() -> String {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml");
    let text = std::fs::read_to_string(example).unwrap();
    let start = text.find("[camera]\n").expect("[camera] in the example");
    let end = start + text[start..].find("\n# ----").expect("section after [camera]");
    let camera = "[camera]
image_width_px = 1920
image_height_px = 1080
focal_length_mm = 17.0
pixel_pitch_um = 5.5
principal_point_offset_px = [3.2, -2.1]
";
    let text = format!("{}{}{}", &text[..start], camera, &text[end..]);
    let text = text.replace("[target]\nheight_m = 0.0\n", "[target]\nheight_m = 50.0\n");
    text.replace("mission_id = \"podd\"", "mission_id = \"KLV-EXPORT-TEST\"")
}

fn recording() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, tempfile::TempDir)> = OnceLock::new();
    let (_, rec) = DIR.get_or_init(|| {
        let emit = tempfile::tempdir().unwrap();
        let s = Scenario::load("tower-crane").expect("built-in scenario");
        podsim::emit::emit(podsim::world::World::new(s), DURATION_S * 1_000_000_000, emit.path())
            .expect("podsim emit");
        let scenario_text = std::fs::read_to_string(emit.path().join("scenario.toml")).unwrap();
        let s = Scenario::from_toml("scenario.toml", &scenario_text).unwrap();
        let cfg = podd_rig::config::from_scenario(&s, false).unwrap();
        let config_text = config_toml();
        podd::service::config::parse(&config_text, "config.toml").unwrap();
        let events = load_emit_folder(emit.path()).unwrap();
        let rec_dir = tempfile::tempdir().unwrap();
        let mut rc = RecorderConfig::new(rec_dir.path());
        rc.max_file_duration_ns = i64::MAX;
        rc.metadata.insert("config.toml".into(), config_text);
        // As the live path records (the daemon's own RecordingPipeline).
        let mut rp =
            RecordingPipeline::new(Pipeline::new(&cfg).unwrap(), Recorder::create(rc).unwrap());
        for ev in &events {
            rp.push(ev).unwrap();
        }
        rp.finish().unwrap();
        (emit, rec_dir)
    });
    rec.path()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn export(format: &str, dir: &Path) -> (PathBuf, Value) {
    let file = dir.join(format!("export.{format}"));
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["--json", "export", "--format", format, s(recording()), "--out", s(&file)])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{format}: {} {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (file, serde_json::from_slice(&o.stdout).unwrap())
}

/// The non-degraded recorded EOs' mid-exposure times (what the export exports).
fn mid_times() -> Vec<i64> {
    let src = KlvSource::from_recording(recording()).unwrap();
    src.eos.iter().filter(|e| !e.flags.degraded).map(|e| e.exposure.mid_gps_ns.ns()).collect()
}

#[test]
fn klv_export_is_decoded_by_klvdata_and_pymisb() {
    let dir = tempfile::tempdir().unwrap();
    let (file, summary) = export("klv", dir.path());
    let mids = mid_times();
    assert_eq!(summary["exported"], mids.len());
    assert!(mids.len() as i64 > DURATION_S * 20, "{} exposures", mids.len());
    std::fs::copy(&file, dir.path().join("packets.bin")).unwrap();
    let exp: Vec<Value> = mids
        .iter()
        .map(|&t| {
            json!({
                "2": {"kind": "t", "v": misp_time_us(t), "tol": 1},
                "3": {"kind": "s", "v": "KLV-EXPORT-TEST"},
                "65": {"kind": "u", "v": 19},
                "48": {"kind": "sec", "v": 1},
            })
        })
        .collect();
    let v = klv_common::run_decoders(dir.path(), &exp);
    // The example turns `st1107` on: each ST 0601 packet is followed by its ST 1107 packet.
    assert_eq!(v["sets"]["st0601"], mids.len(), "{v}");
    assert_eq!(v["sets"]["st1107"], mids.len(), "{v}");
    assert_eq!(v["klvdata"]["packets"], mids.len());
    assert_eq!(v["klvdata"]["checksums_valid"], mids.len());
    assert_eq!(v["pymisb"]["checksums_valid"], mids.len());
}

#[test]
fn ts_export_is_read_by_ffprobe_and_ffmpeg() {
    let dir = tempfile::tempdir().unwrap();
    let (klv, _) = export("klv", dir.path());
    let (ts, summary) = export("ts", dir.path());
    let klv = std::fs::read(klv).unwrap();
    let bytes = std::fs::read(&ts).unwrap();
    assert_eq!(bytes.len() % 188, 0);
    assert_eq!(summary["bytes"], bytes.len());

    let probe = |args: &[&str]| -> Value {
        let o = Command::new("ffprobe")
            .args(["-v", "error", "-of", "json"])
            .args(args)
            .arg(s(&ts))
            .output()
            .expect("ffprobe on PATH (apt-get install ffmpeg; .ci/run does)");
        assert!(o.status.success(), "ffprobe: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let streams = probe(&["-show_streams"]);
    println!("ffprobe streams: {streams}");
    let st = streams["streams"].as_array().unwrap();
    assert_eq!(st.len(), 1, "{streams}");
    assert_eq!(st[0]["codec_type"], "data");
    assert_eq!(st[0]["codec_name"], "klv");
    assert_eq!(st[0]["codec_tag_string"], "KLVA");

    // The KLV bytes, back exactly.
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i", s(&ts), "-map", "0:d", "-c", "copy", "-f", "data", "-"])
        .output()
        .unwrap();
    assert!(o.status.success(), "ffmpeg: {}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.stdout.len(), klv.len());
    assert!(o.stdout == klv, "ffmpeg's KLV differs from podd's");

    // PTS per packet.
    let packets = probe(&["-show_packets", "-select_streams", "d"]);
    let pk = packets["packets"].as_array().unwrap();
    let mids = mid_times();
    assert_eq!(pk.len(), mids.len());
    for (p, &t) in pk.iter().zip(&mids) {
        assert_eq!(p["pts"].as_u64(), Some(pts_of_gps_ns(t)), "{p}");
    }
    let d: Vec<i64> = pk
        .windows(2)
        .map(|w| w[1]["pts"].as_i64().unwrap() - w[0]["pts"].as_i64().unwrap())
        .collect();
    println!(
        "ffprobe: {} KLV packets, first PTS {}, PTS steps {:?}..{:?}",
        pk.len(),
        pk[0]["pts"],
        d.iter().min(),
        d.iter().max()
    );
}

/// scripts/klv-video.sh: a `testsrc` video muxed with the TS export into one TS; ffprobe lists
/// both streams, every exposure's video frame and KLV packet share a PTS, and the KLV comes
/// back unchanged.
#[test]
fn video_and_klv_of_an_exposure_share_a_pts() {
    let dir = tempfile::tempdir().unwrap();
    let (klv, _) = export("klv", dir.path());
    let (ts, _) = export("ts-sync", dir.path());
    let muxed = dir.path().join("video+klv.ts");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/klv-video.sh");
    let o = Command::new("bash").arg(script).args([s(&ts), s(&muxed), "320x180"]).output().unwrap();
    assert!(o.status.success(), "klv-video.sh: {}", String::from_utf8_lossy(&o.stderr));

    let probe = |args: &[&str]| -> Value {
        let o = Command::new("ffprobe")
            .args(["-v", "error", "-of", "json"])
            .args(args)
            .arg(s(&muxed))
            .output()
            .expect("ffprobe on PATH");
        assert!(o.status.success(), "ffprobe: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let streams = probe(&["-show_entries", "stream=index,codec_type,codec_name,codec_tag_string"]);
    println!("ffprobe streams: {streams}");
    let st = streams["streams"].as_array().unwrap();
    let kinds: Vec<(&str, &str)> = st
        .iter()
        .map(|x| (x["codec_type"].as_str().unwrap(), x["codec_name"].as_str().unwrap()))
        .collect();
    assert_eq!(kinds, [("video", "h264"), ("data", "klv")], "{streams}");

    let pts_of = |sel: &str| -> Vec<u64> {
        let v = probe(&["-show_packets", "-select_streams", sel]);
        v["packets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["pts"].as_u64().unwrap_or_else(|| panic!("{sel}: {p}")))
            .collect()
    };
    let mut video = pts_of("v");
    video.sort_unstable();
    let klv_pts = pts_of("d");
    let want: Vec<u64> = mid_times().into_iter().map(pts_of_gps_ns).collect();
    assert_eq!(klv_pts, want, "KLV PTS are podd's");
    assert_eq!(video, want, "one video frame per exposure, at the exposure's PTS");
    println!("{} exposures: video frame PTS = KLV PTS for every one", want.len());

    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i", s(&muxed), "-map", "0:d", "-c", "copy", "-f", "data", "-"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let k = std::fs::read(klv).unwrap();
    if o.stdout != k {
        let i = o.stdout.iter().zip(&k).position(|(a, b)| a != b);
        panic!(
            "the muxed KLV differs from podd's: {} vs {} bytes, first difference at {i:?}: {:02x?} vs {:02x?}",
            o.stdout.len(),
            k.len(),
            &o.stdout[..40.min(o.stdout.len())],
            &k[..40]
        );
    }
}

/// `--format ts-sync`: ffprobe reads the synchronous form too (KLV, stream type 0x15), ffmpeg
/// strips the AU cells and gives back the exact KLV bytes, PTS per packet = podd's.
#[test]
fn ts_sync_export_is_read_by_ffprobe_and_ffmpeg() {
    let dir = tempfile::tempdir().unwrap();
    let (klv, _) = export("klv", dir.path());
    let (ts, _) = export("ts-sync", dir.path());
    let o = Command::new("ffprobe")
        .args(["-v", "error", "-of", "json", "-show_streams", "-show_packets", s(&ts)])
        .output()
        .unwrap();
    assert!(o.status.success(), "ffprobe: {}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let st = v["streams"].as_array().unwrap();
    assert_eq!(st.len(), 1);
    assert_eq!(st[0]["codec_name"], "klv");
    let want: Vec<u64> = mid_times().into_iter().map(pts_of_gps_ns).collect();
    let got: Vec<u64> =
        v["packets"].as_array().unwrap().iter().map(|p| p["pts"].as_u64().unwrap()).collect();
    assert_eq!(got, want);
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i", s(&ts), "-map", "0:d", "-c", "copy", "-f", "data", "-"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(o.stdout == std::fs::read(klv).unwrap(), "ffmpeg's KLV differs from podd's");
}

/// `podctl decode` of `file` (format `format`): the JSON lines, the summary last.
fn decode(format: &str, file: &Path) -> (Vec<Value>, Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["decode", "--format", format, s(file)])
        .output()
        .unwrap();
    assert!(o.status.success(), "decode {format}: {}", String::from_utf8_lossy(&o.stderr));
    let mut v: Vec<Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let sum = v.pop().unwrap();
    assert_eq!(sum["proto"], "summary");
    (v, sum)
}

/// `podctl decode --format klv|ts` (and `auto`) reads back every export: one ST 0601 line and
/// one ST 1107 line per exported EO, each with a valid checksum, its time stamp and names; from TS also its PTS. Garbage
/// before, between and after the packets is skipped and counted, the packets still come out.
#[test]
fn decode_reads_back_every_export() {
    let dir = tempfile::tempdir().unwrap();
    let mids = mid_times();
    let (klv, _) = export("klv", dir.path());
    let (ts, _) = export("ts", dir.path());
    let (ts_sync, _) = export("ts-sync", dir.path());
    for (format, file, with_pts) in [
        ("klv", &klv, false),
        ("auto", &klv, false),
        ("ts", &ts, true),
        ("auto", &ts, true),
        ("ts", &ts_sync, true),
    ] {
        let (all, sum) = decode(format, file);
        // The example turns `st1107` on: per exposure its ST 0601, then its ST 1107 packet.
        assert_eq!(all.len(), 2 * mids.len(), "{format} {}", file.display());
        assert_eq!(sum["frames"], 2 * mids.len(), "{sum}");
        assert_eq!(sum["crc_errors"], 0, "{sum}");
        let lines: Vec<&Value> = all.iter().step_by(2).collect();
        for (m, &t) in all.iter().skip(1).step_by(2).zip(&mids) {
            assert_eq!(m["set"], "st1107", "{m}");
            assert_eq!(m["checksum"], "valid", "{m}");
            assert_eq!(m["precision_time_stamp_us"], misp_time_us(t), "{m}");
            assert_eq!(m["sdcc_flp"][0]["n"], 6, "{m}");
            assert!(m["sensor_ecef_position_m"][2].is_f64(), "{m}");
            if with_pts {
                assert_eq!(m["pts"], pts_of_gps_ns(t), "{m}");
            }
        }
        for (l, &t) in lines.iter().zip(&mids) {
            assert_eq!(l["proto"], "klv");
            assert_eq!(l["set"], "st0601");
            assert_eq!(l["checksum"], "valid", "{l}");
            assert_eq!(l["precision_time_stamp_us"], misp_time_us(t), "{l}");
            assert_eq!(l["mission_id"], "KLV-EXPORT-TEST", "{l}");
            assert_eq!(l["uas_ls_version"], 19, "{l}");
            assert_eq!(l["security"]["classification"], 1, "{l}");
            assert!(l["frame_center_latitude_deg"].is_f64(), "{l}");
            if with_pts {
                assert_eq!(l["pts"], pts_of_gps_ns(t), "{l}");
            }
        }
        println!("decode {format} {}: {} packets, {sum}", file.display(), lines.len());
    }

    // Garbage around and inside: a bare KLV stream resynchronises after each.
    let k = std::fs::read(&klv).unwrap();
    // The whole first packet: the 16-byte key, its BER length, the value.
    let (len, n) = protocols::klv::ber::read_length(&k[16..]).unwrap();
    let first_len = 16 + n + len;
    let junk = b"\x06\x0E\x2B\x34garbage\x00\xFF";
    let noisy = [&junk[..], &k[..first_len], &junk[..], &k[first_len..], &junk[..]].concat();
    let f = dir.path().join("noisy.klv");
    std::fs::write(&f, &noisy).unwrap();
    let (lines, sum) = decode("klv", &f);
    assert_eq!(lines.len(), 2 * mids.len(), "{sum}");
    assert_eq!(sum["bytes_skipped"], 3 * junk.len(), "{sum}");
    // A TS with junk between its packets and a damaged packet: every other packet comes out.
    let t = std::fs::read(&ts).unwrap();
    let mut noisy = junk.to_vec();
    for (i, p) in t.chunks(188).enumerate() {
        noisy.extend_from_slice(p);
        if i % 50 == 7 {
            noisy.extend_from_slice(junk);
        }
    }
    let f = dir.path().join("noisy.ts");
    std::fs::write(&f, &noisy).unwrap();
    let (lines, sum) = decode("ts", &f);
    assert_eq!(lines.len(), 2 * mids.len(), "{sum}");
    assert!(sum["bytes_skipped"].as_u64().unwrap() > 0, "{sum}");
}

/// `podctl decode` of the public vectors: klvdata's valid packet with klvdata's values, its
/// packet with a wrong stored checksum reported as such, jMISB's ST 0903 file as 5 VMTI
/// packets; and `| head -1` ends it quietly.
#[test]
fn decode_reads_the_public_vectors() {
    let td = podd_testkit::testdata().join("klv");
    let (l, sum) = decode("klv", &td.join("klvdata_DynamicOnlyMISMMSPacketData.bin"));
    assert_eq!(l.len(), 1, "{sum}");
    assert_eq!(l[0]["checksum"], "valid");
    // klvdata 0.0.3's figures (protocols/tests/klv_vectors.rs).
    assert_eq!(l[0]["precision_time_stamp_us"], 1_231_798_102_000_000u64);
    let close = |k: &str, want: f64| {
        let got = l[0][k].as_f64().unwrap_or_else(|| panic!("{k}: {}", l[0]));
        assert!((got - want).abs() < 1e-9, "{k}: {got} vs {want}");
    };
    close("platform_heading_deg", 159.97436484321355);
    close("sensor_latitude_deg", 60.176822966978335);
    close("frame_center_longitude_deg", 29.15789012292302);
    assert_eq!(l[0]["uas_ls_version"], 6);

    let (l, sum) = decode("auto", &td.join("klvdata_DynamicConstantMISMMSPacketData.bin"));
    assert_eq!(l.len(), 1, "{sum}");
    assert_eq!(l[0]["checksum"], "mismatch", "{}", l[0]);
    assert_eq!(l[0]["checksum_stored"], "AA43");
    assert_eq!(l[0]["checksum_computed"], "3E1E");
    assert_eq!(sum["crc_errors"], 1);

    let (l, sum) = decode("klv", &td.join("jmisb_0903.bin"));
    assert_eq!(l.len(), 5, "{sum}");
    assert!(l.iter().all(|x| x["set"] == "st0903"), "{l:?}");
    println!("jMISB 0903: {}", l[0]);

    // A closed pipe: `podctl decode … | head -1` exits quietly (SIGPIPE status, no panic).
    let dir = tempfile::tempdir().unwrap();
    let (ts, _) = export("ts", dir.path());
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "set -o pipefail; {} decode --format ts {} | head -1 >/dev/null; echo ${{PIPESTATUS[0]}}",
            env!("CARGO_BIN_EXE_podctl"),
            s(&ts)
        ))
        .output()
        .unwrap();
    let code = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(code == "141" || code == "0", "exit {code}: {err}");
}
