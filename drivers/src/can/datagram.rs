//! A CAN bus for hosts without CAN: UDP datagrams on 127.0.0.1, peers found through a directory.
//!
//! # Bus
//!
//! A *bus* is a directory. Every endpoint binds a UDP socket on `127.0.0.1` (ephemeral port) and
//! announces itself with a file `<dir>/<name>.ep` whose content is one line `<port> <pid>\n`.
//! Sending a frame means sending one datagram to every other endpoint listed in the directory
//! (the list is re-read at most every [`PEER_RESCAN_NS`]; files of dead processes are skipped).
//! Like a real bus, a sender does not see its own frames (the SYNC path takes its own send time
//! as the sample instant, unless the bus confirms SYNCs: below), and a reader too slow to drain its socket
//! loses frames (the kernel drops datagrams when the receive buffer is full; sequence numbers
//! make the loss visible). UDP rather than Unix datagrams because Linux caps an unconnected
//! Unix datagram receiver at `net.unix.max_dgram_qlen` (10) queued datagrams, far too few for a
//! 10 kHz bus; a UDP socket queues up to its receive buffer.
//!
//! # SYNC confirmations: the wire time of a SYNC another endpoint sent
//!
//! An endpoint that models the bus in time (podsim's real-time bus when the host produces SYNC)
//! announces ` confirm-sync` after the pid (`<port> <pid> confirm-sync\n`,
//! [`DatagramEndpoint::announce_sync_confirmations`]). It answers each SYNC frame it places on
//! its modelled bus with one datagram back to that SYNC's sender only: the same frame, flag
//! bit 3 (*confirmation*) set, and its time field = the SYNC's last bit on the modelled wire,
//! which is later than the send when a frame already on the bus held the SYNC back. That is
//! what SocketCAN's loopback (`recv_own_msgs`, `MSG_CONFIRM`) gives a SYNC producer: the
//! transmit-complete stamp. A SYNC producer whose bus has such an endpoint
//! ([`DatagramEndpoint::sync_confirmed`]) waits for the confirmation instead of taking its
//! send time. Confirmations are outside the sequence numbering: they carry sequence 0 and do
//! not count as frames the other endpoints missed.
//!
//! # A test transport: who may send
//!
//! This bus stands in for a CAN controller on hosts without one (podsim, tests, a bridge); it is
//! not a security boundary. A receiver accepts a datagram only from a *registered* endpoint: a
//! port announced in the directory by a live process. A datagram from any other local port is
//! dropped and counted ([`DatagramEndpoint::unregistered`]) — an unknown source makes the
//! receiver re-read the directory (at most every [`UNKNOWN_RESCAN_NS`]) so a peer that has just
//! joined is heard at once. Who may join is whoever may write the directory: it is created
//! with mode 0770. Per-sender state (sequence numbers) is kept for registered endpoints only,
//! so a flood of source addresses costs no memory.
//!
//! # Wire format (version 1), 32 bytes, little-endian
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"PCAN"` |
//! | 4 | 1 | version = 1 |
//! | 5 | 1 | flags: bit 0 extended id, bit 1 remote (RTR), bit 2 error frame, bit 3 confirmation (the receiver's own frame, back from a bus model, stamped at its wire time); others 0 |
//! | 6 | 1 | data length code 0..=8 |
//! | 7 | 1 | reserved, 0 |
//! | 8 | 4 | identifier (u32; 11 or 29 bits, error class bits for error frames; no flag bits) |
//! | 12 | 8 | data bytes (unused bytes 0) |
//! | 20 | 8 | the frame's wire time on the sender's `CLOCK_MONOTONIC`, ns (i64): the send instant, or — for an emulated bus that schedules its frames — the model's last-bit instant, never after the send |
//! | 28 | 4 | sender's frame sequence number (u32, wraps), for loss counting |
//!
//! A receiver stamps each datagram with its own `CLOCK_MONOTONIC` right after `recv` returns.
//! Datagrams of another length, magic or version are counted and dropped.

use std::collections::HashMap;
use std::io;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use protocols::can::CanFrame;
use tokio::net::UdpSocket;

use crate::clock::monotonic_ns;

/// Size of one datagram.
pub const WIRE_LEN: usize = 32;
/// The magic at offset 0.
pub const MAGIC: [u8; 4] = *b"PCAN";
/// Wire format version.
pub const VERSION: u8 = 1;
/// How often the peer directory is re-read, at most, ns.
pub const PEER_RESCAN_NS: i64 = 50_000_000;
/// How often a datagram from an unregistered port makes the receiver re-read the directory,
/// at most, ns (a flood of them costs at most one directory read per interval).
pub const UNKNOWN_RESCAN_NS: i64 = 1_000_000;

const FLAG_EXT: u8 = 0x01;
const FLAG_RTR: u8 = 0x02;
const FLAG_ERR: u8 = 0x04;
const FLAG_CONFIRM: u8 = 0x08;

/// The token after the pid in an endpoint's `.ep` line saying it confirms SYNCs.
pub const CONFIRM_SYNC_TOKEN: &str = "confirm-sync";

/// One datagram's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireFrame {
    /// The frame.
    pub frame: CanFrame,
    /// Sender's `CLOCK_MONOTONIC` at send, ns.
    pub sender_mono_ns: i64,
    /// Sender's sequence number (0 on a confirmation, which is outside the numbering).
    pub sequence: u32,
    /// A confirmation: the receiver's own frame, back from a bus model, `sender_mono_ns` its
    /// last bit on the modelled wire.
    pub confirm: bool,
}

/// Why a datagram was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Not 32 bytes.
    #[error("datagram of {0} bytes, expected {WIRE_LEN}")]
    Length(usize),
    /// Wrong magic.
    #[error("bad magic")]
    Magic,
    /// Unknown version.
    #[error("unsupported version {0}")]
    Version(u8),
    /// Flags, length or identifier do not make a valid frame.
    #[error("invalid frame: {0}")]
    Frame(String),
}

/// Encode a frame.
pub fn encode(w: &WireFrame) -> [u8; WIRE_LEN] {
    let f = &w.frame;
    let mut b = [0u8; WIRE_LEN];
    b[0..4].copy_from_slice(&MAGIC);
    b[4] = VERSION;
    b[5] = (if f.is_extended() { FLAG_EXT } else { 0 })
        | (if f.is_remote() { FLAG_RTR } else { 0 })
        | (if f.is_error() { FLAG_ERR } else { 0 })
        | (if w.confirm { FLAG_CONFIRM } else { 0 });
    b[6] = f.len() as u8;
    b[8..12].copy_from_slice(&f.id().to_le_bytes());
    b[12..12 + f.data().len()].copy_from_slice(f.data());
    b[20..28].copy_from_slice(&w.sender_mono_ns.to_le_bytes());
    b[28..32].copy_from_slice(&w.sequence.to_le_bytes());
    b
}

/// Decode a datagram.
pub fn decode(b: &[u8]) -> Result<WireFrame, WireError> {
    if b.len() != WIRE_LEN {
        return Err(WireError::Length(b.len()));
    }
    if b[0..4] != MAGIC {
        return Err(WireError::Magic);
    }
    if b[4] != VERSION {
        return Err(WireError::Version(b[4]));
    }
    let flags = b[5];
    if flags & !(FLAG_EXT | FLAG_RTR | FLAG_ERR | FLAG_CONFIRM) != 0 {
        return Err(WireError::Frame(format!("unknown flags {flags:#x}")));
    }
    let len = b[6];
    if len > 8 {
        return Err(WireError::Frame(format!("length {len}")));
    }
    let id = u32::from_le_bytes(b[8..12].try_into().expect("4 bytes"));
    let data = &b[12..12 + len as usize];
    let frame = if flags & FLAG_ERR != 0 {
        CanFrame::error_frame(id, data)
    } else if flags & FLAG_RTR != 0 {
        CanFrame::remote(id, flags & FLAG_EXT != 0, len)
    } else {
        CanFrame::new(id, flags & FLAG_EXT != 0, data)
    }
    .map_err(|e| WireError::Frame(e.to_string()))?;
    Ok(WireFrame {
        frame,
        sender_mono_ns: i64::from_le_bytes(b[20..28].try_into().expect("8 bytes")),
        sequence: u32::from_le_bytes(b[28..32].try_into().expect("4 bytes")),
        confirm: flags & FLAG_CONFIRM != 0,
    })
}

/// One frame received from the datagram bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DatagramRx {
    /// What the sender sent.
    pub wire: WireFrame,
    /// Receiver's `CLOCK_MONOTONIC` right after `recv`, ns.
    pub rx_mono_ns: i64,
    /// Frames from this sender missing before this one (sequence gap; 0 on a confirmation).
    pub lost_before: u32,
    /// Who sent it.
    pub from: SocketAddr,
}

#[derive(Debug, Default)]
struct Peers {
    addrs: Vec<SocketAddr>,
    /// Whether a live peer announces SYNC confirmations.
    confirming: bool,
    scanned_at_ns: Option<i64>,
}

/// What a directory scan found.
struct Scan {
    addrs: Vec<SocketAddr>,
    confirming: bool,
}

/// One endpoint on a datagram bus.
#[derive(Debug)]
pub struct DatagramEndpoint {
    socket: UdpSocket,
    dir: PathBuf,
    name: String,
    announce: PathBuf,
    port: u16,
    peers: Mutex<Peers>,
    sequence: AtomicU32,
    last_seq: Mutex<HashMap<SocketAddr, u32>>,
    rejected: AtomicU64,
    unregistered: AtomicU64,
}

fn pid_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

impl DatagramEndpoint {
    /// Join the bus in `dir` (created if missing) as `name` (unique on the bus).
    pub async fn join(dir: impl AsRef<Path>, name: &str) -> io::Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        if !dir.is_dir() {
            use std::os::unix::fs::DirBuilderExt;
            // Who may write the directory may join the bus: owner and group only.
            use std::os::unix::fs::PermissionsExt;
            std::fs::DirBuilder::new().recursive(true).mode(0o770).create(&dir)?;
            // (the umask may have taken group write away)
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o770))?;
        }
        let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).await?;
        let port = socket.local_addr()?.port();
        let announce = dir.join(format!("{name}.ep"));
        let tmp = dir.join(format!(".{name}.ep.tmp"));
        std::fs::write(&tmp, format!("{port} {}\n", std::process::id()))?;
        std::fs::rename(&tmp, &announce)?;
        Ok(Self {
            socket,
            dir,
            name: name.to_owned(),
            announce,
            port,
            peers: Mutex::new(Peers::default()),
            sequence: AtomicU32::new(0),
            last_seq: Mutex::new(HashMap::new()),
            rejected: AtomicU64::new(0),
            unregistered: AtomicU64::new(0),
        })
    }

    /// This endpoint's name on the bus.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Datagrams dropped because they were not valid frames.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    /// Senders whose sequence numbers are tracked (the registered endpoints heard from).
    pub fn tracked_senders(&self) -> usize {
        self.last_seq.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Datagrams dropped because their source is no registered endpoint of the bus.
    pub fn unregistered(&self) -> u64 {
        self.unregistered.load(Ordering::Relaxed)
    }

    /// Whether `from` is a registered endpoint; an unknown source re-reads the directory (at
    /// most every [`UNKNOWN_RESCAN_NS`]). Rescans forget the sequence state of endpoints gone.
    fn registered(&self, from: SocketAddr) -> bool {
        let now = monotonic_ns();
        let mut p = self.peers.lock().unwrap_or_else(|e| e.into_inner());
        if p.addrs.contains(&from) {
            return true;
        }
        if p.scanned_at_ns.is_some_and(|t| now - t < UNKNOWN_RESCAN_NS) {
            return false;
        }
        if let Ok(scan) = self.scan() {
            p.addrs = scan.addrs;
            p.confirming = scan.confirming;
            p.scanned_at_ns = Some(now);
            self.forget_gone(&p.addrs);
        }
        p.addrs.contains(&from)
    }

    fn forget_gone(&self, peers: &[SocketAddr]) {
        let mut seqs = self.last_seq.lock().unwrap_or_else(|e| e.into_inner());
        seqs.retain(|a, _| peers.contains(a));
    }

    fn scan(&self) -> io::Result<Scan> {
        let mut out = Vec::new();
        let mut confirming = false;
        for e in std::fs::read_dir(&self.dir)? {
            let path = e?.path();
            if path.extension().is_none_or(|x| x != "ep") || path == self.announce {
                continue;
            }
            let Ok(text) = std::fs::read_to_string(&path) else { continue };
            let mut it = text.split_whitespace();
            let (Some(Ok(port)), Some(Ok(pid))) =
                (it.next().map(str::parse::<u16>), it.next().map(str::parse::<u32>))
            else {
                continue;
            };
            if port == self.port || !pid_alive(pid) {
                continue;
            }
            confirming |= it.next() == Some(CONFIRM_SYNC_TOKEN);
            out.push(SocketAddr::from((Ipv4Addr::LOCALHOST, port)));
        }
        Ok(Scan { addrs: out, confirming })
    }

    fn peers(&self) -> io::Result<Vec<SocketAddr>> {
        Ok(self.fresh_peers()?.addrs.clone())
    }

    /// The peer list, re-read when older than [`PEER_RESCAN_NS`].
    fn fresh_peers(&self) -> io::Result<std::sync::MutexGuard<'_, Peers>> {
        let now = monotonic_ns();
        let mut p = self.peers.lock().unwrap_or_else(|e| e.into_inner());
        if p.scanned_at_ns.is_none_or(|t| now - t > PEER_RESCAN_NS) {
            let scan = self.scan()?;
            p.addrs = scan.addrs;
            p.confirming = scan.confirming;
            p.scanned_at_ns = Some(now);
            self.forget_gone(&p.addrs);
        }
        Ok(p)
    }

    /// Whether a live endpoint of the bus confirms the SYNCs others send (module docs): a SYNC
    /// producer then takes the SYNC's wire time from the confirmation, not its send time.
    pub fn sync_confirmed(&self) -> io::Result<bool> {
        Ok(self.fresh_peers()?.confirming)
    }

    /// Announce that this endpoint confirms every SYNC another endpoint sends
    /// ([`confirm`](Self::confirm)); a bus model does this when it starts answering the host's
    /// SYNCs.
    pub fn announce_sync_confirmations(&self) -> io::Result<()> {
        let tmp = self.dir.join(format!(".{}.ep.tmp", self.name));
        std::fs::write(
            &tmp,
            format!("{} {} {CONFIRM_SYNC_TOKEN}\n", self.port, std::process::id()),
        )?;
        std::fs::rename(&tmp, &self.announce)
    }

    /// Send `frame` back to `to`, the endpoint that sent it, as a confirmation stamped with its
    /// last bit on the modelled wire, `wire_mono_ns` (`CLOCK_MONOTONIC`; clamped to now).
    pub async fn confirm(
        &self,
        frame: &CanFrame,
        wire_mono_ns: i64,
        to: SocketAddr,
    ) -> io::Result<()> {
        let sender_mono_ns = wire_mono_ns.min(monotonic_ns());
        let bytes =
            encode(&WireFrame { frame: *frame, sender_mono_ns, sequence: 0, confirm: true });
        match self.socket.send_to(&bytes, to).await {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(e),
        }
    }

    /// Send a frame to every other endpoint; returns the send time stamped into it (ns,
    /// `CLOCK_MONOTONIC`).
    pub async fn send(&self, frame: &CanFrame) -> io::Result<i64> {
        self.send_stamped(frame, monotonic_ns()).await
    }

    /// Send a frame stamped with its wire time `wire_mono_ns` (`CLOCK_MONOTONIC`): what an
    /// emulated bus does when a frame's last bit was due at `wire_mono_ns` and the sending
    /// thread got to it later — the stamp then says when the frame was on the wire, as a CAN
    /// controller's receive stamp would, not when a busy process sent it. A stamp in the future
    /// is clamped to now. Returns the stamp.
    pub async fn send_stamped(&self, frame: &CanFrame, wire_mono_ns: i64) -> io::Result<i64> {
        let peers = self.peers()?;
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed);
        let sender_mono_ns = wire_mono_ns.min(monotonic_ns());
        let bytes = encode(&WireFrame { frame: *frame, sender_mono_ns, sequence, confirm: false });
        for peer in peers {
            match self.socket.send_to(&bytes, peer).await {
                Ok(_) => {}
                // a peer that went away between scans
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(e),
            }
        }
        Ok(sender_mono_ns)
    }

    /// Receive the next valid frame.
    pub async fn recv(&self) -> io::Result<DatagramRx> {
        let mut buf = [0u8; 64];
        loop {
            let (n, from) = match self.socket.recv_from(&mut buf).await {
                Ok(x) => x,
                // ICMP port unreachable from an earlier send to a dead peer
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e),
            };
            let rx_mono_ns = monotonic_ns();
            if !self.registered(from) {
                let k = self.unregistered.fetch_add(1, Ordering::Relaxed) + 1;
                if k.is_power_of_two() {
                    tracing::warn!(
                        %from,
                        count = k,
                        "datagram CAN bus: dropped a datagram from an unregistered port"
                    );
                }
                continue;
            }
            match decode(&buf[..n]) {
                Ok(wire) if wire.confirm => {
                    return Ok(DatagramRx { wire, rx_mono_ns, lost_before: 0, from });
                }
                Ok(wire) => {
                    let mut seqs = self.last_seq.lock().unwrap_or_else(|e| e.into_inner());
                    let lost_before = match seqs.insert(from, wire.sequence) {
                        Some(prev) => wire.sequence.wrapping_sub(prev).wrapping_sub(1),
                        None => 0,
                    };
                    // a restarted sender (sequence went back) is not a loss of 4 billion
                    let lost_before = if lost_before > u32::MAX / 2 { 0 } else { lost_before };
                    return Ok(DatagramRx { wire, rx_mono_ns, lost_before, from });
                }
                Err(e) => {
                    self.rejected.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!(error = %e, "rejected datagram");
                }
            }
        }
    }
}

impl Drop for DatagramEndpoint {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.announce);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_layout_by_hand() {
        let f = CanFrame::standard(0x185, &[0xDE, 0xAD, 0xBE]).unwrap();
        let b = encode(&WireFrame {
            frame: f,
            sender_mono_ns: 0x0102_0304_0506_0708,
            sequence: 7,
            confirm: false,
        });
        let expect: [u8; 32] = [
            b'P', b'C', b'A', b'N', 1, 0, 3, 0, 0x85, 0x01, 0, 0, 0xDE, 0xAD, 0xBE, 0, 0, 0, 0, 0,
            0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, 7, 0, 0, 0,
        ];
        assert_eq!(b, expect);
        assert_eq!(decode(&b).unwrap().frame, f);
    }

    #[test]
    fn round_trips_all_kinds() {
        for f in [
            CanFrame::new(0x1ABC_DEF0, true, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            CanFrame::remote(0x701, false, 1).unwrap(),
            CanFrame::error_frame(0x40 | 0x200, &[0, 0, 0, 0, 0, 0, 200, 3]).unwrap(),
            CanFrame::standard(0x080, &[]).unwrap(),
        ] {
            for confirm in [false, true] {
                let w = WireFrame { frame: f, sender_mono_ns: -5, sequence: u32::MAX, confirm };
                assert_eq!(decode(&encode(&w)).unwrap(), w);
            }
        }
    }

    #[test]
    fn rejects_garbage() {
        assert_eq!(decode(&[0; 31]), Err(WireError::Length(31)));
        let good = encode(&WireFrame {
            frame: CanFrame::standard(1, &[]).unwrap(),
            sender_mono_ns: 0,
            sequence: 0,
            confirm: false,
        });
        let mut b = good;
        b[0] = b'X';
        assert_eq!(decode(&b), Err(WireError::Magic));
        let mut b = good;
        b[4] = 2;
        assert_eq!(decode(&b), Err(WireError::Version(2)));
        let mut b = good;
        b[6] = 9;
        assert!(matches!(decode(&b), Err(WireError::Frame(_))));
        let mut b = good;
        b[8..12].copy_from_slice(&0x800u32.to_le_bytes()); // too big for a standard id
        assert!(matches!(decode(&b), Err(WireError::Frame(_))));
        let mut b = good;
        b[5] = 0x80;
        assert!(matches!(decode(&b), Err(WireError::Frame(_))));
    }
}
