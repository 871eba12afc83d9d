//! RGB images to PNG files.

use std::path::Path;

use super::FileError;

/// Writes `rgb` (row-major, 3 bytes per pixel) as an 8-bit RGB PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), FileError> {
    let err = |e: &dyn std::fmt::Display| FileError::new(path, e);
    let file = std::fs::File::create(path).map_err(|e| err(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| err(&e))?;
    writer.write_image_data(rgb).map_err(|e| err(&e))?;
    writer.finish().map_err(|e| err(&e))
}
