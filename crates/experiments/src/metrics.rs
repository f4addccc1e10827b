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
    /// first visible point lies within one diffuse element edge of one) and off it,
    /// pixels that see an emitter apart; the images must be of this scene's camera.
    #[arg(long, value_name = "SCENE.toml")]
    pub contact_band: Option<std::path::PathBuf>,
    /// Ray-casting backend that casts `--contact-band`'s camera rays (as `render --backend`).
    #[arg(long, default_value = "embree")]
    pub backend: String,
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
    /// The backend that cast the camera rays that find each pixel's first point.
    backend: String,
    /// The band's half-width, in scene units (the scene's diffuse element edge).
    width: f64,
    pixels: usize,
    /// Pixels that see an emitter at their centre or a corner: in neither `band` nor `rest`.
    emitter_pixels: usize,
    band: Metrics,
    rest: Metrics,
    /// Absent when no pixel sees an emitter.
    emitters: Option<Metrics>,
}

/// Where a pixel falls for `--contact-band`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Zone {
    /// Its centre sees, first, a diffuse point within one element edge of a contact line.
    Band,
    /// Its centre or a corner sees an emitter: its error is the view pass's sampling
    /// of a silhouette a hundred times brighter than what surrounds it, the same
    /// whatever the first pass did, so it is kept apart.
    Emitter,
    Rest,
}

/// The zone of each pixel of a `width` × `height` image of `path`'s camera ([`Zone`]),
/// and the band's half-width.
fn contact_band_mask(
    path: &std::path::Path,
    backend: espelho_raycast::Backend,
    width: u32,
    height: u32,
) -> Result<(Vec<Zone>, f64), String> {
    use espelho_raycast::{Coherence, Ray};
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
    let caster = backend.build(&mesh).map_err(|e| e.to_string())?;
    let camera = espelho_view::camera::PinholeCamera::new(&scene.camera, width, height);
    let eye = camera.eye();
    // The centre of each pixel, then its four corners.
    const POINTS: [(f64, f64); 5] = [(0.5, 0.5), (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
    let rays: Vec<Ray> = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .flat_map(|(x, y)| POINTS.map(|(dx, dy)| (x as f64 + dx, y as f64 + dy)))
        .map(|(x, y)| Ray {
            origin: eye.as_vec3(),
            direction: camera.direction(x, y).as_vec3(),
            t_min: 0.0,
            t_max: f32::INFINITY,
        })
        .collect();
    let mut hits = vec![None; rays.len()];
    caster.closest_hits(&rays, Coherence::Coherent, &mut hits);
    let edge = settings.max_edge;
    let emits = |e: usize| mesh.attributes.emitted_radiance[e].iter().any(|&l| l > 0.0);
    let mask = hits
        .chunks(POINTS.len())
        .map(|pixel| {
            if pixel.iter().flatten().any(|h| emits(h.element as usize)) {
                return Zone::Emitter;
            }
            let band = pixel[0].is_some_and(|h| {
                let e = h.element as usize;
                let p = mesh.point_at(e, h.u, h.v);
                !mesh.attributes.is_mirror(e)
                    && segments.iter().any(|&(a, b)| espelho_scene::polygon::distance_to_segment(p, a, b) <= edge)
            });
            if band {
                Zone::Band
            } else {
                Zone::Rest
            }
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
    let backend = espelho_raycast::Backend::parse(&args.backend).map_err(|e| format!("--backend: {e}"))?;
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
            let (mask, width) = contact_band_mask(scene, backend, tw, th)?;
            let pick = |image: &[[f32; 3]], zone: Zone| -> Vec<[f32; 3]> {
                image.iter().zip(&mask).filter(|(_, &m)| m == zone).map(|(p, _)| *p).collect()
            };
            let metrics_of = |zone: Zone| {
                compare(&pick(&test, zone), &pick(&reference, zone))
                    .map_err(|e| format!("{}: --contact-band: {e}", scene.display()))
            };
            let count = |zone: Zone| mask.iter().filter(|&&m| m == zone).count();
            Some(Band {
                backend: args.backend.clone(),
                width,
                pixels: count(Zone::Band),
                emitter_pixels: count(Zone::Emitter),
                band: metrics_of(Zone::Band)?,
                rest: metrics_of(Zone::Rest)?,
                emitters: if count(Zone::Emitter) > 0 { Some(metrics_of(Zone::Emitter)?) } else { None },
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
