//! RGBA8 images: what an offscreen render returns, PNG in and out, and the
//! tolerant comparison that snapshot tests use.

use std::path::Path;

use super::RenderError;

/// An sRGB RGBA8 image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba: Vec<u8>,
}

/// How two images of the same size differ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diff {
    /// Share of pixels whose largest channel difference exceeds the threshold.
    pub differing_share: f64,
    /// Largest channel difference anywhere.
    pub max_delta: u8,
    /// Mean absolute channel difference.
    pub mean_delta: f64,
}

impl Image {
    /// The pixel at column `x`, row `y` (clamped to the image).
    #[must_use]
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let x = x.min(self.width.saturating_sub(1));
        let y = y.min(self.height.saturating_sub(1));
        let i = 4 * (y as usize * self.width as usize + x as usize);
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]]
    }

    /// Encodes the image as PNG.
    ///
    /// # Errors
    /// When the encoder fails.
    pub fn to_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&self.rgba)?;
        writer.finish()?;
        Ok(out)
    }

    /// Writes the image as a PNG file, atomically (a temporary file renamed into place).
    ///
    /// # Errors
    /// [`RenderError::Png`] naming the path.
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        let fail = |message: String| RenderError::Png { path: path.to_path_buf(), message };
        let bytes = self.to_png().map_err(|e| fail(e.to_string()))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| fail(e.to_string()))?;
        }
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        std::fs::write(&tmp, &bytes).map_err(|e| fail(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| fail(e.to_string()))
    }

    /// Reads a PNG file (any 8-bit colour type is converted to RGBA).
    ///
    /// # Errors
    /// [`RenderError::Png`] naming the path.
    pub fn load_png(path: &Path) -> Result<Self, RenderError> {
        let fail = |message: String| RenderError::Png { path: path.to_path_buf(), message };
        let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::ALPHA);
        let mut reader = decoder.read_info().map_err(|e| fail(e.to_string()))?;
        let size = reader.output_buffer_size().ok_or_else(|| fail("image too large".into()))?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(|e| fail(e.to_string()))?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(fail(format!("{:?} bits per channel, expected 8", info.bit_depth)));
        }
        buf.truncate(info.buffer_size());
        let rgba = match info.color_type {
            png::ColorType::Rgba => buf,
            png::ColorType::Rgb => buf.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect(),
            png::ColorType::GrayscaleAlpha => buf.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0], p[1]]).collect(),
            png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g, 255]).collect(),
            png::ColorType::Indexed => return Err(fail("an indexed PNG after expansion".into())),
        };
        Ok(Self { width: info.width, height: info.height, rgba })
    }

    /// Compares with another image of the same size; a pixel differs when
    /// one of its channels is more than `threshold` apart. `None` when the
    /// sizes differ.
    #[must_use]
    pub fn diff(&self, other: &Image, threshold: u8) -> Option<Diff> {
        if (self.width, self.height) != (other.width, other.height) {
            return None;
        }
        let mut differing = 0usize;
        let mut max_delta = 0u8;
        let mut sum = 0u64;
        for (a, b) in self.rgba.chunks_exact(4).zip(other.rgba.chunks_exact(4)) {
            let d = (0..4).map(|i| a[i].abs_diff(b[i])).max().unwrap_or(0);
            sum += (0..4).map(|i| u64::from(a[i].abs_diff(b[i]))).sum::<u64>();
            max_delta = max_delta.max(d);
            differing += usize::from(d > threshold);
        }
        let pixels = (self.width as usize * self.height as usize).max(1);
        Some(Diff { differing_share: differing as f64 / pixels as f64, max_delta, mean_delta: sum as f64 / (4 * pixels) as f64 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_diff() {
        let dir = tempfile::tempdir().unwrap();
        let rgba: Vec<u8> = (0..(7 * 5 * 4)).map(|i| (i * 37 % 256) as u8).collect();
        let img = Image { width: 7, height: 5, rgba };
        let path = dir.path().join("sub/a.png");
        img.save_png(&path).unwrap();
        let back = Image::load_png(&path).unwrap();
        assert_eq!(back, img);
        let d = img.diff(&back, 0).unwrap();
        assert_eq!((d.differing_share, d.max_delta), (0.0, 0));
        let mut other = img.clone();
        other.rgba[0] = other.rgba[0].wrapping_add(100);
        let d = img.diff(&other, 10).unwrap();
        assert!((d.differing_share - 1.0 / 35.0).abs() < 1e-12 && d.max_delta == 100);
        assert!(img.diff(&Image { width: 1, height: 1, rgba: vec![0; 4] }, 0).is_none());
        let err = Image::load_png(&dir.path().join("missing.png")).unwrap_err().to_string();
        assert!(err.contains("missing.png"), "{err}");
    }
}
