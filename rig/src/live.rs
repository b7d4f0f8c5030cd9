//! The live simulated rig: podsim's emulators run in-process in real time — the POS and GNSS on
//! ptys behind stable symlinks, the gimbal bus on the datagram CAN transport — and podd reads
//! them through its real drivers (`drivers::serial`, `drivers::can`), decodes, fuses and, at the
//! end, evaluates every exposure against the truth podsim wrote.
//!
//! Every driver event goes through the daemon's [`Pipeline`], exactly as in replay.
//!
//! A scenario with a zoom camera (`[camera.zoom]`) gets podsim's VISCA camera on a third pty
//! (`camera` in the run folder); podd polls its zoom position at the scenario's
//! `host_poll_hz` through `drivers::serial` (the inquiry stamped when the driver issued the
//! write, the reply when its read returned) and both go into the pipeline as `CameraWrite` /
//! `CameraBytes`, so each EO carries the interior orientation at its zoom.
//!
//! SYNC: by default podsim is the gimbal bus's SYNC producer and podd stamps encoder samples
//! with the received SYNC. With the scenario's `can.sync_from_host` (`podd --sync-from-host`)
//! podd's CAN driver produces SYNC at the scenario's `sync_rate_hz` and podsim's encoders
//! answer it; each [`CanEvent::SyncSent`] goes into the pipeline as the SYNC frame at its
//! sample instant (`sample_mono_ns`: the send time on the datagram bus), so the encoder samples
//! are timed by podd's own SYNC.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use drivers::can::driver::sync_frame;
use drivers::can::{CanConfig, CanEvent, SyncConfig, TransportConfig, spawn_can};
use drivers::clock::{OffsetTrackerConfig, SharedOffset, monotonic_ns};
use drivers::serial::{SerialConfig, SerialEvent, spawn_serial};
use podsim::scenario::Scenario;

use podd_core::clock::HostNs;
use podd_core::fusion::engine::{Engine, ExposureEo};
use podd_core::pipeline::PipelineConfig;
use podd_core::pipeline::{Event, EventKind, Pipeline};

use crate::replay::Collected;

/// Why the live rig failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// IO while setting the rig up.
    #[error("live rig: {0}")]
    Io(#[from] std::io::Error),
    /// The emulator failed.
    #[error("podsim: {0}")]
    Sim(#[from] podsim::error::SimError),
    /// The engine could not be built from the configuration.
    #[error("engine configuration: {0}")]
    Config(String),
}

/// What a live run produced.
#[derive(Debug)]
pub struct LiveOutput {
    /// EOs in exposure order.
    pub eos: Vec<ExposureEo>,
    /// The truth folder podsim wrote.
    pub truth_dir: PathBuf,
    /// The engine after the run.
    pub engine: Engine,
    /// POS stream counters.
    pub pos_stats: podd_core::pipeline::PosStreamStats,
    /// CAN adapter counters.
    pub can_stats: podd_core::ingest::can::CanIngestStats,
    /// Serial outages the drivers reported (POS and, with a zoom camera, the camera).
    pub serial_outages: u64,
    /// The zoom camera's VISCA counters (None without `[camera.zoom]`).
    pub visca: Option<podd_core::ingest::visca::ViscaStats>,
    /// Sample instants (`CLOCK_MONOTONIC` ns) of the SYNCs podd's CAN driver sent
    /// (`can.sync_from_host`; empty otherwise).
    pub syncs_sent_mono_ns: Vec<i64>,
    /// The GPS time fusion gave every input sample.
    pub sample_times: Vec<podd_core::fusion::sample_log::SampleTime>,
    /// Every decoded POS log's start-of-frame host time.
    pub pos_frames: Vec<crate::replay::PosFrameTime>,
}

/// podd's SYNC production for `scenario`: at its SYNC rate when the host is the producer.
pub fn host_sync_config(scenario: &Scenario) -> Option<SyncConfig> {
    (scenario.can.sync_from_host && scenario.can.sync_rate_hz > 0.0).then(|| SyncConfig {
        period: Duration::from_secs_f64(1.0 / scenario.can.sync_rate_hz),
        counter_overflow: None,
    })
}

/// Run `scenario` live for `duration_s` in `dir` (ptys, CAN bus and truth go there), calling
/// `progress(seconds_done, eos_so_far)` about once a second. `cfg` describes the devices; the
/// POS reaches podd through a pty here, so its envelope allows for that host receive path
/// ([`crate::config::with_host_path`], [`crate::config::HOST_PATH_MAX_NS`]).
pub fn run_live(
    mut scenario: Scenario,
    cfg: &PipelineConfig,
    duration_s: f64,
    dir: &Path,
    mut progress: impl FnMut(f64, usize),
) -> Result<LiveOutput, LiveError> {
    std::fs::create_dir_all(dir)?;
    let pos_link = dir.join("pos");
    let gnss_link = dir.join("gnss");
    let bus_dir = dir.join("can-bus");
    let truth_dir = dir.join("truth");
    let camera_link = dir.join("camera");
    // The camera on its pty (never UDP here), polled at the host rate the emit uses.
    let camera = scenario.camera.zoom.as_ref().map(|z| (z.baud, z.host_poll_hz));
    scenario.transports.camera_link = camera_link.to_string_lossy().into_owned();
    scenario.transports.camera_udp = None;
    scenario.transports.pos_link = pos_link.to_string_lossy().into_owned();
    scenario.transports.gnss_link = gnss_link.to_string_lossy().into_owned();
    let world = podsim::world::World::new(scenario.clone());
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;

    // podsim's side of the CAN bus, joined before podsim starts.
    let sink = podsim::can_sink::DatagramSink::join(&bus_dir, "podsim")?;

    let done = Arc::new(AtomicBool::new(false));
    let sim = {
        let done = done.clone();
        let opts = podsim::run::RunOptions {
            duration_ns: Some((duration_s * 1e9).round() as i64),
            rig_file: dir.join("rig.json"),
            truth_dir: truth_dir.clone(),
        };
        std::thread::spawn(move || -> Result<(), podsim::error::SimError> {
            let mut enc = podsim::protocol_encoders::ProtocolEncoders::new(&world.scenario);
            let r = podsim::run::run(world, &mut enc, Some(Box::new(sink)), &opts).map(|_| ());
            done.store(true, Ordering::SeqCst);
            r
        })
    };

    let mut cfg = cfg.clone();
    cfg.engine.envelope =
        crate::config::with_host_path(cfg.engine.envelope, crate::config::HOST_PATH_MAX_NS);
    // The camera's processing spread as podd sees it on the ptys: podsim's camera reads each
    // inquiry when its thread wakes, up to the host path late, and answers from then.
    if let Some(z) = &mut cfg.zoom {
        let host_path_ns = crate::config::HOST_PATH_MAX_NS.round() as i64;
        z.link.reply_jitter_ns = Some(z.link.reply_jitter_ns.unwrap_or(0) + host_path_ns);
    }
    let mut pipeline = Pipeline::new(&cfg).map_err(|e| LiveError::Config(e.to_string()))?;
    pipeline.record_sample_times(true);
    let mut got = Collected::default();
    let mut outages = 0u64;
    let mut syncs_sent = Vec::new();
    let sync = host_sync_config(&scenario);
    rt.block_on(async {
        let (stx, mut srx) = tokio::sync::mpsc::channel(1024);
        let serial = spawn_serial(SerialConfig::new(&pos_link, cfg.pos_line.baud()), stx);
        let (ctx, mut crx) = tokio::sync::mpsc::channel(4096);
        let offset = SharedOffset::new(OffsetTrackerConfig::default(), 10_000_000);
        let transport = TransportConfig::Datagram { bus_dir: bus_dir.clone(), name: "podd".into() };
        let mut can_cfg = CanConfig::new(transport);
        can_cfg.sync = sync;
        let can_task = spawn_can(can_cfg, offset, ctx);
        let (ztx, mut zrx) = tokio::sync::mpsc::channel(1024);
        let cam = camera.map(|(baud, _)| spawn_serial(SerialConfig::new(&camera_link, baud), ztx));
        let inquiry = protocols::visca::Request::inquiry(
            protocols::visca::Address::ONE,
            protocols::visca::Inquiry::ZoomPosition,
        )
        .encode()
        .as_bytes()
        .to_vec();
        let poll_period = camera.map_or(Duration::from_secs(3600), |(_, hz)| {
            Duration::from_secs_f64(1.0 / hz.max(1e-3))
        });
        let mut poll = tokio::time::interval(poll_period);
        poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut camera_up = false;
        // Inquiries queued with the driver and not yet written (it writes them in order).
        let mut unwritten = 0usize;
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        let t0 = monotonic_ns();
        let mut last_progress = t0;
        let mut out = Vec::new();
        let mut finished_at: Option<i64> = None;
        loop {
            tokio::select! {
                Some(ev) = srx.recv() => match ev {
                    SerialEvent::Data(chunk) => {
                        let ev = Event { host_ns: HostNs(chunk.rx_mono_ns), kind: EventKind::PosBytes(chunk.bytes) };
                        pipeline.push(&ev, &mut out);
                    }
                    SerialEvent::Disconnected { .. } => outages += 1,
                    _ => {}
                },
                Some(ev) = zrx.recv() => match ev {
                    SerialEvent::Data(chunk) => {
                        let ev = Event { host_ns: HostNs(chunk.rx_mono_ns), kind: EventKind::CameraBytes(chunk.bytes) };
                        pipeline.push(&ev, &mut out);
                    }
                    SerialEvent::CommandWritten { issued_mono_ns, written_mono_ns, .. } => {
                        unwritten = unwritten.saturating_sub(1);
                        let kind = EventKind::CameraWrite { bytes: inquiry.clone(), written_host_ns: written_mono_ns };
                        let ev = Event { host_ns: HostNs(issued_mono_ns), kind };
                        pipeline.push(&ev, &mut out);
                    }
                    SerialEvent::Connected { .. } | SerialEvent::Reconnected { .. } => camera_up = true,
                    SerialEvent::Disconnected { .. } => {
                        camera_up = false;
                        outages += 1;
                    }
                },
                _ = poll.tick(), if cam.is_some() => {
                    if let Some(c) = &cam
                        && camera_up
                        && unwritten < 2
                        && c.try_write(inquiry.clone())
                    {
                        unwritten += 1;
                    }
                }
                Some(ev) = crx.recv() => match ev {
                    CanEvent::Frame(r) => {
                        // The frame's wire time (the datagram bus's sender stamp), not the read.
                        pipeline.push(&Event { host_ns: HostNs(r.wire_mono_ns()), kind: EventKind::Can(r.frame) }, &mut out);
                    }
                    // Our own SYNC, as the frame it was, at its sample instant.
                    CanEvent::SyncSent { counter, sample_mono_ns, .. } => {
                        syncs_sent.push(sample_mono_ns);
                        let kind = EventKind::Can(sync_frame(counter));
                        pipeline.push(&Event { host_ns: HostNs(sample_mono_ns), kind }, &mut out);
                    }
                    _ => {}
                },
                _ = tick.tick() => {
                    let now = monotonic_ns();
                    pipeline.tick(HostNs(now), &mut out);
                    if now - last_progress >= 1_000_000_000 {
                        last_progress = now;
                        progress((now - t0) as f64 * 1e-9, got.eos.len());
                    }
                    if done.load(Ordering::SeqCst) && finished_at.is_none() {
                        finished_at = Some(now);
                    }
                    // Drain for half a second after podsim stopped, then finish.
                    if finished_at.is_some_and(|f| now - f > 500_000_000) {
                        break;
                    }
                }
            }
            got.take(&mut out);
        }
        serial.shutdown();
        if let Some(c) = cam {
            c.shutdown();
        }
        can_task.shutdown();
    });
    let sim_result = sim
        .join()
        .map_err(|_| LiveError::Sim(podsim::error::SimError::ThreadPanicked("podsim")))?;
    sim_result?;
    let mut out = Vec::new();
    pipeline.finish(&mut out);
    got.take(&mut out);
    Ok(LiveOutput {
        eos: got.eos,
        pos_frames: got.pos_frames,
        sample_times: pipeline.take_sample_times(),
        truth_dir,
        pos_stats: pipeline.framer_stats(),
        can_stats: pipeline.can_stats(),
        serial_outages: outages,
        visca: pipeline.visca_stats(),
        syncs_sent_mono_ns: syncs_sent,
        engine: pipeline.into_engine(),
    })
}
