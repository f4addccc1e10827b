//! Shooting patches: the diffuse elements of each surface grouped into patches of
//! about a target edge \[CCWG88, substructuring\], so that the first pass shoots once
//! per patch while its elements receive (docs/method.md, "Patches and elements").
//!
//! A surface is cut by a grid over its bounding box (in its plane when it is planar,
//! in space when it is curved) of cells no longer than the patch edge, as many as
//! that takes along each axis, so a surface shorter than the edge is one patch and
//! no patch is a sliver; an element belongs to the cell of its centroid. Within a
//! patch the elements are in Morton order of their centroids, so that the quarters
//! of the patch's area in that order are its quadrants, more or less: where the
//! shot's pilot rays go (see `espelho_radiosity`'s sampling). A cell of more than
//! `[meshing] patch_elements` (default [`PATCH_ELEMENTS`]) is cut into runs of that
//! order; on a refined mesh a piece counts for its share of the element it was cut
//! from, so refinement leaves the cells' patches as they were. Mirrors have no patches
//! (they never shoot).

use glam::DVec3;

use crate::{Mesh, Surface};

/// Most elements in one patch when `[meshing] patch_elements` is not given: a cell
/// that holds more (a finely tessellated object, or a large planar cell of small
/// elements) is cut into runs of its Morton order. A shot from a curved patch, or
/// one whose elements hold different radiosities, evaluates every element's form
/// factor at every receiver that sees it, so this bounds the cost of one shot.
pub const PATCH_ELEMENTS: usize = 64;

/// How close to a whole number a cell coordinate (in cells, or in 1024ths of a cell
/// within one) must be to count as it.
const SNAP: f64 = 1e-6;

/// The partition of a mesh's diffuse elements into shooting patches.
#[derive(Debug, Clone, Default)]
pub struct Patches {
    /// Patch p's elements are `elements[offsets[p]..offsets[p + 1]]`.
    pub offsets: Vec<u32>,
    pub elements: Vec<u32>,
    /// Each element's patch (`u32::MAX` on mirrors).
    pub of_element: Vec<u32>,
    /// Each patch's area: the sum of its elements'.
    pub area: Vec<f64>,
}

impl Patches {
    /// Number of patches.
    pub fn len(&self) -> usize {
        self.area.len()
    }

    /// Whether there are none (a scene of mirrors only).
    pub fn is_empty(&self) -> bool {
        self.area.is_empty()
    }

    /// The elements of patch `p`, in Morton order of their centroids.
    #[inline]
    pub fn elements_of(&self, p: usize) -> &[u32] {
        &self.elements[self.offsets[p] as usize..self.offsets[p + 1] as usize]
    }

    /// Every diffuse element its own patch, in element order: the first pass as it
    /// was before patches, and what a patch edge of zero asks for.
    pub fn one_per_element(mesh: &Mesh) -> Patches {
        let mut patches = Patches { offsets: vec![0], ..Patches::default() };
        for (e, element) in mesh.elements.iter().enumerate() {
            if !mesh.attributes.is_mirror(e) {
                patches.push(&[e as u32], element.area);
            }
        }
        patches.finish(mesh)
    }

    /// The diffuse elements of `mesh` grouped by `surfaces` (the scene's) into patches
    /// no longer than `patch_edge` along each axis of their grid, of at most
    /// `max_elements` elements, or, given `weights` (one per element), of elements
    /// whose weights sum to at most that (a refined mesh's pieces count for their share
    /// of the element they were cut from). A patch edge of zero makes every element its
    /// own patch ([`Patches::one_per_element`]).
    /// Precondition: `mesh` was built from `surfaces`; `max_elements` ≥ 1.
    pub fn build(
        mesh: &Mesh,
        surfaces: &[Surface],
        patch_edge: f64,
        max_elements: usize,
        weights: Option<&[f64]>,
    ) -> Patches {
        if patch_edge <= 0.0 {
            return Patches::one_per_element(mesh);
        }
        let mut patches = Patches { offsets: vec![0], ..Patches::default() };
        let mut scratch = Vec::new();
        for (s, range) in mesh.surface_elements.iter().enumerate() {
            let elements: Vec<u32> = range.clone().filter(|&e| !mesh.attributes.is_mirror(e as usize)).collect();
            if elements.is_empty() {
                continue;
            }
            let frame = Frame::of(&surfaces[s], mesh, &elements);
            // Cell counts per axis, and each element's cell and place within it.
            let counts = frame.extent.map(|x| crate::mesh::segments(x, patch_edge) as u64);
            let mut keyed: Vec<(u64, u64, u32)> = elements
                .iter()
                .map(|&e| {
                    let local = frame.local(mesh.centroid(e as usize));
                    let mut cell = 0u64;
                    let mut within = [0u32; 3];
                    for axis in 0..3 {
                        let t = if frame.extent[axis] > 0.0 { local[axis] / frame.extent[axis] } else { 0.0 };
                        // Values within SNAP of a whole number (a centroid on a grid line
                        // of a regular mesh, up to the rounding of the scene's units) are
                        // taken as it, so that the same scene in other units groups and
                        // orders its elements alike.
                        let scaled = (t.clamp(0.0, 1.0) * counts[axis] as f64).min(counts[axis] as f64 - 0.5);
                        let index = (scaled + SNAP).floor();
                        cell = cell * counts[axis] + index as u64;
                        within[axis] = ((scaled - index) * 1024.0 + SNAP).floor().clamp(0.0, 1023.0) as u32;
                    }
                    (cell, morton(within), e)
                })
                .collect();
            keyed.sort_unstable();
            let mut start = 0;
            while start < keyed.len() {
                let end = start + keyed[start..].iter().take_while(|k| k.0 == keyed[start].0).count();
                // A cell of more than max_elements: consecutive runs in Morton order.
                let bounds: Vec<usize> = match weights {
                    None => {
                        let runs = (end - start).div_ceil(max_elements.max(1));
                        (0..=runs).map(|run| start + (end - start) * run / runs).collect()
                    }
                    Some(w) => {
                        weighted_runs(&keyed[start..end], w, max_elements).into_iter().map(|k| start + k).collect()
                    }
                };
                for pair in bounds.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    scratch.clear();
                    scratch.extend(keyed[a..b].iter().map(|k| k.2));
                    let area = scratch.iter().map(|&e| mesh.elements[e as usize].area).sum();
                    patches.push(&scratch, area);
                }
                start = end;
            }
        }
        patches.finish(mesh)
    }

    fn push(&mut self, elements: &[u32], area: f64) {
        self.elements.extend_from_slice(elements);
        self.offsets.push(self.elements.len() as u32);
        self.area.push(area);
    }

    fn finish(mut self, mesh: &Mesh) -> Patches {
        self.of_element = vec![u32::MAX; mesh.elements.len()];
        for p in 0..self.len() {
            for &e in &self.elements[self.offsets[p] as usize..self.offsets[p + 1] as usize] {
                self.of_element[e as usize] = p as u32;
            }
        }
        self
    }
}

/// The bounds (offsets into `cell`, from 0 to its length) of the runs a cell of
/// weighted elements is cut into: as many as its total weight over `max_elements`
/// (rounded up, within a millionth so that pieces summing to a whole element count as
/// one), each run ending where the running weight first reaches its share.
fn weighted_runs(cell: &[(u64, u64, u32)], weights: &[f64], max_elements: usize) -> Vec<usize> {
    let total: f64 = cell.iter().map(|k| weights[k.2 as usize]).sum();
    let runs = ((total / max_elements.max(1) as f64 - 1e-6).ceil() as usize).max(1);
    let mut bounds = vec![0];
    let mut running = 0.0;
    for (i, k) in cell.iter().enumerate() {
        running += weights[k.2 as usize];
        let next = bounds.len();
        if next < runs && running >= total * next as f64 / runs as f64 {
            bounds.push(i + 1);
        }
    }
    bounds.push(cell.len());
    bounds.dedup();
    bounds
}

/// A surface's grid frame: an origin, three axes (the first two in its plane when it
/// is planar) and the extent of its elements along each.
struct Frame {
    origin: DVec3,
    axes: [DVec3; 3],
    extent: [f64; 3],
}

impl Frame {
    fn of(surface: &Surface, mesh: &Mesh, elements: &[u32]) -> Frame {
        let axes = if surface.planar {
            let (n, u) = (surface.normal, surface.in_plane_axis());
            [u, n.cross(u), n]
        } else {
            [DVec3::X, DVec3::Y, DVec3::Z]
        };
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &e in elements {
            for p in mesh.corners(&mesh.elements[e as usize]) {
                for axis in 0..3 {
                    let x = p.dot(axes[axis]);
                    lo[axis] = lo[axis].min(x);
                    hi[axis] = hi[axis].max(x);
                }
            }
        }
        let mut extent = [0, 1, 2].map(|a| hi[a] - lo[a]);
        if surface.planar {
            // The normal's extent is rounding: one cell across.
            extent[2] = 0.0;
        }
        Frame { origin: axes[0] * lo[0] + axes[1] * lo[1] + axes[2] * lo[2], axes, extent }
    }

    /// `p`'s coordinates along the axes, from the lowest corner.
    fn local(&self, p: DVec3) -> [f64; 3] {
        let d = p - self.origin;
        [0, 1, 2].map(|a| d.dot(self.axes[a]))
    }
}

/// The Morton (Z-order) key of three 10-bit coordinates.
fn morton(c: [u32; 3]) -> u64 {
    let spread = |x: u32| {
        let mut x = (x & 0x3ff) as u64;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        (x | (x << 2)) & 0x0924_9249
    };
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_bits() {
        assert_eq!(morton([1, 0, 0]), 1);
        assert_eq!(morton([0, 1, 0]), 2);
        assert_eq!(morton([0, 0, 1]), 4);
        assert_eq!(morton([3, 0, 0]), 0b1001);
        assert_eq!(morton([1023, 1023, 1023]), (1 << 30) - 1);
    }
}
