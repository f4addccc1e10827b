//! SVG plots to PNG with resvg (text in the system's fonts; without any, the
//! PNG has the curves and no labels, the SVG beside it keeps them).

use std::path::Path;
use std::sync::Arc;

use resvg::{tiny_skia, usvg};

/// Rasterises the SVG file `svg` to the PNG file `png`, written atomically.
pub fn svg_to_png(svg: &Path, png: &Path) -> Result<(), String> {
    let data = std::fs::read(svg).map_err(|e| format!("{}: {e}", svg.display()))?;
    let mut fonts = usvg::fontdb::Database::new();
    fonts.load_system_fonts();
    // fontdb maps "sans-serif" to Arial, which Debian does not ship: take the first
    // sans family that is installed.
    let installed = |name: &str| fonts.faces().any(|f| f.families.iter().any(|(family, _)| family == name));
    let family = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "Arial"].into_iter().find(|f| installed(f));
    let mut options = usvg::Options::default();
    if let Some(family) = family {
        fonts.set_sans_serif_family(family);
        options.font_family = family.to_string();
    }
    options.fontdb = Arc::new(fonts);
    let tree = usvg::Tree::from_data(&data, &options).map_err(|e| format!("{}: {e}", svg.display()))?;
    let size = tree.size().to_int_size();
    let mut pixmap =
        tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| format!("{}: empty image", svg.display()))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let bytes = pixmap.encode_png().map_err(|e| format!("{}: {e}", png.display()))?;
    espelho_output::write_atomically(png, |w| std::io::Write::write_all(w, &bytes))
        .map_err(|e| format!("{}: cannot write: {e}", png.display()))
}
