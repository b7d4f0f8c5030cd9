//! The client socket: gpsd's JSON protocol on a Unix socket (mode 0660) and on TCP
//! (127.0.0.1:2948 by default), fed by the fusion loop through a [`Hub`].
//!
//! [`Hub::publish`] is synchronous and never waits for a client: the message is serialised once
//! and appended to every watching client's bounded queue; a full queue loses its *oldest*
//! message, counted per client ([`ClientStats::dropped`]) and in total. Each connection has one
//! task that writes its queue to the socket and reads its requests, so a client that never reads
//! only stalls its own task. Request answers go through the same queue.
//!
//! On connect a client gets `VERSION` (as from gpsd); `?WATCH={…}` (enable defaults to true,
//! gpsd's field semantics: [`Watch::apply`]) and `?WATCH;` answer `DEVICES` then `WATCH`; the
//! stream then carries JSON (`json`), device sentences and pseudo-NMEA (`nmea`) and raw data
//! (`raw`, [`Hub::publish_raw`]); `?POLL;` answers `POLL` with the latest TPV, ATT and SKY per
//! device; `?LOCATE={…}` is answered by the runtime's [`Locator`] with `TARGET` (or
//! `ERROR`); anything else gets `ERROR`. A request line longer than
//! [`MAX_REQUEST_LEN`] is discarded with an `ERROR` up to the
//! next newline.

use std::collections::{BTreeMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, UnixListener};
use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;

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

/// Answers `?LOCATE`: the runtime looks the frame's EO up and intersects the pixel's ray.
pub trait Locator: Send + Sync {
    /// The target for pixel (`u_px`, `v_px`) of `frame`, or why there is none.
    fn locate(&self, frame: u64, u_px: f64, v_px: f64) -> Result<Target, LocateFailure>;

    /// Whether every TARGET this locator finds is also published to the watchers (the
    /// daemon's does). Then a watching client gets it once, through its stream, instead of a
    /// second copy as the answer.
    fn broadcasts(&self) -> bool {
        false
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
        let mut s = lock(&self.state);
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

struct HubInner {
    clients: Mutex<Vec<Arc<Client>>>,
    devices: Mutex<Vec<Device>>,
    latest: Mutex<Latest>,
    capacity: usize,
    next_id: AtomicU64,
    dropped_total: AtomicU64,
    published: AtomicU64,
    version: Version,
}

/// The producer side, shared by the fusion loop and the connection tasks (cheap to clone).
#[derive(Clone)]
pub struct Hub {
    inner: Arc<HubInner>,
}

impl Hub {
    /// A hub whose clients queue at most `client_queue` messages (≥ 1).
    pub fn new(client_queue: usize) -> Self {
        Hub {
            inner: Arc::new(HubInner {
                clients: Mutex::new(Vec::new()),
                devices: Mutex::new(Vec::new()),
                latest: Mutex::new(Latest::default()),
                capacity: client_queue.max(1),
                next_id: AtomicU64::new(1),
                dropped_total: AtomicU64::new(0),
                published: AtomicU64::new(0),
                version: Version::default(),
            }),
        }
    }

    /// Sends `msg` to every client whose watch wants it; never waits. Returns how many clients
    /// it was queued for. TPV and ATT are also kept as the latest per device for `?POLL`.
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
        let clients = lock(&self.inner.clients).clone();
        let mut line: Option<Arc<[u8]>> = None;
        let mut n = 0;
        for c in clients {
            if c.closed.load(Ordering::Relaxed) || !lock(&c.state).watch.wants(msg) {
                continue;
            }
            let l = line.get_or_insert_with(|| Arc::from(msg.to_line().into_bytes())).clone();
            if c.push(l) {
                self.inner.dropped_total.fetch_add(1, Ordering::Relaxed);
            }
            n += 1;
        }
        n
    }

    /// Sends raw device data of `kind` from `device` to every client whose watch wants it
    /// ([`Watch::raw_for`]); never waits. `bytes` go out as they are (a sentence with its
    /// CR LF, binary data, a hex-dump line). Returns how many clients it was queued for.
    pub fn publish_raw(&self, device: &str, kind: RawKind, bytes: &[u8]) -> usize {
        let clients = lock(&self.inner.clients).clone();
        let mut line: Option<Arc<[u8]>> = None;
        let mut n = 0;
        for c in clients {
            if c.closed.load(Ordering::Relaxed) || !lock(&c.state).watch.raw_for(device, kind) {
                continue;
            }
            let l = line.get_or_insert_with(|| Arc::from(bytes)).clone();
            if c.push(l) {
                self.inner.dropped_total.fetch_add(1, Ordering::Relaxed);
            }
            n += 1;
        }
        n
    }

    /// Whether any client wants raw data of `kind` from `device` (so the producer can skip
    /// making it).
    pub fn wants_raw(&self, device: &str, kind: RawKind) -> bool {
        lock(&self.inner.clients).iter().any(|c| {
            !c.closed.load(Ordering::Relaxed) && lock(&c.state).watch.raw_for(device, kind)
        })
    }

    /// Replaces the device list reported by `DEVICES`.
    pub fn set_devices(&self, devices: Vec<Device>) {
        *lock(&self.inner.devices) = devices;
    }

    /// Per-client counters.
    pub fn client_stats(&self) -> Vec<ClientStats> {
        lock(&self.inner.clients)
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
        lock(&self.inner.clients).len()
    }

    /// Messages dropped to slow clients since start, all clients together.
    pub fn dropped_total(&self) -> u64 {
        self.inner.dropped_total.load(Ordering::Relaxed)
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

    fn register(&self, peer: String) -> Arc<Client> {
        let c = Arc::new(Client {
            id: self.inner.next_id.fetch_add(1, Ordering::Relaxed),
            peer,
            capacity: self.inner.capacity,
            state: Mutex::new(ClientState { queue: VecDeque::new(), watch: Watch::default() }),
            wake: Notify::new(),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        });
        lock(&self.inner.clients).push(c.clone());
        c
    }

    fn unregister(&self, client: &Arc<Client>) {
        client.closed.store(true, Ordering::Relaxed);
        lock(&self.inner.clients).retain(|c| !Arc::ptr_eq(c, client));
    }

    fn reply(&self, client: &Client, msg: &Message) {
        if client.push(Arc::from(msg.to_line().into_bytes())) {
            self.inner.dropped_total.fetch_add(1, Ordering::Relaxed);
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
                            s.watch.apply(a);
                        }
                        s.watch.clone()
                    };
                    // gpsd answers every ?WATCH (query or not) with DEVICES then WATCH.
                    self.reply(client, &self.devices_message());
                    self.reply(client, &Message::Watch(watch));
                }
                Ok(Request::Locate(a)) => {
                    let m = match locator.locate(a.frame, a.u, a.v) {
                        Ok(t) => Message::Target(t),
                        Err(e) => Message::Error(Error { message: format!("LOCATE: {e}") }),
                    };
                    let streamed = locator.broadcasts()
                        && matches!(m, Message::Target(_))
                        && lock(&client.state).watch.wants(&m);
                    if !streamed {
                        self.reply(client, &m);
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

/// A running server; dropping it does not stop it, call [`Server::shutdown`].
pub struct Server {
    hub: Hub,
    tcp_addr: Option<SocketAddr>,
    unix_socket: Option<PathBuf>,
    accept_tasks: Vec<JoinHandle<()>>,
    stop: watch::Sender<bool>,
}

impl Server {
    /// Binds the sockets and starts accepting (must be called inside a tokio runtime).
    pub async fn start(
        config: &ServerConfig,
        hub: Hub,
        locator: Arc<dyn Locator>,
    ) -> io::Result<Server> {
        let (stop, stop_rx) = watch::channel(false);
        let mut accept_tasks = Vec::new();
        let mut tcp_addr = None;
        if let Some(addr) = config.tcp {
            let listener = TcpListener::bind(addr).await?;
            tcp_addr = Some(listener.local_addr()?);
            let (hub, locator, stop_rx) = (hub.clone(), locator.clone(), stop_rx.clone());
            accept_tasks.push(tokio::spawn(async move {
                loop {
                    match listener.accept().await {
                        Ok((stream, peer)) => {
                            let _ = stream.set_nodelay(true);
                            spawn_client(stream, format!("tcp {peer}"), &hub, &locator, &stop_rx);
                        }
                        Err(e) => {
                            tracing::warn!("client accept (tcp): {e}");
                            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                        }
                    }
                }
            }));
        }
        if let Some(path) = &config.unix_socket {
            remove_stale_socket(path)?;
            let listener = UnixListener::bind(path)?;
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660))?;
            let (hub, locator, stop_rx) = (hub.clone(), locator.clone(), stop_rx.clone());
            accept_tasks.push(tokio::spawn(async move {
                loop {
                    match listener.accept().await {
                        Ok((stream, _)) => {
                            spawn_client(stream, "unix".into(), &hub, &locator, &stop_rx)
                        }
                        Err(e) => {
                            tracing::warn!("client accept (unix): {e}");
                            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                        }
                    }
                }
            }));
        }
        Ok(Server { hub, tcp_addr, unix_socket: config.unix_socket.clone(), accept_tasks, stop })
    }

    /// The bound TCP address (with the real port when 0 was asked for).
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp_addr
    }

    /// The hub this server reads from.
    pub fn hub(&self) -> &Hub {
        &self.hub
    }

    /// Stops accepting, disconnects every client and removes the Unix socket file.
    pub fn shutdown(self) {
        for t in &self.accept_tasks {
            t.abort();
        }
        let _ = self.stop.send(true);
        if let Some(p) = &self.unix_socket {
            let _ = std::fs::remove_file(p);
        }
    }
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

fn spawn_client<S>(
    stream: S,
    peer: String,
    hub: &Hub,
    locator: &Arc<dyn Locator>,
    stop: &watch::Receiver<bool>,
) where
    S: AsyncRead + AsyncWrite + Send + 'static,
{
    let client = hub.register(peer);
    let (hub, locator, mut stop) = (hub.clone(), locator.clone(), stop.clone());
    tokio::spawn(async move {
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
    }
}
