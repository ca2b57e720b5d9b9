//! Inputs that are not regular files: a FIFO given as `--volume` (or to `info`) is refused at
//! once instead of waiting forever for a writer; a folder is named as a folder.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Run isoaccel in `dir`; `None` if it had not finished after 30 s (it is killed).
fn run_bounded(dir: &Path, args: &[&str]) -> Option<(bool, String)> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .current_dir(dir)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the isoaccel binary runs");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            return Some((status.success(), err));
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_fifo_or_a_folder_is_refused_not_waited_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let made = Command::new("mkfifo").arg(d.join("pipe.nrrd")).status();
    assert!(
        made.is_ok_and(|s| s.success()),
        "mkfifo is needed for this test"
    );
    std::fs::create_dir(d.join("folder.nrrd")).unwrap();
    std::fs::write(d.join("r.csv"), "ox,oy,oz,dx,dy,dz\n0,0,0,1,1,1\n").unwrap();
    for args in [
        vec!["info", "pipe.nrrd"],
        vec![
            "render",
            "--volume",
            "pipe.nrrd",
            "--iso",
            "1",
            "--out",
            "x.png",
        ],
        vec![
            "hits",
            "--volume",
            "pipe.nrrd",
            "--iso",
            "1",
            "--rays",
            "r.csv",
            "--out",
            "h.csv",
        ],
        vec!["build", "wald", "--volume", "pipe.nrrd", "--out", "x.wald"],
    ] {
        let (ok, err) =
            run_bounded(d, &args).unwrap_or_else(|| panic!("{args:?} waited on the FIFO for 30 s"));
        assert!(!ok, "{args:?} succeeded");
        assert!(
            err.contains("pipe.nrrd") && err.contains("not a regular file"),
            "{args:?}: {err}"
        );
    }
    let (ok, err) = run_bounded(d, &["info", "folder.nrrd"]).expect("info returns");
    assert!(
        !ok && err.contains("folder.nrrd") && err.contains("is a folder"),
        "{err}"
    );
    assert!(!d.join("x.png").exists() && !d.join("x.wald").exists());
}
