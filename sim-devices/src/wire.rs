//! From device values to wire frames: the encoder boundary, serial faults and line timing.
//!
//! podsim never encodes protocol bytes itself: [`Encoders`] is implemented on top of the
//! `protocols` crate (NovAtel, NMEA, CANopen/trigger). The pipeline here takes one
//! [`crate::emit::Window`] of device values, encodes every serial message through the
//! encoders, applies the link's byte faults and times every frame on its [`SerialLine`].

use protocols::can::CanFrame;

use crate::devices::can_bus::CanMessage;
use crate::devices::gnss::GnssFix;
use crate::devices::pos::PosMessage;
use crate::devices::rng_for;
use crate::faults::{FaultSchedule, SerialFaultInjector};
use crate::rig::{Window, streams};
use crate::scenario::{FaultTarget, Scenario};
use crate::serial_line::SerialLine;

/// Why a value could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The encoder rejected the value.
    #[error("{what}: {detail}")]
    Encode {
        /// Which message.
        what: &'static str,
        /// Why.
        detail: String,
    },
}

/// The protocol encoders the pipeline uses (implemented over the `protocols` crate).
pub trait Encoders {
    /// Append the wire form of a POS message to `out`; returns the log name.
    fn pos(&mut self, msg: &PosMessage, out: &mut Vec<u8>) -> Result<&'static str, WireError>;
    /// Append one NMEA sentence (`$…*hh\r\n`) of `fix` to `out`.
    fn nmea(&mut self, fix: &GnssFix, sentence: &str, out: &mut Vec<u8>) -> Result<(), WireError>;
    /// The CAN frame of a bus message (error frames included).
    fn can(&mut self, msg: &CanMessage) -> Result<CanFrame, WireError>;
}

/// Which serial link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// POS.
    Pos,
    /// GNSS.
    Gnss,
}

/// One frame on a serial link, timed.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialFrame {
    /// Link.
    pub link: Link,
    /// Message name (log or sentence).
    pub message: String,
    /// Time the frame carries, GPS ns (epoch or mark).
    pub gps_time_ns: i64,
    /// Ready at the device (after latency, stall), GPS ns.
    pub ready_gps_ns: i64,
    /// First bit on the line, GPS ns.
    pub start_gps_ns: i64,
    /// Last byte's stop bit, GPS ns.
    pub end_gps_ns: i64,
    /// Bytes as sent (faults applied).
    pub bytes: Vec<u8>,
    /// Faults applied (empty when none).
    pub fault: String,
}

/// Per-link state of the pipeline.
pub struct SerialPipeline {
    pos_line: SerialLine,
    gnss_line: SerialLine,
    pos_faults: SerialFaultInjector,
    gnss_faults: SerialFaultInjector,
}

impl SerialPipeline {
    /// Lines at the scenario's bauds, fault injectors on their own random streams.
    pub fn new(s: &Scenario) -> Self {
        Self {
            pos_line: SerialLine::new(s.pos.baud),
            gnss_line: SerialLine::new(s.gnss.baud),
            pos_faults: SerialFaultInjector::new(
                FaultTarget::Pos,
                rng_for(s.seed, streams::POS_LINK),
            ),
            gnss_faults: SerialFaultInjector::new(
                FaultTarget::Gnss,
                rng_for(s.seed, streams::GNSS_LINK),
            ),
        }
    }

    /// Byte-fault counters: (POS, GNSS).
    pub fn fault_counts(&self) -> (crate::faults::ByteFaultCounts, crate::faults::ByteFaultCounts) {
        (self.pos_faults.counts, self.gnss_faults.counts)
    }

    /// Encode, fault and time every serial message of a window, in line order per link.
    pub fn frames(
        &mut self,
        w: &Window,
        enc: &mut dyn Encoders,
        faults: &FaultSchedule,
    ) -> Result<Vec<SerialFrame>, WireError> {
        let mut queued: Vec<(Link, String, i64, i64, Vec<u8>)> = Vec::new();
        for m in &w.pos {
            let mut b = Vec::new();
            let name = enc.pos(&m.value, &mut b)?;
            let t = match &m.value {
                PosMessage::Solution(s) | PosMessage::Stdev(s) => s.reported_gps_ns,
                PosMessage::Time { reported_gps_ns } => *reported_gps_ns,
                PosMessage::Mark { mark_gps_ns, .. } | PosMessage::MarkTime { mark_gps_ns, .. } => {
                    *mark_gps_ns
                }
            };
            queued.push((Link::Pos, name.to_string(), t, m.ready_gps_ns, b));
        }
        for f in &w.gnss {
            for s in &f.value.sentences {
                let mut b = Vec::new();
                enc.nmea(&f.value, s, &mut b)?;
                queued.push((Link::Gnss, s.clone(), f.value.epoch_gps_ns, f.ready_gps_ns, b));
            }
        }
        // Stable sort keeps the order of a burst.
        queued.sort_by_key(|q| q.3);
        let mut out = Vec::new();
        for (link, message, t, ready, bytes) in queued {
            let (inj, line) = match link {
                Link::Pos => (&mut self.pos_faults, &mut self.pos_line),
                Link::Gnss => (&mut self.gnss_faults, &mut self.gnss_line),
            };
            for f in inj.apply(faults, ready, &bytes) {
                let slot = line.send(f.ready_gps_ns, f.bytes.len());
                out.push(SerialFrame {
                    link,
                    message: message.clone(),
                    gps_time_ns: t,
                    ready_gps_ns: f.ready_gps_ns,
                    start_gps_ns: slot.start_ns,
                    end_gps_ns: slot.end_ns,
                    bytes: f.bytes,
                    fault: f.note,
                });
            }
        }
        // A stalled frame can be timed after later ones were queued: order by line time.
        out.sort_by_key(|f| (f.link as u8, f.start_gps_ns));
        Ok(out)
    }
}
