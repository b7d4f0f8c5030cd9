//! A scenario's world bound together: truth of body, gimbal and camera at any time.

use crate::camera::{CameraModel, CameraPose};
use crate::chain::Chain;
use crate::control_points::{self, ControlPoint};
use crate::pointing::Pointing;
use crate::scenario::Scenario;
use crate::ships::Ship;
use crate::trajectory::{BodyState, TrajectoryModel};

/// Everything true at one instant.
#[derive(Debug, Clone, Copy)]
pub struct TruthSample {
    /// POS body state.
    pub body: BodyState,
    /// Gimbal azimuth, rad.
    pub gimbal_az_rad: f64,
    /// Gimbal elevation, rad.
    pub gimbal_el_rad: f64,
    /// Camera pose.
    pub camera: CameraPose,
}

/// The scenario's world.
#[derive(Debug, Clone)]
pub struct World {
    /// The scenario (with the effective seed).
    pub scenario: Scenario,
    /// GPS time of the start, ns.
    pub start_gps_ns: i64,
    /// Trajectory.
    pub trajectory: TrajectoryModel,
    /// Pointing program.
    pub pointing: Pointing,
    /// Kinematic chain.
    pub chain: Chain,
    /// Interior orientation.
    pub camera: CameraModel,
    /// Control points.
    pub points: Vec<ControlPoint>,
    /// Ships, in the scenario's order.
    pub ships: Vec<Ship>,
}

impl World {
    /// Build the world of a scenario.
    pub fn new(scenario: Scenario) -> Self {
        let trajectory = TrajectoryModel::new(&scenario.site, &scenario.trajectory);
        let ships = crate::ships::ships(&scenario.site, &scenario.ships);
        let pointing = Pointing::new(&scenario.site, &scenario.gimbal, &ships);
        let chain = Chain::new(&scenario.mounting);
        let camera = CameraModel::from_spec(&scenario.camera);
        let points =
            control_points::generate(&scenario.site, &scenario.control_points, scenario.seed);
        Self {
            start_gps_ns: scenario.start_gps_ns(),
            scenario,
            trajectory,
            pointing,
            chain,
            camera,
            points,
            ships,
        }
    }

    /// Truth at GPS time `gps_ns`.
    pub fn truth(&self, gps_ns: i64) -> TruthSample {
        let t = gps_ns - self.start_gps_ns;
        let body = self.trajectory.state(t);
        let (az, el) = self.pointing.angles(t, &body, &self.chain);
        TruthSample {
            body,
            gimbal_az_rad: az,
            gimbal_el_rad: el,
            camera: self.chain.camera_pose(&body, az, el),
        }
    }
}
