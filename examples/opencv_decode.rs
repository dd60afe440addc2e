//! The yardstick of issue 15: OpenCV's own decode-only loop over a video
//! (the same OpenCV and FFmpeg that modecap links), frames read and thrown
//! away, OpenCV's default threading. Time it from outside (`/usr/bin/time`,
//! `scripts/video-bench`): the process does only that work.
//!
//!     cargo build --release --example opencv_decode
//!     opencv_decode bgr FILE       # VideoCapture::read (BGR frames), the yardstick
//!     opencv_decode packets FILE   # raw packets only (CAP_PROP_FORMAT = -1): demuxing
//!     opencv_decode noconvert FILE # CAP_PROP_CONVERT_RGB = 0: what comes back
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[cfg(feature = "opencv")]
fn main() {
    use opencv::core::{Mat, MatTraitConst};
    use opencv::videoio::{self, VideoCapture, VideoCaptureTrait, VideoCaptureTraitConst};
    let a: Vec<String> = std::env::args().collect();
    if a.len() != 3 {
        eprintln!("usage: opencv_decode bgr|packets|noconvert FILE");
        std::process::exit(2);
    }
    let mut cap = VideoCapture::from_file(&a[2], videoio::CAP_FFMPEG).unwrap();
    assert!(cap.is_opened().unwrap(), "cannot open {}", a[2]);
    match a[1].as_str() {
        "bgr" => {}
        "packets" => assert!(cap.set(videoio::CAP_PROP_FORMAT, -1.0).unwrap()),
        "noconvert" => {
            let ok = cap.set(videoio::CAP_PROP_CONVERT_RGB, 0.0).unwrap();
            eprintln!("CAP_PROP_CONVERT_RGB = 0 accepted: {ok}");
        }
        m => panic!("unknown mode {m}"),
    }
    let mut m = Mat::default();
    let (mut n, mut bytes) = (0u64, 0usize);
    while cap.read(&mut m).unwrap() && !m.empty() {
        if n == 0 {
            eprintln!(
                "first frame: {}x{} type {} channels {}",
                m.cols(),
                m.rows(),
                m.typ(),
                m.channels()
            );
        }
        n += 1;
        bytes += m.total() * m.elem_size().unwrap();
    }
    println!("{n} frames, {bytes} bytes");
}

#[cfg(not(feature = "opencv"))]
fn main() {
    eprintln!("opencv_decode needs the `opencv` feature");
    std::process::exit(2);
}
