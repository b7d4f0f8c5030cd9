//! Fault schedule and the byte-level fault injector for serial links.
//!
//! Faults come from the scenario's `[[faults]]` (and the CLI). Every fault that acts is logged
//! (`faults.csv` in the truth folder) with its GPS time window and, for byte faults, the number of
//! bytes affected.

use rand::{Rng, rngs::StdRng};

use crate::scenario::{FaultKind, FaultSpec, FaultTarget};

/// The scenario's faults on the GPS timebase.
#[derive(Debug, Clone, Default)]
pub struct FaultSchedule {
    start_gps_ns: i64,
    specs: Vec<FaultSpec>,
}

impl FaultSchedule {
    /// Bind fault specs to the scenario start.
    pub fn new(start_gps_ns: i64, specs: &[FaultSpec]) -> Self {
        Self { start_gps_ns, specs: specs.to_vec() }
    }

    /// All specs.
    pub fn specs(&self) -> &[FaultSpec] {
        &self.specs
    }

    /// GPS window `[start, end)` of a spec, ns.
    pub fn window_ns(&self, f: &FaultSpec) -> (i64, i64) {
        let a = self.start_gps_ns + (f.at_s * 1e9).round() as i64;
        (a, a + (f.duration_s * 1e9).round() as i64)
    }

    /// The first active fault of `kind` (on `device`, if given) at `gps_ns`.
    pub fn active(
        &self,
        kind: FaultKind,
        device: Option<FaultTarget>,
        gps_ns: i64,
    ) -> Option<&FaultSpec> {
        self.specs.iter().find(|f| {
            let (a, b) = self.window_ns(f);
            f.kind == kind && (device.is_none() || f.device == device) && gps_ns >= a && gps_ns < b
        })
    }
}

/// Counters of what the byte injector did on one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ByteFaultCounts {
    /// Bits flipped.
    pub bits_flipped: u64,
    /// Bytes dropped.
    pub bytes_dropped: u64,
    /// Bytes inserted.
    pub bytes_inserted: u64,
    /// Frames lost to unplug.
    pub frames_unplugged: u64,
    /// Frames duplicated.
    pub frames_duplicated: u64,
    /// Frames delayed by a stall.
    pub frames_stalled: u64,
}

/// What happens to one frame on a serial link.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultedFrame {
    /// When the (possibly stalled) frame is ready, GPS ns.
    pub ready_gps_ns: i64,
    /// The bytes to put on the line.
    pub bytes: Vec<u8>,
    /// Short note of the faults applied (empty when none).
    pub note: String,
}

/// Applies the serial faults of one link to each frame.
#[derive(Debug)]
pub struct SerialFaultInjector {
    link: FaultTarget,
    rng: StdRng,
    /// Running counts.
    pub counts: ByteFaultCounts,
}

impl SerialFaultInjector {
    /// Injector for a link, with its own random stream.
    pub fn new(link: FaultTarget, rng: StdRng) -> Self {
        Self { link, rng, counts: ByteFaultCounts::default() }
    }

    /// Apply the active faults to a frame ready at `ready_gps_ns`; returns 0, 1 or 2 frames.
    pub fn apply(
        &mut self,
        sched: &FaultSchedule,
        ready_gps_ns: i64,
        frame: &[u8],
    ) -> Vec<FaultedFrame> {
        let dev = Some(self.link);
        if sched.active(FaultKind::Unplug, dev, ready_gps_ns).is_some() {
            self.counts.frames_unplugged += 1;
            return Vec::new();
        }
        let mut ready = ready_gps_ns;
        let mut note = Vec::new();
        if let Some(f) = sched.active(FaultKind::Stall, dev, ready_gps_ns) {
            ready = sched.window_ns(f).1;
            self.counts.frames_stalled += 1;
            note.push("stalled");
        }
        let mut bytes = frame.to_vec();
        if let Some(f) = sched.active(FaultKind::BitErrors, dev, ready_gps_ns) {
            let ber = f.ber.unwrap_or(0.0);
            let mut n = 0;
            for b in bytes.iter_mut() {
                for bit in 0..8 {
                    if self.rng.random::<f64>() < ber {
                        *b ^= 1 << bit;
                        n += 1;
                    }
                }
            }
            if n > 0 {
                self.counts.bits_flipped += n;
                note.push("bit_errors");
            }
        }
        if let Some(f) = sched.active(FaultKind::DropBytes, dev, ready_gps_ns) {
            let p = f.probability.unwrap_or(0.0);
            let before = bytes.len();
            bytes.retain(|_| self.rng.random::<f64>() >= p);
            let d = (before - bytes.len()) as u64;
            if d > 0 {
                self.counts.bytes_dropped += d;
                note.push("drop_bytes");
            }
        }
        if let Some(f) = sched.active(FaultKind::InsertBytes, dev, ready_gps_ns) {
            let p = f.probability.unwrap_or(0.0);
            let mut out = Vec::with_capacity(bytes.len() + 4);
            let mut n = 0;
            for &b in &bytes {
                out.push(b);
                if self.rng.random::<f64>() < p {
                    out.push(self.rng.random::<u8>());
                    n += 1;
                }
            }
            if n > 0 {
                self.counts.bytes_inserted += n;
                note.push("insert_bytes");
            }
            bytes = out;
        }
        let dup = sched.active(FaultKind::DuplicateFrames, dev, ready_gps_ns).is_some();
        let note = note.join("+");
        let first = FaultedFrame { ready_gps_ns: ready, bytes, note: note.clone() };
        if dup {
            self.counts.frames_duplicated += 1;
            let second = FaultedFrame {
                ready_gps_ns: ready,
                bytes: first.bytes.clone(),
                note: if note.is_empty() {
                    "duplicate".into()
                } else {
                    format!("{note}+duplicate")
                },
            };
            vec![first, second]
        } else {
            vec![first]
        }
    }
}
