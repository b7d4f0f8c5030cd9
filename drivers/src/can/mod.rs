//! CAN: one transport over SocketCAN or a local datagram bus, with filters, error-frame events,
//! interface down/up recovery and periodic SYNC.
//!
//! * [`link`]: the transport abstraction ([`CanLink`]), an enum over
//!   [`socketcan_link::SocketCanLink`] (kernel SO_TIMESTAMPING receive times moved onto
//!   `CLOCK_MONOTONIC`) and [`datagram::DatagramEndpoint`] (hosts without CAN, and podsim).
//! * [`filter`]: acceptance filters, e.g. per configured CANopen node id.
//! * [`bus_error`]: classification of SocketCAN error frames (`linux/can/error.h`).
//! * [`driver`]: the tokio task tying it together ([`spawn_can`]).
//!
//! Frames are [`protocols::can::CanFrame`]; payloads are not decoded here.

pub mod bus_error;
pub mod datagram;
pub mod driver;
pub mod filter;
pub mod link;
pub mod received;
pub mod socketcan_link;

pub use bus_error::{BusErrorInfo, ControllerState};
pub use driver::{CanConfig, CanEvent, CanHandle, SyncConfig, TransportConfig, spawn_can};
pub use filter::CanFilter;
pub use link::{CanLink, LinkError};
pub use received::{Received, StampSource};

/// The SYNC COB-ID (CiA 301), owned by `protocols::canopen`.
pub use protocols::canopen::SYNC_COB_ID as SYNC_ID;

/// Whether this process can create `AF_CAN` sockets (false on kernels built without CAN,
/// where `socket(AF_CAN, …)` fails with `EAFNOSUPPORT`).
pub fn af_can_available() -> bool {
    // SAFETY: plain socket(2) call; the fd is closed right away.
    let fd =
        unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW | libc::SOCK_CLOEXEC, libc::CAN_RAW) };
    if fd < 0 {
        return false;
    }
    // SAFETY: fd was just returned by socket(2).
    unsafe { libc::close(fd) };
    true
}
