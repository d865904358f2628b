//! What sous ships beside its code, and where it finds it: the sample lessons, scenes, robots,
//! skills and vocabularies (`assets/`) and the bundled model (`models/default`).
//!
//! Both folders are compiled into the binary, so an installed `sous` (`cargo install`,
//! `scripts/install`) works from anywhere, after its checkout is gone. They are looked up in
//! this order:
//!
//! 1. `SOUS_ASSETS=DIR`: DIR is an assets folder; the model is `DIR/../models/default`.
//! 2. The source checkout the binary was built in, while it is there (`target/*/sous`).
//! 3. An install prefix: `PREFIX/share/sous/` beside `PREFIX/bin/sous`.
//! 4. The copy inside the binary, unpacked once into sous's data folder
//!    (`$XDG_DATA_HOME/sous/bundle-VERSION-HASH`, usually `~/.local/share/sous/...`); a new
//!    build with other contents unpacks beside it, so lessons edited there are never
//!    overwritten.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use include_dir::{Dir, include_dir};

/// The environment variable naming an assets folder to use instead of the bundled one.
pub const ASSETS_ENV: &str = "SOUS_ASSETS";

static ASSETS: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/assets");
static MODEL: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/models/default");

/// Marks a completely unpacked bundle folder.
const COMPLETE: &str = ".complete";

/// Where a bundle was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Origin {
    /// `SOUS_ASSETS`.
    Environment,
    /// The source checkout the binary was built in.
    Checkout,
    /// `PREFIX/share/sous` beside `PREFIX/bin/sous`.
    Installed,
    /// The copy compiled into the binary, unpacked into the data folder.
    Unpacked,
}

/// The folders sous ships: `assets` and the bundled model.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Bundle {
    pub assets: PathBuf,
    pub model: PathBuf,
    pub origin: Origin,
}

impl Bundle {
    /// The lesson `sous` opens without arguments.
    pub fn sample_lesson(&self) -> PathBuf {
        self.assets.join("lessons/cereal")
    }

    /// The kitchen the sample lessons and the benchmarks use.
    pub fn kitchen(&self) -> PathBuf {
        self.assets.join("scenes/kitchen.json")
    }

    /// The bundled model, when its folder holds one.
    pub fn model(&self) -> Option<&Path> {
        self.model
            .join("config.json")
            .is_file()
            .then_some(self.model.as_path())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("{ASSETS_ENV}={}: not a folder", .0.display())]
    NotAFolder(PathBuf),
    #[error("cannot unpack sous's bundled lessons and model into {}: {source}", .dir.display())]
    Unpack {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("no --model given and no bundled model at {}", .0.display())]
    NoModel(PathBuf),
}

/// The model to use: the one asked for, else the bundled model.
pub fn model_or_bundled(model: Option<PathBuf>) -> Result<PathBuf, BundleError> {
    if let Some(dir) = model {
        return Ok(dir);
    }
    let b = get().map_err(BundleError::again)?;
    b.model()
        .map(Path::to_path_buf)
        .ok_or_else(|| BundleError::NoModel(b.model.clone()))
}

/// The bundled model, when there is one.
pub fn bundled_model() -> Option<PathBuf> {
    get().ok()?.model().map(Path::to_path_buf)
}

/// Where fine-tuned models go by default: `models/` in sous's data folder.
pub fn default_models_dir() -> Option<PathBuf> {
    data_dir().map(|d| d.join("models"))
}

impl BundleError {
    /// An owned copy of the error [`get`] keeps for the whole process.
    pub fn again(e: &BundleError) -> BundleError {
        match e {
            BundleError::NotAFolder(p) => BundleError::NotAFolder(p.clone()),
            BundleError::Unpack { dir, source } => BundleError::Unpack {
                dir: dir.clone(),
                source: std::io::Error::new(source.kind(), source.to_string()),
            },
            BundleError::NoModel(p) => BundleError::NoModel(p.clone()),
        }
    }
}

/// The bundle of this process, found (or unpacked) on first use.
pub fn get() -> Result<&'static Bundle, &'static BundleError> {
    static BUNDLE: OnceLock<Result<Bundle, BundleError>> = OnceLock::new();
    BUNDLE
        .get_or_init(|| {
            locate(
                std::env::var_os(ASSETS_ENV).map(PathBuf::from),
                std::env::current_exe().ok(),
                data_dir(),
            )
        })
        .as_ref()
}

/// sous's data folder (`$XDG_DATA_HOME/sous`, `~/.local/share/sous`).
pub fn data_dir() -> Option<PathBuf> {
    directories::ProjectDirs::from("", "", "sous").map(|d| d.data_dir().to_path_buf())
}

/// Finds the bundle: `env` (an assets folder), the checkout or install prefix of `exe`, else
/// the embedded copy unpacked under `data` (or the temporary folder when there is none).
pub fn locate(
    env: Option<PathBuf>,
    exe: Option<PathBuf>,
    data: Option<PathBuf>,
) -> Result<Bundle, BundleError> {
    if let Some(assets) = env {
        if !assets.is_dir() {
            return Err(BundleError::NotAFolder(assets));
        }
        let model = assets
            .parent()
            .unwrap_or(Path::new(".."))
            .join("models/default");
        return Ok(Bundle {
            assets,
            model,
            origin: Origin::Environment,
        });
    }
    if let Some(exe) = exe.as_deref() {
        // target/<profile>/sous, target/<profile>/deps/<test>, target/<triple>/<profile>/sous.
        if let Some(root) = exe
            .ancestors()
            .skip(2)
            .take(4)
            .find(|dir| dir.join("Cargo.toml").is_file() && dir.join("assets/lessons").is_dir())
        {
            return Ok(in_folder(root, Origin::Checkout));
        }
        if let Some(share) = exe
            .parent()
            .and_then(Path::parent)
            .map(|prefix| prefix.join("share/sous"))
            && share.join("assets/lessons").is_dir()
        {
            return Ok(in_folder(&share, Origin::Installed));
        }
    }
    let parent = data.unwrap_or_else(|| std::env::temp_dir().join("sous"));
    unpack(&parent)
}

fn in_folder(root: &Path, origin: Origin) -> Bundle {
    Bundle {
        assets: root.join("assets"),
        model: root.join("models/default"),
        origin,
    }
}

/// A name for this build's embedded contents: the version and a hash of every file.
fn bundle_name() -> String {
    fn files<'a>(dir: &'a Dir<'a>, out: &mut Vec<&'a include_dir::File<'a>>) {
        for entry in dir.entries() {
            match entry {
                include_dir::DirEntry::Dir(d) => files(d, out),
                include_dir::DirEntry::File(f) => out.push(f),
            }
        }
    }
    let mut all = Vec::new();
    files(&ASSETS, &mut all);
    files(&MODEL, &mut all);
    let mut h = std::hash::DefaultHasher::new();
    for f in all {
        f.path().hash(&mut h);
        f.contents().hash(&mut h);
    }
    format!("bundle-{}-{:016x}", env!("CARGO_PKG_VERSION"), h.finish())
}

/// Unpacks the embedded folders into `parent/bundle-VERSION-HASH` unless they are there.
fn unpack(parent: &Path) -> Result<Bundle, BundleError> {
    let dir = parent.join(bundle_name());
    let bundle = in_folder(&dir, Origin::Unpacked);
    if dir.join(COMPLETE).is_file() {
        return Ok(bundle);
    }
    let err = |source| BundleError::Unpack {
        dir: dir.clone(),
        source,
    };
    std::fs::create_dir_all(parent).map_err(err)?;
    // Unpacked into a temporary folder beside it, then renamed: a bundle folder is whole.
    let tmp = tempfile::Builder::new()
        .prefix(".bundle-")
        .tempdir_in(parent)
        .map_err(err)?;
    for (embedded, to) in [(&ASSETS, "assets"), (&MODEL, "models/default")] {
        let to = tmp.path().join(to);
        std::fs::create_dir_all(&to).map_err(err)?;
        embedded.extract(&to).map_err(err)?;
    }
    std::fs::write(tmp.path().join(COMPLETE), env!("CARGO_PKG_VERSION")).map_err(err)?;
    let tmp = tmp.keep();
    if let Err(e) = std::fs::rename(&tmp, &dir) {
        let _ = std::fs::remove_dir_all(&tmp);
        // Another sous unpacked the same bundle first.
        if !dir.join(COMPLETE).is_file() {
            return Err(err(e));
        }
    }
    tracing::info!(
        "unpacked the bundled lessons and model into {}",
        dir.display()
    );
    Ok(bundle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_copy_unpacks_once_whole_and_holds_the_sample_lessons_and_the_model() {
        let data = tempfile::tempdir().unwrap();
        let elsewhere = tempfile::tempdir().unwrap();
        let exe = elsewhere.path().join("bin/sous");
        let b = locate(None, Some(exe.clone()), Some(data.path().to_path_buf())).unwrap();
        assert_eq!(b.origin, Origin::Unpacked);
        assert!(b.sample_lesson().join("lesson.json").is_file());
        assert!(b.sample_lesson().join("cereal.mp4").is_file());
        assert!(b.kitchen().is_file());
        assert!(b.model().unwrap().join("model.safetensors").is_file());
        // Identical to the source tree's files.
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        for rel in [
            "assets/lessons/cereal/lesson.json",
            "assets/vocab/epic100/EPIC_100_noun_classes.csv",
        ] {
            assert_eq!(
                std::fs::read(b.assets.parent().unwrap().join(rel)).unwrap(),
                std::fs::read(root.join(rel)).unwrap(),
                "{rel}"
            );
        }
        assert_eq!(
            std::fs::read(b.model.join("model.safetensors")).unwrap(),
            std::fs::read(root.join("models/default/model.safetensors")).unwrap()
        );
        // A second start finds it and leaves an edited lesson alone.
        let lesson = b.sample_lesson().join("lesson.json");
        std::fs::write(&lesson, "edited").unwrap();
        let again = locate(None, Some(exe), Some(data.path().to_path_buf())).unwrap();
        assert_eq!(again, b);
        assert_eq!(std::fs::read_to_string(&lesson).unwrap(), "edited");
        // Nothing but the bundle folder is left in the data folder.
        let names: Vec<_> = std::fs::read_dir(data.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn the_environment_the_checkout_and_an_install_prefix_come_first() {
        let dir = tempfile::tempdir().unwrap();
        let none = Some(dir.path().join("data"));
        // SOUS_ASSETS.
        let assets = dir.path().join("mine/assets");
        std::fs::create_dir_all(&assets).unwrap();
        let b = locate(Some(assets.clone()), None, none.clone()).unwrap();
        assert_eq!(b.origin, Origin::Environment);
        assert_eq!(b.model, dir.path().join("mine/models/default"));
        let missing = dir.path().join("nope");
        let e = locate(Some(missing), None, none.clone()).unwrap_err();
        assert!(e.to_string().contains("SOUS_ASSETS="), "{e}");
        // A checkout: target/release/sous.
        let checkout = dir.path().join("src");
        std::fs::create_dir_all(checkout.join("assets/lessons")).unwrap();
        std::fs::write(checkout.join("Cargo.toml"), "").unwrap();
        let exe = checkout.join("target/release/sous");
        let b = locate(None, Some(exe), none.clone()).unwrap();
        assert_eq!(b.origin, Origin::Checkout);
        assert_eq!(b.assets, checkout.join("assets"));
        // An install prefix: PREFIX/bin/sous and PREFIX/share/sous.
        let prefix = dir.path().join("usr");
        std::fs::create_dir_all(prefix.join("share/sous/assets/lessons")).unwrap();
        let b = locate(None, Some(prefix.join("bin/sous")), none.clone()).unwrap();
        assert_eq!(b.origin, Origin::Installed);
        assert_eq!(b.model, prefix.join("share/sous/models/default"));
        assert!(!dir.path().join("data").exists());
    }

    #[test]
    fn an_unwritable_data_folder_is_an_error_that_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("file");
        std::fs::write(&file, "").unwrap();
        let e = locate(None, None, Some(file.join("sous"))).unwrap_err();
        assert!(
            e.to_string()
                .contains(&file.join("sous").display().to_string()),
            "{e}"
        );
    }
}
