//! `sous desktop`: the applications menu entry, the icon and the lesson file type.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

use super::print_json;
use crate::desktop::{self, Installed};

#[derive(Debug, Subcommand)]
pub enum DesktopCommand {
    /// Add sous to the applications menu and make it the opener of lesson.json files: a
    /// .desktop entry, the icon and the lesson MIME type (application/x-sous-lesson).
    #[command(after_help = "Examples:\n  sous desktop install\n  \
sous desktop install --data-home /usr/local/share --exe /usr/local/bin/sous")]
    Install {
        /// The data folder to write into (default: $XDG_DATA_HOME, else ~/.local/share).
        #[arg(long, value_name = "DIR")]
        data_home: Option<PathBuf>,
        /// The sous the entry starts (default: this one).
        #[arg(long, value_name = "PATH")]
        exe: Option<PathBuf>,
        /// Print what was written as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Remove what `sous desktop install` added.
    Uninstall {
        /// The data folder it was installed into (default: $XDG_DATA_HOME, else ~/.local/share).
        #[arg(long, value_name = "DIR")]
        data_home: Option<PathBuf>,
        /// Print what was removed as JSON.
        #[arg(long)]
        json: bool,
    },
}

fn data_home(dir: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    match dir {
        Some(d) => Ok(d),
        None => directories::BaseDirs::new()
            .map(|b| b.data_dir().to_path_buf())
            .context("no home folder to install into: give --data-home"),
    }
}

fn report(done: &Installed, verb: &str, json: bool) -> anyhow::Result<()> {
    if json {
        return print_json(done);
    }
    for f in &done.files {
        println!("{verb} {}", f.display());
    }
    if !done.refreshed.is_empty() {
        println!("refreshed with {}", done.refreshed.join(", "));
    }
    Ok(())
}

pub fn run(cmd: DesktopCommand) -> anyhow::Result<()> {
    match cmd {
        DesktopCommand::Install {
            data_home: dir,
            exe,
            json,
        } => {
            let exe = match exe {
                Some(e) => {
                    std::path::absolute(&e).with_context(|| format!("--exe {}", e.display()))?
                }
                None => std::env::current_exe().context("cannot tell where this sous is")?,
            };
            let done = desktop::install(&data_home(dir)?, &exe)?;
            report(&done, "wrote", json)
        }
        DesktopCommand::Uninstall {
            data_home: dir,
            json,
        } => report(&desktop::uninstall(&data_home(dir)?)?, "removed", json),
    }
}

#[derive(Debug, Args)]
#[command(
    after_help = "The bundled lessons and model are looked up in this order: SOUS_ASSETS \
(an assets folder; the model is beside it in ../models/default), the source checkout the binary \
was built in, PREFIX/share/sous beside PREFIX/bin/sous, else the copy inside the binary, \
unpacked into the data folder on first use."
)]
pub struct PathsArgs {
    /// Print them as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run_paths(args: PathsArgs) -> anyhow::Result<()> {
    let bundle = super::studio::bundle()?;
    let dirs = directories::ProjectDirs::from("", "", "sous");
    let paths = serde_json::json!({
        "bundle": bundle,
        "sample_lesson": bundle.sample_lesson(),
        "data": crate::bundle::data_dir(),
        "fine_tuned_models": crate::bundle::default_models_dir(),
        "recent_lessons": crate::session::recent::default_recent_file(),
        "config": dirs.as_ref().map(|d| d.config_dir().to_path_buf()),
        "text_encoder": crate::features::minilm::chosen_dir(),
        "text_encoder_installed": crate::features::minilm::chosen_dir()
            .is_some_and(|d| d.join("model.safetensors").is_file()),
    });
    if args.json {
        return print_json(&paths);
    }
    let show = |p: &serde_json::Value| p.as_str().unwrap_or("(none)").to_string();
    println!(
        "assets:            {} ({:?})",
        bundle.assets.display(),
        bundle.origin
    );
    println!("bundled model:     {}", bundle.model.display());
    println!("sample lesson:     {}", bundle.sample_lesson().display());
    println!("data folder:       {}", show(&paths["data"]));
    println!("fine-tuned models: {}", show(&paths["fine_tuned_models"]));
    println!("recent lessons:    {}", show(&paths["recent_lessons"]));
    println!(
        "text encoder:      {}{}",
        show(&paths["text_encoder"]),
        if paths["text_encoder_installed"] == true {
            ""
        } else {
            " (not installed: scripts/setup installs it)"
        }
    );
    Ok(())
}
