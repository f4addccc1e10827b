//! The progressive-refinement loop \[CCWG88\]: gather, choose the shooter, shoot,
//! carry light by way of mirrors, until the residual, a budget or an interrupt.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use espelho_cluster::{Ranks, Single};
use espelho_raycast::RayCaster;
use espelho_scene::{Mesh, Scene};

use crate::ambient::{with_ambient, Ambient, PowerAccount};
use crate::awake;
use crate::dealt::{shoot_dealt, unoccluded_dealt};
use crate::form_factor::{emitted_radiosity, radiance_from_radiosity};
use crate::gather::{patch_power, patch_unshot, Gather, GatherPart};
use crate::groups::Groups;
use crate::links::{read_links, Link, LinkReading, Links};
use crate::mirrors::{self, MirrorContext, MirrorShot, MirrorTransport};
use crate::overshoot::{overshoot_radiosity, OVERSHOOT_MAX_FACTOR};
use crate::receivers::{Receipts, Receivers};
use crate::refine::ShotLog;
use crate::settings::SolverSettings;
use crate::shoot::{
    gain_room, unoccluded_and_shoot, FusedGather, Grouping, ShotDone, ShotFactors, ShotSamples, ShotTask,
    FUSED_MAX_RECEIVERS, LINK_RUN,
};
use crate::solution::{without_direct, MirrorReport, Snapshot, Solution, SolverStats, StopReason};
use crate::visibility::VisibilityMode;

/// A first-pass solver over one meshed scene: its receivers, the ambient term's
/// constants and the mirror transport, prepared once and used by every solve.
#[derive(Debug)]
pub struct Solver<'a> {
    mesh: &'a Mesh,
    settings: SolverSettings,
    pub(crate) receivers: Receivers,
    /// The receivers in groups of consecutive ones, for faint shots ([`crate::groups`]).
    groups: Groups,
    ambient: Ambient,
    /// Present when the scene has mirrors and the mode is not `off`: a scene
    /// without mirrors runs no mirror code at all.
    mirrors: Option<Box<dyn MirrorTransport>>,
    /// Set by another thread (a Ctrl-C handler) to stop the loop after the current shot.
    interrupt: Option<&'a AtomicBool>,
    /// The ranks the receivers are shared among ([`Solver::with_ranks`]); one by default.
    ranks: &'a dyn Ranks,
}

impl<'a> Solver<'a> {
    /// Prepares the solver. Precondition: `mesh` was built from `scene`.
    pub fn new(scene: &Scene, mesh: &'a Mesh, settings: SolverSettings) -> Solver<'a> {
        Solver::with_receivers(scene, mesh, settings, Receivers::new(scene, mesh))
    }

    /// [`Solver::new`] with receivers made already. Precondition: they are `mesh`'s.
    pub(crate) fn with_receivers(
        scene: &Scene,
        mesh: &'a Mesh,
        settings: SolverSettings,
        receivers: Receivers,
    ) -> Solver<'a> {
        Solver {
            mesh,
            settings,
            groups: Groups::new(&receivers.list),
            receivers,
            ambient: Ambient::new(mesh),
            mirrors: mirrors::transport(settings.mirrors, scene, mesh),
            interrupt: None,
            ranks: &Single,
        }
    }

    /// Whether links serve (docs/method.md, "Links"): a link budget, no mirror
    /// transport and no overshooting.
    pub fn links_serve(&self) -> bool {
        self.settings.link_memory_mib > 0 && self.mirrors.is_none() && !self.settings.overshoot
    }

    /// Shares every shot's receivers among `ranks` (each rank makes the shot to the
    /// blocks of them dealt to it, [`crate::dealt`]), which then exchange
    /// their gains: every rank holds the whole solution after every shot, and it is
    /// bit for bit the one process's whatever the rank count (the shares start on
    /// the boundaries of the blocks the one process works in, and everything summed
    /// across receivers is summed in the same order). Rank 0's clock and interrupt
    /// flag decide a stop. Every rank of `ranks` must run the same solve.
    pub fn with_ranks(mut self, ranks: &'a dyn Ranks) -> Solver<'a> {
        self.ranks = ranks;
        self
    }

    /// Stops the progressive loop after the shot in progress once `flag` is set
    /// ([`StopReason::Interrupted`]); the solution so far is returned as usual.
    pub fn with_interrupt(mut self, flag: &'a AtomicBool) -> Solver<'a> {
        self.interrupt = Some(flag);
        self
    }

    /// Vertex radiance for display with the ambient term: `L = (B + ρ_v · ambient) / π`
    /// on diffuse vertices (\[CCWG88\] §4), zero on mirrors. Precondition: `solution` is this solver's.
    pub fn display_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        with_ambient(&self.receivers, solution.vertex_radiance(), solution.ambient_radiosity)
    }

    /// [`Solver::display_radiance`] of a snapshot. Precondition: `snapshot` is of this solver's solve.
    pub fn display_radiance_of_snapshot(&self, snapshot: &Snapshot) -> Vec<[f64; 3]> {
        with_ambient(&self.receivers, snapshot.vertex_radiance.clone(), snapshot.ambient_radiosity)
    }

    /// Why the shown image adds the ambient term of what is left unshot: asked for
    /// (`[solver] ambient`), or the solve stopped at a budget or an interrupt before
    /// its residual, so that the image is right on average however early it stopped
    /// (issue 43: an anytime image is never half as dark). `None`: not added.
    pub fn ambient_shown(&self, solution: &Solution) -> Option<String> {
        if self.settings.ambient {
            Some("asked for ([solver] ambient)".to_string())
        } else if solution.stop.before_target() {
            Some(format!(
                "stopped by {} with {:.3e} of the emitted power unshot",
                solution.stop.describe(),
                solution.residual
            ))
        } else {
            None
        }
    }

    /// The vertex radiance to show: [`Solver::display_radiance`] where
    /// [`Solver::ambient_shown`] says why, the solution's radiance otherwise.
    pub fn shown_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        if self.ambient_shown(solution).is_some() {
            self.display_radiance(solution)
        } else {
            solution.vertex_radiance()
        }
    }

    /// The vertex radiance with the ambient term only where the settings ask for it
    /// (`[solver] ambient`), whatever the stop: the method's own convergence, as its
    /// snapshots show it, for studies whose curves run on from them (`compare`).
    pub fn radiance_as_asked(&self, solution: &Solution) -> Vec<[f64; 3]> {
        if self.settings.ambient {
            self.display_radiance(solution)
        } else {
            solution.vertex_radiance()
        }
    }

    /// [`Solver::radiance_as_asked`] less the direct part, for `--direct pixel`.
    pub fn indirect_radiance_as_asked(&self, solution: &Solution) -> Vec<[f64; 3]> {
        without_direct(&self.radiance_as_asked(solution), &solution.vertex_direct_radiance())
    }

    /// [`Solver::radiance_as_asked`] of a snapshot. Precondition: `snapshot` is of this solver's solve.
    pub fn shown_radiance_of_snapshot(&self, snapshot: &Snapshot) -> Vec<[f64; 3]> {
        if self.settings.ambient {
            self.display_radiance_of_snapshot(snapshot)
        } else {
            snapshot.vertex_radiance.clone()
        }
    }

    /// The vertex radiance to interpolate under `--direct pixel`: [`Solver::shown_radiance`]
    /// less the direct part, which the view pass computes per pixel instead.
    pub fn shown_indirect_radiance(&self, solution: &Solution) -> Vec<[f64; 3]> {
        without_direct(&self.shown_radiance(solution), &solution.vertex_direct_radiance())
    }

    /// [`Solver::shown_indirect_radiance`] of a snapshot.
    pub fn shown_indirect_radiance_of_snapshot(&self, snapshot: &Snapshot) -> Vec<[f64; 3]> {
        without_direct(&self.shown_radiance_of_snapshot(snapshot), &snapshot.vertex_direct_radiance)
    }

    /// Number of receiving (diffuse) vertices.
    pub fn receiver_count(&self) -> usize {
        self.receivers.list.len()
    }

    /// Runs progressive refinement to the residual, shot or time budget.
    /// `progress(shots, residual)` is called after every shot.
    pub fn solve(&self, caster: &dyn RayCaster, progress: &mut dyn FnMut(u64, f64)) -> Solution {
        self.solve_observed(caster, progress, &[], &mut |_| {})
    }

    /// [`Solver::solve`], handing `on_snapshot` the solution after each shot count in
    /// `snapshot_at` (ascending) that is reached. Time spent in `on_snapshot` is not
    /// counted as the first pass's, nor against its time budget.
    pub fn solve_observed(
        &self,
        caster: &dyn RayCaster,
        progress: &mut dyn FnMut(u64, f64),
        snapshot_at: &[u64],
        on_snapshot: &mut dyn FnMut(Snapshot),
    ) -> Solution {
        let mut state = self.start(false);
        self.run(&mut state, caster, progress, snapshot_at, on_snapshot, self.settings.residual)
    }

    /// The state of a new solve: every receiver at its emission, every element's
    /// emission unshot. With `record`, the shots are logged for refinement ([`crate::refine`]).
    pub(crate) fn start(&self, record: bool) -> SolveState {
        let mesh = self.mesh;
        let receivers = &self.receivers;
        let unshot: Vec<[f64; 3]> = (0..mesh.elements.len())
            .map(|e| {
                if mesh.attributes.is_mirror(e) {
                    [0.0; 3]
                } else {
                    emitted_radiosity(mesh.attributes.emitted_radiance[e])
                }
            })
            .collect();
        let emitted: f64 = unshot.iter().zip(&mesh.elements).map(|(b, e)| (b[0] + b[1] + b[2]) * e.area).sum();
        SolveState {
            radiosity: receivers.list.iter().map(|r| r.emission).collect(),
            direct: vec![[0.0f64; 3]; receivers.list.len()],
            // The part of each element's unshot radiosity that is its own emission, not yet
            // shot: what its next shot carries of it is direct light (`Receipts::direct`).
            unshot_emission: if self.settings.keep_direct { unshot.clone() } else { Vec::new() },
            unshot,
            emitted,
            stats: SolverStats::default(),
            capture: PowerAccount::default(),
            ambient: [0.0; 3],
            mirrors: None,
            log: record.then(|| ShotLog::new(receivers.list.len())),
        }
    }

    /// Runs progressive refinement from `state` until its residual is at most `until`
    /// (or the settings' shot or time budget, counted over every run of the state, or an
    /// interrupt), leaving `state` where the loop stopped; returns the solution there.
    pub(crate) fn run(
        &self,
        state: &mut SolveState,
        caster: &dyn RayCaster,
        progress: &mut dyn FnMut(u64, f64),
        snapshot_at: &[u64],
        on_snapshot: &mut dyn FnMut(Snapshot),
        until: f64,
    ) -> Solution {
        let start = Instant::now();
        let earlier = state.stats.seconds;
        let mut paused = std::time::Duration::ZERO;
        let mut next_snapshot = snapshot_at.iter().copied().peekable();
        let mesh = self.mesh;
        let receivers = &self.receivers;
        // Per receiver (dense): radiosity, and the gain of the last shot.
        let mut receipts = Receipts {
            radiosity: std::mem::take(&mut state.radiosity),
            gains: vec![[0.0f64; 3]; receivers.list.len()],
            direct: std::mem::take(&mut state.direct),
        };
        let SolveState {
            unshot, unshot_emission, emitted, stats, capture, ambient, mirrors: mirrors_before, log, ..
        } = state;
        let emitted = *emitted;
        // Each shot's unoccluded factors, receiver by receiver, and how each group takes it.
        // With links on and no mirror transport, every patch shoots by its nodes, the
        // kernel links reuse (crate::links), overshooting or not, so that a run with
        // links converges to the solution of the same system as one overshooting to
        // check it. Links serve where a shot is also the direct transfer alone (no
        // overshooting, whose shots carry the ambient term), and are kept where the
        // shots' factors are not recorded for refinement. Where they serve, faint
        // groups take every shot receiver by receiver, recorded or not, so that a run's
        // shots do not depend on whether it records them.
        let by_nodes = self.settings.link_memory_mib > 0 && self.mirrors.is_none();
        let links_serve = self.links_serve();
        let linking = links_serve && log.is_none();
        let mut links = linking.then(|| Links::new(self.settings.link_memory_mib, self.settings.link_reuse));
        let mut factors = ShotFactors::new(receivers.list.len(), linking);
        let mirror_context = MirrorContext {
            mesh,
            receivers,
            accumulation: self.settings.accumulation,
            max_depth: self.settings.mirror_depth,
            ranks: self.ranks,
        };
        let mut mirror_state = self.mirrors.as_ref().map(|m| m.begin(&mirror_context));
        let gather =
            Gather { mesh, receivers, accumulation: self.settings.accumulation, overshoot: self.settings.overshoot };
        // This rank's receivers: all of them in one process.
        let ranks = self.ranks;
        let dealt = crate::dealt::dealt(receivers.list.len(), ranks);
        // Shots are short parallel regions: keep the other workers from parking between them.
        let _awake = awake::KeepAwake::start();
        // Which patches have yet to shoot their emission: their first shot is direct light.
        let mut emission_left: Vec<bool> = (0..mesh.patches.len())
            .map(|p| {
                let emits = |&e: &u32| mesh.attributes.emitted_radiance[e as usize].iter().any(|&l| l > 0.0);
                mesh.patches.elements_of(p).iter().any(emits)
            })
            .collect();
        // A small shot's region adds its gains to the elements' unshot radiosity
        // itself where nothing changes them after it (no mirror transport) and no
        // snapshot reads the unshot radiosity before the gather: the gather is then
        // its blocks' sums and the choice of the next shooter (shoot::FusedGather).
        // Larger shots run in two regions and gather after them.
        let fuse_gather = self.mirrors.is_none()
            && snapshot_at.is_empty()
            && ranks.size() == 1
            && receivers.list.len() <= FUSED_MAX_RECEIVERS;
        let published = if fuse_gather { gain_room(receivers.list.len()) } else { Vec::new() };
        let mut gathered_in_shot: Option<Vec<GatherPart>> = None;
        let (residual, stop) = loop {
            let timer = Instant::now();
            let gathered = match gathered_in_shot.take() {
                Some(parts) => gather.finish(&parts, unshot, *ambient),
                None => gather.gather_unshot(unshot, &receipts.gains, *ambient),
            };
            stats.phases.gather_seconds += timer.elapsed().as_secs_f64();
            let best = gathered.best;
            for c in 0..3 {
                capture.received[c] += gathered.captured[c];
                capture.reflected[c] += gathered.reflected[c];
            }
            let residual = if emitted > 0.0 { gathered.power / emitted } else { 0.0 };
            if residual <= until {
                break (residual, StopReason::Residual);
            }
            if stats.shots >= self.settings.max_shots {
                break (residual, StopReason::ShotBudget);
            }
            let timed_out = earlier + (start.elapsed() - paused).as_secs_f64() >= self.settings.max_seconds;
            let interrupted = self.interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed));
            // Every rank stops at the same shot: rank 0's clock and flag decide.
            let (timed_out, interrupted) = if ranks.size() > 1 {
                let agreed = ranks.broadcast_u64(u64::from(timed_out) | u64::from(interrupted) << 1);
                (agreed & 1 != 0, agreed & 2 != 0)
            } else {
                (timed_out, interrupted)
            };
            if timed_out {
                break (residual, StopReason::TimeBudget);
            }
            if interrupted {
                break (residual, StopReason::Interrupted);
            }
            let patch = mesh.patches.elements_of(best);
            let patch_area = mesh.patches.area[best];
            // What the patch holds, element by element (Σ |ΔBᵢ| Aᵢ): what its links count.
            let held_power = if links.is_some() { patch_power(mesh, unshot, best, [0.0; 3]) } else { 0.0 };
            let reused = match links.as_mut().filter(|_| !emission_left[best]) {
                Some(links) => match links.take(best, stats.shots, held_power) {
                    Some(link) => {
                        let timer = Instant::now();
                        link.shoot(
                            mesh,
                            patch,
                            unshot,
                            &receivers.list,
                            &dealt,
                            ranks,
                            &mut receipts,
                            self.settings.accumulation,
                        );
                        take_shot(mesh, unshot, unshot_emission, &mut capture.shot, best);
                        links.counts.reused_seconds += timer.elapsed().as_secs_f64();
                        true
                    }
                    None => false,
                },
                None => false,
            };
            if !reused {
                if self.settings.overshoot {
                    // The fraction of the power shot so far that diffuse elements received.
                    let fraction = capture.fraction_received();
                    *ambient = self.ambient.with_capture(mesh, unshot, fraction, OVERSHOOT_MAX_FACTOR);
                }
                // What overshooting adds to every element of the patch (zero otherwise).
                let extra = if self.settings.overshoot {
                    overshoot_radiosity(mesh, patch[0] as usize, *ambient)
                } else {
                    [0.0; 3]
                };
                let timer = Instant::now();
                let samples = ShotSamples::new(mesh, &self.settings, best, unshot, extra, stats.shots, by_nodes);
                stats.phases.shooter_seconds += timer.elapsed().as_secs_f64();
                // What each element of the patch holds to shoot, for mirror transport.
                let held: Vec<[f64; 3]> = if self.mirrors.is_some() && patch.len() > 1 {
                    patch.iter().map(|&e| [0, 1, 2].map(|c| unshot[e as usize][c] + extra[c])).collect()
                } else {
                    Vec::new()
                };
                let mut shot_radiosity = take_patch(mesh, unshot, best);
                if self.settings.overshoot {
                    for c in 0..3 {
                        shot_radiosity[c] += extra[c];
                    }
                    for &e in patch {
                        unshot[e as usize] = extra.map(|x| -x);
                    }
                }
                for (total, b) in capture.shot.iter_mut().zip(shot_radiosity) {
                    *total += b * patch_area;
                }
                let emission =
                    if unshot_emission.is_empty() { [0.0; 3] } else { take_patch(mesh, unshot_emission, best) };
                // Groups of receivers may take a faint shot as one, unless every receiver
                // is to take every sample, or the shooter still holds its emission (its
                // first shot: direct light keeps its exact factors and shadows).
                let emits = std::mem::take(&mut emission_left[best]);
                let grouping = (self.settings.group_tolerance > 0.0
                    && self.settings.visibility == VisibilityMode::Adaptive
                    && !emits)
                    .then_some(Grouping {
                        groups: &self.groups,
                        shot: shot_radiosity,
                        tolerance: self.settings.group_tolerance,
                    });
                let task = ShotTask {
                    caster,
                    samples: &samples,
                    shot: shot_radiosity,
                    accumulation: self.settings.accumulation,
                    visibility: self.settings.visibility,
                    // Found with the unoccluded factors, below.
                    share_scale: 0.0,
                    per_element: self.settings.samples,
                    faint_tolerance: grouping.as_ref().map_or(0.0, |g| g.tolerance),
                    whole_groups: !links_serve,
                };
                // With links, each receiver's are read from the shot it takes (crate::links).
                let node_of = links.is_some().then(|| samples.shooter.node_of_triangles());
                let reading = node_of.as_ref().map(|&(_, nodes)| LinkReading {
                    weighted: samples.shooter.weighted(),
                    shot: shot_radiosity,
                    nodes,
                });
                let timer = Instant::now();
                let done = if ranks.size() == 1 {
                    let then_gather =
                        fuse_gather.then(|| FusedGather { gather: &gather, unshot, published: &published });
                    unoccluded_and_shoot(
                        &receivers.list,
                        &mut factors,
                        grouping.as_ref(),
                        &task,
                        reading.as_ref(),
                        &mut receipts,
                        then_gather,
                    )
                } else {
                    let held = grouping.as_ref().map(|g| (g, receipts.radiosity.as_slice()));
                    let share_scale = unoccluded_dealt(&dealt, ranks, &receivers.list, &samples, &mut factors, held);
                    let task = ShotTask { share_scale, ..task };
                    // The points before the shot's tasks, which would otherwise wait for the first to make them.
                    samples.rays();
                    let (rays, counts) =
                        shoot_dealt(&dealt, ranks, &receivers.list, &mut factors, &task, &mut receipts);
                    if let Some(reading) = &reading {
                        let ShotFactors { form_factors, sent, nodes, links, .. } = &mut factors;
                        let owned = |run: usize| dealt.owns(run * LINK_RUN / dealt.block);
                        let shot = (form_factors.as_slice(), sent.as_slice(), nodes.as_slice());
                        read_links(reading, &receivers.list, shot, &receipts.gains, (LINK_RUN, &owned), links);
                    }
                    ShotDone { share_scale, rays, counts, region: None, gathered: None }
                };
                stats.phases.shot_seconds += timer.elapsed().as_secs_f64();
                if let Some(region) = done.region {
                    stats.phases.add_region(&region);
                }
                let ShotDone { share_scale, rays, counts, gathered, .. } = done;
                gathered_in_shot = gathered;
                let task = ShotTask { share_scale, ..task };
                stats.visibility_rays += rays;
                stats.visibility.add(&counts);
                let fraction = direct_fraction(emission, shot_radiosity);
                if let Some(log) = log.as_mut() {
                    // Under `--direct pixel` the direct light's shadows are the view pass's.
                    let indirect = if self.settings.keep_direct {
                        1.0 - fraction.iter().fold(0.0, |m: f64, &f| m.max(f))
                    } else {
                        1.0
                    };
                    log.note(receivers, &task, &factors.form_factors, &factors.sent, &receipts.gains, indirect);
                }
                if let (Some(transport), Some(mirror_state)) = (&self.mirrors, &mut mirror_state) {
                    let timer = Instant::now();
                    // Mirror transport follows light element by element: each element of the
                    // patch shoots what it holds from samples of its own.
                    let own: Vec<ShotSamples> = if patch.len() == 1 {
                        Vec::new()
                    } else {
                        (patch.iter().enumerate())
                            .map(|(index, &e)| {
                                ShotSamples::of_patch_element(mesh, &self.settings, e as usize, stats.shots, index)
                            })
                            .collect()
                    };
                    let shots: Vec<MirrorShot> = (patch.iter().enumerate())
                        .map(|(index, &e)| {
                            let e = e as usize;
                            let task = if patch.len() == 1 {
                                task
                            } else {
                                // The element's share of the patch's unoccluded power, for planning rays.
                                ShotTask {
                                    samples: &own[index],
                                    shot: held[index],
                                    share_scale: share_scale * patch_area / mesh.elements[e].area,
                                    ..task
                                }
                            };
                            MirrorShot { shooter: e, task }
                        })
                        .collect();
                    // The elements' first shots trace their paths, all at once; then each
                    // element's shot is deposited, in order.
                    stats.mirror_rays += transport.trace_first_shots(&mirror_context, mirror_state, &shots);
                    for shot in &shots {
                        stats.mirror_rays += transport.shoot(&mirror_context, mirror_state, shot, &mut receipts);
                    }
                    stats.phases.mirror_seconds += timer.elapsed().as_secs_f64();
                }
                let timer = Instant::now();
                if emission.iter().any(|&e| e > 0.0) {
                    receipts.add_direct(fraction, self.settings.accumulation);
                }
                if let (Some(links), Some(node_of)) = (links.as_mut(), node_of) {
                    if let Some(link) = Link::from_entries(&mut factors.links, ranks, node_of, held_power) {
                        links.keep(best, link, stats.shots);
                    }
                }
                stats.phases.keep_seconds += timer.elapsed().as_secs_f64();
                if let Some(log) = log.as_mut() {
                    let power = shot_radiosity.iter().map(|b| b.abs()).sum::<f64>() * patch_area;
                    log.keep(samples, shot_radiosity, share_scale, fraction, power);
                }
            }
            stats.shots += 1;
            progress(stats.shots, residual);
            while next_snapshot.peek().is_some_and(|&s| s <= stats.shots) {
                next_snapshot.next();
                let pause = Instant::now();
                let vertex_radiosity = receivers.to_vertices(mesh.positions.len(), &receipts.radiosity);
                let direct = receivers.to_vertices(mesh.positions.len(), &receipts.direct);
                on_snapshot(Snapshot {
                    shots: stats.shots,
                    seconds: earlier + (pause - start - paused).as_secs_f64(),
                    residual,
                    vertex_radiance: vertex_radiosity.iter().map(|&b| radiance_from_radiosity(b)).collect(),
                    vertex_direct_radiance: direct.iter().map(|&b| radiance_from_radiosity(b)).collect(),
                    visibility_rays: stats.visibility_rays + stats.mirror_rays + stats.stochastic.rays,
                    ambient_radiosity: self.ambient.shown_after_shot(mesh, receivers, unshot, &receipts.gains, capture),
                });
                paused += pause.elapsed();
            }
        };
        stats.seconds = earlier + (start.elapsed() - paused).as_secs_f64();
        if let Some(links) = &links {
            stats.links.add(&links.counts);
        }
        if let Some(log) = log.as_mut().filter(|_| ranks.size() > 1) {
            // Each rank noted its own receivers' penumbras: refinement needs them all.
            log.share_penumbra(ranks, &dealt);
        }
        let vertex_radiosity = receivers.to_vertices(mesh.positions.len(), &receipts.radiosity);
        let vertex_direct_radiosity = receivers.to_vertices(mesh.positions.len(), &receipts.direct);
        let mirrors = self.mirrors.as_ref().zip(mirror_state).map(|(m, ms)| {
            let mut report = m.report(&mirror_context, &ms);
            if let Some(before) = mirrors_before.as_ref() {
                report.balance.add(&before.balance);
                report.depth_limited_shots += before.depth_limited_shots;
                report.least_depth = match (report.least_depth, before.least_depth) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                };
            }
            report
        });
        *mirrors_before = mirrors;
        let ambient_radiosity = self.ambient.shown(mesh, unshot, capture);
        let solution = Solution {
            vertex_radiosity,
            vertex_direct_radiosity,
            element_unshot: unshot.clone(),
            residual,
            stop,
            stats: *stats,
            mirrors,
            ambient_radiosity,
            noise: None,
            balance: None,
        };
        state.radiosity = receipts.radiosity;
        state.direct = receipts.direct;
        solution
    }
}

/// Where a progressive solve stands: what the loop carries from shot to shot, per
/// receiver and per element of one mesh ([`Solver::run`]; carried to a refined mesh
/// by [`crate::refine`]).
#[derive(Debug)]
pub(crate) struct SolveState {
    /// Radiosity per receiver so far, and its direct part.
    pub(crate) radiosity: Vec<[f64; 3]>,
    pub(crate) direct: Vec<[f64; 3]>,
    /// Unshot radiosity per element, and the part of it that is emission (empty unless
    /// the direct part is kept).
    pub(crate) unshot: Vec<[f64; 3]>,
    pub(crate) unshot_emission: Vec<[f64; 3]>,
    /// Emitted power Σ E A over channels: what the residual is relative to.
    pub(crate) emitted: f64,
    pub(crate) stats: SolverStats,
    /// Where the power shot went, over all shots: overshooting's measured capture
    /// and the shown ambient term's reflected fraction.
    pub(crate) capture: PowerAccount,
    /// The ambient term as of the last shot, when overshooting (zero otherwise).
    pub(crate) ambient: [f64; 3],
    /// Mirror transport's account over the runs so far.
    pub(crate) mirrors: Option<MirrorReport>,
    /// The shots, for refinement, when recorded.
    pub(crate) log: Option<ShotLog>,
}

/// The share of a shot of radiosity `shot` that is its shooter's own `emission`, per
/// channel (zero where nothing is shot). At most one: an emitter's first shot
/// carries its emission plus whatever it has received (and, overshooting, more).
fn direct_fraction(emission: [f64; 3], shot: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| if shot[c] > 0.0 { (emission[c] / shot[c]).min(1.0) } else { 0.0 })
}

/// Takes patch `p`'s unshot radiosity for a shot that does its own gains (reused
/// through links or by rays): zero on its elements, the power shot added to
/// `shot_power` (per channel), and its unshot emission, if kept, zeroed too.
fn take_shot(
    mesh: &Mesh,
    unshot: &mut [[f64; 3]],
    unshot_emission: &mut [[f64; 3]],
    shot_power: &mut [f64; 3],
    p: usize,
) {
    let shot_radiosity = take_patch(mesh, unshot, p);
    for (total, b) in shot_power.iter_mut().zip(shot_radiosity) {
        *total += b * mesh.patches.area[p];
    }
    if !unshot_emission.is_empty() {
        take_patch(mesh, unshot_emission, p);
    }
}

/// Takes patch `p`'s unshot radiosity out of `unshot` (its elements left at zero):
/// [`patch_unshot`], what the patch shoots.
fn take_patch(mesh: &Mesh, unshot: &mut [[f64; 3]], p: usize) -> [f64; 3] {
    let b = patch_unshot(mesh, unshot, p);
    for &e in mesh.patches.elements_of(p) {
        unshot[e as usize] = [0.0; 3];
    }
    b
}
