//! `?LOCATE={"frame":N,"u":PX,"v":PX};` → `TARGET` in the running daemon: requests answered on
//! the client's task against the shared recent EOs (the geometry is [`podd_core::locate`]) and
//! reported to the fusion loop for recording (the answer goes to the requester only).
//!
//! # Replay determinism
//!
//! The answer depends only on the EO of the frame, the camera and `[target]`. Requests are
//! answered on the client's task against an [`EoStore`] the fusion loop appends to; each
//! request is recorded on `/locate` as a [`LocateRecord`] carrying `eo_seq`, the number of EOs
//! the store had received when the request was answered. Replay rebuilds the same store view
//! — the last `keep` of the first `eo_seq` replayed EOs — so it answers exactly as the live
//! daemon did, whatever the interleaving of the request with the fusion loop. That is why the
//! TARGET itself is not recorded (a 34-byte `podd.locate.v2` record per request, see
//! [`crate::record::channels`]): replay and the exports compute it again.
//!
//! `?DETECT` and the UDP detections go the same way: located on the caller's task against the
//! store ([`podd_core::track::locate_detection`]), sent to the fusion loop under the store's
//! lock with their `eo_seq` ([`Detected`]); the loop owns the tracker, records `/detect` and
//! `/track`, and publishes `TRACK`. Replay locates each recorded detection against the same
//! store view and runs the same tracker in the same order
//! ([`podd_core::track::replay_tracks`]).

use std::sync::{Arc, Mutex};

use georef::camera::CameraModel;
use tokio::sync::mpsc::UnboundedSender;

use georef::surface::TargetSurface;
use podd_core::locate::{EoStore, LocateRecord, Target, TargetConfig, locate};
use podd_core::track::{DetectRecord, Detection, LocatedDetection, locate_detection};

use crate::service::config::{SurfaceLoadError, target_surface};
use crate::service::server::{DetectFailure, LocateFailure, Locator};

/// What a request produced, sent to the fusion loop for recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// Host monotonic time of the answer, ns.
    pub host_ns: i64,
    /// The request (its TARGET, if located, follows from it: see the module doc).
    pub record: LocateRecord,
}

/// A detection taken, sent to the fusion loop for the tracker and the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Detected {
    /// Host monotonic time it was taken, ns.
    pub host_ns: i64,
    /// The detection and the store's `eo_seq`.
    pub record: DetectRecord,
    /// It located (then the tracker takes it).
    pub located: Option<LocatedDetection>,
    /// Its frame is newer than every EO so far: a detector may answer before podd's EO of the
    /// frame is out (it waits for the POS samples after the exposure). The fusion loop holds it
    /// and locates it when that EO comes ([`PENDING_DETECTION_NS`]); nothing is recorded yet.
    pub pending: bool,
}

/// How long the fusion loop holds a detection whose EO has not come yet, ns: beyond podd's
/// own EO latency (the engine waits at most `max_wait_ns`, 300 ms by default, for its inputs).
pub const PENDING_DETECTION_NS: i64 = 2_000_000_000;

/// How far ahead of the newest EO a detection's frame may be to be held (2 s at 120 fps);
/// beyond, it is refused at once (no such exposure is coming soon).
pub const PENDING_DETECTION_FRAMES: u64 = 240;

/// The state a [`RuntimeLocator`] answers from; replaced on SIGHUP when the camera or
/// `[target]` changes.
#[derive(Debug, Clone)]
pub struct LocateState {
    /// Interior orientation.
    pub camera: CameraModel,
    /// Surface and σ's.
    pub target: TargetConfig,
    /// The `[target]` surface (its geoid grid loaded).
    pub surface: Arc<dyn TargetSurface>,
    /// Recent EOs.
    pub store: EoStore,
}

impl LocateState {
    /// The state for `camera` and `[target]`, with no EOs yet (reads the geoid grid of a
    /// sea-level surface, the DEM and geoid grid of a terrain one).
    pub fn new(camera: CameraModel, target: &TargetConfig) -> Result<Self, SurfaceLoadError> {
        Ok(Self {
            camera,
            surface: target_surface(target)?,
            store: EoStore::new(target.keep_exposures),
            target: target.clone(),
        })
    }
}

/// The daemon's [`Locator`]: answers from the shared [`LocateState`] and reports every request
/// to the fusion loop.
#[derive(Debug, Clone)]
pub struct RuntimeLocator {
    state: Arc<Mutex<LocateState>>,
    report: UnboundedSender<Located>,
    detected: UnboundedSender<Detected>,
}

impl RuntimeLocator {
    /// A locator over `state`, reporting requests to `report` and detections to `detected`.
    pub fn new(
        state: Arc<Mutex<LocateState>>,
        report: UnboundedSender<Located>,
        detected: UnboundedSender<Detected>,
    ) -> Self {
        Self { state, report, detected }
    }
}

impl Locator for RuntimeLocator {
    fn locate(&self, frame: u64, u_px: f64, v_px: f64) -> Result<Target, LocateFailure> {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let eo_seq = s.store.received();
        let r = match s.store.find(frame) {
            Some(eo) => locate(&s.camera, &*s.surface, s.target.pixel_sigma_px, eo, u_px, v_px)
                .map_err(LocateFailure::from),
            None => Err(LocateFailure::NoEo { frame, kept: s.store.keep() }),
        };
        // Sent while the state is locked, so requests reach the loop in `eo_seq` order.
        let _ = self.report.send(Located {
            host_ns: drivers::clock::monotonic_ns(),
            record: LocateRecord { frame, u: u_px, v: v_px, eo_seq, located: r.is_ok() },
        });
        r
    }

    fn detect(&self, det: Detection) -> Result<(), DetectFailure> {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let eo_seq = s.store.received();
        let r = match s.store.find(det.frame) {
            Some(eo) => {
                locate_detection(&s.camera, &*s.surface, eo, &det).map_err(DetectFailure::from)
            }
            None if s
                .store
                .newest_frame()
                .is_none_or(|f| det.frame > f && det.frame - f <= PENDING_DETECTION_FRAMES) =>
            {
                // Ahead of the EOs: the loop locates it when its EO comes.
                let _ = self.detected.send(Detected {
                    host_ns: drivers::clock::monotonic_ns(),
                    record: DetectRecord { detection: det, eo_seq, located: false },
                    located: None,
                    pending: true,
                });
                return Ok(());
            }
            None => Err(DetectFailure::NoEo { frame: det.frame, kept: s.store.keep() }),
        };
        // Sent while the state is locked, so detections reach the loop in `eo_seq` order.
        let _ = self.detected.send(Detected {
            host_ns: drivers::clock::monotonic_ns(),
            record: DetectRecord { detection: det, eo_seq, located: r.is_ok() },
            located: r.as_ref().ok().cloned(),
            pending: false,
        });
        r.map(|_| ())
    }
}
