//! File dialogs: the system's (rfd, through the desktop portal), and the window's own path
//! field for when the system cannot show one. Without a running xdg-desktop-portal (i3,
//! sway, minimal window managers, containers) rfd returns at once with nothing; the
//! previewer then says why and asks for the path itself, with the folder listed and Tab
//! completing the name, so opening and saving always work.

use egui::{Key, RichText};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What a dialog picks a path for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// A scene file, or a snapshot PNG whose settings to restore.
    Open,
    /// Where to save the image on display (PNG, EXR or PFM by extension).
    SaveAs,
}

impl Purpose {
    fn verb(self) -> &'static str {
        match self {
            Purpose::Open => "Open",
            Purpose::SaveAs => "Save",
        }
    }

    /// Whether the folder list shows a file of this name.
    fn lists(self, name: &str) -> bool {
        let ext = Path::new(name)
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let wanted: &[&str] = match self {
            Purpose::Open => &["toml", "png"],
            Purpose::SaveAs => &["png", "exr", "pfm"],
        };
        ext.is_some_and(|e| wanted.contains(&e.as_str()))
    }
}

/// A dialog answer quicker than this came from no dialog at all: no one cancels a file
/// dialog in a fifth of a second.
const NO_DIALOG_WITHIN: Duration = Duration::from_millis(200);

/// Asks the system's dialog; `Err` says why none could be shown, `Ok(None)` that the user
/// cancelled it.
pub fn system(purpose: Purpose, folder: &Path, name: &str) -> Result<Option<PathBuf>, String> {
    if std::env::var_os("DBUS_SESSION_BUS_ADDRESS").is_none() {
        return Err(
            "there is no D-Bus session bus, so no desktop portal to show the system's file dialog"
                .into(),
        );
    }
    let dialog = rfd::FileDialog::new().set_directory(folder);
    let start = Instant::now();
    let picked = match purpose {
        Purpose::Open => dialog
            .add_filter("penumbra scene", &["toml"])
            .add_filter("penumbra snapshot (restores its settings)", &["png"])
            .pick_file(),
        Purpose::SaveAs => dialog
            .set_file_name(name)
            .add_filter("PNG image", &["png"])
            .add_filter("OpenEXR (linear float)", &["exr"])
            .add_filter("PFM (linear float)", &["pfm"])
            .save_file(),
    };
    if picked.is_none() && start.elapsed() < NO_DIALOG_WITHIN {
        return Err(
            "the desktop portal (xdg-desktop-portal) showed no dialog; is one installed and running?"
                .into(),
        );
    }
    Ok(picked)
}

/// The window's own file dialog: a path field over a listing of its folder.
#[derive(Clone, Debug)]
pub struct PathDialog {
    purpose: Purpose,
    folder: PathBuf,
    /// What is typed: a name in `folder`, or a path (absolute, or relative to `folder`).
    typed: String,
    /// Why the system's dialog is not used.
    why: String,
    /// The folder's entries shown: (name, is a folder), folders first.
    entries: Vec<(String, bool)>,
    /// Why the folder cannot be listed, if it cannot.
    list_error: Option<String>,
}

/// What the user did with a [`PathDialog`] this frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Answer {
    /// Still choosing.
    Open,
    /// Closed without a choice.
    Cancelled,
    /// This path was chosen.
    Chosen(PathBuf),
}

impl PathDialog {
    /// A dialog for `purpose` in `folder`, `name` typed in already, saying `why` the system
    /// dialog is not shown.
    pub fn new(purpose: Purpose, folder: &Path, name: &str, why: &str) -> Self {
        let mut d = Self {
            purpose,
            folder: std::path::absolute(folder).unwrap_or_else(|_| folder.to_path_buf()),
            typed: name.to_string(),
            why: why.to_string(),
            entries: Vec::new(),
            list_error: None,
        };
        d.list();
        d
    }

    /// What it is for.
    pub fn purpose(&self) -> Purpose {
        self.purpose
    }

    /// The folder listed.
    pub fn folder(&self) -> &Path {
        &self.folder
    }

    /// The entries listed: (name, is a folder).
    pub fn entries(&self) -> &[(String, bool)] {
        &self.entries
    }

    fn list(&mut self) {
        let folder = if self.folder.as_os_str().is_empty() {
            Path::new(".")
        } else {
            &self.folder
        };
        let read = match std::fs::read_dir(folder) {
            Ok(r) => r,
            Err(e) => {
                self.entries.clear();
                self.list_error = Some(format!("{}: {e}", self.folder.display()));
                return;
            }
        };
        let mut entries: Vec<(String, bool)> = read
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let dir = e.path().is_dir();
                (!name.starts_with('.') && (dir || self.purpose.lists(&name)))
                    .then_some((name, dir))
            })
            .collect();
        entries.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        self.entries = entries;
        self.list_error = None;
    }

    fn enter(&mut self, folder: PathBuf) {
        self.folder = folder;
        self.typed.clear();
        self.list();
    }

    /// The path typed, resolved against the folder.
    fn target(&self) -> PathBuf {
        self.folder.join(self.typed.trim())
    }

    /// Takes what is typed: enters a folder, or chooses a file (an Open only one that
    /// exists).
    fn accept(&mut self) -> Answer {
        let target = self.target();
        if self.typed.trim().is_empty() {
            return Answer::Open;
        }
        if target.is_dir() {
            self.enter(target);
            return Answer::Open;
        }
        if self.purpose == Purpose::Open && !target.is_file() {
            self.list_error = Some(format!("{}: no such file", target.display()));
            return Answer::Open;
        }
        Answer::Chosen(target)
    }

    /// Completes what is typed to the longest name in the folder that every entry
    /// starting with it shares (Tab).
    pub fn complete(&mut self) {
        let typed = self.typed.clone();
        let matching: Vec<&String> = self
            .entries
            .iter()
            .map(|(n, _)| n)
            .filter(|n| n.starts_with(&typed))
            .collect();
        let Some(first) = matching.first() else {
            return;
        };
        let common = matching.iter().fold(first.as_str(), |acc, n| {
            let len = acc
                .char_indices()
                .zip(n.chars())
                .take_while(|((_, a), b)| a == b)
                .last()
                .map_or(0, |((i, a), _)| i + a.len_utf8());
            &acc[..len]
        });
        self.typed = common.to_string();
        if matching.len() == 1 && self.target().is_dir() {
            self.enter(self.target());
        }
    }

    /// Draws the dialog; Enter takes the path, Escape cancels.
    pub fn show(&mut self, ctx: &egui::Context) -> Answer {
        let mut answer = Answer::Open;
        let title = match self.purpose {
            Purpose::Open => "Open a scene or snapshot",
            Purpose::SaveAs => "Save the image as",
        };
        egui::Window::new(title)
            .collapsible(false)
            .resizable(true)
            .default_width(520.0)
            .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
            .show(ctx, |ui| {
                ui.label(RichText::new(format!("No system file dialog: {}.", self.why)).weak());
                ui.horizontal(|ui| {
                    if ui.button("Up a folder").clicked() {
                        let up = match self.folder.parent() {
                            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                            _ => self.folder.join(".."),
                        };
                        self.enter(up);
                    }
                    ui.label(self.folder.display().to_string());
                });
                egui::ScrollArea::vertical()
                    .max_height(240.0)
                    .show(ui, |ui| {
                        // What is typed narrows the list, unless nothing matches it (a new
                        // name to save under).
                        let typed = self.typed.clone();
                        let narrow = self.entries.iter().any(|(n, _)| n.starts_with(&typed));
                        let mut picked = None;
                        for (name, dir) in &self.entries {
                            if narrow && !name.starts_with(&typed) {
                                continue;
                            }
                            let label = if *dir {
                                format!("{name}/")
                            } else {
                                name.clone()
                            };
                            if ui.selectable_label(false, label).clicked() {
                                picked = Some((name.clone(), *dir));
                            }
                        }
                        match picked {
                            Some((name, true)) => self.enter(self.folder.join(name)),
                            Some((name, false)) => self.typed = name,
                            None => {}
                        }
                    });
                if let Some(e) = &self.list_error {
                    ui.colored_label(ui.visuals().error_fg_color, e);
                }
                let field = ui.add(
                    egui::TextEdit::singleline(&mut self.typed)
                        .desired_width(f32::INFINITY)
                        .hint_text("a file name, or a path; Tab completes")
                        .lock_focus(true),
                );
                let focused = field.has_focus();
                if !focused && ui.ctx().memory(|m| m.focused().is_none()) {
                    field.request_focus();
                }
                let (enter, escape, tab) = ui.input_mut(|i| {
                    (
                        i.consume_key(egui::Modifiers::NONE, Key::Enter),
                        i.consume_key(egui::Modifiers::NONE, Key::Escape),
                        focused && i.consume_key(egui::Modifiers::NONE, Key::Tab),
                    )
                });
                if tab {
                    self.complete();
                }
                ui.horizontal(|ui| {
                    if ui.button(self.purpose.verb()).clicked() || enter {
                        answer = self.accept();
                    }
                    if ui.button("Cancel").clicked() || escape {
                        answer = Answer::Cancelled;
                    }
                });
            });
        answer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(tag: &str) -> tempfile::TempDir {
        let prefix = format!("penumbra-dialog-{tag}-");
        let d = tempfile::Builder::new().prefix(&prefix).tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("scenes/stability")).unwrap();
        for f in [
            "scenes/demo.toml",
            "scenes/dof.toml",
            "scenes/notes.txt",
            "shot.png",
        ] {
            std::fs::write(d.path().join(f), "").unwrap();
        }
        d
    }

    #[test]
    fn the_listing_shows_folders_first_then_the_files_of_its_purpose() {
        let d = folder("list");
        let open = PathDialog::new(Purpose::Open, &d.path().join("scenes"), "", "test");
        let names: Vec<&str> = open.entries().iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["stability", "demo.toml", "dof.toml"],
            "no notes.txt"
        );
        let save = PathDialog::new(Purpose::SaveAs, d.path(), "", "test");
        let names: Vec<&str> = save.entries().iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["scenes", "shot.png"]);
    }

    #[test]
    fn tab_completes_the_shared_prefix_and_enters_a_lone_folder() {
        let d = folder("complete");
        let mut dlg = PathDialog::new(Purpose::Open, d.path(), "sc", "test");
        dlg.complete();
        assert_eq!(
            dlg.folder(),
            d.path().join("scenes"),
            "the only match, a folder, is entered"
        );
        dlg.typed = "d".into();
        dlg.complete();
        assert_eq!(dlg.typed, "d", "demo.toml and dof.toml share only `d`");
        dlg.typed = "de".into();
        dlg.complete();
        assert_eq!(dlg.typed, "demo.toml");
        assert_eq!(
            dlg.accept(),
            Answer::Chosen(d.path().join("scenes/demo.toml"))
        );
    }

    #[test]
    fn open_takes_only_an_existing_file_and_save_any_name() {
        let d = folder("accept");
        let mut open = PathDialog::new(Purpose::Open, d.path(), "missing.toml", "test");
        assert_eq!(open.accept(), Answer::Open);
        assert!(open
            .list_error
            .as_deref()
            .unwrap()
            .ends_with("missing.toml: no such file"));
        let mut save = PathDialog::new(Purpose::SaveAs, d.path(), "new.exr", "test");
        assert_eq!(save.accept(), Answer::Chosen(d.path().join("new.exr")));
        let mut into = PathDialog::new(Purpose::SaveAs, d.path(), "scenes", "test");
        assert_eq!(
            into.accept(),
            Answer::Open,
            "a folder is entered, not chosen"
        );
        assert_eq!(into.folder(), d.path().join("scenes"));
        let gone = PathDialog::new(Purpose::Open, &d.path().join("nowhere"), "", "test");
        assert!(gone.list_error.is_some(), "an unreadable folder says so");
    }
}
