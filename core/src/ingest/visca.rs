//! The VISCA camera block: podd's zoom position inquiries and the camera's replies → zoom
//! samples on the host clock ([`crate::fusion::zoom::ZoomSample`]).
//!
//! # What podd can know of the sample instant
//!
//! podd writes `CAM_ZoomPosInq` (`8x 09 04 47 FF`) at host time `w` (the write's event time)
//! and reads the answer `y0 50 0p 0q 0r 0s FF` in a read that returns at host time `r` (the
//! read's event time: the host time of its last byte, as for the POS). The camera samples its
//! lens at some instant between the inquiry's arrival and the answer's departure:
//!
//! * the inquiry's last byte cannot reach the camera before `w + d(inquiry)`, `d(n)` the line
//!   time of `n` bytes at the link's baud and framing (the UART starts sending no earlier than
//!   the write, and no earlier than the end of the inquiry before it: one line, one byte at a
//!   time);
//! * the answer's first byte cannot have left the camera after `r − d(answer)` (its bytes
//!   take their line time and the read returns no earlier than the last one arrived).
//!
//! So the sample instant lies in `[w + d(inquiry), r − d(answer)]`. A camera whose processing
//! time is known (`reply_latency_ns`, the bench-measured or documented minimum from request
//! to reply, and `reply_jitter_ns`, the width of its spread) narrows it to
//! `[w + d(inquiry) + latency, w' + d(inquiry) + latency + jitter]` intersected with the read
//! bound: the same treatment as the POS's serial latency (a known minimum, a spread). Here `w'`
//! is when the write returned: a task preempted between its stamp `w` and the write syscall
//! hands the bytes to the kernel late, and a jitter bound counted from `w` would then end the
//! window before the sample (the inquiry's latest arrival is `w' + d(inquiry)`, also queued
//! behind the inquiry before it). The
//! sample is stamped at the window's middle with `σ = width/√12` (uniform over the window).
//! A window whose lower end is past its upper end (a latency configured longer than the
//! camera's) is counted in [`ViscaStats::inconsistent_windows`] and collapsed to the read
//! bound, which the physics guarantees.
//!
//! # Pairing answers with inquiries
//!
//! An inquiry answer (`z0 50 <data> FF`) does not say which inquiry it answers: answers come
//! back in the order of the inquiries, so each one is paired with the oldest inquiry still
//! waiting (and an error reply to socket 0 consumes one too). An inquiry that waited longer
//! than `inquiry_timeout_ns` is dropped as lost ([`ViscaStats::inquiries_lost`]), so a lost
//! reply cannot shift the pairing for ever. ACK and completion replies (commands) pair with
//! nothing. Zoom position answers make zoom samples and focus position answers
//! (`CAM_FocusPosInq`, `8x 09 04 48 FF` → `y0 50 0p 0q 0r 0s FF`) focus samples, with the
//! same window ([`ViscaStream::on_read_lens`]): the focus is the lens table's second index
//! (`georef::zoom`).

use std::collections::VecDeque;

use protocols::line::LineTiming;
use protocols::visca::{
    Answer, Event, Framer, FramerStats, Inquiry, Message, ReplyBody, RequestBody,
};
use serde::{Deserialize, Serialize};

use crate::fusion::zoom::{FocusSample, ZoomSample};

/// The camera link: line timing and what is known of the camera's processing time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViscaLink {
    /// Line speed, baud (VISCA: 9600 or 38400).
    pub baud: u32,
    /// The camera's minimum time from a request's last byte to its reply's first byte, ns
    /// (0: unknown).
    #[serde(default)]
    pub reply_latency_ns: i64,
    /// The width of the camera's processing-time spread above the minimum, ns (None:
    /// unknown, only the read bound holds).
    #[serde(default)]
    pub reply_jitter_ns: Option<i64>,
    /// An inquiry unanswered this long is taken as lost, ns.
    #[serde(default = "d_inquiry_timeout")]
    pub inquiry_timeout_ns: i64,
}

fn d_inquiry_timeout() -> i64 {
    1_000_000_000
}

impl Default for ViscaLink {
    fn default() -> Self {
        Self {
            baud: 9600,
            reply_latency_ns: 0,
            reply_jitter_ns: None,
            inquiry_timeout_ns: d_inquiry_timeout(),
        }
    }
}

impl ViscaLink {
    /// The line timing (VISCA is 8N1).
    pub fn line(&self) -> LineTiming {
        LineTiming::new(self.baud, protocols::line::Framing::EIGHT_N_ONE)
    }
}

/// Counters of a [`ViscaStream`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ViscaStats {
    /// Inquiries podd wrote (any kind).
    pub inquiries: u64,
    /// Zoom position answers turned into samples.
    pub zoom_samples: u64,
    /// Focus position answers turned into focus samples.
    pub focus_samples: u64,
    /// Answers with no inquiry waiting for them.
    pub unpaired_answers: u64,
    /// Answers that did not parse as the answer of their inquiry.
    pub bad_answers: u64,
    /// Inquiries dropped unanswered after `inquiry_timeout_ns`.
    pub inquiries_lost: u64,
    /// Error replies.
    pub errors: u64,
    /// Sample windows whose configured latency put the lower bound past the read bound.
    pub inconsistent_windows: u64,
    /// The camera-side framer's counters.
    pub rx: FramerStats,
    /// The host-side framer's counters.
    pub tx: FramerStats,
}

/// An inquiry on its way: what it asks and the earliest host time its last byte reached the
/// camera.
#[derive(Debug, Clone, Copy)]
struct Pending {
    inquiry: Inquiry,
    arrived_ns: i64,
    /// The latest host time its last byte can have reached the camera (from the write's
    /// return).
    arrived_latest_ns: i64,
}

/// The VISCA conversation → zoom samples, sans IO.
#[derive(Debug, Clone)]
pub struct ViscaStream {
    link: ViscaLink,
    line: LineTiming,
    tx: Framer,
    rx: Framer,
    pending: VecDeque<Pending>,
    /// The earliest and latest host times the line is free of the inquiries already written
    /// (the end of the last one's line time), ns.
    line_free_ns: (i64, i64),
    stats: ViscaStats,
}

impl ViscaStream {
    /// A stream for this link.
    pub fn new(link: ViscaLink) -> Self {
        Self {
            line: link.line(),
            link,
            tx: Framer::new(),
            rx: Framer::new(),
            pending: VecDeque::new(),
            line_free_ns: (i64::MIN, i64::MIN),
            stats: ViscaStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> ViscaStats {
        ViscaStats { rx: self.rx.stats(), tx: self.tx.stats(), ..self.stats }
    }

    /// Bytes podd wrote to the camera, the write issued and returned at `host_ns` (a stamp
    /// taken once; see [`Self::on_written_between`]).
    pub fn on_written(&mut self, host_ns: i64, bytes: &[u8]) {
        self.on_written_between(host_ns, host_ns, bytes);
    }

    /// Bytes podd wrote to the camera: the write was issued at `issued_ns` (no byte left
    /// earlier) and had returned by `written_ns` (every byte was in the kernel's hands).
    pub fn on_written_between(&mut self, issued_ns: i64, written_ns: i64, bytes: &[u8]) {
        let written_ns = written_ns.max(issued_ns);
        self.tx.feed(bytes);
        while let Some(ev) = self.tx.poll() {
            let Event::Packet { raw, message } = ev else { continue };
            // Every packet written takes its line time, inquiry or not.
            let d = self.line.duration_ns(raw.len());
            let (lo, hi) = self.line_free_ns;
            let arrived_ns = issued_ns.max(lo).saturating_add(d);
            let arrived_latest_ns = written_ns.max(hi).saturating_add(d);
            self.line_free_ns = (arrived_ns, arrived_latest_ns);
            if let Message::Request(req) = message
                && let RequestBody::Inquiry(inquiry) = req.body
            {
                self.stats.inquiries += 1;
                self.pending.push_back(Pending { inquiry, arrived_ns, arrived_latest_ns });
            }
        }
    }

    /// Bytes read from the camera; `host_ns` is when the read returned (its last byte).
    /// Zoom samples are appended to `out` (focus answers are counted and dropped: see
    /// [`Self::on_read_lens`]).
    pub fn on_read(&mut self, host_ns: i64, bytes: &[u8], out: &mut Vec<ZoomSample>) {
        let mut focus = Vec::new();
        self.on_read_lens(host_ns, bytes, out, &mut focus);
    }

    /// Bytes read from the camera; `host_ns` is when the read returned (its last byte).
    /// Zoom samples are appended to `zoom`, focus samples to `focus`.
    pub fn on_read_lens(
        &mut self,
        host_ns: i64,
        bytes: &[u8],
        out: &mut Vec<ZoomSample>,
        focus: &mut Vec<FocusSample>,
    ) {
        self.rx.feed(bytes);
        while let Some(ev) = self.rx.poll() {
            let Event::Packet { raw, message: Message::Reply(reply) } = ev else { continue };
            let len = raw.len();
            match reply.body {
                ReplyBody::Answer(_) => {}
                ReplyBody::Error { socket, .. } => {
                    self.stats.errors += 1;
                    if socket.get() == 0 {
                        self.take_pending(host_ns);
                    }
                    continue;
                }
                _ => continue,
            }
            let Some(p) = self.take_pending(host_ns) else {
                self.stats.unpaired_answers += 1;
                continue;
            };
            match reply.answer(p.inquiry) {
                Ok(Answer::ZoomPosition(position)) => {
                    let (lo, hi) = self.window(p, host_ns, len);
                    self.stats.zoom_samples += 1;
                    out.push(ZoomSample { earliest_host_ns: lo, latest_host_ns: hi, position });
                }
                Ok(Answer::FocusPosition(position)) => {
                    let (lo, hi) = self.window(p, host_ns, len);
                    self.stats.focus_samples += 1;
                    focus.push(FocusSample { earliest_host_ns: lo, latest_host_ns: hi, position });
                }
                Ok(_) => {}
                Err(_) => self.stats.bad_answers += 1,
            }
        }
    }

    /// The oldest inquiry still waiting at `now_ns`, dropping those older than the timeout.
    fn take_pending(&mut self, now_ns: i64) -> Option<Pending> {
        while let Some(p) = self.pending.pop_front() {
            if now_ns.saturating_sub(p.arrived_ns) <= self.link.inquiry_timeout_ns {
                return Some(p);
            }
            self.stats.inquiries_lost += 1;
        }
        None
    }

    /// The host-time window of the lens sample (module docs).
    fn window(&mut self, p: Pending, read_ns: i64, reply_len: usize) -> (i64, i64) {
        let read_bound = read_ns - self.line.duration_ns(reply_len);
        let latency = self.link.reply_latency_ns.max(0);
        let lo = p.arrived_ns.saturating_add(latency);
        let hi = match self.link.reply_jitter_ns {
            Some(j) => read_bound.min(p.arrived_latest_ns.saturating_add(latency + j.max(0))),
            None => read_bound,
        };
        if lo > hi {
            self.stats.inconsistent_windows += 1;
            let lo = p.arrived_ns.min(read_bound);
            return (lo, read_bound);
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::visca::{Address, Reply, Request};

    fn inquiry(q: Inquiry) -> Vec<u8> {
        Request::inquiry(Address::new(1).unwrap(), q).encode().as_bytes().to_vec()
    }

    fn answer(a: Answer) -> Vec<u8> {
        Reply::with_answer(Address::new(1).unwrap(), &a).unwrap().encode().as_bytes().to_vec()
    }

    #[test]
    fn the_window_is_bounded_by_the_write_the_read_and_the_line() {
        // 9600 baud 8N1: 1.0417 ms a byte; the inquiry is 5 bytes (5.208 ms), the zoom
        // answer 7 bytes (7.292 ms).
        let mut s = ViscaStream::new(ViscaLink::default());
        let mut out = Vec::new();
        s.on_written(1_000_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(1_030_000_000, &answer(Answer::ZoomPosition(0x1234)), &mut out);
        assert_eq!(out.len(), 1);
        let z = out[0];
        assert_eq!(z.position, 0x1234);
        assert_eq!(z.earliest_host_ns, 1_000_000_000 + 5_208_333);
        assert_eq!(z.latest_host_ns, 1_030_000_000 - 7_291_667);
        // A known 8 ms processing time with 2 ms of spread narrows it.
        let link = ViscaLink {
            reply_latency_ns: 8_000_000,
            reply_jitter_ns: Some(2_000_000),
            ..Default::default()
        };
        let mut s = ViscaStream::new(link);
        s.on_written(1_000_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(1_030_000_000, &answer(Answer::ZoomPosition(7)), &mut out);
        assert_eq!(out[1].earliest_host_ns, 1_013_208_333);
        assert_eq!(out[1].latest_host_ns, 1_015_208_333);
        assert_eq!(s.stats().zoom_samples, 1);
        // A latency longer than the read allows: the read bound holds, counted.
        let link = ViscaLink { reply_latency_ns: 50_000_000, ..Default::default() };
        let mut s = ViscaStream::new(link);
        s.on_written(1_000_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(1_030_000_000, &answer(Answer::ZoomPosition(7)), &mut out);
        assert_eq!(s.stats().inconsistent_windows, 1);
        assert_eq!(out[2].latest_host_ns, 1_030_000_000 - 7_291_667);
        assert!(out[2].earliest_host_ns <= out[2].latest_host_ns);
    }

    #[test]
    fn a_late_write_and_a_queued_inquiry_widen_the_jitter_bound() {
        let link = ViscaLink {
            reply_latency_ns: 8_000_000,
            reply_jitter_ns: Some(2_000_000),
            ..Default::default()
        };
        let mut s = ViscaStream::new(link);
        let mut out = Vec::new();
        // Stamped at 1.000 s, the write returned at 1.020 s (the task preempted in between):
        // the camera may have had the inquiry as late as 1.020 s + 5.208 ms, and sampled up to
        // latency + jitter after that.
        s.on_written_between(1_000_000_000, 1_020_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(1_060_000_000, &answer(Answer::ZoomPosition(7)), &mut out);
        assert_eq!(out[0].earliest_host_ns, 1_013_208_333);
        assert_eq!(out[0].latest_host_ns, 1_020_000_000 + 5_208_333 + 10_000_000);
        // Two inquiries in one write share the line: the second arrives a line time after the
        // first, at the earliest and at the latest.
        let mut w = inquiry(Inquiry::ZoomPosition);
        w.extend(inquiry(Inquiry::ZoomPosition));
        s.on_written(2_000_000_000, &w);
        s.on_read(2_100_000_000, &answer(Answer::ZoomPosition(1)), &mut out);
        s.on_read(2_200_000_000, &answer(Answer::ZoomPosition(2)), &mut out);
        assert_eq!(out[1].earliest_host_ns, 2_013_208_333);
        assert_eq!(out[2].earliest_host_ns, 2_018_416_666);
        assert_eq!(out[2].latest_host_ns, 2_020_416_666);
        assert_eq!(s.stats().inconsistent_windows, 0);
    }

    #[test]
    fn answers_pair_with_inquiries_in_order_and_lost_ones_time_out() {
        let mut s = ViscaStream::new(ViscaLink::default());
        let mut out = Vec::new();
        // Zoom then focus inquiries in one write, answered in one read split mid-packet.
        let mut w = inquiry(Inquiry::ZoomPosition);
        w.extend(inquiry(Inquiry::FocusPosition));
        s.on_written(0, &w);
        let mut r = answer(Answer::ZoomPosition(0x4000));
        r.extend(answer(Answer::FocusPosition(0x1000)));
        let (a, b) = r.split_at(9);
        let mut focus = Vec::new();
        s.on_read_lens(40_000_000, a, &mut out, &mut focus);
        s.on_read_lens(41_000_000, b, &mut out, &mut focus);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].position, 0x4000);
        assert_eq!(s.stats().focus_samples, 1);
        // The focus sample: its inquiry queued behind the zoom one on the line (5 + 5 bytes at
        // 9600 baud), its answer read at 41 ms less its own 7-byte line time.
        assert_eq!(focus.len(), 1);
        assert_eq!(focus[0].position, 0x1000);
        assert_eq!(focus[0].earliest_host_ns, 2 * 5_208_333);
        assert_eq!(focus[0].latest_host_ns, 41_000_000 - 7_291_667);
        // An inquiry whose answer never comes: after the timeout the next answer pairs with
        // the next inquiry, not the lost one.
        s.on_written(100_000_000, &inquiry(Inquiry::FocusPosition));
        s.on_written(2_000_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(2_040_000_000, &answer(Answer::ZoomPosition(0x0800)), &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].position, 0x0800);
        assert_eq!(s.stats().inquiries_lost, 1);
        // Answers nobody asked for (one whole, one inside line noise), and a reply to a zoom
        // inquiry that is not a zoom position: no sample, no panic.
        s.on_read(3_000_000_000, &answer(Answer::ZoomPosition(1)), &mut out);
        s.on_read(3_100_000_000, &[0x00, 0xFF, 0x90, 0x50, 0x0F, 0xFF, 0x13], &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(s.stats().unpaired_answers, 2);
        s.on_written(4_000_000_000, &inquiry(Inquiry::ZoomPosition));
        s.on_read(4_040_000_000, &[0x90, 0x50, 0x02, 0xFF], &mut out);
        assert_eq!((out.len(), s.stats().bad_answers), (2, 1));
    }
}
