//! Points of a triangle chosen uniformly in the solid angle it subtends from a
//! point: Arvo, "Stratified sampling of spherical triangles" (SIGGRAPH 1995), as
//! pbrt-v4 writes it (`SampleSphericalTriangle`, §6.5.4). For a light seen from
//! close by, sampling its area leaves cos θ_y / r² in the estimate, unbounded near
//! the light; sampling its solid angle leaves only the receiver's cosine.

use std::f64::consts::PI;

use glam::DVec3;

/// Below this solid angle (steradians) a triangle is sampled by area instead: the
/// spherical construction loses its precision on tiny triangles, and there r²
/// hardly varies across the triangle, so area sampling is as good (pbrt-v4's
/// `MinSphericalSampleArea`, 3e-4).
pub const MIN_SOLID_ANGLE: f64 = 3e-4;

/// Above this a triangle is sampled by area too: the construction is unstable when
/// the triangle covers nearly a hemisphere (pbrt-v4's `MaxSphericalSampleArea`, 6.22).
pub const MAX_SOLID_ANGLE: f64 = 6.22;

/// A point of a triangle chosen in proportion to solid angle from `from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolidAngleSample {
    /// The point on the triangle.
    pub point: DVec3,
    /// The triangle's solid angle from `from` (steradians); the density of the
    /// direction is its reciprocal.
    pub solid_angle: f64,
}

/// The solid angle of triangle `corners` seen from `from` (steradians), by the
/// formula of Van Oosterom & Strackee (1983): tan(Ω/2) = |a·(b×c)| / (|a||b||c| +
/// (a·b)|c| + (a·c)|b| + (b·c)|a|).
pub fn solid_angle(corners: [DVec3; 3], from: DVec3) -> f64 {
    let [a, b, c] = corners.map(|v| v - from);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c)).abs();
    let denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * numerator.atan2(denominator)
}

/// The point of triangle `corners` that `u` ∈ [0, 1)² picks, uniformly in the solid
/// angle it subtends from `from` (Arvo 1995). `None` where the triangle is
/// degenerate as seen from `from` (edge-on, or `from` on it).
pub fn sample_solid_angle(corners: [DVec3; 3], from: DVec3, u: [f64; 2]) -> Option<SolidAngleSample> {
    sample_spherical(corners, from, u, None)
}

/// [`sample_solid_angle`] given the triangle's solid angle from `from` (as
/// [`solid_angle`] gives it), which it then does not compute again from the
/// spherical triangle's angles: the same point but for rounding, for two arc
/// cosines less.
pub fn sample_solid_angle_of(
    corners: [DVec3; 3],
    from: DVec3,
    u: [f64; 2],
    solid_angle: f64,
) -> Option<SolidAngleSample> {
    sample_spherical(corners, from, u, Some(solid_angle))
}

/// Arvo's construction (module doc), with the solid angle where it is known.
fn sample_spherical(corners: [DVec3; 3], from: DVec3, u: [f64; 2], known: Option<f64>) -> Option<SolidAngleSample> {
    let [a, b, c] = corners.map(|v| (v - from).normalize_or_zero());
    let (n_ab, n_bc, n_ca) = (a.cross(b), b.cross(c), c.cross(a));
    if n_ab.length_squared() == 0.0 || n_bc.length_squared() == 0.0 || n_ca.length_squared() == 0.0 {
        return None;
    }
    let (n_ab, n_ca) = (n_ab.normalize(), n_ca.normalize());
    // The spherical triangle's angles at its corners; its area is their sum less π.
    let angle = |x: DVec3, y: DVec3| x.dot(y).clamp(-1.0, 1.0).acos();
    let alpha = angle(n_ab, -n_ca);
    let solid_angle = known.unwrap_or_else(|| {
        let n_bc = n_bc.normalize();
        alpha + angle(n_bc, -n_ab) + angle(n_ca, -n_bc) - PI
    });
    if solid_angle.is_nan() || solid_angle <= 0.0 {
        return None;
    }
    // The sub-triangle of area u₀ · A: its third corner c′ on the arc from a to c.
    let sub_area_plus_pi = PI + u[0] * solid_angle;
    let (sin_alpha, cos_alpha) = alpha.sin_cos();
    let (sin_area, cos_area) = sub_area_plus_pi.sin_cos();
    let sin_phi = sin_area * cos_alpha - cos_area * sin_alpha;
    let cos_phi = cos_area * cos_alpha + sin_area * sin_alpha;
    let k1 = cos_phi + cos_alpha;
    let k2 = sin_phi - sin_alpha * a.dot(b);
    let cos_b_prime = (k2 + (k2 * cos_phi - k1 * sin_phi) * cos_alpha) / ((k2 * sin_phi + k1 * cos_phi) * sin_alpha);
    if !cos_b_prime.is_finite() {
        return None;
    }
    let cos_b_prime = cos_b_prime.clamp(-1.0, 1.0);
    let sin_b_prime = (1.0 - cos_b_prime * cos_b_prime).max(0.0).sqrt();
    let c_prime = cos_b_prime * a + sin_b_prime * (c - c.dot(a) * a).normalize_or_zero();
    // Then a direction on the arc from b towards c′, uniform in the sub-triangle's growth.
    let cos_theta = 1.0 - u[1] * (1.0 - c_prime.dot(b));
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let w = cos_theta * b + sin_theta * (c_prime - c_prime.dot(b) * b).normalize_or_zero();
    // Where w meets the triangle's plane (Möller–Trumbore), clamped onto the triangle.
    let (e1, e2) = (corners[1] - corners[0], corners[2] - corners[0]);
    let s1 = w.cross(e2);
    let divisor = s1.dot(e1);
    if divisor == 0.0 {
        return None;
    }
    let s = from - corners[0];
    let mut b1 = (s.dot(s1) / divisor).clamp(0.0, 1.0);
    let mut b2 = (w.dot(s.cross(e1)) / divisor).clamp(0.0, 1.0);
    if b1 + b2 > 1.0 {
        let sum = b1 + b2;
        b1 /= sum;
        b2 /= sum;
    }
    Some(SolidAngleSample { point: corners[0] + b1 * e1 + b2 * e2, solid_angle })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn given_its_solid_angle_the_sample_is_the_same_point() {
        let from = DVec3::new(0.05, -0.2, 0.1);
        let omega = solid_angle(triangle(), from);
        for (i, u) in [[0.1, 0.9], [0.5, 0.5], [0.93, 0.02], [0.0, 0.0]].into_iter().enumerate() {
            let own = sample_solid_angle(triangle(), from, u).unwrap();
            let given = sample_solid_angle_of(triangle(), from, u, omega).unwrap();
            assert!((own.solid_angle - omega).abs() <= 1e-12 * omega, "{} against {omega}", own.solid_angle);
            assert!(own.point.distance(given.point) <= 1e-9, "sample {i}: {} against {}", own.point, given.point);
        }
    }

    fn triangle() -> [DVec3; 3] {
        [DVec3::new(-0.4, 1.0, -0.3), DVec3::new(0.7, 1.2, -0.1), DVec3::new(0.1, 0.9, 0.6)]
    }

    /// An octant: a triangle with one corner on each positive axis, seen from the
    /// origin, spans a spherical triangle of three right angles, π/2 sr.
    #[test]
    fn the_solid_angle_of_an_octant_is_a_quarter_of_a_hemisphere() {
        let octant = [DVec3::X, DVec3::Y, DVec3::Z];
        assert!((solid_angle(octant, DVec3::ZERO) - PI / 2.0).abs() < 1e-12);
        let s = sample_solid_angle(octant, DVec3::ZERO, [0.3, 0.6]).unwrap();
        assert!((s.solid_angle - PI / 2.0).abs() < 1e-12);
    }

    /// The directions are uniform in solid angle: the fraction of samples whose
    /// direction falls in a cone about the triangle's centroid direction equals
    /// the cone's share of the triangle's solid angle, estimated independently by
    /// uniform sampling of the sphere. And every point lies on the triangle.
    #[test]
    fn samples_lie_on_the_triangle_and_are_uniform_in_solid_angle() {
        let t = triangle();
        let from = DVec3::ZERO;
        let omega = solid_angle(t, from);
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
        let axis = ((t[0] + t[1] + t[2]) / 3.0).normalize();
        let cos_cone = 0.985;
        let (k, mut inside) = (200, 0usize);
        for i in 0..k {
            for j in 0..k {
                let u = [(i as f64 + 0.5) / k as f64, (j as f64 + 0.5) / k as f64];
                let s = sample_solid_angle(t, from, u).unwrap();
                assert!((s.solid_angle - omega).abs() < 1e-9 * omega);
                assert!((s.point - t[0]).dot(n).abs() < 1e-9, "off the plane: {:?}", s.point);
                if s.point.normalize().dot(axis) > cos_cone {
                    inside += 1;
                }
            }
        }
        let fraction = inside as f64 / (k * k) as f64;
        // The cone's solid angle within the triangle, by directions uniform on the sphere.
        let (m, mut hits, mut in_triangle) = (1_000_000u64, 0u64, 0u64);
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..m {
            let z = 2.0 * next() - 1.0;
            let phi = 2.0 * PI * next();
            let r = (1.0 - z * z).sqrt();
            let d = DVec3::new(r * phi.cos(), z, r * phi.sin());
            // Does d pass through the triangle?
            let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
            let p = d.cross(e2);
            let det = e1.dot(p);
            let s = from - t[0];
            let (b1, q) = (s.dot(p) / det, s.cross(e1));
            let (b2, dist) = (d.dot(q) / det, e2.dot(q) / det);
            if b1 >= 0.0 && b2 >= 0.0 && b1 + b2 <= 1.0 && dist > 0.0 {
                in_triangle += 1;
                if d.dot(axis) > cos_cone {
                    hits += 1;
                }
            }
        }
        let expected = hits as f64 / in_triangle as f64;
        assert!((in_triangle as f64 / m as f64 * 4.0 * PI - omega).abs() < 0.02 * omega);
        assert!((fraction - expected).abs() < 0.01, "{fraction} vs {expected}");
    }
}
