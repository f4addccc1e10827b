//! Mirror subdivision: fixed per mirror, or adaptive (`--mirror-adapt`).
//!
//! The seed's remedy for aliasing is finer, locally controlled and adaptive
//! subdivision of mirrors. The criterion here is the one `flux` needs: the centre
//! rays of neighbouring mirror patches must land no farther apart than
//! [`LANDING_FRACTION`] of the size of the element they land on. With rays at most
//! half an element apart, every receiving element the reflected beam covers gets at
//! least one ray and neighbouring elements get deposits that differ by a fraction
//! of one ray's share, so the beam's footprint is resolved at the receiver's
//! resolution, not the mirror's. Pairs landing on different surfaces (a beam
//! split by a corner) are not compared: no refinement joins them.
//!
//! Each mirror surface is refined on its own (its edge halved) until it meets the
//! criterion for every emitter element tried, or reaches [`MAX_ROUNDS`] or
//! [`MAX_PATCHES_PER_MIRROR`]. Only first reflections are checked.

use std::collections::HashMap;

use espelho_raycast::offset::{ray_from, SurfacePoint};
use espelho_raycast::{BuildCaster, BuildError, Coherence, RayCaster};
use espelho_scene::{MaterialKind, Mesh, MeshSettings, Scene};
use glam::DVec3;
use serde::Serialize;

/// Largest landing gap between neighbouring mirror patches' rays, in receiving-element sizes.
pub const LANDING_FRACTION: f64 = 0.5;
/// Most halvings of a mirror's edge.
pub const MAX_ROUNDS: u32 = 6;
/// Most patches one mirror surface may be refined to.
pub const MAX_PATCHES_PER_MIRROR: usize = 1 << 16;
/// Most emitter elements whose rays are checked (evenly spaced among them).
const MAX_SHOOTERS: usize = 32;

/// How one mirror surface was meshed, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct MirrorMeshReport {
    pub object: String,
    pub material: String,
    /// OBJ line of the face.
    pub line: usize,
    pub patches: usize,
    pub edge: f64,
    /// Worst landing gap over receiving-element size seen (adaptive only).
    pub worst_landing_gap: Option<f64>,
    pub rounds: u32,
    pub reason: String,
}

/// Reports the mirror surfaces of a mesh built with fixed edges.
pub fn fixed_mirror_report(scene: &Scene, mesh: &Mesh, settings: &MeshSettings) -> Vec<MirrorMeshReport> {
    mirror_surfaces(scene)
        .into_iter()
        .map(|s| {
            let surface = &scene.surfaces[s];
            let (edge, reason) = match scene.edge_overrides[s] {
                Some(e) => (e, format!("fixed: meshing.edges gives {e}")),
                None => (settings.mirror_max_edge, format!("fixed: mirror_max_edge {}", settings.mirror_max_edge)),
            };
            MirrorMeshReport {
                object: surface.object.clone(),
                material: scene.material_of(surface).name.clone(),
                line: surface.line,
                patches: mesh.surface_elements[s].len(),
                edge,
                worst_landing_gap: None,
                rounds: 0,
                reason,
            }
        })
        .collect()
}

fn mirror_surfaces(scene: &Scene) -> Vec<usize> {
    (0..scene.surfaces.len()).filter(|&s| scene.material_of(&scene.surfaces[s]).kind == MaterialKind::Mirror).collect()
}

/// The outcome of [`adapt_mirrors`].
#[derive(Debug)]
pub struct AdaptedMesh {
    pub mesh: Mesh,
    /// The per-surface edges the mesh was built with.
    pub edges: Vec<Option<f64>>,
    /// One per mirror surface.
    pub reports: Vec<MirrorMeshReport>,
}

/// Refines each mirror until its neighbouring patches' rays land close enough,
/// building a caster with `backend` over each refinement.
pub fn adapt_mirrors(
    scene: &Scene,
    settings: &MeshSettings,
    backend: &dyn BuildCaster,
) -> Result<AdaptedMesh, BuildError> {
    let mirrors = mirror_surfaces(scene);
    let mut edges = scene.edge_overrides.clone();
    for &s in &mirrors {
        edges[s] = Some(edges[s].unwrap_or(settings.mirror_max_edge));
    }
    let mut reports: Vec<Option<MirrorMeshReport>> = vec![None; scene.surfaces.len()];
    let mut worst = vec![0.0f64; scene.surfaces.len()];
    let mut rounds = 0;
    loop {
        let mesh = Mesh::build_with_edges(scene, settings, &edges);
        let pending: Vec<usize> = mirrors.iter().copied().filter(|&s| reports[s].is_none()).collect();
        if pending.is_empty() {
            let reports = mirrors.iter().map(|&s| reports[s].clone().expect("every mirror decided")).collect();
            return Ok(AdaptedMesh { mesh, edges, reports });
        }
        let caster = backend.build_caster(&mesh)?;
        for &s in &pending {
            worst[s] = worst_landing_gap(&mesh, caster.as_ref(), s);
            let patches = mesh.surface_elements[s].len();
            let decided = if worst[s] <= LANDING_FRACTION {
                Some(format!(
                    "adaptive: rays of neighbouring patches land within {LANDING_FRACTION} of a receiving element"
                ))
            } else if rounds >= MAX_ROUNDS {
                Some(format!("adaptive: stopped after {MAX_ROUNDS} halvings"))
            } else if patches * 4 > MAX_PATCHES_PER_MIRROR {
                Some(format!("adaptive: stopped at the cap of {MAX_PATCHES_PER_MIRROR} patches"))
            } else {
                None
            };
            match decided {
                Some(reason) => {
                    let surface = &scene.surfaces[s];
                    reports[s] = Some(MirrorMeshReport {
                        object: surface.object.clone(),
                        material: scene.material_of(surface).name.clone(),
                        line: surface.line,
                        patches,
                        edge: edges[s].unwrap_or(settings.mirror_max_edge),
                        worst_landing_gap: Some(worst[s]),
                        rounds,
                        reason,
                    });
                }
                None => edges[s] = edges[s].map(|e| e / 2.0),
            }
        }
        rounds += 1;
    }
}

/// The worst landing gap, over receiving-element size, between the first-reflection
/// centre rays of neighbouring patches of mirror surface `s`, from the emitters.
fn worst_landing_gap(mesh: &Mesh, caster: &dyn RayCaster, s: usize) -> f64 {
    let attributes = &mesh.attributes;
    let normal_of = |e: usize| attributes.normal[e];
    let centre = |e: usize| mesh.centroid(e);
    let is_diffuse = |e: usize| !attributes.is_mirror(e);
    let emitters: Vec<usize> =
        (0..mesh.elements.len()).filter(|&e| attributes.emitted_radiance[e].iter().any(|&l| l > 0.0)).collect();
    let step = emitters.len().div_ceil(MAX_SHOOTERS).max(1);
    let patches: Vec<usize> =
        (mesh.surface_elements[s].start as usize..mesh.surface_elements[s].end as usize).collect();
    // Neighbouring patches: sharing an edge.
    let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for &p in &patches {
        let v = mesh.elements[p].vertices;
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(p);
        }
    }
    let pairs: Vec<(usize, usize)> = by_edge.values().filter(|ps| ps.len() == 2).map(|ps| (ps[0], ps[1])).collect();
    let mut worst: f64 = 0.0;
    for &e in emitters.iter().step_by(step) {
        let c_e = centre(e);
        let from = SurfacePoint { position: c_e, normal: normal_of(e), scale: attributes.scale[e] };
        // Landing (point, receiving surface, receiving element size) of each patch's centre ray.
        let mut landing: HashMap<usize, (DVec3, u32, f64)> = HashMap::new();
        let mut rays = Vec::new();
        let mut which = Vec::new();
        for &p in &patches {
            let d = centre(p) - c_e;
            if d.dot(normal_of(e)) > 0.0 && d.dot(normal_of(p)) < 0.0 {
                let mut ray = ray_from(&from, d);
                ray.t_max = (d.length() * (1.0 + 1e-6)) as f32;
                rays.push(ray);
                which.push(p);
            }
        }
        let mut hits = vec![None; rays.len()];
        caster.closest_hits(&rays, Coherence::Incoherent, &mut hits);
        let mut second = Vec::new();
        let mut second_which = Vec::new();
        for ((ray, hit), &p) in rays.iter().zip(&hits).zip(&which) {
            let Some(hit) = hit.filter(|h| h.element as usize == p) else { continue };
            let n = normal_of(p);
            let d = ray.direction.as_dvec3().normalize();
            let point = mesh.point_at(p, hit.u, hit.v);
            let spawn = SurfacePoint { position: point, normal: n, scale: attributes.scale[p] };
            second.push(ray_from(&spawn, d.reflect(n)));
            second_which.push(p);
        }
        let mut hits = vec![None; second.len()];
        caster.closest_hits(&second, Coherence::Incoherent, &mut hits);
        for ((ray, hit), &p) in second.iter().zip(&hits).zip(&second_which) {
            let Some(hit) = hit else { continue };
            let r = hit.element as usize;
            if !is_diffuse(r) || ray.direction.as_dvec3().dot(normal_of(r)) >= 0.0 {
                continue;
            }
            let corners = mesh.corners(&mesh.elements[r]);
            let size = corners[0]
                .distance(corners[1])
                .max(corners[1].distance(corners[2]))
                .max(corners[2].distance(corners[0]));
            let point = ray.origin.as_dvec3() + ray.direction.as_dvec3() * hit.t as f64;
            landing.insert(p, (point, mesh.elements[r].surface, size));
        }
        for &(a, b) in &pairs {
            if let (Some(la), Some(lb)) = (landing.get(&a), landing.get(&b)) {
                if la.1 == lb.1 {
                    worst = worst.max(la.0.distance(lb.0) / la.2.min(lb.2));
                }
            }
        }
    }
    worst
}
