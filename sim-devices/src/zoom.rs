//! The zoom camera block: a true zoom lens, its motor, a scenario zoom program, and a Sony
//! VISCA camera answering on a serial line (sans-IO here; [`crate::zoom_pty`] puts it on a
//! pty in real time).
//!
//! # The true lens
//!
//! The zoom encoder position `z` runs from 0x0000 (wide end) to 0x4000 (optical tele end), as
//! on Sony's FCB blocks (digital zoom is not emulated: positions above 0x4000 are clamped).
//! With `u = z / 0x4000` and `g(u) = u^curve_exponent` (the zoom-ratio tables of Sony lens
//! blocks grow slowly at the wide end and fast near tele: in the 25× table of the Polycom
//! Ceiling DocCam II manual's appendix "Zoom Ratio and Zoom Position", ×2 is at u = 0.37, ×5 at
//! 0.68, ×10 at 0.85, ×20 at 0.97, i.e. ln(ratio)/ln(25) ≈ u^1.5…2.2):
//!
//! * focal length `f = wide_mm · (tele_mm / wide_mm)^g(u)` (17–340 mm by default);
//! * principal point = image centre + `[camera] principal_offset_px` +
//!   `(wander_px[0] · sin(π u), −wander_px[1] · sin(1.7 π u))`: a few px of drift along the zoom;
//! * radial distortion interpolated in `g(u)`: `k1` from `k1_wide` (barrel, < 0) to `k1_tele`
//!   (slight pincushion, > 0), `k2` from `k2_wide` to `k2_tele`;
//! * focus position (auto focus on a far subject): `focus_wide + (focus_tele − focus_wide) ·
//!   g(u)`, Sony's 0x1000 (far end) … 0xC000 (near end) scale;
//! * focus breathing: at a focus `φ` other than the auto-focus one `φ_a(z)` (manual focus),
//!   `f = f_a · (1 + focus_breathing · g(u) · (φ − φ_a)/0xB000)` and
//!   `k1 = k1_a + focus_breathing_k1 · (φ − φ_a)/0xB000` (`0xB000` = the far…near range): by
//!   default f changes by 1.5 % over the whole focus range at tele and not at all at wide
//!   (a zoom lens breathes most at its long end), k1 by 0.001. Linear in the focus; at the
//!   auto-focus position the lens is exactly the auto-focus lens above.
//!
//! # The motor
//!
//! The motor moves the zoom at a speed up to `max_speed_per_s` (encoder counts per second);
//! VISCA variable speeds p = 0…7 run at `(p + 1)/8` of it, the standard tele/wide at p = 3
//! (half), zoom direct at full speed. Its position is piecewise linear in time and every
//! segment is kept, so the position at any past instant (an exposure's mid-time) is exact.
//!
//! # The program
//!
//! `[[camera.zoom.program]]` steps `{ at_s, position, speed_per_s }`: at `at_s` the motor
//! heads for `position` at `speed_per_s` (default: full speed) and holds it there. A hold is a
//! step; a continuous zoom is a step with a slow speed. The first VISCA lens command from the
//! host takes the motor over: the program's later steps are dropped.
//!
//! # VISCA
//!
//! The camera has address 1 until an `AddressSet` renumbers it. A request's bytes reach the
//! camera when its last byte has crossed the line at `baud` (8N1); the camera answers after
//! `reply_latency_us` plus a uniform jitter in `[0, reply_jitter_us]`, sampling the lens at
//! that instant, and its reply then takes its own line time. Commands get ACK (socket 1) and
//! completion (zoom direct: when the motor arrives; the others at once); inquiries get their
//! answer (zoom, focus, power, focus mode, version: vendor 0020, model 046F as an FCB-EV7520);
//! damaged input gets the VISCA error replies (syntax error for undecodable or unknown
//! packets, message length error for 16 bytes without terminator). `CommandCancel` on a
//! running zoom direct stops the motor (command cancelled); on an idle socket: no socket.
//! Focus: in auto mode focus follows the zoom; `CAM_Focus Direct` needs manual mode (in auto
//! the camera answers "not executable", as Sony's blocks do); the focus motor's travel time is
//! not emulated (a direct focus position is taken at once), nor are focus far/near drives (not
//! executable).

use protocols::visca::{
    Address, Answer, Command, ErrorKind, Event, FocusMode, Framer, Inquiry, Message, Packet,
    Recipient, Rejection, Reply, ReplyBody, Request, RequestBody, Socket, Speed, Version,
};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use crate::serial_line::SerialLine;

/// The optical tele end of the zoom encoder.
pub const TELE_POSITION: u16 = 0x4000;

/// The focus encoder's range, far (0x1000) to near (0xC000), counts: the focus breathing's
/// unit.
pub const FOCUS_SPAN: f64 = 45056.0;

/// `[camera.zoom]`: the zoom lens, its motor, its VISCA link and the zoom program.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoomSpec {
    /// Focal length at the wide end, mm.
    #[serde(default = "d_wide")]
    pub wide_mm: f64,
    /// Focal length at the optical tele end (0x4000), mm.
    #[serde(default = "d_tele")]
    pub tele_mm: f64,
    /// Exponent of `g(u) = u^e` in `f = wide·(tele/wide)^g(u)`.
    #[serde(default = "d_curve")]
    pub curve_exponent: f64,
    /// Principal point wander amplitudes along the zoom, px (u, v).
    #[serde(default = "d_wander")]
    pub wander_px: [f64; 2],
    /// k1 at the wide end (barrel < 0).
    #[serde(default = "d_k1w")]
    pub k1_wide: f64,
    /// k1 at the tele end (pincushion > 0).
    #[serde(default = "d_k1t")]
    pub k1_tele: f64,
    /// k2 at the wide end.
    #[serde(default = "d_k2w")]
    pub k2_wide: f64,
    /// k2 at the tele end.
    #[serde(default)]
    pub k2_tele: f64,
    /// Auto-focus position (far subject) at the wide end.
    #[serde(default = "d_focus_wide")]
    pub focus_wide: u16,
    /// Auto-focus position (far subject) at the tele end.
    #[serde(default = "d_focus_tele")]
    pub focus_tele: u16,
    /// Focus breathing of f: its relative change over the whole focus range (0x1000 …
    /// 0xC000) at the tele end, scaled by `g(u)` along the zoom.
    #[serde(default = "d_breathing")]
    pub focus_breathing: f64,
    /// Focus breathing of k1: its change over the whole focus range.
    #[serde(default = "d_breathing_k1")]
    pub focus_breathing_k1: f64,
    /// Fastest zoom motor speed, encoder counts per second.
    #[serde(default = "d_max_speed")]
    pub max_speed_per_s: f64,
    /// Zoom position at the scenario start.
    #[serde(default)]
    pub start_position: u16,
    /// Serial line speed, baud (8N1).
    #[serde(default = "d_baud")]
    pub baud: u32,
    /// Camera processing time from a request's last byte to its reply, µs.
    #[serde(default = "d_latency")]
    pub reply_latency_us: f64,
    /// Width of the uniform jitter added to the processing time, µs.
    #[serde(default = "d_jitter")]
    pub reply_jitter_us: f64,
    /// `podsim emit` only: the rate at which the emulated host (podd) polls the zoom position
    /// (`CAM_ZoomPosInq`), Hz.
    #[serde(default = "d_poll_hz")]
    pub host_poll_hz: f64,
    /// `podsim emit` only: the emulated host polls the focus position too
    /// (`CAM_FocusPosInq` right after each `CAM_ZoomPosInq`, in the same write).
    #[serde(default)]
    pub host_poll_focus: bool,
    /// The zoom program.
    #[serde(default)]
    pub program: Vec<ZoomStep>,
    /// `podsim run` over VISCA over IP only: `[at_s, duration_s]` windows in which the camera's
    /// IP server goes away (its port closed: the host's datagrams get ICMP port unreachable)
    /// and then comes back on the same port, as a camera block that reboots. The camera's lens
    /// and motor carry on (the truth stays continuous); replies in flight are lost.
    #[serde(default)]
    pub udp_outages: Vec<[f64; 2]>,
}

/// One step of the zoom program.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ZoomStep {
    /// Start, s after the scenario start.
    pub at_s: f64,
    /// Target zoom position (0 … 0x4000).
    pub position: u16,
    /// Motor speed, counts/s (default and cap: `max_speed_per_s`).
    #[serde(default)]
    pub speed_per_s: Option<f64>,
    /// Manual focus: at `at_s` the focus is set to this position (focus mode manual; the
    /// focus motor's travel is not emulated). Absent: the focus is left as it is.
    #[serde(default)]
    pub focus: Option<u16>,
}

fn d_wide() -> f64 {
    17.0
}
fn d_tele() -> f64 {
    340.0
}
fn d_curve() -> f64 {
    1.8
}
fn d_wander() -> [f64; 2] {
    [2.5, 1.5]
}
fn d_k1w() -> f64 {
    -0.08
}
fn d_k1t() -> f64 {
    0.004
}
fn d_k2w() -> f64 {
    0.01
}
fn d_focus_wide() -> u16 {
    0x1000
}
fn d_focus_tele() -> u16 {
    0x2000
}
fn d_breathing() -> f64 {
    0.015
}
fn d_breathing_k1() -> f64 {
    0.001
}
fn d_max_speed() -> f64 {
    f64::from(TELE_POSITION) / 4.0
}
fn d_poll_hz() -> f64 {
    20.0
}
fn d_baud() -> u32 {
    9600
}
fn d_latency() -> f64 {
    8000.0
}
fn d_jitter() -> f64 {
    2000.0
}

impl Default for ZoomSpec {
    fn default() -> Self {
        toml::from_str("").expect("all zoom fields have defaults")
    }
}

/// The first invalid value of a `[camera.zoom]` table ([`ZoomSpec::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ZoomSpecError {
    /// The focal range is empty or not positive.
    #[error("camera.zoom: need 0 < wide_mm < tele_mm")]
    FocalRange,
    /// A rate of the lens or its line is not positive.
    #[error("camera.zoom: curve_exponent, max_speed_per_s, baud must be > 0")]
    NotPositive,
    /// The host's inquiry rate is not a positive finite rate.
    #[error("camera.zoom: host_poll_hz must be > 0")]
    HostPollRate,
    /// The reply latency or jitter is negative.
    #[error("camera.zoom: reply_latency_us and reply_jitter_us must be ≥ 0")]
    ReplyTiming,
    /// A program step is out of time order or past the tele end.
    #[error("camera.zoom.program: steps in time order, position ≤ 0x4000")]
    ProgramOrder,
    /// A program step's speed is not positive.
    #[error("camera.zoom.program: speed_per_s must be > 0")]
    ProgramSpeed,
    /// A program step's focus is outside the focus range 0x1000 … 0xC000, or the breathing
    /// is not finite.
    #[error("camera.zoom: program focus within 0x1000 … 0xC000, focus_breathing(_k1) finite")]
    ProgramFocus,
    /// A `udp_outages` window is not `[at_s ≥ 0, duration_s > 0]`.
    #[error("camera.zoom.udp_outages: each [at_s ≥ 0, duration_s > 0]")]
    UdpOutage,
    /// The start position is past the tele end.
    #[error("camera.zoom.start_position must be ≤ 0x4000")]
    StartPosition,
}

impl ZoomSpec {
    /// The first invalid value, if any.
    pub fn check(&self) -> Result<(), ZoomSpecError> {
        if !(self.wide_mm > 0.0 && self.tele_mm > self.wide_mm) {
            return Err(ZoomSpecError::FocalRange);
        }
        if !(self.curve_exponent > 0.0 && self.max_speed_per_s > 0.0 && self.baud > 0) {
            return Err(ZoomSpecError::NotPositive);
        }
        if !(self.host_poll_hz > 0.0 && self.host_poll_hz.is_finite()) {
            return Err(ZoomSpecError::HostPollRate);
        }
        if !(self.reply_latency_us >= 0.0 && self.reply_jitter_us >= 0.0) {
            return Err(ZoomSpecError::ReplyTiming);
        }
        let mut last = f64::NEG_INFINITY;
        for s in &self.program {
            if s.at_s.is_nan() || s.at_s < last || s.position > TELE_POSITION {
                return Err(ZoomSpecError::ProgramOrder);
            }
            if s.speed_per_s.is_some_and(|v| v.is_nan() || v <= 0.0) {
                return Err(ZoomSpecError::ProgramSpeed);
            }
            if s.focus.is_some_and(|f| !(0x1000..=0xC000).contains(&f)) {
                return Err(ZoomSpecError::ProgramFocus);
            }
            last = s.at_s;
        }
        if !(self.focus_breathing.is_finite() && self.focus_breathing_k1.is_finite()) {
            return Err(ZoomSpecError::ProgramFocus);
        }
        if self
            .udp_outages
            .iter()
            .any(|[a, d]| !(a.is_finite() && *a >= 0.0 && d.is_finite() && *d > 0.0))
        {
            return Err(ZoomSpecError::UdpOutage);
        }
        if self.start_position > TELE_POSITION {
            return Err(ZoomSpecError::StartPosition);
        }
        Ok(())
    }

    fn g(&self, z: f64) -> f64 {
        (z / f64::from(TELE_POSITION)).clamp(0.0, 1.0).powf(self.curve_exponent)
    }

    /// The true lens at zoom position `z` (counts, fractional while moving) and manual focus
    /// `focus` (counts): the auto-focus lens with the focus breathing (module docs).
    pub fn lens_at_focus(&self, z: f64, focus: f64) -> LensState {
        let mut l = self.lens_at(z);
        let auto = self.auto_focus(z);
        let x = (focus - auto) / FOCUS_SPAN;
        l.f_mm *= 1.0 + self.focus_breathing * self.g(z) * x;
        l.k1 += self.focus_breathing_k1 * x;
        l.focus = focus.round().clamp(0.0, f64::from(u16::MAX)) as u16;
        l
    }

    /// The auto-focus position at zoom `z` (counts, not rounded).
    fn auto_focus(&self, z: f64) -> f64 {
        f64::from(self.focus_wide)
            + (f64::from(self.focus_tele) - f64::from(self.focus_wide)) * self.g(z)
    }

    /// The true lens at zoom position `z` (counts, fractional while moving).
    pub fn lens_at(&self, z: f64) -> LensState {
        let u = (z / f64::from(TELE_POSITION)).clamp(0.0, 1.0);
        let g = self.g(z);
        let pi = std::f64::consts::PI;
        LensState {
            f_mm: self.wide_mm * (self.tele_mm / self.wide_mm).powf(g),
            principal_wander_px: [
                self.wander_px[0] * (pi * u).sin(),
                -self.wander_px[1] * (1.7 * pi * u).sin(),
            ],
            k1: self.k1_wide + (self.k1_tele - self.k1_wide) * g,
            k2: self.k2_wide + (self.k2_tele - self.k2_wide) * g,
            focus: self.auto_focus(z).round() as u16,
        }
    }
}

/// The true lens at one zoom position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensState {
    /// Focal length, mm.
    pub f_mm: f64,
    /// Principal point minus (image centre + `principal_offset_px`), px.
    pub principal_wander_px: [f64; 2],
    /// Radial distortion k1.
    pub k1: f64,
    /// Radial distortion k2.
    pub k2: f64,
    /// Auto-focus position.
    pub focus: u16,
}

/// One segment of the motor's motion: from `p0` at `t0_ns` towards `target` at `speed`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    t0_ns: i64,
    p0: f64,
    target: f64,
    speed_per_s: f64,
}

impl Segment {
    fn at(&self, t_ns: i64) -> f64 {
        let d = self.speed_per_s * (t_ns - self.t0_ns).max(0) as f64 * 1e-9;
        if self.target >= self.p0 {
            (self.p0 + d).min(self.target)
        } else {
            (self.p0 - d).max(self.target)
        }
    }

    fn arrival_ns(&self) -> i64 {
        let dt = (self.target - self.p0).abs() / self.speed_per_s;
        self.t0_ns + (dt * 1e9).ceil() as i64
    }
}

/// The zoom motor: piecewise-linear motion, every segment kept.
#[derive(Debug, Clone)]
pub struct Motor {
    segments: Vec<Segment>,
    max_speed_per_s: f64,
}

impl Motor {
    /// At rest at `position` from `t0_ns`.
    pub fn new(t0_ns: i64, position: u16, max_speed_per_s: f64) -> Motor {
        let p = f64::from(position);
        Motor {
            segments: vec![Segment { t0_ns, p0: p, target: p, speed_per_s: 1.0 }],
            max_speed_per_s,
        }
    }

    /// Position at `t_ns` (counts; exact for any time since the start).
    pub fn position_at(&self, t_ns: i64) -> f64 {
        let i = self.segments.partition_point(|s| s.t0_ns <= t_ns);
        self.segments[i.saturating_sub(1)].at(t_ns)
    }

    /// Speed at `t_ns`, counts/s (signed: + towards tele).
    pub fn rate_at(&self, t_ns: i64) -> f64 {
        let i = self.segments.partition_point(|s| s.t0_ns <= t_ns);
        let s = &self.segments[i.saturating_sub(1)];
        if t_ns >= s.arrival_ns() || s.target == s.p0 {
            0.0
        } else {
            s.speed_per_s.copysign(s.target - s.p0)
        }
    }

    /// From `t_ns` on, head for `target` at `speed` (capped at the maximum); returns the
    /// arrival time. Segments after `t_ns` (none, when commands come in time order) are
    /// dropped.
    pub fn go(&mut self, t_ns: i64, target: u16, speed_per_s: f64) -> i64 {
        let p0 = self.position_at(t_ns);
        self.segments.retain(|s| s.t0_ns <= t_ns);
        let s = Segment {
            t0_ns: t_ns,
            p0,
            target: f64::from(target.min(TELE_POSITION)),
            speed_per_s: speed_per_s.min(self.max_speed_per_s).max(1e-9),
        };
        self.segments.push(s);
        s.arrival_ns()
    }

    /// Stop where it is at `t_ns`.
    pub fn stop(&mut self, t_ns: i64) {
        let p = self.position_at(t_ns);
        self.segments.retain(|s| s.t0_ns <= t_ns);
        self.segments.push(Segment { t0_ns: t_ns, p0: p, target: p, speed_per_s: 1.0 });
    }

    /// Speed of VISCA variable speed `s`: (s + 1)/8 of the maximum.
    pub fn speed_of(&self, s: Speed) -> f64 {
        self.max_speed_per_s * f64::from(s.get() + 1) / 8.0
    }
}

/// One packet the camera sends, with its times and the lens it reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outgoing {
    /// When the camera composed it (the lens was sampled here), ns.
    pub sample_ns: i64,
    /// When its last byte has left the camera, ns.
    pub end_ns: i64,
    /// When the request it answers had arrived (its last byte), ns; `None` for a completion
    /// that fell due on its own.
    pub request_ns: Option<i64>,
    /// The packet.
    pub packet: Packet,
    /// The zoom position sampled for an inquiry answer (zoom and focus inquiries).
    pub zoom_position: Option<f64>,
}

/// The camera's reply-timing model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Processing latency, ns.
    pub latency_ns: i64,
    /// Width of the uniform jitter, ns.
    pub jitter_ns: i64,
}

/// The emulated VISCA camera block (sans-IO): bytes from the host in, timed packets out.
#[derive(Debug)]
pub struct ViscaCamera {
    spec: ZoomSpec,
    /// The zoom motor (the truth of the zoom position at every instant).
    pub motor: Motor,
    framer: Framer,
    address: Address,
    program: Vec<(i64, ZoomStep)>,
    next_step: usize,
    host_has_lens: bool,
    power: bool,
    /// The focus over time: from each instant on, auto (None) or manual at this position;
    /// every change is kept, so the focus at any past instant (an exposure's mid-time) is
    /// exact.
    focus_log: Vec<(i64, Option<u16>)>,
    /// Zoom direct running in socket 1: the time its completion is due.
    zoom_direct_done_ns: Option<i64>,
    tx: SerialLine,
    rx: SerialLine,
    timing: Timing,
    rng: StdRng,
    /// Packets the camera received that decoded, and that it rejected.
    pub received: (u64, u64),
}

impl ViscaCamera {
    /// A camera at rest at `spec.start_position` from `start_ns`, its program starting then.
    pub fn new(spec: &ZoomSpec, start_ns: i64, rng: StdRng) -> ViscaCamera {
        let program =
            spec.program.iter().map(|s| (start_ns + (s.at_s * 1e9).round() as i64, *s)).collect();
        ViscaCamera {
            motor: Motor::new(start_ns, spec.start_position, spec.max_speed_per_s),
            spec: spec.clone(),
            framer: Framer::new(),
            address: Address::ONE,
            program,
            next_step: 0,
            host_has_lens: false,
            power: true,
            focus_log: vec![(i64::MIN, None)],
            zoom_direct_done_ns: None,
            tx: SerialLine::new(spec.baud),
            rx: SerialLine::new(spec.baud),
            timing: Timing {
                latency_ns: (spec.reply_latency_us * 1e3).round() as i64,
                jitter_ns: (spec.reply_jitter_us * 1e3).round() as i64,
            },
            rng,
            received: (0, 0),
        }
    }

    /// The lens model.
    pub fn spec(&self) -> &ZoomSpec {
        &self.spec
    }

    /// Applies the program's steps up to `t_ns` (call before reading the motor at `t_ns`).
    pub fn advance(&mut self, t_ns: i64) {
        while !self.host_has_lens
            && let Some(&(t0, s)) = self.program.get(self.next_step)
            && t0 <= t_ns
        {
            let v = s.speed_per_s.unwrap_or(self.spec.max_speed_per_s);
            self.motor.go(t0, s.position, v);
            if let Some(f) = s.focus {
                self.set_focus(t0, Some(f));
            }
            self.next_step += 1;
        }
    }

    /// The manual focus position in force at `t_ns` (None: auto focus).
    fn manual_focus_at(&self, t_ns: i64) -> Option<u16> {
        let k = self.focus_log.partition_point(|&(t0, _)| t0 <= t_ns);
        self.focus_log[k.saturating_sub(1)].1
    }

    /// From `t_ns` on: auto focus (None) or manual at this position.
    fn set_focus(&mut self, t_ns: i64, focus: Option<u16>) {
        self.focus_log.push((t_ns, focus));
    }

    /// The focus mode now (after the last change).
    fn focus_mode(&self) -> FocusMode {
        match self.focus_log.last() {
            Some((_, Some(_))) => FocusMode::Manual,
            _ => FocusMode::Auto,
        }
    }

    /// The focus position at `t_ns`.
    pub fn focus_at(&self, t_ns: i64) -> u16 {
        match self.manual_focus_at(t_ns) {
            None => self.spec.lens_at(self.motor.position_at(t_ns)).focus,
            Some(f) => f,
        }
    }

    /// The true lens at `t_ns`: the zoom motor's position and the focus then (auto focus:
    /// [`ZoomSpec::lens_at`]; manual: with the breathing, [`ZoomSpec::lens_at_focus`]).
    pub fn lens_at_time(&self, t_ns: i64) -> LensState {
        let z = self.motor.position_at(t_ns);
        match self.manual_focus_at(t_ns) {
            None => self.spec.lens_at(z),
            Some(f) => self.spec.lens_at_focus(z, f64::from(f)),
        }
    }

    /// Bytes written by the host at `t_ns` (the instant they were read off the pty): returns
    /// the packets the camera sends in answer, in order.
    pub fn receive(&mut self, t_ns: i64, bytes: &[u8]) -> Vec<Outgoing> {
        // The bytes cross the line at the baud: byte i arrives i + 1 byte times after the line
        // starts sending them, and each packet is handled when its own last byte has arrived
        // (two inquiries in one write are answered one after the other, as a camera does).
        let line_start_ns = self.rx.send(t_ns, bytes.len()).start_ns;
        let mut work: Vec<(i64, Result<Message, Rejection>)> = Vec::new();
        for (i, b) in bytes.iter().enumerate() {
            self.framer.feed(std::slice::from_ref(b));
            let at_ns = line_start_ns + self.rx.duration_ns(i + 1);
            while let Some(ev) = self.framer.poll() {
                match ev {
                    Event::Packet { message, .. } => work.push((at_ns, Ok(message))),
                    Event::Rejected { reason, .. } => work.push((at_ns, Err(reason))),
                }
            }
        }
        let mut out = Vec::new();
        for (arrived_ns, w) in work {
            let jitter = if self.timing.jitter_ns > 0 {
                rand::Rng::random_range(&mut self.rng, 0..=self.timing.jitter_ns)
            } else {
                0
            };
            let t = arrived_ns + self.timing.latency_ns + jitter;
            self.flush_due(t, &mut out);
            self.advance(t);
            let answers_from = out.len();
            match w {
                Ok(m) => {
                    self.received.0 += 1;
                    self.handle(t, m, &mut out);
                }
                Err(r) => {
                    self.received.1 += 1;
                    let kind = match r {
                        Rejection::TooLong => ErrorKind::MessageLength,
                        Rejection::Decode(_) => ErrorKind::Syntax,
                    };
                    self.error(t, socket(0), kind, &mut out);
                }
            }
            for o in &mut out[answers_from..] {
                o.request_ns = Some(arrived_ns);
            }
        }
        out
    }

    fn send(&mut self, t_ns: i64, packet: Packet, zoom: Option<f64>, out: &mut Vec<Outgoing>) {
        let slot = self.tx.send(t_ns, packet.as_bytes().len());
        out.push(Outgoing {
            sample_ns: t_ns,
            end_ns: slot.end_ns,
            request_ns: None,
            packet,
            zoom_position: zoom,
        });
    }

    fn reply(&mut self, t_ns: i64, body: ReplyBody, out: &mut Vec<Outgoing>) {
        let p = Reply { from: self.address, body }.encode();
        self.send(t_ns, p, None, out);
    }

    fn error(&mut self, t_ns: i64, s: Socket, kind: ErrorKind, out: &mut Vec<Outgoing>) {
        self.reply(t_ns, ReplyBody::Error { socket: s, kind }, out);
    }

    fn ack_done(&mut self, t_ns: i64, out: &mut Vec<Outgoing>) {
        self.reply(t_ns, ReplyBody::Ack(socket(1)), out);
        self.reply(t_ns, ReplyBody::Completion(socket(1)), out);
    }

    /// When the running zoom direct's completion is due, if one runs.
    pub fn next_due_ns(&self) -> Option<i64> {
        self.zoom_direct_done_ns
    }

    /// The packets that fall due by `t_ns` without a request (a zoom direct's completion when
    /// the motor arrives). Call it before [`Self::receive`] with a later time, so the line
    /// carries packets in time order.
    pub fn poll_due(&mut self, t_ns: i64) -> Vec<Outgoing> {
        let mut out = Vec::new();
        self.flush_due(t_ns, &mut out);
        out
    }

    fn flush_due(&mut self, t_ns: i64, out: &mut Vec<Outgoing>) {
        if let Some(d) = self.zoom_direct_done_ns
            && d <= t_ns
        {
            self.zoom_direct_done_ns = None;
            self.advance(d);
            self.reply(d, ReplyBody::Completion(socket(1)), out);
        }
    }

    fn handle(&mut self, t: i64, m: Message, out: &mut Vec<Outgoing>) {
        let Message::Request(r) = m else {
            return; // a reply on the camera's input: not for it
        };
        match r.to {
            Recipient::Broadcast => {
                match r.body {
                    RequestBody::AddressSet(w) => {
                        if let Some(a) = Address::new(w) {
                            self.address = a;
                        }
                        let next = Request {
                            to: Recipient::Broadcast,
                            body: RequestBody::AddressSet(w.saturating_add(1).min(8)),
                        };
                        self.send(t, next.encode(), None, out);
                    }
                    RequestBody::Command(Command::IfClear) => {
                        self.cancel_running(t, out, false);
                        self.send(t, Request::if_clear_broadcast().encode(), None, out);
                    }
                    _ => {}
                }
                return;
            }
            Recipient::Camera(a) if a != self.address => return,
            Recipient::Camera(_) => {}
        }
        match r.body {
            RequestBody::Inquiry(q) => self.inquiry(t, q, out),
            RequestBody::Command(c) => self.command(t, c, out),
            RequestBody::Cancel(s) => {
                if s.get() == 1 && self.zoom_direct_done_ns.is_some() {
                    self.cancel_running(t, out, true);
                } else {
                    self.error(t, s, ErrorKind::NoSocket, out);
                }
            }
            RequestBody::AddressSet(_) | RequestBody::Other(_) => {
                self.error(t, socket(0), ErrorKind::Syntax, out)
            }
        }
    }

    /// Stops a running zoom direct (its completion is never sent); `report`: send "command
    /// cancelled" for it.
    fn cancel_running(&mut self, t: i64, out: &mut Vec<Outgoing>, report: bool) {
        if self.zoom_direct_done_ns.take().is_some() {
            self.motor.stop(t);
            if report {
                self.error(t, socket(1), ErrorKind::Cancelled, out);
            }
        }
    }

    fn inquiry(&mut self, t: i64, q: Inquiry, out: &mut Vec<Outgoing>) {
        let z = self.motor.position_at(t);
        let answer = match q {
            Inquiry::Power => Answer::Power(self.power),
            Inquiry::FocusMode => Answer::FocusMode(self.focus_mode()),
            Inquiry::ZoomPosition => Answer::ZoomPosition(z.round() as u16),
            Inquiry::FocusPosition => Answer::FocusPosition(self.focus_at(t)),
            Inquiry::Version => Answer::Version(Version {
                vendor: 0x0020,
                model: 0x046F,
                rom: 0x0100,
                max_socket: 2,
            }),
        };
        let sampled = matches!(q, Inquiry::ZoomPosition | Inquiry::FocusPosition).then_some(z);
        match Reply::with_answer(self.address, &answer) {
            Some(r) => self.send(t, r.encode(), sampled, out),
            None => self.error(t, socket(0), ErrorKind::NotExecutable, out),
        }
    }

    fn command(&mut self, t: i64, c: Command, out: &mut Vec<Outgoing>) {
        use Command as C;
        let lens = matches!(
            c,
            C::ZoomStop
                | C::ZoomTele
                | C::ZoomWide
                | C::ZoomTeleAt(_)
                | C::ZoomWideAt(_)
                | C::ZoomDirect(_)
                | C::ZoomFocusDirect { .. }
        );
        if lens {
            self.host_has_lens = true;
            // A new zoom command supersedes a running zoom direct, which completes now.
            if self.zoom_direct_done_ns.take().is_some() {
                self.reply(t, ReplyBody::Completion(socket(1)), out);
            }
        }
        let half = Speed::new(3).unwrap_or(Speed::MAX);
        match c {
            C::ZoomStop => self.motor.stop(t),
            C::ZoomTele => {
                let v = self.motor.speed_of(half);
                self.motor.go(t, TELE_POSITION, v);
            }
            C::ZoomWide => {
                let v = self.motor.speed_of(half);
                self.motor.go(t, 0, v);
            }
            C::ZoomTeleAt(s) => {
                let v = self.motor.speed_of(s);
                self.motor.go(t, TELE_POSITION, v);
            }
            C::ZoomWideAt(s) => {
                let v = self.motor.speed_of(s);
                self.motor.go(t, 0, v);
            }
            C::ZoomDirect(z) | C::ZoomFocusDirect { zoom: z, .. } => {
                if let C::ZoomFocusDirect { focus, .. } = c {
                    if self.focus_mode() == FocusMode::Auto {
                        return self.error(t, socket(1), ErrorKind::NotExecutable, out);
                    }
                    self.set_focus(t, Some(focus));
                }
                let done = self.motor.go(t, z, self.spec.max_speed_per_s);
                self.reply(t, ReplyBody::Ack(socket(1)), out);
                if done <= t {
                    self.reply(t, ReplyBody::Completion(socket(1)), out);
                } else {
                    self.zoom_direct_done_ns = Some(done);
                }
                return;
            }
            C::FocusDirect(f) => {
                if self.focus_mode() == FocusMode::Auto {
                    return self.error(t, socket(1), ErrorKind::NotExecutable, out);
                }
                self.set_focus(t, Some(f));
            }
            C::FocusAuto => self.set_focus(t, None),
            C::FocusManual | C::FocusAutoManualToggle if self.focus_mode() == FocusMode::Auto => {
                let f = self.focus_at(t);
                self.set_focus(t, Some(f));
            }
            C::FocusAutoManualToggle => self.set_focus(t, None),
            C::FocusManual => {}
            C::Power(on) => self.power = on,
            C::IfClear => {
                self.cancel_running(t, out, false);
                return self.reply(t, ReplyBody::Completion(socket(0)), out);
            }
            C::FocusStop
            | C::FocusFar
            | C::FocusNear
            | C::FocusFarAt(_)
            | C::FocusNearAt(_)
            | C::FocusOnePush
            | C::FocusInfinity => {
                return self.error(t, socket(1), ErrorKind::NotExecutable, out);
            }
        }
        self.ack_done(t, out);
    }
}

fn socket(s: u8) -> Socket {
    Socket::new(s).unwrap_or(Socket::new(0).expect("0 is a socket"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::visca::{decode, ip::MAX_DATAGRAM_LEN};
    use rand::SeedableRng;

    const S: i64 = 1_000_000_000;

    fn spec() -> ZoomSpec {
        toml::from_str(
            "reply_latency_us = 8000\nreply_jitter_us = 2000\n\
             [[program]]\nat_s = 1.0\nposition = 16384\nspeed_per_s = 2048\n",
        )
        .unwrap()
    }

    fn cam() -> ViscaCamera {
        ViscaCamera::new(&spec(), 0, StdRng::seed_from_u64(7))
    }

    fn replies(out: &[Outgoing]) -> Vec<ReplyBody> {
        out.iter()
            .map(|o| match decode(o.packet.as_bytes()) {
                Ok(Message::Reply(r)) => r.body,
                other => panic!("{other:?}"),
            })
            .collect()
    }

    fn wire(n: usize) -> i64 {
        // 10 bits per byte at 9600 baud, rounded up.
        (n as u64 * 10 * S as u64).div_ceil(9600) as i64
    }

    #[test]
    fn lens_is_monotone_from_wide_to_tele_with_barrel_to_pincushion() {
        let s = ZoomSpec::default();
        let w = s.lens_at(0.0);
        let t = s.lens_at(f64::from(TELE_POSITION));
        assert!((w.f_mm - 17.0).abs() < 1e-12 && (t.f_mm - 340.0).abs() < 1e-9);
        assert!(w.k1 < 0.0 && t.k1 > 0.0);
        let mut last = 0.0;
        for z in (0..=16384).step_by(64) {
            let l = s.lens_at(f64::from(z));
            assert!(l.f_mm > last);
            last = l.f_mm;
            assert!(l.principal_wander_px.iter().all(|p| p.abs() <= 2.5));
        }
        // Nonlinear: mid-range is far below the geometric mean of the ends.
        assert!(s.lens_at(8192.0).f_mm < (17.0f64 * 340.0).sqrt() * 0.8);
        let _ = MAX_DATAGRAM_LEN;
    }

    #[test]
    fn inquiry_answers_follow_the_program_after_the_configured_latency() {
        let mut c = cam();
        let q = Request::inquiry(Address::ONE, Inquiry::ZoomPosition).encode();
        for t in [0, S / 2, 3 * S / 2, 2 * S, 5 * S, 12 * S] {
            let out = c.receive(t, q.as_bytes());
            assert_eq!(out.len(), 1);
            let o = out[0];
            let lat = o.sample_ns - (t + wire(5));
            assert!((8_000_000..=10_000_000).contains(&lat), "{lat}");
            assert_eq!(o.end_ns - o.sample_ns, wire(7));
            // The program: rest at 0 until 1 s, then 2048 counts/s up to 0x4000.
            let ts = o.sample_ns as f64 * 1e-9;
            let want = (2048.0 * (ts - 1.0)).clamp(0.0, 16384.0);
            let ReplyBody::Answer(_) = replies(&out)[0] else { panic!() };
            let Ok(Message::Reply(r)) = decode(o.packet.as_bytes()) else { panic!() };
            let Answer::ZoomPosition(z) = r.answer(Inquiry::ZoomPosition).unwrap() else {
                panic!()
            };
            assert!((f64::from(z) - want).abs() <= 0.5 + 1e-6, "{t}: {z} vs {want}");
            assert_eq!(o.zoom_position.map(f64::round), Some(f64::from(z)));
        }
    }

    #[test]
    fn zoom_direct_acks_then_completes_when_the_motor_arrives_and_takes_over() {
        let mut c = cam();
        let out = c.receive(
            0,
            Request::command(Address::ONE, Command::ZoomDirect(0x2000)).encode().as_bytes(),
        );
        assert_eq!(replies(&out), vec![ReplyBody::Ack(socket(1))]);
        let t_cmd = out[0].sample_ns;
        // Full speed 4096/s: 0x2000 counts take 2 s.
        let due = c.next_due_ns().unwrap();
        assert_eq!(due, t_cmd + 2 * S);
        assert!(c.poll_due(due - 1).is_empty());
        let done = c.poll_due(due);
        assert_eq!(replies(&done), vec![ReplyBody::Completion(socket(1))]);
        // The host took the lens: the program's step at 1 s never ran.
        assert_eq!(c.motor.position_at(10 * S), 8192.0);
    }

    #[test]
    fn cancel_stops_a_running_zoom_direct_and_errors_are_typed() {
        let mut c = cam();
        c.receive(
            0,
            Request::command(Address::ONE, Command::ZoomDirect(0x4000)).encode().as_bytes(),
        );
        let cancel =
            Request { to: Recipient::Camera(Address::ONE), body: RequestBody::Cancel(socket(1)) };
        let out = c.receive(S, cancel.encode().as_bytes());
        assert_eq!(
            replies(&out),
            vec![ReplyBody::Error { socket: socket(1), kind: ErrorKind::Cancelled }]
        );
        assert_eq!(c.next_due_ns(), None);
        let z = c.motor.position_at(out[0].sample_ns);
        assert_eq!(c.motor.position_at(100 * S), z);
        let out = c.receive(2 * S, cancel.encode().as_bytes());
        assert_eq!(
            replies(&out),
            vec![ReplyBody::Error { socket: socket(1), kind: ErrorKind::NoSocket }]
        );
        // Damaged input, an unknown command, a focus drive in auto focus, 16 bytes without FF.
        let out = c.receive(
            3 * S,
            &[0x81, 0x01, 0x04, 0x07, 0x45, 0xFF, 0x81, 0x01, 0x04, 0x3F, 0x02, 0x01, 0xFF],
        );
        let syntax = ReplyBody::Error { socket: socket(0), kind: ErrorKind::Syntax };
        assert_eq!(replies(&out), vec![syntax, syntax]);
        let out = c.receive(
            4 * S,
            Request::command(Address::ONE, Command::FocusDirect(0x3000)).encode().as_bytes(),
        );
        assert_eq!(
            replies(&out),
            vec![ReplyBody::Error { socket: socket(1), kind: ErrorKind::NotExecutable }]
        );
        let out = c.receive(5 * S, &[0x81; 16]);
        assert_eq!(
            replies(&out),
            vec![ReplyBody::Error { socket: socket(0), kind: ErrorKind::MessageLength }]
        );
        // Decoded: zoom direct, 2 cancels, the unknown 04 3F, focus direct; rejected: 2.
        assert_eq!(c.received, (5, 2));
    }

    #[test]
    fn address_set_renumbers_and_manual_focus_holds() {
        let mut c = cam();
        let out = c.receive(
            0,
            Request { to: Recipient::Broadcast, body: RequestBody::AddressSet(3) }
                .encode()
                .as_bytes(),
        );
        assert_eq!(out[0].packet.as_bytes(), &[0x88, 0x30, 0x04, 0xFF]);
        // Requests to address 1 are no longer for it.
        assert!(
            c.receive(S, Request::inquiry(Address::ONE, Inquiry::Power).encode().as_bytes())
                .is_empty()
        );
        let a3 = Address::new(3).unwrap();
        let out = c.receive(2 * S, Request::command(a3, Command::FocusManual).encode().as_bytes());
        assert_eq!(out[0].packet.as_bytes(), &[0xB0, 0x41, 0xFF]);
        c.receive(3 * S, Request::command(a3, Command::FocusDirect(0x3456)).encode().as_bytes());
        let out =
            c.receive(20 * S, Request::inquiry(a3, Inquiry::FocusPosition).encode().as_bytes());
        assert_eq!(out[0].packet.as_bytes(), &[0xB0, 0x50, 3, 4, 5, 6, 0xFF]);
    }

    #[test]
    fn a_program_focus_step_breathes_the_true_lens_and_the_past_stays_exact() {
        let mut sp = spec();
        sp.start_position = TELE_POSITION;
        sp.program = vec![
            ZoomStep { at_s: 2.0, position: TELE_POSITION, speed_per_s: None, focus: Some(0xC000) },
            ZoomStep { at_s: 4.0, position: TELE_POSITION, speed_per_s: None, focus: Some(0x1000) },
        ];
        sp.check().unwrap();
        let mut c = ViscaCamera::new(&sp, 0, StdRng::seed_from_u64(1));
        c.advance(10 * S);
        let auto = sp.lens_at(f64::from(TELE_POSITION));
        // Before the first step: the auto-focus lens, bit for bit.
        assert_eq!(c.lens_at_time(S), auto);
        assert_eq!(c.focus_at(S), 0x2000);
        let near = c.lens_at_time(3 * S);
        let far = c.lens_at_time(5 * S);
        assert_eq!((near.focus, far.focus), (0xC000, 0x1000));
        // 1.5 % over the whole range at tele, linear in focus; k1 by 0.001 over it.
        let over_range = (near.f_mm - far.f_mm) / auto.f_mm;
        assert!((over_range - 0.015).abs() < 1e-12, "{over_range}");
        assert!(near.f_mm > auto.f_mm && far.f_mm < auto.f_mm);
        assert!((near.k1 - far.k1 - 0.001).abs() < 1e-12);
        // At wide the breathing of f vanishes (g = 0).
        let w = sp.lens_at_focus(0.0, f64::from(0xC000u16));
        assert_eq!(w.f_mm, sp.lens_at(0.0).f_mm);
        // The focus inquiry answers the manual focus.
        let out = c.receive(
            5 * S,
            Request::inquiry(Address::ONE, Inquiry::FocusPosition).encode().as_bytes(),
        );
        assert_eq!(out[0].packet.as_bytes(), &[0x90, 0x50, 1, 0, 0, 0, 0xFF]);
        let mut bad = sp.clone();
        bad.program[0].focus = Some(0x0800);
        assert_eq!(bad.check(), Err(ZoomSpecError::ProgramFocus));
    }
}
