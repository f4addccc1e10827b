//! Direct light per pixel (`--direct pixel`): the local pass of multi-pass methods
//! \[CRMT91, LTG93\] (docs/method.md, "Direct light per pixel").
//!
//! At a diffuse hit x (the first hit or one after mirrors) the light that comes
//! straight from the emitters is estimated with shadow rays, and only the rest is
//! taken from the first pass's vertices, whose direct part was kept apart for this.
//! An emitter seen by way of a chain of planar mirrors is a virtual emitter: the
//! emitter reflected through each mirror plane of the chain in turn (the geometry of
//! the `images` mode, \[WCG87\]); a point y on the real emitter, imaged to y′, lights
//! x when the segment from x to y′ crosses every mirror of the chain inside its
//! boundary ([`Apertures::unfold`]) and every real leg is clear. Each light sample's
//! point is tried through the real emitter and through all its chains, so the light
//! that mirrors throw is found at every sample, not by chance.

use std::f64::consts::PI;

use espelho_raycast::caster::Ray;
use espelho_raycast::offset::{segment_between, segment_between_endpoints, SurfacePoint};
use espelho_raycast::sampling::Sampler;
use espelho_raycast::RayCaster;
use espelho_scene::mirror::{Apertures, ImageChain};
use espelho_scene::{Mesh, Scene};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::emitters::Emitters;
pub use crate::emitters::{LightSelection, TREE_ABOVE_EMITTERS};
use crate::light_tree::LightBounds;

/// Where the view pass takes direct light from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum DirectMode {
    /// Interpolated from the first pass's vertices, with the rest (the classic second pass)
    #[default]
    Mesh,
    /// Shadow rays to the emitters (and their images in mirrors) at every pixel sample's diffuse hit
    Pixel,
}

impl DirectMode {
    /// The spelling on the command line, in scene files and in reports.
    pub fn name(self) -> &'static str {
        match self {
            DirectMode::Mesh => "mesh",
            DirectMode::Pixel => "pixel",
        }
    }
}

impl std::fmt::Display for DirectMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Most chains of mirrors (virtual emitters) kept per emitter element. Past it the
/// chains' depth gives way (see [`Apertures::bounded_chains`]): a faceted curved
/// mirror would otherwise make every light sample try thousands of chains.
pub const MAX_CHAINS_PER_EMITTER: usize = 256;

/// What the direct light of a scene is made of, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LightSummary {
    /// Emitter elements.
    pub emitters: usize,
    /// Planar mirror windows (none unless mirror light is asked for).
    pub apertures: usize,
    /// Chains of mirrors from an emitter element, over all emitter elements.
    pub virtual_emitters: usize,
    /// The mirror depth asked for (`--mirror-depth`; zero without mirror light).
    pub max_depth: u32,
    /// Chains light could follow past the depth reached (the cap, or the lower depth
    /// [`MAX_CHAINS_PER_EMITTER`] left), not followed.
    pub chains_cut_at_depth: u64,
    /// Emitter elements whose chains were cut to a lower depth by [`MAX_CHAINS_PER_EMITTER`].
    pub emitters_depth_limited: usize,
    /// How a light sample chooses its light (never `auto`), and what was asked for
    /// (`auto` resolves by the number of emitter elements: [`LightSelection::resolve`]).
    pub selection: LightSelection,
    pub selection_asked: LightSelection,
    /// Lights the tree chooses among (emitter elements; zero under `power`).
    pub tree_lights: usize,
    /// Nodes of the light tree, and its deepest leaf's depth.
    pub tree_nodes: usize,
    pub tree_depth: u32,
    /// Seconds spent finding the chains and building the tree.
    pub seconds: f64,
}

/// The emitters of a mesh and, when mirror light is wanted, their images through
/// every chain of mirrors up to the depth cap.
#[derive(Debug)]
pub struct DirectLights<'a> {
    mesh: &'a Mesh,
    emitters: Emitters,
    apertures: Apertures,
    /// The chains of each emitter (indexed as [`Emitters::elements`]).
    chains: Vec<Vec<ImageChain>>,
    pub summary: LightSummary,
}

/// One shadow test waiting for its rays: what it adds to its pixel when all are clear.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LightTest {
    pub(crate) pixel: u32,
    pub(crate) radiance: [f64; 3],
    pub(crate) first_ray: u32,
    pub(crate) rays: u32,
}

/// What [`DirectLights::queue`] fills, reused from sample to sample.
#[derive(Debug, Default)]
pub(crate) struct LightQueue {
    pub(crate) rays: Vec<Ray>,
    pub(crate) tests: Vec<LightTest>,
    crossings: Vec<(usize, DVec3)>,
}

impl LightQueue {
    pub(crate) fn clear(&mut self) {
        self.rays.clear();
        self.tests.clear();
    }
}

impl<'a> DirectLights<'a> {
    /// The lights of `mesh`; `mirror_depth` is `Some(depth)` when light by way of
    /// mirrors is wanted (the scene has mirrors and the first pass follows them),
    /// `None` for the emitters alone; lights chosen as `auto` says. Precondition:
    /// `mesh` was built from `scene`.
    pub fn new(scene: &Scene, mesh: &'a Mesh, mirror_depth: Option<u32>) -> DirectLights<'a> {
        DirectLights::choosing(LightSelection::Auto, scene, mesh, mirror_depth)
    }

    /// [`DirectLights::new`] with lights chosen as `selection` says.
    pub fn choosing(
        selection: LightSelection,
        scene: &Scene,
        mesh: &'a Mesh,
        mirror_depth: Option<u32>,
    ) -> DirectLights<'a> {
        let start = std::time::Instant::now();
        let mut emitters = Emitters::new(mesh);
        let apertures = match mirror_depth {
            Some(depth) if depth > 0 && scene.has_mirrors() => Apertures::from_scene(scene),
            _ => Apertures::default(),
        };
        let max_depth = if apertures.0.is_empty() { 0 } else { mirror_depth.unwrap_or(0) };
        let mut summary = LightSummary {
            emitters: emitters.elements.len(),
            apertures: apertures.0.len(),
            max_depth,
            selection: selection.resolve(emitters.elements.len()),
            selection_asked: selection,
            ..Default::default()
        };
        let chains: Vec<Vec<ImageChain>> = emitters
            .elements
            .iter()
            .map(|&e| {
                if apertures.0.is_empty() {
                    return Vec::new();
                }
                let e = e as usize;
                let corners = mesh.corners(&mesh.elements[e]);
                let bounded =
                    apertures.bounded_chains(corners, mesh.attributes.normal[e], max_depth, MAX_CHAINS_PER_EMITTER);
                summary.virtual_emitters += bounded.chains.len();
                summary.chains_cut_at_depth += bounded.cut_at_depth;
                if bounded.depth < max_depth {
                    summary.emitters_depth_limited += 1;
                }
                bounded.chains
            })
            .collect();
        if summary.selection == LightSelection::Tree {
            emitters.choose_by_tree(&tree_lights(mesh, &emitters, &chains));
            let tree = emitters.tree().expect("just built");
            summary.tree_lights = emitters.elements.len();
            summary.tree_nodes = tree.nodes();
            summary.tree_depth = tree.depth();
        }
        summary.seconds = start.elapsed().as_secs_f64();
        DirectLights { mesh, emitters, apertures, chains, summary }
    }

    /// Whether there is any light to sample.
    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty()
    }

    /// Queues the shadow tests of one light sample at the diffuse point `at` (rays
    /// offset along its face normal; cosines taken about `shading`, its shading normal)
    /// of reflectance `reflectance`: an emitter element chosen by `u` as
    /// [`LightSelection`] says (by its importance at `at`, or by its power) and a
    /// point on it, tried directly and through each of the element's chains. Each test's radiance is `weight ×` the estimate
    /// ρ/π · L_e · Π ρ_s · cos θ_x cos θ_y / r² / pdf (r on the unfolded path).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn queue(
        &self,
        at: &SurfacePoint,
        shading: DVec3,
        reflectance: [f64; 3],
        u: [f64; 2],
        weight: [f64; 3],
        pixel: u32,
        queue: &mut LightQueue,
    ) {
        if self.emitters.is_empty() {
            return;
        }
        let mesh = self.mesh;
        // The emitter element, the probability of choosing it, and u₀ remapped within its share.
        let Some((k, probability, s)) = self.emitters.choose_at(mesh, at.position, at.normal, u[0]) else { return };
        let e = self.emitters.elements[k] as usize;
        // A point tried through mirrors needs a density over the real emitter that is
        // positive wherever its images could light `at`: by area, not solid angle.
        let by_solid_angle = self.chains[k].is_empty();
        let Some((y, density)) = self.emitters.point_at(mesh, k, at.position, [s, u[1]], by_solid_angle) else {
            return;
        };
        let area_pdf = probability * density;
        let there = SurfacePoint { position: y, normal: mesh.attributes.normal[e], scale: mesh.attributes.scale[e] };
        let emitted = mesh.attributes.emitted_radiance[e];
        // ρ/π · L_e / pdf, times the geometry term and Π ρ_s of each way.
        let factor = [0, 1, 2].map(|c| weight[c] * reflectance[c] / PI * emitted[c] / area_pdf);
        let sample = PointPair { at, shading, there: &there, factor, pixel };
        queue_straight(&sample, queue);
        for chain in &self.chains[k] {
            self.queue_through(chain, &sample, queue);
        }
    }

    /// Queues the test of the light of `sample` by way of `chain`.
    fn queue_through(&self, chain: &ImageChain, sample: &PointPair, queue: &mut LightQueue) {
        let PointPair { at, shading, there, factor, pixel } = *sample;
        let apertures = &self.apertures.0;
        let p = at.position;
        let last = &apertures[*chain.apertures.last().expect("a chain has a mirror")];
        if (p - last.point).dot(last.normal) <= 0.0 {
            return;
        }
        let y_virtual = self.apertures.image_of(&chain.apertures, there.position);
        let d = y_virtual - p;
        let r2 = d.length_squared();
        let inverse_length = 1.0 / r2.sqrt();
        let geometry = receiving_geometry(at, shading, d, inverse_length, chain.normal, r2);
        if geometry <= 0.0 {
            return;
        }
        queue.crossings.clear();
        if !self.apertures.unfold(&chain.apertures, p, y_virtual, &mut queue.crossings) {
            return;
        }
        let first_ray = queue.rays.len() as u32;
        let mut leg_start = at.endpoint();
        for &(ai, x) in &queue.crossings {
            let a = &apertures[ai];
            let end = SurfacePoint { position: x, normal: a.normal, scale: a.scale }.endpoint();
            queue.rays.push(segment_between_endpoints(&leg_start, &end));
            leg_start = end;
        }
        queue.rays.push(segment_between_endpoints(&leg_start, &there.endpoint()));
        queue.tests.push(LightTest {
            pixel,
            radiance: [0, 1, 2].map(|c| factor[c] * geometry * chain.throughput[c]),
            first_ray,
            rays: queue.rays.len() as u32 - first_ray,
        });
    }

    /// Direct radiance leaving the diffuse point `at` (reflectance `reflectance`)
    /// towards any viewer, estimated with `samples` stratified light samples of
    /// stream `seed`: the mean and the variance of the mean per channel (treating
    /// the samples as independent, which overstates the variance of stratified ones),
    /// and the rays cast. The estimator of `--direct pixel` at one point, for tests
    /// and studies.
    pub fn estimate_at(
        &self,
        caster: &dyn RayCaster,
        at: &SurfacePoint,
        reflectance: [f64; 3],
        samples: u32,
        seed: u64,
    ) -> ([f64; 3], [f64; 3], u64) {
        let mut rng = Sampler::new(seed, LIGHT_STREAM, 0);
        let points = light_points(&mut rng, samples as usize);
        let mut queue = LightQueue::default();
        let mut per_sample = vec![[0.0f64; 3]; samples as usize];
        let mut rays = 0;
        for (i, u) in points.iter().enumerate() {
            queue.clear();
            self.queue(at, at.normal, reflectance, *u, [1.0; 3], i as u32, &mut queue);
            let mut blocked = vec![false; queue.rays.len()];
            caster.occluded(&queue.rays, &mut blocked);
            rays += queue.rays.len() as u64;
            add_clear_tests(&queue, &blocked, &mut per_sample);
        }
        let n = samples.max(1) as f64;
        let mean = [0, 1, 2].map(|c| per_sample.iter().map(|v| v[c]).sum::<f64>() / n);
        let variance = [0, 1, 2].map(|c| {
            if samples < 2 {
                return f64::INFINITY;
            }
            per_sample.iter().map(|v| (v[c] - mean[c]).powi(2)).sum::<f64>() / (n - 1.0) / n
        });
        (mean, variance, rays)
    }
}

/// The lights of the tree: each emitter element, bounded with its images (an
/// image's corners and normal are its chain's, its power the emitter's times the
/// chain's throughput), so that the element is chosen wherever its light can
/// arrive straight or by way of mirrors, and tried both ways at once.
fn tree_lights(mesh: &Mesh, emitters: &Emitters, chains: &[Vec<ImageChain>]) -> Vec<LightBounds> {
    emitters
        .elements
        .iter()
        .zip(chains)
        .map(|(&e, chains)| {
            let e = e as usize;
            let area = mesh.elements[e].area;
            let emitted = mesh.attributes.emitted_radiance[e];
            let power = |throughput: [f64; 3]| area * (0..3).map(|c| emitted[c] * throughput[c]).sum::<f64>();
            let straight =
                LightBounds::triangle(mesh.corners(&mesh.elements[e]), mesh.attributes.normal[e], power([1.0; 3]));
            chains.iter().fold(straight, |bounds, chain| {
                bounds.union(&LightBounds::triangle(chain.corners, chain.normal, power(chain.throughput)))
            })
        })
        .collect()
}

/// A light sample's two ends: the receiving point `at` (cosines about `shading`)
/// of pixel `pixel` and the emitter point `there`, with ρ/π · L_e / pdf (`factor`).
#[derive(Clone, Copy)]
struct PointPair<'s> {
    at: &'s SurfacePoint,
    shading: DVec3,
    there: &'s SurfacePoint,
    factor: [f64; 3],
    pixel: u32,
}

/// Queues the test of the light of `sample` straight from its emitter point.
fn queue_straight(sample: &PointPair, queue: &mut LightQueue) {
    let PointPair { at, shading, there, factor, pixel } = *sample;
    let d = there.position - at.position;
    let r2 = d.length_squared();
    let inverse_length = 1.0 / r2.sqrt();
    let geometry = receiving_geometry(at, shading, d, inverse_length, there.normal, r2);
    if geometry > 0.0 {
        queue.tests.push(LightTest {
            pixel,
            radiance: factor.map(|f| f * geometry),
            first_ray: queue.rays.len() as u32,
            rays: 1,
        });
        queue.rays.push(segment_between(at, there));
    }
}

/// Adds the radiance of every test whose rays are all clear to `sums[test.pixel]`.
pub(crate) fn add_clear_tests(queue: &LightQueue, blocked: &[bool], sums: &mut [[f64; 3]]) {
    for t in &queue.tests {
        let rays = &blocked[t.first_ray as usize..(t.first_ray + t.rays) as usize];
        if rays.iter().all(|b| !b) {
            for (sum, l) in sums[t.pixel as usize].iter_mut().zip(t.radiance) {
                *sum += l;
            }
        }
    }
}

/// The geometry term of light from a point of an area emitter, cos θ_x cos θ_y / r²
/// (the integrand of the rendering equation over the emitter's area \[Kajiya 1986\]),
/// zero unless both cosines are positive (one-sided surfaces and emitters).
pub fn geometry_term(cos_receiver: f64, cos_emitter: f64, distance_squared: f64) -> f64 {
    if cos_receiver <= 0.0 || cos_emitter <= 0.0 {
        return 0.0;
    }
    cos_receiver * cos_emitter / distance_squared
}

/// [`geometry_term`] at a receiving point `at` with shading normal `shading`, of light
/// arriving along `d` (length 1/`inverse_length`, squared `distance_squared`) from
/// an emitter (or its image) of normal `emitter_normal`: the receiver's cosine is the
/// shading normal's, and light from below the true face is none.
fn receiving_geometry(
    at: &SurfacePoint,
    shading: DVec3,
    d: DVec3,
    inverse_length: f64,
    emitter_normal: DVec3,
    distance_squared: f64,
) -> f64 {
    if at.normal.dot(d) <= 0.0 {
        return 0.0;
    }
    geometry_term(shading.dot(d) * inverse_length, -emitter_normal.dot(d) * inverse_length, distance_squared)
}

/// The stream of the light samples (per pixel, beside the camera's).
pub(crate) const LIGHT_STREAM: u64 = 0x4c49_4748;

/// `n` points of [0, 1)² stratified together, in random order: a jittered k × k grid
/// when n = k², else Latin hypercube (n strata on each axis, paired at random). A
/// pixel's light samples are one such set over all its camera samples, so the strata
/// are shared out among camera samples independently of the camera's own.
pub(crate) fn light_points(rng: &mut Sampler, n: usize) -> Vec<[f64; 2]> {
    let k = (n as f64).sqrt().round() as usize;
    let inverse = 1.0 / n as f64;
    let mut points: Vec<[f64; 2]> = if k * k == n {
        let inverse_k = 1.0 / k as f64;
        (0..n)
            .map(|i| [((i % k) as f64 + rng.uniform()) * inverse_k, ((i / k) as f64 + rng.uniform()) * inverse_k])
            .collect()
    } else {
        let mut second: Vec<usize> = (0..n).collect();
        shuffle(&mut second, rng);
        (0..n).map(|i| [(i as f64 + rng.uniform()) * inverse, (second[i] as f64 + rng.uniform()) * inverse]).collect()
    };
    shuffle(&mut points, rng);
    points
}

/// Fisher–Yates.
fn shuffle<T>(items: &mut [T], rng: &mut Sampler) {
    for i in (1..items.len()).rev() {
        let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
        items.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_chooses_the_tree_above_its_threshold_and_a_given_choice_stands() {
        assert_eq!(LightSelection::Auto.resolve(TREE_ABOVE_EMITTERS), LightSelection::Power);
        assert_eq!(LightSelection::Auto.resolve(TREE_ABOVE_EMITTERS + 1), LightSelection::Tree);
        assert_eq!(LightSelection::Tree.resolve(1), LightSelection::Tree);
        assert_eq!(LightSelection::Power.resolve(1_000_000), LightSelection::Power);
    }
}
