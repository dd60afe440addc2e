//! CSV/TSV records (modecap, long-format tracks, Tracker exports): any text
//! gives a record or a typed error; an accepted record goes through the
//! modal identification without panicking.
#![no_main]
use libfuzzer_sys::fuzz_target;
use modecap::modal::records::{parse_record, ReadOptions};

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let path = std::path::Path::new("fuzz.csv");
        for cols in [None, Some(vec!["x".to_string()])] {
            let opts = ReadOptions { columns: cols, time_column: None };
            if let Ok(rec) = parse_record(text, path, &opts) {
                if rec.time_s.len() < 400 {
                    let _ = modecap::modal::identify(&rec, &modecap::modal::ModalOptions::default());
                }
            }
        }
    }
});
