//! `espelho stability --out DIR`: the stability battery (`crates/stability`), written
//! as `stability.md` and `stability.json`. Exits non-zero when a case breaks its bound.

use espelho_output::{write_atomically, write_json};
use std::io::Write;

use espelho_pipeline::prepare::{check_output_dir, create_output_dir};
use espelho_pipeline::Progress;

/// `espelho stability`.
#[derive(clap::Args, Debug)]
pub struct StabilityArgs {
    /// Output directory for stability.md and stability.json.
    #[arg(long, default_value = "out/stability")]
    pub out: std::path::PathBuf,
    /// Run only these groups (stiff, scale, contact, chains, dynamic_range, precision).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Worker threads (default: all cores); the results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Ray-casting backend the cases are solved over (as `render --backend`).
    #[arg(long, default_value = "embree")]
    pub backend: String,
}

pub fn run(args: &StabilityArgs) -> Result<(), String> {
    if args.threads == Some(0) {
        return Err("--threads: expected at least 1, found 0".into());
    }
    let backend = espelho_raycast::Backend::parse(&args.backend).map_err(|e| format!("--backend: {e}"))?;
    check_output_dir(&args.out)?;
    let progress = Progress::new();
    let threads = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| format!("--threads: {e}"))?;
    let reports = threads.install(|| {
        espelho_stability::run(&args.only, backend, &mut |group| progress.stage(&format!("group {group}")))
    })?;
    create_output_dir(&args.out)?;
    let json = args.out.join("stability.json");
    write_json(&json, &reports).map_err(|e| format!("{}: cannot write: {e}", json.display()))?;
    let md = args.out.join("stability.md");
    let text = format!("Solved over the `{}` backend.\n\n{}", backend.name(), espelho_stability::markdown(&reports));
    write_atomically(&md, |w| w.write_all(text.as_bytes()))
        .map_err(|e| format!("{}: cannot write: {e}", md.display()))?;
    let broken: Vec<String> =
        reports.iter().filter(|r| !r.passed()).map(|r| format!("{} / {}", r.group, r.case)).collect();
    progress.stage(&format!(
        "wrote {} and {}: {} cases, {} outside their bounds",
        md.display(),
        json.display(),
        reports.len(),
        broken.len()
    ));
    if broken.is_empty() {
        Ok(())
    } else {
        Err(format!("cases outside their bounds: {}", broken.join("; ")))
    }
}
