//! Diffuse texture maps (`map_Kd`), by texture modulation: the first pass uses a
//! textured material's mean reflectance, and what is seen at a point is its
//! interpolated radiance times the texel over the mean ([`Texture::modulation`]),
//! the standard radiosity treatment of texture [CCWG88 §5; Cohen & Wallace 1993, §10].

use std::path::{Path, PathBuf};

/// A decoded texture: linear RGB texels, top row first, and their mean.
#[derive(Clone)]
pub struct Texture {
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Linear reflectance per texel (sRGB decoded), row-major from the top.
    texels: Vec<[f32; 3]>,
    /// The mean texel, per channel: the reflectance factor the first pass uses.
    pub mean: [f64; 3],
}

impl std::fmt::Debug for Texture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Texture")
            .field("path", &self.path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("mean", &self.mean)
            .finish_non_exhaustive()
    }
}

/// The linear value of an 8-bit sRGB-encoded channel (IEC 61966-2-1).
pub fn srgb_to_linear(encoded: u8) -> f32 {
    let c = encoded as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Texture {
    /// Decodes a PNG or JPEG file's bytes (8-bit channels are taken as sRGB, 16-bit as
    /// linear; alpha is ignored). `path` names it in messages.
    pub fn decode(path: &Path, bytes: &[u8]) -> Result<Texture, String> {
        let image = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
        let (width, height) = (image.width(), image.height());
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        let texels: Vec<[f32; 3]> = match image {
            image::DynamicImage::ImageRgb16(_)
            | image::DynamicImage::ImageRgba16(_)
            | image::DynamicImage::ImageLuma16(_) => {
                image.to_rgb16().pixels().map(|p| p.0.map(|c| c as f32 / 65535.0)).collect()
            }
            _ => image.to_rgb8().pixels().map(|p| p.0.map(srgb_to_linear)).collect(),
        };
        let n = texels.len() as f64;
        let mean = [0, 1, 2].map(|c| texels.iter().map(|t| t[c] as f64).sum::<f64>() / n);
        Ok(Texture { path: path.to_path_buf(), width, height, texels, mean })
    }

    /// A texture from linear texels (row-major from the top), for tests and generated scenes.
    /// Precondition: `texels.len() == width × height`, both positive.
    pub fn from_texels(width: u32, height: u32, texels: Vec<[f32; 3]>) -> Texture {
        let n = texels.len() as f64;
        let mean = [0, 1, 2].map(|c| texels.iter().map(|t| t[c] as f64).sum::<f64>() / n);
        Texture { path: PathBuf::from("(memory)"), width, height, texels, mean }
    }

    /// The texel at texture coordinates (u, v), bilinear, repeating outside [0, 1)
    /// (v = 0 is the bottom row, as OBJ's `vt` has it).
    pub fn at(&self, uv: [f64; 2]) -> [f64; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv[0].rem_euclid(1.0) * w as f64 - 0.5;
        let y = (1.0 - uv[1].rem_euclid(1.0)) * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let texel = |i: i64, j: i64| self.texels[(j.rem_euclid(h) * w + i.rem_euclid(w)) as usize];
        let (i, j) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (texel(i, j), texel(i + 1, j), texel(i, j + 1), texel(i + 1, j + 1));
        [0, 1, 2].map(|k| {
            let top = a[k] as f64 * (1.0 - fx) + b[k] as f64 * fx;
            let bottom = c[k] as f64 * (1.0 - fx) + d[k] as f64 * fx;
            top * (1.0 - fy) + bottom * fy
        })
    }

    /// The texel at (u, v) over the mean, per channel (1 where the mean is 0): what
    /// multiplies the radiance interpolated from the first pass, and the mean
    /// reflectance, at a point of a textured surface.
    pub fn modulation(&self, uv: [f64; 2]) -> [f64; 3] {
        let t = self.at(uv);
        [0, 1, 2].map(|c| if self.mean[c] > 0.0 { t[c] / self.mean[c] } else { 1.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_is_bilinear_repeats_and_has_v_up() {
        // 2 × 2: top row black, white; bottom row red, blue.
        let t = Texture::from_texels(2, 2, vec![[0.0; 3], [1.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(t.mean, [0.5, 0.25, 0.5]);
        // Texel centres: (0.25, 0.75) is the top-left texel, (0.25, 0.25) the bottom-left.
        assert_eq!(t.at([0.25, 0.75]), [0.0; 3]);
        assert_eq!(t.at([0.25, 0.25]), [1.0, 0.0, 0.0]);
        assert_eq!(t.at([1.25, -0.75]), [1.0, 0.0, 0.0], "repeats");
        // Halfway between the two top texels.
        assert_eq!(t.at([0.5, 0.75]), [0.5, 0.5, 0.5]);
        // Modulation over the mean: white over a mean of (0.5, 0.25, 0.5).
        assert_eq!(t.modulation([0.75, 0.75]), [2.0, 4.0, 2.0]);
    }

    #[test]
    fn srgb_decoding_matches_the_standard() {
        assert_eq!(srgb_to_linear(0), 0.0);
        assert_eq!(srgb_to_linear(255), 1.0);
        assert!((srgb_to_linear(188) - 0.5029).abs() < 1e-3);
    }
}
