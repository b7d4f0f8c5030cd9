//! Shared by the runtime tests: podsim's tower-crane rig in-process (a thread running
//! `podsim::run::run` with ptys and a datagram CAN bus in a temp dir — podsim's binary is not
//! reachable through `CARGO_BIN_EXE_*` from this crate), and the built `podd` binary run with
//! `--config` on a copy of `daemon/podsim-rig.example.toml` whose paths point into that dir.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// podd on podsim's rig for 8 s with the example's `[target]` header followed by the keys
/// `target_keys` (which come first in the table): at least 40 EOs watched, then `?LOCATE` on
/// every 4th frame at four spots over the 1920×1080 image (rays above the horizon are refused:
/// those ERRORs are printed, not returned). Returns podd, still running, and the TARGETs.
pub(crate) fn locate_on_rig(d: &Path, target_keys: &str) -> (Podd, Vec<serde_json::Value>) {
    let port = free_port();
    let cfg = write_config(d, port, |t| {
        assert!(t.contains("[target]\n"));
        t.replace("[target]\n", &format!("[target]\n{target_keys}"))
    });
    let mut sim = start_podsim(d, 8.0);
    let podd = start_podd(d, &cfg, &[]);
    let mut c = Client::connect(port);
    c.send(r#"?WATCH={"enable":true,"json":true};"#);
    // 40 EOs are 1.6 s of the 25 fps camera once podd has attached; 30 s allows the daemon's
    // start (device opens, the clock's first labelled SYNCs) many times over on a loaded
    // machine, and a rig that delivers nothing fails here instead of hanging.
    let mut frames = Vec::new();
    let t0 = Instant::now();
    while frames.len() < 40 && t0.elapsed() < Duration::from_secs(30) {
        let v = c.next();
        if v["class"] == "EO" {
            frames.push(v["frame"].as_u64().unwrap());
        }
    }
    assert!(frames.len() >= 40, "{} EOs; log:\n{}", frames.len(), podd.log_text());
    sim.join();
    let mut loc = Client::connect(port);
    let mut targets = Vec::new();
    for (k, frame) in frames.iter().step_by(4).enumerate() {
        let (u, v) = [(0.0, 0.0), (640.0, 360.0), (1800.0, 900.0), (100.0, 1070.0)][k % 4];
        loc.send(&format!(r#"?LOCATE={{"frame":{frame},"u":{u},"v":{v}}};"#));
        // (VERSION comes first on connecting.)
        let m = (0..5)
            .map(|_| loc.next())
            .find(|m| m["class"] == "TARGET" || m["class"] == "ERROR")
            .expect("TARGET or ERROR");
        if m["class"] == "TARGET" {
            targets.push(m);
        } else {
            eprintln!("frame {frame} ({u}, {v}): {m}");
        }
    }
    assert!(targets.len() >= 5, "only {} targets located", targets.len());
    (podd, targets)
}

/// The replay of a recording made by today's daemon answers every `/locate` request as it
/// was answered live (the compact records byte for byte) and gives exactly the TARGETs the
/// requester received (`targets`, the socket's objects), in order; no `/target` is recorded.
pub(crate) fn assert_replayed_targets(
    report: &podd::record::replay::ReplayReport,
    targets: &[serde_json::Value],
) {
    assert!(
        report.locate.identical() && report.locate.recorded >= targets.len(),
        "{:?}",
        report.locate
    );
    assert_eq!(report.target.recorded, 0, "a /target recorded: {:?}", report.target);
    let replayed: Vec<serde_json::Value> =
        report.replayed_target_json.iter().map(|j| serde_json::from_slice(j).unwrap()).collect();
    let sent: Vec<serde_json::Value> = targets
        .iter()
        .map(|t| {
            let mut t = t.clone();
            t.as_object_mut().unwrap().remove("class");
            t
        })
        .collect();
    assert_eq!(replayed, sent, "replayed TARGETs differ from those sent");
}

/// podsim running in a thread.
pub(crate) struct Sim {
    pub thread: Option<std::thread::JoinHandle<Result<(), String>>>,
    pub truth: PathBuf,
}

impl Sim {
    /// Waits for the run to end (its truth files are complete then).
    pub(crate) fn join(&mut self) {
        if let Some(t) = self.thread.take() {
            t.join().expect("podsim thread").expect("podsim run");
        }
    }
}

/// Starts podsim's tower-crane for `duration_s` with its links in `dir`.
pub(crate) fn start_podsim(dir: &Path, duration_s: f64) -> Sim {
    start_podsim_scenario(dir, podsim::scenario::Scenario::load("tower-crane").unwrap(), duration_s)
}

/// Starts podsim on scenario `s` (the tower-crane rig's devices) for `duration_s` with its
/// links in `dir`.
pub(crate) fn start_podsim_scenario(
    dir: &Path,
    mut s: podsim::scenario::Scenario,
    duration_s: f64,
) -> Sim {
    s.transports.pos_link = dir.join("pos").to_string_lossy().into_owned();
    s.transports.gnss_link = dir.join("gnss").to_string_lossy().into_owned();
    let bus = dir.join("canbus");
    let truth = dir.join("truth");
    let sink = podsim::can_sink::DatagramSink::join(&bus, "podsim").unwrap();
    let world = podsim::world::World::new(s);
    let opts = podsim::run::RunOptions {
        duration_ns: Some((duration_s * 1e9) as i64),
        rig_file: dir.join("rig.json"),
        truth_dir: truth.clone(),
    };
    let thread = std::thread::spawn(move || {
        let mut enc = podsim::protocol_encoders::ProtocolEncoders::new(&world.scenario);
        podsim::run::run(world, &mut enc, Some(Box::new(sink)), &opts)
            .map(|_| ())
            .map_err(|e| format!("{e:#}"))
    });
    Sim { thread: Some(thread), truth }
}

pub(crate) use podd_testkit::free_tcp_port as free_port;

/// The sim example config with every path in `dir` and the TCP port `port`; `edit` may change
/// the text further.
pub(crate) fn write_config(dir: &Path, port: u16, edit: impl Fn(String) -> String) -> PathBuf {
    write_example_config("podsim-rig.example.toml", dir, port, edit)
}

/// [`write_config`] from another of the daemon's example files (`example` in `daemon/`).
pub(crate) fn write_example_config(
    example: &str,
    dir: &Path,
    port: u16,
    edit: impl Fn(String) -> String,
) -> PathBuf {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join(example);
    let d = dir.display().to_string();
    let text = std::fs::read_to_string(example)
        .unwrap()
        .replace("/tmp/podsim/", &format!("{d}/"))
        .replace("/tmp/podd/", &format!("{d}/"))
        .replace("tcp_port = 2948", &format!("tcp_port = {port}"));
    let path = dir.join("podd.toml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// The podd child process, killed on drop.
pub(crate) struct Podd {
    pub child: Child,
    pub log: PathBuf,
}

impl Drop for Podd {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Podd {
    pub(crate) fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    /// SIGTERM, then wait for the process to exit; its exit status. The bound: a stop closes
    /// the recording (one MCAP summary of a few MB, written in well under a second) and the
    /// sockets; 10 s is 10× that on a machine whose cores a CPU hog keeps busy, and a daemon
    /// that hangs in shutdown fails here rather than hanging the suite.
    pub(crate) fn terminate(&mut self) -> std::process::ExitStatus {
        self.signal("-TERM");
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "podd did not exit");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub(crate) fn signal(&self, sig: &str) {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
    }
}

/// Starts `podd --config cfg` with extra environment.
pub(crate) fn start_podd(dir: &Path, cfg: &Path, env: &[(&str, String)]) -> Podd {
    let log = dir.join("podd.log");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_podd"));
    cmd.arg("--config")
        .arg(cfg)
        .env("RUST_LOG", "info")
        .env("PODD_LOG", "stderr")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let child =
        cmd.stdout(Stdio::null()).stderr(std::fs::File::create(&log).unwrap()).spawn().unwrap();
    Podd { child, log }
}

/// Messages a fake NOTIFY_SOCKET received, with their arrival times.
pub(crate) struct NotifyLog {
    pub path: PathBuf,
    pub messages: Arc<Mutex<Vec<(Instant, String)>>>,
    stop: Arc<AtomicBool>,
}

impl NotifyLog {
    pub(crate) fn bind(path: PathBuf) -> Self {
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        let messages = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, s) = (messages.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while !s.load(Ordering::SeqCst) {
                if let Ok(n) = sock.recv(&mut buf) {
                    let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                    m.lock().unwrap().push((Instant::now(), text));
                }
            }
        });
        NotifyLog { path, messages, stop }
    }

    /// Waits until a message containing `what` arrived (after `from` messages), returns its
    /// index.
    pub(crate) fn wait_for(&self, what: &str, from: usize, timeout: Duration) -> Option<usize> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Some(i) = self
                .messages
                .lock()
                .unwrap()
                .iter()
                .skip(from)
                .position(|(_, m)| m.lines().any(|l| l == what || l.starts_with(what)))
            {
                return Some(from + i);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    pub(crate) fn len(&self) -> usize {
        self.messages.lock().unwrap().len()
    }
}

impl Drop for NotifyLog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

/// A gpsd-protocol client on TCP.
pub(crate) struct Client {
    pub reader: BufReader<TcpStream>,
    pub writer: TcpStream,
}

impl Client {
    pub(crate) fn connect(port: u16) -> Client {
        let t0 = Instant::now();
        loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => {
                    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
                    return Client { reader: BufReader::new(s.try_clone().unwrap()), writer: s };
                }
                Err(e) if t0.elapsed() < Duration::from_secs(15) => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => panic!("connect 127.0.0.1:{port}: {e}"),
            }
        }
    }
    pub(crate) fn send(&mut self, line: &str) {
        self.writer.write_all(line.as_bytes()).unwrap();
        self.writer.write_all(b"\n").unwrap();
    }
    /// The next JSON line.
    pub(crate) fn next(&mut self) -> serde_json::Value {
        let mut line = String::new();
        let n = self.reader.read_line(&mut line).expect("read from podd");
        assert!(n > 0, "podd closed the connection");
        serde_json::from_str(line.trim_end()).unwrap_or_else(|e| panic!("{e}: {line:?}"))
    }
    /// Reads until a message of `class` comes (at most `limit` messages).
    pub(crate) fn until(&mut self, class: &str, limit: usize) -> serde_json::Value {
        for _ in 0..limit {
            let v = self.next();
            if v["class"] == class {
                return v;
            }
        }
        panic!("no {class} within {limit} messages");
    }
}

/// A CSV file with a header row.
pub(crate) struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    pub(crate) fn load(path: &Path) -> Csv {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(str::to_string).collect();
        let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
        Csv { header, rows }
    }
    pub(crate) fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))
    }
}
