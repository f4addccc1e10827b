//! The watertight ray–triangle test that both pure-Rust backends use.

use glam::Vec3;
use wide::f32x4;

use crate::caster::Ray;

/// Four triangles a coordinate at a time, for [`Watertight::intersect4`]:
/// `corners[3 * v + a]` holds, lane by lane, corner `v`'s coordinate along axis `a`.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
pub(crate) struct Triangles4 {
    pub(crate) corners: [[f32; 4]; 9],
}

impl Triangles4 {
    /// Four degenerate triangles at the origin, to be filled lane by lane.
    pub(crate) const EMPTY: Triangles4 = Triangles4 { corners: [[0.0; 4]; 9] };

    /// Puts `triangle` in lane `lane`.
    pub(crate) fn set(&mut self, lane: usize, triangle: &[Vec3; 3]) {
        for (v, corner) in triangle.iter().enumerate() {
            for axis in 0..3 {
                self.corners[3 * v + axis][lane] = corner[axis];
            }
        }
    }

    /// The triangle in lane `lane`.
    pub(crate) fn lane(&self, lane: usize) -> [Vec3; 3] {
        [0, 1, 2].map(|v| Vec3::from_array([0, 1, 2].map(|axis| self.corners[3 * v + axis][lane])))
    }
}

/// What [`Watertight::intersect4`] finds: bit i of `mask` for a hit in lane i, and
/// that hit's t and weights of the second and third corners.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hits4 {
    pub(crate) mask: u32,
    pub(crate) t: [f32; 4],
    pub(crate) u: [f32; 4],
    pub(crate) v: [f32; 4],
}

/// What the watertight test precomputes per ray: the axis the direction is largest
/// along (z after the permutation), the other two chosen to keep the winding, and the
/// shear that maps the direction to that axis.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Watertight {
    origin: Vec3,
    k: [usize; 3],
    shear: Vec3,
}

impl Watertight {
    pub(crate) fn new(ray: &Ray) -> Watertight {
        let d = ray.direction;
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z {
                0
            } else {
                2
            }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Watertight { origin: ray.origin, k: [kx, ky, kz], shear: Vec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]) }
    }

    /// The ray–triangle test of Woop, Benthin & Wald, "Watertight Ray/Triangle
    /// Intersection", JCGT 2(1), 2013: the triangle sheared into the ray's frame, its
    /// 2D edge functions evaluated again in f64 where one is exactly zero (the ray
    /// through an edge or vertex), so that of two triangles sharing an edge exactly
    /// one, or both, is hit and never neither. Returns the hit's t in
    /// `[t_min, t_max]` and the barycentric weights of the second and third corners.
    #[inline]
    pub(crate) fn intersect(&self, [p0, p1, p2]: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
        let [kx, ky, kz] = self.k;
        let s = self.shear;
        let (a, b, c) = (*p0 - self.origin, *p1 - self.origin, *p2 - self.origin);
        let (ax, ay) = (a[kx] - s.x * a[kz], a[ky] - s.y * a[kz]);
        let (bx, by) = (b[kx] - s.x * b[kz], b[ky] - s.y * b[kz]);
        let (cx, cy) = (c[kx] - s.x * c[kz], c[ky] - s.y * c[kz]);
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let f = |p: f32, q: f32, r: f32, t: f32| (p as f64 * q as f64 - r as f64 * t as f64) as f32;
            u = f(cx, by, cy, bx);
            v = f(ax, cy, ay, cx);
            w = f(bx, ay, by, ax);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let (az, bz, cz) = (s.z * a[kz], s.z * b[kz], s.z * c[kz]);
        let t_scaled = u * az + v * bz + w * cz;
        // t = t_scaled / det within [t_min, t_max], compared without dividing.
        let inside = if det > 0.0 {
            t_scaled >= t_min * det && t_scaled <= t_max * det
        } else {
            t_scaled <= t_min * det && t_scaled >= t_max * det
        };
        if !inside {
            return None;
        }
        let inv = 1.0 / det;
        // u weighs the first corner, v the second, w the third.
        Some((t_scaled * inv, v * inv, w * inv))
    }

    /// [`Watertight::intersect`] on four triangles at once, lane by lane the same
    /// arithmetic; a lane with an edge function exactly zero is tested by
    /// `intersect` itself (its f64 retry). Only the lanes set in `lanes` are tested.
    #[inline]
    pub(crate) fn intersect4(&self, triangles: &Triangles4, lanes: u32, t_min: f32, t_max: f32) -> Hits4 {
        let [kx, ky, kz] = self.k;
        let (sx, sy, sz) = (f32x4::splat(self.shear.x), f32x4::splat(self.shear.y), f32x4::splat(self.shear.z));
        let (ox, oy, oz) =
            (f32x4::splat(self.origin[kx]), f32x4::splat(self.origin[ky]), f32x4::splat(self.origin[kz]));
        // Corner v in the ray's sheared frame.
        let corner = |v: usize| {
            let row = |axis: usize| f32x4::from_array(triangles.corners[3 * v + axis]);
            let (x, y, z) = (row(kx) - ox, row(ky) - oy, row(kz) - oz);
            (x - sx * z, y - sy * z, sz * z)
        };
        let (ax, ay, az) = corner(0);
        let (bx, by, bz) = corner(1);
        let (cx, cy, cz) = corner(2);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let zero = (u.simd_eq(0.0) | v.simd_eq(0.0) | w.simd_eq(0.0)).to_bitmask() & lanes;
        let negative = (u.simd_lt(0.0) | v.simd_lt(0.0) | w.simd_lt(0.0)).to_bitmask();
        let positive = (u.simd_gt(0.0) | v.simd_gt(0.0) | w.simd_gt(0.0)).to_bitmask();
        let det = u + v + w;
        let t_scaled = u * az + v * bz + w * cz;
        // t = t_scaled / det within [t_min, t_max], compared without dividing.
        let (low, high) = (det * f32x4::splat(t_min), det * f32x4::splat(t_max));
        let ahead = (det.simd_gt(0.0) & t_scaled.simd_ge(low) & t_scaled.simd_le(high))
            | (det.simd_lt(0.0) & t_scaled.simd_le(low) & t_scaled.simd_ge(high));
        let mask = ahead.to_bitmask() & !(negative & positive) & lanes & !zero;
        let inverse = f32x4::ONE / det;
        let mut hits = Hits4 {
            mask,
            t: (t_scaled * inverse).to_array(),
            u: (v * inverse).to_array(),
            v: (w * inverse).to_array(),
        };
        let mut retry = zero;
        while retry != 0 {
            let lane = retry.trailing_zeros() as usize;
            retry &= retry - 1;
            if let Some((t, u, v)) = self.intersect(&triangles.lane(lane), t_min, t_max) {
                hits.mask |= 1 << lane;
                (hits.t[lane], hits.u[lane], hits.v[lane]) = (t, u, v);
            }
        }
        hits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(origin: Vec3, direction: Vec3) -> Ray {
        Ray { origin, t_min: 0.0, direction, t_max: f32::INFINITY }
    }

    #[test]
    fn the_watertight_test_finds_a_shared_edge_and_weights_the_corners() {
        let quad = [[Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)], [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]];
        // Down through points of the shared diagonal (and its ends): never a miss.
        for k in 0..=64 {
            let p = Vec3::splat(k as f32 / 64.0).with_z(1.0);
            let r = ray(p, Vec3::NEG_Z);
            let w = Watertight::new(&r);
            let hits = quad.iter().filter(|t| w.intersect(t, 0.0, f32::INFINITY).is_some()).count();
            assert!(hits >= 1, "a ray through the shared edge at {p} slipped through");
        }
        // The weights of a hit reproduce the point, and t its distance.
        let r = ray(Vec3::new(0.7, 0.2, 2.0), Vec3::NEG_Z);
        let (t, u, v) = Watertight::new(&r).intersect(&quad[0], 0.0, f32::INFINITY).unwrap();
        let [a, b, c] = quad[0];
        let p = (1.0 - u - v) * a + u * b + v * c;
        assert!((p - Vec3::new(0.7, 0.2, 0.0)).length() < 1e-6 && (t - 2.0).abs() < 1e-6);
        // The segment's ends bound the hit.
        assert!(Watertight::new(&r).intersect(&quad[0], 0.0, 1.9).is_none());
        assert!(Watertight::new(&r).intersect(&quad[0], 2.1, 3.0).is_none());
        // From below, the same (both faces are hit).
        let up = ray(Vec3::new(0.7, 0.2, -1.0), Vec3::Z);
        assert!(Watertight::new(&up).intersect(&quad[0], 0.0, f32::INFINITY).is_some());
    }
}
