//! Keyboard shortcuts (open, save, undo/redo, quit, camera views, wireframe, overlay,
//! normal maps)
//! and files dropped on the window.
//!
//! Changes the editor only through commands.

use std::path::PathBuf;

use egui::{Key, KeyboardShortcut, Modifiers};

use super::{CameraAction, MienApp};
use crate::editor::commands::Command;
use crate::editor::document::Slot;

impl MienApp {
    pub(super) fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        // First file → mesh (or session, or a photo for the Photo tool), a second one →
        // overlay.
        for (i, path) in dropped.into_iter().take(2).enumerate() {
            let slot = if i == 0 { Slot::Primary } else { Slot::Overlay };
            self.open_path(ctx, path, slot);
        }
    }

    pub(super) fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        let open = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
        let save_as = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
        let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let redo_y = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);
        let quit = KeyboardShortcut::new(Modifiers::COMMAND, Key::Q);
        if ctx.input_mut(|i| i.consume_shortcut(&quit)) {
            // The same clean exit as File › Quit and the window's close button.
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if ctx.input_mut(|i| i.consume_shortcut(&open)) {
            self.open_dialog(crate::ui::dialogs::DialogPurpose::Open(Slot::Primary));
        }
        let (do_save_as, do_save) = ctx.input_mut(|i| {
            let a = i.consume_shortcut(&save_as);
            let s = i.consume_shortcut(&save);
            (a, s)
        });
        if do_save_as {
            self.save_session_as();
        } else if do_save {
            self.save_session(ctx);
        }
        // The rest only when no text field has the keyboard (it has its own undo).
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let (do_redo, do_undo) = ctx.input_mut(|i| {
            let r = i.consume_shortcut(&redo) || i.consume_shortcut(&redo_y);
            let u = i.consume_shortcut(&undo);
            (r, u)
        });
        if do_redo {
            self.redo(ctx);
        } else if do_undo {
            self.undo(ctx);
        }

        let (f, one, three, w, o, n) = ctx.input(|i| {
            let plain = i.modifiers.is_none();
            (
                plain && i.key_pressed(Key::F),
                plain && i.key_pressed(Key::Num1),
                plain && i.key_pressed(Key::Num3),
                plain && i.key_pressed(Key::W),
                plain && i.key_pressed(Key::O),
                plain && i.key_pressed(Key::N),
            )
        });
        if f {
            self.camera_action(CameraAction::FrameAll);
        }
        if one {
            self.camera_action(CameraAction::Front);
        }
        if three {
            self.camera_action(CameraAction::Side);
        }
        if w {
            self.command(ctx, Command::ToggleWireframe);
        }
        if n {
            self.command(ctx, Command::ToggleNormalMap);
        }
        if o && (self.editor.document.overlay.is_some() || self.editor.showing_registration()) {
            self.command(ctx, Command::ToggleOverlay);
        }
    }
}
