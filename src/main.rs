//! `espelho`: the command-line program. It parses the command line and hands each
//! command to its library: `render` to the pipeline, the others to the experiments.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

use clap::parser::ValueSource;
use clap::{ArgMatches, Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use espelho_experiments::{bench, compare, metrics, mirrors_study, stability, traversal};
use espelho_pipeline::render::RenderRequest;
use espelho_pipeline::{Flags, SceneArgs, INTERRUPTED};

#[cfg(feature = "mpi")]
mod mpi;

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
    /// Measure ray rates of both passes against each backend's bare loop (`--backend embree,bvh4,…`; use a release build).
    Bench(bench::BenchArgs),
    /// Error of `paper` and `flux` against `images` over mirror edge lengths (CSV, JSON, SVG plot).
    MirrorsStudy(mirrors_study::StudyArgs),
    /// Error metrics of one EXR image (or solved mesh.ply) against a reference (JSON), and a false-colour error map.
    Metrics(metrics::MetricsArgs),
    /// One pass against two against a path-traced reference: error against run time for every method.
    Compare(compare::CompareArgs),
    /// The stability battery: stiff, extreme and degenerate cases against exact answers (Markdown, JSON).
    Stability(stability::StabilityArgs),
    /// The traversal study's plots and tables from `bench --json` runs, one per scene (scripts/traversal-study.sh).
    TraversalReport(traversal::TraversalArgs),
}

/// `espelho render`: every stage's settings apply.
#[derive(Args, Debug)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Every stage's flags.
    #[command(flatten)]
    flags: Flags,
    /// Output directory.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// With `--mode path`: also write snapshots at every power of two of samples per pixel.
    #[arg(long)]
    snapshots: bool,
}

/// The fields whose flags the command line gave (rather than took by default).
fn given(matches: &ArgMatches) -> BTreeSet<String> {
    matches
        .ids()
        .filter(|id| matches.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .map(|id| id.to_string())
        .collect()
}

/// How many ranks the MPI launcher that started this process says the job has
/// (OpenMPI's and PMI's variables), `None` when no launcher started it.
fn launched_ranks() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"].iter().find_map(|name| std::env::var(name).ok()?.parse().ok())
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    #[cfg(feature = "mpi")]
    let universe = match launched_ranks().map(|_| ::mpi::initialize_with_threading(::mpi::Threading::Serialized)) {
        None => None,
        Some(Some((universe, threading))) if threading >= ::mpi::Threading::Serialized => Some(universe),
        Some(_) => {
            eprintln!("espelho: error: MPI could not be initialised with MPI_THREAD_SERIALIZED");
            return ExitCode::FAILURE;
        }
    };
    #[cfg(feature = "mpi")]
    let job = universe.as_ref().map(mpi::MpiRanks::new);
    #[cfg(feature = "mpi")]
    let ranks: &dyn espelho_cluster::Ranks = match &job {
        Some(job) => job,
        None => &espelho_cluster::Single,
    };
    #[cfg(not(feature = "mpi"))]
    let ranks: &dyn espelho_cluster::Ranks = &espelho_cluster::Single;
    if let Some(n) = launched_ranks().filter(|&n| n > 1 && ranks.size() == 1) {
        eprintln!(
            "espelho: error: started by mpirun as one of {n} ranks, but this espelho was built without MPI (build it with `cargo build --release --features mpi`)"
        );
        return ExitCode::FAILURE;
    }
    if ranks.size() > 1 {
        #[cfg(feature = "mpi")]
        mpi::abort_on_panic(ranks.rank());
        #[cfg(feature = "mpi")]
        if ranks.is_root() {
            mpi::explain_termination();
        }
        if !ranks.is_root() {
            espelho_pipeline::QUIET.store(true, Ordering::Relaxed);
        }
        if !matches!(cli.command, Command::Render(_)) {
            if ranks.is_root() {
                eprintln!("espelho: error: only `render` runs on several ranks (`compare --reference-ranks N` starts its own)");
            }
            return ExitCode::FAILURE;
        }
    }
    let given = matches.subcommand().map(|(_, m)| given(m)).unwrap_or_default();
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
        Command::Render(args) => {
            let flags = Flags { given, ..args.flags };
            let request =
                RenderRequest { request: args.scene.request(flags), out: args.out, snapshots: args.snapshots };
            espelho_pipeline::render::run_on(&request, ranks)
        }
        Command::Bench(args) => bench::run(&args, given),
        Command::MirrorsStudy(args) => mirrors_study::run_study(&args, given),
        Command::Metrics(args) => metrics::run(&args),
        Command::Compare(args) => compare::run(&args, given),
        Command::Stability(args) => stability::run(&args),
        Command::TraversalReport(args) => traversal::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // Rank 0 speaks for the job; another rank only of its own failure.
        Err(message) if ranks.is_root() => {
            eprintln!("espelho: error: {message}");
            ExitCode::FAILURE
        }
        Err(message) => {
            if !message.starts_with("rank ") {
                eprintln!("espelho: rank {}: error: {message}", ranks.rank());
            }
            ExitCode::FAILURE
        }
    }
}
