//! The client socket with real gpsd clients: `gpspipe -w` (gpsd-clients) and the Python `gps`
//! module (python3-gps, run with /usr/bin/python3), a stuck client that must not slow the
//! producer, and the Unix socket's requests. Needs those packages; fails without them.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::os::unix::fs::PermissionsExt;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use podd::service::gpsd_json::{Att, Device, Eo, Message, Target, Tpv};
use podd::service::server::{Hub, LocateFailure, Locator, NoLocator, Server, ServerConfig};
use podd_core::fusion::engine::ExposureEo;
use podd_core::fusion::integrity::Reasons;
use podd_testkit::fixtures::{GPS_2017_NS, eo_fixture};
use podd_testkit::wait_for;
use serde_json::Value;

const DEV: &str = "/dev/ttyUSB0";

fn eo(frame: u64) -> ExposureEo {
    let mut cov = [[0.0; 6]; 6];
    for (i, row) in cov.iter_mut().enumerate() {
        row[i] = 1e-4 * (i as f64 + 1.0);
    }
    ExposureEo { covariance: cov, ..eo_fixture(frame, GPS_2017_NS + frame as i64 * 40_000_000) }
}

struct Rig {
    _rt: tokio::runtime::Runtime,
    server: Option<Server>,
    hub: Hub,
    addr: SocketAddr,
}

impl Rig {
    fn start(queue: usize, unix: Option<std::path::PathBuf>, locator: Arc<dyn Locator>) -> Rig {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let hub = Hub::new(queue);
        hub.set_devices(vec![Device {
            path: DEV.into(),
            driver: Some("NovAtel".into()),
            bps: Some(230_400),
            ..Device::default()
        }]);
        let cfg = ServerConfig { unix_socket: unix, tcp: Some("127.0.0.1:0".parse().unwrap()) };
        let server = rt.block_on(Server::start(&cfg, hub.clone(), locator)).unwrap();
        let addr = server.tcp_addr().unwrap();
        Rig { _rt: rt, server: Some(server), hub, addr }
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            let late = self._rt.block_on(s.shutdown(GUARD));
            assert!(late.is_empty() || std::thread::panicking(), "not finished: {late:?}");
        }
    }
}

/// Publishes TPV, ATT and EO at 25 Hz until dropped.
struct Producer {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Producer {
    fn start(hub: Hub) -> Producer {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut frame = 0u64;
            while !s.load(Ordering::Relaxed) {
                let e = eo(frame);
                hub.publish(&Message::Tpv(Tpv::from_eo(DEV, &e, Some(18))));
                hub.publish(&Message::Att(Att::from_eo(DEV, &e, Some(18))));
                hub.publish(&Message::Eo(Box::new(Eo::from_eo("podd", &e, Some(18)))));
                frame += 1;
                std::thread::sleep(Duration::from_millis(40));
            }
        });
        Producer { stop, thread: Some(thread) }
    }
}

impl Drop for Producer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (install gpsd-clients / python3-gps)"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn check_tpv(v: &Value) {
    assert_eq!(v["device"], DEV);
    assert_eq!(v["mode"], 3);
    assert!((v["lat"].as_f64().unwrap() - 47.397_741_9).abs() < 1e-9, "{v}");
    assert!((v["lon"].as_f64().unwrap() - 8.545_593_8).abs() < 1e-9, "{v}");
    assert_eq!(v["altHAE"].as_f64(), Some(488.25));
    assert!((v["speed"].as_f64().unwrap() - 5.0).abs() < 1e-9);
    assert!(v["time"].as_str().unwrap().starts_with("2017-01-01T00:00:"), "{v}");
}

#[test]
fn gpspipe_reads_tpv_and_att() {
    let rig = Rig::start(256, None, Arc::new(NoLocator));
    let _p = Producer::start(rig.hub.clone());
    let out = run(Command::new("timeout").args([
        "20",
        "gpspipe",
        "-w",
        "-n",
        "12",
        &format!("127.0.0.1:{}", rig.addr.port()),
    ]));
    eprintln!("gpspipe -w -n 12 output:\n{out}");
    let lines: Vec<Value> = out
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let class = |v: &Value| v["class"].as_str().unwrap().to_string();
    assert_eq!(class(&lines[0]), "VERSION");
    assert_eq!(lines[0]["proto_major"], 3);
    assert!(lines.iter().any(|v| class(v) == "DEVICES" && v["devices"][0]["path"] == DEV));
    assert!(lines.iter().any(|v| class(v) == "WATCH" && v["enable"] == true));
    let tpv: Vec<_> = lines.iter().filter(|v| class(v) == "TPV").collect();
    let att: Vec<_> = lines.iter().filter(|v| class(v) == "ATT").collect();
    assert!(!tpv.is_empty() && !att.is_empty(), "{out}");
    tpv.iter().for_each(|v| check_tpv(v));
    for a in att {
        assert!((a["heading"].as_f64().unwrap() - 123.5).abs() < 1e-9, "{a}");
        assert!((a["pitch"].as_f64().unwrap() + 2.25).abs() < 1e-9);
        assert!((a["roll"].as_f64().unwrap() - 1.5).abs() < 1e-9);
    }
    assert!(
        lines
            .iter()
            .any(|v| class(v) == "EO" && v["camera_ecef_m"][0].as_f64() == Some(4_273_000.123))
    );
}

#[test]
fn python_gps_client_reads_tpv() {
    let rig = Rig::start(256, None, Arc::new(NoLocator));
    let _p = Producer::start(rig.hub.clone());
    let script = r#"
import sys, json, gps
s = gps.gps(host="127.0.0.1", port=sys.argv[1], mode=gps.WATCH_ENABLE | gps.WATCH_JSON)
seen = {}
for _ in range(200):
    r = s.next()
    c = r.get("class")
    if c in ("TPV", "ATT") and c not in seen:
        seen[c] = r
    if len(seen) == 2:
        break
t, a = seen["TPV"], seen["ATT"]
print(json.dumps({"lat": s.fix.latitude, "lon": s.fix.longitude, "altHAE": s.fix.altHAE,
                  "mode": s.fix.mode, "time": t["time"], "speed": t["speed"], "heading": a["heading"],
                  "proto": s.version["proto_major"] if hasattr(s, "version") else None}))
"#;
    let out = run(Command::new("timeout").args([
        "20",
        "/usr/bin/python3",
        "-c",
        script,
        &rig.addr.port().to_string(),
    ]));
    eprintln!("python gps: {out}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    // s.fix is filled from the last TPV the client parsed (ATT does not touch it).
    assert!((v["lat"].as_f64().unwrap() - 47.397_741_9).abs() < 1e-9, "{v}");
    assert!((v["lon"].as_f64().unwrap() - 8.545_593_8).abs() < 1e-9, "{v}");
    assert_eq!(v["altHAE"].as_f64(), Some(488.25));
    assert_eq!(v["mode"], 3);
    assert!((v["heading"].as_f64().unwrap() - 123.5).abs() < 1e-9);
    assert_eq!(v["proto"], 3);
}

fn watch_tcp(addr: SocketAddr) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
    s
}

/// Reads lines until `count` EO lines have arrived; returns when the last arrived.
fn read_eos(s: TcpStream, count: usize) -> std::thread::JoinHandle<(usize, Instant)> {
    std::thread::spawn(move || {
        let mut r = BufReader::new(s);
        let mut line = String::new();
        let mut n = 0;
        while n < count {
            line.clear();
            if r.read_line(&mut line).unwrap() == 0 {
                break;
            }
            n += usize::from(line.starts_with("{\"class\":\"EO\""));
        }
        (n, Instant::now())
    })
}

/// Hang guard of the waits for the hub's client state (a loopback connect and a `?WATCH` take
/// milliseconds).
const GUARD: Duration = Duration::from_secs(10);

#[test]
fn stuck_client_does_not_slow_the_producer() {
    const N: usize = 20_000;
    const QUEUE: usize = 1024;
    let rig = Rig::start(QUEUE, None, Arc::new(NoLocator));
    let msgs: Vec<Message> = (0..N as u64)
        .map(|f| Message::Eo(Box::new(Eo::from_eo("podd", &eo(f), Some(18)))))
        .collect();
    // Each EO line is ~1 kB, so 20 000 of them (20 MB) exceed the loopback socket buffers.
    assert!(msgs[0].to_line().len() > 900);
    // The producer's time, then the fan-out's delivery awaited (so the counters below are
    // read after it).
    let publish_all = |hub: &Hub| {
        let t = Instant::now();
        for m in &msgs {
            hub.publish(m);
        }
        let took = t.elapsed();
        assert!(hub.flush(GUARD), "fan-out not done after {GUARD:?}");
        took
    };

    // Baseline: one client that reads everything.
    let fast = watch_tcp(rig.addr);
    wait_for("fast client watching", GUARD, || rig.hub.client_stats().iter().any(|c| c.watching));
    let reader = read_eos(fast.try_clone().unwrap(), usize::MAX);
    let baseline = publish_all(&rig.hub);

    // Now add a client that watches and never reads.
    let stuck = watch_tcp(rig.addr);
    wait_for("stuck client watching", GUARD, || {
        rig.hub.client_stats().iter().filter(|c| c.watching).count() == 2
    });
    let stuck_id = rig.hub.client_stats().iter().map(|c| c.id).max().unwrap();
    let stuck_stats =
        |hub: &Hub| hub.client_stats().into_iter().find(|c| c.id == stuck_id).unwrap();
    let with_stuck = publish_all(&rig.hub);
    let dropped_1 = stuck_stats(&rig.hub).dropped;
    let again = publish_all(&rig.hub);
    let dropped_2 = stuck_stats(&rig.hub).dropped;
    eprintln!(
        "publish {N} EO: baseline {baseline:?}, with stuck client {with_stuck:?} then {again:?}; \
         stuck dropped {dropped_1} then {dropped_2}; total dropped {}",
        rig.hub.dropped_total()
    );
    // The stuck client costs at most one more queue push per message: generous 4× + 200 ms.
    let bound = baseline * 4 + Duration::from_millis(200);
    assert!(
        with_stuck < bound && again < bound,
        "producer slowed: {with_stuck:?}/{again:?} vs {baseline:?}"
    );
    // It loses its oldest messages, counted; its queue stays bounded.
    assert!(dropped_1 > 0, "stuck client dropped nothing");
    assert!(dropped_2 >= dropped_1 + (N - QUEUE) as u64, "{dropped_1} → {dropped_2}");
    assert!(stuck_stats(&rig.hub).queued <= QUEUE);

    // EO output to the well-behaved client still flows: a fresh EO reaches it promptly.
    drop(reader);
    let fresh = watch_tcp(rig.addr);
    wait_for("fresh client watching", GUARD, || {
        rig.hub.client_stats().iter().filter(|c| c.watching).count() == 3
    });
    let r = read_eos(fresh, 1);
    let sent = Instant::now();
    rig.hub.publish(&msgs[0]);
    let (n, at) = r.join().unwrap();
    assert_eq!(n, 1);
    assert!(at - sent < Duration::from_millis(500), "EO took {:?}", at - sent);
    drop((stuck, fast));
}

struct FixedLocator;

impl Locator for FixedLocator {
    fn locate(&self, frame: u64, u: f64, v: f64) -> Result<Target, LocateFailure> {
        if frame != 7 {
            return Err(LocateFailure::NoEo { frame, kept: 1 });
        }
        Ok(Target {
            frame,
            u,
            v,
            lat: 47.4,
            lon: 8.5,
            alt_hae: 400.0,
            ecef_m: [1.0, 2.0, 3.0],
            gps_ns: 0,
            sigma_neu_m: [0.1, 0.1, 0.2],
            cov_neu_m2: [0.01, 0.0, 0.0, 0.01, 0.0, 0.04],
            range_m: 150.0,
            surface: Default::default(),
            surface_sigma_m: 0.2,
            degraded: false,
            reasons: Reasons::NONE,
        })
    }
}

#[test]
fn unix_socket_requests() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("podd.sock");
    std::fs::write(&path, b"").unwrap();
    // A regular file in the way is not removed.
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let cfg = ServerConfig { unix_socket: Some(path.clone()), tcp: None };
    assert!(rt.block_on(Server::start(&cfg, Hub::new(8), Arc::new(NoLocator))).is_err());
    std::fs::remove_file(&path).unwrap();

    let rig = Rig::start(64, Some(path.clone()), Arc::new(FixedLocator));
    let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o660, "socket mode {mode:o}");
    rig.hub.publish(&Message::Tpv(Tpv::from_eo(DEV, &eo(3), Some(18))));

    let s = std::os::unix::net::UnixStream::connect(&path).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut w = s.try_clone().unwrap();
    let mut r = BufReader::new(s);
    let mut next = || {
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        assert!(l.ends_with("\r\n"), "{l:?}");
        serde_json::from_str::<Value>(&l).unwrap()
    };
    assert_eq!(next()["class"], "VERSION");
    w.write_all(b"?DEVICES;\n?POLL;\n?LOCATE={\"frame\":7,\"u\":10.5,\"v\":20};\n?LOCATE={\"frame\":8,\"u\":1,\"v\":2};\n?FOO;\n").unwrap();
    let d = next();
    assert_eq!(
        (d["class"].as_str(), d["devices"][0]["bps"].as_u64()),
        (Some("DEVICES"), Some(230_400))
    );
    let p = next();
    assert_eq!(p["class"], "POLL");
    assert_eq!(p["active"], 1);
    check_tpv(&p["tpv"][0]);
    assert_eq!(p["tpv"][0]["class"], "TPV");
    let t = next();
    assert_eq!(
        (t["class"].as_str(), t["frame"].as_u64(), t["u"].as_f64()),
        (Some("TARGET"), Some(7), Some(10.5))
    );
    let e = next();
    assert_eq!(
        (e["class"].as_str(), e["message"].as_str()),
        (Some("ERROR"), Some("LOCATE: no EO for frame 8 among the last 1 exposures"))
    );
    assert_eq!(next()["message"], "Unrecognized request 'FOO'");
    // An over-long line is discarded with an ERROR, and the next request works (resync).
    w.write_all(&vec![b'x'; 5000]).unwrap();
    w.write_all(b"\n?VERSION;\n").unwrap();
    assert_eq!(next()["class"], "ERROR");
    assert_eq!(next()["class"], "VERSION");
    // Not watching: published messages do not arrive; after ?WATCH they do. As in gpsd,
    // enable alone leaves json off (nothing streams) and json alone enables.
    w.write_all(b"?WATCH={\"enable\":true};\n").unwrap();
    assert_eq!(next()["class"], "DEVICES");
    let wa = next();
    assert_eq!((wa["class"].as_str(), wa["json"].as_bool()), (Some("WATCH"), Some(false)));
    rig.hub.publish(&Message::Att(Att::from_eo(DEV, &eo(4), Some(18))));
    w.write_all(b"?WATCH={\"json\":true};\n").unwrap();
    assert_eq!(next()["class"], "DEVICES", "the ATT published before json:true is not sent");
    let wa = next();
    assert_eq!((wa["enable"].as_bool(), wa["json"].as_bool()), (Some(true), Some(true)));
    rig.hub.publish(&Message::Att(Att::from_eo(DEV, &eo(4), Some(18))));
    assert_eq!(next()["class"], "ATT");
    // A client that goes away is forgotten (no queue kept for it).
    assert_eq!(rig.hub.client_count(), 1);
    drop((r, w));
    wait_for("client removed", GUARD, || rig.hub.client_count() == 0);
    drop(rig);
    assert!(!path.exists(), "shutdown removes the socket");
}

/// A `?LOCATE` answer goes to its requester only, once, watching or not: another watcher's
/// stream carries no TARGET it did not ask for. (Before issue 17 the daemon published every
/// TARGET to every watcher.)
#[test]
fn a_target_goes_to_its_requester_only() {
    let rig = Rig::start(64, None, Arc::new(FixedLocator));
    let open = || {
        let s = TcpStream::connect(rig.addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let w = s.try_clone().unwrap();
        (BufReader::new(s), w)
    };
    let next = |r: &mut BufReader<TcpStream>| {
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        serde_json::from_str::<Value>(&l).unwrap()
    };
    let (mut r, mut w) = open();
    let (mut other, mut ow) = open();
    ow.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
    for class in ["VERSION", "DEVICES", "WATCH"] {
        assert_eq!(next(&mut other)["class"], class);
    }
    assert_eq!(next(&mut r)["class"], "VERSION");
    // Not watching: the answer.
    w.write_all(b"?LOCATE={\"frame\":7,\"u\":1,\"v\":2};\n?VERSION;\n").unwrap();
    assert_eq!(next(&mut r)["class"], "TARGET");
    assert_eq!(next(&mut r)["class"], "VERSION");
    // Watching: exactly one TARGET per request, errors still answered.
    w.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n").unwrap();
    assert_eq!(next(&mut r)["class"], "DEVICES");
    assert_eq!(next(&mut r)["class"], "WATCH");
    w.write_all(b"?LOCATE={\"frame\":7,\"u\":3,\"v\":4};\n?LOCATE={\"frame\":9,\"u\":1,\"v\":1};\n?VERSION;\n")
        .unwrap();
    let t = next(&mut r);
    assert_eq!((t["class"].as_str(), t["u"].as_f64()), (Some("TARGET"), Some(3.0)));
    assert_eq!(next(&mut r)["class"], "ERROR");
    assert_eq!(next(&mut r)["class"], "VERSION", "no second TARGET copy");
    // The requests were answered before this EO is published: had a TARGET gone to the
    // other watcher, it would come before the EO.
    rig.hub.publish(&Message::Eo(Box::new(Eo::from_eo("podd", &eo(7), Some(18)))));
    let m = next(&mut other);
    assert_eq!(m["class"], "EO", "the other watcher got {m}");
}

/// Per client, `?LOCATE` beyond the token bucket (burst 3, then 0.01/s) gets `ERROR` "rate
/// limited" without locating; another client has its own bucket. The bound: a token refills
/// in 100 s, and the 10 requests are written and answered in far less on any machine.
#[test]
fn locate_is_rate_limited_per_client() {
    use podd::service::server::ClientLimits;
    let rig = Rig::start(64, None, Arc::new(FixedLocator));
    rig.hub.set_limits(ClientLimits {
        locate_rate_hz: 0.01,
        locate_burst: 3,
        ..ClientLimits::default()
    });
    let answers = |n: usize| {
        let s = TcpStream::connect(rig.addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut w = s.try_clone().unwrap();
        let mut r = BufReader::new(s);
        let mut l = String::new();
        r.read_line(&mut l).unwrap(); // VERSION
        for _ in 0..n {
            w.write_all(b"?LOCATE={\"frame\":7,\"u\":1,\"v\":2};\n").unwrap();
        }
        (0..n)
            .map(|_| {
                let mut l = String::new();
                r.read_line(&mut l).unwrap();
                let v: Value = serde_json::from_str(&l).unwrap();
                match v["class"].as_str() {
                    Some("TARGET") => "TARGET".to_string(),
                    _ => v["message"].as_str().unwrap_or_default().to_string(),
                }
            })
            .collect::<Vec<_>>()
    };
    for _ in 0..2 {
        let got = answers(10);
        assert_eq!(got[..3], ["TARGET", "TARGET", "TARGET"], "{got:?}");
        for m in &got[3..] {
            assert!(
                m.starts_with("LOCATE: rate limited") && m.contains("outputs.locate_burst = 3"),
                "{m}"
            );
        }
    }
}

/// Beyond `max_clients` a connection gets one `ERROR` "too many clients" and is closed; when
/// a client leaves, a new one is taken again.
#[test]
fn beyond_max_clients_a_connection_is_refused_politely() {
    use podd::service::server::ClientLimits;
    let rig = Rig::start(64, None, Arc::new(NoLocator));
    rig.hub.set_limits(ClientLimits { max_clients: 2, ..ClientLimits::default() });
    let first_line = |s: &TcpStream| {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        let v: Value = serde_json::from_str(&l).unwrap();
        let mut rest = String::new();
        (v, r.read_line(&mut rest).map(|n| n == 0).unwrap_or(false))
    };
    let a = TcpStream::connect(rig.addr).unwrap();
    let b = TcpStream::connect(rig.addr).unwrap();
    wait_for("two clients", GUARD, || rig.hub.client_count() == 2);
    let c = TcpStream::connect(rig.addr).unwrap();
    let (v, closed) = first_line(&c);
    assert_eq!(v["class"], "ERROR", "{v}");
    assert!(v["message"].as_str().unwrap().contains("too many clients"), "{v}");
    assert!(closed, "the refused connection stays open");
    assert_eq!(rig.hub.refused_total(), 1);
    drop(a);
    wait_for("one client left", GUARD, || rig.hub.client_count() == 1);
    let d = TcpStream::connect(rig.addr).unwrap();
    let mut r = BufReader::new(d.try_clone().unwrap());
    d.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut l = String::new();
    r.read_line(&mut l).unwrap();
    assert!(l.contains(r#""class":"VERSION""#), "{l}");
    drop(b);
}

/// `nmea` and `raw` watchers get device data as gpsd's `raw_report`/`pseudonmea_report` send
/// it: sentences to nmea and raw ≥ 1, binary verbatim to raw 2, hex dumps to raw 1, pseudo-NMEA
/// to nmea only; each filtered by `device`.
#[test]
fn nmea_and_raw_watchers() {
    use podd::service::gpsd_json::RawKind;
    let rig = Rig::start(64, None, Arc::new(NoLocator));
    let open = |watch: &str| {
        let s = TcpStream::connect(rig.addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut w = s.try_clone().unwrap();
        let mut r = BufReader::new(s);
        w.write_all(format!("{watch}\n").as_bytes()).unwrap();
        for _ in 0..3 {
            let mut l = String::new();
            r.read_line(&mut l).unwrap(); // VERSION, DEVICES, WATCH
        }
        (r, w)
    };
    let (mut nmea, _w1) = open(r#"?WATCH={"nmea":true}"#);
    let (mut raw1, _w2) = open(r#"?WATCH={"raw":1}"#);
    let (mut raw2, _w3) = open(r#"?WATCH={"raw":2,"device":"/dev/pos"}"#);
    let (mut json, _w4) = open(r#"?WATCH={"json":true}"#);
    wait_for("four watchers", GUARD, || {
        rig.hub.client_stats().iter().filter(|c| c.watching).count() == 4
    });
    let gga = "$GNGGA,120000.00,3031.698,N,11421.432,E,4,18,0.9,40.000,M,-10.000,M,,*68\r\n";
    assert_eq!(rig.hub.publish_raw("/dev/gnss", RawKind::Sentence, gga.as_bytes()), 2);
    assert_eq!(rig.hub.publish_raw("/dev/pos", RawKind::Binary, &[0xaa, 0x44, 0x12]), 1);
    let hex = podd::service::gpsd_json::hexdump_line(&[0xaa, 0x44, 0x12]);
    assert_eq!(rig.hub.publish_raw("/dev/pos", RawKind::Packet, hex.as_bytes()), 1);
    let pseudo = "$GPZDA,120000.000,23,12,2026,00,00*51\r\n";
    assert_eq!(rig.hub.publish_raw("/dev/pos", RawKind::PseudoNmea, pseudo.as_bytes()), 1);
    rig.hub.publish(&Message::Tpv(Tpv::from_eo(DEV, &eo(1), Some(18))));
    let line = |r: &mut BufReader<TcpStream>| {
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        l
    };
    assert_eq!(line(&mut nmea), gga);
    assert_eq!(line(&mut nmea), pseudo);
    assert_eq!(line(&mut raw1), gga);
    assert_eq!(line(&mut raw1), "aa4412\r\n");
    let mut b = [0u8; 3];
    std::io::Read::read_exact(&mut raw2, &mut b).unwrap();
    assert_eq!(b, [0xaa, 0x44, 0x12], "verbatim, and only its device");
    assert!(line(&mut json).starts_with("{\"class\":\"TPV\""), "json gets no device data");
}

/// Issue 19, shutdown like mini-redis: `Server::shutdown` tells every task it started to end
/// and waits for them: it reports nothing late, the listener is closed (a new connect is
/// refused) and each connected client reads end-of-file (its task closed the connection),
/// the Unix socket file is gone. Before, `shutdown` aborted the accept tasks, sent the stop
/// and returned without waiting for any client task.
#[test]
fn shutdown_awaits_the_listener_and_every_client() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("podd.sock");
    let mut rig = Rig::start(64, Some(sock.clone()), Arc::new(NoLocator));
    let clients: Vec<TcpStream> = (0..20).map(|_| watch_tcp(rig.addr)).collect();
    wait_for("20 watchers", GUARD, || {
        rig.hub.client_stats().iter().filter(|c| c.watching).count() == 20
    });
    let server = rig.server.take().unwrap();
    let late = rig._rt.block_on(server.shutdown(GUARD));
    assert!(late.is_empty(), "not finished: {late:?}");
    assert_eq!(rig.hub.client_count(), 0, "client tasks still registered");
    assert!(TcpStream::connect(rig.addr).is_err(), "the listener still accepts");
    assert!(!sock.exists(), "{} left behind", sock.display());
    for c in clients {
        c.set_read_timeout(Some(GUARD)).unwrap();
        let mut r = BufReader::new(c);
        let mut l = String::new();
        // VERSION, DEVICES, WATCH, then end-of-file.
        let mut lines = 0;
        while r.read_line(&mut l).expect("EOF, not a timeout") > 0 {
            lines += 1;
            l.clear();
        }
        assert!(lines <= 3, "{lines} lines before EOF");
    }
}
