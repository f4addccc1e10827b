//! `espelho metrics TEST.exr REFERENCE.exr`: error metrics of one image against
//! another, as JSON, and optionally a false-colour map of the relative error; or of
//! two solved meshes' vertex radiance (`TEST.ply REFERENCE.ply`, the same mesh).

use espelho_evaluate::{compare, error_map, flip_mean, Metrics, EPSILON};
use espelho_output::{read_exr, read_ply_radiance, write_json, write_png8};
use serde::Serialize;

/// `espelho metrics`.
#[derive(clap::Args, Debug)]
pub struct MetricsArgs {
    /// The image to judge (OpenEXR), or a solved mesh (`mesh.ply`) for vertex metrics.
    pub test: std::path::PathBuf,
    /// The reference image (OpenEXR) of the same size, or a `mesh.ply` of the same mesh.
    pub reference: std::path::PathBuf,
    /// Also write the metrics to this JSON file.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
    /// Write a false-colour map of the relative error to this PNG.
    #[arg(long)]
    pub map: Option<std::path::PathBuf>,
    /// Exposure in stops at which both images are shown for FLIP (as `render --exposure`).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub exposure: f64,
}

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

/// The vertex-radiance report, for two `mesh.ply` of the same mesh.
#[derive(Serialize)]
struct VertexReport<'a> {
    test: &'a str,
    reference: &'a str,
    vertices: usize,
    epsilon: f64,
    metrics: Metrics,
}

fn is_ply(path: &std::path::Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply"))
}

/// `espelho metrics A.ply B.ply`: the same metrics on vertex radiance, where two
/// solutions share a mesh (same vertices, in the same order).
fn run_vertices(args: &MetricsArgs) -> Result<(), String> {
    if args.map.is_some() {
        return Err("--map: error maps are images; for meshes, compare the PLY files' radiance in a viewer".into());
    }
    let test = read_ply_radiance(&args.test)?;
    let reference = read_ply_radiance(&args.reference)?;
    if test.positions != reference.positions {
        return Err(format!(
            "{} ({} vertices) and {} ({} vertices) are not the same mesh: vertex metrics need the same vertices in the same order",
            args.test.display(),
            test.positions.len(),
            args.reference.display(),
            reference.positions.len()
        ));
    }
    let metrics = compare(&test.radiance, &reference.radiance).map_err(|e| format!("{}: {e}", args.test.display()))?;
    let report = VertexReport {
        test: &args.test.to_string_lossy(),
        reference: &args.reference.to_string_lossy(),
        vertices: test.radiance.len(),
        epsilon: EPSILON,
        metrics,
    };
    println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    if let Some(path) = &args.json {
        write_json(path, &report).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    Ok(())
}

pub fn run(args: &MetricsArgs) -> Result<(), String> {
    match (is_ply(&args.test), is_ply(&args.reference)) {
        (true, true) => return run_vertices(args),
        (false, false) => {}
        _ => return Err("compare two images (.exr) or two solved meshes (.ply), not one of each".into()),
    }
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
