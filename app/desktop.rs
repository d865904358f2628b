//! sous on the desktop: its icon, a `.desktop` entry (the applications menu), and a MIME
//! type for lesson files (`lesson.json`) that the studio opens, following the freedesktop.org
//! Desktop Entry and Shared MIME-info specifications.

use std::path::{Path, PathBuf};

use crate::fsutil::{self, AtomicOptions, FileError};

/// The icon, as a scalable SVG and a 256 px PNG (also the window's icon).
pub const ICON_SVG: &[u8] = include_bytes!("../assets/icons/sous.svg");
pub const ICON_PNG: &[u8] = include_bytes!("../assets/icons/sous-256.png");

/// The MIME type of lesson files.
pub const LESSON_MIME: &str = "application/x-sous-lesson";

/// The Shared MIME-info description of lesson files.
pub const MIME_XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<mime-info xmlns="http://www.freedesktop.org/standards/shared-mime-info">
  <mime-type type="application/x-sous-lesson">
    <comment>sous lesson</comment>
    <sub-class-of type="application/json"/>
    <generic-icon name="sous"/>
    <glob pattern="lesson.json" weight="60"/>
  </mime-type>
</mime-info>
"#;

/// The window's icon.
pub fn window_icon() -> Option<egui::IconData> {
    let img = image::load_from_memory_with_format(ICON_PNG, image::ImageFormat::Png)
        .ok()?
        .into_rgba8();
    Some(egui::IconData {
        width: img.width(),
        height: img.height(),
        rgba: img.into_raw(),
    })
}

/// The `.desktop` entry that starts `exe` (the studio), on a lesson file when given one.
pub fn desktop_entry(exe: &Path) -> String {
    format!(
        "[Desktop Entry]
Type=Application
Version=1.4
Name=sous
GenericName=Robot teaching studio
Comment=Turn cooking instruction videos into robot action sequences
Exec={} studio %f
TryExec={}
Icon=sous
Terminal=false
Categories=Education;Robotics;
Keywords=robot;cooking;lesson;video;EPIC-KITCHENS;
MimeType={LESSON_MIME};
StartupWMClass=sous
",
        exec_argument(&exe.display().to_string()),
        escape_value(&exe.display().to_string()),
    )
}

/// A value of a desktop entry key: backslashes and control characters escaped.
fn escape_value(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('\n', "\\n")
        .replace('\t', "\\t")
        .replace('\r', "\\r")
}

/// One argument of `Exec`: quoted when it holds a reserved character, with `"`, `` ` ``, `$`
/// and `\` escaped inside the quotes, `%` doubled; then escaped as a string value.
fn exec_argument(arg: &str) -> String {
    let arg = arg.replace('%', "%%");
    let reserved = |c: char| " \t\n\"'\\><~|&;$*?#()`".contains(c);
    let quoted = if arg.chars().any(reserved) {
        let mut q = String::from("\"");
        for c in arg.chars() {
            if matches!(c, '"' | '`' | '$' | '\\') {
                q.push('\\');
            }
            q.push(c);
        }
        q.push('"');
        q
    } else {
        arg
    };
    escape_value(&quoted)
}

/// The files [`install`] writes under a data folder (`$XDG_DATA_HOME`, `~/.local/share`).
pub fn installed_files(data_home: &Path) -> [PathBuf; 4] {
    [
        data_home.join("applications/sous.desktop"),
        data_home.join("icons/hicolor/scalable/apps/sous.svg"),
        data_home.join("icons/hicolor/256x256/apps/sous.png"),
        data_home.join("mime/packages/sous.xml"),
    ]
}

/// What [`install`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Installed {
    pub files: Vec<PathBuf>,
    /// The desktop's caches brought up to date (`update-mime-database`, ...), where present.
    pub refreshed: Vec<String>,
}

/// Writes the desktop entry (starting `exe`), the icons and the lesson MIME type under
/// `data_home`, then refreshes the desktop's caches with the tools that are installed.
pub fn install(data_home: &Path, exe: &Path) -> Result<Installed, FileError> {
    let [entry, svg, png, mime] = installed_files(data_home);
    let text = desktop_entry(exe);
    let contents: [(&PathBuf, &[u8]); 4] = [
        (&entry, text.as_bytes()),
        (&svg, ICON_SVG),
        (&png, ICON_PNG),
        (&mime, MIME_XML.as_bytes()),
    ];
    let mut files = Vec::new();
    for (path, bytes) in contents {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| FileError::new(parent, "cannot create the folder", e))?;
        }
        fsutil::write_atomic(path, bytes, AtomicOptions::default())?;
        files.push(path.clone());
    }
    Ok(Installed {
        files,
        refreshed: refresh(data_home),
    })
}

/// Removes what [`install`] wrote; returns the files that were there.
pub fn uninstall(data_home: &Path) -> Result<Installed, FileError> {
    let mut files = Vec::new();
    for path in installed_files(data_home) {
        match std::fs::remove_file(&path) {
            Ok(()) => files.push(path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(FileError::new(&path, "cannot remove", e)),
        }
    }
    Ok(Installed {
        files,
        refreshed: refresh(data_home),
    })
}

/// Runs the cache tools of the MIME database, the applications menu and the icon theme on
/// `data_home`, quietly, each only when it is installed.
fn refresh(data_home: &Path) -> Vec<String> {
    let runs: [(&str, Vec<PathBuf>); 3] = [
        ("update-mime-database", vec![data_home.join("mime")]),
        (
            "update-desktop-database",
            vec![data_home.join("applications")],
        ),
        (
            "gtk-update-icon-cache",
            vec!["-q".into(), "-t".into(), data_home.join("icons/hicolor")],
        ),
    ];
    runs.into_iter()
        .filter_map(|(tool, args)| {
            let status = std::process::Command::new(tool)
                .args(&args)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .status()
                .ok()?;
            status.success().then(|| tool.to_string())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exec_quotes_paths_as_the_desktop_entry_specification_says() {
        assert_eq!(exec_argument("/usr/bin/sous"), "/usr/bin/sous");
        assert_eq!(
            exec_argument("/home/a b/sous"),
            "\"/home/a b/sous\"",
            "spaces are quoted"
        );
        // `$` escaped inside the quotes, then the backslash escaped as a string value.
        assert_eq!(exec_argument("/x/$y"), "\"/x/\\\\$y\"");
        assert_eq!(exec_argument("/x/100%"), "/x/100%%");
    }

    #[test]
    fn the_window_icon_decodes() {
        let icon = window_icon().unwrap();
        assert_eq!((icon.width, icon.height), (256, 256));
        assert_eq!(icon.rgba.len(), 256 * 256 * 4);
    }
}
