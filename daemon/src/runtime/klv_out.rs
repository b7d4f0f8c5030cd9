//! `[outputs.klv] udp` / `file`: the live KLV packets ([`crate::klv::live`]) sent from the
//! fusion loop.
//!
//! * **UDP** (unicast or multicast, IPv4 or IPv6): a non-blocking socket bound to an ephemeral
//!   port. `transport = "klv"`: one ST 0601 packet per datagram. `transport = "ts"`: the
//!   exposure's 188-byte TS packets ([`crate::klv::ts`], PAT/PMT every 100 ms of PTS) in
//!   datagrams of at most 7 (1316 bytes, the usual payload of TS over UDP: it fits an
//!   Ethernet MTU; ST 1402), sent at once — never held back for the next exposure. A send
//!   that fails (full socket buffer, unreachable network) drops that datagram and is counted,
//!   nothing waits.
//! * **File**: opened for appending at start; the packets (or the TS packets) back to back,
//!   buffered and flushed on every engine tick (100 ms). Write errors are counted.
//!
//! The counters go into HEALTH (`klv`), a failure is logged at the 1st, 2nd, 4th, 8th… time.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;

use crate::klv::live::KlvPacket;
use crate::klv::ts::{PACKET, TsWriter};
use crate::service::config::{KlvOutput, KlvTransport};
use crate::service::gpsd_json::KlvHealth;

/// TS packets per UDP datagram.
pub const TS_PER_DATAGRAM: usize = 7;

/// Why the KLV output could not start.
#[derive(Debug, thiserror::Error)]
pub enum KlvOutError {
    /// `udp` did not resolve to an address.
    #[error("outputs.klv.udp {addr:?}: {why}")]
    Resolve {
        /// The configured `HOST:PORT`.
        addr: String,
        /// Why.
        why: String,
    },
    /// Socket or file.
    #[error("outputs.klv: {what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The error.
        source: std::io::Error,
    },
}

/// The live KLV destinations and their counters.
#[derive(Debug)]
pub struct KlvSender {
    udp: Option<(UdpSocket, SocketAddr)>,
    file: Option<(PathBuf, BufWriter<File>)>,
    ts: Option<TsWriter>,
    health: KlvHealth,
    scratch: Vec<u8>,
}

fn io_err(what: String) -> impl FnOnce(std::io::Error) -> KlvOutError {
    move |source| KlvOutError::Io { what, source }
}

/// Resolves `HOST:PORT` (first address).
fn resolve(addr: &str) -> Result<SocketAddr, KlvOutError> {
    let err = |why: String| KlvOutError::Resolve { addr: addr.to_string(), why };
    addr.to_socket_addrs()
        .map_err(|e| err(e.to_string()))?
        .next()
        .ok_or_else(|| err("no address".into()))
}

impl KlvSender {
    /// Opens the destinations of `cfg` (none configured: a sender that sends nothing).
    pub fn open(cfg: &KlvOutput) -> Result<Self, KlvOutError> {
        let udp = match &cfg.udp {
            None => None,
            Some(a) => {
                let to = resolve(a)?;
                let local: IpAddr = match to {
                    SocketAddr::V4(_) => Ipv4Addr::UNSPECIFIED.into(),
                    SocketAddr::V6(_) => Ipv6Addr::UNSPECIFIED.into(),
                };
                let s = UdpSocket::bind((local, 0)).map_err(io_err(format!("binding for {a}")))?;
                s.set_nonblocking(true).map_err(io_err("non-blocking socket".into()))?;
                match to.ip() {
                    IpAddr::V4(ip) if ip.is_multicast() => {
                        s.set_multicast_ttl_v4(cfg.multicast_ttl)
                            .map_err(io_err("multicast TTL".into()))?;
                        s.set_multicast_loop_v4(true).map_err(io_err("multicast loop".into()))?;
                    }
                    IpAddr::V6(ip) if ip.is_multicast() => {
                        s.set_multicast_loop_v6(true).map_err(io_err("multicast loop".into()))?;
                    }
                    _ => {}
                }
                tracing::info!("KLV ({:?}) to udp {to}", cfg.transport);
                Some((s, to))
            }
        };
        let file = match &cfg.file {
            None => None,
            Some(p) => {
                let f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(io_err(format!("opening {}", p.display())))?;
                tracing::info!("KLV ({:?}) appended to {}", cfg.transport, p.display());
                Some((p.clone(), BufWriter::with_capacity(64 * 1024, f)))
            }
        };
        let ts = (cfg.transport == KlvTransport::Ts).then(TsWriter::new);
        Ok(Self { udp, file, ts, health: KlvHealth::default(), scratch: Vec::new() })
    }

    /// Whether anything is configured.
    pub fn is_active(&self) -> bool {
        self.udp.is_some() || self.file.is_some()
    }

    /// Sends one packet to every destination; never blocks on the network, failures counted.
    pub fn send(&mut self, p: &KlvPacket) {
        if !self.is_active() {
            return;
        }
        self.health.packets += 1;
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let chunk = match &mut self.ts {
            Some(w) => {
                w.write_klv(p.mid_gps_ns, &p.bytes, &mut buf);
                TS_PER_DATAGRAM * PACKET
            }
            None => {
                buf.extend_from_slice(&p.bytes);
                buf.len().max(1)
            }
        };
        if let Some((s, to)) = &self.udp {
            for d in buf.chunks(chunk) {
                match s.send_to(d, *to) {
                    Ok(_) => self.health.sent += 1,
                    Err(e) => {
                        self.health.dropped += 1;
                        if self.health.dropped.is_power_of_two() {
                            tracing::warn!(
                                "KLV to udp {to}: {e} ({} datagrams dropped)",
                                self.health.dropped
                            );
                        }
                    }
                }
            }
        }
        if let Some((path, f)) = &mut self.file {
            match f.write_all(&buf) {
                Ok(()) => self.health.file_bytes += buf.len() as u64,
                Err(e) => {
                    self.health.file_errors += 1;
                    if self.health.file_errors.is_power_of_two() {
                        tracing::warn!(
                            "KLV to {}: {e} ({} write errors)",
                            path.display(),
                            self.health.file_errors
                        );
                    }
                }
            }
        }
        self.scratch = buf;
    }

    /// Flushes the file (the engine tick calls this).
    pub fn flush(&mut self) {
        if let Some((path, f)) = &mut self.file
            && let Err(e) = f.flush()
        {
            self.health.file_errors += 1;
            if self.health.file_errors.is_power_of_two() {
                tracing::warn!(
                    "KLV to {}: {e} ({} write errors)",
                    path.display(),
                    self.health.file_errors
                );
            }
        }
    }

    /// The counters, for HEALTH; `None` when nothing is configured.
    pub fn health(&self) -> Option<KlvHealth> {
        self.is_active().then_some(self.health)
    }
}

impl Drop for KlvSender {
    fn drop(&mut self) {
        self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(n: usize, t: i64) -> KlvPacket {
        KlvPacket { mid_gps_ns: t, bytes: (0..n).map(|i| i as u8).collect() }
    }

    #[test]
    fn klv_is_one_datagram_per_packet_and_ts_at_most_seven_ts_packets() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(std::time::Duration::from_secs(5))).unwrap();
        let addr = rx.local_addr().unwrap().to_string();
        let mut buf = [0u8; 65536];

        let cfg = KlvOutput { udp: Some(addr.clone()), ..KlvOutput::default() };
        let mut s = KlvSender::open(&cfg).unwrap();
        s.send(&packet(300, 1_000_000_000));
        let n = rx.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], &packet(300, 0).bytes[..]);

        let cfg =
            KlvOutput { udp: Some(addr), transport: KlvTransport::Ts, ..KlvOutput::default() };
        let mut s = KlvSender::open(&cfg).unwrap();
        // PAT + PMT + a PES of 1500 bytes (9 TS packets): 11 TS packets → 7 + 4.
        s.send(&packet(1500, 1_000_000_000));
        let sizes: Vec<usize> = (0..2).map(|_| rx.recv(&mut buf).unwrap()).collect();
        assert_eq!(sizes, [7 * PACKET, 4 * PACKET]);
        let h = s.health().unwrap();
        assert_eq!((h.packets, h.sent, h.dropped), (1, 2, 0));
    }

    #[test]
    fn the_file_is_appended_to() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.klv");
        std::fs::write(&path, b"old").unwrap();
        let cfg = KlvOutput { file: Some(path.clone()), ..KlvOutput::default() };
        {
            let mut s = KlvSender::open(&cfg).unwrap();
            s.send(&packet(5, 0));
            s.send(&packet(3, 0));
        }
        assert_eq!(std::fs::read(&path).unwrap(), [b'o', b'l', b'd', 0, 1, 2, 3, 4, 0, 1, 2]);
    }

    #[test]
    fn nothing_configured_sends_nothing() {
        let mut s = KlvSender::open(&KlvOutput::default()).unwrap();
        s.send(&packet(5, 0));
        assert!(s.health().is_none());
    }
}
