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
    /// Also report the error in the band along this scene's contact lines (pixels whose
    /// first visible point lies within one diffuse element edge of one) and off it; the
    /// images must be of this scene's camera.
    #[arg(long, value_name = "SCENE.toml")]
    pub contact_band: Option<std::path::PathBuf>,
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
    /// With `--contact-band`: the metrics in the band along the contact lines and off it.
    #[serde(skip_serializing_if = "Option::is_none")]
    contact_band: Option<Band>,
}

/// The error along a scene's contact lines and away from them.
#[derive(Serialize)]
struct Band {
    /// The band's half-width, in scene units (the scene's diffuse element edge).
    width: f64,
    pixels: usize,
    band: Metrics,
    rest: Metrics,
}

/// Which pixels of a `width` × `height` image of `path`'s camera see, first, a point of
/// a diffuse surface within one diffuse element edge of a contact line (at pixel
/// centres), and that edge.
fn contact_band_mask(path: &std::path::Path, width: u32, height: u32) -> Result<(Vec<bool>, f64), String> {
    use espelho_raycast::{Backend, Coherence, Ray};
    use espelho_scene::{Mesh, Scene};
    let scene = Scene::load(path).map_err(|e| e.to_string())?;
    let settings = scene.meshing().mesh_settings(&scene);
    let edges = espelho_scene::mesh::target_edges(&scene, &settings, &scene.edge_overrides);
    let segments: Vec<_> = espelho_scene::contact::footprints(&scene, &edges)
        .into_iter()
        .flatten()
        .flat_map(|l| (0..l.len()).map(move |i| (l[i], l[(i + 1) % l.len()])).collect::<Vec<_>>())
        .collect();
    if segments.is_empty() {
        return Err(format!("{}: --contact-band: the scene has no contact lines", path.display()));
    }
    let mesh = Mesh::build(&scene, &settings);
    let caster = Backend::Embree.build(&mesh).map_err(|e| e.to_string())?;
    let camera = espelho_view::camera::PinholeCamera::new(&scene.camera, width, height);
    let eye = camera.eye();
    let rays: Vec<Ray> = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| Ray {
            origin: eye.as_vec3(),
            direction: camera.direction(x as f64 + 0.5, y as f64 + 0.5).as_vec3(),
            t_min: 0.0,
            t_max: f32::INFINITY,
        })
        .collect();
    let mut hits = vec![None; rays.len()];
    caster.closest_hits(&rays, Coherence::Coherent, &mut hits);
    let edge = settings.max_edge;
    let mask = hits
        .iter()
        .map(|hit| {
            hit.is_some_and(|h| {
                let e = h.element as usize;
                let p = mesh.point_at(e, h.u, h.v);
                !mesh.attributes.is_mirror(e)
                    && segments.iter().any(|&(a, b)| espelho_scene::polygon::distance_to_segment(p, a, b) <= edge)
            })
        })
        .collect();
    Ok((mask, edge))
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
    let contact_band = match &args.contact_band {
        Some(scene) => {
            let (mask, width) = contact_band_mask(scene, tw, th)?;
            let pick = |image: &[[f32; 3]], inside: bool| -> Vec<[f32; 3]> {
                image.iter().zip(&mask).filter(|(_, &m)| m == inside).map(|(p, _)| *p).collect()
            };
            let metrics_of = |inside: bool| {
                compare(&pick(&test, inside), &pick(&reference, inside))
                    .map_err(|e| format!("{}: --contact-band: {e}", scene.display()))
            };
            Some(Band {
                width,
                pixels: mask.iter().filter(|&&m| m).count(),
                band: metrics_of(true)?,
                rest: metrics_of(false)?,
            })
        }
        None => None,
    };
    let report = Report {
        test: &args.test.to_string_lossy(),
        reference: &args.reference.to_string_lossy(),
        width: tw,
        height: th,
        epsilon: EPSILON,
        metrics,
        flip_mean: flip,
        exposure: args.exposure,
        contact_band,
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
