//! A detector with a fixed answer, speaking the external-detector protocol
//! (docs/external-detectors.md) with the standard library alone: 2000 keypoints on a grid with
//! 32-byte descriptors, whatever the image. `external_cost` runs it to measure the protocol's
//! own cost (the detector's work is a copy of prepared bytes); it is also the shortest complete
//! implementation of the detector side in Rust.

use std::io::{Read, Write};

const KEYPOINTS: u32 = 2000;
const DESCRIPTOR_BYTES: u32 = 32;

fn main() -> std::io::Result<()> {
    let mut input = std::io::stdin().lock();
    let mut output = std::io::stdout().lock();
    writeln!(
        output,
        r#"{{"protocol": "vobench-detector", "version": 1, "name": "fixed-rust", "descriptor": {{"kind": "binary", "length": {DESCRIPTOR_BYTES}, "norm": "hamming"}}}}"#
    )?;
    output.flush()?;
    let mut pixels = Vec::new();
    let mut reply = Vec::new();
    let mut size = (0, 0);
    loop {
        let mut header = [0u8; 20];
        match input.read_exact(&mut header) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e),
        }
        let word = |i: usize| u32::from_le_bytes(header[i..i + 4].try_into().unwrap_or([0; 4]));
        let (sequence, width, height, channels) = (word(4), word(8), word(12), word(16));
        pixels.resize((width * height * channels) as usize, 0);
        input.read_exact(&mut pixels)?;
        if size != (width, height) {
            size = (width, height);
            reply = fixed_reply(width, height);
        }
        reply[4..8].copy_from_slice(&sequence.to_le_bytes());
        output.write_all(&reply)?;
        output.flush()?;
    }
}

/// The reply for an image of this size, sequence number 0.
fn fixed_reply(width: u32, height: u32) -> Vec<u8> {
    let mut r = Vec::new();
    r.extend_from_slice(b"VBKP");
    for v in [0u32, 0, KEYPOINTS, DESCRIPTOR_BYTES] {
        r.extend_from_slice(&v.to_le_bytes());
    }
    r.extend_from_slice(&0f64.to_le_bytes());
    let columns = 50;
    for i in 0..KEYPOINTS {
        let x = (i % columns) as f32 * (width as f32 - 1.0) / columns as f32;
        let y = (i / columns) as f32 * (height as f32 - 1.0) / (KEYPOINTS / columns) as f32;
        for v in [x, y, 31.0, -1.0, 1.0] {
            r.extend_from_slice(&v.to_le_bytes());
        }
        r.extend_from_slice(&0i32.to_le_bytes());
    }
    r.extend((0..KEYPOINTS * DESCRIPTOR_BYTES).map(|i| (i * 31 % 251) as u8));
    r
}
