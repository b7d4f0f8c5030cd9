//! `podctl decode` / `podctl sniff` for Sony VISCA streams (`protocols::visca`): every packet
//! as one JSON line, either direction.
//!
//! Keys: `proto` `"visca"`, `dir` (`request` or `reply`), `type` (the message: `CAM_ZoomPosInq`,
//! `ZoomDirect`, `ack`, `completion`, `answer`, `error`, `network_change`, `other` …), `raw`
//! (the packet, hex), `to` / `from` (camera address, `"broadcast"`), and per type:
//! `socket`; `error` (`syntax`, `not_executable` …); a command's parameters (`zoom_position`,
//! `focus_position`, `speed`, `on`); an inquiry answer's `answer_to` and value when the inquiry
//! it answers was seen on the same stream (a tap on both lines, or `podctl decode` of a
//! capture with both directions), else its `data` (hex). A packet that does not decode counts as
//! a decode error with its reason; bytes outside packets are skipped.

use std::io::{self, Write};

use protocols::visca::{
    Answer, Command, Event, Framer, Inquiry, Message, Recipient, Rejection, ReplyBody, RequestBody,
};

use super::json::Line;
use super::summary::Summary;

/// Decodes VISCA packets into JSON lines.
#[derive(Debug, Default)]
pub(crate) struct ViscaDecoder {
    framer: Framer,
    line: Line,
    counted_skips: u64,
    /// The last inquiry sent to each address (1–7), to type its answer.
    pending: [Option<Inquiry>; 8],
}

fn hex(b: &[u8]) -> String {
    let mut s = String::with_capacity(b.len() * 3);
    for (i, x) in b.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        s.push_str(&format!("{x:02X}"));
    }
    s
}

fn command_name(c: &Command) -> &'static str {
    match c {
        Command::IfClear => "IF_Clear",
        Command::Power(_) => "CAM_Power",
        Command::ZoomStop => "ZoomStop",
        Command::ZoomTele => "ZoomTele",
        Command::ZoomWide => "ZoomWide",
        Command::ZoomTeleAt(_) => "ZoomTeleVariable",
        Command::ZoomWideAt(_) => "ZoomWideVariable",
        Command::ZoomDirect(_) => "ZoomDirect",
        Command::FocusStop => "FocusStop",
        Command::FocusFar => "FocusFar",
        Command::FocusNear => "FocusNear",
        Command::FocusFarAt(_) => "FocusFarVariable",
        Command::FocusNearAt(_) => "FocusNearVariable",
        Command::FocusDirect(_) => "FocusDirect",
        Command::FocusAuto => "FocusAuto",
        Command::FocusManual => "FocusManual",
        Command::FocusAutoManualToggle => "FocusAutoManual",
        Command::FocusOnePush => "FocusOnePushTrigger",
        Command::FocusInfinity => "FocusInfinity",
        Command::ZoomFocusDirect { .. } => "ZoomFocusDirect",
    }
}

fn error_name(k: protocols::visca::ErrorKind) -> &'static str {
    use protocols::visca::ErrorKind as E;
    match k {
        E::MessageLength => "message_length",
        E::Syntax => "syntax",
        E::BufferFull => "buffer_full",
        E::Cancelled => "cancelled",
        E::NoSocket => "no_socket",
        E::NotExecutable => "not_executable",
    }
}

impl ViscaDecoder {
    /// A decoder with an empty framer.
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Feed a chunk of raw bytes.
    pub(crate) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut impl Write,
        sum: &mut Summary,
    ) -> io::Result<()> {
        self.framer.feed(chunk);
        while let Some(ev) = self.framer.poll() {
            match ev {
                Event::Packet { raw, message } => {
                    sum.frames += 1;
                    let raw = hex(raw);
                    let l = self.line.begin();
                    l.str("proto", "visca");
                    let kind = match message {
                        Message::Request(r) => {
                            l.str("dir", "request");
                            match r.to {
                                Recipient::Camera(a) => l.int("to", i64::from(a.get())),
                                Recipient::Broadcast => l.str("to", "broadcast"),
                            };
                            let slot = match r.to {
                                Recipient::Camera(a) => usize::from(a.get()),
                                Recipient::Broadcast => 0,
                            };
                            match r.body {
                                RequestBody::Command(c) => {
                                    l.str("type", command_name(&c));
                                    match c {
                                        Command::Power(on) => {
                                            l.bool("on", on);
                                        }
                                        Command::ZoomTeleAt(s)
                                        | Command::ZoomWideAt(s)
                                        | Command::FocusFarAt(s)
                                        | Command::FocusNearAt(s) => {
                                            l.int("speed", i64::from(s.get()));
                                        }
                                        Command::ZoomDirect(z) => {
                                            l.int("zoom_position", i64::from(z));
                                        }
                                        Command::FocusDirect(f) => {
                                            l.int("focus_position", i64::from(f));
                                        }
                                        Command::ZoomFocusDirect { zoom, focus } => {
                                            l.int("zoom_position", i64::from(zoom))
                                                .int("focus_position", i64::from(focus));
                                        }
                                        _ => {}
                                    }
                                    command_name(&c)
                                }
                                RequestBody::Inquiry(q) => {
                                    self.pending[slot] = Some(q);
                                    l.str("type", q.name());
                                    q.name()
                                }
                                RequestBody::Cancel(s) => {
                                    l.str("type", "CommandCancel")
                                        .int("socket", i64::from(s.get()));
                                    "CommandCancel"
                                }
                                RequestBody::AddressSet(w) => {
                                    l.str("type", "AddressSet").int("address", i64::from(w));
                                    "AddressSet"
                                }
                                RequestBody::Other(_) => {
                                    sum.unknown += 1;
                                    l.str("type", "other");
                                    "other"
                                }
                            }
                        }
                        Message::Reply(r) => {
                            l.str("dir", "reply").int("from", i64::from(r.from.get()));
                            let slot = usize::from(r.from.get());
                            match r.body {
                                ReplyBody::Ack(s) => {
                                    l.str("type", "ack").int("socket", i64::from(s.get()));
                                    "ack"
                                }
                                ReplyBody::Completion(s) => {
                                    l.str("type", "completion").int("socket", i64::from(s.get()));
                                    "completion"
                                }
                                ReplyBody::Error { socket, kind } => {
                                    self.pending[slot] = None;
                                    l.str("type", "error")
                                        .int("socket", i64::from(socket.get()))
                                        .str("error", error_name(kind));
                                    "error"
                                }
                                ReplyBody::NetworkChange => {
                                    l.str("type", "network_change");
                                    "network_change"
                                }
                                ReplyBody::Answer(d) => {
                                    l.str("type", "answer");
                                    match self.pending[slot]
                                        .take()
                                        .map(|q| (q, q.parse_answer(d.as_bytes())))
                                    {
                                        Some((q, Ok(a))) => {
                                            l.str("answer_to", q.name());
                                            match a {
                                                Answer::Power(on) => {
                                                    l.bool("on", on);
                                                }
                                                Answer::ZoomPosition(z) => {
                                                    l.int("zoom_position", i64::from(z));
                                                }
                                                Answer::FocusPosition(f) => {
                                                    l.int("focus_position", i64::from(f));
                                                }
                                                Answer::FocusMode(m) => {
                                                    l.str(
                                                        "focus_mode",
                                                        match m {
                                                            protocols::visca::FocusMode::Auto => {
                                                                "auto"
                                                            }
                                                            protocols::visca::FocusMode::Manual => {
                                                                "manual"
                                                            }
                                                        },
                                                    );
                                                }
                                                Answer::Version(v) => {
                                                    l.int("vendor", i64::from(v.vendor))
                                                        .int("model", i64::from(v.model))
                                                        .int("rom", i64::from(v.rom))
                                                        .int("max_socket", i64::from(v.max_socket));
                                                }
                                            }
                                        }
                                        Some((q, Err(e))) => {
                                            sum.decode_errors += 1;
                                            l.str("answer_to", q.name())
                                                .str("data", &hex(d.as_bytes()))
                                                .str("error", &e.to_string());
                                        }
                                        None => {
                                            l.str("data", &hex(d.as_bytes()));
                                        }
                                    }
                                    "answer"
                                }
                                ReplyBody::Other(_) => {
                                    sum.unknown += 1;
                                    l.str("type", "other");
                                    "other"
                                }
                            }
                        }
                    };
                    sum.count("visca", kind);
                    l.str("raw", &raw);
                    out.write_all(l.end())?;
                }
                Event::Rejected { raw, reason } => {
                    sum.decode_errors += 1;
                    let l = self.line.begin();
                    let why = match reason {
                        Rejection::TooLong => "16 bytes without terminator".to_string(),
                        Rejection::Decode(e) => e.to_string(),
                    };
                    l.str("proto", "visca")
                        .str("type", "rejected")
                        .str("raw", &hex(raw))
                        .str("error", &why);
                    out.write_all(l.end())?;
                }
            }
        }
        Ok(())
    }

    /// The counters so far while the stream goes on: `sum` plus the bytes skipped outside
    /// packets not yet folded in by [`Self::finish`].
    pub(crate) fn live_summary(&self, sum: &Summary) -> Summary {
        let mut s = sum.clone();
        s.bytes_skipped += self.skipped() - self.counted_skips;
        s
    }

    /// Bytes outside decoded packets, as the framer counts them (a rejected packet's bytes
    /// included: it is also one decode error).
    fn skipped(&self) -> u64 {
        self.framer.stats().bytes_skipped
    }

    /// End of input: fold the framer's counters into the summary (a packet still open at the
    /// end counts as skipped).
    pub(crate) fn finish(&mut self, _out: &mut impl Write, sum: &mut Summary) -> io::Result<()> {
        let s = self.skipped() + self.framer.pending() as u64;
        sum.bytes_skipped += s - self.counted_skips;
        self.counted_skips = s;
        Ok(())
    }
}
