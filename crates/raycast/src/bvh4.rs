//! The second pure-Rust backend (`--backend bvh4`): the binary tree `obvhs` builds
//! (PLOC, spatial pre-splits, reinsertion, leaves collapsed by their SAH cost),
//! collapsed into a 4-wide tree whose nodes hold their four children's boxes in f32,
//! a coordinate at a time, and traversed with one 4-wide SIMD slab test per node
//! (the `wide` crate) and the watertight triangle test (`Watertight::intersect`).
//!
//! Why beside `--backend obvhs`: `obvhs`'s CPU traversal reads the 8-wide
//! *compressed* nodes of Ylitie et al., made for GPUs, and decodes each child's
//! 8-bit bounds to f32 at every visit (its own comments name that decoding the most
//! expensive part of its node test). The same tree, uncompressed and 4 wide, is the
//! layout Embree uses on SSE. The box test is the robust one of pbrt-v4 (Ize,
//! "Robust BVH Ray Traversal", JCGT 2013): the far distance is widened by 1 + 2γ₃,
//! so that a box is never missed through rounding. Private: nothing outside this
//! crate sees the tree.

use espelho_scene::Mesh;
use glam::Vec3;
use glam_obvhs::Vec3A;
use obvhs::bvh2::Bvh2;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use wide::f32x4;

use crate::caster::{Hit, Ray};
use crate::per_ray::SingleRay;
use crate::watertight::{Triangles4, Watertight};

/// 1 + 2γ₃ (pbrt-v4's `gamma(3)`, γₙ = nε/(1 − nε) with ε half a unit in the last
/// place): the factor that makes the slab test conservative (Ize 2013).
const ROBUST: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// One node: its four children's boxes and what each child is. A slot with no
/// child has an empty box (lower bound +∞, upper −∞), which no ray meets.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Node {
    /// `bounds[2a]` are the four children's lower bounds along axis `a`,
    /// `bounds[2a + 1]` their upper bounds.
    bounds: [[f32; 4]; 6],
    /// An inner child's node index, or a leaf child's first group of four triangles.
    child: [u32; 4],
    /// A leaf child's number of triangles; 0 for an inner child.
    count: [u32; 4],
}

const EMPTY: Node = Node {
    bounds: [
        [f32::INFINITY; 4],
        [f32::NEG_INFINITY; 4],
        [f32::INFINITY; 4],
        [f32::NEG_INFINITY; 4],
        [f32::INFINITY; 4],
        [f32::NEG_INFINITY; 4],
    ],
    child: [0; 4],
    count: [0; 4],
};

/// The 4-wide tree over the mesh's elements.
pub(crate) struct Bvh4Caster {
    nodes: Vec<Node>,
    /// Leaves' triangles in groups of four, in leaf order (a leaf's last group
    /// padded with degenerate triangles); a triangle cut by a pre-split is in every
    /// leaf it overlaps.
    triangles: Vec<Triangles4>,
    /// Each lane of `triangles`' element index in `Mesh::elements`.
    elements: Vec<[u32; 4]>,
    /// Levels of nodes from the root to the deepest leaf.
    depth: usize,
}

impl std::fmt::Debug for Bvh4Caster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bvh4Caster")
            .field("nodes", &self.nodes.len())
            .field("triangle_groups", &self.triangles.len())
            .field("depth", &self.depth)
            .finish_non_exhaustive()
    }
}

impl Bvh4Caster {
    /// Builds `obvhs`'s binary tree over every element (single-threaded, so the
    /// same every time) and collapses it four wide. Precondition: the mesh has at
    /// least one element.
    pub(crate) fn new(mesh: &Mesh) -> Bvh4Caster {
        let corners: Vec<[Vec3; 3]> = mesh.elements.iter().map(|e| mesh.corners(e).map(|p| p.as_vec3())).collect();
        let v = |p: Vec3| Vec3A::new(p.x, p.y, p.z);
        let triangles: Vec<Triangle> =
            corners.iter().map(|[a, b, c]| Triangle { v0: v(*a), v1: v(*b), v2: v(*c) }).collect();
        // The preset `--backend obvhs` uses (pre-splits, full reinsertion), with
        // leaves of at most four triangles.
        let params = BvhBuildParams { max_prims_per_leaf: 4, ..BvhBuildParams::very_slow_build() };
        let bvh2 = obvhs::bvh2::builder::build_bvh2_from_tris(&triangles, params, &mut std::time::Duration::default());
        collapse(&bvh2, &corners)
    }
}

/// Collapses a binary tree four wide: each node takes its binary node's two
/// children and opens the inner child of largest surface area until it has four.
fn collapse(bvh2: &Bvh2, corners: &[[Vec3; 3]]) -> Bvh4Caster {
    let mut tree = Bvh4Caster { nodes: vec![EMPTY], triangles: Vec::new(), elements: Vec::new(), depth: 0 };
    let root = &bvh2.nodes[0];
    // (binary node whose children fill a wide node, that wide node, its depth)
    let mut work: Vec<(usize, usize, usize)> = Vec::new();
    let mut depth = 1;
    if root.prim_count > 0 {
        // One leaf: the root's one child.
        fill_slot(&mut tree, bvh2, corners, 0, 0, 0, &mut work, 1);
    } else {
        work.push((0, 0, 1));
    }
    while let Some((binary, wide, level)) = work.pop() {
        depth = depth.max(level);
        let first = bvh2.nodes[binary].first_index as usize;
        let mut children = vec![first, first + 1];
        while children.len() < 4 {
            let widest = children
                .iter()
                .enumerate()
                .filter(|&(_, &c)| bvh2.nodes[c].prim_count == 0)
                .max_by(|a, b| bvh2.nodes[*a.1].aabb.half_area().total_cmp(&bvh2.nodes[*b.1].aabb.half_area()));
            let Some((at, &open)) = widest else { break };
            let grandchild = bvh2.nodes[open].first_index as usize;
            children.splice(at..=at, [grandchild, grandchild + 1]);
        }
        for (slot, &child) in children.iter().enumerate() {
            fill_slot(&mut tree, bvh2, corners, child, wide, slot, &mut work, level + 1);
        }
    }
    tree.depth = depth;
    tree
}

/// Puts binary node `child` in slot `slot` of wide node `wide`: a leaf's triangles
/// are copied out in order, an inner node gets a wide node of its own (filled later).
#[allow(clippy::too_many_arguments)]
fn fill_slot(
    tree: &mut Bvh4Caster,
    bvh2: &Bvh2,
    corners: &[[Vec3; 3]],
    child: usize,
    wide: usize,
    slot: usize,
    work: &mut Vec<(usize, usize, usize)>,
    level: usize,
) {
    let node = &bvh2.nodes[child];
    let (lo, hi) = (node.aabb.min, node.aabb.max);
    for axis in 0..3 {
        tree.nodes[wide].bounds[2 * axis][slot] = lo[axis];
        tree.nodes[wide].bounds[2 * axis + 1][slot] = hi[axis];
    }
    if node.prim_count > 0 {
        let start = tree.triangles.len();
        let first = node.first_index as usize;
        for group in bvh2.primitive_indices[first..first + node.prim_count as usize].chunks(4) {
            let (mut triangles, mut elements) = (Triangles4::EMPTY, [0; 4]);
            for (lane, &element) in group.iter().enumerate() {
                triangles.set(lane, &corners[element as usize]);
                elements[lane] = element;
            }
            tree.triangles.push(triangles);
            tree.elements.push(elements);
        }
        tree.nodes[wide].child[slot] = start as u32;
        tree.nodes[wide].count[slot] = node.prim_count;
    } else {
        let index = tree.nodes.len();
        tree.nodes.push(EMPTY);
        tree.nodes[wide].child[slot] = index as u32;
        work.push((child, index, level));
    }
}

/// The traversal stacks, kept from ray to ray of a batch.
#[derive(Debug, Default)]
pub(crate) struct Stacks {
    /// Nodes still to visit (occlusion).
    nodes: Vec<u32>,
    /// Nodes still to visit and the distance at which the ray enters each (closest hit).
    ordered: Vec<(u32, f32)>,
}

/// What the slab test precomputes per ray: the origin and inverse direction in
/// every lane, and for each axis which of a node's bound rows is the near one.
struct BoxRay {
    /// The origin the near distances are taken from, and the one the far
    /// distances are taken from: the ray's own, except along an axis the ray does
    /// not move along (below).
    origin_near: [f32x4; 3],
    origin_far: [f32x4; 3],
    inverse: [f32x4; 3],
    /// `near[a]` indexes `Node::bounds`: the lower bounds if the ray goes up axis
    /// `a`, the upper ones if it goes down. The far row is `near[a] ^ 1`.
    near: [usize; 3],
    t_min: f32x4,
}

impl BoxRay {
    fn new(ray: &Ray) -> BoxRay {
        let mut b = BoxRay {
            origin_near: [f32x4::ZERO; 3],
            origin_far: [f32x4::ZERO; 3],
            inverse: [f32x4::ZERO; 3],
            near: [0; 3],
            t_min: f32x4::splat(ray.t_min),
        };
        for axis in 0..3 {
            let (o, d) = (ray.origin[axis], ray.direction[axis]);
            let mut inverse = 1.0 / d;
            let (mut near, mut far) = (o, o);
            if !inverse.is_finite() {
                // Along an axis the ray does not move along, its slab interval is
                // everything if it lies between the bounds and nothing otherwise.
                // The inverse is the largest finite value of the component's sign
                // (0 × ∞ would be NaN), and the origin is moved a little outwards
                // for each side (past one f32 step of it), so that a ray lying on a
                // box's face is not cut to t = 0 by a product 0 × MAX: it enters
                // the boxes it touches, as the triangle test may hit their faces.
                inverse = f32::MAX.copysign(d);
                let step = inverse.signum() * (o.abs() + 1.0) * f32::EPSILON * 4.0;
                (near, far) = (o + step, o - step);
            }
            b.inverse[axis] = f32x4::splat(inverse);
            b.origin_near[axis] = f32x4::splat(near);
            b.origin_far[axis] = f32x4::splat(far);
            b.near[axis] = 2 * axis + usize::from(inverse < 0.0);
        }
        b
    }

    /// Which of `node`'s children the ray meets within `[t_min, t_max]` (bit i for
    /// child i) and the distance at which it enters each.
    #[inline(always)]
    fn hit(&self, node: &Node, t_max: f32) -> (u32, f32x4) {
        let slab = |axis: usize| {
            let row = |r: usize| f32x4::from_array(node.bounds[r]);
            let near = (row(self.near[axis]) - self.origin_near[axis]) * self.inverse[axis];
            let far = (row(self.near[axis] ^ 1) - self.origin_far[axis]) * self.inverse[axis];
            (near, far)
        };
        let (nx, fx) = slab(0);
        let (ny, fy) = slab(1);
        let (nz, fz) = slab(2);
        let t_near = nx.fast_max(ny).fast_max(nz.fast_max(self.t_min));
        let t_far = (fx.fast_min(fy).fast_min(fz) * f32x4::splat(ROBUST)).fast_min(f32x4::splat(t_max * ROBUST));
        (t_near.simd_le(t_far).to_bitmask(), t_near)
    }
}

impl SingleRay for Bvh4Caster {
    const NAME: &'static str = "bvh4";
    type Scratch = Stacks;

    fn memory_bytes(&self) -> u64 {
        (std::mem::size_of_val(self.nodes.as_slice())
            + std::mem::size_of_val(self.triangles.as_slice())
            + std::mem::size_of_val(self.elements.as_slice())) as u64
    }

    #[inline]
    fn closest(&self, ray: &Ray, stacks: &mut Stacks) -> Option<Hit> {
        let boxes = BoxRay::new(ray);
        let triangles = Watertight::new(ray);
        let mut best: Option<Hit> = None;
        let mut t_max = ray.t_max;
        let stack = &mut stacks.ordered;
        stack.clear();
        let mut node = 0;
        'nodes: loop {
            let n = &self.nodes[node as usize];
            let (mut mask, t_near) = boxes.hit(n, t_max);
            let t_near = t_near.to_array();
            let mut inner = [(0u32, 0.0f32); 4];
            let mut k = 0;
            while mask != 0 {
                let slot = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let count = n.count[slot] as usize;
                if count == 0 {
                    inner[k] = (n.child[slot], t_near[slot]);
                    k += 1;
                    continue;
                }
                for (group, left) in (n.child[slot] as usize..).zip((0..count).step_by(4)) {
                    let lanes = (1u32 << (count - left).min(4)) - 1;
                    let hits = triangles.intersect4(&self.triangles[group], lanes, ray.t_min, t_max);
                    let mut mask = hits.mask;
                    while mask != 0 {
                        let lane = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let t = hits.t[lane];
                        if best.is_none_or(|b| t < b.t) {
                            let element = self.elements[group][lane];
                            best = Some(Hit { t, element, u: hits.u[lane], v: hits.v[lane] });
                            t_max = t;
                        }
                    }
                }
            }
            // Nearest child next, the others pushed farthest first.
            let inner = &mut inner[..k];
            inner.sort_unstable_by(|a, b| b.1.total_cmp(&a.1));
            if let Some((&(next, _), rest)) = inner.split_last() {
                stack.extend_from_slice(rest);
                node = next;
                continue;
            }
            // A popped node nearer than the hit found since it was pushed.
            while let Some((next, t)) = stack.pop() {
                if t <= t_max * ROBUST {
                    node = next;
                    continue 'nodes;
                }
            }
            return best;
        }
    }

    #[inline]
    fn any(&self, ray: &Ray, stacks: &mut Stacks) -> bool {
        let boxes = BoxRay::new(ray);
        let triangles = Watertight::new(ray);
        let stack = &mut stacks.nodes;
        stack.clear();
        let mut node = 0;
        loop {
            let n = &self.nodes[node as usize];
            let (mut mask, _) = boxes.hit(n, ray.t_max);
            while mask != 0 {
                let slot = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let count = n.count[slot] as usize;
                if count == 0 {
                    stack.push(n.child[slot]);
                    continue;
                }
                for (group, left) in (n.child[slot] as usize..).zip((0..count).step_by(4)) {
                    let lanes = (1u32 << (count - left).min(4)) - 1;
                    if triangles.intersect4(&self.triangles[group], lanes, ray.t_min, ray.t_max).mask != 0 {
                        return true;
                    }
                }
            }
            match stack.pop() {
                Some(next) => node = next,
                None => return false,
            }
        }
    }
}
