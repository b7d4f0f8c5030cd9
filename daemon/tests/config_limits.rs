//! Issue 17's config limits: whatever number a configuration file holds, `--check` (here
//! `config::parse`, its in-process core) either refuses it by key and line, or the pipeline it
//! describes runs — it never panics or aborts. Every numeric key of both example files gets
//! extreme values (0, ±1, the integer limits, 2³²−1, ±1e300, ±inf, NaN, 1e-300) and a few
//! pseudo-random ones spread over 40 decades; every configuration that passes is built into a
//! pipeline and fed 3 s of podsim's tower-crane streams (with the test's overflow checks on).
//!
//! The second test starts the real daemon on what `--check` passes: a seeded sample that
//! covers every key with a passing value (several keys per file, each at one of its passing
//! extremes; `PODD_FUZZ_START_ALL=1`: every passing single-key variant instead), each written
//! to its own folder with every path in it (devices, sockets, recordings) moved there — so the
//! devices are missing, which is what lets many daemons start at once on one machine and
//! still runs the whole start-up: the file is loaded, the engine, the clock models, the
//! locator and the tracker are built with those numbers (where the capacity overflows and the
//! 378 GB allocation of the issue were), the client sockets bound, the recording started, the
//! KLV output opened, every device opened and retried with its back-off; what the numbers do
//! to data the first test covers. `podd --config` runs 2 s, gets SIGTERM and must exit by
//! itself within [`EXIT_BOUND`], without a panic (exit 101, "panicked") or a signal death
//! (SIGABRT, SIGSEGV). `podd --check` as a subprocess must agree with the in-process verdict
//! on every sampled file, and on a sample of refused ones (exit 2, naming the key).
#![allow(clippy::unwrap_used)]

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use podd::service::config::{self, ConfigError};
use toml::Value;

/// The examples the variants come from.
const EXAMPLES: [&str; 2] = ["podd.example.toml", "podsim-rig.example.toml"];

/// How long each daemon runs before SIGTERM.
const RUN_FOR: Duration = Duration::from_secs(2);

/// The longest a daemon may take to exit after SIGTERM: it awaits its device tasks and its
/// client tasks (2 s each at most, `SHUTDOWN_WAIT`) and writes the recording's summary (a few
/// kB after 2 s); 15 s is that with a wide margin for several daemons on a loaded 2-core
/// machine. A daemon that hangs in shutdown fails here.
const EXIT_BOUND: Duration = Duration::from_secs(15);

/// One example file with the numbers at `keys` changed.
#[derive(Clone)]
struct Variant {
    example: &'static str,
    keys: Vec<(String, Value)>,
    table: toml::Table,
}

impl Variant {
    fn name(&self) -> String {
        let keys: Vec<String> = self.keys.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        format!("{}: {}", self.example, keys.join(", "))
    }
}

/// An example file's name, its table and its numeric keys with their values.
type Example = (&'static str, toml::Table, Vec<(String, Value)>);

/// The example files as tables, with their numeric keys.
fn examples() -> Vec<Example> {
    EXAMPLES
        .iter()
        .map(|example| {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(example);
            let table: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
            let mut leaves = Vec::new();
            numeric_leaves(&table, "", &mut leaves);
            assert!(leaves.len() > 40, "{example}: {} numeric keys", leaves.len());
            (*example, table, leaves)
        })
        .collect()
}

/// Every single-key variant: each numeric key of each example at each of [`extremes`].
fn variants() -> Vec<Variant> {
    let mut out = Vec::new();
    for (example, table, leaves) in examples() {
        for (key, _) in &leaves {
            for v in extremes() {
                let t = with_value(&table, key, &v);
                out.push(Variant { example, keys: vec![(key.clone(), v)], table: t });
            }
        }
    }
    out
}

/// Every numeric leaf of `t`: its dotted key and value.
fn numeric_leaves(t: &toml::Table, prefix: &str, out: &mut Vec<(String, Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            Value::Integer(_) | Value::Float(_) => out.push((key, v.clone())),
            Value::Table(sub) => numeric_leaves(sub, &key, out),
            Value::Array(a)
                if a.iter().all(|x| matches!(x, Value::Integer(_) | Value::Float(_))) =>
            {
                out.push((key, v.clone()))
            }
            _ => {}
        }
    }
}

/// `t` with the value at dotted `key` replaced by `v` (each element of an array).
fn with_value(t: &toml::Table, key: &str, v: &Value) -> toml::Table {
    let mut t = t.clone();
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = &mut t;
    for p in &parts[..parts.len() - 1] {
        cur = cur.get_mut(*p).and_then(Value::as_table_mut).expect("table on the path");
    }
    let last = parts[parts.len() - 1];
    let new = match cur.get(last) {
        Some(Value::Array(a)) => Value::Array(vec![v.clone(); a.len()]),
        _ => v.clone(),
    };
    cur.insert(last.to_string(), new);
    t
}

fn extremes() -> Vec<Value> {
    let mut v = vec![
        Value::Integer(0),
        Value::Integer(1),
        Value::Integer(-1),
        Value::Integer(i64::MAX),
        Value::Integer(i64::MIN),
        Value::Integer(u32::MAX as i64),
        Value::Float(0.0),
        Value::Float(-1.0),
        Value::Float(1e300),
        Value::Float(-1e300),
        Value::Float(1e-300),
        Value::Float(f64::INFINITY),
        Value::Float(f64::NEG_INFINITY),
        Value::Float(f64::NAN),
    ];
    // Pseudo-random magnitudes over 1e-20 … 1e20, both signs, as floats and as integers.
    let mut r: u64 = 0x9E37_79B9_7F4A_7C15;
    for _ in 0..6 {
        r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let u = (r >> 11) as f64 / (1u64 << 53) as f64;
        let x = 10f64.powf(-20.0 + 40.0 * u) * if r & 1 == 0 { 1.0 } else { -1.0 };
        v.push(Value::Float(x));
        if x.abs() < 9e18 {
            v.push(Value::Integer(x as i64));
        }
    }
    v
}

#[test]
fn no_number_in_a_config_crashes_check_or_the_pipeline() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("emit");
    let world = podsim::world::World::new(podsim::scenario::Scenario::load("tower-crane").unwrap());
    podsim::emit::emit(world, 3_000_000_000, &dir).unwrap();
    let events = podd_rig::replay::load_emit_folder(&dir).unwrap();

    let (mut refused, mut ran, mut variants) = (0, 0, 0);
    for var in self::variants() {
        variants += 1;
        let (example, (key, v)) = (var.example, &var.keys[0]);
        let text = toml::to_string(&var.table).unwrap();
        let c = match config::parse(&text, example) {
            Ok(c) => c,
            Err(ConfigError::Invalid { key: k, line, message, .. }) => {
                assert!(line >= 1 && !k.is_empty(), "{key} = {v}: unlocated refusal");
                // It names the key changed (an array key with its element), or — a rule
                // between two keys, refused at the other — says it in its message.
                let last = key.rsplit('.').next().unwrap();
                assert!(
                    k.starts_with(key.as_str()) || message.contains(last),
                    "{example}: {key} = {v} refused as {k}: {message}"
                );
                refused += 1;
                continue;
            }
            // A value of the wrong type or out of the type's range: refused by serde,
            // with its key and line, as Invalid too; anything else is a bug.
            Err(e) => panic!("{key} = {v}: {e}"),
        };
        let Ok(cfg) = podd::service::pipeline_config::from_config(&c) else {
            panic!("{key} = {v}: --check passed, the camera does not build");
        };
        // The pipeline it describes runs on real streams without panicking.
        podd_rig::replay::replay_events(&events, &cfg)
            .unwrap_or_else(|e| panic!("{key} = {v}: {e}"));
        ran += 1;
    }
    eprintln!("{variants} variants: {refused} refused by key and line, {ran} ran the pipeline");
    assert!(refused > variants / 3 && ran > 100, "{refused} refused, {ran} ran");
}

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

/// Whether `--check`'s core passes the table.
fn passes(t: &toml::Table, example: &str) -> bool {
    config::parse(&toml::to_string(t).unwrap(), example).is_ok()
}

/// Keys changed per sampled file: 145 keys over ~40 files.
const KEYS_PER_FILE: usize = 4;

/// The seeded sample: per example, its keys that have a passing value in a shuffled order,
/// [`KEYS_PER_FILE`] at a time, each at one of its passing values (seeded); a key whose value
/// makes the file fail with the others (a cross-key rule) goes into a file of its own, which
/// passes by construction. Every key with a passing value is in exactly one sampled file.
fn sample(passing: &[Variant]) -> Vec<Variant> {
    let mut rng = Rng(0x0DDC_0FFE_E156_00D0);
    let mut out = Vec::new();
    for (example, table, leaves) in examples() {
        let mut keys: Vec<&String> = leaves
            .iter()
            .map(|(k, _)| k)
            .filter(|k| passing.iter().any(|p| p.example == example && p.keys[0].0 == **k))
            .collect();
        rng.shuffle(&mut keys);
        let mut alone = Vec::new();
        for group in keys.chunks(KEYS_PER_FILE) {
            let mut var = Variant { example, keys: Vec::new(), table: table.clone() };
            for key in group {
                let values: Vec<&Variant> = passing
                    .iter()
                    .filter(|p| p.example == example && p.keys[0].0 == **key)
                    .collect();
                let pick = values[rng.below(values.len())];
                let (k, v) = &pick.keys[0];
                let t = with_value(&var.table, k, v);
                if passes(&t, example) {
                    var.table = t;
                    var.keys.push((k.clone(), v.clone()));
                } else {
                    alone.push(pick.clone());
                }
            }
            if !var.keys.is_empty() {
                out.push(var);
            }
        }
        out.extend(alone);
    }
    out
}

/// `t` with every absolute path (devices, sockets, recordings, KLV file) moved under `dir`,
/// and the TCP port `port` unless the variant sets it.
fn localised(t: &toml::Table, dir: &Path, port: u16, keep_port: bool) -> toml::Table {
    fn walk(v: &mut Value, dir: &Path) {
        match v {
            Value::String(s) if s.starts_with('/') => {
                *s = dir.join(s.trim_start_matches('/')).display().to_string();
            }
            Value::Table(t) => t.iter_mut().for_each(|(_, x)| walk(x, dir)),
            Value::Array(a) => a.iter_mut().for_each(|x| walk(x, dir)),
            _ => {}
        }
    }
    let mut v = Value::Table(t.clone());
    walk(&mut v, dir);
    let Value::Table(mut t) = v else { unreachable!() };
    if !keep_port && let Some(Value::Table(o)) = t.get_mut("outputs") {
        o.insert("tcp_port".into(), Value::Integer(port.into()));
    }
    t
}

/// What one daemon run gave.
struct Started {
    name: String,
    /// `podd --check`'s exit code.
    check: Option<i32>,
    /// The daemon exited before SIGTERM.
    early: bool,
    /// Its exit code, or the signal that ended it.
    code: Option<i32>,
    signal: Option<i32>,
    /// SIGTERM to exit.
    exit_s: f64,
    panicked: bool,
    stderr_tail: String,
}

/// Writes `var` into `dir`, runs `podd --check` and `podd --config` on it.
fn start_one(var: &Variant, dir: &Path) -> Started {
    std::fs::create_dir_all(dir).unwrap();
    let keep_port = var.keys.iter().any(|(k, _)| k == "outputs.tcp_port");
    let t = localised(&var.table, dir, podd_testkit::free_tcp_port(), keep_port);
    let path = dir.join("podd.toml");
    std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
    // The in-process verdict on the file as written (what --check must agree with).
    if let Err(e) = config::load(&path) {
        panic!("{}: the file with its paths moved fails in-process: {e}", var.name());
    }
    let check = Command::new(env!("CARGO_BIN_EXE_podd"))
        .args(["--check", "--config"])
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .code();
    let log = dir.join("podd.log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_podd"))
        .arg("--config")
        .arg(&path)
        .env("RUST_LOG", "info")
        .env("PODD_LOG", "stderr")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut status = None;
    while t0.elapsed() < RUN_FOR && status.is_none() {
        std::thread::sleep(Duration::from_millis(20));
        status = child.try_wait().unwrap();
    }
    let early = status.is_some();
    let term = Instant::now();
    if status.is_none() {
        let pid = child.id().to_string();
        Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    }
    while status.is_none() && term.elapsed() < EXIT_BOUND {
        std::thread::sleep(Duration::from_millis(20));
        status = child.try_wait().unwrap();
    }
    let exit_s = term.elapsed().as_secs_f64();
    let status = status.unwrap_or_else(|| {
        let _ = child.kill();
        let _ = child.wait();
        panic!("{}: podd did not exit within {EXIT_BOUND:?} of SIGTERM", var.name())
    });
    let stderr = std::fs::read_to_string(&log).unwrap_or_default();
    let tail: String = {
        let lines: Vec<&str> = stderr.lines().collect();
        lines[lines.len().saturating_sub(6)..].join("\n")
    };
    Started {
        name: var.name(),
        check,
        early,
        code: status.code(),
        signal: status.signal(),
        exit_s: if early { 0.0 } else { exit_s },
        panicked: stderr.contains("panicked"),
        stderr_tail: tail,
    }
}

#[test]
fn the_daemon_starts_and_stops_on_every_number_check_passes() {
    let t0 = Instant::now();
    let all = self::variants();
    let (passing, refused): (Vec<Variant>, Vec<Variant>) =
        all.iter().cloned().partition(|v| passes(&v.table, v.example));
    let full = std::env::var_os("PODD_FUZZ_START_ALL").is_some();
    let runs = if full { passing.clone() } else { sample(&passing) };
    // Every key with a passing value is run.
    let mut covered: Vec<(&str, &String)> =
        runs.iter().flat_map(|r| r.keys.iter().map(move |(k, _)| (r.example, k))).collect();
    covered.sort();
    covered.dedup();
    let mut keys: Vec<(&str, &String)> =
        passing.iter().map(|p| (p.example, &p.keys[0].0)).collect();
    keys.sort();
    keys.dedup();
    assert_eq!(covered, keys, "a key with a passing value is not run");

    // `podd --check` on refused files (a seeded sample of 20): exit 2 with the in-process
    // refusal, key and line.
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(0x5EED_0FC4_EC00_0001);
    for i in 0..20 {
        let var = &refused[rng.below(refused.len())];
        let dir = tmp.path().join(format!("refused-{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        let t = localised(&var.table, &dir, 1, true);
        let path = dir.join("podd.toml");
        std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
        let why = match config::load(&path) {
            Err(e @ ConfigError::Invalid { .. }) => e.to_string(),
            other => panic!("{}: in-process {:?}", var.name(), other.map(|_| ())),
        };
        let out = Command::new(env!("CARGO_BIN_EXE_podd"))
            .args(["--check", "--config"])
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: --check {err}", var.name());
        assert!(err.contains(&why), "{}: --check says {err}, in-process {why}", var.name());
    }

    // The daemons, `PODD_FUZZ_JOBS` at a time (default 4: each is mostly idle, retrying its
    // missing devices).
    let jobs = std::env::var("PODD_FUZZ_JOBS").ok().and_then(|j| j.parse().ok()).unwrap_or(4);
    let queue = Arc::new(Mutex::new(runs.iter().cloned().enumerate().collect::<Vec<_>>()));
    let results = Arc::new(Mutex::new(Vec::new()));
    let workers: Vec<_> = (0..jobs)
        .map(|_| {
            let (queue, results) = (queue.clone(), results.clone());
            let base: PathBuf = tmp.path().to_path_buf();
            std::thread::spawn(move || {
                loop {
                    let Some((i, var)) = queue.lock().unwrap().pop() else { return };
                    let dir = base.join(format!("v{i}"));
                    let r = start_one(&var, &dir);
                    // Each folder holds a recording; drop it once judged.
                    let _ = std::fs::remove_dir_all(&dir);
                    results.lock().unwrap().push(r);
                }
            })
        })
        .collect();
    for w in workers {
        w.join().unwrap();
    }
    let results = std::mem::take(&mut *results.lock().unwrap());
    assert_eq!(results.len(), runs.len());

    let mut bad = Vec::new();
    let (mut early, mut exit_max_s) = (0, 0.0f64);
    let mut codes = std::collections::BTreeMap::new();
    for r in &results {
        *codes
            .entry(r.code.map_or(format!("signal {:?}", r.signal), |c| c.to_string()))
            .or_insert(0) += 1;
        early += usize::from(r.early);
        exit_max_s = exit_max_s.max(r.exit_s);
        // --check agrees: the file passes (0), or passes with a device missing (3).
        let check_ok = matches!(r.check, Some(0 | 3));
        let died = r.signal.is_some() || r.code == Some(101) || r.panicked;
        // A start-up the daemon refuses (a port it cannot bind: exit 1) is an answer, with
        // its reason logged; exit 2 (a file --check passed refused at start) is not.
        let refused_at_start = r.code == Some(2);
        if !check_ok || died || refused_at_start {
            bad.push(format!(
                "{}: --check {:?}, podd exit {:?} signal {:?} panicked {}\n{}",
                r.name, r.check, r.code, r.signal, r.panicked, r.stderr_tail
            ));
        }
    }
    eprintln!(
        "config fuzz with start-up: {} variants ({} passing, {} refused by --check); {} started \
         ({}), exits {codes:?}, {early} exited before SIGTERM, SIGTERM → exit max {exit_max_s:.2} s; \
         panics/aborts {}; wall {:.1} s",
        all.len(),
        passing.len(),
        refused.len(),
        results.len(),
        if full { "every passing variant" } else { "seeded sample covering every key" },
        results.iter().filter(|r| r.signal.is_some() || r.code == Some(101) || r.panicked).count(),
        t0.elapsed().as_secs_f64()
    );
    assert!(bad.is_empty(), "{} bad runs:\n{}", bad.len(), bad.join("\n\n"));
    assert!(results.len() >= 30, "{} runs", results.len());
}
