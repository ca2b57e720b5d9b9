//! `isoaccel view` in a real window under Xvfb: a scripted session that saves a screenshot of
//! the window's frame and its final image, then exits by itself; the final image is
//! `isoaccel render`'s PNG of the same view, byte for byte. Without `xvfb-run` the test says
//! it skipped, unless `ISOACCEL_REQUIRE_XVFB=1` (CI sets it), when it fails.

use std::process::Command;

mod common;
use common::{ok, text};

fn have_xvfb() -> bool {
    Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn the_window_shows_the_session_and_its_final_frame_is_renders_image() {
    if !have_xvfb() {
        assert!(
            std::env::var("ISOACCEL_REQUIRE_XVFB").as_deref() != Ok("1"),
            "ISOACCEL_REQUIRE_XVFB=1 but xvfb-run is not installed (Debian's xvfb)"
        );
        eprintln!("view_window: skipped (no xvfb-run; install Debian's xvfb to run it)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "generate", "rm", "--size", "24", "--seed", "2", "--out", "v.nrrd",
        ],
    );
    std::fs::write(
        d.join("s.json"),
        r#"{"image": [64, 48], "clock": {"step": 0.25}, "structure": "treelet", "end": 1.5,
            "camera": [{"t": 0, "view": "overview"}, {"t": 1, "view": "zoom"}],
            "events": [{"t": 0.5, "key": "F1"}, {"t": 1.25, "screenshot": "window.png"}],
            "final": {"save": "final.png"}}"#,
    )
    .unwrap();
    let out = Command::new("xvfb-run")
        .current_dir(d)
        .args(["-a", "-s", "-screen 0 640x480x24"])
        .arg(env!("CARGO_BIN_EXE_isoaccel"))
        .args([
            "view", "--volume", "v.nrrd", "--iso", "16", "--script", "s.json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "view under Xvfb failed ({}):\n{}",
        out.status,
        text(&out.stderr)
    );
    ok(
        d,
        &[
            "render",
            "--volume",
            "v.nrrd",
            "--structure",
            "treelet",
            "--iso",
            "16",
            "--camera",
            "zoom",
            "--image",
            "64x48",
            "--out",
            "r.png",
        ],
    );
    let read = |p: &str| std::fs::read(d.join(p)).unwrap();
    assert_eq!(
        read("final.png"),
        read("r.png"),
        "the window's final frame is render's"
    );
    // The screenshot is the frame as the window showed it: its size, with the heads-up
    // lines and the help overlay (so not the plain image).
    let shot = image::open(d.join("window.png")).unwrap().to_rgb8();
    let plain = image::open(d.join("r.png")).unwrap().to_rgb8();
    assert_eq!(shot.dimensions(), (64, 48));
    assert_ne!(shot, plain);
}
