//! `espelho`: the command-line program. Parse, load, run, write; the work is in the crates.

mod bench;
mod compare;
mod metrics;
mod progress;
mod raster;
mod render;
mod stability;
mod study;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Args, Parser, Subcommand, ValueEnum};

#[derive(Parser, Debug)]
#[command(
    name = "espelho",
    version,
    about = "Two-pass radiosity with pure mirrors (Ferreira et al.), Embree view pass"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene (the built-in Cornell box when none is given).
    Render(RenderArgs),
    /// Measure ray rates of both passes against bare Embree loops (use a release build).
    Bench(BenchArgs),
    /// Error of `paper` and `flux` against `images` over mirror edge lengths (CSV, JSON, SVG plot).
    MirrorsStudy(StudyArgs),
    /// Error metrics of one EXR image (or solved mesh.ply) against a reference (JSON), and a false-colour error map.
    Metrics(MetricsArgs),
    /// One pass against two against a path-traced reference: error against run time for every method.
    Compare(CompareArgs),
    /// The stability battery: stiff, extreme and degenerate cases against exact answers (Markdown, JSON).
    Stability(StabilityArgs),
}

/// How eye rays treat mirrors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Eye rays reflect off mirrors (the second pass of the two-pass method).
    TwoPass,
    /// Eye rays stop at the first hit: the first pass seen directly, mirrors black.
    Radiosity,
    /// The reference path tracer (no first pass): unbiased, with a variance image.
    Path,
}

/// Mirror transport in the first pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mirrors {
    /// Mirrors only block and absorb (the classic two-pass method).
    Off,
    /// The method of Ferreira et al. as published.
    Paper,
    /// The same rays with an energy-consistent deposit.
    Flux,
    /// The exact method of images (slow, accurate).
    Images,
}

impl Mirrors {
    pub fn mode(self) -> espelho_radiosity::MirrorMode {
        use espelho_radiosity::MirrorMode;
        match self {
            Mirrors::Off => MirrorMode::Off,
            Mirrors::Paper => MirrorMode::Paper,
            Mirrors::Flux => MirrorMode::Flux,
            Mirrors::Images => MirrorMode::Images,
        }
    }
}

/// Options shared by every command that solves a scene; each overrides the scene file.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneArgs {
    /// Scene TOML file; the built-in Cornell box when omitted.
    pub scene: Option<PathBuf>,
    /// Longest element edge on diffuse surfaces, in scene units.
    #[arg(long)]
    pub max_edge: Option<f64>,
    /// Longest element edge on mirrors, in scene units.
    #[arg(long)]
    pub mirror_max_edge: Option<f64>,
    /// Sample points per shooter in the form factor (a perfect square is best).
    #[arg(long)]
    pub samples: Option<u32>,
    /// Sample multiplier for receivers in a shooter's near field (within two of its diameters).
    #[arg(long)]
    pub near_field_factor: Option<u32>,
    /// How the first pass carries light by way of mirrors (default: flux when the scene has mirrors).
    #[arg(long, value_enum)]
    pub mirrors: Option<Mirrors>,
    /// Refine each mirror until neighbouring patches' rays land within half a receiving element.
    #[arg(long)]
    pub mirror_adapt: bool,
    /// Most mirror reflections along one first-pass path.
    #[arg(long)]
    pub mirror_depth: Option<u32>,
    /// Overshoot each shot by the shooter's share of the ambient term (Feda and Purgathofer): faster on stiff scenes.
    #[arg(long)]
    pub overshoot: bool,
    /// Show the first pass with the ambient term of what is left unshot added (CCWG88).
    #[arg(long)]
    pub ambient: bool,
    /// Stop the first pass when unshot power is this fraction of emitted power.
    #[arg(long)]
    pub residual: Option<f64>,
    /// Stop the first pass after this many shots.
    #[arg(long)]
    pub max_shots: Option<u64>,
    /// Stop the first pass after this many seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Image width in pixels.
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel in the view pass.
    #[arg(long)]
    pub spp: Option<u32>,
    /// Seed of every random choice; the same seed gives the same result whatever the thread count.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Most mirror reflections along one eye ray.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Ray-casting backend.
    #[arg(long, default_value = "embree")]
    pub backend: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// `two-pass` reflects eye rays off mirrors; `radiosity` stops them at the first hit.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Exposure of the PNG and PLY colours, in stops (linear values are scaled by 2^exposure).
    #[arg(long)]
    pub exposure: Option<f64>,
    /// With `--mode path`: also write snapshots at every power of two of samples per pixel.
    #[arg(long)]
    pub snapshots: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Shots of the first pass to time.
    #[arg(long, default_value_t = 200)]
    pub shots: u64,
    /// Rounds of timings: each round times every column once; the best of each is reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Also write the tables as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Skip the full first-pass solves that compare the mirror modes.
    #[arg(long)]
    pub skip_modes: bool,
    /// Rounds of the full solves by mirror mode (each about a minute): each round solves
    /// every mode once; the best of each is reported.
    #[arg(long, default_value_t = 3)]
    pub mode_rounds: u32,
}

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory.
    #[arg(long, default_value = "out/mirrors-study")]
    pub out: PathBuf,
    /// Mirror edge lengths to try (default: 2, 1, 1/2, 1/4 and 1/8 of the scene's mirror edge).
    #[arg(long, value_delimiter = ',')]
    pub edges: Option<Vec<f64>>,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory (the reference is cached here).
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Seconds the whole comparison fits in (reference included when it is made).
    #[arg(long, default_value_t = 120.0)]
    pub budget: f64,
    /// A reference image (OpenEXR) instead of a path-traced one.
    #[arg(long)]
    pub reference: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct StabilityArgs {
    /// Output directory for stability.md and stability.json.
    #[arg(long, default_value = "out/stability")]
    pub out: PathBuf,
    /// Run only these groups (stiff, scale, contact, chains, dynamic_range, precision).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Worker threads (default: all cores); the results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct MetricsArgs {
    /// The image to judge (OpenEXR), or a solved mesh (`mesh.ply`) for vertex metrics.
    pub test: PathBuf,
    /// The reference image (OpenEXR) of the same size, or a `mesh.ply` of the same mesh.
    pub reference: PathBuf,
    /// Also write the metrics to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a false-colour map of the relative error to this PNG.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Exposure in stops at which both images are shown for FLIP (as `render --exposure`).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub exposure: f64,
}

/// Set by the first Ctrl-C: long work stops at its next check and writes what it has,
/// marked partial. A second Ctrl-C exits at once (outputs are written atomically, so
/// no file is left half-written either way).
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Only `render` stops cleanly on Ctrl-C; the other commands quit at once (their
    // outputs are written atomically, so nothing is left half-written).
    let graceful = matches!(cli.command, Command::Render(_));
    let handler = ctrlc::set_handler(move || {
        if !graceful {
            eprintln!("espelho: interrupted");
            std::process::exit(130);
        }
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            eprintln!("espelho: interrupted again, exiting without writing");
            std::process::exit(130);
        }
        eprintln!(
            "espelho: interrupted: finishing the current step and writing partial results (Ctrl-C again to quit)"
        );
    });
    if let Err(e) = handler {
        eprintln!("espelho: warning: Ctrl-C will not stop work cleanly: {e}");
    }
    let result = match cli.command {
        Command::Render(args) => render::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::MirrorsStudy(args) => study::run_study(&args),
        Command::Metrics(args) => metrics::run(&args),
        Command::Compare(args) => compare::run(&args),
        Command::Stability(args) => stability::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("espelho: error: {message}");
            ExitCode::FAILURE
        }
    }
}
