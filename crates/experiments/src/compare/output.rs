//! What `compare` writes besides its images: the points and summary of every
//! method (`compare.json`), the table of points (`errors.csv`) and a page that shows
//! them (`report.html`).

use std::io::Write;
use std::path::Path;

use espelho_evaluate::Metrics;
use espelho_output::write_atomically;
use serde::Serialize;

use super::ReferenceInfo;

/// One point of a method's error-against-time curve.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Point {
    pub(super) method: &'static str,
    /// Shots of the first pass, or samples per pixel of the path tracer.
    pub(super) work: u64,
    pub(super) seconds: f64,
    pub(super) rays: u64,
    pub(super) metrics: Metrics,
    /// Mean LDR FLIP against the reference (as the PNGs show both).
    pub(super) flip: f64,
    /// The first pass's own estimate of its noise, where it makes one (`jacobi`: the
    /// relative RMS standard error of the vertices' reflected radiosity).
    pub(super) noise: Option<f64>,
}

/// `compare.json`.
#[derive(Serialize)]
pub(super) struct CompareReport<'a> {
    pub(super) scene: &'a str,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) budget_seconds: f64,
    /// The ray-casting backend every method ran over (`--backend`).
    pub(super) backend: &'a str,
    /// Worker threads every method ran on.
    pub(super) threads: usize,
    /// Whether the first-pass methods' images show the ambient term of what is left unshot (`--ambient`).
    pub(super) ambient: bool,
    pub(super) reference: &'a str,
    pub(super) reference_info: Option<ReferenceInfo>,
    /// What the reference's own noise adds, in expectation, to every relMSE against it
    /// (from its variance: compare's own reference, or `variance.exr` beside a given one).
    pub(super) reference_noise_rel_mse: Option<f64>,
    pub(super) methods: Vec<&'static str>,
    pub(super) skipped: Vec<String>,
    pub(super) points: &'a [Point],
    /// Per method: seconds to reach relMSE 0.01, or null, and the lowest relMSE reached.
    pub(super) summary: Vec<Summary>,
}

#[derive(Debug, Clone, Serialize)]
pub(super) struct Summary {
    pub(super) method: &'static str,
    pub(super) seconds_to_rel_mse_0_01: Option<f64>,
    pub(super) seconds_to_rel_mse_0_002: Option<f64>,
    pub(super) lowest_rel_mse: f64,
    /// The first pass's noise estimate at the method's last point, where it makes one.
    pub(super) noise: Option<f64>,
}

impl Summary {
    /// The seconds to relMSE 0.01 and 0.002 as table cells ("not reached" when not).
    pub(super) fn seconds_to_targets(&self) -> [String; 2] {
        [self.seconds_to_rel_mse_0_01, self.seconds_to_rel_mse_0_002]
            .map(|t| t.map_or("not reached".to_string(), |t| format!("{t:.2}")))
    }
}

/// A method's name as a file name: "two-pass flux, pixel direct" → "two-pass-flux-pixel-direct".
pub(super) fn slug(name: &str) -> String {
    name.replace(", ", "-").replace(' ', "-")
}

/// A CSV field, quoted (RFC 4180) when it holds a comma or a quote.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

pub(super) fn write_csv(path: &Path, points: &[Point]) -> std::io::Result<()> {
    write_atomically(path, |w| {
        writeln!(
            w,
            "method,work,seconds,rays,rmse,rel_mse,mean_abs_rel,rmse_r,rmse_g,rmse_b,rel_mse_r,rel_mse_g,rel_mse_b,flip,noise"
        )?;
        for q in points {
            let m = &q.metrics;
            writeln!(
                w,
                "{},{},{:.6},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{}",
                csv_field(q.method),
                q.work,
                q.seconds,
                q.rays,
                m.overall.rmse,
                m.overall.rel_mse,
                m.overall.mean_abs_rel,
                m.channels[0].rmse,
                m.channels[1].rmse,
                m.channels[2].rmse,
                m.channels[0].rel_mse,
                m.channels[1].rel_mse,
                m.channels[2].rel_mse,
                q.flip,
                q.noise.map_or(String::new(), |n| format!("{n:.6e}"))
            )?;
        }
        Ok(())
    })
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A self-contained page (opens from disk, no server): the plot, the table, the images.
pub(super) fn write_html(path: &Path, report: &CompareReport) -> std::io::Result<()> {
    write_atomically(path, |w| {
        writeln!(
            w,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>espelho compare: {}</title>",
            escape(report.scene)
        )?;
        writeln!(w, "<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}figure{{display:inline-block;margin:8px;text-align:center}}img{{image-rendering:pixelated}}</style></head><body>")?;
        writeln!(w, "<h1>One pass against two: {}</h1>", escape(report.scene))?;
        writeln!(
            w,
            "<p>{}×{} pixels, budget {:.0} s, backend <code>{}</code> on {} threads, reference <code>{}</code>{}.</p>",
            report.width,
            report.height,
            report.budget_seconds,
            escape(report.backend),
            report.threads,
            escape(report.reference),
            report
                .reference_noise_rel_mse
                .map_or(String::new(), |n| format!(", whose own noise adds about {n:.2e} to every relMSE"))
        )?;
        writeln!(w, "<img src=\"errors.svg\" alt=\"error against run time\" width=\"760\">")?;
        writeln!(
            w,
            "<h2>Summary</h2><table><tr><th>method</th><th>seconds to relMSE 0.01</th><th>seconds to relMSE 0.002</th><th>lowest relMSE</th><th>first pass's noise (relative RMS standard error)</th></tr>"
        )?;
        for s in &report.summary {
            let [t, t2] = s.seconds_to_targets();
            let noise = s.noise.map_or("—".to_string(), |n| format!("{n:.2e}"));
            writeln!(
                w,
                "<tr><td style=\"text-align:left\">{}</td><td>{t}</td><td>{t2}</td><td>{:.4}</td><td>{noise}</td></tr>",
                escape(s.method),
                s.lowest_rel_mse
            )?;
        }
        writeln!(w, "</table>")?;
        for s in &report.skipped {
            writeln!(w, "<p>Skipped: {}</p>", escape(s))?;
        }
        writeln!(w, "<h2>Images and error maps</h2><p>Error maps: |x − r|/(r + 0.01), log scale from 10⁻³ (blue) to 1 (red).</p>")?;
        writeln!(w, "<figure><img src=\"images/reference.png\" alt=\"reference\"><figcaption>reference</figcaption></figure><br>")?;
        for m in &report.methods {
            let f = slug(m);
            writeln!(
                w,
                "<figure><img src=\"images/{f}.png\" alt=\"{m}\"><figcaption>{m}</figcaption></figure><figure><img src=\"images/{f}-error.png\" alt=\"{m} error\"><figcaption>{m}: error</figcaption></figure><br>",
                m = escape(m)
            )?;
        }
        writeln!(w, "<p>Numbers behind every figure: <a href=\"compare.json\">compare.json</a>, <a href=\"errors.csv\">errors.csv</a>.</p>")?;
        // The page checks its own images once loaded: a missing one is named at the top,
        // and the count is left on <body> for tests (data-images, data-broken).
        writeln!(
            w,
            "<script>window.addEventListener('load',()=>{{const all=[...document.images];const broken=all.filter(i=>!(i.complete&&i.naturalWidth>0)).map(i=>i.getAttribute('src'));document.body.dataset.images=String(all.length);document.body.dataset.broken=broken.join(' ');if(broken.length){{const p=document.createElement('p');p.style.color='red';p.textContent='Missing images: '+broken.join(', ');document.body.prepend(p);}}}});</script>"
        )?;
        writeln!(w, "</body></html>")
    })
}
