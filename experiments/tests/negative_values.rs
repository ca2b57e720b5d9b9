//! Negative numbers where a command takes values: `--iso -0.6` (signed data, distance fields),
//! several at once (`--iso -0.6,0.2`), and negative coordinates (`--eye -10,-10,30`), written
//! as users write them (not only as `--iso=-0.6`).

use std::process::Command;

fn run(dir: &std::path::Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the isoaccel binary runs");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

#[test]
fn negative_iso_values_and_coordinates_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ok, text) = run(
        d,
        &[
            "generate", "gyroid", "--size", "20", "--voxel", "f32", "--out", "g.nrrd",
        ],
    );
    assert!(ok, "{text}");
    let render = |iso: &str, extra: &[&str]| {
        let mut args = vec![
            "render", "--volume", "g.nrrd", "--iso", iso, "--image", "32x24",
        ];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", "n.png"]);
        run(d, &args)
    };
    let (ok, text) = render("-0.6", &[]);
    assert!(ok && text.contains("iso [-0.6]"), "{text}");
    let (ok, text) = render("-0.6,0.2", &["--eye", "-10,-10,30", "--target", "10,10,10"]);
    assert!(ok && text.contains("iso [-0.6, 0.2]"), "{text}");
    std::fs::write(d.join("r.csv"), "ox,oy,oz,dx,dy,dz\n-5,9.5,9.5,1,0,0\n").unwrap();
    let (ok, text) = run(
        d,
        &[
            "hits", "--volume", "g.nrrd", "--iso", "-0.6", "--rays", "r.csv", "--out", "h.csv",
        ],
    );
    assert!(ok, "{text}");
    let hits = std::fs::read_to_string(d.join("h.csv")).unwrap();
    assert_eq!(hits.lines().count(), 2, "{hits}");
    // A value that is not a number is still an error naming the flag.
    let (ok, text) = render("-x", &[]);
    assert!(!ok && text.contains("--iso"), "{text}");
}
