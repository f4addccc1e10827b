//! Conforming refinement of a triangle mesh by longest-edge bisection.
//!
//! A triangle whose longest edge is too long is not split on its own (that would
//! leave a T-vertex on its neighbour): the split goes to the end of its
//! *longest-edge propagation path* (LEPP), the run of neighbours across longest
//! edges, to an edge that is the longest of both its triangles (or on the boundary),
//! and that edge is halved in both [Rivara 1997]. Repeated until the triangle is
//! short enough, this keeps the mesh conforming, halves the smallest angle at most
//! once whatever the depth (Rosenberg & Stenger 1975), and touches only the
//! triangles it has to: refinement stays local where triangle sizes vary.

use std::collections::HashMap;

use glam::DVec3;

/// A triangle mesh being refined: points, a shading normal and texture coordinates
/// per point, and counter-clockwise triangles over them.
#[derive(Debug, Clone, Default)]
pub struct Bisection {
    pub points: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub texcoords: Vec<[f64; 2]>,
    pub triangles: Vec<[u32; 3]>,
    /// For each point made by a split, the edge it halves (its two ends); `None` for
    /// the points given.
    pub parents: Vec<Option<(u32, u32)>>,
    /// For each triangle, the triangle given that it lies in.
    pub origin: Vec<u32>,
    /// The triangles on each undirected edge (low vertex, high vertex): one, or two.
    edges: HashMap<(u32, u32), [u32; 2]>,
    /// Each triangle's squared longest-edge limit ([`Bisection::refine_triangle`]);
    /// the triangles a split makes inherit the limit of the one they split.
    limits: Vec<f64>,
    /// Boundary edges that lie on another boundary edge of the same mesh, by ends of
    /// equal positions (the two sides of a contact line): a split of one splits the
    /// other at the same point, so that neither side has a point inside the other's edge.
    twins: HashMap<(u32, u32), (u32, u32)>,
    /// When tracked ([`Bisection::track_descendants`]): the triangles in each given triangle.
    descendants: Option<Vec<Vec<u32>>>,
}

const NONE: u32 = u32::MAX;

fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

impl Bisection {
    /// Precondition: `normals` and `texcoords` have one entry per point, and every
    /// triangle's indices are points; an edge used by more than two triangles is
    /// treated as a boundary of each.
    pub fn new(
        points: Vec<DVec3>,
        normals: Vec<DVec3>,
        texcoords: Vec<[f64; 2]>,
        triangles: Vec<[u32; 3]>,
    ) -> Bisection {
        let mut edges: HashMap<(u32, u32), [u32; 2]> = HashMap::with_capacity(triangles.len() * 3 / 2 + 1);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let slot = edges.entry(key(tri[k], tri[(k + 1) % 3])).or_insert([NONE; 2]);
                if slot[0] == NONE {
                    slot[0] = t as u32;
                } else if slot[1] == NONE {
                    slot[1] = t as u32;
                }
            }
        }
        let given = points.len();
        let count = triangles.len();
        Bisection {
            points,
            normals,
            texcoords,
            triangles,
            parents: vec![None; given],
            origin: (0..count as u32).collect(),
            edges,
            limits: vec![f64::INFINITY; count],
            twins: HashMap::new(),
            descendants: None,
        }
    }

    /// Keeps, from now on, the list of the triangles in each given triangle
    /// ([`Bisection::descendants`]). Precondition: nothing is split yet.
    pub fn track_descendants(&mut self) {
        self.descendants = Some((0..self.triangles.len() as u32).map(|t| vec![t]).collect());
    }

    /// The triangles that given triangle `t` is cut into so far. Precondition: tracked.
    pub fn descendants(&self, t: u32) -> &[u32] {
        &self.descendants.as_ref().expect("tracked")[t as usize]
    }

    /// Pairs every boundary edge with the boundary edge of equal end positions, if any
    /// (see `twins`): for meshes whose pieces meet along lines without sharing points.
    pub fn pair_twins(&mut self) {
        let bits = |p: DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut by_position: HashMap<([u64; 3], [u64; 3]), (u32, u32)> = HashMap::new();
        let mut boundary: Vec<(u32, u32)> = self.edges.iter().filter(|(_, t)| t[1] == NONE).map(|(&e, _)| e).collect();
        boundary.sort_unstable();
        for e in boundary {
            let (p, q) = (bits(self.points[e.0 as usize]), bits(self.points[e.1 as usize]));
            let k = (p.min(q), p.max(q));
            match by_position.get(&k) {
                Some(&other) => {
                    self.twins.insert(e, other);
                    self.twins.insert(other, e);
                }
                None => {
                    by_position.insert(k, e);
                }
            }
        }
    }

    /// Bisects triangle `t`, and the triangles its splits make, until none is longer
    /// than `limit` (to within a relative 1e-12); the splits propagate to neighbours
    /// as far as conformity needs, no further. Deterministic. Returns the triangles
    /// added.
    pub fn refine_triangle(&mut self, t: u32, limit: f64) -> usize {
        let before = self.triangles.len();
        // The triangles later splits cut from `t` inherit its limit.
        self.limits[t as usize] = (limit * (1.0 + 1e-12)).powi(2);
        self.run(vec![t]);
        self.triangles.len() - before
    }

    fn length_squared(&self, (a, b): (u32, u32)) -> f64 {
        self.points[a as usize].distance_squared(self.points[b as usize])
    }

    /// Triangle `t`'s longest edge as an undirected key; ties go to the smaller key,
    /// so both triangles on an edge agree on which is longest.
    fn longest(&self, t: u32) -> (u32, u32) {
        let tri = self.triangles[t as usize];
        let mut best = key(tri[0], tri[1]);
        for k in 1..3 {
            let e = key(tri[k], tri[(k + 1) % 3]);
            let (l, lb) = (self.length_squared(e), self.length_squared(best));
            if l > lb || (l == lb && e < best) {
                best = e;
            }
        }
        best
    }

    /// The triangle across edge `e` from `t`, if any.
    fn across(&self, t: u32, e: (u32, u32)) -> Option<u32> {
        let [x, y] = self.edges.get(&e).copied().unwrap_or([NONE; 2]);
        let other = if x == t { y } else { x };
        (other != NONE && other != t).then_some(other)
    }

    /// Bisects until no edge is longer than `target` (to within a relative 1e-12).
    /// Deterministic: triangles are visited in order.
    pub fn refine(&mut self, target: f64) {
        let limit = (target * (1.0 + 1e-12)).powi(2);
        self.limits.iter_mut().for_each(|l| *l = limit);
        self.run((0..self.triangles.len() as u32).rev().collect());
    }

    /// Bisects the triangles of `pending` (taken from its end) until each meets its limit.
    fn run(&mut self, mut pending: Vec<u32>) {
        while let Some(t) = pending.pop() {
            while self.length_squared(self.longest(t)) > self.limits[t as usize] {
                // Walk the propagation path to a terminal edge and halve it.
                let mut current = t;
                let terminal = loop {
                    let e = self.longest(current);
                    match self.across(current, e) {
                        Some(next) if self.longest(next) != e => current = next,
                        _ => break e,
                    }
                };
                let twin = self.twins.remove(&terminal);
                let midpoint = self.split(terminal, None, &mut pending);
                if let Some(twin) = twin {
                    self.twins.remove(&twin);
                    let other = self.split(twin, Some(self.points[midpoint as usize]), &mut pending);
                    // The halves pair up by position: the half from each side's end that
                    // lies where the other side's end does.
                    let at = |b: &Bisection, v: u32| b.points[v as usize];
                    for a in [terminal.0, terminal.1] {
                        let b = if at(self, twin.0) == at(self, a) { twin.0 } else { twin.1 };
                        let (x, y) = (key(a, midpoint), key(b, other));
                        self.twins.insert(x, y);
                        self.twins.insert(y, x);
                    }
                }
            }
        }
    }

    /// Halves edge `e` in each triangle on it (at `at`, or its midpoint); the new
    /// triangles go on `pending`. Returns the new point.
    fn split(&mut self, e: (u32, u32), at: Option<DVec3>, pending: &mut Vec<u32>) -> u32 {
        let (lo, hi) = e;
        let (plo, phi) = (self.points[lo as usize], self.points[hi as usize]);
        let m = self.points.len() as u32;
        self.points.push(at.unwrap_or_else(|| plo.lerp(phi, 0.5)));
        self.parents.push(Some(e));
        let (nlo, nhi) = (self.normals[lo as usize], self.normals[hi as usize]);
        // Equal normals (a flat surface) stay exactly as they are.
        self.normals.push(if nlo == nhi { nlo } else { (nlo + nhi).try_normalize().unwrap_or(nlo) });
        let (tlo, thi) = (self.texcoords[lo as usize], self.texcoords[hi as usize]);
        self.texcoords.push([0.5 * (tlo[0] + thi[0]), 0.5 * (tlo[1] + thi[1])]);
        let on_edge = self.edges.remove(&e).unwrap_or([NONE; 2]);
        for t in on_edge.into_iter().filter(|&t| t != NONE) {
            let tri = self.triangles[t as usize];
            // Rotate so the triangle runs a → b → c with {a, b} the edge.
            let k = (0..3).find(|&k| key(tri[k], tri[(k + 1) % 3]) == e).expect("the edge is the triangle's");
            let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let u = self.triangles.len() as u32;
            self.triangles[t as usize] = [a, m, c];
            self.triangles.push([m, b, c]);
            self.origin.push(self.origin[t as usize]);
            if let Some(d) = &mut self.descendants {
                d[self.origin[t as usize] as usize].push(u);
            }
            self.limits.push(self.limits[t as usize]);
            // Edge b–c moves from t to u; m–c is shared by t and u; a–m is t's, m–b is u's.
            if let Some(slot) = self.edges.get_mut(&key(b, c)) {
                for s in slot.iter_mut().filter(|s| **s == t) {
                    *s = u;
                }
            }
            self.edges.insert(key(m, c), [t, u]);
            for (edge, owner) in [(key(a, m), t), (key(m, b), u)] {
                let slot = self.edges.entry(edge).or_insert([NONE; 2]);
                if slot[0] == NONE {
                    slot[0] = owner;
                } else {
                    slot[1] = owner;
                }
            }
            pending.push(u);
            pending.push(t);
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether every interior edge has two triangles running it in opposite
    /// directions and every edge's point count matches: no T-vertex.
    fn conforming(b: &Bisection) -> bool {
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &b.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        // A T-vertex is a point lying inside another triangle's edge.
        for &(x, y) in directed.keys() {
            if directed.contains_key(&(y, x)) {
                continue;
            }
            let (p, q) = (b.points[x as usize], b.points[y as usize]);
            for (i, r) in b.points.iter().enumerate() {
                if i as u32 != x && i as u32 != y {
                    let along = (*r - p).dot(q - p) / (q - p).length_squared();
                    let off = (*r - p - (q - p) * along).length();
                    if along > 1e-9 && along < 1.0 - 1e-9 && off < 1e-12 {
                        return false;
                    }
                }
            }
        }
        directed.values().all(|&n| n == 1)
    }

    #[test]
    fn refinement_conforms_covers_and_meets_the_target() {
        // A long thin triangle beside a small one sharing an edge.
        let points =
            vec![DVec3::ZERO, DVec3::new(10.0, 0.0, 0.0), DVec3::new(0.0, 1.0, 0.0), DVec3::new(-1.0, 0.5, 0.0)];
        let normals = vec![DVec3::Z; 4];
        let mut b = Bisection::new(points, normals, vec![[0.0; 2]; 4], vec![[0, 1, 2], [0, 2, 3]]);
        b.refine(0.7);
        let area: f64 = b
            .triangles
            .iter()
            .map(|t| {
                let [p, q, r] = t.map(|i| b.points[i as usize]);
                let n = (q - p).cross(r - p);
                assert!(n.z > 0.0, "a triangle flipped");
                0.5 * n.z
            })
            .sum();
        assert!((area - (5.0 + 0.5)).abs() < 1e-12, "area {area}");
        for t in &b.triangles {
            for k in 0..3 {
                let d = b.points[t[k] as usize].distance(b.points[t[(k + 1) % 3] as usize]);
                assert!(d <= 0.7 * (1.0 + 1e-12), "edge {d}");
            }
        }
        assert!(conforming(&b), "a T-vertex");
        // Deterministic.
        let mut again =
            Bisection::new(b.points[..4].to_vec(), vec![DVec3::Z; 4], vec![[0.0; 2]; 4], vec![[0, 1, 2], [0, 2, 3]]);
        again.refine(0.7);
        assert_eq!(again.triangles, b.triangles);
    }

    #[test]
    fn new_points_take_the_mean_of_their_edge_normals() {
        let n0 = DVec3::new(1.0, 0.0, 1.0).normalize();
        let n1 = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let mut b = Bisection::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::new(0.5, 0.1, 0.0)],
            vec![n0, n1, DVec3::Z],
            vec![[0.0, 0.0], [1.0, 0.5], [0.0, 1.0]],
            vec![[0, 1, 2]],
        );
        b.refine(0.6);
        assert_eq!(b.points[3], DVec3::new(0.5, 0.0, 0.0));
        assert_eq!(b.texcoords[3], [0.5, 0.25]);
        assert!((b.normals[3] - DVec3::Z).length() < 1e-15);
    }
}
