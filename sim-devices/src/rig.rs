//! The device models of one podsim run, stepped window by window — shared by `emit` (files)
//! and `run` (real time) — and the random stream id of each device.

use crate::devices::can_bus::{BusFrame, CanBusModel};
use crate::devices::gnss::GnssModel;
use crate::devices::pos::{PosMessage, PosModel};
use crate::devices::rng_for;
use crate::devices::trigger::TriggerModel;
use crate::faults::FaultSchedule;
use crate::scenario::FaultKind;
use crate::world::World;

/// Random stream ids, one per device.
pub mod streams {
    /// POS errors and latency.
    pub const POS: u64 = 1;
    /// GNSS errors, delays, PPS jitter.
    pub const GNSS: u64 = 2;
    /// Trigger board jitter and missed pulses.
    pub const TRIGGER: u64 = 3;
    /// CAN reply delays.
    pub const CAN: u64 = 4;
    /// Image observation noise.
    pub const OBSERVATIONS: u64 = 5;
    /// POS link byte faults.
    pub const POS_LINK: u64 = 6;
    /// GNSS link byte faults.
    pub const GNSS_LINK: u64 = 7;
    /// Host read latency jitter.
    pub const HOST_RX: u64 = 8;
    /// VISCA camera reply jitter.
    pub const ZOOM: u64 = 9;
    /// The video detector emulator (`[detector]`).
    pub const DETECTOR: u64 = 10;
}

/// The device models of one run, stepped window by window (shared by `emit` and `run`).
pub struct Rig {
    /// The world.
    pub world: World,
    /// Faults.
    pub faults: FaultSchedule,
    /// Trigger board.
    pub trigger: TriggerModel,
    /// POS.
    pub pos: PosModel,
    /// GNSS.
    pub gnss: GnssModel,
    /// CAN bus.
    pub can: CanBusModel,
    rng_missed: rand::rngs::StdRng,
}

/// Everything the devices produced in one window.
#[derive(Debug, Default)]
pub struct Window {
    /// Exposures whose strobe is in the window.
    pub exposures: Vec<crate::devices::trigger::Exposure>,
    /// POS messages.
    pub pos: Vec<crate::devices::Timed<PosMessage>>,
    /// GNSS fixes.
    pub gnss: Vec<crate::devices::Timed<crate::devices::gnss::GnssFix>>,
    /// PPS edges.
    pub pps: Vec<crate::devices::gnss::PpsEdge>,
    /// CAN frames delivered.
    pub can: Vec<BusFrame>,
}

impl Rig {
    /// Build the device models; `produce_sync` false when the host sends SYNC.
    pub fn new(world: World, produce_sync: bool) -> Self {
        let seed = world.scenario.seed;
        let faults = FaultSchedule::new(world.start_gps_ns, &world.scenario.faults);
        Self {
            trigger: TriggerModel::new(&world.scenario, rng_for(seed, streams::TRIGGER)),
            pos: PosModel::new(&world.scenario, rng_for(seed, streams::POS)),
            gnss: GnssModel::new(&world.scenario, rng_for(seed, streams::GNSS)),
            can: CanBusModel::new(&world.scenario, produce_sync, rng_for(seed, streams::CAN)),
            rng_missed: rng_for(seed, streams::TRIGGER ^ 0x100),
            faults,
            world,
        }
    }

    /// Step every device up to `until_gps_ns`.
    pub fn step(&mut self, until_gps_ns: i64) -> Window {
        let mut w = self.step_devices(until_gps_ns);
        w.can = self.can.step(
            &self.world,
            &self.trigger,
            until_gps_ns,
            &w.exposures,
            &w.pps,
            &self.faults,
        );
        w
    }

    /// Step every device but the CAN bus up to `until_gps_ns` (`Window::can` stays empty): the
    /// real-time bus of `run` with `can.sync_from_host` steps its own model as host SYNCs arrive.
    pub fn step_devices(&mut self, until_gps_ns: i64) -> Window {
        use rand::Rng;
        let faults = &self.faults;
        let rng = &mut self.rng_missed;
        let exposures = self.trigger.step(until_gps_ns, |t, _| {
            faults
                .active(FaultKind::MissingTriggers, None, t)
                .and_then(|f| f.probability)
                .is_some_and(|p| rng.random::<f64>() < p)
        });
        let pos = self.pos.step(&self.world, until_gps_ns, &exposures, &self.faults);
        let (gnss, pps) = self.gnss.step(&self.world, until_gps_ns, &self.faults);
        Window { exposures, pos, gnss, pps, can: Vec::new() }
    }
}
