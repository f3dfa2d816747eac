//! `times.txt`: parsing never panics; parsed stamps are finite and non-decreasing.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(times) = vo_dataset::parse_times(text, Path::new("times.txt")) {
        assert!(times.iter().all(|t| t.is_finite()));
        assert!(times.windows(2).all(|w| w[0] <= w[1]));
    }
});
