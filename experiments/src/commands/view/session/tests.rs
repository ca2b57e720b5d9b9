//! The session's state machine without a renderer: typing, keys, the adaptive resolution.

use super::*;

fn session() -> Session {
    let cfg = Config {
        target_fps: 10.0,
        hq_frames: 4,
        hq_at_rest: false,
        budget: None,
        keep_images: false,
        continuous: false,
    };
    let mut s = Session::new(cfg, [16; 3], [1.0; 3], 0.5);
    s.range = Some((0.0, 1.0));
    s
}

#[test]
fn typed_iso_values_are_checked_and_set() {
    let mut s = session();
    s.apply(Action::Key("I"));
    for c in "0.75".chars() {
        s.apply(Action::Char(c));
    }
    // Keys while typing do not move the camera.
    s.apply(Action::Char('w'));
    assert_eq!(s.apply(Action::Enter), Flow::Continue);
    assert_eq!(s.iso, 0.75);
    assert!(s.iso_changed);
    s.apply(Action::Key("I"));
    s.apply(Action::Char('7'));
    s.apply(Action::Enter);
    assert_eq!(s.iso, 0.75, "7 is out of range and not taken");
    assert!(s
        .notes
        .back()
        .unwrap()
        .0
        .contains("outside the volume's range"));
}

#[test]
fn keys_step_the_iso_move_the_camera_and_switch() {
    let mut s = session();
    s.apply(Action::Key("Up"));
    assert!((s.iso - (0.5 + 1.0 / 64.0)).abs() < 1e-6);
    let c = s.camera;
    s.apply(Action::Key("W"));
    assert_ne!(s.camera, c);
    s.apply(Action::Key("R"));
    assert_eq!(s.camera, c);
    assert_eq!(s.apply(Action::Key("Tab")), Flow::Switch(None));
    assert_eq!(s.apply(Action::Escape), Flow::Quit);
}

#[test]
fn resolution_adapts_to_the_target_frame_rate() {
    let mut s = session();
    s.adapt(0.2);
    assert_eq!(s.scale, 2);
    s.adapt(0.2);
    s.adapt(0.2);
    assert_eq!(s.scale, 4, "never below a quarter");
    s.adapt(0.05);
    assert_eq!(s.scale, 4, "within the margin: kept");
    s.adapt(0.01);
    assert_eq!(s.scale, 2);
}
