//! The client side of podd's socket (gpsd JSON lines over TCP or a Unix socket), shared by
//! `status`, `watch` and `locate`.
//!
//! Every line from the daemon is kept as its raw text (what `--json` prints) and, when it is one
//! of the classes this podctl knows, parsed into a [`Message`]; a class added by a newer daemon
//! is passed through as raw JSON rather than rejected.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use podd::service::gpsd_json::Message;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader, Lines};
use tokio::net::{TcpStream, UnixStream};

/// Where the daemon listens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Address {
    /// TCP host and port.
    Tcp(String, u16),
    /// Unix socket path.
    Unix(PathBuf),
}

impl fmt::Display for Address {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Address::Tcp(h, p) if h.contains(':') => write!(f, "[{h}]:{p}"),
            Address::Tcp(h, p) => write!(f, "{h}:{p}"),
            Address::Unix(p) => write!(f, "{}", p.display()),
        }
    }
}

/// One line from the daemon.
#[derive(Debug, Clone)]
pub(crate) struct Incoming {
    /// The line without its CR LF.
    pub raw: String,
    /// Its `class` attribute, if it has one.
    pub class: Option<String>,
    /// The parsed message, for the classes this podctl knows.
    pub msg: Option<Message>,
}

impl Incoming {
    fn parse(raw: String) -> anyhow::Result<Self> {
        let v: serde_json::Value = serde_json::from_str(&raw)
            .with_context(|| format!("daemon sent a line that is not JSON: {raw}"))?;
        let class = v.get("class").and_then(|c| c.as_str()).map(str::to_string);
        let msg = serde_json::from_value::<Message>(v).ok();
        Ok(Incoming { raw, class, msg })
    }
}

type Reader = Lines<BufReader<Box<dyn tokio::io::AsyncRead + Unpin + Send>>>;

/// A connection to podd.
pub(crate) struct Client {
    addr: Address,
    lines: Reader,
    writer: Box<dyn tokio::io::AsyncWrite + Unpin + Send>,
}

/// How long connecting may take.
pub(crate) const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

impl Client {
    /// Connects (failing with a message that names the address).
    pub(crate) async fn connect(addr: &Address) -> anyhow::Result<Client> {
        let unreachable = |e: &dyn fmt::Display| {
            anyhow::anyhow!("cannot reach podd at {addr}: {e} (is the daemon running?)")
        };
        let (rd, wr): (
            Box<dyn tokio::io::AsyncRead + Unpin + Send>,
            Box<dyn tokio::io::AsyncWrite + Unpin + Send>,
        ) = match addr {
            Address::Tcp(host, port) => {
                let s = tokio::time::timeout(
                    CONNECT_TIMEOUT,
                    TcpStream::connect((host.as_str(), *port)),
                )
                .await
                .map_err(|e| unreachable(&e))?
                .map_err(|e| unreachable(&e))?;
                let _ = s.set_nodelay(true);
                let (r, w) = s.into_split();
                (Box::new(r), Box::new(w))
            }
            Address::Unix(path) => {
                let s = tokio::time::timeout(CONNECT_TIMEOUT, UnixStream::connect(path))
                    .await
                    .map_err(|e| unreachable(&e))?
                    .map_err(|e| unreachable(&e))?;
                let (r, w) = s.into_split();
                (Box::new(r), Box::new(w))
            }
        };
        Ok(Client { addr: addr.clone(), lines: BufReader::new(rd).lines(), writer: wr })
    }

    /// Sends one request line (e.g. `?POLL;`).
    pub(crate) async fn send(&mut self, request: &str) -> anyhow::Result<()> {
        let mut line = request.to_string();
        if !line.ends_with('\n') {
            line.push('\n');
        }
        self.writer
            .write_all(line.as_bytes())
            .await
            .with_context(|| format!("sending to podd at {}", self.addr))?;
        self.writer.flush().await.with_context(|| format!("sending to podd at {}", self.addr))
    }

    /// The next line; `None` when the daemon closed the connection.
    pub(crate) async fn next(&mut self) -> anyhow::Result<Option<Incoming>> {
        loop {
            let line = self
                .lines
                .next_line()
                .await
                .with_context(|| format!("reading from podd at {}", self.addr))?;
            match line {
                None => return Ok(None),
                Some(l) => {
                    let l = l.trim_end_matches('\r');
                    if l.is_empty() {
                        continue;
                    }
                    return Incoming::parse(l.to_string()).map(Some);
                }
            }
        }
    }

    /// The next line within `timeout`; `Ok(None)` on timeout or end of stream.
    pub(crate) async fn next_within(
        &mut self,
        timeout: Duration,
    ) -> anyhow::Result<Option<Incoming>> {
        match tokio::time::timeout(timeout, self.next()).await {
            Ok(r) => r,
            Err(_) => Ok(None),
        }
    }
}

/// A single-threaded tokio runtime for one command.
pub(crate) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}
