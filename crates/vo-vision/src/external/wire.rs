//! The protocol's bytes (`docs/external-detectors.md`): the handshake line, the request header,
//! the reply header, keypoints and descriptors, each decoded and checked as plain Rust.

use serde::Deserialize;
use vo_config::{ExternalDescriptor, ExternalDescriptorKind};

use crate::{Descriptors, Keypoint};

/// The protocol version this harness speaks.
pub const PROTOCOL_VERSION: u32 = 1;
/// The `protocol` value of a handshake.
pub const PROTOCOL_NAME: &str = "vobench-detector";
/// A request's first bytes.
pub const REQUEST_MAGIC: [u8; 4] = *b"VBIM";
/// A reply's first bytes.
pub const REPLY_MAGIC: [u8; 4] = *b"VBKP";
/// The most keypoints one reply may carry (more is taken for garbage).
pub const MAX_KEYPOINTS: u32 = 1_000_000;
/// The longest handshake line (bytes).
pub const MAX_HANDSHAKE_BYTES: usize = 64 * 1024;
/// The longest status-1 message (bytes).
pub const MAX_MESSAGE_BYTES: u32 = 64 * 1024;
/// A request's header: magic, sequence, width, height, channels.
pub const REQUEST_HEADER_BYTES: usize = 20;
/// The part of a reply every status has: magic, sequence, status.
pub const REPLY_PREFIX_BYTES: usize = 12;
/// The rest of a status-0 reply's header: count, descriptor length, detector time.
pub const REPLY_COUNTS_BYTES: usize = 16;
/// One keypoint: x, y, size, angle, response (f32) and octave (i32).
pub const KEYPOINT_BYTES: usize = 24;

/// What a detector declares before its first image.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Handshake {
    /// Always [`PROTOCOL_NAME`].
    pub protocol: String,
    /// The protocol version it speaks.
    pub version: u32,
    /// Its name.
    pub name: String,
    /// Its descriptor.
    pub descriptor: ExternalDescriptor,
}

/// Parses and checks a handshake line against the protocol (not yet against the config).
pub fn parse_handshake(line: &[u8]) -> Result<Handshake, String> {
    let text = std::str::from_utf8(line)
        .map_err(|_| format!("handshake is not UTF-8: {}", shown(line)))?;
    let value: serde_json::Value = serde_json::from_str(text.trim_end())
        .map_err(|e| format!("handshake is not JSON ({e}): {}", shown(line)))?;
    if let Some(version) = value.get("version").and_then(|v| v.as_u64()) {
        if version != PROTOCOL_VERSION as u64 {
            return Err(format!(
                "handshake speaks protocol version {version}; this vobench speaks version {PROTOCOL_VERSION}"
            ));
        }
    }
    let h: Handshake =
        serde_json::from_value(value).map_err(|e| format!("handshake {}: {e}", shown(line)))?;
    if h.protocol != PROTOCOL_NAME {
        return Err(format!(
            "handshake names protocol {:?}, not {PROTOCOL_NAME:?}",
            h.protocol
        ));
    }
    if let Some(problem) = h.descriptor.problem() {
        return Err(format!("handshake: {problem}"));
    }
    Ok(h)
}

/// A request's header for an image of `width` × `height` with `channels` 8-bit channels.
pub fn request_header(
    sequence: u32,
    width: u32,
    height: u32,
    channels: u32,
) -> [u8; REQUEST_HEADER_BYTES] {
    let mut h = [0u8; REQUEST_HEADER_BYTES];
    h[..4].copy_from_slice(&REQUEST_MAGIC);
    for (i, v) in [sequence, width, height, channels].into_iter().enumerate() {
        h[4 + 4 * i..8 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    h
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_bits(u32_at(b, at))
}

/// Bytes as a message shows them: printable ASCII as it is, the rest escaped, at most 64.
pub fn shown(bytes: &[u8]) -> String {
    let cut = &bytes[..bytes.len().min(64)];
    let mut s: String = cut.escape_ascii().to_string();
    if bytes.len() > cut.len() {
        s.push('…');
    }
    format!("b\"{s}\"")
}

/// A reply's status, from its first 12 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyStatus {
    /// Keypoints follow.
    Keypoints,
    /// The detector failed on the image; a message follows.
    Failed,
}

/// Checks a reply's magic and sequence number and reads its status.
pub fn parse_reply_prefix(
    b: &[u8; REPLY_PREFIX_BYTES],
    expected_sequence: u32,
) -> Result<ReplyStatus, String> {
    if b[..4] != REPLY_MAGIC {
        return Err(format!(
            "reply starts with {}, not \"VBKP\" (garbage on standard output: a print() in the detector?)",
            shown(b)
        ));
    }
    let sequence = u32_at(b, 4);
    if sequence != expected_sequence {
        return Err(format!(
            "reply has sequence number {sequence}, expected {expected_sequence}"
        ));
    }
    match u32_at(b, 8) {
        0 => Ok(ReplyStatus::Keypoints),
        1 => Ok(ReplyStatus::Failed),
        s => Err(format!("reply has status {s} (0 or 1 expected)")),
    }
}

/// A status-0 reply's counts and the detector's own time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplyCounts {
    /// Keypoints that follow.
    pub keypoints: u32,
    /// The descriptor row length (bytes or floats).
    pub descriptor_length: u32,
    /// The detector's own time for the image (ms).
    pub detector_ms: f64,
}

impl ReplyCounts {
    /// Bytes of keypoints that follow the header.
    pub fn keypoint_bytes(&self) -> usize {
        self.keypoints as usize * KEYPOINT_BYTES
    }

    /// Bytes of descriptors that follow the keypoints.
    pub fn descriptor_bytes(&self, descriptor: &ExternalDescriptor) -> usize {
        let row = self.descriptor_length as usize
            * match descriptor.kind {
                ExternalDescriptorKind::Binary => 1,
                ExternalDescriptorKind::Float => 4,
            };
        self.keypoints as usize * row
    }
}

/// Reads and checks a status-0 reply's counts against the handshake's descriptor.
pub fn parse_reply_counts(
    b: &[u8; REPLY_COUNTS_BYTES],
    descriptor: &ExternalDescriptor,
) -> Result<ReplyCounts, String> {
    let keypoints = u32_at(b, 0);
    let descriptor_length = u32_at(b, 4);
    let detector_ms = f64::from_le_bytes(b[8..16].try_into().unwrap_or([0; 8]));
    if keypoints > MAX_KEYPOINTS {
        return Err(format!(
            "reply announces {keypoints} keypoints (at most {MAX_KEYPOINTS}): garbage?"
        ));
    }
    if descriptor_length != descriptor.length {
        return Err(format!(
            "reply has descriptors of length {descriptor_length}; the handshake declared {}",
            descriptor.length
        ));
    }
    if !(detector_ms.is_finite() && detector_ms >= 0.0) {
        return Err(format!(
            "reply gives the detector's time as {detector_ms} ms (finite and ≥ 0 expected)"
        ));
    }
    Ok(ReplyCounts {
        keypoints,
        descriptor_length,
        detector_ms,
    })
}

/// Decodes `count` keypoints and checks each lies in a `width` × `height` image (the area
/// [-0.5, width - 0.5] × [-0.5, height - 0.5] under OpenCV's pixel-centre convention) with
/// finite size, angle and response.
pub fn decode_keypoints(
    b: &[u8],
    count: usize,
    width: u32,
    height: u32,
) -> Result<Vec<Keypoint>, String> {
    let (max_x, max_y) = (width as f32 - 0.5, height as f32 - 0.5);
    let mut out = Vec::with_capacity(count);
    for (i, k) in b.chunks_exact(KEYPOINT_BYTES).take(count).enumerate() {
        let kp = Keypoint {
            x: f32_at(k, 0),
            y: f32_at(k, 4),
            size: f32_at(k, 8),
            angle: f32_at(k, 12),
            response: f32_at(k, 16),
            octave: u32_at(k, 20) as i32,
            class_id: -1,
        };
        let inside = (-0.5..=max_x).contains(&kp.x) && (-0.5..=max_y).contains(&kp.y);
        let finite = kp.size.is_finite() && kp.angle.is_finite() && kp.response.is_finite();
        if !inside || !finite || kp.size < 0.0 {
            let what = if !(kp.x.is_finite() && kp.y.is_finite()) {
                "a non-finite position".to_string()
            } else if !inside {
                format!("a position outside the {width}×{height} image")
            } else {
                "a non-finite or negative size, angle or response".to_string()
            };
            return Err(format!(
                "keypoint {i} has {what}: x {}, y {}, size {}, angle {}, response {}",
                kp.x, kp.y, kp.size, kp.angle, kp.response
            ));
        }
        out.push(kp);
    }
    Ok(out)
}

/// Decodes `count` descriptor rows of the handshake's kind and length (float rows must be
/// finite).
pub fn decode_descriptors(
    mut b: Vec<u8>,
    count: usize,
    descriptor: &ExternalDescriptor,
) -> Result<Descriptors, String> {
    let length = descriptor.length as usize;
    match descriptor.kind {
        ExternalDescriptorKind::Binary => {
            b.truncate(count * length);
            Ok(Descriptors::Binary {
                data: b,
                bytes_per_row: length,
            })
        }
        ExternalDescriptorKind::Float => {
            let data: Vec<f32> = b[..count * length * 4]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "descriptor {} has a non-finite value {} at element {}",
                    i / length,
                    data[i],
                    i % length
                ));
            }
            Ok(Descriptors::Float { data, dims: length })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn float64() -> ExternalDescriptor {
        ExternalDescriptor {
            kind: ExternalDescriptorKind::Float,
            length: 64,
            norm: None,
        }
    }

    #[test]
    fn a_handshake_parses_and_an_unknown_version_is_named() {
        let h = parse_handshake(
            br#"{"protocol": "vobench-detector", "version": 1, "name": "tiny", "descriptor": {"kind": "float", "length": 64, "norm": "l2"}}
"#,
        )
        .unwrap();
        assert_eq!(h.name, "tiny");
        assert_eq!(h.descriptor.length, 64);
        let e = parse_handshake(br#"{"protocol": "vobench-detector", "version": 7}"#).unwrap_err();
        assert!(
            e.contains("version 7") && e.contains("speaks version 1"),
            "{e}"
        );
        let e = parse_handshake(b"hello\n").unwrap_err();
        assert!(e.contains("not JSON") && e.contains("hello"), "{e}");
        let e = parse_handshake(
            br#"{"protocol": "vobench-detector", "version": 1, "name": "t", "descriptor": {"kind": "binary", "length": 32, "norm": "l2"}}"#,
        )
        .unwrap_err();
        assert!(e.contains("hamming, not l2"), "{e}");
    }

    #[test]
    fn the_request_header_is_little_endian_in_the_documented_order() {
        let h = request_header(3, 1241, 376, 1);
        assert_eq!(&h[..4], b"VBIM");
        assert_eq!(u32_at(&h, 4), 3);
        assert_eq!(u32_at(&h, 8), 1241);
        assert_eq!(u32_at(&h, 12), 376);
        assert_eq!(u32_at(&h, 16), 1);
    }

    #[test]
    fn a_reply_prefix_checks_magic_sequence_and_status() {
        let mut b = [0u8; 12];
        b[..4].copy_from_slice(b"VBKP");
        b[4..8].copy_from_slice(&5u32.to_le_bytes());
        assert_eq!(parse_reply_prefix(&b, 5), Ok(ReplyStatus::Keypoints));
        assert!(parse_reply_prefix(&b, 6)
            .unwrap_err()
            .contains("expected 6"));
        b[8] = 1;
        assert_eq!(parse_reply_prefix(&b, 5), Ok(ReplyStatus::Failed));
        b[8] = 9;
        assert!(parse_reply_prefix(&b, 5).unwrap_err().contains("status 9"));
        let e = parse_reply_prefix(b"hello world\n", 0).unwrap_err();
        assert!(e.contains("hello world") && e.contains("print()"), "{e}");
    }

    #[test]
    fn counts_above_the_limit_a_changed_length_and_a_bad_time_are_refused() {
        let counts = |n: u32, len: u32, ms: f64| {
            let mut b = [0u8; 16];
            b[..4].copy_from_slice(&n.to_le_bytes());
            b[4..8].copy_from_slice(&len.to_le_bytes());
            b[8..].copy_from_slice(&ms.to_le_bytes());
            parse_reply_counts(&b, &float64())
        };
        let ok = counts(10, 64, 1.5).unwrap();
        assert_eq!(
            ok.keypoint_bytes() + ok.descriptor_bytes(&float64()),
            10 * (24 + 256)
        );
        assert!(counts(MAX_KEYPOINTS + 1, 64, 0.0)
            .unwrap_err()
            .contains("garbage"));
        let e = counts(10, 32, 0.0).unwrap_err();
        assert!(e.contains("length 32") && e.contains("declared 64"), "{e}");
        assert!(counts(1, 64, f64::NAN).is_err());
        assert!(counts(1, 64, -1.0).is_err());
    }

    fn keypoint_bytes(x: f32, y: f32, size: f32) -> Vec<u8> {
        [x, y, size, -1.0, 0.5]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .chain(2i32.to_le_bytes())
            .collect()
    }

    #[test]
    fn keypoints_decode_and_the_first_bad_one_is_named() {
        let b: Vec<u8> = [keypoint_bytes(0.0, 0.0, 7.0), keypoint_bytes(9.5, 4.5, 7.0)].concat();
        let k = decode_keypoints(&b, 2, 10, 5).unwrap();
        assert_eq!(k[1].x, 9.5);
        assert_eq!(k[1].octave, 2);
        assert_eq!(k[1].response, 0.5);
        let e = decode_keypoints(
            &[b.clone(), keypoint_bytes(10.0, 1.0, 7.0)].concat(),
            3,
            10,
            5,
        )
        .unwrap_err();
        assert!(
            e.contains("keypoint 2") && e.contains("outside the 10×5"),
            "{e}"
        );
        let e = decode_keypoints(&keypoint_bytes(f32::NAN, 1.0, 7.0), 1, 10, 5).unwrap_err();
        assert!(e.contains("non-finite position"), "{e}");
        let e = decode_keypoints(&keypoint_bytes(1.0, 1.0, f32::INFINITY), 1, 10, 5).unwrap_err();
        assert!(e.contains("size"), "{e}");
    }

    #[test]
    fn float_descriptors_must_be_finite() {
        let d = ExternalDescriptor {
            kind: ExternalDescriptorKind::Float,
            length: 2,
            norm: None,
        };
        let b: Vec<u8> = [1.0f32, 2.0, 3.0, f32::NAN]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let e = decode_descriptors(b.clone(), 2, &d).unwrap_err();
        assert!(e.contains("descriptor 1") && e.contains("element 1"), "{e}");
        let ok = decode_descriptors(b[..8].to_vec(), 1, &d).unwrap();
        assert_eq!(
            ok,
            Descriptors::Float {
                data: vec![1.0, 2.0],
                dims: 2
            }
        );
    }
}
