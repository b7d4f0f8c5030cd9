//! The VISCA zoom camera ([`crate::zoom::ViscaCamera`]) on a pty in real time, and its truth
//! file `zoom.csv`.
//!
//! The server reads the host's bytes as they come, hands them to the camera with the instant
//! they were read (on the scenario's GPS timebase: `gps = start_gps + (mono − mono0)`), and
//! writes each reply to the pty when its last byte has left the emulated camera (its
//! `end_ns`). Every reply gets a truth row; after the run, [`write_exposure_rows`] adds one row
//! per exposure from `exposures.csv`, evaluated on the motor's exact trajectory.
//!
//! `zoom.csv` columns: `kind` (`reply` or `exposure`), `index` (reply number from 0, or the
//! exposure index), `t_gps_ns` (reply: when the camera sampled the lens; exposure: mid-exposure
//! time), `request_gps_ns` (reply: when the last byte of the request it answers reached the
//! camera; empty for a completion that fell due on its own), `end_gps_ns` (reply: its last byte left the camera; exposure: empty),
//! `written_host_ns` (reply: `CLOCK_MONOTONIC` when it was written to the pty), `packet`
//! (reply bytes, hex), `zoom_position` (true encoder position at `t_gps_ns`, fractional while
//! moving), `zoom_rate_per_s`, `f_mm`, `cx_px`, `cy_px`, `k1`, `k2`, `focus_position`.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use drivers::clock::monotonic_ns;

use crate::pty_link::PtyLink;
use crate::zoom::{Outgoing, ViscaCamera};

/// The header of `zoom.csv`.
pub const ZOOM_HEADER: &str = "kind,index,t_gps_ns,request_gps_ns,end_gps_ns,written_host_ns,packet,\
zoom_position,zoom_rate_per_s,f_mm,cx_px,cy_px,k1,k2,focus_position";

/// The image geometry the principal point is given in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Image {
    /// Image centre + `[camera] principal_offset_px`, px.
    pub principal_base_px: [f64; 2],
}

/// The reply-only columns of a truth row.
#[derive(Default)]
pub(crate) struct ReplyCols<'a> {
    pub(crate) request_ns: Option<i64>,
    pub(crate) end_ns: Option<i64>,
    pub(crate) written_host_ns: Option<i64>,
    pub(crate) packet: Option<&'a [u8]>,
}

/// Writes one truth row.
pub(crate) fn row(
    w: &mut impl Write,
    cam: &ViscaCamera,
    img: Image,
    kind: &str,
    index: u64,
    t_ns: i64,
    tail: ReplyCols<'_>,
) -> std::io::Result<()> {
    let z = cam.motor.position_at(t_ns);
    let lens = cam.lens_at_time(t_ns);
    let opt = |v: Option<i64>| v.map_or(String::new(), |v| v.to_string());
    let hex = tail.packet.map_or(String::new(), |b| {
        b.iter().map(|x| format!("{x:02X}")).collect::<Vec<_>>().join(" ")
    });
    writeln!(
        w,
        "{kind},{index},{t_ns},{},{},{},{hex},{z:.4},{:.4},{:.9},{:.6},{:.6},{:.9},{:.9},{}",
        opt(tail.request_ns),
        opt(tail.end_ns),
        opt(tail.written_host_ns),
        cam.motor.rate_at(t_ns),
        lens.f_mm,
        img.principal_base_px[0] + lens.principal_wander_px[0],
        img.principal_base_px[1] + lens.principal_wander_px[1],
        lens.k1,
        lens.k2,
        cam.focus_at(t_ns),
    )
}

/// What a [`serve`] run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ServeSummary {
    /// Bytes read from the host.
    pub bytes_in: u64,
    /// Replies written.
    pub replies: u64,
    /// Packets received that decoded / that were rejected.
    pub received: (u64, u64),
}

/// The run's timebase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// GPS time of the scenario start, ns.
    pub start_gps_ns: i64,
    /// `CLOCK_MONOTONIC` of the scenario start, ns.
    pub mono0: i64,
    /// Stop at this GPS time (None: at `stop` only).
    pub end_gps_ns: Option<i64>,
}

/// Serves `cam` on `link` until the clock's end (if any) or `stop`. Writes `zoom.csv` into
/// `truth_dir` and returns the camera (its motor is the truth for [`write_exposure_rows`]).
pub fn serve(
    mut cam: ViscaCamera,
    link: &mut PtyLink,
    img: Image,
    clock: Clock,
    stop: &AtomicBool,
    truth_dir: &Path,
) -> std::io::Result<(ViscaCamera, ServeSummary)> {
    let Clock { start_gps_ns, mono0, end_gps_ns } = clock;
    let mut w = BufWriter::new(File::create(truth_dir.join("zoom.csv"))?);
    writeln!(w, "{ZOOM_HEADER}")?;
    let gps = |mono: i64| start_gps_ns + (mono - mono0);
    let mono = |gps: i64| mono0 + (gps - start_gps_ns);
    let mut queue: VecDeque<Outgoing> = VecDeque::new();
    let mut sum = ServeSummary::default();
    let mut buf = [0u8; 256];
    loop {
        let now = monotonic_ns();
        if stop.load(Ordering::SeqCst) || end_gps_ns.is_some_and(|e| gps(now) >= e) {
            break;
        }
        queue.extend(cam.poll_due(gps(now)));
        // Due replies first, in the order the camera sends them.
        while let Some(o) = queue.front().copied() {
            if mono(o.end_ns) > monotonic_ns() {
                break;
            }
            queue.pop_front();
            let written = monotonic_ns();
            link.write(o.packet.as_bytes());
            let tail = ReplyCols {
                request_ns: o.request_ns,
                end_ns: Some(o.end_ns),
                written_host_ns: Some(written),
                packet: Some(o.packet.as_bytes()),
            };
            row(&mut w, &cam, img, "reply", sum.replies, o.sample_ns, tail)?;
            sum.replies += 1;
        }
        let next = queue.front().map(|o| o.end_ns).into_iter().chain(cam.next_due_ns()).min();
        let wait_ms = next.map_or(20, |t| ((mono(t) - monotonic_ns()).max(0) / 1_000_000).min(20));
        let n = link.read_timeout(&mut buf, wait_ms as u16);
        if n > 0 {
            let t = gps(monotonic_ns());
            sum.bytes_in += n as u64;
            // The camera's line is serial: its packets come out in end-time order.
            queue.extend(cam.receive(t, &buf[..n]));
        } else {
            cam.advance(gps(monotonic_ns()));
        }
    }
    w.flush()?;
    sum.received = cam.received;
    Ok((cam, sum))
}

/// Appends one `exposure` row per line of `truth_dir/exposures.csv` (its `index` and
/// `mid_gps_ns` columns) to `truth_dir/zoom.csv`.
pub fn write_exposure_rows(
    truth_dir: &Path,
    cam: &ViscaCamera,
    img: Image,
) -> std::io::Result<u64> {
    let ex = BufReader::new(File::open(truth_dir.join("exposures.csv"))?);
    let mut lines = ex.lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    let col = |name: &str| header.split(',').position(|c| c == name);
    let (Some(ci), Some(cm)) = (col("index"), col("mid_gps_ns")) else {
        return Err(std::io::Error::other("exposures.csv lacks index/mid_gps_ns"));
    };
    let mut w = BufWriter::new(File::options().append(true).open(truth_dir.join("zoom.csv"))?);
    let mut n = 0;
    for l in lines {
        let l = l?;
        let f: Vec<&str> = l.split(',').collect();
        let (Some(Ok(i)), Some(Ok(t))) =
            (f.get(ci).map(|s| s.parse::<u64>()), f.get(cm).map(|s| s.parse::<i64>()))
        else {
            continue;
        };
        row(&mut w, cam, img, "exposure", i, t, ReplyCols::default())?;
        n += 1;
    }
    w.flush()?;
    Ok(n)
}

/// The byte rate the camera's VISCA-over-IP side is modelled with: 10 Mbaud, so a packet's
/// "line time" is a few µs (the network's delay is the host's, not the camera's).
pub const IP_BAUD: u32 = 10_000_000;

/// Serves `cam` as a VISCA-over-IP camera on the UDP socket `sock` (the camera's port,
/// 52381 on a real one) until the clock's end or `stop`, writing `zoom.csv` as [`serve`] does.
///
/// Each datagram is decoded with `protocols::visca::ip`: RESET is answered at once with the
/// control ACK; a VISCA request goes to the camera (latency and jitter as on the serial line;
/// build `cam` with `baud = IP_BAUD`) and each packet it answers with is sent back, as payload
/// type 0111, with the request's sequence number, to the sender (a zoom direct's completion
/// with the zoom direct's number); a datagram that does not decode, or a reply sent to the
/// camera, gets the control ERROR `0F 02` (abnormal message) with its number. Sequence numbers
/// are echoed, not checked.
pub fn serve_udp(
    mut cam: ViscaCamera,
    sock: std::net::UdpSocket,
    img: Image,
    clock: Clock,
    stop: &AtomicBool,
    truth_dir: &Path,
) -> std::io::Result<(ViscaCamera, ServeSummary)> {
    use protocols::visca::ip::{self, Control, ControlError, Datagram, Payload};
    use protocols::visca::{Command, Message, RequestBody};
    let Clock { start_gps_ns, mono0, end_gps_ns } = clock;
    let mut w = BufWriter::new(File::create(truth_dir.join("zoom.csv"))?);
    writeln!(w, "{ZOOM_HEADER}")?;
    let gps = |mono: i64| start_gps_ns + (mono - mono0);
    let mono = |gps: i64| mono0 + (gps - start_gps_ns);
    let mut queue: VecDeque<(Outgoing, u32, std::net::SocketAddr)> = VecDeque::new();
    let mut due_tag: Option<(u32, std::net::SocketAddr)> = None;
    let mut sum = ServeSummary::default();
    let mut buf = [0u8; 512];
    // The camera's outages (`udp_outages`): the port closed in each window, then bound again.
    let addr = sock.local_addr()?;
    let outages: Vec<(i64, i64)> = cam
        .spec()
        .udp_outages
        .iter()
        .map(|[a, d]| {
            let at = start_gps_ns + (a * 1e9).round() as i64;
            (at, at + (d * 1e9).round() as i64)
        })
        .collect();
    let mut slot = Some(sock);
    loop {
        let now = monotonic_ns();
        if stop.load(Ordering::SeqCst) || end_gps_ns.is_some_and(|e| gps(now) >= e) {
            break;
        }
        if let Some(&(_, b)) = outages.iter().find(|(a, b)| (*a..*b).contains(&gps(now))) {
            // Down: the port closed, what was queued lost.
            slot = None;
            queue.clear();
            due_tag = None;
            let left = (b - gps(now)).clamp(0, 20_000_000);
            std::thread::sleep(std::time::Duration::from_nanos(left.max(100_000) as u64));
            continue;
        }
        let sock = match slot.take() {
            Some(s) => s,
            None => std::net::UdpSocket::bind(addr)?,
        };
        let sock = &*slot.insert(sock);
        if let Some((seq, peer)) = due_tag {
            for o in cam.poll_due(gps(now)) {
                queue.push_back((o, seq, peer));
                due_tag = None;
            }
        }
        while let Some((o, seq, peer)) = queue.front().copied() {
            if mono(o.end_ns) > monotonic_ns() {
                break;
            }
            queue.pop_front();
            let Ok(Message::Reply(r)) = protocols::visca::decode(o.packet.as_bytes()) else {
                continue; // the camera only sends replies on IP (no broadcasts)
            };
            let d = Datagram::visca(seq, Message::Reply(r));
            let written = monotonic_ns();
            sock.send_to(d.encode().as_bytes(), peer)?;
            let tail = ReplyCols {
                request_ns: o.request_ns,
                end_ns: Some(o.end_ns),
                written_host_ns: Some(written),
                packet: Some(o.packet.as_bytes()),
            };
            row(&mut w, &cam, img, "reply", sum.replies, o.sample_ns, tail)?;
            sum.replies += 1;
        }
        let next = queue.front().map(|q| q.0.end_ns).into_iter().chain(cam.next_due_ns()).min();
        let wait_ns =
            next.map_or(20 * 1_000_000, |t| (mono(t) - monotonic_ns()).clamp(0, 20_000_000));
        sock.set_read_timeout(Some(std::time::Duration::from_nanos(wait_ns.max(100_000) as u64)))?;
        let (n, peer) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                cam.advance(gps(monotonic_ns()));
                continue;
            }
            Err(e) => return Err(e),
        };
        let t = gps(monotonic_ns());
        sum.bytes_in += n as u64;
        let dg = &buf[..n];
        let seq_of = || dg.get(4..8).map_or(0, |b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
        match ip::decode(dg) {
            Ok(Datagram { payload: Payload::Control(Control::Reset), sequence, .. }) => {
                sock.send_to(Datagram::control(sequence, Control::Ack).encode().as_bytes(), peer)?;
            }
            Ok(Datagram { payload: Payload::Visca(Message::Request(r)), sequence, .. }) => {
                let starts_direct = matches!(
                    r.body,
                    RequestBody::Command(Command::ZoomDirect(_) | Command::ZoomFocusDirect { .. })
                );
                // Packets that fell due before this request go out first, under their tag.
                if let Some((s, p)) = due_tag {
                    for o in cam.poll_due(t) {
                        queue.push_back((o, s, p));
                        due_tag = None;
                    }
                }
                for o in cam.receive(t, &dg[ip::HEADER_LEN..]) {
                    queue.push_back((o, sequence, peer));
                }
                if starts_direct && cam.next_due_ns().is_some() {
                    due_tag = Some((sequence, peer));
                }
            }
            _ => {
                let e = Datagram::control(seq_of(), Control::Error(ControlError::Message));
                sock.send_to(e.encode().as_bytes(), peer)?;
                sum.received.1 += 1;
            }
        }
    }
    w.flush()?;
    sum.received.0 = cam.received.0;
    sum.received.1 += cam.received.1;
    Ok((cam, sum))
}
