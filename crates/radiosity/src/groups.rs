//! Receivers grouped for faint shots, and faint receivers taken cheaply one by one
//! (docs/method.md, "Grouped receivers").
//!
//! A shot costs a contour integral and a few rays at every receiver that sees the
//! shooter, whatever light it carries. Late in a solve most shots carry little: a
//! chair's patch lighting a wall across the room adds a fraction of a percent to what
//! the wall holds. A shot is *faint* for a receiver when, unoccluded, it adds at most
//! `[solver] group_tolerance` (default 5%) of the radiosity the receiver holds
//! already; the links of hierarchical radiosity are made high in the hierarchy, and
//! cheaply, where the light they carry is small \[HSA91\]. Then
//!
//! - where its group and the shooter are far apart (the distance between their
//!   centres at least [`GROUP_FAR_RATIO`] times the sum of their radii,
//!   [`Groups::far`]), the receiver's unoccluded factor is the far-field form's
//!   ([`FarShooter`]: four nodes, no arc tangents), within 5% of the exact factor
//!   straight on. That estimate decides whether the shot is faint; a receiver it is
//!   not faint for, or that the estimate puts below the shooter's horizon, takes the
//!   exact factor. Nearer, the factor is exact: an estimate's bias, however small, is
//!   multiplied by 1/(1 − ρ) in a closed room of reflectance ρ, and the furnaces of
//!   `known_answers.rs` are held to 1e-4 (a tree of the shooter's elements, within
//!   4.2% down to its surface, put the ρ = 0.99 furnace 12% off);
//! - its visibility comes from its plan's rays stopped at a pilot of four: one ray
//!   (an element shooter's faint receivers) or a pilot of two or four, as its share
//!   gives it; a pilot of two that disagrees goes on to four, and no further.
//!
//! A *group* is [`GROUP_RECEIVERS`] consecutive receivers, one task's run of the shot.
//! When the shot is faint for every receiver of a group that sees the shooter, one
//! visibility serves the whole group, from [`GROUP_PROBES`] rays, when they agree (all
//! clear or all blocked). Where they disagree, or the shot is not faint for some
//! receiver, the group takes it receiver by receiver, each faint receiver as above.
//!
//! A shot that is not faint for a receiver is taken exactly as without groups. So is
//! every receiver's share of the first shot of a patch that emits, which carries its
//! emission (direct light keeps its exact factors and shadows, and the known answers
//! of direct light hold as before), every shot at tolerance zero, and every shot under
//! `--visibility full`.
//!
//! A receiver that holds nothing yet, in a shadow or covered by what stands on it,
//! never passes, so it takes every shot exactly until light reaches it.
//! Judging against the radiosity a receiver is expected to end with (held plus its
//! reflectance times the ambient term) grouped twice as many shots on the Conference
//! Room, but it grouped exactly those receivers: it let the stability battery's ceiling
//! vertices covered by a light take that light's neighbours' visibility, 7e4 times
//! their right radiosity (docs/first-pass.md, "Grouped receivers").
//!
//! Everything depends on the geometry, the shot and the radiosities before it, never
//! on threads or ranks: the blocks dealt to ranks are whole groups.

use glam::DVec3;

use crate::form_factor::NodePart;
use crate::moments::MAX_NODES;
use crate::receivers::Receiver;

/// Consecutive receivers per group: one task's run of a shot ([`crate::shoot`]).
pub(crate) const GROUP_RECEIVERS: usize = 16;

/// How far apart a group and a shooter must be for a faint shot's factors to take the
/// far-field form: the distance between their centres over the sum of their radii.
///
/// At this distance the four-node far-field factor ([`FarShooter::shot_from`])
/// is within 5% of the exact contour integral, relative to the factor straight on
/// (the unit test `the_far_field_form_is_close_beyond_the_far_ratio`: 4.9% at most,
/// at grazing emission; 2.9% at a ratio of 2.5, 10.7% at 1.5), and the group takes
/// that error only on a faint shot.
pub const GROUP_FAR_RATIO: f64 = 2.0;

/// Rays that decide a group's visibility of a shooter: from receivers spread over the
/// group, each to a sample in a different quarter of the shooter (the pilot's).
pub const GROUP_PROBES: usize = 4;

/// How a group of receivers takes a shot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum GroupShot {
    /// Receiver by receiver: the shot adds too much to some receiver to trust one
    /// visibility for all.
    One,
    /// As one, from its probes when they agree: the shot is faint for every receiver.
    Whole,
}

/// The bounding sphere of each group of [`GROUP_RECEIVERS`] consecutive receivers.
///
/// A group may hold receivers of several surfaces (a chair's small parts lie next to
/// each other in the vertex order). That is safe for the two faces of a thin table
/// top: a receiver that faces away from the shooter has no factor and casts no probe.
/// Surfaces that face the same way and differ in visibility (a cushion over its
/// frame) are told apart by the probes, spread over the group, that disagree.
#[derive(Debug, Clone, Default)]
pub(crate) struct Groups {
    pub(crate) spheres: Vec<GroupSphere>,
}

/// A group's centre and radius.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GroupSphere {
    pub(crate) centre: DVec3,
    pub(crate) radius: f64,
}

impl Groups {
    /// The groups of `receivers`, in their order.
    pub(crate) fn new(receivers: &[Receiver]) -> Groups {
        let spheres = receivers
            .chunks(GROUP_RECEIVERS)
            .map(|group| {
                let (lo, hi) = group.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), r| {
                    (lo.min(r.point.position), hi.max(r.point.position))
                });
                let centre = 0.5 * (lo + hi);
                let radius = group.iter().map(|r| r.point.position.distance(centre)).fold(0.0, f64::max);
                GroupSphere { centre, radius }
            })
            .collect();
        Groups { spheres }
    }

    /// Whether group `g` is far enough from `shooter` for the far-field form of its
    /// factors ([`GROUP_FAR_RATIO`]).
    pub(crate) fn far(&self, g: usize, shooter: &FarShooter) -> bool {
        let s = self.spheres[g];
        let reach = GROUP_FAR_RATIO * (s.radius + shooter.radius);
        s.centre.distance_squared(shooter.centre) >= reach * reach
    }
}

/// One node of a [`FarShooter`]: a run of the shooter's elements lumped at their centroid.
#[derive(Debug, Clone, Copy)]
struct FarNode {
    centroid: DVec3,
    /// Σ Aᵢ nᵢ over the run's elements (emitting normals).
    vector_area: DVec3,
    /// The run's area-weighted mean radiosity, per channel (for a weighted shooter).
    radiosity: [f64; 3],
    /// The shooter's node it is part of, for links ([`crate::links`]).
    node: u8,
}

/// A shooter as a receiver far from it sees it: up to four nodes, each a quarter of
/// its area, and its bounding sphere.
#[derive(Debug, Clone, Default)]
pub(crate) struct FarShooter {
    nodes: Vec<FarNode>,
    pub(crate) centre: DVec3,
    pub(crate) radius: f64,
}

impl FarShooter {
    /// The far-field form of the triangles `corners` with their emitting `normals`,
    /// areas `areas` and radiosities (per triangle, `None` when uniform), in the
    /// patch's element order (Morton order of their centroids, so that consecutive
    /// runs are compact), centred on `centre` (their area-weighted centroid,
    /// [`crate::form_factor::Shooter::centroid`]). One triangle is split at its edge
    /// midpoints into four. Precondition: at least one triangle.
    pub(crate) fn new(
        centre: DVec3,
        corners: &[[DVec3; 3]],
        normals: &[DVec3],
        areas: &[f64],
        radiosities: Option<&[[f64; 3]]>,
    ) -> FarShooter {
        let mut nodes = Vec::with_capacity(4);
        if let [[a, b, c]] = corners {
            let (ab, bc, ca) = ((*a + *b) / 2.0, (*b + *c) / 2.0, (*c + *a) / 2.0);
            let quarter = areas[0] / 4.0;
            let radiosity = radiosities.map_or([0.0; 3], |r| r[0]);
            for t in [[*a, ab, ca], [ab, *b, bc], [ca, bc, *c], [ab, bc, ca]] {
                nodes.push(FarNode {
                    centroid: (t[0] + t[1] + t[2]) / 3.0,
                    vector_area: normals[0] * quarter,
                    radiosity,
                    node: 0,
                });
            }
        } else {
            let n = corners.len();
            let runs = n.min(4);
            for k in 0..runs {
                let (mut centroid, mut vector_area, mut area, mut radiosity) =
                    (DVec3::ZERO, DVec3::ZERO, 0.0, [0.0; 3]);
                for i in k * n / runs..(k + 1) * n / runs {
                    let [a, b, c] = corners[i];
                    centroid += areas[i] * (a + b + c) / 3.0;
                    vector_area += areas[i] * normals[i];
                    area += areas[i];
                    if let Some(r) = radiosities {
                        for ch in 0..3 {
                            radiosity[ch] += areas[i] * r[i][ch];
                        }
                    }
                }
                if area > 0.0 {
                    nodes.push(FarNode {
                        centroid: centroid / area,
                        vector_area,
                        radiosity: radiosity.map(|x| x / area),
                        node: k as u8,
                    });
                }
            }
        }
        let radius = corners.iter().flatten().map(|c| c.distance(centre)).fold(0.0, f64::max);
        FarShooter { nodes, centre, radius }
    }

    /// The far-field form of a patch shot by its nodes
    /// ([`crate::form_factor::Shooter::node_parts`]): one node each, centred on
    /// `centre`, with the sphere about it holding `corners`.
    pub(crate) fn of_nodes(centre: DVec3, corners: &[[DVec3; 3]], parts: &[NodePart]) -> FarShooter {
        let nodes = (parts.iter().enumerate())
            .filter(|(_, part)| part.area > 0.0)
            .map(|(k, p)| FarNode {
                centroid: p.centroid,
                vector_area: p.vector_area,
                radiosity: p.radiosity,
                node: k as u8,
            })
            .collect();
        let radius = corners.iter().flatten().map(|c| c.distance(centre)).fold(0.0, f64::max);
        FarShooter { nodes, centre, radius }
    }

    /// [`FarShooter::shot_from`] with each of the shooter's nodes' factors apart, into
    /// `node_factors` (for links, [`crate::links`]).
    pub(crate) fn shot_with_nodes(
        &self,
        point: DVec3,
        normal: DVec3,
        node_factors: &mut [f64; MAX_NODES],
    ) -> (f64, [f64; 3]) {
        *node_factors = [0.0; MAX_NODES];
        self.sum_nodes(point, normal, |node, g| node_factors[node as usize] += g)
    }

    /// The unoccluded form factor from a differential area at `point` with unit
    /// `normal` to the shooter in far-field form, Σ over its nodes of
    /// [`node_form_factor`], and, per channel, the radiosity the nodes send,
    /// Σ ΔB_q F(dA → q), ΔB_q each node's mean.
    pub(crate) fn shot_from(&self, point: DVec3, normal: DVec3) -> (f64, [f64; 3]) {
        self.sum_nodes(point, normal, |_, _| {})
    }

    /// The sums of [`FarShooter::shot_from`], each node's factor also handed to
    /// `each` with the shooter's node it is part of.
    #[inline]
    fn sum_nodes(&self, point: DVec3, normal: DVec3, mut each: impl FnMut(u8, f64)) -> (f64, [f64; 3]) {
        let (mut f, mut sent) = (0.0, [0.0; 3]);
        for n in &self.nodes {
            let g = node_form_factor(point, normal, n.centroid, n.vector_area);
            f += g;
            each(n.node, g);
            for (s, b) in sent.iter_mut().zip(n.radiosity) {
                *s += b * g;
            }
        }
        (f, sent)
    }
}

/// The form factor from a differential area at `point` (unit `normal`) to an area
/// at `centroid` whose vector area (area times unit emitting normal) is
/// `vector_area`, in the differential form A cos θ_R cos θ_E / (π r²) (docs/method.md,
/// "Grouped receivers"); zero when either cosine is not positive.
///
/// Four such nodes stand for a shooter beyond [`GROUP_FAR_RATIO`]. Wallace, Elmquist
/// & Haines's disc form A cos θ_R cos θ_E / (π r² + A) \[WEH89\] is exact on a disc's
/// axis, but there it was measured twice as far off as this at grazing emission (9.6%
/// against 4.9% of the factor straight on, in the unit test's sweep).
#[inline]
pub fn node_form_factor(point: DVec3, normal: DVec3, centroid: DVec3, vector_area: DVec3) -> f64 {
    // The point kernel is linear in the emitting normal: the vector area gives A cos θ_E.
    crate::shoot::kernel(point, normal, centroid, vector_area) / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::Shooter;
    use std::f64::consts::PI;

    /// A square patch of side 2 in the plane z = 0 facing +z, as eight triangles in
    /// row order (as a Morton order of four cells would give them, two by two).
    fn square_patch() -> (Vec<[u32; 3]>, Vec<[DVec3; 3]>) {
        let p = |i: u32| DVec3::new((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.0, 0.0);
        let mut vertices = Vec::new();
        for (x, y) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let a = y * 3 + x;
            vertices.push([a, a + 1, a + 4]);
            vertices.push([a, a + 4, a + 3]);
        }
        let corners = vertices.iter().map(|t| t.map(p)).collect();
        (vertices, corners)
    }

    #[test]
    fn a_node_is_the_differential_form() {
        // A small area at height h seen straight on: F = A / (π h²); tilted by θ, cos θ of it.
        for h in [0.5, 3.0, 10.0] {
            let f = node_form_factor(DVec3::ZERO, DVec3::Z, DVec3::new(0.0, 0.0, h), -DVec3::Z * 0.01);
            assert!((f - 0.01 / (PI * h * h)).abs() < 1e-15, "h {h}: {f}");
            let tilted = DVec3::new(0.6, 0.0, 0.8);
            let g = node_form_factor(DVec3::ZERO, tilted, DVec3::new(0.0, 0.0, h), -DVec3::Z * 0.01);
            assert!((g - 0.8 * f).abs() < 1e-15);
            assert_eq!(node_form_factor(DVec3::ZERO, -DVec3::Z, DVec3::new(0.0, 0.0, h), -DVec3::Z), 0.0);
            assert_eq!(node_form_factor(DVec3::ZERO, DVec3::Z, DVec3::new(0.0, 0.0, h), DVec3::Z), 0.0);
        }
    }

    #[test]
    fn the_far_field_form_is_close_beyond_the_far_ratio() {
        // Receivers all around a square patch (radius √2), at the far ratio from it
        // for a group of radius r_G, facing the patch and tilted from it: the far
        // form against the exact contour integral, relative to the factor straight on.
        let (vertices, corners) = square_patch();
        let normals = vec![DVec3::Z; corners.len()];
        let areas = vec![0.5; corners.len()];
        let exact = Shooter::new(&vertices, &corners, &normals, true);
        let far = FarShooter::new(exact.centroid(), &corners, &normals, &areas, None);
        assert!((far.radius - 2f64.sqrt()).abs() < 1e-12);
        let mut worst: f64 = 0.0;
        for group_radius in [0.0, 0.5, 2.0] {
            let distance = GROUP_FAR_RATIO * (far.radius + group_radius);
            for polar in 0..9 {
                let theta = polar as f64 * 0.17; // up to 78°
                for azimuth in 0..8 {
                    let phi = azimuth as f64 * PI / 8.0;
                    let dir = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                    let point = dir * distance;
                    for tilt in [0.0, 0.6, 1.2] {
                        let normal = (-dir + DVec3::new(tilt, 0.3 * tilt, 0.0)).normalize();
                        let e = exact.form_factor_from(point, normal);
                        let straight = exact.form_factor_from(point, -dir);
                        let a = far.shot_from(point, normal).0;
                        worst = worst.max((a - e).abs() / straight);
                    }
                }
            }
        }
        // Measured: 4.9% at grazing emission (θ = 78°).
        assert!(worst < 0.06, "far form off by {worst} of the straight-on factor");
    }

    #[test]
    fn a_lone_triangle_is_split_in_four() {
        let corners = [[DVec3::ZERO, DVec3::X, DVec3::Y]];
        let centre = (DVec3::X + DVec3::Y) / 3.0;
        let far = FarShooter::new(centre, &corners, &[DVec3::Z], &[0.5], Some(&[[1.0, 2.0, 3.0]]));
        assert_eq!(far.nodes.len(), 4);
        let point = DVec3::new(0.2, 0.3, 5.0);
        let (f, sent) = far.shot_from(point, -DVec3::Z);
        let exact = crate::form_factor::point_to_triangle(point, -DVec3::Z, &corners[0], DVec3::Z);
        // Five sizes away the quarters are within 0.2% (the error falls as the size over the distance, squared).
        assert!((f - exact).abs() < 5e-3 * exact, "{f} against {exact}");
        assert!((sent[2] - 3.0 * f).abs() < 1e-15);
    }
}
