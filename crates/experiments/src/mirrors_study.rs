//! `espelho mirrors-study`: the error of `paper` and `flux` against `images` on
//! the receivers, with run time, over mirror edge lengths and with `--mirror-adapt`.

use std::path::Path;
use std::time::Instant;

use espelho_radiosity::adapt::adapt_mirrors;
use espelho_radiosity::{MirrorMode, Solver, SolverSettings};
use espelho_scene::{MaterialKind, Mesh, MeshSettings, Scene};
use plotters::prelude::*;
use serde::Serialize;

use espelho_pipeline::prepare::{check_output_dir, create_output_dir};
use espelho_pipeline::{prepare, Flags, Progress, SceneArgs};

use crate::plot;

/// `espelho mirrors-study`: the settings of meshing and the first pass apply; the
/// image's and the view pass's do not, and `--ambient` (display only), `--mirrors`
/// and `--mirror-adapt` (the study runs every mode and mesh itself) are refused.
#[derive(clap::Args, Debug)]
#[command(
    mut_arg("ambient", |a| a.hide(true)),
    mut_arg("mode", |a| a.hide(true)),
    mut_arg("max_depth", |a| a.hide(true)),
    mut_arg("mirrors", |a| a.hide(true)),
    mut_arg("mirror_adapt", |a| a.hide(true)),
    mut_arg("direct", |a| a.hide(true)),
    mut_arg("light_samples", |a| a.hide(true)),
    mut_arg("light_selection", |a| a.hide(true))
)]
pub struct StudyArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub meshing: espelho_scene::MeshingSettings,
    #[command(flatten)]
    pub solver: SolverSettings,
    #[command(flatten)]
    pub render: espelho_view::RenderSettings,
    /// Output directory.
    #[arg(long, default_value = "out/mirrors-study")]
    pub out: std::path::PathBuf,
    /// Mirror edge lengths to try [default: 2, 1, 1/2, 1/4 and 1/8 of the scene's mirror edge]
    #[arg(long, value_delimiter = ',')]
    pub edges: Option<Vec<f64>>,
}

/// One solve of the study.
#[derive(Debug, Clone, Serialize)]
struct Row {
    mode: &'static str,
    /// Mirror edge length (the adaptive rows give the finest any mirror ended with).
    mirror_edge: f64,
    adaptive: bool,
    mirror_patches: usize,
    seconds: f64,
    shots: u64,
    visibility_rays: u64,
    mirror_rays: u64,
    /// Σ|L − L_images| over Σ|L_images − L_off|: the error in units of the light the mirrors add.
    error_of_mirror_light: f64,
    /// Σ|L − L_images| / Σ L_images.
    mean_relative_error: f64,
    /// RMS of L − L_images over the mean of L_images.
    rms_relative_error: f64,
    /// Largest |L − L_images| over the mean of L_images.
    max_relative_error: f64,
}

/// Radiance of every diffuse vertex, surface by surface (the same vertices whatever the mirror meshing).
fn diffuse_radiance(scene: &Scene, mesh: &Mesh, radiance: &[[f64; 3]]) -> Vec<f64> {
    let mut out = Vec::new();
    for (s, surface) in scene.surfaces.iter().enumerate() {
        if scene.material_of(surface).kind == MaterialKind::Diffuse {
            for v in mesh.surface_vertices[s].clone() {
                out.push(radiance[v as usize].iter().sum());
            }
        }
    }
    out
}

struct Run {
    radiance: Vec<f64>,
    seconds: f64,
    shots: u64,
    visibility_rays: u64,
    mirror_rays: u64,
    patches: usize,
}

fn run(
    scene: &Scene,
    mesh: &Mesh,
    settings: SolverSettings,
    backend: &espelho_raycast::Backend,
    pool: &rayon::ThreadPool,
) -> Result<Run, String> {
    let caster = backend.build(mesh).map_err(|e| e.to_string())?;
    let t = Instant::now();
    let solution = pool.install(|| Solver::new(scene, mesh, settings).solve(caster.as_ref(), &mut |_, _| {}));
    Ok(Run {
        radiance: diffuse_radiance(scene, mesh, &solution.vertex_radiance()),
        seconds: t.elapsed().as_secs_f64(),
        shots: solution.stats.shots,
        visibility_rays: solution.stats.visibility_rays,
        mirror_rays: solution.stats.mirror_rays,
        patches: (0..mesh.elements.len()).filter(|&e| mesh.attributes.is_mirror(e)).count(),
    })
}

/// `espelho mirrors-study`; `given` names the settings whose flags were given.
pub fn run_study(args: &StudyArgs, given: std::collections::BTreeSet<String>) -> Result<(), String> {
    crate::refuse_flags(
        &given,
        &["ambient", "mode", "max_depth", "mirrors", "mirror_adapt", "direct", "light_samples", "light_selection"],
        "mirrors-study compares the first pass's transport with the method of images on solved radiosity, \
         over every mirror mode and mirror mesh itself; the view pass and the display take no part",
    )?;
    check_output_dir(&args.out)?;
    let flags =
        Flags { meshing: args.meshing.clone(), solver: args.solver, render: args.render, given, ..Flags::default() };
    let progress = Progress::new();
    let p = prepare(&args.scene.request(flags), &progress)?;
    if p.settings.solver.ambient {
        progress.stage("the scene's `ambient = true` does not apply: the study compares solved radiosity");
    }
    if !p.scene.has_mirrors() {
        return Err(format!("{}: the scene has no mirrors; there is nothing to study", p.scene.source));
    }
    let base_edge = p.settings.mesh.mirror_max_edge;
    let edges: Vec<f64> = match &args.edges {
        Some(list) => list.clone(),
        None => [2.0, 1.0, 0.5, 0.25, 0.125].iter().map(|f| f * base_edge).collect(),
    };
    if let Some(bad) = edges.iter().find(|e| !(e.is_finite() && **e > 0.0)) {
        return Err(format!("--edges: expected positive lengths, found {bad}"));
    }
    create_output_dir(&args.out)?;
    // Every mirror at `edge`; other surfaces as the scene file says.
    let mirrors_at = |edge: f64| -> Vec<Option<f64>> {
        p.scene
            .surfaces
            .iter()
            .zip(&p.scene.edge_overrides)
            .map(|(s, o)| if p.scene.material_of(s).kind == MaterialKind::Mirror { Some(edge) } else { *o })
            .collect()
    };
    let with = |mode| SolverSettings { mirrors: mode, ..p.settings.solver };
    let settings = MeshSettings { mirror_max_edge: base_edge, ..p.settings.mesh };

    let reference_mesh = Mesh::build_with_edges(&p.scene, &settings, &mirrors_at(base_edge));
    let reference = run(&p.scene, &reference_mesh, with(MirrorMode::Images), &p.backend, &p.pool)?;
    progress.stage(&format!("reference (images): {:.2}s", reference.seconds));
    let off = run(&p.scene, &reference_mesh, with(MirrorMode::Off), &p.backend, &p.pool)?;
    progress.stage(&format!("off: {:.2}s", off.seconds));
    let mirror_light: f64 = reference.radiance.iter().zip(&off.radiance).map(|(r, o)| (r - o).abs()).sum();
    let total: f64 = reference.radiance.iter().sum();
    let mean = total / reference.radiance.len() as f64;

    let row = |mode: MirrorMode, edge: f64, adaptive: bool, r: &Run| {
        let diff: Vec<f64> = r.radiance.iter().zip(&reference.radiance).map(|(a, b)| a - b).collect();
        let abs: f64 = diff.iter().map(|d| d.abs()).sum();
        Row {
            mode: mode.name(),
            mirror_edge: edge,
            adaptive,
            mirror_patches: r.patches,
            seconds: r.seconds,
            shots: r.shots,
            visibility_rays: r.visibility_rays,
            mirror_rays: r.mirror_rays,
            error_of_mirror_light: abs / mirror_light,
            mean_relative_error: abs / total,
            rms_relative_error: (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt() / mean,
            max_relative_error: diff.iter().map(|d| d.abs()).fold(0.0, f64::max) / mean,
        }
    };
    let mut rows =
        vec![row(MirrorMode::Off, base_edge, false, &off), row(MirrorMode::Images, base_edge, false, &reference)];
    for &edge in &edges {
        let mesh = Mesh::build_with_edges(&p.scene, &settings, &mirrors_at(edge));
        for mode in [MirrorMode::Paper, MirrorMode::Flux] {
            let r = run(&p.scene, &mesh, with(mode), &p.backend, &p.pool)?;
            let row = row(mode, edge, false, &r);
            progress.stage(&format!(
                "{} at mirror edge {edge}: error {:.4} of the mirror light, {:.2}s",
                mode.name(),
                row.error_of_mirror_light,
                r.seconds
            ));
            rows.push(row);
        }
    }
    let adapted = adapt_mirrors(&p.scene, &settings, &p.backend).map_err(|e| e.to_string())?;
    // Adaptive rows give the finest edge any mirror ended with.
    let adapted_edge = adapted.reports.iter().map(|r| r.edge).fold(f64::INFINITY, f64::min);
    for mode in [MirrorMode::Paper, MirrorMode::Flux] {
        let r = run(&p.scene, &adapted.mesh, with(mode), &p.backend, &p.pool)?;
        let row = row(mode, adapted_edge, true, &r);
        progress.stage(&format!(
            "{} adaptive: {} patches, error {:.4} of the mirror light",
            mode.name(),
            r.patches,
            row.error_of_mirror_light
        ));
        rows.push(row);
    }

    let csv = args.out.join("mirrors-study.csv");
    espelho_output::write_atomically(&csv, |w| {
        use std::io::Write;
        writeln!(w, "mode,mirror_edge,adaptive,mirror_patches,seconds,shots,visibility_rays,mirror_rays,error_of_mirror_light,mean_relative_error,rms_relative_error,max_relative_error")?;
        for r in &rows {
            writeln!(
                w,
                "{},{},{},{},{:.4},{},{},{},{:.6},{:.6},{:.6},{:.6}",
                r.mode,
                r.mirror_edge,
                r.adaptive,
                r.mirror_patches,
                r.seconds,
                r.shots,
                r.visibility_rays,
                r.mirror_rays,
                r.error_of_mirror_light,
                r.mean_relative_error,
                r.rms_relative_error,
                r.max_relative_error
            )?;
        }
        Ok(())
    })
    .map_err(|e| format!("{}: cannot write: {e}", csv.display()))?;
    espelho_output::write_json(&args.out.join("mirrors-study.json"), &rows)
        .map_err(|e| format!("mirrors-study.json: {e}"))?;
    let svg = args.out.join("mirrors-study.svg");
    plot_study(&svg, &p.scene.source, &rows).map_err(|e| format!("{}: cannot draw the plot: {e}", svg.display()))?;
    plot::svg_to_png(&svg, &args.out.join("mirrors-study.png"))?;

    println!("mirrors-study: {} (reference: images at mirror edge {base_edge})", p.scene.source);
    println!();
    println!("| mode | mirror edge | adaptive | patches | seconds | error / mirror light | mean rel. error |");
    println!("|---|---:|---|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {:.2} | {:.4} | {:.4} |",
            r.mode,
            r.mirror_edge,
            r.adaptive,
            r.mirror_patches,
            r.seconds,
            r.error_of_mirror_light,
            r.mean_relative_error
        );
    }
    progress.stage(&format!("wrote mirrors-study.csv, .json, .svg and .png in {}", args.out.display()));
    Ok(())
}

/// Error of the mirror light against mirror edge, log-log, one curve per mode; adaptive runs as crosses.
fn plot_study(path: &Path, title: &str, rows: &[Row]) -> Result<(), String> {
    let fixed: Vec<&Row> = rows.iter().filter(|r| !r.adaptive && (r.mode == "paper" || r.mode == "flux")).collect();
    let positive = |v: f64| v.max(1e-6);
    // The adaptive rows' crosses too: their finest edge may lie beyond the fixed ones.
    let (x_min, x_max) =
        plot::extent(rows.iter().filter(|r| r.mode == "paper" || r.mode == "flux").map(|r| r.mirror_edge));
    let y_range = plot::extent(rows.iter().filter(|r| r.mode != "images").map(|r| positive(r.error_of_mirror_light)));
    let spec = plot::LogLog {
        title: format!("{title}: error against images"),
        size: (720, 480),
        x_range: (x_min, x_max),
        y_range,
        x_desc: "mirror edge length (scene units); crosses: --mirror-adapt",
        y_desc: "error / light added by mirrors",
        y_label_area: 60,
        x_format: &|x| format!("{}", (x * 1e6).round() / 1e6),
        y_format: &|y| format!("{}", (y * 1e6).round() / 1e6),
    };
    plot::log_log_svg(path, &spec, |chart| {
        if let Some(off) = rows.iter().find(|r| r.mode == "off") {
            chart
                .draw_series(LineSeries::new(
                    [(x_min / 1.5, off.error_of_mirror_light), (x_max * 1.5, off.error_of_mirror_light)],
                    BLACK.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label("off (mirrors block)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        }
        for (mode, colour) in [("paper", RED), ("flux", BLUE)] {
            let points: Vec<(f64, f64)> = fixed
                .iter()
                .filter(|r| r.mode == mode)
                .map(|r| (r.mirror_edge, positive(r.error_of_mirror_light)))
                .collect();
            plot::curve(chart, &points, colour, mode, 4)?;
            for r in rows.iter().filter(|r| r.adaptive && r.mode == mode) {
                chart
                    .draw_series([Cross::new(
                        (r.mirror_edge, positive(r.error_of_mirror_light)),
                        7,
                        colour.stroke_width(2),
                    )])
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    })
}
