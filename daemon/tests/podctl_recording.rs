//! `podctl replay` and `podctl export` on recordings made with the recorder from a short
//! `podsim emit` run of the tower-crane scenario:
//!
//! * replay of an untouched recording says IDENTICAL and exits 0;
//! * a recording whose `/eo` stream was altered at one exposure exits non-zero naming that
//!   index; a recording cut off mid-file replays as a prefix (exit 0, said so);
//! * without configuration metadata replay asks for one, and `--scenario FILE` supplies it;
//! * every export format has its documented header and one line per non-degraded exposure,
//!   whose name, time and position agree with the recorded EO.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use podd::record::channels::EO;
use podd::record::reader::read_file;
use podd::record::writer::{Recorder, RecorderConfig, RecorderStats};
use podd_core::pipeline::PipelineConfig;
use podd_core::pipeline::{EventKind, Output as PipelineOutput, Pipeline, RunItem, Step};
use podd_rig::replay::load_emit_folder;
use podsim::scenario::Scenario;
use serde_json::Value;

const DURATION_S: i64 = 6;

fn emit_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("podctl-rec-emit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let s = Scenario::load("tower-crane").expect("built-in scenario");
        podsim::emit::emit(podsim::world::World::new(s), DURATION_S * 1_000_000_000, &dir)
            .expect("podsim emit");
        dir
    })
}

fn scenario_text() -> String {
    std::fs::read_to_string(emit_dir().join("scenario.toml")).expect("scenario.toml")
}

fn config() -> PipelineConfig {
    let s = Scenario::from_toml("scenario.toml", &scenario_text()).unwrap();
    podd_rig::config::from_scenario(&s, false).unwrap()
}

/// Records the emit run into `dir` (one file) as the live path does; with `tamper = Some(k)`
/// the k-th EO written has its camera position moved by 1 mm.
fn record(dir: &Path, metadata: bool, tamper: Option<usize>) -> RecorderStats {
    let meta = if metadata { vec![("scenario.toml", scenario_text())] } else { Vec::new() };
    record_with(dir, &meta, tamper)
}

fn record_with(dir: &Path, metadata: &[(&str, String)], tamper: Option<usize>) -> RecorderStats {
    let cfg = config();
    let events = load_emit_folder(emit_dir()).unwrap();
    let mut rc = RecorderConfig::new(dir);
    rc.max_file_duration_ns = i64::MAX;
    for (k, v) in metadata {
        rc.metadata.insert(k.to_string(), v.clone());
    }
    let mut rec = Recorder::create(rc).unwrap();
    let mut p = Pipeline::new(&cfg).unwrap();
    let mut n_eo = 0;
    p.run_with(&events, |p, item| match item {
        RunItem::Step(Step::Event(ev)) => {
            let first = match &ev.kind {
                EventKind::PosBytes(b) => p.first_byte_estimate_ns(ev.host_ns.ns(), b.len()),
                _ => ev.host_ns.ns(),
            };
            rec.write_event(ev, first).unwrap();
        }
        RunItem::Step(Step::Tick(_)) => {}
        RunItem::Output { host_ns, output: PipelineOutput::Decoded(d) } => {
            rec.write_decoded(host_ns.ns(), &d).unwrap()
        }
        RunItem::Output { host_ns, output: PipelineOutput::Eo(eo) } => {
            let mut eo = *eo;
            if tamper == Some(n_eo) {
                eo.camera_ecef_m[0] += 1e-3;
            }
            n_eo += 1;
            rec.write_eo(host_ns.ns(), &eo, p.engine().leap_seconds()).unwrap();
        }
    });
    rec.finish().unwrap()
}

/// The untouched recording (made once).
fn recording() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        record(d.path(), true, None);
        d
    })
    .path()
}

/// The recorded `/eo` payloads, parsed (read here, independently of podctl).
fn recorded_eos(dir: &Path) -> Vec<Value> {
    let mut eos = Vec::new();
    for f in podd::record::reader::recording_files(dir).unwrap() {
        for m in read_file(&f).unwrap().messages.iter().filter(|m| m.topic == EO) {
            eos.push(serde_json::from_slice(&m.data).unwrap());
        }
    }
    eos
}

fn podctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_podctl")).args(args).output().expect("run podctl")
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn replay_of_an_untouched_recording_is_identical() {
    let dir = recording();
    let n = recorded_eos(dir).len();
    assert!(n > 20, "{n} EOs");
    let o = podctl(&["replay", s(dir)]);
    let (out, err) = text(&o);
    eprintln!("{out}");
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    assert!(out.contains("configuration from metadata scenario.toml"), "{out}");
    assert!(
        out.contains(&format!(
            "/eo           recorded {n:>7}  replayed {n:>7}  equal prefix {n:>7}  identical"
        )),
        "{out}"
    );
    assert!(out.contains("IDENTICAL"), "{out}");

    let o = podctl(&["--json", "replay", s(dir)]);
    assert!(o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["class"], "REPLAY");
    assert_eq!(v["verdict"], "identical");
    assert_eq!(v["eo"]["recorded"], n);
    assert_eq!(v["eo"]["replayed"], n);
    assert_eq!(v["eo"]["first_mismatch"], Value::Null);
    assert!(v["decoded"]["recorded"].as_u64().unwrap() > 100);
    assert_eq!(v["decoded"]["identical"], true);
}

#[test]
fn replay_names_the_first_altered_eo() {
    let d = tempfile::tempdir().unwrap();
    let k = 7;
    record(d.path(), true, Some(k));
    let o = podctl(&["replay", s(d.path())]);
    let (out, err) = text(&o);
    assert!(!o.status.success(), "altered /eo replayed as identical: {out}");
    assert!(out.contains(&format!("FIRST MISMATCH at message {k}")), "{out}");
    assert!(out.contains(&format!("equal prefix {k:>7}")), "{out}");
    assert!(err.contains(&format!("/eo first mismatch at message {k}")), "{err}");

    let o = podctl(&["--json", "replay", s(d.path())]);
    assert!(!o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["verdict"], "mismatch");
    assert_eq!(v["eo"]["first_mismatch"], k);
    assert_eq!(v["first_mismatch"]["topic"], "/eo");
    assert_eq!(v["first_mismatch"]["index"], k);
    // Same exposure, different values.
    let frame = recorded_eos(d.path())[k]["exposure"]["frame"].clone();
    assert_eq!(v["first_mismatch"]["recorded_frame"], frame);
    assert_eq!(v["first_mismatch"]["replayed_frame"], frame);
    // The raw streams were not touched.
    assert_eq!(v["decoded"]["identical"], true);
}

#[test]
fn replay_of_a_cut_off_recording_is_a_prefix() {
    let src = podd::record::reader::recording_files(recording()).unwrap();
    assert_eq!(src.len(), 1);
    let bytes = std::fs::read(&src[0]).unwrap();
    let d = tempfile::tempdir().unwrap();
    let cut = d.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let o = podctl(&["--json", "replay", s(&cut)]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    // Replay ends by finalising waiting exposures, as a clean shutdown does; whether that adds
    // EOs beyond the cut depends on where the cut falls. Either way every recorded one matches.
    let verdict = v["verdict"].as_str().unwrap();
    assert!(verdict == "recorded_is_prefix" || verdict == "identical", "{v}");
    assert_eq!(v["truncated"].as_array().unwrap().len(), 1);
    let rec = v["eo"]["recorded"].as_u64().unwrap();
    assert!(rec > 0 && rec < recorded_eos(recording()).len() as u64, "{v}");
    assert_eq!(v["eo"]["equal_prefix"], rec);
    let o = podctl(&["replay", s(&cut)]);
    let (out, _) = text(&o);
    assert!(o.status.success());
    assert!(out.contains("cut off: "), "{out}");
    if verdict == "recorded_is_prefix" {
        assert!(out.contains("PREFIX: the recording was cut off"), "{out}");
    }
}

#[test]
fn replay_without_metadata_needs_a_configuration() {
    let d = tempfile::tempdir().unwrap();
    record(d.path(), false, None);
    let o = podctl(&["replay", s(d.path())]);
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("--config FILE or --scenario FILE"), "{err}");
    let scenario = d.path().join("scenario.toml");
    std::fs::write(&scenario, scenario_text()).unwrap();
    // The recording files are the only .mcap in the folder; the scenario file is ignored.
    let o = podctl(&["replay", s(d.path()), "--scenario", s(&scenario)]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "stdout {out}\nstderr {err}");
    assert!(out.contains("IDENTICAL") && out.contains("--scenario"), "{out}");
}

/// Fields of the data lines of an export.
fn rows(text: &str, header_lines: usize, sep: char) -> Vec<Vec<String>> {
    text.lines().skip(header_lines).map(|l| l.split(sep).map(str::to_string).collect()).collect()
}

#[test]
fn export_writes_each_format_with_one_line_per_exposure() {
    let dir = recording();
    let eos = recorded_eos(dir);
    let good: Vec<&Value> = eos.iter().filter(|e| e["flags"]["degraded"] == false).collect();
    assert!(good.len() > 20, "{} non-degraded EOs of {}", good.len(), eos.len());
    let out_dir = tempfile::tempdir().unwrap();
    let deg = |e: &Value, k: &str| e["pos"][k].as_f64().unwrap().to_degrees();
    let close = |field: &str, want: f64, tol: f64, what: &str| {
        let got: f64 = field.parse().unwrap_or_else(|_| panic!("{what}: {field:?}"));
        assert!((got - want).abs() < tol, "{what}: {got} vs {want}");
    };
    for (format, header, sep, ncols) in [
        ("odm", vec!["EPSG:4326"], ' ', 9),
        (
            "pix4d",
            vec![
                "#imagename,latitude,longitude,altitude,omega,phi,kappa,accuracy_horz,accuracy_vert",
            ],
            ',',
            9,
        ),
        (
            "metashape",
            vec![
                "#Label,X/Longitude,Y/Latitude,Z/Altitude,Omega,Phi,Kappa,X_accuracy,Y_accuracy,Z_accuracy",
            ],
            ',',
            10,
        ),
        (
            "applanix",
            vec![
                "(position in Meters, orientation in Degrees, lat, long in Deg)",
                "ID\t# EVENT\tTIME(s)\tEASTING\tNORTHING\tELLIPSOID HEIGHT\tOMEGA\tPHI\tKAPPA\tLAT\tLONG",
            ],
            '\t',
            11,
        ),
    ] {
        let file = out_dir.path().join(format!("{format}.txt"));
        let o = podctl(&["--json", "export", "--format", format, s(dir), "--out", s(&file)]);
        let (out, err) = text(&o);
        assert!(o.status.success(), "{format}: {out} {err}");
        let summary: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(summary["class"], "EXPORT");
        assert_eq!(summary["exported"], good.len(), "{format}");
        assert_eq!(summary["exposures"], eos.len(), "{format}");
        let text = std::fs::read_to_string(&file).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        // `header` is the end of the header (Metashape and Applanix have comment or parameter
        // lines before it).
        let n = podd::export::formats::header_lines(format.parse().unwrap());
        for (i, h) in header.iter().enumerate() {
            let i = n - header.len() + i;
            assert!(lines[i].starts_with(h), "{format} header line {i}: {:?}", lines[i]);
        }
        let rows = rows(&text, n, sep);
        assert_eq!(rows.len(), good.len(), "{format}: one line per non-degraded exposure");
        for (r, e) in rows.iter().zip(&good) {
            assert_eq!(r.len(), ncols, "{format}: {r:?}");
            let frame = e["exposure"]["frame"].as_u64().unwrap();
            assert_eq!(r[0], format!("frame_{frame:06}.jpg"), "{format}");
            // The camera is within metres of the POS point: 1e-4° ≈ 11 m.
            let (lat, lon, h) =
                (deg(e, "lat_rad"), deg(e, "lon_rad"), e["pos"]["height_m"].as_f64().unwrap());
            match format {
                "odm" | "metashape" => {
                    close(&r[1], lon, 1e-4, "longitude");
                    close(&r[2], lat, 1e-4, "latitude");
                    close(&r[3], h, 10.0, "height");
                }
                "pix4d" => {
                    close(&r[1], lat, 1e-4, "latitude");
                    close(&r[2], lon, 1e-4, "longitude");
                    close(&r[3], h, 10.0, "height");
                }
                _ => {
                    assert_eq!(r[1], frame.to_string());
                    let sow_ns = e["exposure"]["mid_gps_ns"]
                        .as_i64()
                        .unwrap()
                        .rem_euclid(604_800_000_000_000);
                    assert_eq!(
                        r[2],
                        format!("{}.{:09}", sow_ns / 1_000_000_000, sow_ns % 1_000_000_000)
                    );
                    close(&r[5], h, 10.0, "height");
                    close(&r[9], lat, 1e-4, "latitude");
                    close(&r[10], lon, 1e-4, "longitude");
                }
            }
        }
    }
    // Standard output when no --out is given; degraded EOs on request.
    let o = podctl(&["export", "--format", "odm", s(dir), "--include-degraded"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), eos.len() + 1);
}

#[test]
fn replay_takes_the_daemon_config_from_metadata_or_the_command_line() {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("podd.example.toml");
    let example_text = std::fs::read_to_string(&example).unwrap();
    let d = tempfile::tempdir().unwrap();
    let events = load_emit_folder(emit_dir()).unwrap().len();
    // Both keys present: the daemon's configuration wins over the scenario.
    record_with(
        d.path(),
        &[("config.toml", example_text), ("scenario.toml", scenario_text())],
        None,
    );
    let o = podctl(&["--json", "replay", s(d.path())]);
    let v: Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stderr)));
    assert_eq!(v["config"], "metadata config.toml");
    assert_eq!(v["events"], events);
    // (The example file describes another pod than the scenario, so no verdict is expected.)
    let o = podctl(&["--json", "replay", s(recording()), "--config", s(&example)]);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["config"], format!("--config {}", example.display()));
    assert_eq!(v["events"], events);

    // A broken configuration in the metadata is an error naming the key and line.
    let d = tempfile::tempdir().unwrap();
    record_with(d.path(), &[("config.toml", "[devices]\nbogus = 1\n".into())], None);
    let o = podctl(&["replay", s(d.path())]);
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("config.toml:") && err.contains("bogus"), "{err}");
}
