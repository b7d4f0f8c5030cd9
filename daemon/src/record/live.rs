//! The live path with recording: every driver event is recorded on its raw channel, run through
//! the [`Pipeline`], and what comes out (decoded logs, EOs) is recorded too, all at the event's
//! host time; with a [`KlvStream`] each EO's ST 0601 packet goes on `/klv` beside it. This is what the daemon's runtime calls per event; `record::replay` re-runs the
//! same pipeline from the raw channels.

use super::writer::{RecordError, Recorder, RecorderStats};
use crate::klv::live::{KlvPacket, KlvStream};
use podd_core::clock::HostNs;
use podd_core::pipeline::{Event, EventKind, Output, Pipeline};

/// A [`Pipeline`] whose inputs and outputs go to a [`Recorder`].
pub struct RecordingPipeline {
    pipeline: Pipeline,
    recorder: Recorder,
    out: Vec<Output>,
    klv: Option<KlvStream>,
    klv_out: Vec<KlvPacket>,
}

impl RecordingPipeline {
    /// Pair a pipeline with a recorder.
    pub fn new(pipeline: Pipeline, recorder: Recorder) -> Self {
        Self { pipeline, recorder, out: Vec::new(), klv: None, klv_out: Vec::new() }
    }

    /// Also make each EO's KLV packet, record it on `/klv` and return it
    /// ([`RecordingPipeline::klv_packets`]).
    pub fn with_klv(mut self, klv: KlvStream) -> Self {
        self.klv = Some(klv);
        self
    }

    /// The fusion loop's tracker reported `reports` (for the next packets' VMTI, with
    /// `[outputs.klv] vmti`).
    pub fn on_tracks(&mut self, reports: &[podd_core::track::TrackReport]) {
        if let Some(k) = &mut self.klv {
            reports.iter().for_each(|r| k.on_track(r));
        }
    }

    /// The fusion loop's tracker was reset.
    pub fn clear_tracks(&mut self) {
        if let Some(k) = &mut self.klv {
            k.clear_tracks();
        }
    }

    /// The KLV packets of the last push, tick or finish (empty without a [`KlvStream`]).
    pub fn klv_packets(&self) -> &[KlvPacket] {
        &self.klv_out
    }

    /// Record `ev`, run it, record and return the outputs (valid until the next call).
    pub fn push(&mut self, ev: &Event) -> Result<&[Output], RecordError> {
        let first = match &ev.kind {
            EventKind::PosBytes(b) => {
                self.pipeline.first_byte_estimate_ns(ev.host_ns.ns(), b.len())
            }
            // NMEA ports run at their own baud; the POS byte time is a fair estimate only for
            // the POS port, so GNSS chunks carry their read time as the first-byte time.
            _ => ev.host_ns.ns(),
        };
        self.recorder.write_event(ev, first)?;
        self.out.clear();
        self.klv_out.clear();
        self.pipeline.push(ev, &mut self.out);
        self.record_outputs(ev.host_ns.ns())?;
        Ok(&self.out)
    }

    /// Records `self.out` at `host_ns` (and makes their KLV packets). The packets are made
    /// for every output even when recording fails, so the live output goes on.
    fn record_outputs(&mut self, host_ns: i64) -> Result<(), RecordError> {
        let leap = self.pipeline.engine().leap_seconds();
        let mut result = Ok(());
        for o in &self.out {
            let packet = self.klv.as_mut().and_then(|k| k.on_output(o));
            // After the first error nothing more is recorded (as before the KLV).
            if result.is_ok() {
                result = match o {
                    Output::Decoded(d) => self.recorder.write_decoded(host_ns, d),
                    Output::Eo(eo) => self.recorder.write_eo(host_ns, eo, leap),
                }
                .and_then(|()| match &packet {
                    Some(p) => self.recorder.write_klv(host_ns, &p.bytes),
                    None => Ok(()),
                });
            }
            self.klv_out.extend(packet);
        }
        result
    }

    /// Like [`RecordingPipeline::push`], but a recording error (disk full…) does not stop
    /// fusion: the event always runs through the pipeline; the first recording error is
    /// returned beside the outputs (valid until the next call).
    pub fn push_lossy(&mut self, ev: &Event) -> (&[Output], Option<RecordError>) {
        let first = match &ev.kind {
            EventKind::PosBytes(b) => {
                self.pipeline.first_byte_estimate_ns(ev.host_ns.ns(), b.len())
            }
            _ => ev.host_ns.ns(),
        };
        let mut err = self.recorder.write_event(ev, first).err();
        self.out.clear();
        self.klv_out.clear();
        self.pipeline.push(ev, &mut self.out);
        if let Err(e) = self.record_outputs(ev.host_ns.ns()) {
            err.get_or_insert(e);
        }
        (&self.out, err)
    }

    /// The live loop's engine tick: recorded on `/tick` (so replay ticks at the same place),
    /// run, outputs recorded and returned (valid until the next call). Like
    /// [`RecordingPipeline::push_lossy`], the tick runs whatever the recorder says.
    pub fn tick_engine(&mut self, now_host_ns: i64) -> (&[Output], Option<RecordError>) {
        let mut err = self.recorder.write_tick(now_host_ns).err();
        self.out.clear();
        self.klv_out.clear();
        self.pipeline.tick(HostNs(now_host_ns), &mut self.out);
        if let Err(e) = self.record_outputs(now_host_ns) {
            err.get_or_insert(e);
        }
        (&self.out, err)
    }

    /// Timer hook (see [`Recorder::tick`]).
    pub fn tick(&mut self, now_host_ns: i64) -> Result<(), RecordError> {
        self.recorder.tick(now_host_ns)
    }

    /// The recorder.
    pub fn recorder(&self) -> &Recorder {
        &self.recorder
    }

    /// The recorder (e.g. to write targets).
    pub fn recorder_mut(&mut self) -> &mut Recorder {
        &mut self.recorder
    }

    /// The pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// Number this recording's exposures on after `mark`, the last frame of the recording it
    /// replaces, and say so in its metadata ([`super::replay::FRAMES_AFTER_KEY`]) so replay
    /// numbers them the same. Before the first event only.
    pub fn resume_frames_after(&mut self, mark: podd_core::fusion::exposure::FrameMark) {
        self.pipeline.resume_frames_after(mark);
        let json = serde_json::json!({ "frame": mark.frame, "mid_gps_ns": mark.mid_gps_ns });
        self.recorder.set_metadata(super::replay::FRAMES_AFTER_KEY, json.to_string());
    }

    /// End of input: finalise waiting exposures (recorded at the last event's time), finish the
    /// file. Returns the final outputs and the recorder's counters.
    pub fn finish(&mut self) -> Result<(Vec<Output>, RecorderStats), RecordError> {
        self.out.clear();
        self.klv_out.clear();
        if let Some(t) = self.pipeline.finish(&mut self.out) {
            self.record_outputs(t.ns())?;
        }
        let stats = self.recorder.finish()?;
        Ok((std::mem::take(&mut self.out), stats))
    }
}
