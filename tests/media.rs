//! Video and audio decoding on clips the test makes with the ffmpeg program (H.264 + AAC in
//! MP4, VP9 in WebM, MPEG-4 Part 2 + PCM in AVI, an odd size, a variable frame rate): probe,
//! the frame shown at a time against ffmpeg's own decoding (PSNR >= 40 dB), audio to PCM, and
//! broken files.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sous::media::video::{self, MediaError};

use common::media::ffmpeg;

struct Clips {
    _dir: tempfile::TempDir,
    h264: PathBuf,
    vp9: PathBuf,
    avi: PathBuf,
    odd: PathBuf,
    vfr: PathBuf,
}

fn clips() -> Clips {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    let s = |p: &Path| p.display().to_string();
    let (h264, vp9, avi, odd, vfr) = (p("a.mp4"), p("b.webm"), p("c.avi"), p("d.mp4"), p("e.mp4"));
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=320x240:rate=25",
        "-f",
        "lavfi",
        "-i",
        "sine=frequency=440:sample_rate=44100",
        "-t",
        "2",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        "-c:a",
        "aac",
        "-shortest",
        &s(&h264),
    ]);
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=320x180:rate=30",
        "-t",
        "1.5",
        "-c:v",
        "libvpx-vp9",
        "-b:v",
        "800k",
        &s(&vp9),
    ]);
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=320x240:rate=24",
        "-f",
        "lavfi",
        "-i",
        "sine=frequency=300:sample_rate=22050",
        "-t",
        "2",
        "-c:v",
        "mpeg4",
        "-q:v",
        "2",
        "-c:a",
        "pcm_s16le",
        "-shortest",
        &s(&avi),
    ]);
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=320x180:rate=25",
        "-vf",
        "scale=321:179",
        "-t",
        "1",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv444p",
        &s(&odd),
    ]);
    // 10 frames at 10 fps, then 30 fps.
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=160x120:rate=30",
        "-t",
        "1.5",
        "-vf",
        "setpts='if(lt(N,10),N*0.1,1+(N-10)/30)/TB'",
        "-fps_mode",
        "vfr",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        &s(&vfr),
    ]);
    Clips {
        _dir: dir,
        h264,
        vp9,
        avi,
        odd,
        vfr,
    }
}

/// Frame `n` as ffmpeg itself decodes it to RGB (same scaler settings as sous).
fn ffmpeg_frame(path: &Path, n: usize) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-i"])
        .arg(path)
        .args([
            "-vf",
            &format!("select=eq(n\\,{n})"),
            "-fps_mode",
            "passthrough",
            "-frames:v",
            "1",
            "-sws_flags",
            "bilinear",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    out.stdout
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64.powi(2) / mse).log10()
    }
}

#[test]
fn probe_frames_and_audio_of_several_codecs() {
    let c = clips();
    let p = video::probe(&c.h264).unwrap();
    assert_eq!(
        (p.width, p.height, p.frames, p.video_codec.as_str()),
        (320, 240, 50, "h264")
    );
    assert!(
        (p.fps - 25.0).abs() < 1e-9 && (p.duration_secs - 2.0).abs() < 0.05,
        "{p:?}"
    );
    let a = p.audio.unwrap();
    assert_eq!(
        (a.sample_rate, a.channels, a.codec.as_str()),
        (44100, 1, "aac")
    );
    let p = video::probe(&c.vp9).unwrap();
    assert_eq!(
        (p.width, p.height, p.frames, p.video_codec.as_str()),
        (320, 180, 45, "vp9")
    );
    assert!(p.audio.is_none());
    let p = video::probe(&c.avi).unwrap();
    assert_eq!((p.frames, p.video_codec.as_str()), (48, "mpeg4"));
    assert_eq!(p.audio.unwrap().codec, "pcm_s16le");
    let p = video::probe(&c.odd).unwrap();
    assert_eq!((p.width, p.height), (321, 179));

    // The frame shown at t is the last one whose time is <= t, and matches ffmpeg's.
    for (path, fps, times) in [
        (&c.h264, 25.0, vec![0.0, 0.5, 1.03, 1.99]),
        (&c.vp9, 30.0, vec![0.2, 1.4]),
        (&c.avi, 24.0, vec![0.0, 1.25]),
        (&c.odd, 25.0, vec![0.5]),
    ] {
        for t in times {
            let frame = video::frame_at(path, t).unwrap();
            let n = (t * fps + 1e-6).floor() as usize;
            assert!(
                (frame.time_secs - n as f64 / fps).abs() < 1e-6,
                "{}: {t} -> {}",
                path.display(),
                frame.time_secs
            );
            let q = psnr(frame.image.as_raw(), &ffmpeg_frame(path, n));
            assert!(q >= 40.0, "{} at {t}: PSNR {q:.1} dB", path.display());
        }
    }
    // Variable frame rate: frames 0-9 every 0.1 s, then every 1/30 s from 1 s on.
    for (t, n, at) in [(0.55, 5, 0.5), (0.99, 9, 0.9), (1.05, 11, 1.0 + 1.0 / 30.0)] {
        let frame = video::frame_at(&c.vfr, t).unwrap();
        assert!(
            (frame.time_secs - at).abs() < 1e-3,
            "{t}: {}",
            frame.time_secs
        );
        assert!(psnr(frame.image.as_raw(), &ffmpeg_frame(&c.vfr, n)) >= 40.0);
    }

    // Sequential decoding: every frame once, in time order; a seek lands at or before.
    let mut reader = video::VideoReader::open(&c.vfr).unwrap();
    let mut times = Vec::new();
    while let Some(f) = reader.next_frame().unwrap() {
        assert_eq!(f.image.dimensions(), (160, 120));
        times.push(f.time_secs);
    }
    assert_eq!(
        times.len(),
        25,
        "10 frames in the first second, 15 in the next half"
    );
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
    reader.seek(1.2).unwrap();
    let next = reader.next_frame().unwrap().unwrap();
    assert!(next.time_secs <= 1.2 + 1e-9, "{}", next.time_secs);
    assert!((reader.frame_at(0.35).unwrap().time_secs - 0.3).abs() < 1e-6);

    // Audio: 2 s of a 440 Hz sine, resampled to 16 kHz mono and 48 kHz stereo.
    let mono = video::audio(&c.h264, 16_000, 1).unwrap();
    assert!(
        (mono.len() as f64 / 16_000.0 - 2.0).abs() < 0.05,
        "{}",
        mono.len()
    );
    let peak = mono.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(peak > 0.05 && peak <= 1.0, "{peak}");
    let crossings = mono[1000..17_000]
        .windows(2)
        .filter(|w| w[0] < 0.0 && w[1] >= 0.0)
        .count();
    assert!(
        (439..=441).contains(&crossings),
        "{crossings} upward zero crossings in 1 s"
    );
    let stereo = video::audio(&c.avi, 48_000, 2).unwrap();
    assert!((stereo.len() as f64 / 96_000.0 - 2.0).abs() < 0.05);
    assert_eq!(
        video::audio(&c.h264, 16_000, 1).unwrap(),
        mono,
        "decoding repeats exactly"
    );
}

#[test]
fn broken_and_unsuitable_files_are_errors_that_name_the_file() {
    let c = clips();
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let empty = write("empty.mp4", b"");
    let text = write("notes.mp4", b"this is not a video at all\n");
    let whole = std::fs::read(&c.h264).unwrap();
    let truncated = write("cut.mp4", &whole[..whole.len() / 3]);
    let missing = dir.path().join("none.mp4");
    for path in [&empty, &text, &missing] {
        let err = video::probe(path).unwrap_err().to_string();
        assert!(err.starts_with(&path.display().to_string()), "{err}");
        assert!(video::frame_at(path, 0.0).is_err());
    }
    // A picture named .mp4 is said to be one, not a 0x0 video.
    let mut png = Vec::new();
    image::RgbImage::from_pixel(8, 6, image::Rgb([200, 40, 40]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let picture = write("picture.mp4", &png);
    let err = video::probe(&picture).unwrap_err();
    assert!(matches!(err, MediaError::Still { .. }), "{err}");
    assert!(err.to_string().contains("a still image"), "{err}");
    // A truncated file opens or not, but never panics or hangs.
    let _ = video::probe(&truncated);
    let _ = video::frame_at(&truncated, 1.5);
    let _ = video::audio(&truncated, 16_000, 1);
    assert!(matches!(
        video::audio(&c.vp9, 16_000, 1),
        Err(MediaError::NoAudio { .. })
    ));
    assert!(matches!(
        video::frame_at(&c.h264, -1.0),
        Err(MediaError::Argument(_))
    ));
    assert!(matches!(
        video::audio(&c.h264, 100, 1),
        Err(MediaError::Argument(_))
    ));
    assert!(matches!(
        video::audio(&c.h264, 16_000, 6),
        Err(MediaError::Argument(_))
    ));
    let wav = write("tone.wav", b"");
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "sine=sample_rate=8000",
        "-t",
        "0.5",
        &wav.display().to_string(),
    ]);
    assert!(matches!(
        video::probe(&wav),
        Err(MediaError::NoVideo { .. })
    ));
}

#[test]
fn media_commands_write_frames_and_audio_and_name_bad_files() {
    let c = clips();
    let dir = tempfile::tempdir().unwrap();
    let sous = || assert_cmd::Command::cargo_bin("sous").unwrap();
    let out = sous()
        .args(["media", "probe", "--json"])
        .arg(&c.avi)
        .output()
        .unwrap();
    assert!(out.status.success());
    let probe: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(probe["frames"], 48);
    assert_eq!(probe["audio"]["sample_rate"], 22050);
    let png = dir.path().join("f.png");
    sous()
        .args(["media", "frame", "--at", "0.7", "--out"])
        .arg(&png)
        .arg(&c.h264)
        .assert()
        .success();
    assert_eq!(
        image::open(&png).unwrap().into_rgb8().dimensions(),
        (320, 240)
    );
    let wav = dir.path().join("a.wav");
    sous()
        .args(["media", "audio", "--rate", "16000", "--out"])
        .arg(&wav)
        .arg(&c.h264)
        .assert()
        .success();
    let reader = hound::WavReader::open(&wav).unwrap();
    assert_eq!(
        (reader.spec().sample_rate, reader.spec().channels),
        (16_000, 1)
    );
    assert!((reader.duration() as f64 / 16_000.0 - 2.0).abs() < 0.05);
    let text = dir.path().join("notes.mp4");
    std::fs::write(&text, "not a video").unwrap();
    for args in [
        vec!["media", "probe"],
        vec!["media", "frame", "--at", "1", "--out", "x.png"],
    ] {
        let out = sous().args(&args).arg(&text).output().unwrap();
        assert_eq!(out.status.code(), Some(1));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.starts_with("error: ")
                && stderr.contains("notes.mp4")
                && stderr.trim().lines().count() == 1,
            "{stderr}"
        );
    }
    let out = sous()
        .args(["media", "audio", "--out"])
        .arg(dir.path().join("b.wav"))
        .arg(&c.vp9)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no audio stream"));
}
