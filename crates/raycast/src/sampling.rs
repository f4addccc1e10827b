//! Deterministic random numbers: one PCG32 stream per (seed, purpose, index),
//! so results do not depend on which thread does the work or in what order.

use rand_core::Rng;
use rand_pcg::Pcg32;

/// A random stream keyed by a seed and two indices (e.g. pixel, or shot and vertex).
#[derive(Debug, Clone)]
pub struct Sampler(Pcg32);

/// SplitMix64's finaliser: spreads nearby keys over the whole state space.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Sampler {
    /// The stream for `(seed, a, b)`.
    pub fn new(seed: u64, a: u64, b: u64) -> Sampler {
        let state = mix(seed ^ mix(a ^ mix(b)));
        Sampler(Pcg32::new(state, mix(a.wrapping_add(0x5851_F42D_4C95_7F2D)) | 1))
    }

    /// A uniform number in [0, 1) with 32 bits of resolution.
    pub fn uniform(&mut self) -> f64 {
        self.0.next_u32() as f64 * (1.0 / 4_294_967_296.0)
    }
}

/// A cosine-distributed direction about the unit normal `n` (Malley's method: a
/// uniform point of the unit disc lifted to the hemisphere).
pub fn cosine_direction(n: glam::DVec3, rng: &mut Sampler) -> glam::DVec3 {
    let (u1, u2) = (rng.uniform(), rng.uniform());
    let r = u1.sqrt();
    let phi = 2.0 * std::f64::consts::PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

/// A ray from a uniform point of element `e` of `mesh` in a cosine-distributed
/// direction about its front normal, both drawn from `rng` (the point first): how
/// light leaves a Lambertian element of uniform radiosity.
pub fn cosine_ray_from_element(mesh: &espelho_scene::Mesh, e: usize, rng: &mut Sampler) -> crate::Ray {
    let [a, b, c] = mesh.corners(&mesh.elements[e]);
    let (mut u, mut v) = (rng.uniform(), rng.uniform());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    let normal = mesh.attributes.normal[e];
    let point = crate::offset::SurfacePoint {
        position: a + (b - a) * u + (c - a) * v,
        normal,
        scale: mesh.attributes.scale[e],
    };
    crate::offset::ray_from(&point, cosine_direction(normal, rng))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..4).map(|_| Sampler::new(1, 2, 3).uniform()).collect();
        assert!(a.iter().all(|&x| x == a[0]));
        let mut s = Sampler::new(1, 2, 3);
        let mut t = Sampler::new(1, 2, 4);
        let (x, y) = (s.uniform(), t.uniform());
        assert_ne!(x, y);
        let mean = (0..10000).map(|_| s.uniform()).sum::<f64>() / 10000.0;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
    }
}
