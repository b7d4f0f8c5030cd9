//! chrony SOCK refclock feed: GPS time samples as `struct sock_sample` datagrams.
//!
//! chronyd creates the socket (`refclock SOCK <path>`) and reads one sample per datagram; the
//! layout (chrony's `refclock_sock.c`, native byte order, 40 bytes on 64-bit Linux):
//!
//! ```text
//! struct timeval tv;   // system time of the measurement  (i64 tv_sec, i64 tv_usec)
//! double offset;       // true time − system time, s
//! int pulse;           // non-zero: a PPS-like sample, seconds come from another source
//! int leap;            // 0 normal, 1 insert leap second, 2 delete
//! int _pad;
//! int magic;           // 0x534f434b ("SOCK")
//! ```
//!
//! podd sends one sample per host PPS edge (or per POS time message before PPS locks): `tv` is
//! the host CLOCK_REALTIME at the event, `offset` the event's true UTC (from its GPS time and the
//! leap-second count) minus that. Sending never blocks: the socket is non-blocking and a sample
//! that cannot be sent (chronyd not running, buffer full) is counted and dropped.
//!
//! chrony.conf (Debian: `/etc/chrony/chrony.conf`; the path must match `outputs.chrony_sock`):
//!
//! ```text
//! # podd's GPS time; chronyd creates the socket, podd (group podd) writes to it.
//! refclock SOCK /run/chrony/podd.sock refid PODD poll 2 precision 1e-6 offset 0.0
//! ```
//!
//! With a kernel PPS from the same receiver, let chrony use the pulse and podd only number the
//! seconds: `refclock PPS /dev/pps0 lock PODD refid PPS` beside the line above, and mark PODD
//! `noselect`.
//!
//! Permissions: sending needs write permission on the socket file, and chronyd creates it with
//! its umask (mode 0755 under the usual 022, owner root), so a podd not running as root cannot
//! send. With the shipped unit (DynamicUser, group `podd`), give the socket to podd after
//! chronyd starts, e.g. a drop-in `/etc/systemd/system/chrony.service.d/podd.conf`:
//!
//! ```text
//! [Service]
//! ExecStartPost=/bin/sh -c 'sleep 1; chgrp podd /run/chrony/podd.sock && chmod g+w /run/chrony/podd.sock'
//! ```
//!
//! (or run chronyd with `UMask=0002` and podd in chronyd's group). [`ChronySock::send`] reports
//! `PermissionDenied` when this is missing.

use std::io;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};

use protocols::time::NS_PER_S;

/// `SOCK_MAGIC` of chrony's refclock_sock.c.
pub const SOCK_MAGIC: i32 = 0x534f_434b;
/// Size of `struct sock_sample` on 64-bit Linux.
pub const SOCK_SAMPLE_LEN: usize = 40;

/// Leap-second warning carried with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Leap {
    /// No leap second pending.
    #[default]
    Normal = 0,
    /// A second is inserted at the end of this UTC day.
    Insert = 1,
    /// A second is deleted at the end of this UTC day.
    Delete = 2,
}

/// One refclock sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SockSample {
    /// Host CLOCK_REALTIME at the event, ns since the Unix epoch.
    pub system_unix_ns: i64,
    /// True time − system time at the event, s.
    pub offset_s: f64,
    /// A pulse sample (only the sub-second part is meaningful).
    pub pulse: bool,
    /// Leap-second warning.
    pub leap: Leap,
}

impl SockSample {
    /// A sample from an event's GPS time and the host realtime clock at the same event.
    /// `leap_s` is GPS − UTC.
    pub fn from_gps(gps_ns: i64, system_unix_ns: i64, leap_s: i32, leap: Leap) -> Self {
        let true_unix_ns = protocols::time::gps_to_unix_ns(gps_ns, leap_s);
        SockSample {
            system_unix_ns,
            offset_s: (true_unix_ns - system_unix_ns) as f64 * 1e-9,
            pulse: false,
            leap,
        }
    }

    /// The datagram: `struct sock_sample` in native byte order.
    pub fn to_bytes(&self) -> [u8; SOCK_SAMPLE_LEN] {
        let sec = self.system_unix_ns.div_euclid(NS_PER_S);
        let usec = self.system_unix_ns.rem_euclid(NS_PER_S) / 1000;
        let mut b = [0u8; SOCK_SAMPLE_LEN];
        b[0..8].copy_from_slice(&sec.to_ne_bytes());
        b[8..16].copy_from_slice(&usec.to_ne_bytes());
        b[16..24].copy_from_slice(&self.offset_s.to_ne_bytes());
        b[24..28].copy_from_slice(&i32::from(self.pulse).to_ne_bytes());
        b[28..32].copy_from_slice(&(self.leap as i32).to_ne_bytes());
        b[32..36].copy_from_slice(&0i32.to_ne_bytes());
        b[36..40].copy_from_slice(&SOCK_MAGIC.to_ne_bytes());
        b
    }
}

/// Sends samples to chronyd's socket, never blocking; reconnects after chronyd restarts.
#[derive(Debug)]
pub struct ChronySock {
    path: PathBuf,
    sock: Option<UnixDatagram>,
    sent: u64,
    failed: u64,
}

impl ChronySock {
    /// A sender for `path` (chronyd need not be running yet).
    pub fn new(path: &Path) -> Self {
        ChronySock { path: path.to_path_buf(), sock: None, sent: 0, failed: 0 }
    }

    /// Sends one sample. An error (no chronyd, socket full) is counted and returned; the next
    /// call tries to reconnect.
    pub fn send(&mut self, sample: &SockSample) -> io::Result<()> {
        let r = self.try_send(sample);
        match &r {
            Ok(()) => self.sent += 1,
            Err(_) => {
                self.failed += 1;
                self.sock = None;
            }
        }
        r
    }

    fn try_send(&mut self, sample: &SockSample) -> io::Result<()> {
        if self.sock.is_none() {
            let s = UnixDatagram::unbound()?;
            s.set_nonblocking(true)?;
            s.connect(&self.path)?;
            self.sock = Some(s);
        }
        let Some(s) = &self.sock else { unreachable!("connected above") };
        let n = s.send(&sample.to_bytes())?;
        if n != SOCK_SAMPLE_LEN {
            return Err(io::Error::new(io::ErrorKind::WriteZero, "short datagram"));
        }
        Ok(())
    }

    /// Samples sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Samples that could not be sent.
    pub fn failed(&self) -> u64 {
        self.failed
    }
}
