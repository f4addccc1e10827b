//! Stochastic Jacobi radiosity (`[solver] method = "jacobi"`): all elements shoot at
//! once, by rays in proportion to their unshot power \[NFKP94; Bekaert 1999, §6.3\],
//! so that the first pass's cost follows the light, not the number of patches.
//!
//! A *walk* is one incremental solution: every element starts with its emission
//! unshot and shoots it in an iteration ([`walk`]); what the rays leave on the
//! receivers is shot in the next, until no ray is left to send. Its rays all carry
//! one power, `φ = Φ_emitted / N` with `N` the walk's first iteration's rays
//! (`[solver] jacobi_rays`, or from the mesh), and the count of each element's rays
//! is rounded stochastically, so a walk ends by itself with no truncation and is
//! unbiased for every vertex's hat-function mean radiosity (the variance reduction
//! of equal-power rays: Bekaert 1999, §6.3.3).
//!
//! Walks are independent (each keyed by its index in the random streams), and the
//! solution is their mean: an estimate whose standard error is read from the walks'
//! spread, per vertex, with no assumption about how the noise propagates between
//! iterations (`Solution::noise`). The solve stops when the area-weighted relative
//! standard error is below `[solver] noise` (after at least two walks), or at a
//! budget or an interrupt.
//!
//! Stopped before its first walk ends, it returns that walk so far, with the
//! ambient term \[CCWG88\] of what it has not yet shot added for display, so an
//! image stopped early is never darker on average by what is still in flight; once
//! a walk has ended, an unfinished one is dropped and the mean of those that ended is
//! unbiased.
//!
//! The walks are shared among the ranks of a job ([`shared`]), with the one
//! process's result. What it does not do: it follows mirrors exactly (a ray reflects
//! where it meets one, whatever `--mirrors` names, except `off`, where mirrors only
//! block), and refines nothing. `--max-shots` counts each rank's own iterations.

mod buried;
mod importance;
mod shared;
mod walk;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_cluster::{Ranks, Single};
use espelho_raycast::RayCaster;
use espelho_scene::{Mesh, Scene};

use crate::ambient::{with_ambient, Ambient, PowerAccount};
use crate::form_factor::emitted_radiosity;
use crate::mirrors::MirrorMode;
use crate::receivers::{mean_vertex_gain, Receiver, Receivers};
use crate::settings::{Importance, SolverSettings};
use crate::solution::{without_direct, ImportanceCounts, LightBalance, NoiseReport, Solution, SolverStats, StopReason};
use walk::{IterationCounts, PowerBalance, Walk};

/// The fewest rays of a walk's first iteration when `[solver] jacobi_rays` is 0.
const MIN_WALK_RAYS: u64 = 1 << 16;

/// Rays of a walk's first iteration per diffuse element when `[solver] jacobi_rays` is 0.
const WALK_RAYS_PER_ELEMENT: u64 = 4;

/// The stochastic Jacobi first pass over one meshed scene.
#[derive(Debug)]
pub struct JacobiSolver<'a> {
    mesh: &'a Mesh,
    settings: SolverSettings,
    receivers: Receivers,
    ambient: Ambient,
    interrupt: Option<&'a AtomicBool>,
    ranks: &'a dyn Ranks,
    /// The camera's share of each receiver ([`JacobiSolver::with_seen`]).
    seen: Option<Vec<f64>>,
}

/// One walk: its receivers' radiosity and direct part, what it left unshot per
/// element (zero once it ended), and whether it ended.
struct WalkResult {
    radiosity: Vec<[f64; 3]>,
    direct: Vec<[f64; 3]>,
    unshot: Vec<[f64; 3]>,
    ended: bool,
    /// Where its rays' power went.
    power: PowerBalance,
}

/// The walks that ended, summed per receiver: Σ B and Σ B² per channel, and Σ of
/// the direct parts; and where their light went.
struct WalkSums {
    walks: u64,
    power: PowerBalance,
    sum: Vec<[f64; 3]>,
    squares: Vec<[f64; 3]>,
    direct: Vec<[f64; 3]>,
}

/// When the solve must stop: its clock and budgets, and the iterations so far.
struct Budget<'s> {
    start: Instant,
    max_seconds: f64,
    max_iterations: u64,
    iterations: u64,
    interrupt: Option<&'s AtomicBool>,
}

impl Budget<'_> {
    /// Why the solve must stop now, if it must.
    fn exhausted(&self) -> Option<StopReason> {
        if self.interrupt.is_some_and(|f| f.load(Ordering::Relaxed)) {
            Some(StopReason::Interrupted)
        } else if self.start.elapsed().as_secs_f64() >= self.max_seconds {
            Some(StopReason::TimeBudget)
        } else if self.iterations >= self.max_iterations {
            Some(StopReason::ShotBudget)
        } else {
            None
        }
    }
}

impl<'a> JacobiSolver<'a> {
    /// Prepares the solver. Precondition: `mesh` was built from `scene`.
    pub fn new(scene: &Scene, mesh: &'a Mesh, settings: SolverSettings) -> JacobiSolver<'a> {
        JacobiSolver {
            mesh,
            settings,
            receivers: Receivers::new(scene, mesh),
            ambient: Ambient::new(mesh),
            interrupt: None,
            ranks: &Single,
            seen: None,
        }
    }

    /// What the camera sees: each vertex's share of the image (`espelho_view::seen`).
    /// Under `[solver] importance = "camera"` the walks send their rays toward it
    /// ([`importance`]); either way the noise of what it shows is reported
    /// ([`NoiseReport::seen_relative_rms_standard_error`]), and the solve stops on the
    /// noise over every surface, as without a camera.
    /// Precondition: one share per vertex of the mesh.
    pub fn with_seen(mut self, seen_per_vertex: &[f64]) -> JacobiSolver<'a> {
        assert_eq!(seen_per_vertex.len(), self.mesh.positions.len(), "one share per vertex");
        let seen: Vec<f64> = self.receivers.list.iter().map(|r| seen_per_vertex[r.vertex as usize]).collect();
        self.seen = seen.iter().any(|&w| w > 0.0).then_some(seen);
        self
    }

    /// Whether the walks are driven by what the camera sees.
    pub fn camera_driven(&self) -> bool {
        self.seen.is_some() && self.settings.importance == Importance::Camera
    }

    /// Shares the walks among `ranks` ([`shared`]): every rank holds the whole
    /// solution at the end, the one process's bit for bit. Rank 0's clock and
    /// interrupt flag decide a stop. Every rank of `ranks` must run the same solve.
    pub fn with_ranks(mut self, ranks: &'a dyn Ranks) -> JacobiSolver<'a> {
        self.ranks = ranks;
        self
    }

    /// Stops the solve after the iteration in progress once `flag` is set.
    pub fn with_interrupt(mut self, flag: &'a AtomicBool) -> JacobiSolver<'a> {
        self.interrupt = Some(flag);
        self
    }

    /// Number of receiving (diffuse) vertices.
    pub fn receiver_count(&self) -> usize {
        self.receivers.list.len()
    }

    /// Rays of a walk's first iteration: `[solver] jacobi_rays`, or
    /// [`WALK_RAYS_PER_ELEMENT`] per diffuse element and at least [`MIN_WALK_RAYS`].
    pub fn walk_rays(&self) -> u64 {
        if self.settings.jacobi_rays > 0 {
            return self.settings.jacobi_rays;
        }
        let diffuse = self.receivers.of_element.iter().filter(|r| r.is_some()).count() as u64;
        (WALK_RAYS_PER_ELEMENT * diffuse).max(MIN_WALK_RAYS)
    }

    /// Every element's emitted radiosity, zero on mirrors and on elements that
    /// receive nothing (buried ones): what a walk starts with unshot.
    fn emitted(&self, receivers: &Receivers) -> Vec<[f64; 3]> {
        let attributes = &self.mesh.attributes;
        (0..self.mesh.elements.len())
            .map(|e| match receivers.of_element[e] {
                Some(_) => emitted_radiosity(attributes.emitted_radiance[e]),
                None => [0.0; 3],
            })
            .collect()
    }

    /// Runs walks until the noise target, a budget or an interrupt (module doc).
    /// `progress(iterations, unshot fraction of the walk in progress)` is called after every iteration.
    pub fn solve(&self, caster: &dyn RayCaster, progress: &mut dyn FnMut(u64, f64)) -> Solution {
        self.solve_observed(caster, progress, &mut |_| {})
    }

    /// [`JacobiSolver::solve`], handing `on_walks` the solution so far each time 1, 2,
    /// 4, … walks have ended (its `stop` is then [`StopReason::ShotBudget`]). Time
    /// spent in `on_walks` is not counted as the first pass's, nor against its budget.
    pub fn solve_observed(
        &self,
        caster: &dyn RayCaster,
        progress: &mut dyn FnMut(u64, f64),
        on_walks: &mut dyn FnMut(&Solution),
    ) -> Solution {
        let settings = &self.settings;
        let mut stats = SolverStats::default();
        // Rank 0's clock and flag decide a stop: the others run every walk they start to its end.
        let root = self.ranks.is_root();
        let mut budget = Budget {
            start: Instant::now(),
            max_seconds: if root { settings.max_seconds } else { f64::INFINITY },
            max_iterations: settings.max_shots,
            iterations: 0,
            interrupt: self.interrupt.filter(|_| root),
        };
        // Elements buried under what stands on them take no part ([`buried`]).
        let buried = buried::buried_elements(self.mesh, caster);
        let receivers = buried::without_buried(self.mesh, self.receivers.clone(), &buried);
        stats.visibility_rays += buried.len() as u64 * buried::PROBES as u64;
        let mut walk = Walk {
            mesh: self.mesh,
            receivers: &receivers,
            caster,
            mirror_depth: (settings.mirrors != MirrorMode::Off).then_some(settings.mirror_depth),
            seed: settings.seed,
            weights: None,
        };
        // Rays toward what the camera sees ([`importance`]), where asked and a camera given.
        let weights = match &self.seen {
            Some(seen) if settings.importance == Importance::Camera => {
                let t = Instant::now();
                let (weights, segments) = importance::shooting_weights(&walk, seen);
                stats.visibility_rays += segments;
                stats.importance = ImportanceCounts { rays: segments, seconds: t.elapsed().as_secs_f64() };
                weights
            }
            _ => None,
        };
        walk.weights = weights.as_deref();
        let areas: Vec<f64> = receivers.list.iter().map(|r| r.area).collect();
        let emitted = self.emitted(&receivers);
        let n = receivers.list.len();
        let mut sums = WalkSums {
            walks: 0,
            power: PowerBalance::default(),
            sum: vec![[0.0; 3]; n],
            squares: vec![[0.0; 3]; n],
            direct: vec![[0.0; 3]; n],
        };
        let size = self.ranks.size() as u64;
        let mut round = 0u64;
        let (stop, unfinished) = 'solve: loop {
            let index = round * size + self.ranks.rank() as u64;
            round += 1;
            let mine = self.run_walk(&walk, &emitted, index, &mut budget, &mut stats, progress);
            for result in shared::exchange(self.ranks, mine) {
                if !result.ended {
                    let reason = budget.exhausted().unwrap_or(StopReason::TimeBudget);
                    break 'solve (reason, (sums.walks == 0).then_some(result));
                }
                sums.add(&result);
                if sums.walks.is_power_of_two() {
                    let observing = Instant::now();
                    stats.seconds = budget.start.elapsed().as_secs_f64();
                    on_walks(&self.solution(&receivers, &sums, None, &emitted, StopReason::ShotBudget, stats));
                    budget.start += observing.elapsed();
                }
                if sums.walks >= 2 && sums.relative_rms(&receivers, &areas) <= settings.noise {
                    break 'solve (StopReason::NoiseTarget, None);
                }
            }
            if self.ranks.agree(budget.exhausted().is_some()) {
                break (budget.exhausted().unwrap_or(StopReason::TimeBudget), None);
            }
        };
        shared::summed_counts(self.ranks, &mut stats);
        stats.seconds = budget.start.elapsed().as_secs_f64();
        self.solution(&receivers, &sums, unfinished, &emitted, stop, stats)
    }

    /// One walk, `index`, from every element's emission until nothing is left to shoot
    /// or `budget` is exhausted (then it has not ended).
    fn run_walk(
        &self,
        walk: &Walk,
        emitted: &[[f64; 3]],
        index: u64,
        budget: &mut Budget,
        stats: &mut SolverStats,
        progress: &mut dyn FnMut(u64, f64),
    ) -> WalkResult {
        let mesh = self.mesh;
        let power = |unshot: &[[f64; 3]]| unshot_power(mesh, unshot);
        let emitted_power = power(emitted);
        let n = walk.receivers.list.len();
        let mut result = WalkResult {
            radiosity: walk.receivers.list.iter().map(|r| r.emission).collect(),
            direct: vec![[0.0; 3]; n],
            unshot: emitted.to_vec(),
            ended: false,
            power: PowerBalance::default(),
        };
        if emitted_power <= 0.0 {
            result.ended = true;
            return result;
        }
        // One ray's power in the walk's weighted units (`x_e = q_e Φ_e / φ`, [`walk`]).
        let weighted_power = match walk.weights {
            Some(q) => unshot_power_weighted(mesh, emitted, q),
            None => emitted_power,
        };
        let ray_power = weighted_power / self.walk_rays() as f64;
        let mut gains = vec![[0.0f64; 3]; n];
        for iteration in 0u64.. {
            if budget.exhausted().is_some() {
                return result;
            }
            gains.fill([0.0; 3]);
            let counts = walk.iterate(&result.unshot, ray_power, index << 24 | iteration, &mut gains);
            add_counts(stats, &counts);
            result.power.add(&counts.power);
            budget.iterations += 1;
            for (b, g) in result.radiosity.iter_mut().zip(&gains) {
                *b = [0, 1, 2].map(|c| b[c] + g[c]);
            }
            if iteration == 0 && self.settings.keep_direct {
                result.direct.clone_from(&gains);
            }
            for (b, at) in result.unshot.iter_mut().zip(&walk.receivers.of_element) {
                *b = at.map_or([0.0; 3], |at| mean_vertex_gain(&gains, at));
            }
            progress(budget.iterations, power(&result.unshot) / emitted_power);
            if counts.rays == 0 {
                result.ended = true;
                return result;
            }
        }
        unreachable!("the loop returns")
    }

    /// The solution from the walks that ended, or from the unfinished one where none did.
    fn solution(
        &self,
        receivers: &Receivers,
        sums: &WalkSums,
        unfinished: Option<WalkResult>,
        emitted: &[[f64; 3]],
        stop: StopReason,
        stats: SolverStats,
    ) -> Solution {
        let vertices = self.mesh.positions.len();
        let to_vertices = |values: &[[f64; 3]]| receivers.to_vertices(vertices, values);
        let (radiosity, direct, unshot, noise, account) = match unfinished {
            Some(walk) if sums.walks == 0 => {
                let account = walk_account(&walk.power);
                (walk.radiosity, walk.direct, walk.unshot, None, account)
            }
            _ => {
                let k = sums.walks.max(1) as f64;
                let mean = |v: &[[f64; 3]]| v.iter().map(|b| b.map(|x| x / k)).collect::<Vec<_>>();
                let noise = (sums.walks >= 2).then(|| sums.noise(receivers, self.seen.as_deref()));
                (mean(&sums.sum), mean(&sums.direct), vec![[0.0; 3]; emitted.len()], noise, PowerAccount::default())
            }
        };
        let power = |unshot: &[[f64; 3]]| unshot_power(self.mesh, unshot);
        let emitted_power = power(emitted);
        let balance = (sums.walks > 0 && emitted_power > 0.0).then(|| {
            let of_emitted = |x: f64| x / (sums.walks as f64 * emitted_power);
            let b = &sums.power;
            let absorbed = of_emitted(b.landed - b.reflected);
            let lost = [b.escaped, b.back_faces, b.mirrors, b.depth_cap, b.buried].map(of_emitted);
            LightBalance {
                walks: sums.walks,
                absorbed,
                escaped: lost[0],
                back_faces: lost[1],
                mirrors: lost[2],
                depth_cap: lost[3],
                buried: lost[4],
                unaccounted: 1.0 - absorbed - lost.iter().sum::<f64>(),
            }
        });
        Solution {
            vertex_radiosity: to_vertices(&radiosity),
            vertex_direct_radiosity: to_vertices(&direct),
            residual: if emitted_power > 0.0 { power(&unshot) / emitted_power } else { 0.0 },
            ambient_radiosity: self.ambient.shown(self.mesh, &unshot, &account),
            element_unshot: unshot,
            stop,
            stats,
            mirrors: None,
            balance,
            noise: noise.map(|n| NoiseReport { vertex_standard_error: to_vertices(&n.vertex_standard_error), ..n }),
        }
    }

    /// Why the shown image adds an ambient term: the solve stopped inside its first
    /// walk, whose unshot light it stands for. `None` once a walk has ended.
    pub fn ambient_shown(&self, solution: &Solution) -> Option<String> {
        (solution.ambient_radiosity.iter().any(|&a| a > 0.0)).then(|| {
            format!(
                "stopped by {} inside the first walk with {:.3e} of the emitted power unshot",
                solution.stop.describe(),
                solution.residual
            )
        })
    }

    /// Vertex radiance to show: the solution's, with the ambient term of what an
    /// unfinished walk left unshot (zero once a walk has ended).
    pub fn shown_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        with_ambient(&self.receivers, solution.vertex_radiance(), solution.ambient_radiosity)
    }

    /// [`JacobiSolver::shown_radiance`] less the direct part, for `--direct pixel`.
    pub fn shown_indirect_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        without_direct(&self.shown_radiance(solution), &solution.vertex_direct_radiance())
    }
}

/// Σ ΔB A over the elements, channels summed: the power `unshot` holds.
fn unshot_power(mesh: &Mesh, unshot: &[[f64; 3]]) -> f64 {
    unshot.iter().zip(&mesh.elements).map(|(b, e)| (b[0] + b[1] + b[2]) * e.area).sum()
}

/// Σ q ΔB A: [`unshot_power`] with each element's power times its weight `q`.
fn unshot_power_weighted(mesh: &Mesh, unshot: &[[f64; 3]], q: &[f64]) -> f64 {
    unshot.iter().zip(&mesh.elements).zip(q).map(|((b, e), q)| q * (b[0] + b[1] + b[2]) * e.area).sum()
}

/// Adds an iteration's counts to the solve's.
fn add_counts(stats: &mut SolverStats, counts: &IterationCounts) {
    stats.shots += 1;
    stats.visibility_rays += counts.segments;
    stats.stochastic.rays += counts.rays;
}

impl WalkSums {
    fn add(&mut self, walk: &WalkResult) {
        self.walks += 1;
        self.power.add(&walk.power);
        for (((s, q), d), (b, bd)) in self
            .sum
            .iter_mut()
            .zip(&mut self.squares)
            .zip(&mut self.direct)
            .zip(walk.radiosity.iter().zip(&walk.direct))
        {
            for c in 0..3 {
                s[c] += b[c];
                q[c] += b[c] * b[c];
                d[c] += bd[c];
            }
        }
    }

    /// Receiver `r`'s standard error per channel (its `sum` and `squares` over the
    /// walks), and the squared norms of that error and of what it reflects (emission
    /// is exact: the signal is `B − E`). Precondition: at least two walks.
    fn vertex_noise(&self, r: &Receiver, sum: &[f64; 3], squares: &[f64; 3]) -> ([f64; 3], f64, f64) {
        let k = self.walks as f64;
        let se = [0, 1, 2].map(|c| ((squares[c] - sum[c] * sum[c] / k).max(0.0) / (k - 1.0) / k).sqrt());
        let mean = [0, 1, 2].map(|c| sum[c] / k - r.emission[c]);
        (se, se.iter().map(|x| x * x).sum(), mean.iter().map(|x| x * x).sum())
    }

    /// [`NoiseReport::relative_rms_standard_error`] alone, without allocating, with
    /// each receiver weighted by `weights` (their areas for that one): the stopping
    /// test after every walk.
    fn relative_rms(&self, receivers: &Receivers, weights: &[f64]) -> f64 {
        let (mut error, mut signal) = (0.0, 0.0);
        for (((r, s), q), w) in receivers.list.iter().zip(&self.sum).zip(&self.squares).zip(weights) {
            let (_, e2, m2) = self.vertex_noise(r, s, q);
            error += w * e2;
            signal += w * m2;
        }
        if signal > 0.0 {
            (error / signal).sqrt()
        } else {
            0.0
        }
    }

    /// The mean's standard error per receiver and channel, from the walks' spread,
    /// and its summaries, by area and by the camera's share `seen` where it is given.
    /// Precondition: at least two walks.
    fn noise(&self, receivers: &Receivers, seen: Option<&[f64]>) -> NoiseReport {
        let mut standard_error = Vec::with_capacity(self.sum.len());
        let mut relative: Vec<f64> = Vec::with_capacity(self.sum.len());
        for ((r, s), q) in receivers.list.iter().zip(&self.sum).zip(&self.squares) {
            let (se, e2, m2) = self.vertex_noise(r, s, q);
            standard_error.push(se);
            if m2 > 0.0 {
                relative.push((e2 / m2).sqrt());
            }
        }
        relative.sort_by(f64::total_cmp);
        let areas: Vec<f64> = receivers.list.iter().map(|r| r.area).collect();
        NoiseReport {
            walks: self.walks,
            relative_rms_standard_error: self.relative_rms(receivers, &areas),
            seen_relative_rms_standard_error: seen.map(|w| self.relative_rms(receivers, w)),
            median_relative_standard_error: relative.get(relative.len() / 2).copied().unwrap_or(0.0),
            max_relative_standard_error: relative.last().copied().unwrap_or(0.0),
            vertex_standard_error: standard_error,
        }
    }
}

/// An unfinished walk's [`PowerAccount`] for its ambient term: the power its rays
/// carried and what the diffuse elements they reached reflect of it, summed over
/// channels (a walk keeps no more), so each channel takes the same fraction.
fn walk_account(power: &PowerBalance) -> PowerAccount {
    let shot = power.landed + power.escaped + power.back_faces + power.mirrors + power.depth_cap + power.buried;
    PowerAccount { shot: [shot; 3], reflected: [power.reflected; 3], received: [0.0; 3] }
}
