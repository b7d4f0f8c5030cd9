//! The CAN transport abstraction: one enum, two transports.

use std::io;

use protocols::can::CanFrame;

use super::datagram::DatagramEndpoint;
use super::filter::{CanFilter, accepts};
use super::socketcan_link::SocketCanLink;
use crate::clock::ClockStep;

use super::received::{Received, StampSource};

/// A transport failure.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// An IO error (`ENETDOWN` when the interface went down, `ENODEV` when it disappeared).
    #[error("CAN IO: {0}")]
    Io(#[from] io::Error),
}

/// A CAN transport.
#[derive(Debug)]
pub enum CanLink {
    /// A SocketCAN interface.
    SocketCan(SocketCanLink),
    /// A datagram bus endpoint, with user-space filters.
    Datagram {
        /// The endpoint.
        endpoint: DatagramEndpoint,
        /// Acceptance filters applied on receive.
        filters: Vec<CanFilter>,
    },
}

impl CanLink {
    /// Receive the next frame that passes the filters (error frames always pass).
    pub async fn recv(&self) -> Result<(Received, Option<ClockStep>), LinkError> {
        match self {
            CanLink::SocketCan(s) => Ok(s.recv().await?),
            CanLink::Datagram { endpoint, filters } => loop {
                let rx = endpoint.recv().await?;
                // (a confirmation is our own SYNC: no filter applies, as on SocketCAN's SYNC socket)
                if !rx.wire.confirm && !accepts(filters, &rx.wire.frame) {
                    continue;
                }
                let r = Received {
                    frame: rx.wire.frame,
                    rx_mono_ns: rx.rx_mono_ns,
                    stamp: StampSource::Userspace,
                    // a bus model's confirmation of our SYNC, as SocketCAN's loopback
                    own: rx.wire.confirm,
                    lost_before: rx.lost_before,
                    sender_mono_ns: Some(rx.wire.sender_mono_ns),
                };
                return Ok((r, None));
            },
        }
    }

    /// Send a frame.
    pub async fn send(&self, frame: &CanFrame) -> Result<(), LinkError> {
        match self {
            CanLink::SocketCan(s) => s.send(frame).await?,
            CanLink::Datagram { endpoint, .. } => {
                endpoint.send(frame).await?;
            }
        }
        Ok(())
    }

    /// Check the transport is still usable: for SocketCAN, that the interface is up. (A raw
    /// socket learns of `NETDEV_DOWN` only through a pending socket error, which epoll reports
    /// as EPOLLERR alone and tokio does not wake readers for, so the state is polled.)
    pub fn check(&self) -> Result<(), LinkError> {
        match self {
            CanLink::SocketCan(s) if !super::socketcan_link::interface_is_up(s.interface()) => {
                Err(LinkError::Io(io::Error::from_raw_os_error(libc::ENETDOWN)))
            }
            _ => Ok(()),
        }
    }

    /// Send a SYNC. Returns its sample instant when the transport knows it at once (a datagram
    /// bus without a bus model: the send time); SocketCAN, and a datagram bus whose model
    /// confirms SYNCs, report it later as an own frame from [`recv`](Self::recv), stamped
    /// when it was on the wire.
    pub async fn send_sync(&self, frame: &CanFrame) -> Result<Option<i64>, LinkError> {
        match self {
            CanLink::SocketCan(s) => {
                s.send_sync(frame).await?;
                Ok(None)
            }
            CanLink::Datagram { endpoint, .. } => {
                let confirmed = endpoint.sync_confirmed()?;
                let sent = endpoint.send(frame).await?;
                Ok((!confirmed).then_some(sent))
            }
        }
    }
}
