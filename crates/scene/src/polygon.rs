//! Planar-polygon geometry: normals, planarity, convexity and ear clipping.

use glam::DVec3;

/// The Newell normal of a closed polygon: its direction is the polygon's normal
/// (counter-clockwise winding), its length twice the polygon's area.
pub fn newell_normal(points: &[DVec3]) -> DVec3 {
    let centroid = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    let mut n = DVec3::ZERO;
    for (i, &a) in points.iter().enumerate() {
        let b = points[(i + 1) % points.len()];
        n += (a - centroid).cross(b - centroid);
    }
    n
}

/// Largest coordinate magnitude of a set of points: the scale of their rounding
/// error in f32 (see the ray-casting crate's `offset` module).
#[inline]
pub fn coordinate_scale(points: &[DVec3]) -> f64 {
    points.iter().map(|p| p.abs().max_element()).fold(0.0, f64::max)
}

/// The largest distance between two corners of the polygon.
pub fn diameter(points: &[DVec3]) -> f64 {
    let mut d: f64 = 0.0;
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            d = d.max(a.distance(*b));
        }
    }
    d
}

/// The polygon's diameter while it has few corners, else the diagonal of its
/// bounding box (at most √3 times the diameter), which is linear in the corners: a
/// size for tolerances, for point sets as large as a joined surface's.
pub fn size(points: &[DVec3]) -> f64 {
    if points.len() <= 64 {
        return diameter(points);
    }
    let (lo, hi) = points.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    (hi - lo).length()
}

/// Relative tolerance for planarity: a corner farther than this times the
/// polygon's diameter from its mean plane makes the polygon non-planar.
/// 1e-6 is far above f64 rounding of millimetre or metre coordinates and far
/// below the 3.2 mm in 556 mm (6e-3) of the Cornell box's red wall.
pub const PLANARITY_TOLERANCE: f64 = 1e-6;

/// Whether all corners lie on the plane through their centroid with unit normal `normal`.
pub fn is_planar(points: &[DVec3], normal: DVec3) -> bool {
    let centroid = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    let tolerance = PLANARITY_TOLERANCE * diameter(points);
    points.iter().all(|p| (*p - centroid).dot(normal).abs() <= tolerance)
}

/// Whether a planar polygon is strictly convex with respect to its normal.
pub fn is_convex(points: &[DVec3], normal: DVec3) -> bool {
    let n = points.len();
    (0..n).all(|i| {
        let a = points[i];
        let b = points[(i + 1) % n];
        let c = points[(i + 2) % n];
        (b - a).cross(c - b).dot(normal) > 0.0
    })
}

/// Splits a simple polygon (planar or nearly so) into triangles by ear clipping
/// in the plane of `normal`, keeping the winding. Returns corner-index triples.
///
/// The polygon may touch itself where a hole is joined to its outline by a bridge
/// edge walked both ways (a keyhole face: the bridge's ends appear twice); a corner
/// at the same place as an ear's own corner does not block that ear.
///
/// Precondition: the polygon does not cross itself. A polygon for which no ear can be
/// found (one that crosses itself) is finished with a fan, which keeps every input
/// corner and never loops forever; its triangles then cover more than its area, which
/// the caller checks.
pub fn ear_clip(points: &[DVec3], normal: DVec3) -> Vec<[usize; 3]> {
    let mut remaining: Vec<usize> = (0..points.len()).collect();
    let mut triangles = Vec::with_capacity(points.len().saturating_sub(2));
    let area2 = |a: usize, b: usize, c: usize| (points[b] - points[a]).cross(points[c] - points[a]).dot(normal);
    while remaining.len() > 3 {
        let m = remaining.len();
        let ear = (0..m).find(|&i| {
            let (a, b, c) = (remaining[(i + m - 1) % m], remaining[i], remaining[(i + 1) % m]);
            if area2(a, b, c) <= 0.0 {
                return false;
            }
            remaining.iter().all(|&p| {
                let at = points[p];
                p == a
                    || p == b
                    || p == c
                    || at == points[a]
                    || at == points[b]
                    || at == points[c]
                    || !(area2(a, b, p) >= 0.0 && area2(b, c, p) >= 0.0 && area2(c, a, p) >= 0.0)
            })
        });
        match ear {
            Some(i) => {
                triangles.push([remaining[(i + m - 1) % m], remaining[i], remaining[(i + 1) % m]]);
                remaining.remove(i);
            }
            None => break,
        }
    }
    for k in 1..remaining.len().saturating_sub(1) {
        triangles.push([remaining[0], remaining[k], remaining[k + 1]]);
    }
    triangles
}

/// Distance from `p` to the segment from `a` to `b` (to `a` when they coincide).
pub fn distance_to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let d = b - a;
    let t = if d.length_squared() > 0.0 { ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + t * d)
}

/// Distance from `p` to the triangle (a, b, c) (closest point by Voronoi regions, Ericson §5.1.5).
pub fn distance_to_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denom) + ac * (vc * denom))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_triangle_in_each_region() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        assert_eq!(distance_to_triangle(DVec3::new(0.2, 0.2, 3.0), a, b, c), 3.0);
        assert!((distance_to_triangle(DVec3::new(-1.0, -1.0, 0.0), a, b, c) - 2f64.sqrt()).abs() < 1e-15);
        assert!((distance_to_triangle(DVec3::new(0.5, -2.0, 0.0), a, b, c) - 2.0).abs() < 1e-15);
        assert!((distance_to_triangle(DVec3::new(1.0, 1.0, 0.0), a, b, c) - 0.5f64.sqrt()).abs() < 1e-15);
        assert!((distance_to_triangle(DVec3::new(2.0, 0.0, 0.0), a, b, c) - 1.0).abs() < 1e-15);
    }

    /// Area of `tris` over `pts` in the z = 0 plane, each triangle's counted signed.
    fn signed_area(pts: &[DVec3], tris: &[[usize; 3]]) -> f64 {
        tris.iter().map(|t| 0.5 * (pts[t[1]] - pts[t[0]]).cross(pts[t[2]] - pts[t[0]]).z).sum()
    }

    #[test]
    fn ear_clip_covers_a_keyhole_face() {
        // A 4 × 4 square with a 2 × 2 hole, joined by a bridge from (0, 0) to (1, 1)
        // walked both ways: area 16 − 4 = 12.
        let pts: Vec<DVec3> =
            [[0., 0.], [4., 0.], [4., 4.], [0., 4.], [0., 0.], [1., 1.], [1., 3.], [3., 3.], [3., 1.], [1., 1.]]
                .iter()
                .map(|p| DVec3::new(p[0], p[1], 0.0))
                .collect();
        let n = newell_normal(&pts);
        assert!((n.length() / 2.0 - 12.0).abs() < 1e-12, "Newell area {}", n.length() / 2.0);
        let tris = ear_clip(&pts, n.normalize());
        assert_eq!(tris.len(), pts.len() - 2, "{tris:?}");
        // Every triangle counter-clockwise and the whole exactly the face.
        for t in &tris {
            assert!(signed_area(&pts, &[*t]) > 0.0, "{t:?} is flipped or flat");
        }
        assert!((signed_area(&pts, &tris) - 12.0).abs() < 1e-12, "area {}", signed_area(&pts, &tris));
        // Nothing covers the hole's centre.
        let centre = DVec3::new(2.0, 2.0, 0.0);
        assert!(tris.iter().all(|t| distance_to_triangle(centre, pts[t[0]], pts[t[1]], pts[t[2]]) > 0.5));
    }

    #[test]
    fn ear_clip_covers_a_concave_polygon() {
        // An L shape of area 3.
        let pts: Vec<DVec3> = [[0., 0.], [2., 0.], [2., 1.], [1., 1.], [1., 2.], [0., 2.]]
            .iter()
            .map(|p| DVec3::new(p[0], p[1], 0.0))
            .collect();
        let n = newell_normal(&pts);
        assert!((n.length() / 2.0 - 3.0).abs() < 1e-12);
        assert!(!is_convex(&pts, n.normalize()));
        let tris = ear_clip(&pts, n.normalize());
        assert_eq!(tris.len(), 4);
        let area: f64 = tris.iter().map(|t| 0.5 * (pts[t[1]] - pts[t[0]]).cross(pts[t[2]] - pts[t[0]]).z).sum();
        assert!((area - 3.0).abs() < 1e-12, "area {area}");
    }
}
