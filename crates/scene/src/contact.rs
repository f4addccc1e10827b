//! Contact lines \[BMSW91\]: a planar receiving surface is split along the footprint
//! of anything that touches it or stands within a small distance of it (a block on
//! the floor, a light just under the ceiling, a mirror tile on the floor), so that no
//! element straddles the lit floor and the dark one under the block
//! (docs/method.md, "Contact lines").
//!
//! A footprint is a closed loop of other surfaces' edges that lie in front of the
//! receiving surface, within the contact distance of its plane, and strictly inside
//! its outline. The
//! surface is triangulated with those loops as constraints (a constrained Delaunay
//! triangulation, refined to angles of at least 25°, by `spade`) and becomes pieces:
//! the part outside every loop and the part inside each. The pieces keep the surface's
//! index, material and name but not its vertices: nothing interpolates across a
//! contact line. Surfaces without an outline, curved, textured or with shading
//! normals are left whole, and so is any surface whose loops cross one another.

use std::collections::{BTreeMap, HashMap};

use glam::{DVec2, DVec3};
use spade::{AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation};

use crate::{MaterialKind, Scene, Surface};

/// The contact distance, as a fraction of the receiving surface's element edge: an
/// edge this close to its plane is a contact line. The built-in scene's light hangs
/// 0.1 mm under the ceiling and its mirror tiles lie 1 mm above the floor and the
/// block, against elements of 60 mm; a tenth of an element is well below anything
/// the mesh could resolve as a gap.
pub const CONTACT_DISTANCE_FRACTION: f64 = 0.1;

/// The contact distance, as a fraction of the touching edge's own length: what
/// stands off a surface by more than this of its own size casts a shadow that opens
/// gradually (a card 1 above a floor of 1000-wide elements is not a contact, however
/// coarse the floor). The tile's 1 mm is 0.5% of its 200 mm edges, the light's 0.1 mm
/// under 0.1%.
pub const CONTACT_LENGTH_FRACTION: f64 = 0.02;

/// Most contact segments on one surface: beyond, the surface is left whole (the
/// loops are checked against each other, which is quadratic).
const MAX_SEGMENTS: usize = 4096;

/// The grid of in-plane coordinates, per unit of the surface's size ([`Frame`]).
const GRID: f64 = (1u64 << 40) as f64;

/// The smallest angle of the constrained triangulation, in degrees.
const MIN_ANGLE_DEGREES: f64 = 25.0;

/// Each surface's pieces when contact lines split it, `None` when they do not.
/// `edges[s]` is surface s's element edge. Precondition: one edge per surface.
pub fn split_all(scene: &Scene, edges: &[f64]) -> Vec<Option<Vec<Surface>>> {
    let found = Found::new(scene);
    (0..scene.surfaces.len())
        .map(|index| {
            let (frame, outline, loops) = found.loops(scene, index, edges[index])?;
            triangulate(&scene.surfaces[index], &frame, &outline, &loops, edges[index])
        })
        .collect()
}

/// Every surface's contact lines as closed loops in its plane, in scene space (none
/// where it has none or is not split): what [`split_all`] cuts along, for measuring
/// the error along them. Precondition: one edge per surface.
pub fn footprints(scene: &Scene, edges: &[f64]) -> Vec<Vec<Vec<DVec3>>> {
    let found = Found::new(scene);
    (0..scene.surfaces.len())
        .map(|index| match found.loops(scene, index, edges[index]) {
            Some((frame, _, loops)) => loops.iter().map(|l| l.iter().map(|&q| frame.point(q)).collect()).collect(),
            None => Vec::new(),
        })
        .collect()
}

/// What the search for contact lines reads of every surface, once: a receiver tests
/// its neighbours' boundaries many times.
struct Found {
    boxes: Vec<(DVec3, DVec3)>,
    boundaries: Vec<Vec<(DVec3, DVec3)>>,
}

impl Found {
    fn new(scene: &Scene) -> Found {
        Found {
            boxes: scene.surfaces.iter().map(|s| bounds(&s.corners)).collect(),
            boundaries: scene.surfaces.iter().map(boundary_edges).collect(),
        }
    }

    /// Surface `index`'s frame, outline in it, and contact loops, when it has loops
    /// that do not cross.
    fn loops(&self, scene: &Scene, index: usize, edge: f64) -> Option<(Frame, Vec<DVec2>, Vec<Vec<DVec2>>)> {
        let surface = &scene.surfaces[index];
        if !splittable(scene, surface) {
            return None;
        }
        let distance = CONTACT_DISTANCE_FRACTION * edge;
        let frame = Frame::of(surface);
        let outline: Vec<DVec2> = surface.corners.iter().map(|&p| frame.local(p)).collect();
        let margin = 1e-9;
        let (lo, hi) = self.boxes[index];
        let mut segments = Vec::new();
        for (other, boundary) in self.boundaries.iter().enumerate() {
            let (olo, ohi) = self.boxes[other];
            let apart = (0..3).any(|a| olo[a] > hi[a] + distance || ohi[a] < lo[a] - distance);
            if other == index || apart {
                continue;
            }
            for &(a, b) in boundary {
                // Close to the plane for the receiving elements and for the edge
                // itself, and on its front (what lies behind a surface casts nothing
                // on it), to within rounding.
                let near = distance.min(CONTACT_LENGTH_FRACTION * a.distance(b));
                let behind = -1e-9 * frame.size;
                let (ha, hb) = (frame.height(a), frame.height(b));
                if ha > near || hb > near || ha < behind || hb < behind {
                    continue;
                }
                let (a2, b2) = (frame.local(a), frame.local(b));
                if strictly_inside(&outline, a2, margin) && strictly_inside(&outline, b2, margin) {
                    segments.push((a2, b2));
                }
            }
        }
        if segments.is_empty() || segments.len() > MAX_SEGMENTS {
            return None;
        }
        let loops = closed_loops(&segments, margin);
        if loops.is_empty() || crossing(&loops) {
            return None;
        }
        Some((frame, outline, loops))
    }
}

/// A planar diffuse outlined surface without per-corner attributes.
fn splittable(scene: &Scene, s: &Surface) -> bool {
    s.planar
        && s.outline
        && s.shading_normals.is_none()
        && s.texcoords.is_none()
        && scene.material_of(s).kind == MaterialKind::Diffuse
        && s.corners.len() >= 3
}

/// A surface's boundary: consecutive corners of its outline, else the edges only one
/// of its triangles uses.
fn boundary_edges(s: &Surface) -> Vec<(DVec3, DVec3)> {
    if s.outline {
        return (0..s.corners.len()).map(|i| (s.corners[i], s.corners[(i + 1) % s.corners.len()])).collect();
    }
    let mut uses: HashMap<(usize, usize), u32> = HashMap::new();
    for t in &s.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut edges: Vec<(usize, usize)> = uses.into_iter().filter(|&(_, n)| n == 1).map(|(e, _)| e).collect();
    edges.sort_unstable();
    edges.into_iter().map(|(a, b)| (s.corners[a], s.corners[b])).collect()
}

fn bounds(points: &[DVec3]) -> (DVec3, DVec3) {
    points.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)))
}

/// A planar surface's frame: its first corner, two axes in its plane and its normal.
/// In-plane coordinates are in units of the surface's size, on a grid of 2⁻⁴⁰ of it:
/// the same surface in other units gives the triangulation the very same numbers, so
/// the mesh (and the order of its elements) does not depend on the units.
struct Frame {
    origin: DVec3,
    u: DVec3,
    v: DVec3,
    normal: DVec3,
    size: f64,
}

impl Frame {
    fn of(s: &Surface) -> Frame {
        let (n, u) = (s.normal, s.in_plane_axis());
        Frame { origin: s.corners[0], u, v: n.cross(u), normal: n, size: crate::polygon::size(&s.corners) }
    }

    fn local(&self, p: DVec3) -> DVec2 {
        let d = (p - self.origin) / self.size;
        let grid = |x: f64| (x * GRID).round() / GRID;
        DVec2::new(grid(d.dot(self.u)), grid(d.dot(self.v)))
    }

    fn height(&self, p: DVec3) -> f64 {
        (p - self.origin).dot(self.normal)
    }

    /// The point of the plane at local coordinates `q`.
    fn point(&self, q: DVec2) -> DVec3 {
        self.origin + (q.x * self.size) * self.u + (q.y * self.size) * self.v
    }
}

/// Whether `p` is inside the polygon `outline` and farther than `margin` from its edges.
fn strictly_inside(outline: &[DVec2], p: DVec2, margin: f64) -> bool {
    let n = outline.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        if segment_distance(p, a, b) <= margin {
            return false;
        }
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

fn segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let t = if d.length_squared() > 0.0 { ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + t * d)
}

/// The segments' closed loops: endpoints within `tolerance` are one point, repeated
/// segments count once, and only components whose every point has two segments (a
/// simple closed chain) are kept, each in order.
fn closed_loops(segments: &[(DVec2, DVec2)], tolerance: f64) -> Vec<Vec<DVec2>> {
    let mut points: Vec<DVec2> = Vec::new();
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let cell = |p: DVec2| ((p.x / tolerance).floor() as i64, (p.y / tolerance).floor() as i64);
    let mut id = |p: DVec2, points: &mut Vec<DVec2>| -> usize {
        let (cx, cy) = cell(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(ids) = grid.get(&(cx + dx, cy + dy)) {
                    if let Some(&i) = ids.iter().find(|&&i| points[i].distance(p) <= tolerance) {
                        return i;
                    }
                }
            }
        }
        points.push(p);
        grid.entry((cx, cy)).or_default().push(points.len() - 1);
        points.len() - 1
    };
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for &(a, b) in segments {
        let (i, j) = (id(a, &mut points), id(b, &mut points));
        if i != j {
            edges.push((i.min(j), i.max(j)));
        }
    }
    edges.sort_unstable();
    edges.dedup();
    let mut adjacent: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &(i, j) in &edges {
        adjacent.entry(i).or_default().push(j);
        adjacent.entry(j).or_default().push(i);
    }
    let mut used = vec![false; points.len()];
    let mut loops = Vec::new();
    for (&start, _) in adjacent.iter() {
        if used[start] {
            continue;
        }
        // Walk the component; it is a loop when every point on it has two neighbours.
        let mut chain = vec![start];
        used[start] = true;
        let mut simple = adjacent[&start].len() == 2;
        let (mut previous, mut at) = (start, adjacent[&start][0]);
        while at != start {
            simple &= adjacent[&at].len() == 2;
            if used[at] || !simple {
                simple = false;
                break;
            }
            used[at] = true;
            chain.push(at);
            let next = adjacent[&at].iter().copied().find(|&n| n != previous).unwrap_or(previous);
            (previous, at) = (at, next);
        }
        if simple && chain.len() >= 3 {
            let polygon: Vec<DVec2> = chain.iter().map(|&i| points[i]).collect();
            if signed_area(&polygon).abs() > tolerance * tolerance {
                loops.push(polygon);
            }
        }
    }
    loops
}

fn signed_area(polygon: &[DVec2]) -> f64 {
    let n = polygon.len();
    0.5 * (0..n).map(|i| polygon[i].perp_dot(polygon[(i + 1) % n])).sum::<f64>()
}

/// Whether any two edges of the loops cross or touch away from a shared corner.
fn crossing(loops: &[Vec<DVec2>]) -> bool {
    let edges: Vec<(DVec2, DVec2)> =
        loops.iter().flat_map(|l| (0..l.len()).map(move |i| (l[i], l[(i + 1) % l.len()]))).collect();
    for i in 0..edges.len() {
        for j in i + 1..edges.len() {
            let ((a, b), (c, d)) = (edges[i], edges[j]);
            if a == c || a == d || b == c || b == d {
                continue;
            }
            let orient = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
            let (d1, d2) = (orient(c, d, a), orient(c, d, b));
            let (d3, d4) = (orient(a, b, c), orient(a, b, d));
            if d1 * d2 <= 0.0 && d3 * d4 <= 0.0 {
                return true;
            }
        }
    }
    false
}

/// One piece of a split surface as its triangles are gathered: its corners, each
/// triangulation vertex's index among them, its triangles.
#[derive(Default)]
struct Piece {
    corners: Vec<DVec3>,
    index: HashMap<usize, usize>,
    triangles: Vec<[usize; 3]>,
}

/// The constrained triangulation of `outline` with `loops` as constraints, refined,
/// cut into the piece outside every loop and one piece inside each. `None` when the
/// triangulation cannot be made.
fn triangulate(
    surface: &Surface,
    frame: &Frame,
    outline: &[DVec2],
    loops: &[Vec<DVec2>],
    edge: f64,
) -> Option<Vec<Surface>> {
    let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::new();
    let constrain = |polygon: &[DVec2], cdt: &mut ConstrainedDelaunayTriangulation<Point2<f64>>| -> Option<()> {
        let handles: Vec<_> =
            polygon.iter().map(|p| cdt.insert(Point2::new(p.x, p.y)).ok()).collect::<Option<Vec<_>>>()?;
        for i in 0..handles.len() {
            let (a, b) = (handles[i], handles[(i + 1) % handles.len()]);
            if a != b && !cdt.can_add_constraint(a, b) {
                return None;
            }
            cdt.add_constraint(a, b);
        }
        Some(())
    };
    constrain(outline, &mut cdt)?;
    for l in loops {
        constrain(l, &mut cdt)?;
    }
    // Triangles no larger than the equilateral one of the element edge: the mesher's
    // bisection then brings every edge to it.
    let max_area = 3f64.sqrt() / 4.0 * (edge / frame.size).powi(2);
    // Every face is refined (spade's "outer" faces would include the footprints,
    // enclosed by two constraint loops); faces outside the outline are dropped below.
    cdt.refine(
        RefinementParameters::<f64>::new()
            .keep_constraint_edges()
            .with_angle_limit(AngleLimit::from_deg(MIN_ANGLE_DEGREES))
            .with_max_allowed_area(max_area),
    );
    let areas: Vec<f64> = loops.iter().map(|l| signed_area(l).abs()).collect();
    // Piece 0 is outside every loop; piece k + 1 inside loop k (the smallest that holds it).
    let mut pieces: Vec<Piece> = (0..=loops.len()).map(|_| Piece::default()).collect();
    for face in cdt.inner_faces() {
        let vertices = face.vertices();
        let p = vertices.map(|v| DVec2::new(v.position().x, v.position().y));
        let centroid = (p[0] + p[1] + p[2]) / 3.0;
        if !strictly_inside(outline, centroid, 0.0) {
            continue;
        }
        let piece = (0..loops.len())
            .filter(|&k| strictly_inside(&loops[k], centroid, 0.0))
            .min_by(|&a, &b| areas[a].total_cmp(&areas[b]))
            .map_or(0, |k| k + 1);
        let Piece { corners, index, triangles } = &mut pieces[piece];
        let mut t = [0usize; 3];
        for (k, v) in vertices.iter().enumerate() {
            let key = v.fix().index();
            t[k] = *index.entry(key).or_insert_with(|| {
                corners.push(frame.point(p[k]));
                corners.len() - 1
            });
        }
        // Counter-clockwise in (u, v), whose cross product is the normal: seen from the front.
        if (p[1] - p[0]).perp_dot(p[2] - p[0]) < 0.0 {
            t.swap(1, 2);
        }
        triangles.push(t);
    }
    let made: Vec<Surface> = pieces
        .into_iter()
        .filter(|piece| !piece.triangles.is_empty())
        .map(|Piece { corners, triangles, .. }| {
            let area = triangles
                .iter()
                .map(|t| 0.5 * (corners[t[1]] - corners[t[0]]).cross(corners[t[2]] - corners[t[0]]).length())
                .sum();
            Surface { corners, triangles, area, outline: false, ..surface.clone() }
        })
        .collect();
    (made.len() > 1).then_some(made)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_chain_into_closed_loops_and_open_chains_are_dropped() {
        let p = DVec2::new;
        let square = [p(1.0, 1.0), p(2.0, 1.0), p(2.0, 2.0), p(1.0, 2.0)];
        let mut segments: Vec<(DVec2, DVec2)> = (0..4).map(|i| (square[i], square[(i + 1) % 4])).collect();
        // The same loop again, reversed and a hair off (another surface's edges), and an open chain.
        segments.extend((0..4).map(|i| (square[(i + 1) % 4] + p(1e-13, 0.0), square[i])));
        segments.push((p(3.0, 3.0), p(4.0, 3.0)));
        segments.push((p(4.0, 3.0), p(4.0, 4.0)));
        let loops = closed_loops(&segments, 1e-9);
        assert_eq!(loops.len(), 1);
        assert_eq!(loops[0].len(), 4);
        assert!((signed_area(&loops[0]).abs() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn crossing_loops_are_found() {
        let p = DVec2::new;
        let a = vec![p(0.0, 0.0), p(2.0, 0.0), p(2.0, 2.0), p(0.0, 2.0)];
        let b = vec![p(1.0, 1.0), p(3.0, 1.0), p(3.0, 3.0), p(1.0, 3.0)];
        let c = vec![p(5.0, 5.0), p(6.0, 5.0), p(6.0, 6.0)];
        assert!(crossing(&[a.clone(), b]));
        assert!(!crossing(&[a, c]));
    }
}
