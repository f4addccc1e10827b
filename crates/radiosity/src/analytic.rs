//! Exact form factors, the known answers the solver is tested against.

use std::f64::consts::PI;

use glam::DVec3;

/// Differential area to a coaxial parallel disk of radius `radius` at height `height`:
/// F = R²/(h² + R²).
pub fn disk_coaxial(radius: f64, height: f64) -> f64 {
    radius * radius / (height * height + radius * radius)
}

/// Differential area below one corner of a parallel rectangle `a` × `b` at height `c`
/// (Howell's catalogue, C-11): F = (1/2π)[A/√(1+A²)·atan(B/√(1+A²)) + B/√(1+B²)·atan(A/√(1+B²))], A = a/c, B = b/c.
pub fn parallel_rectangle_corner(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

/// Differential area at (x, y), facing up, below the parallel rectangle [x0, x1] × [y0, y1]
/// at height `c` (facing down): the corner formula summed over signed sub-rectangles,
/// valid inside and outside the rectangle's shadow.
pub fn parallel_rectangle(x: f64, y: f64, x0: f64, x1: f64, y0: f64, y1: f64, c: f64) -> f64 {
    let g = |u: f64, v: f64| u.signum() * v.signum() * parallel_rectangle_corner(u.abs(), v.abs(), c);
    g(x1 - x, y1 - y) - g(x0 - x, y1 - y) - g(x1 - x, y0 - y) + g(x0 - x, y0 - y)
}

/// Differential area at `point` with unit `normal` to a planar polygon entirely in
/// front of it, by Lambert's contour formula: F = (1/2π) Σᵢ γᵢ · n·(Rᵢ × Rᵢ₊₁)/|Rᵢ × Rᵢ₊₁|,
/// γᵢ the angle between the rays Rᵢ, Rᵢ₊₁ to consecutive corners. Either winding.
pub fn point_to_polygon(point: DVec3, normal: DVec3, polygon: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    for (i, &a) in polygon.iter().enumerate() {
        let b = polygon[(i + 1) % polygon.len()];
        let (ra, rb) = ((a - point).normalize(), (b - point).normalize());
        let cross = ra.cross(rb);
        let length = cross.length();
        if length > 0.0 {
            let gamma = length.atan2(ra.dot(rb));
            sum += gamma * normal.dot(cross / length);
        }
    }
    (sum / (2.0 * PI)).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exact_formulas_agree_with_each_other() {
        // A 4096-gon of radius 1 at height 2 is a disk to 1e-6.
        let n = 4096;
        let poly: Vec<DVec3> = (0..n)
            .map(|i| {
                let t = 2.0 * PI * i as f64 / n as f64;
                DVec3::new(t.cos(), t.sin(), 2.0)
            })
            .collect();
        let f = point_to_polygon(DVec3::ZERO, DVec3::Z, &poly);
        assert!((f - disk_coaxial(1.0, 2.0)).abs() < 1e-5, "{f}");
        // Rectangle, inside and outside its shadow.
        let rect = [
            DVec3::new(-1.0, -0.5, 1.5),
            DVec3::new(2.0, -0.5, 1.5),
            DVec3::new(2.0, 1.0, 1.5),
            DVec3::new(-1.0, 1.0, 1.5),
        ];
        for (x, y) in [(0.0, 0.0), (1.5, 0.7), (3.0, 2.0), (-2.0, 0.2)] {
            let a = parallel_rectangle(x, y, -1.0, 2.0, -0.5, 1.0, 1.5);
            let b = point_to_polygon(DVec3::new(x, y, 0.0), DVec3::Z, &rect);
            assert!((a - b).abs() < 1e-12, "({x},{y}): {a} vs {b}");
        }
        // A huge rectangle over the point sees almost the whole hemisphere.
        assert!((parallel_rectangle(0.0, 0.0, -1e6, 1e6, -1e6, 1e6, 1.0) - 1.0).abs() < 1e-5);
    }
}
