//! `espelho metrics TEST.exr REFERENCE.exr`: error metrics of one image against
//! another, as JSON, and optionally a false-colour map of the relative error.

use espelho_evaluate::{compare, error_map, flip_mean, Metrics, EPSILON};
use espelho_output::{read_exr, write_json, write_png8};
use serde::Serialize;

use crate::MetricsArgs;

#[derive(Serialize)]
struct Report<'a> {
    test: &'a str,
    reference: &'a str,
    width: u32,
    height: u32,
    /// ε of the relative metrics.
    epsilon: f64,
    metrics: Metrics,
    /// Mean LDR FLIP, both images shown at `exposure` stops.
    flip_mean: f64,
    exposure: f64,
}

pub fn run(args: &MetricsArgs) -> Result<(), String> {
    let (tw, th, test) = read_exr(&args.test)?;
    let (rw, rh, reference) = read_exr(&args.reference)?;
    if (tw, th) != (rw, rh) {
        return Err(format!(
            "{} is {tw}x{th} but the reference {} is {rw}x{rh}",
            args.test.display(),
            args.reference.display()
        ));
    }
    let metrics = compare(&test, &reference).map_err(|e| format!("{}: {e}", args.test.display()))?;
    if !args.exposure.is_finite() {
        return Err(format!("--exposure: expected a finite number of stops, found {}", args.exposure));
    }
    let flip =
        flip_mean(&test, &reference, tw, th, args.exposure).map_err(|e| format!("{}: {e}", args.test.display()))?;
    let report = Report {
        test: &args.test.to_string_lossy(),
        reference: &args.reference.to_string_lossy(),
        width: tw,
        height: th,
        epsilon: EPSILON,
        metrics,
        flip_mean: flip,
        exposure: args.exposure,
    };
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    println!("{text}");
    if let Some(path) = &args.json {
        write_json(path, &report).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    if let Some(path) = &args.map {
        write_png8(path, tw, th, &error_map(&test, &reference))
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    Ok(())
}
