//! Video files (AVI/MJPG, MP4 and MKV/H.264 containers and streams): any
//! bytes give frames, skipped frames with a named reason, or a typed error
//! naming the file; never a panic. The container is parsed and the frames
//! decoded by FFmpeg's libraries; modecap's own code on this path (the
//! stream properties, raw MJPG packets decoded by image-rs, the decoded
//! planes to one channel, timestamps and their repair) is what the fuzzer
//! guides on. FFmpeg probes by content but also by name: the input's first
//! byte picks the extension (.avi, .mp4 or .mkv). Slow (every input opens
//! FFmpeg's demuxers), so run it for minutes, not seconds.
#![no_main]
use libfuzzer_sys::fuzz_target;
use modecap::source::{open, SourceOptions};

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = SourceOptions {
        max_pixels: 4_000_000,
        max_side_px: 4096,
        ..SourceOptions::default()
    };
    let ext = ["avi", "mp4", "mkv"][data.first().map_or(0, |b| *b as usize % 3)];
    let p = dir.path().join(format!("clip.{ext}"));
    std::fs::write(&p, data).expect("write");
    let Ok(mut src) = open(&p, &opts) else {
        return;
    };
    // at most 32 frames: enough to reach every per-frame path
    for _ in 0..32 {
        let Some(pending) = src.next_pending() else {
            break;
        };
        let _ = pending.resolve();
    }
    let _ = src.notes();
});
