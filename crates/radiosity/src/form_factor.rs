//! The equations of the first pass, one function each (docs/method.md).

use std::f64::consts::PI;

use glam::DVec3;

use crate::links::node_means;
use crate::moments::{BucketTree, MomentTree, MAX_NODES, WEIGHTS};

/// Below this ratio of a triangle's diameter to its distance the contour integral
/// gives way to the differential form (see [`point_to_triangle`]).
///
/// Lambert's sum cancels: its terms are O(d/r) and their sum O((d/r)²), so f64
/// rounding leaves a relative error of about 1e-16/(d/r)², 1e-10 at d/r = 1e-3. The
/// differential form A cos θ_R cos θ_E/(π r²) is off by O((d/r)²), 3e-7 for a disk
/// at d/r = 1e-3. Switching there keeps both sides below 1e-6.
pub const FAR_FIELD_RATIO: f64 = 1e-3;

/// How much nearer than its ratio of diameter to distance a triangle of a patch may be
/// and still be taken without its contour integral, when it lies wholly above the
/// receiver's horizon: to the quadrupole about its centroid where that is at least
/// three diameters off ([`MOMENT_NODE_RATIO`]; a curved patch, whose ratio is
/// [`PATCH_FAR_FIELD_RATIO`]: within 4.5e-4 of the integral at this reach, the unit test
/// `near_triangles_of_a_patch_are_within_a_thousandth_by_their_moments`), otherwise in
/// the differential form split at its edge midpoints into four (a planar patch's
/// corrections, two to three diameters off: within 1.1%). The quarters' diameters are
/// half the triangle's and their centroids within 0.29 of its diameter of its own, so
/// that at 1.8 times the ratio each quarter is within the ratio of its own distance.
/// Four point kernels cost less than a contour integral's arc tangents; sixteen,
/// measured on the Conference Room, no less.
pub const QUARTERS_REACH: f64 = 1.8;

/// The differential form of the triangle `corners` (of unit `emitting_normal` and
/// `area`) split at its edge midpoints into four: Σ over the quarters of
/// (A/4) cos θ_R cos θ_E / (π r²) at each quarter's centroid.
fn quartered(corners: &[DVec3; 3], emitting_normal: DVec3, area: f64, point: DVec3, normal: DVec3) -> f64 {
    let [a, b, c] = *corners;
    let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
    let mut sum = 0.0;
    for [p, q, r] in [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]] {
        let to = (p + q + r) / 3.0 - point;
        let (cr, ce) = (to.dot(normal), -to.dot(emitting_normal));
        if cr > 0.0 && ce > 0.0 {
            let r2 = to.length_squared();
            sum += cr * ce / (r2 * r2);
        }
    }
    sum * area / (4.0 * PI)
}

/// The fewest of its own diameters a triangle of a patch may be from a receiver and
/// still be taken by [`six_point`] in place of the contour integral, when it lies
/// wholly above the receiver's horizon and faces it: there the rule is within 0.1% of
/// the integral (the unit test `near_triangles_of_a_patch_are_within_a_thousandth_by_six_points`),
/// where the quarters are off by several percent.
pub const SIX_POINT_REACH: f64 = 2.0;

/// Dunavant's symmetric rule of degree 4 on a triangle (D. A. Dunavant, "High degree
/// efficient symmetrical Gaussian quadrature rules for the triangle", Int. J. Numer.
/// Meth. Eng. 21, 1985, table I, p = 4): two orbits of three points, each point
/// a·(A + B + C) + (1 − 3a)·corner, with its weight (the weights sum to one).
const DUNAVANT_4: [(f64, f64); 2] = [(0.445948490915965, 0.223381589678011), (0.091576213509771, 0.109951743655322)];

/// The differential form cos θ_R cos θ_E / (π r²) integrated over the triangle
/// `corners` (of unit `emitting_normal` and `area`) by Dunavant's six-point rule
/// ([`DUNAVANT_4`]). Precondition: the triangle lies wholly above the receiver's
/// horizon and faces it, so that no point's kernel clips (cos θ_E is then the same
/// sign at every point, and cos θ_R positive).
fn six_point(corners: &[DVec3; 3], emitting_normal: DVec3, area: f64, point: DVec3, normal: DVec3) -> f64 {
    let sum_of_corners = corners[0] + corners[1] + corners[2];
    // cos θ_E r is the receiver's height over the triangle's plane, the same at every point.
    let height = (point - corners[0]).dot(emitting_normal);
    let mut sum = 0.0;
    for (a, weight) in DUNAVANT_4 {
        for corner in corners {
            let to = a * sum_of_corners + (1.0 - 3.0 * a) * *corner - point;
            let r2 = to.length_squared();
            sum += weight * to.dot(normal) / (r2 * r2);
        }
    }
    sum * height * area / PI
}

/// Within a patch of several triangles, beyond this ratio of a triangle's diameter to
/// its distance each triangle is taken in the differential form (see
/// [`Shooter::form_factor_from`]): its relative error is of order (d/r)², at most
/// 0.5% here (the unit test `far_triangles_of_a_patch_are_within_half_a_percent`), far
/// below the error of taking a patch's radiosity as constant over each element, and
/// it costs no arc tangents.
pub const PATCH_FAR_FIELD_RATIO: f64 = 0.1;

/// In the part of a patch's factor that its triangles' differing radiosities add
/// ([`Shooter::form_factor_from`]), beyond this ratio of a triangle's diameter to its
/// distance the triangle is taken in the differential form: the part is a correction
/// of the exact uniform factor, so its error of order (d/r)² is a fraction of a
/// fraction.
pub const CORRECTION_RATIO: f64 = 1.0 / 3.0;

/// Beyond this ratio of a node's diameter to its distance, a node of a patch's
/// triangles ([`crate::moments`]) is taken as one by its moments, to the quadrupole:
/// the remainder is of order (1/3)³ of the node's part (the unit tests
/// `a_planar_patch_s_corrections_by_the_tree_are_its_triangles_sum` and
/// `a_curved_patch_s_sum_by_the_tree_is_its_triangles_sum`: within 9.6e-4 and 5.9e-4
/// of the sum triangle by triangle, where the dipole alone at 1/6 and 1/10 was within
/// 1.1e-3 and 1.2e-3).
pub const MOMENT_NODE_RATIO: f64 = 1.0 / 3.0;

/// Heights above a plane smaller than this fraction of the coordinates' magnitude
/// are rounding (f64 carries 2.2e-16 of it; the difference of two points, a few ulps).
pub const IN_PLANE_TOLERANCE: f64 = 1e-13;

/// The unoccluded form factor from a differential area at `point`, with unit
/// `normal`, to the triangle `corners` emitting on the side of its unit normal
/// `emitting_normal`: Lambert's contour integral over the part of the triangle
/// above the receiver's tangent plane \[BRW89\], docs/method.md ("Exact unoccluded
/// form factors").
///
/// F = (1/2π) Σᵢ γᵢ n·(Rᵢ × Rᵢ₊₁)/|Rᵢ × Rᵢ₊₁| over the edges of the clipped polygon,
/// γᵢ the angle between the unit rays Rᵢ, Rᵢ₊₁ from `point` to consecutive corners.
/// Zero when `point` is not strictly in front of the triangle's plane or the triangle
/// is wholly below the horizon. Exact to 1e-6 at any distance (the far field by
/// [`FAR_FIELD_RATIO`]). Precondition: `point` is not on the triangle (a receiver
/// touching its shooter is evaluated a little inside its own surface, see
/// `receivers::LIMIT_OFFSET`); visibility is the caller's.
pub fn point_to_triangle(point: DVec3, normal: DVec3, corners: &[DVec3; 3], emitting_normal: DVec3) -> f64 {
    Triangle::new(*corners, emitting_normal).form_factor_from(point, normal)
}

/// An emitting triangle prepared for many [`point_to_triangle`] evaluations (one shot's
/// shooter seen from every receiver): what does not depend on the receiver, once.
#[derive(Debug, Clone, Copy)]
pub struct Triangle {
    pub corners: [DVec3; 3],
    /// Unit normal of the emitting side.
    pub normal: DVec3,
    pub(crate) centroid: DVec3,
    pub(crate) area: f64,
    /// Squared diameter over [`FAR_FIELD_RATIO`]²: the far field starts at this squared distance.
    far_field_squared: f64,
    /// Largest coordinate magnitude of the corners.
    magnitude: f64,
    /// S = ∫_T (y − c)(y − c)ᵀ dA / A about the centroid c, (1/12) Σ (pₖ − c)(pₖ − c)ᵀ
    /// over the corners: its entries (0,0), (0,1), (0,2), (1,1), (1,2), (2,2).
    spread: [f64; 6],
}

impl Triangle {
    pub fn new(corners: [DVec3; 3], normal: DVec3) -> Triangle {
        let diameter_squared = corners[0]
            .distance_squared(corners[1])
            .max(corners[1].distance_squared(corners[2]))
            .max(corners[2].distance_squared(corners[0]));
        let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
        let spread = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
            .map(|(a, b)| corners.iter().map(|&p| (p - centroid)[a] * (p - centroid)[b]).sum::<f64>() / 12.0);
        Triangle {
            corners,
            normal,
            centroid,
            spread,
            area: 0.5 * (corners[1] - corners[0]).cross(corners[2] - corners[0]).length(),
            far_field_squared: diameter_squared / (FAR_FIELD_RATIO * FAR_FIELD_RATIO),
            magnitude: corners.iter().map(|c| c.abs().max_element()).fold(0.0, f64::max),
        }
    }

    /// [`Triangle::form_factor_from`], or the differential form where the triangle's
    /// diameter is less than `ratio` of its distance; a little nearer, within
    /// [`QUARTERS_REACH`] of that, facing the receiver and wholly above its horizon,
    /// the triangle to its quadrupole (at least three diameters off) or the
    /// differential forms of its quarters (nearer), each of which is again within
    /// `ratio`; nearer still, down to [`SIX_POINT_REACH`] diameters and wholly above
    /// the horizon, [`six_point`].
    #[inline]
    pub(crate) fn form_factor_within(&self, point: DVec3, normal: DVec3, ratio: f64) -> f64 {
        let to = self.centroid - point;
        let r2 = to.length_squared();
        // far_field_squared is d²/FAR_FIELD_RATIO²: d² < ratio² r² here.
        let d2 = self.far_field_squared * FAR_FIELD_RATIO * FAR_FIELD_RATIO;
        let reach = ratio * ratio * r2;
        if reach > d2 {
            let (a, b) = (to.dot(normal), -to.dot(self.normal));
            if a <= 0.0 || b <= 0.0 {
                0.0
            } else {
                self.area * a * b / (PI * r2 * r2)
            }
        } else if r2 < SIX_POINT_REACH * SIX_POINT_REACH * d2 {
            self.form_factor_from(point, normal)
        } else if to.dot(self.normal) < 0.0 && self.corners.iter().all(|&c| (c - point).dot(normal) > 0.0) {
            // In front of the triangle and wholly above the horizon: the pieces' and
            // the points' forms do not clip.
            if reach * QUARTERS_REACH.powi(2) > d2 {
                if MOMENT_NODE_RATIO * MOMENT_NODE_RATIO * r2 >= d2 {
                    self.by_moments(to, r2, normal)
                } else {
                    quartered(&self.corners, self.normal, self.area, point, normal)
                }
            } else {
                six_point(&self.corners, self.normal, self.area, point, normal)
            }
        } else {
            self.form_factor_from(point, normal)
        }
    }

    /// The differential form integrated over the triangle to the quadrupole about its
    /// centroid, from a receiver at `to` = centroid − point (`r2` = |to|²) with unit
    /// `normal`: the module [`crate::moments`]' expansion for one triangle of weight
    /// one, whose dipole is zero about its own centroid and whose Mⱼ = A nⱼ S, so that
    /// T = A (t·n) S and R = A S n. Its remainder is of third order in the diameter over
    /// the distance. Precondition: the triangle faces the receiver and lies wholly above
    /// its horizon.
    #[inline]
    fn by_moments(&self, to: DVec3, r2: f64, normal: DVec3) -> f64 {
        let [xx, xy, xz, yy, yz, zz] = self.spread;
        let times = |v: DVec3| {
            DVec3::new(xx * v.x + xy * v.y + xz * v.z, xy * v.x + yy * v.y + yz * v.z, xz * v.x + yz * v.y + zz * v.z)
        };
        let (height, along) = (to.dot(normal), to.dot(self.normal));
        let (s_to, s_n) = (times(to), times(self.normal));
        let inv_r2 = 1.0 / r2;
        let monopole = -height * along;
        let quadrupole = -s_n.dot(normal)
            + 4.0 * inv_r2 * (along * normal.dot(s_to) + height * s_n.dot(to))
            + height * inv_r2 * along * (2.0 * (xx + yy + zz) - 12.0 * inv_r2 * to.dot(s_to));
        self.area * (monopole + quadrupole) / (PI * r2 * r2)
    }

    /// [`point_to_triangle`] from `point` with unit `normal`.
    pub fn form_factor_from(&self, point: DVec3, normal: DVec3) -> f64 {
        let corners = &self.corners;
        // In the triangle's plane to within rounding (a vertex of the shooter's own
        // surface), the point sees it edge-on: nothing, whatever the sign of the rounding.
        let magnitude = point.abs().max_element().max(self.magnitude);
        if (point - corners[0]).dot(self.normal) <= IN_PLANE_TOLERANCE * magnitude {
            return 0.0;
        }
        let relative = corners.map(|c| c - point);
        let heights = relative.map(|r| r.dot(normal));
        if heights.iter().all(|&h| h <= 0.0) {
            return 0.0;
        }
        let clipped = heights.iter().any(|&h| h < 0.0);
        if !clipped {
            let to = self.centroid - point;
            let r2 = to.length_squared();
            if r2 > self.far_field_squared {
                let r = r2.sqrt();
                return self.area * to.dot(normal) / r * (-to.dot(self.normal) / r) / (PI * r2);
            }
        }
        // The part above the tangent plane (Sutherland–Hodgman against one plane: at
        // most four corners), as unit rays from the point.
        let mut rays = [DVec3::ZERO; 4];
        let mut count = 0;
        for i in 0..3 {
            let (j, hi, hj) = ((i + 1) % 3, heights[i], heights[(i + 1) % 3]);
            if hi >= 0.0 {
                rays[count] = relative[i].normalize_or_zero();
                count += 1;
            }
            if (hi >= 0.0) != (hj >= 0.0) {
                let t = hi / (hi - hj);
                let x = relative[i] + t * (relative[j] - relative[i]);
                // On the plane exactly: rounding must not leave it a hair below.
                rays[count] = (x - x.dot(normal) * normal).normalize_or_zero();
                count += 1;
            }
        }
        let sum = contour_sum(normal, &rays[..count]);
        (sum.abs() / (2.0 * PI)).min(1.0)
    }
}

/// Σᵢ γᵢ n·(Rᵢ × Rᵢ₊₁)/|Rᵢ × Rᵢ₊₁| over a closed polygon given as unit rays from the point.
fn contour_sum(normal: DVec3, rays: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    for i in 0..rays.len() {
        sum += edge_term(normal, rays[i], rays[(i + 1) % rays.len()]);
    }
    sum
}

/// One edge's term of Lambert's contour sum, γ n·(a × b)/|a × b|, between the unit rays `a` and `b`.
#[inline]
fn edge_term(normal: DVec3, a: DVec3, b: DVec3) -> f64 {
    let cross = a.cross(b);
    let sine = cross.length();
    if sine > 0.0 {
        angle(sine, a.dot(b)) / sine * normal.dot(cross)
    } else {
        0.0
    }
}

/// A shooting patch, one or more triangles of one surface, prepared for many point
/// form factors: [`point_to_triangle`] summed over its triangles, which on a planar
/// patch wholly above the receiver's horizon is one contour integral over its
/// outline (the interior edges' terms cancel in pairs, \[BRW89\]).
#[derive(Debug, Clone)]
pub struct Shooter {
    pub triangles: Vec<Triangle>,
    /// A planar patch of more than one triangle: its outline.
    outline: Option<Outline>,
    area: f64,
    centroid: DVec3,
    /// The far field of the whole patch starts at this squared distance (see [`FAR_FIELD_RATIO`]).
    far_field_squared: f64,
    /// The largest distance from the centroid to a corner: a sphere holding the patch.
    radius: f64,
    magnitude: f64,
    /// Each triangle's radiosity and their mean, per channel, when they differ
    /// ([`Shooter::new_weighted`]).
    radiosities: Option<(Vec<[f64; 3]>, [f64; 3])>,
    /// A weighted patch's triangles in a tree ([`crate::moments`]): on a planar patch
    /// for the part their differing radiosities add, on a curved one for the whole.
    tree: Option<MomentTree>,
    /// A patch shot by its nodes ([`Shooter::new_nodes`]).
    nodes: Option<Nodes>,
}

/// One node of a patch shot by its nodes ([`Shooter::node_parts`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct NodePart {
    /// The area-weighted centroid of its triangles, their vector area Σ Aᵢ nᵢ and area.
    pub(crate) centroid: DVec3,
    pub(crate) vector_area: DVec3,
    pub(crate) area: f64,
    /// The node's radiosity, per channel.
    pub(crate) radiosity: [f64; 3],
}

/// A patch shot by its nodes: each node of its [`BucketTree`] sends its triangles'
/// mean radiosity (docs/method.md, "Links").
#[derive(Debug, Clone)]
struct Nodes {
    tree: BucketTree,
    /// Each node's radiosity, the area-weighted mean of its triangles', per channel.
    radiosity: Vec<[f64; 3]>,
    /// The patch's area-weighted mean radiosity, per channel.
    mean: [f64; 3],
}

/// The boundary of a planar patch: the edges only one of its triangles uses, each
/// directed as in that triangle (counter-clockwise seen from the front), chained
/// into closed loops (an outer one, one per hole).
#[derive(Debug, Clone)]
struct Outline {
    /// The loops' corners, loop after loop.
    points: Vec<DVec3>,
    /// Each loop's range in `points`.
    loops: Vec<std::ops::Range<usize>>,
    normal: DVec3,
}

/// How far from straight a corner of an outline may turn and still be dropped as a
/// point along a straight side ([`Outline::without_straight_corners`]): the sine of
/// the turn. Subdivided sides are straight to within f64 rounding, some 1e-16.
pub const STRAIGHT_SINE: f64 = 1e-10;

impl Outline {
    /// The boundary of a planar patch's `triangles` (their vertex indices and corner
    /// positions, in patch order), walked into loops: the edges only one triangle
    /// uses, each from its start to its end as that triangle goes round. A loop starts
    /// at the lowest vertex index with an edge left, and from a vertex with several
    /// edges out (two loops touching at a corner) takes the one its triangles gave
    /// last; either way round closes both loops, and the contour sum only needs every
    /// edge once.
    ///
    /// Sorted arrays, not maps: a patch has a few hundred edges, and this runs on
    /// every made shot, on one thread.
    fn of_triangles(vertices: &[[u32; 3]], corners: &[[DVec3; 3]], normal: DVec3) -> Outline {
        let undirected = |a: u32, b: u32| u64::from(a.min(b)) << 32 | u64::from(a.max(b));
        let mut uses: Vec<u64> =
            vertices.iter().flat_map(|t| (0..3).map(move |k| undirected(t[k], t[(k + 1) % 3]))).collect();
        uses.sort_unstable();
        let once = |key: u64| {
            let at = uses.partition_point(|&u| u < key);
            uses.get(at + 1) != Some(&key)
        };
        // Directed boundary edges (start, end, the start's position), by start and
        // then in the order the triangles gave them.
        let mut edges: Vec<(u32, u32, DVec3)> = Vec::new();
        for (t, c) in vertices.iter().zip(corners) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if once(undirected(a, b)) {
                    edges.push((a, b, c[k]));
                }
            }
        }
        edges.sort_by_key(|e| e.0);
        // Each start's run of edges and how many of them are left, taken from the end.
        let mut starts: Vec<(u32, usize, usize)> = Vec::new();
        for (i, e) in edges.iter().enumerate() {
            match starts.last_mut() {
                Some((start, _, left)) if *start == e.0 => *left += 1,
                _ => starts.push((e.0, i, 1)),
            }
        }
        let mut points = Vec::with_capacity(edges.len());
        let mut loops = Vec::new();
        let mut cursor = 0;
        loop {
            while cursor < starts.len() && starts[cursor].2 == 0 {
                cursor += 1;
            }
            let Some(&(start, _, _)) = starts.get(cursor) else { break };
            let first = points.len();
            let mut at = start;
            while let Ok(run) = starts.binary_search_by_key(&at, |s| s.0) {
                let (_, begin, left) = &mut starts[run];
                if *left == 0 {
                    break;
                }
                *left -= 1;
                let (_, to, p) = edges[*begin + *left];
                points.push(p);
                at = to;
                if at == start {
                    break;
                }
            }
            loops.push(first..points.len());
        }
        Outline { points, loops, normal }
    }

    /// The outline without the corners that lie on a straight side between their
    /// neighbours (turning by less than [`STRAIGHT_SINE`], without going back): a side
    /// of a patch cut into elements holds a corner at every element edge, and the
    /// contour sum over a straight side is the sum over its pieces (the angles along
    /// one line add, in one plane through the point), so the factor is the same to
    /// within rounding at a fraction of the arc tangents. A loop left with fewer than
    /// three corners is kept whole.
    fn without_straight_corners(self) -> Outline {
        let mut points = Vec::with_capacity(self.points.len());
        let mut loops = Vec::with_capacity(self.loops.len());
        for range in &self.loops {
            let corners = &self.points[range.clone()];
            let n = corners.len();
            let first = points.len();
            for i in 0..n {
                let (a, b, c) = (corners[(i + n - 1) % n], corners[i], corners[(i + 1) % n]);
                let (ab, bc) = (b - a, c - b);
                let straight = ab.dot(bc) > 0.0
                    && ab.cross(bc).length_squared()
                        <= (STRAIGHT_SINE * STRAIGHT_SINE) * ab.length_squared() * bc.length_squared();
                if !straight {
                    points.push(b);
                }
            }
            if points.len() - first < 3 {
                points.truncate(first);
                points.extend_from_slice(corners);
            }
            loops.push(first..points.len());
        }
        Outline { points, loops, normal: self.normal }
    }

    /// Lambert's contour sum over the loops, each clipped to the receiver's side of
    /// its tangent plane (Sutherland–Hodgman: on a loop that is not convex it leaves
    /// segments along the plane that go back and forth, whose terms cancel, so the
    /// sum is the clipped region's), as in [`Triangle::form_factor_from`].
    fn clipped_form_factor(&self, point: DVec3, normal: DVec3) -> f64 {
        let mut sum = 0.0;
        for range in &self.loops {
            let corners = &self.points[range.clone()];
            let mut first = None;
            let mut previous = DVec3::ZERO;
            let mut emit = |ray: DVec3, sum: &mut f64| {
                match first {
                    None => first = Some(ray),
                    Some(_) => *sum += edge_term(normal, previous, ray),
                }
                previous = ray;
            };
            for i in 0..corners.len() {
                let j = (i + 1) % corners.len();
                let (ri, rj) = (corners[i] - point, corners[j] - point);
                let (hi, hj) = (ri.dot(normal), rj.dot(normal));
                if hi >= 0.0 {
                    emit(ri.normalize_or_zero(), &mut sum);
                }
                if (hi >= 0.0) != (hj >= 0.0) {
                    let x = ri + hi / (hi - hj) * (rj - ri);
                    emit((x - x.dot(normal) * normal).normalize_or_zero(), &mut sum);
                }
            }
            if let Some(first) = first {
                sum += edge_term(normal, previous, first);
            }
        }
        (sum.abs() / (2.0 * PI)).min(1.0)
    }
}

/// A patch's tree of moments ([`crate::moments`]), if it needs one: a planar patch
/// of several triangles (`planar`: it has an outline) for the corrections its
/// triangles' differing `radiosities` add to the mean, a curved one for its whole
/// sum, with the uniform weight alone when the triangles hold one radiosity.
fn weighted_tree(
    triangles: &[Triangle],
    planar: bool,
    radiosities: Option<&(Vec<[f64; 3]>, [f64; 3])>,
) -> Option<MomentTree> {
    if triangles.len() < 2 {
        return None;
    }
    match (planar, radiosities) {
        (true, None) => None,
        (true, Some((b, mean))) => {
            let weights = b.iter().map(|b| [0.0, b[0] - mean[0], b[1] - mean[1], b[2] - mean[2]]).collect();
            Some(MomentTree::new(triangles, weights, MOMENT_NODE_RATIO, CORRECTION_RATIO))
        }
        (false, None) => {
            let weights = vec![[1.0, 0.0, 0.0, 0.0]; triangles.len()];
            Some(MomentTree::new(triangles, weights, MOMENT_NODE_RATIO, PATCH_FAR_FIELD_RATIO))
        }
        (false, Some((b, _))) => {
            let weights = b.iter().map(|b| [1.0, b[0], b[1], b[2]]).collect();
            Some(MomentTree::new(triangles, weights, MOMENT_NODE_RATIO, PATCH_FAR_FIELD_RATIO))
        }
    }
}

impl Shooter {
    /// A patch of the triangles `corners`, each with the unit normal of its emitting
    /// side, given by the indices of its corners in `vertices` (shared corners share
    /// an index). `planar`: all lie in one plane, facing one way.
    /// Precondition: at least one triangle.
    pub fn new(vertices: &[[u32; 3]], corners: &[[DVec3; 3]], normals: &[DVec3], planar: bool) -> Shooter {
        Shooter::build(vertices, corners, normals, planar, None, true)
    }

    /// [`Shooter::new`] with triangle i holding the radiosity `radiosities[i]` (per
    /// channel) where the patch shoots `mean`, their area-weighted mean:
    /// [`Shooter::shot_from`] then sends each triangle's own (which may be negative:
    /// overshooting leaves negative unshot radiosity). Precondition: one radiosity per
    /// triangle.
    pub fn new_weighted(
        vertices: &[[u32; 3]],
        corners: &[[DVec3; 3]],
        normals: &[DVec3],
        planar: bool,
        radiosities: Vec<[f64; 3]>,
        mean: [f64; 3],
    ) -> Shooter {
        Shooter::build(vertices, corners, normals, planar, Some((radiosities, mean)), true)
    }

    /// [`Shooter::new`] for a patch of several triangles shot by its nodes (a
    /// [`BucketTree`]): each node sends the area-weighted mean of `radiosities`
    /// (per triangle, per channel) over its triangles, and
    /// [`Shooter::shot_with_nodes`] gives each node's factor apart, for links
    /// ([`crate::links`]). Precondition: at least two triangles, one radiosity each.
    pub(crate) fn new_nodes(
        vertices: &[[u32; 3]],
        corners: &[[DVec3; 3]],
        normals: &[DVec3],
        planar: bool,
        radiosities: &[[f64; 3]],
    ) -> Shooter {
        // The bucket tree sums a curved patch's uniform factor too: no moment tree.
        let mut shooter = Shooter::build(vertices, corners, normals, planar, None, false);
        let leaf_ratio = if shooter.outline.is_some() { CORRECTION_RATIO } else { PATCH_FAR_FIELD_RATIO };
        let tree = BucketTree::new(&shooter.triangles, MOMENT_NODE_RATIO, leaf_ratio);
        let triangles = shooter.triangles.iter().zip(&tree.bucket_of).zip(radiosities);
        let (by_node, mean) = node_means(tree.count, triangles.map(|((t, &b), r)| (b, t.area, *r)));
        let radiosity = by_node.iter().map(|&(radiosity, _)| radiosity).collect();
        shooter.nodes = Some(Nodes { tree, radiosity, mean });
        shooter
    }

    /// A node shooter's nodes ([`Shooter::new_nodes`]), in node order.
    pub(crate) fn node_parts(&self) -> Option<Vec<NodePart>> {
        let nodes = self.nodes.as_ref()?;
        let geometry = nodes.tree.node_geometry(&self.triangles);
        let parts = geometry.into_iter().zip(&nodes.radiosity);
        Some(
            parts
                .map(|((centroid, vector_area, area), &radiosity)| NodePart { centroid, vector_area, area, radiosity })
                .collect(),
        )
    }

    /// Which node each triangle is in, in the order they were given, and how many
    /// nodes (one triangle: one node).
    pub(crate) fn node_of_triangles(&self) -> (Vec<u8>, usize) {
        match &self.nodes {
            Some(nodes) => (nodes.tree.bucket_of.clone(), nodes.tree.count),
            None => (vec![0; self.triangles.len()], 1),
        }
    }

    /// [`Shooter::shot_from`] for a patch shot by its nodes, with each node's
    /// unoccluded factor into `node_factors` (the rest zero): on a planar patch the
    /// uniform factor by its outline, exact, and the mean plus Σₖ (ΔBₖ − mean) Fₖ; on
    /// a curved one Σₖ Fₖ and Σₖ ΔBₖ Fₖ. A shooter not shot by nodes is one node.
    pub(crate) fn shot_with_nodes(
        &self,
        point: DVec3,
        normal: DVec3,
        node_factors: &mut [f64; MAX_NODES],
    ) -> (f64, [f64; 3]) {
        let Some(nodes) = &self.nodes else {
            let (f, sent) = self.shot_from(point, normal);
            *node_factors = [0.0; MAX_NODES];
            node_factors[0] = f;
            return (f, sent);
        };
        if self.below_horizon(point, normal) {
            *node_factors = [0.0; MAX_NODES];
            return (0.0, [0.0; 3]);
        }
        match &self.outline {
            Some(outline) => {
                let uniform = self.uniform_by_outline(outline, point, normal);
                if uniform == 0.0 {
                    *node_factors = [0.0; MAX_NODES];
                    return (0.0, [0.0; 3]);
                }
                nodes.tree.sum(point, normal, node_factors);
                let mut sent = nodes.mean.map(|m| m * uniform);
                for (f, r) in node_factors.iter().zip(&nodes.radiosity) {
                    for c in 0..3 {
                        sent[c] += (r[c] - nodes.mean[c]) * f;
                    }
                }
                (uniform, sent)
            }
            None => {
                nodes.tree.sum(point, normal, node_factors);
                let mut sent = [0.0; 3];
                let mut uniform = 0.0;
                for (f, r) in node_factors.iter().zip(&nodes.radiosity) {
                    uniform += f;
                    for c in 0..3 {
                        sent[c] += r[c] * f;
                    }
                }
                (uniform, sent)
            }
        }
    }

    /// The shooter of [`Shooter::new`] and its kin: with `moment_tree`, the moment
    /// tree its factors are summed by where it has one (a node shooter sums by its
    /// bucket tree instead).
    fn build(
        vertices: &[[u32; 3]],
        corners: &[[DVec3; 3]],
        normals: &[DVec3],
        planar: bool,
        radiosities: Option<(Vec<[f64; 3]>, [f64; 3])>,
        moment_tree: bool,
    ) -> Shooter {
        let triangles: Vec<Triangle> = corners.iter().zip(normals).map(|(&c, &n)| Triangle::new(c, n)).collect();
        let area: f64 = triangles.iter().map(|t| t.area).sum();
        let centroid = triangles.iter().map(|t| t.centroid * t.area).sum::<DVec3>() / area;
        let diameter_squared = corners.iter().flatten().map(|c| c.distance_squared(centroid)).fold(0.0, f64::max) * 4.0;
        let magnitude = triangles.iter().map(|t| t.magnitude).fold(0.0, f64::max);
        let outline = (planar && triangles.len() > 1)
            .then(|| Outline::of_triangles(vertices, corners, normals[0]).without_straight_corners());
        let tree = if moment_tree { weighted_tree(&triangles, outline.is_some(), radiosities.as_ref()) } else { None };
        Shooter {
            triangles,
            outline,
            area,
            centroid,
            far_field_squared: diameter_squared / (FAR_FIELD_RATIO * FAR_FIELD_RATIO),
            radius: diameter_squared.sqrt() / 2.0,
            magnitude,
            radiosities,
            tree,
            nodes: None,
        }
    }

    /// The area-weighted centroid of the patch's triangles.
    pub fn centroid(&self) -> DVec3 {
        self.centroid
    }

    /// Each triangle's radiosity, per channel, when they hold their own
    /// ([`Shooter::new_weighted`]).
    pub fn radiosities(&self) -> Option<&[[f64; 3]]> {
        self.radiosities.as_ref().map(|(b, _)| b.as_slice())
    }

    /// Whether the triangles hold radiosities of their own ([`Shooter::new_weighted`]).
    pub fn weighted(&self) -> bool {
        self.radiosities.is_some() || self.nodes.is_some()
    }

    /// The unoccluded form factor from a differential area at `point` with unit
    /// `normal` to the whole patch, uniform: Σ [`point_to_triangle`] over its
    /// triangles (the weights ignored). Exact (as [`point_to_triangle`] is) for one
    /// triangle and for a planar patch; on a curved one triangles farther than
    /// [`PATCH_FAR_FIELD_RATIO`] of their diameter are taken in the differential form,
    /// and runs of them by their moments ([`crate::moments`]).
    /// Precondition: `point` is not on the patch.
    pub fn form_factor_from(&self, point: DVec3, normal: DVec3) -> f64 {
        if self.below_horizon(point, normal) {
            return 0.0;
        }
        if let [triangle] = self.triangles.as_slice() {
            // An element alone: exact, as it always was.
            return triangle.form_factor_from(point, normal);
        }
        if let (None, Some(_)) = (&self.outline, &self.nodes) {
            return self.shot_with_nodes(point, normal, &mut [0.0; MAX_NODES]).0;
        }
        match (&self.outline, &self.tree) {
            (Some(outline), _) => self.uniform_by_outline(outline, point, normal),
            (None, Some(tree)) => tree.sum(point, normal)[0],
            (None, None) => {
                self.triangles.iter().map(|t| t.form_factor_within(point, normal, PATCH_FAR_FIELD_RATIO)).sum()
            }
        }
    }

    /// The uniform factor [`Shooter::form_factor_from`] and, per channel, the
    /// radiosity the triangles send, Σ ΔBᵢ F(dA → Tᵢ) (zero unless
    /// [`Shooter::new_weighted`]). On a planar patch it is the mean times the
    /// uniform factor by the outline, exact, plus Σ (ΔBᵢ − mean) F(dA → Tᵢ) with each
    /// triangle beyond [`CORRECTION_RATIO`] in the differential form; on a curved one
    /// the sum over its triangles, each beyond [`PATCH_FAR_FIELD_RATIO`] in that form.
    pub fn shot_from(&self, point: DVec3, normal: DVec3) -> (f64, [f64; 3]) {
        if self.nodes.is_some() {
            return self.shot_with_nodes(point, normal, &mut [0.0; MAX_NODES]);
        }
        let Some((radiosities, mean)) = &self.radiosities else {
            return (self.form_factor_from(point, normal), [0.0; 3]);
        };
        if self.below_horizon(point, normal) {
            return (0.0, [0.0; 3]);
        }
        let sum = |tree: &MomentTree| -> [f64; WEIGHTS] { tree.sum(point, normal) };
        let Some(outline) = &self.outline else {
            let (uniform, sent) = match &self.tree {
                Some(tree) => {
                    let [uniform, r, g, b] = sum(tree);
                    (uniform, [r, g, b])
                }
                None => {
                    // One triangle.
                    let f = self.triangles[0].form_factor_from(point, normal);
                    (f, radiosities[0].map(|b| b * f))
                }
            };
            return (uniform, sent);
        };
        let uniform = self.uniform_by_outline(outline, point, normal);
        if uniform == 0.0 {
            // Behind the patch or wholly below the horizon: every triangle is.
            return (0.0, [0.0; 3]);
        }
        let mut sent = mean.map(|m| m * uniform);
        if let Some(tree) = &self.tree {
            let [_, r, g, b] = sum(tree);
            for (s, correction) in sent.iter_mut().zip([r, g, b]) {
                *s += correction;
            }
        }
        (uniform, sent)
    }

    /// Whether the sphere holding the patch lies wholly below the tangent plane of a
    /// receiver at `point` with unit `normal` (by a relative 1e-9, against rounding):
    /// then every triangle is below its horizon and every factor is zero, as the
    /// contour integrals would find at greater cost.
    #[inline]
    fn below_horizon(&self, point: DVec3, normal: DVec3) -> bool {
        (self.centroid - point).dot(normal) < -(1.0 + 1e-9) * self.radius
    }

    /// The uniform factor of a planar patch of several triangles by its outline.
    fn uniform_by_outline(&self, outline: &Outline, point: DVec3, normal: DVec3) -> f64 {
        let magnitude = point.abs().max_element().max(self.magnitude);
        if (point - outline.points[0]).dot(outline.normal) <= IN_PLANE_TOLERANCE * magnitude {
            return 0.0;
        }
        let mut below = false;
        let mut above = false;
        for &p in &outline.points {
            let h = (p - point).dot(normal);
            below |= h < 0.0;
            above |= h > 0.0;
        }
        if !above {
            0.0
        } else if below {
            outline.clipped_form_factor(point, normal)
        } else {
            self.outline_form_factor(outline, point, normal)
        }
    }

    /// The factor of the whole patch, uniform, by its outline. Precondition: the
    /// patch is planar and wholly above the receiver's horizon.
    fn outline_form_factor(&self, outline: &Outline, point: DVec3, normal: DVec3) -> f64 {
        let to = self.centroid - point;
        let r2 = to.length_squared();
        if r2 > self.far_field_squared {
            let r = r2.sqrt();
            return self.area * to.dot(normal) / r * (-to.dot(outline.normal) / r) / (PI * r2);
        }
        outline.clipped_form_factor(point, normal)
    }
}

/// The angle in [0, π] whose sine is `sine` (non-negative) and cosine `cosine`:
/// `sine.atan2(cosine)` by one `atan`, which measured 15 ns here against atan2's 26
/// (three per receiver and shot).
#[inline]
fn angle(sine: f64, cosine: f64) -> f64 {
    if cosine > 0.0 {
        (sine / cosine).atan()
    } else if cosine < 0.0 {
        std::f64::consts::PI - (sine / -cosine).atan()
    } else {
        std::f64::consts::FRAC_PI_2
    }
}

/// [`point_to_triangle`] over a convex planar polygon, as a fan of triangles.
pub fn point_to_convex_polygon(point: DVec3, normal: DVec3, polygon: &[DVec3], emitting_normal: DVec3) -> f64 {
    (1..polygon.len().saturating_sub(1))
        .map(|i| point_to_triangle(point, normal, &[polygon[0], polygon[i], polygon[i + 1]], emitting_normal))
        .sum()
}

/// Radiosity a receiver vertex gains from a shot, seed Eq. 3 as corrected in
/// docs/method.md ("The gain, Eq. 3 (corrected)"): `ΔB_v = ρ_v · ΔB_shooter · F(dA_v → A_shooter)`, with ρ_v the
/// reflectance of the *receiver* (the seed's ρ₂, the shooter's, is a slip).
pub fn vertex_gain(receiver_reflectance: [f64; 3], shooter_unshot_radiosity: [f64; 3], form_factor: f64) -> [f64; 3] {
    [0, 1, 2].map(|c| receiver_reflectance[c] * shooter_unshot_radiosity[c] * form_factor)
}

/// Exitance of a one-sided Lambertian emitter of radiance `L_e`: E = π L_e.
pub fn emitted_radiosity(emitted_radiance: [f64; 3]) -> [f64; 3] {
    emitted_radiance.map(|l| PI * l)
}

/// Radiance of a Lambertian surface of radiosity B: L = B/π.
pub fn radiance_from_radiosity(radiosity: [f64; 3]) -> [f64; 3] {
    radiosity.map(|b| b / PI)
}

/// The seed's extended delta form factor for one receiver vertex, Eq. 5, 10, 11 and 13:
/// `f = f_DD · ω_min / ω` with `f_DD = cos θ_R cos θ_E / (π r² + A_E)`,
/// `ω = A_E cos θ_E / r²`, `ω_Sk = A_Sk cos θ_Sk / r_Sk²` and ω_min the smallest.
///
/// `r` is the unfolded distance from the vertex back to the shooter's centre,
/// `mirrors` the (area, cos θ_S, unfolded distance to the vertex) of each mirror
/// patch of the chain. When a mirror's solid angle is the smallest this is computed
/// as Eq. 10 does, `cos θ_R/(π r² + A_E) · A_S cos θ_S r²/(A_E r_S²)`, never dividing by
/// cos θ_E (the seed's warning about overflow at grazing shooters).
pub fn paper_form_factor(
    cos_receiver: f64,
    cos_shooter: f64,
    r: f64,
    shooter_area: f64,
    mirrors: &[(f64, f64, f64)],
) -> f64 {
    if cos_receiver <= 0.0 || cos_shooter <= 0.0 {
        return 0.0;
    }
    let r2 = r * r;
    let omega = shooter_area * cos_shooter / r2;
    let omega_mirror = mirrors.iter().map(|&(a, c, d)| a * c.max(0.0) / (d * d)).fold(f64::INFINITY, f64::min);
    if omega <= omega_mirror {
        cos_receiver * cos_shooter / (PI * r2 + shooter_area)
    } else {
        cos_receiver / (PI * r2 + shooter_area) * omega_mirror * r2 / shooter_area
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rectangle [x0, x1] × [z0, z1] at height `c`, facing down, as two triangles' corners.
    fn ceiling_rect(x0: f64, x1: f64, z0: f64, z1: f64, c: f64) -> [DVec3; 4] {
        [DVec3::new(x0, c, z0), DVec3::new(x1, c, z0), DVec3::new(x1, c, z1), DVec3::new(x0, c, z1)]
    }

    #[test]
    fn contour_form_factor_is_exact_under_a_rectangle_at_any_distance() {
        use crate::analytic::parallel_rectangle;
        let (x0, x1, z0, z1) = (-1.0, 2.0, -0.5, 1.0);
        let mut worst: f64 = 0.0;
        for exponent in -9..=6 {
            let c = 10f64.powi(exponent);
            let rect = ceiling_rect(x0, x1, z0, z1, c);
            for (x, z) in [(0.0, 0.0), (0.5, 0.25), (1.99, 0.99), (3.0, 2.0), (-2.0, 0.2), (x0, 0.0), (x1, z1)] {
                let exact = parallel_rectangle(x, z, x0, x1, z0, z1, c);
                let f = point_to_convex_polygon(DVec3::new(x, 0.0, z), DVec3::Y, &rect, -DVec3::Y);
                // The signed sum of Howell's corner terms itself cancels outside a
                // near rectangle's shadow: an absolute floor of 1e-14 there.
                let error = (f - exact).abs() / exact.max(1e-8);
                worst = worst.max(error);
                assert!(error < 1e-6, "c = {c:e} at ({x}, {z}): {f:e} against {exact:e}");
            }
        }
        eprintln!("worst relative error under a rectangle: {worst:.2e}");
    }

    #[test]
    fn touching_a_shooter_gives_the_limit_from_the_front() {
        // A wall triangle in x = 0 with a corner of angle α at the origin, one edge on
        // the floor: from the floor at (h, 0, 0), h → 0, it fills the wedge, F → (1 − cos α)/4.
        for alpha in [0.3f64, 1.0, std::f64::consts::FRAC_PI_2, 2.5] {
            let wall = [DVec3::ZERO, DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, alpha.sin(), alpha.cos())];
            for h in [1e-7, 1e-9] {
                let f = point_to_triangle(DVec3::new(h, 0.0, 0.0), DVec3::Y, &wall, DVec3::X);
                let limit = (1.0 - alpha.cos()) / 4.0;
                assert!((f - limit).abs() < 2e-6, "α = {alpha}, h = {h:e}: {f} against {limit}");
            }
        }
        // Under a ceiling element, touching it: the whole hemisphere.
        let rect = ceiling_rect(-1.0, 1.0, -1.0, 1.0, 1e-9);
        let f = point_to_convex_polygon(DVec3::ZERO, DVec3::Y, &rect, -DVec3::Y);
        assert!((f - 1.0).abs() < 1e-6, "{f}");
        // In the shooter's plane, or behind it: nothing.
        let wall = [DVec3::ZERO, DVec3::Z, DVec3::Y];
        assert_eq!(point_to_triangle(DVec3::new(0.0, 0.0, 2.0), DVec3::Y, &wall, DVec3::X), 0.0);
        assert_eq!(point_to_triangle(DVec3::new(-1e-9, 0.0, 0.0), DVec3::Y, &wall, DVec3::X), 0.0);
        // Inside the triangle and in its plane up to rounding (a vertex of the shooter's
        // own surface, moved into it): nothing, not the whole hemisphere.
        let far = [DVec3::new(500.0, 0.0, 0.0), DVec3::new(600.0, 0.0, 0.0), DVec3::new(500.0, 0.0, 100.0)];
        let inside = DVec3::new(520.0, 3e-14, 20.0);
        assert_eq!(point_to_triangle(inside, DVec3::Y, &far, DVec3::Y), 0.0);
    }

    #[test]
    fn the_part_below_the_horizon_is_clipped() {
        use crate::analytic::point_to_polygon;
        // A wall at x = 1 facing −x, from z = −1 to 1, seen from the origin facing up:
        // only its upper half counts.
        let c = DVec3::new;
        let lower = [c(1.0, -1.0, -1.0), c(1.0, -1.0, 1.0), c(1.0, 1.0, 1.0), c(1.0, 1.0, -1.0)];
        let upper = [c(1.0, 0.0, -1.0), c(1.0, 0.0, 1.0), c(1.0, 1.0, 1.0), c(1.0, 1.0, -1.0)];
        let f = point_to_convex_polygon(DVec3::ZERO, DVec3::Y, &lower, -DVec3::X);
        let exact = point_to_polygon(DVec3::ZERO, DVec3::Y, &upper);
        assert!((f - exact).abs() < 1e-12, "{f} against {exact}");
        // Wholly below: zero.
        let below = [c(1.0, -1.0, -1.0), c(1.0, -1.0, 1.0), c(1.0, -0.5, 1.0)];
        assert_eq!(point_to_triangle(DVec3::ZERO, DVec3::Y, &below, -DVec3::X), 0.0);
    }

    #[test]
    fn the_angle_is_atan2_on_the_upper_half_circle() {
        for i in 0..=1000 {
            let t = std::f64::consts::PI * i as f64 / 1000.0;
            let (s, c) = (t.sin().max(0.0), t.cos());
            assert!((angle(s, c) - s.atan2(c)).abs() < 4e-16 * (1.0 + t), "{t}");
        }
        assert_eq!(angle(1.0, 0.0), std::f64::consts::FRAC_PI_2);
        assert_eq!(angle(1.0, -0.0), std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn gain_uses_the_receiver_reflectance() {
        let g = vertex_gain([0.5, 0.25, 0.0], [2.0, 2.0, 2.0], 0.5);
        assert_eq!(g, [0.5, 0.25, 0.0]);
    }

    #[test]
    fn paper_form_factor_is_eq_10_when_the_mirror_is_the_smaller_aperture() {
        // One mirror: ω_S = A_S cos θ_S / r_S² smaller than ω = A_E cos θ_E / r².
        let (cos_r, cos_e, r, a_e) = (0.8, 0.6, 5.0, 2.0);
        let (a_s, cos_s, r_s) = (0.1, 0.9, 2.0);
        let f = paper_form_factor(cos_r, cos_e, r, a_e, &[(a_s, cos_s, r_s)]);
        let eq10 = cos_r / (PI * r * r + a_e) * a_s * cos_s * r * r / (a_e * r_s * r_s);
        assert!((f - eq10).abs() < 1e-15 * eq10);
        // A huge mirror: the shooter is the smaller aperture, f = f_DD (Eq. 5).
        let f = paper_form_factor(cos_r, cos_e, r, a_e, &[(1e6, cos_s, r_s)]);
        assert!((f - cos_r * cos_e / (PI * r * r + a_e)).abs() < 1e-15);
        // Eq. 13 takes the minimum over a chain.
        let two = paper_form_factor(cos_r, cos_e, r, a_e, &[(a_s, cos_s, r_s), (a_s / 10.0, cos_s, r_s)]);
        assert!((two - eq10 / 10.0).abs() < 1e-15 * eq10);
        // Grazing shooter: finite and zero, no division by cos θ_E.
        assert_eq!(paper_form_factor(cos_r, 0.0, r, a_e, &[(a_s, cos_s, r_s)]), 0.0);
    }

    /// A 4 × 4 grid of unit squares in the plane y = 0 facing down (−y), two triangles
    /// each, without the cells listed in `holes`: vertex ids, corners and normals.
    fn grid_patch(holes: &[(usize, usize)]) -> (Vec<[u32; 3]>, Vec<[DVec3; 3]>, Vec<DVec3>) {
        let id = |i: usize, j: usize| (j * 5 + i) as u32;
        let at = |v: u32| DVec3::new((v % 5) as f64, 0.0, (v / 5) as f64);
        let mut vertices = Vec::new();
        for j in 0..4 {
            for i in 0..4 {
                if holes.contains(&(i, j)) {
                    continue;
                }
                // Counter-clockwise seen from below (−y): a, d, c and a, c, b.
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                vertices.push([a, b, c]);
                vertices.push([a, c, d]);
            }
        }
        let normal = DVec3::new(0.0, -1.0, 0.0);
        // Orient every triangle to face −y.
        for t in vertices.iter_mut() {
            let [p, q, r] = t.map(at);
            if (q - p).cross(r - p).dot(normal) < 0.0 {
                t.swap(1, 2);
            }
        }
        let corners = vertices.iter().map(|t| t.map(at)).collect();
        (vertices.clone(), corners, vec![normal; vertices.len()])
    }

    /// Receiving points below and beside the patch, facing every way: many see it
    /// whole, many cut by their horizon.
    fn probes() -> Vec<(DVec3, DVec3)> {
        let mut out = Vec::new();
        for (k, x) in [-1.5, 0.3, 2.0, 3.7, 6.0].iter().enumerate() {
            for (m, z) in [-0.5, 1.2, 2.5, 5.0].iter().enumerate() {
                for h in [0.05, 0.7, 3.0, 40.0] {
                    let tilt = (k as f64 - 2.0) * 0.6;
                    let turn = (m as f64) * 1.3;
                    let n = DVec3::new(tilt.sin() * turn.cos(), tilt.cos(), tilt.sin() * turn.sin()).normalize();
                    out.push((DVec3::new(*x, -h, *z), n));
                }
            }
        }
        out
    }

    /// The outline walks every edge that one triangle alone uses, once and the way
    /// that triangle goes round, into closed loops: one loop for a patch without
    /// holes, one more per hole, and two holes that touch at a corner (so that the
    /// boundary passes that vertex twice) still give every edge once.
    #[test]
    fn a_patch_s_outline_walks_each_boundary_edge_once_in_closed_loops() {
        let key = |p: DVec3| [p.x, p.z].map(|x| x as i64);
        for (holes, loops) in [(&[][..], 1), (&[(1, 1)][..], 2), (&[(1, 1), (2, 2)][..], 3), (&[(0, 0), (3, 3)][..], 1)]
        {
            let (vertices, corners, normals) = grid_patch(holes);
            let outline = Outline::of_triangles(&vertices, &corners, normals[0]);
            // The boundary, by positions: directed edges that no other triangle uses either way.
            let edges: Vec<([i64; 2], [i64; 2])> =
                corners.iter().flat_map(|c| (0..3).map(move |k| (key(c[k]), key(c[(k + 1) % 3])))).collect();
            let mut boundary: Vec<_> = edges
                .iter()
                .copied()
                .filter(|&(a, b)| edges.iter().filter(|&&e| e == (a, b) || e == (b, a)).count() == 1)
                .collect();
            let mut walked = Vec::new();
            for range in &outline.loops {
                let points = &outline.points[range.clone()];
                for (k, &p) in points.iter().enumerate() {
                    walked.push((key(p), key(points[(k + 1) % points.len()])));
                }
            }
            boundary.sort();
            walked.sort();
            assert_eq!(walked, boundary, "{holes:?}: every boundary edge once, each loop closed");
            // Corner-touching holes may be walked as one loop or two; the count of
            // loops is the holes plus the outer boundary when no two touch.
            let touching = holes.len() == 2 && holes[0].0.abs_diff(holes[1].0) == 1;
            assert!(
                outline.loops.len() == loops || touching && outline.loops.len() == loops - 1,
                "{holes:?}: {} loops",
                outline.loops.len()
            );
        }
    }

    #[test]
    fn a_patch_s_outline_gives_the_sum_of_its_triangles_holes_and_horizons_included() {
        for holes in [&[][..], &[(1, 1), (2, 1)][..], &[(0, 0), (3, 3), (1, 2)][..]] {
            let (vertices, corners, normals) = grid_patch(holes);
            let patch = Shooter::new(&vertices, &corners, &normals, true);
            let mut clipped = 0;
            for (p, n) in probes() {
                let exact: f64 = corners.iter().map(|c| point_to_triangle(p, n, c, normals[0])).sum();
                let f = patch.form_factor_from(p, n);
                assert!((f - exact).abs() <= 1e-12 + 1e-10 * exact, "{holes:?} at {p} facing {n}: {f} against {exact}");
                clipped += corners.iter().flatten().any(|c| (*c - p).dot(n) < 0.0) as usize;
            }
            assert!(clipped > 20, "the probes cut the patch by their horizon often ({clipped})");
        }
    }

    /// The area-weighted mean of `raw` over `corners`, per channel.
    fn mean_of(corners: &[[DVec3; 3]], raw: &[[f64; 3]]) -> [f64; 3] {
        let area_of = |t: &[DVec3; 3]| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
        let area: f64 = corners.iter().map(area_of).sum();
        [0, 1, 2].map(|c| corners.iter().zip(raw).map(|(t, b)| b[c] * area_of(t)).sum::<f64>() / area)
    }

    /// The worst difference between what `a` and `b` send over `probes()`, per channel,
    /// relative to Σ |ΔBᵢ| F(dA → Tᵢ).
    fn worst_between(a: &Shooter, b: &Shooter, corners: &[[DVec3; 3]], raw: &[[f64; 3]], normal: DVec3) -> f64 {
        let mut worst: f64 = 0.0;
        for (p, n) in probes() {
            let (x, y) = (a.shot_from(p, n).1, b.shot_from(p, n).1);
            for c in 0..3 {
                let scale: f64 =
                    corners.iter().zip(raw).map(|(t, r)| (r[c] * point_to_triangle(p, n, t, normal)).abs()).sum();
                if scale > 1e-9 {
                    worst = worst.max((x[c] - y[c]).abs() / scale);
                }
            }
        }
        worst
    }

    #[test]
    fn a_patch_shot_by_its_nodes_sends_what_its_triangles_send_where_each_node_is_uniform() {
        // Sixteen triangles or fewer: each its own node, so any radiosities.
        let (vertices, corners, normals) =
            grid_patch(&[(0, 0), (1, 0), (2, 0), (3, 0), (2, 2), (1, 3), (3, 3), (0, 2)]);
        assert!(corners.len() <= MAX_NODES && corners.len() > 4);
        let raw: Vec<[f64; 3]> =
            corners.iter().map(|c| [1.0 + c[0].x, 2.0 + 3.0 * c[1].z, 0.5 + (c[2].x * c[2].z).sin()]).collect();
        let by_nodes = Shooter::new_nodes(&vertices, &corners, &normals, true, &raw);
        let by_triangles =
            Shooter::new_weighted(&vertices, &corners, &normals, true, raw.clone(), mean_of(&corners, &raw));
        let small = worst_between(&by_nodes, &by_triangles, &corners, &raw, normals[0]);
        // Thirty-two triangles: nodes of several, each uniform.
        let (vertices, corners, normals) = grid_patch(&[]);
        let probe = Shooter::new_nodes(&vertices, &corners, &normals, true, &vec![[1.0; 3]; corners.len()]);
        let (node_of, count) = probe.node_of_triangles();
        assert!(count > 1 && count < corners.len(), "{count} nodes");
        let raw: Vec<[f64; 3]> = node_of.iter().map(|&k| [1.0 + k as f64, 2.0 + (k as f64).sin(), 3.0]).collect();
        let by_nodes = Shooter::new_nodes(&vertices, &corners, &normals, true, &raw);
        let by_triangles =
            Shooter::new_weighted(&vertices, &corners, &normals, true, raw.clone(), mean_of(&corners, &raw));
        let large = worst_between(&by_nodes, &by_triangles, &corners, &raw, normals[0]);
        eprintln!("by nodes against by triangles: {small:.2e} (a node each), {large:.2e} ({count} uniform nodes)");
        // Measured: 3.1e-4 and 2.1e-4 (the trees take different nodes by their moments:
        // the triangle tree takes runs of triangles far off as one, the bucket tree only
        // within a node).
        assert!(small < 1e-3 && large < 1e-3, "{small:.2e}, {large:.2e}");
        // Not uniform within its nodes, the patch by nodes is not the patch by triangles.
        let raw: Vec<[f64; 3]> = corners.iter().map(|c| [1.0 + 3.0 * c[0].x, 1.0, 1.0]).collect();
        let by_nodes = Shooter::new_nodes(&vertices, &corners, &normals, true, &raw);
        let by_triangles =
            Shooter::new_weighted(&vertices, &corners, &normals, true, raw.clone(), mean_of(&corners, &raw));
        assert!(worst_between(&by_nodes, &by_triangles, &corners, &raw, normals[0]) > 1e-2);
    }

    #[test]
    fn a_weighted_patch_is_within_a_percent_of_its_weighted_triangles() {
        let (vertices, corners, normals) = grid_patch(&[(2, 2)]);
        let area: f64 = corners.iter().map(|c| 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length()).sum();
        // Radiosity rising across the patch, thirteenfold.
        let raw: Vec<f64> = corners.iter().map(|c| 1.0 + 3.0 * (c[0].x + c[1].x + c[2].x) / 3.0).collect();
        let power: f64 =
            raw.iter().zip(&corners).map(|(w, c)| w * 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length()).sum();
        let mean = power / area;
        let patch = Shooter::new_weighted(
            &vertices,
            &corners,
            &normals,
            true,
            raw.iter().map(|&b| [b; 3]).collect(),
            [mean; 3],
        );
        let mut worst: f64 = 0.0;
        for (p, n) in probes() {
            let exact: f64 = corners.iter().zip(&raw).map(|(c, b)| b * point_to_triangle(p, n, c, normals[0])).sum();
            if exact > 1e-9 {
                worst = worst.max((patch.shot_from(p, n).1[1] - exact).abs() / exact);
            }
        }
        eprintln!("weighted patch: worst relative error {worst:.2e}");
        assert!(worst < 0.01, "worst relative error {worst}");
    }

    /// Triangles of every shape and tilt, each seen from every side at `reach` times
    /// its distance at [`PATCH_FAR_FIELD_RATIO`] of its diameter (just inside), by
    /// receivers wholly above whose horizon it lies: the worst relative error of
    /// `approximate(triangle, point, normal)` against the contour integral.
    fn worst_against_the_contour(reach: f64, approximate: impl Fn(&Triangle, DVec3, DVec3) -> f64) -> f64 {
        let mut worst: f64 = 0.0;
        for shape in 0..6 {
            let s = shape as f64;
            let corners = [DVec3::ZERO, DVec3::new(1.0, 0.0, 0.1 * s), DVec3::new(0.2 * s, 0.0, 1.0 + 0.3 * s)];
            let normal = (corners[1] - corners[0]).cross(corners[2] - corners[0]).normalize();
            let t = Triangle::new(corners, normal);
            let d = t.far_field_squared.sqrt() * FAR_FIELD_RATIO;
            for k in 0..40 {
                let (a, b) = (0.4 + 2.4 * k as f64 / 40.0, 0.7 * k as f64);
                let dir = DVec3::new(a.sin() * b.cos(), a.cos(), a.sin() * b.sin());
                let dir = if dir.dot(normal) < 0.0 { -dir } else { dir };
                let point = t.centroid + dir * (d / (PATCH_FAR_FIELD_RATIO * reach)) * 1.0001;
                let n = (-dir + DVec3::new(0.3 * (k % 3) as f64 - 0.3, 0.0, 0.2)).normalize();
                let exact = t.form_factor_from(point, n);
                if exact > 0.0 && (t.corners.iter().all(|c| (*c - point).dot(n) > 0.0)) {
                    worst = worst.max((approximate(&t, point, n) - exact).abs() / exact);
                }
            }
        }
        worst
    }

    #[test]
    fn far_triangles_of_a_patch_are_within_half_a_percent() {
        // At exactly PATCH_FAR_FIELD_RATIO of their diameter: the differential form.
        let worst = worst_against_the_contour(1.0, |t, point, n| {
            let approximate = t.form_factor_within(point, n, PATCH_FAR_FIELD_RATIO);
            assert!(approximate != t.form_factor_from(point, n), "the differential form is used");
            approximate
        });
        eprintln!("far triangles: worst relative error {worst:.2e}");
        assert!(worst < 0.005, "worst relative error {worst}");
    }

    #[test]
    fn near_triangles_of_a_patch_are_within_a_thousandth_by_six_points() {
        // At SIX_POINT_REACH diameters (just outside): Dunavant's six points stand in
        // for the contour integral; the quarters there would be off by percents.
        let reach = 1.0 / (PATCH_FAR_FIELD_RATIO * SIX_POINT_REACH);
        let worst = worst_against_the_contour(reach, |t, point, n| {
            let approximate = t.form_factor_within(point, n, PATCH_FAR_FIELD_RATIO);
            assert_eq!(approximate, six_point(&t.corners, t.normal, t.area, point, n), "the six points are used");
            approximate
        });
        let quarters =
            worst_against_the_contour(reach, |t, point, n| quartered(&t.corners, t.normal, t.area, point, n));
        eprintln!("near triangles by six points: worst relative error {worst:.2e} (quarters there {quarters:.2e})");
        assert!(worst < 1e-3, "worst relative error {worst}");
        assert!(quarters > 1e-2, "the quarters would be off there: {quarters}");
    }

    #[test]
    fn near_triangles_of_a_patch_are_within_a_thousandth_by_their_moments() {
        // Just inside QUARTERS_REACH of the ratio a curved patch's triangle is taken to
        // the quadrupole about its centroid, where the quarters were: its remainder is
        // of third order, so it falls about eightfold from three diameters to six.
        let moments = |t: &Triangle, point: DVec3, n: DVec3| {
            t.by_moments(t.centroid - point, (t.centroid - point).length_squared(), n)
        };
        let worst = worst_against_the_contour(QUARTERS_REACH, |t, point, n| {
            let approximate = t.form_factor_within(point, n, PATCH_FAR_FIELD_RATIO);
            assert_eq!(approximate, moments(t, point, n), "the moments are used");
            approximate
        });
        let quarters =
            worst_against_the_contour(QUARTERS_REACH, |t, point, n| quartered(&t.corners, t.normal, t.area, point, n));
        let at = |diameters: f64| 1.0 / (PATCH_FAR_FIELD_RATIO * diameters);
        let (three, six) = (worst_against_the_contour(at(3.0), moments), worst_against_the_contour(at(6.0), moments));
        eprintln!(
            "near triangles by their moments: worst relative error {worst:.2e} (quarters there {quarters:.2e}); {three:.2e} at three diameters, {six:.2e} at six"
        );
        assert!(worst < 1e-3, "worst relative error {worst}");
        assert!(quarters > 2.0 * worst, "the quarters are coarser there ({quarters:.2e})");
        assert!(three / six > 6.0, "the remainder falls as the cube of the distance ({three:.2e} -> {six:.2e})");
    }

    #[test]
    fn a_correction_s_triangles_between_two_and_three_diameters_are_within_two_percent_in_quarters() {
        // A planar patch's corrections take a triangle nearer than three diameters
        // (CORRECTION_RATIO) in quarters down to SIX_POINT_REACH: 2.5 diameters here.
        let worst = worst_against_the_contour(1.0 / (PATCH_FAR_FIELD_RATIO * 2.5), |t, point, n| {
            let approximate = t.form_factor_within(point, n, CORRECTION_RATIO);
            assert_eq!(approximate, quartered(&t.corners, t.normal, t.area, point, n), "the quarters are used");
            approximate
        });
        eprintln!("a correction's triangles in quarters: worst relative error {worst:.2e}");
        assert!(worst < 0.02, "worst relative error {worst}");
    }
}
