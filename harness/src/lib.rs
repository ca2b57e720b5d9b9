//! Data sets, camera, renderer, shading and measurement.
