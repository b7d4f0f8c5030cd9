//! What a CAN transport hands up: one received frame with its receive time and where that
//! time came from (shared by both transports, [`super::link`]'s enum and
//! [`super::socketcan_link`]).

use protocols::can::CanFrame;

/// Where a receive time came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampSource {
    /// The kernel's receive timestamp, moved onto `CLOCK_MONOTONIC`.
    Kernel,
    /// `CLOCK_MONOTONIC` read in user space right after the receive returned.
    Userspace,
}

/// One received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// The frame.
    pub frame: CanFrame,
    /// Receive time, `CLOCK_MONOTONIC` ns.
    pub rx_mono_ns: i64,
    /// How `rx_mono_ns` was taken.
    pub stamp: StampSource,
    /// This is one of our own frames looped back (SYNC socket).
    pub own: bool,
    /// Frames lost from this sender just before this one, where the transport can tell.
    pub lost_before: u32,
    /// Sender's own send time (`CLOCK_MONOTONIC` of the sender's host), datagram bus only.
    pub sender_mono_ns: Option<i64>,
}
