//! Subdivision of surfaces into triangular elements no longer than a target edge.
//!
//! Within a surface the mesh is conforming (no T-junctions) and vertices are
//! shared; across surfaces nothing is shared, since a vertex carries one
//! surface's normal and reflectance. A surface split along contact lines
//! ([`crate::contact`]) is meshed piece by piece, each piece conforming and sharing
//! no vertex with the others: a contact line's vertices exist once per side. A convex
//! quadrilateral gets a grid; a surface of triangles alike in size a uniform split of
//! each; any other (contact pieces among them) its triangles refined by longest-edge
//! bisection ([`crate::bisect`]). Elements are grouped into shooting patches
//! ([`crate::patch`]) once meshed.

use std::collections::HashMap;
use std::ops::Range;

use glam::DVec3;

use crate::{MaterialKind, Scene, Surface};

/// Target edge lengths, in scene units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MeshSettings {
    /// Longest element edge on diffuse surfaces.
    pub max_edge: f64,
    /// Longest element edge on mirrors.
    pub mirror_max_edge: f64,
    /// Longest side of a shooting patch's grid cell ([`crate::patch`]); zero: every
    /// diffuse element shoots for itself.
    pub patch_edge: f64,
    /// Most elements in one shooting patch: a cell that holds more is cut into runs
    /// ([`crate::patch`]). At least 1.
    pub patch_elements: usize,
    /// Whether planar surfaces are split along contact lines ([`crate::contact`]).
    pub contact_lines: bool,
}

impl MeshSettings {
    /// Elements no longer than `max_edge` (`mirror_max_edge` on mirrors), each its own shooter.
    pub fn elements(max_edge: f64, mirror_max_edge: f64) -> MeshSettings {
        MeshSettings {
            max_edge,
            mirror_max_edge,
            patch_edge: 0.0,
            patch_elements: crate::patch::PATCH_ELEMENTS,
            contact_lines: false,
        }
    }
}

/// A triangular element: corners in counter-clockwise order seen from the front.
#[derive(Debug, Clone, Copy)]
pub struct Element {
    pub vertices: [u32; 3],
    pub surface: u32,
    pub area: f64,
}

/// What every pass reads of each element, in one table built with the mesh and
/// borrowed by the first pass, the view pass, the path tracer, mirror transport and
/// adaptation alike (indexed by element).
#[derive(Debug, Clone, Default)]
pub struct ElementAttributes {
    /// Unit normal of the element's front face: its surface's on a planar surface, its
    /// own on a curved one. Rays are offset along it.
    pub normal: Vec<DVec3>,
    /// Whether the element is shaded with its vertices' normals ([`Mesh::shading_normal`]).
    pub smooth: Vec<bool>,
    /// The element's texture, as an index into [`Mesh::textures`], where its material
    /// has one and its faces gave texture coordinates.
    pub texture: Vec<Option<u32>>,
    /// Largest coordinate magnitude of the element's corners: the scale of its
    /// rounding error ([`crate::polygon::coordinate_scale`]).
    pub scale: Vec<f64>,
    pub kind: Vec<MaterialKind>,
    /// Diffuse reflectance ρ (Kd) or, on a mirror, specular reflectance ρ_s (Ks).
    pub reflectance: Vec<[f64; 3]>,
    /// Emitted radiance L_e (Ke) of the front face; zero on mirrors.
    pub emitted_radiance: Vec<[f64; 3]>,
}

impl ElementAttributes {
    /// Precondition: `textures` lists the materials of [`Mesh::textures`], in order.
    fn new(scene: &Scene, mesh: &Mesh, textures: &[u32]) -> ElementAttributes {
        let material = |e: &Element| scene.material_of(&scene.surfaces[e.surface as usize]);
        let surface = |e: &Element| &scene.surfaces[e.surface as usize];
        ElementAttributes {
            normal: mesh
                .elements
                .iter()
                .map(|e| {
                    let s = surface(e);
                    if s.planar {
                        return s.normal;
                    }
                    let [a, b, c] = mesh.corners(e);
                    (b - a).cross(c - a).try_normalize().unwrap_or(s.normal)
                })
                .collect(),
            smooth: mesh.elements.iter().map(|e| surface(e).shading_normals.is_some()).collect(),
            texture: mesh
                .elements
                .iter()
                .map(|e| {
                    let s = surface(e);
                    let textured = s.texcoords.is_some() && scene.materials[s.material as usize].texture.is_some();
                    textured.then(|| textures.iter().position(|&m| m == s.material).expect("listed") as u32)
                })
                .collect(),
            scale: mesh.elements.iter().map(|e| crate::polygon::coordinate_scale(&mesh.corners(e))).collect(),
            kind: mesh.elements.iter().map(|e| material(e).kind).collect(),
            reflectance: mesh.elements.iter().map(|e| material(e).reflectance).collect(),
            emitted_radiance: mesh.elements.iter().map(|e| material(e).emitted_radiance).collect(),
        }
    }

    /// Whether element `e` is a mirror.
    #[inline]
    pub fn is_mirror(&self, e: usize) -> bool {
        self.kind[e] == MaterialKind::Mirror
    }

    /// ρ of element `e` when it is diffuse, `None` on a mirror.
    #[inline]
    pub fn diffuse_reflectance(&self, e: usize) -> Option<[f64; 3]> {
        (self.kind[e] == MaterialKind::Diffuse).then_some(self.reflectance[e])
    }

    /// ρ_s of element `e` when it is a mirror, `None` when it is diffuse.
    #[inline]
    pub fn mirror_reflectance(&self, e: usize) -> Option<[f64; 3]> {
        self.is_mirror(e).then_some(self.reflectance[e])
    }
}

/// The meshed scene.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<DVec3>,
    /// The shading normal at each vertex: its surface's normal where the surface is
    /// flat, interpolated from the file's or the faces' normals where it is smooth.
    pub vertex_normal: Vec<DVec3>,
    /// Texture coordinates at each vertex (zero where its surface has no texture).
    pub vertex_texcoord: Vec<[f64; 2]>,
    /// The textures elements refer to ([`ElementAttributes::texture`]).
    pub textures: Vec<std::sync::Arc<crate::texture::Texture>>,
    /// The surface each vertex lies on.
    pub vertex_surface: Vec<u32>,
    /// Whether each vertex lies on a diffuse surface (a receiver of the first pass).
    pub vertex_diffuse: Vec<bool>,
    pub elements: Vec<Element>,
    /// Normal, scale, material kind, reflectance and emission of every element.
    pub attributes: ElementAttributes,
    /// Each surface's elements, contiguous.
    pub surface_elements: Vec<Range<u32>>,
    /// Each surface's vertices, contiguous.
    pub surface_vertices: Vec<Range<u32>>,
    /// The diffuse elements grouped into shooting patches.
    pub patches: crate::patch::Patches,
}

impl Mesh {
    /// Meshes every surface of the scene.
    ///
    /// Precondition: both edge lengths are positive and finite.
    pub fn build(scene: &Scene, settings: &MeshSettings) -> Mesh {
        Mesh::build_with_edges(scene, settings, &scene.edge_overrides)
    }

    /// Meshes every surface, with `edges[s]` (when given) as surface s's target edge
    /// instead of the settings'. Precondition: one entry per surface.
    pub fn build_with_edges(scene: &Scene, settings: &MeshSettings, edges: &[Option<f64>]) -> Mesh {
        let mut mesh = Mesh::default();
        let targets = target_edges(scene, settings, edges);
        let pieces =
            if settings.contact_lines { crate::contact::split_all(scene, &targets) } else { vec![None; targets.len()] };
        for (index, surface) in scene.surfaces.iter().enumerate() {
            let target = targets[index];
            let first_vertex = mesh.positions.len() as u32;
            let first_element = mesh.elements.len() as u32;
            if let Some(pieces) = &pieces[index] {
                // Split along contact lines: each piece meshed alone, sharing no vertex.
                for piece in pieces {
                    mesh.add_bisected(index as u32, piece, target);
                }
            } else if surface.is_convex_quad() {
                mesh.add_quad_grid(index as u32, surface, target);
            } else if uniform_fits(surface, target) {
                mesh.add_uniform(index as u32, surface, target);
            } else {
                mesh.add_bisected(index as u32, surface, target);
            }
            mesh.surface_vertices.push(first_vertex..mesh.positions.len() as u32);
            mesh.surface_elements.push(first_element..mesh.elements.len() as u32);
        }
        mesh.finish(scene, settings.patch_edge, settings.patch_elements, None);
        mesh
    }

    /// Fills in what follows from the vertices and elements: textures, element
    /// attributes, which vertices receive, and the shooting patches.
    /// Precondition for `weights`: one per element, what it counts for against
    /// `patch_elements` ([`crate::patch::Patches::build`]); `None`: one each.
    pub(crate) fn finish(&mut self, scene: &Scene, patch_edge: f64, patch_elements: usize, weights: Option<&[f64]>) {
        let textured: Vec<u32> =
            (0..scene.materials.len() as u32).filter(|&m| scene.materials[m as usize].texture.is_some()).collect();
        self.textures = textured.iter().filter_map(|&m| scene.materials[m as usize].texture.clone()).collect();
        self.attributes = ElementAttributes::new(scene, self, &textured);
        self.vertex_diffuse = self
            .vertex_surface
            .iter()
            .map(|&s| scene.material_of(&scene.surfaces[s as usize]).kind == MaterialKind::Diffuse)
            .collect();
        self.patches = crate::patch::Patches::build(self, &scene.surfaces, patch_edge, patch_elements, weights);
    }

    /// How many elements [`Mesh::build_with_edges`] would make, from the same segment
    /// counts but without building anything (the quad grid's refinement, which adds at
    /// most a row and a column now and then, is not counted): for refusing a mesh too
    /// large for memory before it is made.
    pub fn estimate_elements(scene: &Scene, settings: &MeshSettings, edges: &[Option<f64>]) -> u64 {
        (0..scene.surfaces.len())
            .map(|index| {
                let surface = &scene.surfaces[index];
                let target = target_edge(scene, settings, edges, index);
                if surface.is_convex_quad() {
                    let (nu, nv) = quad_segments(surface, target);
                    2 * nu as u64 * nv as u64
                } else if uniform_fits(surface, target) {
                    let n = uniform_segments(surface, target) as u64;
                    n * n * surface.triangles.len() as u64
                } else {
                    local_elements(surface, target)
                }
            })
            .sum()
    }

    /// The three corner positions of an element.
    #[inline]
    pub fn corners(&self, element: &Element) -> [DVec3; 3] {
        element.vertices.map(|v| self.positions[v as usize])
    }

    /// The centroid of element `e`.
    #[inline]
    pub fn centroid(&self, e: usize) -> DVec3 {
        self.corners(&self.elements[e]).iter().copied().sum::<DVec3>() / 3.0
    }

    /// The point of element `e` at barycentric weights (u, v) of its second and third
    /// corner (the first gets 1 − u − v), in f64: where a ray's hit stands.
    #[inline]
    pub fn point_at(&self, e: usize, u: f32, v: f32) -> DVec3 {
        let [a, b, c] = self.corners(&self.elements[e]);
        let (u, v) = (u as f64, v as f64);
        (1.0 - u - v) * a + u * b + v * c
    }

    /// The shading normal of element `e` at barycentric weights (u, v) of its second
    /// and third corner: its vertices' normals interpolated where it is smooth, its
    /// face normal where it is flat.
    #[inline]
    pub fn shading_normal(&self, e: usize, u: f64, v: f64) -> DVec3 {
        if !self.attributes.smooth[e] {
            return self.attributes.normal[e];
        }
        let [a, b, c] = self.elements[e].vertices.map(|i| self.vertex_normal[i as usize]);
        ((1.0 - u - v) * a + u * b + v * c).try_normalize().unwrap_or(self.attributes.normal[e])
    }

    /// What multiplies element `e`'s mean reflectance, and the radiance interpolated
    /// over it, at barycentric weights (u, v): its texture's texel over the texture's
    /// mean ([`crate::texture::Texture::modulation`]), or one where it has no texture.
    #[inline]
    pub fn texture_modulation(&self, e: usize, u: f64, v: f64) -> [f64; 3] {
        let Some(t) = self.attributes.texture[e] else { return [1.0; 3] };
        let [a, b, c] = self.elements[e].vertices.map(|i| self.vertex_texcoord[i as usize]);
        let uv = [0, 1].map(|k| (1.0 - u - v) * a[k] + u * b[k] + v * c[k]);
        self.textures[t as usize].modulation(uv)
    }

    /// Whether each vertex lies on the boundary of its surface (on an edge that only one element uses).
    pub fn boundary_vertices(&self) -> Vec<bool> {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
        for e in &self.elements {
            for k in 0..3 {
                let (a, b) = (e.vertices[k], e.vertices[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let mut boundary = vec![false; self.positions.len()];
        for ((a, b), count) in uses {
            if count == 1 {
                boundary[a as usize] = true;
                boundary[b as usize] = true;
            }
        }
        boundary
    }

    pub(crate) fn push_vertex(&mut self, surface: u32, p: DVec3, normal: DVec3, texcoord: [f64; 2]) -> u32 {
        self.positions.push(p);
        self.vertex_normal.push(normal);
        self.vertex_texcoord.push(texcoord);
        self.vertex_surface.push(surface);
        (self.positions.len() - 1) as u32
    }

    pub(crate) fn push_element(&mut self, surface: u32, vertices: [u32; 3]) {
        let [a, b, c] = vertices.map(|v| self.positions[v as usize]);
        let area = 0.5 * (b - a).cross(c - a).length();
        if area > 0.0 {
            self.elements.push(Element { vertices, surface, area });
        }
    }

    /// A convex quad: a bilinear grid of nu × nv cells, each cut into two
    /// triangles along its shorter diagonal. The grid is refined until every
    /// triangle edge, diagonals included, is no longer than `target`.
    fn add_quad_grid(&mut self, surface_index: u32, surface: &Surface, target: f64) {
        let [p0, p1, p2, p3] = [0, 1, 2, 3].map(|i| surface.corners[i]);
        let at = |s: f64, t: f64| (1.0 - s) * (1.0 - t) * p0 + s * (1.0 - t) * p1 + s * t * p2 + (1.0 - s) * t * p3;
        // Start from cells whose diagonal fits a square of side target/√2, then refine.
        let (mut nu, mut nv) = quad_segments(surface, target);
        let cells = loop {
            let point = |i: usize, j: usize| at(i as f64 / nu as f64, j as f64 / nv as f64);
            let mut cells = Vec::with_capacity(nu * nv);
            let mut longest: f64 = 0.0;
            for j in 0..nv {
                for i in 0..nu {
                    let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
                    // Diagonals within a relative 1e-9 are equal (rounding in the scene's
                    // units must not flip the split): the a–c cut wins.
                    let cut_ac = a.distance(c) <= b.distance(d) * (1.0 + 1e-9);
                    let diagonal = if cut_ac { a.distance(c) } else { b.distance(d) };
                    longest = longest
                        .max(diagonal)
                        .max(a.distance(b))
                        .max(b.distance(c))
                        .max(c.distance(d))
                        .max(d.distance(a));
                    cells.push(cut_ac);
                }
            }
            if longest <= target * (1.0 + 1e-12) || nu.max(nv) >= MAX_SEGMENTS {
                break cells;
            }
            nu = (nu + 1).min(MAX_SEGMENTS);
            nv = (nv + 1).min(MAX_SEGMENTS);
        };
        let normal_at = |s: f64, t: f64| match &surface.shading_normals {
            Some(n) => ((1.0 - s) * (1.0 - t) * n[0] + s * (1.0 - t) * n[1] + s * t * n[2] + (1.0 - s) * t * n[3])
                .try_normalize()
                .unwrap_or(surface.normal),
            None => surface.normal,
        };
        let texcoord_at = |s: f64, t: f64| match &surface.texcoords {
            Some(c) => [0, 1].map(|k| {
                (1.0 - s) * (1.0 - t) * c[0][k] + s * (1.0 - t) * c[1][k] + s * t * c[2][k] + (1.0 - s) * t * c[3][k]
            }),
            None => [0.0; 2],
        };
        let mut ids = Vec::with_capacity((nu + 1) * (nv + 1));
        for j in 0..=nv {
            for i in 0..=nu {
                let (s, t) = (i as f64 / nu as f64, j as f64 / nv as f64);
                ids.push(self.push_vertex(surface_index, at(s, t), normal_at(s, t), texcoord_at(s, t)));
            }
        }
        let id = |i: usize, j: usize| ids[j * (nu + 1) + i];
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if cells[j * nu + i] {
                    self.push_element(surface_index, [a, b, c]);
                    self.push_element(surface_index, [a, c, d]);
                } else {
                    self.push_element(surface_index, [a, b, d]);
                    self.push_element(surface_index, [b, c, d]);
                }
            }
        }
    }

    /// A surface whose triangles are alike in size: every triangle cut uniformly into
    /// n² similar triangles with the same n, so that points on shared edges coincide.
    /// Edge points are computed from the edge's lower-numbered corner, so both
    /// triangles on an edge get the same vertex. Normals and texture coordinates are
    /// interpolated alike (normals normalised; a flat surface keeps its own).
    fn add_uniform(&mut self, surface_index: u32, surface: &Surface, target: f64) {
        let corners = &surface.corners;
        let n = uniform_segments(surface, target);
        #[derive(Hash, PartialEq, Eq)]
        enum Key {
            Corner(usize),
            Edge(usize, usize, usize),
        }
        // Normal and texture coordinates at barycentric weights (in n-ths) over corners.
        let attributes_at = |weights: &[(usize, usize)]| -> (DVec3, [f64; 2]) {
            let mut normal = DVec3::ZERO;
            let mut uv = [0.0; 2];
            for &(c, w) in weights {
                let w = w as f64 / n as f64;
                if let Some(normals) = &surface.shading_normals {
                    normal += w * normals[c];
                }
                if let Some(t) = &surface.texcoords {
                    uv = [uv[0] + w * t[c][0], uv[1] + w * t[c][1]];
                }
            }
            let normal = if surface.shading_normals.is_some() {
                normal.try_normalize().unwrap_or(surface.normal)
            } else {
                surface.normal
            };
            (normal, uv)
        };
        let mut shared: HashMap<Key, u32> = HashMap::new();
        for t in &surface.triangles {
            // Grid point (i, j) is corner t[0] + i/n (t[1]-t[0]) + j/n (t[2]-t[0]).
            let mut grid = vec![0u32; (n + 1) * (n + 1)];
            for j in 0..=n {
                for i in 0..=(n - j) {
                    let k = n - i - j;
                    // Barycentric weights (k, i, j)/n on corners (t0, t1, t2).
                    let weights = [(t[0], k), (t[1], i), (t[2], j)];
                    let nonzero: Vec<(usize, usize)> = weights.iter().copied().filter(|w| w.1 > 0).collect();
                    let key = match nonzero.as_slice() {
                        [(c, _)] => Some(Key::Corner(*c)),
                        [(a, wa), (b, wb)] => {
                            let (lo, hi, w_hi) = if a < b { (*a, *b, *wb) } else { (*b, *a, *wa) };
                            Some(Key::Edge(lo, hi, w_hi))
                        }
                        _ => None,
                    };
                    let (p, (normal, uv)) = match &key {
                        Some(Key::Corner(c)) => (corners[*c], attributes_at(&[(*c, n)])),
                        Some(Key::Edge(lo, hi, w)) => (
                            corners[*lo].lerp(corners[*hi], *w as f64 / n as f64),
                            attributes_at(&[(*lo, n - w), (*hi, *w)]),
                        ),
                        None => (
                            (k as f64 * corners[t[0]] + i as f64 * corners[t[1]] + j as f64 * corners[t[2]]) / n as f64,
                            attributes_at(&weights),
                        ),
                    };
                    let id = match key {
                        Some(key) => {
                            *shared.entry(key).or_insert_with(|| self.push_vertex(surface_index, p, normal, uv))
                        }
                        None => self.push_vertex(surface_index, p, normal, uv),
                    };
                    grid[j * (n + 1) + i] = id;
                }
            }
            let g = |i: usize, j: usize| grid[j * (n + 1) + i];
            for j in 0..n {
                for i in 0..(n - j) {
                    self.push_element(surface_index, [g(i, j), g(i + 1, j), g(i, j + 1)]);
                    if i + j + 1 < n {
                        self.push_element(surface_index, [g(i + 1, j), g(i + 1, j + 1), g(i, j + 1)]);
                    }
                }
            }
        }
    }

    /// Any other surface: its triangles refined by longest-edge bisection until no
    /// edge is longer than `target` (conforming across the surface's own edges, so
    /// the faces it was joined from mesh as one).
    fn add_bisected(&mut self, surface_index: u32, surface: &Surface, target: f64) {
        let normals = surface.shading_normals.clone().unwrap_or_else(|| vec![surface.normal; surface.corners.len()]);
        let triangles = surface.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
        let texcoords = surface.texcoords.clone().unwrap_or_else(|| vec![[0.0; 2]; surface.corners.len()]);
        let mut bisection = crate::bisect::Bisection::new(surface.corners.clone(), normals, texcoords, triangles);
        bisection.refine(target);
        let first = self.positions.len() as u32;
        for ((p, n), t) in bisection.points.iter().zip(&bisection.normals).zip(&bisection.texcoords) {
            self.push_vertex(surface_index, *p, *n, *t);
        }
        for t in &bisection.triangles {
            self.push_element(surface_index, t.map(|i| first + i));
        }
    }
}

/// Every surface's target edge ([`target_edge`]), with `edges` as its overrides.
pub fn target_edges(scene: &Scene, settings: &MeshSettings, edges: &[Option<f64>]) -> Vec<f64> {
    (0..scene.surfaces.len()).map(|i| target_edge(scene, settings, edges, i)).collect()
}

/// Surface `index`'s target edge: its `[meshing.edges]` override, else the settings' for its kind.
fn target_edge(scene: &Scene, settings: &MeshSettings, edges: &[Option<f64>], index: usize) -> f64 {
    edges.get(index).copied().flatten().unwrap_or(match scene.material_of(&scene.surfaces[index]).kind {
        MaterialKind::Diffuse => settings.max_edge,
        MaterialKind::Mirror => settings.mirror_max_edge,
    })
}

/// The quad grid's starting cells (before refinement): cells whose diagonal fits a
/// square of side target/√2.
fn quad_segments(surface: &Surface, target: f64) -> (usize, usize) {
    let c = &surface.corners;
    let side = target / std::f64::consts::SQRT_2;
    (
        segments(c[0].distance(c[1]).max(c[3].distance(c[2])), side),
        segments(c[1].distance(c[2]).max(c[0].distance(c[3])), side),
    )
}

/// The uniform subdivision of a triangulated surface: every triangle into n² by the
/// surface's longest edge.
fn uniform_segments(surface: &Surface, target: f64) -> usize {
    let c = &surface.corners;
    let longest = surface
        .triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| c[a].distance(c[b]))
        .fold(0.0, f64::max);
    segments(longest, target)
}

/// Elements if each triangle were cut by its own longest edge: what bisection makes, about.
fn local_elements(surface: &Surface, target: f64) -> u64 {
    let c = &surface.corners;
    surface
        .triangles
        .iter()
        .map(|t| {
            let longest =
                [(0, 1), (1, 2), (2, 0)].map(|(i, j)| c[t[i]].distance(c[t[j]])).into_iter().fold(0.0, f64::max);
            let n = segments(longest, target) as u64;
            n * n
        })
        .sum()
}

/// Whether a surface's triangles are alike enough in size for one uniform n over all
/// of them (at most a quarter more elements than cutting each by its own size): then
/// the uniform split, whose elements are similar to the triangles and exactly the
/// target's size, beats bisection, which halves edges and so lands anywhere between
/// half the target and the target (up to twice the elements on one triangle).
fn uniform_fits(surface: &Surface, target: f64) -> bool {
    let n = uniform_segments(surface, target) as u64;
    4 * n * n * surface.triangles.len() as u64 <= 5 * local_elements(surface, target)
}

/// Number of segments that make pieces of `length` no longer than `target` (to within
/// a relative 1e-12, so that a side that is a whole number of targets gets that number
/// whatever rounding the scene's units bring: the same scene in millimetres and in
/// metres meshes alike).
pub(crate) fn segments(length: f64, target: f64) -> usize {
    ((length / target * (1.0 - 1e-12)).ceil() as usize).clamp(1, MAX_SEGMENTS)
}

/// Most segments along one side of a surface: a guard against absurd settings, not a limit a scene should reach.
const MAX_SEGMENTS: usize = 1 << 12;
