//! Every backend against every other on the built-in scene: the same answers to
//! the rays the passes cast (segments between surface points, as the first pass
//! casts; rays from a surface into the scene, as the view pass and the path tracer
//! do), where the answer does not hang on a grazing tie.

use espelho_raycast::offset::{ray_from, segment_between_endpoints, SurfacePoint};
use espelho_raycast::sampling::Sampler;
use espelho_raycast::{Backend, Coherence, Hit};
use espelho_scene::{Mesh, Scene};
use glam::DVec3;

/// A random point on a random element, as a surface point.
fn surface_point(mesh: &Mesh, rng: &mut Sampler) -> SurfacePoint {
    let e = ((rng.uniform() * mesh.elements.len() as f64) as usize).min(mesh.elements.len() - 1);
    let (mut u, mut v) = (rng.uniform(), rng.uniform());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    let [a, b, c] = mesh.corners(&mesh.elements[e]);
    SurfacePoint {
        position: (1.0 - u - v) * a + u * b + v * c,
        normal: mesh.attributes.normal[e],
        scale: mesh.attributes.scale[e],
    }
}

/// How near in t, computed in f64, a triangle crosses `r`'s line to either end of
/// its interval (infinite when none crosses within 1e-4 of the interval).
fn end_gap(mesh: &Mesh, r: &espelho_raycast::Ray) -> f64 {
    let (o, d) = (r.origin.as_dvec3(), r.direction.as_dvec3());
    let mut least = f64::INFINITY;
    for e in &mesh.elements {
        let [p0, p1, p2] = mesh.corners(e).map(|p| p.as_vec3().as_dvec3());
        let (e1, e2) = (p1 - p0, p2 - p0);
        let h = d.cross(e2);
        let det = e1.dot(h);
        if det.abs() < 1e-30 {
            continue;
        }
        let s = o - p0;
        let (u, q) = (s.dot(h) / det, s.cross(e1));
        let (v, t) = (d.dot(q) / det, e2.dot(q) / det);
        let inside = u >= -1e-6 && v >= -1e-6 && u + v <= 1.0 + 1e-6;
        if inside && t >= r.t_min as f64 - 1e-4 && t <= r.t_max as f64 + 1e-4 {
            least = least.min((t - r.t_min as f64).abs().min((t - r.t_max as f64).abs()));
        }
    }
    least
}

#[test]
fn backends_agree_on_the_passes_rays() {
    let scene = Scene::builtin();
    let mesh = Mesh::build(&scene, &scene.meshing().mesh_settings(&scene));
    let casters: Vec<_> = Backend::EVERY.iter().map(|&b| (b, b.name(), b.build(&mesh).unwrap())).collect();
    let mut rng = Sampler::new(1, 2, 3);
    let n = 200_000;
    let mut segments = Vec::with_capacity(n);
    let mut bounces = Vec::with_capacity(n);
    for _ in 0..n {
        let (p, q) = (surface_point(&mesh, &mut rng), surface_point(&mesh, &mut rng));
        segments.push(segment_between_endpoints(&p.endpoint(), &q.endpoint()));
        // A direction into the front half-space of p.
        let d = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
        let d = if d.dot(p.normal) < 0.0 { -d } else { d };
        if d.dot(p.normal) > 1e-3 {
            bounces.push(ray_from(&p, d));
        }
    }
    // Rays along the axes, both signs of zero in the other components (straight down
    // is `-Vec3::Y`, (−0, −1, −0)), onto the floor and the blocks' tops.
    for k in 0..2_000 {
        let (x, z) = (20.0 + (k % 50) as f32 * 10.0, 20.0 + (k / 50) as f32 * 10.0);
        for direction in [-glam::Vec3::Y, glam::Vec3::new(0.0, -1.0, 0.0)] {
            bounces.push(espelho_raycast::Ray {
                origin: glam::Vec3::new(x, 500.0, z),
                t_min: 0.0,
                direction,
                t_max: f32::INFINITY,
            });
        }
    }
    let (_, reference_name, reference) = &casters[0];
    let mut expected = vec![false; segments.len()];
    reference.occluded(&segments, &mut expected);
    let mut expected_hits = vec![None; bounces.len()];
    reference.closest_hits(&bounces, Coherence::Incoherent, &mut expected_hits);
    for &(backend, name, ref caster) in &casters[1..] {
        let mut got = vec![false; segments.len()];
        caster.occluded(&segments, &mut got);
        let differ: Vec<usize> = (0..segments.len()).filter(|&k| got[k] != expected[k]).collect();
        // Where two backends disagree, a triangle must cross the segment within
        // rounding of one of its ends (f32: a few ulps of t ≈ 1): a tie, not a miss.
        // A backend that is not exact (Embree's stream form) is held to its measured
        // rate of misses instead, so that a change in it is noticed.
        let mut misses = 0;
        for &k in &differ {
            let gap = end_gap(&mesh, &segments[k]);
            if gap > 4.0 * f32::EPSILON as f64 {
                assert!(!backend.exact(), "{name}: segment {k} differs with no tie ({gap:e} from an end)");
                assert!(!got[k], "{name}: segment {k} occluded with nothing on it ({gap:e} from an end)");
                misses += 1;
            }
        }
        let mut hits = vec![None; bounces.len()];
        caster.closest_hits(&bounces, Coherence::Incoherent, &mut hits);
        // Another element at the same distance (a shared edge) is the same answer, and
        // so is a hit on an element's outline where the other backend went past it (a
        // ray lying in the plane of a tile's side, grazing its edge: whether a box
        // touched at its face is entered decides it, and neither answer is wrong).
        let on_outline = |h: &Hit| h.u.min(h.v).min(1.0 - h.u - h.v) <= 1e-6;
        let (mut hits_differ, mut grazing) = (0, 0);
        for (a, b) in hits.iter().zip(&expected_hits) {
            match (a, b) {
                (Some(a), Some(b)) if (a.t - b.t).abs() <= 1e-4 * a.t.max(b.t) => {}
                (None, None) => {}
                (Some(a), Some(b)) if on_outline(a) || on_outline(b) => grazing += 1,
                (Some(h), None) | (None, Some(h)) if on_outline(h) => grazing += 1,
                _ => hits_differ += 1,
            }
        }
        eprintln!(
            "{name} against {reference_name}: {} of {} occlusion answers differ ({misses} occluders missed, the \
             others ties at a segment's end) and {hits_differ} of {} closest hits (and {grazing} at an element's outline)",
            differ.len(),
            segments.len(),
            bounces.len()
        );
        // Measured: 12 of 200 000. Before the node-test shift of `bvh.rs`, 123: occluders
        // within a ten-thousandth of a segment from its origin, missed.
        assert!(differ.len() * 10_000 <= segments.len(), "{name}: {} occlusion answers differ", differ.len());
        // Measured for `embree-stream`: 9 occluders of 200 000 segments missed, two of
        // them a tenth of the segment from its nearer end.
        assert!(misses * 20_000 <= segments.len(), "{name}: {misses} occluders missed");
        assert!(hits_differ * 10_000 <= bounces.len(), "{name}: {hits_differ} closest hits differ");
    }
}
