//! The `podsim` binary's command line: `run` without `--duration` follows real time with bounded
//! memory and stops promptly on SIGINT with whole truth files; the ready line and the end summary
//! (text and `--json`) of `run` and `emit`; `--version`; a closed stdout is no panic.
//!
//! No wall-clock assertion: the bounds come from the run's own contract. The generator may lead
//! the host clock by at most [`podsim::run::LOOKAHEAD_NS`], whatever the machine's load; the work
//! after SIGINT is measured as the CPU time the process used after the signal (its threads look
//! at the stop flag every ≤ 20 ms and then flush a few buffers: far below 1 s of CPU).
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::Duration;

use drivers::clock::monotonic_ns;

fn podsim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_podsim"))
}

/// `podsim run` on tower-crane with every path inside `dir`.
fn spawn_run(dir: &Path, extra: &[&str]) -> (Child, BufReader<ChildStdout>) {
    let p = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let mut child = podsim()
        .args(["run", "--scenario", "tower-crane", "--rig-file", &p("rig.json")])
        .args(["--pos-link", &p("pos"), "--gnss-link", &p("gnss"), "--can-bus-dir", &p("can")])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("podsim runs");
    let out = BufReader::new(child.stdout.take().unwrap());
    (child, out)
}

fn read_line(out: &mut BufReader<ChildStdout>) -> String {
    let mut line = String::new();
    out.read_line(&mut line).expect("podsim's stdout");
    assert!(line.ends_with('\n'), "podsim ended without a whole line: {line:?}");
    line.trim_end().to_string()
}

/// Resident set size from `/proc/PID/status`, kB.
fn vm_rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = s.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS line");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// CPU time (user + system, all threads) the process has used, ns (`/proc/PID/stat`).
fn cpu_ns(pid: u32) -> i64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: i64 = f[11].parse::<i64>().unwrap() + f[12].parse::<i64>().unwrap();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as i64;
    ticks * 1_000_000_000 / hz
}

/// Wait for `pid` to exit: (exit code, CPU time of its whole life, ns).
fn wait_with_cpu(pid: u32) -> (i32, i64) {
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter; `pid` is our child, not yet waited for.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid as libc::pid_t, &mut status, 0, &mut ru) };
    assert_eq!(r, pid as libc::pid_t, "wait4: {}", std::io::Error::last_os_error());
    assert!(libc::WIFEXITED(status), "podsim did not exit normally (status {status:#x})");
    let tv = |t: libc::timeval| t.tv_sec * 1_000_000_000 + t.tv_usec * 1000;
    (libc::WEXITSTATUS(status), tv(ru.ru_utime) + tv(ru.ru_stime))
}

/// The whole lines of a file being written (a trailing partial line is left out), header first.
fn whole_lines(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let end = text.rfind('\n').map_or(0, |i| i + 1);
    text[..end].lines().map(String::from).collect()
}

/// Latest `gps_time_ns` in `pose.csv` so far (only whole lines).
fn last_pose_gps_ns(truth: &Path) -> i64 {
    let lines = whole_lines(&truth.join("pose.csv"));
    assert!(lines.len() > 1, "pose.csv has no rows yet");
    lines.last().unwrap().split(',').next().unwrap().parse().unwrap()
}

/// Every truth file is whole: it ends with a newline and every row has its header's columns.
fn assert_files_whole(truth: &Path) {
    for name in [
        "pose.csv",
        "exposures.csv",
        "observations.csv",
        "pps.csv",
        "encoders.csv",
        "pos.times.csv",
        "gnss.times.csv",
        "control_points.csv",
        "faults.csv",
    ] {
        let path = truth.join(name);
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(text.ends_with('\n'), "{name} ends in a partial line");
        let mut lines = text.lines();
        let cols = lines.next().unwrap().split(',').count();
        for (i, l) in lines.enumerate() {
            assert_eq!(l.split(',').count(), cols, "{name} row {} is not whole: {l:?}", i + 1);
        }
    }
    // candump -l lines: `(sec.usec) iface ID#DATA`.
    let can = std::fs::read_to_string(truth.join("can.log")).unwrap();
    assert!(can.is_empty() || can.ends_with('\n'), "can.log ends in a partial line");
    for l in can.lines() {
        let f: Vec<&str> = l.split(' ').collect();
        assert!(f.len() == 3 && f[0].starts_with('(') && f[2].contains('#'), "can.log: {l:?}");
    }
}

#[test]
fn run_without_duration_follows_real_time_and_stops_promptly_on_sigint() {
    let dir = tempfile::tempdir().unwrap();
    let (child, mut out) = spawn_run(dir.path(), &["--json"]);
    let pid = child.id();

    // The ready line, once the emulators are up: every path it names exists by then.
    let ready: serde_json::Value = serde_json::from_str(&read_line(&mut out)).unwrap();
    assert_eq!(ready["event"], "ready");
    assert_eq!(ready["scenario"], "tower-crane");
    for (link, pty) in [("pos_link", "pos_pty"), ("gnss_link", "gnss_pty")] {
        let link = PathBuf::from(ready[link].as_str().unwrap());
        let pty = PathBuf::from(ready[pty].as_str().unwrap());
        assert_eq!(
            std::fs::read_link(&link).unwrap(),
            pty,
            "{} -> {}",
            link.display(),
            pty.display()
        );
        assert!(pty.exists());
    }
    assert_eq!(ready["pos_link"], dir.path().join("pos").to_str().unwrap());
    assert_eq!(ready["can"]["transport"], "datagram");
    assert_eq!(ready["can"]["bus_dir"], dir.path().join("can").to_str().unwrap());
    assert!(dir.path().join("can").is_dir());
    let truth = PathBuf::from(ready["truth_dir"].as_str().unwrap());
    assert_eq!(truth, dir.path().join("truth"), "truth beside the rig file by default");
    assert!(truth.is_dir());
    let rig_file = PathBuf::from(ready["rig_file"].as_str().unwrap());
    let rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig_file).unwrap()).unwrap();
    assert_eq!(rig["start_host_ns"], ready["start_host_ns"]);
    assert_eq!(rig["start_gps_ns"], ready["start_gps_ns"]);
    let start_gps = ready["start_gps_ns"].as_i64().unwrap();
    let start_host = ready["start_host_ns"].as_i64().unwrap();
    // Scenario time of host time `mono` (rig.json's mapping).
    let gps_at = |mono: i64| start_gps + (mono - start_host);

    // Truth never leads the host clock by more than the look-ahead (read the file, then the
    // clock: whatever was written was written no later than this `now`).
    let lookahead = podsim::run::LOOKAHEAD_NS;
    let check_lead = |what: &str| -> i64 {
        let last = last_pose_gps_ns(&truth);
        let now = monotonic_ns();
        let lead = last - gps_at(now);
        eprintln!(
            "{what}: truth up to {:.3} s, leads the host clock by {lead} ns",
            (last - start_gps) as f64 / 1e9
        );
        assert!(lead <= lookahead, "{what}: truth leads real time by {lead} ns > {lookahead} ns");
        last
    };
    // Observation windows, not timed bounds: a loaded machine can only make podsim's truth lag
    // the clock, never lead it, so `lead ≤ LOOKAHEAD_NS` holds at any load; RSS growth is
    // bounded by the look-ahead's buffered frames, not by how long the window lasts.
    std::thread::sleep(Duration::from_secs(3));
    let first = check_lead("after 3 s");
    let rss1 = vm_rss_kb(pid);
    std::thread::sleep(Duration::from_secs(3));
    let second = check_lead("after 6 s");
    let rss2 = vm_rss_kb(pid);
    eprintln!("VmRSS {rss1} kB, then {rss2} kB");
    assert!(second > first, "the truth goes on with real time");
    // Bounded memory: what the run holds is 400 ms of output (well under 1 MiB: 200 Hz poses and
    // INSPVAS, 1 kHz CAN). 16 MiB of growth in 3 s would be a leak (before the fix it grew
    // at 8 MB/s) or an unbounded queue.
    assert!(rss2 < rss1 + 16 * 1024, "VmRSS grew from {rss1} kB to {rss2} kB in 3 s");

    // SIGINT: the process exits on its own, with little work.
    let cpu_before = cpu_ns(pid);
    let t_sig = monotonic_ns();
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::SIGINT)
        .unwrap();
    let (code, cpu_total) = wait_with_cpu(pid);
    let t_exit = monotonic_ns();
    let cpu_after = cpu_total - cpu_before;
    eprintln!(
        "SIGINT → exit: {:.1} ms wall, {:.1} ms CPU",
        (t_exit - t_sig) as f64 / 1e6,
        cpu_after as f64 / 1e6
    );
    assert_eq!(code, 0, "podsim's exit code after SIGINT");
    // /proc counts in clock ticks (10 ms): allow one tick of rounding.
    assert!(cpu_after < 1_000_000_000, "{cpu_after} ns of CPU after SIGINT");

    // The summary, as JSON, and the files it speaks of: whole, and consistent with it.
    let sum: serde_json::Value = serde_json::from_str(&read_line(&mut out)).unwrap();
    assert_eq!(sum["event"], "summary");
    assert_eq!(sum["stopped_by_signal"], true);
    let ran = sum["ran_ns"].as_i64().unwrap();
    assert!(
        ran >= second - start_gps - lookahead && gps_at(t_exit) - start_gps >= ran,
        "ran_ns {ran}"
    );
    assert_files_whole(&truth);
    let can_lines = std::fs::read_to_string(truth.join("can.log")).unwrap().lines().count();
    assert_eq!(sum["can_frames"].as_u64().unwrap(), can_lines as u64, "CAN frames = can.log lines");
    let times = common::Csv::read(&truth.join("pos.times.csv"));
    assert!(sum["frames"][0].as_u64().unwrap() <= times.rows.len() as u64);
    // Every POS frame written had its truth written first (the truth covers what was played).
    let last_pose = last_pose_gps_ns(&truth);
    let last_epoch = times.rows.iter().map(|r| times.i64(r, "gps_time_ns")).max().unwrap();
    assert!(last_pose + 5_000_000 >= last_epoch, "pose up to {last_pose}, POS epoch {last_epoch}");
    assert!(
        last_pose - gps_at(t_exit) <= lookahead,
        "final truth leads the exit by more than the look-ahead"
    );
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(rest.is_empty(), "nothing after the summary: {rest:?}");
}

#[test]
fn run_prints_a_ready_line_and_a_human_summary() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, mut out) = spawn_run(dir.path(), &["--duration", "1.5"]);
    let ready = read_line(&mut out);
    eprintln!("{ready}");
    assert!(ready.starts_with("podsim ready: scenario tower-crane; "), "{ready}");
    let d = dir.path().display();
    let pos_pty = std::fs::read_link(dir.path().join("pos")).unwrap();
    for part in [
        format!("POS {d}/pos -> {}", pos_pty.display()),
        format!("GNSS {d}/gnss -> /dev/pts/"),
        format!("CAN datagram bus {d}/can (podsim's endpoint podsim)"),
        format!("truth {d}/truth"),
        format!("rig file {d}/rig.json"),
        "stops after 1.5 s or on Ctrl-C".to_string(),
    ] {
        assert!(ready.contains(&part), "ready line lacks {part:?}: {ready}");
    }
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(child.wait().unwrap().success());
    eprintln!("{rest}");
    let lines: Vec<&str> = rest.lines().collect();
    assert_eq!(lines[0], "podsim run done: 1.5 s of scenario tower-crane", "{rest}");
    let can_lines =
        std::fs::read_to_string(dir.path().join("truth/can.log")).unwrap().lines().count();
    assert!(lines.iter().any(|l| l.trim() == format!("CAN   {can_lines} frames sent")), "{rest}");
    assert!(
        lines.iter().any(|l| l.trim_start().starts_with("POS ") && l.contains("frames written"))
    );
    assert!(lines.iter().any(|l| l.trim_start().starts_with("GNSS") && l.contains("replugs")));
    assert_eq!(lines.last().unwrap().trim(), format!("truth in {d}/truth"));
    assert!(!rest.contains('{') && !rest.contains("RunSummary"), "not a Debug dump: {rest}");
    assert_files_whole(&dir.path().join("truth"));
}

fn rows(path: &Path) -> u64 {
    std::fs::read_to_string(path).unwrap().lines().count() as u64 - 1
}

#[test]
fn emit_summary_as_json_and_text() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let emit = |out: &Path, json: bool| {
        let mut c = podsim();
        c.args(["emit", "--scenario", "tower-crane", "--duration", "3", "--seed", "11", "--out"]);
        c.arg(out);
        if json {
            c.arg("--json");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let text = emit(&a, true);
    assert_eq!(text.lines().count(), 1, "one JSON object: {text}");
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(j["event"], "summary");
    assert_eq!(j["scenario"], "tower-crane");
    assert_eq!(j["seed"], 11);
    assert_eq!(j["duration_s"], 3.0);
    assert_eq!(j["out_dir"], a.to_str().unwrap());
    assert_eq!(j["truth_dir"], a.join("truth").to_str().unwrap());
    // The counts are what the folder holds.
    let n = |k: &str| j[k].as_u64().unwrap_or_else(|| panic!("{k} in {j}"));
    assert_eq!(n("pos_solutions"), rows(&a.join("truth/pos_solutions.csv")));
    assert_eq!(n("pos_marks"), rows(&a.join("truth/pos_marks.csv")));
    assert_eq!(n("gnss_fixes"), rows(&a.join("gnss.fixes.csv")));
    assert_eq!(n("pps_edges"), rows(&a.join("pps.csv")));
    assert_eq!(n("exposures"), rows(&a.join("truth/exposures.csv")));
    assert_eq!(n("observations"), rows(&a.join("truth/observations.csv")));
    assert_eq!(n("can_frames"), rows(&a.join("can.log")) + 1);
    assert!(n("pos_solutions") > 0 && n("can_frames") > 0 && n("observations") > 0);
    assert_eq!(j["pos_link_faults"]["bits_flipped"], 0);

    // The text: the same numbers and paths, for a person.
    let t = emit(&b, false);
    eprintln!("{t}");
    let bd = b.display();
    assert!(
        t.starts_with(&format!("podsim emit: 3 s of scenario tower-crane (seed 11) into {bd}\n"))
    );
    for part in [
        format!(
            "POS     {} solutions, {} event marks -> {bd}/pos.bin",
            n("pos_solutions"),
            n("pos_marks")
        ),
        format!(
            "GNSS    {} fixes, {} PPS edges -> {bd}/gnss.nmea",
            n("gnss_fixes"),
            n("pps_edges")
        ),
        format!("CAN     {} frames -> {bd}/can.log", n("can_frames")),
        format!(
            "camera  {} exposures, {} control-point observations",
            n("exposures"),
            n("observations")
        ),
        format!("truth in {bd}/truth"),
    ] {
        assert!(t.contains(&part), "summary lacks {part:?}:\n{t}");
    }
    assert!(!t.contains('{') && !t.contains("EmitSummary"), "not a Debug dump:\n{t}");
}

#[test]
fn version_and_a_closed_stdout() {
    let o = podsim().arg("--version").output().unwrap();
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        format!("podsim {}\n", env!("CARGO_PKG_VERSION"))
    );

    // `podsim show tower-crane | head -0`: the reader is gone before podsim writes.
    let mut c = podsim()
        .args(["show", "tower-crane"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let o = c.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !err.contains("panicked"), "{:?}: {err}", o.status);
}
