//! What the examples share.

/// The command line's arguments after the program's name; with fewer than `min`, `usage` is
/// printed and the program exits with status 2.
pub fn args(min: usize, usage: &str) -> Vec<String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < min {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    args
}
