//! Adaptive subdivision during the first pass \[CGIB86, WEH89\]: rounds of
//! progressive refinement, and between them the mesh cut finer where the radiosity
//! changes (docs/method.md, "Adaptive subdivision").
//!
//! A round shoots until the residual reaches its threshold (the thresholds fall
//! geometrically from 1 to the target: round k of n at `target^(k/(n+1))`). Then each
//! diffuse element is a candidate when
//! - its vertices' radiosities differ by more than `tolerance` of the local level
//!   (the gradient criterion), or
//! - its vertices saw shooters only partly, by more than `tolerance` of the local
//!   level (the shadow criterion: each shot adds to a vertex's *penumbra* the light it
//!   would have brought unoccluded times 2 min(V, 1 − V), V its visible fraction).
//!
//! The local level is the mean of the element's vertices, but never below
//! [`LEVEL_FLOOR`] of the mean radiosity, so that noise in the dark is not refined.
//! Candidates are cut by longest-edge bisection ([`espelho_scene::Mesh::refine`]),
//! most urgent first, within the element budget and the minimum edge.
//!
//! **Carrying the solution over.** Old vertices keep what they hold, and the points
//! their form factors are taken at. A new vertex, the midpoint of an edge (a, b),
//! takes the mean of its ends, which is what the old mesh's linear interpolant gives
//! there, and then a *re-gather* from the shots whose light the interpolant cannot
//! carry: the strong shots (at least [`STRONG_SHOT`] of the strongest's power: the
//! emitters', whose shadows are sharp) and the near ones (a shooter within
//! [`NEAR_SHOT`] edge lengths of the vertex, where the kernel bends over one edge).
//! Each is made again to a, b and the midpoint m, and m gains
//! c_s(m) − (c_s(a) + c_s(b))/2, what the interpolant got wrong about that shot. The
//! shots are chosen by where their shooters are, never by what they gave the ends:
//! choosing the shots that gave the ends most would pick exactly those the
//! interpolant overestimates at m, and bias every correction down (a furnace's
//! vertices came out up to 9% low that way). Direct light (for `--direct pixel`) is
//! corrected by each shot's direct share. An element's pieces keep what it has shot
//! and hold what they have received: their unshot radiosity is the element's, plus
//! their mean vertex radiosity less the element's. Light the re-gather found is light
//! still to shoot, as any gain is ([`crate::gather`]). Without corrections,
//! refinement would conserve power to rounding; with them the power changes only
//! where the interpolant was wrong.
//!
//! Only the direct path of a logged shot is re-gathered; light that reached a new
//! vertex by way of mirrors is interpolated.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use espelho_raycast::{BuildCaster, RayCaster};
use espelho_scene::{Mesh, RefineLimits, RefineSettings, Scene};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::receivers::{Receipts, Receiver, Receivers};
use crate::settings::SolverSettings;
use crate::shoot::{shoot, unoccluded, ShotSamples, ShotTask};
use crate::solution::{Solution, StopReason};
use crate::solver::{SolveState, Solver};

/// The local level of the refinement criteria is never below this fraction of the
/// mean radiosity of the receivers.
pub const LEVEL_FLOOR: f64 = 0.05;

/// A logged shot of at least this fraction of the strongest shot's power is
/// re-gathered at every new vertex.
pub const STRONG_SHOT: f64 = 0.1;

/// A logged shot whose shooter lies within this many parent-edge lengths of a new
/// vertex (beyond its own radius) is re-gathered there.
pub const NEAR_SHOT: f64 = 2.0;

/// Receivers per task of [`ShotLog::note`].
const NOTE_CHUNK: usize = 1024;

/// A shot as it was made: enough to make it again to other receivers.
#[derive(Debug)]
pub(crate) struct LoggedShot {
    samples: ShotSamples,
    shot: [f64; 3],
    share_scale: f64,
    /// The share of it that was its shooter's emission, per channel.
    direct_fraction: [f64; 3],
    /// Σ |ΔB| A over channels: the power shot.
    power: f64,
    /// A sphere around the shooter's sample points.
    centre: DVec3,
    radius: f64,
}

/// What the solve logs for refinement: the shots, and each receiver's penumbra.
#[derive(Debug)]
pub(crate) struct ShotLog {
    shots: Vec<LoggedShot>,
    penumbra: Vec<f64>,
}

impl ShotLog {
    pub(crate) fn new(receivers: usize) -> ShotLog {
        ShotLog { shots: Vec::new(), penumbra: vec![0.0; receivers] }
    }

    /// Notes the direct gains of the shot `task` just made (before mirror transport
    /// adds to them) in each receiver's penumbra, scaled by `indirect` (the share of
    /// the shot that the mesh shows: less than one under `--direct pixel`, where
    /// direct light is the view pass's).
    pub(crate) fn note(
        &mut self,
        receivers: &Receivers,
        task: &ShotTask,
        form_factors: &[f64],
        sent: &[[f64; 3]],
        gains: &[[f64; 3]],
        indirect: f64,
    ) {
        let weighted = task.samples.shooter.weighted();
        self.penumbra.par_chunks_mut(NOTE_CHUNK).enumerate().for_each(|(chunk, penumbra)| {
            let first = chunk * NOTE_CHUNK;
            for (k, penumbra) in penumbra.iter_mut().enumerate() {
                let i = first + k;
                if form_factors[i] > 0.0 {
                    let r = &receivers.list[i];
                    *penumbra += indirect * penumbra_of(r, task.shot, form_factors[i], sent[i], weighted, gains[i]);
                }
            }
        });
    }

    /// Replaces every penumbra outside this rank's blocks with its owner's, from every rank: each
    /// rank of a shared solve ([`crate::Solver::with_ranks`]) notes only its own receivers'.
    pub(crate) fn share_penumbra(&mut self, ranks: &dyn espelho_cluster::Ranks, dealt: &espelho_cluster::Dealt) {
        self.penumbra = dealt.reassemble(&ranks.all_gather_f64(&dealt.own(&self.penumbra, 1)), 1);
    }

    /// Keeps the shot just made, of `power` (Σ |ΔB| A over channels).
    pub(crate) fn keep(
        &mut self,
        samples: ShotSamples,
        shot: [f64; 3],
        share_scale: f64,
        direct_fraction: [f64; 3],
        power: f64,
    ) {
        let points = &samples.rays().points;
        let centre = points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64;
        let radius = points.iter().map(|p| p.distance(centre)).fold(0.0, f64::max);
        self.shots.push(LoggedShot { samples, shot, share_scale, direct_fraction, power, centre, radius });
    }

    /// The shots re-gathered at a new vertex at `p` on an edge of `length`, among
    /// those of at least `strong` power: [`STRONG_SHOT`] and [`NEAR_SHOT`].
    fn regathered_at(&self, p: DVec3, length: f64, strong: f64) -> Vec<u32> {
        (0..self.shots.len() as u32)
            .filter(|&s| {
                let shot = &self.shots[s as usize];
                shot.power >= strong || p.distance(shot.centre) <= shot.radius + NEAR_SHOT * length
            })
            .collect()
    }
}

/// A receiver's penumbra from one shot: the light the shot would have brought
/// unoccluded (Σ over channels) times 2 min(V, 1 − V).
fn penumbra_of(r: &Receiver, shot: [f64; 3], form_factor: f64, sent: [f64; 3], weighted: bool, gain: [f64; 3]) -> f64 {
    let unoccluded: f64 = (0..3)
        .map(|c| {
            if weighted {
                (r.reflectance[c] * sent[c]).abs()
            } else {
                (r.reflectance[c] * shot[c] * form_factor).abs()
            }
        })
        .sum();
    let got: f64 = gain.iter().map(|g| g.abs()).sum();
    if unoccluded <= 0.0 {
        return 0.0;
    }
    let visible = (got / unoccluded).clamp(0.0, 1.0);
    unoccluded * 2.0 * visible.min(1.0 - visible)
}

/// Why an element was cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cause {
    Shadow,
    Gradient,
}

/// One refinement round, for the report.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RefinementRound {
    /// The residual the round's shooting reached, and the shots made by then.
    pub residual: f64,
    pub shots: u64,
    /// Elements before and after.
    pub elements_before: usize,
    pub elements_after: usize,
    /// Elements cut because their vertices saw a shooter partly (a shadow boundary),
    /// and because their vertices' radiosities differ (the gradient).
    pub refined_for_shadow: usize,
    pub refined_for_gradient: usize,
    /// Candidates left as they were: at the minimum edge, or beyond the element budget.
    pub left_at_min_edge: usize,
    pub left_over_budget: usize,
    /// New vertices, the shots re-gathered at them, and the rays that took (counted in
    /// the first pass's visibility rays too).
    pub new_vertices: usize,
    pub regathered_shots: usize,
    pub regather_rays: u64,
    /// Diffuse power Σ B A over channels before and after the round's refinement.
    pub power_before: f64,
    pub power_after: f64,
    /// Time to choose, cut and re-gather (counted in the first pass's seconds too).
    pub seconds: f64,
}

/// What adaptive subdivision did, for the report.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RefinementReport {
    pub settings: Option<RefineSettings>,
    pub rounds: Vec<RefinementRound>,
}

/// A refining solve's result: the final mesh, its caster and the solution on it,
/// with the vertex radiance to show ([`Solver::shown_radiance`]) and, when the
/// direct part is kept, the indirect part ([`Solver::shown_indirect_radiance`]).
pub struct Refining {
    pub mesh: Mesh,
    /// The caster of the refined mesh; `None` when no round refined (the caller's stands).
    pub caster: Option<Box<dyn RayCaster>>,
    pub solution: Solution,
    pub shown: Vec<[f64; 3]>,
    pub shown_indirect: Option<Vec<[f64; 3]>>,
    /// Why `shown` adds the ambient term ([`Solver::ambient_shown`]); `None`: it does not.
    pub ambient: Option<String>,
    pub report: RefinementReport,
}

impl std::fmt::Debug for Refining {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Refining").field("elements", &self.mesh.elements.len()).field("report", &self.report).finish()
    }
}

/// What a refining solve needs besides the scene and its mesh.
pub struct RefiningRun<'a> {
    pub settings: SolverSettings,
    pub refine: RefineSettings,
    /// The patch edge the refined meshes' patches are built with.
    pub patch_edge: f64,
    /// The most elements in one of those patches.
    pub patch_elements: usize,
    /// Builds the caster of each refined mesh.
    pub build: &'a dyn BuildCaster,
    pub interrupt: Option<&'a AtomicBool>,
    /// The ranks every round's shots are shared among ([`Solver::with_ranks`]).
    pub ranks: &'a dyn espelho_cluster::Ranks,
}

impl std::fmt::Debug for RefiningRun<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RefiningRun").field("refine", &self.refine).finish_non_exhaustive()
    }
}

/// Diffuse power Σ B A over the receivers, summed over channels.
fn diffuse_power(receivers: &Receivers, radiosity: &[[f64; 3]]) -> f64 {
    receivers.list.iter().zip(radiosity).map(|(r, b)| (b[0] + b[1] + b[2]) * r.area).sum()
}

/// The residual round `round` (1-based) of `rounds` stops at: `target^(round/(rounds+1))`.
pub fn round_threshold(target: f64, round: u32, rounds: u32) -> f64 {
    if target <= 0.0 {
        return 0.0;
    }
    target.powf(round as f64 / (rounds + 1) as f64)
}

impl RefiningRun<'_> {
    /// Solves `mesh` with `refine.rounds` rounds of adaptive subdivision, starting with
    /// `caster` (built on `mesh`). `progress(shots, residual)` after every shot,
    /// `stage(line)` after every round.
    pub fn solve(
        &self,
        scene: &Scene,
        mesh: Mesh,
        caster: &dyn RayCaster,
        progress: &mut dyn FnMut(u64, f64),
        stage: &mut dyn FnMut(&str),
    ) -> Result<Refining, String> {
        let max_elements = self.refine.element_budget(mesh.elements.len()) as usize;
        let limits = RefineLimits {
            min_edge: self.refine.min_edge,
            max_elements,
            patch_edge: self.patch_edge,
            patch_elements: self.patch_elements,
        };
        let mut mesh = mesh;
        let mut owned: Option<Box<dyn RayCaster>> = None;
        let mut state: Option<(SolveState, Receivers)> = None;
        let mut report = RefinementReport { settings: Some(self.refine), rounds: Vec::new() };
        let mut round = 1;
        loop {
            let last = round > self.refine.rounds;
            let (mut solver, carried) = match state.take() {
                Some((st, receivers)) => (Solver::with_receivers(scene, &mesh, self.settings, receivers), Some(st)),
                None => (Solver::new(scene, &mesh, self.settings), None),
            };
            if let Some(flag) = self.interrupt {
                solver = solver.with_interrupt(flag);
            }
            solver = solver.with_ranks(self.ranks);
            let mut st = carried.unwrap_or_else(|| solver.start(!last));
            if last {
                st.log = None;
            }
            let until = if last {
                self.settings.residual
            } else {
                round_threshold(self.settings.residual, round, self.refine.rounds).max(self.settings.residual)
            };
            let current: &dyn RayCaster = owned.as_deref().unwrap_or(caster);
            let solution = solver.run(&mut st, current, progress, &[], &mut |_| {}, until);
            if last || solution.stop != StopReason::Residual || solution.residual <= self.settings.residual {
                let shown = solver.shown_radiance(&solution);
                let shown_indirect = self.settings.keep_direct.then(|| solver.shown_indirect_radiance(&solution));
                let ambient = solver.ambient_shown(&solution);
                drop(solver);
                return Ok(Refining { mesh, caster: owned, solution, shown, shown_indirect, ambient, report });
            }
            let t = Instant::now();
            let (candidates, causes) = candidates(&solver.receivers, &st, self.refine.tolerance);
            let refined = mesh.refine(scene, &candidates, &limits);
            let new_caster = self.build.build_caster(&refined.mesh).map_err(|e| e.to_string())?;
            let receivers = carried_receivers(scene, &solver.receivers, &refined);
            let cut_for =
                |cause: Cause| refined.refined.iter().zip(&causes).filter(|&(&r, &c)| r && c == cause).count();
            let mut entry = RefinementRound {
                residual: solution.residual,
                shots: solution.stats.shots,
                elements_before: mesh.elements.len(),
                elements_after: refined.mesh.elements.len(),
                refined_for_shadow: cut_for(Cause::Shadow),
                refined_for_gradient: cut_for(Cause::Gradient),
                left_at_min_edge: refined.at_min_edge,
                left_over_budget: refined.over_budget,
                power_before: diffuse_power(&solver.receivers, &st.radiosity),
                ..RefinementRound::default()
            };
            let mut next =
                carry_over(self, &solver.receivers, st, &refined, &receivers, new_caster.as_ref(), &mut entry);
            entry.power_after = diffuse_power(&receivers, &next.radiosity);
            entry.seconds = t.elapsed().as_secs_f64();
            // Refinement is first-pass work: its time counts against the budget, its rays with the shots'.
            next.stats.seconds += entry.seconds;
            next.stats.visibility_rays += entry.regather_rays;
            drop(solver);
            stage(&format!(
                "refinement round {round}: at residual {:.2e}, {} elements cut for shadows and {} for gradients ({} at the minimum edge, {} over the budget): {} -> {} elements, {} shots re-gathered at {} new vertices in {:.2}s",
                entry.residual,
                entry.refined_for_shadow,
                entry.refined_for_gradient,
                entry.left_at_min_edge,
                entry.left_over_budget,
                entry.elements_before,
                entry.elements_after,
                entry.regathered_shots,
                entry.new_vertices,
                entry.seconds
            ));
            report.rounds.push(entry);
            mesh = refined.mesh;
            owned = Some(new_caster);
            state = Some((next, receivers));
            round += 1;
        }
    }
}

/// The receivers of the refined mesh, old vertices keeping the points and ray
/// origins they had: a vertex where surfaces meet takes its form factors a step into
/// its surface, towards its elements ([`crate::LIMIT_OFFSET`]), and there the factor
/// to a shooter that touches it depends on the direction; were the step to turn with
/// the new elements, what the vertex holds and what a re-gathered shot gives it
/// would disagree.
fn carried_receivers(scene: &Scene, old: &Receivers, refined: &espelho_scene::Refined) -> Receivers {
    let mut receivers = Receivers::new(scene, &refined.mesh);
    for r in &old.list {
        let v = refined.vertex_of_old[r.vertex as usize];
        let i = receivers.of_vertex[v as usize] as usize;
        receivers.list[i].point = r.point;
        receivers.list[i].origin = r.origin;
    }
    receivers
}

/// The diffuse elements to cut, most urgent first, and why each.
fn candidates(receivers: &Receivers, state: &SolveState, tolerance: f64) -> (Vec<u32>, Vec<Cause>) {
    let log = state.log.as_ref().expect("a refining round logs its shots");
    // What the mesh shows: all of the radiosity, or its indirect part under `--direct pixel`.
    let level = |i: u32| (0..3).map(|c| state.radiosity[i as usize][c] - state.direct[i as usize][c]).sum::<f64>();
    let (mut power, mut area) = (0.0, 0.0);
    for (i, r) in receivers.list.iter().enumerate() {
        power += level(i as u32) * r.area;
        area += r.area;
    }
    let floor = LEVEL_FLOOR * if area > 0.0 { power / area } else { 0.0 };
    let mut scored: Vec<(f64, u32, Cause)> = receivers
        .of_element
        .iter()
        .enumerate()
        .filter_map(|(e, ids)| {
            let ids = (*ids)?;
            let values = ids.map(level);
            let local = (values.iter().sum::<f64>() / 3.0).max(floor);
            if local <= 0.0 {
                return None;
            }
            let spread =
                values.iter().fold(f64::MIN, |m, &v| m.max(v)) - values.iter().fold(f64::MAX, |m, &v| m.min(v));
            let shade = ids.iter().map(|&i| log.penumbra[i as usize]).fold(0.0, f64::max);
            let (gradient, shadow) = (spread / local, shade / local);
            if shadow > tolerance {
                Some((shadow.max(gradient), e as u32, Cause::Shadow))
            } else if gradient > tolerance {
                Some((gradient, e as u32, Cause::Gradient))
            } else {
                None
            }
        })
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    (scored.iter().map(|s| s.1).collect(), scored.iter().map(|s| s.2).collect())
}

/// The state of `state`'s solve carried to the refined mesh (see the module's
/// documentation), with the new vertices re-gathered from the shots that need it
/// (shared among `run`'s ranks shot by shot).
fn carry_over(
    run: &RefiningRun,
    old: &Receivers,
    state: SolveState,
    refined: &espelho_scene::Refined,
    receivers: &Receivers,
    caster: &dyn RayCaster,
    entry: &mut RefinementRound,
) -> SolveState {
    let (settings, ranks) = (&run.settings, run.ranks);
    let mesh = &refined.mesh;
    let mut log = state.log.expect("a refining round logs its shots");
    let mut old_of_vertex = vec![u32::MAX; mesh.positions.len()];
    for (v, &n) in refined.vertex_of_old.iter().enumerate() {
        old_of_vertex[n as usize] = v as u32;
    }
    let n = receivers.list.len();
    let mut radiosity = vec![[0.0f64; 3]; n];
    let mut direct = vec![[0.0f64; 3]; n];
    let mut penumbra = vec![0.0f64; n];
    let keep_direct = !state.direct.is_empty();
    let receiver = |v: u32| receivers.of_vertex[v as usize] as usize;
    let parents =
        |i: usize| refined.vertex_parents[receivers.list[i].vertex as usize].map(|[a, b]| (receiver(a), receiver(b)));
    // Old receivers keep theirs; each new vertex's shots, and who needs each shot made.
    let strong = STRONG_SHOT * log.shots.iter().map(|s| s.power).fold(0.0, f64::max);
    let mut regather: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut needed: Vec<Vec<u32>> = vec![Vec::new(); log.shots.len()];
    for i in 0..n {
        match parents(i) {
            None => {
                let o = old.of_vertex[old_of_vertex[receivers.list[i].vertex as usize] as usize] as usize;
                radiosity[i] = state.radiosity[o];
                if keep_direct {
                    direct[i] = state.direct[o];
                }
                penumbra[i] = log.penumbra[o];
            }
            Some((a, b)) => {
                let (pa, pb) = (receivers.list[a].point.position, receivers.list[b].point.position);
                let shots = log.regathered_at(receivers.list[i].point.position, pa.distance(pb), strong);
                for &s in &shots {
                    needed[s as usize].extend([i as u32, a as u32, b as u32]);
                }
                regather[i] = shots;
            }
        }
    }
    entry.new_vertices = refined.vertex_parents.iter().filter(|p| p.is_some()).count();
    entry.regathered_shots = needed.iter().filter(|l| !l.is_empty()).count();
    // Each shot made again to the receivers that need it: (receiver, gain, penumbra),
    // sorted. Shared among ranks shot by shot (each shot's result is the same
    // whoever makes it), then exchanged.
    let (rank, size) = (ranks.rank(), ranks.size());
    let mut rays = 0;
    let mut made: Vec<Vec<(u32, [f64; 3], f64)>> = needed
        .into_iter()
        .enumerate()
        .map(|(s, mut list)| {
            list.sort_unstable();
            list.dedup();
            if list.is_empty() || s % size != rank {
                return Vec::new();
            }
            let chosen: Vec<Receiver> = list.iter().map(|&i| receivers.list[i as usize]).collect();
            let (gains, cast, shades) = remake(settings, &log.shots[s], &chosen, caster);
            rays += cast;
            list.iter().zip(gains).zip(shades).map(|((&i, g), p)| (i, g, p)).collect()
        })
        .collect();
    if size > 1 {
        exchange_made(ranks, &mut made);
        rays = ranks.all_sum_u64(&[rays])[0];
    }
    entry.regather_rays += rays;
    let at = |s: u32, i: usize| {
        let list = &made[s as usize];
        let k = list.binary_search_by_key(&(i as u32), |m| m.0).expect("made for every receiver that needs it");
        (list[k].1, list[k].2)
    };
    // Midpoints in vertex order (ends first): interpolated, then corrected.
    for i in 0..n {
        let Some((a, b)) = parents(i) else { continue };
        let mut correction = [0.0f64; 3];
        let mut direct_correction = [0.0f64; 3];
        let mut shade = 0.5 * (penumbra[a] + penumbra[b]);
        for &s in &regather[i] {
            let fraction = log.shots[s as usize].direct_fraction;
            let ((m, shade_m), (x, shade_a), (y, shade_b)) = (at(s, i), at(s, a), at(s, b));
            for c in 0..3 {
                let d = m[c] - 0.5 * (x[c] + y[c]);
                correction[c] += d;
                direct_correction[c] += fraction[c] * d;
            }
            shade += shade_m - 0.5 * (shade_a + shade_b);
        }
        penumbra[i] = shade.max(0.0);
        for c in 0..3 {
            radiosity[i][c] = 0.5 * (radiosity[a][c] + radiosity[b][c]) + correction[c];
            if keep_direct {
                direct[i][c] = 0.5 * (direct[a][c] + direct[b][c]) + direct_correction[c];
            }
        }
    }
    // Each element's pieces keep what it has shot, and hold what they have received:
    // unshot = the old element's unshot + (the piece's mean vertex radiosity − the old
    // element's). Over the pieces, the interpolated part sums to nothing (the old
    // interpolant's integral is the old element's mean times its area); what is left
    // is the corrections.
    let unshot_of = |values: &[[f64; 3]], e: usize| values[refined.element_origin[e] as usize];
    let mut unshot: Vec<[f64; 3]> = (0..mesh.elements.len()).map(|e| unshot_of(&state.unshot, e)).collect();
    for (e, ids) in receivers.of_element.iter().enumerate() {
        let (Some(ids), Some(old_ids)) = (ids, old.of_element[refined.element_origin[e] as usize]) else { continue };
        let now = crate::receivers::mean_vertex_gain(&radiosity, *ids);
        let before = crate::receivers::mean_vertex_gain(&state.radiosity, old_ids);
        for c in 0..3 {
            unshot[e][c] += now[c] - before[c];
        }
    }
    let unshot_emission = if state.unshot_emission.is_empty() {
        Vec::new()
    } else {
        (0..mesh.elements.len()).map(|e| unshot_of(&state.unshot_emission, e)).collect()
    };
    log.penumbra = penumbra;
    SolveState { radiosity, direct, unshot, unshot_emission, log: Some(log), ..state }
}

/// Every rank's shots made again (rank k made shots k, k + size, …; the others
/// are empty here) into `made`, on every rank: per shot its number, its count, and
/// five numbers per receiver (index, gain, penumbra), all exact in f64.
fn exchange_made(ranks: &dyn espelho_cluster::Ranks, made: &mut [Vec<(u32, [f64; 3], f64)>]) {
    let mut flat = Vec::new();
    for (s, list) in made.iter().enumerate().filter(|(s, l)| s % ranks.size() == ranks.rank() && !l.is_empty()) {
        flat.extend([s as f64, list.len() as f64]);
        for &(i, g, p) in list {
            flat.extend([i as f64, g[0], g[1], g[2], p]);
        }
    }
    let all = ranks.all_gather_f64(&flat);
    let mut at = 0;
    while at < all.len() {
        let (s, n) = (all[at] as usize, all[at + 1] as usize);
        let entries = &all[at + 2..at + 2 + 5 * n];
        made[s] = entries.chunks_exact(5).map(|e| (e[0] as u32, [e[1], e[2], e[3]], e[4])).collect();
        at += 2 + 5 * n;
    }
}

/// Makes `shot` again to `receivers` alone: their gains, the rays cast, and their penumbras.
fn remake(
    settings: &SolverSettings,
    shot: &LoggedShot,
    receivers: &[Receiver],
    caster: &dyn RayCaster,
) -> (Vec<[f64; 3]>, u64, Vec<f64>) {
    let n = receivers.len();
    let mut form_factors = vec![0.0f64; n];
    let mut sent = vec![[0.0f64; 3]; n];
    unoccluded(receivers, &shot.samples, &mut form_factors, &mut sent);
    let task = ShotTask {
        caster,
        samples: &shot.samples,
        shot: shot.shot,
        accumulation: settings.accumulation,
        visibility: settings.visibility,
        share_scale: shot.share_scale,
        per_element: settings.samples,
        // Re-gathered receivers hold nothing yet: none is faint.
        faint_tolerance: 0.0,
        whole_groups: true,
    };
    let mut receipts = Receipts { gains: vec![[0.0; 3]; n], radiosity: vec![[0.0; 3]; n], direct: Vec::new() };
    // Every receiver one by one, as `unoccluded` made them.
    let grouped = vec![crate::groups::GroupShot::One; n.div_ceil(crate::groups::GROUP_RECEIVERS)];
    let (rays, _) = shoot(receivers, &form_factors, &sent, &grouped, &task, &mut receipts);
    let weighted = shot.samples.shooter.weighted();
    let shades = (0..n)
        .map(|i| {
            if form_factors[i] <= 0.0 {
                return 0.0;
            }
            penumbra_of(&receivers[i], shot.shot, form_factors[i], sent[i], weighted, receipts.gains[i])
        })
        .collect();
    (receipts.gains, rays, shades)
}
