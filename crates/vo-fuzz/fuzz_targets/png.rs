//! PNG frames: decoding never panics nor allocates beyond the png crate's limit; a decoded image
//! has exactly width × height pixels.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(image) = vo_dataset::decode_gray_png(data, Path::new("frame.png")) {
        assert_eq!(image.data.len(), image.width as usize * image.height as usize);
    }
});
