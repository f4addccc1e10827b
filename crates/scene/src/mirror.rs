//! The geometry of planar mirrors, shared by every pass that follows light by way
//! of them: apertures (coplanar touching facets of one mirror material merged into
//! one window), reflection through their planes, the chains of apertures light can
//! follow from a source, and the unfolding of a path through a chain (the method of
//! images, \[WCG87\]).
//!
//! Nothing here casts rays: visibility along the unfolded legs is the caller's.

use glam::DVec3;

use crate::polygon::{coordinate_scale, size as polygon_size, PLANARITY_TOLERANCE};
use crate::{MaterialKind, Scene};

/// One planar mirror window: one or more coplanar touching mirror surfaces of one material.
#[derive(Debug, Clone)]
pub struct Aperture {
    /// A point of the plane.
    pub point: DVec3,
    /// Unit normal of the reflecting (front) side.
    pub normal: DVec3,
    /// The window's triangles, corners in scene coordinates.
    pub triangles: Vec<[DVec3; 3]>,
    /// Every corner of its surfaces.
    pub corners: Vec<DVec3>,
    /// ρ_s per channel.
    pub reflectance: [f64; 3],
    /// Largest coordinate magnitude of its corners (the scale of its rounding error).
    pub scale: f64,
}

impl Aperture {
    /// Reflection of a point through the aperture's plane.
    #[inline]
    pub fn reflect_point(&self, p: DVec3) -> DVec3 {
        p - 2.0 * (p - self.point).dot(self.normal) * self.normal
    }

    /// Reflection of a direction through the aperture's plane.
    #[inline]
    pub fn reflect_vector(&self, v: DVec3) -> DVec3 {
        v.reflect(self.normal)
    }

    /// Whether any of `points` lies strictly on the front side of the plane.
    #[inline]
    pub fn faces_any(&self, points: &[DVec3]) -> bool {
        points.iter().any(|p| (*p - self.point).dot(self.normal) > 0.0)
    }

    /// Whether `x` (on the plane) lies inside the aperture, boundary included
    /// (within a relative 1e-9 of each triangle's area).
    #[inline]
    pub fn contains(&self, x: DVec3) -> bool {
        self.triangles.iter().any(|[a, b, c]| {
            let twice_area = (*b - *a).cross(*c - *a).dot(self.normal);
            let tolerance = -1e-9 * twice_area;
            (*b - *a).cross(x - *a).dot(self.normal) >= tolerance
                && (*c - *b).cross(x - *b).dot(self.normal) >= tolerance
                && (*a - *c).cross(x - *c).dot(self.normal) >= tolerance
        })
    }

    /// Where the segment from `origin` to `target` crosses the aperture from its front
    /// side, strictly between its ends and inside the window; `None` otherwise.
    #[inline]
    pub fn crossing(&self, origin: DVec3, target: DVec3) -> Option<DVec3> {
        let direction = target - origin;
        let denominator = direction.dot(self.normal);
        let t = (self.point - origin).dot(self.normal) / denominator;
        if denominator >= 0.0 || !(t > 0.0 && t < 1.0) {
            return None;
        }
        let x = origin + t * direction;
        self.contains(x).then_some(x)
    }
}

/// A source (a triangle and its front normal) seen through a chain of apertures:
/// its image after reflection through each, in the order light meets them.
#[derive(Debug, Clone)]
pub struct ImageChain {
    /// Aperture indices, in the order light meets them.
    pub apertures: Vec<usize>,
    /// Π ρ_s along the chain.
    pub throughput: [f64; 3],
    /// The source's corners and normal reflected through the chain.
    pub corners: [DVec3; 3],
    pub normal: DVec3,
}

/// The chains of [`Apertures::bounded_chains`].
#[derive(Debug, Clone, Default)]
pub struct BoundedChains {
    pub chains: Vec<ImageChain>,
    /// The depth they reach: the depth asked for, or less when the limit cut it.
    pub depth: u32,
    /// Chains of `depth` apertures that light could follow further: cut by the depth
    /// asked for or, when the limit lowered `depth`, by the limit.
    pub cut_at_depth: u64,
}

/// The scene's mirror apertures.
#[derive(Debug, Clone, Default)]
pub struct Apertures(pub Vec<Aperture>);

impl Apertures {
    /// Groups the scene's mirror surfaces into apertures: coplanar (normals within
    /// 1e-9, corners within the planarity tolerance), of one material, and touching
    /// (sharing a corner within that tolerance). Candidates come from a grid of the
    /// largest tolerance over the mirrors' corners, so the work grows with the number
    /// of corners, not with its square.
    pub fn from_scene(scene: &Scene) -> Apertures {
        let mirrors: Vec<usize> = (0..scene.surfaces.len())
            .filter(|&s| scene.material_of(&scene.surfaces[s]).kind == MaterialKind::Mirror)
            .collect();
        // Each mirror's size (a joined mirror can have many corners).
        let sizes: Vec<f64> = mirrors.iter().map(|&s| polygon_size(&scene.surfaces[s].corners)).collect();
        let cell = PLANARITY_TOLERANCE * sizes.iter().copied().fold(0.0, f64::max);
        let key = |p: DVec3| -> [i64; 3] {
            if cell > 0.0 {
                (p / cell).floor().as_i64vec3().to_array()
            } else {
                [0; 3]
            }
        };
        let mut grid: std::collections::HashMap<[i64; 3], Vec<u32>> = std::collections::HashMap::new();
        for (i, &s) in mirrors.iter().enumerate() {
            for c in &scene.surfaces[s].corners {
                let slot = grid.entry(key(*c)).or_default();
                if slot.last() != Some(&(i as u32)) {
                    slot.push(i as u32);
                }
            }
        }
        // Union-find over mirror surfaces.
        let mut parent: Vec<usize> = (0..mirrors.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut candidates: Vec<usize> = Vec::new();
        for i in 0..mirrors.len() {
            candidates.clear();
            for c in &scene.surfaces[mirrors[i]].corners {
                let [x, y, z] = key(*c);
                for d in 0..27i64 {
                    if let Some(slot) = grid.get(&[x + d % 3 - 1, y + (d / 3) % 3 - 1, z + d / 9 - 1]) {
                        candidates.extend(slot.iter().map(|&j| j as usize).filter(|&j| j > i));
                    }
                }
            }
            candidates.sort_unstable();
            candidates.dedup();
            for &j in &candidates {
                let (a, b) = (&scene.surfaces[mirrors[i]], &scene.surfaces[mirrors[j]]);
                let tolerance = PLANARITY_TOLERANCE * sizes[i].max(sizes[j]);
                let coplanar = a.normal.dot(b.normal) > 1.0 - 1e-9
                    && b.corners.iter().all(|c| (*c - a.corners[0]).dot(a.normal).abs() <= tolerance);
                let touching = a.corners.iter().any(|p| b.corners.iter().any(|q| p.distance(*q) <= tolerance));
                if coplanar && touching && a.material == b.material {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    parent[ri] = rj;
                }
            }
        }
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        let mut group_of_root: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
        for (i, &s) in mirrors.iter().enumerate() {
            let r = root(&mut parent, i);
            let g = *group_of_root.entry(r).or_insert_with(|| {
                groups.push((r, Vec::new()));
                groups.len() - 1
            });
            groups[g].1.push(s);
        }
        Apertures(
            groups
                .into_iter()
                .map(|(_, surfaces)| {
                    let first = &scene.surfaces[surfaces[0]];
                    let corners: Vec<DVec3> =
                        surfaces.iter().flat_map(|&s| scene.surfaces[s].corners.clone()).collect();
                    let triangles = surfaces
                        .iter()
                        .flat_map(|&s| {
                            let surface = &scene.surfaces[s];
                            surface.triangles.iter().map(|t| t.map(|i| surface.corners[i])).collect::<Vec<_>>()
                        })
                        .collect();
                    Aperture {
                        point: first.corners[0],
                        normal: first.normal,
                        triangles,
                        scale: coordinate_scale(&corners),
                        corners,
                        reflectance: scene.material_of(first).reflectance,
                    }
                })
                .collect(),
        )
    }

    /// Every chain of apertures that light from the source triangle `corners` (front
    /// normal `normal`) can follow, up to `max_depth` reflections: each (virtual)
    /// source must face the next aperture and the aperture it, and each aperture must
    /// lie in front of the one before. Depth first, in aperture order.
    pub fn chains(&self, corners: [DVec3; 3], normal: DVec3, max_depth: u32) -> Vec<ImageChain> {
        self.walk_chains(corners, normal, max_depth, usize::MAX, false).map(|(chains, _)| chains).unwrap_or_default()
    }

    /// [`Apertures::chains`] bounded by `limit` chains: the deepest complete depth
    /// whose chains number at most `limit` (shallow chains carry the most light, so
    /// depth is what gives way). The work is bounded by `max_depth × limit` whatever
    /// the number of apertures.
    pub fn bounded_chains(&self, corners: [DVec3; 3], normal: DVec3, max_depth: u32, limit: usize) -> BoundedChains {
        for depth in (0..=max_depth).rev() {
            if let Some((chains, cut)) = self.walk_chains(corners, normal, depth, limit, true) {
                return BoundedChains { chains, depth, cut_at_depth: cut };
            }
        }
        BoundedChains { chains: Vec::new(), depth: 0, cut_at_depth: 0 }
    }

    /// The chains of [`Apertures::chains`] to `max_depth`, or `None` past `limit` of
    /// them; with `count_cut`, also how many chains of `max_depth` apertures light
    /// could follow further (those the depth cap cuts).
    fn walk_chains(
        &self,
        corners: [DVec3; 3],
        normal: DVec3,
        max_depth: u32,
        limit: usize,
        count_cut: bool,
    ) -> Option<(Vec<ImageChain>, u64)> {
        let mut chains = Vec::new();
        let mut cut = 0;
        let start = ImageChain { apertures: Vec::new(), throughput: [1.0; 3], corners, normal };
        let mut stack = vec![start];
        while let Some(chain) = stack.pop() {
            let at_cap = chain.apertures.len() as u32 >= max_depth;
            if at_cap && !count_cut {
                continue;
            }
            for (i, a) in self.0.iter().enumerate() {
                if !self.extends(&chain, i) {
                    continue;
                }
                if at_cap {
                    cut += 1;
                    break;
                }
                let next = ImageChain {
                    apertures: chain.apertures.iter().copied().chain([i]).collect(),
                    throughput: [0, 1, 2].map(|c| chain.throughput[c] * a.reflectance[c]),
                    corners: chain.corners.map(|p| a.reflect_point(p)),
                    normal: a.reflect_vector(chain.normal),
                };
                if chains.len() >= limit {
                    return None;
                }
                chains.push(next.clone());
                stack.push(next);
            }
        }
        Some((chains, cut))
    }

    /// Whether light that has followed `chain` can go on to aperture `i`: not the
    /// aperture it just left, the (virtual) source facing it and it the source, and it
    /// in front of the last aperture.
    fn extends(&self, chain: &ImageChain, i: usize) -> bool {
        let a = &self.0[i];
        if chain.apertures.last() == Some(&i) {
            return false;
        }
        let source_faces = a.corners.iter().any(|c| (*c - chain.corners[0]).dot(chain.normal) > 0.0);
        if !source_faces || !a.faces_any(&chain.corners) {
            return false;
        }
        chain.apertures.last().is_none_or(|&last| self.0[last].faces_any(&a.corners))
    }

    /// A point reflected through every aperture of `chain`, in order: its virtual image.
    #[inline]
    pub fn image_of(&self, chain: &[usize], p: DVec3) -> DVec3 {
        chain.iter().fold(p, |p, &a| self.0[a].reflect_point(p))
    }

    /// Unfolds the path from `receiver` to `virtual_point` (a point's image through
    /// `chain`): from the receiver towards the image, the segment must cross the
    /// chain's last aperture inside its window; from there towards the image reflected
    /// back through that aperture, the one before; and so on to the real point.
    /// Pushes each crossing (aperture, point), last aperture first, onto `crossings`
    /// and returns whether every crossing exists; on `false` what was pushed is left.
    #[inline]
    pub fn unfold(
        &self,
        chain: &[usize],
        receiver: DVec3,
        virtual_point: DVec3,
        crossings: &mut Vec<(usize, DVec3)>,
    ) -> bool {
        let (mut origin, mut target) = (receiver, virtual_point);
        for &ai in chain.iter().rev() {
            let a = &self.0[ai];
            let Some(x) = a.crossing(origin, target) else { return false };
            crossings.push((ai, x));
            origin = x;
            target = a.reflect_point(target);
        }
        true
    }
}
