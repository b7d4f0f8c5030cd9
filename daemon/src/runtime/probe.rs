//! `podd --check --probe`: open every configured device the way the daemon does
//! ([`DeviceSet`]), listen for a while, and say per device whether it delivered what podd
//! needs from it — judged by podd's own decoders, not by bytes:
//!
//! * POS: checksum-valid NovAtel frames that decode (the pipeline's POS stream), with the
//!   checksum failures and undecodable frames;
//! * GNSS: checksum-valid NMEA sentences, with the checksum errors;
//! * CAN: encoder positions per axis and trigger-board reports (the pipeline's CAN ingest),
//!   each expected part separately, plus SYNCs, error frames and frames of no known node;
//! * PPS / GPIO: edges;
//! * the zoom camera: zoom position answers paired with podd's inquiries (the pipeline's VISCA
//!   stream), with its error replies and lost inquiries.
//!
//! The probe only listens, but for the zoom camera, which says nothing unasked: it gets the
//! zoom position inquiry at its `poll_hz`, as in the daemon (an inquiry changes nothing in
//! the camera). No start-up commands go to the POS, and podd sends no SYNC on the gimbal bus
//! even when it is configured as the SYNC producer (a probe of a bus with no other producer
//! therefore sees no encoder answer, and says so).

use podd_core::clock::HostNs;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use drivers::can::CanEvent;
use drivers::clock::SharedOffset;
use drivers::serial::SerialEvent;
use podd_core::pipeline::{Event, EventKind, Pipeline};
use tokio::sync::mpsc;

use super::devices::{DeviceEvent, DeviceSet, configured};
use crate::service::config::{Config, DeviceId};

/// What one device delivered during the probe.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DeviceProbe {
    /// The device's name (`pos`, `gnss`, `can`, `pps:…`, `gpio:…`).
    pub name: String,
    /// It opened (serial connected, CAN up, pulse input opened).
    pub opened: bool,
    /// Why it could not be opened, or failed.
    pub failure: Option<String>,
    /// Bytes (serial) or frames (CAN) or edges (pulse) received.
    pub received: u64,
    /// Counts of what was recognised, by kind (e.g. `novatel_frames`, `crc_failures`).
    pub counts: BTreeMap<&'static str, u64>,
    /// What podd needs from it and did not get (empty: the device is usable).
    pub missing: Vec<String>,
}

impl DeviceProbe {
    /// Opened and delivered everything podd needs from it.
    pub fn ok(&self) -> bool {
        self.opened && self.failure.is_none() && self.missing.is_empty()
    }

    /// One line for people.
    pub fn line(&self) -> String {
        let counts: Vec<String> = self.counts.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let verdict = if self.ok() {
            "ok".to_string()
        } else if let Some(f) = &self.failure {
            format!("FAILED: {f}")
        } else if !self.opened {
            "FAILED: did not open".to_string()
        } else {
            format!("NOT USABLE: no {}", self.missing.join(", no "))
        };
        format!("{}: {verdict} ({} received; {})", self.name, self.received, counts.join(", "))
    }
}

/// Why [`probe`] could not listen at all (a device that does not deliver is a result, not
/// an error).
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// The configuration's camera section does not make a camera model.
    #[error(transparent)]
    Camera(#[from] georef::camera::CameraError),
    /// The pipeline refused the configuration.
    #[error(transparent)]
    Pipeline(#[from] podd_core::pipeline::PipelineError),
    /// The runtime the drivers run on could not start.
    #[error("tokio runtime: {0}")]
    Runtime(#[source] std::io::Error),
}

/// A config that listens only: no POS start-up commands, no SYNC production.
fn listening(config: &Config) -> Config {
    let mut c = config.clone();
    c.devices.pos.startup_commands.clear();
    if let Some(can) = &mut c.devices.can {
        can.sync_period_ns = 0;
    }
    c
}

/// Opens every device `config` names, listens for `listen`, and reports per device (in the
/// configuration's order).
pub fn probe(config: &Config, listen: Duration) -> Result<Vec<DeviceProbe>, ProbeError> {
    let pod = crate::service::pipeline_config::from_config(config)?;
    let mut pipeline = Pipeline::new(&pod)?;
    let config = listening(config);
    let ids = configured(&config);
    let mut probes: BTreeMap<DeviceId, DeviceProbe> = ids
        .iter()
        .map(|id| (id.clone(), DeviceProbe { name: id.to_string(), ..DeviceProbe::default() }))
        .collect();
    let mut nmea = protocols::nmea::framer::Framer::new();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(ProbeError::Runtime)?;
    rt.block_on(async {
        let (tx, mut rx) = mpsc::channel(4096);
        let mut devices = DeviceSet::new(tx, SharedOffset::default());
        for id in &ids {
            devices.open(id, &config);
        }
        let deadline = Instant::now() + listen;
        let mut out = Vec::new();
        while let Ok(Some(msg)) =
            tokio::time::timeout(deadline.saturating_duration_since(Instant::now()), rx.recv())
                .await
        {
            let Some(p) = probes.get_mut(&msg.id) else { continue };
            let ev = match msg.event {
                DeviceEvent::Serial(
                    SerialEvent::Connected { .. } | SerialEvent::Reconnected { .. },
                )
                | DeviceEvent::Opened
                | DeviceEvent::Can(CanEvent::Up { .. }) => {
                    p.opened = true;
                    None
                }
                DeviceEvent::Failed(why) => {
                    p.failure = Some(why);
                    None
                }
                DeviceEvent::Serial(SerialEvent::Data(chunk)) => {
                    p.received += chunk.bytes.len() as u64;
                    match msg.id {
                        DeviceId::Pos => Some(Event {
                            host_ns: HostNs(chunk.rx_mono_ns),
                            kind: EventKind::PosBytes(chunk.bytes),
                        }),
                        DeviceId::Camera => Some(Event {
                            host_ns: HostNs(chunk.rx_mono_ns),
                            kind: EventKind::CameraBytes(chunk.bytes),
                        }),
                        _ => {
                            nmea.feed(&chunk.bytes);
                            while nmea.poll().is_some() {}
                            None
                        }
                    }
                }
                DeviceEvent::Can(CanEvent::Frame(r)) if !r.own => {
                    p.received += 1;
                    Some(Event { host_ns: HostNs(r.wire_mono_ns()), kind: EventKind::Can(r.frame) })
                }
                DeviceEvent::Pulse(_) => {
                    p.received += 1;
                    None
                }
                DeviceEvent::CameraWrite { bytes, issued_mono_ns, written_mono_ns } => {
                    Some(Event {
                        host_ns: HostNs(issued_mono_ns),
                        kind: EventKind::CameraWrite { bytes, written_host_ns: written_mono_ns },
                    })
                }
                _ => None,
            };
            if let Some(ev) = ev {
                out.clear();
                pipeline.push(&ev, &mut out);
            }
        }
        devices.close_all();
        for task in devices.finish_closing(std::time::Duration::from_secs(2)).await {
            tracing::warn!("probe: {task} did not finish within 2 s");
        }
    });
    let gimbal = config.engine.gimbal_present;
    let board = config.devices.can.as_ref().is_some_and(|c| c.profile.trigger_board);
    for p in probes.values_mut() {
        let mut need = |what: &str, n: u64| {
            if n == 0 {
                p.missing.push(what.to_string());
            }
        };
        match p.name.as_str() {
            "pos" => {
                let s = pipeline.framer_stats();
                p.counts.insert("novatel_frames", s.frames);
                p.counts.insert("crc_failures", s.crc_failures);
                p.counts.insert("undecodable", s.decode_errors);
                need("checksum-valid NovAtel frame", s.frames);
            }
            "gnss" => {
                let s = nmea.stats();
                p.counts.insert("nmea_sentences", s.sentences_ok);
                p.counts.insert("checksum_errors", s.checksum_errors);
                need("checksum-valid NMEA sentence", s.sentences_ok);
            }
            "can" => {
                let s = pipeline.can_stats();
                p.counts.insert("syncs", s.syncs);
                p.counts.insert("azimuth_positions", s.positions_by_axis[0]);
                p.counts.insert("elevation_positions", s.positions_by_axis[1]);
                p.counts.insert("trigger_reports", s.trigger_reports);
                p.counts.insert("error_frames", s.error_frames);
                p.counts.insert("unknown_frames", s.undecoded);
                if gimbal {
                    need("azimuth encoder position", s.positions_by_axis[0]);
                    need("elevation encoder position", s.positions_by_axis[1]);
                }
                if board {
                    need("trigger-board report", s.trigger_reports);
                }
            }
            "camera" => {
                let s = pipeline.visca_stats().unwrap_or_default();
                p.counts.insert("inquiries", s.inquiries);
                p.counts.insert("zoom_answers", s.zoom_samples);
                p.counts.insert("error_replies", s.errors);
                p.counts.insert("inquiries_lost", s.inquiries_lost);
                need("zoom position answer", s.zoom_samples);
            }
            _ => {
                let edges = p.received;
                p.counts.insert("edges", edges);
                need("edge", edges);
            }
        }
    }
    Ok(ids.iter().filter_map(|id| probes.remove(id)).collect())
}
