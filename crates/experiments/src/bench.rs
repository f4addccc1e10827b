//! `espelho bench`: ray rates of both passes beside each backend's bare loop over
//! the very same rays, at one thread and at every core, for every backend asked for
//! (`--backend embree,obvhs`: the rays are recorded once, with the first).

use std::time::Instant;

use espelho_radiosity::{MirrorMode, ShotPhases, Solver, VisibilityMode};
use espelho_raycast::record::{RecordingCaster, TimingCaster};
use espelho_raycast::{Backend, Query, Ray, StagedBatch};
use espelho_view::camera::PinholeCamera;
use espelho_view::path::{render_path, PathScene, PathSettings};
use espelho_view::view::{render_view, ViewMode, ViewScene, ViewSettings};
use rayon::prelude::*;
use serde::Serialize;

use espelho_pipeline::{prepare, Flags, Prepared, Progress, SceneArgs};

/// `espelho bench`: the settings of meshing, the first pass, the image and the view
/// pass apply (the mode is its own: every pass is timed).
#[derive(clap::Args, Debug)]
#[command(
    mut_arg("mode", |a| a.hide(true)),
    mut_arg("mirrors", |a| a.hide(true)),
    mut_arg("direct", |a| a.hide(true)),
    mut_arg("light_samples", |a| a.hide(true)),
    mut_arg("light_selection", |a| a.hide(true))
)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Every stage's flags.
    #[command(flatten)]
    pub flags: Flags,
    /// Shots of the first pass to time.
    #[arg(long, default_value_t = 200)]
    pub shots: u64,
    /// Rounds of timings: each round times every column once; the best of each is reported, and each
    /// scaling is the median of the rounds' pairs.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Also write the tables as JSON to this file.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
    /// Skip the full first-pass solves that compare the mirror modes.
    #[arg(long)]
    pub skip_modes: bool,
    /// Rounds of the full solves by mirror mode (each about a minute): each round solves
    /// every mode once; the best of each is reported.
    #[arg(long, default_value_t = 3)]
    pub mode_rounds: u32,
    /// Also solve the first pass (the scene's mirror mode, every core) to this residual,
    /// within the `--max-seconds` budget, and report its time: the large scenes' figure.
    #[arg(long)]
    pub solve_to: Option<f64>,
}

/// From the start of the command to the first shot: the stages of setup.
#[derive(Debug, Serialize)]
struct Setup {
    /// Load (parse, weld, join), mesh, build the ray-casting scene, and set up the
    /// first pass (receivers, mirror patches), in seconds each.
    phases: Vec<(String, f64)>,
    /// From the command's start to the moment the first shot could begin.
    start_to_first_shot_seconds: f64,
    faces: usize,
    surfaces: usize,
    receivers: usize,
}

/// A backend being timed: its caster (`None`: the prepared one) and its build time.
struct Timed {
    backend: Backend,
    own: Option<Box<dyn espelho_raycast::RayCaster>>,
    build_seconds: f64,
}

/// One backend's acceleration structure, built over the mesh.
#[derive(Debug, Serialize)]
struct BuildRow {
    backend: &'static str,
    seconds: f64,
    /// What the backend holds for the mesh (`RayCaster::memory_bytes`).
    memory_bytes: u64,
}

/// One full first-pass solve to `--solve-to`.
#[derive(Debug, Serialize)]
struct SolveRow {
    residual_target: f64,
    max_seconds: f64,
    seconds: f64,
    shots: u64,
    residual: f64,
    stop_reason: String,
    threads: usize,
}

#[derive(Debug, Serialize)]
struct Row {
    backend: &'static str,
    pass: &'static str,
    threads: usize,
    rays: u64,
    /// Mean rays per call the pass makes.
    rays_per_batch: f64,
    /// Rays over the whole pass's time (the pass's own work included).
    renderer_rays_per_second: f64,
    /// Rays over the time spent inside the pass's ray-casting calls (conversion to
    /// the backend's layout included), per thread, times the threads.
    in_calls_rays_per_second: f64,
    /// The backend's own bare loop over the same rays.
    bare_rays_per_second: f64,
    /// renderer / bare: the share of its backend's rate the whole pass keeps.
    ratio: f64,
    /// in calls / bare: the share its calls keep.
    in_calls_ratio: f64,
    /// The share of the pass's thread time spent in ray-casting calls.
    share_in_calls: f64,
    /// At more than one thread: the median over the rounds of the pass's time at one
    /// thread over its time at these threads, each round's two runs timed one after
    /// the other (a slow spell of a shared host falls on both), and the same of the
    /// bare loop (the host's own scaling, for reading the pass's). One at one thread.
    scaling: f64,
    bare_scaling: f64,
}

/// A pass's timings over one backend at one thread count, in seconds: the pass, the
/// pass with its calls timed and the thread time in those calls, and the bare loop.
#[derive(Debug, Clone, Copy)]
struct PassTimes {
    pass: f64,
    timed_pass: f64,
    in_calls: f64,
    bare: f64,
}

impl PassTimes {
    const UNSET: PassTimes =
        PassTimes { pass: f64::INFINITY, timed_pass: f64::INFINITY, in_calls: f64::INFINITY, bare: f64::INFINITY };

    /// The best of each timing (the time in calls from the same run as the best
    /// timed pass, so that it stays a share of it).
    fn best(self, other: PassTimes) -> PassTimes {
        let timed = if other.timed_pass < self.timed_pass { other } else { self };
        PassTimes {
            pass: self.pass.min(other.pass),
            timed_pass: timed.timed_pass,
            in_calls: timed.in_calls,
            bare: self.bare.min(other.bare),
        }
    }
}

impl Row {
    /// A row from the rays, the calls they came in and the timings.
    fn new(backend: &'static str, pass: &'static str, threads: usize, rays: u64, batches: usize, t: PassTimes) -> Row {
        let in_calls = t.in_calls / threads as f64;
        Row {
            backend,
            pass,
            threads,
            rays,
            rays_per_batch: rays as f64 / batches.max(1) as f64,
            renderer_rays_per_second: rays as f64 / t.pass,
            in_calls_rays_per_second: rays as f64 / in_calls,
            bare_rays_per_second: rays as f64 / t.bare,
            ratio: t.bare / t.pass,
            in_calls_ratio: t.bare / in_calls,
            share_in_calls: in_calls / t.timed_pass,
            scaling: 1.0,
            bare_scaling: 1.0,
        }
    }
}

/// The timed first pass by step of its shots ([`ShotPhases`]) at one thread count:
/// each step's median over the rounds, and the median of the whole solve (the call,
/// freeing included), so that the share two threads cannot split can be read beside
/// the pass's scaling.
#[derive(Debug, Serialize)]
struct StepsRow {
    backend: &'static str,
    threads: usize,
    solve_seconds: f64,
    steps: ShotPhases,
}

impl StepsRow {
    /// The row of `runs`: each run's solve seconds and steps.
    fn new(backend: &'static str, threads: usize, runs: &[(f64, ShotPhases)]) -> StepsRow {
        let over_runs = |of: &dyn Fn(&(f64, ShotPhases)) -> f64| median(runs.iter().map(of));
        StepsRow {
            backend,
            threads,
            solve_seconds: over_runs(&|r| r.0),
            steps: ShotPhases {
                gather_seconds: over_runs(&|r| r.1.gather_seconds),
                shooter_seconds: over_runs(&|r| r.1.shooter_seconds),
                shot_seconds: over_runs(&|r| r.1.shot_seconds),
                keep_seconds: over_runs(&|r| r.1.keep_seconds),
                mirror_seconds: over_runs(&|r| r.1.mirror_seconds),
                region_seconds: over_runs(&|r| r.1.region_seconds),
                region_work_seconds: over_runs(&|r| r.1.region_work_seconds),
            },
        }
    }
}

/// Iterations of [`host_kernel`] per thread: about 20 ms on a 3 GHz core, near a
/// built-in scene's timed solve.
const HOST_KERNEL_ITERATIONS: u64 = 12_000_000;

/// A register-only floating-point loop: 32 independent multiply-adds per iteration,
/// enough to keep a core's vector units full, with no memory traffic and no
/// synchronisation. Run at once on every thread of a pool, it says what the host's
/// cores give together; its time at one thread against at every core is the host's
/// own scaling for work that only computes. Returns a sum so that none of it is
/// optimised away.
fn host_kernel(seed: f64) -> f64 {
    let mut x = [0.0f64; 32];
    for (k, v) in x.iter_mut().enumerate() {
        *v = seed + k as f64 * 1e-3;
    }
    let (m, c) = std::hint::black_box((0.999_999_9, 1e-7));
    for _ in 0..HOST_KERNEL_ITERATIONS {
        for v in &mut x {
            *v = v.mul_add(m, c);
        }
    }
    x.iter().sum()
}

/// Seconds for every thread of the current pool to run [`host_kernel`] once, at once.
fn time_host_kernel() -> f64 {
    let threads = rayon::current_num_threads();
    time(|| {
        let sums: Vec<f64> =
            (0..threads).into_par_iter().with_max_len(1).map(|t| host_kernel(std::hint::black_box(t as f64))).collect();
        std::hint::black_box(sums);
    })
}

/// The host kernel at one thread count: the median of its rounds' seconds, and the
/// median over the rounds of its scaling from one thread (each round's two runs one
/// after the other), `threads × one thread's seconds / these`: 2.0 at two threads on
/// a host whose cores do not slow each other.
#[derive(Debug, Serialize)]
struct KernelRow {
    threads: usize,
    seconds: f64,
    scaling: f64,
}

/// How a first pass's scaling to more threads splits, from its steps' medians at
/// one thread and at `threads` ([`StepsRow`]); the shots must have run in one region
/// each (small scenes), else there is no region to read and no row.
#[derive(Debug, Serialize)]
struct ScalingRow {
    backend: &'static str,
    threads: usize,
    /// The solve's median at one thread over its median at `threads`.
    scaling: f64,
    /// The share of the solve at `threads` spent outside the shots' regions: the
    /// steps on one thread and the setting up of each region.
    outside_share: f64,
    /// The share of the regions' thread time at `threads` that no worker worked.
    idle_share: f64,
    /// The regions' work at `threads` over their work at one thread: how much slower
    /// the same work ran.
    work_ratio: f64,
    /// The host kernel's seconds at `threads` over at one thread, in the same rounds.
    host_kernel_ratio: f64,
    /// What the solve would scale by were the regions' work as fast at `threads` as
    /// at one thread, their idle share and the time outside them unchanged.
    scaling_at_one_thread_speed: f64,
}

impl ScalingRow {
    /// The row of `one` (one thread) and `these`, with the host kernel's rows at one
    /// thread and at `these` threads; `None` where the shots ran in no region.
    fn new(one: &StepsRow, these: &StepsRow, kernel: (&KernelRow, &KernelRow)) -> Option<ScalingRow> {
        let (a, b) = (&one.steps, &these.steps);
        if a.region_work_seconds <= 0.0 || b.region_seconds <= 0.0 {
            return None;
        }
        let n = these.threads as f64;
        let idle_share = 1.0 - b.region_work_seconds / (n * b.region_seconds);
        let outside = these.solve_seconds - b.region_seconds;
        let at_one_speed = outside + a.region_work_seconds / (n * (1.0 - idle_share));
        Some(ScalingRow {
            backend: these.backend,
            threads: these.threads,
            scaling: one.solve_seconds / these.solve_seconds,
            outside_share: outside / these.solve_seconds,
            idle_share,
            work_ratio: b.region_work_seconds / a.region_work_seconds,
            host_kernel_ratio: kernel.1.seconds / kernel.0.seconds,
            scaling_at_one_thread_speed: one.solve_seconds / at_one_speed,
        })
    }
}

/// One full first-pass solve, for the comparison of mirror modes.
#[derive(Debug, Serialize)]
struct ModeRow {
    scene: String,
    mode: &'static str,
    /// How visibility rays were spent (`[solver] visibility`).
    visibility: &'static str,
    seconds: f64,
    shots: u64,
    visibility_rays: u64,
    /// Direct visibility rays per shot.
    rays_per_shot: f64,
    mirror_rays: u64,
    /// Seconds over the `off` solve of the same scene.
    relative_to_off: f64,
}

#[derive(Debug, Serialize)]
struct BenchReport {
    scene: String,
    machine: String,
    elements: usize,
    shots: u64,
    view: String,
    rows: Vec<Row>,
    /// Each backend's build over the mesh.
    builds: Vec<BuildRow>,
    /// The first pass's shots by step, per backend and thread count ([`StepsRow`]).
    first_pass_steps: Vec<StepsRow>,
    /// The register-only host kernel per thread count, timed in every round ([`KernelRow`]).
    host_kernel: Vec<KernelRow>,
    /// How each backend's first-pass scaling splits ([`ScalingRow`]; small scenes).
    first_pass_scaling_split: Vec<ScalingRow>,
    /// The first backend's scaling to the most threads, per pass ([`Row::scaling`]).
    first_pass_scaling: f64,
    view_pass_scaling: f64,
    path_tracer_scaling: f64,
    /// Rounds of the ray-rate timings (`--repeat`) and of the mode solves (`--mode-rounds`; 0 when skipped).
    repeat: u32,
    mode_rounds: u32,
    /// Full first-pass solves to the residual, one per mirror mode, on all cores: best of `mode_rounds`.
    modes: Vec<ModeRow>,
    setup: Setup,
    solve_to: Option<SolveRow>,
    /// The process's peak resident memory (VmHWM) at the end, in bytes, where the system tells.
    peak_memory_bytes: Option<u64>,
}

const FIRST_PASS: &str = "first pass (visibility)";
const VIEW_PASS: &str = "view pass (closest hit)";
const PATH_TRACER: &str = "path tracer (bounces)";

/// A pass of the renderer as the bench times it: its recorded rays and a way to run it.
struct Pass<'a> {
    name: &'static str,
    batches: Vec<(Query, Vec<Ray>)>,
    rays: u64,
    run: &'a (dyn Fn(&dyn espelho_raycast::RayCaster) + Sync),
}

impl Pass<'_> {
    /// The pass's rays staged in `caster`'s layout for the bare loop, a batch per
    /// call, except that runs of one-ray calls (a path tracer's wave down to its last
    /// path, or a caller's single rays) are staged in batches of up to 256: millions of
    /// one-ray batches would time the allocator
    /// (and their freeing slowed whatever ran next by a measured 0.4 s).
    fn staged<'c>(&self, caster: &'c dyn espelho_raycast::RayCaster) -> Vec<Box<dyn StagedBatch + 'c>> {
        let mut staged = Vec::new();
        let mut run: Vec<Ray> = Vec::new();
        let mut run_query = None;
        for (query, rays) in &self.batches {
            if rays.len() == 1 && run_query.is_none_or(|q| q == *query) && run.len() < 256 {
                run.push(rays[0]);
                run_query = Some(*query);
                continue;
            }
            if let Some(q) = run_query.take() {
                staged.push(caster.stage(q, &run));
                run.clear();
            }
            if rays.len() == 1 {
                run.push(rays[0]);
                run_query = Some(*query);
            } else {
                staged.push(caster.stage(*query, rays));
            }
        }
        if let Some(q) = run_query {
            staged.push(caster.stage(q, &run));
        }
        staged
    }

    /// The pass over `caster` (once with its calls timed, once without) and the bare
    /// loop over its rays.
    fn time(&self, caster: &dyn espelho_raycast::RayCaster) -> PassTimes {
        let timing = TimingCaster::new(caster);
        let timed_pass = time(|| (self.run)(&timing));
        PassTimes {
            pass: time(|| (self.run)(caster)),
            timed_pass,
            in_calls: timing.seconds(),
            bare: time_fresh(|| self.staged(caster), |staged| bare_loop(staged)),
        }
    }
}

/// The medians over rounds of `one`'s times over `these` times, round by round: of the
/// whole pass and of the bare loop. Both lists hold one timing per round.
fn paired_scaling(one: &[PassTimes], these: &[PassTimes]) -> (f64, f64) {
    let ratios =
        |ratio: &dyn Fn(&PassTimes, &PassTimes) -> f64| median(one.iter().zip(these).map(|(a, b)| ratio(a, b)));
    (ratios(&|a, b| a.pass / b.pass), ratios(&|a, b| a.bare / b.bare))
}

/// The median of `values` (the mean of the middle two when they are even; zero when
/// there are none).
fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Seconds taken by one run of `work`.
fn time(work: impl FnOnce()) -> f64 {
    let t = Instant::now();
    work();
    t.elapsed().as_secs_f64()
}

/// Seconds taken by one run of `work` on fresh input from `prepare` (not timed).
fn time_fresh<T, R>(prepare: impl FnOnce() -> T, work: impl FnOnce(&mut T) -> R) -> f64 {
    let mut input = prepare();
    let t = Instant::now();
    std::hint::black_box(work(&mut input));
    t.elapsed().as_secs_f64()
}

/// The bare baseline: every staged batch traced, batches in parallel as the renderer casts them.
fn bare_loop(staged: &mut [Box<dyn StagedBatch + '_>]) -> usize {
    staged.par_iter_mut().map(|batch| batch.trace()).sum()
}

/// Full solves of the first pass with every mirror mode, and of the scene without its
/// mirrors with the default mode (which then runs no mirror code) and with `off`:
/// best of `rounds` (at least one), each round solving every row in turn (as the ray-rate rounds do).
fn mode_rows(p: &Prepared, progress: &Progress, pool: &rayon::ThreadPool, rounds: u32) -> Vec<ModeRow> {
    let solve = |scene: &espelho_scene::Scene,
                 mesh: &espelho_scene::Mesh,
                 caster: &dyn espelho_raycast::RayCaster,
                 mode,
                 visibility| {
        let settings = espelho_radiosity::SolverSettings { mirrors: mode, visibility, ..p.settings.solver };
        let t = Instant::now();
        let s = pool.install(|| Solver::new(scene, mesh, settings).solve(caster, &mut |_, _| {}));
        (t.elapsed().as_secs_f64(), s.stats)
    };
    let mut rows: Vec<ModeRow> = Vec::new();
    let bare = p.scene.without_mirrors();
    let bare_mesh = espelho_scene::Mesh::build(&bare, &p.settings.mesh);
    let bare_caster = match p.backend.build(&bare_mesh) {
        Ok(c) => c,
        Err(e) => {
            progress.stage(&format!("cannot build the scene without mirrors: {e}"));
            return rows;
        }
    };
    type Case<'a> = (&'a espelho_scene::Scene, &'a espelho_scene::Mesh, &'a dyn espelho_raycast::RayCaster, MirrorMode);
    let adaptive = VisibilityMode::Adaptive;
    let mut cases: Vec<(Case, VisibilityMode)> = MirrorMode::ALL
        .iter()
        .map(|&mode| ((&p.scene, &p.mesh, p.caster.as_ref(), mode), adaptive))
        .chain(
            [MirrorMode::Off, MirrorMode::Flux].map(|mode| ((&bare, &bare_mesh, bare_caster.as_ref(), mode), adaptive)),
        )
        .collect();
    // The yardstick of the visibility rule: every sample for every receiver.
    cases.push(((&p.scene, &p.mesh, p.caster.as_ref(), MirrorMode::Flux), VisibilityMode::Full));
    for round in 1..=rounds {
        for (k, &((scene, mesh, caster, mode), visibility)) in cases.iter().enumerate() {
            let (seconds, stats) = solve(scene, mesh, caster, mode, visibility);
            progress.stage(&format!(
                "{}: {}, visibility {} in {seconds:.2}s (round {round})",
                scene.source,
                mode.name(),
                visibility.name()
            ));
            if let Some(row) = rows.get_mut(k) {
                row.seconds = row.seconds.min(seconds);
            } else {
                rows.push(ModeRow {
                    scene: scene.source.clone(),
                    mode: mode.name(),
                    visibility: visibility.name(),
                    seconds,
                    shots: stats.shots,
                    visibility_rays: stats.visibility_rays,
                    rays_per_shot: stats.visibility_rays as f64 / stats.shots.max(1) as f64,
                    mirror_rays: stats.mirror_rays,
                    relative_to_off: f64::NAN,
                });
            }
        }
    }
    // Each row over the `off` row of its scene.
    let off: Vec<(String, f64)> = rows
        .iter()
        .filter(|r| r.mode == MirrorMode::Off.name() && r.visibility == adaptive.name())
        .map(|r| (r.scene.clone(), r.seconds))
        .collect();
    for row in &mut rows {
        if let Some((_, seconds)) = off.iter().find(|(scene, _)| *scene == row.scene) {
            row.relative_to_off = row.seconds / seconds;
        }
    }
    rows
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cpu}, {} logical cores", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
}

/// `espelho bench`; `given` names the settings whose flags were given.
pub fn run(args: &BenchArgs, given: std::collections::BTreeSet<String>) -> Result<(), String> {
    if args.scene.threads.is_some() {
        return Err("--threads: bench measures one thread and every core itself".into());
    }
    crate::refuse_flags(
        &given,
        &["mode", "mirrors", "direct", "light_samples", "light_selection"],
        "bench times the first pass with mirrors off and the classic two-pass view pass (direct light from the mesh), then solves every mirror mode itself",
    )?;
    let flags = Flags { given, ..args.flags.clone() };
    let backends: Vec<Backend> = args
        .scene
        .backend
        .split(',')
        .map(|name| Backend::parse(name.trim()).map_err(|e| format!("--backend: {e}")))
        .collect::<Result<_, _>>()?;
    let mut scene_args = args.scene.clone();
    scene_args.backend = backends[0].name().to_string();
    let progress = Progress::new();
    // At least one round of each kind, whatever was asked.
    let (repeat, mode_rounds) = (args.repeat.max(1), args.mode_rounds.max(1));
    let started = Instant::now();
    let p = prepare(&scene_args.request(flags), &progress)?;
    let view = ViewSettings { mode: ViewMode::ReflectMirrors, ..p.settings.view() };
    let caster = p.caster.as_ref();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut thread_counts = vec![1];
    if cores > 1 {
        thread_counts.push(cores);
    }
    let pools: Vec<rayon::ThreadPool> = thread_counts
        .iter()
        .map(|&n| rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;

    // First pass: a fixed number of shots, recorded once, then timed.
    let mut settings = p.settings.solver;
    settings.max_shots = args.shots;
    settings.residual = 0.0;
    settings.max_seconds = f64::INFINITY;
    // Visibility alone: mirror transport (closest-hit rays, timed below by mode) would mix query kinds.
    settings.mirrors = MirrorMode::Off;
    let t = Instant::now();
    let full_solver = pools.last().expect("a pool").install(|| Solver::new(&p.scene, &p.mesh, p.settings.solver));
    let first_pass_setup = t.elapsed().as_secs_f64();
    let setup = Setup {
        phases: p
            .phases
            .iter()
            .map(|ph| (ph.name.to_string(), ph.seconds))
            .chain([("first_pass_setup".to_string(), first_pass_setup)])
            .collect(),
        start_to_first_shot_seconds: started.elapsed().as_secs_f64(),
        faces: p.scene.joined.faces,
        surfaces: p.scene.surfaces.len(),
        receivers: full_solver.receiver_count(),
    };
    progress.stage(&format!(
        "start to first shot: {:.2}s ({})",
        setup.start_to_first_shot_seconds,
        setup.phases.iter().map(|(n, s)| format!("{n} {s:.2}s")).collect::<Vec<_>>().join(", ")
    ));
    let solve_to = args.solve_to.map(|residual| {
        let settings = espelho_radiosity::SolverSettings { residual, ..p.settings.solver };
        let solver = Solver::new(&p.scene, &p.mesh, settings).with_interrupt(&espelho_pipeline::INTERRUPTED);
        let pool = pools.last().expect("a pool");
        let t = Instant::now();
        let s = pool.install(|| solver.solve(caster, &mut |_, _| {}));
        let row = SolveRow {
            residual_target: residual,
            max_seconds: settings.max_seconds,
            seconds: t.elapsed().as_secs_f64(),
            shots: s.stats.shots,
            residual: s.residual,
            stop_reason: s.stop.describe().to_string(),
            threads: pool.current_num_threads(),
        };
        progress.stage(&format!(
            "first pass to residual {residual}: {:.3e} after {} shots in {:.1}s ({})",
            row.residual, row.shots, row.seconds, row.stop_reason
        ));
        row
    });
    drop(full_solver);
    let solver = Solver::new(&p.scene, &p.mesh, settings);
    let recorder = RecordingCaster::new(caster);
    let solution = solver.solve(&recorder, &mut |_, _| {});
    let shadow_batches = recorder.into_batches();
    let shadow_rays: u64 = shadow_batches.iter().map(|b| b.1.len() as u64).sum();
    progress.stage(&format!("recorded {} shots: {shadow_rays} visibility rays", solution.stats.shots));

    // View pass: recorded once, then timed.
    // What `render` would show (the ambient term changes the radiance, not the rays).
    let radiance = solver.shown_radiance(&solution);
    let view_scene = ViewScene::new(&p.mesh, &radiance);
    let camera = PinholeCamera::new(&p.scene.camera, view.width, view.height);
    let recorder = RecordingCaster::new(caster);
    render_view(&view_scene, &camera, &recorder, &view, &|_, _| {});
    let view_batches = recorder.into_batches();
    let view_rays: u64 = view_batches.iter().map(|b| b.1.len() as u64).sum();
    progress.stage(&format!("recorded the view pass: {view_rays} rays"));

    // The path tracer: its camera rays, bounces and shadow rays, at a quarter of the
    // view's samples (at least one).
    let path_scene = PathScene::new(&p.mesh);
    let path_settings = PathSettings {
        width: view.width,
        height: view.height,
        spp: (view.spp / 4).max(1),
        seed: view.seed,
        max_bounces: 1024,
        max_seconds: f64::INFINITY,
        interrupt: None,
    };
    let path = |caster: &dyn espelho_raycast::RayCaster| {
        render_path(&path_scene, &camera, caster, &path_settings, &mut |_| {}, &|_, _| {});
    };
    let recorder = RecordingCaster::new(caster);
    path(&recorder);
    let path_batches = recorder.into_batches();
    let path_rays: u64 = path_batches.iter().map(|b| b.1.len() as u64).sum();
    progress.stage(&format!("recorded the path tracer at {} spp: {path_rays} rays", path_settings.spp));

    // Each timed solve's steps, taken by the timing loop after each first pass.
    let last_steps = std::sync::Mutex::new(None);
    let first_pass = |caster: &dyn espelho_raycast::RayCaster| {
        let t = Instant::now();
        let solution = solver.solve(caster, &mut |_, _| {});
        let phases = solution.stats.phases;
        drop(solution);
        *last_steps.lock().unwrap_or_else(std::sync::PoisonError::into_inner) =
            Some((t.elapsed().as_secs_f64(), phases));
    };
    let view_pass = |caster: &dyn espelho_raycast::RayCaster| {
        render_view(&view_scene, &camera, caster, &view, &|_, _| {});
    };
    let passes: [Pass; 3] = [
        Pass { name: FIRST_PASS, batches: shadow_batches, rays: shadow_rays, run: &first_pass },
        Pass { name: VIEW_PASS, batches: view_batches, rays: view_rays, run: &view_pass },
        Pass { name: PATH_TRACER, batches: path_batches, rays: path_rays, run: &path },
    ];

    // Every other backend over the same mesh, its build timed.
    let mut casters = vec![Timed {
        backend: backends[0],
        own: None,
        build_seconds: p.phases.iter().find(|ph| ph.name == "build_bvh").map_or(0.0, |ph| ph.seconds),
    }];
    for &backend in &backends[1..] {
        let t = Instant::now();
        let built = backend.build(&p.mesh).map_err(|e| format!("{}: {e}", backend.name()))?;
        let build_seconds = t.elapsed().as_secs_f64();
        progress.stage(&format!("built the {} scene in {build_seconds:.2}s", backend.name()));
        casters.push(Timed { backend, own: Some(built), build_seconds });
    }

    // The timings of each backend, pass and thread count, every round's kept. Every
    // round runs all of them in turn, so that a slow spell of a shared host falls on
    // one round of every column rather than on all the rounds of one; the rows take
    // the best of each column, the scaling the median of the rounds' ratios.
    let mut timings = vec![vec![[const { Vec::new() }; 3]; pools.len()]; casters.len()];
    let mut steps = vec![vec![Vec::new(); pools.len()]; casters.len()];
    let mut kernel: Vec<Vec<f64>> = vec![Vec::new(); pools.len()];
    for round in 1..=repeat {
        for (pool, kernel) in pools.iter().zip(&mut kernel) {
            kernel.push(pool.install(time_host_kernel));
        }
        for ((timed, timings), steps) in casters.iter().zip(&mut timings).zip(&mut steps) {
            let caster: &dyn espelho_raycast::RayCaster = timed.own.as_deref().unwrap_or(caster);
            for ((pool, timings), steps) in pools.iter().zip(timings.iter_mut()).zip(steps.iter_mut()) {
                for (pass, timings) in passes.iter().zip(timings.iter_mut()) {
                    timings.push(pool.install(|| pass.time(caster)));
                    // The untimed run's (the last), whose calls are not wrapped.
                    if pass.name == FIRST_PASS {
                        steps.extend(last_steps.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take());
                    }
                }
            }
        }
        progress.stage(&format!("timing round {round} of {repeat}"));
    }
    let mut rows = Vec::new();
    for (timed, timings) in casters.iter().zip(&timings) {
        let name = timed.backend.name();
        for (b, &threads) in timings.iter().zip(&thread_counts) {
            for (k, (pass, rounds)) in passes.iter().zip(b).enumerate() {
                let t = rounds.iter().fold(PassTimes::UNSET, |best, &t| best.best(t));
                let mut row = Row::new(name, pass.name, threads, pass.rays, pass.batches.len(), t);
                (row.scaling, row.bare_scaling) = paired_scaling(&timings[0][k], rounds);
                rows.push(row);
                progress.stage(&format!(
                    "{name}: {}, {threads} thread(s): pass {:.3}s, in calls {:.3}s of {:.3}s, bare {:.3}s",
                    pass.name, t.pass, t.in_calls, t.timed_pass, t.bare
                ));
            }
        }
    }
    let first_pass_steps: Vec<StepsRow> = casters
        .iter()
        .zip(&steps)
        .flat_map(|(timed, steps)| {
            thread_counts.iter().zip(steps).map(|(&threads, runs)| StepsRow::new(timed.backend.name(), threads, runs))
        })
        .collect();
    let host_kernel: Vec<KernelRow> = kernel
        .iter()
        .zip(&thread_counts)
        .map(|(rounds, &threads)| KernelRow {
            threads,
            seconds: median(rounds.iter().copied()),
            scaling: median(kernel[0].iter().zip(rounds).map(|(one, these)| threads as f64 * one / these)),
        })
        .collect();
    let first_pass_scaling_split: Vec<ScalingRow> = if thread_counts.len() > 1 {
        first_pass_steps
            .chunks(thread_counts.len())
            .filter_map(|rows| {
                let kernel = (&host_kernel[0], host_kernel.last().expect("a kernel row"));
                ScalingRow::new(&rows[0], rows.last().expect("a steps row"), kernel)
            })
            .collect()
    } else {
        Vec::new()
    };
    let builds: Vec<BuildRow> = casters
        .iter()
        .map(|timed| BuildRow {
            backend: timed.backend.name(),
            seconds: timed.build_seconds,
            memory_bytes: timed.own.as_deref().unwrap_or(caster).memory_bytes(),
        })
        .collect();
    // The first backend's scaling (each backend's rows say its own).
    let scaling = |pass: &str| {
        let mut first = rows.iter().filter(|r| r.pass == pass && r.backend == backends[0].name());
        first.next_back().map_or(0.0, |r| r.scaling)
    };
    let modes =
        if args.skip_modes { Vec::new() } else { mode_rows(&p, &progress, pools.last().expect("a pool"), mode_rounds) };
    let report = BenchReport {
        scene: p.scene.source.clone(),
        machine: machine(),
        elements: p.mesh.elements.len(),
        shots: solution.stats.shots,
        view: format!("{}x{} at {} spp", view.width, view.height, view.spp),
        first_pass_steps,
        host_kernel,
        first_pass_scaling_split,
        first_pass_scaling: scaling(FIRST_PASS),
        view_pass_scaling: scaling(VIEW_PASS),
        path_tracer_scaling: scaling(PATH_TRACER),
        rows,
        builds,
        repeat,
        mode_rounds: if args.skip_modes { 0 } else { mode_rounds },
        modes,
        setup,
        solve_to,
        peak_memory_bytes: espelho_pipeline::peak_memory_bytes(),
    };
    println!(
        "espelho bench: {} ({} elements; {} shots; view {})",
        report.scene, report.elements, report.shots, report.view
    );
    println!("machine: {}", report.machine);
    println!(
        "setup: {} faces into {} surfaces, {} receivers; start to first shot {:.2}s ({})",
        report.setup.faces,
        report.setup.surfaces,
        report.setup.receivers,
        report.setup.start_to_first_shot_seconds,
        report.setup.phases.iter().map(|(n, s)| format!("{n} {s:.2}s")).collect::<Vec<_>>().join(", ")
    );
    if let Some(r) = &report.solve_to {
        println!(
            "first pass to residual {} on {} threads: {:.3e} after {} shots in {:.1}s ({}; budget {}s)",
            r.residual_target, r.threads, r.residual, r.shots, r.seconds, r.stop_reason, r.max_seconds
        );
    }
    if let Some(bytes) = report.peak_memory_bytes {
        println!("peak memory: {:.2} GiB", bytes as f64 / (1u64 << 30) as f64);
    }
    println!();
    for b in &report.builds {
        println!("{}: BVH built in {:.3}s, holding {:.1} MiB", b.backend, b.seconds, b.memory_bytes as f64 / 1048576.0);
    }
    println!();
    println!(
        "| backend | pass | threads | rays | rays/call | pass (Mrays/s) | in calls (Mrays/s) | bare loop (Mrays/s) \
         | pass / bare | calls / bare | time in calls |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &report.rows {
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0}% |",
            r.backend,
            r.pass,
            r.threads,
            r.rays,
            r.rays_per_batch,
            r.renderer_rays_per_second / 1e6,
            r.in_calls_rays_per_second / 1e6,
            r.bare_rays_per_second / 1e6,
            r.ratio,
            r.in_calls_ratio,
            100.0 * r.share_in_calls
        );
    }
    println!();
    let most = *thread_counts.last().expect("a thread count");
    if most > 1 {
        println!(
            "scaling, {most} threads over 1, median over {repeat} rounds of each round's pair (in brackets: the bare loop's):"
        );
        for r in report.rows.iter().filter(|r| r.threads == most) {
            println!("  {} {}: {:.2}x ({:.2}x)", r.backend, r.pass, r.scaling, r.bare_scaling);
        }
    }
    println!();
    println!(
        "first pass by step, ms, medians over {repeat} rounds (the shot runs on every thread; the rest does not):"
    );
    println!();
    println!("| backend | threads | solve | gather | shooter | shot | keep | mirrors | rest | shot in regions | their work |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &report.first_pass_steps {
        let s = &r.steps;
        let steps = s.gather_seconds + s.shooter_seconds + s.shot_seconds + s.keep_seconds + s.mirror_seconds;
        println!(
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            r.backend,
            r.threads,
            1e3 * r.solve_seconds,
            1e3 * s.gather_seconds,
            1e3 * s.shooter_seconds,
            1e3 * s.shot_seconds,
            1e3 * s.keep_seconds,
            1e3 * s.mirror_seconds,
            1e3 * (r.solve_seconds - steps).max(0.0),
            1e3 * s.region_seconds,
            1e3 * s.region_work_seconds
        );
    }
    if let (Some(one), Some(most)) = (report.host_kernel.first(), report.host_kernel.last()) {
        if most.threads > 1 {
            println!();
            println!(
                "host: a register-only kernel (no memory, no synchronisation) took {:.1} ms at 1 thread and {:.1} ms \
                 on each of {} at once: {:.2}x (median of the rounds' pairs)",
                1e3 * one.seconds,
                1e3 * most.seconds,
                most.threads,
                most.scaling
            );
        }
    }
    if !report.first_pass_scaling_split.is_empty() {
        println!();
        println!(
            "first pass scaling by where it goes, from the medians above (the shots' regions: see docs/usage.md):"
        );
        println!();
        println!(
            "| backend | threads | scaling | outside the regions | regions idle | regions' work over 1 thread's \
             | host kernel over 1 thread's | at 1 thread's speed |"
        );
        println!("|---|---:|---:|---:|---:|---:|---:|---:|");
        for r in &report.first_pass_scaling_split {
            println!(
                "| {} | {} | {:.2}x | {:.1}% | {:.1}% | {:.3} | {:.3} | {:.2}x |",
                r.backend,
                r.threads,
                r.scaling,
                100.0 * r.outside_share,
                100.0 * r.idle_share,
                r.work_ratio,
                r.host_kernel_ratio,
                r.scaling_at_one_thread_speed
            );
        }
    }
    if !report.modes.is_empty() {
        println!();
        println!(
            "first pass to residual {} on {} threads, by mirror mode (best of {} rounds):",
            p.settings.solver.residual,
            thread_counts.last().unwrap(),
            mode_rounds
        );
        println!();
        println!("| scene | mirrors | visibility | seconds | shots | visibility rays | rays per shot | mirror rays | time / off |");
        println!("|---|---|---|---:|---:|---:|---:|---:|---:|");
        for m in &report.modes {
            println!(
                "| {} | {} | {} | {:.2} | {} | {} | {:.0} | {} | {:.3} |",
                m.scene,
                m.mode,
                m.visibility,
                m.seconds,
                m.shots,
                m.visibility_rays,
                m.rays_per_shot,
                m.mirror_rays,
                m.relative_to_off
            );
        }
    }
    if let Some(path) = &args.json {
        espelho_output::write_json(path, &report).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    Ok(())
}
