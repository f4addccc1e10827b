//! The two pipelines of `espelho render`: first pass then view pass (`two-pass`,
//! `radiosity`), or the path tracer (`path`), each writing its images, the mesh
//! where there is one, and `report.json`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_cluster::{Ranks, Single};
use espelho_output::{write_exr, write_json, write_ply, write_png, PlyVertex};
use espelho_radiosity::refine::{RefinementReport, RefiningRun};
use espelho_radiosity::{FirstPassMethod, JacobiSolver, MirrorMode, Solution, Solver, StopReason};
use espelho_scene::{Mesh, Scene};
use espelho_view::camera::PinholeCamera;
use espelho_view::direct::TREE_ABOVE_EMITTERS;
use espelho_view::path::{render_path_on, PathScene, PathSettings};
use espelho_view::view::{render_view_until, Image, ViewScene, ViewStats};
use espelho_view::{DirectLights, DirectMode, LightSelection, RenderMode};

use crate::prepare::{
    check_output_dir, check_request, create_output_dir, memory_element_budget, prepare, Phase, Prepared, Request,
};
use crate::progress::Progress;
use crate::report::{PathReport, Report, ReportFirstPass, ReportMesh, ReportRanks};
use crate::settings::RunSettings;

/// What `espelho render` is asked for.
#[derive(Debug, Clone)]
pub struct RenderRequest {
    pub request: Request,
    /// Output directory (created only when there is something to write).
    pub out: std::path::PathBuf,
    /// With `--mode path`: also write the image at every power of two of samples per pixel.
    pub snapshots: bool,
}

const PATH_HAS_NO_DIRECT: &str =
    "--direct, --light-samples: the path tracer finds direct light itself; they serve the view pass (--mode two-pass or radiosity)";

/// `espelho render`: checks every flag and the output directory before any work,
/// then runs the pipeline the mode names.
pub fn run(r: &RenderRequest) -> Result<(), String> {
    run_on(r, &Single)
}

/// [`run`] as one rank of a job: every rank loads and meshes the scene, the path
/// tracer's tiles or the first pass's receivers are shared among them, and rank 0
/// alone runs the view pass and writes the outputs. A rank that fails before the
/// work starts stops every rank.
pub fn run_on(r: &RenderRequest, ranks: &dyn Ranks) -> Result<(), String> {
    check_request(&r.request)?;
    let flags = &r.request.flags;
    if r.snapshots && flags.given("mode") && flags.render.mode != RenderMode::Path {
        return Err("--snapshots: only with --mode path (the path tracer's progressive images)".into());
    }
    if (flags.given("direct") || flags.given("light_samples"))
        && flags.given("mode")
        && flags.render.mode == RenderMode::Path
    {
        return Err(PATH_HAS_NO_DIRECT.into());
    }
    check_output_dir(&r.out)?;
    let progress = Progress::new();
    let mut p = agreed(ranks, prepare(&r.request, &progress))?;
    if p.settings.render.mode == RenderMode::Path {
        if flags.given("direct") || flags.given("light_samples") {
            return Err(PATH_HAS_NO_DIRECT.into());
        }
        return run_path(r, &mut p, &progress, ranks);
    }
    for flag in ["light_samples", "light_selection"] {
        if flags.given(flag) && p.settings.render.direct != DirectMode::Pixel {
            return Err(format!(
                "--{}: only with --direct pixel; {} takes direct light from the mesh",
                flag.replace('_', "-"),
                p.scene.source
            ));
        }
    }
    if r.snapshots {
        return Err(format!(
            "--snapshots: only with --mode path (the path tracer's progressive images); {} renders {}",
            p.scene.source, p.settings.render.mode
        ));
    }
    run_two_pass(r, &mut p, &progress, ranks)
}

/// `result` where every rank succeeded; otherwise this rank's own error, or, on a
/// rank that succeeded, which rank failed (its message is its own).
fn agreed<T>(ranks: &dyn Ranks, result: Result<T, String>) -> Result<T, String> {
    if ranks.size() == 1 {
        return result;
    }
    let failed = ranks.all_gather_u64(&[u64::from(result.is_err())]);
    match (result, failed.iter().position(|&f| f != 0)) {
        (Ok(_), Some(k)) => Err(format!("rank {k} of {} failed before the work began; every rank stops", ranks.size())),
        (result, _) => result,
    }
}

/// The vertex radiance a first pass leaves for the view pass.
#[derive(Debug, Clone)]
pub struct Shown {
    /// What the first pass computed, shown (with the ambient term where `ambient` says why):
    /// what `mesh.ply` holds and `--direct mesh` interpolates.
    pub full: Vec<[f64; 3]>,
    /// Under `--direct pixel`: `full` without its direct part, which the view pass
    /// computes per pixel instead.
    pub indirect: Option<Vec<[f64; 3]>>,
    /// Why `full` adds the ambient term of what the first pass left unshot (asked
    /// for, or stopped before its target); `None`: it does not.
    pub ambient: Option<String>,
}

impl Shown {
    /// What the view pass interpolates.
    pub fn interpolated(&self) -> &[[f64; 3]] {
        self.indirect.as_deref().unwrap_or(&self.full)
    }
}

/// Runs the first pass with progress (stopping early on Ctrl-C); returns the solution
/// and the vertex radiance to show (with the ambient term when asked for). With
/// adaptive subdivision (`[meshing] refine`), `p`'s mesh and caster become the refined
/// ones, and the rounds' account is returned too.
/// The receivers of every shot are shared among `ranks` ([`Solver::with_ranks`]).
pub fn solve(
    p: &mut Prepared,
    progress: &Progress,
    ranks: &dyn Ranks,
) -> Result<(Solution, Shown, Phase, Option<RefinementReport>), String> {
    if p.settings.solver.method == FirstPassMethod::Jacobi {
        let (solution, shown, setup) = solve_jacobi(p, progress, ranks);
        return Ok((solution, shown, setup, None));
    }
    let t = Instant::now();
    let working = progress.working("setting up");
    let solver = p
        .pool
        .install(|| Solver::new(&p.scene, &p.mesh, p.settings.solver))
        .with_interrupt(&crate::INTERRUPTED)
        .with_ranks(ranks);
    working.finish_and_clear();
    let setup = Phase { name: "first_pass_setup", seconds: t.elapsed().as_secs_f64(), rays: 0 };
    for off in first_pass_off(&p.settings) {
        progress.stage(&format!("first pass: {off}"));
    }
    progress.stage(&format!(
        "first pass set up: {} receivers{} in {:.2}s",
        solver.receiver_count(),
        if p.scene.has_mirrors() { ", mirror apertures and patches" } else { "" },
        setup.seconds
    ));
    let spinner = progress.spinner("first pass");
    let mut on_shot = |shots: u64, residual: f64| {
        if shots % 16 == 0 {
            spinner.set_message(format!("{shots} shots, residual {residual:.2e}"));
            spinner.tick();
        }
    };
    let (solution, full, indirect, ambient, refinement) = if p.settings.refine.rounds == 0 {
        let solution = p.pool.install(|| solver.solve(p.caster.as_ref(), &mut on_shot));
        let full = solver.shown_radiance(&solution);
        let indirect =
            (p.settings.render.direct == DirectMode::Pixel).then(|| solver.shown_indirect_radiance(&solution));
        let ambient = solver.ambient_shown(&solution);
        (solution, full, indirect, ambient, None)
    } else {
        drop(solver);
        // The element budget, as given or four times the mesh, and never past what memory holds.
        let mut refine = p.settings.refine;
        let budget = refine.element_budget(p.mesh.elements.len());
        refine.max_elements = Some(memory_element_budget().map_or(budget, |m| budget.min(m)));
        let run = RefiningRun {
            settings: p.settings.solver,
            refine,
            patch_edge: p.settings.mesh.patch_edge,
            patch_elements: p.settings.mesh.patch_elements,
            build: &p.backend,
            interrupt: Some(&crate::INTERRUPTED),
            ranks,
        };
        let mesh = std::mem::take(&mut p.mesh);
        let (scene, caster) = (&p.scene, p.caster.as_ref());
        let outcome = p.pool.install(|| {
            run.solve(scene, mesh, caster, &mut on_shot, &mut |line| {
                spinner.suspend(|| progress.stage(line));
            })
        });
        let outcome = outcome.inspect_err(|_| spinner.finish_and_clear())?;
        p.mesh = outcome.mesh;
        if let Some(caster) = outcome.caster {
            p.caster = caster;
        }
        (outcome.solution, outcome.shown, outcome.shown_indirect, outcome.ambient, Some(outcome.report))
    };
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
        if let Some(depth) = m.least_depth {
            progress.stage(&format!(
                "mirrors ({}): {} shots met more than {} chains of apertures and followed fewer reflections than --mirror-depth {} (down to {depth}); --mirrors flux follows any depth",
                m.mode.name(),
                m.depth_limited_shots,
                espelho_radiosity::mirrors::MAX_CHAINS_PER_SHOT,
                m.max_depth
            ));
        }
    }
    if let Some(why) = &ambient {
        progress.stage(&format!("first pass shown with the ambient term of what is unshot: {why}"));
    }
    Ok((solution, Shown { full, indirect, ambient }, setup, refinement))
}

/// The first pass by stochastic Jacobi iterations ([`JacobiSolver`]), with progress,
/// its walks shared among `ranks`. Its mesh stays as meshed: what it leaves off
/// (refinement) is listed by [`first_pass_off`].
fn solve_jacobi(p: &mut Prepared, progress: &Progress, ranks: &dyn Ranks) -> (Solution, Shown, Phase) {
    let t = Instant::now();
    let seen = p.pool.install(|| seen_by_the_camera(p));
    let solver = p
        .pool
        .install(|| JacobiSolver::new(&p.scene, &p.mesh, p.settings.solver))
        .with_seen(&seen)
        .with_interrupt(&crate::INTERRUPTED)
        .with_ranks(ranks);
    let setup = Phase { name: "first_pass_setup", seconds: t.elapsed().as_secs_f64(), rays: 0 };
    if solver.camera_driven() {
        progress.stage(&format!(
            "first pass: rays toward what the camera sees ({} eye rays)",
            espelho_view::seen::SEEN_RAYS.min(p.settings.image.width * p.settings.image.height)
        ));
    }
    progress.stage(&format!(
        "first pass set up (stochastic Jacobi): {} receivers, {} rays a walk's first iteration, in {:.2}s",
        solver.receiver_count(),
        solver.walk_rays(),
        setup.seconds
    ));
    for off in first_pass_off(&p.settings) {
        progress.stage(&format!("first pass: {off}"));
    }
    let spinner = progress.spinner("first pass");
    let mut on_iteration = |iterations: u64, unshot: f64| {
        spinner.set_message(format!("{iterations} iterations, walk's unshot {unshot:.2e}"));
        spinner.tick();
    };
    let solution = p.pool.install(|| solver.solve(p.caster.as_ref(), &mut on_iteration));
    spinner.finish_and_clear();
    let noise = solution.noise.as_ref().map_or_else(
        || "no noise estimate (fewer than two walks)".to_string(),
        |n| {
            let seen = n
                .seen_relative_rms_standard_error
                .map_or(String::new(), |x| format!(" ({x:.2e} of what the camera sees)"));
            format!("{} walks, relative RMS standard error {:.2e}{seen}", n.walks, n.relative_rms_standard_error)
        },
    );
    progress.stage(&format!(
        "first pass (stochastic Jacobi): {} iterations, {} rays, {noise}, unshot {:.3e}, stopped by {} in {:.2}s",
        solution.stats.shots,
        solution.stats.stochastic.rays,
        solution.residual,
        solution.stop.describe(),
        solution.stats.seconds
    ));
    let importance = solution.stats.importance;
    if importance.rays > 0 {
        progress.stage(&format!(
            "first pass: camera importance by {} rays in {:.2}s (of the first pass's)",
            importance.rays, importance.seconds
        ));
    }
    if let Some(b) = &solution.balance {
        progress.stage(&format!(
            "first pass light: {:.2}% absorbed by diffuse surfaces, {:.2}% escaped, {:.2}% at back faces, {:.2}% at mirrors (and {:.2}% at the depth cap), {:.2}% on buried elements",
            100.0 * b.absorbed,
            100.0 * b.escaped,
            100.0 * b.back_faces,
            100.0 * b.mirrors,
            100.0 * b.depth_cap,
            100.0 * b.buried
        ));
    }
    let full = solver.shown_radiance(&solution);
    let indirect = (p.settings.render.direct == DirectMode::Pixel).then(|| solver.shown_indirect_radiance(&solution));
    let ambient = solver.ambient_shown(&solution);
    if let Some(why) = &ambient {
        progress.stage(&format!("first pass shown with the ambient term of what is unshot: {why}"));
    }
    (solution, Shown { full, indirect, ambient }, setup)
}

/// Each vertex's share of the image the run renders (`espelho_view::seen`), by way
/// of mirrors where the view pass reflects.
pub fn seen_by_the_camera(p: &Prepared) -> Vec<f64> {
    let depth = if p.settings.render.mode == RenderMode::TwoPass { p.settings.render.max_depth } else { 0 };
    let size = (p.settings.image.width, p.settings.image.height);
    espelho_view::seen::seen_by_camera(&p.mesh, p.caster.as_ref(), &p.scene.camera, size, depth)
}

/// What the first pass leaves off of what the settings ask for, and why (for the
/// log and `report.json`'s `first_pass.off`).
pub fn first_pass_off(settings: &RunSettings) -> Vec<String> {
    let (s, d) = (&settings.solver, espelho_radiosity::SolverSettings::default());
    let mut off = Vec::new();
    // The settings that only one of the two methods reads, where they differ from the defaults.
    let progressive_only = [
        ("samples", s.samples != d.samples),
        ("visibility", s.visibility != d.visibility),
        // A residual only `--direct pixel`'s rule raised was not set by the user.
        ("residual", settings.as_given("residual", s.residual) != d.residual),
        ("overshoot", s.overshoot != d.overshoot),
        ("group_tolerance", s.group_tolerance != d.group_tolerance),
        ("link_memory_mib", s.link_memory_mib != d.link_memory_mib),
        ("link_reuse", s.link_reuse != d.link_reuse),
        ("ambient", s.ambient != d.ambient),
    ];
    let jacobi_only = [
        ("noise", s.noise != d.noise),
        ("importance", s.importance != d.importance),
        ("jacobi_rays", s.jacobi_rays != d.jacobi_rays),
    ];
    let unused =
        |keys: &[(&'static str, bool)]| -> Vec<&'static str> { keys.iter().filter(|k| k.1).map(|k| k.0).collect() };
    let (ignored, method) = match s.method {
        FirstPassMethod::Jacobi => (unused(&progressive_only), "stochastic Jacobi"),
        _ => (unused(&jacobi_only), "progressive"),
    };
    if !ignored.is_empty() {
        off.push(format!("[solver] {} set but not used: the {method} method does not read them", ignored.join(", ")));
    }
    if s.method == FirstPassMethod::Jacobi && settings.refine.rounds > 0 {
        off.push(format!(
            "refinement ([meshing] refine = {}) is off: the stochastic Jacobi method solves on the mesh as meshed",
            settings.refine.rounds
        ));
    }
    off
}

/// The lights of `--direct pixel` (with their mirror images when the first pass
/// follows mirrors), or `None` under `--direct mesh`; logs what they are.
pub fn direct_lights<'a>(
    scene: &Scene,
    mesh: &'a Mesh,
    settings: &RunSettings,
    progress: &Progress,
) -> Option<DirectLights<'a>> {
    if settings.render.direct != DirectMode::Pixel {
        return None;
    }
    let lights = DirectLights::choosing(settings.render.light_selection, scene, mesh, mirror_light_depth(settings));
    let s = &lights.summary;
    let asked = match s.selection_asked {
        LightSelection::Auto => format!("auto: {} emitter elements, threshold {TREE_ABOVE_EMITTERS}", s.emitters),
        given => format!("{given} given"),
    };
    let chosen = match s.selection {
        LightSelection::Tree => {
            format!("chosen down a light tree ({asked}; {} nodes, depth {})", s.tree_nodes, s.tree_depth)
        }
        _ => format!("chosen by power ({asked})"),
    };
    progress.stage(&format!(
        "direct light per pixel: {} emitter elements, {} virtual emitters through {} mirrors (depth {}, {} chains cut by it, {} emitters limited to fewer), {chosen}, {:.2}s",
        s.emitters, s.virtual_emitters, s.apertures, s.max_depth, s.chains_cut_at_depth, s.emitters_depth_limited, s.seconds
    ));
    Some(lights)
}

/// The mirror depth of direct light by way of mirrors: the first pass's
/// `--mirror-depth` when it follows mirrors (`--mirrors` not `off`), else none, so
/// that `--direct pixel` moves the first pass's direct light to the pixels and
/// neither adds nor drops any.
pub fn mirror_light_depth(settings: &RunSettings) -> Option<u32> {
    (settings.solver.mirrors != MirrorMode::Off).then_some(settings.solver.mirror_depth)
}

/// Runs the view pass with progress. A Ctrl-C during it stops it at the next tile
/// (those not yet started stay black, and the stats say how many were rendered);
/// after a Ctrl-C that stopped the first pass it renders the whole image of the
/// solution so far, and a second Ctrl-C quits (see `main`).
pub fn view(p: &Prepared, shown: &Shown, lights: Option<&DirectLights>, progress: &Progress) -> (Image, ViewStats) {
    let mut view_scene = ViewScene::new(&p.mesh, shown.interpolated());
    if let Some(lights) = lights {
        view_scene = view_scene.with_direct(lights, p.settings.render.light_samples);
    }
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
    if lights.is_some() {
        progress.stage(&format!(
            "direct light: {} light samples per camera sample, {} shadow rays, {:.2}s of thread time casting them",
            p.settings.render.light_samples, stats.light_rays, stats.light_thread_seconds
        ));
    }
    (image, stats)
}

/// First pass, view pass, outputs (the view pass and the outputs on rank 0 alone).
fn run_two_pass(r: &RenderRequest, p: &mut Prepared, progress: &Progress, ranks: &dyn Ranks) -> Result<(), String> {
    let (solution, shown, setup, refinement) = solve(p, progress, ranks)?;
    let job = ReportRanks::gather(ranks);
    if !ranks.is_root() {
        return Ok(());
    }
    p.phases.push(setup);
    p.phases.push(Phase {
        name: "first_pass",
        seconds: solution.stats.seconds,
        rays: solution.stats.visibility_rays + solution.stats.mirror_rays,
    });
    let lights = direct_lights(&p.scene, &p.mesh, &p.settings, progress);
    if let Some(lights) = &lights {
        p.phases.push(Phase { name: "direct_lights", seconds: lights.summary.seconds, rays: 0 });
    }
    let (image, view_stats) = view(p, &shown, lights.as_ref(), progress);
    p.phases.push(Phase {
        name: "view_pass",
        seconds: view_stats.seconds,
        rays: view_stats.camera_rays + view_stats.reflected_rays + view_stats.light_rays,
    });

    let t = Instant::now();
    let out = &r.out;
    let exposure = p.settings.image.exposure;
    create_output_dir(out)?;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    write_exr(&out.join("image.exr"), image.width, image.height, &image.pixels).map_err(|e| io("image.exr", e))?;
    write_png(&out.join("image.png"), image.width, image.height, &image.pixels, exposure)
        .map_err(|e| io("image.png", e))?;
    write_mesh(&out.join("mesh.ply"), p, &shown.full, exposure).map_err(|e| io("mesh.ply", e))?;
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
        (!matches!(solution.stop, StopReason::Residual | StopReason::NoiseTarget)).then_some(solution.stop)
    };
    let report = Report {
        scene: &p.scene.source,
        backend: p.backend.name(),
        threads: p.threads,
        ranks: job,
        partial: partial_reason.is_some(),
        partial_reason,
        settings: &p.settings,
        mesh: ReportMesh {
            surfaces: p.scene.surfaces.len(),
            elements: p.mesh.elements.len(),
            vertices: p.mesh.positions.len(),
            diffuse_elements: p.mesh.elements.len() - mirror_elements,
            patches: p.mesh.patches.len(),
            patch_edge: p.settings.mesh.patch_edge,
            patch_elements: p.settings.mesh.patch_elements,
            mirror_elements,
            receiver_vertices: p.mesh.vertex_diffuse.iter().filter(|&&d| d).count(),
            joined: p.scene.joined,
            mirrors: &p.mirror_meshing,
        },
        first_pass: ReportFirstPass {
            method: p.settings.solver.method.name(),
            method_chosen: p.first_pass_choice.clone(),
            off: first_pass_off(&p.settings),
            ambient: shown.ambient.clone(),
            noise: solution.noise.clone(),
            balance: solution.balance,
            shots: solution.stats.shots,
            residual: solution.residual,
            stop_reason: solution.stop,
            visibility_rays: solution.stats.visibility_rays,
            mirror_rays: solution.stats.mirror_rays,
            rays_per_shot: solution.stats.visibility_rays as f64 / solution.stats.shots.max(1) as f64,
            visibility: solution.stats.visibility,
            links: solution.stats.links,
            stochastic: solution.stats.stochastic,
            shot_phases: solution.stats.phases,
            importance: (solution.stats.importance.rays > 0).then_some(solution.stats.importance),
            seconds: solution.stats.seconds,
            mirrors: solution.mirrors,
            refinement,
        },
        view_pass: view_stats,
        direct_lights: lights.as_ref().map(|l| l.summary),
        phases: &p.phases,
        warnings: &p.scene.warnings,
        peak_memory_bytes: crate::peak_memory_bytes(),
    };
    write_json(&out.join("report.json"), &report).map_err(|e| io("report.json", e))?;
    progress.stage(&format!("wrote image.exr, image.png, mesh.ply and report.json in {}", out.display()));
    Ok(())
}

/// The reference path tracer, no first pass: image, variance, snapshots, report;
/// its tiles shared among `ranks`, whose rank 0 writes. `--max-seconds`, when
/// given, stops it after the pass (of 1, 1, 2, 4 … samples) that ends past it.
fn run_path(r: &RenderRequest, p: &mut Prepared, progress: &Progress, ranks: &dyn Ranks) -> Result<(), String> {
    let view = p.settings.view();
    let settings = PathSettings {
        width: view.width,
        height: view.height,
        spp: view.spp,
        seed: view.seed,
        max_bounces: 1024,
        max_seconds: if r.request.flags.given("max_seconds") { p.settings.solver.max_seconds } else { f64::INFINITY },
        interrupt: Some(&crate::INTERRUPTED),
    };
    let exposure = p.settings.image.exposure;
    let scene = PathScene::choosing(p.settings.render.light_selection, &p.mesh);
    progress.stage(&format!(
        "path tracer's lights: next-event estimation chooses emitters {} ({} asked)",
        match scene.selection() {
            LightSelection::Tree => "down a light tree",
            _ => "by power",
        },
        p.settings.render.light_selection
    ));
    let camera = PinholeCamera::new(&p.scene.camera, settings.width, settings.height);
    let out = &r.out;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    let mut snapshots = Vec::new();
    let mut snapshot_error = None;
    if r.snapshots && ranks.is_root() {
        create_output_dir(&out.join("snapshots"))?;
    }
    let bar = progress.bar(0, "path tracer");
    let (image, stats) = p.pool.install(|| {
        render_path_on(
            ranks,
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
    let job = ReportRanks::gather(ranks);
    if !ranks.is_root() {
        return Ok(());
    }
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
        light_selection: scene.selection().name(),
        scene: &p.scene.source,
        backend: p.backend.name(),
        threads: p.threads,
        ranks: job,
        mode: "path",
        width: settings.width,
        height: settings.height,
        spp: image.spp,
        requested_spp: settings.spp,
        partial: image.spp < settings.spp,
        partial_reason: (image.spp < settings.spp).then_some(
            if settings.max_seconds.is_finite() && !crate::INTERRUPTED.load(Ordering::Relaxed) {
                "time budget"
            } else {
                "interrupted"
            },
        ),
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
        peak_memory_bytes: crate::peak_memory_bytes(),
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
            normal: p.mesh.vertex_normal[v].to_array(),
            radiance: radiance[v],
        })
        .collect();
    let faces: Vec<[u32; 3]> = p.mesh.elements.iter().map(|e| e.vertices).collect();
    write_ply(path, &vertices, &faces, exposure)
}
