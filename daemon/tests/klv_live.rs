//! `[outputs.klv] udp` / `file` from the running daemon: `podd --config` on podsim's live
//! tower-crane rig (see `runtime_common`) for 10 s, the KLV sent to a local UDP port and
//! appended to a file, then SIGTERM; what came out is checked against the recording:
//!
//! * `udp_klv_is_one_packet_per_eo`: every datagram is one ST 0601 packet (followed by the
//!   exposure's ST 1107 packet, which the example turns on, with the same time stamp) that
//!   protocols' decoder, klvdata and pymisb (protocols/tests/klv_decoders.py) decode with a
//!   valid checksum; one per non-degraded recorded EO, in order, its time stamp (tag 2) that EO's
//!   mid-exposure MISP time, so strictly increasing; the file holds the same bytes; the
//!   recording's `/klv` channel holds the same packets (each at its `/eo`'s host time), the
//!   Python `mcap` reader lists it and klvdata decodes its messages; `podctl replay` rebuilds
//!   `/klv` byte for byte; HEALTH counts the datagrams, none dropped.
//! * `udp_ts_is_read_by_ffprobe`: with `transport = "ts"` every datagram is 1..7 whole TS
//!   packets; the datagrams back to back equal the file; ffprobe lists one KLV data stream
//!   (`KLVA`), its PTS per packet are the EOs' `floor(mid_gps_ns · 9 / 10⁵) mod 2³³`, and
//!   `ffmpeg -map 0:d -c copy -f data` gives back exactly the recorded `/klv` packets;
//!   `podctl decode --format ts` of the capture gives every packet with a valid checksum and
//!   that PTS.
//!
//! No timing assertion: the bounds are the protocol's. Loopback UDP loses a datagram only when
//! the receiver's socket buffer is full; the receiving thread reads continuously into an 8 MiB
//! buffer (> 10 000 datagrams of ~250 bytes at 25 fps: minutes of a starved reader), so
//! exactly one datagram per packet is expected even under `stress-ng --cpu 2`. Which EOs are
//! degraded on a loaded machine varies; the test compares with the run's own recording.
#![allow(clippy::unwrap_used)]

mod klv_common;
mod runtime_common;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use podd::klv::packet::misp_time_us;
use podd::klv::ts::{PACKET, pts_of_gps_ns};
use podd::record::reader::{RecordedMessage, read_file};
use podd_core::fusion::engine::ExposureEo;
use runtime_common::*;
use serde_json::{Value, json};

const RUN_S: f64 = 10.0;
/// The commented-out destination in daemon/podsim-rig.example.toml (README's command uses it).
const EXAMPLE_UDP: &str = "# udp = \"127.0.0.1:5000\"";

/// Datagrams received on a loopback port, read by a thread until stopped.
struct Capture {
    port: u16,
    datagrams: Arc<Mutex<Vec<Vec<u8>>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Capture {
    fn start() -> Capture {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        nix::sys::socket::setsockopt(&s, nix::sys::socket::sockopt::RcvBuf, &(8 << 20)).unwrap();
        s.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
        let port = s.local_addr().unwrap().port();
        let datagrams = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, st) = (datagrams.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let mut buf = vec![0u8; 65536];
            loop {
                match s.recv(&mut buf) {
                    Ok(n) => d.lock().unwrap().push(buf[..n].to_vec()),
                    // Timed out: stop once asked and the socket is drained.
                    Err(_) if st.load(Ordering::SeqCst) => break,
                    Err(_) => {}
                }
            }
        });
        Capture { port, datagrams, stop, thread: Some(thread) }
    }

    /// Stops (after draining what arrived) and returns the datagrams in arrival order.
    fn finish(mut self) -> Vec<Vec<u8>> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.take().unwrap().join().unwrap();
        std::mem::take(&mut *self.datagrams.lock().unwrap())
    }
}

/// One daemon run on the rig with the KLV output.
struct Run {
    _tmp: tempfile::TempDir,
    datagrams: Vec<Vec<u8>>,
    file: Vec<u8>,
    recording: PathBuf,
    messages: Vec<RecordedMessage>,
    health: Vec<Value>,
}

impl Run {
    /// The recorded EOs that got a packet (not degraded), with their `/eo` host times.
    fn eos(&self) -> Vec<(i64, ExposureEo)> {
        self.messages
            .iter()
            .filter(|m| m.topic == "/eo")
            .map(|m| (m.host_ns, serde_json::from_slice::<ExposureEo>(&m.data).unwrap()))
            .filter(|(_, e)| !e.flags.degraded)
            .collect()
    }

    /// The recorded `/klv` messages (host time, packet).
    fn klv(&self) -> Vec<(i64, &[u8])> {
        self.messages
            .iter()
            .filter(|m| m.topic == "/klv")
            .map(|m| (m.host_ns, m.data.as_slice()))
            .collect()
    }
}

fn run_rig(transport: &str) -> Run {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().to_path_buf();
    let capture = Capture::start();
    let file = d.join(format!("live.{transport}"));
    // The example's [outputs.klv], its `udp` line uncommented and pointed at the capture.
    let udp = format!("udp = \"127.0.0.1:{}\"\nfile = \"{}\"", capture.port, file.display());
    let port = free_port();
    let cfg = write_config(&d, port, |t| {
        assert!(t.contains(EXAMPLE_UDP), "no `{EXAMPLE_UDP}` in podsim-rig.example.toml");
        t.replace(EXAMPLE_UDP, &udp)
            .replace("transport = \"ts\"", &format!("transport = \"{transport}\""))
            .replace("mission_id = \"podsim tower-crane\"", "mission_id = \"KLV-LIVE-TEST\"")
    });
    let mut sim = start_podsim(&d, RUN_S);
    let mut podd = start_podd(&d, &cfg, &[]);
    // HEALTH (once a second) while the rig runs.
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    let mut health = Vec::new();
    // A hang guard, not a bound on the result: the rig runs RUN_S; HEALTH comes once a second,
    // so 100 sent packets (4 s at 25 fps) are reported well inside it even when starved.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs_f64(RUN_S + 20.0) {
        let v = c.next();
        if v["class"] == "HEALTH" {
            let sent = v["klv"]["sent"].as_u64().unwrap_or(0);
            health.push(v);
            if sent >= 100 {
                break;
            }
        }
    }
    sim.join();
    podd.signal("-TERM");
    // A hang guard: SIGTERM finishes the recording and exits within a second when idle; 20 s
    // leaves a loaded machine two orders of magnitude.
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = podd.child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "podd did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "exit {status:?}:\n{}", podd.log_text());
    let log = podd.log_text();
    assert!(log.contains("KLV"), "the KLV output is not logged:\n{log}");
    let datagrams = capture.finish();

    let rec_dir = d.join("recordings");
    let files: Vec<PathBuf> =
        std::fs::read_dir(&rec_dir).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let messages = read_file(&files[0]).unwrap().messages;
    let file = std::fs::read(&file).unwrap();
    Run { _tmp: tmp, datagrams, file, recording: files[0].clone(), messages, health }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn udp_klv_is_one_packet_per_eo() {
    let run = run_rig("klv");
    let eos = run.eos();
    let klv = run.klv();
    let n = run.datagrams.len();
    eprintln!("{n} datagrams, {} non-degraded EOs, {} /klv messages", eos.len(), klv.len());
    // 10 s at 25 fps, less the start-up: at least 2 s of frames.
    assert!(n >= 50, "{n} datagrams");

    // One packet per non-degraded EO, as sent = as recorded = as appended to the file.
    assert_eq!(n, eos.len(), "datagrams vs non-degraded EOs");
    assert_eq!(klv.len(), n, "/klv messages vs datagrams");
    for (i, ((dg, (khost, kbytes)), (ehost, _))) in
        run.datagrams.iter().zip(&klv).zip(&eos).enumerate()
    {
        assert!(dg.as_slice() == *kbytes, "datagram {i} differs from /klv");
        assert_eq!(khost, ehost, "/klv {i} is not stamped like its /eo");
    }
    assert!(run.file == run.datagrams.concat(), "the file differs from the datagrams");

    // protocols' decoder: valid checksum, tag 2 = the EO's mid-exposure MISP time.
    let mut last = 0u64;
    let mut msl = 0;
    for (i, (dg, (_, eo))) in run.datagrams.iter().zip(&eos).enumerate() {
        // The example turns `st1107` on: the ST 0601 packet, then the exposure's ST 1107.
        let parts = klv_common::split_packets(dg);
        assert_eq!(parts.len(), 2, "datagram {i}: {} packets", parts.len());
        let p =
            protocols::klv::st0601::decode(parts[0]).unwrap_or_else(|e| panic!("packet {i}: {e}"));
        assert!(p.checksum.is_valid(), "packet {i}: {:?}", p.checksum);
        let t = p.set.precision_time_stamp_us.unwrap();
        assert_eq!(t, misp_time_us(eo.exposure.mid_gps_ns.ns()), "packet {i}");
        let m = protocols::klv::st1107::decode(parts[1])
            .unwrap_or_else(|e| panic!("ST 1107 packet {i}: {e}"));
        assert!(m.checksum.is_valid(), "ST 1107 packet {i}: {:?}", m.checksum);
        assert_eq!(m.set.precision_time_stamp_us, Some(t), "ST 1107 packet {i}");
        assert!(t > last, "packet {i}: time stamps not strictly increasing");
        last = t;
        assert_eq!(p.set.mission_id.as_deref(), Some("KLV-LIVE-TEST"));
        assert!(p.set.frame_center_latitude_deg.is_some(), "packet {i}: no frame centre");
        msl += usize::from(p.set.sensor_true_altitude_m.is_some());
    }
    eprintln!("{msl} of {n} packets carry the MSL altitude (POS undulation known)");

    // klvdata and pymisb.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("packets.bin"), run.datagrams.concat()).unwrap();
    let exp: Vec<Value> = eos
        .iter()
        .map(|(_, e)| {
            json!({
                "2": {"kind": "t", "v": misp_time_us(e.exposure.mid_gps_ns.ns()), "tol": 1},
                "3": {"kind": "s", "v": "KLV-LIVE-TEST"},
                "65": {"kind": "u", "v": 19},
                "48": {"kind": "sec", "v": 1},
            })
        })
        .collect();
    let v = klv_common::run_decoders(dir.path(), &exp);
    assert_eq!(v["sets"]["st0601"], n, "{v}");
    assert_eq!(v["sets"]["st1107"], n, "{v}");
    assert_eq!(v["klvdata"]["checksums_valid"], n);
    assert_eq!(v["pymisb"]["checksums_valid"], n);

    // The recording's /klv with the Python mcap reader and klvdata.
    let py = Command::new("python3").args(["-c", MCAP_KLV_CHECK]).arg(&run.recording).output();
    let py = py.unwrap();
    let text = String::from_utf8_lossy(&py.stdout);
    let m: Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text} {}", String::from_utf8_lossy(&py.stderr)));
    eprintln!("python mcap: {m}");
    assert_eq!(m["encoding"], "misb.st0601", "{m}");
    assert_eq!(m["messages"], n, "{m}");
    assert_eq!(m["checksums_valid"], n, "{m}");
    assert_eq!(m["st1107_packets"], n, "{m}");
    assert_eq!(m["precision_time_stamps_increasing"], true, "{m}");

    // podctl replay rebuilds /klv byte for byte.
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["--json", "replay", s(&run.recording)])
        .output()
        .unwrap();
    let r: Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stderr)));
    eprintln!("replay: klv {}", r["klv"]);
    assert!(o.status.success(), "replay: {r}");
    assert_eq!(r["verdict"], "identical", "{r}");
    assert_eq!(r["klv"]["identical"], true, "{r}");
    assert_eq!(r["klv"]["recorded"], n, "{r}");

    // HEALTH counts the datagrams; loopback drops none.
    let h = run.health.last().expect("a HEALTH");
    eprintln!("last HEALTH klv: {}", h["klv"]);
    assert!(h["klv"]["sent"].as_u64().unwrap() > 0, "{h}");
    assert!(h["klv"]["sent"].as_u64().unwrap() <= n as u64, "{h}");
    assert_eq!(h["klv"]["dropped"], 0, "{h}");
    assert!(h["status"].as_str().unwrap().contains("klv "), "{h}");
}

/// The recording's `/klv` channel through the Python `mcap` reader: the channel's encoding and
/// message count; each message split by its keys and BER lengths (SMPTE 336) into the ST 0601
/// packet, which klvdata decodes (valid checksum, tag 2 increasing), and the ST 1107 packet
/// after it (counted by key; klvdata knows no ST 1107).
const MCAP_KLV_CHECK: &str = r#"
import json, sys
import klvdata, klvdata.common
from mcap.reader import make_reader
ST0601 = bytes.fromhex("060e2b34020b01010e01030101000000")
ST1107 = bytes.fromhex("060e2b34020b01010e01030322000000")
def split(d):
    out, i = [], 0
    while i + 17 <= len(d):
        n, j = d[i + 16], i + 17
        if n & 0x80:
            k = n & 0x7F
            n, j = int.from_bytes(d[j:j + k], "big"), j + k
        out.append(d[i:j + n])
        i = j + n
    return out
r = make_reader(open(sys.argv[1], "rb"))
enc = [c.message_encoding for c in r.get_summary().channels.values() if c.topic == "/klv"]
n = valid = st1107 = 0
times = []
for _, ch, m in r.iter_messages(topics=["/klv"]):
    n += 1
    parts = split(bytes(m.data))
    st1107 += sum(1 for p in parts[1:] if p[:16] == ST1107)
    if not parts or parts[0][:16] != ST0601:
        continue
    pk = list(klvdata.StreamParser(parts[0]))
    if len(pk) == 1 and klvdata.common.packet_checksum(bytes(pk[0])) == bytes(pk[0])[-2:]:
        valid += 1
        times.append(pk[0].items[b"\x02"].value.value)
print(json.dumps({"encoding": enc[0] if enc else None, "messages": n, "checksums_valid": valid,
                  "st1107_packets": st1107,
                  "precision_time_stamps_increasing": all(a < b for a, b in zip(times, times[1:]))}))
"#;

#[test]
fn udp_ts_is_read_by_ffprobe() {
    let run = run_rig("ts");
    let eos = run.eos();
    let klv = run.klv();
    let n = run.datagrams.len();
    eprintln!("{n} datagrams, {} non-degraded EOs", eos.len());
    assert!(eos.len() >= 50, "{} EOs", eos.len());
    assert_eq!(klv.len(), eos.len());
    for (i, dg) in run.datagrams.iter().enumerate() {
        assert!(
            !dg.is_empty() && dg.len() % PACKET == 0 && dg.len() <= 7 * PACKET,
            "datagram {i}: {} bytes",
            dg.len()
        );
        assert!(dg.chunks(PACKET).all(|p| p[0] == 0x47), "datagram {i}: lost TS sync");
    }
    let ts = run.datagrams.concat();
    assert!(run.file == ts, "the file differs from the datagrams");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("captured.ts");
    std::fs::write(&path, &ts).unwrap();

    let o = Command::new("ffprobe")
        .args(["-v", "error", "-of", "json", "-show_streams", "-show_packets", s(&path)])
        .output()
        .expect("ffprobe on PATH (apt-get install ffmpeg; .ci/run does)");
    assert!(o.status.success(), "ffprobe: {}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let st = v["streams"].as_array().unwrap();
    eprintln!("ffprobe streams: {}", v["streams"]);
    assert_eq!(st.len(), 1, "{}", v["streams"]);
    assert_eq!(st[0]["codec_type"], "data");
    assert_eq!(st[0]["codec_name"], "klv");
    assert_eq!(st[0]["codec_tag_string"], "KLVA");
    let pts: Vec<u64> =
        v["packets"].as_array().unwrap().iter().map(|p| p["pts"].as_u64().unwrap()).collect();
    let want: Vec<u64> =
        eos.iter().map(|(_, e)| pts_of_gps_ns(e.exposure.mid_gps_ns.ns())).collect();
    assert_eq!(pts, want, "PTS per packet = the EO's mid-exposure time");
    eprintln!("ffprobe: {} KLV packets, PTS = the EOs' mid-exposure times", pts.len());

    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i", s(&path), "-map", "0:d", "-c", "copy", "-f", "data", "-"])
        .output()
        .unwrap();
    assert!(o.status.success(), "ffmpeg: {}", String::from_utf8_lossy(&o.stderr));
    let recorded: Vec<u8> = klv.iter().flat_map(|(_, b)| b.iter().copied()).collect();
    assert!(o.stdout == recorded, "ffmpeg's KLV differs from the recorded /klv");

    // podctl decode of the capture: every packet, checksum valid, PTS as ffprobe read it.
    let o = Command::new(env!("CARGO_BIN_EXE_podctl"))
        .args(["decode", "--format", "ts", s(&path)])
        .output()
        .unwrap();
    assert!(o.status.success(), "decode: {}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &Value| v["proto"] == "klv")
        .collect();
    // Per exposure its ST 0601 packet, then its ST 1107 packet, in one access unit.
    assert_eq!(lines.len(), 2 * want.len());
    for (pair, p) in lines.chunks(2).zip(&want) {
        assert_eq!(pair[0]["set"], "st0601", "{}", pair[0]);
        assert_eq!(pair[1]["set"], "st1107", "{}", pair[1]);
        for l in pair {
            assert_eq!(l["checksum"], "valid", "{l}");
            assert_eq!(l["pts"], *p, "{l}");
        }
    }
    let h = run.health.last().expect("a HEALTH");
    assert_eq!(h["klv"]["dropped"], 0, "{h}");
}

/// `podd --check` names a bad `[outputs.klv]` destination key and its line.
#[test]
fn check_names_bad_klv_keys_and_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    for (key, line, what) in [
        ("outputs.klv.udp", "udp = \"239.1.2.3\"", "HOST:PORT"),
        ("outputs.klv.udp", "udp = \"127.0.0.1:0\"", "port"),
        ("outputs.klv.transport", "transport = \"rtp\"", "unknown variant"),
        ("outputs.klv.multicast_ttl", "multicast_ttl = 0", "1..255"),
    ] {
        // The example's commented `udp` line (or, for `transport`, its own line) replaced.
        let at = if key.ends_with("transport") { "transport = \"ts\"" } else { EXAMPLE_UDP };
        let cfg = write_config(d, 2948, |t| t.replace(at, line));
        let text = std::fs::read_to_string(&cfg).unwrap();
        let want_line = text.lines().position(|l| l == line).unwrap() + 1;
        let o = Command::new(env!("CARGO_BIN_EXE_podd"))
            .arg("--check")
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{line}: accepted");
        assert!(
            err.contains(&format!(":{want_line}:")),
            "{line}: line {want_line} not named: {err}"
        );
        assert!(err.contains(key) && err.contains(what), "{line}: {err}");
    }
}
