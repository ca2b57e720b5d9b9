//! The commands of `isoaccel`, one file each; `shared` holds what they share (opening inputs,
//! options, the input stamp), and `crate::io` the files they share with the experiments.

mod build;
mod distributed;
mod extract;
mod generate;
mod hits;
mod info;
mod load;
mod render;
mod shared;
mod structures;
pub mod view;

pub use self::structures::structures;
pub use build::build;
pub use extract::extract;
pub use generate::generate;
pub use hits::hits;
pub use info::info;
pub use load::load;
pub use render::render;
pub use view::view;
