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

/// `points` on triangle `corners` in random order, then reordered so that the first
/// ones lie in different quarters of the triangle's midpoint subdivision (the three
/// corner triangles and the inverted middle one): a pilot of up to four rays that
/// covers the whole shooter, each a uniform point of its quarter.
pub fn pilot_first(corners: [DVec3; 3], points: Vec<DVec3>, rng: &mut Sampler) -> Vec<DVec3> {
    let [a, b, c] = corners;
    let (e1, e2) = (b - a, c - a);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let denominator = d11 * d22 - d12 * d12;
    let quarter = |p: DVec3| {
        let w = p - a;
        let (d1, d2) = (w.dot(e1), w.dot(e2));
        let u = (d22 * d1 - d12 * d2) / denominator;
        let v = (d11 * d2 - d12 * d1) / denominator;
        if u > 0.5 {
            1
        } else if v > 0.5 {
            2
        } else if u + v < 0.5 {
            0
        } else {
            3
        }
    };
    pilot_first_by(points, rng, |p| quarter(*p))
}

/// `items` shuffled, then reordered so that the first ones lie in different quarters
/// as `quarter` (0 to 3) tells them: the pilot of [`pilot_first`] for any shooter.
pub fn pilot_first_by<T>(mut items: Vec<T>, rng: &mut Sampler, quarter: impl Fn(&T) -> usize) -> Vec<T> {
    for i in (1..items.len()).rev() {
        let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
        items.swap(i, j);
    }
    let mut front = 0;
    let mut seen = [false; 4];
    for i in 0..items.len() {
        let q = quarter(&items[i]);
        if !seen[q] {
            seen[q] = true;
            items[front..=i].rotate_right(1);
            front += 1;
        }
    }
    items
}

/// `n` points on a patch of triangles (`corners`, of `areas`, in an order where
/// neighbours are near, such as Morton order), stratified: `per_element` in each
/// triangle by [`stratified_triangle_points`] when `n` is that many per triangle,
/// else one in each of `n` equal slices of the patch's area taken in the triangles'
/// order. Each comes with its triangle and its quarter of the patch's area in that
/// order (where the pilot goes), then the pilot is put first ([`pilot_first_by`]).
pub fn stratified_patch_points(
    corners: &[[DVec3; 3]],
    areas: &[f64],
    per_element: u32,
    n: u32,
    rng: &mut Sampler,
) -> Vec<(DVec3, u32, usize)> {
    let total: f64 = areas.iter().sum();
    let mut before = Vec::with_capacity(areas.len());
    let mut sum = 0.0;
    for a in areas {
        before.push(sum);
        sum += a;
    }
    let quarter = |position: f64| ((4.0 * position / total) as usize).min(3);
    let mut points = Vec::with_capacity(n as usize);
    if n as usize == per_element as usize * corners.len() {
        for (e, c) in corners.iter().enumerate() {
            for (j, p) in stratified_triangle_points(*c, per_element, rng).into_iter().enumerate() {
                let position = before[e] + areas[e] * (j as f64 + 0.5) / per_element as f64;
                points.push((p, e as u32, quarter(position)));
            }
        }
    } else {
        for i in 0..n {
            let position = (i as f64 + rng.uniform()) / n as f64 * total;
            let e = before.partition_point(|&b| b <= position).saturating_sub(1);
            let [a, b, c] = corners[e];
            let p = a + uniform_in_triangle(b - a, c - a, rng);
            points.push((p, e as u32, quarter((i as f64 + 0.5) / n as f64 * total)));
        }
    }
    pilot_first_by(points, rng, |item| item.2)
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

    #[test]
    fn the_pilot_covers_the_four_quarters() {
        let corners = [DVec3::ZERO, DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.5, 1.0, 0.0)];
        for shot in 0..20 {
            let mut rng = Sampler::new(5, 1, shot);
            let points = stratified_triangle_points(corners, 16, &mut rng);
            let mut sorted = pilot_first(corners, points.clone(), &mut rng);
            // A permutation of the same points...
            let key = |p: &DVec3| (p.x.to_bits(), p.y.to_bits());
            let mut a: Vec<_> = points.iter().map(key).collect();
            a.sort();
            let pilot: Vec<DVec3> = sorted[..4].to_vec();
            sorted.sort_by_key(key);
            let b: Vec<_> = sorted.iter().map(key).collect();
            assert_eq!(a, b);
            // ...whose first four are one per quarter: in barycentric terms, one with
            // u > 1/2, one with v > 1/2, one with u + v < 1/2, one in the middle.
            let bary = |p: DVec3| (p.y, (p.x - 0.5 * p.y) / 2.0);
            let mut quarters: Vec<u8> = pilot
                .iter()
                .map(|&p| {
                    let (v, u) = bary(p);
                    if u > 0.5 {
                        1
                    } else if v > 0.5 {
                        2
                    } else if u + v < 0.5 {
                        0
                    } else {
                        3
                    }
                })
                .collect();
            quarters.sort();
            assert_eq!(quarters, vec![0, 1, 2, 3], "shot {shot}");
        }
    }
}
