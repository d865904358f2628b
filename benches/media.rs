//! Decoding benchmarks: sequential decode to RGB of 4 s H.264 clips at 640x360 and 1280x720
//! (made by the ffmpeg program). The decoder runs on one thread: libavcodec's default thread
//! count is 1 (the ffmpeg program itself asks for more). Throughput is frames per second.

use std::path::Path;
use std::process::Command;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sous::media::video::VideoReader;

fn make_clip(dir: &Path, w: u32, h: u32) -> Option<std::path::PathBuf> {
    let out = dir.join(format!("clip_{w}x{h}.mp4"));
    let status = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
        ])
        .arg(format!("testsrc2=size={w}x{h}:rate=30"))
        .args([
            "-t", "4", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-g", "60",
        ])
        .arg(&out)
        .status()
        .ok()?;
    status.success().then_some(out)
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let mut g = c.benchmark_group("decode");
    g.sample_size(10);
    for (w, h) in [(640, 360), (1280, 720)] {
        let Some(clip) = make_clip(dir.path(), w, h) else {
            eprintln!("decode benchmarks skipped: no ffmpeg program to make the clips");
            return;
        };
        g.throughput(Throughput::Elements(120));
        g.bench_function(format!("h264_{w}x{h}_rgb"), |b| {
            b.iter(|| {
                let mut reader = VideoReader::open(&clip).expect("the clip opens");
                let mut n = 0;
                while reader.next_frame().expect("a frame").is_some() {
                    n += 1;
                }
                assert_eq!(n, 120);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
