//! Image frames (PNG, BMP, TIFF, JPEG headers and bodies): any bytes give a
//! frame or a typed, named error; absurd dimensions are refused before
//! allocating.
#![no_main]
use libfuzzer_sys::fuzz_target;
use modecap::source::images::decode_file;
use modecap::source::SourceOptions;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("frame_000001.img");
    std::fs::write(&p, data).expect("write");
    let opts = SourceOptions {
        max_pixels: 4_000_000,
        max_side_px: 4096,
        ..SourceOptions::default()
    };
    let _ = decode_file(&p, 1, None, &opts);
});
