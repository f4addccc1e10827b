//! Adaptive subdivision during the first pass \[Cohen, Greenberg, Immel & Brock 1986;
//! WEH89\]: rounds of progressive refinement on a mesh that is cut finer where the
//! radiosity changes, between them.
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
//! **Carrying the solution over.** Old vertices keep what they hold. A new vertex,
//! the midpoint of an edge (a, b), takes the mean of its ends, which is what the old
//! mesh's linear interpolant gives there, and then a *re-gather* from the shots that
//! mattered: for each shot s of the few that gave its ends the most light (the
//! [`TOP_SHOTS`] largest gains of each end, logged as the solve runs), the shot is made
//! again to a, b and the new vertex, and the vertex gains c_s(m) − (c_s(a) + c_s(b))/2,
//! what the interpolant got wrong about that shot. The other shots' light stays
//! interpolated. Direct light (for `--direct pixel`) is corrected by the same shot's
//! direct share. An element's pieces keep its unshot radiosity, plus the mean of
//! their vertices' corrections: light the re-gather found is light still to shoot,
//! as any gain is ([`crate::gather`]). With the re-gather off, refinement conserves
//! power to rounding; with it, the power changes only where the interpolant was wrong.
//!
//! Only the direct path of a logged shot is re-gathered; light that reached a new
//! vertex by way of mirrors is interpolated.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use espelho_raycast::{BuildCaster, RayCaster};
use espelho_scene::{Mesh, RefineLimits, RefineSettings, Scene};
use rayon::prelude::*;
use serde::Serialize;

use crate::receivers::{Receipts, Receiver, Receivers};
use crate::settings::SolverSettings;
use crate::shoot::{shoot, unoccluded, ShotSamples, ShotTask};
use crate::solution::{Solution, StopReason};
use crate::solver::{SolveState, Solver};

/// Shots logged per receiver as the ones that gave it most: what a new vertex re-gathers.
pub const TOP_SHOTS: usize = 4;

/// The local level of the refinement criteria is never below this fraction of the
/// mean radiosity of the receivers.
pub const LEVEL_FLOOR: f64 = 0.05;

/// A logged shot's share of a receiver's radiosity below which it is not re-gathered.
const REGATHER_SHARE: f64 = 0.01;

/// Receivers per task of [`ShotLog::note`].
const NOTE_CHUNK: usize = 1024;

/// One of a receiver's largest gains: the shot (`u32::MAX`: none) and its Σ |gain|.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Mattered {
    shot: u32,
    gain: f32,
}

const NO_SHOT: Mattered = Mattered { shot: u32::MAX, gain: 0.0 };

/// A shot as it was made: enough to make it again to other receivers.
#[derive(Debug)]
pub(crate) struct LoggedShot {
    samples: ShotSamples,
    shot: [f64; 3],
    share_scale: f64,
    /// The share of it that was its shooter's emission, per channel.
    direct_fraction: [f64; 3],
}

/// What the solve logs for refinement: the shots, and per receiver the shots that
/// gave it most and its penumbra.
#[derive(Debug)]
pub(crate) struct ShotLog {
    shots: Vec<Option<LoggedShot>>,
    top: Vec<[Mattered; TOP_SHOTS]>,
    penumbra: Vec<f64>,
}

impl ShotLog {
    pub(crate) fn new(receivers: usize) -> ShotLog {
        ShotLog { shots: Vec::new(), top: vec![[NO_SHOT; TOP_SHOTS]; receivers], penumbra: vec![0.0; receivers] }
    }

    /// Notes the direct gains of the shot `task` just made (before mirror transport
    /// adds to them): each receiver's largest gains and its penumbra, the latter
    /// scaled by `indirect` (the share of the shot that the mesh shows: less than one
    /// under `--direct pixel`, where direct light is the view pass's).
    pub(crate) fn note(
        &mut self,
        receivers: &Receivers,
        task: &ShotTask,
        form_factors: &[f64],
        sent: &[[f64; 3]],
        gains: &[[f64; 3]],
        indirect: f64,
    ) {
        let shot_number = task.samples.shot_index as u32;
        let weighted = task.samples.shooter.weighted();
        self.top.par_chunks_mut(NOTE_CHUNK).zip(self.penumbra.par_chunks_mut(NOTE_CHUNK)).enumerate().for_each(
            |(chunk, (top, penumbra))| {
                let first = chunk * NOTE_CHUNK;
                for (k, (top, penumbra)) in top.iter_mut().zip(penumbra.iter_mut()).enumerate() {
                    let i = first + k;
                    if form_factors[i] <= 0.0 {
                        continue;
                    }
                    let r = &receivers.list[i];
                    let (gain, shade) = penumbra_of(r, task.shot, form_factors[i], sent[i], weighted, gains[i]);
                    *penumbra += indirect * shade;
                    insert(top, Mattered { shot: shot_number, gain: gain as f32 });
                }
            },
        );
    }

    /// Keeps the shot just made, number `shots.len()`.
    pub(crate) fn keep(&mut self, samples: ShotSamples, shot: [f64; 3], share_scale: f64, direct_fraction: [f64; 3]) {
        debug_assert_eq!(samples.shot_index as usize, self.shots.len());
        self.shots.push(Some(LoggedShot { samples, shot, share_scale, direct_fraction }));
    }

    /// Drops the shots no receiver lists among its largest.
    fn prune(&mut self) {
        let mut used = vec![false; self.shots.len()];
        for m in self.top.iter().flatten().filter(|m| m.shot != u32::MAX) {
            used[m.shot as usize] = true;
        }
        for (shot, used) in self.shots.iter_mut().zip(used) {
            if !used {
                *shot = None;
            }
        }
    }
}

/// Σ |gain| of a receiver's shot, and its penumbra: the light the shot would have
/// brought unoccluded (Σ over channels) times 2 min(V, 1 − V).
fn penumbra_of(
    r: &Receiver,
    shot: [f64; 3],
    form_factor: f64,
    sent: [f64; 3],
    weighted: bool,
    gain: [f64; 3],
) -> (f64, f64) {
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
        return (got, 0.0);
    }
    let visible = (got / unoccluded).clamp(0.0, 1.0);
    (got, unoccluded * 2.0 * visible.min(1.0 - visible))
}

/// Puts `m` among `top` if it is larger than the smallest there.
fn insert(top: &mut [Mattered; TOP_SHOTS], m: Mattered) {
    let (k, smallest) = top.iter().enumerate().fold((0, f32::INFINITY), |(k, g), (j, t)| {
        let gain = if t.shot == u32::MAX { -1.0 } else { t.gain };
        if gain < g {
            (j, gain)
        } else {
            (k, g)
        }
    });
    if m.gain > smallest {
        top[k] = m;
    }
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
    /// New vertices, the shots re-gathered at them, and the rays that took.
    pub new_vertices: usize,
    pub regathered_shots: usize,
    pub regather_rays: u64,
    /// Diffuse power Σ B A over channels before and after the round's refinement.
    pub power_before: f64,
    pub power_after: f64,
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
    /// Builds the caster of each refined mesh.
    pub build: &'a dyn BuildCaster,
    pub interrupt: Option<&'a AtomicBool>,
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
        let max_elements = self.refine.max_elements.unwrap_or(4 * mesh.elements.len() as u64) as usize;
        let limits = RefineLimits { min_edge: self.refine.min_edge, max_elements, patch_edge: self.patch_edge };
        let mut mesh = mesh;
        let mut owned: Option<Box<dyn RayCaster>> = None;
        let mut state: Option<SolveState> = None;
        let mut report = RefinementReport { settings: Some(self.refine), rounds: Vec::new() };
        let mut round = 1;
        loop {
            let mut solver = Solver::new(scene, &mesh, self.settings);
            if let Some(flag) = self.interrupt {
                solver = solver.with_interrupt(flag);
            }
            let last = round > self.refine.rounds;
            let mut st = state.take().unwrap_or_else(|| solver.start(!last));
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
                drop(solver);
                return Ok(Refining { mesh, caster: owned, solution, shown, shown_indirect, report });
            }
            let t = Instant::now();
            let (candidates, causes) = candidates(&solver.receivers, &st, self.refine.tolerance);
            let refined = mesh.refine(scene, &candidates, &limits);
            let new_caster = self.build.build_caster(&refined.mesh).map_err(|e| e.to_string())?;
            let receivers = Receivers::new(scene, &refined.mesh);
            let mut entry = RefinementRound {
                residual: solution.residual,
                shots: solution.stats.shots,
                elements_before: mesh.elements.len(),
                elements_after: refined.mesh.elements.len(),
                refined_for_shadow: refined
                    .refined
                    .iter()
                    .zip(&causes)
                    .filter(|(r, c)| **r && **c == Cause::Shadow)
                    .count(),
                refined_for_gradient: refined
                    .refined
                    .iter()
                    .zip(&causes)
                    .filter(|(r, c)| **r && **c == Cause::Gradient)
                    .count(),
                left_at_min_edge: refined.at_min_edge,
                left_over_budget: refined.over_budget,
                power_before: diffuse_power(&solver.receivers, &st.radiosity),
                ..RefinementRound::default()
            };
            let next = carry_over(
                &self.settings,
                &solver.receivers,
                st,
                &refined,
                &receivers,
                new_caster.as_ref(),
                &mut entry,
            );
            entry.power_after = diffuse_power(&receivers, &next.radiosity);
            entry.seconds = t.elapsed().as_secs_f64();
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
            state = Some(next);
            round += 1;
        }
    }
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
/// documentation), with the new vertices re-gathered from the shots that mattered.
fn carry_over(
    settings: &SolverSettings,
    old: &Receivers,
    state: SolveState,
    refined: &espelho_scene::Refined,
    receivers: &Receivers,
    caster: &dyn RayCaster,
    entry: &mut RefinementRound,
) -> SolveState {
    let mesh = &refined.mesh;
    let mut log = state.log.expect("a refining round logs its shots");
    let vertices = mesh.positions.len();
    let mut old_of_vertex = vec![u32::MAX; vertices];
    for (v, &n) in refined.vertex_of_old.iter().enumerate() {
        if n != u32::MAX {
            old_of_vertex[n as usize] = v as u32;
        }
    }
    let n = receivers.list.len();
    let mut radiosity = vec![[0.0f64; 3]; n];
    let mut direct = vec![[0.0f64; 3]; n];
    let mut top = vec![[NO_SHOT; TOP_SHOTS]; n];
    let mut penumbra = vec![0.0f64; n];
    let keep_direct = !state.direct.is_empty();
    // Old receivers first; the shots each new vertex re-gathers, from its ends'.
    let mut regather: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, r) in receivers.list.iter().enumerate() {
        let v = r.vertex as usize;
        if refined.vertex_parents[v].is_none() {
            let o = old.of_vertex[old_of_vertex[v] as usize] as usize;
            radiosity[i] = state.radiosity[o];
            if keep_direct {
                direct[i] = state.direct[o];
            }
            top[i] = log.top[o];
            penumbra[i] = log.penumbra[o];
        }
    }
    let receiver = |v: u32| receivers.of_vertex[v as usize] as usize;
    let mut needed: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (i, r) in receivers.list.iter().enumerate() {
        let Some([a, b]) = refined.vertex_parents[r.vertex as usize] else { continue };
        let (ra, rb) = (receiver(a), receiver(b));
        let mut shots: Vec<u32> = Vec::new();
        for (end, &x) in [ra, rb].iter().enumerate() {
            let level: f64 = radiosity[x].iter().map(|b| b.abs()).sum::<f64>();
            let own = if end == 0 { &top[ra] } else { &top[rb] };
            for m in own.iter().filter(|m| m.shot != u32::MAX && m.gain as f64 >= REGATHER_SHARE * level) {
                if log.shots[m.shot as usize].is_some() && !shots.contains(&m.shot) {
                    shots.push(m.shot);
                }
            }
        }
        // A new vertex's ends come before it: its interpolated values are known.
        for c in 0..3 {
            radiosity[i][c] = 0.5 * (radiosity[ra][c] + radiosity[rb][c]);
            if keep_direct {
                direct[i][c] = 0.5 * (direct[ra][c] + direct[rb][c]);
            }
        }
        penumbra[i] = 0.5 * (penumbra[ra] + penumbra[rb]);
        let mut own = [NO_SHOT; TOP_SHOTS];
        for (k, &s) in shots.iter().take(TOP_SHOTS).enumerate() {
            own[k] = Mattered { shot: s, gain: 0.0 };
        }
        top[i] = own;
        for &s in &shots {
            for x in [i as u32, ra as u32, rb as u32] {
                needed.entry(s).or_default().push(x);
            }
        }
        regather[i] = shots;
    }
    entry.new_vertices = refined.vertex_parents.iter().filter(|p| p.is_some()).count();
    entry.regathered_shots = needed.len();
    // Each shot made again to the receivers that need it.
    let mut made: BTreeMap<(u32, u32), ([f64; 3], f64)> = BTreeMap::new();
    for (s, mut list) in needed {
        list.sort_unstable();
        list.dedup();
        let shot = log.shots[s as usize].as_ref().expect("kept");
        let chosen: Vec<Receiver> = list.iter().map(|&i| receivers.list[i as usize]).collect();
        let (gains, rays, shades) = remake(settings, shot, &chosen, caster);
        entry.regather_rays += rays;
        for (k, &i) in list.iter().enumerate() {
            made.insert((s, i), (gains[k], shades[k]));
        }
    }
    // Corrections in vertex order (ends before midpoints), and each vertex's total
    // departure from the old mesh's interpolant.
    let mut departure = vec![[0.0f64; 3]; n];
    for i in 0..n {
        let Some([a, b]) = refined.vertex_parents[receivers.list[i].vertex as usize] else { continue };
        let (ra, rb) = (receiver(a), receiver(b));
        // The ends are final by now: interpolate them again, then correct.
        for c in 0..3 {
            radiosity[i][c] = 0.5 * (radiosity[ra][c] + radiosity[rb][c]);
            if keep_direct {
                direct[i][c] = 0.5 * (direct[ra][c] + direct[rb][c]);
            }
        }
        penumbra[i] = 0.5 * (penumbra[ra] + penumbra[rb]);
        let mut correction = [0.0f64; 3];
        let mut direct_correction = [0.0f64; 3];
        for (k, &s) in regather[i].iter().enumerate() {
            let fraction = log.shots[s as usize].as_ref().expect("kept").direct_fraction;
            let (m, shade_m) = made[&(s, i as u32)];
            let (x, shade_a) = made[&(s, ra as u32)];
            let (y, shade_b) = made[&(s, rb as u32)];
            for c in 0..3 {
                let d = m[c] - 0.5 * (x[c] + y[c]);
                correction[c] += d;
                direct_correction[c] += fraction[c] * d;
            }
            penumbra[i] = (penumbra[i] + shade_m - 0.5 * (shade_a + shade_b)).max(0.0);
            if k < TOP_SHOTS {
                top[i][k].gain = m.iter().map(|g| g.abs()).sum::<f64>() as f32;
            }
        }
        for c in 0..3 {
            radiosity[i][c] += correction[c];
            if keep_direct {
                direct[i][c] += direct_correction[c];
            }
            departure[i][c] = 0.5 * (departure[ra][c] + departure[rb][c]) + correction[c];
        }
    }
    // Each element's pieces keep its unshot radiosity, and gain their vertices' departures.
    let unshot_of = |values: &[[f64; 3]], e: usize| values[refined.element_origin[e] as usize];
    let mut unshot: Vec<[f64; 3]> = (0..mesh.elements.len()).map(|e| unshot_of(&state.unshot, e)).collect();
    for (e, ids) in receivers.of_element.iter().enumerate() {
        if let Some(ids) = ids {
            let gain = crate::receivers::mean_vertex_gain(&departure, *ids);
            for c in 0..3 {
                unshot[e][c] += gain[c];
            }
        }
    }
    let unshot_emission = if state.unshot_emission.is_empty() {
        Vec::new()
    } else {
        (0..mesh.elements.len()).map(|e| unshot_of(&state.unshot_emission, e)).collect()
    };
    log.top = top;
    log.penumbra = penumbra;
    log.prune();
    SolveState { radiosity, direct, unshot, unshot_emission, log: Some(log), ..state }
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
    };
    let mut receipts = Receipts { gains: vec![[0.0; 3]; n], radiosity: vec![[0.0; 3]; n], direct: Vec::new() };
    let (rays, _) = shoot(receivers, &form_factors, &sent, &task, &mut receipts);
    let weighted = shot.samples.shooter.weighted();
    let shades = (0..n)
        .map(|i| {
            if form_factors[i] <= 0.0 {
                return 0.0;
            }
            penumbra_of(&receivers[i], shot.shot, form_factors[i], sent[i], weighted, receipts.gains[i]).1
        })
        .collect();
    (receipts.gains, rays, shades)
}
