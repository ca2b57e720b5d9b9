//! Facade over the isoaccel crates.
pub use harness;
pub use structures;
