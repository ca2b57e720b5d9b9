//! Generate a data set to a NRRD file and print the time taken.
//!
//! `cargo run --release -p harness --example dataset_generate -- NAME N|NXxNYxNZ [SEED] [TYPE] PATH`
//!
//! `TYPE` is `u8`, `u16` or `f32` (default: the data set's default type).

use harness::datasets;
use structures::volume::VoxelType;

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = common::args(
        3,
        "usage: dataset_generate NAME N|NXxNYxNZ [SEED] [TYPE] PATH",
    );
    let name = &args[0];
    let sizes: Vec<usize> = args[1]
        .split('x')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    let dims = match sizes[..] {
        [n] => [n, n, n],
        [x, y, z] => [x, y, z],
        _ => return Err(format!("bad size `{}`", args[1]).into()),
    };
    let path = std::path::PathBuf::from(args.last().expect("checked above"));
    let seed: u64 = if args.len() > 3 { args[2].parse()? } else { 1 };
    let voxel: VoxelType = if args.len() > 4 {
        args[3].parse()?
    } else {
        datasets::info(name)?.default_type
    };
    let report = datasets::generate_to_file(name, dims, seed, voxel, &path, &Default::default())?;
    println!(
        "{name} {}x{}x{} {voxel} seed {seed}: {} bytes in {:.2} s = {:.1} MB/s -> {}",
        dims[0],
        dims[1],
        dims[2],
        report.bytes,
        report.seconds,
        report.mb_per_s,
        path.display()
    );
    Ok(())
}
