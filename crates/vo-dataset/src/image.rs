use std::io::BufWriter;
use std::path::Path;

use crate::DatasetError;

/// An 8-bit grayscale image, row-major, `width × height` bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct GrayImage {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// The pixels, row by row.
    pub data: Vec<u8>,
}

impl std::fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GrayImage({}x{})", self.width, self.height)
    }
}

impl GrayImage {
    /// An image of one value.
    pub fn filled(width: u32, height: u32, value: u8) -> Self {
        Self {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }

    /// (width, height) in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The value at column `x`, row `y`; panics outside the image.
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.data[y as usize * self.width as usize + x as usize]
    }
}

/// The largest image accepted (pixels): 8192 × 8192, eight times the paper's largest resolution
/// (3840 × 2160, Table 4). The decoder's RGBA buffer then stays within 256 MiB.
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;

/// ITU-R BT.601 luma, the weights OpenCV's `cvtColor(…, COLOR_RGB2GRAY)` uses: how a colour
/// image is read as gray.
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    (0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b)).round() as u8
}

/// Reads a PNG (gray, gray+alpha, RGB, RGBA, palette; 8 or 16 bit) as 8-bit grayscale.
/// Colour images are converted with BT.601 luma; 16-bit samples keep their high byte.
pub fn load_gray_png(path: &Path) -> Result<GrayImage, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    decode_gray_png(&bytes, path)
}

/// Decodes PNG bytes as [`load_gray_png`] does; `path` only names the source in errors. The
/// png crate's default limit (64 MiB of decoded data) refuses a header that claims a huge image.
pub fn decode_gray_png(bytes: &[u8], path: &Path) -> Result<GrayImage, DatasetError> {
    let image_error = |reason: String| DatasetError::Image {
        path: path.to_path_buf(),
        reason,
    };
    if bytes.is_empty() {
        return Err(DatasetError::EmptyImage {
            path: path.to_path_buf(),
        });
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder
        .read_info()
        .map_err(|e| image_error(format!("not a readable PNG ({e})")))?;
    // The header's size is checked before the output buffer is allocated: the png crate's
    // memory limit does not cover that buffer, so a 100-byte file could claim gigabytes.
    let (width, height) = (reader.info().width, reader.info().height);
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(image_error(format!(
            "the header claims {width}x{height} pixels, more than the {MAX_IMAGE_PIXELS} accepted"
        )));
    }
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| image_error(format!("truncated or corrupt PNG data ({e})")))?;
    buf.truncate(info.buffer_size());
    let (width, height) = (info.width, info.height);
    let pixels = width as usize * height as usize;
    let data = match info.color_type {
        png::ColorType::Grayscale => buf,
        png::ColorType::GrayscaleAlpha => buf.chunks_exact(2).map(|p| p[0]).collect(),
        png::ColorType::Rgb => buf
            .chunks_exact(3)
            .map(|p| luma(p[0], p[1], p[2]))
            .collect(),
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .map(|p| luma(p[0], p[1], p[2]))
            .collect(),
        png::ColorType::Indexed => {
            return Err(image_error("palette image was not expanded".into()));
        }
    };
    if data.len() != pixels {
        return Err(image_error(format!(
            "decoded {} pixels for a {width}x{height} image",
            data.len()
        )));
    }
    Ok(GrayImage {
        width,
        height,
        data,
    })
}

/// Writes an 8-bit grayscale PNG atomically (temporary file, then rename).
pub fn save_gray_png(path: &Path, image: &GrayImage) -> Result<(), DatasetError> {
    let bytes = encode_gray_png(path, image)?;
    crate::write_atomic(path, &bytes)
}

/// The bytes of an 8-bit grayscale PNG of `image`, to be written to `path` (which names
/// errors): encoding and writing apart, so a writer of many images can encode on several
/// threads and wait for the disk on another.
pub fn encode_gray_png(path: &Path, image: &GrayImage) -> Result<Vec<u8>, DatasetError> {
    encode_png(
        path,
        image.width,
        image.height,
        &image.data,
        png::ColorType::Grayscale,
    )
}

/// The bytes of an 8-bit RGB PNG of `width`×`height` pixels, `rgb` interleaved row-major (as
/// [`encode_gray_png`]; `path` names errors).
pub fn encode_rgb_png(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> Result<Vec<u8>, DatasetError> {
    if rgb.len() != 3 * width as usize * height as usize {
        return Err(DatasetError::Image {
            path: path.to_path_buf(),
            reason: format!("{} bytes for a {width}x{height} RGB image", rgb.len()),
        });
    }
    encode_png(path, width, height, rgb, png::ColorType::Rgb)
}

fn encode_png(
    path: &Path,
    width: u32,
    height: u32,
    data: &[u8],
    colour: png::ColorType,
) -> Result<Vec<u8>, DatasetError> {
    let mut bytes = Vec::with_capacity(data.len() / 2);
    {
        let mut encoder = png::Encoder::new(BufWriter::new(&mut bytes), width, height);
        encoder.set_color(colour);
        encoder.set_depth(png::BitDepth::Eight);
        // Fast compression: synthetic sequences write thousands of frames.
        encoder.set_compression(png::Compression::Fast);
        let encode_error = |e: png::EncodingError| DatasetError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let mut writer = encoder.write_header().map_err(encode_error)?;
        writer.write_image_data(data).map_err(encode_error)?;
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_png_reads_back_as_its_luma() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.png");
        let rgb: Vec<u8> = (0..2 * 3 * 3).map(|i| (i * 37 % 256) as u8).collect();
        let bytes = encode_rgb_png(&path, 3, 2, &rgb).unwrap();
        std::fs::write(&path, bytes).unwrap();
        let gray = load_gray_png(&path).unwrap();
        let expected: Vec<u8> = rgb.chunks(3).map(|p| luma(p[0], p[1], p[2])).collect();
        assert_eq!(gray.data, expected);
        assert!(encode_rgb_png(&path, 3, 3, &rgb).is_err());
    }

    #[test]
    fn png_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let mut img = GrayImage::filled(7, 3, 9);
        img.data[5] = 200;
        save_gray_png(&path, &img).unwrap();
        assert_eq!(load_gray_png(&path).unwrap(), img);
    }

    /// Found by the `png` fuzz target: a 600-byte file whose header claims 32 × 3 019 964 424
    /// 16-bit pixels made the decoder allocate a 96 GB buffer and abort.
    #[test]
    fn huge_header_dimensions_are_refused_before_allocating() {
        let bytes = include_bytes!("../testdata/fuzz-regressions/png-header-claims-96-gb.png");
        let err = decode_gray_png(bytes, Path::new("f.png"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("f.png") && err.contains("header claims 32x3019964424"),
            "{err}"
        );
    }

    #[test]
    fn empty_file_is_named_as_such() {
        let err = decode_gray_png(b"", Path::new("e.png")).unwrap_err();
        assert!(matches!(err, DatasetError::EmptyImage { .. }), "{err}");
    }

    #[test]
    fn rgb_png_becomes_luma() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgb.png");
        let file = std::fs::File::create(&path).unwrap();
        let mut enc = png::Encoder::new(file, 2, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[255, 0, 0, 0, 0, 255]).unwrap();
        drop(w);
        let img = load_gray_png(&path).unwrap();
        assert_eq!(img.data, vec![76, 29]);
    }
}
