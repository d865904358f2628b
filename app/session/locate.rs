//! Scene > "Locate objects from a photo": the lesson's scene with its tagged objects moved to
//! where a photo of the workbench shows them, written beside the lesson and made the
//! lesson's scene in one undoable edit; what the photo showed, for the studio to draw.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::Session;
use crate::tags::{CameraModel, Located};

/// What the last photo showed: the photo (for drawing), and what `tags::locate` made of it.
#[derive(Debug, Clone)]
pub struct LocatedPhoto {
    pub photo: PathBuf,
    pub image: image::RgbaImage,
    pub report: Located,
    /// The scene file written.
    pub scene: PathBuf,
    /// Counts the photos located (the UI makes its texture again on a change).
    pub generation: u64,
}

/// The camera a photo was taken with: `PHOTO.camera.json` beside it (`photo.png` ->
/// `photo.camera.json`), else `camera.json` in its folder.
pub fn camera_file(photo: &Path) -> Option<PathBuf> {
    let own = photo.with_extension("camera.json");
    let shared = crate::paths::folder_of(photo).join("camera.json");
    [own, shared].into_iter().find(|p| p.is_file())
}

/// Where the located scene of `photo` is written: beside the lesson, `PHOTO.scene.json`.
pub fn located_scene_path(lesson: &Path, photo: &Path) -> PathBuf {
    let stem = photo
        .file_stem()
        .map_or_else(|| "photo".into(), |s| s.to_string_lossy().into_owned());
    crate::paths::folder_of(lesson).join(format!("{stem}.scene.json"))
}

impl Session {
    /// Locates the scene's tagged objects in `photo`; each failure a message, nothing changed.
    pub fn locate_objects(&mut self, photo: &Path) {
        match self.try_locate(photo) {
            Ok(()) => {}
            Err(message) => self.notices.error(message),
        }
    }

    fn try_locate(&mut self, photo: &Path) -> Result<(), String> {
        let workbench = self.workbench.clone().ok_or_else(|| {
            "no scene to locate objects in: the lesson names no scene that loads".to_string()
        })?;
        let camera_path = camera_file(photo).ok_or_else(|| {
            format!(
                "{}: no camera beside the photo: write its intrinsics (sous.camera/1) to {} or \
                 camera.json in its folder (`sous render --camera-out` writes one)",
                photo.display(),
                photo.with_extension("camera.json").display()
            )
        })?;
        let camera = CameraModel::load(&camera_path).map_err(|e| e.to_string())?;
        let picture = crate::tags::load_image(photo).map_err(|e| e.to_string())?;
        let gray = picture.to_luma8();
        let found = crate::tags::locate(
            &workbench.scene,
            &workbench.scene_path,
            &gray,
            photo,
            &camera,
        )
        .map_err(|e| e.to_string())?;
        let lesson_path = self.doc.path().to_path_buf();
        let out = located_scene_path(&lesson_path, photo);
        found
            .scene
            .rebased(&workbench.scene_path, &out)
            .save(&out)
            .map_err(|e| e.to_string())?;
        let rel = crate::paths::relative_to(&out, crate::paths::folder_of(&lesson_path))
            .to_string_lossy()
            .replace('\\', "/");
        self.edit("locate objects", |l| l.scene = Some(rel));
        self.attach_workbench();
        let summary = format!(
            "{} objects located from {}",
            found.objects.len(),
            photo
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        );
        if found.not_seen.is_empty() {
            self.notices.info(summary);
        } else {
            self.notices.warn(format!(
                "{summary}; not seen (left where they were): {}",
                found.not_seen.join(", ")
            ));
        }
        for w in &found.warnings {
            self.notices.warn(w.clone());
        }
        let image = picture.into_rgba8();
        let generation = self.located.as_ref().map_or(1, |l| l.generation + 1);
        self.located = Some(Arc::new(LocatedPhoto {
            photo: photo.to_path_buf(),
            image,
            report: found,
            scene: out,
            generation,
        }));
        Ok(())
    }
}
