//! The two pipelines of `espelho render`: first pass then view pass (`two-pass`,
//! `radiosity`), or the path tracer (`path`), each writing its images, the mesh
//! where there is one, and `report.json`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_output::{write_exr, write_json, write_ply, write_png, PlyVertex};
use espelho_radiosity::{Solution, Solver, StopReason};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathScene, PathSettings};
use espelho_view::view::{render_view_until, Image, ViewScene, ViewStats};
use espelho_view::RenderMode;

use crate::prepare::{check_output_dir, check_request, create_output_dir, prepare, Phase, Prepared, Request};
use crate::progress::Progress;
use crate::report::{PathReport, Report, ReportFirstPass, ReportMesh};

/// What `espelho render` is asked for.
#[derive(Debug, Clone)]
pub struct RenderRequest {
    pub request: Request,
    /// Output directory (created only when there is something to write).
    pub out: std::path::PathBuf,
    /// With `--mode path`: also write the image at every power of two of samples per pixel.
    pub snapshots: bool,
}

/// `espelho render`: checks every flag and the output directory before any work,
/// then runs the pipeline the mode names.
pub fn run(r: &RenderRequest) -> Result<(), String> {
    check_request(&r.request)?;
    let flags = &r.request.flags;
    if r.snapshots && flags.given("mode") && flags.render.mode != RenderMode::Path {
        return Err("--snapshots: only with --mode path (the path tracer's progressive images)".into());
    }
    check_output_dir(&r.out)?;
    let progress = Progress::new();
    let mut p = prepare(&r.request, &progress)?;
    if p.settings.render.mode == RenderMode::Path {
        return run_path(r, &mut p, &progress);
    }
    if r.snapshots {
        return Err(format!(
            "--snapshots: only with --mode path (the path tracer's progressive images); {} renders {}",
            p.scene.source, p.settings.render.mode
        ));
    }
    run_two_pass(r, &mut p, &progress)
}

/// Runs the first pass with progress (stopping early on Ctrl-C); returns the solution
/// and the vertex radiance to show (with the ambient term when asked for).
pub fn solve(p: &Prepared, progress: &Progress) -> (Solution, Vec<[f64; 3]>) {
    let solver = Solver::new(&p.scene, &p.mesh, p.settings.solver).with_interrupt(&crate::INTERRUPTED);
    let spinner = progress.spinner("first pass");
    let solution = p.pool.install(|| {
        solver.solve(p.caster.as_ref(), &mut |shots, residual| {
            if shots % 16 == 0 {
                spinner.set_message(format!("{shots} shots, residual {residual:.2e}"));
                spinner.tick();
            }
        })
    });
    spinner.finish_and_clear();
    progress.stage(&format!(
        "first pass: {} shots, residual {:.3e}, stopped by {}, {} rays in {:.2}s",
        solution.stats.shots,
        solution.residual,
        solution.stop.describe(),
        solution.stats.visibility_rays,
        solution.stats.seconds
    ));
    if let Some(m) = &solution.mirrors {
        let b = &m.balance;
        progress.stage(&format!(
            "mirrors ({}): {} patches, {} rays, {} paths ({} at the depth cap); power in {:.4e}, arrived {:.4e}, deposited {:.4e}",
            m.mode.name(),
            m.patches,
            b.rays,
            b.paths,
            b.paths_at_depth_cap,
            b.leaving.iter().sum::<f64>(),
            b.arrived.iter().sum::<f64>(),
            b.deposited.iter().sum::<f64>()
        ));
    }
    let radiance = solver.shown_radiance(&solution);
    (solution, radiance)
}

/// Runs the view pass with progress. A Ctrl-C during it stops it at the next tile
/// (those not yet started stay black, and the stats say how many were rendered);
/// after a Ctrl-C that stopped the first pass it renders the whole image of the
/// solution so far, and a second Ctrl-C quits (see `main`).
pub fn view(p: &Prepared, radiance: &[[f64; 3]], progress: &Progress) -> (Image, ViewStats) {
    let view_scene = ViewScene::new(&p.mesh, radiance);
    let settings = p.settings.view();
    let camera = PinholeCamera::new(&p.scene.camera, settings.width, settings.height);
    let never = AtomicBool::new(false);
    let stop = if crate::INTERRUPTED.load(Ordering::SeqCst) { &never } else { &crate::INTERRUPTED };
    let bar = progress.bar(0, "view pass");
    let (image, stats) = p.pool.install(|| {
        render_view_until(
            &view_scene,
            &camera,
            p.caster.as_ref(),
            &settings,
            &|done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            },
            stop,
        )
    });
    bar.finish_and_clear();
    if stats.tiles_rendered < stats.tiles {
        progress.stage(&format!(
            "view pass interrupted: {} of {} tiles rendered, the others left black",
            stats.tiles_rendered, stats.tiles
        ));
    }
    progress.stage(&format!(
        "view pass: {}x{} at {} spp, {} camera + {} reflected rays, {} at the depth cap, {:.2}s",
        settings.width,
        settings.height,
        settings.spp,
        stats.camera_rays,
        stats.reflected_rays,
        stats.depth_cap_hits,
        stats.seconds
    ));
    (image, stats)
}

/// First pass, view pass, outputs.
fn run_two_pass(r: &RenderRequest, p: &mut Prepared, progress: &Progress) -> Result<(), String> {
    let (solution, radiance) = solve(p, progress);
    p.phases.push(Phase {
        name: "first_pass",
        seconds: solution.stats.seconds,
        rays: solution.stats.visibility_rays + solution.stats.mirror_rays,
    });
    let (image, view_stats) = view(p, &radiance, progress);
    p.phases.push(Phase {
        name: "view_pass",
        seconds: view_stats.seconds,
        rays: view_stats.camera_rays + view_stats.reflected_rays,
    });

    let t = Instant::now();
    let out = &r.out;
    let exposure = p.settings.image.exposure;
    create_output_dir(out)?;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    write_exr(&out.join("image.exr"), image.width, image.height, &image.pixels).map_err(|e| io("image.exr", e))?;
    write_png(&out.join("image.png"), image.width, image.height, &image.pixels, exposure)
        .map_err(|e| io("image.png", e))?;
    write_mesh(&out.join("mesh.ply"), p, &radiance, exposure).map_err(|e| io("mesh.ply", e))?;
    p.phases.push(Phase { name: "write", seconds: t.elapsed().as_secs_f64(), rays: 0 });

    let attributes = &p.mesh.attributes;
    let mirror_elements = (0..p.mesh.elements.len()).filter(|&e| attributes.is_mirror(e)).count();
    // Partial when the first pass stopped short of its residual, or a Ctrl-C cut the
    // view pass short; the latter is the more visible, so its reason wins
    // (`first_pass.stop_reason` still gives the first pass's).
    let view_interrupted = view_stats.tiles_rendered < view_stats.tiles;
    let partial_reason = if view_interrupted {
        Some(StopReason::Interrupted)
    } else {
        (solution.stop != StopReason::Residual).then_some(solution.stop)
    };
    let report = Report {
        scene: &p.scene.source,
        backend: p.backend.name(),
        threads: p.threads,
        partial: partial_reason.is_some(),
        partial_reason,
        settings: &p.settings,
        mesh: ReportMesh {
            surfaces: p.scene.surfaces.len(),
            elements: p.mesh.elements.len(),
            vertices: p.mesh.positions.len(),
            diffuse_elements: p.mesh.elements.len() - mirror_elements,
            mirror_elements,
            receiver_vertices: p.mesh.vertex_diffuse.iter().filter(|&&d| d).count(),
            mirrors: &p.mirror_meshing,
        },
        first_pass: ReportFirstPass {
            shots: solution.stats.shots,
            residual: solution.residual,
            stop_reason: solution.stop,
            visibility_rays: solution.stats.visibility_rays,
            mirror_rays: solution.stats.mirror_rays,
            seconds: solution.stats.seconds,
            mirrors: solution.mirrors,
        },
        view_pass: view_stats,
        phases: &p.phases,
        warnings: &p.scene.warnings,
    };
    write_json(&out.join("report.json"), &report).map_err(|e| io("report.json", e))?;
    progress.stage(&format!("wrote image.exr, image.png, mesh.ply and report.json in {}", out.display()));
    Ok(())
}

/// The reference path tracer, no first pass: image, variance, snapshots, report.
fn run_path(r: &RenderRequest, p: &mut Prepared, progress: &Progress) -> Result<(), String> {
    let view = p.settings.view();
    let settings = PathSettings {
        width: view.width,
        height: view.height,
        spp: view.spp,
        seed: view.seed,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt: Some(&crate::INTERRUPTED),
    };
    let exposure = p.settings.image.exposure;
    let scene = PathScene::new(&p.mesh);
    let camera = PinholeCamera::new(&p.scene.camera, settings.width, settings.height);
    let out = &r.out;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    let mut snapshots = Vec::new();
    let mut snapshot_error = None;
    if r.snapshots {
        create_output_dir(&out.join("snapshots"))?;
    }
    let bar = progress.bar(0, "path tracer");
    let (image, stats) = p.pool.install(|| {
        render_path(
            &scene,
            &camera,
            p.caster.as_ref(),
            &settings,
            &mut |snap| {
                if r.snapshots && snapshot_error.is_none() {
                    let name = format!("snapshots/image-{:05}spp.exr", snap.spp);
                    match write_exr(&out.join(&name), snap.mean.width, snap.mean.height, &snap.mean.pixels) {
                        Ok(()) => snapshots.push(name),
                        Err(e) => snapshot_error = Some(io(&name, e)),
                    }
                }
            },
            &|done, total| {
                bar.set_length(total);
                bar.set_position(done);
            },
        )
    });
    bar.finish_and_clear();
    if let Some(e) = snapshot_error {
        return Err(e);
    }
    progress.stage(&format!(
        "path tracer: {}x{} at {} spp, {} camera + {} bounce + {} shadow rays, {:.2}s",
        settings.width,
        settings.height,
        image.spp,
        stats.camera_rays,
        stats.bounce_rays,
        stats.shadow_rays,
        stats.seconds
    ));
    p.phases.push(Phase {
        name: "path_trace",
        seconds: stats.seconds,
        rays: stats.camera_rays + stats.bounce_rays + stats.shadow_rays,
    });
    let t = Instant::now();
    create_output_dir(out)?;
    write_exr(&out.join("image.exr"), image.mean.width, image.mean.height, &image.mean.pixels)
        .map_err(|e| io("image.exr", e))?;
    write_exr(&out.join("variance.exr"), image.variance.width, image.variance.height, &image.variance.pixels)
        .map_err(|e| io("variance.exr", e))?;
    write_png(&out.join("image.png"), image.mean.width, image.mean.height, &image.mean.pixels, exposure)
        .map_err(|e| io("image.png", e))?;
    p.phases.push(Phase { name: "write", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    let n = image.variance.pixels.len().max(1) as f64;
    let mean_pixel_variance =
        [0, 1, 2].map(|c| image.variance.pixels.iter().map(|v| v[c] as f64).filter(|v| v.is_finite()).sum::<f64>() / n);
    let report = PathReport {
        scene: &p.scene.source,
        backend: p.backend.name(),
        threads: p.threads,
        mode: "path",
        width: settings.width,
        height: settings.height,
        spp: image.spp,
        requested_spp: settings.spp,
        partial: image.spp < settings.spp,
        partial_reason: (image.spp < settings.spp).then_some("interrupted"),
        seed: settings.seed,
        max_bounces: settings.max_bounces,
        exposure,
        camera_rays: stats.camera_rays,
        bounce_rays: stats.bounce_rays,
        shadow_rays: stats.shadow_rays,
        capped_paths: stats.capped_paths,
        seconds: stats.seconds,
        mean_pixel_variance,
        snapshots,
        settings: &p.settings,
        phases: &p.phases,
        warnings: &p.scene.warnings,
    };
    write_json(&out.join("report.json"), &report).map_err(|e| io("report.json", e))?;
    progress.stage(&format!("wrote image.exr, variance.exr, image.png and report.json in {}", out.display()));
    Ok(())
}

/// Writes the mesh with each vertex's radiance (`mesh.ply`).
pub fn write_mesh(path: &Path, p: &Prepared, radiance: &[[f64; 3]], exposure: f64) -> std::io::Result<()> {
    let vertices: Vec<PlyVertex> = (0..p.mesh.positions.len())
        .map(|v| PlyVertex {
            position: p.mesh.positions[v].to_array(),
            normal: p.scene.surfaces[p.mesh.vertex_surface[v] as usize].normal.to_array(),
            radiance: radiance[v],
        })
        .collect();
    let faces: Vec<[u32; 3]> = p.mesh.elements.iter().map(|e| e.vertices).collect();
    write_ply(path, &vertices, &faces, exposure)
}
