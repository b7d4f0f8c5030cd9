//! Decoded device messages → fusion engine inputs.
//!
//! The codecs (`protocols`) say what a device sent; these adapters say what it means to fusion:
//! which time it carries, in which units and frames. One file per device protocol.

pub mod can;
pub mod decoded;
pub mod novatel;
pub mod pos;
pub mod visca;
