//! The receivers of the first pass: every diffuse vertex, with the point at which
//! its form factors are evaluated, and what the shots have given it so far.

use espelho_raycast::offset::{point_error, Endpoint, SurfacePoint};
use espelho_scene::{MaterialKind, Mesh, Scene};
use glam::DVec3;

use crate::form_factor::emitted_radiosity;

/// How far a vertex is moved into its own surface before its form factors are
/// evaluated, as a fraction of the way towards its elements (the mean of their
/// centroids; see `Receivers::new`).
///
/// Where a surface meets another (a floor under a wall) the vertex lies in the other
/// surface's plane, where the point form factor to it is exactly zero, while its
/// limit from inside the receiving surface, what interpolation over the element
/// needs, is not (1/2 at a straight junction). The contour integral is continuous on
/// the front side, so evaluating it this far in gives the limit to about the same
/// fraction; everywhere else it moves the answer by as little. Along a straight
/// junction the limit is the same from every direction; at a corner of the receiving
/// surface it is not, and the direction taken is the bisector of the corner.
pub const LIMIT_OFFSET: f64 = 1e-7;

/// One receiving vertex.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Receiver {
    pub(crate) vertex: u32,
    /// Where its form factors are evaluated (the vertex moved [`LIMIT_OFFSET`] towards
    /// its elements), with its shading normal (its surface's where that is flat; the
    /// interpolated one of a smooth surface, whose cosine the receiver takes) and its
    /// rounding scale.
    pub(crate) point: SurfacePoint,
    /// Where its visibility rays start: the vertex pushed off its surface along the
    /// normal of its faces (their mean, on a curved surface: above every one of them)
    /// and towards its elements by twice its error bound each, so that a vertex on
    /// another surface's plane is not on that surface.
    pub(crate) origin: Endpoint,
    /// A third of the area of its elements: the area its radiosity stands for.
    pub(crate) area: f64,
    pub(crate) reflectance: [f64; 3],
    /// Emitted radiosity E = π L_e of the vertex's surface.
    pub(crate) emission: [f64; 3],
    /// The vertex's surface when it is planar ([`NOT_PLANAR`] when it is curved): no
    /// patch of its own surface can light it ([`crate::shoot::ShotSamples::lights`]).
    pub(crate) planar_surface: u32,
}

/// [`Receiver::planar_surface`] of a vertex of a curved surface.
pub(crate) const NOT_PLANAR: u32 = u32::MAX;

/// The diffuse vertices in vertex order, and the maps between them, vertices and elements.
#[derive(Debug, Clone)]
pub(crate) struct Receivers {
    pub(crate) list: Vec<Receiver>,
    /// For each diffuse element, its vertices' indices in `list`.
    pub(crate) of_element: Vec<Option<[u32; 3]>>,
    /// Each vertex's index in `list` (`u32::MAX` on mirrors).
    pub(crate) of_vertex: Vec<u32>,
}

impl Receivers {
    /// The receivers of `mesh`. Precondition: `mesh` was built from `scene`.
    pub(crate) fn new(scene: &Scene, mesh: &Mesh) -> Receivers {
        // A vertex's error scale is the largest of the elements around it.
        let mut vertex_scale = vec![0.0f64; mesh.positions.len()];
        for (e, element) in mesh.elements.iter().enumerate() {
            for v in element.vertices {
                vertex_scale[v as usize] = vertex_scale[v as usize].max(mesh.attributes.scale[e]);
            }
        }
        // Where each vertex's elements lie from it: the mean of their centroids (the
        // bisector of its surface's angle at a corner), or, where that mean is the vertex
        // itself to within a thousandth (inside a surface), its first element's
        // centroid. And the area it stands for.
        let mut centroid_sum = vec![(DVec3::ZERO, 0u32); mesh.positions.len()];
        let mut first_centroid = vec![None; mesh.positions.len()];
        let mut area = vec![0.0f64; mesh.positions.len()];
        // The faces' normals around each vertex of a curved surface, summed.
        let mut face_normals = vec![DVec3::ZERO; mesh.positions.len()];
        for (e, element) in mesh.elements.iter().enumerate() {
            let c = mesh.centroid(e);
            for v in element.vertices {
                let v = v as usize;
                face_normals[v] += mesh.attributes.normal[e];
                centroid_sum[v].0 += c;
                centroid_sum[v].1 += 1;
                first_centroid[v].get_or_insert(c);
                area[v] += element.area / 3.0;
            }
        }
        let inward = |v: usize| -> Option<DVec3> {
            let p = mesh.positions[v];
            let first = first_centroid[v]? - p;
            let (sum, count) = centroid_sum[v];
            let mean = sum / count as f64 - p;
            Some(if mean.length_squared() > 1e-6 * first.length_squared() { mean } else { first })
        };
        let list = (0..mesh.positions.len() as u32)
            .filter_map(|v| {
                let s = &scene.surfaces[mesh.vertex_surface[v as usize] as usize];
                let m = scene.material_of(s);
                let towards = inward(v as usize).filter(|_| m.kind == MaterialKind::Diffuse)?;
                let p = mesh.positions[v as usize];
                let scale = vertex_scale[v as usize];
                let error = 2.0 * point_error(scale);
                let face_normal = if s.planar { s.normal } else { face_normals[v as usize].normalize_or(s.normal) };
                Some(Receiver {
                    vertex: v,
                    point: SurfacePoint {
                        position: p + LIMIT_OFFSET * towards,
                        normal: mesh.vertex_normal[v as usize],
                        scale,
                    },
                    origin: Endpoint {
                        point: p + (face_normal + towards.normalize_or_zero()) * error,
                        guard: 2.0 * error,
                    },
                    area: area[v as usize],
                    reflectance: m.reflectance,
                    emission: emitted_radiosity(m.emitted_radiance),
                    planar_surface: if s.planar { mesh.vertex_surface[v as usize] } else { NOT_PLANAR },
                })
            })
            .collect::<Vec<Receiver>>();
        let mut of_vertex = vec![u32::MAX; mesh.positions.len()];
        for (i, r) in list.iter().enumerate() {
            of_vertex[r.vertex as usize] = i as u32;
        }
        let of_element = mesh
            .elements
            .iter()
            .map(|e| {
                let ids = e.vertices.map(|v| of_vertex[v as usize]);
                ids.iter().all(|&i| i != u32::MAX).then_some(ids)
            })
            .collect();
        Receivers { list, of_element, of_vertex }
    }

    /// The receiver of vertex `v`. Precondition: `v` is on a diffuse surface.
    #[inline]
    pub(crate) fn of(&self, v: u32) -> &Receiver {
        &self.list[self.of_vertex[v as usize] as usize]
    }

    /// Per-receiver values spread back to one per vertex (zero on mirrors).
    pub(crate) fn to_vertices(&self, vertices: usize, values: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0f64; 3]; vertices];
        for (r, b) in self.list.iter().zip(values) {
            out[r.vertex as usize] = *b;
        }
        out
    }
}

/// What the shots give the receivers, per receiver: the last shot's gain and the radiosity so far.
#[derive(Debug)]
pub(crate) struct Receipts {
    pub(crate) gains: Vec<[f64; 3]>,
    pub(crate) radiosity: Vec<[f64; 3]>,
    /// The part of `radiosity` that arrived straight from emitters (directly or by
    /// way of mirrors), emission excluded: the split of `--direct pixel`.
    pub(crate) direct: Vec<[f64; 3]>,
}

impl Receipts {
    /// Adds `fraction` (per channel) of the last shot's gains to the direct radiosity:
    /// the share of the shot that was its shooter's own emission.
    pub(crate) fn add_direct(&mut self, fraction: [f64; 3], accumulation: crate::settings::Accumulation) {
        for (d, g) in self.direct.iter_mut().zip(&self.gains) {
            for c in 0..3 {
                d[c] = accumulation.store(d[c] + fraction[c] * g[c]);
            }
        }
    }
}

/// What an element gains from its vertices' `gains`: their mean, the area-weighted
/// mean of the linear interpolant over a triangle.
#[inline]
pub(crate) fn mean_vertex_gain(gains: &[[f64; 3]], [x, y, z]: [u32; 3]) -> [f64; 3] {
    mean_gain([gains[x as usize], gains[y as usize], gains[z as usize]])
}

/// The mean of an element's three vertices' gains ([`mean_vertex_gain`]).
#[inline]
pub(crate) fn mean_gain([gx, gy, gz]: [[f64; 3]; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| (gx[c] + gy[c] + gz[c]) / 3.0)
}
