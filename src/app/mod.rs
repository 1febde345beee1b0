//! The interactive previewer: an eframe window showing the image converge while the core's
//! progressive [`crate::driver`] renders pass after pass.
//!
//! - [`state`]: the previewer's state and what it does with it (open, reload, restart,
//!   save), independent of how it is drawn;
//! - [`panels`]: the side panel of controls and the status line;
//! - [`view`]: the image view (fit, 1:1, zoom, pan);
//! - [`dialogs`]: the system's file dialogs, and the window's own when none can be shown;
//! - [`shortcuts`]: the keyboard shortcuts, read and listed from one table;
//! - [`chart`]: the live chart of error against time.

pub mod chart;
pub mod dialogs;
pub mod panels;
pub mod shortcuts;
pub mod state;
pub mod view;

pub use state::{Previewer, SnapshotPlan};

use std::path::PathBuf;
use std::process::ExitCode;

/// Opens the previewer window on `scene` (or an empty window) and runs until it closes.
/// With a `snapshot` plan it saves the image after that many passes and closes itself.
pub fn run(scene: Option<PathBuf>, snapshot: Option<SnapshotPlan>, threads: usize) -> ExitCode {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("penumbra")
            .with_inner_size([1180.0, 720.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
    let exit = std::sync::Arc::new(std::sync::atomic::AtomicU8::new(0));
    let app_exit = exit.clone();
    let result = eframe::run_native(
        "penumbra",
        options,
        Box::new(move |cc| {
            let mut app = Previewer::new(threads, snapshot, app_exit);
            app.attach(&cc.egui_ctx);
            if let Some(file) = recent_files() {
                app.remember_recent_in(&file);
            }
            if let Some(path) = scene {
                app.open_any(&path);
            }
            Ok(Box::new(app))
        }),
    );
    match result {
        Ok(()) => ExitCode::from(exit.load(std::sync::atomic::Ordering::SeqCst)),
        Err(e) => {
            eprintln!("error: cannot open the previewer window: {e}");
            ExitCode::from(1)
        }
    }
}

/// Where the recent files are kept: `$XDG_STATE_HOME/penumbra/recent` (by default
/// `~/.local/state/penumbra/recent`).
fn recent_files() -> Option<PathBuf> {
    let state = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))?;
    Some(state.join("penumbra").join("recent"))
}
