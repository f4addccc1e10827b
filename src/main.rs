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

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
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
            espelho_pipeline::render::run(&RenderRequest {
                request: args.scene.request(flags),
                out: args.out,
                snapshots: args.snapshots,
            })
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
        Err(message) => {
            eprintln!("espelho: error: {message}");
            ExitCode::FAILURE
        }
    }
}
