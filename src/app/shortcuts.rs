//! The keyboard shortcuts: one table that both reads the keys and lists them in the help
//! window (F1), so the two cannot disagree.

use super::panels::Actions;
use egui::{Key, Modifiers};

/// What a shortcut does to the [`Actions`] of a frame.
type Set = fn(&mut Actions);

/// Every shortcut: modifiers, key, how the help names it, what it does, and whether it is a
/// plain key (which a text field with focus takes for itself).
const TABLE: [(Modifiers, Key, &str, &str, Set, bool); 12] = [
    (
        Modifiers::COMMAND,
        Key::O,
        "Ctrl+O",
        "open a scene or snapshot",
        |a| a.open = true,
        false,
    ),
    // The longer chord first: Ctrl+S must not also fire for Ctrl+Shift+S.
    (
        Modifiers::COMMAND.plus(Modifiers::SHIFT),
        Key::S,
        "Ctrl+Shift+S",
        "save the image as…",
        |a| a.save_as = true,
        false,
    ),
    (
        Modifiers::COMMAND,
        Key::S,
        "Ctrl+S",
        "save a snapshot beside the scene, no dialog",
        |a| a.save = true,
        false,
    ),
    (
        Modifiers::NONE,
        Key::Space,
        "Space",
        "pause or resume",
        |a| a.toggle_pause = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::R,
        "R",
        "restart the render",
        |a| a.restart = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::F,
        "F",
        "fit the image to the window",
        |a| a.fit = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::Num1,
        "1",
        "show image pixels 1:1",
        |a| a.actual_size = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::E,
        "E",
        "the error heat map, or the image",
        |a| a.error_map = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::B,
        "B",
        "start or end an A/B comparison",
        |a| a.compare = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::X,
        "X",
        "in a comparison, edit the other side",
        |a| a.switch_side = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::D,
        "D",
        "in a comparison, the difference of A and B, or the sides",
        |a| a.difference = true,
        true,
    ),
    (
        Modifiers::NONE,
        Key::F1,
        "F1",
        "show or hide these shortcuts",
        |a| a.help = true,
        false,
    ),
];

/// The shortcuts pressed this frame; plain keys only when no text field is `typing`.
pub fn read(ui: &mut egui::Ui, typing: bool) -> Actions {
    let mut actions = Actions::default();
    ui.input_mut(|i| {
        for (mods, key, _, _, set, plain) in TABLE {
            if !(plain && typing) && i.consume_key(mods, key) {
                set(&mut actions);
            }
        }
    });
    actions
}

/// The help window listing every shortcut and mouse action, while `open`.
pub fn help_window(ctx: &egui::Context, open: &mut bool) {
    egui::Window::new("Shortcuts")
        .open(open)
        .collapsible(false)
        .resizable(false)
        .show(ctx, |ui| {
            egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
                for (_, _, keys, what, _, _) in TABLE {
                    ui.label(keys);
                    ui.label(what);
                    ui.end_row();
                }
                for (how, what) in [
                    ("Escape", "close a dialog"),
                    ("Enter", "apply a typed value"),
                    ("wheel", "zoom around the cursor"),
                    ("drag", "pan"),
                    ("drag the divider", "move the line between A and B"),
                    ("click", "focus on the surface under the cursor"),
                    (
                        "double-click a slider",
                        "reset it to the scene file's value",
                    ),
                    (
                        "drop a file",
                        "open a scene; a snapshot restores its settings",
                    ),
                ] {
                    ui.label(how);
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shortcut_has_its_own_chord() {
        for (i, a) in TABLE.iter().enumerate() {
            for b in &TABLE[i + 1..] {
                assert!((a.0, a.1) != (b.0, b.1), "{} twice", a.2);
            }
        }
    }
}
