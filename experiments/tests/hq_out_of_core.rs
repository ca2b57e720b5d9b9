//! `render --quality hq` of an out-of-core structure: every soft-shadow frame is complete (its
//! missing pixels re-traced round by round) before it is averaged in, so the image is the
//! in-core (`kdtree`) image, bit for bit, with or without a memory budget; "0 missing" is
//! printed only when no pixel was missing; a budget too small for the view fails with a
//! message, a non-zero exit and no image.

mod common;

use common::{folder_with, isoaccel, ok, text};
use std::path::Path;

const VIEW: [&str; 10] = [
    "--iso",
    "16",
    "--quality",
    "hq",
    "--frames",
    "4",
    "--image",
    "96x72",
    "--camera",
    "zoom",
];

fn pixels(path: &Path) -> Vec<u8> {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
        .into_raw()
}

fn render(dir: &Path, structure: &str, memory: Option<&str>, out: &str) -> String {
    let mut args = vec!["render", "--volume", "rm48.nrrd", "--structure", structure];
    if let Some(m) = memory {
        args.extend(["--memory", m]);
    }
    args.extend(VIEW);
    args.extend(["--out", out]);
    ok(dir, &args)
}

#[test]
fn wald_hq_is_the_kdtree_hq_image() {
    let dir = folder_with("rm", "rm48.nrrd", "48");
    let d = dir.path();
    let want = render(d, "kdtree", None, "kd.png");
    assert!(
        want.contains("4 frame(s)") && want.contains(" 0 missing"),
        "{want}"
    );
    let kd = pixels(&d.join("kd.png"));
    // No budget, and a budget of 32 pages that evicts while the frames are rendered.
    for (memory, out) in [(None, "wald.png"), (Some("128K"), "wald-128k.png")] {
        let got = render(d, "wald", memory, out);
        let first = got.lines().next().unwrap_or_default();
        assert!(
            first.contains("4 frame(s)") && first.ends_with(" 0 missing"),
            "--memory {memory:?}: {got}"
        );
        let w = pixels(&d.join(out));
        let differ = kd
            .chunks(3)
            .zip(w.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differ, 0,
            "--memory {memory:?}: {differ} pixels differ from kdtree's HQ image\n{got}"
        );
        assert_eq!(
            std::fs::read(d.join(out)).unwrap(),
            std::fs::read(d.join("kd.png")).unwrap(),
            "--memory {memory:?}: the PNG files differ"
        );
    }
}

#[test]
fn wald_hq_with_a_budget_too_small_fails_without_an_image() {
    let dir = folder_with("rm", "rm48.nrrd", "48");
    let d = dir.path();
    let mut args = vec![
        "render",
        "--volume",
        "rm48.nrrd",
        "--structure",
        "wald",
        "--memory",
        "32K",
        "--max-rounds",
        "300",
    ];
    args.extend(VIEW);
    args.extend(["--out", "small.png"]);
    let out = isoaccel(d, &args);
    let err = text(&out.stderr);
    assert!(!out.status.success(), "a 32K budget rendered: {err}");
    assert!(err.contains("missing") && err.contains("--memory"), "{err}");
    assert!(
        !d.join("small.png").exists(),
        "an incomplete image was written"
    );
}
