//! The pod's CAN bus profile: which node is which, and what a frame means to the pod.
//!
//! [`GimbalCanProfile`] is the `[can]`-style config section (serde, every field defaulted):
//! the azimuth encoder (node 1), the elevation encoder (node 2) and the trigger board
//! (node [`DEFAULT_TRIGGER_NODE`]). [`GimbalCanProfile::decode`] gives every frame a
//! [`PodCanMessage`]: an encoder angle, a trigger-board report, any other CiA 301 message, a
//! SocketCAN error frame, or an explanation of why it could not be decoded. It serialises to
//! JSON with a `kind` tag and unit-suffixed snake_case keys, for `podctl decode`:
//!
//! ```json
//! {"kind":"encoder_position","axis":"azimuth","node":1,"pdo":1,"position_counts":12345,
//!  "angle_rad":0.0739726,"angle_deg":4.23832}
//! {"kind":"heartbeat","node":4,"nmt_state":"boot_up","toggle":false}
//! {"kind":"sync","sync_counter":null}
//! {"kind":"trigger_exposure","node":16,"board_time_us":305419896,"frame_counter":258,"exposure_us":5000}
//! ```

use core::fmt;

use serde::{Deserialize, Serialize, Serializer};

use super::encoder::{EncoderAxisConfig, EncoderConfigError};
use super::{CanOpenError, CanOpenMessage, Payload};
use crate::can::CanFrame;
use crate::trigger::{DEFAULT_TRIGGER_NODE, TriggerError, TriggerMessage, TriggerTracker};

/// A gimbal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// Axis 1, about the base z axis.
    Azimuth,
    /// Axis 2, about the azimuth frame's y axis.
    Elevation,
}

/// The bus profile: nodes and encoder parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GimbalCanProfile {
    /// Azimuth encoder (default node 1, TPDO1, 20-bit).
    pub azimuth: EncoderAxisConfig,
    /// Elevation encoder (default node 2, TPDO1, 20-bit).
    pub elevation: EncoderAxisConfig,
    /// Whether a CAN trigger board is on the bus (default true).
    pub trigger_board: bool,
    /// Trigger board node id (default 16).
    pub trigger_node: u8,
}

impl Default for GimbalCanProfile {
    fn default() -> Self {
        Self {
            azimuth: EncoderAxisConfig::for_node(1),
            elevation: EncoderAxisConfig::for_node(2),
            trigger_board: true,
            trigger_node: DEFAULT_TRIGGER_NODE,
        }
    }
}

/// Why a [`GimbalCanProfile`] is unusable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ProfileError {
    /// An axis config is invalid.
    #[error("{axis:?} encoder: {error}")]
    Axis {
        /// Which axis.
        axis: Axis,
        /// What is wrong.
        error: EncoderConfigError,
    },
    /// The trigger node id is outside 1..=127.
    #[error("trigger_node {0} is outside 1..=127")]
    TriggerNode(u8),
    /// Two devices share a node id (their COB-IDs would collide).
    #[error("node id {0} is used by two devices")]
    DuplicateNode(u8),
}

/// Why a frame has no pod-level meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum UndecodedReason {
    /// Not a valid CiA 301 message.
    #[error(transparent)]
    CanOpen(#[from] CanOpenError),
    /// On the trigger board's COB-IDs but malformed.
    #[error(transparent)]
    Trigger(#[from] TriggerError),
    /// An encoder TPDO too short for the configured position value.
    #[error(
        "{axis:?} encoder TPDO with {len} bytes is too short for the configured position value"
    )]
    EncoderTooShort {
        /// Which axis.
        axis: Axis,
        /// Bytes received.
        len: usize,
    },
}

impl Serialize for UndecodedReason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// What a frame on the gimbal bus means to the pod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PodCanMessage {
    /// An encoder's position value (CiA 406 object 0x6004) and the axis angle it gives.
    EncoderPosition {
        /// Which axis.
        axis: Axis,
        /// Encoder node.
        node: u8,
        /// TPDO number.
        pdo: u8,
        /// Raw position value.
        position_counts: i64,
        /// Axis angle, rad, in (−π, π].
        angle_rad: f64,
        /// Axis angle, degrees, in (−180, 180].
        angle_deg: f64,
    },
    /// A trigger-board exposure report.
    TriggerExposure {
        /// Board node.
        node: u8,
        /// Board time of the exposure start, µs (wrapping u32).
        board_time_us: u32,
        /// Exposure counter (wrapping u16).
        frame_counter: u16,
        /// Exposure length, µs.
        exposure_us: u16,
    },
    /// A trigger-board PPS report.
    TriggerPps {
        /// Board node.
        node: u8,
        /// Board time of the PPS edge, µs (wrapping u32).
        board_time_us: u32,
        /// PPS counter (wrapping u16).
        pps_counter: u16,
    },
    /// A SocketCAN error frame (`CAN_ERR_*` class bits of `linux/can/error.h`).
    ErrorFrame {
        /// Error class bits.
        error_class: u32,
        /// Error details.
        data: Payload,
    },
    /// A frame that could not be decoded, and why.
    Undecoded {
        /// CAN identifier.
        id: u32,
        /// Extended identifier.
        extended: bool,
        /// Remote request.
        remote: bool,
        /// Data bytes.
        data: Payload,
        /// Why.
        reason: UndecodedReason,
    },
    /// Any other CiA 301 message (serialised with its own `kind`: `nmt`, `sync`, `emcy`, …).
    #[serde(untagged)]
    CanOpen(CanOpenMessage),
}

impl PodCanMessage {
    /// The message kind, as its serialised `kind` tag (`"encoder_position"`, `"sync"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            PodCanMessage::EncoderPosition { .. } => "encoder_position",
            PodCanMessage::TriggerExposure { .. } => "trigger_exposure",
            PodCanMessage::TriggerPps { .. } => "trigger_pps",
            PodCanMessage::ErrorFrame { .. } => "error_frame",
            PodCanMessage::Undecoded { .. } => "undecoded",
            PodCanMessage::CanOpen(m) => m.kind(),
        }
    }
}

impl GimbalCanProfile {
    /// Check the axes and that no two devices share a node id.
    pub fn validate(&self) -> Result<(), ProfileError> {
        self.azimuth
            .validate()
            .map_err(|error| ProfileError::Axis { axis: Axis::Azimuth, error })?;
        self.elevation
            .validate()
            .map_err(|error| ProfileError::Axis { axis: Axis::Elevation, error })?;
        if self.azimuth.node == self.elevation.node {
            return Err(ProfileError::DuplicateNode(self.azimuth.node));
        }
        if self.trigger_board {
            if !super::is_valid_node(self.trigger_node) {
                return Err(ProfileError::TriggerNode(self.trigger_node));
            }
            if self.trigger_node == self.azimuth.node || self.trigger_node == self.elevation.node {
                return Err(ProfileError::DuplicateNode(self.trigger_node));
            }
        }
        Ok(())
    }

    /// The encoder config of `axis`.
    pub fn axis(&self, axis: Axis) -> &EncoderAxisConfig {
        match axis {
            Axis::Azimuth => &self.azimuth,
            Axis::Elevation => &self.elevation,
        }
    }

    /// A pulse tracker for the trigger board (if configured).
    pub fn trigger_tracker(&self) -> Option<TriggerTracker> {
        self.trigger_board.then(|| TriggerTracker::new(self.trigger_node))
    }

    /// The pod-level meaning of `frame`. Never fails: undecodable frames say why.
    pub fn decode(&self, frame: &CanFrame) -> PodCanMessage {
        let undecoded = |reason: UndecodedReason| PodCanMessage::Undecoded {
            id: frame.id(),
            extended: frame.is_extended(),
            remote: frame.is_remote(),
            data: Payload::new(frame.data()).unwrap_or_default(),
            reason,
        };
        if frame.is_error() {
            return PodCanMessage::ErrorFrame {
                error_class: frame.id(),
                data: Payload::new(frame.data()).unwrap_or_default(),
            };
        }
        if self.trigger_board {
            match TriggerMessage::decode(self.trigger_node, frame) {
                Ok(Some(TriggerMessage::Exposure(e))) => {
                    return PodCanMessage::TriggerExposure {
                        node: self.trigger_node,
                        board_time_us: e.board_time_us,
                        frame_counter: e.frame_counter,
                        exposure_us: e.exposure_us,
                    };
                }
                Ok(Some(TriggerMessage::Pps(p))) => {
                    return PodCanMessage::TriggerPps {
                        node: self.trigger_node,
                        board_time_us: p.board_time_us,
                        pps_counter: p.pps_counter,
                    };
                }
                Ok(None) => {}
                Err(e) => return undecoded(e.into()),
            }
        }
        if !frame.is_extended() && !frame.is_remote() {
            for axis in [Axis::Azimuth, Axis::Elevation] {
                let cfg = self.axis(axis);
                if frame.id() != u32::from(cfg.cob_id()) {
                    continue;
                }
                return match cfg.position_counts(frame.data()) {
                    Some(position_counts) => {
                        let angle_rad = cfg.angle_rad(position_counts);
                        PodCanMessage::EncoderPosition {
                            axis,
                            node: cfg.node,
                            pdo: cfg.tpdo,
                            position_counts,
                            angle_rad,
                            angle_deg: angle_rad.to_degrees(),
                        }
                    }
                    None => undecoded(UndecodedReason::EncoderTooShort { axis, len: frame.len() }),
                };
            }
        }
        match CanOpenMessage::decode(frame) {
            Ok(m) => PodCanMessage::CanOpen(m),
            Err(e) => undecoded(e.into()),
        }
    }
}

impl fmt::Display for PodCanMessage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::EncoderPosition { axis, node, position_counts, angle_rad, angle_deg, .. } => {
                write!(
                    f,
                    "{} encoder (node {node}) position {position_counts} counts = {angle_rad:.6} rad ({angle_deg:.5}°)",
                    match axis {
                        Axis::Azimuth => "azimuth",
                        Axis::Elevation => "elevation",
                    }
                )
            }
            Self::TriggerExposure { node, board_time_us, frame_counter, exposure_us } => write!(
                f,
                "trigger board (node {node}) exposure {frame_counter} at {board_time_us} µs, {exposure_us} µs long"
            ),
            Self::TriggerPps { node, board_time_us, pps_counter } => {
                write!(f, "trigger board (node {node}) PPS {pps_counter} at {board_time_us} µs")
            }
            Self::ErrorFrame { error_class, data } => {
                write!(f, "CAN error frame class {error_class:#010x} data {data}")
            }
            Self::Undecoded { id, data, reason, .. } => {
                write!(f, "undecoded {id:#x} [{data}]: {reason}")
            }
            Self::CanOpen(m) => m.fmt(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_is_the_serialised_tag() {
        let p = GimbalCanProfile::default();
        let frames = [
            CanFrame::standard(0x181, &[1, 2, 3, 4]).unwrap(), // azimuth TPDO1
            CanFrame::standard(0x190, &[0; 8]).unwrap(),       // trigger exposure
            CanFrame::standard(0x290, &[0; 6]).unwrap(),       // trigger PPS
            CanFrame::error_frame(0x40, &[0; 8]).unwrap(),
            CanFrame::standard(0x080, &[]).unwrap(),
            CanFrame::standard(0x080, &[7]).unwrap(),
            CanFrame::standard(0x000, &[1, 0]).unwrap(),
            CanFrame::standard(0x701, &[5]).unwrap(),
            CanFrame::standard(0x081, &[0; 8]).unwrap(),
            CanFrame::standard(0x581, &[0x43, 0, 0x10, 0, 0, 0, 0, 0]).unwrap(),
            CanFrame::standard(0x601, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).unwrap(),
            CanFrame::standard(0x7E5, &[0x04, 1, 0, 0, 0, 0, 0, 0]).unwrap(),
            CanFrame::remote(0x701, false, 1).unwrap(),
            CanFrame::standard(0x7FF, &[1]).unwrap(),
            CanFrame::new(0x1234_5678, true, &[1]).unwrap(),
        ];
        let mut kinds = std::collections::BTreeSet::new();
        for f in &frames {
            let m = p.decode(f);
            let v = serde_json::to_value(m).unwrap();
            assert_eq!(v["kind"].as_str(), Some(m.kind()), "{f:?}");
            kinds.insert(m.kind());
        }
        assert!(kinds.len() >= 8, "{kinds:?}");
    }

    #[test]
    fn default_nodes_and_validation() {
        let p = GimbalCanProfile::default();
        assert_eq!((p.azimuth.node, p.elevation.node, p.trigger_node), (1, 2, 16));
        assert!(p.validate().is_ok());
        let bad = GimbalCanProfile { trigger_node: 2, ..p };
        assert_eq!(bad.validate(), Err(ProfileError::DuplicateNode(2)));
    }

    #[test]
    fn decodes_encoder_position() {
        let p = GimbalCanProfile::default();
        // 12345 = 0x3039, little-endian in TPDO1 of node 1.
        let m = p.decode(&CanFrame::standard(0x181, &[0x39, 0x30, 0, 0]).unwrap());
        let PodCanMessage::EncoderPosition { axis, position_counts, angle_rad, .. } = m else {
            panic!("{m:?}")
        };
        assert_eq!((axis, position_counts), (Axis::Azimuth, 12_345));
        assert!((angle_rad - 0.073_972_63).abs() < 1e-6);
        let v = serde_json::to_value(m).unwrap();
        assert_eq!(v["kind"], "encoder_position");
        assert_eq!(v["axis"], "azimuth");
        assert_eq!(v["position_counts"], 12_345);
        assert!(
            m.to_string()
                .starts_with("azimuth encoder (node 1) position 12345 counts = 0.073973 rad")
        );
        // Elevation on 0x182; too-short data is undecoded with a reason.
        assert!(matches!(
            p.decode(&CanFrame::standard(0x182, &[0; 4]).unwrap()),
            PodCanMessage::EncoderPosition { axis: Axis::Elevation, .. }
        ));
        assert!(matches!(
            p.decode(&CanFrame::standard(0x182, &[0; 2]).unwrap()),
            PodCanMessage::Undecoded { .. }
        ));
    }

    #[test]
    fn profile_from_json_config() {
        let p: GimbalCanProfile = serde_json::from_str(
            r#"{"azimuth": {"node": 5, "direction": "ccw", "steps_per_turn": 65536}, "trigger_node": 9}"#,
        )
        .unwrap();
        assert_eq!(p.azimuth.node, 5);
        assert_eq!(p.azimuth.steps_per_turn, 65_536);
        assert_eq!(p.azimuth.direction, super::super::Direction::Reverse);
        assert_eq!(p.elevation.node, 2);
        assert_eq!(p.trigger_node, 9);
        assert!(serde_json::from_str::<GimbalCanProfile>(r#"{"azimuth": {"nod": 5}}"#).is_err());
    }

    #[test]
    fn other_kinds_json() {
        let p = GimbalCanProfile::default();
        let v = serde_json::to_value(p.decode(&CanFrame::standard(0x704, &[0]).unwrap())).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"kind": "heartbeat", "node": 4, "nmt_state": "boot_up", "toggle": false})
        );
        let v = serde_json::to_value(p.decode(&CanFrame::standard(0x680, &[]).unwrap())).unwrap();
        assert_eq!(v["kind"], "undecoded");
        let v =
            serde_json::to_value(p.decode(&CanFrame::error_frame(0x40, &[0; 8]).unwrap())).unwrap();
        assert_eq!(v["kind"], "error_frame");
        assert_eq!(v["error_class"], 0x40);
        let f =
            CanFrame::standard(0x190, &[0x78, 0x56, 0x34, 0x12, 0x02, 0x01, 0x88, 0x13]).unwrap();
        let v = serde_json::to_value(p.decode(&f)).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"kind": "trigger_exposure", "node": 16, "board_time_us": 0x1234_5678u32,
                               "frame_counter": 0x0102, "exposure_us": 5000})
        );
    }
}
