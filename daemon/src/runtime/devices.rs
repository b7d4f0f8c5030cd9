//! Opening the configured devices through the drivers and forwarding their events, tagged with
//! the device and an open generation, into the daemon loop's one channel.
//!
//! Each device is a driver task (`drivers::serial::spawn_serial`, `drivers::can::spawn_can`, a
//! PPS thread or a GPIO reader) plus a forwarding task. Reopening a device (SIGHUP with changed
//! settings) shuts both down and starts new ones with a new generation; events of the old
//! generation still in the channel are dropped by the loop.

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
