//! Records the compiler and the build profile for `provenance` (a result says what built it).

fn main() {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
    let version = std::process::Command::new(&rustc)
        .arg("--version")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=ISOACCEL_RUSTC_VERSION={version}");
    // `debug` or `release` (cargo names custom profiles by the one they inherit from), and the
    // optimisation level, which tells `test` (opt-level 2) and `bench` apart from `dev`.
    let profile = std::env::var("PROFILE").unwrap_or_else(|_| "unknown".to_string());
    let opt = std::env::var("OPT_LEVEL").unwrap_or_else(|_| "unknown".to_string());
    println!("cargo:rustc-env=ISOACCEL_BUILD_PROFILE={profile}");
    println!("cargo:rustc-env=ISOACCEL_OPT_LEVEL={opt}");
    println!("cargo:rerun-if-env-changed=RUSTC");
    println!("cargo:rerun-if-changed=build.rs");
}
