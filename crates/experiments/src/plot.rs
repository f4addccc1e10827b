//! The experiments' plots: log-log charts written as SVG with plotters
//! ([`log_log_svg`], [`curve`]), and SVG rasterised to PNG with resvg
//! ([`svg_to_png`]; text in the system's fonts: without any, the PNG has the curves
//! and no labels, the SVG beside it keeps them).

use std::path::Path;
use std::sync::Arc;

use plotters::prelude::*;
use resvg::{tiny_skia, usvg};

/// A log-log chart drawing into an SVG file.
pub type LogLogChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// What a log-log chart shows: its title, size, axis ranges, labels and their formats.
pub struct LogLog<'a> {
    pub title: String,
    pub size: (u32, u32),
    /// The data's extent on each axis ([`extent`]); the axes pad it by 1.5× in x and 2× in y.
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    /// Width of the y labels' area, in pixels.
    pub y_label_area: u32,
    pub x_format: &'a dyn Fn(&f64) -> String,
    pub y_format: &'a dyn Fn(&f64) -> String,
}

impl std::fmt::Debug for LogLog<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogLog").field("title", &self.title).field("size", &self.size).finish_non_exhaustive()
    }
}

/// Writes the chart `spec` to the SVG file `path` (through a temporary, renamed at the
/// end): the axes, what `draw` adds, and the legend of the labelled series.
pub fn log_log_svg(
    path: &Path,
    spec: &LogLog,
    draw: impl FnOnce(&mut LogLogChart) -> Result<(), String>,
) -> Result<(), String> {
    let temp = path.with_extension("svg.tmp");
    {
        let root = SVGBackend::new(&temp, spec.size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&spec.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(spec.y_label_area)
            .build_cartesian_2d(
                (spec.x_range.0 / 1.5..spec.x_range.1 * 1.5).log_scale(),
                (spec.y_range.0 / 2.0..spec.y_range.1 * 2.0).log_scale(),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(spec.x_desc)
            .y_desc(spec.y_desc)
            .x_label_formatter(spec.x_format)
            .y_label_formatter(spec.y_format)
            .draw()
            .map_err(|e| e.to_string())?;
        draw(&mut chart)?;
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    std::fs::rename(&temp, path).map_err(|e| e.to_string())
}

/// The smallest and largest of `values` ((∞, 0) when there are none).
pub fn extent(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values.into_iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// One labelled curve: a line through `points` and a dot of `radius` at each.
pub fn curve(
    chart: &mut LogLogChart,
    points: &[(f64, f64)],
    colour: RGBColor,
    label: &str,
    radius: i32,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(points.to_vec(), colour.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    chart.draw_series(points.iter().map(|&p| Circle::new(p, radius, colour.filled()))).map_err(|e| e.to_string())?;
    Ok(())
}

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
