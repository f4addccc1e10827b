//! The emitters of a mesh as a distribution for next-event estimation: emitter
//! elements chosen in proportion to their power, a uniform point on the one chosen.
//! Shared by the path tracer and the view pass's direct light.

use espelho_scene::Mesh;
use glam::DVec3;

/// Emitter elements (diffuse, emitting) and the cumulative distribution of their power.
#[derive(Debug, Clone)]
pub struct Emitters {
    /// Emitter elements, in element order.
    pub elements: Vec<u32>,
    /// Σ of power (area × summed radiance) up to and including each.
    cdf: Vec<f64>,
    total: f64,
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
    /// The emitters of `mesh` (none when nothing emits).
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
        Emitters { elements, cdf, total }
    }

    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Probability density, per unit area, of picking a point on element `e` (zero off the emitters).
    pub fn area_pdf(&self, mesh: &Mesh, e: usize) -> f64 {
        let radiance = mesh.attributes.emitted_radiance[e];
        if !mesh.attributes.is_mirror(e) && radiance.iter().any(|&l| l > 0.0) {
            radiance.iter().sum::<f64>() / self.total
        } else {
            0.0
        }
    }

    /// The emitter of `u` ∈ [0, 1) and `u` remapped to [0, 1) within its share of the
    /// distribution, so that one stratified number chooses the emitter and a coordinate on it.
    /// Precondition: not empty.
    pub fn choose(&self, u: f64) -> (usize, f64) {
        let x = u * self.total;
        let k = self.cdf.partition_point(|&c| c <= x).min(self.elements.len() - 1);
        let below = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let width = self.cdf[k] - below;
        (k, ((x - below) / width).clamp(0.0, 1.0 - f64::EPSILON))
    }

    /// The point of emitter `index` at square coordinates (s, t) ∈ [0, 1)², folded onto the triangle (uniform in area).
    pub fn sample(&self, mesh: &Mesh, index: usize, s: f64, t: f64) -> EmitterSample {
        let e = self.elements[index] as usize;
        let [a, b, c] = mesh.corners(&mesh.elements[e]);
        let (s, t) = if s + t > 1.0 { (1.0 - s, 1.0 - t) } else { (s, t) };
        EmitterSample { index, element: e, point: a + s * (b - a) + t * (c - a), area_pdf: self.area_pdf(mesh, e) }
    }
}
