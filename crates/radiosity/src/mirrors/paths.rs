//! The one-ray mirror paths every mode traces: from a shooter's centre one ray to
//! each mirror patch's centre, reflected at every mirror it meets until it lands
//! on a diffuse element, meets the depth cap, or leaves. A path depends only on
//! geometry, so each shooter's paths are traced at its first shot, summed per
//! receiving element, and scaled by every later shot of it.

use espelho_raycast::offset::{ray_from, segment_between_endpoints, Endpoint, SurfacePoint};
use espelho_raycast::{Coherence, Hit};
use espelho_scene::{MaterialKind, Mesh, Scene, Surface};
use glam::DVec3;
use rayon::prelude::*;

use super::{MirrorBalance, MirrorContext, MirrorShot};
use crate::form_factor::{paper_form_factor, Triangle};
use crate::receivers::Receipts;
use crate::shoot::{kernel, ShotTask};
use crate::visibility::{self, Batch, Pair, SampleLegs, VisibilityCounts};

/// How a traced mirror path ends.
#[derive(Debug, Clone, Copy)]
enum PathEnd {
    /// On diffuse element `element`; `paper` holds A_E · f / n_v for its three
    /// vertices (Eq. 10/13, divided by the number of elements sharing each vertex;
    /// zero unless the seed's deposit asked for it).
    Receiver {
        element: u32,
        paper: [f64; 3],
    },
    DepthCap,
    Escaped,
}

/// A mirror path from a shooter's centre through one mirror patch and on.
#[derive(Debug, Clone, Copy)]
struct MirrorPath {
    /// F(E → S) to the first mirror patch.
    form_factor: f64,
    /// Π ρ_S along the chain.
    throughput: [f64; 3],
    /// Fraction absorbed by the mirrors on the way (1 − Π ρ_S when the path ends).
    absorbed: [f64; 3],
    end: PathEnd,
}

/// A shooter's mirror paths summed up: all that every later shot of it needs.
/// Paths ending on the same receiving element are merged, so the memory kept per
/// shooter grows with the elements its mirror light reaches, not with the patches.
#[derive(Debug, Clone, Default)]
pub(crate) struct ShooterPaths {
    paths: u64,
    paths_at_depth_cap: u64,
    /// Σ F(E → S) over the paths.
    form_factor: f64,
    /// Σ F · (absorbed fraction), Σ F · Π ρ_S over escaped paths and over capped ones.
    absorbed: [f64; 3],
    escaped: [f64; 3],
    capped: [f64; 3],
    /// Per receiving element: Σ F · Π ρ_S (flux) and Σ Π ρ_S · A_E f / n_v for its three vertices (paper).
    receivers: Vec<(u32, [f64; 3], [[f64; 3]; 3])>,
}

impl ShooterPaths {
    fn from_paths(paths: &[MirrorPath]) -> ShooterPaths {
        let mut sum = ShooterPaths { paths: paths.len() as u64, ..Default::default() };
        let mut receivers: std::collections::BTreeMap<u32, ([f64; 3], [[f64; 3]; 3])> = Default::default();
        for p in paths {
            sum.form_factor += p.form_factor;
            for c in 0..3 {
                sum.absorbed[c] += p.form_factor * p.absorbed[c];
            }
            match p.end {
                PathEnd::Escaped => (0..3).for_each(|c| sum.escaped[c] += p.form_factor * p.throughput[c]),
                PathEnd::DepthCap => {
                    sum.paths_at_depth_cap += 1;
                    (0..3).for_each(|c| sum.capped[c] += p.form_factor * p.throughput[c]);
                }
                PathEnd::Receiver { element, paper } => {
                    let entry = receivers.entry(element).or_default();
                    for c in 0..3 {
                        entry.0[c] += p.form_factor * p.throughput[c];
                        for (k, f) in paper.iter().enumerate() {
                            entry.1[k][c] += p.throughput[c] * f;
                        }
                    }
                }
            }
        }
        sum.receivers = receivers.into_iter().map(|(e, (f, p))| (e, f, p)).collect();
        sum
    }
}

/// Mirror patches per task when a shooter's patches are found and their visibility estimated.
const PATCH_CHUNK: usize = 64;

/// What a mirror transport keeps during one solve.
#[derive(Debug, Default)]
pub(crate) struct MirrorState {
    /// Traced paths per shooter, filled at its first shot.
    paths: Vec<Option<ShooterPaths>>,
    pub(crate) balance: MirrorBalance,
    /// Shots whose chains of apertures were cut to a lower depth (`images`), and the
    /// lowest depth a shot was cut to (`u32::MAX` while none was).
    pub(crate) depth_limited_shots: u64,
    pub(crate) least_depth: u32,
}

/// How a receiving element's vertices gain from the power that arrives on it by way
/// of mirrors, one channel at a time: given the power arriving on the element, its
/// reflectance, the shooter's radiosity shot, the seed's A_E f / n_v of its three
/// vertices and the sums of the areas around them, the gain of each vertex.
pub(crate) type DepositRule =
    fn(arriving: f64, reflectance: f64, shot: f64, paper: [f64; 3], area_sums: [f64; 3]) -> [f64; 3];

/// The mirror patches a shooter can reach, and the tracing of their centre rays.
#[derive(Debug)]
pub(crate) struct CentreRays {
    /// Mirror elements with a diffuse surface in front of them.
    patches: Vec<u32>,
    /// Each patch as a receiving triangle of the shooters' form factors.
    patch_triangles: Vec<Triangle>,
    /// Σ of the areas of the elements around each vertex.
    pub(crate) vertex_area_sum: Vec<f64>,
}

impl CentreRays {
    /// Precondition: `mesh` was built from `scene`.
    pub(crate) fn new(scene: &Scene, mesh: &Mesh) -> CentreRays {
        // A patch with no diffuse surface in front of it can never be seen by a
        // shooter: it is dropped here and costs nothing afterwards.
        let diffuse: Vec<&Surface> =
            scene.surfaces.iter().filter(|s| scene.material_of(s).kind == MaterialKind::Diffuse).collect();
        let patches: Vec<u32> = (0..mesh.elements.len() as u32)
            .filter(|&e| mesh.attributes.is_mirror(e as usize))
            .filter(|&e| {
                let (p, n) = (mesh.corners(&mesh.elements[e as usize])[0], mesh.attributes.normal[e as usize]);
                diffuse.iter().any(|s| s.corners.iter().any(|c| (*c - p).dot(n) > 0.0))
            })
            .collect();
        let mut vertex_area_sum = vec![0.0; mesh.positions.len()];
        for e in &mesh.elements {
            for v in e.vertices {
                vertex_area_sum[v as usize] += e.area;
            }
        }
        let patch_triangles = patches
            .iter()
            .map(|&s| Triangle::new(mesh.corners(&mesh.elements[s as usize]), mesh.attributes.normal[s as usize]))
            .collect();
        CentreRays { patches, patch_triangles, vertex_area_sum }
    }

    pub(crate) fn patch_count(&self) -> usize {
        self.patches.len()
    }

    pub(crate) fn begin(&self, mesh: &Mesh) -> MirrorState {
        MirrorState {
            paths: vec![None; mesh.elements.len()],
            balance: MirrorBalance::default(),
            depth_limited_shots: 0,
            least_depth: u32::MAX,
        }
    }

    /// Accounts `shot` along its shooter's paths (tracing them at its first shot) in
    /// the balance and, given a deposit rule, deposits it. `valence` (the number of
    /// elements sharing each vertex) is given when the seed's factors are wanted.
    /// Returns the rays cast.
    pub(crate) fn shoot(
        &self,
        ctx: &MirrorContext,
        state: &mut MirrorState,
        shot: &MirrorShot,
        valence: Option<&[u32]>,
        deposit: Option<(DepositRule, &mut Receipts)>,
    ) -> u64 {
        let shooter = shot.shooter;
        let mut rays = 0;
        if state.paths[shooter].is_none() {
            let (paths, cast) = self.shooter_paths(ctx, shot, valence);
            state.paths[shooter] = Some(paths);
            rays = cast;
        }
        state.balance.rays += rays;
        if let Some(paths) = &state.paths[shooter] {
            self.deposit(ctx, shooter, shot.task.shot, paths, &mut state.balance, deposit);
        }
        rays
    }

    /// [`CentreRays::shoot`]'s tracing for every shooter among `shots` that has none
    /// yet, the shooters in parallel, and their rays counted in the balance; returns
    /// the rays cast. Under MPI a trace shares its work among the ranks with
    /// collectives, which must come one at a time: there `shoot` traces, shooter by shooter.
    pub(crate) fn trace_first_shots(
        &self,
        ctx: &MirrorContext,
        state: &mut MirrorState,
        shots: &[MirrorShot],
        valence: Option<&[u32]>,
    ) -> u64 {
        if ctx.ranks.size() > 1 {
            return 0;
        }
        let traced: Vec<(usize, ShooterPaths, u64)> = shots
            .par_iter()
            .with_max_len(1)
            .filter(|shot| state.paths[shot.shooter].is_none())
            .map(|shot| {
                let (paths, cast) = self.shooter_paths(ctx, shot, valence);
                (shot.shooter, paths, cast)
            })
            .collect();
        let mut rays = 0;
        for (shooter, paths, cast) in traced {
            state.paths[shooter] = Some(paths);
            rays += cast;
        }
        state.balance.rays += rays;
        rays
    }

    /// The shot's shooter's paths traced ([`CentreRays::trace`]) and summed per
    /// receiving element, and the rays cast.
    fn shooter_paths(&self, ctx: &MirrorContext, shot: &MirrorShot, valence: Option<&[u32]>) -> (ShooterPaths, u64) {
        let (paths, cast) = self.trace(ctx, &shot.task, shot.shooter, valence);
        (ShooterPaths::from_paths(&paths), cast)
    }

    /// Finds the mirror patches the shooter sees and F(E → S) to each, then follows
    /// one centre ray from each seen patch's centre through reflections to the first
    /// diffuse element, the depth cap, or nothing. Returns the paths and the rays cast.
    ///
    /// F(E → S) is the exact unoccluded factor from the shooter's centre, where the
    /// centre ray leaves (Lambert's contour integral over the patch), times the
    /// visible fraction that the shot's samples on E find towards the patch's centre
    /// ([`crate::visibility`], the patch's share being F(E → S) against the mean over
    /// the patches it sees). The factor from the shooter's centre, rather than by
    /// reciprocity from the patch's, measured closer to one in the mirror furnace
    /// (mean row-sum bias 0.05% against 0.14%).
    fn trace(
        &self,
        ctx: &MirrorContext,
        task: &ShotTask,
        shooter: usize,
        valence: Option<&[u32]>,
    ) -> (Vec<MirrorPath>, u64) {
        let mesh = ctx.mesh;
        let attributes = &mesh.attributes;
        let samples = task.samples;
        let c_e = mesh.centroid(shooter);
        let n_e = attributes.normal[shooter];
        let a_e = mesh.elements[shooter].area;

        // Candidates: mirror patches in front of the shooter and facing it (a large
        // mirror has thousands: in parallel, in fixed chunks).
        // Collected in place, one slot per patch, then filtered: an unindexed parallel
        // collect would gather its pieces in a list and copy them together.
        let mut slots: Vec<Option<(u32, f64)>> = Vec::with_capacity(self.patches.len());
        self.patches
            .par_iter()
            .zip(&self.patch_triangles)
            .with_min_len(PATCH_CHUNK)
            .map(|(&s, triangle)| {
                let f = triangle.form_factor_from(c_e, n_e);
                (f > 0.0 && (mesh.centroid(s as usize) - c_e).dot(n_e) > 0.0).then_some((s, f))
            })
            .collect_into_vec(&mut slots);
        let candidates: Vec<(u32, f64)> = slots.into_iter().flatten().collect();
        // A patch's share is against the patches' mean: a large mirror in front of a
        // shooter takes most of its power, and against the receivers' mean every patch
        // would take every sample.
        let mean = candidates.iter().map(|c| c.1).sum::<f64>() / candidates.len().max(1) as f64;
        let mut pairs: Vec<Pair> = candidates
            .iter()
            .enumerate()
            .map(|(target, &(s, f))| {
                let plan = visibility::plan(task.visibility, f / mean);
                Pair::new(0, target as u32, f, plan, samples.single_sample(s, 0))
            })
            .collect();
        // Each candidate's centre, and that centre as the end of its visibility rays.
        let ends: Vec<(u32, SurfacePoint, Endpoint)> = candidates
            .iter()
            .map(|&(s, _)| {
                let e = s as usize;
                let centre = SurfacePoint {
                    position: mesh.centroid(e),
                    normal: attributes.normal[e],
                    scale: attributes.scale[e],
                };
                (s, centre, centre.endpoint())
            })
            .collect();
        // (How the patches spent their rays is not counted: the counts are the direct transfer's.)
        // Shared among ranks in runs of whole chunks, then exchanged: the visible
        // factors, and the rays every rank cast.
        let (ranks, size) = (ctx.ranks, ctx.ranks.size());
        let mine = espelho_cluster::share(pairs.len(), PATCH_CHUNK, ranks.rank(), size);
        let sample_rays = samples.rays();
        let mut cast: u64 = pairs[mine.clone()]
            .par_chunks_mut(PATCH_CHUNK)
            .with_max_len(1)
            .map_init(Batch::default, |batch, chunk| {
                visibility::estimate(
                    task.caster,
                    batch,
                    chunk,
                    sample_rays.points.len(),
                    &mut VisibilityCounts::default(),
                    |pair, i, rays| {
                        let (_, centre, end) = &ends[pair.target as usize];
                        let weight = kernel(centre.position, centre.normal, sample_rays.points[i], n_e);
                        if weight <= 0.0 {
                            return SampleLegs::Ignore;
                        }
                        rays.push(segment_between_endpoints(&sample_rays.ends[i], end));
                        SampleLegs::Cast(weight)
                    },
                )
            })
            .sum();
        let visible: Vec<f64> = if size == 1 {
            pairs.iter().map(Pair::visible_form_factor).collect()
        } else {
            cast = ranks.all_sum_u64(&[cast])[0];
            ranks.all_gather_f64(&pairs[mine].iter().map(Pair::visible_form_factor).collect::<Vec<_>>())
        };

        let visible_patches = visible.iter().filter(|&&f| f > 0.0).count();
        let mut paths = Vec::with_capacity(visible_patches);
        let mut alive = Vec::with_capacity(visible_patches);
        for (pair, &form_factor) in pairs.iter().zip(&visible) {
            if form_factor <= 0.0 {
                continue;
            }
            let (s, end, _) = ends[pair.target as usize];
            paths.push(MirrorPath { form_factor, throughput: [1.0; 3], absorbed: [0.0; 3], end: PathEnd::Escaped });
            let direction = (end.position - c_e).normalize();
            let hit = Hit { t: 0.0, element: s, u: 1.0 / 3.0, v: 1.0 / 3.0 };
            alive.push(Chain {
                path: paths.len() - 1,
                hit,
                direction,
                mirrors: Vec::new(),
                length: 0.0,
                last: c_e,
                cos_e: n_e.dot(direction),
            });
        }
        let mut depth = 0;
        while !alive.is_empty() {
            // Every live path stands on a mirror patch: stop at the cap, or reflect.
            let mut reflected_rays = Vec::with_capacity(alive.len());
            let mut reflected = Vec::with_capacity(alive.len());
            for mut chain in alive {
                let e = chain.hit.element as usize;
                let path = &mut paths[chain.path];
                if depth == ctx.max_depth {
                    path.end = PathEnd::DepthCap;
                    continue;
                }
                let n = attributes.normal[e];
                let point = mesh.point_at(e, chain.hit.u, chain.hit.v);
                let rho = attributes.reflectance[e];
                for ((absorbed, throughput), r) in path.absorbed.iter_mut().zip(path.throughput.iter_mut()).zip(rho) {
                    *absorbed += *throughput * (1.0 - r);
                    *throughput *= r;
                }
                chain.length += chain.last.distance(point);
                chain.last = point;
                if valence.is_some() {
                    // Only the paper's factor reads the mirrors a path met.
                    chain.mirrors.push((point, mesh.elements[e].area, -chain.direction.dot(n)));
                }
                chain.direction = chain.direction.reflect(n);
                let spawn = SurfacePoint { position: point, normal: n, scale: attributes.scale[e] };
                reflected_rays.push(ray_from(&spawn, chain.direction));
                reflected.push(chain);
            }
            depth += 1;
            cast += reflected_rays.len() as u64;
            let mut hits = vec![None; reflected_rays.len()];
            task.caster.closest_hits(&reflected_rays, Coherence::Incoherent, &mut hits);
            alive = Vec::with_capacity(reflected.len());
            for (mut chain, hit) in reflected.into_iter().zip(hits) {
                // Nothing hit, or the back of a face: the light leaves (counted as escaped).
                let Some(hit) = hit else { continue };
                let e = hit.element as usize;
                if chain.direction.dot(attributes.normal[e]) >= 0.0 {
                    continue;
                }
                if attributes.is_mirror(e) {
                    chain.hit = hit;
                    alive.push(chain);
                    continue;
                }
                let paper = match valence {
                    Some(valence) => mesh.elements[e].vertices.map(|v| {
                        let receiver = ctx.receivers.of(v);
                        chain.paper_factor(receiver.point.position, receiver.point.normal, a_e)
                            / valence[v as usize] as f64
                    }),
                    None => [0.0; 3],
                };
                paths[chain.path].end = PathEnd::Receiver { element: e as u32, paper };
            }
        }
        (paths, cast)
    }

    /// Accounts one shot's power along the shooter's traced paths in the balance and,
    /// given a rule and `receipts`, deposits it.
    fn deposit(
        &self,
        ctx: &MirrorContext,
        shooter: usize,
        shot: [f64; 3],
        paths: &ShooterPaths,
        balance: &mut MirrorBalance,
        mut deposit: Option<(DepositRule, &mut Receipts)>,
    ) {
        let mesh = ctx.mesh;
        let a_e = mesh.elements[shooter].area;
        let power = shot.map(|b| b * a_e);
        balance.paths += paths.paths;
        balance.paths_at_depth_cap += paths.paths_at_depth_cap;
        for (c, p) in power.iter().enumerate() {
            balance.leaving[c] += p * paths.form_factor;
            balance.absorbed_by_mirrors[c] += p * paths.absorbed[c];
            balance.escaped[c] += p * paths.escaped[c];
            balance.lost_at_depth_cap[c] += p * paths.capped[c];
        }
        for &(element, flux, paper) in &paths.receivers {
            let receiver_element = &mesh.elements[element as usize];
            let rho = mesh.attributes.diffuse_reflectance(element as usize).unwrap_or([0.0; 3]);
            let arriving = [0, 1, 2].map(|c| power[c] * flux[c]);
            for c in 0..3 {
                balance.arrived[c] += arriving[c];
                balance.reflected_by_receivers[c] += rho[c] * arriving[c];
            }
            let Some((rule, receipts)) = deposit.as_mut() else { continue };
            let area_sums = receiver_element.vertices.map(|v| self.vertex_area_sum[v as usize]);
            let mut vertex_gains = [[0.0; 3]; 3];
            for c in 0..3 {
                let channel = rule(arriving[c], rho[c], shot[c], paper.map(|k| k[c]), area_sums);
                for k in 0..3 {
                    vertex_gains[k][c] = channel[k];
                }
            }
            for ((&v, gain), area_sum) in receiver_element.vertices.iter().zip(vertex_gains).zip(area_sums) {
                let r = ctx.receivers.of_vertex[v as usize] as usize;
                for (c, g) in gain.iter().enumerate() {
                    receipts.gains[r][c] += g;
                    receipts.radiosity[r][c] = ctx.accumulation.store(receipts.radiosity[r][c] + g);
                    balance.deposited[c] += g * area_sum / 3.0;
                }
            }
        }
    }
}

/// A mirror path being traced.
struct Chain {
    path: usize,
    /// The mirror patch the path stands on.
    hit: Hit,
    /// Unit direction of the ray that arrived there (after `mirrors` are applied, the next one).
    direction: DVec3,
    /// (hit point, patch area, cos θ_S) of every mirror met so far, kept only for
    /// the paper's factor (`paper_factor`; the other rules never read it).
    mirrors: Vec<(DVec3, f64, f64)>,
    /// Length of the polyline from the shooter's centre to the last mirror point.
    length: f64,
    last: DVec3,
    /// cos θ_E at the shooter.
    cos_e: f64,
}

impl Chain {
    /// A_E · f for a receiver vertex at `p` with normal `n` (Eq. 10/13 on the
    /// linearised path: distances add up along the chain).
    fn paper_factor(&self, p: DVec3, n: DVec3, shooter_area: f64) -> f64 {
        let last_leg = p.distance(self.last);
        if last_leg == 0.0 {
            return 0.0;
        }
        let cos_r = n.dot(self.last - p) / last_leg;
        let r = self.length + last_leg;
        let mut along = last_leg;
        let mut next = self.last;
        let mirrors: Vec<(f64, f64, f64)> = self
            .mirrors
            .iter()
            .rev()
            .map(|&(q, area, cos_s)| {
                along += next.distance(q);
                next = q;
                (area, cos_s, along)
            })
            .collect();
        shooter_area * paper_form_factor(cos_r, self.cos_e, r, shooter_area, &mirrors)
    }
}
