//! The client socket: gpsd's JSON protocol on a Unix socket (mode 0660) and on TCP
//! (127.0.0.1:2948 by default), fed by the fusion loop through a [`Hub`].
//!
//! [`Hub::publish`] is synchronous, never waits for a client and costs the same for one client
//! as for thousands: the message is serialised once (when some watch wants it) and handed to
//! the *fan-out* thread, which owns the delivery to every client: it appends the line to each
//! watching client's bounded queue; a full queue loses its *oldest* message, counted per client
//! ([`ClientStats::dropped`]) and in total. What the fan-out cannot take at once
//! ([`FANOUT_QUEUE`] messages behind) is dropped and counted too ([`Hub::fanout_dropped`]).
//! Which watches exist is kept as a summary (distinct watches and their counts), so
//! [`Hub::wants_raw`] and the count [`Hub::publish`] returns do not visit the clients either.
//!
//! Each connection has one task that writes its queue to the socket (all of it at once, so
//! messages that arrive while it waits for the CPU go out in one write) and reads its requests,
//! so a client that never reads only stalls its own task. Request answers go through the same
//! queue. The daemon runs these tasks on a runtime of their own ([`Server::start_on`]), so the
//! device readers and the fusion loop never wait behind client writes.
//!
//! On connect a client gets `VERSION` (as from gpsd); `?WATCH={…}` (enable defaults to true,
//! gpsd's field semantics: [`Watch::apply`]) and `?WATCH;` answer `DEVICES` then `WATCH`; the
//! stream then carries JSON (`json`), device sentences and pseudo-NMEA (`nmea`) and raw data
//! (`raw`, [`Hub::publish_raw`]); `?POLL;` answers `POLL` with the latest TPV, ATT and SKY per
//! device; `?LOCATE={…}` is answered by the runtime's [`Locator`] with `TARGET` (or
//! `ERROR`); `?DETECT={…}` hands a detection to the runtime's tracker ([`Locator::detect`]) and
//! is answered only when refused (`ERROR`); anything else gets `ERROR`. A request line longer than
//! [`MAX_REQUEST_LEN`] is discarded with an `ERROR` up to the
//! next newline.

use std::collections::{BTreeMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, UnixListener};
use tokio::runtime::Handle;
use tokio::sync::{Notify, oneshot, watch};
use tokio::task::{JoinHandle, JoinSet};

use super::gpsd_json::{
    Att, Device, Devices, Error, MAX_REQUEST_LEN, Message, Poll, RawKind, Request, Sky, Tagged,
    Target, Tpv, Version, Watch, parse_request_line,
};

/// Why a `?LOCATE` got no target (sent to the client as `ERROR` `"LOCATE: …"`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocateFailure {
    /// This runtime has no camera, so no locator.
    #[error("no camera configured")]
    NoCamera,
    /// The frame's EO is not (or no longer) among the recent ones.
    #[error("no EO for frame {frame} among the last {kept} exposures")]
    NoEo {
        /// The requested frame.
        frame: u64,
        /// How many recent EOs are kept.
        kept: usize,
    },
    /// The EO is there, but the pixel's ray has no target ([`podd_core::locate::locate`]).
    #[error(transparent)]
    Locate(#[from] podd_core::locate::LocateError),
}

/// Why a `?DETECT` (or a UDP detection) was refused (sent to a client as `ERROR`
/// `"DETECT: …"`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectFailure {
    /// This runtime has no camera, so no tracker.
    #[error("no camera configured")]
    NoCamera,
    /// The frame's EO is not (or no longer) among the recent ones.
    #[error("no EO for frame {frame} among the last {kept} exposures")]
    NoEo {
        /// The detection's frame.
        frame: u64,
        /// How many recent EOs are kept.
        kept: usize,
    },
    /// The EO is there, but the detection cannot be located ([`podd_core::track::locate_detection`]).
    #[error(transparent)]
    Track(#[from] podd_core::track::TrackError),
}

/// Answers `?LOCATE`: the runtime looks the frame's EO up and intersects the pixel's ray; and
/// takes `?DETECT`s for its tracker.
pub trait Locator: Send + Sync {
    /// The target for pixel (`u_px`, `v_px`) of `frame`, or why there is none.
    fn locate(&self, frame: u64, u_px: f64, v_px: f64) -> Result<Target, LocateFailure>;

    /// Locates a detection and hands it to the tracker, or says why not (default: no
    /// tracker).
    fn detect(&self, _det: podd_core::track::Detection) -> Result<(), DetectFailure> {
        Err(DetectFailure::NoCamera)
    }
}

/// A [`Locator`] for a runtime without one: every request gets an `ERROR`.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoLocator;

impl Locator for NoLocator {
    fn locate(&self, _frame: u64, _u: f64, _v: f64) -> Result<Target, LocateFailure> {
        Err(LocateFailure::NoCamera)
    }
}

/// Counters of one connected client.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClientStats {
    /// Connection number (in accept order).
    pub id: u64,
    /// Peer description (`tcp 127.0.0.1:45678` or `unix`).
    pub peer: String,
    /// Whether it is watching.
    pub watching: bool,
    /// Messages waiting in its queue.
    pub queued: usize,
    /// Messages written to its socket.
    pub sent: u64,
    /// Messages it lost because its queue was full.
    pub dropped: u64,
}

struct ClientState {
    queue: VecDeque<Arc<[u8]>>,
    watch: Watch,
    locate: TokenBucket,
}

/// How many clients the server takes and how fast one may ask `?LOCATE`
/// (`outputs.max_clients`, `outputs.locate_rate_hz`, `outputs.locate_burst`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClientLimits {
    /// Most connected clients; one more gets `ERROR` "too many clients" and is closed.
    pub max_clients: usize,
    /// `?LOCATE` requests per second a client may make, sustained.
    pub locate_rate_hz: f64,
    /// `?LOCATE` requests a client may make at once (the bucket's size).
    pub locate_burst: u32,
}

impl Default for ClientLimits {
    fn default() -> Self {
        ClientLimits { max_clients: 256, locate_rate_hz: 20.0, locate_burst: 40 }
    }
}

/// A token bucket: `burst` tokens, refilled at `rate_hz`; a request takes one.
#[derive(Debug, Clone, Copy)]
struct TokenBucket {
    tokens: f64,
    last: Option<std::time::Instant>,
}

impl TokenBucket {
    fn full(burst: u32) -> Self {
        TokenBucket { tokens: f64::from(burst), last: None }
    }

    /// Takes a token at `now` if there is one.
    fn take(&mut self, now: std::time::Instant, rate_hz: f64, burst: u32) -> bool {
        if let Some(last) = self.last {
            let dt = now.saturating_duration_since(last).as_secs_f64();
            self.tokens = (self.tokens + dt * rate_hz).min(f64::from(burst));
        }
        self.last = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

struct Client {
    id: u64,
    peer: String,
    capacity: usize,
    state: Mutex<ClientState>,
    wake: Notify,
    sent: AtomicU64,
    dropped: AtomicU64,
    closed: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding one of these locks leaves plain data behind; keep serving.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Client {
    /// Appends, dropping the oldest when full. Returns whether one was dropped.
    fn push(&self, line: Arc<[u8]>) -> bool {
        let s = lock(&self.state);
        self.push_locked(s, line)
    }

    /// [`Client::push`] with the state already locked (released before the wake-up).
    fn push_locked(&self, mut s: MutexGuard<'_, ClientState>, line: Arc<[u8]>) -> bool {
        let dropped = if s.queue.len() >= self.capacity {
            s.queue.pop_front();
            self.dropped.fetch_add(1, Ordering::Relaxed);
            true
        } else {
            false
        };
        s.queue.push_back(line);
        drop(s);
        self.wake.notify_one();
        dropped
    }
}

#[derive(Default)]
struct Latest {
    tpv: BTreeMap<String, Tpv>,
    att: BTreeMap<String, Att>,
    sky: BTreeMap<String, Sky>,
}

/// Messages the fan-out thread may be behind the publishers before a new one is dropped (all
/// clients lose it, counted in [`Hub::fanout_dropped`]). At the daemon's ~50 messages and a few
/// hundred POS chunks a second that is many seconds of a starved fan-out.
pub const FANOUT_QUEUE: usize = 16_384;

/// Which messages a [`Fan`] goes to.
enum Filter {
    /// A JSON report: to clients whose [`Watch::wants`] it.
    Json(Box<Message>),
    /// Raw device data: to clients whose [`Watch::raw_for`] it.
    Raw(String, RawKind),
}

/// One published line on its way to the fan-out thread.
struct Fan {
    filter: Filter,
    line: Arc<[u8]>,
}

impl Filter {
    fn wants(&self, w: &Watch) -> bool {
        match self {
            Filter::Json(m) => w.wants(m),
            Filter::Raw(device, kind) => w.raw_for(device, *kind),
        }
    }
}

/// What the hub and the fan-out thread share (the thread holds no [`HubInner`], so dropping
/// the last [`Hub`] closes its channel and ends it).
struct Shared {
    clients: Mutex<Vec<Arc<Client>>>,
    /// Bumped at every (un)registration, so the fan-out re-reads the list only then.
    generation: AtomicU64,
    dropped_total: AtomicU64,
    /// Messages the fan-out has delivered (to every client that wanted them).
    fanned: AtomicU64,
}

struct HubInner {
    shared: Arc<Shared>,
    fanout: SyncSender<Fan>,
    /// Messages handed to the fan-out.
    enqueued: AtomicU64,
    fanout_dropped: AtomicU64,
    /// Every client's watch, as distinct watches and how many clients have each.
    watches: Mutex<Vec<(Watch, usize)>>,
    devices: Mutex<Vec<Device>>,
    latest: Mutex<Latest>,
    capacity: AtomicUsize,
    limits: Mutex<ClientLimits>,
    refused: AtomicU64,
    next_id: AtomicU64,
    published: AtomicU64,
    version: Version,
}

/// The fan-out thread: delivers each [`Fan`] to the clients that want it, in order.
fn fan_out(rx: Receiver<Fan>, shared: Arc<Shared>) {
    let mut clients: Vec<Arc<Client>> = Vec::new();
    let mut generation = u64::MAX;
    while let Ok(fan) = rx.recv() {
        let g = shared.generation.load(Ordering::Acquire);
        if g != generation {
            clients.clone_from(&lock(&shared.clients));
            generation = g;
        }
        for c in &clients {
            if c.closed.load(Ordering::Relaxed) {
                continue;
            }
            let s = lock(&c.state);
            if fan.filter.wants(&s.watch) && c.push_locked(s, fan.line.clone()) {
                shared.dropped_total.fetch_add(1, Ordering::Relaxed);
            }
        }
        shared.fanned.fetch_add(1, Ordering::Release);
    }
}

/// Moves one client of `watches` from watch `old` (if any) to `new` (if any).
fn move_watch(watches: &mut Vec<(Watch, usize)>, old: Option<&Watch>, new: Option<&Watch>) {
    if let Some(old) = old
        && let Some(i) = watches.iter().position(|(w, _)| w == old)
    {
        watches[i].1 -= 1;
        if watches[i].1 == 0 {
            watches.swap_remove(i);
        }
    }
    if let Some(new) = new {
        match watches.iter_mut().find(|(w, _)| w == new) {
            Some((_, n)) => *n += 1,
            None => watches.push((new.clone(), 1)),
        }
    }
}

/// The producer side, shared by the fusion loop and the connection tasks (cheap to clone).
#[derive(Clone)]
pub struct Hub {
    inner: Arc<HubInner>,
}

impl Hub {
    /// A hub whose clients queue at most `client_queue` messages (≥ 1).
    /// Starts the fan-out thread (`podd-fanout`), which ends when the last clone is dropped.
    pub fn new(client_queue: usize) -> Self {
        let shared = Arc::new(Shared {
            clients: Mutex::new(Vec::new()),
            generation: AtomicU64::new(0),
            dropped_total: AtomicU64::new(0),
            fanned: AtomicU64::new(0),
        });
        let (fanout, rx) = std::sync::mpsc::sync_channel(FANOUT_QUEUE);
        let s = shared.clone();
        // Without the thread no client gets anything; a process that cannot start one thread
        // cannot serve either.
        std::thread::Builder::new()
            .name("podd-fanout".into())
            .spawn(move || fan_out(rx, s))
            .expect("spawning the client fan-out thread");
        Hub {
            inner: Arc::new(HubInner {
                shared,
                fanout,
                enqueued: AtomicU64::new(0),
                fanout_dropped: AtomicU64::new(0),
                watches: Mutex::new(Vec::new()),
                devices: Mutex::new(Vec::new()),
                latest: Mutex::new(Latest::default()),
                capacity: AtomicUsize::new(client_queue.max(1)),
                limits: Mutex::new(ClientLimits::default()),
                refused: AtomicU64::new(0),
                next_id: AtomicU64::new(1),
                published: AtomicU64::new(0),
                version: Version::default(),
            }),
        }
    }

    /// Sends `msg` to every client whose watch wants it; never waits, and visits no client
    /// (the fan-out thread does). Returns how many clients want it now. TPV, ATT and SKY are
    /// also kept as the latest per device for `?POLL`.
    pub fn publish(&self, msg: &Message) -> usize {
        match msg {
            Message::Tpv(t) => {
                lock(&self.inner.latest).tpv.insert(t.device.clone(), t.clone());
            }
            Message::Att(a) => {
                lock(&self.inner.latest).att.insert(a.device.clone(), a.clone());
            }
            Message::Sky(k) => {
                lock(&self.inner.latest).sky.insert(k.device.clone(), k.clone());
            }
            _ => {}
        }
        self.inner.published.fetch_add(1, Ordering::Relaxed);
        let n = self.watchers(|w| w.wants(msg));
        if n > 0 {
            let line = Arc::from(msg.to_line().into_bytes());
            self.fan(Fan { filter: Filter::Json(Box::new(msg.clone())), line });
        }
        n
    }

    /// Sends raw device data of `kind` from `device` to every client whose watch wants it
    /// ([`Watch::raw_for`]); never waits. `bytes` go out as they are (a sentence with its
    /// CR LF, binary data, a hex-dump line). Returns how many clients want it now.
    pub fn publish_raw(&self, device: &str, kind: RawKind, bytes: &[u8]) -> usize {
        let n = self.watchers(|w| w.raw_for(device, kind));
        if n > 0 {
            self.fan(Fan { filter: Filter::Raw(device.to_string(), kind), line: Arc::from(bytes) });
        }
        n
    }

    /// How many clients have a watch for which `f` holds (over the distinct watches).
    fn watchers(&self, f: impl Fn(&Watch) -> bool) -> usize {
        lock(&self.inner.watches).iter().filter(|(w, _)| f(w)).map(|(_, n)| n).sum()
    }

    fn fan(&self, fan: Fan) {
        match self.inner.fanout.try_send(fan) {
            Ok(()) => {
                self.inner.enqueued.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                let n = self.inner.fanout_dropped.fetch_add(1, Ordering::Relaxed) + 1;
                self.inner.shared.dropped_total.fetch_add(1, Ordering::Relaxed);
                if n.is_power_of_two() {
                    tracing::warn!("client fan-out {FANOUT_QUEUE} messages behind: {n} dropped");
                }
            }
            // The thread is gone (it does not end while a Hub exists): nothing to deliver to.
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// Waits (at most `timeout`) until the fan-out has delivered every message published so
    /// far; returns whether it has. For tests and an orderly stop.
    pub fn flush(&self, timeout: Duration) -> bool {
        let target = self.inner.enqueued.load(Ordering::Relaxed);
        let t0 = std::time::Instant::now();
        while self.inner.shared.fanned.load(Ordering::Acquire) < target {
            if t0.elapsed() >= timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        true
    }

    /// Messages no client got because the fan-out was [`FANOUT_QUEUE`] behind.
    pub fn fanout_dropped(&self) -> u64 {
        self.inner.fanout_dropped.load(Ordering::Relaxed)
    }

    /// Whether any client wants raw data of `kind` from `device` (so the producer can skip
    /// making it).
    pub fn wants_raw(&self, device: &str, kind: RawKind) -> bool {
        self.watchers(|w| w.raw_for(device, kind)) > 0
    }

    /// Sets the queue length of clients that connect from now on (≥ 1; `outputs.client_queue`).
    pub fn set_client_queue(&self, client_queue: usize) {
        self.inner.capacity.store(client_queue.max(1), Ordering::Relaxed);
    }

    /// Sets the client limits (a lower `max_clients` disconnects no one; it refuses new ones).
    pub fn set_limits(&self, limits: ClientLimits) {
        *lock(&self.inner.limits) = limits;
    }

    /// The client limits in force.
    pub fn limits(&self) -> ClientLimits {
        *lock(&self.inner.limits)
    }

    /// Connections refused since start because `max_clients` were connected.
    pub fn refused_total(&self) -> u64 {
        self.inner.refused.load(Ordering::Relaxed)
    }

    /// Replaces the device list reported by `DEVICES`.
    pub fn set_devices(&self, devices: Vec<Device>) {
        *lock(&self.inner.devices) = devices;
    }

    /// Per-client counters.
    pub fn client_stats(&self) -> Vec<ClientStats> {
        lock(&self.inner.shared.clients)
            .iter()
            .map(|c| {
                let s = lock(&c.state);
                ClientStats {
                    id: c.id,
                    peer: c.peer.clone(),
                    watching: s.watch.enable,
                    queued: s.queue.len(),
                    sent: c.sent.load(Ordering::Relaxed),
                    dropped: c.dropped.load(Ordering::Relaxed),
                }
            })
            .collect()
    }

    /// Connected clients.
    pub fn client_count(&self) -> usize {
        lock(&self.inner.shared.clients).len()
    }

    /// Messages dropped to slow clients since start, all clients together (with those the
    /// fan-out could not take, once per message).
    pub fn dropped_total(&self) -> u64 {
        self.inner.shared.dropped_total.load(Ordering::Relaxed)
    }

    fn devices_message(&self) -> Message {
        let devices =
            lock(&self.inner.devices).iter().cloned().map(|d| Tagged::new("DEVICE", d)).collect();
        Message::Devices(Devices { devices })
    }

    fn poll_message(&self) -> Message {
        let l = lock(&self.inner.latest);
        let tpv: Vec<_> = l.tpv.values().cloned().map(|t| Tagged::new("TPV", t)).collect();
        let att: Vec<_> = l.att.values().cloned().map(|a| Tagged::new("ATT", a)).collect();
        let sky: Vec<_> = l.sky.values().cloned().map(|k| Tagged::new("SKY", k)).collect();
        let time = tpv.iter().filter_map(|t| t.inner.time.clone()).max();
        Message::Poll(Poll { time, active: tpv.len() as u32, tpv, att, sky })
    }

    /// Registers a new client, or `None` when `max_clients` are connected.
    fn try_register(&self, peer: String) -> Option<Arc<Client>> {
        let limits = self.limits();
        let mut clients = lock(&self.inner.shared.clients);
        if clients.len() >= limits.max_clients {
            self.inner.refused.fetch_add(1, Ordering::Relaxed);
            return None;
        }
        let c = Arc::new(Client {
            id: self.inner.next_id.fetch_add(1, Ordering::Relaxed),
            peer,
            capacity: self.inner.capacity.load(Ordering::Relaxed),
            state: Mutex::new(ClientState {
                queue: VecDeque::new(),
                watch: Watch::default(),
                locate: TokenBucket::full(limits.locate_burst),
            }),
            wake: Notify::new(),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        });
        clients.push(c.clone());
        move_watch(&mut lock(&self.inner.watches), None, Some(&Watch::default()));
        self.inner.shared.generation.fetch_add(1, Ordering::Release);
        Some(c)
    }

    fn unregister(&self, client: &Arc<Client>) {
        {
            // Closed under its state lock, so a watch change cannot slip past the summary.
            let s = lock(&client.state);
            client.closed.store(true, Ordering::Relaxed);
            move_watch(&mut lock(&self.inner.watches), Some(&s.watch), None);
        }
        lock(&self.inner.shared.clients).retain(|c| !Arc::ptr_eq(c, client));
        self.inner.shared.generation.fetch_add(1, Ordering::Release);
    }

    fn reply(&self, client: &Client, msg: &Message) {
        if client.push(Arc::from(msg.to_line().into_bytes())) {
            self.inner.shared.dropped_total.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Handles one request line for `client`.
    fn handle_line(&self, client: &Client, line: &str, locator: &dyn Locator) {
        for req in parse_request_line(line) {
            match req {
                Err(e) => self.reply(client, &Message::error(&e)),
                Ok(Request::Version) => {
                    self.reply(client, &Message::Version(self.inner.version.clone()))
                }
                Ok(Request::Devices) => self.reply(client, &self.devices_message()),
                Ok(Request::Poll) => self.reply(client, &self.poll_message()),
                Ok(Request::Watch(args)) => {
                    let watch = {
                        let mut s = lock(&client.state);
                        if let Some(a) = &args {
                            let old = s.watch.clone();
                            s.watch.apply(a);
                            if s.watch != old && !client.closed.load(Ordering::Relaxed) {
                                let mut w = lock(&self.inner.watches);
                                move_watch(&mut w, Some(&old), Some(&s.watch));
                            }
                        }
                        s.watch.clone()
                    };
                    // gpsd answers every ?WATCH (query or not) with DEVICES then WATCH.
                    self.reply(client, &self.devices_message());
                    self.reply(client, &Message::Watch(watch));
                }
                Ok(Request::Locate(a)) => {
                    let l = self.limits();
                    let now = std::time::Instant::now();
                    let allowed =
                        lock(&client.state).locate.take(now, l.locate_rate_hz, l.locate_burst);
                    // The answer goes to the requester only, never to the other watchers.
                    let m = if !allowed {
                        Message::Error(Error {
                            message: format!(
                                "LOCATE: rate limited (outputs.locate_rate_hz = {}, \
                                 outputs.locate_burst = {})",
                                l.locate_rate_hz, l.locate_burst
                            ),
                        })
                    } else {
                        match locator.locate(a.frame, a.u, a.v) {
                            Ok(t) => Message::Target(t),
                            Err(e) => Message::Error(Error { message: format!("LOCATE: {e}") }),
                        }
                    };
                    self.reply(client, &m);
                }
                Ok(Request::Detect(d)) => {
                    // Not rate limited: a detector sends one per object and frame; each costs
                    // two ray intersections. Accepted detections get no answer.
                    if let Err(e) = locator.detect(d) {
                        self.reply(
                            client,
                            &Message::Error(Error { message: format!("DETECT: {e}") }),
                        );
                    }
                }
            }
        }
    }
}

/// Where the server listens.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Unix socket path (created mode 0660; a stale file is replaced).
    pub unix_socket: Option<PathBuf>,
    /// TCP address (port 0 picks a free one).
    pub tcp: Option<SocketAddr>,
}

/// An endpoint that could not be bound; the server keeps what it had.
#[derive(Debug, thiserror::Error)]
#[error("{key} {what}: {source}")]
pub struct BindError {
    /// The configuration key of the endpoint (`outputs.unix_socket`, `outputs.tcp_port`).
    pub key: &'static str,
    /// The endpoint (`/run/podd/podd.sock`, `127.0.0.1:2948`).
    pub what: String,
    /// Why.
    #[source]
    pub source: io::Error,
}

impl BindError {
    fn tcp(addr: SocketAddr) -> impl FnOnce(io::Error) -> BindError {
        move |source| BindError { key: "outputs.tcp_port", what: addr.to_string(), source }
    }

    fn unix(path: &Path) -> impl FnOnce(io::Error) -> BindError + '_ {
        move |source| BindError {
            key: "outputs.unix_socket",
            what: path.display().to_string(),
            source,
        }
    }
}

/// A listener's accept task and the signal that ends it (dropping the sender ends it too).
struct Acceptor {
    stop: oneshot::Sender<()>,
    task: JoinHandle<()>,
}

impl Acceptor {
    /// Ends the accept loop and waits until it has (its listener is closed then); its clients
    /// stay connected.
    async fn close(self) {
        let _ = self.stop.send(());
        if let Err(e) = self.task.await {
            tracing::warn!("client accept task: {e}");
        }
    }
}

struct TcpEndpoint {
    /// As configured (port 0 stays 0 here, so an unchanged configuration keeps it).
    asked: SocketAddr,
    bound: SocketAddr,
    acceptor: Acceptor,
}

struct UnixEndpoint {
    path: PathBuf,
    acceptor: Acceptor,
}

/// The connection tasks, reaped as new ones start and awaited at [`Server::shutdown`].
type ClientTasks = Arc<Mutex<JoinSet<()>>>;

/// A running server; dropping it stops accepting and disconnects the clients without waiting
/// for them; [`Server::shutdown`] waits.
pub struct Server {
    /// The runtime the listeners and client tasks run on.
    rt: Handle,
    hub: Hub,
    locator: Arc<dyn Locator>,
    tcp: Option<TcpEndpoint>,
    unix: Option<UnixEndpoint>,
    stop: watch::Sender<bool>,
    clients: ClientTasks,
}

impl Server {
    /// Binds the sockets and starts accepting on the current tokio runtime.
    pub async fn start(
        config: &ServerConfig,
        hub: Hub,
        locator: Arc<dyn Locator>,
    ) -> Result<Server, BindError> {
        Server::start_on(Handle::current(), config, hub, locator).await
    }

    /// Binds the sockets and starts accepting, the listeners and every client task on `rt`
    /// (the daemon gives the clients a runtime of their own, so their writes never hold up
    /// the device readers; this may be awaited from another runtime).
    pub async fn start_on(
        rt: Handle,
        config: &ServerConfig,
        hub: Hub,
        locator: Arc<dyn Locator>,
    ) -> Result<Server, BindError> {
        let (stop, _) = watch::channel(false);
        let clients = Arc::new(Mutex::new(JoinSet::new()));
        let mut s = Server { rt, hub, locator, tcp: None, unix: None, stop, clients };
        s.reconfigure(config).await?;
        Ok(s)
    }

    /// Moves the server to the endpoints of `config`. Every new endpoint is bound before an old
    /// one is closed, and an endpoint that did not change keeps its listener; connected clients
    /// stay connected. If a new endpoint cannot be bound, nothing changes (the ones already
    /// bound for it are closed again) and the error names the key.
    pub async fn reconfigure(&mut self, config: &ServerConfig) -> Result<(), BindError> {
        let tcp_changed = self.tcp.as_ref().map(|t| t.asked) != config.tcp;
        let unix_changed = self.unix.as_ref().map(|u| &u.path) != config.unix_socket.as_ref();
        let mut new_tcp = None;
        if tcp_changed && let Some(addr) = config.tcp {
            new_tcp = Some(match self.bind_tcp(addr).await {
                Ok(l) => l,
                // The old listener holds the port (a changed `tcp_addr`, same port): the
                // kernel cannot have both, so release it, and take it back if the new fails.
                Err(e)
                    if e.kind() == io::ErrorKind::AddrInUse
                        && self.tcp.as_ref().is_some_and(|t| t.bound.port() == addr.port()) =>
                {
                    let old = self.tcp.take().expect("checked");
                    old.acceptor.close().await;
                    match self.bind_tcp(addr).await {
                        Ok(l) => l,
                        Err(e) => {
                            if let Ok(l) = self.bind_tcp(old.bound).await {
                                self.tcp = Some(self.tcp_endpoint(old.asked, l)?);
                            }
                            return Err(BindError::tcp(addr)(e));
                        }
                    }
                }
                Err(e) => return Err(BindError::tcp(addr)(e)),
            });
        }
        let mut new_unix = None;
        if unix_changed && let Some(path) = &config.unix_socket {
            new_unix = Some(self.bind_unix(path).map_err(BindError::unix(path))?);
        }
        // Everything is bound: switch.
        if tcp_changed {
            if let Some(old) = self.tcp.take() {
                old.acceptor.close().await;
            }
            if let (Some(addr), Some(l)) = (config.tcp, new_tcp) {
                self.tcp = Some(self.tcp_endpoint(addr, l)?);
            }
        }
        if unix_changed {
            if let Some(old) = self.unix.take() {
                old.acceptor.close().await;
                let _ = std::fs::remove_file(&old.path);
            }
            if let (Some(path), Some(l)) = (&config.unix_socket, new_unix) {
                self.unix = Some(self.unix_endpoint(path.clone(), l));
            }
        }
        Ok(())
    }

    /// A TCP listener registered with the server's runtime.
    async fn bind_tcp(&self, addr: SocketAddr) -> io::Result<TcpListener> {
        self.rt.spawn(TcpListener::bind(addr)).await.map_err(io::Error::other)?
    }

    /// A Unix listener registered with the server's runtime.
    fn bind_unix(&self, path: &Path) -> io::Result<UnixListener> {
        let _rt = self.rt.enter();
        bind_unix(path)
    }

    fn tcp_endpoint(
        &self,
        asked: SocketAddr,
        listener: TcpListener,
    ) -> Result<TcpEndpoint, BindError> {
        let bound = listener.local_addr().map_err(BindError::tcp(asked))?;
        let (hub, locator, stop_rx) =
            (self.hub.clone(), self.locator.clone(), self.stop.subscribe());
        let (stop, mut stopped) = oneshot::channel();
        let clients = self.clients.clone();
        let task = self.rt.spawn(async move {
            loop {
                let accepted = tokio::select! {
                    a = listener.accept() => a,
                    _ = &mut stopped => return,
                };
                match accepted {
                    Ok((stream, peer)) => {
                        let _ = stream.set_nodelay(true);
                        if let Some(refused) = spawn_client(
                            stream,
                            format!("tcp {peer}"),
                            &hub,
                            &locator,
                            &stop_rx,
                            &clients,
                        ) {
                            let _ = refused.try_write(&refusal(&hub));
                        }
                    }
                    Err(e) => {
                        tracing::warn!("client accept (tcp): {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    }
                }
            }
        });
        let acceptor = Acceptor { stop, task };
        Ok(TcpEndpoint { asked, bound, acceptor })
    }

    fn unix_endpoint(&self, path: PathBuf, listener: UnixListener) -> UnixEndpoint {
        let (hub, locator, stop_rx) =
            (self.hub.clone(), self.locator.clone(), self.stop.subscribe());
        let (stop, mut stopped) = oneshot::channel();
        let clients = self.clients.clone();
        let task = self.rt.spawn(async move {
            loop {
                let accepted = tokio::select! {
                    a = listener.accept() => a,
                    _ = &mut stopped => return,
                };
                match accepted {
                    Ok((stream, _)) => {
                        if let Some(refused) =
                            spawn_client(stream, "unix".into(), &hub, &locator, &stop_rx, &clients)
                        {
                            let _ = refused.try_write(&refusal(&hub));
                        }
                    }
                    Err(e) => {
                        tracing::warn!("client accept (unix): {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    }
                }
            }
        });
        let acceptor = Acceptor { stop, task };
        UnixEndpoint { path, acceptor }
    }

    /// The bound TCP address (with the real port when 0 was asked for).
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp.as_ref().map(|t| t.bound)
    }

    /// The hub this server reads from.
    pub fn hub(&self) -> &Hub {
        &self.hub
    }

    /// Stops accepting (the listeners closed), tells every client task to end, removes the
    /// Unix socket file and waits, at most `timeout` in all, for the accept and client tasks
    /// to finish. Returns what did not finish in time (by name; those are then dropped with
    /// the runtime).
    pub async fn shutdown(mut self, timeout: Duration) -> Vec<String> {
        let _ = self.stop.send(true);
        let deadline = tokio::time::Instant::now() + timeout;
        let mut late = Vec::new();
        if let Some(t) = self.tcp.take()
            && tokio::time::timeout_at(deadline, t.acceptor.close()).await.is_err()
        {
            late.push(format!("accept task (tcp {})", t.bound));
        }
        if let Some(u) = self.unix.take() {
            if tokio::time::timeout_at(deadline, u.acceptor.close()).await.is_err() {
                late.push(format!("accept task (unix {})", u.path.display()));
            }
            let _ = std::fs::remove_file(&u.path);
        }
        let mut clients = std::mem::take(&mut *lock(&self.clients));
        let all = async {
            while let Some(r) = clients.join_next().await {
                if let Err(e) = r {
                    tracing::warn!("client task: {e}");
                }
            }
        };
        if tokio::time::timeout_at(deadline, all).await.is_err() {
            late.push(format!("{} client task(s)", clients.len()));
        }
        late
    }
}

/// The line a connection beyond `max_clients` gets before it is closed: one `ERROR`, written
/// only if the socket takes it at once (a refused client gets no task).
fn refusal(hub: &Hub) -> Vec<u8> {
    let n = hub.limits().max_clients;
    let total = hub.refused_total();
    if total.is_power_of_two() {
        tracing::warn!(
            "{total} connection(s) refused: {n} clients connected (outputs.max_clients)"
        );
    }
    let msg = Message::Error(Error {
        message: format!("too many clients (outputs.max_clients = {n}); try again later"),
    });
    msg.to_line().into_bytes()
}

/// Removes a stale socket at `path`, binds it and sets mode 0660.
fn bind_unix(path: &Path) -> io::Result<UnixListener> {
    remove_stale_socket(path)?;
    let listener = UnixListener::bind(path)?;
    if let Err(e) = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660)) {
        let _ = std::fs::remove_file(path);
        return Err(e);
    }
    Ok(listener)
}

fn remove_stale_socket(path: &Path) -> io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_socket() => std::fs::remove_file(path),
        Ok(_) => Err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            format!("{} exists and is not a socket", path.display()),
        )),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Registers and serves a new connection; gives the stream back when `max_clients` are
/// connected.
fn spawn_client<S>(
    stream: S,
    peer: String,
    hub: &Hub,
    locator: &Arc<dyn Locator>,
    stop: &watch::Receiver<bool>,
    tasks: &ClientTasks,
) -> Option<S>
where
    S: AsyncRead + AsyncWrite + Send + 'static,
{
    let Some(client) = hub.try_register(peer) else { return Some(stream) };
    let (hub, locator, mut stop) = (hub.clone(), locator.clone(), stop.clone());
    let mut tasks = lock(tasks);
    while let Some(r) = tasks.try_join_next() {
        if let Err(e) = r {
            tracing::warn!("client task: {e}");
        }
    }
    tasks.spawn(async move {
        hub.reply(&client, &Message::Version(hub.inner.version.clone()));
        let (rd, wr) = tokio::io::split(stream);
        tokio::select! {
            r = read_requests(rd, &hub, &client, locator.as_ref()) => {
                if let Err(e) = r { tracing::debug!("client {} read: {e}", client.id); }
            }
            w = write_queue(wr, &client) => {
                if let Err(e) = w { tracing::debug!("client {} write: {e}", client.id); }
            }
            _ = stop.wait_for(|s| *s) => {}
        }
        hub.unregister(&client);
    });
    None
}

async fn read_requests<R: AsyncRead + Unpin>(
    mut rd: R,
    hub: &Hub,
    client: &Client,
    locator: &dyn Locator,
) -> io::Result<()> {
    let mut buf = Vec::with_capacity(256);
    let mut discarding = false;
    let mut chunk = [0u8; 512];
    loop {
        let n = rd.read(&mut chunk).await?;
        if n == 0 {
            return Ok(());
        }
        for &b in &chunk[..n] {
            if b == b'\n' {
                if !discarding {
                    let line = String::from_utf8_lossy(&buf);
                    hub.handle_line(client, &line, locator);
                }
                buf.clear();
                discarding = false;
            } else if !discarding {
                buf.push(b);
                if buf.len() > MAX_REQUEST_LEN {
                    let msg = Message::Error(Error {
                        message: format!("request longer than {MAX_REQUEST_LEN} bytes discarded"),
                    });
                    hub.reply(client, &msg);
                    buf.clear();
                    discarding = true;
                }
            }
        }
    }
}

async fn write_queue<W: AsyncWrite + Unpin>(mut wr: W, client: &Client) -> io::Result<()> {
    let mut batch = Vec::with_capacity(16 * 1024);
    loop {
        let taken = {
            let mut s = lock(&client.state);
            let mut k = 0;
            while batch.len() < 64 * 1024 {
                let Some(l) = s.queue.pop_front() else { break };
                batch.extend_from_slice(&l);
                k += 1;
            }
            k
        };
        if taken == 0 {
            client.wake.notified().await;
            continue;
        }
        wr.write_all(&batch).await?;
        wr.flush().await?;
        client.sent.fetch_add(taken, Ordering::Relaxed);
        batch.clear();
        // One write a turn: a client with a long queue goes to the back of the run queue
        // before its next one, so the others (a watcher that reads) wait for at most one
        // write per client, not for every client's whole backlog.
        tokio::task::yield_now().await;
    }
}

/// Descriptors kept free of clients: the devices (POS, GNSS, CAN, PPS and GPIO lines: up to
/// ~10, twice while one is being reopened), the recording (the MCAP being written and the one
/// being finished at a rotation, the directory scan of pruning), the chrony and KLV sockets,
/// the listeners, tokio's epoll and wake descriptors, the signal pipe, a SIGHUP's configuration
/// and calibration files, and one accepted connection on its way to being refused. That is
/// ~30; 64 leaves room for what a later device brings.
pub const FD_RESERVE: u64 = 64;

/// Raises the soft `RLIMIT_NOFILE` to the hard limit (to `/proc/sys/fs/nr_open`, the most a
/// process may open, when the hard limit is unlimited); returns the soft limit in force.
pub fn raise_fd_limit() -> io::Result<u64> {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit/setrlimit only read and write the struct passed.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } != 0 {
        return Err(io::Error::last_os_error());
    }
    let nr_open = std::fs::read_to_string("/proc/sys/fs/nr_open")
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok());
    let target = fd_limit_target(r.rlim_cur, r.rlim_max, nr_open);
    if target > r.rlim_cur {
        let raised = libc::rlimit { rlim_cur: target, rlim_max: r.rlim_max };
        // SAFETY: as above.
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } != 0 {
            return Err(io::Error::last_os_error());
        }
        r.rlim_cur = target;
    }
    Ok(r.rlim_cur)
}

/// The soft `RLIMIT_NOFILE` to ask for, given the `soft` and `hard` limits in force and the
/// kernel's `nr_open` (None when unreadable): the hard limit, or `nr_open` when the hard
/// limit is unlimited (`RLIM_INFINITY`; the kernel refuses a soft limit above `nr_open`), or
/// the soft limit as it is when neither is known. Never lower than `soft`.
pub fn fd_limit_target(soft: u64, hard: u64, nr_open: Option<u64>) -> u64 {
    let ceiling = if hard == libc::RLIM_INFINITY {
        match nr_open {
            Some(n) => n,
            None => return soft,
        }
    } else {
        hard.min(nr_open.unwrap_or(hard))
    };
    ceiling.max(soft)
}

/// The clients a process with `fd_limit` descriptors can take beside [`FD_RESERVE`]: at most
/// `max_clients`, at least 1.
pub fn clients_for_fd_limit(max_clients: usize, fd_limit: u64) -> usize {
    let room = fd_limit.saturating_sub(FD_RESERVE).max(1);
    max_clients.min(usize::try_from(room).unwrap_or(usize::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watching(hub: &Hub) -> Arc<Client> {
        let c = hub.try_register("test".into()).expect("room");
        hub.handle_line(&c, r#"?WATCH={"enable":true,"json":true};"#, &NoLocator);
        c
    }

    fn msg() -> Message {
        Message::Error(Error { message: "x".into() })
    }

    /// The publisher (the daemon loop) never touches a client: with one client's state held
    /// locked (as a client task or a stuck fan-out would), `publish` still returns, and the
    /// client gets the message once its lock is free. On the code before the fan-out
    /// `publish` locked every client's state itself, so it waited for the lock: the
    /// publishing thread did not return within the guard.
    #[test]
    fn publish_does_not_wait_for_a_locked_client() {
        let hub = Hub::new(16);
        let c = watching(&hub);
        let before = lock(&c.state).queue.len();
        let held = lock(&c.state);
        let (tx, rx) = std::sync::mpsc::channel();
        let h = hub.clone();
        std::thread::spawn(move || {
            let n = h.publish(&msg());
            let _ = tx.send(n);
        });
        // The guard: publish is a lock of the watch summary and a channel send (µs); 10 s
        // allows a machine whose cores are busy with other builds.
        let n = rx.recv_timeout(Duration::from_secs(10));
        drop(held);
        assert_eq!(n, Ok(1), "publish waited for the client's lock");
        assert!(hub.flush(Duration::from_secs(10)), "fan-out did not deliver");
        assert_eq!(lock(&c.state).queue.len(), before + 1);
    }

    #[test]
    fn the_fd_limit_is_raised_to_the_hard_limit_or_nr_open() {
        let inf = libc::RLIM_INFINITY;
        // Hard limit finite: raised to it.
        assert_eq!(fd_limit_target(1024, 524_288, Some(1_048_576)), 524_288);
        // Unlimited hard limit: nr_open, not "unlimited" (setrlimit would refuse it).
        assert_eq!(fd_limit_target(1024, inf, Some(1_048_576)), 1_048_576);
        // Unlimited and nr_open unreadable: left as it is.
        assert_eq!(fd_limit_target(1024, inf, None), 1024);
        // Never lowered (a soft limit already above nr_open, as root may set).
        assert_eq!(fd_limit_target(2_000_000, inf, Some(1_048_576)), 2_000_000);
        assert_eq!(fd_limit_target(4096, 4096, Some(1_048_576)), 4096);
        // The client limit then follows from it.
        assert_eq!(
            clients_for_fd_limit(100_000, fd_limit_target(1024, inf, Some(1_048_576))),
            100_000
        );
        assert_eq!(
            clients_for_fd_limit(2100, fd_limit_target(1024, 1024, None)),
            1024 - FD_RESERVE as usize
        );
    }

    /// The summary of watches follows every change: `wants_raw` and the count `publish`
    /// returns are those of the clients connected now.
    #[test]
    fn the_watch_summary_follows_watch_changes_and_disconnects() {
        let hub = Hub::new(16);
        let a = watching(&hub);
        let b = watching(&hub);
        assert_eq!(hub.publish(&msg()), 2);
        assert!(!hub.wants_raw("/dev/pos", RawKind::Binary));
        hub.handle_line(&b, r#"?WATCH={"raw":2};"#, &NoLocator);
        assert!(hub.wants_raw("/dev/pos", RawKind::Binary));
        assert_eq!(hub.publish_raw("/dev/pos", RawKind::Binary, b"\xaa"), 1);
        hub.unregister(&b);
        assert!(!hub.wants_raw("/dev/pos", RawKind::Binary));
        assert_eq!(hub.publish(&msg()), 1);
        hub.handle_line(&a, r#"?WATCH={"enable":false};"#, &NoLocator);
        assert_eq!(hub.publish(&msg()), 0);
        hub.unregister(&a);
        assert!(lock(&hub.inner.watches).is_empty(), "{:?}", lock(&hub.inner.watches));
    }
}
