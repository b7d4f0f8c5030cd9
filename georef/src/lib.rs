//! Georeferencing math: ellipsoids, geodetic/ECEF/local frames, map projections, rotations and
//! attitude conventions, interpolation, the camera model and collinearity.
//!
//! Angles are `f64` radians internally (`_rad`); constructors taking degrees say `_deg`.
//!
//! Geodesy: [`ellipsoid`], [`ecef`] (geodetic ⇄ ECEF), [`local`] (ENU/NED), [`projection`]
//! (transverse Mercator: UTM, Gauss–Krüger), [`helmert`] (7-parameter datum shifts).
//!
//! Camera-side modules (pixel → ground path):
//! [`attitude`] (NovAtel angles ⇄ rotations, local frames) → [`interpolate`] (pose at the
//! exposure) → [`chain`] (POS → gimbal → camera, covariance) → [`camera`] (pixel ⇄ ray) →
//! [`intersect`] (ray ∩ surface at height h, two-ray intersection, located-point covariance);
//! [`surface`] (the target surfaces behind one trait: a constant ellipsoidal height, sea level
//! from a [`geoid`] grid plus tide, and the ray ∩ surface iteration);
//! [`collinearity`] is the inverse (ground → pixel, eq. 2) and the ω/φ/κ export; [`zoom`] is
//! the interior orientation of a zoom lens as a function of its encoder position.

pub mod attitude;
pub mod camera;
pub mod chain;
pub mod collinearity;
pub mod dem;
pub mod ecef;
pub mod ellipsoid;
pub mod geoid;
pub mod helmert;
pub mod interpolate;
pub mod intersect;
pub mod local;
pub mod projection;
pub mod surface;
pub mod zoom;

pub use ecef::{Ecef, Geodetic};
pub use ellipsoid::Ellipsoid;
