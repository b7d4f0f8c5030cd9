//! SocketCAN transport: a raw socket for traffic (kernel filters, all error classes, kernel
//! receive timestamps) and, when SYNC is produced, a second raw socket that sends SYNC and
//! receives its own SYNC frames back (`CAN_RAW_RECV_OWN_MSGS`) with their kernel timestamp —
//! the instant the frame went through the stack, which is the gimbal's sample instant.
//!
//! Kernel stamps are `CLOCK_REALTIME` (SO_TIMESTAMPING software RX, falling back to
//! SO_TIMESTAMPNS); they are moved onto `CLOCK_MONOTONIC` through a [`SharedOffset`].

use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::time::SystemTime;

use protocols::can::CanFrame;
use socketcan::tokio::CanSocket;
use socketcan::{CanTimestamps, EmbeddedFrame, Frame, Socket, SocketOptions};
use tokio::io::Interest;
use tokio::io::unix::AsyncFd;

use super::filter::CanFilter;
use super::received::{Received, StampSource};
use crate::clock::{ClockStep, SharedOffset, monotonic_ns};

/// Convert to the kernel's frame type.
pub fn to_socketcan(f: &CanFrame) -> socketcan::CanFrame {
    let mut raw = socketcan::frame::can_frame_default();
    let mut id = f.id();
    if f.is_error() {
        id = (id & libc::CAN_ERR_MASK) | libc::CAN_ERR_FLAG;
    } else {
        if f.is_extended() {
            id |= libc::CAN_EFF_FLAG;
        }
        if f.is_remote() {
            id |= libc::CAN_RTR_FLAG;
        }
    }
    raw.can_id = id;
    raw.can_dlc = f.len() as u8;
    raw.data[..f.data().len()].copy_from_slice(f.data());
    socketcan::CanFrame::from(raw)
}

/// Convert from the kernel's frame type.
pub fn from_socketcan(f: &socketcan::CanFrame) -> Option<CanFrame> {
    let word = f.id_word();
    if word & libc::CAN_ERR_FLAG != 0 {
        return CanFrame::error_frame(word & libc::CAN_ERR_MASK, f.data()).ok();
    }
    let ext = word & libc::CAN_EFF_FLAG != 0;
    let id = if ext { word & libc::CAN_EFF_MASK } else { word & libc::CAN_SFF_MASK };
    if word & libc::CAN_RTR_FLAG != 0 {
        return CanFrame::remote(id, ext, f.dlc().min(8) as u8).ok();
    }
    CanFrame::new(id, ext, f.data()).ok()
}

fn realtime_ns(t: SystemTime) -> Option<i64> {
    let d = t.duration_since(SystemTime::UNIX_EPOCH).ok()?;
    i64::try_from(d.as_nanos()).ok()
}

/// Whether `/sys/class/net/<iface>/flags` has IFF_UP.
pub fn interface_is_up(iface: &str) -> bool {
    std::fs::read_to_string(format!("/sys/class/net/{iface}/flags"))
        .ok()
        .and_then(|s| u32::from_str_radix(s.trim().trim_start_matches("0x"), 16).ok())
        .is_some_and(|f| f & libc::IFF_UP as u32 != 0)
}

fn enable_stamps(s: &CanSocket) -> io::Result<()> {
    s.set_recv_timestamp(true)?;
    s.set_timestamping(
        socketcan::timestamp::SOF_TIMESTAMPING_RX_SOFTWARE
            | socketcan::timestamp::SOF_TIMESTAMPING_SOFTWARE
            | socketcan::timestamp::SOF_TIMESTAMPING_OPT_CMSG,
    )
}

/// Receive buffer asked for on the traffic socket: at 10 kHz and ~800 bytes of kernel
/// accounting per CAN skb, 4 MiB holds about half a second of traffic.
pub const RCVBUF_BYTES: i32 = 4 << 20;

/// Raise SO_RCVBUF: SO_RCVBUFFORCE when privileged, else SO_RCVBUF (capped by rmem_max).
fn grow_receive_buffer(s: &CanSocket, bytes: i32) {
    let fd = s.as_raw_fd();
    let set = |opt| {
        // SAFETY: setsockopt with a valid fd and a pointer to an int of the stated size.
        unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                opt,
                (&bytes as *const i32).cast(),
                std::mem::size_of::<i32>() as libc::socklen_t,
            )
        }
    };
    if set(libc::SO_RCVBUFFORCE) != 0 {
        let _ = set(libc::SO_RCVBUF);
    }
}

fn timespec_ns(t: libc::timespec) -> i64 {
    t.tv_sec * 1_000_000_000 + t.tv_nsec
}

/// One `recvmsg(2)` of a CAN raw socket: the frame, its kernel `CLOCK_REALTIME` stamp
/// (SO_TIMESTAMPING software, else SO_TIMESTAMPNS) and whether the kernel flagged it
/// `MSG_CONFIRM` — a frame this very socket sent, looped back (`CAN_RAW_RECV_OWN_MSGS`).
/// (socketcan's readers drop the message flags, and nix truncates unknown ones.)
fn recv_with_confirm(fd: RawFd) -> io::Result<(libc::can_frame, Option<i64>, bool)> {
    let mut frame = socketcan::frame::can_frame_default();
    let mut iov = libc::iovec {
        iov_base: (&mut frame as *mut libc::can_frame).cast(),
        iov_len: std::mem::size_of::<libc::can_frame>(),
    };
    let mut control = [0u64; 64]; // 512 bytes, aligned for cmsghdr
    // SAFETY: an all-zero msghdr is valid; the pointers set below outlive the call.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.as_mut_ptr().cast();
    msg.msg_controllen = std::mem::size_of_val(&control) as _;
    // SAFETY: fd is a CAN raw socket; msg points at valid buffers.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    if n as usize != std::mem::size_of::<libc::can_frame>() {
        return Err(io::Error::new(io::ErrorKind::InvalidData, "short CAN frame"));
    }
    let own = msg.msg_flags & libc::MSG_CONFIRM != 0;
    let (mut sw, mut sock) = (None, None);
    // SAFETY: walking the control messages the kernel wrote into `control`, with the libc
    // macros; payloads are read unaligned.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET {
                let data = libc::CMSG_DATA(c);
                if (*c).cmsg_type == libc::SCM_TIMESTAMPING {
                    let ts: [libc::timespec; 3] = std::ptr::read_unaligned(data.cast());
                    if ts[0].tv_sec != 0 || ts[0].tv_nsec != 0 {
                        sw = Some(timespec_ns(ts[0]));
                    }
                } else if (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                    sock = Some(timespec_ns(std::ptr::read_unaligned(data.cast())));
                }
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Ok((frame, sw.or(sock), own))
}

/// The SYNC socket: filter 0x080, own frames looped back, read with [`recv_with_confirm`] so our
/// SYNCs are told apart from another producer's.
#[derive(Debug)]
struct SyncSocket(AsyncFd<socketcan::CanSocket>);

impl SyncSocket {
    fn open(iface: &str) -> io::Result<Self> {
        let s = socketcan::CanSocket::open(iface)?;
        s.set_filters(&[socketcan::CanFilter::new(
            u32::from(super::SYNC_ID),
            libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG,
        )])?;
        s.set_error_filter_drop_all()?;
        s.set_loopback(true)?;
        s.set_recv_own_msgs(true)?;
        s.set_recv_timestamp(true)?;
        s.set_timestamping(
            socketcan::timestamp::SOF_TIMESTAMPING_RX_SOFTWARE
                | socketcan::timestamp::SOF_TIMESTAMPING_SOFTWARE
                | socketcan::timestamp::SOF_TIMESTAMPING_OPT_CMSG,
        )?;
        s.set_nonblocking(true)?;
        // SAFETY: the socket owns its fd, which stays open and the same until it is dropped
        // together with the AsyncFd.
        Ok(Self(unsafe { AsyncFd::register(s) }?))
    }

    async fn write(&self, f: &socketcan::CanFrame) -> io::Result<()> {
        self.0.async_io(Interest::WRITABLE, |s| s.write_frame(f)).await
    }

    /// The next SYNC this socket sent, with its kernel realtime stamp; foreign SYNCs skipped.
    async fn read_own(&self) -> io::Result<(socketcan::CanFrame, Option<i64>)> {
        loop {
            let (raw, rt, own) =
                self.0.async_io(Interest::READABLE, |s| recv_with_confirm(s.as_raw_fd())).await?;
            if own {
                return Ok((socketcan::CanFrame::from(raw), rt));
            }
            tracing::warn!("SYNC from another producer on the bus");
        }
    }
}

/// An open SocketCAN interface.
#[derive(Debug)]
pub struct SocketCanLink {
    rx: CanSocket,
    sync: Option<SyncSocket>,
    iface: String,
    offset: SharedOffset,
}

impl SocketCanLink {
    /// Open `iface` with `filters` (empty = everything); with `sync`, also the SYNC socket.
    pub fn open(
        iface: &str,
        filters: &[CanFilter],
        sync: bool,
        offset: SharedOffset,
    ) -> io::Result<Self> {
        let rx = CanSocket::open(iface)?;
        if !filters.is_empty() {
            let kf: Vec<socketcan::CanFilter> = filters
                .iter()
                .map(|f| {
                    let (id, mask) = f.to_kernel();
                    socketcan::CanFilter::new(id, mask)
                })
                .collect();
            rx.set_filters(&kf)?;
        }
        rx.set_error_filter_accept_all()?;
        enable_stamps(&rx)?;
        grow_receive_buffer(&rx, RCVBUF_BYTES);
        let sync = if sync { Some(SyncSocket::open(iface)?) } else { None };
        Ok(Self { rx, sync, iface: iface.to_owned(), offset })
    }

    /// The interface name.
    pub fn interface(&self) -> &str {
        &self.iface
    }

    fn stamp(&self, ts: &CanTimestamps) -> (i64, StampSource, Option<ClockStep>) {
        match ts.sw.or(ts.socket).and_then(realtime_ns) {
            Some(rt) => {
                let (mono, step) = self.offset.to_monotonic_ns(rt);
                (mono, StampSource::Kernel, step)
            }
            None => (monotonic_ns(), StampSource::Userspace, None),
        }
    }

    /// Next frame from either socket (own SYNCs come back with `own` set).
    pub async fn recv(&self) -> io::Result<(Received, Option<ClockStep>)> {
        let traffic = async {
            let (frame, ts) = self.rx.read_frame_with_timestamps().await?;
            let (mono, stamp, step) = self.stamp(&ts);
            io::Result::Ok((frame, mono, stamp, step, false))
        };
        let (frame, rx_mono_ns, stamp, step, own) = match &self.sync {
            Some(sync) => tokio::select! {
                r = traffic => r?,
                r = sync.read_own() => {
                    let (frame, rt) = r?;
                    let (mono, stamp, step) = match rt {
                        Some(rt) => {
                            let (m, step) = self.offset.to_monotonic_ns(rt);
                            (m, StampSource::Kernel, step)
                        }
                        None => (monotonic_ns(), StampSource::Userspace, None),
                    };
                    (frame, mono, stamp, step, true)
                }
            },
            None => traffic.await?,
        };
        let frame = from_socketcan(&frame).ok_or_else(|| {
            io::Error::new(io::ErrorKind::InvalidData, "unrepresentable CAN frame")
        })?;
        Ok((Received { frame, rx_mono_ns, stamp, own, lost_before: 0, sender_mono_ns: None }, step))
    }

    /// Send a frame on the traffic socket.
    pub async fn send(&self, frame: &CanFrame) -> io::Result<()> {
        self.rx.write_frame(to_socketcan(frame)).await
    }

    /// Send a SYNC on the SYNC socket (its stamp comes back through [`recv`](Self::recv) as an
    /// own frame); without a SYNC socket, on the traffic socket.
    pub async fn send_sync(&self, frame: &CanFrame) -> io::Result<()> {
        match &self.sync {
            Some(s) => s.write(&to_socketcan(frame)).await,
            None => self.send(frame).await,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_conversion_round_trips() {
        for f in [
            CanFrame::standard(0x185, &[1, 2, 3]).unwrap(),
            CanFrame::new(0x1234_5678, true, &[9; 8]).unwrap(),
            CanFrame::remote(0x705, false, 1).unwrap(),
            CanFrame::error_frame(0x004, &[0, 0x20, 0, 0, 0, 0, 0, 0]).unwrap(),
        ] {
            let k = to_socketcan(&f);
            assert_eq!(from_socketcan(&k), Some(f), "{f:?}");
        }
        let k = to_socketcan(&CanFrame::new(0x1234_5678, true, &[]).unwrap());
        assert_eq!(k.id_word(), 0x1234_5678 | libc::CAN_EFF_FLAG);
        let e = to_socketcan(&CanFrame::error_frame(0x40, &[0; 8]).unwrap());
        assert_eq!(e.id_word(), 0x40 | libc::CAN_ERR_FLAG);
    }
}
