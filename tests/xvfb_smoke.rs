//! Smoke test of the real previewer window: `penumbra view demo --snapshot-after 3` opens
//! the window (under a private Xvfb server when there is no display), renders three passes,
//! saves through the Save button's code path and exits 0. Needs `Xvfb` on PATH where no
//! display is available (CI installs the `xvfb` package).
#![cfg(feature = "gui")]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A private X server, stopped on drop, with the reading end of the pipe it said it was
/// ready on: kept open, so the server never writes into a closed pipe.
struct Xvfb(
    Child,
    #[allow(dead_code)] BufReader<std::process::ChildStdout>,
);

impl Drop for Xvfb {
    fn drop(&mut self) {
        // SIGTERM, so the server removes its socket and lock file rather than leaving them.
        let pid = self.0.id().to_string();
        let terminated = Command::new("kill").args(["-TERM", &pid]).status();
        if !terminated.is_ok_and(|s| s.success()) {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// The tests take turns: one holds a reload to a second, which should not measure the
/// other window's rendering on a 2-core machine.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The display to use: the session's own, or a fresh Xvfb whose number it reports.
fn display() -> (String, Option<Xvfb>) {
    if let Ok(d) = std::env::var("DISPLAY") {
        if !d.is_empty() {
            return (d, None);
        }
    }
    let mut child = Command::new("Xvfb")
        // No reset when the last client leaves: xdotool's short connections before the
        // window's would otherwise make the server reset under the window connecting.
        .arg("-noreset")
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
    let mut ready = BufReader::new(child.stdout.take().unwrap());
    ready.read_line(&mut line).unwrap();
    (format!(":{}", line.trim()), Some(Xvfb(child, ready)))
}

#[test]
fn previewer_window_renders_and_saves_a_snapshot() {
    let _turn = one_at_a_time();
    let (display, _server) = display();
    let scratch = tempfile::Builder::new()
        .prefix("penumbra-smoke-")
        .tempdir()
        .unwrap();
    let out = scratch.path().join("snapshot.png");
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
        // The recent-files list goes here, not into the user's home.
        .env("XDG_STATE_HOME", scratch.path())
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

/// The previewer's stderr lines, read on a thread of their own.
fn lines_of(child: &mut Child) -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}

/// Waits up to `limit` for a line containing `want`.
fn expect_line(rx: &std::sync::mpsc::Receiver<String>, want: &str, limit: Duration) -> Duration {
    let start = Instant::now();
    loop {
        let left = limit.saturating_sub(start.elapsed());
        match rx.recv_timeout(left) {
            Ok(line) if line.contains(want) => return start.elapsed(),
            Ok(_) => {}
            Err(_) => panic!("no `{want}` from the previewer within {limit:?}"),
        }
    }
}

fn xdotool(args: &[&str], display: &str) -> String {
    let out = Command::new("xdotool")
        .args(args)
        .env("DISPLAY", display)
        .output()
        .expect("xdotool drives the real window: install the xdotool package to run this test");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Waits up to 5 s for `path` to appear, else fails saying `what`.
fn wait_for_file(path: &std::path::Path, what: &str) {
    let start = Instant::now();
    while !path.is_file() {
        assert!(start.elapsed() < Duration::from_secs(5), "{what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The previewer that a test started, killed on drop.
struct Window(Child);

impl Drop for Window {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn the_real_window_watches_a_broken_scene_saves_reloads_while_idle_and_opens_without_a_portal() {
    // Under Xvfb with no desktop portal and no window manager, driven by xdotool.
    let scene = "[render]\nwidth = 64\nheight = 48\nsamples = 4\n[camera]\neye = [0, 1, 5]\n\
                 look_at = [0, 1, 0]\n[materials.m]\n[[lights]]\ncenter = [0, 5, 0]\n\
                 intensity = 60\n[[spheres]]\ncenter = [0, 1, 0]\nradius = 1\nmaterial = \"m\"\n";
    let _turn = one_at_a_time();
    let (display, _server) = display();
    let scratch = tempfile::Builder::new()
        .prefix("penumbra-window-")
        .tempdir()
        .unwrap();
    let dir = scratch.path();
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene.replace("radius = 1", "radius = -1")).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["view", "scene.toml"])
        .current_dir(dir)
        .env("DISPLAY", &display)
        .env("PENUMBRA_TIMING", "1")
        // The recent-files list goes here, not into the user's home.
        .env("XDG_STATE_HOME", dir)
        .env_remove("WAYLAND_DISPLAY")
        // No session bus, so no desktop portal: the window's own dialogs.
        .env_remove("DBUS_SESSION_BUS_ADDRESS")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rx = lines_of(&mut child);
    let mut window = Window(child);
    // The broken scene shows its error; once the window is up, fix the file.
    let start = Instant::now();
    while xdotool(&["search", "--name", "penumbra"], &display)
        .trim()
        .is_empty()
    {
        if let Some(status) = window.0.try_wait().unwrap() {
            let said: Vec<String> = rx.try_iter().collect();
            panic!(
                "the previewer exited ({status}) on {display}: {}",
                said.join("\n")
            );
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no window within 60 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    std::fs::write(&path, scene).unwrap();
    expect_line(&rx, "generation 1: first image", Duration::from_secs(5));
    // Ctrl+S saves without a dialog.
    // The new title reaches the X server a frame or two after the first image.
    let start = Instant::now();
    let id = loop {
        let found = xdotool(&["search", "--name", "^scene.toml"], &display);
        if let Some(id) = found.lines().next() {
            break id.to_string();
        }
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the title does not name the scene"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    xdotool(&["windowfocus", "--sync", &id], &display);
    xdotool(&["key", "ctrl+s"], &display);
    wait_for_file(
        &dir.join("snapshots/scene-0001.png"),
        "Ctrl+S saved nothing",
    );
    // Idle: rendering done, no input. An edit reloads within a second.
    std::thread::sleep(Duration::from_millis(1500));
    while rx.try_recv().is_ok() {}
    std::fs::write(&path, scene.replace("intensity = 60", "intensity = 61")).unwrap();
    let took = expect_line(&rx, "generation 2: first image", Duration::from_secs(1));
    eprintln!("idle reload: first image {took:?} after the edit");
    // Save as… and Open… fall back to the window's own path field.
    std::thread::sleep(Duration::from_millis(500));
    xdotool(&["key", "ctrl+shift+s"], &display);
    std::thread::sleep(Duration::from_millis(300));
    xdotool(&["key", "Return"], &display);
    wait_for_file(&dir.join("scene-4spp.png"), "Save as… saved nothing");
    std::fs::write(
        dir.join("other.toml"),
        scene.replace("samples = 4", "samples = 2"),
    )
    .unwrap();
    xdotool(&["key", "ctrl+o"], &display);
    std::thread::sleep(Duration::from_millis(300));
    xdotool(&["type", "other.toml"], &display);
    xdotool(&["key", "Return"], &display);
    expect_line(&rx, "generation 3: first image", Duration::from_secs(5));
    let recent = std::fs::read_to_string(dir.join("penumbra/recent")).unwrap();
    assert!(
        recent.starts_with(&format!("{}\n", dir.join("other.toml").display())),
        "{recent}"
    );
}
