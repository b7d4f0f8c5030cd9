//! The "event → engine" pipeline shared by live recording, MCAP replay and folder replay.
//!
//! An [`Event`] is what a driver hands the daemon: bytes read from a serial port with the host
//! time the read returned, a CAN frame with its receive time, a PPS edge. [`Pipeline::push`]
//! runs one event through podd's own path — POS bytes → the configured dialect's stream
//! ([`crate::ingest::pos`]: framer, decoder, start-of-frame byte timing, ingest) → engine, CAN
//! frame → [`CanIngest`] → engine, PPS edge → host clock, host strobe edge → exposure — and
//! returns what came out: decoded POS logs and exposure EOs. With a zoom camera
//! ([`PipelineConfig::zoom`]) the VISCA conversation (podd's inquiries written, the camera's
//! replies read) becomes zoom samples ([`crate::ingest::visca`]), and each EO waits for the
//! zoom sample after its mid-time (at most [`ZoomOptions::wait_ns`]) to carry the interior
//! orientation at its zoom ([`crate::fusion::zoom`]). The pipeline is deterministic: the
//! same events in the same order give the same outputs, bit for bit, which is what makes
//! `replay` of a recording possible.

use std::collections::VecDeque;

use georef::camera::CameraModel;
use georef::zoom::ZoomLens;
use protocols::can::CanFrame;
use protocols::canopen::profile::GimbalCanProfile;
use protocols::line::LineTiming;

use crate::clock::HostNs;
use crate::fusion::engine::{Engine, EngineConfig, ExposureEo, Input};
use crate::fusion::zoom::{FocusSample, ZoomSample, ZoomSeries};
use crate::ingest::can::CanIngest;
use crate::ingest::pos::PosStream;
use crate::ingest::visca::{ViscaLink, ViscaStats, ViscaStream};

pub use crate::fusion::zoom::ZoomOptions;

/// Everything podd needs to fuse and locate for one pod.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    /// Fusion engine configuration.
    pub engine: EngineConfig,
    /// Interior orientation (of a zoom camera: the image size and the fallback when an EO
    /// has no zoom position).
    pub camera: CameraModel,
    /// A zoom camera: its lens table and VISCA link (None: `camera` at every exposure).
    pub zoom: Option<ZoomConfig>,
    /// Gimbal bus profile (encoder nodes and conventions, trigger board).
    pub can: GimbalCanProfile,
    /// POS serial line: baud rate and framing (for start-of-frame times).
    pub pos_line: LineTiming,
    /// The protocol the POS speaks on that line.
    pub pos_dialect: PosDialect,
    /// σ of an image measurement, px.
    pub pixel_sigma_px: f64,
    /// σ of the known ground height, m.
    pub ground_height_sigma_m: f64,
    /// Correlation time of the POS errors (the shortest of the spec sheet's), ns: how a
    /// multi-ray intersection correlates the pose errors of two exposures
    /// (`georef::intersect::intersect_rays_with_covariance`). None: taken as independent.
    pub pos_error_correlation_time_ns: Option<i64>,
}

/// A zoom camera's lens and read-back.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoomConfig {
    /// The interior orientation over the zoom (`georef::zoom`).
    pub lens: ZoomLens,
    /// The VISCA link (line speed, the camera's processing time).
    pub link: ViscaLink,
    /// How zoom samples are used at the exposures.
    pub options: ZoomOptions,
}

/// How long after the last event [`Pipeline::finish`] ticks the engine, so that every exposure
/// still waiting for data is finalised (as `rig::replay` does).
pub const FINISH_TICK_NS: i64 = 10_000_000_000;

/// What happened, as a driver saw it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EventKind {
    /// Bytes read from the POS serial port; the event time is when the read returned (the
    /// host time of the last byte).
    PosBytes(Vec<u8>),
    /// Bytes read from the GNSS receiver's NMEA port (recorded only; fusion does not use them).
    GnssBytes(Vec<u8>),
    /// A CAN frame; the event time is its receive time.
    Can(CanFrame),
    /// A PPS edge; the event time is the edge's host time.
    Pps,
    /// A camera strobe edge read on a host input (GPIO line or PPS-style device with role
    /// `host_strobe`); the event time is the edge's host time. Numbers the exposures when the
    /// engine's `strobe_source` is `host_strobe`.
    Strobe,
    /// Bytes read from the zoom camera's VISCA port; the event time is when the read
    /// returned (the host time of the last byte).
    CameraBytes(Vec<u8>),
    /// Bytes podd wrote to the zoom camera (its inquiries); the event time is when the write
    /// was issued (no byte can reach the camera earlier).
    CameraWrite {
        /// The VISCA bytes.
        bytes: Vec<u8>,
        /// When the write had returned, host ns (every byte was in the kernel's hands): the
        /// event time when only one stamp is known.
        written_host_ns: i64,
    },
}

/// One driver event with its host monotonic time (ns).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Event {
    /// Host CLOCK_MONOTONIC time.
    pub host_ns: HostNs,
    /// What it is.
    pub kind: EventKind,
}

pub use crate::ingest::pos::{DecodedLog, PosDialect, PosLog, PosStreamStats};

/// Something the pipeline produced.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A decoded POS log.
    Decoded(Box<DecodedLog>),
    /// An exposure's exterior orientation.
    Eo(Box<ExposureEo>),
}

/// Counters of a pipeline.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PipelineStats {
    /// Events pushed.
    pub events: u64,
    /// POS frames whose body could not be decoded.
    pub pos_decode_errors: u64,
    /// EOs produced.
    pub eos: u64,
}

/// podd's decode → ingest → fusion path, sans I/O.
#[derive(Debug)]
pub struct Pipeline {
    engine: Engine,
    pos: PosStream,
    can: CanIngest,
    inputs: Vec<Input>,
    logs: Vec<DecodedLog>,
    last_host_ns: Option<HostNs>,
    stats: PipelineStats,
    zoom: Option<ZoomState>,
}

/// A zoom camera's state: the VISCA stream, the zoom series, the EOs waiting for it.
#[derive(Debug)]
struct ZoomState {
    cfg: ZoomConfig,
    stream: ViscaStream,
    series: ZoomSeries,
    new_samples: Vec<ZoomSample>,
    /// The focus readings (when the focus is polled).
    focus: ZoomSeries,
    new_focus: Vec<FocusSample>,
    /// EOs from the engine with the host time until which they wait for a zoom sample.
    waiting: VecDeque<(HostNs, ExposureEo)>,
}

/// Why a pipeline could not be built: the fusion engine refused its configuration (the
/// kinematic chain's error, kept as the source).
#[derive(Debug, thiserror::Error)]
#[error("engine configuration: {0}")]
pub struct PipelineError(#[from] pub georef::chain::ChainError);

impl Pipeline {
    /// A pipeline for the pod described by `cfg`.
    pub fn new(cfg: &PipelineConfig) -> Result<Self, PipelineError> {
        let engine = Engine::new(cfg.engine.clone())?;
        Ok(Self {
            engine,
            pos: PosStream::new(cfg.pos_dialect, cfg.pos_line),
            can: CanIngest::new(cfg.can, 20_000_000),
            inputs: Vec::new(),
            logs: Vec::new(),
            last_host_ns: None,
            stats: PipelineStats::default(),
            zoom: cfg.zoom.clone().map(|cfg| ZoomState {
                stream: ViscaStream::new(cfg.link),
                cfg,
                series: ZoomSeries::new(),
                new_samples: Vec::new(),
                focus: ZoomSeries::new(),
                new_focus: Vec::new(),
                waiting: VecDeque::new(),
            }),
        })
    }

    /// Number exposures on after `mark`, the last frame of the pipeline this one replaces
    /// (a reload that rebuilds the pipeline keeps frame numbers unique); before the first
    /// exposure only ([`crate::fusion::exposure::ExposureTimer::resume_after`]).
    pub fn resume_frames_after(&mut self, mark: crate::fusion::exposure::FrameMark) {
        self.engine.resume_frames_after(mark);
    }

    /// The POS line's timing.
    pub fn pos_line(&self) -> LineTiming {
        self.pos.line()
    }

    /// Start-of-chunk estimate of `len` bytes whose last byte arrived at `last_byte_ns`.
    pub fn first_byte_estimate_ns(&self, last_byte_ns: i64, len: usize) -> i64 {
        self.pos.line().frame_start_ns(last_byte_ns, len)
    }

    /// Run one event through; appends outputs to `out` (decoded logs first, then EOs).
    pub fn push(&mut self, ev: &Event, out: &mut Vec<Output>) {
        let t = ev.host_ns;
        self.stats.events += 1;
        self.last_host_ns = Some(t);
        self.inputs.clear();
        match &ev.kind {
            EventKind::PosBytes(bytes) => {
                self.pos.feed(t.ns(), bytes, &mut self.logs);
                self.drain_logs(out);
            }
            EventKind::GnssBytes(_) => {}
            EventKind::Can(frame) => self.can.on_frame(t, frame, &mut self.inputs),
            EventKind::Pps => self.inputs.push(Input::HostPps { host_ns: t }),
            EventKind::Strobe => self.inputs.push(Input::HostStrobe { host_ns: t }),
            EventKind::CameraBytes(bytes) => {
                if let Some(z) = &mut self.zoom {
                    z.stream.on_read_lens(t.ns(), bytes, &mut z.new_samples, &mut z.new_focus);
                    for s in z.new_samples.drain(..) {
                        z.series.push(s);
                    }
                    for s in z.new_focus.drain(..) {
                        z.focus.push(s);
                    }
                }
            }
            EventKind::CameraWrite { bytes, written_host_ns } => {
                if let Some(z) = &mut self.zoom {
                    z.stream.on_written_between(t.ns(), *written_host_ns, bytes);
                }
            }
        }
        for i in self.inputs.drain(..) {
            self.engine.feed(t, i);
        }
        self.drain_engine(t, out);
    }

    /// Hand the decoded logs to fusion (their derived inputs) and to the caller.
    fn drain_logs(&mut self, out: &mut Vec<Output>) {
        for log in self.logs.drain(..) {
            self.inputs.extend_from_slice(&log.inputs);
            out.push(Output::Decoded(Box::new(log)));
        }
    }

    fn drain_engine(&mut self, now_ns: HostNs, out: &mut Vec<Output>) {
        while let Some(eo) = self.engine.poll() {
            match &mut self.zoom {
                Some(z) => z.waiting.push_back((now_ns + z.cfg.options.wait_ns, eo)),
                None => {
                    self.stats.eos += 1;
                    out.push(Output::Eo(Box::new(eo)));
                }
            }
        }
        self.release_zoom(now_ns, false, out);
    }

    /// Gives out, in order, the waiting EOs whose zoom sample after mid-exposure has come,
    /// whose wait is over at `now_ns`, or all of them (`all`, the end of input), each with
    /// the interior orientation at its zoom.
    fn release_zoom(&mut self, now_ns: HostNs, all: bool, out: &mut Vec<Output>) {
        let Some(z) = &mut self.zoom else { return };
        let engine = &self.engine;
        let latest_gps = |series: &ZoomSeries| {
            series
                .latest()
                .and_then(|s| engine.host_to_gps(HostNs(s.host_ns())))
                .map(|e| e.gps_ns.ns())
        };
        let latest_zoom_gps = latest_gps(&z.series);
        // A polled focus: wait for its reading after mid-exposure too.
        let latest_focus_gps = (!z.focus.is_empty()).then(|| latest_gps(&z.focus));
        while let Some((deadline, eo)) = z.waiting.front() {
            let mid = eo.exposure.mid_gps_ns.ns();
            let covered = latest_zoom_gps.is_some_and(|g| g >= mid)
                && latest_focus_gps.is_none_or(|f| f.is_some_and(|g| g >= mid));
            if !(all || covered || now_ns >= *deadline) {
                break;
            }
            let (_, mut eo) = z.waiting.pop_front().expect("front exists");
            let at = z.series.at(
                eo.exposure.mid_gps_ns.ns(),
                eo.exposure.sigma_ns,
                eo.exposure.exposure_ns,
                &z.cfg.options,
                |h| engine.host_to_gps(HostNs(h)),
            );
            let focus = (!z.focus.is_empty()).then(|| {
                z.focus.at(
                    eo.exposure.mid_gps_ns.ns(),
                    eo.exposure.sigma_ns,
                    eo.exposure.exposure_ns,
                    &z.cfg.options,
                    |h| engine.host_to_gps(HostNs(h)),
                )
            });
            crate::fusion::zoom::apply(&mut eo, &z.cfg.lens, at, focus);
            self.stats.eos += 1;
            out.push(Output::Eo(Box::new(eo)));
        }
    }

    /// The zoom camera's last reading (None without a zoom camera or before its first
    /// sample): the sample and the lens table's focal length at its position (and at the last
    /// focus reading, for a table with focus), px (None outside the table).
    pub fn latest_zoom(&self) -> Option<(ZoomSample, Option<f64>)> {
        let z = self.zoom.as_ref()?;
        let s = *z.series.latest()?;
        let focus = z.focus.latest().map(|f| f64::from(f.position));
        let f =
            z.cfg.lens.focal_length_px_at_focus(f64::from(s.position), focus).ok().map(|(f, _)| f);
        Some((s, f))
    }

    /// The zoom camera's last focus reading (None without a zoom camera or before its first
    /// focus sample: the focus is not polled).
    pub fn latest_focus(&self) -> Option<FocusSample> {
        self.zoom.as_ref()?.focus.latest().copied()
    }

    /// The VISCA stream's counters (None without a zoom camera).
    pub fn visca_stats(&self) -> Option<ViscaStats> {
        self.zoom.as_ref().map(|z| z.stream.stats())
    }

    /// End of input: flush the framer, tick the engine [`FINISH_TICK_NS`] after the last
    /// event and fuse every exposure still waiting ([`Engine::finish`]: each is finalised,
    /// also when the host clock cannot map that far). Returns the host time the outputs
    /// are attributed to (the last event's), or `None` if no event was pushed.
    pub fn finish(&mut self, out: &mut Vec<Output>) -> Option<HostNs> {
        let t = self.last_host_ns?;
        self.inputs.clear();
        self.pos.finish(t.ns(), &mut self.logs);
        self.drain_logs(out);
        for i in self.inputs.drain(..) {
            self.engine.feed(t, i);
        }
        self.engine.feed(t + FINISH_TICK_NS, Input::Tick);
        self.engine.finish(t + FINISH_TICK_NS);
        self.drain_engine(t + FINISH_TICK_NS, out);
        self.release_zoom(t + FINISH_TICK_NS, true, out);
        Some(t)
    }

    /// EOs not given out yet: exposures waiting in the engine for their data, and (a zoom
    /// camera) EOs waiting for their zoom sample.
    pub fn waiting(&self) -> usize {
        self.engine.waiting() + self.zoom.as_ref().map_or(0, |z| z.waiting.len())
    }

    /// Nothing arrived: let the engine finalise exposures whose data will not come.
    pub fn tick(&mut self, now_ns: HostNs, out: &mut Vec<Output>) {
        self.engine.feed(now_ns, Input::Tick);
        self.drain_engine(now_ns, out);
    }

    /// The engine, taken out of the pipeline (clock models and counters, after a run).
    pub fn into_engine(self) -> Engine {
        self.engine
    }

    /// The engine, for its clock models and counters.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Record the GPS time fusion gives every input sample
    /// ([`Engine::record_sample_times`]; off by default).
    pub fn record_sample_times(&mut self, on: bool) {
        self.engine.record_sample_times(on);
    }

    /// The sample times recorded since the last call ([`Engine::take_sample_times`]).
    pub fn take_sample_times(&mut self) -> Vec<crate::fusion::sample_log::SampleTime> {
        self.engine.take_sample_times()
    }

    /// Counters.
    pub fn stats(&self) -> PipelineStats {
        PipelineStats { pos_decode_errors: self.pos.stats().decode_errors, ..self.stats }
    }

    /// POS stream counters (frames, checksum failures, undecodable bodies).
    pub fn framer_stats(&self) -> PosStreamStats {
        self.pos.stats()
    }

    /// CAN adapter counters.
    pub fn can_stats(&self) -> crate::ingest::can::CanIngestStats {
        self.can.stats()
    }
}

/// One step of a [`Pipeline::run`]: a driver event, or a tick (host time passed, nothing came).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step<'a> {
    /// An event, run by [`Pipeline::push`].
    Event(&'a Event),
    /// Nothing arrived until this host time (ns), run by [`Pipeline::tick`].
    Tick(HostNs),
}

impl<'a> From<&'a Event> for Step<'a> {
    fn from(ev: &'a Event) -> Self {
        Step::Event(ev)
    }
}

/// What [`Pipeline::run_with`] shows its visitor, in order.
#[derive(Debug)]
pub enum RunItem<'a> {
    /// The next step, before it runs (a recorder writes the event first).
    Step(Step<'a>),
    /// An output, with the host time it is attributed to: its step's (the event's or the
    /// tick's time), and for the outputs of [`Pipeline::finish`] the last event's.
    Output {
        /// Host time, ns.
        host_ns: HostNs,
        /// The output.
        output: Output,
    },
}

impl Output {
    /// The EO, if this output is one.
    pub fn into_eo(self) -> Option<ExposureEo> {
        match self {
            Output::Eo(eo) => Some(*eo),
            Output::Decoded(_) => None,
        }
    }
}

/// The "run events and keep the outputs" loop, owned here.
impl Pipeline {
    /// Runs `steps` in order and then [`Pipeline::finish`], showing `visit` each step before it
    /// runs and each output after it, with the pipeline as it is then (its engine's leap
    /// seconds, its counters). Returns what `finish` returns.
    pub fn run_with<'a, I>(
        &mut self,
        steps: I,
        mut visit: impl FnMut(&Self, RunItem<'a>),
    ) -> Option<HostNs>
    where
        I: IntoIterator,
        I::Item: Into<Step<'a>>,
    {
        let mut out = Vec::new();
        for step in steps {
            let step = step.into();
            visit(self, RunItem::Step(step));
            let host_ns = match step {
                Step::Event(ev) => {
                    self.push(ev, &mut out);
                    ev.host_ns
                }
                Step::Tick(t) => {
                    self.tick(t, &mut out);
                    t
                }
            };
            for output in out.drain(..) {
                visit(self, RunItem::Output { host_ns, output });
            }
        }
        let end = self.finish(&mut out);
        if let Some(host_ns) = end {
            for output in out.drain(..) {
                visit(self, RunItem::Output { host_ns, output });
            }
        }
        end
    }

    /// Runs `steps` and then [`Pipeline::finish`]; returns every output, in order.
    pub fn run<'a, I>(&mut self, steps: I) -> Vec<Output>
    where
        I: IntoIterator,
        I::Item: Into<Step<'a>>,
    {
        let mut all = Vec::new();
        self.run_with(steps, |_, item| {
            if let RunItem::Output { output, .. } = item {
                all.push(output);
            }
        });
        all
    }

    /// Runs `steps` and then [`Pipeline::finish`]; returns the EOs, in exposure order.
    pub fn run_to_eos<'a, I>(&mut self, steps: I) -> Vec<ExposureEo>
    where
        I: IntoIterator,
        I::Item: Into<Step<'a>>,
    {
        let mut eos = Vec::new();
        self.run_with(steps, |_, item| {
            if let RunItem::Output { output, .. } = item {
                eos.extend(output.into_eo());
            }
        });
        eos
    }

    /// The earliest host time (ns) at which the engine would finalise an exposure without new
    /// input ([`Engine::poll_timeout`]): tick then. `None`: nothing waits.
    pub fn poll_timeout(&self) -> Option<HostNs> {
        let zoom = self.zoom.as_ref().and_then(|z| z.waiting.front().map(|(d, _)| *d));
        match (self.engine.poll_timeout(), zoom) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}
