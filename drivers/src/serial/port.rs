//! The reconnecting serial task.
//!
//! [`spawn_serial`] runs one tokio task per port. It opens the configured path — resolving
//! symlinks such as `/dev/serial/by-id/…` or an emulator's stable link afresh on every open —
//! with the configured baud and framing, sends the optional start-up commands, and then reports
//! every read as a [`SerialChunk`] stamped with `CLOCK_MONOTONIC` right after the read returned.
//! When the device goes away (see [`ReadClassifier`]) it reports
//! [`SerialEvent::Disconnected`], retries the open with [`Backoff`] (sleeping, never spinning),
//! and reports [`SerialEvent::Reconnected`] with the outage length once the port is back.

use std::path::PathBuf;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio_serial::{SerialPortBuilderExt, SerialStream};

use super::read::{DisconnectReason, ReadClassifier, ReadVerdict};
use crate::backoff::{Backoff, OutageTracker};
use crate::clock::monotonic_ns;
use protocols::line::{Framing, LineTiming, Parity};

/// Configuration of one serial port.
#[derive(Debug, Clone)]
pub struct SerialConfig {
    /// Device path; may be a symlink, which is resolved again on every (re)open.
    pub path: PathBuf,
    /// Line rate, bits per second.
    pub baud: u32,
    /// Character framing.
    pub framing: Framing,
    /// Commands written after every successful open, in order (e.g. NovAtel `LOG …\r\n` lines).
    pub init_commands: Vec<Vec<u8>>,
    /// First reconnect delay.
    pub backoff_initial: Duration,
    /// Largest reconnect delay.
    pub backoff_max: Duration,
    /// Consecutive zero-length reads that mean end of file.
    pub zero_read_limit: u32,
    /// Read buffer size, bytes.
    pub read_buffer: usize,
}

impl SerialConfig {
    /// A config for `path` at `baud` 8N1, no start-up commands, 20 ms…500 ms back-off.
    pub fn new(path: impl Into<PathBuf>, baud: u32) -> Self {
        Self {
            path: path.into(),
            baud,
            framing: Framing::EIGHT_N_ONE,
            init_commands: Vec::new(),
            backoff_initial: Duration::from_millis(20),
            backoff_max: Duration::from_millis(500),
            zero_read_limit: 3,
            read_buffer: 4096,
        }
    }

    /// Byte-time arithmetic for this line.
    pub fn timing(&self) -> LineTiming {
        LineTiming::new(self.baud, self.framing)
    }
}

/// Bytes from one read, stamped on the host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialChunk {
    /// The bytes read.
    pub bytes: Vec<u8>,
    /// `CLOCK_MONOTONIC` right after the read returned, ns: the arrival of the last byte.
    pub rx_mono_ns: i64,
}

/// What a serial task reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SerialEvent {
    /// First successful open.
    Connected {
        /// The device the path resolved to.
        device: PathBuf,
    },
    /// Bytes arrived.
    Data(SerialChunk),
    /// The device went away.
    Disconnected {
        /// Why.
        reason: DisconnectReason,
        /// Monotonic time the loss was noticed, ns.
        at_mono_ns: i64,
    },
    /// The device is back after an outage.
    Reconnected {
        /// The device the path resolved to this time.
        device: PathBuf,
        /// Length of the outage, ns.
        outage_ns: i64,
        /// Outages so far.
        outages: u64,
    },
    /// A start-up or user command was written.
    CommandWritten {
        /// Bytes written.
        len: usize,
        /// `CLOCK_MONOTONIC` right before the write was issued, ns: no byte of it can have
        /// left the host earlier (a request/response device times its replies from it).
        issued_mono_ns: i64,
        /// `CLOCK_MONOTONIC` right after the write and its flush returned, ns: every byte was
        /// in the kernel's hands by then (a task preempted between its stamp and the write
        /// syscall wrote later than `issued_mono_ns`; this bounds how much later).
        written_mono_ns: i64,
    },
}

/// Handle to a running serial task.
#[derive(Debug)]
pub struct SerialHandle {
    commands: mpsc::Sender<Vec<u8>>,
    task: JoinHandle<()>,
}

impl SerialHandle {
    /// Queue bytes for the device (written while connected, in order).
    pub async fn write(&self, bytes: Vec<u8>) -> Result<(), SerialClosed> {
        self.commands.send(bytes).await.map_err(|_| SerialClosed)
    }

    /// Queue bytes without waiting: `false` when the queue is full or the task has ended
    /// (a poller skips that poll rather than block).
    pub fn try_write(&self, bytes: Vec<u8>) -> bool {
        self.commands.try_send(bytes).is_ok()
    }

    /// A second handle on the command queue, for a task that writes on its own (a poller).
    /// The driver ends only once every writer is dropped too.
    pub fn writer(&self) -> SerialWriter {
        SerialWriter { commands: self.commands.clone() }
    }

    /// Tells the task to end (closing the command channel): it closes the port at its next
    /// wake-up, at once while connected, after the current back-off sleep while not. Returns
    /// the task to await.
    pub fn close(self) -> JoinHandle<()> {
        drop(self.commands);
        self.task
    }

    /// [`SerialHandle::close`] without waiting for the task.
    pub fn shutdown(self) {
        drop(self.close());
    }
}

/// Writes to a running serial task ([`SerialHandle::writer`]).
#[derive(Debug, Clone)]
pub struct SerialWriter {
    commands: mpsc::Sender<Vec<u8>>,
}

impl SerialWriter {
    /// [`SerialHandle::try_write`].
    pub fn try_write(&self, bytes: Vec<u8>) -> bool {
        self.commands.try_send(bytes).is_ok()
    }
}

/// The serial task has ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("serial task has ended")]
pub struct SerialClosed;

fn open_port(config: &SerialConfig) -> std::io::Result<(SerialStream, PathBuf)> {
    let device = std::fs::canonicalize(&config.path)?;
    let data_bits = match config.framing.data_bits {
        5 => tokio_serial::DataBits::Five,
        6 => tokio_serial::DataBits::Six,
        7 => tokio_serial::DataBits::Seven,
        _ => tokio_serial::DataBits::Eight,
    };
    let parity = match config.framing.parity {
        Parity::None => tokio_serial::Parity::None,
        Parity::Odd => tokio_serial::Parity::Odd,
        Parity::Even => tokio_serial::Parity::Even,
    };
    let stop_bits = if config.framing.stop_bits == 2 {
        tokio_serial::StopBits::Two
    } else {
        tokio_serial::StopBits::One
    };
    let stream = tokio_serial::new(device.to_string_lossy(), config.baud)
        .data_bits(data_bits)
        .parity(parity)
        .stop_bits(stop_bits)
        .flow_control(tokio_serial::FlowControl::None)
        .open_native_async()
        .map_err(std::io::Error::from)?;
    // Bytes queued before the open (a pty keeps what its writer sent while nobody read; a
    // real UART's tty drops input while closed) have no usable arrival time: read in one
    // burst they would be stamped seconds late. Discard them, as a real port would.
    if let Err(e) = tokio_serial::SerialPort::clear(&stream, tokio_serial::ClearBuffer::Input) {
        tracing::debug!(path = %config.path.display(), error = %e, "input flush after open");
    }
    Ok((stream, device))
}

/// Start a serial task for `config`; events go to `events`. The task ends when `events` is
/// closed or the handle is shut down.
pub fn spawn_serial(config: SerialConfig, events: mpsc::Sender<SerialEvent>) -> SerialHandle {
    let (commands, rx) = mpsc::channel(64);
    let task = tokio::spawn(run(config, events, rx));
    SerialHandle { commands, task }
}

async fn run(
    config: SerialConfig,
    events: mpsc::Sender<SerialEvent>,
    mut commands: mpsc::Receiver<Vec<u8>>,
) {
    let mut backoff = Backoff::new(config.backoff_initial, config.backoff_max, 2.0);
    let mut outages = OutageTracker::default();
    let mut ever_connected = false;
    let mut buf = vec![0u8; config.read_buffer.max(1)];
    loop {
        let (mut stream, device) = match open_port(&config) {
            Ok(s) => s,
            Err(e) => {
                if !ever_connected && backoff.attempts() == 0 {
                    tracing::warn!(path = %config.path.display(), error = %e, "serial open failed");
                }
                tokio::time::sleep(backoff.next_delay()).await;
                if events.is_closed() || commands.is_closed() {
                    return;
                }
                continue;
            }
        };
        backoff.reset();
        let event = if let Some(outage_ns) = outages.up(monotonic_ns()) {
            SerialEvent::Reconnected {
                device: device.clone(),
                outage_ns,
                outages: outages.outages(),
            }
        } else {
            SerialEvent::Connected { device: device.clone() }
        };
        ever_connected = true;
        if events.send(event).await.is_err() {
            return;
        }
        let reason = match connected(&config, &mut stream, &events, &mut commands, &mut buf).await {
            Some(r) => r,
            None => return,
        };
        drop(stream);
        let now = monotonic_ns();
        outages.down(now);
        tracing::warn!(path = %config.path.display(), %reason, "serial device lost");
        if events.send(SerialEvent::Disconnected { reason, at_mono_ns: now }).await.is_err() {
            return;
        }
        tokio::time::sleep(backoff.next_delay()).await;
        if commands.is_closed() {
            return;
        }
    }
}

/// Serve one open port until it fails (`Some(reason)`) or the task should end (`None`).
async fn connected(
    config: &SerialConfig,
    stream: &mut SerialStream,
    events: &mpsc::Sender<SerialEvent>,
    commands: &mut mpsc::Receiver<Vec<u8>>,
    buf: &mut [u8],
) -> Option<DisconnectReason> {
    for cmd in &config.init_commands {
        let issued_mono_ns = monotonic_ns();
        if let Some(reason) = write_command(stream, cmd).await {
            return Some(reason);
        }
        let written_mono_ns = monotonic_ns();
        let ev = SerialEvent::CommandWritten { len: cmd.len(), issued_mono_ns, written_mono_ns };
        events.send(ev).await.ok()?;
    }
    let mut classifier = ReadClassifier::new(config.zero_read_limit);
    loop {
        tokio::select! {
            r = stream.read(buf) => {
                let rx_mono_ns = monotonic_ns();
                match classifier.classify(&r) {
                    ReadVerdict::Data(n) => {
                        let chunk = SerialChunk { bytes: buf[..n].to_vec(), rx_mono_ns };
                        events.send(SerialEvent::Data(chunk)).await.ok()?;
                    }
                    ReadVerdict::Retry => tokio::task::yield_now().await,
                    ReadVerdict::Disconnect(reason) => return Some(reason),
                }
            }
            cmd = commands.recv() => {
                let cmd = cmd?;
                let issued_mono_ns = monotonic_ns();
                if let Some(reason) = write_command(stream, &cmd).await {
                    return Some(reason);
                }
                let written_mono_ns = monotonic_ns();
                let ev = SerialEvent::CommandWritten { len: cmd.len(), issued_mono_ns, written_mono_ns };
                events.send(ev).await.ok()?;
            }
        }
    }
}

async fn write_command(stream: &mut SerialStream, bytes: &[u8]) -> Option<DisconnectReason> {
    let r = AsyncWriteExt::write_all(stream, bytes).await;
    let r = match r {
        Ok(()) => AsyncWriteExt::flush(stream).await,
        Err(e) => Err(e),
    };
    r.err().map(|e| DisconnectReason::Write { errno: e.raw_os_error(), message: e.to_string() })
}
