//! Stratified sample points on a triangular shooter.

use espelho_raycast::sampling::Sampler;
use glam::DVec3;

/// `n` points on triangle (a, b, c), one in each of `n` strata of equal area.
///
/// When `n` is a perfect square k², the strata are the k² triangles of the
/// uniform subdivision (compact cells); otherwise they are a grid over the
/// area-preserving square-to-triangle map (b₀ = 1 − √u₁, b₁ = u₂√u₁).
pub fn stratified_triangle_points(corners: [DVec3; 3], n: u32, rng: &mut Sampler) -> Vec<DVec3> {
    let [a, b, c] = corners;
    let k = (n as f64).sqrt().round() as u32;
    let mut points = Vec::with_capacity(n as usize);
    if k * k == n {
        let (eb, ec) = ((b - a) / k as f64, (c - a) / k as f64);
        for j in 0..k {
            for i in 0..(k - j) {
                let origin = a + i as f64 * eb + j as f64 * ec;
                points.push(origin + uniform_in_triangle(eb, ec, rng));
                if i + j + 1 < k {
                    // The inverted cell (i+1, j), (i+1, j+1), (i, j+1).
                    let corner = origin + eb + ec;
                    points.push(corner + uniform_in_triangle(-eb, -ec, rng));
                }
            }
        }
    } else {
        let rows = (1..=(n as f64).sqrt() as u32).rev().find(|r| n % r == 0).unwrap_or(1);
        let cols = n / rows;
        for r in 0..rows {
            for s in 0..cols {
                let u1 = (r as f64 + rng.uniform()) / rows as f64;
                let u2 = (s as f64 + rng.uniform()) / cols as f64;
                let su = u1.sqrt();
                points.push(a + (b - a) * (su * (1.0 - u2)) + (c - a) * (su * u2));
            }
        }
    }
    points
}

/// A uniform point in the triangle spanned by `e1`, `e2` from the origin.
fn uniform_in_triangle(e1: DVec3, e2: DVec3, rng: &mut Sampler) -> DVec3 {
    let (mut u, mut v) = (rng.uniform(), rng.uniform());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    e1 * u + e2 * v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_is_inside_and_strata_cover_the_triangle() {
        let corners = [DVec3::ZERO, DVec3::X, DVec3::Y];
        for n in [1, 4, 9, 16, 6, 7] {
            let mut rng = Sampler::new(3, 1, n as u64);
            let pts = stratified_triangle_points(corners, n, &mut rng);
            assert_eq!(pts.len(), n as usize);
            for p in &pts {
                assert!(p.x >= 0.0 && p.y >= 0.0 && p.x + p.y <= 1.0 + 1e-12 && p.z == 0.0, "{p}");
            }
        }
        // With 16 strata the centroid of the points is close to the triangle's (1/3, 1/3).
        let mut rng = Sampler::new(3, 1, 99);
        let pts = stratified_triangle_points(corners, 16, &mut rng);
        let m = pts.iter().copied().sum::<DVec3>() / 16.0;
        assert!((m.x - 1.0 / 3.0).abs() < 0.05 && (m.y - 1.0 / 3.0).abs() < 0.05, "{m}");
    }
}
