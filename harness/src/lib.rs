//! Data sets, camera, renderer, shading and measurement for the isoaccel testbed.

pub mod conformance;
pub mod datasets;
pub mod disk_model;
pub mod provenance;
pub mod render;
