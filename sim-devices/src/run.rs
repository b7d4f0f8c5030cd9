//! `podsim run`: play a scenario in real time over ptys until Ctrl-C or the duration.
//!
//! Each serial device gets its own pty behind a stable symlink ([`PtyLink`]); a frame is written
//! when its last byte would leave the UART (so a reader's receive time is the last-byte time, as
//! with a real port). `unplug` faults remove the pty and link a new one after the window.
//! The GPS timebase is mapped onto `CLOCK_MONOTONIC` at start-up: `mono = mono₀ + (gps − start)`.
//! The truth folder is written as in `emit`, plus `pos.times.csv` / `gnss.times.csv` whose
//! `last_byte_host_ns` is the `CLOCK_MONOTONIC` time each frame was actually written (a frame
//! the pty could not take, or written while unplugged, is marked `overrun_or_unplugged`);
//! `rig.json` tells a client where everything is (and `start_host_ns`, the host time of the
//! scenario start, so a client can map its own host times onto the truth).
//!
//! Ships and the detector (`[[ships]]`, `[detector]`): the truth folder gets `ships.csv`,
//! `detections.csv`, and `detections.jsonl` + `detections.times.csv` (what the detector sent and
//! when it was due); with `[detector] udp` (or `--detector-udp`) each detection goes out as one
//! UDP datagram holding its JSON object at its output time (exposure end + latency), on the
//! real-time schedule like the serial frames.
//!
//! CAN: by default podsim is the SYNC producer (the gimbal controller) and the whole bus is
//! generated ahead like the serial streams. With `can.sync_from_host` the host produces SYNC:
//! the bus then runs in real time in its own thread ([`crate::host_sync_bus`]), the encoders
//! answering each SYNC received on podsim's CAN endpoint, and staying silent without one.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use protocols::can::CanFrame;

use crate::can_sink::CanSink;
use crate::devices::can_bus::CanBusModel;
use crate::devices::rng_for;
use crate::error::SimError;
use crate::host_sync_bus::{BusInput, HostSyncBus};
use crate::pty_link::PtyLink;
use crate::rig::{Rig, streams};
use crate::scenario::{FaultKind, FaultTarget};
use crate::truth::TruthWriter;
use crate::wire::{Encoders, Link, SerialPipeline};
use crate::world::World;

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Host `CLOCK_MONOTONIC`, ns (the drivers' clock, so podsim and podd agree on the host base).
use drivers::clock::monotonic_ns;

/// How far the generator may run ahead of real time, ns: a window `[t, t + GEN_WINDOW_NS)` is
/// generated (devices stepped, truth written) only once the host clock has reached
/// `mono(t + GEN_WINDOW_NS) − LOOKAHEAD_NS`. Nothing the generator makes — truth rows, queued
/// frames, the real-time bus's input — is ever for a time later than `now + LOOKAHEAD_NS`, so the
/// memory held is that of 400 ms of output whatever the run's length, and a frame is generated at
/// least `LOOKAHEAD_NS − GEN_WINDOW_NS` = 350 ms before it is due.
pub const LOOKAHEAD_NS: i64 = 400_000_000;

/// Length of one generator window, ns.
pub const GEN_WINDOW_NS: i64 = 50_000_000;

/// Longest sleep between two looks at the stop flag, ns (bounds the reaction to SIGINT).
const STOP_POLL_NS: i64 = 20_000_000;

fn sleep_until_mono(target_ns: i64) {
    loop {
        let now = monotonic_ns();
        if now >= target_ns || STOP.load(Ordering::SeqCst) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_nanos(
            (target_ns - now).min(STOP_POLL_NS) as u64
        ));
    }
}

/// Options of a real-time run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Stop after this long (None: until Ctrl-C).
    pub duration_ns: Option<i64>,
    /// Where to write `rig.json`.
    pub rig_file: PathBuf,
    /// Truth folder.
    pub truth_dir: PathBuf,
}

/// Where a run put its emulated devices, handed to the `on_ready` callback of
/// [`run_with_ready`] once they are up (ptys linked, CAN endpoint joined, `rig.json` written),
/// just before the scenario starts.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Ready {
    /// Scenario name.
    pub scenario: String,
    /// POS pty symlink.
    pub pos_link: PathBuf,
    /// The pty the POS link points at.
    pub pos_pty: Option<PathBuf>,
    /// GNSS pty symlink.
    pub gnss_link: PathBuf,
    /// The pty the GNSS link points at.
    pub gnss_pty: Option<PathBuf>,
    /// VISCA camera pty symlink (with `[camera.zoom]`).
    pub camera_link: Option<PathBuf>,
    /// The pty the camera link points at.
    pub camera_pty: Option<PathBuf>,
    /// The camera's UDP address, when it is served over IP (`transports.camera_udp`).
    pub camera_udp: Option<std::net::SocketAddr>,
    /// The CAN transport as in `rig.json` (`{"transport": "datagram", "bus_dir": …}` or
    /// `{"transport": "socketcan", "iface": …}`; null without a CAN sink).
    pub can: serde_json::Value,
    /// Whether the host produces SYNC.
    pub sync_from_host: bool,
    /// Truth folder.
    pub truth_dir: PathBuf,
    /// `rig.json`.
    pub rig_file: PathBuf,
    /// GPS time of the scenario start, ns.
    pub start_gps_ns: i64,
    /// Host `CLOCK_MONOTONIC` of the scenario start, ns.
    pub start_host_ns: i64,
    /// Where the detector sends its detections (`[detector] udp`).
    pub detector_udp: Option<std::net::SocketAddr>,
}

/// What a run did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RunSummary {
    /// Scenario time the run covered (from the scenario start to the stop), ns.
    pub ran_ns: i64,
    /// Whether SIGINT/SIGTERM stopped it (otherwise the duration, or the end of the scenario).
    pub stopped_by_signal: bool,
    /// Frames written per link (POS, GNSS).
    pub frames: [u64; 2],
    /// Bytes dropped because a reader did not keep up (POS, GNSS).
    pub overrun_bytes: [u64; 2],
    /// Replugs (POS, GNSS).
    pub replugs: [u64; 2],
    /// Latest write behind schedule, ns.
    pub max_late_ns: i64,
    /// CAN frames sent (or logged, without a CAN sink).
    pub can_frames: u64,
    /// The real-time bus's counters (`can.sync_from_host` only).
    pub host_sync: crate::host_sync_bus::HostSyncCounts,
    /// The VISCA camera's counters (`[camera.zoom]` only).
    pub zoom: crate::zoom_pty::ServeSummary,
    /// Detection datagrams sent (`[detector] udp`).
    pub detections_sent: u64,
    /// Detection datagrams the socket refused (nobody listening, buffer full).
    pub detection_send_errors: u64,
}

enum Action {
    Write(Box<crate::wire::SerialFrame>),
    /// One frame's detections, one JSON object each.
    Detections(Vec<String>),
    Can(CanFrame),
    Unplug(Link),
    Replug(Link),
}

/// Actions ordered by time (ties in insertion order).
#[derive(Default)]
struct Schedule {
    heap: BinaryHeap<Reverse<(i64, u64)>>,
    actions: std::collections::HashMap<u64, Action>,
    seq: u64,
}

impl Schedule {
    fn push(&mut self, t: i64, a: Action) {
        self.seq += 1;
        self.actions.insert(self.seq, a);
        self.heap.push(Reverse((t, self.seq)));
    }
    fn next_time(&self) -> Option<i64> {
        self.heap.peek().map(|Reverse((t, _))| *t)
    }
    fn pop(&mut self) -> Action {
        let Reverse((_, id)) = self.heap.pop().expect("non-empty");
        self.actions.remove(&id).expect("scheduled")
    }
}

/// Write `rig.json`; `start_host_ns` is the host `CLOCK_MONOTONIC` of the scenario start
/// (`gps = start_gps_ns + (mono − start_host_ns)`).
pub fn write_rig_file(
    path: &Path,
    world: &World,
    truth_dir: &Path,
    can: serde_json::Value,
    start_host_ns: i64,
) -> std::io::Result<()> {
    let t = &world.scenario.transports;
    let mut rig = serde_json::json!({
        "pos": t.pos_link,
        "gnss": t.gnss_link,
        "camera": world.scenario.camera.zoom.as_ref().map(|_| match &t.camera_udp {
            Some(a) => format!("udp:{a}"),
            None => t.camera_link.clone(),
        }),
        "can": can,
        "sync_from_host": world.scenario.can.sync_from_host,
        "truth_dir": truth_dir,
        "scenario": world.scenario.name,
        "start_gps_ns": world.start_gps_ns,
        "start_host_ns": start_host_ns,
    });
    if let Some(u) = world.scenario.detector.as_ref().and_then(|d| d.udp.as_ref()) {
        rig["detector_udp"] = u.as_str().into();
    }
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d)?;
    }
    std::fs::write(path, serde_json::to_string_pretty(&rig)? + "\n")
}

/// Run in real time: a generator thread keeps up to [`LOOKAHEAD_NS`] (400 ms) of output ready,
/// writing the truth as it goes (flushed every window, so the truth folder follows real time);
/// this thread writes each frame at its last-byte time. With `can.sync_from_host` a third thread runs the CAN bus
/// in real time on `can` (required then), answering the host's SYNCs.
pub fn run(
    world: World,
    enc: &mut (dyn Encoders + Send),
    can: Option<Box<dyn CanSink>>,
    opts: &RunOptions,
) -> Result<RunSummary, SimError> {
    run_with_ready(world, enc, can, opts, |_| {})
}

/// [`run`], calling `on_ready` once the emulators are up, before the scenario starts.
pub fn run_with_ready(
    world: World,
    enc: &mut (dyn Encoders + Send),
    mut can: Option<Box<dyn CanSink>>,
    opts: &RunOptions,
    on_ready: impl FnOnce(&Ready),
) -> Result<RunSummary, SimError> {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let h = nix::sys::signal::SigHandler::Handler(on_signal);
        nix::sys::signal::signal(nix::sys::signal::Signal::SIGINT, h)?;
        nix::sys::signal::signal(nix::sys::signal::Signal::SIGTERM, h)?;
    }
    let t = world.scenario.transports.clone();
    let mut links =
        [PtyLink::open(Path::new(&t.pos_link))?, PtyLink::open(Path::new(&t.gnss_link))?];
    std::fs::create_dir_all(&opts.truth_dir)?;
    let start = world.start_gps_ns;
    // The VISCA zoom camera: its own pty and thread.
    let cam = &world.scenario.camera;
    let zoom_img = crate::zoom_pty::Image {
        principal_base_px: [
            f64::from(cam.width_px) / 2.0 + cam.principal_offset_px[0],
            f64::from(cam.height_px) / 2.0 + cam.principal_offset_px[1],
        ],
    };
    let zoom_cam = cam.zoom.as_ref().map(|z| {
        let mut z = z.clone();
        if t.camera_udp.is_some() {
            z.baud = crate::zoom_pty::IP_BAUD;
        }
        crate::zoom::ViscaCamera::new(&z, start, rng_for(world.scenario.seed, streams::ZOOM))
    });
    // The lens the observations are projected with: the same camera's program on a motor of
    // its own (podd only inquires; a host's zoom commands would move the served camera alone).
    let lens_cam = cam.zoom.as_ref().map(|z| {
        let cam =
            crate::zoom::ViscaCamera::new(z, start, rng_for(world.scenario.seed, streams::ZOOM));
        (cam, zoom_img, world.scenario.camera.pixel_pitch_um)
    });
    let (mut zoom_link, mut zoom_udp) = match (&zoom_cam, &t.camera_udp) {
        (Some(_), None) => (Some(PtyLink::open(Path::new(&t.camera_link))?), None),
        (Some(_), Some(a)) => (None, Some(std::net::UdpSocket::bind(a.as_str())?)),
        (None, _) => (None, None),
    };
    // The detector's UDP destination, resolved before anything starts.
    let detector_udp = match world.scenario.detector.as_ref().and_then(|d| d.udp.clone()) {
        None => None,
        Some(addr) => {
            use std::net::ToSocketAddrs;
            let to = addr
                .to_socket_addrs()
                .and_then(|mut a| {
                    a.next().ok_or_else(|| std::io::Error::other("resolves to no address"))
                })
                .map_err(|source| SimError::DetectorUdp { addr: addr.clone(), source })?;
            let local = if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
            Some((std::net::UdpSocket::bind(local)?, to))
        }
    };
    let host_sync = world.scenario.can.sync_from_host;
    if host_sync && can.is_none() {
        return Err(SimError::HostSyncWithoutCan);
    }
    let rig = Rig::new(world, !host_sync);
    crate::emit::write_faults(&opts.truth_dir, &rig.faults)?;
    let can_desc = can.as_ref().map_or(serde_json::Value::Null, |c| c.describe());
    // The scenario starts 200 ms from now, so the first windows are generated ahead of time.
    let mono0 = monotonic_ns() + 200_000_000;
    write_rig_file(&opts.rig_file, &rig.world, &opts.truth_dir, can_desc.clone(), mono0)?;
    let ready = Ready {
        scenario: rig.world.scenario.name.clone(),
        pos_link: PathBuf::from(&t.pos_link),
        pos_pty: links[0].slave_path().map(Path::to_path_buf),
        gnss_link: PathBuf::from(&t.gnss_link),
        gnss_pty: links[1].slave_path().map(Path::to_path_buf),
        camera_link: zoom_link.as_ref().map(|_| PathBuf::from(&t.camera_link)),
        camera_udp: zoom_udp.as_ref().and_then(|u| u.local_addr().ok()),
        camera_pty: zoom_link.as_ref().and_then(|l| l.slave_path().map(Path::to_path_buf)),
        can: can_desc,
        sync_from_host: host_sync,
        truth_dir: opts.truth_dir.clone(),
        rig_file: opts.rig_file.clone(),
        start_gps_ns: start,
        start_host_ns: mono0,
        detector_udp: detector_udp.as_ref().map(|d| d.1),
    };
    // The real-time bus (host SYNC): it owns the CAN endpoint; the generator feeds it.
    let (bus_tx, bus_rx) = std::sync::mpsc::channel::<BusInput>();
    let bus = match can.take() {
        Some(mut sink) if host_sync => {
            let tx = bus_tx.clone();
            sink.subscribe(Box::new(move |h| {
                let _ = tx.send(BusInput::Host(h)); // the bus thread has stopped: end of run
            }))?;
            let s = &rig.world.scenario;
            Some(HostSyncBus {
                world: rig.world.clone(),
                trigger: rig.trigger.clone(),
                faults: rig.faults.clone(),
                bus: CanBusModel::new(s, false, rng_for(s.seed, streams::CAN)),
                enc: Box::new(crate::protocol_encoders::ProtocolEncoders::new(s)),
                sink,
                mono0_ns: mono0,
            })
        }
        other => {
            can = other;
            None
        }
    };
    let feed = bus.is_some().then_some(bus_tx);

    let mut q = Schedule::default();
    let times_file =
        |name: &str| -> std::io::Result<(std::io::BufWriter<std::fs::File>, u64, u64)> {
            let mut w = std::io::BufWriter::new(std::fs::File::create(opts.truth_dir.join(name))?);
            writeln!(w, "{}", crate::emit::TIMES_HEADER)?;
            Ok((w, 0, 0))
        };
    let mut times = [times_file("pos.times.csv")?, times_file("gnss.times.csv")?];
    // With the real-time bus, it writes can.log itself.
    let mut can_log = match bus {
        None => {
            Some(std::io::BufWriter::new(std::fs::File::create(opts.truth_dir.join("can.log"))?))
        }
        Some(_) => None,
    };
    for f in rig.faults.specs().iter().filter(|f| f.kind == FaultKind::Unplug) {
        let (a, b) = rig.faults.window_ns(f);
        let link = if f.device == Some(FaultTarget::Gnss) { Link::Gnss } else { Link::Pos };
        q.push(a, Action::Unplug(link));
        q.push(b, Action::Replug(link));
    }

    let mono = move |gps: i64| mono0 + (gps - start);
    let end = opts.duration_ns.map(|d| start + d);
    let gen_done = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<(i64, Action)>>(8);
    let truth_dir = opts.truth_dir.clone();
    let mut sum = RunSummary::default();
    let mut zoom_done = None;
    on_ready(&ready);

    std::thread::scope(|scope| -> Result<(), SimError> {
        let generator = scope.spawn(|| -> Result<(), SimError> {
            let r = generate(rig, enc, &truth_dir, end, mono, tx, feed, lens_cam);
            gen_done.store(true, Ordering::SeqCst);
            r
        });
        let bus_thread = bus.map(|b| {
            let truth_dir = &truth_dir;
            scope.spawn(move || b.run(bus_rx, end, truth_dir, &STOP))
        });
        let clock = crate::zoom_pty::Clock { start_gps_ns: start, mono0, end_gps_ns: end };
        let zoom_thread = zoom_cam.map(|c| {
            let truth_dir = &truth_dir;
            let (link, udp) = (zoom_link.as_mut(), zoom_udp.take());
            scope.spawn(move || match (link, udp) {
                (Some(l), _) => crate::zoom_pty::serve(c, l, zoom_img, clock, &STOP, truth_dir),
                (None, Some(u)) => {
                    crate::zoom_pty::serve_udp(c, u, zoom_img, clock, &STOP, truth_dir)
                }
                (None, None) => Ok((c, crate::zoom_pty::ServeSummary::default())),
            })
        });
        let mut last_flush_ns = monotonic_ns();
        loop {
            if STOP.load(Ordering::SeqCst) {
                sum.stopped_by_signal = true;
                break;
            }
            let now = monotonic_ns();
            let now_gps = start + (now - mono0);
            sum.ran_ns = (end.map_or(now_gps, |e| now_gps.min(e)) - start).max(0);
            if end.is_some_and(|e| now_gps >= e) {
                break;
            }
            while let Ok(batch) = rx.try_recv() {
                for (t, a) in batch {
                    q.push(t, a);
                }
            }
            match q.next_time() {
                Some(t) if mono(t) <= now => {
                    let action = q.pop();
                    let late = monotonic_ns() - mono(t);
                    sum.max_late_ns = sum.max_late_ns.max(late);
                    let mut out = Outputs {
                        links: &mut links,
                        times: &mut times,
                        can: &mut can,
                        can_log: &mut can_log,
                        detector: detector_udp.as_ref(),
                    };
                    perform(action, t, &mut out, &mut sum, mono)?;
                }
                next => {
                    if gen_done.load(Ordering::SeqCst) && next.is_none() && end.is_none() {
                        break;
                    }
                    // Idle: let the times files and can.log follow real time too.
                    if now - last_flush_ns >= GEN_WINDOW_NS {
                        for (w, _, _) in &mut times {
                            w.flush()?;
                        }
                        if let Some(c) = &mut can_log {
                            c.flush()?;
                        }
                        last_flush_ns = now;
                    }
                    let wake = next.map_or(now + 5_000_000, |t| mono(t).min(now + 5_000_000));
                    sleep_until_mono(wake);
                }
            }
        }
        STOP.store(true, Ordering::SeqCst);
        drop(rx);
        generator.join().map_err(|_| SimError::ThreadPanicked("generator"))??;
        if let Some(b) = bus_thread {
            let counts = b.join().map_err(|_| SimError::ThreadPanicked("CAN bus"))??;
            sum.can_frames += counts.frames_sent;
            sum.host_sync = counts;
        }
        if let Some(z) = zoom_thread {
            let (cam, counts) =
                z.join().map_err(|_| SimError::ThreadPanicked("VISCA camera"))??;
            sum.zoom = counts;
            zoom_done = Some(cam);
        }
        Ok(())
    })?;
    if let Some(cam) = &zoom_done {
        crate::zoom_pty::write_exposure_rows(&opts.truth_dir, cam, zoom_img)?;
    }
    STOP.store(false, Ordering::SeqCst);
    for (w, _, _) in &mut times {
        w.flush()?;
    }
    if let Some(c) = &mut can_log {
        c.flush()?;
    }
    for (k, l) in links.iter().enumerate() {
        sum.overrun_bytes[k] = l.overrun_bytes;
        sum.replugs[k] = l.replugs;
    }
    Ok(sum)
}

type TimesFile = (std::io::BufWriter<std::fs::File>, u64, u64);

struct Outputs<'a> {
    links: &'a mut [PtyLink; 2],
    times: &'a mut [TimesFile; 2],
    can: &'a mut Option<Box<dyn CanSink>>,
    can_log: &'a mut Option<std::io::BufWriter<std::fs::File>>,
    detector: Option<&'a (std::net::UdpSocket, std::net::SocketAddr)>,
}

/// Carry out `action`, due at `due_gps_ns`.
fn perform(
    action: Action,
    due_gps_ns: i64,
    out: &mut Outputs<'_>,
    sum: &mut RunSummary,
    mono: impl Fn(i64) -> i64,
) -> Result<(), SimError> {
    let Outputs { links, times, can, can_log, detector } = out;
    match action {
        Action::Write(f) => {
            let k = f.link as usize;
            let accepted = links[k].write(&f.bytes);
            let written_ns = monotonic_ns();
            let (w, n, off) = &mut times[k];
            let note = if accepted < f.bytes.len() {
                format!(
                    "{}{}overrun_or_unplugged",
                    f.fault,
                    if f.fault.is_empty() { "" } else { "+" }
                )
            } else {
                f.fault.clone()
            };
            // In real time the reader's own receive time is its business: rx_host_ns is left empty.
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},,{}",
                n,
                off,
                f.bytes.len(),
                f.message,
                f.gps_time_ns,
                f.ready_gps_ns,
                mono(f.start_gps_ns),
                written_ns,
                note
            )?;
            *n += 1;
            *off += accepted as u64;
            if accepted > 0 {
                sum.frames[k] += 1;
            }
        }
        Action::Can(frame) => {
            let t = match can.as_mut() {
                // Stamped with its due time (its last bit on the model bus), however late
                // this thread got to it.
                Some(sink) => sink.send(&frame, mono(due_gps_ns))?,
                None => monotonic_ns(),
            };
            let line = crate::emit::can_log_line(t, &frame)?;
            if let Some(log) = can_log.as_mut() {
                writeln!(log, "{line}")?;
            }
            sum.can_frames += 1;
        }
        Action::Detections(lines) => {
            if let Some((socket, to)) = detector {
                for l in lines {
                    match socket.send_to(l.as_bytes(), to) {
                        Ok(_) => sum.detections_sent += 1,
                        // Nobody listening (ICMP port unreachable) or a full buffer: the
                        // detector goes on, as a real one sending UDP would.
                        Err(_) => sum.detection_send_errors += 1,
                    }
                }
            }
        }
        Action::Unplug(l) => links[l as usize].unplug(),
        Action::Replug(l) => links[l as usize].replug()?,
    }
    Ok(())
}

/// The generator: steps the devices window by window, writes the truth, and hands timed actions
/// to the writer, never running more than [`LOOKAHEAD_NS`] ahead of the host clock. With `feed` (host SYNC) the CAN bus is not
/// stepped here: each window's producers go to the real-time bus instead.
#[allow(clippy::too_many_arguments)] // the run's parts, each used once
fn generate(
    mut rig: Rig,
    enc: &mut (dyn Encoders + Send),
    truth_dir: &Path,
    end: Option<i64>,
    mono: impl Fn(i64) -> i64,
    tx: std::sync::mpsc::SyncSender<Vec<(i64, Action)>>,
    feed: Option<std::sync::mpsc::Sender<BusInput>>,
    mut lens: Option<(crate::zoom::ViscaCamera, crate::zoom_pty::Image, f64)>,
) -> Result<(), SimError> {
    let seed = rig.world.scenario.seed;
    let mut truth = TruthWriter::new(truth_dir, &rig.world, rng_for(seed, streams::OBSERVATIONS))?;
    let mut ships_w = crate::detector::ShipsWriter::new(
        &rig.world,
        truth_dir,
        truth_dir,
        rng_for(seed, streams::DETECTOR),
    )?;
    let send_detections = rig.world.scenario.detector.as_ref().is_some_and(|d| d.udp.is_some());
    let mut detections = Vec::new();
    let mut pps_w = std::io::BufWriter::new(std::fs::File::create(truth_dir.join("pps.csv"))?);
    writeln!(pps_w, "second_gps_ns,edge_gps_ns,edge_host_ns")?;
    let mut enc_w = match feed {
        None => {
            let mut w =
                std::io::BufWriter::new(std::fs::File::create(truth_dir.join("encoders.csv"))?);
            writeln!(w, "{}", crate::emit::ENCODERS_HEADER)?;
            Some(w)
        }
        Some(_) => None, // the real-time bus writes it
    };
    let start = rig.world.start_gps_ns;
    let pose_period = (1e9 / rig.world.scenario.truth.pose_rate_hz).round() as i64;
    let mut pipe = SerialPipeline::new(&rig.world.scenario);
    let mut gen_until = start;
    let mut next_pose = start;
    while !STOP.load(Ordering::SeqCst) && end.is_none_or(|e| gen_until < e) {
        let until = gen_until + GEN_WINDOW_NS;
        // Bounded look-ahead: wait until real time is within LOOKAHEAD_NS of the window's end.
        sleep_until_mono(mono(until) - LOOKAHEAD_NS);
        if STOP.load(Ordering::SeqCst) {
            break;
        }
        let w = match &feed {
            None => rig.step(until),
            Some(_) => rig.step_devices(until),
        };
        while next_pose < until {
            truth.pose(next_pose, &rig.world.truth(next_pose))?;
            next_pose += pose_period;
        }
        for e in &w.exposures {
            // A zoom camera: each exposure seen through the true lens at its mid-time (the
            // observations and the ships alike).
            let camera = match &mut lens {
                Some((cam, img, pitch_um)) => {
                    cam.advance(e.mid_gps_ns);
                    let l = crate::emit::lens_camera(
                        cam.lens_at_time(e.mid_gps_ns),
                        &rig.world.camera,
                        *pitch_um,
                        img.principal_base_px,
                    );
                    truth.exposure_with_lens(&rig.world, e, &l)?;
                    l
                }
                None => {
                    truth.exposure(&rig.world, e)?;
                    rig.world.camera
                }
            };
            if let Some(f) = ships_w.exposure(&rig.world, e, &camera, &rig.faults, &mono)?
                && send_detections
                && !f.detections.is_empty()
            {
                let lines = (0..f.detections.len()).map(|k| f.json(k)).collect();
                detections.push((f.ready_gps_ns, Action::Detections(lines)));
            }
        }
        for p in &w.pps {
            writeln!(pps_w, "{},{},{}", p.second_gps_ns, p.edge_gps_ns, mono(p.edge_gps_ns))?;
        }
        let mut batch: Vec<(i64, Action)> = pipe
            .frames(&w, enc, &rig.faults)?
            .into_iter()
            .map(|f| (f.end_gps_ns, Action::Write(Box::new(f))))
            .collect();
        batch.append(&mut detections);
        for f in &w.can {
            batch.push((f.delivered_gps_ns, Action::Can(enc.can(&f.msg)?)));
            if let Some(w) = enc_w.as_mut() {
                crate::emit::write_encoder_row(w, f)?;
            }
        }
        if let Some(feed) = &feed {
            // The bus thread may have stopped already (end of run): nothing left to feed.
            let _ = feed.send(BusInput::Feed {
                until_gps_ns: until,
                exposures: w.exposures.clone(),
                pps: w.pps.clone(),
            });
        }
        if tx.send(batch).is_err() {
            break; // the writer stopped
        }
        gen_until = until;
        // The truth on disk follows real time (a reader sees whole rows up to about now + 400 ms).
        truth.flush()?;
        ships_w.flush()?;
        pps_w.flush()?;
        if let Some(w) = enc_w.as_mut() {
            w.flush()?;
        }
    }
    truth.flush()?;
    ships_w.flush()?;
    pps_w.flush()?;
    if let Some(w) = enc_w.as_mut() {
        w.flush()?;
    }
    Ok(())
}
