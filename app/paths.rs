//! Which folder trees a file may name other files in, for files people pass around (a
//! lesson naming its video, a scene naming its robot): the rule of docs/limits.md "Files a
//! lesson names", below the lesson and scene layers that apply it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

static ALLOW_OUTSIDE: AtomicBool = AtomicBool::new(false);

/// `--allow-outside`: lessons of this run may name files anywhere.
pub fn set_allow_outside(allow: bool) {
    ALLOW_OUTSIDE.store(allow, Ordering::Relaxed);
}

/// Whether `--allow-outside` was given.
pub fn allow_outside() -> bool {
    ALLOW_OUTSIDE.load(Ordering::Relaxed)
}

/// The folders of a project (`PROJECT/lessons/NAME/lesson.json`) that its lessons may name
/// files in, besides their own folder.
pub const PROJECT_FOLDERS: &[&str] = &[
    "lessons",
    "videos",
    "audio",
    "subtitles",
    "scenes",
    "robots",
    "skills",
];

/// The canonical form of a path; `None` when it does not exist.
pub fn canonical(path: &Path) -> Option<PathBuf> {
    path.canonicalize().ok()
}

/// Whether `file`, with every symbolic link on its way followed, lies in the tree of `root`
/// (also followed): the check a folder rule needs, since a path's text can stay inside a
/// folder while a link in it leads anywhere. A file that does not exist is inside (reading
/// it fails with its own error).
pub fn resolves_inside(file: &Path, root: &Path) -> bool {
    let Some(file) = canonical(file) else {
        // Not there at all is inside; a dangling or looping link, whose end cannot be
        // told, is not.
        return std::fs::symlink_metadata(file).is_err();
    };
    canonical(root).is_some_and(|root| file.starts_with(root))
}

/// The folder a file is in: its parent, or `.` for a bare file name.
pub fn folder_of(file: &Path) -> &Path {
    match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// [`folder_of`], canonical where it exists.
pub fn canonical_folder(file: &Path) -> PathBuf {
    let dir = folder_of(file);
    canonical(dir).unwrap_or_else(|| dir.to_path_buf())
}

/// sous's own assets folder, canonical: the bundled scenes and robots, always allowed.
pub fn assets_root() -> Option<PathBuf> {
    canonical(&crate::bundle::get().ok()?.assets)
}

/// How a lesson or a command names one of sous's bundled scenes: `sous:kitchen` is the
/// bundled `assets/scenes/kitchen.json`, wherever sous's assets are and wherever the lesson
/// was copied to.
pub const BUNDLED_SCENE_PREFIX: &str = "sous:";

/// The name of the bundled scene `reference` names (`sous:NAME`), if it is such a name.
pub fn bundled_scene_name(reference: &str) -> Option<&str> {
    reference.strip_prefix(BUNDLED_SCENE_PREFIX)
}

/// The names of the scenes sous ships (`assets/scenes/NAME.json`), sorted.
pub fn bundled_scene_names() -> Vec<String> {
    let Ok(bundle) = crate::bundle::get() else {
        return Vec::new();
    };
    let mut names: Vec<String> = std::fs::read_dir(bundle.assets.join("scenes"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let path = e.path();
            (path.extension()? == "json")
                .then(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()))?
        })
        .collect();
    names.sort();
    names
}

/// Why `sous:NAME` names no scene: what sous ships instead, for messages.
pub fn no_bundled_scene(name: &str) -> String {
    let shipped: Vec<String> = bundled_scene_names()
        .iter()
        .map(|n| format!("{BUNDLED_SCENE_PREFIX}{n}"))
        .collect();
    format!(
        "sous ships no scene '{name}' (it ships {})",
        if shipped.is_empty() {
            "none here".to_string()
        } else {
            shipped.join(", ")
        }
    )
}

/// The file of the bundled scene `name` (`assets/scenes/NAME.json`), when sous ships one.
pub fn bundled_scene(name: &str) -> Option<PathBuf> {
    let plain = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !plain {
        return None;
    }
    let file = crate::bundle::get()
        .ok()?
        .assets
        .join("scenes")
        .join(format!("{name}.json"));
    file.is_file().then_some(file)
}

/// A scene as a command line or a lesson names it: `sous:NAME` is the bundled scene NAME
/// (its file in sous's assets; a name sous does not ship stays as written, so that reading
/// it fails naming it), anything else a path.
pub fn scene_file(reference: &Path) -> PathBuf {
    reference
        .to_str()
        .and_then(bundled_scene_name)
        .and_then(bundled_scene)
        .unwrap_or_else(|| reference.to_path_buf())
}

/// The `sous:NAME` reference of `file` when it is one of sous's bundled scenes (the same
/// file, links followed), so a lesson can name it in a way that survives being copied.
pub fn bundled_reference(file: &Path) -> Option<String> {
    let file = canonical(file)?;
    let scenes = canonical(&crate::bundle::get().ok()?.assets.join("scenes"))?;
    if file.parent()? != scenes || file.extension()? != "json" {
        return None;
    }
    let name = file.file_stem()?.to_str()?;
    bundled_scene(name).map(|_| format!("{BUNDLED_SCENE_PREFIX}{name}"))
}

/// Where a lesson's file is, or would be once sous writes it (cues saved to a subtitles path
/// that does not exist yet): the canonical file, else its canonical folder and its name;
/// `None` when not even the folder exists (nothing can be read or written there).
pub fn placed(path: &Path) -> Option<PathBuf> {
    canonical(path).or_else(|| Some(canonical(folder_of(path))?.join(path.file_name()?)))
}

/// The trees a file that `owner` (a scene) names may lie in: the owner's folder, and for
/// `PROJECT/F/...` with F one of [`PROJECT_FOLDERS`], the project's folders; sous's assets.
pub fn owner_roots(owner: &Path) -> Vec<PathBuf> {
    let dir = canonical_folder(owner);
    let mut roots = vec![dir.clone()];
    if dir
        .file_name()
        .is_some_and(|n| PROJECT_FOLDERS.iter().any(|f| n == *f))
        && let Some(project) = dir.parent()
    {
        roots.extend(PROJECT_FOLDERS.iter().map(|f| project.join(f)));
    }
    roots.extend(assets_root());
    roots
}

/// `Some(where it is)` when `file`, named by `owner` (a scene naming its robot), lies
/// outside the trees `owner` may name files in, and `--allow-outside` is not given.
pub fn outside_of_file(owner: &Path, file: &Path) -> Option<PathBuf> {
    if allow_outside() {
        return None;
    }
    let path = placed(file)?;
    (!owner_roots(owner).iter().any(|r| path.starts_with(r))).then_some(path)
}

/// `path` relative to `base` when they share a root, else `path` itself.
pub fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let abs = |p: &Path| {
        std::path::absolute(p)
            .map(|p| normalise(&p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    let (path, base) = (abs(path), abs(base));
    let p: Vec<_> = path.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return path;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    out
}

/// Removes `.` and folds `..` without touching the file system.
fn normalise(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn a_link_is_inside_only_where_it_leads() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("library");
        std::fs::create_dir_all(root.join("demos")).unwrap();
        let secret = dir.path().join("secret");
        std::fs::write(&secret, "x").unwrap();
        std::fs::write(root.join("demos/own.csv"), "t,x").unwrap();
        std::os::unix::fs::symlink(&secret, root.join("demos/out.csv")).unwrap();
        std::os::unix::fs::symlink("own.csv", root.join("demos/in.csv")).unwrap();
        std::os::unix::fs::symlink("loop", root.join("demos/loop")).unwrap();
        assert!(resolves_inside(&root.join("demos/own.csv"), &root));
        assert!(resolves_inside(&root.join("demos/in.csv"), &root));
        assert!(!resolves_inside(&root.join("demos/out.csv"), &root));
        assert!(!resolves_inside(&root.join("demos/loop"), &root));
        // Not there: reading it gives its own error.
        assert!(resolves_inside(&root.join("demos/none.csv"), &root));
        // A folder that is a link out of the tree.
        std::os::unix::fs::symlink(dir.path(), root.join("up")).unwrap();
        assert!(!resolves_inside(&root.join("up/secret"), &root));
    }
}
