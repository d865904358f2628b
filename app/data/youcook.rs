//! YouCookII annotations (`youcookii_annotations_trainval.json`) as caption-only clips.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::manifest::{Clip, DataError};
use crate::fsutil::{parse_json, read_text};

#[derive(Deserialize)]
struct YouCookFile {
    database: BTreeMap<String, YouCookVideo>,
}

#[derive(Deserialize)]
struct YouCookVideo {
    #[serde(default)]
    subset: Option<String>,
    annotations: Vec<YouCookSegment>,
}

#[derive(Deserialize)]
struct YouCookSegment {
    segment: [f64; 2],
    #[serde(default)]
    id: Option<u64>,
    sentence: String,
}

/// Reads YouCookII annotations (`database -> video id -> annotations [segment, sentence]`);
/// `subset` keeps only one subset (`training`, `validation`).
pub fn youcook_clips(path: &Path, subset: Option<&str>) -> Result<Vec<Clip>, DataError> {
    let text = read_text(path, crate::limits::ANNOTATIONS)?;
    let file: YouCookFile = parse_json(&text).map_err(|e| DataError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut clips = Vec::new();
    for (video_id, video) in file.database {
        if subset.is_some_and(|s| video.subset.as_deref() != Some(s)) {
            continue;
        }
        for (n, ann) in video.annotations.iter().enumerate() {
            let [start_secs, end_secs] = ann.segment;
            if !(start_secs.is_finite()
                && end_secs.is_finite()
                && 0.0 <= start_secs
                && start_secs <= end_secs)
            {
                return Err(DataError::Invalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "database.{video_id}.annotations[{n}].segment: [{start_secs}, {end_secs}] is not a time span"
                    ),
                });
            }
            let caption = ann.sentence.trim().to_string();
            if caption.is_empty() {
                return Err(DataError::Invalid {
                    path: path.to_path_buf(),
                    message: format!("database.{video_id}.annotations[{n}].sentence is empty"),
                });
            }
            clips.push(Clip {
                id: format!("{video_id}_{}", ann.id.unwrap_or(n as u64)),
                video_id: video_id.clone(),
                start_secs,
                end_secs,
                features: None,
                subtitle: None,
                actions: None,
                caption: Some(caption),
                split: video.subset.clone(),
                domain: "youcook".into(),
            });
        }
    }
    Ok(clips)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = r#"{"database": {
        "GLd3aX16zBg": {"duration": 241.62, "subset": "training", "recipe_type": "113",
          "annotations": [{"segment": [90, 102], "id": 0, "sentence": "spread margarine on two slices of white bread"},
                          {"segment": [114, 127], "id": 1, "sentence": "place a slice of cheese on the bread"}],
          "video_url": "https://www.youtube.com/watch?v=GLd3aX16zBg"},
        "xHr8X2Wpmno": {"duration": 100.0, "subset": "validation", "recipe_type": "101",
          "annotations": [{"segment": [5, 9], "id": 0, "sentence": "crack eggs into a bowl"}]}}}"#;

    #[test]
    fn reads_caption_clips_and_filters_subsets() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("yc.json");
        std::fs::write(&path, SAMPLE).unwrap();
        let all = youcook_clips(&path, None).unwrap();
        assert_eq!(all.len(), 3);
        assert_eq!(all[0].id, "GLd3aX16zBg_0");
        assert_eq!(
            all[1].caption.as_deref(),
            Some("place a slice of cheese on the bread")
        );
        assert_eq!(all[1].start_secs, 114.0);
        let val = youcook_clips(&path, Some("validation")).unwrap();
        assert_eq!(val.len(), 1);
        assert_eq!(val[0].split.as_deref(), Some("validation"));
    }

    #[test]
    fn malformed_files_say_where() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("yc.json");
        let cases = [
            (
                SAMPLE.replace("[90, 102]", "[90]"),
                "database.GLd3aX16zBg.annotations[0].segment",
            ),
            (
                SAMPLE.replace("[90, 102]", "[102, 90]"),
                "is not a time span",
            ),
            (
                SAMPLE.replace("\"database\"", "\"db\""),
                "missing field `database`",
            ),
            (
                SAMPLE.replace("crack eggs into a bowl", " "),
                "sentence is empty",
            ),
            (SAMPLE[..50].to_string(), "yc.json"),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, text).unwrap();
            let err = youcook_clips(&path, None).unwrap_err().to_string();
            assert!(
                err.contains("yc.json") && err.contains(expected),
                "{err} should contain {expected}"
            );
        }
    }
}
