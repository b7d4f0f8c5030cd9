//! The fusion loop: devices → pipeline (+ recording) → client socket, with the timer, the
//! signals and systemd notification.
//!
//! Start-up: read and validate the file, bind the client sockets, start the recording, open
//! every device; `READY=1` once every configured device reported open (serial connected, CAN
//! up, pulse input opened) or failed to open, or after [`READY_DEADLINE`] at the latest (so a
//! missing device does not hold the unit in `activating`; HEALTH shows it down).
//!
//! SIGHUP: `RELOADING=1`, `config::reload`; a bad file is logged (with its key and line) and
//! the running configuration kept. Devices in `diff().devices` are closed and reopened; engine
//! (geometry, camera, clock, engine, target) or recording changes finish the current recording
//! and start a new one with a new pipeline (a recording is replayable only with one
//! configuration), switched while the running pipeline stands between two exposures (nothing
//! waiting, just after an EO; at most two frame periods plus `max_wait_ns`), so no exposure is
//! cut off from the samples after it and the new one has them around its first; the new
//! pipeline numbers its frames on from the old one's last
//! (`FrameMark`, stored in the new recording), so frame numbers never repeat in a daemon's
//! life. Output changes rebind the sockets. Then `READY=1` again.
//!
//! Recording retention (`recording.keep_bytes`, `keep_age_s`) counts bytes and age, never
//! reloads. A full disk suspends the recording and it resumes when space returns (HEALTH
//! `recording`).
//!
//! SIGTERM/SIGINT: `STOPPING=1`, finalise waiting exposures, finish the recording (summary and
//! footer), remove the Unix socket, exit 0.
//!
//! Detections (`?DETECT`, `[inputs.detections]` UDP) are located on the caller's task and
//! reach this loop, which owns the tracker ([`podd_core::track::Tracker`], reset with each new
//! pipeline or `[track]` change), records `/detect` and `/track` and publishes `TRACK`.

use podd_core::clock::HostNs;
use std::collections::{BTreeMap, HashSet};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use drivers::can::CanEvent;
use drivers::clock::{OffsetTrackerConfig, SharedOffset, monotonic_ns};
use drivers::serial::SerialEvent;
use protocols::can::CanFrame;
use protocols::canopen::SYNC_COB_ID;
use protocols::pulse::PulseKind;
use protocols::time::LeapSeconds;
use tokio::sync::mpsc;

use super::devices::{DeviceEvent, DeviceMsg, DeviceSet, configured};
use super::health::{DeviceCounters, HealthTracker, clock_report};
use super::klv_out::{KlvOutError, KlvSender};
use super::locate::{Detected, LocateState, Located, RuntimeLocator};
use super::nmea_out::{GnssOut, GnssReports};
use super::outputs::{HostInstant, PosOut, PosPublisher, chrony_sample, pps, toff};
use super::timing::SyncMonitor;
use crate::klv::live::{KlvPacket, KlvStream};
use crate::record::live::RecordingPipeline;
use crate::record::replay::{CONFIG_SOURCE_KEY, CONFIG_TOML_KEY};
use crate::record::writer::{RecordError, Recorder, RecorderConfig};
use crate::service::chrony::ChronySock;
use crate::service::config::{self, Config, ConfigError, DeviceId, InputRole};
use crate::service::gpsd_json::{Device, Eo, Message, RawKind, hexdump_line};
use crate::service::notify::Notifier;
use crate::service::server::{self, ClientLimits, Hub, Server, ServerConfig};
use crate::service::signals::{ServiceSignal, Signals};
use podd_core::pipeline::{Event, EventKind, Output, Pipeline, PipelineError};

/// Longest wait for the devices before `READY=1` is sent anyway.
pub const READY_DEADLINE: Duration = Duration::from_secs(10);
/// Engine tick / recorder flush / watchdog check period: the longest the loop sleeps. In
/// between it also wakes when the engine would finalise an exposure
/// ([`Pipeline::poll_timeout`]).
pub const TICK_PERIOD: Duration = Duration::from_millis(100);
/// Shortest time between two engine wake-ups, so a deadline that a tick did not release (the
/// host clock moved under it) cannot spin the loop.
pub const MIN_ENGINE_WAKE: Duration = Duration::from_millis(1);
/// HEALTH, CLOCK, STATUS=, TOFF and chrony period.
pub const REPORT_PERIOD_NS: i64 = 1_000_000_000;
/// Name of the pod in EO messages.
pub const POD_DEVICE: &str = "podd";

/// Why the daemon could not start (running problems are logged, not returned).
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The configuration file is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `[target]` surface (its geoid grid or DEM) could not be loaded.
    #[error("[target] surface: {0}")]
    Surface(#[from] crate::service::config::SurfaceLoadError),
    /// The camera in the file is unusable.
    #[error("camera: {0}")]
    Camera(#[from] georef::camera::CameraError),
    /// The engine could not be built.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The recording could not be started.
    #[error("recording: {0}")]
    Record(#[from] RecordError),
    /// The live KLV output could not be opened.
    #[error(transparent)]
    Klv(#[from] KlvOutError),
    /// A `[target]` grid could not be read for the recording's digest.
    #[error("recording: {0}")]
    Grid(#[from] crate::record::grids::GridError),
    /// Sockets, signals or the runtime.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The error.
        source: std::io::Error,
    },
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> RuntimeError {
    let what = what.into();
    move |source| RuntimeError::Io { what, source }
}

/// Runs the daemon for the configuration file at `path` until SIGTERM/SIGINT.
pub fn run(path: &Path) -> Result<(), RuntimeError> {
    let (config, text) = load_with_text(path)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(io("tokio runtime"))?;
    // The client sockets on a runtime of their own: thousands of client writes then queue
    // behind each other, never in front of a device reader or the fusion loop.
    let clients = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(CLIENT_WORKERS)
        .thread_name("podd-clients")
        .enable_all()
        .build()
        .map_err(io("tokio runtime (clients)"))?;
    let handle = clients.handle().clone();
    let r = rt.block_on(async move {
        let mut d = Daemon::start(path.to_path_buf(), config, text, handle).await?;
        d.run().await;
        Ok(())
    });
    // Every socket task was awaited in `stop` (or named there); nothing is left to wait for.
    clients.shutdown_background();
    r
}

/// Longest wait at SIGTERM/SIGINT for the socket tasks to end once told to (a client task
/// ends at its next wake-up; only a runtime starved for that long misses it).
pub const SHUTDOWN_WAIT: Duration = Duration::from_secs(2);

/// Worker threads of the client runtime. Their threads compete with the device and fusion
/// threads only for the CPU, where the kernel lets a thread that was waiting (a device reader
/// woken by its bytes) run at once; they never queue in front of them.
pub const CLIENT_WORKERS: usize = 2;

fn load_with_text(path: &Path) -> Result<(Config, String), ConfigError> {
    let text = config::read_text(path)?;
    let c = config::parse_checked(&text, &path.display().to_string())?;
    Ok((c, text))
}

/// Pipeline with or without recording; with a [`KlvStream`] when recording (the `/klv`
/// channel) or when `[outputs.klv]` has a destination.
enum Fusion {
    Recording(Box<RecordingPipeline>),
    Plain {
        pipeline: Box<Pipeline>,
        out: Vec<Output>,
        klv: Option<Box<KlvStream>>,
        klv_out: Vec<KlvPacket>,
    },
}

/// The KLV stream of a configuration (reads its `[target]` surface's grid).
fn klv_stream(
    config: &Config,
    camera: &georef::camera::CameraModel,
) -> Result<KlvStream, RuntimeError> {
    let surface = crate::service::config::target_surface(&config.target)?;
    let geoid = crate::service::config::target_geoid(&config.target)?;
    Ok(KlvStream::new(*camera, config.target.clone(), surface, geoid, config.outputs.klv.clone())
        .with_pixel_pitch_um(config.camera.pixel_pitch_um)
        .with_track_config(&config.track))
}

impl Fusion {
    fn build(config: &Config, text: &str) -> Result<Self, RuntimeError> {
        let pod = crate::service::pipeline_config::from_config(config)?;
        let pipeline = Pipeline::new(&pod)?;
        if !config.recording.enabled {
            let klv = match config.outputs.klv.has_destination() {
                true => Some(Box::new(klv_stream(config, &pod.camera)?)),
                false => None,
            };
            return Ok(Fusion::Plain {
                pipeline: Box::new(pipeline),
                out: Vec::new(),
                klv,
                klv_out: Vec::new(),
            });
        }
        let r = &config.recording;
        let mut rc = RecorderConfig::new(&r.dir);
        rc.prefix = "podd".into();
        rc.max_file_bytes = r.rotate_bytes.max(1);
        rc.max_file_duration_ns = (r.rotate_s.max(1) as i64).saturating_mul(1_000_000_000);
        // The effective configuration (calibration file applied) makes the recording
        // self-contained; the file as written is kept beside it for people.
        let effective = config.to_effective_toml().map_err(|e| RuntimeError::Io {
            what: "serialising the configuration for the recording".into(),
            source: std::io::Error::other(e),
        })?;
        rc.metadata.insert(CONFIG_TOML_KEY.into(), effective);
        rc.metadata.insert(CONFIG_SOURCE_KEY.into(), text.to_string());
        if let Some(g) = crate::record::grids::grid_digests(&config.target)? {
            rc.metadata.insert(crate::record::grids::GRIDS_KEY.into(), g);
        }
        let recorder = Recorder::create(rc)?;
        let rp =
            RecordingPipeline::new(pipeline, recorder).with_klv(klv_stream(config, &pod.camera)?);
        Ok(Fusion::Recording(Box::new(rp)))
    }

    /// Without a recording, makes KLV packets only while a destination wants them (SIGHUP may
    /// add or remove one without rebuilding the pipeline).
    fn want_klv(&mut self, config: &Config) -> Result<(), RuntimeError> {
        if let Fusion::Plain { klv, .. } = self {
            *klv = if config.outputs.klv.has_destination() {
                let pod = crate::service::pipeline_config::from_config(config)?;
                Some(Box::new(klv_stream(config, &pod.camera)?))
            } else {
                None
            };
        }
        Ok(())
    }

    /// The tracker's reports, for the KLV stream's VMTI.
    fn on_tracks(&mut self, reports: &[podd_core::track::TrackReport]) {
        match self {
            Fusion::Recording(r) => r.on_tracks(reports),
            Fusion::Plain { klv: Some(k), .. } => reports.iter().for_each(|t| k.on_track(t)),
            Fusion::Plain { klv: None, .. } => {}
        }
    }

    /// The tracker was reset: so are the KLV stream's tracks.
    fn clear_tracks(&mut self) {
        match self {
            Fusion::Recording(r) => r.clear_tracks(),
            Fusion::Plain { klv: Some(k), .. } => k.clear_tracks(),
            Fusion::Plain { klv: None, .. } => {}
        }
    }

    /// The KLV packets of the last push, tick or finish.
    fn klv_packets(&self) -> &[KlvPacket] {
        match self {
            Fusion::Recording(r) => r.klv_packets(),
            Fusion::Plain { klv_out, .. } => klv_out,
        }
    }

    fn pipeline(&self) -> &Pipeline {
        match self {
            Fusion::Recording(r) => r.pipeline(),
            Fusion::Plain { pipeline, .. } => pipeline,
        }
    }

    /// Continue the frame numbering of the fusion this one replaces (a reload): frame numbers
    /// stay unique for the daemon's life, and a recording says where its numbering continues.
    fn resume_frames_after(&mut self, mark: podd_core::fusion::exposure::FrameMark) {
        match self {
            Fusion::Recording(r) => r.resume_frames_after(mark),
            Fusion::Plain { pipeline, .. } => pipeline.resume_frames_after(mark),
        }
    }

    /// Runs `ev`; a recording error is returned beside the outputs, fusion goes on.
    fn push(&mut self, ev: &Event) -> (Vec<Output>, Option<RecordError>) {
        match self {
            Fusion::Recording(r) => {
                let (o, e) = r.push_lossy(ev);
                (o.to_vec(), e)
            }
            Fusion::Plain { pipeline, out, klv, klv_out } => {
                out.clear();
                klv_out.clear();
                pipeline.push(ev, out);
                if let Some(k) = klv {
                    k.on_outputs(out, klv_out);
                }
                (out.clone(), None)
            }
        }
    }

    fn tick(&mut self, now_ns: i64) -> (Vec<Output>, Option<RecordError>) {
        match self {
            Fusion::Recording(r) => {
                let flushed = r.tick(now_ns).err();
                let (o, e) = r.tick_engine(now_ns);
                (o.to_vec(), flushed.or(e))
            }
            Fusion::Plain { pipeline, out, klv, klv_out } => {
                out.clear();
                klv_out.clear();
                pipeline.tick(HostNs(now_ns), out);
                if let Some(k) = klv {
                    k.on_outputs(out, klv_out);
                }
                (out.clone(), None)
            }
        }
    }

    fn recorder_ref(&self) -> Option<&Recorder> {
        match self {
            Fusion::Recording(r) => Some(r.recorder()),
            Fusion::Plain { .. } => None,
        }
    }

    fn recorder(&mut self) -> Option<&mut Recorder> {
        match self {
            Fusion::Recording(r) => Some(r.recorder_mut()),
            Fusion::Plain { .. } => None,
        }
    }

    /// Finalise and close; returns the last outputs.
    fn finish(&mut self) -> Vec<Output> {
        match self {
            Fusion::Recording(r) => match r.finish() {
                Ok((out, stats)) => {
                    tracing::info!(files = ?stats.files, "recording finished");
                    out
                }
                Err(e) => {
                    tracing::error!("finishing the recording: {e}");
                    Vec::new()
                }
            },
            Fusion::Plain { pipeline, out, klv, klv_out } => {
                out.clear();
                klv_out.clear();
                pipeline.finish(out);
                if let Some(k) = klv {
                    k.on_outputs(out, klv_out);
                }
                std::mem::take(out)
            }
        }
    }
}

struct Daemon {
    path: PathBuf,
    config: Config,
    text: String,
    notifier: Notifier,
    hub: Hub,
    server: Option<Server>,
    /// The soft descriptor limit (raised to the hard one at start).
    fd_limit: u64,
    fusion: Fusion,
    locate: Arc<Mutex<LocateState>>,
    located_rx: mpsc::UnboundedReceiver<Located>,
    detected_rx: mpsc::UnboundedReceiver<Detected>,
    /// The ship tracker, fed by `detected_rx`.
    tracker: podd_core::track::Tracker,
    /// Detections of frames whose EO had not come yet ([`Detected::pending`]), oldest first.
    pending_detections: std::collections::VecDeque<Detected>,
    locator: Arc<RuntimeLocator>,
    /// The `[inputs.detections]` UDP reader.
    udp_detections: Option<tokio::task::JoinHandle<()>>,
    devices: DeviceSet,
    dev_rx: mpsc::Receiver<DeviceMsg>,
    health: HealthTracker,
    pos_pub: PosPublisher,
    gnss_reports: GnssReports,
    /// Frames the POS bytes again only while a client wants them hex-dumped (`raw` = 1).
    pos_hex: Option<protocols::novatel::framer::Framer>,
    chrony: Option<ChronySock>,
    /// `[outputs.klv]` UDP / file.
    klv: KlvSender,
    /// Devices not yet open or failed since start (READY=1 waits for them).
    pending: HashSet<DeviceId>,
    ready: bool,
    started: Instant,
    record_errors: u64,
    /// The last frame numbered by an earlier fusion of this run (kept across reloads that
    /// produce no exposure, so numbering never goes back).
    frames_after: Option<podd_core::fusion::exposure::FrameMark>,
    /// Bytes kept beyond `recording.keep_bytes` when last warned.
    retention_over_by: u64,
    /// Zoom camera polls skipped (link down, queue full).
    camera_polls_skipped: u64,
    /// When the last EO was published (a reload waits for the pipeline to stand between two
    /// exposures only while they come).
    last_eo_at: Option<Instant>,
    signals: Signals,
}

/// The client limits of `c` in a process with `fd_limit` descriptors (max_clients held below
/// it less [`server::FD_RESERVE`]).
fn client_limits(c: &Config, fd_limit: u64) -> ClientLimits {
    let o = &c.outputs;
    let max_clients = server::clients_for_fd_limit(o.max_clients, fd_limit);
    if max_clients < o.max_clients {
        tracing::warn!(
            "outputs.max_clients = {} held to {max_clients}: {fd_limit} descriptors less {} kept \
             for devices and recordings",
            o.max_clients,
            server::FD_RESERVE
        );
    }
    ClientLimits { max_clients, locate_rate_hz: o.locate_rate_hz, locate_burst: o.locate_burst }
}

fn server_config(c: &Config) -> ServerConfig {
    let o = &c.outputs;
    ServerConfig {
        unix_socket: o.unix_socket.clone(),
        tcp: (o.tcp_port != 0).then(|| SocketAddr::new(o.tcp_addr, o.tcp_port)),
    }
}

/// The `DEVICES` path of a device: its serial port, CAN interface or bus folder, PPS device,
/// or GPIO chip and line.
fn device_path(c: &Config, id: &DeviceId) -> Option<String> {
    let d = &c.devices;
    match id {
        DeviceId::Pos => Some(d.pos.path.display().to_string()),
        DeviceId::Gnss => d.gnss.as_ref().map(|g| g.path.display().to_string()),
        DeviceId::Can => d.can.as_ref().and_then(|c| {
            c.iface.clone().or_else(|| c.path.as_ref().map(|p| p.display().to_string()))
        }),
        DeviceId::Pps(p) => Some(p.display().to_string()),
        DeviceId::Gpio(c, l) => Some(format!("{}:{l}", c.display())),
        DeviceId::Camera => d.camera.as_ref().map(config::CameraDevice::at),
    }
}

/// The GNSS receiver's name in TPV/SKY and its sentences' device (its `DEVICES` path).
fn gnss_device(c: &Config) -> String {
    c.devices.gnss.as_ref().map(|g| g.path.display().to_string()).unwrap_or_default()
}

/// The host clock's UTC year (for two-digit NMEA years).
fn host_year() -> u16 {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| (d.as_secs() / 86_400) as i64)
        .unwrap_or(0);
    u16::try_from(protocols::time::civil_from_days(days).0).unwrap_or(2000)
}

fn gpsd_devices(c: &Config) -> Vec<Device> {
    let d = &c.devices;
    let serial = |path: &Path, baud: u32, f: config::Framing, driver: &str| {
        let s = String::from(f);
        Device {
            path: path.display().to_string(),
            driver: Some(driver.into()),
            flags: Some(1),
            native: Some(1),
            bps: Some(baud),
            parity: Some(s[1..2].to_string()),
            stopbits: Some(u32::from(f.stop_bits)),
            ..Device::default()
        }
    };
    let mut v = vec![serial(&d.pos.path, d.pos.baud, d.pos.framing, "NovAtel")];
    if let Some(g) = &d.gnss {
        let mut dev = serial(&g.path, g.baud, g.framing, "NMEA0183");
        dev.native = Some(0);
        v.push(dev);
    }
    if let Some(c) = &d.can {
        let path = c.iface.clone().or_else(|| c.path.as_ref().map(|p| p.display().to_string()));
        v.push(Device {
            path: path.unwrap_or_default(),
            driver: Some("CANopen".into()),
            ..Device::default()
        });
    }
    if let Some(c) = &d.camera {
        v.push(match &c.path {
            Some(p) => {
                let mut dev = serial(p, c.baud, c.framing, "VISCA");
                dev.native = Some(0);
                dev
            }
            None => Device { path: c.at(), driver: Some("VISCA".into()), ..Device::default() },
        });
    }
    v
}

impl Daemon {
    async fn start(
        path: PathBuf,
        config: Config,
        text: String,
        clients_rt: tokio::runtime::Handle,
    ) -> Result<Self, RuntimeError> {
        let signals = Signals::new().map_err(io("signal handlers"))?;
        let notifier = Notifier::from_env();
        tracing::info!("podd {}: {}", env!("CARGO_PKG_VERSION"), config.summary());
        if let Some(dir) = config.outputs.unix_socket.as_deref().and_then(Path::parent) {
            std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
        }
        let fd_limit = match server::raise_fd_limit() {
            Ok(n) => n,
            Err(e) => {
                tracing::warn!("raising the descriptor limit: {e}; assuming 1024");
                1024
            }
        };
        let hub = Hub::new(config.outputs.client_queue);
        hub.set_limits(client_limits(&config, fd_limit));
        hub.set_devices(gpsd_devices(&config));
        let fusion = Fusion::build(&config, &text)?;
        let pod = crate::service::pipeline_config::from_config(&config)?;
        let locate = Arc::new(Mutex::new(LocateState::new(pod.camera, &config.target)?));
        let (located_tx, located_rx) = mpsc::unbounded_channel();
        let (detected_tx, detected_rx) = mpsc::unbounded_channel();
        let locator = Arc::new(RuntimeLocator::new(locate.clone(), located_tx, detected_tx));
        let udp_detections = super::detections::start(&config, locator.clone())
            .await
            .map_err(io("binding inputs.detections.udp"))?;
        let server =
            Server::start_on(clients_rt, &server_config(&config), hub.clone(), locator.clone())
                .await
                .map_err(|e| RuntimeError::Io {
                    what: format!("{} {}", e.key, e.what),
                    source: e.source,
                })?;
        if let Some(a) = server.tcp_addr() {
            tracing::info!("listening on tcp {a}");
        }
        let (dev_tx, dev_rx) = mpsc::channel(8192);
        let offset = SharedOffset::new(OffsetTrackerConfig::default(), 10_000_000);
        let mut devices = DeviceSet::new(dev_tx, offset);
        let mut health = HealthTracker::default();
        let mut pending = HashSet::new();
        for id in configured(&config) {
            devices.open(&id, &config);
            health.device(&id).opens += 1;
            pending.insert(id);
        }
        expect_can_parts(&mut health, &config);
        let pos_pub = PosPublisher::new(
            &config.devices.pos.path.display().to_string(),
            config.outputs.tpv_rate_hz,
            config.engine.pos_sigma_max_age_ns,
        );
        let chrony = config.outputs.chrony_sock.as_deref().map(ChronySock::new);
        let klv = KlvSender::open(&config.outputs.klv)?;
        let gnss_reports = GnssReports::new(&gnss_device(&config), host_year());
        let tracker = podd_core::track::Tracker::new(config.track.clone());
        Ok(Daemon {
            path,
            config,
            text,
            notifier,
            hub,
            server: Some(server),
            fd_limit,
            fusion,
            locate,
            located_rx,
            detected_rx,
            tracker,
            pending_detections: std::collections::VecDeque::new(),
            locator,
            udp_detections,
            devices,
            dev_rx,
            health,
            pos_pub,
            gnss_reports,
            pos_hex: None,
            chrony,
            klv,
            pending,
            ready: false,
            started: Instant::now(),
            record_errors: 0,
            frames_after: None,
            retention_over_by: 0,
            camera_polls_skipped: 0,
            last_eo_at: None,
            signals,
        })
    }

    fn leap(&self) -> Option<i32> {
        self.leap_state().seconds()
    }

    /// GPS − UTC and where it came from: a device's report (the POS's TIME log) wins over the
    /// configuration; neither is assumed.
    fn leap_state(&self) -> LeapSeconds {
        let mut leap = match self.config.clock.leap_seconds {
            Some(s) => LeapSeconds::Configured(s),
            None => LeapSeconds::Unknown,
        };
        if let Some(s) = self.fusion.pipeline().engine().leap_seconds() {
            leap.learn_from_device(s);
        }
        leap
    }

    async fn run(&mut self) {
        let mut tick = tokio::time::interval(TICK_PERIOD);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_report = monotonic_ns();
        let mut last_engine_wake = Instant::now();
        loop {
            let engine_due = self.engine_wake(last_engine_wake);
            tokio::select! {
                Some(msg) = self.dev_rx.recv() => self.on_device(msg),
                Some(l) = self.located_rx.recv() => self.on_located(l),
                Some(d) = self.detected_rx.recv() => self.on_detected(d),
                _ = tick.tick() => {
                    let now = monotonic_ns();
                    self.on_tick(now);
                    if now - last_report >= REPORT_PERIOD_NS {
                        last_report = now;
                        self.report(now);
                    }
                }
                // The engine's own deadline: a waiting exposure is finalised when it is due,
                // not at the next TICK_PERIOD (the tick is recorded on `/tick` like any other).
                () = tokio::time::sleep_until(engine_due.unwrap_or_else(tokio::time::Instant::now)),
                    if engine_due.is_some() =>
                {
                    last_engine_wake = Instant::now();
                    self.on_tick(monotonic_ns());
                }
                sig = self.signals.recv() => match sig {
                    ServiceSignal::Reload => self.reload().await,
                    ServiceSignal::Terminate => break,
                },
            }
        }
        self.stop().await;
    }

    /// When the engine would finalise an exposure without new input
    /// ([`Pipeline::poll_timeout`], host monotonic ns) as a timer instant, no sooner than
    /// [`MIN_ENGINE_WAKE`] after the last such wake-up; `None` when nothing waits (the
    /// [`TICK_PERIOD`] timer still runs).
    fn engine_wake(&self, last: Instant) -> Option<tokio::time::Instant> {
        let due_ns = self.fusion.pipeline().poll_timeout()?;
        let in_ns = u64::try_from(due_ns.ns().saturating_sub(monotonic_ns())).unwrap_or(0);
        let at = (Instant::now() + Duration::from_nanos(in_ns)).max(last + MIN_ENGINE_WAKE);
        Some(at.into())
    }

    fn on_device(&mut self, msg: DeviceMsg) {
        if self.devices.generation(&msg.id) != Some(msg.generation) {
            return; // from a closed (reopened) instance
        }
        let name = msg.id.clone();
        let ev = match msg.event {
            DeviceEvent::Serial(SerialEvent::Data(chunk)) => {
                self.health.device(&name).events += 1;
                let kind = if msg.id == DeviceId::Pos {
                    self.pos_raw(&chunk.bytes);
                    EventKind::PosBytes(chunk.bytes)
                } else if msg.id == DeviceId::Camera {
                    EventKind::CameraBytes(chunk.bytes)
                } else {
                    self.gnss_out(&chunk.bytes, chunk.rx_mono_ns);
                    EventKind::GnssBytes(chunk.bytes)
                };
                Event { host_ns: HostNs(chunk.rx_mono_ns), kind }
            }
            DeviceEvent::Serial(SerialEvent::Connected { device }) => {
                tracing::info!("{name}: open ({})", device.display());
                self.device_up(&name, true);
                return;
            }
            DeviceEvent::Serial(SerialEvent::Reconnected { device, outage_ns, .. }) => {
                tracing::warn!(
                    "{name}: back after {:.1} s ({})",
                    outage_ns as f64 * 1e-9,
                    device.display()
                );
                self.device_up(&name, true);
                return;
            }
            DeviceEvent::Serial(SerialEvent::Disconnected { reason, .. }) => {
                tracing::warn!("{name}: lost: {reason:?}");
                let d = self.health.device(&name);
                d.up = false;
                d.errors += 1;
                d.last_error = Some(format!("{reason:?}"));
                return;
            }
            DeviceEvent::Serial(SerialEvent::CommandWritten { len, .. }) => {
                tracing::debug!("{name}: start-up command written ({len} bytes)");
                return;
            }
            DeviceEvent::Can(CanEvent::Frame(r)) => {
                let wire_ns = r.wire_mono_ns();
                let is_sync = !r.frame.is_extended() && r.frame.id() == u32::from(SYNC_COB_ID);
                let period = self.sync_period_ns();
                let d = self.health.device(&name);
                d.events += 1;
                d.latency.add(monotonic_ns() - wire_ns);
                if is_sync {
                    on_sync(d, period, wire_ns);
                }
                // On the wire, not when this loop got to it (a loaded host reads late).
                Event { host_ns: HostNs(wire_ns), kind: EventKind::Can(r.frame) }
            }
            DeviceEvent::Can(CanEvent::SyncSent { counter, sample_mono_ns, .. }) => {
                let period = self.sync_period_ns();
                on_sync(self.health.device(&name), period, sample_mono_ns);
                // Our own SYNC, at its sample instant: encoder TPDOs answering it get that time.
                let data: Vec<u8> = counter.into_iter().collect();
                match CanFrame::standard(0x080, &data) {
                    Ok(f) => Event { host_ns: HostNs(sample_mono_ns), kind: EventKind::Can(f) },
                    Err(_) => return,
                }
            }
            DeviceEvent::Can(CanEvent::Up { name: n }) => {
                tracing::info!("{name}: up ({n})");
                self.device_up(&name, true);
                return;
            }
            DeviceEvent::Can(CanEvent::Recovered { outage_ns, .. }) => {
                tracing::warn!("{name}: recovered after {:.1} s", outage_ns as f64 * 1e-9);
                self.device_up(&name, true);
                return;
            }
            DeviceEvent::Can(CanEvent::Down { reason, .. }) => {
                tracing::warn!("{name}: down: {reason:?}");
                let d = self.health.device(&name);
                d.up = false;
                d.errors += 1;
                return;
            }
            DeviceEvent::Can(CanEvent::BusError { info, .. }) => {
                tracing::debug!("{name}: bus error {info:?}");
                self.health.device(&name).errors += 1;
                return;
            }
            DeviceEvent::Can(CanEvent::ClockStep(s)) => {
                tracing::warn!("{name}: CLOCK_REALTIME stepped by {} ns", s.step_ns());
                return;
            }
            DeviceEvent::CameraWrite { bytes, issued_mono_ns, written_mono_ns } => Event {
                host_ns: HostNs(issued_mono_ns),
                kind: EventKind::CameraWrite { bytes, written_host_ns: written_mono_ns },
            },
            DeviceEvent::PollSkipped => {
                self.camera_polls_skipped += 1;
                return;
            }
            DeviceEvent::Opened => {
                tracing::info!("{name}: open");
                self.device_up(&name, true);
                return;
            }
            DeviceEvent::Failed(e) => {
                tracing::error!("{name}: {e}");
                let d = self.health.device(&name);
                d.up = false;
                d.errors += 1;
                d.last_error = Some(e);
                self.pending.remove(&name);
                return;
            }
            DeviceEvent::Pulse(p) => {
                self.health.device(&name).events += 1;
                let role = self.pulse_role(&msg.id);
                if role == Some(InputRole::HostStrobe) {
                    self.health.device(&name).useful_at(p.time_ns);
                    self.push(&Event { host_ns: HostNs(p.time_ns), kind: EventKind::Strobe });
                    return;
                }
                if p.kind != PulseKind::Pps || role != Some(InputRole::HostPps) {
                    self.health.device(&name).errors += 1;
                    return;
                }
                self.health.device(&name).useful_at(p.time_ns);
                let at = HostInstant::now();
                let ev = Event { host_ns: HostNs(p.time_ns), kind: EventKind::Pps };
                self.push(&ev);
                let leap = self.leap();
                if let Some(m) =
                    pps(&name.to_string(), self.fusion.pipeline().engine(), p.time_ns, at, leap)
                {
                    self.hub.publish(&m);
                }
                return;
            }
        };
        let can_before = self.fusion.pipeline().can_stats();
        let zoom_before = self.fusion.pipeline().visca_stats().map_or(0, |v| v.zoom_samples);
        self.push(&ev);
        if let EventKind::CameraBytes(_) = ev.kind {
            let now = self.fusion.pipeline().visca_stats().map_or(0, |v| v.zoom_samples);
            let d = self.health.device(&name);
            for _ in zoom_before..now {
                d.useful_at(ev.host_ns.ns());
            }
        }
        if let EventKind::Can(_) = ev.kind {
            let a = self.fusion.pipeline().can_stats();
            let b = can_before;
            let d = self.health.device(&name);
            let t = ev.host_ns.ns();
            for (part, (now, was)) in [
                (AZIMUTH_PART, (a.positions_by_axis[0], b.positions_by_axis[0])),
                (ELEVATION_PART, (a.positions_by_axis[1], b.positions_by_axis[1])),
                (TRIGGER_PART, (a.trigger_reports, b.trigger_reports)),
            ] {
                if now > was {
                    d.useful_at(t);
                    d.part_at(part, t);
                }
            }
        }
    }

    /// POS bytes to `raw` watchers: verbatim (`raw` = 2) and hex-dumped per frame (`raw` = 1).
    fn pos_raw(&mut self, bytes: &[u8]) {
        let dev = self.config.devices.pos.path.display().to_string();
        self.hub.publish_raw(&dev, RawKind::Binary, bytes);
        if !self.hub.wants_raw(&dev, RawKind::Packet) {
            self.pos_hex = None;
            return;
        }
        let f = self.pos_hex.get_or_insert_with(protocols::novatel::framer::Framer::new);
        f.feed(bytes);
        while let Some(ev) = f.poll_ref() {
            if let protocols::novatel::framer::EventRef::Frame(fr) = ev {
                self.hub.publish_raw(&dev, RawKind::Packet, hexdump_line(fr.bytes()).as_bytes());
            }
        }
    }

    /// GNSS bytes: sentences to `nmea`/`raw` watchers, TPV and SKY per fix cycle.
    fn gnss_out(&mut self, bytes: &[u8], rx_mono_ns: i64) {
        let mut out = Vec::new();
        let leap = self.leap();
        let before = self.gnss_reports.counts();
        self.gnss_reports.on_bytes(bytes, leap, &mut out);
        let after = self.gnss_reports.counts();
        let d = self.health.device(&DeviceId::Gnss);
        for _ in before.valid..after.valid {
            d.useful_at(rx_mono_ns);
        }
        d.errors += after.errors - before.errors;
        let dev = gnss_device(&self.config);
        for o in out {
            match o {
                GnssOut::Sentence(s) => {
                    self.hub.publish_raw(&dev, RawKind::Sentence, s.as_bytes());
                }
                GnssOut::Report(m) => {
                    self.hub.publish(&m);
                }
            }
        }
    }

    fn pulse_role(&self, id: &DeviceId) -> Option<InputRole> {
        match id {
            DeviceId::Pps(p) => {
                self.config.devices.pps.iter().find(|x| &x.path == p).map(|x| x.role)
            }
            DeviceId::Gpio(c, l) => self
                .config
                .devices
                .gpio
                .iter()
                .find(|x| &x.chip == c && x.line == *l)
                .map(|x| x.role),
            _ => None,
        }
    }

    /// The gimbal bus's nominal SYNC period: the GPS-locked producer's (`[clock.sync_grid]`)
    /// or podd's own (`devices.can.sync_period_ns`); `None` when neither is configured.
    fn sync_period_ns(&self) -> Option<i64> {
        let own = self.config.devices.can.as_ref().map_or(0, |c| c.sync_period_ns);
        self.config
            .clock
            .sync_grid
            .map(|g| g.period_ns)
            .or_else(|| (own != 0).then(|| i64::try_from(own).unwrap_or(i64::MAX)))
    }

    /// HEALTH `devices[].camera` at host time `now` (`[devices.camera]` with a lens table).
    fn camera_health(&self, now: i64) -> Option<crate::service::gpsd_json::CameraHealth> {
        self.config.devices.camera.as_ref()?;
        let p = self.fusion.pipeline();
        let v = p.visca_stats()?;
        let latest = p.latest_zoom();
        let focus = p.latest_focus();
        let f_px = latest.and_then(|(_, f)| f);
        let pitch_mm = self.config.camera.pixel_pitch_um.map(|u| u * 1e-3);
        Some(crate::service::gpsd_json::CameraHealth {
            zoom_position: latest.map(|(s, _)| s.position),
            focal_length_px: f_px.map(|f| (f * 10.0).round() / 10.0),
            focal_length_mm: f_px.zip(pitch_mm).map(|(f, p)| (f * p * 1e3).round() / 1e3),
            sample_age_ms: latest.map(|(s, _)| ((now - s.host_ns()) as f64 * 1e-5).round() / 10.0),
            focus_position: focus.map(|s| s.position),
            focus_age_ms: focus.map(|s| ((now - s.host_ns()) as f64 * 1e-5).round() / 10.0),
            inquiries: v.inquiries,
            replies: v.zoom_samples,
            focus_replies: v.focus_samples,
            errors: v.errors + v.bad_answers + v.unpaired_answers,
            timeouts: v.inquiries_lost,
            polls_skipped: self.camera_polls_skipped,
        })
    }

    fn device_up(&mut self, id: &DeviceId, up: bool) {
        self.health.device(id).up = up;
        self.pending.remove(id);
    }

    fn push(&mut self, ev: &Event) {
        let (out, err) = self.fusion.push(ev);
        if let Some(e) = err {
            self.record_error(e);
        }
        self.send_klv();
        self.publish(&out);
    }

    /// The KLV packets of the fusion's last step to `[outputs.klv]`.
    fn send_klv(&mut self) {
        for p in self.fusion.klv_packets() {
            self.klv.send(p);
        }
    }

    fn record_error(&mut self, e: RecordError) {
        self.record_errors += 1;
        if self.record_errors.is_power_of_two() {
            tracing::error!("recording ({} errors): {e}", self.record_errors);
        }
    }

    fn publish(&mut self, out: &[Output]) {
        let leap = self.leap();
        let mut msgs = Vec::new();
        let mut eo_frames = Vec::new();
        let pos_dev = self.config.devices.pos.path.display().to_string();
        let nmea = self.hub.wants_raw(&pos_dev, RawKind::PseudoNmea);
        let geoid = self.gnss_reports.geoid_sep_m();
        let mut pos_out = PosOut::default();
        for o in out {
            match o {
                Output::Decoded(d) => {
                    let now = monotonic_ns();
                    let pos = self.health.device(&DeviceId::Pos);
                    pos.useful_at(d.start_host_ns);
                    // The log's age when podd used it: its own GPS time against the host clock.
                    if let Some(t) = self.fusion.pipeline().engine().host_to_gps(HostNs(now)) {
                        pos.latency.add(t.gps_ns.ns() - d.log.stamp_gps_ns());
                    }
                    self.pos_pub.on_log(d, leap, geoid, nmea, &mut pos_out);
                    msgs.append(&mut pos_out.messages);
                    for l in pos_out.sentences.drain(..) {
                        self.hub.publish_raw(&pos_dev, RawKind::PseudoNmea, l.as_bytes());
                    }
                }
                Output::Eo(eo) => {
                    self.last_eo_at = Some(Instant::now());
                    self.health.on_eo(eo, monotonic_ns());
                    self.locate.lock().unwrap_or_else(|p| p.into_inner()).store.push(**eo);
                    msgs.push(Message::Eo(Box::new(Eo::from_eo(POD_DEVICE, eo, leap))));
                    eo_frames.push(eo.exposure.frame);
                }
            }
        }
        for m in &msgs {
            self.hub.publish(m);
        }
        for f in eo_frames {
            self.resolve_pending_detections(f);
        }
    }

    /// An EO of `frame` came: the held detections of that frame are located now (recorded with
    /// the store's `eo_seq` now, so a replay finds the same EO); those of older frames will get
    /// none (a missed exposure) and are refused; newer ones keep waiting, at most
    /// [`super::locate::PENDING_DETECTION_NS`].
    fn resolve_pending_detections(&mut self, frame: u64) {
        let now = monotonic_ns();
        let mut keep = std::collections::VecDeque::new();
        let mut ready = Vec::new();
        for d in self.pending_detections.drain(..) {
            let f = d.record.detection.frame;
            if f > frame && now - d.host_ns <= super::locate::PENDING_DETECTION_NS {
                keep.push_back(d);
            } else {
                ready.push(d);
            }
        }
        self.pending_detections = keep;
        for mut d in ready {
            {
                let s = self.locate.lock().unwrap_or_else(|p| p.into_inner());
                d.record.eo_seq = s.store.received();
                d.located = s.store.find(d.record.detection.frame).and_then(|eo| {
                    podd_core::track::locate_detection(
                        &s.camera,
                        &*s.surface,
                        eo,
                        &d.record.detection,
                    )
                    .ok()
                });
            }
            d.record.located = d.located.is_some();
            d.pending = false;
            self.on_detected(d);
        }
    }

    fn on_located(&mut self, l: Located) {
        // The request only (34 bytes): its TARGET follows from it and the recorded EOs.
        if let Some(r) = self.fusion.recorder()
            && let Err(e) = r.write_locate(l.host_ns, &l.record)
        {
            self.record_error(e);
        }
        // The TARGET went to its requester only (the server answers it): one client's
        // requests are not every watcher's stream.
    }

    /// A detection taken: the tracker, `/detect` and `/track`, `TRACK` to the watchers.
    fn on_detected(&mut self, d: Detected) {
        if d.pending {
            // Bounded: a detector far ahead of the EOs (or of a stalled pipeline) loses its
            // oldest held detections, which are then refused like any without an EO.
            if self.pending_detections.len() >= 4096
                && let Some(mut old) = self.pending_detections.pop_front()
            {
                old.pending = false;
                self.on_detected(old);
            }
            self.pending_detections.push_back(d);
            return;
        }
        let reports = match &d.located {
            Some(l) => self.tracker.process(l).unwrap_or_else(|e| {
                tracing::debug!("detection of frame {} not tracked: {e}", d.record.detection.frame);
                Vec::new()
            }),
            None => Vec::new(),
        };
        if let Some(r) = self.fusion.recorder() {
            let res = r
                .write_detect(d.host_ns, &d.record)
                .and_then(|()| reports.iter().try_for_each(|t| r.write_track(d.host_ns, t)));
            if let Err(e) = res {
                self.record_error(e);
            }
        }
        self.fusion.on_tracks(&reports);
        for t in reports {
            self.hub.publish(&Message::Track(t));
        }
    }

    fn on_tick(&mut self, now: i64) {
        let (out, err) = self.fusion.tick(now);
        if let Some(e) = err {
            self.record_error(e);
        }
        self.send_klv();
        self.klv.flush();
        self.publish(&out);
        if let Err(e) = self.notifier.watchdog_due(Instant::now()) {
            tracing::debug!("watchdog notify: {e}");
        }
        if !self.ready && (self.pending.is_empty() || self.started.elapsed() >= READY_DEADLINE) {
            self.ready = true;
            if !self.pending.is_empty() {
                tracing::warn!("ready without {:?}", self.pending);
            }
            let status = format!("ready: {}", self.config.summary());
            if let Err(e) = self.notifier.ready(&status) {
                tracing::warn!("sd_notify READY: {e}");
            }
            tracing::info!("ready");
        }
    }

    fn report(&mut self, now: i64) {
        self.health.update_rates(now);
        let at = HostInstant::now();
        let leap = self.leap();
        let engine = self.fusion.pipeline().engine();
        let mut extra = BTreeMap::new();
        let fs = self.fusion.pipeline().framer_stats();
        extra.insert(
            DeviceId::Pos,
            fs.crc_failures + self.fusion.pipeline().stats().pos_decode_errors,
        );
        let h = self.health.report(
            engine,
            now,
            self.hub.client_count() as u64,
            self.hub.dropped_total(),
            &extra,
            |id| device_path(&self.config, id),
        );
        let mut h = h;
        if self.record_errors > 0 {
            h.status.push_str(&format!(", RECORDING ERRORS {}", self.record_errors));
        }
        if let Some(r) = self.fusion.recorder_ref() {
            use crate::record::writer::RecorderState;
            let st = r.stats();
            let (state, reason) = match r.state() {
                RecorderState::Recording => ("recording", None),
                RecorderState::Suspended { reason, .. } => ("suspended", Some(reason)),
                RecorderState::Finished => ("finished", None),
            };
            let rh = crate::service::gpsd_json::RecordingHealth {
                state: state.into(),
                file: r.current_path().map(|p| p.display().to_string()),
                reason,
                suspensions: st.suspensions,
                resumes: st.resumes,
                lost_messages: st.lost_messages,
            };
            if state == "suspended" {
                h.status.push_str(&format!(
                    ", RECORDING SUSPENDED ({} messages lost)",
                    rh.lost_messages
                ));
            } else if rh.lost_messages > 0 {
                h.status
                    .push_str(&format!(", recording resumed ({} messages lost)", rh.lost_messages));
            }
            h.recording = Some(rh);
        }
        let camera_name = DeviceId::Camera.to_string();
        if let Some(c) = self.camera_health(now)
            && let Some(d) = h.devices.iter_mut().find(|d| d.name == camera_name)
        {
            d.camera = Some(c);
        }
        h.klv = self.klv.health();
        if let Some(k) = &h.klv {
            h.status.push_str(&format!(", klv {} sent {} dropped", k.sent, k.dropped));
        }
        let status = h.status.clone();
        let clock = clock_report(engine, at.mono_ns, at.unix_ns, self.leap_state());
        let toff_msg = toff(&self.config.devices.pos.path.display().to_string(), engine, at, leap);
        let sample = chrony_sample(engine, at, leap);
        let health = Message::Health(h);
        // Recorded as sent, so a recording tells what the daemon said of its devices.
        if let Some(Err(e)) = self.fusion.recorder().map(|r| r.write_health(now, &health)) {
            self.record_error(e);
        }
        self.hub.publish(&health);
        self.hub.publish(&Message::Clock(clock));
        if let Some(m) = toff_msg {
            self.hub.publish(&m);
        }
        if let (Some(c), Some(s)) = (self.chrony.as_mut(), sample)
            && let Err(e) = c.send(&s)
            && c.failed().is_power_of_two()
        {
            tracing::warn!("chrony sample ({} failed): {e}", c.failed());
        }
        if self.ready {
            let _ = self.notifier.status(&status);
        }
        self.prune_recordings();
    }

    /// `recording.keep_bytes` / `keep_age_s`: delete the oldest `podd-*.mcap`, whole
    /// recordings at a time (see [`crate::record::retention`]).
    fn prune_recordings(&mut self) {
        use crate::record::retention::{FileInfo, Limits};
        let r = &self.config.recording;
        let limits = Limits { keep_bytes: r.keep_bytes, keep_age_s: r.keep_age_s };
        if !r.enabled || limits == Limits::default() {
            return;
        }
        let current = self.fusion.recorder().and_then(|x| x.current_path().map(Path::to_path_buf));
        let Ok(rd) = std::fs::read_dir(&r.dir) else { return };
        let unix_s = |t: std::time::SystemTime| {
            t.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs() as i64)
        };
        let files: Vec<FileInfo> = rd
            .filter_map(|e| e.ok())
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.ends_with(".mcap") && name.starts_with("podd-")
            })
            .filter_map(|e| {
                let m = e.metadata().ok()?;
                Some(FileInfo {
                    path: e.path(),
                    bytes: m.len(),
                    modified_unix_s: unix_s(m.modified().ok()?),
                })
            })
            .collect();
        let now = unix_s(std::time::SystemTime::now());
        let plan = crate::record::retention::plan(&files, limits, now, current.as_deref());
        for f in &plan.delete {
            match std::fs::remove_file(f) {
                Ok(()) => tracing::info!("removed old recording {}", f.display()),
                Err(e) => tracing::warn!("removing {}: {e}", f.display()),
            }
        }
        // Warn once per doubling: the overshoot grows with the running recording.
        if plan.over_by_bytes > 0
            && (self.retention_over_by == 0 || plan.over_by_bytes >= 2 * self.retention_over_by)
        {
            tracing::warn!(
                "recording.keep_bytes = {}: {} bytes over, kept because they belong to the \
                 recording being written (its files replay only together)",
                r.keep_bytes,
                plan.over_by_bytes
            );
            self.retention_over_by = plan.over_by_bytes;
        }
        if plan.over_by_bytes == 0 {
            self.retention_over_by = 0;
        }
    }

    async fn reload(&mut self) {
        let _ = self.notifier.reloading();
        match config::reload(&self.path, &self.config) {
            Err(e) => tracing::error!("reload failed, keeping the running configuration: {e}"),
            Ok((new, diff)) => {
                let text = std::fs::read_to_string(&self.path).unwrap_or_default();
                tracing::info!(
                    "reload: devices {:?}, engine {}, outputs {}, recording {}",
                    diff.devices.iter().map(ToString::to_string).collect::<Vec<_>>(),
                    diff.engine,
                    diff.outputs,
                    diff.recording
                );
                if let Err(e) = self.apply(new, text, &diff).await {
                    tracing::error!("reload: {e}");
                }
            }
        }
        let _ = self.notifier.ready(&format!("reloaded: {}", self.config.summary()));
    }

    async fn apply(
        &mut self,
        new: Config,
        text: String,
        diff: &config::ConfigDiff,
    ) -> Result<(), RuntimeError> {
        // The client sockets first: a new endpoint that cannot be bound keeps the running
        // `[outputs]` whole (old listeners, clients connected) and the rest of the reload goes on.
        let (mut new, mut reverted) = (new, None);
        if diff.outputs
            && let Some(s) = self.server.as_mut()
            && let Err(e) = s.reconfigure(&server_config(&new)).await
        {
            tracing::error!("reload: {e}; keeping the running [outputs] and its clients");
            new.outputs = self.config.outputs.clone();
            reverted = Some(config::diff(&self.config, &new));
        }
        let diff = reverted.as_ref().unwrap_or(diff);
        if diff.engine || diff.recording {
            let fresh = Fusion::build(&new, &text)?;
            let pod = crate::service::pipeline_config::from_config(&new)?;
            self.settle_between_exposures().await;
            let last = self.fusion.finish();
            self.send_klv();
            self.publish(&last);
            let mark = self.fusion.pipeline().engine().last_frame();
            self.fusion = fresh;
            if let Some(mark) = mark.or(self.frames_after) {
                self.fusion.resume_frames_after(mark);
                self.frames_after = Some(mark);
            }
            let state = LocateState::new(pod.camera, &new.target)?;
            *self.locate.lock().unwrap_or_else(|p| p.into_inner()) = state;
            // A new recording replays with a fresh tracker: so does the live one.
            self.tracker = podd_core::track::Tracker::new(new.track.clone());
        } else if new.track != self.config.track {
            self.tracker = podd_core::track::Tracker::new(new.track.clone());
            self.fusion.clear_tracks();
        }
        if new.inputs != self.config.inputs {
            if let Some(t) = self.udp_detections.take() {
                t.abort();
            }
            match super::detections::start(&new, self.locator.clone()).await {
                Ok(t) => self.udp_detections = t,
                Err(e) => tracing::error!("reload: {e}; no detections over UDP"),
            }
        }
        // Close every changed device and await its tasks (its port released) before reopening.
        for id in &diff.devices {
            self.devices.close(id);
        }
        for task in self.devices.finish_closing(SHUTDOWN_WAIT).await {
            tracing::warn!("reload: {task} did not finish within {SHUTDOWN_WAIT:?}");
        }
        for id in &diff.devices {
            if configured(&new).contains(id) {
                tracing::info!("reopening device {id}");
                self.devices.open(id, &new);
                self.health.device(id).opens += 1;
                expect_can_parts(&mut self.health, &new);
            } else {
                self.health.devices.remove(id);
            }
        }
        if diff.outputs {
            self.hub.set_client_queue(new.outputs.client_queue);
            self.hub.set_limits(client_limits(&new, self.fd_limit));
            self.hub.set_devices(gpsd_devices(&new));
            self.chrony = new.outputs.chrony_sock.as_deref().map(ChronySock::new);
            if new.outputs.klv != self.config.outputs.klv {
                match KlvSender::open(&new.outputs.klv) {
                    Ok(k) => self.klv = k,
                    Err(e) => tracing::error!("reload: {e}; keeping the previous KLV output"),
                }
                self.fusion.want_klv(&new)?;
            }
            self.pos_pub = PosPublisher::new(
                &new.devices.pos.path.display().to_string(),
                new.outputs.tpv_rate_hz,
                new.engine.pos_sigma_max_age_ns,
            );
        } else {
            self.hub.set_devices(gpsd_devices(&new));
        }
        if gnss_device(&new) != gnss_device(&self.config) {
            self.gnss_reports = GnssReports::new(&gnss_device(&new), host_year());
        }
        self.config = new;
        self.text = text;
        Ok(())
    }

    /// Before a reload replaces the pipeline: feeds the running one device data until it
    /// stands between two exposures — nothing waiting, and an EO given out since the reload
    /// began (or none for two frame periods: no camera running) — so the old pipeline fuses
    /// every exposure it numbered with its data on both sides, and the new one starts ~a
    /// frame period before its first exposure with the POS and encoder samples around it.
    /// At most [`settle_bound`] (then the old pipeline's finish fuses what still waits,
    /// flagged as it must be).
    async fn settle_between_exposures(&mut self) {
        let opts = &self.config.engine;
        let period_ns = opts.exposure.frame_period_ns.max(1);
        let bound = settle_bound(period_ns, opts.max_wait_ns);
        let quiet = Duration::from_nanos(2 * period_ns.unsigned_abs());
        let (t0, eos0) = (Instant::now(), self.fusion.pipeline().stats().eos);
        let poll = Duration::from_millis(5);
        loop {
            let p = self.fusion.pipeline();
            let eo_since = p.stats().eos > eos0;
            let no_camera = self.last_eo_at.is_none_or(|t| t.elapsed() >= quiet);
            if p.waiting() == 0 && (eo_since || no_camera) {
                return;
            }
            if t0.elapsed() >= bound {
                tracing::debug!("reload: {} exposures still waiting after {bound:?}", p.waiting());
                return;
            }
            tokio::select! {
                Some(msg) = self.dev_rx.recv() => self.on_device(msg),
                () = tokio::time::sleep(poll) => self.on_tick(monotonic_ns()),
            }
        }
    }

    async fn stop(&mut self) {
        tracing::info!("stopping");
        let _ = self.notifier.stopping();
        self.devices.close_all();
        for task in self.devices.finish_closing(SHUTDOWN_WAIT).await {
            tracing::warn!("stopping: {task} did not finish within {SHUTDOWN_WAIT:?}");
        }
        if let Some(t) = self.udp_detections.take() {
            t.abort();
        }
        let last = self.fusion.finish();
        self.send_klv();
        self.klv.flush();
        self.publish(&last);
        if let Some(s) = self.server.take() {
            for task in s.shutdown(SHUTDOWN_WAIT).await {
                tracing::warn!("stopping: {task} did not finish within {SHUTDOWN_WAIT:?}");
            }
        }
        tracing::info!("stopped");
    }
}

/// The longest a reload waits for the running pipeline to stand between two exposures
/// ([`Daemon::settle_between_exposures`]): two frame periods (the next exposure, and its data)
/// plus the engine's `max_wait_ns` (how long an exposure may wait for late data), at most 1 s.
fn settle_bound(frame_period_ns: i64, max_wait_ns: i64) -> Duration {
    let ns = frame_period_ns.saturating_mul(2).saturating_add(max_wait_ns);
    Duration::from_nanos(ns.clamp(0, 1_000_000_000) as u64)
}

/// The gimbal-bus parts HEALTH checks one by one (each must deliver, or `can` is down).
const AZIMUTH_PART: &str = "azimuth encoder";
/// See [`AZIMUTH_PART`].
const ELEVATION_PART: &str = "elevation encoder";
/// See [`AZIMUTH_PART`].
const TRIGGER_PART: &str = "trigger board";

/// Registers the parts of the `can` device a configuration expects: both encoders when a
/// gimbal is present (silent beyond 1 s: they answer every SYNC), the trigger board when the
/// profile has one (2.5 s: at least its 1 Hz PPS report).
fn expect_can_parts(health: &mut HealthTracker, config: &Config) {
    // The zoom camera answers each poll: five poll periods of silence (1 s at least) is down.
    if let Some(c) = &config.devices.camera {
        let five_polls_ns = (5.0e9 / c.poll_hz).round() as i64;
        health.device(&DeviceId::Camera).stale_after_ns = five_polls_ns.max(1_000_000_000);
    }
    let Some(can) = &config.devices.can else { return };
    let d = health.device(&DeviceId::Can);
    d.parts.clear();
    let mut expect = |name: &'static str, stale_after_ns: i64| {
        d.parts.insert(name, crate::runtime::health::Part { last_ns: None, stale_after_ns });
    };
    if config.engine.gimbal_present {
        expect(AZIMUTH_PART, 1_000_000_000);
        expect(ELEVATION_PART, 1_000_000_000);
    }
    if can.profile.trigger_board {
        expect(TRIGGER_PART, 2_500_000_000);
    }
}

/// A SYNC on the gimbal bus at host time `wire_ns`, for the device's SYNC monitor (made, or
/// remade after a reload changed the period, when a period is configured).
fn on_sync(d: &mut DeviceCounters, period_ns: Option<i64>, wire_ns: i64) {
    let Some(p) = period_ns else {
        d.sync = None;
        return;
    };
    if d.sync.as_ref().is_none_or(|m| m.period_ns() != p) {
        d.sync = Some(SyncMonitor::new(p));
    }
    if let Some(m) = &mut d.sync {
        m.on_sync(wire_ns);
    }
}
