//! The emitters of a mesh as a distribution for light samples: an emitter element
//! chosen in proportion to its power, or by its importance at the receiving point
//! down a light tree ([`crate::light_tree`]), and a point on the one chosen,
//! uniform in area or in the solid angle it subtends ([`crate::solid_angle`]).
//! Shared by the path tracer's next-event estimation and the view pass's direct light.

use espelho_scene::Mesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::light_tree::{LightBounds, LightTree};
use crate::solid_angle::{sample_solid_angle_of, solid_angle, MAX_SOLID_ANGLE, MIN_SOLID_ANGLE};

/// How a light sample (of `--direct pixel`, or the path tracer's next-event
/// estimation) chooses its emitter element (docs/direct-light.md, "Choosing a light").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum LightSelection {
    /// `tree` above [`TREE_ABOVE_EMITTERS`] emitter elements, `power` at or below (chosen by [`LightSelection::resolve`])
    #[default]
    Auto,
    /// An emitter element by its importance at the point (its distance, orientation and power, with its images in mirrors), down a light tree
    Tree,
    /// An emitter element by its power alone, tried directly and through each of its chains of mirrors
    Power,
}

impl LightSelection {
    /// The spelling on the command line, in scene files and in reports.
    pub fn name(self) -> &'static str {
        match self {
            LightSelection::Auto => "auto",
            LightSelection::Tree => "tree",
            LightSelection::Power => "power",
        }
    }
}

/// Above this many emitter elements `auto` chooses lights down the tree; at or
/// below it, by power. The tree's descent costs about 2 log₂ E importance
/// evaluations per light sample. On the built-in scene (12 elements of one small
/// light) it gave the same error as choice by power and made `render --direct pixel`
/// 18% slower (median of 3, 1.57 s against 1.33 s); among 128 emitters (the test's
/// grid) it had 11–40× less variance, and on the Conference Room (374) 34× less
/// error at equal samples (docs/performance.md, 2026-12-25).
pub const TREE_ABOVE_EMITTERS: usize = 32;

impl LightSelection {
    /// The way to choose among `emitters` emitter elements: this one where it is not
    /// `auto`, else [`LightSelection::Tree`] above [`TREE_ABOVE_EMITTERS`] and
    /// [`LightSelection::Power`] at or below; with the reason.
    pub fn resolve(self, emitters: usize) -> LightSelection {
        match self {
            LightSelection::Auto if emitters > TREE_ABOVE_EMITTERS => LightSelection::Tree,
            LightSelection::Auto => LightSelection::Power,
            given => given,
        }
    }
}

impl std::fmt::Display for LightSelection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Emitter elements (diffuse, emitting) and the cumulative distribution of their power.
#[derive(Debug, Clone)]
pub struct Emitters {
    /// Emitter elements, in element order.
    pub elements: Vec<u32>,
    /// Σ of power (area × summed radiance) up to and including each.
    cdf: Vec<f64>,
    total: f64,
    /// Under [`LightSelection::Tree`]: the tree of the elements (indexed as `elements`).
    tree: Option<LightTree>,
}

/// A point chosen on an emitter.
#[derive(Debug, Clone, Copy)]
pub struct EmitterSample {
    /// Index into [`Emitters::elements`].
    pub index: usize,
    /// The element.
    pub element: usize,
    pub point: DVec3,
    /// Probability density of the choice per unit area (of the whole distribution).
    pub area_pdf: f64,
}

impl Emitters {
    /// The emitters of `mesh` (none when nothing emits), chosen by power.
    pub fn new(mesh: &Mesh) -> Emitters {
        let (mut elements, mut cdf, mut total) = (Vec::new(), Vec::new(), 0.0);
        for (i, e) in mesh.elements.iter().enumerate() {
            if !mesh.attributes.is_mirror(i) {
                let power = e.area * mesh.attributes.emitted_radiance[i].iter().sum::<f64>();
                if power > 0.0 {
                    total += power;
                    elements.push(i as u32);
                    cdf.push(total);
                }
            }
        }
        Emitters { elements, cdf, total, tree: None }
    }

    /// The emitters of `mesh` chosen as `selection` resolves for their number, each
    /// element bounded by itself alone (no mirror images): the path tracer's.
    pub fn choosing(selection: LightSelection, mesh: &Mesh) -> Emitters {
        let mut emitters = Emitters::new(mesh);
        if selection.resolve(emitters.elements.len()) == LightSelection::Tree {
            let bounds: Vec<LightBounds> = (0..emitters.elements.len()).map(|k| emitters.bounds(mesh, k)).collect();
            emitters.choose_by_tree(&bounds);
        }
        emitters
    }

    /// Emitter `k`'s own bounds: its triangle, normal and power.
    pub fn bounds(&self, mesh: &Mesh, k: usize) -> LightBounds {
        let e = self.elements[k] as usize;
        let power = mesh.elements[e].area * mesh.attributes.emitted_radiance[e].iter().sum::<f64>();
        LightBounds::triangle(mesh.corners(&mesh.elements[e]), mesh.attributes.normal[e], power)
    }

    /// Chooses the elements down a tree of `bounds` (indexed as [`Emitters::elements`]).
    pub fn choose_by_tree(&mut self, bounds: &[LightBounds]) {
        self.tree = Some(LightTree::build(bounds));
    }

    /// The tree, when elements are chosen by it.
    pub fn tree(&self) -> Option<&LightTree> {
        self.tree.as_ref()
    }

    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Probability density, per unit area, of picking a point on element `e` (zero off
    /// the emitters) by power and area: the distribution of [`Emitters::choose`].
    pub fn area_pdf(&self, mesh: &Mesh, e: usize) -> f64 {
        let radiance = mesh.attributes.emitted_radiance[e];
        if !mesh.attributes.is_mirror(e) && radiance.iter().any(|&l| l > 0.0) {
            radiance.iter().sum::<f64>() / self.total
        } else {
            0.0
        }
    }

    /// The emitter of `u` ∈ [0, 1) by power and `u` remapped to [0, 1) within its share of the
    /// distribution, so that one stratified number chooses the emitter and a coordinate on it.
    /// Precondition: not empty.
    pub fn choose(&self, u: f64) -> (usize, f64) {
        let x = u * self.total;
        let k = self.cdf.partition_point(|&c| c <= x).min(self.elements.len() - 1);
        let below = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let width = self.cdf[k] - below;
        (k, ((x - below) / width).clamp(0.0, 1.0 - f64::EPSILON))
    }

    /// The emitter for a light sample at `p` (unit geometric normal `n`) by `u`: down
    /// the tree when there is one, else by power. The index, the probability of
    /// choosing it, and `u` remapped within its share; `None` when no emitter can
    /// reach `p` (only under the tree) or there are none.
    pub fn choose_at(&self, mesh: &Mesh, p: DVec3, n: DVec3, u: f64) -> Option<(usize, f64, f64)> {
        if self.is_empty() {
            return None;
        }
        match &self.tree {
            Some(tree) => tree.choose(p, n, u).map(|c| (c.light, c.probability, c.u)),
            None => {
                let (k, s) = self.choose(u);
                let e = self.elements[k] as usize;
                Some((k, self.area_pdf(mesh, e) * mesh.elements[e].area, s))
            }
        }
    }

    /// The probability that [`Emitters::choose_at`] at `p` (normal `n`) chooses emitter `k`.
    pub fn probability_at(&self, mesh: &Mesh, p: DVec3, n: DVec3, k: usize) -> f64 {
        match &self.tree {
            Some(tree) => tree.probability(p, n, k),
            None => {
                let e = self.elements[k] as usize;
                self.area_pdf(mesh, e) * mesh.elements[e].area
            }
        }
    }

    /// Whether a point of emitter `k` for a receiver at `p` is chosen in solid angle:
    /// where `by_solid_angle` allows it and the element subtends between
    /// [`MIN_SOLID_ANGLE`] and [`MAX_SOLID_ANGLE`]; its solid angle then.
    fn solid_angle_from(&self, mesh: &Mesh, k: usize, p: DVec3, by_solid_angle: bool) -> Option<f64> {
        if !by_solid_angle {
            return None;
        }
        let e = self.elements[k] as usize;
        let omega = solid_angle(mesh.corners(&mesh.elements[e]), p);
        (MIN_SOLID_ANGLE..=MAX_SOLID_ANGLE).contains(&omega).then_some(omega)
    }

    /// A point of emitter `k` for a light sample `u` at `p`, and its density per unit
    /// area given the element: uniform in the solid angle the element subtends where
    /// `by_solid_angle` and [`MIN_SOLID_ANGLE`] ≤ Ω ≤ [`MAX_SOLID_ANGLE`] (Arvo 1995),
    /// so that cos θ_y / r² leaves the estimate; else uniform in area. `None` when the
    /// point faces away from `p`.
    pub fn point_at(&self, mesh: &Mesh, k: usize, p: DVec3, u: [f64; 2], by_solid_angle: bool) -> Option<(DVec3, f64)> {
        let e = self.elements[k] as usize;
        if let Some(omega) = self.solid_angle_from(mesh, k, p, by_solid_angle) {
            if let Some(sample) = sample_solid_angle_of(mesh.corners(&mesh.elements[e]), p, u, omega) {
                let density = solid_angle_density(mesh.attributes.normal[e], p, sample.point, sample.solid_angle);
                return (density > 0.0).then_some((sample.point, density));
            }
        }
        Some((self.sample(mesh, k, u[0], u[1]).point, 1.0 / mesh.elements[e].area))
    }

    /// The density per unit area, given the element, with which [`Emitters::point_at`]
    /// at `p` picks the point `y` of emitter `k`.
    pub fn density_at(&self, mesh: &Mesh, k: usize, p: DVec3, y: DVec3, by_solid_angle: bool) -> f64 {
        let e = self.elements[k] as usize;
        match self.solid_angle_from(mesh, k, p, by_solid_angle) {
            Some(omega) => solid_angle_density(mesh.attributes.normal[e], p, y, omega),
            None => 1.0 / mesh.elements[e].area,
        }
    }

    /// The point of emitter `index` at square coordinates (s, t) ∈ [0, 1)², folded onto the triangle (uniform in area).
    pub fn sample(&self, mesh: &Mesh, index: usize, s: f64, t: f64) -> EmitterSample {
        let e = self.elements[index] as usize;
        let [a, b, c] = mesh.corners(&mesh.elements[e]);
        let (s, t) = if s + t > 1.0 { (1.0 - s, 1.0 - t) } else { (s, t) };
        EmitterSample { index, element: e, point: a + s * (b - a) + t * (c - a), area_pdf: self.area_pdf(mesh, e) }
    }
}

/// The density per unit area of a point `y` (on a flat emitter of normal `normal`)
/// chosen uniformly in solid angle `omega` from `p`: cos θ_y / (r² Ω); zero where
/// the emitter faces away.
fn solid_angle_density(normal: DVec3, p: DVec3, y: DVec3, omega: f64) -> f64 {
    let d = p - y;
    let r2 = d.length_squared();
    let cos_y = normal.dot(d) / r2.sqrt();
    if cos_y.is_nan() || cos_y <= 0.0 {
        return 0.0;
    }
    cos_y / (r2 * omega)
}
