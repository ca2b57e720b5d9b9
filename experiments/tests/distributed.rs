//! `render` and `hits` over MPI processes (`mpirun -n 2` and `-n 3`: uneven parts), for every
//! file structure, both modes: the image and the hits are the one-process ones byte for byte;
//! rays lying in and starting on the slab faces included; several iso-values. A process whose
//! part is missing or corrupt stops every process with one clear error, and none hangs.
//!
//! Needs the `mpi` feature and an `mpirun` (`cargo test -p experiments --features mpi --test
//! distributed`; CI installs OpenMPI). Without the feature, `--distributed` says how to get it
//! (tests/cli.rs).
#![cfg(feature = "mpi")]

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{folder_with, ok, text};

/// `mpirun -n N isoaccel ARGS` in `dir` (OpenMPI: as root too, more processes than cores
/// allowed), killed after two minutes: a hang fails the test instead of stalling it.
fn mpirun(dir: &Path, n: usize, args: &[&str]) -> Output {
    let launcher = std::env::var("MPIRUN").unwrap_or_else(|_| "mpirun".into());
    let mut cmd = Command::new(&launcher);
    cmd.current_dir(dir)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let version = Command::new(&launcher)
        .arg("--version")
        .output()
        .unwrap_or_else(|e| {
            panic!("{launcher}: cannot start MPI's launcher ({e}); install openmpi-bin")
        });
    if text(&version.stdout).contains("Open MPI") {
        cmd.args(["--oversubscribe", "--bind-to", "none"]);
    }
    let mut child = cmd
        .args(["-n", &n.to_string()])
        .arg(env!("CARGO_BIN_EXE_isoaccel"))
        .args(args)
        .spawn()
        .expect("mpirun starts");
    let start = Instant::now();
    while child.try_wait().expect("waiting for mpirun").is_none() {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("mpirun -n {n} isoaccel {args:?} still running after 120 s: a hang");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().expect("mpirun's output")
}

fn mpirun_ok(dir: &Path, n: usize, args: &[&str]) -> String {
    let out = mpirun(dir, n, args);
    assert!(
        out.status.success(),
        "mpirun -n {n} isoaccel {args:?} failed:\n{}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

const STRUCTURES: [&str; 4] = ["treelet", "wald", "grid", "octree"];
/// Samples per axis of the test volume: 33 cell layers along z, which 2 parts cut unevenly
/// (16 and 17 layers) and 3 evenly (11 each).
const N: usize = 34;

/// Rays (voxel space) that cross the slab faces of 2 and 3 parts every way: in a face plane
/// (no z motion), starting on a face, along z, and oblique ones from outside, plus a bundle
/// from below the volume whose z is not a whole number.
fn rays_csv(path: &Path) {
    let layers = (N - 1) as f64;
    let mut faces = Vec::new();
    for count in [2u32, 3] {
        for r in 1..count {
            faces.push((r as f64 * layers / count as f64).floor());
        }
    }
    let mut rows = vec!["ox,oy,oz,dx,dy,dz".to_string()];
    let mut seed = 7u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let hi = (N - 1) as f64;
    for &z in &faces {
        for _ in 0..40 {
            let (x, y) = (rnd() * hi, rnd() * hi);
            let a = rnd() * std::f64::consts::TAU;
            rows.push(format!(
                "{},{},{z},{},{},0",
                x - 40.0 * a.cos(),
                y - 40.0 * a.sin(),
                a.cos(),
                a.sin()
            ));
            rows.push(format!(
                "{x},{y},{z},{},{},{}",
                rnd() - 0.5,
                rnd() - 0.5,
                rnd() - 0.5
            ));
            rows.push(format!("{x},{y},-2.5,0,0,1"));
            rows.push(format!("{x},{y},{},0,0,-1", hi + 2.5));
        }
    }
    for _ in 0..400 {
        let o = [rnd() * 80.0 - 20.0, rnd() * 80.0 - 20.0, rnd() * 1.8 - 0.9];
        let t = [rnd() * hi, rnd() * hi, rnd() * hi];
        rows.push(format!(
            "{},{},{},{},{},{}",
            o[0],
            o[1],
            o[2],
            t[0] - o[0],
            t[1] - o[1],
            t[2] - o[2]
        ));
    }
    std::fs::write(path, rows.join("\n") + "\n").unwrap();
}

#[test]
fn distributed_images_and_hits_are_the_one_process_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    ok(
        d,
        &[
            "generate",
            "rm",
            "--size",
            &N.to_string(),
            "--seed",
            "3",
            "--out",
            "v.nrrd",
        ],
    );
    rays_csv(&d.join("rays.csv"));
    for s in STRUCTURES {
        ok(
            d,
            &["build", s, "--volume", "v.nrrd", "--out", &format!("v.{s}")],
        );
        for count in [2, 3] {
            for r in 0..count {
                let part = format!("{r}/{count}");
                let out = format!("p{count}/v.{{rank}}.{s}");
                let said = ok(
                    d,
                    &[
                        "build", s, "--volume", "v.nrrd", "--part", &part, "--out", &out,
                    ],
                );
                assert!(said.contains(&format!("part {part}")), "{said}");
            }
        }
        for (quality, camera, isos) in [("lq", "overview", "16"), ("hq", "zoom", "12,40")] {
            let one = format!("one-{s}-{quality}.png");
            let view = [
                "--iso",
                isos,
                "--quality",
                quality,
                "--camera",
                camera,
                "--frames",
                "2",
                "--image",
                "48x36",
            ];
            let mut args = vec!["render", "--volume"];
            let whole = format!("v.{s}");
            args.push(&whole);
            args.extend(view);
            args.extend(["--out", &one]);
            ok(d, &args);
            let want = std::fs::read(d.join(&one)).unwrap();
            for count in [2usize, 3] {
                for (mode, volume) in [
                    ("data", format!("p{count}/v.{{rank}}.{s}")),
                    ("image", whole.clone()),
                ] {
                    let png = format!("{mode}-{count}-{s}-{quality}.png");
                    let mut args = vec!["render", "--distributed", mode, "--volume", &volume];
                    args.extend(view);
                    args.extend(["--out", &png]);
                    let said = mpirun_ok(d, count, &args);
                    assert!(
                        said.contains(&format!("{count} processes ({mode} parallel)")),
                        "{said}"
                    );
                    assert!(
                        std::fs::read(d.join(&png)).unwrap() == want,
                        "{s} {quality} --distributed {mode} over {count}: not the one-process image"
                    );
                }
            }
        }
        let whole = format!("v.{s}");
        ok(
            d,
            &[
                "hits", "--volume", &whole, "--iso", "16,40", "--rays", "rays.csv", "--out",
                "one.csv",
            ],
        );
        let want = std::fs::read_to_string(d.join("one.csv")).unwrap();
        assert!(
            want.lines()
                .filter(|l| l.split(',').nth(1) == Some("1"))
                .count()
                > 100,
            "{want}"
        );
        for count in [2usize, 3] {
            for (mode, volume) in [
                ("data", format!("p{count}/v.{{rank}}.{s}")),
                ("image", whole.clone()),
            ] {
                let out = format!("{mode}-{count}.csv");
                mpirun_ok(
                    d,
                    count,
                    &[
                        "hits",
                        "--distributed",
                        mode,
                        "--volume",
                        &volume,
                        "--iso",
                        "16,40",
                        "--rays",
                        "rays.csv",
                        "--out",
                        &out,
                    ],
                );
                assert!(
                    std::fs::read_to_string(d.join(&out)).unwrap() == want,
                    "{s} hits --distributed {mode} over {count}: not the one-process hits"
                );
            }
        }
    }
}

/// A missing or corrupt part, or parts for another number of processes: every process stops,
/// rank 0 says which process failed and why, once, and nothing is written.
#[test]
fn a_bad_part_stops_every_process_with_one_error() {
    let tmp = folder_with("rm", "v.nrrd", "20");
    let d = tmp.path();
    for r in 0..3 {
        ok(
            d,
            &[
                "build",
                "wald",
                "--volume",
                "v.nrrd",
                "--part",
                &format!("{r}/3"),
                "--out",
                "p/v.{rank}.wald",
            ],
        );
    }
    std::fs::create_dir(d.join("bad")).unwrap();
    for r in [0, 2] {
        std::fs::copy(
            d.join(format!("p/v.{r}.wald")),
            d.join(format!("bad/v.{r}.wald")),
        )
        .unwrap();
    }
    let mut corrupt = std::fs::read(d.join("p/v.1.wald")).unwrap();
    corrupt[20] ^= 0x40; // in the header, under its CRC
    std::fs::write(d.join("bad/c.1.wald"), corrupt).unwrap();
    for r in [0, 2] {
        std::fs::copy(
            d.join(format!("p/v.{r}.wald")),
            d.join(format!("bad/c.{r}.wald")),
        )
        .unwrap();
    }
    let render = |n: usize, volume: &str| {
        mpirun(
            d,
            n,
            &[
                "render",
                "--distributed",
                "data",
                "--volume",
                volume,
                "--iso",
                "16",
                "--image",
                "32x24",
                "--out",
                "x.png",
            ],
        )
    };
    for (n, volume, words) in [
        (3, "bad/v.{rank}.wald", vec!["rank 1", "bad/v.1.wald"]),
        (3, "bad/c.{rank}.wald", vec!["rank 1", "bad/c.1.wald"]),
        (2, "p/v.{rank}.wald", vec!["is part 0/3", "rank 0 of 2"]),
    ] {
        let out = render(n, volume);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{volume} with {n}: succeeded");
        assert_eq!(
            err.matches("isoaccel: error:").count(),
            1,
            "one error line:\n{err}"
        );
        for w in words {
            assert!(err.contains(w), "`{w}` not in:\n{err}");
        }
        assert!(!d.join("x.png").exists(), "an image was written");
    }
}
