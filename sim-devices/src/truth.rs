//! Truth files (CSV, documented in `TRUTH.md`): continuous pose, exposures, observations,
//! control points, POS error realisation, encoder samples.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::{Matrix3, UnitQuaternion};
use rand::{Rng, rngs::StdRng};
use rand_distr::StandardNormal;

use crate::control_points::ControlPoint;
use crate::devices::trigger::Exposure;
use crate::world::{TruthSample, World};

/// Quaternion (w, x, y, z) of a rotation matrix.
pub fn quat(m: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_matrix(m);
    [q.w, q.i, q.j, q.k]
}

/// Writers of the truth folder.
pub struct TruthWriter {
    pose: BufWriter<File>,
    exposures: BufWriter<File>,
    observations: BufWriter<File>,
    obs_sigma_px: f64,
    rng: StdRng,
}

fn create(dir: &Path, name: &str, header: &str) -> std::io::Result<BufWriter<File>> {
    let mut w = BufWriter::new(File::create(dir.join(name))?);
    writeln!(w, "{header}")?;
    Ok(w)
}

fn pose_cols(prefix: &str) -> String {
    format!(
        "{p}pos_ecef_x_m,{p}pos_ecef_y_m,{p}pos_ecef_z_m,{p}lat_deg,{p}lon_deg,{p}h_m,\
         {p}vel_n_mps,{p}vel_e_mps,{p}vel_d_mps,{p}roll_deg,{p}pitch_deg,{p}azimuth_deg,\
         {p}q_ned_frd_w,{p}q_ned_frd_x,{p}q_ned_frd_y,{p}q_ned_frd_z,\
         gimbal_az_deg,gimbal_el_deg,cam_ecef_x_m,cam_ecef_y_m,cam_ecef_z_m,\
         q_ecef_cam_w,q_ecef_cam_x,q_ecef_cam_y,q_ecef_cam_z",
        p = prefix
    )
}

fn write_pose(w: &mut impl Write, s: &TruthSample) -> std::io::Result<()> {
    let b = &s.body;
    let q = quat(&b.r_ned_frd);
    let qc = quat(&s.camera.r_ecef_cam);
    let c = s.camera.centre_ecef_m;
    write!(
        w,
        "{:.6},{:.6},{:.6},{:.11},{:.11},{:.6},{:.6},{:.6},{:.6},{:.9},{:.9},{:.9},\
         {:.12},{:.12},{:.12},{:.12},{:.9},{:.9},{:.6},{:.6},{:.6},{:.12},{:.12},{:.12},{:.12}",
        b.ecef_m.x,
        b.ecef_m.y,
        b.ecef_m.z,
        b.geodetic.lat_rad.to_degrees(),
        b.geodetic.lon_rad.to_degrees(),
        b.geodetic.h_m,
        b.vel_ned_mps.x,
        b.vel_ned_mps.y,
        b.vel_ned_mps.z,
        b.angles.roll_deg,
        b.angles.pitch_deg,
        b.angles.azimuth_deg,
        q[0],
        q[1],
        q[2],
        q[3],
        s.gimbal_az_rad.to_degrees(),
        s.gimbal_el_rad.to_degrees(),
        c.x,
        c.y,
        c.z,
        qc[0],
        qc[1],
        qc[2],
        qc[3]
    )
}

/// Write `control_points.csv`.
pub fn write_control_points(dir: &Path, pts: &[ControlPoint]) -> std::io::Result<()> {
    let mut w =
        create(dir, "control_points.csv", "id,lat_deg,lon_deg,h_m,ecef_x_m,ecef_y_m,ecef_z_m")?;
    for p in pts {
        writeln!(
            w,
            "{},{:.11},{:.11},{:.6},{:.6},{:.6},{:.6}",
            p.id,
            p.geodetic.lat_rad.to_degrees(),
            p.geodetic.lon_rad.to_degrees(),
            p.geodetic.h_m,
            p.ecef_m.x,
            p.ecef_m.y,
            p.ecef_m.z
        )?;
    }
    w.flush()
}

impl TruthWriter {
    /// Create the truth files in `dir`.
    pub fn new(dir: &Path, world: &World, rng: StdRng) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        write_control_points(dir, &world.points)?;
        Ok(Self {
            pose: create(dir, "pose.csv", &format!("gps_time_ns,{}", pose_cols("")))?,
            exposures: create(
                dir,
                "exposures.csv",
                &format!(
                    "index,start_gps_ns,mid_gps_ns,exposure_ns,board_us,missed,{}",
                    pose_cols("")
                ),
            )?,
            observations: create(
                dir,
                "observations.csv",
                "exposure,point_id,u_true_px,v_true_px,u_obs_px,v_obs_px",
            )?,
            obs_sigma_px: world.scenario.camera.observation_sigma_px,
            rng,
        })
    }

    /// One continuous pose sample.
    pub fn pose(&mut self, gps_ns: i64, s: &TruthSample) -> std::io::Result<()> {
        write!(self.pose, "{gps_ns},")?;
        write_pose(&mut self.pose, s)?;
        writeln!(self.pose)
    }

    /// One exposure with its mid-exposure truth and the control points it sees.
    pub fn exposure(&mut self, world: &World, e: &Exposure) -> std::io::Result<usize> {
        self.exposure_with_lens(world, e, &world.camera)
    }

    /// [`Self::exposure`] with the interior orientation `camera` (a zoom lens at the
    /// exposure's mid-time) in place of the scenario's fixed one.
    pub fn exposure_with_lens(
        &mut self,
        world: &World,
        e: &Exposure,
        camera: &crate::camera::CameraModel,
    ) -> std::io::Result<usize> {
        let s = world.truth(e.mid_gps_ns);
        write!(
            self.exposures,
            "{},{},{},{},{},{},",
            e.index, e.start_gps_ns, e.mid_gps_ns, e.exposure_ns, e.board_us, e.missed as u8
        )?;
        write_pose(&mut self.exposures, &s)?;
        writeln!(self.exposures)?;
        if e.missed {
            return Ok(0);
        }
        let mut n = 0;
        for p in &world.points {
            let Some(uv) = s.camera.project(camera, &p.ecef_m) else { continue };
            if !camera.in_image(&uv) {
                continue;
            }
            let du: f64 = self.rng.sample(StandardNormal);
            let dv: f64 = self.rng.sample(StandardNormal);
            writeln!(
                self.observations,
                "{},{},{:.6},{:.6},{:.6},{:.6}",
                e.index,
                p.id,
                uv.x,
                uv.y,
                uv.x + self.obs_sigma_px * du,
                uv.y + self.obs_sigma_px * dv
            )?;
            n += 1;
        }
        Ok(n)
    }

    /// Flush everything.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.pose.flush()?;
        self.exposures.flush()?;
        self.observations.flush()
    }
}
