//! A light tree: the lights of a scene (emitter elements and their images in
//! mirrors) in a bounding-volume hierarchy whose every node carries its lights'
//! power, box and cone of normals, so that a light sample at a receiving point
//! descends from the root choosing each child by its importance there, and a light
//! that cannot reach the point is never chosen.
//!
//! The tree, its cost of a split and its importance are pbrt-v4's `BVHLightSampler`
//! and `LightBounds` (Pharr, Jakob & Humphreys, *Physically Based Rendering*, 4th
//! ed., 2023, §12.6.3), after Conty Estevez & Kulla, "Importance sampling of many
//! lights with adaptive tree splitting" (HPG 2018). Two departures: the distance
//! is clamped below by the squared half-diagonal of a node's box (pbrt clamps the
//! squared distance by the half-diagonal itself, which is not invariant under a
//! change of units), and the receiver is one-sided (a box wholly behind its plane
//! has no importance, where pbrt takes |cos|).

use std::f64::consts::PI;

use glam::{DQuat, DVec3};

/// What choosing among lights needs to know of a light, or of a node's lights.
/// Emitters are one-sided and Lambertian: each emits into the hemisphere about its
/// normal, so the cone of emission directions is the cone of normals widened by π/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightBounds {
    /// Corners of the box that holds the lights (scene units).
    pub lo: DVec3,
    pub hi: DVec3,
    /// Power, up to a constant common to all lights: area × Σ of the radiance
    /// channels (× the mirror throughput, for an image).
    pub power: f64,
    /// Unit axis of the cone that holds every light's normal.
    pub axis: DVec3,
    /// Cosine of the cone's half-angle θ_o (1 for one light, −1 for every direction).
    pub cos_theta_o: f64,
}

/// Widening of every merged cone (radians), so that rounding never makes a cone
/// miss a normal it holds and a light that faces a point is never cut.
const CONE_SLACK: f64 = 1e-9;

impl LightBounds {
    /// A flat one-sided emitter: triangle `corners` of unit normal `normal`.
    pub fn triangle(corners: [DVec3; 3], normal: DVec3, power: f64) -> LightBounds {
        let lo = corners[0].min(corners[1]).min(corners[2]);
        let hi = corners[0].max(corners[1]).max(corners[2]);
        LightBounds { lo, hi, power, axis: normal, cos_theta_o: 1.0 }
    }

    fn centroid(&self) -> DVec3 {
        0.5 * (self.lo + self.hi)
    }

    fn surface_area(&self) -> f64 {
        let d = self.hi - self.lo;
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }

    /// The bounds of both sets of lights: boxes and powers added, cones merged
    /// (pbrt-v4's `Union` of `DirectionCone`s).
    pub fn union(&self, other: &LightBounds) -> LightBounds {
        let (axis, cos_theta_o) = merge_cones(self.axis, self.cos_theta_o, other.axis, other.cos_theta_o);
        LightBounds {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
            power: self.power + other.power,
            axis,
            cos_theta_o,
        }
    }

    /// How much light these lights may send to a point `p` of unit normal `n`
    /// (a one-sided receiver): power × an upper bound of the emitter's cosine × an
    /// upper bound of the receiver's cosine / the squared distance to the box's
    /// centre (pbrt-v4's `LightBounds::Importance`). Zero only where no light of the
    /// box can reach `p` (every one faces away, or the box lies wholly behind `p`'s
    /// plane), so that choosing by it is unbiased.
    pub fn importance(&self, p: DVec3, n: DVec3) -> f64 {
        NodeBounds::new(self).importance(p, n)
    }
}

/// [`LightBounds`] as the descent reads them: the box as its bounding sphere, and
/// the sines it needs worked out once.
#[derive(Debug, Clone, Copy)]
struct NodeBounds {
    centre: DVec3,
    radius: f64,
    radius2: f64,
    power: f64,
    axis: DVec3,
    cos_theta_o: f64,
    sin_theta_o: f64,
}

impl NodeBounds {
    fn new(b: &LightBounds) -> NodeBounds {
        let radius2 = 0.25 * (b.hi - b.lo).length_squared();
        NodeBounds {
            centre: b.centroid(),
            radius: radius2.sqrt(),
            radius2,
            power: b.power,
            axis: b.axis,
            cos_theta_o: b.cos_theta_o,
            sin_theta_o: (1.0 - b.cos_theta_o * b.cos_theta_o).max(0.0).sqrt(),
        }
    }

    /// [`LightBounds::importance`]. The squared distance is clamped below by the
    /// squared radius; inside the sphere every direction is possible.
    fn importance(&self, p: DVec3, n: DVec3) -> f64 {
        let d = p - self.centre;
        let d2 = d.length_squared();
        if d2 <= self.radius2 {
            return if self.radius2 > 0.0 { self.power / self.radius2 } else { self.power };
        }
        let inverse_distance = 1.0 / d2.sqrt();
        let to_p = d * inverse_distance;
        // The directions from p into the box lie within θ_b of the direction to its centre.
        let sin_b = self.radius * inverse_distance;
        let cos_b = (1.0 - sin_b * sin_b).max(0.0).sqrt();
        // Emitter side: the smallest angle θ′ between a normal of the cone and a direction to p.
        let cos_w = self.axis.dot(to_p).clamp(-1.0, 1.0);
        let sin_w = (1.0 - cos_w * cos_w).max(0.0).sqrt();
        let (sin_x, cos_x) = angle_less(sin_w, cos_w, self.sin_theta_o, self.cos_theta_o);
        let (_, cos_emitter) = angle_less(sin_x, cos_x, sin_b, cos_b);
        if cos_emitter <= 0.0 {
            return 0.0;
        }
        // Receiver side: the smallest angle between n and a direction into the box.
        let cos_i = -n.dot(to_p).clamp(-1.0, 1.0);
        let sin_i = (1.0 - cos_i * cos_i).max(0.0).sqrt();
        let (_, cos_receiver) = angle_less(sin_i, cos_i, sin_b, cos_b);
        if cos_receiver <= 0.0 {
            return 0.0;
        }
        self.power * cos_emitter * cos_receiver / d2
    }
}

/// (sin, cos) of max(θ_a − θ_b, 0), given both angles' sines and cosines.
fn angle_less(sin_a: f64, cos_a: f64, sin_b: f64, cos_b: f64) -> (f64, f64) {
    if cos_a >= cos_b {
        return (0.0, 1.0);
    }
    (sin_a * cos_b - cos_a * sin_b, cos_a * cos_b + sin_a * sin_b)
}

/// The smallest cone that holds cones (a, cos θ_a) and (b, cos θ_b), widened by
/// [`CONE_SLACK`]: (axis, cos θ_o).
fn merge_cones(a: DVec3, cos_a: f64, b: DVec3, cos_b: f64) -> (DVec3, f64) {
    let theta_a = cos_a.clamp(-1.0, 1.0).acos();
    let theta_b = cos_b.clamp(-1.0, 1.0).acos();
    let theta_d = a.dot(b).clamp(-1.0, 1.0).acos();
    if (theta_d + theta_b).min(PI) <= theta_a {
        return (a, cos_a);
    }
    if (theta_d + theta_a).min(PI) <= theta_b {
        return (b, cos_b);
    }
    let theta_o = 0.5 * (theta_a + theta_d + theta_b) + CONE_SLACK;
    let turn = a.cross(b);
    if theta_o >= PI || turn.length_squared() == 0.0 {
        return (a, -1.0);
    }
    let axis = DQuat::from_axis_angle(turn.normalize(), theta_o - theta_a) * a;
    (axis.normalize(), theta_o.cos())
}

/// A node: its lights' bounds and either one light or the index of its second
/// child (the first follows it).
#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: NodeBounds,
    leaf: bool,
    /// The light of a leaf; the second child of an interior node.
    index: u32,
}

/// Lights in a tree for choosing among them by importance at a receiving point.
#[derive(Debug, Clone, Default)]
pub struct LightTree {
    nodes: Vec<Node>,
    /// Each light's way down from the root: bit i set where the way takes the
    /// second child at depth i, and the leaf's depth.
    trails: Vec<(u64, u32)>,
}

/// A chosen light: its index, the probability of choosing it, and the number that
/// chose it remapped to [0, 1) within its share, free for a coordinate on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChosenLight {
    pub light: usize,
    pub probability: f64,
    pub u: f64,
}

/// Buckets per axis when a node's lights are split (pbrt-v4's 12).
const BUCKETS: usize = 12;
/// Below this depth a node is split by the cost of its children; past it in half,
/// so that every trail fits in 64 bits.
const COSTED_DEPTH: u32 = 40;

impl LightTree {
    /// The tree of `lights` (indexed as given). Lights without power are left out.
    pub fn build(lights: &[LightBounds]) -> LightTree {
        let mut tree = LightTree { nodes: Vec::new(), trails: vec![(0, 0); lights.len()] };
        let mut order: Vec<usize> = (0..lights.len()).filter(|&i| lights[i].power > 0.0).collect();
        if !order.is_empty() {
            tree.add(lights, &mut order, 0, 0);
        }
        tree
    }

    /// Nodes in the tree.
    pub fn nodes(&self) -> usize {
        self.nodes.len()
    }

    /// The deepest leaf's depth (the root's is 0).
    pub fn depth(&self) -> u32 {
        self.trails.iter().map(|t| t.1).max().unwrap_or(0)
    }

    /// Adds the subtree of `lights[order]` whose way from the root is `trail` (of
    /// length `depth`); returns its bounds.
    fn add(&mut self, lights: &[LightBounds], order: &mut [usize], trail: u64, depth: u32) -> LightBounds {
        let at = self.nodes.len();
        if order.len() == 1 {
            let light = order[0];
            self.trails[light] = (trail, depth);
            self.nodes.push(Node { bounds: NodeBounds::new(&lights[light]), leaf: true, index: light as u32 });
            return lights[light];
        }
        let mid = split(lights, order, depth);
        self.nodes.push(Node { bounds: NodeBounds::new(&lights[order[0]]), leaf: false, index: 0 });
        let (first, second) = order.split_at_mut(mid);
        let a = self.add(lights, first, trail, depth + 1);
        self.nodes[at].index = self.nodes.len() as u32;
        let b = self.add(lights, second, trail | (1 << depth), depth + 1);
        let bounds = a.union(&b);
        self.nodes[at].bounds = NodeBounds::new(&bounds);
        bounds
    }

    /// Chooses a light for the point `p` of unit normal `n` by `u` ∈ [0, 1): at each
    /// node the child in proportion to its importance. `None` when no light can
    /// reach `p`, or the tree is empty.
    pub fn choose(&self, p: DVec3, n: DVec3, u: f64) -> Option<ChosenLight> {
        let root = self.nodes.first()?;
        if root.bounds.importance(p, n) <= 0.0 {
            return None;
        }
        let (mut at, mut probability, mut u) = (0usize, 1.0f64, u);
        loop {
            let node = &self.nodes[at];
            if node.leaf {
                return Some(ChosenLight { light: node.index as usize, probability, u });
            }
            let second = node.index as usize;
            let a = self.nodes[at + 1].bounds.importance(p, n);
            let b = self.nodes[second].bounds.importance(p, n);
            if a + b <= 0.0 {
                return None;
            }
            let p_first = a / (a + b);
            if u < p_first {
                at += 1;
                probability *= p_first;
                u /= p_first;
            } else {
                at = second;
                probability *= 1.0 - p_first;
                u = (u - p_first) / (1.0 - p_first);
            }
            u = u.clamp(0.0, 1.0 - f64::EPSILON);
        }
    }

    /// The probability that [`LightTree::choose`] at `p` (normal `n`) chooses `light`.
    pub fn probability(&self, p: DVec3, n: DVec3, light: usize) -> f64 {
        let Some(root) = self.nodes.first() else { return 0.0 };
        if root.bounds.importance(p, n) <= 0.0 {
            return 0.0;
        }
        let (trail, depth) = self.trails[light];
        let (mut at, mut probability) = (0usize, 1.0f64);
        for level in 0..depth {
            let node = &self.nodes[at];
            if node.leaf {
                return 0.0;
            }
            let second = node.index as usize;
            let a = self.nodes[at + 1].bounds.importance(p, n);
            let b = self.nodes[second].bounds.importance(p, n);
            if a + b <= 0.0 {
                return 0.0;
            }
            if trail & (1 << level) == 0 {
                probability *= a / (a + b);
                at += 1;
            } else {
                probability *= b / (a + b);
                at = second;
            }
        }
        let node = &self.nodes[at];
        if node.leaf && node.index as usize == light {
            probability
        } else {
            0.0
        }
    }
}

/// pbrt-v4's cost of a node's bounds for a split along `axis` of the parent's box
/// of extent `extent`: power × the solid angle its cone of emission spans
/// (M_Ω) × surface area × how elongated the parent is across the split.
fn split_cost(b: &LightBounds, extent: DVec3, axis: usize) -> f64 {
    let theta_o = b.cos_theta_o.clamp(-1.0, 1.0).acos();
    let theta_w = (theta_o + 0.5 * PI).min(PI);
    let sin_o = theta_o.sin();
    let m_omega = 2.0 * PI * (1.0 - b.cos_theta_o)
        + 0.5 * PI * (2.0 * theta_w * sin_o - (theta_o - 2.0 * theta_w).cos() - 2.0 * theta_o * sin_o + b.cos_theta_o);
    let across = extent[axis];
    let elongation = if across > 0.0 { extent.max_element() / across } else { 1.0 };
    b.power * m_omega * elongation * b.surface_area()
}

/// Reorders `order` (two or more lights) into two groups and returns the size of
/// the first: by the cheapest bucket boundary of the lights' centroids along any
/// axis (pbrt-v4's buckets), or in half where no boundary separates them or past
/// [`COSTED_DEPTH`].
fn split(lights: &[LightBounds], order: &mut [usize], depth: u32) -> usize {
    let half = order.len() / 2;
    if depth >= COSTED_DEPTH {
        return half;
    }
    let union_all = |items: &mut dyn Iterator<Item = &LightBounds>| -> Option<LightBounds> {
        items.fold(None, |acc: Option<LightBounds>, b| Some(acc.map_or(*b, |a| a.union(b))))
    };
    let extent = {
        let all = union_all(&mut order.iter().map(|&i| &lights[i])).expect("two or more lights");
        all.hi - all.lo
    };
    let (lo, hi) = order.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
        let c = lights[i].centroid();
        (lo.min(c), hi.max(c))
    });
    let bucket_of = |i: usize, axis: usize| -> usize {
        let offset = (lights[i].centroid()[axis] - lo[axis]) / (hi[axis] - lo[axis]);
        ((offset * BUCKETS as f64) as usize).min(BUCKETS - 1)
    };
    let mut best: Option<(f64, usize, usize)> = None;
    for axis in 0..3 {
        if hi[axis] <= lo[axis] {
            continue;
        }
        let mut buckets: [Option<LightBounds>; BUCKETS] = [None; BUCKETS];
        for &i in order.iter() {
            let b = &mut buckets[bucket_of(i, axis)];
            *b = Some(b.map_or(lights[i], |a| a.union(&lights[i])));
        }
        for boundary in 0..BUCKETS - 1 {
            let below = union_all(&mut buckets[..=boundary].iter().flatten());
            let above = union_all(&mut buckets[boundary + 1..].iter().flatten());
            let (Some(below), Some(above)) = (below, above) else { continue };
            let cost = split_cost(&below, extent, axis) + split_cost(&above, extent, axis);
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, boundary));
            }
        }
    }
    let Some((_, axis, boundary)) = best else { return half };
    // A stable partition keeps the build deterministic.
    let (mut below, above): (Vec<usize>, Vec<usize>) = order.iter().partition(|&&i| bucket_of(i, axis) <= boundary);
    let mid = below.len();
    if mid == 0 || mid == order.len() {
        return half;
    }
    below.extend(above);
    order.copy_from_slice(&below);
    mid
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_lights(n: usize) -> Vec<LightBounds> {
        // A row of small downward lights of rising power along x.
        (0..n)
            .map(|i| {
                let x = i as f64;
                let corners = [DVec3::new(x, 2.0, 0.0), DVec3::new(x + 0.5, 2.0, 0.0), DVec3::new(x, 2.0, 0.5)];
                LightBounds::triangle(corners, DVec3::NEG_Y, 1.0 + i as f64)
            })
            .collect()
    }

    #[test]
    fn the_probabilities_of_choosing_sum_to_one_and_match_what_choose_reports() {
        let lights = square_lights(37);
        let tree = LightTree::build(&lights);
        assert_eq!(tree.nodes(), 2 * 37 - 1);
        let (p, n) = (DVec3::new(10.3, 0.0, 0.2), DVec3::Y);
        let total: f64 = (0..lights.len()).map(|l| tree.probability(p, n, l)).sum();
        assert!((total - 1.0).abs() < 1e-12, "Σ p = {total}");
        for k in 0..200 {
            let u = (k as f64 + 0.5) / 200.0;
            let c = tree.choose(p, n, u).unwrap();
            let expected = tree.probability(p, n, c.light);
            assert!((c.probability - expected).abs() <= 1e-12 * expected, "{} vs {expected}", c.probability);
            assert!((0.0..1.0).contains(&c.u));
        }
        // The nearest lights are the likeliest; the far end, though brighter, less so.
        assert!(tree.probability(p, n, 10) > 10.0 * tree.probability(p, n, 36));
    }

    #[test]
    fn lights_that_cannot_reach_a_point_are_never_chosen() {
        let lights = square_lights(8);
        let tree = LightTree::build(&lights);
        // Above the lights, which face down: nothing reaches it.
        assert!(tree.choose(DVec3::new(3.0, 3.0, 0.0), DVec3::NEG_Y, 0.5).is_none());
        // Below them but facing down: its hemisphere holds none of them.
        assert!(tree.choose(DVec3::new(3.0, 0.0, 0.0), DVec3::NEG_Y, 0.5).is_none());
        assert_eq!(tree.probability(DVec3::new(3.0, 0.0, 0.0), DVec3::NEG_Y, 3), 0.0);
    }

    #[test]
    fn merged_cones_hold_both_and_opposite_normals_give_the_whole_sphere() {
        let (axis, cos) = merge_cones(DVec3::X, 1.0, DVec3::Y, 1.0);
        for d in [DVec3::X, DVec3::Y] {
            assert!(axis.dot(d) >= cos - 1e-12);
        }
        assert!((cos - (PI / 4.0).cos()).abs() < 1e-6);
        assert_eq!(merge_cones(DVec3::X, 1.0, DVec3::NEG_X, 1.0).1, -1.0);
    }

    #[test]
    fn importance_does_not_depend_on_the_units() {
        let lights = square_lights(5);
        let scaled: Vec<LightBounds> =
            lights.iter().map(|b| LightBounds { lo: b.lo * 1e4, hi: b.hi * 1e4, power: b.power * 1e8, ..*b }).collect();
        let (a, b) = (LightTree::build(&lights), LightTree::build(&scaled));
        let p = DVec3::new(1.7, 1.5, 0.1);
        for l in 0..5 {
            let (pa, pb) = (a.probability(p, DVec3::Y, l), b.probability(p * 1e4, DVec3::Y, l));
            assert!((pa - pb).abs() <= 1e-9 * pa.max(pb), "{pa} vs {pb}");
        }
    }
}
