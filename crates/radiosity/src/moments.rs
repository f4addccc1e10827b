//! A patch's triangles in a tree, summed by their moments where they lie far from the
//! receiver ([`crate::form_factor::Shooter::shot_from`]; docs/method.md, "Patch
//! factors").
//!
//! A weighted patch sends Σ wᵢ F(dA → Tᵢ) over its triangles: on a planar patch the
//! corrections wᵢ = ΔBᵢ − mean of its exact uniform factor, on a curved one the whole
//! sum, wᵢ = 1 for the uniform factor and wᵢ = ΔBᵢ per channel (a uniform curved
//! patch: wᵢ = 1 alone). Summed triangle by triangle it costs a form per triangle, up
//! to 256 of them, at every receiver and shot. Here a node of a binary tree over the
//! triangles is taken as one where it lies far from the receiver against its extent,
//! by its moments about its centre c: the first three terms of the Taylor series of
//! the differential kernel K(u, n) = (u·n_R)(−u·n) / (π |u|⁴), u = y − x, in y about
//! c, integrated over each triangle (δ = y − c, t = c − x):
//!
//! ```text
//! Σ wᵢ ∫_{Tᵢ} K dA ≈ K(t, N) + Σ wᵢ ∫ δ·∇K(t, nᵢ) dA + ½ Σ wᵢ ∫ δᵀ ∇∇K(t, nᵢ) δ dA,
//! N = Σ wᵢ Aᵢ nᵢ,   P = Σ wᵢ Aᵢ nᵢ (cᵢ − c)ᵀ,   Mⱼ = Σ wᵢ nᵢⱼ ∫_{Tᵢ} δ δᵀ dA,
//! dipole     = [−tᵀ P n_R − tr(P) (t·n_R)] / (π|t|⁴) + 4 (t·n_R) (tᵀ P t) / (π|t|⁶),
//! quadrupole = [−R·n_R + 4 (n_R·T t + (t·n_R) R·t) / |t|²
//!               + (t·n_R) (2 tr T − 12 tᵀ T t / |t|²) / |t|²] / (π|t|⁴),
//! T = Σⱼ tⱼ Mⱼ,   R = Σⱼ (row j of Mⱼ),
//! ```
//!
//! K being linear in the emitter's normal n, each term is linear in moments of the
//! weights that the tree sums once per shot; ∫_{Tᵢ} δ δᵀ dA = Aᵢ [(cᵢ − c)(cᵢ − c)ᵀ +
//! (1/12) Σ_k (pₖ − cᵢ)(pₖ − cᵢ)ᵀ] over its corners pₖ. This is the expansion of
//! Barnes and Hut's tree codes to the quadrupole (weights need not be of one sign; a
//! planar patch's corrections sum to zero). What it leaves is of third order in the
//! node's diameter over its distance: a node is taken as one only within
//! [`crate::form_factor::MOMENT_NODE_RATIO`], wholly above the receiver's horizon and
//! with every triangle facing the receiver. A node wholly below the horizon, or with
//! every triangle facing away, sends nothing, as each of its triangles would; other
//! nodes open down to leaves, whose triangles take [`Triangle::form_factor_within`] as
//! they did without the tree.

use std::f64::consts::PI;

use glam::{DMat3, DVec3};

use crate::form_factor::Triangle;

/// The weights a tree sums at once: the uniform factor and three channels.
pub(crate) const WEIGHTS: usize = 4;

/// Most triangles in a leaf of the tree; a leaf's are taken one by one.
const LEAF_TRIANGLES: usize = 4;

/// A binary tree over a patch's triangles, each node with the moments of their
/// weights about its centre.
///
/// The walk at every receiver reads only the nodes' bounds, so those are kept apart
/// from the moments (about 1.3 kB a node, read only where a node is taken as one),
/// and the triangles and weights are copied in leaf order: a tree of 256 triangles
/// walks 10 kB of bounds instead of 180 kB of nodes.
#[derive(Debug, Clone)]
pub(crate) struct MomentTree {
    nodes: Vec<Node>,
    /// Each node's moments, by node index.
    moments: Vec<Moments>,
    /// The triangles, leaf after leaf.
    triangles: Vec<Triangle>,
    /// Each triangle's weights, in the order of `triangles`.
    weights: Vec<[f64; WEIGHTS]>,
    /// Which weights are not zero on every triangle: the moments of the others are
    /// zero, and are left so without summing (a bucket tree weighs by area alone).
    live: [bool; WEIGHTS],
    /// A node is taken by its moments when its diameter is less than this fraction of
    /// its distance.
    node_ratio: f64,
    /// The ratio a leaf's triangles are taken at ([`Triangle::form_factor_within`]).
    leaf_ratio: f64,
}

/// A node's bounds: what the walk tests at every receiver.
#[derive(Debug, Clone)]
struct Node {
    /// The area-weighted centroid of the node's triangles.
    centre: DVec3,
    /// The radius of a sphere about `centre` holding every corner of them.
    radius: f64,
    /// A cone holding their normals: its unit axis and the cosine and sine of its
    /// half-angle (cosine −1 when the normals span more than a half-space).
    axis: DVec3,
    cone_cos: f64,
    cone_sin: f64,
    /// A leaf: its triangles' range in the tree's `triangles`. Otherwise: its two children.
    children: Children,
}

/// A node's moments about its centre, per weight.
#[derive(Debug, Clone)]
struct Moments {
    /// N = Σ wᵢ Aᵢ nᵢ and P = Σ wᵢ Aᵢ nᵢ (cᵢ − centre)ᵀ.
    first: [DVec3; WEIGHTS],
    second: [DMat3; WEIGHTS],
    /// The quadrupole: Mⱼ = Σ wᵢ nᵢⱼ ∫_{Tᵢ} (y − centre)(y − centre)ᵀ dA for each
    /// axis j (symmetric), and R = Σⱼ (row j of Mⱼ).
    third: [[DMat3; 3]; WEIGHTS],
    third_rows: [DVec3; WEIGHTS],
}

#[derive(Debug, Clone, Copy)]
enum Children {
    Leaf(u32, u32),
    Inner(u32, u32),
}

impl MomentTree {
    /// The tree of `triangles` with triangle i weighted `weights[i]`, taking nodes by
    /// their moments within `node_ratio` and leaves' triangles at `leaf_ratio`.
    /// Precondition: one set of weights per triangle, at least one triangle.
    pub(crate) fn new(
        triangles: &[Triangle],
        weights: Vec<[f64; WEIGHTS]>,
        node_ratio: f64,
        leaf_ratio: f64,
    ) -> MomentTree {
        MomentTree::with_order(triangles, weights, node_ratio, leaf_ratio).0
    }

    /// [`MomentTree::new`], and the leaf order: the index in `triangles` of each of
    /// the tree's triangles.
    fn with_order(
        triangles: &[Triangle],
        weights: Vec<[f64; WEIGHTS]>,
        node_ratio: f64,
        leaf_ratio: f64,
    ) -> (MomentTree, Vec<u32>) {
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let capacity = 2 * triangles.len().div_ceil(LEAF_TRIANGLES);
        let live = std::array::from_fn(|w| weights.iter().any(|x| x[w] != 0.0));
        let mut tree = MomentTree {
            nodes: Vec::with_capacity(capacity),
            moments: Vec::with_capacity(capacity),
            triangles: Vec::new(),
            weights,
            live,
            node_ratio,
            leaf_ratio,
        };
        let count = order.len();
        tree.build(triangles, &mut order, 0, count);
        tree.triangles = order.iter().map(|&i| triangles[i as usize]).collect();
        tree.weights = order.iter().map(|&i| tree.weights[i as usize]).collect();
        (tree, order)
    }

    /// Builds the node over `order[start..end]` (split at the median centroid along the
    /// longest side of their box, ties by index) and returns its index.
    fn build(&mut self, triangles: &[Triangle], order: &mut [u32], start: usize, end: usize) -> u32 {
        let index = self.nodes.len() as u32;
        let slice = &order[start..end];
        let area: f64 = slice.iter().map(|&i| triangles[i as usize].area).sum();
        let centre = if area > 0.0 {
            slice.iter().map(|&i| triangles[i as usize].centroid * triangles[i as usize].area).sum::<DVec3>() / area
        } else {
            slice.iter().map(|&i| triangles[i as usize].centroid).sum::<DVec3>() / slice.len() as f64
        };
        let radius =
            slice.iter().flat_map(|&i| triangles[i as usize].corners).map(|c| c.distance(centre)).fold(0.0, f64::max);
        let summed: DVec3 = slice.iter().map(|&i| triangles[i as usize].normal * triangles[i as usize].area).sum();
        let one_normal = triangles[slice[0] as usize].normal;
        let (axis, cone_cos) = if slice.iter().all(|&i| triangles[i as usize].normal == one_normal) {
            // One normal, as on a planar patch: exactly, not to the rounding of a sum.
            (one_normal, 1.0)
        } else {
            let axis = summed.normalize_or_zero();
            let cone_cos = if axis == DVec3::ZERO {
                -1.0
            } else {
                slice.iter().map(|&i| triangles[i as usize].normal.dot(axis)).fold(1.0, f64::min)
            };
            (axis, cone_cos)
        };
        let cone_sin = (1.0 - cone_cos * cone_cos).max(0.0).sqrt();
        let (mut first, mut second) = ([DVec3::ZERO; WEIGHTS], [DMat3::ZERO; WEIGHTS]);
        let mut third = [[DMat3::ZERO; 3]; WEIGHTS];
        for &i in slice {
            let t = &triangles[i as usize];
            let offset = t.centroid - centre;
            let outer = DMat3::from_cols(t.normal * offset.x, t.normal * offset.y, t.normal * offset.z);
            // ∫_T (y − centre)(y − centre)ᵀ dA / A: the centroid's offset squared and the
            // triangle's own spread, (1/12) Σ (corner − centroid)(corner − centroid)ᵀ.
            let mut spread = DMat3::from_cols(offset * offset.x, offset * offset.y, offset * offset.z);
            for corner in t.corners {
                let d = corner - t.centroid;
                spread += DMat3::from_cols(d * d.x, d * d.y, d * d.z) * (1.0 / 12.0);
            }
            // A weight of zero adds +0 or -0 to a sum that starts at +0: it stays +0.
            for w in (0..WEIGHTS).filter(|&w| self.live[w]) {
                let m = self.weights[i as usize][w] * t.area;
                first[w] += m * t.normal;
                second[w] += outer * m;
                for (axis, n) in third[w].iter_mut().zip(t.normal.to_array()) {
                    *axis += spread * (m * n);
                }
            }
        }
        let third_rows = third.map(|m| {
            DVec3::new(m[0].x_axis.x, m[0].y_axis.x, m[0].z_axis.x)
                + DVec3::new(m[1].x_axis.y, m[1].y_axis.y, m[1].z_axis.y)
                + DVec3::new(m[2].x_axis.z, m[2].y_axis.z, m[2].z_axis.z)
        });
        self.nodes.push(Node {
            centre,
            radius,
            axis,
            cone_cos,
            cone_sin,
            children: Children::Leaf(start as u32, end as u32),
        });
        self.moments.push(Moments { first, second, third, third_rows });
        if end - start > LEAF_TRIANGLES {
            let (lo, hi) = slice.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
                let c = triangles[i as usize].centroid;
                (lo.min(c), hi.max(c))
            });
            let extent = hi - lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let middle = (end - start) / 2;
            order[start..end].select_nth_unstable_by(middle, |&a, &b| {
                let (ka, kb) = (triangles[a as usize].centroid[axis], triangles[b as usize].centroid[axis]);
                ka.total_cmp(&kb).then(a.cmp(&b))
            });
            let left = self.build(triangles, order, start, start + middle);
            let right = self.build(triangles, order, start + middle, end);
            self.nodes[index as usize].children = Children::Inner(left, right);
        }
        index
    }

    /// Cuts the tree into at most [`MAX_NODES`] buckets ([`BucketTree`]): each tree node
    /// wholly in one gets its number in `node_bucket` (else [`MIXED`]), each triangle
    /// in leaf order its number in `leaf_bucket`. Returns how many.
    fn cut_into_buckets(&self, node_bucket: &mut [u8], leaf_bucket: &mut [u8]) -> usize {
        /// A bucket while cutting: a whole subtree, or a run of a split leaf's triangles.
        #[derive(Clone, Copy)]
        enum Part {
            Node(u32),
            Run(u32, u32),
        }
        let mut area = vec![0.0; self.nodes.len()];
        self.node_areas(0, &mut area);
        let run_area = |start: u32, end: u32| self.triangles[start as usize..end as usize].iter().map(|t| t.area).sum();
        let part_area = |part: Part| match part {
            Part::Node(i) => area[i as usize],
            Part::Run(start, end) => run_area(start, end),
        };
        // A part's two halves: a tree node's children, a leaf's or a run's triangles
        // halved in leaf order.
        let split = |part: Part| -> Option<[Part; 2]> {
            let halves = |start: u32, end: u32| {
                let middle = start + (end - start) / 2;
                [Part::Run(start, middle), Part::Run(middle, end)]
            };
            match part {
                Part::Node(i) => match self.nodes[i as usize].children {
                    Children::Inner(left, right) => Some([Part::Node(left), Part::Node(right)]),
                    Children::Leaf(start, end) => (end - start > 1).then(|| halves(start, end)),
                },
                Part::Run(start, end) => (end - start > 1).then(|| halves(start, end)),
            }
        };
        let mut parts = vec![Part::Node(0)];
        while parts.len() < MAX_NODES {
            // The part of most area that splits (the first such on ties).
            let best = (parts.iter().enumerate())
                .filter_map(|(k, &part)| split(part).map(|halves| (k, part_area(part), halves)))
                .fold(None, |best: Option<(usize, f64, [Part; 2])>, c| match best {
                    Some(b) if b.1 >= c.1 => Some(b),
                    _ => Some(c),
                });
            let Some((k, _, halves)) = best else { break };
            parts.splice(k..=k, halves);
        }
        for (bucket, &part) in parts.iter().enumerate() {
            match part {
                Part::Run(start, end) => leaf_bucket[start as usize..end as usize].fill(bucket as u8),
                Part::Node(i) => self.mark_bucket(i, bucket as u8, node_bucket, leaf_bucket),
            }
        }
        parts.len()
    }

    /// Each node's area into `area` (indexed by node) for the subtree at `index`;
    /// returns the subtree's.
    fn node_areas(&self, index: u32, area: &mut [f64]) -> f64 {
        let total = match self.nodes[index as usize].children {
            Children::Leaf(start, end) => self.triangles[start as usize..end as usize].iter().map(|t| t.area).sum(),
            Children::Inner(left, right) => self.node_areas(left, area) + self.node_areas(right, area),
        };
        area[index as usize] = total;
        total
    }

    /// Puts the whole subtree at `index` in `bucket`.
    fn mark_bucket(&self, index: u32, bucket: u8, node_bucket: &mut [u8], leaf_bucket: &mut [u8]) {
        node_bucket[index as usize] = bucket;
        match self.nodes[index as usize].children {
            Children::Leaf(start, end) => leaf_bucket[start as usize..end as usize].fill(bucket),
            Children::Inner(left, right) => {
                self.mark_bucket(left, bucket, node_bucket, leaf_bucket);
                self.mark_bucket(right, bucket, node_bucket, leaf_bucket);
            }
        }
    }

    /// Σ wᵢ F(dA → Tᵢ) per weight from a differential area at `point` with unit `normal`.
    pub(crate) fn sum(&self, point: DVec3, normal: DVec3) -> [f64; WEIGHTS] {
        let mut sum = [0.0; WEIGHTS];
        self.walk(
            point,
            normal,
            |_| true,
            |index, to, height, r2, sum: &mut [f64; WEIGHTS]| self.moments[index].add(to, height, r2, normal, sum),
            |range, sum: &mut [f64; WEIGHTS]| {
                for (t, w) in self.triangles[range.clone()].iter().zip(&self.weights[range]) {
                    let g = t.form_factor_within(point, normal, self.leaf_ratio);
                    for k in 0..WEIGHTS {
                        sum[k] += w[k] * g;
                    }
                }
            },
            &mut sum,
        );
        sum
    }

    /// The walk of [`MomentTree::sum`] from `point` with unit `normal`: a node wholly
    /// below the horizon or facing away is skipped; one far enough, wholly above the
    /// horizon, facing the receiver and that `may_take` lets be taken as one is given
    /// to `take` (its index, its centre less the point, that offset's height over the
    /// tangent plane and its squared length); the rest open to leaves, whose ranges of
    /// the tree's triangles go to `leaf`. Both add into `out`.
    #[inline]
    fn walk<T>(
        &self,
        point: DVec3,
        normal: DVec3,
        may_take: impl Fn(usize) -> bool,
        take: impl Fn(usize, DVec3, f64, f64, &mut T),
        leaf: impl Fn(std::ops::Range<usize>, &mut T),
        out: &mut T,
    ) {
        // Depth is at most 32 below the root (u32 indices): 64 slots never fill.
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let index = stack[top] as usize;
            let node = &self.nodes[index];
            let to = node.centre - point;
            let height = to.dot(normal);
            if height < -(1.0 + 1e-9) * node.radius {
                // Wholly below the horizon: every triangle's factor is zero.
                continue;
            }
            let r2 = to.length_squared();
            let facing = node.facing(-to, r2);
            if facing == Facing::Away {
                continue;
            }
            let far = 4.0 * node.radius * node.radius < self.node_ratio * self.node_ratio * r2;
            if far && facing == Facing::Towards && height > node.radius && may_take(index) {
                take(index, to, height, r2, out);
                continue;
            }
            match node.children {
                Children::Leaf(start, end) => leaf(start as usize..end as usize, out),
                Children::Inner(left, right) => {
                    stack[top] = right;
                    stack[top + 1] = left;
                    top += 2;
                }
            }
        }
    }
}

/// How a node's triangles face a receiver: all towards it, all away, or either.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Facing {
    Towards,
    Away,
    Either,
}

impl Node {
    /// Whether every triangle faces the receiver at `from` (the receiver less the
    /// centre, squared length `r2`), every one faces away, or neither is sure: by the
    /// cone of normals and the sphere, (x − y)·n ≥ |x − c| cos(θ + α) − radius for
    /// every y in the sphere and n in the cone, θ the angle of x − c from the axis and
    /// α the cone's half-angle.
    fn facing(&self, from: DVec3, r2: f64) -> Facing {
        if self.cone_cos < 0.0 {
            return Facing::Either;
        }
        if self.cone_sin == 0.0 {
            // One normal (a planar patch's nodes): the height over the node's plane.
            let along = from.dot(self.axis);
            return if along > self.radius * (1.0 + 1e-9) {
                Facing::Towards
            } else if -along > self.radius * (1.0 + 1e-9) {
                Facing::Away
            } else {
                Facing::Either
            };
        }
        let along = from.dot(self.axis);
        let across_squared = (r2 - along * along).max(0.0);
        let margin = self.radius * (1.0 + 1e-9);
        // |x − c| cos(θ + α) = along cos α − across sin α beyond the margin, towards the
        // axis and away from it, compared squared (both sides non-negative).
        let beyond = |along: f64| {
            let gap = along * self.cone_cos - margin;
            gap > 0.0 && gap * gap > across_squared * self.cone_sin * self.cone_sin
        };
        if along > 0.0 && beyond(along) {
            Facing::Towards
        } else if along < 0.0 && beyond(-along) {
            Facing::Away
        } else {
            Facing::Either
        }
    }
}

impl Moments {
    /// Adds the moments' terms at the offset `to` of their node's centre from the
    /// receiver (`height` = to·n_R, `r2` = |to|²), per weight.
    #[inline]
    fn add(&self, to: DVec3, height: f64, r2: f64, normal: DVec3, sum: &mut [f64; WEIGHTS]) {
        let inv = 1.0 / (PI * r2 * r2);
        let inv_r2 = 1.0 / r2;
        for (w, s) in sum.iter_mut().enumerate() {
            *s += self.term(w, to, height, inv_r2, normal) * inv;
        }
    }

    /// Weight `w`'s monopole, dipole and quadrupole at `to` (see [`Moments::add`]),
    /// before the factor 1/(π r⁴).
    #[inline]
    fn term(&self, w: usize, to: DVec3, height: f64, inv_r2: f64, normal: DVec3) -> f64 {
        let p = &self.second[w];
        let monopole = -height * to.dot(self.first[w]);
        let trace = p.x_axis.x + p.y_axis.y + p.z_axis.z;
        let dipole = -to.dot(*p * normal) - trace * height + 4.0 * height * to.dot(*p * to) * inv_r2;
        // T = Σⱼ tⱼ Mⱼ, t the offset `to`.
        let m = &self.third[w];
        let t = m[0] * to.x + m[1] * to.y + m[2] * to.z;
        let tt = t * to;
        let rows = self.third_rows[w];
        let quadrupole = -rows.dot(normal)
            + 4.0 * inv_r2 * (normal.dot(tt) + height * rows.dot(to))
            + height * inv_r2 * (2.0 * (t.x_axis.x + t.y_axis.y + t.z_axis.z) - 12.0 * inv_r2 * to.dot(tt));
        monopole + dipole + quadrupole
    }
}

/// Most nodes of a linked patch ([`BucketTree`]).
pub const MAX_NODES: usize = 16;

/// A bucket that is not one: a tree node whose triangles lie in several.
const MIXED: u8 = u8::MAX;

/// A patch's triangles in a [`MomentTree`] of uniform weight, cut into at most
/// [`MAX_NODES`] *nodes* (buckets) whose factors it sums apart: from the root down,
/// the node of most area is split in two (a tree node into its children, a leaf's
/// triangles into halves) until there are [`MAX_NODES`], so each triangle is its own
/// node when there are at most [`MAX_NODES`] of them and the nodes are of about equal
/// area otherwise. A link of a patch to a receiver keeps one factor per node
/// ([`crate::links`]).
#[derive(Debug, Clone)]
pub(crate) struct BucketTree {
    tree: MomentTree,
    /// Each tree node's bucket, or [`MIXED`].
    node_bucket: Vec<u8>,
    /// Each triangle's bucket, in the tree's leaf order.
    leaf_bucket: Vec<u8>,
    /// Each triangle's bucket, in the order the triangles were given.
    pub(crate) bucket_of: Vec<u8>,
    /// How many buckets.
    pub(crate) count: usize,
}

impl BucketTree {
    /// The tree of `triangles`, of weight one each, taking nodes by their moments within
    /// `node_ratio` and leaves' triangles at `leaf_ratio`, as [`MomentTree::new`].
    /// Precondition: at least one triangle.
    pub(crate) fn new(triangles: &[Triangle], node_ratio: f64, leaf_ratio: f64) -> BucketTree {
        let weights = vec![[1.0, 0.0, 0.0, 0.0]; triangles.len()];
        let (tree, order) = MomentTree::with_order(triangles, weights, node_ratio, leaf_ratio);
        let count = order.len();
        let mut node_bucket = vec![MIXED; tree.nodes.len()];
        let mut leaf_bucket = vec![MIXED; count];
        let buckets = tree.cut_into_buckets(&mut node_bucket, &mut leaf_bucket);
        let mut bucket_of = vec![0u8; count];
        for (slot, &i) in order.iter().enumerate() {
            bucket_of[i as usize] = leaf_bucket[slot];
        }
        BucketTree { tree, node_bucket, leaf_bucket, bucket_of, count: buckets }
    }

    /// F(dA → node k) for every node k from a differential area at `point` with unit
    /// `normal`, into `out[k]` (the rest of `out` zero): as [`MomentTree::sum`] with a
    /// weight of one, but a tree node is taken by its moments only within one node.
    pub(crate) fn sum(&self, point: DVec3, normal: DVec3, out: &mut [f64; MAX_NODES]) {
        *out = [0.0; MAX_NODES];
        let tree = &self.tree;
        tree.walk(
            point,
            normal,
            |index| self.node_bucket[index] != MIXED,
            |index, to, height, r2, out: &mut [f64; MAX_NODES]| {
                let term = tree.moments[index].term(0, to, height, 1.0 / r2, normal);
                out[self.node_bucket[index] as usize] += term / (PI * r2 * r2);
            },
            |range, out: &mut [f64; MAX_NODES]| {
                for (t, &b) in tree.triangles[range.clone()].iter().zip(&self.leaf_bucket[range]) {
                    out[b as usize] += t.form_factor_within(point, normal, tree.leaf_ratio);
                }
            },
            out,
        );
    }

    /// Each node's area-weighted centroid, vector area Σ Aᵢ nᵢ and area, from the
    /// patch's `triangles` in their given order.
    pub(crate) fn node_geometry(&self, triangles: &[Triangle]) -> Vec<(DVec3, DVec3, f64)> {
        let mut out = vec![(DVec3::ZERO, DVec3::ZERO, 0.0); self.count];
        for (t, &b) in triangles.iter().zip(&self.bucket_of) {
            let node = &mut out[b as usize];
            node.0 += t.centroid * t.area;
            node.1 += t.normal * t.area;
            node.2 += t.area;
        }
        for node in &mut out {
            if node.2 > 0.0 {
                node.0 /= node.2;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::{CORRECTION_RATIO, MOMENT_NODE_RATIO, PATCH_FAR_FIELD_RATIO};

    /// A patch of `n`×`n` cells of two triangles each over the unit square in x and z,
    /// lifted by `bulge` times x(1 − x) + z(1 − z) along −y (0: planar), facing −y.
    fn grid(n: usize, bulge: f64) -> Vec<Triangle> {
        let at = |i: usize, j: usize| {
            let (x, z) = (i as f64 / n as f64, j as f64 / n as f64);
            DVec3::new(x, -bulge * (x * (1.0 - x) + z * (1.0 - z)), z)
        };
        let mut out = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for corners in [[at(i, j), at(i, j + 1), at(i + 1, j)], [at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]]
                {
                    let mut normal = (corners[1] - corners[0]).cross(corners[2] - corners[0]).normalize();
                    if normal.y > 0.0 {
                        normal = -normal;
                    }
                    out.push(Triangle::new(corners, normal));
                }
            }
        }
        out
    }

    /// Receivers at every distance from the patch, facing it more or less.
    fn receivers() -> Vec<(DVec3, DVec3)> {
        let mut out = Vec::new();
        for (k, distance) in [0.3, 1.0, 2.5, 6.0, 15.0, 60.0].iter().enumerate() {
            for m in 0..12 {
                let a = 0.25 * m as f64;
                let point = DVec3::new(0.5 + distance * a.sin(), -distance * a.cos() - 0.6, 0.5 + 0.3 * k as f64);
                let normal =
                    (DVec3::new(0.5, 0.0, 0.5) - point + DVec3::new(0.2 * (m % 3) as f64, 0.0, 0.1)).normalize();
                out.push((point, normal));
            }
        }
        out
    }

    /// The worst difference between the tree and the sum triangle by triangle, over
    /// `receivers()`, relative to the sum of |wᵢ| Fᵢ, and how often the root was taken
    /// by its moments.
    fn worst(triangles: &[Triangle], weights: &[[f64; WEIGHTS]], node_ratio: f64, leaf_ratio: f64) -> (f64, usize) {
        let tree = MomentTree::new(triangles, weights.to_vec(), node_ratio, leaf_ratio);
        let (mut worst, mut by_moments) = (0.0f64, 0);
        for (point, normal) in receivers() {
            let by_tree = tree.sum(point, normal);
            let (mut direct, mut scale) = ([0.0; WEIGHTS], [0.0; WEIGHTS]);
            for (t, w) in triangles.iter().zip(weights) {
                let g = t.form_factor_within(point, normal, leaf_ratio);
                for k in 0..WEIGHTS {
                    direct[k] += w[k] * g;
                    scale[k] += w[k].abs() * g.abs();
                }
            }
            for k in 0..WEIGHTS {
                if scale[k] > 0.0 {
                    worst = worst.max((by_tree[k] - direct[k]).abs() / scale[k]);
                }
            }
            let root = &tree.nodes[0];
            by_moments += (4.0 * root.radius * root.radius
                < node_ratio * node_ratio * (root.centre - point).length_squared()) as usize;
        }
        (worst, by_moments)
    }

    /// Weights of both signs varying across the patch: a planar patch's corrections
    /// (zero mean over its area; no uniform part) or a curved one's radiosities.
    fn weights(triangles: &[Triangle], corrections: bool) -> Vec<[f64; WEIGHTS]> {
        let raw: Vec<[f64; WEIGHTS]> = triangles
            .iter()
            .map(|t| {
                let c = t.centroid;
                [1.0, 1.0 + 3.0 * c.x, 2.0 - c.z * c.x, (7.0 * c.x).sin()]
            })
            .collect();
        if !corrections {
            return raw;
        }
        let area: f64 = triangles.iter().map(|t| t.area).sum();
        let mean: Vec<f64> =
            (0..WEIGHTS).map(|k| triangles.iter().zip(&raw).map(|(t, w)| w[k] * t.area).sum::<f64>() / area).collect();
        raw.iter().map(|w| [0.0, w[1] - mean[1], w[2] - mean[2], w[3] - mean[3]]).collect()
    }

    #[test]
    fn a_planar_patch_s_corrections_by_the_tree_are_its_triangles_sum() {
        let triangles = grid(11, 0.0);
        let (worst, by_moments) = worst(&triangles, &weights(&triangles, true), MOMENT_NODE_RATIO, CORRECTION_RATIO);
        eprintln!("planar corrections: worst error {worst:.2e}, root by moments {by_moments} times");
        assert!(by_moments > 12, "the root is taken by its moments from afar ({by_moments})");
        assert!(worst < 2e-3, "worst error {worst}");
    }

    #[test]
    fn a_curved_patch_s_sum_by_the_tree_is_its_triangles_sum() {
        let triangles = grid(11, 0.6);
        let (worst, by_moments) =
            worst(&triangles, &weights(&triangles, false), MOMENT_NODE_RATIO, PATCH_FAR_FIELD_RATIO);
        eprintln!("curved patch: worst error {worst:.2e}, root by moments {by_moments} times");
        assert!(by_moments > 6, "the root is taken by its moments from afar ({by_moments})");
        assert!(worst < 2e-3, "worst error {worst}");
    }

    #[test]
    fn taken_by_its_moments_too_near_the_tree_would_be_off() {
        // The same curved patch with a tree whose nodes are taken much nearer (and so
        // the dipole's neglected remainder large) fails the bound: the test can fail.
        let triangles = grid(11, 0.6);
        let (worst, _) = worst(&triangles, &weights(&triangles, false), 1.5, PATCH_FAR_FIELD_RATIO);
        assert!(worst > 2e-3, "taken by moments from near, the tree is off ({worst})");
    }

    #[test]
    fn the_moments_leave_a_third_order_remainder() {
        // The whole patch as one node, against its exact contour integrals, from 8 and
        // 16 of its diameters off: the remainder of an expansion to the quadrupole is
        // of third order, so doubling the distance divides it by about eight (four if
        // the quadrupole were wrong or missing, as for the dipole alone).
        let triangles = grid(6, 0.6);
        let w = weights(&triangles, false);
        let tree = MomentTree::new(&triangles, w.clone(), 1.0, 0.0);
        let root = &tree.nodes[0];
        let diameter = 2.0 * root.radius;
        let direction = DVec3::new(0.3, -1.0, 0.2).normalize();
        let remainder = |distance: f64| -> f64 {
            let point = root.centre + direction * distance * diameter;
            let normal = (root.centre - point + DVec3::new(0.1, 0.0, -0.05)).normalize();
            let by_tree = tree.sum(point, normal);
            let mut worst = 0.0f64;
            for k in 0..WEIGHTS {
                let (mut exact, mut scale) = (0.0, 0.0);
                for (t, w) in triangles.iter().zip(&w) {
                    let f = t.form_factor_from(point, normal);
                    exact += w[k] * f;
                    scale += w[k].abs() * f;
                }
                worst = worst.max((by_tree[k] - exact).abs() / scale);
            }
            worst
        };
        let (near, far) = (remainder(8.0), remainder(16.0));
        eprintln!("remainder at 8 diameters {near:.2e}, at 16 {far:.2e}: ratio {:.1}", near / far);
        assert!(near / far > 6.0, "the remainder falls as the cube of the distance ({near:.2e} -> {far:.2e})");
    }

    /// The bucket tree's node factors against each node's triangles summed one by one
    /// (exact contour integrals), over `receivers()`: the worst difference relative
    /// to the patch's whole factor, and how many node factors the moments gave.
    fn worst_by_node(triangles: &[Triangle], node_ratio: f64, leaf_ratio: f64) -> (f64, usize) {
        let tree = BucketTree::new(triangles, node_ratio, leaf_ratio);
        let (mut worst, mut by_moments) = (0.0f64, 0);
        for (point, normal) in receivers() {
            let mut by_node = [0.0; MAX_NODES];
            tree.sum(point, normal, &mut by_node);
            let mut exact = [0.0; MAX_NODES];
            for (t, &b) in triangles.iter().zip(&tree.bucket_of) {
                exact[b as usize] += t.form_factor_from(point, normal);
            }
            let whole: f64 = exact.iter().sum();
            if whole <= 0.0 {
                continue;
            }
            for k in 0..MAX_NODES {
                worst = worst.max((by_node[k] - exact[k]).abs() / whole);
                let moments = tree.node_bucket.iter().zip(&tree.tree.nodes).any(|(&b, n)| {
                    b == k as u8
                        && 4.0 * n.radius * n.radius < MOMENT_NODE_RATIO.powi(2) * (n.centre - point).length_squared()
                });
                by_moments += moments as usize;
            }
        }
        (worst, by_moments)
    }

    #[test]
    fn a_bucket_tree_cuts_a_patch_into_sixteen_compact_nodes() {
        for triangles in [grid(11, 0.0), grid(8, 0.6)] {
            let tree = BucketTree::new(&triangles, MOMENT_NODE_RATIO, CORRECTION_RATIO);
            assert_eq!(tree.count, MAX_NODES);
            let mut sizes = [0usize; MAX_NODES];
            for &b in &tree.bucket_of {
                sizes[b as usize] += 1;
            }
            // Median splits: every node holds a sixteenth of the triangles, to one.
            let (least, most) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(most - least <= 1, "node sizes {sizes:?}");
            // Compact: no node reaches across more than half the patch (unit square).
            for (k, (centre, _, area)) in tree.node_geometry(&triangles).iter().enumerate() {
                assert!(*area > 0.0);
                let reach = (triangles.iter().zip(&tree.bucket_of))
                    .filter(|(_, &b)| b as usize == k)
                    .flat_map(|(t, _)| t.corners)
                    .map(|c| c.distance(*centre))
                    .fold(0.0, f64::max);
                assert!(reach < 0.45, "node {k} reaches {reach}");
            }
        }
        // A little over sixteen: still sixteen nodes, none of more than two triangles,
        // not the tree's leaves of up to four (a small patch's nodes as fine as a
        // large one's, which a stiff room needs: docs/method.md, "Links").
        for triangles in [grid(3, 0.0), grid(4, 0.3)] {
            let tree = BucketTree::new(&triangles, MOMENT_NODE_RATIO, CORRECTION_RATIO);
            assert_eq!(tree.count, MAX_NODES, "{} triangles", triangles.len());
            let mut sizes = [0usize; MAX_NODES];
            for &b in &tree.bucket_of {
                sizes[b as usize] += 1;
            }
            assert!(sizes.iter().all(|&n| (1..=2).contains(&n)), "node sizes {sizes:?}");
        }
        // Sixteen triangles or fewer: each its own node.
        let small = grid(2, 0.0);
        let tree = BucketTree::new(&small, MOMENT_NODE_RATIO, CORRECTION_RATIO);
        assert_eq!(tree.count, small.len());
        let mut seen: Vec<u8> = tree.bucket_of.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..small.len() as u8).collect::<Vec<_>>());
    }

    #[test]
    fn a_bucket_tree_s_node_factors_are_their_triangles_sums() {
        // Planar (a planar patch's corrections take the leaves at CORRECTION_RATIO) and
        // curved (the whole factor, at PATCH_FAR_FIELD_RATIO): each node's factor
        // within 2e-3 of the patch's factor of the sum of its triangles' contour integrals.
        for (triangles, leaf_ratio, name) in
            [(grid(11, 0.0), CORRECTION_RATIO, "planar"), (grid(11, 0.6), PATCH_FAR_FIELD_RATIO, "curved")]
        {
            let (worst, by_moments) = worst_by_node(&triangles, MOMENT_NODE_RATIO, leaf_ratio);
            eprintln!("{name}: node factors within {worst:.2e} of the whole, {by_moments} by moments");
            assert!(by_moments > 100, "{name}: nodes are taken by their moments from afar ({by_moments})");
            assert!(worst < 2e-3, "{name}: worst node factor off by {worst:.2e} of the whole");
        }
        // Taken by their moments much nearer, the node factors are off: the test can fail.
        let (worst, _) = worst_by_node(&grid(11, 0.6), 1.5, PATCH_FAR_FIELD_RATIO);
        assert!(worst > 2e-3, "taken by moments from near, the node factors are off ({worst:.2e})");
    }
}
