//! Every limit sous puts on what it reads, with its reason. A file or field beyond one is an
//! error that names the file, the field and the limit; docs/limits.md lists them all (a test
//! keeps that list complete).

/// A kind of input file and the most bytes sous reads of it (the limits of this module).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    /// What the file is, for errors: "a subtitle file".
    pub what: &'static str,
    pub max_bytes: u64,
}

impl Limit {
    pub const fn new(what: &'static str, max_bytes: u64) -> Self {
        Self { what, max_bytes }
    }
}

// --- Input files: sous reads only regular files (a pipe, socket or device is an error, since
// reading `/dev/zero` or a FIFO never ends), and at most this many bytes of each kind.

/// A lesson (`lesson.json`): a two-hour video cut every two seconds, with captions and
/// ten steps per segment, is about 3 MB. Parsed, JSON takes up to 20 times its size (12 MB
/// of numbers in `metadata` took 240 MB), so this keeps the largest under 1 GB.
pub const LESSON: Limit = Limit::new("a lesson", 32 << 20);
/// SRT or WebVTT subtitles: a three-hour film's subtitles are about 200 KB.
pub const SUBTITLES: Limit = Limit::new("a subtitle file", 16 << 20);
/// A URDF robot description: the largest of the 1,095 in pybullet_data is under 1 MB.
pub const URDF: Limit = Limit::new("a URDF", 32 << 20);
/// A photo of the workbench (PNG or JPEG): a 24-megapixel PNG is about 70 MB.
pub const IMAGE: Limit = Limit::new("an image", 256 << 20);
/// The most pixels a photo may have on a side: 8K video frames and phone photos fit.
pub const IMAGE_PIXELS: u32 = 16_384;
/// The most pixels a photo may have: a 100-megapixel camera's pictures fit (phones take 12 to
/// 50), and decoding one as RGBA takes 400 MB.
pub const IMAGE_MEGAPIXELS: u64 = 100;
/// The most a photo's decoder may allocate (pixels, colour profiles and other metadata):
/// the largest photo's RGBA pixels and room for its metadata.
pub const IMAGE_DECODE_BYTES: u64 = 512 << 20;
/// A workbench scene: a few hundred objects take a few hundred KB.
pub const SCENE: Limit = Limit::new("a scene", 16 << 20);
/// Regions, objects or tasks of one scene: a kitchen has tens; checks and planning compare
/// objects with one another.
pub const SCENE_ITEMS: usize = 10_000;
/// Particles in one container (a scene's `contents.particles`, `--particles`): the kitchen's
/// cereal is a few hundred; each is a rigid body the physics steps every 1/240 s.
pub const PARTICLES: usize = 20_000;
/// A skill library (`skills.json`, `verbs.json`) or one recorded skill demonstration.
pub const SKILLS: Limit = Limit::new("a skill file", 64 << 20);
/// A small settings or configuration file: a model's `config.json`, a Whisper
/// `config.json`, the studio's settings and recent files, a model card.
pub const CONFIG: Limit = Limit::new("a configuration file", 1 << 20);
/// A vocabulary: class lists (EPIC-100's noun list is 60 KB), a model's token list.
pub const VOCABULARY: Limit = Limit::new("a vocabulary file", 16 << 20);
/// Data lists: clip lists (JSONL), feature manifests, hypothesis and reference files,
/// plans and trajectories, state records.
pub const DATA: Limit = Limit::new("a data file", 1 << 30);
/// Annotations read whole and parsed into rows: EPIC-KITCHENS CSVs (the train split is
/// 11 MB, 67,217 rows) and YouCookII JSON (12 MB). Parsed, a CSV takes about 10 times its
/// size (a 100 MB one took 964 MB), so this keeps the largest under 1 GB.
pub const ANNOTATIONS: Limit = Limit::new("an annotation file", 64 << 20);
/// A NumPy feature matrix, read whole: an hour of 2,048-wide features at 30 frames a
/// second is 884 MB in float32.
pub const NPY: Limit = Limit::new("a NumPy matrix", 4 << 30);
/// The header of a `.npy` file: numpy itself refuses headers over 10,000 bytes.
pub const NPY_HEADER_BYTES: usize = 10_000;
/// Bracket nesting in a `.npy` header: a plain array's is 2, a structured dtype's 4 or so;
/// npyz's header parser takes exponential time on deep nesting.
pub const NPY_HEADER_DEPTH: usize = 16;
/// Word vectors (GloVe text, .npy or parquet), read as a stream: glove.840B.300d is 5.6 GB.
pub const WORD_VECTORS: Limit = Limit::new("a word-vector file", 16 << 30);
/// Model weights that are mapped into memory rather than read (Whisper's safetensors and
/// CTranslate2 `model.bin`): large-v3 Whisper in float32 is 6.2 GB.
pub const WEIGHTS: Limit = Limit::new("a weight file", 64 << 30);
/// Weights read whole into memory (sous's own checkpoints, CLIP image weights): the paper's
/// configuration is 40 MB, CLIP ViT-L/14 in float32 1.2 GB.
pub const CHECKPOINT: Limit = Limit::new("a checkpoint's weights", 4 << 30);
/// A robot's mesh (STL, OBJ and its material library, COLLADA), read whole: detailed
/// vendor meshes are tens of MB.
pub const MESH: Limit = Limit::new("a mesh", 512 << 20);
/// Video and audio, decoded as a stream by FFmpeg.
pub const MEDIA: Limit = Limit::new("a video or audio file", 1 << 40);

// --- What a file may ask for.

/// Element nesting in XML (URDF): a URDF needs 5 levels (robot, link, visual, geometry,
/// mesh); xacro output and vendor extensions add a few. urdf-rs parses recursively, so a
/// deeply nested file would overflow the stack.
pub const XML_DEPTH: usize = 64;
/// Element nesting in a COLLADA mesh, whose node tree mesh-loader walks recursively: a
/// skeleton of a hundred bones nests a hundred deep.
pub const MESH_XML_DEPTH: usize = 256;
/// Links in a robot: the largest real arms and hands have under 100; forward and inverse
/// kinematics walk every joint of a chain each iteration.
pub const ROBOT_LINKS: usize = 1_000;
/// Joints between the base and the tool: inverse kinematics builds a Jacobian of this many
/// columns per iteration.
pub const CHAIN_JOINTS: usize = 64;
/// One phase of a skill (reach, grasp, pour, ...): no kitchen motion lasts longer.
pub const PHASE_SECS: f64 = 600.0;
/// Samples of one planned trajectory: an hour of motion at 100 Hz.
pub const TRAJECTORY_SAMPLES: usize = 360_000;
/// Samples of one recorded demonstration: 100 s at 1 kHz. Fitting builds a matrix of
/// samples x weights.
pub const DEMO_SAMPLES: usize = 100_000;
/// Basis functions per dimension of a DMP: demonstrations are fitted with 10 to 100.
pub const DMP_WEIGHTS: usize = 500;
/// Any one width, depth or length in a model's `config.json` (d_att, d_ff_av, heads,
/// layers, input widths, max_len): the paper's model is 768 wide; a positional table of
/// 2,048 positions at this width is 128 MB. The weight file's tensor shapes must then match
/// the configuration exactly, parameter by parameter, before each one is taken.
pub const MODEL_WIDTH: usize = 16_384;
/// Tokens of a model's vocabularies (v_act, v_cap, v_txt).
pub const MODEL_VOCAB: usize = 1 << 20;

/// Hours of a timestamp (subtitles, annotations): about a century; more is a damaged file,
/// and would overflow the arithmetic (found by fuzzing).
pub const TIMESTAMP_HOURS: u64 = 1_000_000;

/// Characters of one piece of text in a lesson or subtitle file: a cue, a segment's
/// subtitle or caption, a lesson's title, author or language, a line of a caption file
/// for `sous metrics`. A minute of fast speech is about 1,000 characters; what the model
/// reads of it is further cut to [`MODEL_WORDS`].
pub const TEXT_CHARS: usize = 16_384;
/// Words of a segment's subtitle the model reads (its positional tables have 2,048
/// positions); a longer subtitle is cut, with a warning that names the segment.
pub const MODEL_WORDS: usize = 2_048;
/// Seconds any time in a lesson may reach, and the most a video or audio file may say it
/// lasts: a day. A recorded cooking class is a few hours; a header claiming more is damaged
/// (an MP4 whose header says 2^32 - 1 s would have work sized by it).
pub const MEDIA_SECS: f64 = 86_400.0;
/// Steps of one segment: a segment is seconds to minutes of video, a few steps.
pub const SEGMENT_STEPS: usize = 200;
/// Segments of one lesson: an hour-long video cut every 2 s has 1,800; a two-hour one cut
/// every 1.5 s, 4,800.
pub const LESSON_SEGMENTS: usize = 5_000;
/// Steps planned as one trajectory (`sous plan`, a whole lesson's plan): a pick-and-place
/// takes the arm about 5 s, so 500 steps are about 40 minutes of motion (the trajectory
/// itself may last an hour, [`TRAJECTORY_SAMPLES`]); planning takes about 40 ms a step.
pub const PLAN_STEPS: usize = 500;
/// Steps of the earlier segments replayed (planned and simulated) to find the world a
/// segment starts in (the studio's preview, `sous plan --lesson L --segment N`): each
/// segment takes a second or two to simulate, so 200 steps are minutes at most. Past them,
/// the segment starts from the world after the last replayed one, and says so.
pub const REPLAY_STEPS: usize = 200;

// --- Error messages.

/// Characters of a file's content quoted in an error message, escaped: enough to recognise
/// the line, never a whole line of a huge or binary file.
pub const EXCERPT_CHARS: usize = 80;

#[cfg(test)]
mod tests {
    #[test]
    fn docs_list_every_limit() {
        let source = include_str!("limits.rs");
        let docs = include_str!("../docs/limits.md");
        let names: Vec<&str> = source
            .lines()
            .filter_map(|l| l.strip_prefix("pub const "))
            .filter_map(|l| l.split(':').next())
            .collect();
        assert!(names.len() >= 20, "{names:?}");
        for name in names {
            assert!(
                docs.contains(&format!("| `{name}` |")),
                "docs/limits.md does not list {name}"
            );
        }
    }
}
