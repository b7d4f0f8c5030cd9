//! podsim: scenario-driven emulators of the pod rig.
//!
//! A [`scenario::Scenario`] (TOML) describes a site, a trajectory, a gimbal pointing program, the
//! camera, the kinematic chain, control points, ships and a video detector, sensor error models,
//! transports and faults. From it podsim computes the truth (POS-body pose, gimbal angles, camera
//! pose, every exposure, the control points' pixels, the ships' states) and the devices' outputs
//! (POS, GNSS + PPS, CAN encoders and trigger board, the detector's pixel detections) with their
//! physical error models and byte timing, then either writes them to files as fast as it can
//! (`podsim emit`) or plays them in real time over ptys and UDP (`podsim run`).
//!
//! Modules, from the world to the wire:
//!
//! | module | what |
//! |---|---|
//! | [`scenario`] | the scenario file schema and the built-in scenarios |
//! | [`geodesy`], [`gps_time`], [`attitude`] | WGS84, GPS/UTC time, NovAtel angle convention |
//! | [`trajectory`], [`pointing`], [`chain`] | true body motion, gimbal angles, camera pose |
//! | [`camera`], [`control_points`] | interior orientation, projection, surveyed points |
//! | [`ships`], [`detector`] | ships on the sea, the video detector emulator and its truth |
//! | [`gauss_markov`] | first-order Gauss–Markov error processes |
//! | [`world`] | everything above bound together for one scenario |
//! | [`devices`] | per-device models: truth at t → message values with times |
//! | [`serial_line`], [`faults`] | byte timing at the baud, fault injection |
//! | [`wire`], [`protocol_encoders`] | values → bytes through the `protocols` encoders, timed frames |
//! | [`truth`] | the truth CSV writers |
//! | [`emit`] | the offline writer of byte streams and truth (`podsim emit`) |
//! | [`run`], [`pty_link`] | real time over ptys behind stable symlinks (`podsim run`) |
//! | [`can_sink`], [`host_sync_bus`] | `run`'s CAN endpoint; the real-time bus answering the host's SYNC |
//! | [`replay`] | captures or emitted streams over a pty (`podsim replay`) |
//! | [`error`] | why an emit, a run or a replay failed ([`error::SimError`]) |
//! | [`zoom`], [`zoom_pty`] | the zoom lens truth, its motor and program, the VISCA camera block; on a pty in `run` |
//!
//! Geodesy is podsim's own small WGS84 module ([`geodesy`]); the workspace `georef` crate could
//! replace it (geodesy primitives are the one thing podsim may share with the daemon), but the
//! projection and the kinematic chain stay podsim's own, independent of the daemon's.

pub mod attitude;
pub mod camera;
pub mod can_sink;
pub mod chain;
pub mod control_points;
pub mod detector;
pub mod devices;
pub mod emit;
pub mod error;
pub mod faults;
pub mod gauss_markov;
pub mod geodesy;
pub mod gps_time;
pub mod host_sync_bus;
pub mod pointing;
pub mod protocol_encoders;
pub mod pty_link;
pub mod replay;
pub mod rig;
pub mod run;
pub mod scenario;
pub mod serial_line;
pub mod ships;
pub mod socketcan_sink;
pub mod trajectory;
pub mod truth;
pub mod wire;
pub mod world;
pub mod zoom;
pub mod zoom_pty;
