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

/// Largest receive delay (ns) after a sender stamp for the stamp to be taken as the frame's
/// wire time: a stamp further back (or ahead) is not on this host's clock.
pub const MAX_SENDER_STAMP_AGE_NS: i64 = 1_000_000_000;

impl Received {
    /// When the frame was on the wire, host `CLOCK_MONOTONIC` ns: the sender's stamp where the
    /// transport carries one on this host's clock (the datagram bus: a Unix socket, so the
    /// same `CLOCK_MONOTONIC`), else the receive stamp (the kernel's on SocketCAN). Never the
    /// time a busy reader got round to the frame when something better is known.
    pub fn wire_mono_ns(&self) -> i64 {
        match self.sender_mono_ns {
            Some(s) if (0..=MAX_SENDER_STAMP_AGE_NS).contains(&(self.rx_mono_ns - s)) => s,
            _ => self.rx_mono_ns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wire_time_is_the_sender_stamp_when_it_is_on_this_clock() {
        let r = Received {
            frame: CanFrame::standard(0x191, &[1, 2, 3, 4]).unwrap(),
            rx_mono_ns: 10_000_000,
            stamp: StampSource::Userspace,
            own: false,
            lost_before: 0,
            sender_mono_ns: Some(9_990_000),
        };
        assert_eq!(r.wire_mono_ns(), 9_990_000);
        // No stamp, a stamp from the future, or one from another clock: the receive time.
        for s in [None, Some(10_000_001), Some(10_000_000 - MAX_SENDER_STAMP_AGE_NS - 1)] {
            assert_eq!(Received { sender_mono_ns: s, ..r }.wire_mono_ns(), 10_000_000);
        }
    }
}
