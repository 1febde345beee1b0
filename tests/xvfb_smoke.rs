//! Smoke test of the real previewer window: `penumbra view demo --snapshot-after 3` opens
//! the window (under a private Xvfb server when there is no display), renders three passes,
//! saves through the Save button's code path and exits 0. Needs `Xvfb` on PATH where no
//! display is available (CI installs the `xvfb` package).
#![cfg(feature = "gui")]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A private X server, killed on drop.
struct Xvfb(Child);

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The display to use: the session's own, or a fresh Xvfb whose number it reports.
fn display() -> (String, Option<Xvfb>) {
    if let Ok(d) = std::env::var("DISPLAY") {
        if !d.is_empty() {
            return (d, None);
        }
    }
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1280x800x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("no DISPLAY and no Xvfb on PATH: install the xvfb package to run this test");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    (format!(":{}", line.trim()), Some(Xvfb(child)))
}

#[test]
fn previewer_window_renders_and_saves_a_snapshot() {
    let (display, _server) = display();
    let out = std::env::temp_dir().join(format!("penumbra-smoke-{}.png", std::process::id()));
    let _ = std::fs::remove_file(&out);
    let mut child = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args([
            "view",
            "scenes/demo.toml",
            "--snapshot-after",
            "3",
            "--snapshot",
        ])
        .arg(&out)
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("the previewer did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "previewer exited with {status}");
    let img = image::open(&out).expect("snapshot written").into_rgb8();
    assert_eq!(img.dimensions(), (640, 480), "the demo's full resolution");
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| p.0.iter().map(|&c| c as f64).sum::<f64>() / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64;
    assert!(
        mean > 20.0 && var.sqrt() > 10.0,
        "blank snapshot: mean {mean}, sd {}",
        var.sqrt()
    );
    let meta = penumbra::output::read_settings(&out).expect("the snapshot carries its settings");
    assert_eq!(meta.samples, 9, "the demo's target");
}
