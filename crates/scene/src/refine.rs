//! Adaptive refinement of a meshed scene: chosen elements halved in size by
//! longest-edge bisection ([`crate::bisect`]), conforming within each surface and
//! across its contact lines, with the map from the new mesh back to the old one that
//! the first pass needs to carry its solution over.

use crate::bisect::Bisection;
use crate::mesh::Mesh;
use crate::Scene;

/// Adaptive subdivision as the first pass runs it (`[meshing] refine`, …): how many
/// rounds, where an element is cut, and how far.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RefineSettings {
    /// Refinement rounds during the first pass; 0: the mesh stays as built.
    pub rounds: u32,
    /// An element is cut where its vertices' radiosities differ, or its vertices see
    /// a shooter partly, by more than this fraction of the local level.
    pub tolerance: f64,
    /// No element is cut below this longest edge, in scene units.
    pub min_edge: f64,
    /// Most elements the refined mesh may have; `None`: four times the unrefined mesh's.
    pub max_elements: Option<u64>,
}

impl RefineSettings {
    /// The element budget for a mesh of `elements`: as given, else four times it.
    pub fn element_budget(&self, elements: usize) -> u64 {
        self.max_elements.unwrap_or(4 * elements as u64)
    }
}

/// What [`Mesh::refine`] asks for.
#[derive(Debug, Clone, Copy)]
pub struct RefineLimits {
    /// No element is cut below this longest edge, in scene units.
    pub min_edge: f64,
    /// Refinement stops before the mesh could pass this many elements.
    pub max_elements: usize,
    /// The patch edge of the new mesh's shooting patches ([`crate::Patches::build`]).
    pub patch_edge: f64,
    /// The most elements in one of them.
    pub patch_elements: usize,
}

/// Elements one refinement may add at most before the budget is checked again: a
/// triangle halved in edge makes four, and the propagation of its splits a few more.
const BUDGET_MARGIN: usize = 16;

/// A refined mesh and how it descends from the mesh it was cut from.
#[derive(Debug, Clone)]
pub struct Refined {
    pub mesh: Mesh,
    /// Each old vertex's index in the new mesh.
    pub vertex_of_old: Vec<u32>,
    /// Each new vertex's parent edge (new-mesh indices), `None` for old vertices;
    /// parents come before their children.
    pub vertex_parents: Vec<Option<[u32; 2]>>,
    /// Each new element's old element (the one it lies in).
    pub element_origin: Vec<u32>,
    /// Whether each candidate was refined (in the order given).
    pub refined: Vec<bool>,
    /// Candidates left at the minimum edge, and left for the element budget.
    pub at_min_edge: usize,
    pub over_budget: usize,
}

impl Mesh {
    /// The mesh with each element of `candidates` (diffuse elements, most urgent
    /// first) bisected until its pieces' longest edges are at most half its own
    /// (never below `limits.min_edge`), splits propagating as far as conformity needs.
    /// Candidates are taken in order while the mesh stays within
    /// `limits.max_elements` (less a margin for the last one's propagation).
    /// Precondition: `self` was built from `scene`.
    pub fn refine(&self, scene: &Scene, candidates: &[u32], limits: &RefineLimits) -> Refined {
        let surfaces = self.surface_elements.len();
        let mut bisections: Vec<Option<Bisection>> = vec![None; surfaces];
        let mut count = self.elements.len();
        let (mut refined, mut at_min_edge, mut over_budget) = (vec![false; candidates.len()], 0, 0);
        for (k, &e) in candidates.iter().enumerate() {
            let s = self.elements[e as usize].surface as usize;
            let b = bisections[s].get_or_insert_with(|| self.surface_bisection(s));
            let t = e - self.surface_elements[s].start;
            // Its longest edge as given: its pieces so far are no longer.
            let [p, q, r] = self.corners(&self.elements[e as usize]);
            let longest = p.distance(q).max(q.distance(r)).max(r.distance(p));
            if longest <= limits.min_edge * (1.0 + 1e-9) {
                at_min_edge += 1;
                continue;
            }
            if count + BUDGET_MARGIN > limits.max_elements {
                over_budget += 1;
                continue;
            }
            // Every piece of it that earlier candidates' splits made, to half its edge.
            let limit = (0.5 * longest).max(limits.min_edge);
            let pieces = b.descendants(t).to_vec();
            for piece in pieces {
                count += b.refine_triangle(piece, limit);
            }
            refined[k] = true;
        }
        let mut mesh = Mesh::default();
        let mut vertex_of_old = vec![u32::MAX; self.positions.len()];
        let mut vertex_parents = Vec::with_capacity(self.positions.len());
        let mut element_origin = Vec::with_capacity(count);
        for (s, bisection) in bisections.iter().enumerate() {
            let (vertices, elements) = (self.surface_vertices[s].clone(), self.surface_elements[s].clone());
            let first_vertex = mesh.positions.len() as u32;
            let first_element = mesh.elements.len() as u32;
            match bisection {
                Some(b) => {
                    for (k, p) in b.points.iter().enumerate() {
                        mesh.push_vertex(s as u32, *p, b.normals[k], b.texcoords[k]);
                        vertex_parents.push(b.parents[k].map(|(x, y)| [first_vertex + x, first_vertex + y]));
                        if k < vertices.len() {
                            vertex_of_old[vertices.start as usize + k] = first_vertex + k as u32;
                        }
                    }
                    for (t, tri) in b.triangles.iter().enumerate() {
                        let before = mesh.elements.len();
                        mesh.push_element(s as u32, tri.map(|v| first_vertex + v));
                        if mesh.elements.len() > before {
                            element_origin.push(elements.start + b.origin[t]);
                        }
                    }
                }
                None => {
                    for v in vertices.clone() {
                        let v = v as usize;
                        let id = mesh.push_vertex(
                            s as u32,
                            self.positions[v],
                            self.vertex_normal[v],
                            self.vertex_texcoord[v],
                        );
                        vertex_of_old[v] = id;
                        vertex_parents.push(None);
                    }
                    for e in elements.clone() {
                        let old = self.elements[e as usize];
                        let shift = |v: u32| v - vertices.start + first_vertex;
                        mesh.elements.push(crate::Element { vertices: old.vertices.map(shift), ..old });
                        element_origin.push(e);
                    }
                }
            }
            mesh.surface_vertices.push(first_vertex..mesh.positions.len() as u32);
            mesh.surface_elements.push(first_element..mesh.elements.len() as u32);
        }
        // Refinement cuts receivers, not shooters: an element counts against the patch
        // size for its share of the element it was cut from, so a cell is split into as
        // many patches as before however finely its elements were cut.
        let weights: Vec<f64> = (mesh.elements.iter().zip(&element_origin))
            .map(|(e, &o)| {
                let before = self.elements[o as usize].area;
                if before > 0.0 {
                    e.area / before
                } else {
                    1.0
                }
            })
            .collect();
        mesh.finish(scene, limits.patch_edge, limits.patch_elements, Some(&weights));
        Refined { mesh, vertex_of_old, vertex_parents, element_origin, refined, at_min_edge, over_budget }
    }

    /// Surface `s`'s elements as a bisection over its own vertices, with the two sides
    /// of its contact lines paired.
    fn surface_bisection(&self, s: usize) -> Bisection {
        let vertices = self.surface_vertices[s].clone();
        let range = |v: std::ops::Range<u32>| v.start as usize..v.end as usize;
        let triangles = self.elements[range(self.surface_elements[s].clone())]
            .iter()
            .map(|e| e.vertices.map(|v| v - vertices.start))
            .collect();
        let mut b = Bisection::new(
            self.positions[range(vertices.clone())].to_vec(),
            self.vertex_normal[range(vertices.clone())].to_vec(),
            self.vertex_texcoord[range(vertices)].to_vec(),
            triangles,
        );
        b.pair_twins();
        b.track_descendants();
        b
    }
}
