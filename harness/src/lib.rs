//! Data sets, camera, renderer, shading and measurement.

pub mod datasets;
