//! Opening the configured devices through the drivers and forwarding their events, tagged with
//! the device and an open generation, into the daemon loop's one channel.
//!
//! Each device is a driver task (`drivers::serial::spawn_serial`, `drivers::can::spawn_can`, a
//! PPS thread or a GPIO reader) plus a forwarding task. Reopening a device (SIGHUP with changed
//! settings) shuts both down and starts new ones with a new generation; events of the old
//! generation still in the channel are dropped by the loop.
//!
//! The zoom camera (`[devices.camera]`) is polled: its forwarding task queues the zoom
//! position inquiry at `poll_hz` while the link is up. On a serial line the driver writes it
//! and stamps the write (`SerialEvent::CommandWritten`'s `issued_mono_ns` before the write is
//! issued, `written_mono_ns` after it returned) and the reply's read
//! (`SerialChunk::rx_mono_ns`), reconnecting like the other serial devices; over IP ([`camera_udp`]) the datagram's send and receive are stamped
//! the same way and only the VISCA payload goes on. Both become [`DeviceEvent::CameraWrite`]
//! and [`DeviceEvent::Serial`] data, which the loop turns into the pipeline's `CameraWrite`
//! and `CameraBytes` events: the same input an emit folder's VISCA conversation gives.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use drivers::can::{CanConfig, CanEvent, CanHandle, SyncConfig, TransportConfig, spawn_can};
use drivers::clock::SharedOffset;
use drivers::pulse::{GpioInput, PpsDevice, PulseInput};
use drivers::serial::{SerialConfig, SerialEvent, SerialHandle, spawn_serial};
use protocols::pulse::{PulseEvent, PulseKind};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::service::config::{CanTransport, Config, DeviceId, InputRole};

/// What a device reported.
#[derive(Debug)]
pub enum DeviceEvent {
    /// A serial port event (POS or GNSS).
    Serial(SerialEvent),
    /// A CAN bus event.
    Can(CanEvent),
    /// A PPS or GPIO edge (already filtered to the configured edge).
    Pulse(PulseEvent),
    /// A PPS/GPIO input opened.
    Opened,
    /// The device could not be opened or failed for good.
    Failed(String),
    /// Bytes written to the zoom camera (an inquiry), stamped when the write was issued.
    CameraWrite {
        /// The VISCA packet (without the VISCA-over-IP header).
        bytes: Vec<u8>,
        /// `CLOCK_MONOTONIC` right before the write, ns.
        issued_mono_ns: i64,
        /// `CLOCK_MONOTONIC` right after the write returned, ns.
        written_mono_ns: i64,
    },
    /// A camera inquiry could not be queued (the link down or its queue full): that poll
    /// was skipped.
    PollSkipped,
}

/// One event from one device.
#[derive(Debug)]
pub struct DeviceMsg {
    /// Which device.
    pub id: DeviceId,
    /// The open generation it came from.
    pub generation: u64,
    /// What happened.
    pub event: DeviceEvent,
}

enum Driver {
    Serial(SerialHandle),
    Can(CanHandle),
    None,
}

struct Running {
    generation: u64,
    driver: Driver,
    /// Ends the forwarding task (dropping it does too).
    stop: tokio::sync::oneshot::Sender<()>,
    forward: JoinHandle<()>,
}

/// Runs `fut` until it ends or `stop` fires (or its sender is dropped).
fn spawn_stoppable(
    stop: tokio::sync::oneshot::Receiver<()>,
    fut: impl std::future::Future<Output = ()> + Send + 'static,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        tokio::select! {
            _ = stop => {}
            () = fut => {}
        }
    })
}

/// The open devices.
pub struct DeviceSet {
    tx: mpsc::Sender<DeviceMsg>,
    running: BTreeMap<DeviceId, Running>,
    /// Tasks of closed devices told to end and not yet awaited ([`DeviceSet::finish_closing`]).
    closing: Vec<(String, JoinHandle<()>)>,
    next_generation: u64,
    offset: SharedOffset,
}

/// Every device a configuration names.
pub fn configured(c: &Config) -> Vec<DeviceId> {
    let d = &c.devices;
    let mut v = vec![DeviceId::Pos];
    if d.gnss.is_some() {
        v.push(DeviceId::Gnss);
    }
    if d.can.is_some() {
        v.push(DeviceId::Can);
    }
    if d.camera.is_some() {
        v.push(DeviceId::Camera);
    }
    v.extend(d.pps.iter().map(|p| DeviceId::Pps(p.path.clone())));
    v.extend(d.gpio.iter().map(|g| DeviceId::Gpio(g.chip.clone(), g.line)));
    v
}

/// `/dev/gpiochipN` → N.
fn gpiochip_index(chip: &Path) -> Option<u16> {
    chip.file_name()?.to_str()?.strip_prefix("gpiochip")?.parse().ok()
}

fn pulse_kind(role: InputRole) -> PulseKind {
    match role {
        InputRole::HostPps => PulseKind::Pps,
        InputRole::HostStrobe => PulseKind::Exposure,
    }
}

impl DeviceSet {
    /// An empty set whose devices report to `tx`.
    pub fn new(tx: mpsc::Sender<DeviceMsg>, offset: SharedOffset) -> Self {
        Self { tx, running: BTreeMap::new(), closing: Vec::new(), next_generation: 1, offset }
    }

    /// The generation `id` currently runs as, if open.
    pub fn generation(&self, id: &DeviceId) -> Option<u64> {
        self.running.get(id).map(|r| r.generation)
    }

    /// Opens `id` as `config` describes it (closing it first if open). A device the
    /// configuration does not name is only closed.
    pub fn open(&mut self, id: &DeviceId, config: &Config) {
        self.close(id);
        let generation = self.next_generation;
        self.next_generation += 1;
        let d = &config.devices;
        let (stop, stop_rx) = tokio::sync::oneshot::channel();
        let tx = self.tx.clone();
        let id2 = id.clone();
        let send = move |event| {
            let tx = tx.clone();
            let id = id2.clone();
            async move { tx.send(DeviceMsg { id, generation, event }).await.is_ok() }
        };
        let (driver, forward) = match id {
            DeviceId::Pos | DeviceId::Gnss => {
                let (path, baud, fr, cmds) = match id {
                    DeviceId::Pos => {
                        (&d.pos.path, d.pos.baud, d.pos.framing, d.pos.startup_commands.as_slice())
                    }
                    _ => match &d.gnss {
                        Some(g) => (&g.path, g.baud, g.framing, &[][..]),
                        None => return,
                    },
                };
                let mut sc = SerialConfig::new(path, baud);
                sc.framing = fr.line();
                sc.init_commands = cmds.iter().map(|c| format!("{c}\r\n").into_bytes()).collect();
                let (stx, mut srx) = mpsc::channel(1024);
                let handle = spawn_serial(sc, stx);
                let fwd = spawn_stoppable(stop_rx, async move {
                    while let Some(ev) = srx.recv().await {
                        if !send(DeviceEvent::Serial(ev)).await {
                            break;
                        }
                    }
                });
                (Driver::Serial(handle), fwd)
            }
            DeviceId::Camera => {
                let Some(c) = &d.camera else { return };
                let period = Duration::from_secs_f64(1.0 / c.poll_hz);
                let inquiry = c.inquiry();
                let inquiries = c.inquiries();
                match (&c.path, &c.udp) {
                    (Some(path), _) => {
                        let mut sc = SerialConfig::new(path, c.baud);
                        sc.framing = c.framing.line();
                        let (stx, srx) = mpsc::channel(1024);
                        let handle = spawn_serial(sc, stx);
                        let writer = handle.writer();
                        let fwd = spawn_stoppable(stop_rx, async move {
                            camera_serial(srx, writer, inquiry, period, send).await;
                        });
                        (Driver::Serial(handle), fwd)
                    }
                    (None, Some(addr)) => {
                        let addr = addr.clone();
                        let fwd = spawn_stoppable(stop_rx, async move {
                            camera_udp(&addr, inquiries, period, send).await;
                        });
                        (Driver::None, fwd)
                    }
                    (None, None) => return,
                }
            }
            DeviceId::Can => {
                let Some(c) = &d.can else { return };
                let transport = match c.transport {
                    CanTransport::Socketcan => TransportConfig::SocketCan {
                        interface: c.iface.clone().unwrap_or_default(),
                    },
                    CanTransport::Datagram => TransportConfig::Datagram {
                        bus_dir: c.path.clone().unwrap_or_default(),
                        name: format!("podd-{}", std::process::id()),
                    },
                };
                let mut cc = CanConfig::new(transport);
                if c.sync_period_ns > 0 {
                    cc.sync = Some(SyncConfig {
                        period: Duration::from_nanos(c.sync_period_ns),
                        counter_overflow: None,
                    });
                }
                let (ctx, mut crx) = mpsc::channel(4096);
                let handle = spawn_can(cc, self.offset.clone(), ctx);
                let fwd = spawn_stoppable(stop_rx, async move {
                    while let Some(ev) = crx.recv().await {
                        if !send(DeviceEvent::Can(ev)).await {
                            break;
                        }
                    }
                });
                (Driver::Can(handle), fwd)
            }
            DeviceId::Pps(path) => {
                let Some(p) = d.pps.iter().find(|p| &p.path == path) else { return };
                let kind = pulse_kind(p.role);
                let offset = self.offset.clone();
                let path = p.path.clone();
                let fwd = spawn_stoppable(stop_rx, async move {
                    let index = path
                        .file_name()
                        .and_then(|n| n.to_str())
                        .and_then(|n| n.strip_prefix("pps"))
                        .and_then(|n| n.parse().ok())
                        .unwrap_or(0);
                    let dev = match PpsDevice::open(&path, index) {
                        Ok(dev) => dev,
                        Err(e) => {
                            send(DeviceEvent::Failed(e.to_string())).await;
                            return;
                        }
                    };
                    send(DeviceEvent::Opened).await;
                    let mut input = PulseInput::pps(dev, kind, offset);
                    forward_pulses(&mut input, false, send).await;
                });
                (Driver::None, fwd)
            }
            DeviceId::Gpio(chip, line) => {
                let Some(g) = d.gpio.iter().find(|g| &g.chip == chip && g.line == *line) else {
                    return;
                };
                let (kind, falling, chip, line) =
                    (pulse_kind(g.role), g.falling_edge, g.chip.clone(), g.line);
                let fwd = spawn_stoppable(stop_rx, async move {
                    let Some(index) = gpiochip_index(&chip) else {
                        send(DeviceEvent::Failed(format!(
                            "{} is not a /dev/gpiochipN path",
                            chip.display()
                        )))
                        .await;
                        return;
                    };
                    match GpioInput::open(index, line, kind) {
                        Ok(input) => {
                            send(DeviceEvent::Opened).await;
                            let mut input = PulseInput::Gpio(input);
                            forward_pulses(&mut input, falling, send).await;
                        }
                        Err(e) => {
                            send(DeviceEvent::Failed(e.to_string())).await;
                        }
                    }
                });
                (Driver::None, fwd)
            }
        };
        tracing::info!(device = %id, generation, "opening device {id}");
        self.running.insert(id.clone(), Running { generation, driver, stop, forward });
    }

    /// Closes `id` if open.
    pub fn close(&mut self, id: &DeviceId) {
        if let Some(r) = self.running.remove(id) {
            tracing::info!(device = %id, "closing device {id}");
            let name = id;
            let _ = r.stop.send(());
            self.closing.push((format!("{name} forwarder"), r.forward));
            match r.driver {
                Driver::Serial(h) => {
                    self.closing.push((format!("{name} serial driver"), h.close()))
                }
                Driver::Can(h) => self.closing.push((format!("{name} CAN driver"), h.close())),
                Driver::None => {}
            }
        }
    }

    /// Closes every device.
    pub fn close_all(&mut self) {
        let ids: Vec<DeviceId> = self.running.keys().cloned().collect();
        for id in ids {
            self.close(&id);
        }
    }

    /// Awaits the tasks of the devices closed so far, `timeout` at most in all; returns the
    /// names of those still running then (they end on their own at their next wake-up).
    pub async fn finish_closing(&mut self, timeout: Duration) -> Vec<String> {
        let deadline = tokio::time::Instant::now() + timeout;
        let mut late = Vec::new();
        for (name, task) in self.closing.drain(..) {
            match tokio::time::timeout_at(deadline, task).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::warn!("{name}: {e}"),
                Err(_) => late.push(name),
            }
        }
        late
    }
}

async fn forward_pulses<F, Fut>(input: &mut PulseInput, falling: bool, send: F)
where
    F: Fn(DeviceEvent) -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    use protocols::pulse::Edge;
    let want = if falling { Edge::Clear } else { Edge::Assert };
    while let Some(r) = input.next().await {
        let ok = match r {
            Ok(ev) if ev.edge == want => send(DeviceEvent::Pulse(ev)).await,
            Ok(_) => true,
            Err(e) => {
                send(DeviceEvent::Failed(e.to_string())).await;
                false
            }
        };
        if !ok {
            break;
        }
    }
}

/// Queued inquiries not yet written that hold the poller back (more would only pile up
/// behind a stalled line and be written in a burst).
const MAX_UNWRITTEN: usize = 2;

/// The serial camera's forwarder and poller: forwards the driver's events, queues `inquiry`
/// every `period` while connected, and turns each written inquiry into
/// [`DeviceEvent::CameraWrite`] at the driver's stamp.
async fn camera_serial<F, Fut>(
    mut srx: mpsc::Receiver<SerialEvent>,
    writer: drivers::serial::SerialWriter,
    inquiry: Vec<u8>,
    period: Duration,
    send: F,
) where
    F: Fn(DeviceEvent) -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut up = false;
    // What was queued and not yet reported written, in order (the driver writes in order).
    let mut unwritten: std::collections::VecDeque<Vec<u8>> = std::collections::VecDeque::new();
    loop {
        let ev = tokio::select! {
            ev = srx.recv() => match ev {
                Some(ev) => ev,
                None => return,
            },
            _ = tick.tick() => {
                let ok = up
                    && unwritten.len() < MAX_UNWRITTEN
                    && writer.try_write(inquiry.clone());
                if ok {
                    unwritten.push_back(inquiry.clone());
                } else if !send(DeviceEvent::PollSkipped).await {
                    return;
                }
                continue;
            }
        };
        let out = match ev {
            SerialEvent::CommandWritten { issued_mono_ns, written_mono_ns, .. } => {
                let Some(bytes) = unwritten.pop_front() else { continue };
                DeviceEvent::CameraWrite { bytes, issued_mono_ns, written_mono_ns }
            }
            ev @ (SerialEvent::Connected { .. } | SerialEvent::Reconnected { .. }) => {
                up = true;
                DeviceEvent::Serial(ev)
            }
            ev @ SerialEvent::Disconnected { .. } => {
                up = false;
                DeviceEvent::Serial(ev)
            }
            ev => DeviceEvent::Serial(ev),
        };
        if !send(out).await {
            return;
        }
    }
}

/// A VISCA-over-IP camera at `addr` (`HOST:PORT`): a UDP socket connected to it, a RESET
/// (the sequence numbers start over), then each of `inquiries` every `period`, each in its own
/// datagram as payload type 0110 with the next sequence number, stamped right before its send;
/// each VISCA reply datagram is stamped right after its receive and its payload goes on as
/// [`SerialEvent::Data`]. Control replies are not forwarded; a datagram that does not decode
/// counts as an error.
///
/// The camera is *up* from its first datagram after the RESET (the RESET's ACK or any reply):
/// only then is it reported connected (or reconnected, with the outage) and the back-off
/// reset. A send or receive error (the camera's port closed: ECONNREFUSED) reports it lost
/// once, and the socket is reopened and the RESET resent after a back-off that grows while the
/// camera stays away (100 ms doubling to 5 s), as a serial device is reopened.
async fn camera_udp<F, Fut>(addr: &str, inquiries: Vec<Vec<u8>>, period: Duration, send: F)
where
    F: Fn(DeviceEvent) -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    use drivers::clock::monotonic_ns;
    use drivers::serial::{DisconnectReason, SerialChunk};
    use protocols::visca::ip::{self, Control, Datagram, Payload};
    let mut requests = Vec::new();
    for inquiry in &inquiries {
        let Ok(protocols::visca::Message::Request(request)) = protocols::visca::decode(inquiry)
        else {
            send(DeviceEvent::Failed("the inquiry is not a VISCA request".into())).await;
            return;
        };
        requests.push((request, inquiry.clone()));
    }
    let mut backoff =
        drivers::backoff::Backoff::new(Duration::from_millis(100), Duration::from_secs(5), 2.0);
    let mut ever = false;
    let mut down_at: Option<i64> = None;
    let mut outages = 0u64;
    loop {
        let sock = async {
            let sock = tokio::net::UdpSocket::bind(("0.0.0.0", 0)).await?;
            sock.connect(addr).await?;
            Ok::<_, std::io::Error>(sock)
        }
        .await;
        let sock = match sock {
            Ok(s) => s,
            Err(e) => {
                if !ever && backoff.attempts() == 0 {
                    tracing::warn!(camera = addr, error = %e, "VISCA over IP: opening failed");
                }
                tokio::time::sleep(backoff.next_delay()).await;
                continue;
            }
        };
        let device = std::path::PathBuf::from(format!("udp:{addr}"));
        // Reported up at the camera's first datagram (below).
        let mut up = false;
        let mut seq = ip::Sequencer::new();
        let reset = Datagram::control(seq.reset(), Control::Reset).encode();
        let mut failure = sock.send(reset.as_bytes()).await.err();
        let mut tick = tokio::time::interval(period);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut buf = [0u8; 64];
        while failure.is_none() {
            tokio::select! {
                r = sock.recv(&mut buf) => {
                    let rx_mono_ns = monotonic_ns();
                    if r.is_ok() && !up {
                        up = true;
                        backoff.reset();
                        let ev = match down_at.take() {
                            Some(t) => {
                                outages += 1;
                                let device = device.clone();
                                SerialEvent::Reconnected { device, outage_ns: rx_mono_ns - t, outages }
                            }
                            None => SerialEvent::Connected { device: device.clone() },
                        };
                        ever = true;
                        if !send(DeviceEvent::Serial(ev)).await {
                            return;
                        }
                    }
                    match r {
                        Ok(n) => match ip::decode(&buf[..n]) {
                            Ok(Datagram { payload: Payload::Visca(_), .. }) => {
                                let bytes = buf[ip::HEADER_LEN..n].to_vec();
                                let chunk = SerialChunk { bytes, rx_mono_ns };
                                if !send(DeviceEvent::Serial(SerialEvent::Data(chunk))).await {
                                    return;
                                }
                            }
                            Ok(_) => {}
                            Err(e) => {
                                let msg = format!("VISCA over IP datagram: {e}");
                                if !send(DeviceEvent::Failed(msg)).await {
                                    return;
                                }
                            }
                        },
                        Err(e) => failure = Some(e),
                    }
                }
                _ = tick.tick() => {
                    for (request, inquiry) in &requests {
                        let d = Datagram::visca(seq.take(), protocols::visca::Message::Request(*request));
                        let issued_mono_ns = monotonic_ns();
                        match sock.send(d.encode().as_bytes()).await {
                            Ok(_) => {
                                let written_mono_ns = monotonic_ns();
                                let bytes = inquiry.clone();
                                let ev = DeviceEvent::CameraWrite { bytes, issued_mono_ns, written_mono_ns };
                                if !send(ev).await {
                                    return;
                                }
                            }
                            Err(e) => {
                                failure = Some(e);
                                break;
                            }
                        }
                    }
                }
            }
        }
        let e = failure.unwrap_or_else(|| std::io::Error::other("closed"));
        if up {
            let at_mono_ns = monotonic_ns();
            down_at = Some(at_mono_ns);
            let reason = DisconnectReason::Io { errno: e.raw_os_error(), message: e.to_string() };
            tracing::warn!(camera = addr, error = %e, "VISCA over IP: camera lost");
            if !send(DeviceEvent::Serial(SerialEvent::Disconnected { reason, at_mono_ns })).await {
                return;
            }
        }
        tokio::time::sleep(backoff.next_delay()).await;
    }
}
