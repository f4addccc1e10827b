//! `espelho stability --out DIR`: the stability battery (`crates/stability`), written
//! as `stability.md` and `stability.json`. Exits non-zero when a case breaks its bound.

use espelho_output::{write_atomically, write_json};
use std::io::Write;

use crate::progress::Progress;
use crate::StabilityArgs;

pub fn run(args: &StabilityArgs) -> Result<(), String> {
    let progress = Progress::new();
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: cannot create: {e}", args.out.display()))?;
    let threads = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| format!("--threads: {e}"))?;
    let reports = threads
        .install(|| espelho_stability::run(&args.only, &mut |group| progress.stage(&format!("group {group}"))))?;
    let json = args.out.join("stability.json");
    write_json(&json, &reports).map_err(|e| format!("{}: cannot write: {e}", json.display()))?;
    let md = args.out.join("stability.md");
    let text = espelho_stability::markdown(&reports);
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
