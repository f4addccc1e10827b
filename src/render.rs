//! `espelho render`: load, mesh, solve, view, write.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_output::{write_exr, write_json, write_ply, write_png, PlyVertex};
use espelho_radiosity::adapt::{adapt_mirrors, fixed_mirror_report, MirrorMeshReport};
use espelho_radiosity::{MirrorMode, MirrorReport, Solution, Solver, SolverSettings};
use espelho_raycast::{Backend, RayCaster};
use espelho_scene::{MaterialKind, Mesh, MeshSettings, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathScene, PathSettings};
use espelho_view::view::{render_view_until, ViewMode, ViewScene, ViewSettings, ViewStats};
use serde::Serialize;

use crate::progress::Progress;
use crate::{Mode, RenderArgs, SceneArgs};

/// Time and rays of one stage, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct Phase {
    pub name: &'static str,
    pub seconds: f64,
    pub rays: u64,
}

/// A loaded and meshed scene with every setting resolved and the backend built.
pub struct Prepared {
    pub scene: Scene,
    pub mesh: Mesh,
    pub mesh_settings: MeshSettings,
    pub solver: SolverSettings,
    pub view: ViewSettings,
    pub backend: Backend,
    pub caster: Box<dyn RayCaster>,
    pub phases: Vec<Phase>,
    pub threads: usize,
    pub pool: rayon::ThreadPool,
    /// How each mirror surface was meshed.
    pub mirror_meshing: Vec<MirrorMeshReport>,
    /// Whether the view pass shows the ambient term of what the first pass left unshot.
    pub ambient: bool,
}

fn check_positive(name: &str, value: Option<f64>) -> Result<Option<f64>, String> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            Err(format!("--{name}: expected a positive finite number, found {v}"))
        }
        _ => Ok(value),
    }
}

fn check_nonzero<T: Copy + PartialEq + Default + std::fmt::Display>(
    name: &str,
    value: Option<T>,
) -> Result<Option<T>, String> {
    match value {
        Some(v) if v == T::default() => Err(format!("--{name}: expected at least 1, found {v}")),
        _ => Ok(value),
    }
}

/// Loads and meshes the scene, resolves settings (command line over scene file over defaults), builds the backend.
pub fn prepare(args: &SceneArgs, mode: ViewMode, progress: &Progress) -> Result<Prepared, String> {
    if args.threads == Some(0) {
        return Err("--threads: expected at least 1".into());
    }
    // All parallel work runs inside this pool (`install`), so the passes are
    // driven from a worker thread rather than injected from outside at every step.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| format!("--threads: {e}"))?;
    let backend = Backend::from_name(&args.backend).ok_or_else(|| {
        let names: Vec<&str> = Backend::ALL.iter().map(|b| b.name()).collect();
        format!("--backend: unknown backend `{}` (expected one of: {})", args.backend, names.join(", "))
    })?;
    let mut phases = Vec::new();

    let t = Instant::now();
    let scene = match &args.scene {
        Some(path) => Scene::load(path).map_err(|e| e.to_string())?,
        None => Scene::builtin(),
    };
    for w in &scene.warnings {
        eprintln!("espelho: warning: {w}");
    }
    phases.push(Phase { name: "load", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    progress.stage(&format!(
        "loaded {} ({} surfaces, {} materials)",
        scene.source,
        scene.surfaces.len(),
        scene.materials.len()
    ));

    let f = &scene.settings;
    let defaults = MeshSettings::for_scene(&scene);
    let max_edge = check_positive("max-edge", args.max_edge)?.or(f.max_edge).unwrap_or(defaults.max_edge);
    let mesh_settings = MeshSettings {
        max_edge,
        mirror_max_edge: check_positive("mirror-max-edge", args.mirror_max_edge)?
            .or(f.mirror_max_edge)
            .unwrap_or(max_edge / 2.0),
    };
    let solver_defaults = SolverSettings::default();
    let residual = args.residual.or(f.residual).unwrap_or(solver_defaults.residual);
    if !(residual.is_finite() && (0.0..1.0).contains(&residual)) {
        return Err(format!("--residual: expected a fraction in [0, 1), found {residual}"));
    }
    let seed = args.seed.or(f.seed).unwrap_or(0);
    let solver = SolverSettings {
        samples: check_nonzero("samples", args.samples)?.or(f.samples).unwrap_or(solver_defaults.samples),
        near_field_factor: check_nonzero("near-field-factor", args.near_field_factor)?
            .or(f.near_field_factor)
            .unwrap_or(solver_defaults.near_field_factor),
        residual,
        max_shots: args.max_shots.or(f.max_shots).unwrap_or(solver_defaults.max_shots),
        max_seconds: check_positive("max-seconds", args.max_seconds)?
            .or(f.max_seconds)
            .unwrap_or(solver_defaults.max_seconds),
        seed,
        mirrors: match args.mirrors {
            Some(m) => m.mode(),
            None => f.mirrors.as_deref().and_then(MirrorMode::from_name).unwrap_or(MirrorMode::Flux),
        },
        mirror_depth: check_nonzero("mirror-depth", args.mirror_depth)?.or(f.mirror_depth).unwrap_or(8),
        overshoot: args.overshoot || f.overshoot == Some(true),
        accumulation: espelho_radiosity::Accumulation::F64,
    };
    let ambient = args.ambient || f.ambient == Some(true);
    let view = ViewSettings {
        width: check_nonzero("width", args.width)?.or(f.width).unwrap_or(512),
        height: check_nonzero("height", args.height)?.or(f.height).unwrap_or(512),
        spp: check_nonzero("spp", args.spp)?.or(f.spp).unwrap_or(16),
        seed,
        max_depth: args.max_depth.or(f.max_depth).unwrap_or(8),
        mode,
    };
    if view.width > 16384 || view.height > 16384 {
        return Err(format!("--width/--height: at most 16384 pixels, found {}x{}", view.width, view.height));
    }

    let t = Instant::now();
    let estimated_elements = Mesh::estimate_elements(&scene, &mesh_settings, &scene.edge_overrides);
    check_memory(estimated_elements, &mesh_settings).map_err(|e| format!("{}: {e}", scene.source))?;
    let adapt = scene.has_mirrors() && (args.mirror_adapt || f.mirror_adapt == Some(true));
    let (mesh, mirror_meshing) = if adapt {
        let adapted = adapt_mirrors(&scene, &mesh_settings, &backend).map_err(|e| e.to_string())?;
        (adapted.mesh, adapted.reports)
    } else {
        let mesh = Mesh::build(&scene, &mesh_settings);
        let report = fixed_mirror_report(&scene, &mesh, &mesh_settings);
        (mesh, report)
    };
    phases.push(Phase { name: "mesh", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    for m in &mirror_meshing {
        progress.stage(&format!(
            "mirror {} (line {}): {} patches, edge {:.4} ({})",
            m.object, m.line, m.patches, m.edge, m.reason
        ));
    }
    progress.stage(&format!(
        "meshed: {} elements (estimated {estimated_elements}), {} vertices (max edge {}, mirrors {})",
        mesh.elements.len(),
        mesh.positions.len(),
        mesh_settings.max_edge,
        mesh_settings.mirror_max_edge
    ));

    let t = Instant::now();
    let caster = backend.build(&mesh).map_err(|e| e.to_string())?;
    phases.push(Phase { name: "build_bvh", seconds: t.elapsed().as_secs_f64(), rays: 0 });
    progress.stage(&format!("built the {} scene", backend.name()));
    Ok(Prepared {
        scene,
        mesh,
        mesh_settings,
        solver,
        view,
        backend,
        caster,
        phases,
        threads: pool.current_num_threads(),
        pool,
        mirror_meshing,
        ambient,
    })
}

/// Memory per element over both passes: twice the 540 bytes measured as peak resident
/// size over element count of `espelho render --max-edge 4 --max-shots 2` on the
/// built-in scene (488 430 elements, 259 MB), the margin for long runs' mirror caches.
const BYTES_PER_ELEMENT: u64 = 1100;

/// Refuses, before meshing, a mesh that would not fit in the memory available (or
/// overflow the 32-bit indices), with the estimate, rather than being killed later.
fn check_memory(elements: u64, settings: &MeshSettings) -> Result<(), String> {
    let needed = elements.saturating_mul(BYTES_PER_ELEMENT);
    let gib = |bytes: u64| bytes as f64 / (1u64 << 30) as f64;
    let advice = "raise --max-edge / --mirror-max-edge or the [meshing.edges] lengths";
    if elements > u32::MAX as u64 / 2 {
        return Err(format!(
            "meshing would make about {elements} elements (max edge {}, mirrors {}), more than 32-bit indices hold: {advice}",
            settings.max_edge, settings.mirror_max_edge
        ));
    }
    if let Some(available) = available_memory() {
        if needed > available {
            return Err(format!(
                "meshing would make about {elements} elements (max edge {}, mirrors {}), needing about {:.1} GiB \
                 at {BYTES_PER_ELEMENT} bytes each, more than the {:.1} GiB available: {advice}",
                settings.max_edge,
                settings.mirror_max_edge,
                gib(needed),
                gib(available)
            ));
        }
    }
    Ok(())
}

/// `MemAvailable` of /proc/meminfo, in bytes (None where there is no such file).
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Runs the first pass with progress (stopping early on Ctrl-C); returns the solution
/// and the vertex radiance to show (with the ambient term when asked for).
pub fn solve(p: &Prepared, progress: &Progress) -> (Solution, Vec<[f64; 3]>) {
    let solver = Solver::new(&p.scene, &p.mesh, p.solver).with_interrupt(&crate::INTERRUPTED);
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
        "first pass: {} shots, residual {:.3e}, stopped by {:?}, {} rays in {:.2}s",
        solution.stats.shots, solution.residual, solution.stop, solution.stats.visibility_rays, solution.stats.seconds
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
    let radiance = if p.ambient { solver.display_radiance(&solution) } else { solution.vertex_radiance() };
    (solution, radiance)
}

/// Runs the view pass with progress. A Ctrl-C during it stops it at the next tile
/// (those not yet started stay black, and the stats say how many were rendered);
/// after a Ctrl-C that stopped the first pass it renders the whole image of the
/// solution so far, and a second Ctrl-C quits (see `main`).
pub fn view(p: &Prepared, radiance: &[[f64; 3]], progress: &Progress) -> (espelho_view::view::Image, ViewStats) {
    let view_scene = ViewScene::new(&p.mesh, radiance);
    let camera = PinholeCamera::new(&p.scene.camera, p.view.width, p.view.height);
    let never = AtomicBool::new(false);
    let stop = if crate::INTERRUPTED.load(Ordering::SeqCst) { &never } else { &crate::INTERRUPTED };
    let bar = progress.bar(0, "view pass");
    let (image, stats) = p.pool.install(|| {
        render_view_until(
            &view_scene,
            &camera,
            p.caster.as_ref(),
            &p.view,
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
        p.view.width,
        p.view.height,
        p.view.spp,
        stats.camera_rays,
        stats.reflected_rays,
        stats.depth_cap_hits,
        stats.seconds
    ));
    (image, stats)
}

#[derive(Serialize)]
struct Report<'a> {
    scene: &'a str,
    backend: &'a str,
    threads: usize,
    /// Whether the first pass stopped before its residual target (time or shot
    /// budget, or Ctrl-C): the images show the solution so far; or a Ctrl-C stopped
    /// the view pass (`view_pass.tiles_rendered` < `tiles`): the rest is black.
    partial: bool,
    partial_reason: Option<espelho_radiosity::StopReason>,
    settings: ReportSettings<'a>,
    mesh: ReportMesh<'a>,
    first_pass: ReportFirstPass,
    view_pass: ReportView,
    phases: &'a [Phase],
    warnings: &'a [String],
}

#[derive(Serialize)]
struct ReportSettings<'a> {
    mode: &'a str,
    max_edge: f64,
    mirror_max_edge: f64,
    solver: &'a SolverSettings,
    width: u32,
    height: u32,
    spp: u32,
    max_depth: u32,
    seed: u64,
    exposure: f64,
    /// Whether the images show the ambient term of what the first pass left unshot.
    ambient: bool,
}

#[derive(Serialize)]
struct ReportMesh<'a> {
    surfaces: usize,
    elements: usize,
    vertices: usize,
    diffuse_elements: usize,
    mirror_elements: usize,
    receiver_vertices: usize,
    /// Patches of each mirror surface, and why that many.
    mirrors: &'a [MirrorMeshReport],
}

#[derive(Serialize)]
struct ReportFirstPass {
    shots: u64,
    residual: f64,
    stop_reason: espelho_radiosity::StopReason,
    visibility_rays: u64,
    mirror_rays: u64,
    seconds: f64,
    /// Mirror transport: mode, patches and the energy balance; absent when the scene has no mirrors.
    mirrors: Option<MirrorReport>,
}

#[derive(Serialize)]
struct ReportView {
    camera_rays: u64,
    reflected_rays: u64,
    depth_cap_hits: u64,
    seconds: f64,
    /// Tiles of the image and how many were rendered (fewer after a Ctrl-C).
    tiles: u64,
    tiles_rendered: u64,
}

/// `espelho render`.
pub fn run(args: &RenderArgs) -> Result<(), String> {
    let progress = Progress::new();
    let mode = args.mode.unwrap_or(Mode::TwoPass);
    let view_mode = match mode {
        Mode::TwoPass | Mode::Path => ViewMode::ReflectMirrors,
        Mode::Radiosity => ViewMode::FirstHit,
    };
    // Fail on an unwritable output directory before any work is done.
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("{}: cannot create the output directory: {e}", args.out.display()))?;
    let mut p = prepare(&args.scene, view_mode, &progress)?;
    // The scene file's mode applies when the command line gives none.
    if args.mode.is_none() && p.scene.settings.mode.as_deref() == Some("radiosity") {
        p.view.mode = ViewMode::FirstHit;
    }
    let exposure = args.exposure.or(p.scene.settings.exposure).unwrap_or(0.0);
    if !exposure.is_finite() {
        return Err(format!("--exposure: expected a finite number of stops, found {exposure}"));
    }
    let path =
        args.mode == Some(Mode::Path) || (args.mode.is_none() && p.scene.settings.mode.as_deref() == Some("path"));
    if path {
        return run_path(args, &mut p, exposure, &progress);
    }

    let (solution, radiance) = solve(&p, &progress);
    p.phases.push(Phase {
        name: "first_pass",
        seconds: solution.stats.seconds,
        rays: solution.stats.visibility_rays + solution.stats.mirror_rays,
    });
    let (image, view_stats) = view(&p, &radiance, &progress);
    p.phases.push(Phase {
        name: "view_pass",
        seconds: view_stats.seconds,
        rays: view_stats.camera_rays + view_stats.reflected_rays,
    });

    let t = Instant::now();
    let out = &args.out;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    write_exr(&out.join("image.exr"), image.width, image.height, &image.pixels).map_err(|e| io("image.exr", e))?;
    write_png(&out.join("image.png"), image.width, image.height, &image.pixels, exposure)
        .map_err(|e| io("image.png", e))?;
    write_mesh(&out.join("mesh.ply"), &p, &radiance, exposure).map_err(|e| io("mesh.ply", e))?;
    p.phases.push(Phase { name: "write", seconds: t.elapsed().as_secs_f64(), rays: 0 });

    let mirror_elements = p
        .mesh
        .elements
        .iter()
        .filter(|e| p.scene.material_of(&p.scene.surfaces[e.surface as usize]).kind == MaterialKind::Mirror)
        .count();
    // Partial when the first pass stopped short of its residual, or a Ctrl-C cut the
    // view pass short; the latter is the more visible, so its reason wins
    // (`first_pass.stop_reason` still gives the first pass's).
    let view_interrupted = view_stats.tiles_rendered < view_stats.tiles;
    let partial_reason = if view_interrupted {
        Some(espelho_radiosity::StopReason::Interrupted)
    } else {
        (solution.stop != espelho_radiosity::StopReason::Residual).then_some(solution.stop)
    };
    let report = Report {
        scene: &p.scene.source,
        backend: p.backend.name(),
        threads: p.threads,
        partial: partial_reason.is_some(),
        partial_reason,
        settings: ReportSettings {
            mode: match p.view.mode {
                ViewMode::ReflectMirrors => "two-pass",
                ViewMode::FirstHit => "radiosity",
            },
            max_edge: p.mesh_settings.max_edge,
            mirror_max_edge: p.mesh_settings.mirror_max_edge,
            solver: &p.solver,
            width: p.view.width,
            height: p.view.height,
            spp: p.view.spp,
            max_depth: p.view.max_depth,
            seed: p.view.seed,
            exposure,
            ambient: p.ambient,
        },
        mesh: ReportMesh {
            surfaces: p.scene.surfaces.len(),
            elements: p.mesh.elements.len(),
            vertices: p.mesh.positions.len(),
            diffuse_elements: p.mesh.elements.len() - mirror_elements,
            mirror_elements,
            receiver_vertices: (0..p.mesh.positions.len())
                .filter(|&v| {
                    p.scene.material_of(&p.scene.surfaces[p.mesh.vertex_surface[v] as usize]).kind
                        == MaterialKind::Diffuse
                })
                .count(),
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
        view_pass: ReportView {
            camera_rays: view_stats.camera_rays,
            reflected_rays: view_stats.reflected_rays,
            depth_cap_hits: view_stats.depth_cap_hits,
            seconds: view_stats.seconds,
            tiles: view_stats.tiles,
            tiles_rendered: view_stats.tiles_rendered,
        },
        phases: &p.phases,
        warnings: &p.scene.warnings,
    };
    write_json(&out.join("report.json"), &report).map_err(|e| io("report.json", e))?;
    progress.stage(&format!("wrote image.exr, image.png, mesh.ply and report.json in {}", out.display()));
    Ok(())
}

#[derive(Serialize)]
struct PathReport<'a> {
    scene: &'a str,
    backend: &'a str,
    threads: usize,
    mode: &'static str,
    width: u32,
    height: u32,
    /// Samples per pixel rendered (fewer than requested when interrupted).
    spp: u32,
    requested_spp: u32,
    /// Whether the render stopped before it was done, and why.
    partial: bool,
    partial_reason: Option<&'static str>,
    seed: u64,
    max_bounces: u32,
    exposure: f64,
    camera_rays: u64,
    bounce_rays: u64,
    shadow_rays: u64,
    capped_paths: u64,
    seconds: f64,
    /// Mean over pixels of the variance of each pixel's mean, per channel: the image's noise.
    mean_pixel_variance: [f64; 3],
    snapshots: Vec<String>,
    phases: &'a [Phase],
    warnings: &'a [String],
}

/// `espelho render --mode path`: the reference path tracer, no first pass.
fn run_path(args: &RenderArgs, p: &mut Prepared, exposure: f64, progress: &Progress) -> Result<(), String> {
    let settings = PathSettings {
        width: p.view.width,
        height: p.view.height,
        spp: p.view.spp,
        seed: p.view.seed,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt: Some(&crate::INTERRUPTED),
    };
    let scene = PathScene::new(&p.mesh);
    let camera = PinholeCamera::new(&p.scene.camera, settings.width, settings.height);
    let out = &args.out;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    let mut snapshots = Vec::new();
    let mut snapshot_error = None;
    if args.snapshots {
        std::fs::create_dir_all(out.join("snapshots")).map_err(|e| io("snapshots", e))?;
    }
    let bar = progress.bar(0, "path tracer");
    let (image, stats) = p.pool.install(|| {
        render_path(
            &scene,
            &camera,
            p.caster.as_ref(),
            &settings,
            &mut |snap| {
                if args.snapshots && snapshot_error.is_none() {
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
        phases: &p.phases,
        warnings: &p.scene.warnings,
    };
    write_json(&out.join("report.json"), &report).map_err(|e| io("report.json", e))?;
    progress.stage(&format!("wrote image.exr, variance.exr, image.png and report.json in {}", out.display()));
    Ok(())
}

fn write_mesh(path: &Path, p: &Prepared, radiance: &[[f64; 3]], exposure: f64) -> std::io::Result<()> {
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
