//! One shot: the exact unoccluded form factor from every receiver to the shooter
//! (Lambert's contour integral, [`crate::form_factor::point_to_triangle`]), its visible fraction
//! estimated with the shot's stratified sample rays where they can change it
//! ([`crate::visibility`]), and the gain of Eq. 3 with the receiver's reflectance.

use espelho_raycast::offset::{segment_between_endpoints, Endpoint, SurfacePoint};
use espelho_raycast::sampling::Sampler;
use espelho_raycast::{Ray, RayCaster};
use espelho_scene::Mesh;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock, PoisonError};

use crate::form_factor::{vertex_gain, Shooter, Triangle};
use crate::gather::{Gather, GatherPart, GATHER_BLOCK};
use crate::groups::{FarShooter, GroupShot, Groups, GROUP_PROBES, GROUP_RECEIVERS};
use crate::links::{read_links, LinkEntries, LinkReading, ShotPiece};
use crate::moments::MAX_NODES;
use crate::receivers::{mean_gain, Receipts, Receiver};
use crate::region::{three_phases, RegionTime};
use crate::sampling;
use crate::settings::{Accumulation, SolverSettings};
use crate::visibility::{self, Batch, Pair, Plan, SampleLegs, VisibilityCounts, VisibilityMode, PILOT};

/// Stream of the shot's sample points.
const SHOT_STREAM: u64 = 0x5348_4f54;
/// Stream of the sample points of one element of a patch, for its mirror transport.
const ELEMENT_STREAM: u64 = 0x454c_4d54;

/// Most sample points of one patch's shot: `samples` per element up to this many, then
/// this many stratified over the patch's area.
pub const MAX_PATCH_SAMPLES: u32 = 256;

/// The sample points of one shot on its shooter, shared by direct and mirror transfer.
#[derive(Debug)]
pub(crate) struct ShotSamples {
    /// The shooter, triangles and emitting normals, ready for its form factors.
    pub(crate) shooter: Shooter,
    /// The shooter in far-field form, for groups of receivers far from it ([`crate::groups`]).
    pub(crate) far: FarShooter,
    /// The points rays go to, made on first use ([`ShotSamples::rays`]) from `plan`.
    rays: OnceLock<SampleRays>,
    plan: Option<RayPlan>,
    /// This shot's number.
    pub(crate) shot_index: u64,
    /// The surface the shooter's elements belong to (a patch lies within one).
    pub(crate) surface: u32,
}

/// The sample points of a shot, what its visibility rays go to.
#[derive(Debug)]
pub(crate) struct SampleRays {
    /// The sample points, stratified, in random order except that the first
    /// [`visibility::PILOT`] lie in different quarters of the shooter (the pilot).
    pub(crate) points: Vec<DVec3>,
    /// The emitting normal at each point (its element's).
    pub(crate) normals: Vec<DVec3>,
    /// What each point counts for in the visible fraction: its element's unshot
    /// radiosity, summed over channels (one where the patch is uniform).
    pub(crate) weights: Vec<f64>,
    pub(crate) ends: Vec<Endpoint>,
}

/// What a patch's [`SampleRays`] are made from, kept until they are: the shot's
/// factors need the shooter first and its rays only later, so the points can be
/// made inside the shot's parallel region ([`unoccluded_and_shoot`]) rather than
/// before it, on one thread.
#[derive(Debug)]
struct RayPlan {
    corners: Vec<[DVec3; 3]>,
    areas: Vec<f64>,
    /// Per element: its normal, its offset scale and what its points weigh.
    normals: Vec<DVec3>,
    scales: Vec<f64>,
    weights: Vec<f64>,
    per_element: u32,
    count: u32,
    rng: Sampler,
}

impl RayPlan {
    /// The points: `count` stratified over the elements, `per_element` each when
    /// that is all of them ([`sampling::stratified_patch_points`]).
    fn make(&self) -> SampleRays {
        let mut rng = self.rng.clone();
        let samples =
            sampling::stratified_patch_points(&self.corners, &self.areas, self.per_element, self.count, &mut rng);
        let mut rays = SampleRays {
            points: Vec::with_capacity(samples.len()),
            normals: Vec::with_capacity(samples.len()),
            weights: Vec::with_capacity(samples.len()),
            ends: Vec::with_capacity(samples.len()),
        };
        for (p, k, _) in samples {
            let (normal, scale) = (self.normals[k as usize], self.scales[k as usize]);
            rays.points.push(p);
            rays.normals.push(normal);
            // A sample counts for visibility as much as its element sends.
            rays.weights.push(self.weights[k as usize]);
            rays.ends.push(SurfacePoint { position: p, normal, scale }.endpoint());
        }
        rays
    }
}

impl ShotSamples {
    /// The sample points of shot number `shot_index`, from patch `patch`: `samples` per
    /// element (up to [`MAX_PATCH_SAMPLES`] in all) stratified over its elements. A
    /// patch of one element samples exactly as an element shooter always has. With
    /// `by_nodes` a patch of several shoots by its nodes ([`Shooter::new_nodes`]), as
    /// every shot does with links on ([`crate::links`]).
    pub(crate) fn new(
        mesh: &Mesh,
        settings: &SolverSettings,
        patch: usize,
        unshot: &[[f64; 3]],
        extra: [f64; 3],
        shot_index: u64,
        by_nodes: bool,
    ) -> ShotSamples {
        let elements = mesh.patches.elements_of(patch);
        if let [e] = elements {
            return ShotSamples::of_element(
                mesh,
                settings,
                *e as usize,
                Sampler::new(settings.seed, SHOT_STREAM, shot_index),
                shot_index,
            );
        }
        let rng = Sampler::new(settings.seed, SHOT_STREAM, shot_index);
        let corners: Vec<[DVec3; 3]> = elements.iter().map(|&e| mesh.corners(&mesh.elements[e as usize])).collect();
        let areas: Vec<f64> = elements.iter().map(|&e| mesh.elements[e as usize].area).collect();
        let per_element = settings.samples;
        let count = (per_element as u64 * elements.len() as u64).min(MAX_PATCH_SAMPLES.max(per_element) as u64) as u32;
        let radiosities = patch_radiosities(mesh, patch, unshot, extra);
        let vertices: Vec<[u32; 3]> = elements.iter().map(|&e| mesh.elements[e as usize].vertices).collect();
        let element_normals: Vec<DVec3> = elements.iter().map(|&e| mesh.attributes.normal[e as usize]).collect();
        let plan = RayPlan {
            corners: Vec::new(),
            areas: Vec::new(),
            normals: element_normals.clone(),
            scales: elements.iter().map(|&e| mesh.attributes.scale[e as usize]).collect(),
            weights: match &radiosities {
                Some((b, _)) => b.iter().map(|b| b.iter().map(|x| x.abs()).sum()).collect(),
                None => vec![1.0; elements.len()],
            },
            per_element,
            count,
            rng,
        };
        // Planar when every element faces the same way (a planar surface gives them its normal).
        let planar = element_normals.iter().all(|&n| n == element_normals[0]);
        let surface = mesh.elements[elements[0] as usize].surface;
        let (shooter, far) = if by_nodes {
            // Shot by its nodes, each sending its elements' mean, so that every shot of
            // the patch, made or reused from its links, takes one kernel (crate::links).
            let held = match radiosities {
                Some((b, _)) => b,
                None => vec![[0, 1, 2].map(|c| unshot[elements[0] as usize][c] + extra[c]); elements.len()],
            };
            let shooter = Shooter::new_nodes(&vertices, &corners, &element_normals, planar, &held);
            let parts = shooter.node_parts().expect("a node shooter has nodes");
            let far = FarShooter::of_nodes(shooter.centroid(), &corners, &parts);
            (shooter, far)
        } else {
            let shooter = match radiosities {
                Some((b, mean)) => Shooter::new_weighted(&vertices, &corners, &element_normals, planar, b, mean),
                None => Shooter::new(&vertices, &corners, &element_normals, planar),
            };
            let far = FarShooter::new(shooter.centroid(), &corners, &element_normals, &areas, shooter.radiosities());
            (shooter, far)
        };
        let plan = RayPlan { corners, areas, ..plan };
        ShotSamples { shooter, far, rays: OnceLock::new(), plan: Some(plan), shot_index, surface }
    }

    /// The samples of element `shooter` alone, for element `index` of patch shot
    /// `shot_index`'s mirror transport (which follows light element by element).
    pub(crate) fn of_patch_element(
        mesh: &Mesh,
        settings: &SolverSettings,
        shooter: usize,
        shot_index: u64,
        index: usize,
    ) -> ShotSamples {
        let rng = Sampler::new(settings.seed, ELEMENT_STREAM, (shot_index << 24) | index as u64);
        ShotSamples::of_element(mesh, settings, shooter, rng, shot_index)
    }

    fn of_element(
        mesh: &Mesh,
        settings: &SolverSettings,
        shooter: usize,
        mut rng: Sampler,
        shot_index: u64,
    ) -> ShotSamples {
        let element = &mesh.elements[shooter];
        let corners = mesh.corners(element);
        let normal = mesh.attributes.normal[shooter];
        let scale = mesh.attributes.scale[shooter];
        let points = sampling::pilot_first(
            corners,
            sampling::stratified_triangle_points(corners, settings.samples, &mut rng),
            &mut rng,
        );
        let ends = points.iter().map(|&p| SurfacePoint { position: p, normal, scale }.endpoint()).collect();
        let shooter = Shooter::new(&[element.vertices], &[corners], &[normal], true);
        let rays = SampleRays { normals: vec![normal; points.len()], weights: vec![1.0; points.len()], points, ends };
        ShotSamples {
            far: FarShooter::new(shooter.centroid(), &[corners], &[normal], &[element.area], None),
            shooter,
            rays: OnceLock::from(rays),
            plan: None,
            shot_index,
            surface: element.surface,
        }
    }

    /// The shot's sample points, made now if they are not yet: a patch's are made
    /// from its plan on first use, an element's with the shooter.
    pub(crate) fn rays(&self) -> &SampleRays {
        self.rays.get_or_init(|| self.plan.as_ref().expect("samples without points keep their plan").make())
    }

    /// Whether the shooter can light receiver `r` directly at all: not when `r` lies
    /// on the shooter's own planar surface, which is flat. The in-plane test of the
    /// form factors ([`crate::form_factor::IN_PLANE_TOLERANCE`]) cannot be trusted to
    /// tell that: a surface joined from faces coplanar to the rounding of a model's
    /// printed coordinates has vertices off its triangles' planes by far more than the
    /// rounding of f64 (on the Conference Room, 5.9e-5 units at 560: a chair's flat cap
    /// whose own corner vertex took a factor of 1 from it, and whose red, reflecting
    /// 98%, then grew to 9 times the light's radiance by bouncing between neighbours).
    #[inline]
    pub(crate) fn lights(&self, r: &Receiver) -> bool {
        r.planar_surface != self.surface
    }

    /// The shooter's one triangle. Precondition: the samples are of one element.
    pub(crate) fn triangle(&self) -> &Triangle {
        debug_assert_eq!(self.shooter.triangles.len(), 1, "one element's samples");
        &self.shooter.triangles[0]
    }

    /// The sample a receiver's single ray goes to: one of the pilot's, turning with
    /// the shot so that a receiver does not always look at the same quarter.
    pub(crate) fn single_sample(&self, vertex: u32, target: u64) -> u32 {
        let pilot = visibility::PILOT.min(self.rays().points.len()) as u64;
        ((vertex as u64 + self.shot_index + target) % pilot) as u32
    }
}

/// What each element of patch `p` shoots, its unshot radiosity plus `extra` (what
/// overshooting adds to every element), and their area-weighted mean, the patch's
/// shot; `None` when they are all alike to a relative 1e-9 (then the patch is uniform).
/// Each element then sends what it holds and keeps −`extra`, as an element shooter
/// would, negative radiosities included.
fn patch_radiosities(mesh: &Mesh, p: usize, unshot: &[[f64; 3]], extra: [f64; 3]) -> Option<(Vec<[f64; 3]>, [f64; 3])> {
    let elements = mesh.patches.elements_of(p);
    let held: Vec<[f64; 3]> = elements.iter().map(|&e| [0, 1, 2].map(|c| unshot[e as usize][c] + extra[c])).collect();
    let largest = held.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    if held.iter().all(|b| (0..3).all(|c| (b[c] - held[0][c]).abs() <= 1e-9 * largest)) {
        return None;
    }
    let mut mean = [0.0f64; 3];
    for (b, &e) in held.iter().zip(elements) {
        let a = mesh.elements[e as usize].area;
        for c in 0..3 {
            mean[c] += b[c] * a;
        }
    }
    Some((held, mean.map(|m| m / mesh.patches.area[p])))
}

/// The point kernel cos θ_R cos θ_E / r² from `from` (normal `normal`) to the sample
/// `y` on a shooter of normal `shooter_normal`; zero when either cosine is not positive.
#[inline]
pub(crate) fn kernel(from: DVec3, normal: DVec3, y: DVec3, shooter_normal: DVec3) -> f64 {
    let d = y - from;
    let r2 = d.length_squared();
    let (a, b) = (d.dot(normal), -d.dot(shooter_normal));
    if a <= 0.0 || b <= 0.0 {
        0.0
    } else {
        a * b / (r2 * r2)
    }
}

/// Receivers per task of a shot (see [`shoot`]).
///
/// No task may run long: a rayon worker with nothing to steal sleeps after some 30
/// rounds of `sched_yield`, and waking it is paid at the end of the shot. 16
/// receivers are 64 rays in the common case (the pilot), at most 256 at the
/// default 16 samples. ARCHITECTURE.md ("Threads") has the measurements.
const CHUNK_RECEIVERS: usize = 16;

// A shot's task is one group of receivers, and the unoccluded pass's chunks hold whole groups.
const _: () = assert!(CHUNK_RECEIVERS == GROUP_RECEIVERS && UNOCCLUDED_CHUNK % GROUP_RECEIVERS == 0);

/// What every task of one shot shares.
#[derive(Clone, Copy)]
pub(crate) struct ShotTask<'s> {
    pub(crate) caster: &'s dyn RayCaster,
    pub(crate) samples: &'s ShotSamples,
    /// The radiosity shot, per channel.
    pub(crate) shot: [f64; 3],
    pub(crate) accumulation: Accumulation,
    pub(crate) visibility: VisibilityMode,
    /// Turns a receiver's unoccluded power F · A_v into its share of the shot
    /// (see [`unoccluded`]).
    pub(crate) share_scale: f64,
    /// The samples an element shooter takes (`[solver] samples`): what a patch's
    /// disagreeing pilot goes on to at a share of one.
    pub(crate) per_element: u32,
    /// The most a shot may add to a receiver, relative to the radiosity it holds, for
    /// the receiver to take it with its rays stopped at a pilot of four
    /// ([`crate::groups`]): the grouping tolerance when the shot may be grouped, else
    /// zero.
    pub(crate) faint_tolerance: f64,
    /// Whether a group the shot is faint for may take it as one from its probes: not
    /// when the shot makes links, which would keep the probes' one visibility for the
    /// group through every later shot of the patch ([`crate::links`]).
    pub(crate) whole_groups: bool,
}

/// Scratch space a worker thread reuses from chunk to chunk and shot to shot.
#[derive(Debug, Default)]
struct ShotBuffers {
    pairs: Vec<Pair>,
    batch: Batch,
    /// A group's probe rays ([`shoot_group`]), what they found, and which of its
    /// receivers see the shooter.
    probes: Vec<Ray>,
    probe_blocked: Vec<bool>,
    seeing: Vec<usize>,
}

thread_local! {
    /// Each worker's [`ShotBuffers`]: kept for the thread's life, so that a shot's
    /// many small tasks do not each grow fresh vectors.
    static SHOT_BUFFERS: std::cell::RefCell<ShotBuffers> = std::cell::RefCell::new(ShotBuffers::default());
}

/// The unoccluded form factor from every receiver to the shooter of `samples`, into
/// `form_factors`, and where the shooter's elements hold radiosities of their own,
/// the radiosity they send unoccluded, Σ ΔBᵢ F(v → i), into `sent` (untouched
/// otherwise); returns the share scale, the number of receivers that see the
/// shooter over their total unoccluded power Σ F · A_v (zero when none sees it).
/// Fixed chunks, summed in order: the same whatever the thread count. Every
/// receiver one by one (no groups: [`unoccluded_grouped`]).
pub(crate) fn unoccluded(
    receivers: &[Receiver],
    samples: &ShotSamples,
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
) -> f64 {
    let mut grouped = vec![GroupShot::One; receivers.len().div_ceil(GROUP_RECEIVERS)];
    unoccluded_grouped(receivers, samples, form_factors, sent, &mut [], None, &mut grouped)
}

/// [`unoccluded`] with the groups of `grouping` that may receive the shot as one
/// ([`crate::groups`]) marked in `grouped` (one flag per [`GROUP_RECEIVERS`]
/// receivers), and every receiver the shot is faint for given an estimated factor;
/// the others exact, as [`unoccluded`]. `grouping` comes with every receiver's
/// radiosity before the shot.
pub(crate) fn unoccluded_grouped(
    receivers: &[Receiver],
    samples: &ShotSamples,
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
    nodes: &mut [NodeFactors],
    grouping: Option<(&Grouping, &[[f64; 3]])>,
    grouped: &mut [GroupShot],
) -> f64 {
    let grouping = grouping.map(|(g, held)| Held { grouping: g, first: 0, radiosity: held });
    share_scale(unoccluded_parts(receivers, samples, form_factors, sent, nodes, grouping, grouped))
}

/// A [`Grouping`] over a run of receivers: the index of the first of them among
/// all, a multiple of [`GROUP_RECEIVERS`], and the radiosity each of the run holds
/// before the shot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Held<'a> {
    pub(crate) grouping: &'a Grouping<'a>,
    pub(crate) first: usize,
    pub(crate) radiosity: &'a [[f64; 3]],
}

impl<'a> Held<'a> {
    /// The part of this run that starts `offset` receivers in, `len` long.
    fn part(&self, offset: usize, len: usize) -> Held<'a> {
        Held { first: self.first + offset, radiosity: &self.radiosity[offset..offset + len], ..*self }
    }
}

/// One shot's unoccluded factors per receiver, the radiosity a weighted shooter sends
/// each unoccluded, and how each group of [`GROUP_RECEIVERS`] takes the shot: the
/// solver's buffers, reused from shot to shot.
#[derive(Debug)]
pub(crate) struct ShotFactors {
    pub(crate) form_factors: Vec<f64>,
    pub(crate) sent: Vec<[f64; 3]>,
    /// Each receiver's unoccluded factor to each node of the shooter, for links
    /// ([`crate::links`]); empty when the shots keep none.
    pub(crate) nodes: Vec<NodeFactors>,
    pub(crate) grouped: Vec<GroupShot>,
    /// The links the shot's receivers took, run by run, when it makes links
    /// ([`crate::links::LinkReading`]).
    pub(crate) links: Vec<LinkEntries>,
}

/// A receiver's unoccluded factor to each node of a shooter ([`crate::links`]).
pub(crate) type NodeFactors = [f32; MAX_NODES];

impl ShotFactors {
    /// Buffers for `receivers` receivers, with their factors by node when `links`.
    pub(crate) fn new(receivers: usize, links: bool) -> ShotFactors {
        ShotFactors {
            form_factors: vec![0.0; receivers],
            sent: vec![[0.0; 3]; receivers],
            nodes: if links { vec![[0.0; MAX_NODES]; receivers] } else { Vec::new() },
            grouped: vec![GroupShot::One; receivers.div_ceil(GROUP_RECEIVERS)],
            links: Vec::new(),
        }
    }
}

/// `nodes` in runs of `size` receivers, `count` of them, or `count` empty runs when
/// `nodes` is empty (the shot keeps no factors by node).
pub(crate) fn node_runs(nodes: &mut [NodeFactors], size: usize, count: usize) -> Vec<&mut [NodeFactors]> {
    if nodes.is_empty() {
        (0..count).map(|_| <&mut [NodeFactors]>::default()).collect()
    } else {
        nodes.chunks_mut(size).collect()
    }
}

/// What a shot's receivers need to take it in groups ([`crate::groups`]), but for
/// the radiosity each holds before the shot, which comes beside it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grouping<'a> {
    pub(crate) groups: &'a Groups,
    /// The radiosity shot, per channel.
    pub(crate) shot: [f64; 3],
    /// The most a grouped shot may add to a receiver, relative to the radiosity it holds.
    pub(crate) tolerance: f64,
}

/// The share scale of [`unoccluded`] from its chunks' parts, (Σ F · A_v, receivers
/// that see the shooter) per [`UNOCCLUDED_CHUNK`] receivers, in receiver order.
pub(crate) fn share_scale(parts: impl IntoIterator<Item = (f64, u64)>) -> f64 {
    let (power, seen) = parts.into_iter().fold((0.0, 0), |(p, n), (q, m)| (p + q, n + m));
    if power > 0.0 {
        seen as f64 / power
    } else {
        0.0
    }
}

/// [`unoccluded_grouped`]'s form factors, radiosities sent and group flags, returning
/// the parts of its share scale ([`share_scale`]): a rank's share of the receivers,
/// starting on a chunk boundary, gives the parts the one process would. `grouping`
/// covers `receivers`; `grouped` has a flag per group of them.
pub(crate) fn unoccluded_parts(
    receivers: &[Receiver],
    samples: &ShotSamples,
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
    nodes: &mut [NodeFactors],
    grouping: Option<Held>,
    grouped: &mut [GroupShot],
) -> Vec<(f64, u64)> {
    debug_assert!(grouping.is_none_or(|held| held.first % GROUP_RECEIVERS == 0));
    debug_assert_eq!(grouped.len(), receivers.len().div_ceil(GROUP_RECEIVERS));
    let node_chunks = node_runs(nodes, UNOCCLUDED_CHUNK, receivers.len().div_ceil(UNOCCLUDED_CHUNK));
    receivers
        .par_chunks(UNOCCLUDED_CHUNK)
        .zip(form_factors.par_chunks_mut(UNOCCLUDED_CHUNK))
        .zip(sent.par_chunks_mut(UNOCCLUDED_CHUNK))
        .zip(node_chunks)
        .zip(grouped.par_chunks_mut(UNOCCLUDED_CHUNK / GROUP_RECEIVERS))
        .enumerate()
        .with_max_len(1)
        .map(|(chunk_index, ((((chunk, out), out_sent), out_nodes), flags))| {
            let grouping = grouping.map(|held| held.part(chunk_index * UNOCCLUDED_CHUNK, chunk.len()));
            unoccluded_chunk(samples, chunk, out, out_sent, out_nodes, flags, grouping)
        })
        .collect()
}

/// One chunk of [`unoccluded_parts`]: its receivers' factors and group flags, and
/// its part of the share scale, (Σ F · A_v, receivers that see the shooter).
fn unoccluded_chunk(
    samples: &ShotSamples,
    receivers: &[Receiver],
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
    nodes: &mut [NodeFactors],
    flags: &mut [GroupShot],
    grouping: Option<Held>,
) -> (f64, u64) {
    let (mut power, mut seen) = (0.0, 0);
    let groups = receivers.chunks(GROUP_RECEIVERS).zip(form_factors.chunks_mut(GROUP_RECEIVERS));
    for (k, ((group, f), b)) in groups.zip(sent.chunks_mut(GROUP_RECEIVERS)).enumerate() {
        // The group's factors by node, or none: sliced in place, no allocation per chunk.
        let first = k * GROUP_RECEIVERS;
        let n: &mut [NodeFactors] = if nodes.is_empty() { &mut [] } else { &mut nodes[first..first + group.len()] };
        flags[k] = match grouping {
            Some(held) => group_unoccluded(held.part(k * GROUP_RECEIVERS, group.len()), samples, group, f, b, n),
            None => {
                exact_unoccluded(samples, group, f, b, n);
                GroupShot::One
            }
        };
        for (r, &f) in group.iter().zip(f.iter()) {
            if f > 0.0 {
                power += f * r.area;
                seen += 1;
            }
        }
    }
    (power, seen)
}

/// The exact unoccluded factors (and radiosities sent, for a weighted shooter) of `receivers`.
fn exact_unoccluded(
    samples: &ShotSamples,
    receivers: &[Receiver],
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
    nodes: &mut [NodeFactors],
) {
    let by_nodes = !nodes.is_empty();
    for (i, ((r, f), b)) in receivers.iter().zip(form_factors.iter_mut()).zip(sent.iter_mut()).enumerate() {
        let (p, n) = (r.point.position, r.point.normal);
        (*f, *b) = match (samples.lights(r), by_nodes) {
            (false, false) => (0.0, [0.0; 3]),
            (false, true) => {
                nodes[i] = [0.0; MAX_NODES];
                (0.0, [0.0; 3])
            }
            (true, false) => samples.shooter.shot_from(p, n),
            (true, true) => {
                let mut by_node = [0.0; MAX_NODES];
                let shot = samples.shooter.shot_with_nodes(p, n, &mut by_node);
                nodes[i] = by_node.map(|x| x as f32);
                shot
            }
        };
    }
}

/// The unoccluded factors of the group of `receivers` (what `held` covers) into
/// `form_factors` and `sent`, and how the group takes the shot ([`crate::groups`]).
///
/// Where the group is far from the shooter ([`Groups::far`]) each receiver's factor
/// is first estimated by the shooter's four-node far-field form; a receiver to which
/// the shot, so estimated, adds more than the tolerance of the radiosity it holds, or
/// which the estimate finds below the shooter's horizon, takes the exact factor
/// instead. Nearer, every factor is exact. The group takes the shot as one when the
/// shot is faint for every receiver that sees the shooter.
fn group_unoccluded(
    held: Held,
    samples: &ShotSamples,
    receivers: &[Receiver],
    form_factors: &mut [f64],
    sent: &mut [[f64; 3]],
    nodes: &mut [NodeFactors],
) -> GroupShot {
    let weighted = samples.shooter.weighted();
    let grouping = held.grouping;
    let far = grouping.groups.far(held.first / GROUP_RECEIVERS, &samples.far);
    let (mut seen, mut all_faint) = (false, true);
    let by_nodes = !nodes.is_empty();
    for (i, ((r, f), b)) in receivers.iter().zip(form_factors.iter_mut()).zip(sent.iter_mut()).enumerate() {
        let mut by_node = [0.0; MAX_NODES];
        if !samples.lights(r) {
            (*f, *b) = (0.0, [0.0; 3]);
            if by_nodes {
                nodes[i] = [0.0; MAX_NODES];
            }
            continue;
        }
        // From a shooter of uniform radiosity either form sends zero beside its factor.
        let (p, n) = (r.point.position, r.point.normal);
        (*f, *b) = match (far, by_nodes) {
            (true, false) => samples.far.shot_from(p, n),
            (false, false) => samples.shooter.shot_from(p, n),
            (true, true) => samples.far.shot_with_nodes(p, n, &mut by_node),
            (false, true) => samples.shooter.shot_with_nodes(p, n, &mut by_node),
        };
        let faint = *f > 0.0 && is_faint(r, weighted, grouping.shot, grouping.tolerance, *f, *b, held.radiosity[i]);
        if far && !faint {
            (*f, *b) = if by_nodes {
                samples.shooter.shot_with_nodes(p, n, &mut by_node)
            } else {
                samples.shooter.shot_from(p, n)
            };
        }
        if by_nodes {
            nodes[i] = by_node.map(|x| x as f32);
        }
        if *f > 0.0 {
            seen = true;
            all_faint &= faint;
        }
    }
    if seen && all_faint {
        GroupShot::Whole
    } else {
        GroupShot::One
    }
}

/// Receivers per task of [`unoccluded`]: a contour integral each, about 0.1 µs.
pub(crate) const UNOCCLUDED_CHUNK: usize = 16;

/// Shoots the task's radiosity to every receiver, given their unoccluded form
/// factors and which groups may take it as one (`grouped`, [`unoccluded_grouped`]):
/// writes each receiver's gain into `receipts.gains`, adds it to
/// `receipts.radiosity`, returns the rays cast and how they were spent. A group
/// whose probes disagree takes the shot receiver by receiver, with the factors it has.
pub(crate) fn shoot(
    receivers: &[Receiver],
    form_factors: &[f64],
    sent: &[[f64; 3]],
    grouped: &[GroupShot],
    task: &ShotTask,
    receipts: &mut Receipts,
) -> (u64, VisibilityCounts) {
    shoot_into(receivers, form_factors, sent, grouped, task, &mut receipts.gains, &mut receipts.radiosity)
}

/// [`shoot`] into the gains and radiosities of `receivers` alone (slices as long as
/// it, and a flag per group of it).
pub(crate) fn shoot_into(
    receivers: &[Receiver],
    form_factors: &[f64],
    sent: &[[f64; 3]],
    grouped: &[GroupShot],
    task: &ShotTask,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> (u64, VisibilityCounts) {
    debug_assert_eq!(grouped.len(), receivers.len().div_ceil(GROUP_RECEIVERS));
    // Fixed runs of receivers, one task each, whatever the thread count, and all the
    // casting inside this one parallel region, so that no worker idles long enough
    // between shots to fall asleep. A run is a group.
    receivers
        .par_chunks(CHUNK_RECEIVERS)
        .zip(form_factors.par_chunks(CHUNK_RECEIVERS))
        .zip(sent.par_chunks(CHUNK_RECEIVERS))
        .zip(grouped.par_iter())
        .zip(gains.par_chunks_mut(CHUNK_RECEIVERS))
        .zip(radiosity.par_chunks_mut(CHUNK_RECEIVERS))
        .with_max_len(1)
        .map(|(((((chunk, chunk_factors), chunk_sent), &how), chunk_gains), chunk_radiosity)| {
            shoot_task(task, chunk, chunk_factors, chunk_sent, how, chunk_gains, chunk_radiosity)
        })
        .reduce(|| (0, VisibilityCounts::default()), add_casts)
}

// The fused region's chunks are the shot's tasks: one group each.
const _: () = assert!(UNOCCLUDED_CHUNK == CHUNK_RECEIVERS);

/// One chunk of [`unoccluded_and_shoot`]: a group of receivers, what the shot
/// finds for them, and its part of the share scale.
struct FusedChunk<'c> {
    receivers: &'c [Receiver],
    form_factors: &'c mut [f64],
    sent: &'c mut [[f64; 3]],
    nodes: &'c mut [NodeFactors],
    how: &'c mut GroupShot,
    gains: &'c mut [[f64; 3]],
    radiosity: &'c mut [[f64; 3]],
}

/// Most receivers for which [`unoccluded_and_shoot`] runs its two phases in one
/// region. Above it a shot is long enough that its two regions cost nothing
/// measurable, and they are a few percent faster than the one (the Conference Room,
/// 244 441 receivers: docs/performance.md).
pub(crate) const FUSED_MAX_RECEIVERS: usize = 8192;

/// [`unoccluded_grouped`] then [`shoot`] ([`ShotDone`]); with a `reading`, each
/// receiver's links into `factors.links` ([`read_links`]'s runs). `grouping` comes
/// with `receipts`' radiosities. Up to [`FUSED_MAX_RECEIVERS`] the two run in one
/// parallel region instead of two ([`crate::region`]), the links of each run of
/// [`LINK_RUN`] receivers are read as soon as the run's last chunk is shot, and
/// with a `then_gather` the region goes on to add the shot's gains to the elements'
/// unshot radiosity ([`FusedGather`]).
///
/// The result is the same bit for bit either way, whatever the thread count: each
/// chunk's outcome is its own, the share scale is summed over chunks in order, and
/// rays and counts are integers.
pub(crate) fn unoccluded_and_shoot(
    receivers: &[Receiver],
    factors: &mut ShotFactors,
    grouping: Option<&Grouping>,
    task: &ShotTask,
    reading: Option<&LinkReading>,
    receipts: &mut Receipts,
    then_gather: Option<FusedGather>,
) -> ShotDone {
    let ShotFactors { form_factors, sent, nodes, grouped, links } = factors;
    if receivers.len() > FUSED_MAX_RECEIVERS {
        let held = grouping.map(|g| (g, receipts.radiosity.as_slice()));
        let share_scale = unoccluded_grouped(receivers, task.samples, form_factors, sent, nodes, held, grouped);
        let task = ShotTask { share_scale, ..*task };
        // The points before the shot's tasks, which would otherwise wait for the first to make them.
        task.samples.rays();
        let (rays, counts) = shoot(receivers, form_factors, sent, grouped, &task, receipts);
        if let Some(reading) = reading {
            let factors = (form_factors.as_slice(), sent.as_slice(), nodes.as_slice());
            read_links(reading, receivers, factors, &receipts.gains, (LINK_RUN, &|_| true), links);
        }
        return ShotDone { share_scale, rays, counts, region: None, gathered: None };
    }
    let count = receivers.len().div_ceil(CHUNK_RECEIVERS);
    // With a gather, the elements' unshot radiosity in its blocks, gathered once
    // every gain is in (a third phase), and where the chunks publish their gains.
    let (gather, blocks) = match then_gather {
        Some(FusedGather { gather, unshot, published }) => {
            let blocks: Vec<Mutex<&mut [[f64; 3]]>> = unshot.chunks_mut(GATHER_BLOCK).map(Mutex::new).collect();
            (Some((gather, published)), blocks)
        }
        None => (None, Vec::new()),
    };
    let node_chunks = node_runs(nodes, CHUNK_RECEIVERS, count);
    // With a reading, the links in runs of LINK_RUN receivers, each read by the worker
    // that shoots the run's last chunk: a run's allocations once, not per chunk.
    let runs = if reading.is_some() { count.div_ceil(RUN_CHUNKS) } else { 0 };
    links.clear();
    links.resize_with(runs, LinkEntries::default);
    let run_links: Vec<Mutex<&mut LinkEntries>> = links.iter_mut().map(Mutex::new).collect();
    let chunks_left: Vec<AtomicUsize> =
        (0..runs).map(|run| AtomicUsize::new(RUN_CHUNKS.min(count - run * RUN_CHUNKS))).collect();
    let chunks: Vec<Mutex<FusedChunk>> = receivers
        .chunks(CHUNK_RECEIVERS)
        .zip(form_factors.chunks_mut(CHUNK_RECEIVERS))
        .zip(sent.chunks_mut(CHUNK_RECEIVERS))
        .zip(node_chunks)
        .zip(grouped.iter_mut())
        .zip(receipts.gains.chunks_mut(CHUNK_RECEIVERS))
        .zip(receipts.radiosity.chunks_mut(CHUNK_RECEIVERS))
        .map(|((((((receivers, form_factors), sent), nodes), how), gains), radiosity)| {
            Mutex::new(FusedChunk { receivers, form_factors, sent, nodes, how, gains, radiosity })
        })
        .collect();
    // Each chunk is taken by one worker at a time: its lock is never contended.
    let lock = |i: usize| chunks[i].lock().unwrap_or_else(PoisonError::into_inner);
    let factors = |i: usize| {
        // The leading thread's first index (the front's first) also makes the shot's
        // points, which only the second phase needs: while it does, the other workers
        // take more of the first phase.
        if i == 0 {
            task.samples.rays();
        }
        let mut chunk = lock(i);
        let c = &mut *chunk;
        let held = grouping.map(|grouping| Held { grouping, first: i * CHUNK_RECEIVERS, radiosity: c.radiosity });
        unoccluded_chunk(task.samples, c.receivers, c.form_factors, c.sent, c.nodes, std::slice::from_mut(c.how), held)
    };
    let scale = |parts: &[(f64, u64)]| share_scale(parts.iter().copied());
    let shot = |i: usize, &share_scale: &f64| {
        let cast = {
            let mut chunk = lock(i);
            let c = &mut *chunk;
            let task = ShotTask { share_scale, ..*task };
            let cast = shoot_task(&task, c.receivers, c.form_factors, c.sent, *c.how, c.gains, c.radiosity);
            if let Some((_, published)) = gather {
                publish(published, i * CHUNK_RECEIVERS, c.gains);
            }
            cast
        };
        // The last of a run's chunks to be shot reads the run's links: the others are
        // done, so their locks are free.
        let run = i / RUN_CHUNKS;
        if let Some(reading) = reading.filter(|_| chunks_left[run].fetch_sub(1, Ordering::AcqRel) == 1) {
            let indices = run * RUN_CHUNKS..((run + 1) * RUN_CHUNKS).min(count);
            let done: Vec<_> = indices.clone().map(lock).collect();
            let pieces = done.iter().zip(indices).map(|(c, j)| ShotPiece {
                first: j * CHUNK_RECEIVERS,
                receivers: c.receivers,
                form_factors: c.form_factors,
                sent: c.sent,
                nodes: c.nodes,
                gains: c.gains,
            });
            let receivers = done.iter().map(|c| c.receivers.len()).sum();
            let mut entries = run_links[run].lock().unwrap_or_else(PoisonError::into_inner);
            reading.read_pieces(receivers, pieces, &mut entries);
        }
        cast
    };
    let identity = || (0, VisibilityCounts::default());
    let gather_block = |j: usize| {
        let (gather, published) = gather.expect("blocks only with a gather");
        let mut block = blocks[j].lock().unwrap_or_else(PoisonError::into_inner);
        gather.gather_block(j, &mut block, |[x, y, z]| mean_gain([x, y, z].map(|r| published_gain(published, r))))
    };
    let third = (blocks.len(), gather_block);
    let (share_scale, (rays, counts), parts, time) =
        three_phases(chunks.len(), factors, scale, shot, identity, add_casts, third);
    let gathered = gather.is_some().then_some(parts);
    ShotDone { share_scale, rays, counts, region: Some(time), gathered }
}

/// What [`unoccluded_and_shoot`] did: the share scale found (which replaces the
/// task's), the rays cast and their counts, the region's time when the shot ran in
/// one, and the gather's blocks when the region did the gather.
#[derive(Debug)]
pub(crate) struct ShotDone {
    pub(crate) share_scale: f64,
    pub(crate) rays: u64,
    pub(crate) counts: VisibilityCounts,
    pub(crate) region: Option<RegionTime>,
    /// The gather's blocks ([`Gather::gather_block`], in order), for
    /// [`Gather::finish`].
    pub(crate) gathered: Option<Vec<GatherPart>>,
}

/// The gather a small shot's region does once its gains are in, where nothing else
/// changes them before the next gather (no mirror transport): every element's
/// unshot radiosity gains its vertices' mean gain, block by block as
/// [`Gather::gather_unshot`] does, and the next gather is only
/// [`Gather::finish`]. The gains are read from `published`, where each chunk of the
/// shot copies its own as it is shot: the chunks hold theirs behind their locks.
#[derive(Debug)]
pub(crate) struct FusedGather<'a> {
    pub(crate) gather: &'a Gather<'a>,
    pub(crate) unshot: &'a mut [[f64; 3]],
    /// Three words per receiver, the bits of its gain's channels ([`gain_room`]).
    pub(crate) published: &'a [AtomicU64],
}

/// Copies the gains of receivers `first..first + gains.len()` into `published`.
fn publish(published: &[AtomicU64], first: usize, gains: &[[f64; 3]]) {
    for (r, gain) in gains.iter().enumerate() {
        for (c, &g) in gain.iter().enumerate() {
            // The region's barrier orders these before any read of them.
            published[3 * (first + r) + c].store(g.to_bits(), Ordering::Relaxed);
        }
    }
}

/// Room to publish `receivers` receivers' gains ([`FusedGather::published`]).
pub(crate) fn gain_room(receivers: usize) -> Vec<AtomicU64> {
    (0..3 * receivers).map(|_| AtomicU64::new(0)).collect()
}

/// Receiver `r`'s gain, as published.
fn published_gain(published: &[AtomicU64], r: u32) -> [f64; 3] {
    let r = 3 * r as usize;
    [0, 1, 2].map(|c| f64::from_bits(published[r + c].load(Ordering::Relaxed)))
}

/// Receivers per run of a shot's links, read after the shot ([`read_links`]) or,
/// in the fused region, by the worker that shoots a run's last chunk: a divisor of
/// the dealt block, so that every run is one rank's.
pub(crate) const LINK_RUN: usize = 256;

/// The fused region's chunks per run of links.
const RUN_CHUNKS: usize = LINK_RUN / CHUNK_RECEIVERS;
const _: () = assert!(LINK_RUN % CHUNK_RECEIVERS == 0);

/// One task of a shot ([`shoot_into`]'s, or the second phase of
/// [`unoccluded_and_shoot`]'s region): the shot to one group of receivers, as one
/// when `how` lets it and its probes agree, else one by one.
fn shoot_task(
    task: &ShotTask,
    receivers: &[Receiver],
    form_factors: &[f64],
    sent: &[[f64; 3]],
    how: GroupShot,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> (u64, VisibilityCounts) {
    // A caster that enters rayon may start another task of the shot while this
    // one holds the buffers: that task gets fresh ones.
    SHOT_BUFFERS.with(|cell| {
        let mut fresh = ShotBuffers::default();
        let mut held = cell.try_borrow_mut();
        let buffers = match held.as_mut() {
            Ok(buffers) => &mut **buffers,
            Err(_) => &mut fresh,
        };
        let whole = how == GroupShot::Whole && task.whole_groups;
        let mut probed = 0;
        if whole {
            match shoot_group(task, receivers, form_factors, sent, buffers, gains, radiosity) {
                Ok(whole) => return whole,
                Err(rays) => probed = rays,
            }
        }
        // One by one; in a group whose probes disagreed every receiver is faint.
        let run = Run { receivers, form_factors, sent };
        let (cast, mut counts) = shoot_chunk(task, run, buffers, gains, radiosity);
        counts.groups_split += u64::from(whole);
        (cast + probed, counts)
    })
}

/// A group's shot as one ([`crate::groups`]): [`GROUP_PROBES`] rays from receivers
/// spread over the group (among those that see the shooter) to samples in different
/// quarters of the shooter. When they agree, every receiver takes its factor (the
/// far-field form's or the exact one, as [`unoccluded_grouped`] chose) times that
/// visibility (writing its gain and adding it to its radiosity)
/// and the rays cast are returned; when they disagree, or fewer than two could be
/// cast, nothing is written and `Err` holds the rays the probes cast.
fn shoot_group(
    task: &ShotTask,
    receivers: &[Receiver],
    form_factors: &[f64],
    sent: &[[f64; 3]],
    buffers: &mut ShotBuffers,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> Result<(u64, VisibilityCounts), u64> {
    let samples = task.samples;
    let rays = samples.rays();
    let ShotBuffers { probes, probe_blocked, seeing, .. } = buffers;
    seeing.clear();
    seeing.extend((0..receivers.len()).filter(|&i| form_factors[i] > 0.0));
    probes.clear();
    let pilot = visibility::PILOT.min(rays.points.len());
    let wanted = GROUP_PROBES.min(seeing.len());
    for k in 0..wanted {
        let r = &receivers[seeing[k * seeing.len() / wanted]];
        let i = (k + samples.shot_index as usize) % pilot;
        if kernel(r.point.position, r.point.normal, rays.points[i], rays.normals[i]) > 0.0 {
            probes.push(segment_between_endpoints(&r.origin, &rays.ends[i]));
        }
    }
    if probes.len() < 2 {
        return Err(0);
    }
    probe_blocked.clear();
    probe_blocked.resize(probes.len(), false);
    task.caster.occluded(probes, probe_blocked);
    let blocked = probe_blocked[0];
    if probe_blocked.iter().any(|&b| b != blocked) {
        return Err(probes.len() as u64);
    }
    let visible = if blocked { 0.0 } else { 1.0 };
    for (slot, ((r, gain), b)) in receivers.iter().zip(gains.iter_mut()).zip(radiosity.iter_mut()).enumerate() {
        let f = form_factors[slot];
        receive(task, r, f, sent[slot], f * visible, gain, b);
    }
    let counts = VisibilityCounts { groups_whole: 1, ..VisibilityCounts::default() };
    Ok((probes.len() as u64, counts))
}

/// What receiver `r` gains from the task's shot, written into `gain` and added to its
/// radiosity `b`, given its unoccluded factor, what a weighted shooter sends it
/// unoccluded (`sent`), and its visible factor F · V: Eq. 3 with the receiver's
/// reflectance, ρ_v F V ΔB, or for a weighted shooter ρ_v V Σ ΔBᵢ F(v → i), the
/// visible fraction of what its elements send.
#[inline]
fn receive(
    task: &ShotTask,
    r: &Receiver,
    unoccluded: f64,
    sent: [f64; 3],
    visible: f64,
    gain: &mut [f64; 3],
    b: &mut [f64; 3],
) {
    *gain = if task.samples.shooter.weighted() {
        let fraction = if unoccluded > 0.0 { visible / unoccluded } else { 0.0 };
        [0, 1, 2].map(|c| r.reflectance[c] * sent[c] * fraction)
    } else {
        vertex_gain(r.reflectance, task.shot, visible)
    };
    for c in 0..3 {
        b[c] = task.accumulation.store(b[c] + gain[c]);
    }
}

/// Whether the task's shot is faint for receiver `r` ([`is_faint`] at the task's
/// faint tolerance; never at zero).
#[inline]
fn faint_receiver(task: &ShotTask, r: &Receiver, f: f64, sent: [f64; 3], held: [f64; 3]) -> bool {
    let weighted = task.samples.shooter.weighted();
    task.faint_tolerance > 0.0 && is_faint(r, weighted, task.shot, task.faint_tolerance, f, sent, held)
}

/// Whether a shot of radiosity `shot` is faint for receiver `r` ([`crate::groups`]):
/// unoccluded (factor `f`, or what a `weighted` shooter sends, `sent`) it adds at most
/// `tolerance` of the radiosity `held` the receiver holds before it, each summed over
/// the channels in magnitude. A receiver that holds nothing yet (in shadow, or
/// covered) passes only if it reflects nothing, when its gain is zero whatever it sees.
#[inline]
fn is_faint(
    r: &Receiver,
    weighted: bool,
    shot: [f64; 3],
    tolerance: f64,
    f: f64,
    sent: [f64; 3],
    held: [f64; 3],
) -> bool {
    let gain: f64 = (0..3).map(|c| (r.reflectance[c] * if weighted { sent[c] } else { shot[c] * f }).abs()).sum();
    let held: f64 = held.iter().map(|x| x.abs()).sum();
    gain <= tolerance * held
}

/// Two tasks' rays and counts, added: the reduction of every shot's tasks.
pub(crate) fn add_casts(
    (a, mut ca): (u64, VisibilityCounts),
    (b, cb): (u64, VisibilityCounts),
) -> (u64, VisibilityCounts) {
    ca.add(&cb);
    (a + b, ca)
}

/// A run of receivers with their unoccluded form factors.
#[derive(Clone, Copy)]
struct Run<'a> {
    receivers: &'a [Receiver],
    form_factors: &'a [f64],
    /// What a weighted shooter sends each receiver unoccluded ([`unoccluded`]).
    sent: &'a [[f64; 3]],
}

/// One task of [`shoot`]: writes the gains of the run's receivers into `gains`, adds
/// them to `radiosity` (both as long as the run), returns the rays cast and their counts.
fn shoot_chunk(
    task: &ShotTask,
    run: Run,
    buffers: &mut ShotBuffers,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> (u64, VisibilityCounts) {
    let samples = task.samples;
    let points = samples.rays();
    let ShotBuffers { pairs, batch, .. } = buffers;
    let patch = samples.shooter.triangles.len() > 1;
    pairs.clear();
    let mut faint = 0;
    for (slot, (r, &f)) in run.receivers.iter().zip(run.form_factors).enumerate() {
        if f > 0.0 {
            let share = f * r.area * task.share_scale;
            let pair = if faint_receiver(task, r, f, run.sent[slot], radiosity[slot]) {
                // A faint shot to this receiver: its plan, stopped at a pilot of four
                // ([`crate::groups`]).
                let plan = if patch {
                    visibility::patch_plan(task.visibility, share)
                } else {
                    visibility::plan(task.visibility, share)
                };
                let plan = if plan == Plan::Full { Plan::Pilot(PILOT) } else { plan };
                faint += 1;
                Pair::new(slot as u32, 0, f, plan, samples.single_sample(r.vertex, 0)).refining_to(PILOT as u32)
            } else if patch {
                let plan = visibility::patch_plan(task.visibility, share);
                let refine = match task.visibility {
                    VisibilityMode::Full => u32::MAX,
                    VisibilityMode::Adaptive => {
                        visibility::patch_refinement(share, task.per_element, points.points.len())
                    }
                };
                Pair::new(slot as u32, 0, f, plan, samples.single_sample(r.vertex, 0)).refining_to(refine)
            } else {
                Pair::new(
                    slot as u32,
                    0,
                    f,
                    visibility::plan(task.visibility, share),
                    samples.single_sample(r.vertex, 0),
                )
            };
            pairs.push(pair);
        }
    }
    let mut counts = VisibilityCounts { faint, ..VisibilityCounts::default() };
    let cast = visibility::estimate(task.caster, batch, pairs, points.points.len(), &mut counts, |pair, i, rays| {
        let r = &run.receivers[pair.slot as usize];
        let weight = kernel(r.point.position, r.point.normal, points.points[i], points.normals[i]) * points.weights[i];
        if weight <= 0.0 {
            return SampleLegs::Ignore;
        }
        rays.push(segment_between_endpoints(&r.origin, &points.ends[i]));
        SampleLegs::Cast(weight)
    });
    let mut pending = pairs.iter().peekable();
    for (slot, ((r, gain), b)) in run.receivers.iter().zip(gains.iter_mut()).zip(radiosity.iter_mut()).enumerate() {
        let mut f = 0.0;
        while let Some(pair) = pending.next_if(|p| p.slot as usize == slot) {
            f += pair.visible_form_factor();
        }
        receive(task, r, run.form_factors[slot], run.sent[slot], f, gain, b);
    }
    (cast, counts)
}
