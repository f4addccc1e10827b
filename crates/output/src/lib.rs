//! Writers for espelho's outputs. Each writes to a temporary file in the
//! destination's directory and renames it into place, so an interrupted or
//! failed write never leaves a partial file over a good one.

use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `path` atomically: `write` fills a temporary in the same directory, which is then renamed.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut temp = tempfile::Builder::new().prefix(".espelho-").suffix(".tmp").tempfile_in(dir)?;
    {
        let mut writer = BufWriter::new(temp.as_file_mut());
        write(&mut writer)?;
        writer.flush()?;
    }
    temp.as_file().sync_all()?;
    // Temporaries are created private (0600); outputs are ordinary files.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        temp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    temp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Linear radiance to an OpenEXR file with float32 channels R, G, B.
pub fn write_exr(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> std::io::Result<()> {
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let [r, g, b] = pixels[p.y() * width as usize + p.x()];
        (r, g, b)
    });
    let image = Image::from_channels((width as usize, height as usize), channels);
    write_atomically(path, |w| {
        let mut buffer = std::io::Cursor::new(Vec::new());
        image.write().non_parallel().to_buffered(&mut buffer).map_err(|e| std::io::Error::other(e.to_string()))?;
        w.write_all(buffer.get_ref())
    })
}

/// Reads the R, G, B channels of an OpenEXR file's first layer: (width, height, pixels row by row).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), String> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| (resolution.width(), vec![[0f32; 3]; resolution.width() * resolution.height()]),
        |(width, pixels): &mut (usize, Vec<[f32; 3]>), p: Vec2<usize>, (r, g, b, _a): (f32, f32, f32, f32)| {
            pixels[p.y() * *width + p.x()] = [r, g, b]
        },
    )
    .map_err(|e| format!("{}: cannot read as OpenEXR: {e}", path.display()))?;
    let size = image.layer_data.size;
    Ok((size.0 as u32, size.1 as u32, image.layer_data.channel_data.pixels.1))
}

/// An 8-bit RGB image to a PNG file.
pub fn write_png8(path: &Path, width: u32, height: u32, pixels: &[[u8; 3]]) -> std::io::Result<()> {
    let bytes: Vec<u8> = pixels.iter().flatten().copied().collect();
    write_atomically(path, |w| {
        image::codecs::png::PngEncoder::new(w)
            .write_image(&bytes, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| std::io::Error::other(e.to_string()))
    })
}

/// The sRGB transfer function of a linear value in [0, 1].
pub fn srgb_encode(linear: f64) -> f64 {
    let x = linear.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// A linear radiance value to an 8-bit sRGB value after scaling by 2^`exposure`.
pub fn to_srgb8(linear: f64, exposure: f64) -> u8 {
    (srgb_encode(linear * exposure.exp2()) * 255.0).round() as u8
}

/// Linear radiance to an 8-bit sRGB PNG, scaled by 2^`exposure` and clamped.
pub fn write_png(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]], exposure: f64) -> std::io::Result<()> {
    let bytes: Vec<u8> = pixels.iter().flat_map(|p| p.map(|c| to_srgb8(c as f64, exposure))).collect();
    write_atomically(path, |w| {
        image::codecs::png::PngEncoder::new(w)
            .write_image(&bytes, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| std::io::Error::other(e.to_string()))
    })
}

use image::ImageEncoder;

/// A mesh vertex for the PLY file.
#[derive(Debug, Clone, Copy)]
pub struct PlyVertex {
    pub position: [f64; 3],
    pub normal: [f64; 3],
    /// Linear radiance.
    pub radiance: [f64; 3],
}

/// The solved mesh as ASCII PLY: `x y z nx ny nz radiance_r radiance_g radiance_b`
/// (float) and `red green blue` (uchar, sRGB after 2^`exposure`), faces as `vertex_indices`.
pub fn write_ply(path: &Path, vertices: &[PlyVertex], faces: &[[u32; 3]], exposure: f64) -> std::io::Result<()> {
    write_atomically(path, |w| {
        writeln!(
            w,
            "ply\nformat ascii 1.0\ncomment espelho solved mesh: radiance is linear (L = B/pi), colours are sRGB"
        )?;
        writeln!(w, "element vertex {}", vertices.len())?;
        for p in ["x", "y", "z", "nx", "ny", "nz", "radiance_r", "radiance_g", "radiance_b"] {
            writeln!(w, "property float {p}")?;
        }
        writeln!(w, "property uchar red\nproperty uchar green\nproperty uchar blue")?;
        writeln!(w, "element face {}\nproperty list uchar int vertex_indices\nend_header", faces.len())?;
        for v in vertices {
            let [r, g, b] = v.radiance.map(|c| to_srgb8(c, exposure));
            writeln!(
                w,
                "{} {} {} {} {} {} {} {} {} {r} {g} {b}",
                v.position[0] as f32,
                v.position[1] as f32,
                v.position[2] as f32,
                v.normal[0] as f32,
                v.normal[1] as f32,
                v.normal[2] as f32,
                v.radiance[0] as f32,
                v.radiance[1] as f32,
                v.radiance[2] as f32
            )?;
        }
        for f in faces {
            writeln!(w, "3 {} {} {}", f[0], f[1], f[2])?;
        }
        Ok(())
    })
}

/// What [`read_ply_radiance`] reads of a solved mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyRadiance {
    pub positions: Vec<[f64; 3]>,
    /// Linear radiance per vertex.
    pub radiance: Vec<[f64; 3]>,
}

/// The vertex positions and linear radiance of an ASCII PLY that [`write_ply`] wrote
/// (properties found by name, so other writers' extra properties are fine).
pub fn read_ply_radiance(path: &Path) -> Result<PlyRadiance, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let at = |line: usize, what: String| format!("{}:{}: {what}", path.display(), line + 1);
    let mut lines = text.lines().enumerate();
    if lines.next().map(|(_, l)| l.trim()) != Some("ply") {
        return Err(format!("{}: not a PLY file (no `ply` on the first line)", path.display()));
    }
    let (mut vertices, mut properties, mut in_vertex) = (None, Vec::new(), false);
    for (n, line) in lines.by_ref() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", format, ..] if *format != "ascii" => {
                return Err(at(n, format!("expected an ASCII PLY, found format `{format}`")))
            }
            ["element", "vertex", count] => {
                vertices = Some(count.parse::<usize>().map_err(|_| at(n, format!("bad vertex count `{count}`")))?);
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", _, name] if in_vertex => properties.push(name.to_string()),
            ["end_header"] => break,
            _ => {}
        }
    }
    let count = vertices.ok_or_else(|| format!("{}: no `element vertex` in the header", path.display()))?;
    let index = |name: &str| {
        properties
            .iter()
            .position(|p| p == name)
            .ok_or_else(|| format!("{}: no vertex property `{name}`", path.display()))
    };
    let columns = ["x", "y", "z", "radiance_r", "radiance_g", "radiance_b"].map(index);
    let mut ids = [0usize; 6];
    for (id, column) in ids.iter_mut().zip(columns) {
        *id = column?;
    }
    let (mut positions, mut radiance) = (Vec::with_capacity(count), Vec::with_capacity(count));
    for _ in 0..count {
        let (n, line) =
            lines.next().ok_or_else(|| format!("{}: the file ends before its {count} vertices", path.display()))?;
        let values: Vec<&str> = line.split_whitespace().collect();
        let value = |k: usize| -> Result<f64, String> {
            let word = values.get(ids[k]).ok_or_else(|| at(n, format!("expected {} values", properties.len())))?;
            word.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| at(n, format!("expected a finite number, found `{word}`")))
        };
        positions.push([value(0)?, value(1)?, value(2)?]);
        radiance.push([value(3)?, value(4)?, value(5)?]);
    }
    Ok(PlyRadiance { positions, radiance })
}

/// Any serialisable value as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_endpoints_and_exposure() {
        assert_eq!(to_srgb8(0.0, 0.0), 0);
        assert_eq!(to_srgb8(1.0, 0.0), 255);
        assert_eq!(to_srgb8(0.5, 1.0), 255);
        assert_eq!(to_srgb8(0.5, 0.0), 188);
    }

    #[test]
    fn ply_radiance_round_trips_and_bad_files_are_located_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.ply");
        let vertices = [
            PlyVertex { position: [0.0, 1.0, 2.0], normal: [0.0, 1.0, 0.0], radiance: [0.5, 0.25, 4.0] },
            PlyVertex { position: [3.0, 4.0, 5.0], normal: [0.0, 1.0, 0.0], radiance: [0.0, 1.0, 2.0] },
        ];
        write_ply(&path, &vertices, &[[0, 1, 1]], 0.0).unwrap();
        let read = read_ply_radiance(&path).unwrap();
        assert_eq!(read.positions, vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]);
        assert_eq!(read.radiance, vec![[0.5, 0.25, 4.0], [0.0, 1.0, 2.0]]);
        let text = std::fs::read_to_string(&path).unwrap().replace("0.25", "nan");
        std::fs::write(&path, text).unwrap();
        let e = read_ply_radiance(&path).unwrap_err();
        assert!(e.contains("m.ply:20: expected a finite number, found `nan`"), "{e}");
        std::fs::write(&path, "ply\nformat binary_little_endian 1.0\nend_header\n").unwrap();
        assert!(read_ply_radiance(&path).unwrap_err().contains("expected an ASCII PLY"));
    }

    #[test]
    fn exr_round_trips_and_replaces_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let pixels = vec![[0.25f32, 1.5, 1e-3], [2.0, 0.0, 7.0]];
        write_exr(&path, 2, 1, &pixels).unwrap();
        assert_eq!(read_exr(&path).unwrap(), (2, 1, pixels));
        // No temporary left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
