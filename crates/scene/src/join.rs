//! Surfaces from connectivity: an OBJ's positions welded where they coincide, and its
//! faces joined into the surfaces the mesher subdivides.
//!
//! Two faces that share an edge (the same two welded vertices, opposite directions,
//! and no third face on it), a material and an OBJ object (`o`/`g`) are joined
//! - into one **planar** surface when they are coplanar (meshed together: no seam
//!   and no T-junction between them);
//! - into one **curved** surface when the edge is smooth: the file's vertex normals
//!   (`vn`) agree at both ends, or, without them, the faces are in one smoothing
//!   group (or none is given) and bend by less than the crease angle.
//!
//! A mirror is joined only where it is coplanar (mirror transport works on planar
//! apertures), but its smooth edges still share vertex normals, which the view pass
//! reflects eye rays about. Every corner gets the normal of its *fan*: the faces
//! around its vertex reached through smooth or coplanar edges. The file's normals
//! where it gave them for the whole fan, else the faces' normals weighted by their
//! angle at the vertex [Thürmer & Wüthrich 1998].
//!
//! Everything here is a sort or a hash over the faces: O(n log n), whatever the mesh.

use std::collections::HashMap;

use glam::DVec3;

use crate::obj::Smoothing;
use crate::{polygon, Material, MaterialKind, Surface};

/// One planar face of the OBJ (or one triangle of a non-planar face), over welded vertices.
#[derive(Debug, Clone)]
pub(crate) struct Facet {
    /// Welded vertex ids of the corners, counter-clockwise seen from the front, none repeated.
    pub ids: Vec<u32>,
    /// Triangulation of the corners (indices into `ids`).
    pub triangles: Vec<[usize; 3]>,
    /// Unit normal of the front face.
    pub normal: DVec3,
    pub area: f64,
    pub material: u32,
    pub object: String,
    pub line: usize,
    pub smoothing: Smoothing,
    /// The file's unit vertex normal at each corner, when it gave one for every corner.
    pub given_normals: Option<Vec<DVec3>>,
    /// Texture coordinates at each corner, where the material has a texture.
    pub texcoords: Option<Vec<[f64; 2]>>,
}

/// Relative weld tolerance: positions closer than this times the scene's bounding-box
/// diagonal are one vertex, unless that would shorten an edge at either by more than
/// [`WELD_EDGE_FRACTION`] of itself. OBJ exporters print six or seven significant
/// digits, so copies of one point differ by up to about 1e-7 of the coordinates;
/// 1e-6 of the diagonal joins those, and the edge limit keeps a small feature of a
/// large scene (a 1e-3 light over a 1e3 floor) as it is.
pub const WELD_TOLERANCE: f64 = 1e-6;

/// Two diffuse faces are coplanar when their normals' dot product is at least this
/// (an angle of 4.5e-4 rad: the rounding of printed coordinates on small faces).
pub const COPLANAR_COSINE: f64 = 1.0 - 1e-7;

/// Mirrors need planes that agree to rounding: the test mirror apertures use.
pub const MIRROR_COPLANAR_COSINE: f64 = 1.0 - 1e-9;

/// Two given vertex normals are the same normal when their dot product is at least this.
const SAME_NORMAL_COSINE: f64 = 1.0 - 1e-6;

/// What joining found, for the log and the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct JoinCounts {
    /// OBJ positions and the vertices they welded into.
    pub positions: usize,
    pub welded: usize,
    /// Planar faces (after non-planar ones were split) and the surfaces made of them.
    pub faces: usize,
    pub surfaces: usize,
    /// Surfaces that are curved (smooth across some edge).
    pub curved: usize,
    /// Shared edges that were a crease (by angle, smoothing group or `vn`), and those
    /// that joined nothing because more than two faces or opposite windings meet there.
    pub creases: usize,
    pub non_manifold: usize,
}

/// Of the edges at a position, the fraction of the shortest within which it may be
/// welded: welding never shortens a face's edge by more than 1% of itself, so a tiny
/// face in a large scene keeps its shape whatever the scene's size.
pub const WELD_EDGE_FRACTION: f64 = 1e-2;

/// Each position's weld limit: [`WELD_EDGE_FRACTION`] of the shortest nonzero edge of
/// the faces (corner index lists) that use it; infinite where no face does.
pub fn weld_limits(positions: &[DVec3], faces: &[&[usize]]) -> Vec<f64> {
    let mut limit = vec![f64::INFINITY; positions.len()];
    for face in faces {
        for k in 0..face.len() {
            let (a, b) = (face[k], face[(k + 1) % face.len()]);
            let d = positions[a].distance(positions[b]) * WELD_EDGE_FRACTION;
            if d > 0.0 {
                limit[a] = limit[a].min(d);
                limit[b] = limit[b].min(d);
            }
        }
    }
    limit
}

/// Welds `positions` closer than `tolerance` and than both their `limits`: returns
/// each position's vertex and the vertices (each at the first position of its
/// cluster). A grid of cells of the tolerance's size makes it linear; the first
/// earlier vertex within reach among the 27 neighbouring cells wins, so the result
/// depends only on the order. Precondition: one limit per position.
pub fn weld(positions: &[DVec3], tolerance: f64, limits: &[f64]) -> (Vec<u32>, Vec<DVec3>) {
    let mut vertices: Vec<DVec3> = Vec::new();
    let mut of_position = Vec::with_capacity(positions.len());
    if tolerance.is_nan() || tolerance <= 0.0 {
        let mut exact: HashMap<[u64; 3], u32> = HashMap::new();
        for p in positions {
            let key = p.to_array().map(|x| (x + 0.0).to_bits());
            let id = *exact.entry(key).or_insert_with(|| {
                vertices.push(*p);
                (vertices.len() - 1) as u32
            });
            of_position.push(id);
        }
        return (of_position, vertices);
    }
    let cell = |p: DVec3| (p / tolerance).floor().as_i64vec3().to_array();
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    // The limit of each vertex: its first position's.
    let mut vertex_limit: Vec<f64> = Vec::new();
    for (i, p) in positions.iter().enumerate() {
        let reach = tolerance.min(limits[i]);
        let [x, y, z] = cell(*p);
        let mut found: Option<u32> = None;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(ids) = grid.get(&[x + dx, y + dy, z + dz]) {
                        for &id in ids {
                            let d = vertices[id as usize].distance(*p);
                            if d <= reach && d <= vertex_limit[id as usize] && found.is_none_or(|f| id < f) {
                                found = Some(id);
                            }
                        }
                    }
                }
            }
        }
        let id = found.unwrap_or_else(|| {
            vertices.push(*p);
            vertex_limit.push(limits[i]);
            let id = (vertices.len() - 1) as u32;
            grid.entry([x, y, z]).or_default().push(id);
            id
        });
        of_position.push(id);
    }
    (of_position, vertices)
}

/// A union-find over `0..n`, joined towards the smaller index so roots are deterministic.
struct Union(Vec<u32>);

impl Union {
    fn new(n: usize) -> Union {
        Union((0..n as u32).collect())
    }

    fn root(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let up = self.0[self.0[i as usize] as usize];
            self.0[i as usize] = up;
            i = up;
        }
        i
    }

    fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        self.0[hi as usize] = lo;
    }
}

/// Joins `facets` over the welded `vertices` into surfaces (see the module's
/// documentation). `crease_cosine` is the cosine of the crease angle: faces that bend
/// by more are never smooth (use a value above 1 to join only coplanar faces).
pub(crate) fn join(
    vertices: &[DVec3],
    facets: &[Facet],
    materials: &[Material],
    crease_cosine: f64,
) -> (Vec<Surface>, JoinCounts) {
    let mut counts = JoinCounts { welded: vertices.len(), faces: facets.len(), ..JoinCounts::default() };
    // (`positions` is the caller's to fill: the OBJ's count, before welding.)
    // Corner c of facet f is corner_base[f] + c.
    let mut corner_base = Vec::with_capacity(facets.len() + 1);
    corner_base.push(0u32);
    for f in facets {
        corner_base.push(corner_base.last().copied().unwrap_or(0) + f.ids.len() as u32);
    }
    // Every polygon edge, sorted by its undirected key: the faces meeting at an edge are adjacent.
    let mut edges: Vec<((u32, u32), u32, u32)> = Vec::with_capacity(corner_base[facets.len()] as usize);
    for (f, facet) in facets.iter().enumerate() {
        let n = facet.ids.len();
        for k in 0..n {
            let (a, b) = (facet.ids[k], facet.ids[(k + 1) % n]);
            edges.push(((a.min(b), a.max(b)), f as u32, k as u32));
        }
    }
    edges.sort_unstable();
    let mut surfaces = Union::new(facets.len());
    let mut corners = Union::new(corner_base[facets.len()] as usize);
    let mut smooth_corner = vec![false; corner_base[facets.len()] as usize];
    let mut curved = vec![false; facets.len()];
    for run in edges.chunk_by(|x, y| x.0 == y.0) {
        let [(_, f, k), (_, g, l)] = match run {
            [x, y] => [*x, *y],
            [_] => continue,
            _ => {
                counts.non_manifold += 1;
                continue;
            }
        };
        let (a, b) = (&facets[f as usize], &facets[g as usize]);
        let (na, nb) = (a.ids.len() as u32, b.ids.len() as u32);
        // Edge k of a runs ids[k] → ids[k+1]; b must run it the other way.
        if a.ids[k as usize] != b.ids[((l + 1) % nb) as usize] {
            counts.non_manifold += 1;
            continue;
        }
        // One material, and texture coordinates that agree at both ends (a seam of
        // the texture is a seam of the mesh).
        let texture_seam = match (&a.texcoords, &b.texcoords) {
            (None, None) => false,
            (Some(ta), Some(tb)) => {
                ta[k as usize] != tb[((l + 1) % nb) as usize] || ta[((k + 1) % na) as usize] != tb[l as usize]
            }
            _ => true,
        };
        // One OBJ object too, so that `[meshing.edges]` by object and the report's
        // object names mean what they say.
        if a.material != b.material || a.object != b.object || texture_seam {
            continue;
        }
        let mirror = materials[a.material as usize].kind == MaterialKind::Mirror;
        let cosine = a.normal.dot(b.normal);
        let coplanar = cosine >= if mirror { MIRROR_COPLANAR_COSINE } else { COPLANAR_COSINE };
        // The corners at the edge's two ends, in a and in b.
        let ends = [
            (corner_base[f as usize] + k, corner_base[g as usize] + (l + 1) % nb),
            (corner_base[f as usize] + (k + 1) % na, corner_base[g as usize] + l),
        ];
        let smooth = !coplanar && smooth_edge(a, b, (k, (k + 1) % na), ((l + 1) % nb, l), cosine, crease_cosine);
        if !coplanar && !smooth {
            counts.creases += 1;
            continue;
        }
        for (p, q) in ends {
            corners.join(p, q);
            if smooth {
                smooth_corner[p as usize] = true;
                smooth_corner[q as usize] = true;
            }
        }
        if coplanar || !mirror {
            surfaces.join(f, g);
            if smooth {
                curved[f as usize] = true;
                curved[g as usize] = true;
            }
        }
    }
    // Each fan's normal: the given normals where every corner of it has one, else the
    // faces' normals weighted by their angle at the vertex.
    let total = corner_base[facets.len()] as usize;
    let mut fan_angle_sum = vec![DVec3::ZERO; total];
    let mut fan_given_sum = vec![DVec3::ZERO; total];
    let mut fan_all_given = vec![true; total];
    let mut fan_smooth = vec![false; total];
    for (f, facet) in facets.iter().enumerate() {
        let n = facet.ids.len();
        for k in 0..n {
            let c = corner_base[f] + k as u32;
            let root = corners.root(c) as usize;
            let p = vertices[facet.ids[k] as usize];
            let (prev, next) =
                (vertices[facet.ids[(k + n - 1) % n] as usize], vertices[facet.ids[(k + 1) % n] as usize]);
            let angle = (prev - p).angle_between(next - p);
            fan_angle_sum[root] += facet.normal * if angle.is_finite() { angle } else { 0.0 };
            match &facet.given_normals {
                Some(given) => fan_given_sum[root] += given[k],
                None => fan_all_given[root] = false,
            }
            fan_smooth[root] |= smooth_corner[c as usize];
        }
    }
    let fan_normal = |root: usize, flat: DVec3| -> DVec3 {
        if !fan_smooth[root] {
            return flat;
        }
        let given = fan_given_sum[root].normalize_or_zero();
        if fan_all_given[root] && given != DVec3::ZERO {
            return given;
        }
        fan_angle_sum[root].try_normalize().unwrap_or(flat)
    };
    // Surfaces in the order of their first face.
    let mut members: Vec<Vec<usize>> = Vec::new();
    let mut slot: HashMap<u32, usize> = HashMap::new();
    for f in 0..facets.len() {
        let root = surfaces.root(f as u32);
        let i = *slot.entry(root).or_insert_with(|| {
            members.push(Vec::new());
            members.len() - 1
        });
        members[i].push(f);
    }
    let mut out = Vec::with_capacity(members.len());
    let mut local: HashMap<u32, usize> = HashMap::new();
    for group in &members {
        let first = &facets[group[0]];
        let is_curved = group.iter().any(|&f| curved[f]);
        let area: f64 = group.iter().map(|&f| facets[f].area).sum();
        let normal = if group.len() == 1 {
            first.normal
        } else {
            group
                .iter()
                .map(|&f| facets[f].normal * facets[f].area)
                .sum::<DVec3>()
                .try_normalize()
                .unwrap_or(first.normal)
        };
        local.clear();
        let mut smooth_fans = false;
        let mut surface_corners = Vec::new();
        let mut normals = Vec::new();
        let mut texcoords = Vec::new();
        let mut triangles = Vec::new();
        for &f in group {
            let facet = &facets[f];
            let index: Vec<usize> = (0..facet.ids.len())
                .map(|k| {
                    let root = corners.root(corner_base[f] + k as u32);
                    *local.entry(root).or_insert_with(|| {
                        surface_corners.push(vertices[facet.ids[k] as usize]);
                        // A flat fan of a planar surface takes the surface's normal
                        // (its faces' differ from it by rounding only).
                        let flat = if is_curved { facet.normal } else { normal };
                        smooth_fans |= fan_smooth[root as usize];
                        normals.push(fan_normal(root as usize, flat));
                        texcoords.push(facet.texcoords.as_ref().map_or([0.0; 2], |t| t[k]));
                        surface_corners.len() - 1
                    })
                })
                .collect();
            triangles.extend(facet.triangles.iter().map(|t| t.map(|i| index[i])));
        }
        // Shading normals where the surface is curved, or where a planar one (a mirror
        // facet) has smooth neighbours.
        let shaded = is_curved || smooth_fans;
        let mut surface = Surface {
            corners: surface_corners,
            triangles,
            normal,
            area,
            material: first.material,
            object: first.object.clone(),
            line: first.line,
            outline: group.len() == 1,
            planar: !is_curved,
            shading_normals: shaded.then_some(normals),
            texcoords: first.texcoords.is_some().then_some(texcoords),
        };
        if group.len() == 2 && !is_curved {
            as_quad(&mut surface);
        }
        counts.curved += usize::from(is_curved);
        out.push(surface);
    }
    counts.surfaces = out.len();
    (out, counts)
}

/// Whether the shared edge of facets `a` (corners `ka` at its ends) and `b` (corners
/// `kb` at the same ends) is smooth: `vn` decides where both faces give it; else the
/// smoothing groups must allow it and the faces bend by less than the crease angle.
fn smooth_edge(a: &Facet, b: &Facet, ka: (u32, u32), kb: (u32, u32), cosine: f64, crease_cosine: f64) -> bool {
    if let (Some(na), Some(nb)) = (&a.given_normals, &b.given_normals) {
        let same = |i: u32, j: u32| na[i as usize].dot(nb[j as usize]) >= SAME_NORMAL_COSINE;
        return same(ka.0, kb.0) && same(ka.1, kb.1);
    }
    let groups = match (a.smoothing, b.smoothing) {
        (Smoothing::Off, _) | (_, Smoothing::Off) => false,
        (Smoothing::Group(x), Smoothing::Group(y)) => x == y,
        _ => true,
    };
    groups && cosine >= crease_cosine
}

/// A planar surface of two triangles that make a convex quadrilateral becomes that
/// quadrilateral (corners in order around it), which the mesher lays a grid over:
/// exporters that triangulate quads then mesh as the quads did.
fn as_quad(surface: &mut Surface) {
    let [t, u] = match surface.triangles.as_slice() {
        [t, u] => [*t, *u],
        _ => return,
    };
    if surface.corners.len() != 4 {
        return;
    }
    // The corner of u not in t goes between the two corners of t's shared edge.
    let Some(&extra) = u.iter().find(|c| !t.contains(c)) else { return };
    for k in 0..3 {
        let (p, q, r) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
        if u.contains(&p) && u.contains(&q) {
            // t runs p → q → r; around both triangles the edge p → q becomes p → extra → q.
            let order = [p, extra, q, r];
            let points: Vec<DVec3> = order.iter().map(|&i| surface.corners[i]).collect();
            if polygon::is_convex(&points, surface.normal) {
                let normals = surface.shading_normals.as_ref().map(|n| order.iter().map(|&i| n[i]).collect());
                let texcoords = surface.texcoords.as_ref().map(|t| order.iter().map(|&i| t[i]).collect());
                surface.corners = points;
                surface.triangles = vec![[0, 1, 2], [0, 2, 3]];
                surface.shading_normals = normals;
                surface.texcoords = texcoords;
                surface.outline = true;
            }
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weld_joins_copies_within_the_tolerance_and_keeps_the_first() {
        let p =
            [DVec3::ZERO, DVec3::X, DVec3::new(1e-9, 0.0, 0.0), DVec3::new(1.0, 0.0, 2e-9), DVec3::new(0.5, 0.0, 0.0)];
        let free = [f64::INFINITY; 5];
        let (of, v) = weld(&p, 1e-8, &free);
        assert_eq!(of, vec![0, 1, 0, 1, 2]);
        assert_eq!(v, vec![DVec3::ZERO, DVec3::X, DVec3::new(0.5, 0.0, 0.0)]);
        // Across a cell boundary.
        let (of, _) = weld(&[DVec3::new(-1e-10, 0.0, 0.0), DVec3::new(1e-10, 0.0, 0.0)], 1e-8, &free[..2]);
        assert_eq!(of, vec![0, 0]);
        let (of, _) = weld(&p, 0.0, &free);
        assert_eq!(of, vec![0, 1, 2, 3, 4]);
        // A face smaller than the tolerance keeps its corners.
        let tiny = [DVec3::ZERO, DVec3::new(1e-9, 0.0, 0.0), DVec3::new(0.0, 1e-9, 0.0)];
        let limits = weld_limits(&tiny, &[&[0, 1, 2]]);
        assert_eq!(weld(&tiny, 1e-8, &limits).0, vec![0, 1, 2]);
    }
}
