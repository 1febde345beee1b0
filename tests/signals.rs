//! SIGINT and SIGTERM, during a render and during the write of its output, leave no
//! temporary file and keep the old output intact; the exit status is 128 + the signal.
//!
//! This test has its own `main` (no harness): to be signalled in the middle of a write, it
//! runs itself as a child that starts writing and then signals itself.

mod common;
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

const CHILD: &str = "PENUMBRA_SIGNAL_TEST_CHILD";

/// One scenario: signal name and expected exit status in, a failure message out.
type Check = fn(&str, i32) -> Result<(), String>;

fn main() -> ExitCode {
    if let Ok(spec) = std::env::var(CHILD) {
        write_and_signal(&spec);
        unreachable!("the signal ends the child");
    }
    let checks: [(&str, Check); 2] = [
        ("during the write", during_the_write),
        ("during the render", during_the_render),
    ];
    let (mut passed, mut failed) = (0, 0);
    for (name, check) in checks {
        for (signal, code) in [("INT", 130), ("TERM", 143)] {
            match check(signal, code) {
                Ok(()) => passed += 1,
                Err(e) => {
                    failed += 1;
                    eprintln!("SIG{signal} {name}: {e}");
                }
            }
        }
    }
    println!("signals: {passed} passed, {failed} failed");
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn dir(tag: &str) -> common::Scratch {
    common::fresh_dir("signals", tag)
}

/// The child: starts replacing `PATH` and, half-way through, sends itself `SIGNAL`.
fn write_and_signal(spec: &str) {
    let (signal, path) = spec.split_once(':').unwrap();
    penumbra::files::remove_temporaries_on_signal().unwrap();
    let _ = penumbra::files::write_output(Path::new(path), |w| {
        use std::io::Write;
        w.write_all(&[7; 1 << 20])?;
        w.flush()?;
        let me = std::process::id().to_string();
        Command::new("kill")
            .args([&format!("-{signal}"), &me])
            .status()?;
        std::thread::sleep(Duration::from_secs(30));
        Ok(())
    });
}

/// Checks that `d` holds only `out.png` with its old content.
fn intact(d: &Path) -> Result<(), String> {
    let names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "scene.toml")
        .collect();
    if names != ["out.png"] {
        return Err(format!("left behind: {names:?}"));
    }
    match std::fs::read(d.join("out.png")).unwrap() == b"old" {
        true => Ok(()),
        false => Err("the old output was replaced".into()),
    }
}

fn during_the_write(signal: &str, code: i32) -> Result<(), String> {
    let d = dir(&format!("write-{signal}"));
    std::fs::write(d.join("out.png"), b"old").unwrap();
    let status = Command::new(std::env::current_exe().unwrap())
        .env(CHILD, format!("{signal}:{}", d.join("out.png").display()))
        .status()
        .unwrap();
    if status.code() != Some(code) {
        return Err(format!("exit status {status}, expected {code}"));
    }
    intact(&d)
}

fn during_the_render(signal: &str, code: i32) -> Result<(), String> {
    let d = dir(&format!("render-{signal}"));
    std::fs::write(d.join("out.png"), b"old").unwrap();
    // Hours of passes: the signal always lands in the render.
    let scene = "[render]\nwidth = 64\nheight = 48\nsamples = 10000000\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n[materials.m]\n[[lights]]\ncenter = [0, 5, 0]\nintensity = 10\n[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n";
    std::fs::write(d.join("scene.toml"), scene).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["render", "scene.toml", "-o", "out.png"])
        .current_dir(&d)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            return Err("still running 20 s after the signal".into());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if status.code() != Some(code) {
        return Err(format!("exit status {status}, expected {code}"));
    }
    intact(&d)
}
