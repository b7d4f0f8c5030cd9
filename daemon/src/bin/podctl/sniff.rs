//! `podctl sniff PATH|CANIF`: decode a serial port or a CAN bus live, without the daemon —
//! every message as a line, and every second a rates line (messages per second per type,
//! bytes per second, CRC errors, bytes skipped, unknown messages).
//!
//! What is opened:
//! * a character device (serial port, pty) → serial at `--baud`, through the reconnecting
//!   reader `drivers::serial::spawn_serial`; decoded as NovAtel (binary and ASCII, with the NMEA
//!   between) or NMEA, auto-detected like `podctl decode` does: NovAtel as soon as a NovAtel sync
//!   or ASCII log shows up in the first 64 KiB, NMEA once 64 KiB or one second of data came
//!   without one;
//! * a directory → a datagram CAN bus (`drivers::can::datagram`), joined as a listener;
//! * anything else that names a network interface → SocketCAN.
//!
//! CAN frames are decoded with the pod's CAN profile (encoders, trigger board, CANopen
//! services) exactly as `podctl decode` decodes a candump log of them.
//!
//! The decoders are this binary's (`decoders`), so the counts are `podctl decode`'s for the
//! same bytes (or frames): the last line (`"proto":"summary"`) is the same summary object, written when
//! `--duration` ends or on Ctrl-C. With `--json` every line is a JSON object: the messages as
//! `podctl decode` prints them, rates lines with `"proto":"rates"`, then the summary.

use std::collections::BTreeMap;
use std::io::Write;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::decoders::candump::CandumpDecoder;
use crate::decoders::nmea::NmeaDecoder;
use crate::decoders::novatel::NovatelDecoder;
use crate::decoders::summary::Summary;
use crate::decoders::visca::ViscaDecoder;
use crate::decoders::{Format, SNIFF_LEN, detect, format_name};
use drivers::can::{CanConfig, CanEvent, TransportConfig, spawn_can};
use drivers::clock::SharedOffset;
use drivers::serial::{SerialConfig, SerialEvent, spawn_serial};
use serde_json::Value;
use tokio::sync::mpsc;

use crate::client::runtime;

/// How the serial stream is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SerialFormat {
    /// NovAtel or NMEA, detected from the first bytes.
    Auto,
    /// NovAtel OEM binary/ASCII (NMEA between frames decoded too).
    Novatel,
    /// NMEA 0183 only.
    Nmea,
    /// Sony VISCA camera packets (zoom lens), both directions.
    Visca,
}

/// What to sniff.
pub(crate) struct SniffArgs {
    /// Serial device, datagram bus folder, or CAN interface.
    pub target: String,
    /// Serial baud rate.
    pub baud: u32,
    /// Serial decoding.
    pub format: SerialFormat,
    /// Stop after this long (s); none: until Ctrl-C.
    pub duration: Option<f64>,
    /// Rates and summary only, no line per message.
    pub quiet: bool,
    /// JSON lines.
    pub json: bool,
}

/// What the target is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Target {
    /// Serial port or pty.
    Serial(PathBuf),
    /// Datagram CAN bus folder.
    DatagramBus(PathBuf),
    /// SocketCAN interface.
    SocketCan(String),
}

/// Decides what `target` is (see the module doc).
pub(crate) fn classify(target: &str) -> anyhow::Result<Target> {
    let p = Path::new(target);
    match std::fs::metadata(p) {
        Ok(m) if m.file_type().is_char_device() => Ok(Target::Serial(p.to_path_buf())),
        Ok(m) if m.is_dir() => Ok(Target::DatagramBus(p.to_path_buf())),
        Ok(_) => anyhow::bail!(
            "{target} is neither a serial device nor a CAN bus folder (for a capture file use \
             `podctl decode`)"
        ),
        Err(_) if !target.contains('/') && Path::new("/sys/class/net").join(target).exists() => {
            Ok(Target::SocketCan(target.to_string()))
        }
        Err(e) => anyhow::bail!(
            "{target}: no such serial device, CAN bus folder or network interface ({e})"
        ),
    }
}

/// The decoder state of a serial stream.
enum SerialDecoder {
    /// Auto-detection still looking at the first bytes (since this instant).
    Undecided(Vec<u8>, Instant),
    Novatel(Box<NovatelDecoder>),
    Nmea(Box<NmeaDecoder>),
    Visca(Box<ViscaDecoder>),
}

enum Decoder {
    Serial(SerialDecoder),
    Can(Box<CandumpDecoder>),
}

/// The live decoder with its counters and output.
struct Sniffer {
    decoder: Decoder,
    sum: Summary,
    year: u16,
    /// JSON lines the decoders wrote and that are not printed yet.
    pending: Vec<u8>,
    /// Counters at the last rates line.
    last: Summary,
    last_at: Instant,
    /// CAN: error frames and frames lost (datagram sequence gaps).
    bus_errors: u64,
    lost_frames: u64,
    last_bus: (u64, u64),
    quiet: bool,
    json: bool,
}

fn current_year() -> u16 {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    protocols::time::civil_from_days(secs.div_euclid(86_400)).0 as u16
}

impl Sniffer {
    fn new(decoder: Decoder, format: &'static str, quiet: bool, json: bool) -> Self {
        let sum = Summary::new(format);
        Sniffer {
            decoder,
            last: sum.clone(),
            sum,
            year: current_year(),
            pending: Vec::new(),
            last_at: Instant::now(),
            bus_errors: 0,
            lost_frames: 0,
            last_bus: (0, 0),
            quiet,
            json,
        }
    }

    fn serial(format: SerialFormat, quiet: bool, json: bool) -> Self {
        let year = current_year();
        let (d, name) = match format {
            SerialFormat::Auto => {
                (SerialDecoder::Undecided(Vec::new(), Instant::now()), format_name(Format::Auto))
            }
            SerialFormat::Novatel => (
                SerialDecoder::Novatel(Box::new(NovatelDecoder::new(year))),
                format_name(Format::Novatel),
            ),
            SerialFormat::Nmea => {
                (SerialDecoder::Nmea(Box::new(NmeaDecoder::new(year))), format_name(Format::Nmea))
            }
            SerialFormat::Visca => {
                (SerialDecoder::Visca(Box::new(ViscaDecoder::new())), format_name(Format::Visca))
            }
        };
        Sniffer::new(Decoder::Serial(d), name, quiet, json)
    }

    /// Decides the format of an undecided stream: now if `force`, else once the head is
    /// conclusive (a NovAtel marker, 64 KiB, or one second of data).
    fn decide(&mut self, force: bool) -> std::io::Result<()> {
        let Decoder::Serial(SerialDecoder::Undecided(head, since)) = &mut self.decoder else {
            return Ok(());
        };
        if head.is_empty() && !force {
            *since = Instant::now();
            return Ok(());
        }
        let format = detect(head);
        let conclusive = format == Format::Novatel
            || head.len() >= SNIFF_LEN
            || since.elapsed() >= Duration::from_secs(1);
        if !(force || conclusive) {
            return Ok(());
        }
        let head = std::mem::take(head);
        self.sum.format = format_name(format);
        self.decoder = Decoder::Serial(match format {
            Format::Novatel => SerialDecoder::Novatel(Box::new(NovatelDecoder::new(self.year))),
            _ => SerialDecoder::Nmea(Box::new(NmeaDecoder::new(self.year))),
        });
        // `bytes` already counts the head.
        self.decode_serial(&head)
    }

    fn decode_serial(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match &mut self.decoder {
            Decoder::Serial(SerialDecoder::Novatel(d)) => {
                d.feed(bytes, &mut self.pending, &mut self.sum)
            }
            Decoder::Serial(SerialDecoder::Nmea(d)) => {
                d.feed(bytes, &mut self.pending, &mut self.sum)
            }
            Decoder::Serial(SerialDecoder::Visca(d)) => {
                d.feed(bytes, &mut self.pending, &mut self.sum)
            }
            Decoder::Serial(SerialDecoder::Undecided(head, _)) => {
                head.extend_from_slice(bytes);
                Ok(())
            }
            Decoder::Can(_) => Ok(()),
        }
    }

    fn feed_serial(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.sum.bytes += bytes.len() as u64;
        let undecided = matches!(self.decoder, Decoder::Serial(SerialDecoder::Undecided(..)));
        if undecided {
            if let Decoder::Serial(SerialDecoder::Undecided(head, since)) = &mut self.decoder {
                if head.is_empty() {
                    *since = Instant::now();
                }
                head.extend_from_slice(bytes);
            }
            self.decide(false)?;
        } else {
            self.decode_serial(bytes)?;
        }
        self.print_pending()
    }

    fn feed_can(&mut self, r: &drivers::can::Received, iface: &str) -> anyhow::Result<()> {
        self.lost_frames += u64::from(r.lost_before);
        if let Decoder::Can(d) = &mut self.decoder {
            self.sum.bytes += r.frame.data().len() as u64;
            d.frame(&r.frame, iface, Some(r.rx_mono_ns), &mut self.pending, &mut self.sum)?;
        }
        self.print_pending()
    }

    /// The counters now, with what the framers hold back until the end.
    fn live(&self) -> Summary {
        match &self.decoder {
            Decoder::Serial(SerialDecoder::Novatel(d)) => d.live_summary(&self.sum),
            Decoder::Serial(SerialDecoder::Nmea(d)) => d.live_summary(&self.sum),
            Decoder::Serial(SerialDecoder::Visca(d)) => d.live_summary(&self.sum),
            _ => self.sum.clone(),
        }
    }

    fn print_pending(&mut self) -> anyhow::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let pending = std::mem::take(&mut self.pending);
        if !self.quiet {
            let mut out = podd::stdio::stdout();
            if self.json {
                out.write_all(&pending)?;
            } else {
                for l in pending.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
                    match serde_json::from_slice::<Value>(l) {
                        Ok(v) => writeln!(out, "{}", compact(&v))?,
                        Err(_) => out.write_all(l)?,
                    }
                }
            }
            out.flush()?;
        }
        self.pending = pending;
        self.pending.clear();
        Ok(())
    }

    /// The rates line since the previous one.
    fn rates(&mut self) -> anyhow::Result<()> {
        if matches!(self.decoder, Decoder::Serial(SerialDecoder::Undecided(..))) {
            self.decide(false)?;
            self.print_pending()?;
        }
        let now = Instant::now();
        let dt = now.duration_since(self.last_at).as_secs_f64().max(1e-3);
        let cur = self.live();
        let mut per_s: BTreeMap<String, f64> = BTreeMap::new();
        for (proto, types) in &cur.types {
            for (t, n) in types {
                let before =
                    self.last.types.get(proto).and_then(|m| m.get(t)).copied().unwrap_or(0);
                if *n > before {
                    per_s.insert(format!("{proto}/{t}"), (n - before) as f64 / dt);
                }
            }
        }
        let bytes_per_s = (cur.bytes - self.last.bytes) as f64 / dt;
        let is_can = matches!(self.decoder, Decoder::Can(_));
        let mut out = podd::stdio::stdout();
        if self.json {
            let mut v = serde_json::json!({
                "proto": "rates",
                "interval_s": dt,
                "bytes_per_s": bytes_per_s,
                "msgs_per_s": per_s,
                "frames": cur.frames,
                "crc_errors": cur.crc_errors,
                "bytes_skipped": cur.bytes_skipped,
                "unknown": cur.unknown,
                "decode_errors": cur.decode_errors,
            });
            if is_can {
                v["bus_errors"] = self.bus_errors.into();
                v["lost_frames"] = self.lost_frames.into();
            }
            writeln!(out, "{v}")?;
        } else {
            let rates: Vec<String> = per_s.iter().map(|(k, r)| format!("{k} {r:.1}/s")).collect();
            let mut line = format!(
                "-- {dt:.1} s: {} B/s; {}; total {} msgs, CRC errors {} (+{}), skipped {} B (+{}), \
                 unknown {} (+{})",
                bytes_per_s.round(),
                if rates.is_empty() { "no messages".to_string() } else { rates.join(", ") },
                cur.frames,
                cur.crc_errors,
                cur.crc_errors - self.last.crc_errors,
                cur.bytes_skipped,
                cur.bytes_skipped - self.last.bytes_skipped,
                cur.unknown,
                cur.unknown - self.last.unknown,
            );
            if is_can {
                line.push_str(&format!(
                    ", bus errors {} (+{}), lost frames {} (+{})",
                    self.bus_errors,
                    self.bus_errors - self.last_bus.0,
                    self.lost_frames,
                    self.lost_frames - self.last_bus.1
                ));
            }
            writeln!(out, "{line}")?;
        }
        out.flush()?;
        self.last = cur;
        self.last_bus = (self.bus_errors, self.lost_frames);
        self.last_at = now;
        Ok(())
    }

    /// End: flush the decoders and print the summary.
    fn finish(&mut self) -> anyhow::Result<Summary> {
        self.decide(true)?;
        match &mut self.decoder {
            Decoder::Serial(SerialDecoder::Novatel(d)) => {
                d.finish(&mut self.pending, &mut self.sum)?
            }
            Decoder::Serial(SerialDecoder::Nmea(d)) => {
                d.finish(&mut self.pending, &mut self.sum)?
            }
            Decoder::Serial(SerialDecoder::Visca(d)) => {
                d.finish(&mut self.pending, &mut self.sum)?
            }
            Decoder::Can(d) => d.finish(&mut self.pending, &mut self.sum)?,
            Decoder::Serial(SerialDecoder::Undecided(..)) => {}
        }
        self.print_pending()?;
        let mut v = serde_json::to_value(&self.sum)?;
        if matches!(self.decoder, Decoder::Can(_)) {
            v["bus_errors"] = self.bus_errors.into();
            v["lost_frames"] = self.lost_frames.into();
        }
        let mut out = podd::stdio::stdout();
        if self.json {
            writeln!(out, "{v}")?;
        } else {
            let s = &self.sum;
            writeln!(
                out,
                "summary ({}): {} bytes, {} messages, CRC errors {}, bytes skipped {}, unknown {}, \
                 decode errors {}, text lines {}, truncated {}",
                s.format,
                s.bytes,
                s.frames,
                s.crc_errors,
                s.bytes_skipped,
                s.unknown,
                s.decode_errors,
                s.text_lines,
                s.truncated
            )?;
            for (proto, types) in &s.types {
                let t: Vec<String> = types.iter().map(|(k, n)| format!("{k} {n}")).collect();
                writeln!(out, "  {proto}: {}", t.join(", "))?;
            }
        }
        out.flush()?;
        Ok(self.sum.clone())
    }
}

/// A decoded message as one short line: protocol and type, then its scalar fields.
fn compact(v: &Value) -> String {
    let s = |k: &str| v.get(k).and_then(Value::as_str).unwrap_or("");
    let proto = s("proto");
    let head = match proto {
        "novatel" => format!("novatel {}", s("msg")),
        "nmea" => format!("nmea {}{}", s("talker"), s("type")),
        "visca" => format!("visca {} {}", s("dir"), s("type")),
        "can" => {
            format!("can {} {:03X}", s("kind"), v.get("id").and_then(Value::as_u64).unwrap_or(0))
        }
        _ => proto.to_string(),
    };
    let mut line = head;
    if let Some(obj) = v.as_object() {
        for (k, x) in obj {
            if matches!(k.as_str(), "proto" | "msg" | "talker" | "type" | "kind" | "header" | "dir")
            {
                continue;
            }
            let text = match x {
                Value::String(t) => t.clone(),
                Value::Number(n) => match (n.as_i64(), n.as_f64()) {
                    (Some(i), _) => i.to_string(),
                    (None, Some(x)) => short_float(x),
                    _ => n.to_string(),
                },
                Value::Bool(b) => b.to_string(),
                Value::Array(a) if a.len() <= 4 => {
                    a.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(",")
                }
                _ => continue,
            };
            line.push(' ');
            line.push_str(k);
            line.push('=');
            line.push_str(&text);
            if line.len() > 200 {
                line.push_str(" …");
                break;
            }
        }
    }
    line
}

/// A float for reading: 9 decimals (0.1 mm in degrees) without trailing zeros, or 4
/// significant digits in scientific notation for tiny values.
fn short_float(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-3 {
        return format!("{x:.3e}");
    }
    let s = format!("{x:.9}");
    let s = s.trim_end_matches('0');
    s.strip_suffix('.').unwrap_or(s).to_string()
}

/// Runs `sniff`.
pub(crate) fn run(a: &SniffArgs) -> anyhow::Result<()> {
    let target = classify(&a.target)?;
    runtime()?.block_on(sniff(a, target))
}

async fn sniff(a: &SniffArgs, target: Target) -> anyhow::Result<()> {
    let deadline = a.duration.map(|s| tokio::time::Instant::now() + Duration::from_secs_f64(s));
    let sleep = async move {
        match deadline {
            Some(d) => tokio::time::sleep_until(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(sleep);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    match target {
        Target::Serial(path) => {
            let (tx, mut rx) = mpsc::channel(1024);
            let handle = spawn_serial(SerialConfig::new(&path, a.baud), tx);
            let mut s = Sniffer::serial(a.format, a.quiet, a.json);
            loop {
                tokio::select! {
                    ev = rx.recv() => match ev {
                        Some(SerialEvent::Data(c)) => s.feed_serial(&c.bytes)?,
                        Some(SerialEvent::Connected { device }) => podd::errln!(
                            "podctl sniff: reading {} ({}) at {} baud",
                            path.display(), device.display(), a.baud
                        ),
                        Some(SerialEvent::Disconnected { reason, .. }) => {
                            podd::errln!("podctl sniff: {} went away: {reason}", path.display())
                        }
                        Some(SerialEvent::Reconnected { outage_ns, .. }) => podd::errln!(
                            "podctl sniff: {} is back after {:.1} s",
                            path.display(), outage_ns as f64 / 1e9
                        ),
                        Some(SerialEvent::CommandWritten { .. }) => {}
                        None => anyhow::bail!("the serial reader of {} stopped", path.display()),
                    },
                    _ = tick.tick() => s.rates()?,
                    _ = &mut sleep => break,
                    _ = &mut ctrl_c => break,
                }
            }
            handle.shutdown();
            // Bytes read before the stop but not yet handed over still count.
            while let Ok(ev) = rx.try_recv() {
                if let SerialEvent::Data(c) = ev {
                    s.feed_serial(&c.bytes)?;
                }
            }
            s.finish()?;
        }
        Target::DatagramBus(_) | Target::SocketCan(_) => {
            let (transport, iface) = match &target {
                Target::DatagramBus(dir) => (
                    TransportConfig::Datagram {
                        bus_dir: dir.clone(),
                        name: format!("podctl-sniff-{}", std::process::id()),
                    },
                    dir.file_name().map_or_else(|| "bus".into(), |n| n.to_string_lossy().into()),
                ),
                Target::SocketCan(i) => {
                    (TransportConfig::SocketCan { interface: i.clone() }, i.clone())
                }
                Target::Serial(_) => unreachable!("handled above"),
            };
            let (tx, mut rx) = mpsc::channel(4096);
            let handle = spawn_can(CanConfig::new(transport), SharedOffset::default(), tx);
            let mut s = Sniffer::new(Decoder::Can(Box::default()), "can", a.quiet, a.json);
            loop {
                tokio::select! {
                    ev = rx.recv() => match ev {
                        Some(CanEvent::Frame(r)) if !r.own => s.feed_can(&r, &iface)?,
                        Some(CanEvent::Frame(_)) => {}
                        Some(CanEvent::Up { name }) => {
                            podd::errln!("podctl sniff: listening on {} as {name}", a.target)
                        }
                        Some(CanEvent::BusError { info, .. }) => {
                            s.bus_errors += 1;
                            if !a.quiet && !a.json {
                                podd::outln!("can ERROR FRAME {info:?}")?;
                            }
                        }
                        Some(CanEvent::Down { reason, .. }) => {
                            podd::errln!("podctl sniff: {} down: {reason}", a.target)
                        }
                        Some(CanEvent::Recovered { outage_ns, .. }) => podd::errln!(
                            "podctl sniff: {} back after {:.1} s",
                            a.target, outage_ns as f64 / 1e9
                        ),
                        Some(_) => {}
                        None => anyhow::bail!("the CAN reader of {} stopped", a.target),
                    },
                    _ = tick.tick() => s.rates()?,
                    _ = &mut sleep => break,
                    _ = &mut ctrl_c => break,
                }
            }
            handle.shutdown();
            while let Ok(ev) = rx.try_recv() {
                if let CanEvent::Frame(r) = ev
                    && !r.own
                {
                    s.feed_can(&r, &iface)?;
                }
            }
            s.finish()?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_targets() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(
            classify(dir.path().to_str().unwrap()).unwrap(),
            Target::DatagramBus(dir.path().to_path_buf())
        );
        assert_eq!(classify("/dev/null").unwrap(), Target::Serial("/dev/null".into()));
        assert_eq!(classify("lo").unwrap(), Target::SocketCan("lo".into()));
        let f = dir.path().join("file");
        std::fs::write(&f, b"x").unwrap();
        assert!(classify(f.to_str().unwrap()).is_err());
        let e = classify("nonexistent-can9").unwrap_err().to_string();
        assert!(e.contains("nonexistent-can9"), "{e}");
    }

    #[test]
    fn compact_lines() {
        let v: Value = serde_json::from_str(
            r#"{"proto":"nmea","talker":"GP","type":"GGA","lat_deg":1.5,"sats":7,"x":{"a":1}}"#,
        )
        .unwrap();
        assert_eq!(compact(&v), "nmea GPGGA lat_deg=1.5 sats=7");
        assert_eq!(short_float(51.15044262019306), "51.15044262");
        assert_eq!(short_float(-0.000015536307528748365), "-1.554e-5");
        assert_eq!(short_float(2.0), "2");
    }
}
