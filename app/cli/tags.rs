use std::path::PathBuf;

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use crate::scene::TagFamily;
use crate::tags::{CameraModel, Detector, TagBitmap, load_gray};

#[derive(Debug, Subcommand)]
pub enum TagsCommand {
    /// List the AprilTags in a photo: family, id, corners, decision margin, and with the
    /// camera and the tag size each tag's pose in the camera.
    #[command(after_help = "Examples:\n  sous tags detect photo.png\n  \
sous tags detect photo.png --camera cam.json --tag-size 0.05 --json\n\n\
Poses are in the camera's frame (+z forward, +x right, +y down in the image); a tag's frame has\n\
+z out of its face, +x to its right and +y up as it is read. The tag size is the edge of its\n\
black square in metres. `sous render --camera workbench --camera-out cam.json` writes a camera.")]
    Detect {
        /// The photo (PNG or JPEG).
        image: PathBuf,
        /// The camera's intrinsics (sous.camera/1), for poses.
        #[arg(long, value_name = "CAM.json", requires = "tag_size")]
        camera: Option<PathBuf>,
        /// The edge of the tags' black squares (metres), for poses.
        #[arg(long, value_name = "M", requires = "camera")]
        tag_size: Option<f64>,
        /// The families to look for, comma-separated.
        #[arg(long, default_value = "tag36h11,tagStandard41h12")]
        family: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Draw a tag as a PNG, for printing: one cell `--cell` pixels wide, with a white margin.
    #[command(after_help = "Example:\n  sous tags draw --family tag36h11 --id 3 --out tag3.png")]
    Draw {
        /// The tag family: tag36h11 or tagStandard41h12.
        #[arg(long, default_value = "tag36h11")]
        family: String,
        /// The tag id within the family.
        #[arg(long)]
        id: u32,
        /// Pixels a cell.
        #[arg(long, default_value_t = 40)]
        cell: u32,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Serialize)]
struct PoseOut {
    position_m: [f64; 3],
    quaternion_wxyz: [f64; 4],
    error: f64,
}

#[derive(Serialize)]
struct DetectionOut {
    family: &'static str,
    id: u32,
    hamming: u32,
    decision_margin: f32,
    center: [f64; 2],
    corners: [[f64; 2]; 4],
    #[serde(skip_serializing_if = "Option::is_none")]
    pose: Option<PoseOut>,
}

pub(super) fn parse_families(text: &str) -> anyhow::Result<Vec<TagFamily>> {
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            TagFamily::parse(s).ok_or_else(|| {
                anyhow::anyhow!(
                    "--family: unknown tag family '{}' (sous reads {})",
                    s.trim(),
                    TagFamily::ALL.map(TagFamily::name).join(", ")
                )
            })
        })
        .collect()
}

pub fn run(cmd: TagsCommand) -> anyhow::Result<()> {
    match cmd {
        TagsCommand::Detect {
            image,
            camera,
            tag_size,
            family,
            json,
        } => {
            let families = parse_families(&family)?;
            if let Some(s) = tag_size
                && !(s.is_finite() && s > 0.0 && s <= 2.0)
            {
                anyhow::bail!("--tag-size {s}: the edge of the black square in metres, 0 to 2");
            }
            let camera = camera.map(|p| CameraModel::load(&p)).transpose()?;
            let gray = load_gray(&image)?;
            if let Some(c) = &camera {
                c.check_image(gray.width(), gray.height())
                    .map_err(|m| anyhow::anyhow!("{}: {m}", image.display()))?;
            }
            let mut detector = Detector::new(&families).map_err(|m| anyhow::anyhow!(m))?;
            let size = |_: TagFamily, _: u32| tag_size;
            let found = detector
                .detect(&gray, camera.as_ref(), &size)
                .map_err(|m| anyhow::anyhow!("{}: {m}", image.display()))?;
            let out: Vec<DetectionOut> = found
                .iter()
                .map(|d| DetectionOut {
                    family: d.family.name(),
                    id: d.id,
                    hamming: d.hamming,
                    decision_margin: d.decision_margin,
                    center: d.center,
                    corners: d.corners,
                    pose: d.pose.map(|p| {
                        let t = p.camera_from_tag.translation.vector;
                        let q = p.camera_from_tag.rotation;
                        PoseOut {
                            position_m: [t.x, t.y, t.z],
                            quaternion_wxyz: [q.w, q.i, q.j, q.k],
                            error: p.error,
                        }
                    }),
                })
                .collect();
            if json {
                return print_json(&out);
            }
            if out.is_empty() {
                println!("{}: no tags of {} found", image.display(), family);
            }
            for d in &out {
                print!(
                    "{} {:>4}  centre ({:.1}, {:.1})  margin {:.1}",
                    d.family, d.id, d.center[0], d.center[1], d.decision_margin
                );
                if let Some(p) = &d.pose {
                    print!(
                        "  at ({:.4}, {:.4}, {:.4}) m",
                        p.position_m[0], p.position_m[1], p.position_m[2]
                    );
                }
                println!();
            }
            Ok(())
        }
        TagsCommand::Draw {
            family,
            id,
            cell,
            out,
        } => {
            let [family] = parse_families(&family)?[..] else {
                anyhow::bail!("--family: name one family");
            };
            if !(1..=400).contains(&cell) {
                anyhow::bail!("--cell {cell}: 1 to 400 pixels a cell");
            }
            let bitmap = TagBitmap::new(family, id).ok_or_else(|| {
                anyhow::anyhow!("{family} has ids 0 to {}, not {id}", family.count() - 1)
            })?;
            super::write_png(&out, &bitmap.to_image(cell, 1))?;
            println!("wrote {} ({family} {id})", out.display());
            Ok(())
        }
    }
}
