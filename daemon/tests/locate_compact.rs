//! `?LOCATE` recorded compactly (issue 17, "Clients": "Record requests compactly"): each
//! answered request is one 34-byte `podd.locate.v2` record on `/locate` and no `/target` or
//! `/target/fix`; replay and the exports derive every TARGET again from it and the recorded
//! EOs, byte for byte what the requester got; recordings in the former JSON form (a JSON
//! `/locate` plus the TARGET on `/target` and `/target/fix`) still replay and export.
#![allow(clippy::unwrap_used)]

mod runtime_common;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use podd::record::channels::{self as ch, LocateFormat};
use podd::record::reader::{RecordedMessage, read_file, recording_files};
use podd::record::writer::{Recorder, RecorderConfig};
use podd_core::locate::Target;
use runtime_common::{Client, free_port, start_podd, start_podsim, write_config};

/// `messages` written again through podd's recorder (its defaults: zstd, 1 MiB chunks, a
/// chunk ended every 0.5 s of host time) into `dir` with the podd.config metadata `config` and
/// the log-time offset `host_to_log_ns`; `map` turns each message into the messages written
/// instead (none, itself, or the JSON form). Returns the file's size, bytes.
fn rerecord(
    dir: &Path,
    messages: &[RecordedMessage],
    config: &std::collections::BTreeMap<String, String>,
    host_to_log_ns: i64,
    mut map: impl FnMut(&RecordedMessage, &mut Recorder),
) -> u64 {
    let mut rc = RecorderConfig::new(dir);
    rc.prefix = "podd".into();
    rc.host_to_log_ns = host_to_log_ns;
    rc.metadata = config.clone();
    let mut r = Recorder::create(rc).unwrap();
    for m in messages {
        map(m, &mut r);
    }
    r.finish().unwrap().bytes
}

/// The flood: one client sends `?LOCATE` at the default rate limit (`locate_rate_hz` 20) for
/// 10 s on the newest frames and every 10th on a frame no EO has (answered with an ERROR,
/// recorded as not located), while another watches. Then:
/// - `/locate` holds one 34-byte record per request, and there is no `/target` or
///   `/target/fix`;
/// - replay answers every request as it was answered live and gives exactly, byte for byte,
///   the TARGETs the requester received, in order; so does the export path
///   (`recorded_targets`, which `podctl export` uses);
/// - the same recording rewritten in the former form (each request's JSON `/locate` plus its
///   TARGET on `/target` and `/target/fix`, as podd wrote them) still replays, its `/target`
///   byte for byte, and exports the same TARGETs; `podctl replay` exits 0 on both;
/// - the bytes a request adds to a recording (the recording re-recorded with and without the
///   requests through podd's recorder, the same chunking and compression) fall from the
///   former form's to the compact one's by the factor printed; the bound asserted (≤ 100
///   bytes a request; measured 53) is one the former form (measured 303) fails, which the
///   test checks too.
#[test]
fn a_locate_flood_is_recorded_compactly_and_replays_every_target() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let port = free_port();
    let cfg = write_config(d, port, |t| t);
    // podd first (podsim's ptys are not close-on-exec: see runtime_clients).
    let mut podd = start_podd(d, &cfg, &[]);
    let t0 = Instant::now();
    let mut sim = start_podsim(d, 26.0);
    let latest = Arc::new(AtomicU64::new(u64::MAX));
    let watcher = {
        let latest = latest.clone();
        std::thread::spawn(move || {
            let mut w = Client::connect(port);
            w.send(r#"?WATCH={"enable":true,"json":true};"#);
            loop {
                let mut l = String::new();
                match w.reader.read_line(&mut l) {
                    Ok(0) | Err(_) => return,
                    Ok(_) => {}
                }
                if l.starts_with(r#"{"class":"EO""#) {
                    let v: serde_json::Value = serde_json::from_str(&l).unwrap();
                    latest.store(v["frame"].as_u64().unwrap(), Ordering::Relaxed);
                }
            }
        })
    };
    // 30 s for the first EO: start on a loaded machine, as in locate_on_rig.
    while latest.load(Ordering::Relaxed) == u64::MAX {
        assert!(t0.elapsed() < Duration::from_secs(30), "no EO; log:\n{}", podd.log_text());
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    let mut flood = Client::connect(port);
    let reader = {
        let r = BufReader::new(flood.writer.try_clone().unwrap());
        std::thread::spawn(move || {
            let (mut targets, mut errors) = (Vec::new(), Vec::new());
            for l in r.lines() {
                let Ok(l) = l else { break };
                if l.starts_with(r#"{"class":"TARGET""#) {
                    targets.push(l);
                } else if l.starts_with(r#"{"class":"ERROR""#) {
                    errors.push(l);
                }
            }
            (targets, errors)
        })
    };
    let mut sent = 0u64;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        let newest = latest.load(Ordering::Relaxed);
        // Far ahead of every EO: no such exposure in the store.
        let frame = if sent % 10 == 9 { newest + 1_000_000 } else { newest.saturating_sub(2) };
        let (u, v) = (100.0 + (sent % 17) as f64 * 103.25, 60.0 + (sent % 11) as f64 * 91.5);
        flood.send(&format!(r#"?LOCATE={{"frame":{frame},"u":{u},"v":{v}}};"#));
        sent += 1;
        // 20 a second: the default rate limit (outputs.locate_rate_hz; the bucket starts full
        // with its burst of 40, so none is refused).
        let next = start + Duration::from_millis(50) * sent as u32;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    std::thread::sleep(Duration::from_millis(500));
    flood.writer.shutdown(std::net::Shutdown::Both).unwrap();
    let status = podd.terminate();
    assert!(status.success(), "podd exit {status}");
    let (targets, errors) = reader.join().unwrap();
    watcher.join().unwrap();
    sim.join();
    let limited = errors.iter().filter(|e| e.contains("rate limited")).count();
    eprintln!(
        "{sent} ?LOCATE sent in 10 s: {} TARGET, {} ERROR ({limited} rate limited)",
        targets.len(),
        errors.len()
    );
    assert!(targets.len() >= 100, "only {} TARGETs", targets.len());
    assert!(errors.len() >= 10, "the requests for a frame without EO were not refused: {errors:?}");

    // The recording: one compact record a request, no TARGET.
    let dir = d.join("recordings");
    let files = recording_files(&dir).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    let rec = read_file(&files[0]).unwrap();
    let on = |t: &str| rec.messages.iter().filter(|m| m.topic == t).collect::<Vec<_>>();
    let locates = on(ch::LOCATE);
    assert_eq!(locates.len() as u64, sent - limited as u64, "a /locate per request answered");
    assert!(locates.iter().all(|m| m.data.len() == ch::LOCATE_RECORD_LEN && m.data[0] == 2));
    assert!(on(ch::TARGET).is_empty() && on(ch::TARGET_FIX).is_empty());
    let located = locates.iter().filter(|m| ch::decode_locate(&m.data).unwrap().0.located).count();
    assert_eq!(located, targets.len());

    // Replay gives every TARGET the requester got, byte for byte (the socket's line is the
    // target's JSON with `"class":"TARGET",` first).
    let sent_json: Vec<String> =
        targets.iter().map(|l| l.replacen(r#""class":"TARGET","#, "", 1)).collect();
    let report = podd::record::replay::replay_recording(&dir).unwrap();
    assert!(
        report.eo.identical() && report.locate.identical(),
        "{:?} {:?}",
        report.eo,
        report.locate
    );
    assert_eq!(report.target.recorded, 0);
    let replayed: Vec<String> =
        report.replayed_target_json.iter().map(|j| String::from_utf8(j.clone()).unwrap()).collect();
    assert_eq!(replayed.len(), sent_json.len());
    for (k, (a, b)) in replayed.iter().zip(&sent_json).enumerate() {
        assert_eq!(a, b, "TARGET {k}");
    }
    // The export path derives the same targets.
    let config =
        podd::service::config::parse(&rec.config.as_ref().unwrap()["config.toml"], "c").unwrap();
    let pipeline = podd::service::pipeline_config::from_config(&config).unwrap();
    let surface = podd::service::config::target_surface(&config.target).unwrap();
    let derived = |messages: &[RecordedMessage]| -> Vec<String> {
        podd::record::replay::recorded_targets(
            messages,
            &pipeline.camera,
            &config.target,
            &*surface,
        )
        .unwrap()
        .iter()
        .map(|t| serde_json::to_string(t).unwrap())
        .collect()
    };
    assert_eq!(derived(&rec.messages), sent_json, "export targets");

    // The former form of the same recording: each request's JSON /locate, then its TARGET on
    // /target and /target/fix (Foxglove channels are on by default), as podd wrote them.
    let targets_by_request: Vec<Option<Target>> = {
        let mut it = targets.iter().map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("class");
            serde_json::from_value::<Target>(v).unwrap()
        });
        locates
            .iter()
            .map(|m| ch::decode_locate(&m.data).unwrap().0.located.then(|| it.next().unwrap()))
            .collect()
    };
    let meta = rec.config.clone().unwrap();
    let mut k = 0;
    let old_dir = d.join("old");
    let old_bytes = rerecord(&old_dir, &rec.messages, &meta, rec.host_to_log_ns, |m, r| {
        if m.topic != ch::LOCATE {
            return r.write_raw(&m.topic, m.host_ns, &m.data).unwrap();
        }
        let (req, _) = ch::decode_locate(&m.data).unwrap();
        r.write_raw(ch::LOCATE, m.host_ns, &ch::encode_locate_as(&req, LocateFormat::JsonV1))
            .unwrap();
        if let Some(t) = &targets_by_request[k] {
            r.write_target(m.host_ns, t, None).unwrap();
        }
        k += 1;
    });
    let new_bytes = rerecord(&d.join("new"), &rec.messages, &meta, rec.host_to_log_ns, |m, r| {
        r.write_raw(&m.topic, m.host_ns, &m.data).unwrap()
    });
    let none_bytes = rerecord(&d.join("none"), &rec.messages, &meta, rec.host_to_log_ns, |m, r| {
        if m.topic != ch::LOCATE {
            r.write_raw(&m.topic, m.host_ns, &m.data).unwrap()
        }
    });
    let n = locates.len() as f64;
    let (old_per, new_per) =
        ((old_bytes - none_bytes) as f64 / n, (new_bytes - none_bytes) as f64 / n);
    eprintln!(
        "{} requests ({located} located) in a {:.1} MB recording: {old_per:.1} bytes a request in \
         the former form (JSON /locate + /target + /target/fix), {new_per:.1} compact: {:.1}× \
         smaller (recordings {none_bytes} / {old_bytes} / {new_bytes} bytes without / former / \
         compact)",
        locates.len(),
        new_bytes as f64 / 1e6,
        old_per / new_per
    );
    assert!(new_per <= 100.0, "{new_per:.1} bytes a request");
    assert!(old_per > 100.0, "the former form's {old_per:.1} bytes a request pass the bound");

    // The former form replays: every request's outcome, its /target byte for byte.
    let old = podd::record::replay::replay_recording(&old_dir).unwrap();
    assert!(old.eo.identical() && old.locate.identical(), "{:?} {:?}", old.eo, old.locate);
    assert!(old.target.recorded == targets.len() && old.target.identical(), "{:?}", old.target);
    assert_eq!(old.replayed_target_json, report.replayed_target_json);
    let old_rec = read_file(&recording_files(&old_dir).unwrap()[0]).unwrap();
    assert_eq!(derived(&old_rec.messages), sent_json, "export targets of the former form");
    // podctl replay: exit 0 on both.
    for dir in [&dir, &old_dir] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_podctl"))
            .arg("replay")
            .arg(dir)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}: {text}{}",
            dir.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("/locate") && text.contains("IDENTICAL"), "{text}");
    }
    let _ = std::io::stderr().flush();
}
