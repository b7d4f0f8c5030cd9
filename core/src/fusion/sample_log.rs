//! The GPS time fusion gave every input sample, kept on request so a test rig can measure each
//! stream's sample-time alignment against an independent truth.
//!
//! The engine decides a sample's time once, when the sample arrives (an encoder sample is
//! mapped through the host clock as it is then; a PPS edge is predicted by the clock model
//! before the edge updates it). [`SampleLog`] records that decision, nothing else: it changes no
//! output. It is off by default (a daemon running for days would grow it without bound) and
//! turned on with [`crate::fusion::engine::Engine::record_sample_times`].

/// Which input stream a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stream {
    /// A POS solution: its own time tag.
    PosEpoch,
    /// A MARKxTIME strobe edge, on the POS's GPS time.
    Mark,
    /// A host PPS edge, as the host clock predicted it before the edge updated the model.
    HostPps,
    /// A trigger-board PPS report, as the board clock predicted it before the report updated
    /// the model.
    TriggerPps,
    /// A gimbal azimuth encoder sample (its SYNC instant through the host clock).
    EncoderAzimuth,
    /// A gimbal elevation encoder sample.
    EncoderElevation,
}

impl Stream {
    /// Every stream, in report order.
    pub const ALL: [Stream; 6] = [
        Stream::PosEpoch,
        Stream::Mark,
        Stream::HostPps,
        Stream::TriggerPps,
        Stream::EncoderAzimuth,
        Stream::EncoderElevation,
    ];

    /// Stable name (reports, JSON).
    pub fn name(self) -> &'static str {
        match self {
            Stream::PosEpoch => "pos_epoch",
            Stream::Mark => "mark",
            Stream::HostPps => "host_pps",
            Stream::TriggerPps => "trigger_pps",
            Stream::EncoderAzimuth => "encoder_azimuth",
            Stream::EncoderElevation => "encoder_elevation",
        }
    }
}

/// One sample's time as fusion decided it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleTime {
    /// The stream.
    pub stream: Stream,
    /// The time the sample carried on its own clock: host `CLOCK_MONOTONIC` ns for encoders and
    /// host PPS, board ns for trigger PPS, GPS ns for POS epochs and marks.
    pub source_ns: i64,
    /// The GPS time fusion gave it, ns.
    pub gps_ns: i64,
    /// Its 1σ, ns (0 where the time is taken as exact: POS time tags).
    pub sigma_ns: f64,
}

/// How far back [`SampleLog::retime`] looks for the record it updates (a re-timing comes within
/// the engine's buffers of the sample, far fewer records back than this).
pub const RETIME_SEARCH: usize = 1 << 16;

/// Recorded sample times, in arrival order.
#[derive(Debug, Clone, Default)]
pub struct SampleLog {
    on: bool,
    samples: Vec<SampleTime>,
}

impl SampleLog {
    /// Start (or stop) recording.
    pub fn set_recording(&mut self, on: bool) {
        self.on = on;
    }

    /// Record one sample, if recording.
    pub fn push(&mut self, stream: Stream, source_ns: i64, gps_ns: i64, sigma_ns: f64) {
        if self.on {
            self.samples.push(SampleTime { stream, source_ns, gps_ns, sigma_ns });
        }
    }

    /// A sample already recorded was re-timed (the engine re-times samples when its clock
    /// improves, [`crate::fusion::engine::Engine`]): the newest record of `stream` at
    /// `source_ns` takes the new time, or a record is added if it was already taken (or is more
    /// than [`RETIME_SEARCH`] records back).
    pub fn retime(&mut self, stream: Stream, source_ns: i64, gps_ns: i64, sigma_ns: f64) {
        if !self.on {
            return;
        }
        let found = self
            .samples
            .iter_mut()
            .rev()
            .take(RETIME_SEARCH)
            .find(|s| s.stream == stream && s.source_ns == source_ns);
        match found {
            Some(s) => {
                s.gps_ns = gps_ns;
                s.sigma_ns = sigma_ns;
            }
            None => self.samples.push(SampleTime { stream, source_ns, gps_ns, sigma_ns }),
        }
    }

    /// Everything recorded so far, emptied.
    pub fn take(&mut self) -> Vec<SampleTime> {
        std::mem::take(&mut self.samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_only_when_on() {
        let mut log = SampleLog::default();
        log.push(Stream::Mark, 1, 1, 0.0);
        assert!(log.take().is_empty());
        log.set_recording(true);
        log.push(Stream::HostPps, 5, 7, 3.0);
        let v = log.take();
        assert_eq!(
            v,
            vec![SampleTime { stream: Stream::HostPps, source_ns: 5, gps_ns: 7, sigma_ns: 3.0 }]
        );
        assert!(log.take().is_empty());
    }
}
