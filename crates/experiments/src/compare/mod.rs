//! `espelho compare`: one pass against two against the truth. Every method is run
//! at a ladder of budgets and each point is scored against a reference image.

mod output;

use std::path::Path;
use std::time::Instant;

use espelho_evaluate::{compare, error_map, flip_mean, reference_noise_rel_mse, Metrics};
use espelho_output::{read_exr, write_exr, write_json, write_png, write_png8};
use espelho_pipeline::prepare::{check_output_dir, create_output_dir};
use espelho_pipeline::render::direct_lights;
use espelho_pipeline::{prepare, Flags, Prepared, Progress, RunSettings, SceneArgs};
use espelho_radiosity::{FirstPassMethod, JacobiSolver, MirrorMode, Snapshot, Solution, Solver, SolverSettings};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathScene, PathSettings};
use espelho_view::view::{render_view, Image, ViewMode, ViewScene, ViewSettings};
use espelho_view::{DirectMode, RenderSettings};
use output::{slug, write_csv, write_html, CompareReport, Point, Summary};
use plotters::style::{RGBColor, BLACK, BLUE, CYAN, GREEN, MAGENTA, RED};
use serde::{Deserialize, Serialize};

use crate::plot;

/// `espelho compare`.
#[derive(clap::Args, Debug)]
#[command(mut_arg("mode", |a| a.hide(true)), mut_arg("mirrors", |a| a.hide(true)), mut_arg("direct", |a| a.hide(true)))]
pub struct CompareArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Every stage's flags.
    #[command(flatten)]
    pub flags: Flags,
    /// Output directory (the reference is cached here).
    #[arg(long, default_value = "out/compare")]
    pub out: std::path::PathBuf,
    /// Seconds the whole comparison fits in (reference included when it is made).
    #[arg(long, default_value_t = 120.0)]
    pub budget: f64,
    /// A reference image (OpenEXR) instead of a path-traced one.
    #[arg(long)]
    pub reference: Option<std::path::PathBuf>,
    /// Path-trace the reference on this many MPI ranks: runs `mpirun -np N espelho
    /// render --mode path …` (an espelho built with `--features mpi`; `ESPELHO_MPIRUN`
    /// names another launcher). The image is the one process's, bit for bit, at the
    /// samples the budget allows.
    #[arg(long, value_name = "N")]
    pub reference_ranks: Option<usize>,
}

/// The metrics of an image against the reference, FLIP included.
fn score(pixels: &[[f32; 3]], reference: &[[f32; 3]], p: &Prepared) -> Result<(Metrics, f64), String> {
    let metrics = compare(pixels, reference).map_err(|e| e.to_string())?;
    let exposure = p.settings.image.exposure;
    let flip = flip_mean(pixels, reference, p.settings.view().width, p.settings.view().height, exposure)
        .map_err(|e| e.to_string())?;
    Ok((metrics, flip))
}

/// How the reference was made, cached beside it so a second compare can reuse it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct ReferenceInfo {
    scene: String,
    width: u32,
    height: u32,
    seed: u64,
    spp: u32,
    seconds: f64,
    /// The ranks it was path traced on (one in this process; absent from older caches).
    #[serde(default = "one_rank")]
    ranks: usize,
}

fn one_rank() -> usize {
    1
}

/// A first-pass method: its name, how the first pass solves and its mirror mode,
/// whether eye rays reflect, and where the view pass takes direct light from.
struct RadiosityMethod {
    name: &'static str,
    first_pass: FirstPassMethod,
    mirrors: MirrorMode,
    view: ViewMode,
    direct: DirectMode,
}

/// `espelho compare`; `given` names the settings whose flags were given.
pub fn run(args: &CompareArgs, given: std::collections::BTreeSet<String>) -> Result<(), String> {
    crate::refuse_flags(
        &given,
        &["mode", "mirrors", "direct"],
        "compare runs every method, mirror mode and source of direct light itself",
    )?;
    if !(args.budget.is_finite() && args.budget > 0.0) {
        return Err(format!("--budget: expected a positive number of seconds, found {}", args.budget));
    }
    match (args.reference_ranks, &args.reference) {
        (Some(0), _) => return Err("--reference-ranks: expected at least 1 rank, found 0".into()),
        (Some(_), Some(path)) => {
            return Err(format!("--reference-ranks: the reference is given (--reference {})", path.display()))
        }
        _ => {}
    }
    check_output_dir(&args.out)?;
    let flags = Flags { given, ..args.flags.clone() };
    let progress = Progress::new();
    let p = prepare(&args.scene.request(flags.clone()), &progress)?;
    // The pixel-direct methods run at their own defaults (a coarser mesh and an
    // earlier residual for the progressive pass where the command line does not set them, see
    // `espelho_pipeline::settings::PIXEL_DIRECT_EDGE_FACTOR`): each method as a user
    // would run it.
    let mut pixel_flags = flags;
    pixel_flags.render.direct = DirectMode::Pixel;
    pixel_flags.given.insert("direct".to_string());
    let pixel_p = prepare(&args.scene.request(pixel_flags), &progress)?;
    create_output_dir(&args.out.join("images"))?;
    let started = Instant::now();

    let two_pass = |name, mirrors, direct| RadiosityMethod {
        name,
        first_pass: FirstPassMethod::Progressive,
        mirrors,
        view: ViewMode::ReflectMirrors,
        direct,
    };
    // The stochastic Jacobi pass follows mirrors exactly in any mode but `off`.
    let jacobi_mirrors = if p.scene.has_mirrors() { MirrorMode::Flux } else { MirrorMode::Off };
    let jacobi = |name, direct| RadiosityMethod {
        first_pass: FirstPassMethod::Jacobi,
        ..two_pass(name, jacobi_mirrors, direct)
    };
    let mut methods = vec![
        RadiosityMethod {
            name: "radiosity",
            first_pass: FirstPassMethod::Progressive,
            mirrors: MirrorMode::Off,
            view: ViewMode::FirstHit,
            direct: DirectMode::Mesh,
        },
        two_pass("two-pass off", MirrorMode::Off, DirectMode::Mesh),
        two_pass("two-pass off, pixel direct", MirrorMode::Off, DirectMode::Pixel),
        jacobi("two-pass jacobi", DirectMode::Mesh),
        jacobi("two-pass jacobi, pixel direct", DirectMode::Pixel),
    ];
    let mut skipped = Vec::new();
    if p.scene.has_mirrors() {
        methods.push(two_pass("two-pass paper", MirrorMode::Paper, DirectMode::Mesh));
        methods.push(two_pass("two-pass flux", MirrorMode::Flux, DirectMode::Mesh));
        methods.push(two_pass("two-pass flux, pixel direct", MirrorMode::Flux, DirectMode::Pixel));
        methods.push(two_pass("two-pass images", MirrorMode::Images, DirectMode::Mesh));
        methods.push(two_pass("two-pass images, pixel direct", MirrorMode::Images, DirectMode::Pixel));
    } else {
        skipped.push(
            "two-pass paper, flux and images (with either direct light): the scene has no mirrors, so they equal two-pass off"
                .to_string(),
        );
    }

    // The reference: given, cached, or path traced now with a share of the budget.
    let (reference, reference_name, reference_info, reference_variance) = match &args.reference {
        Some(path) => {
            let (w, h, pixels) = read_exr(path)?;
            if (w, h) != (p.settings.view().width, p.settings.view().height) {
                return Err(format!(
                    "{}: the reference is {w}x{h}, the comparison {}x{}",
                    path.display(),
                    p.settings.view().width,
                    p.settings.view().height
                ));
            }
            // A reference path traced by `render --mode path` has its variance beside it.
            let variance = read_variance(&path.with_file_name("variance.exr"), w, h);
            (pixels, path.display().to_string(), None, variance)
        }
        None => {
            let made = cached_or_new_reference(&p, args, 0.4 * args.budget, &progress)?;
            (made.pixels, "reference.exr".to_string(), Some(made.info), made.variance)
        }
    };
    let reference_noise = reference_variance.and_then(|v| reference_noise_rel_mse(&reference, &v).ok());
    if let Some(noise) = reference_noise {
        progress.stage(&format!("the reference's own noise adds about {noise:.2e} to every relMSE against it"));
    }
    let remaining = (args.budget - started.elapsed().as_secs_f64()).max(0.05 * args.budget);
    let share = remaining / (methods.len() + 1) as f64;
    let camera = PinholeCamera::new(&p.scene.camera, p.settings.view().width, p.settings.view().height);

    let mut points = Vec::new();
    let mut finals: Vec<(&'static str, Vec<[f32; 3]>)> = Vec::new();
    for method in &methods {
        let prepared = match method.direct {
            DirectMode::Mesh => &p,
            DirectMode::Pixel => &pixel_p,
        };
        let (mut method_points, image) = run_radiosity(prepared, method, share, &camera, &reference, &progress)?;
        progress.stage(&format!(
            "{}: {} points, relMSE {:.4}",
            method.name,
            method_points.len(),
            method_points.last().map_or(f64::NAN, |q| q.metrics.overall.rel_mse)
        ));
        points.append(&mut method_points);
        finals.push((method.name, image.pixels));
    }
    let (mut path_points, image) = run_path(&p, share, &camera, &reference)?;
    progress.stage(&format!(
        "path: {} points, relMSE {:.4}",
        path_points.len(),
        path_points.last().map_or(f64::NAN, |q| q.metrics.overall.rel_mse)
    ));
    points.append(&mut path_points);
    finals.push(("path", image));

    // Files.
    let out = &args.out;
    let io = |name: &str, e: std::io::Error| format!("{}: cannot write: {e}", out.join(name).display());
    write_csv(&out.join("errors.csv"), &points).map_err(|e| io("errors.csv", e))?;
    let all: Vec<&'static str> = methods.iter().map(|m| m.name).chain(["path"]).collect();
    plot_errors(&out.join("errors.svg"), &p.scene.source, &all, &points).map_err(|e| format!("errors.svg: {e}"))?;
    plot::svg_to_png(&out.join("errors.svg"), &out.join("errors.png"))?;
    let exposure = p.settings.image.exposure;
    let (w, h) = (p.settings.view().width, p.settings.view().height);
    write_png(&out.join("images/reference.png"), w, h, &reference, exposure)
        .map_err(|e| io("images/reference.png", e))?;
    for (name, pixels) in &finals {
        let file = slug(name);
        write_png(&out.join(format!("images/{file}.png")), w, h, pixels, exposure).map_err(|e| io(&file, e))?;
        write_exr(&out.join(format!("images/{file}.exr")), w, h, pixels).map_err(|e| io(&file, e))?;
        write_png8(&out.join(format!("images/{file}-error.png")), w, h, &error_map(pixels, &reference))
            .map_err(|e| io(&file, e))?;
    }
    let summary: Vec<Summary> = all
        .iter()
        .map(|&method| {
            let mine: Vec<&Point> = points.iter().filter(|q| q.method == method).collect();
            Summary {
                method,
                seconds_to_rel_mse_0_01: mine.iter().find(|q| q.metrics.overall.rel_mse <= 0.01).map(|q| q.seconds),
                seconds_to_rel_mse_0_002: mine.iter().find(|q| q.metrics.overall.rel_mse <= 0.002).map(|q| q.seconds),
                lowest_rel_mse: mine.iter().map(|q| q.metrics.overall.rel_mse).fold(f64::INFINITY, f64::min),
                noise: mine.last().and_then(|q| q.noise),
            }
        })
        .collect();
    let report = CompareReport {
        scene: &p.scene.source,
        width: w,
        height: h,
        budget_seconds: args.budget,
        backend: p.backend.name(),
        threads: p.threads,
        ambient: p.settings.solver.ambient,
        reference: &reference_name,
        reference_info,
        reference_noise_rel_mse: reference_noise,
        methods: all.clone(),
        skipped: skipped.clone(),
        points: &points,
        summary: summary.clone(),
    };
    write_json(&out.join("compare.json"), &report).map_err(|e| io("compare.json", e))?;
    write_html(&out.join("report.html"), &report).map_err(|e| io("report.html", e))?;

    println!("compare: {} ({}x{}, reference {reference_name})", p.scene.source, w, h);
    println!();
    println!("| method | seconds to relMSE 0.01 | seconds to relMSE 0.002 | lowest relMSE | first pass's noise |");
    println!("|---|---:|---:|---:|---:|");
    for s in &summary {
        let [t, t2] = s.seconds_to_targets();
        let noise = s.noise.map_or("—".to_string(), |n| format!("{n:.2e}"));
        println!("| {} | {t} | {t2} | {:.4} | {noise} |", s.method, s.lowest_rel_mse);
    }
    if let Some(noise) = reference_noise {
        println!();
        println!("The reference's own noise adds about {noise:.2e} to every relMSE above (from its variance).");
    }
    for s in &skipped {
        println!("skipped: {s}");
    }
    progress.stage(&format!(
        "wrote errors.csv, errors.svg, errors.png, compare.json, report.html and images/ in {}",
        out.display()
    ));
    Ok(())
}

/// compare's own reference: the image, how it was made, and its variance (absent
/// from a cache written before the variance was kept).
struct CachedReference {
    pixels: Vec<[f32; 3]>,
    info: ReferenceInfo,
    variance: Option<Vec<[f32; 3]>>,
}

/// The reference path-traced image, from the cache in `out` when it matches the settings.
fn cached_or_new_reference(
    p: &Prepared,
    args: &CompareArgs,
    seconds: f64,
    progress: &Progress,
) -> Result<CachedReference, String> {
    let out = args.out.as_path();
    let seed = p.settings.view().seed ^ 0x5245_4645_5245_4e43; // independent of the path method's samples
    let (exr, json) = (out.join("reference.exr"), out.join("reference.json"));
    let variance_exr = out.join("reference-variance.exr");
    if let (Ok(text), Ok((w, h, pixels))) = (std::fs::read_to_string(&json), read_exr(&exr)) {
        if let Ok(info) = serde_json::from_str::<ReferenceInfo>(&text) {
            if info.scene == p.scene.source
                && (info.width, info.height, info.seed) == (p.settings.view().width, p.settings.view().height, seed)
                && (w, h) == (info.width, info.height)
            {
                progress.stage(&format!("reusing the cached reference ({} spp, {:.1}s)", info.spp, info.seconds));
                let variance = read_variance(&variance_exr, w, h);
                return Ok(CachedReference { pixels, info, variance });
            }
        }
    }
    if let Some(ranks) = args.reference_ranks {
        return reference_on_ranks(p, args, ranks, seed, seconds, progress);
    }
    let settings = PathSettings {
        width: p.settings.view().width,
        height: p.settings.view().height,
        spp: 1 << 20,
        seed,
        max_bounces: 1024,
        max_seconds: seconds,
        interrupt: None,
    };
    let scene = PathScene::new(&p.mesh);
    let camera = PinholeCamera::new(&p.scene.camera, settings.width, settings.height);
    let (image, stats) =
        p.pool.install(|| render_path(&scene, &camera, p.caster.as_ref(), &settings, &mut |_| {}, &|_, _| {}));
    let info = ReferenceInfo {
        scene: p.scene.source.clone(),
        width: settings.width,
        height: settings.height,
        seed,
        spp: image.spp,
        seconds: stats.seconds,
        ranks: 1,
    };
    write_exr(&exr, settings.width, settings.height, &image.mean.pixels)
        .map_err(|e| format!("{}: {e}", exr.display()))?;
    write_exr(&variance_exr, settings.width, settings.height, &image.variance.pixels)
        .map_err(|e| format!("{}: {e}", variance_exr.display()))?;
    write_json(&json, &info).map_err(|e| format!("{}: {e}", json.display()))?;
    progress.stage(&format!("reference: path traced at {} spp in {:.1}s", image.spp, stats.seconds));
    Ok(CachedReference { pixels: image.mean.pixels, info, variance: Some(image.variance.pixels) })
}

/// The reference path traced by `ranks` ranks of `mpirun -np N espelho render --mode
/// path` (the launcher `ESPELHO_MPIRUN` names, `mpirun` by default) into `out`'s
/// `reference-ranks/`, then cached like compare's own.
fn reference_on_ranks(
    p: &Prepared,
    args: &CompareArgs,
    ranks: usize,
    seed: u64,
    seconds: f64,
    progress: &Progress,
) -> Result<CachedReference, String> {
    let out = args.out.join("reference-ranks");
    let program = std::env::current_exe().map_err(|e| format!("--reference-ranks: cannot find this program: {e}"))?;
    let launcher = std::env::var("ESPELHO_MPIRUN").unwrap_or_else(|_| "mpirun".into());
    let mut words = launcher.split_whitespace();
    let Some(first) = words.next() else {
        return Err("ESPELHO_MPIRUN: expected a launcher command, found nothing".into());
    };
    let (view, mesh) = (p.settings.view(), &p.settings.mesh);
    let mut command = std::process::Command::new(first);
    command.args(words).args(["-np", &ranks.to_string()]).arg(&program).arg("render");
    if let Some(scene) = &args.scene.scene {
        command.arg(scene);
    }
    command.args(["--backend", &args.scene.backend, "--mode", "path"]);
    command.args(["--width", &view.width.to_string(), "--height", &view.height.to_string()]);
    command.args(["--spp", &(1u32 << 20).to_string(), "--seed", &seed.to_string()]);
    command.args(["--max-seconds", &seconds.to_string(), "--max-edge", &mesh.max_edge.to_string()]);
    command.args(["--mirror-max-edge", &mesh.mirror_max_edge.to_string()]);
    if let Some(threads) = args.scene.threads {
        command.args(["--threads", &threads.to_string()]);
    }
    command.arg("--out").arg(&out);
    progress.stage(&format!("reference: path tracing on {ranks} ranks ({launcher} -np {ranks} … render --mode path)"));
    let run = command.output().map_err(|e| format!("--reference-ranks: cannot run `{launcher}`: {e}"))?;
    if !run.status.success() {
        let stderr = String::from_utf8_lossy(&run.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(12).collect();
        return Err(format!(
            "--reference-ranks {ranks}: `{launcher} -np {ranks} {} render …` failed ({}):\n{}",
            program.display(),
            run.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        ));
    }
    let report: serde_json::Value = std::fs::read_to_string(out.join("report.json"))
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .ok_or_else(|| format!("{}: the ranks' render left no report", out.join("report.json").display()))?;
    let (w, h, pixels) = read_exr(&out.join("image.exr"))?;
    let variance = read_variance(&out.join("variance.exr"), w, h);
    let info = ReferenceInfo {
        scene: p.scene.source.clone(),
        width: w,
        height: h,
        seed,
        spp: report["spp"].as_u64().unwrap_or(0) as u32,
        seconds: report["seconds"].as_f64().unwrap_or(0.0),
        ranks,
    };
    let (exr, json) = (args.out.join("reference.exr"), args.out.join("reference.json"));
    for (from, to) in [("image.exr", exr.clone()), ("variance.exr", args.out.join("reference-variance.exr"))] {
        std::fs::rename(out.join(from), &to).map_err(|e| format!("{}: {e}", to.display()))?;
    }
    write_json(&json, &info).map_err(|e| format!("{}: {e}", json.display()))?;
    std::fs::remove_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    progress.stage(&format!("reference: path traced on {ranks} ranks at {} spp in {:.1}s", info.spp, info.seconds));
    Ok(CachedReference { pixels, info, variance })
}

/// The variance image at `path` when there is one of `width` × `height` (else none:
/// the reference's noise is then not estimated).
fn read_variance(path: &Path, width: u32, height: u32) -> Option<Vec<[f32; 3]>> {
    read_exr(path).ok().filter(|(w, h, _)| (*w, *h) == (width, height)).map(|(_, _, pixels)| pixels)
}

/// A first-pass method at snapshots after 1, 2, 4, … shots, each shown through the view pass.
fn run_radiosity(
    p: &Prepared,
    method: &RadiosityMethod,
    seconds: f64,
    camera: &PinholeCamera,
    reference: &[[f32; 3]],
    progress: &Progress,
) -> Result<(Vec<Point>, Image), String> {
    let settings = SolverSettings {
        method: method.first_pass,
        mirrors: method.mirrors,
        max_seconds: 0.8 * seconds,
        ..p.settings.solver
    };
    let view_settings = ViewSettings { mode: method.view, ..p.settings.view() };
    let run_settings = RunSettings {
        solver: settings,
        render: RenderSettings { direct: method.direct, ..p.settings.render },
        ..p.settings.clone()
    };
    let lights = direct_lights(&p.scene, &p.mesh, &run_settings, progress);
    let light_samples = p.settings.render.light_samples;
    let mut points = Vec::new();
    let mut error = None;
    let mut show = |radiance: &[[f64; 3]], work: Work| -> Option<Image> {
        let mut view = ViewScene::new(&p.mesh, radiance);
        if let Some(lights) = &lights {
            view = view.with_direct(lights, light_samples);
        }
        let (image, stats) = render_view(&view, camera, p.caster.as_ref(), &view_settings, &|_, _| {});
        match score(&image.pixels, reference, p) {
            Ok((metrics, flip)) => points.push(Point {
                method: method.name,
                work: work.shots,
                seconds: work.seconds + stats.seconds,
                rays: work.rays + stats.camera_rays + stats.reflected_rays + stats.light_rays,
                metrics,
                flip,
                noise: work.noise,
            }),
            Err(e) => error = Some(e),
        }
        Some(image)
    };
    let image = match method.first_pass {
        FirstPassMethod::Jacobi => shown_by_jacobi(p, method.direct, settings, &mut show),
        _ => shown_by_progressive(p, method.direct, settings, &mut show),
    };
    if let Some(e) = error {
        return Err(format!("{}: {e}", method.name));
    }
    Ok((points, image.expect("the final view was rendered")))
}

/// What a first pass had done when its image was shown: shots (or iterations),
/// seconds, rays, and its noise estimate where it makes one.
struct Work {
    shots: u64,
    seconds: f64,
    rays: u64,
    noise: Option<f64>,
}

/// Shows a first pass's vertex radiance through the view pass and scores it.
type Show<'a> = dyn FnMut(&[[f64; 3]], Work) -> Option<Image> + Send + 'a;

/// The progressive first pass, `show`n after 1, 2, 4, … shots and at its end (that image returned).
fn shown_by_progressive(p: &Prepared, direct: DirectMode, settings: SolverSettings, show: &mut Show) -> Option<Image> {
    let ladder: Vec<u64> = (0..40).map(|k| 1u64 << k).collect();
    let solver = Solver::new(&p.scene, &p.mesh, settings);
    let solution = p.pool.install(|| {
        solver.solve_observed(p.caster.as_ref(), &mut |_, _| {}, &ladder, &mut |s: Snapshot| {
            let radiance = match direct {
                DirectMode::Mesh => solver.shown_radiance_of_snapshot(&s),
                DirectMode::Pixel => solver.shown_indirect_radiance_of_snapshot(&s),
            };
            show(&radiance, Work { shots: s.shots, seconds: s.seconds, rays: s.visibility_rays, noise: None });
        })
    });
    // The last point as the snapshots before it, so that the curve is the method's.
    let radiance = match direct {
        DirectMode::Mesh => solver.radiance_as_asked(&solution),
        DirectMode::Pixel => solver.indirect_radiance_as_asked(&solution),
    };
    let stats = &solution.stats;
    let work = Work {
        shots: stats.shots,
        seconds: stats.seconds,
        rays: stats.visibility_rays + stats.mirror_rays,
        noise: None,
    };
    p.pool.install(|| show(&radiance, work))
}

/// The stochastic Jacobi first pass, `show`n after 1, 2, 4, … walks and at its end
/// (that image returned), with its noise estimate.
fn shown_by_jacobi(p: &Prepared, direct: DirectMode, settings: SolverSettings, show: &mut Show) -> Option<Image> {
    let solver = JacobiSolver::new(&p.scene, &p.mesh, settings);
    let shown = |s: &Solution| match direct {
        DirectMode::Mesh => solver.shown_radiance(s),
        DirectMode::Pixel => solver.shown_indirect_radiance(s),
    };
    let work = |s: &Solution| Work {
        shots: s.stats.shots,
        seconds: s.stats.seconds,
        rays: s.stats.visibility_rays,
        noise: s.noise.as_ref().map(|n| n.relative_rms_standard_error),
    };
    let solution = p.pool.install(|| {
        solver.solve_observed(p.caster.as_ref(), &mut |_, _| {}, &mut |s: &Solution| {
            show(&shown(s), work(s));
        })
    });
    p.pool.install(|| show(&shown(&solution), work(&solution)))
}

/// The path tracer at doubling samples per pixel, within its share of the budget.
fn run_path(
    p: &Prepared,
    seconds: f64,
    camera: &PinholeCamera,
    reference: &[[f32; 3]],
) -> Result<(Vec<Point>, Vec<[f32; 3]>), String> {
    let settings = PathSettings {
        width: p.settings.view().width,
        height: p.settings.view().height,
        spp: 1 << 20,
        seed: p.settings.view().seed,
        max_bounces: 1024,
        max_seconds: seconds,
        interrupt: None,
    };
    let scene = PathScene::new(&p.mesh);
    let start = Instant::now();
    let mut points = Vec::new();
    let mut error = None;
    let (image, _) = p.pool.install(|| {
        render_path(
            &scene,
            camera,
            p.caster.as_ref(),
            &settings,
            &mut |snap| match score(&snap.mean.pixels, reference, p) {
                Ok((metrics, flip)) => points.push(Point {
                    method: "path",
                    work: snap.spp as u64,
                    seconds: start.elapsed().as_secs_f64(),
                    rays: snap.rays,
                    metrics,
                    flip,
                    noise: None,
                }),
                Err(e) => error = Some(e),
            },
            &|_, _| {},
        )
    });
    if let Some(e) = error {
        return Err(format!("path: {e}"));
    }
    Ok((points, image.mean.pixels))
}

/// relMSE against seconds, log-log, one curve per method.
fn plot_errors(path: &Path, title: &str, methods: &[&'static str], points: &[Point]) -> Result<(), String> {
    let positive: Vec<&Point> = points.iter().filter(|q| q.seconds > 0.0 && q.metrics.overall.rel_mse > 0.0).collect();
    if positive.is_empty() {
        return Err("no points to plot".into());
    }
    let spec = plot::LogLog {
        title: format!("{title}: error against run time"),
        size: (760, 500),
        x_range: plot::extent(positive.iter().map(|q| q.seconds)),
        y_range: plot::extent(positive.iter().map(|q| q.metrics.overall.rel_mse)),
        x_desc: "seconds",
        y_desc: "relMSE against the reference",
        y_label_area: 70,
        x_format: &|x| format!("{}", (x * 1e4).round() / 1e4),
        y_format: &|y| format!("{y:.0e}"),
    };
    plot::log_log_svg(path, &spec, |chart| {
        let palette = [
            RED,
            BLUE,
            GREEN,
            MAGENTA,
            CYAN,
            BLACK,
            RGBColor(230, 140, 0),
            RGBColor(120, 60, 160),
            RGBColor(0, 130, 130),
        ];
        for (i, &method) in methods.iter().enumerate() {
            let curve: Vec<(f64, f64)> = positive
                .iter()
                .filter(|q| q.method == method)
                .map(|q| (q.seconds, q.metrics.overall.rel_mse))
                .collect();
            plot::curve(chart, &curve, palette[i % palette.len()], method, 3)?;
        }
        Ok(())
    })
}
