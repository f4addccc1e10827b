//! Links: a patch's shot to every receiver, kept for the patch's later shots
//! (docs/method.md, "Links").
//!
//! A patch shoots again and again as light comes back to it: on the Conference Room
//! half of the shots are a patch shooting again, and they take three quarters of the
//! first pass. Its factors to the receivers and their visibility do not change from
//! one shot to the next; only what its elements hold does. So the first time a patch
//! shoots, what each receiver took is kept per node of the patch (up to
//! [`MAX_NODES`], [`crate::moments::BucketTree`]): the visible factor V·F of the whole
//! patch and V·Fₖ of each node. A later shot of the patch is then, at each receiver,
//!
//! ```text
//! ΔB_v = ρ_v [ΔB̄ V·F + Σₖ (ΔB̄ₖ − ΔB̄) V·Fₖ],
//! ```
//!
//! ΔB̄ₖ each node's mean unshot radiosity and ΔB̄ the patch's: no form factors and no
//! rays. Every shot of a patch, made or reused, takes this one kernel (made shots
//! send each node's mean, [`crate::form_factor::Shooter::new_nodes`]), so the solve
//! converges to the solution of one linear system: in a closed furnace, where the
//! answer is uniform, the node terms vanish and the factors' row sums give it
//! exactly. The visibility a link keeps is its first shot's estimate, reused rather
//! than drawn again.
//!
//! Links live within one run of the loop (one mesh, one set of receivers), in at
//! most `[solver] link_memory_mib`; past that the least recently shot patch's links
//! are dropped, and it makes its next shot again. The same scene, settings and seed
//! give the same links whatever the thread count; on several ranks each keeps the
//! links of its own receivers, and the budget counts every rank's, so that every
//! rank reuses and remakes the same shots.

use std::collections::HashMap;

use espelho_cluster::{Dealt, Ranks};
use espelho_scene::Mesh;
use rayon::prelude::*;

use crate::moments::MAX_NODES;
use crate::receivers::{Receipts, Receiver};
use crate::settings::Accumulation;
use crate::shoot::NodeFactors;
use crate::solution::LinkCounts;

/// The means of the links' kernel (docs/method.md, "Links"), from each element's
/// node, area and radiosity (per channel): each of the `count` nodes' area-weighted
/// mean ΔB̄ₖ (zero for a node of no area) with its area, and the patch's mean ΔB̄.
/// Made shots ([`crate::form_factor::Shooter::new_nodes`]) and reused ones
/// ([`Link::shoot`]) both take them from here.
pub(crate) fn node_means(
    count: usize,
    elements: impl IntoIterator<Item = (u8, f64, [f64; 3])>,
) -> (Vec<([f64; 3], f64)>, [f64; 3]) {
    let mut sums = vec![([0.0f64; 3], 0.0f64); count];
    let mut total = [0.0f64; 3];
    let mut area = 0.0;
    for (k, a, radiosity) in elements {
        let (sum, node_area) = &mut sums[k as usize];
        for c in 0..3 {
            sum[c] += radiosity[c] * a;
            total[c] += radiosity[c] * a;
        }
        *node_area += a;
        area += a;
    }
    let means = sums.iter().map(|&(sum, a)| (sum.map(|x| if a > 0.0 { x / a } else { 0.0 }), a)).collect();
    (means, total.map(|x| x / area))
}

/// One patch's links to the receivers its shot reached.
#[derive(Debug)]
pub(crate) struct Link {
    /// The receivers and their factors, run by run in receiver order, each run made
    /// by the worker that read it ([`LinkReading::read_pieces`]).
    runs: Vec<LinkRun>,
    nodes: usize,
    /// Each element of the patch's node, in the patch's element order.
    node_of_element: Vec<u8>,
    /// The shot that last used it.
    last_used: u64,
    /// The power Σ |ΔBᵢ| Aᵢ of the shot that made it, and what the shots through it
    /// have carried since.
    power: f64,
    carried: f64,
    /// The bytes every rank's links of the patch hold: what the budget counts.
    bytes: usize,
}

/// A run of receivers' links: the receivers, ascending, and per receiver V·F of the
/// whole patch and V·Fₖ of each of the link's nodes.
#[derive(Debug, Default)]
struct LinkRun {
    receivers: Vec<u32>,
    factors: Vec<f32>,
}

/// Receivers per task of a reused shot, about (tasks take whole runs).
const REUSE_CHUNK: usize = 4096;

/// How a shot just made reads back as links: whether its shooter sent each receiver
/// radiosities of its own (`sent`) or the uniform `shot`, and how many nodes it has.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LinkReading {
    pub(crate) weighted: bool,
    pub(crate) shot: [f64; 3],
    pub(crate) nodes: usize,
}

/// The links a run of receivers took from one shot ([`LinkRun`]), or `unreadable`
/// where a receiver's visible fraction cannot be read back from its gain; for the
/// [`Link`] to take.
#[derive(Debug, Default)]
pub(crate) struct LinkEntries {
    unreadable: bool,
    kept: LinkRun,
}

/// A stretch of receivers as a shot left them, for [`LinkReading::read_pieces`]:
/// receivers `first..first + receivers.len()`, their unoccluded factors, sent
/// radiosities and factors by node, and the gains the shot gave them, all as long
/// as `receivers`.
pub(crate) struct ShotPiece<'a> {
    pub(crate) first: usize,
    pub(crate) receivers: &'a [Receiver],
    pub(crate) form_factors: &'a [f64],
    pub(crate) sent: &'a [[f64; 3]],
    pub(crate) nodes: &'a [NodeFactors],
    pub(crate) gains: &'a [[f64; 3]],
}

impl LinkReading {
    /// The links of receivers `first..first + receivers.len()` into `entries`
    /// (replacing what it held), from their unoccluded factors `form_factors`, `sent`
    /// and `nodes` and the `gains` the shot gave them: V·F and V·Fₖ, V read back from
    /// the gain. Precondition: the slices are as long as `receivers`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn read(
        &self,
        first: usize,
        receivers: &[Receiver],
        form_factors: &[f64],
        sent: &[[f64; 3]],
        nodes: &[NodeFactors],
        gains: &[[f64; 3]],
        entries: &mut LinkEntries,
    ) {
        let piece = ShotPiece { first, receivers, form_factors, sent, nodes, gains };
        self.read_pieces(receivers.len(), [piece], entries);
    }

    /// [`LinkReading::read`] over consecutive `pieces` of `count` receivers in all,
    /// into one run: the fused region's chunks of 16, read as one run of 256 by the
    /// worker that shoots the run's last chunk.
    pub(crate) fn read_pieces<'a>(
        &self,
        count: usize,
        pieces: impl IntoIterator<Item = ShotPiece<'a>>,
        entries: &mut LinkEntries,
    ) {
        // Room for every receiver, cut to what was kept once read: fresh memory, its
        // pages touched by the worker that reads the run, so that they fault in parallel.
        let (mut ids, mut kept) = (Vec::with_capacity(count), Vec::with_capacity(count * (1 + self.nodes)));
        *entries = LinkEntries::default();
        for piece in pieces {
            let ShotPiece { first, receivers, form_factors, sent, nodes, gains } = piece;
            for (k, (r, &f)) in receivers.iter().zip(form_factors).enumerate() {
                if f <= 0.0 {
                    continue;
                }
                // gain = ρ · sent · V (weighted) or ρ · shot · F · V: V from the channel that carries most.
                let carried = |c: usize| r.reflectance[c] * if self.weighted { sent[k][c] } else { self.shot[c] * f };
                let c = (0..3).max_by(|&a, &b| carried(a).abs().total_cmp(&carried(b).abs())).unwrap_or(0);
                let visible = if carried(c) != 0.0 {
                    gains[k][c] / carried(c)
                } else if r.reflectance.iter().all(|&x| x == 0.0) {
                    // It reflects nothing: whatever it sees, it gains nothing.
                    continue;
                } else {
                    entries.unreadable = true;
                    return;
                };
                if visible == 0.0 {
                    continue;
                }
                ids.push((first + k) as u32);
                kept.push((visible * f) as f32);
                kept.extend(nodes[k][..self.nodes].iter().map(|&x| (visible * x as f64) as f32));
            }
        }
        ids.shrink_to_fit();
        kept.shrink_to_fit();
        entries.kept = LinkRun { receivers: ids, factors: kept };
    }
}

/// [`LinkReading::read`] in runs of `run` receivers, in parallel, into `entries`:
/// one per run in receiver order, those of runs not `owned` (by number) left empty.
/// `factors` are the shot's unoccluded factors, sent radiosities and factors by node
/// ([`crate::shoot::ShotFactors`]'s).
pub(crate) fn read_links(
    reading: &LinkReading,
    receivers: &[Receiver],
    (form_factors, sent, nodes): (&[f64], &[[f64; 3]], &[NodeFactors]),
    gains: &[[f64; 3]],
    (run, owned): (usize, &(dyn Fn(usize) -> bool + Sync)),
    entries: &mut Vec<LinkEntries>,
) {
    entries.resize_with(receivers.len().div_ceil(run), LinkEntries::default);
    entries.par_iter_mut().enumerate().for_each(|(j, out)| {
        let range = j * run..((j + 1) * run).min(receivers.len());
        if !owned(j) {
            *out = LinkEntries::default();
            return;
        }
        let (f, s, k) = (&form_factors[range.clone()], &sent[range.clone()], &nodes[range.clone()]);
        reading.read(range.start, &receivers[range.clone()], f, s, k, &gains[range], out);
    });
}

impl Link {
    /// The links of a shot just made, from its receivers' `entries` in receiver
    /// order ([`LinkReading::read`], this rank's receivers), each element's node
    /// (`node_of_element`, of `nodes` nodes) and the shot's `power`. `None`, on every
    /// rank, where some receiver's visible fraction cannot be read back from its gain
    /// (it reflects light the shot did not carry): the patch makes its next shot.
    pub(crate) fn from_entries(
        entries: &mut [LinkEntries],
        ranks: &dyn Ranks,
        (node_of_element, nodes): (Vec<u8>, usize),
        power: f64,
    ) -> Option<Link> {
        let unreadable = entries.iter().any(|e| e.unreadable);
        let count: usize = if unreadable { 0 } else { entries.iter().map(|e| e.kept.receivers.len()).sum() };
        // Every rank decides alike, and counts every rank's links against the budget.
        let [unreadable, all] = ranks.all_sum_u64(&[u64::from(unreadable), count as u64])[..] else {
            unreachable!("two sums")
        };
        if unreadable > 0 {
            return None;
        }
        let runs =
            entries.iter_mut().map(|e| std::mem::take(&mut e.kept)).filter(|r| !r.receivers.is_empty()).collect();
        let bytes = all as usize * (4 + 4 * (1 + nodes)) + node_of_element.len();
        Some(Link { runs, nodes, node_of_element, last_used: 0, power, carried: 0.0, bytes })
    }

    /// The patch's shot of what its elements hold, `unshot` (per element of the mesh),
    /// through its links: each receiver's gain written into `receipts.gains` (zero
    /// where it has no link) and added to its radiosity. The patch's elements are
    /// `elements`. Each rank takes its own receivers (`dealt`) and then every rank
    /// the others', as [`crate::dealt::shoot_dealt`] does.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn shoot(
        &self,
        mesh: &Mesh,
        elements: &[u32],
        unshot: &[[f64; 3]],
        receivers: &[Receiver],
        dealt: &Dealt,
        ranks: &dyn Ranks,
        receipts: &mut Receipts,
        accumulation: Accumulation,
    ) {
        let held = elements.iter().zip(&self.node_of_element);
        let (by_node, mean) =
            node_means(self.nodes, held.map(|(&e, &k)| (k, mesh.elements[e as usize].area, unshot[e as usize])));
        // What each node adds to the mean: ΔB̄ₖ − ΔB̄.
        let mut excess = [[0.0f64; 3]; MAX_NODES];
        for (x, (node_mean, a)) in excess.iter_mut().zip(&by_node) {
            if *a > 0.0 {
                *x = [0, 1, 2].map(|c| node_mean[c] - mean[c]);
            }
        }
        let stride = 1 + self.nodes;
        let linked: usize = self.runs.iter().map(|run| run.receivers.len()).sum();
        let runs_per_task = (REUSE_CHUNK * self.runs.len()).div_ceil(linked.max(1));
        let received: Vec<[f64; 3]> = self
            .runs
            .par_iter()
            .with_min_len(runs_per_task)
            .flat_map_iter(|run| {
                run.receivers.iter().zip(run.factors.chunks(stride)).map(|(&i, f)| {
                    let mut sent = mean.map(|m| m * f[0] as f64);
                    for (x, &g) in excess.iter().zip(&f[1..]) {
                        for c in 0..3 {
                            sent[c] += x[c] * g as f64;
                        }
                    }
                    let rho = receivers[i as usize].reflectance;
                    [0, 1, 2].map(|c| rho[c] * sent[c])
                })
            })
            .collect();
        receipts.gains.par_iter_mut().for_each(|g| *g = [0.0; 3]);
        let ids = self.runs.iter().flat_map(|run| &run.receivers);
        for (&i, gain) in ids.zip(received) {
            let i = i as usize;
            receipts.gains[i] = gain;
            let b = &mut receipts.radiosity[i];
            for c in 0..3 {
                b[c] = accumulation.store(b[c] + gain[c]);
            }
        }
        if ranks.size() > 1 {
            crate::dealt::exchange_gains(dealt, ranks, receipts, accumulation);
        }
    }
}

/// The links of one run of the loop, within a memory budget.
#[derive(Debug)]
pub(crate) struct Links {
    by_patch: HashMap<usize, Link>,
    bytes: usize,
    budget: usize,
    /// `[solver] link_reuse`.
    reuse: f64,
    pub(crate) counts: LinkCounts,
}

impl Links {
    /// No links yet, to hold at most `budget_mib` MiB and be reused up to `reuse`
    /// times their making shot's power (`[solver] link_reuse`).
    pub(crate) fn new(budget_mib: u32, reuse: f64) -> Links {
        let budget = budget_mib as usize * (1 << 20);
        Links { by_patch: HashMap::new(), bytes: 0, budget, reuse, counts: LinkCounts::default() }
    }

    /// Patch `patch`'s links for shot `shot`, of power `power`, if kept and if the
    /// shots through them, this one included, carry no more than `[solver]
    /// link_reuse` times the power of the shot that made them (the visibility a link
    /// keeps was estimated once, for a shot of that power).
    pub(crate) fn take(&mut self, patch: usize, shot: u64, power: f64) -> Option<&Link> {
        let link = self.by_patch.get_mut(&patch)?;
        if link.carried + power > self.reuse * link.power {
            return None;
        }
        link.carried += power;
        link.last_used = shot;
        self.counts.reused += 1;
        Some(link)
    }

    /// Keeps `link` for patch `patch`, made by shot `shot`, dropping the least
    /// recently used links until it fits (none, if it alone does not).
    pub(crate) fn keep(&mut self, patch: usize, mut link: Link, shot: u64) {
        if let Some(old) = self.by_patch.remove(&patch) {
            self.bytes -= old.bytes;
        }
        let bytes = link.bytes;
        if bytes > self.budget {
            return;
        }
        while self.bytes + bytes > self.budget {
            // Every link was last used by a shot of its own: the oldest is one patch's.
            let Some((&oldest, _)) = self.by_patch.iter().min_by_key(|(_, l)| l.last_used) else { break };
            if let Some(old) = self.by_patch.remove(&oldest) {
                self.bytes -= old.bytes;
                self.counts.dropped += 1;
            }
        }
        link.last_used = shot;
        self.bytes += bytes;
        self.by_patch.insert(patch, link);
        self.counts.made += 1;
        self.counts.peak_bytes = self.counts.peak_bytes.max(self.bytes as u64);
    }
}

#[cfg(test)]
mod tests {
    use espelho_cluster::Single;
    use espelho_raycast::offset::SurfacePoint;
    use glam::DVec3;

    use super::*;

    /// `n` receivers, every seventh black; factors, sent radiosities, node factors and
    /// gains made up from each one's index, a fifth of them unlit (factor zero) and a
    /// ninth in shadow (gain zero).
    #[allow(clippy::type_complexity)]
    fn shot(n: usize) -> (Vec<Receiver>, Vec<f64>, Vec<[f64; 3]>, Vec<NodeFactors>, Vec<[f64; 3]>) {
        let point = SurfacePoint { position: DVec3::ZERO, normal: DVec3::Z, scale: 1.0 };
        let receivers: Vec<Receiver> = (0..n)
            .map(|i| Receiver {
                vertex: i as u32,
                point,
                origin: point.endpoint(),
                area: 1.0,
                reflectance: if i % 7 == 3 { [0.0; 3] } else { [0.2, 0.5, 0.8] },
                emission: [0.0; 3],
                planar_surface: 0,
            })
            .collect();
        let factor = |i: usize| if i % 5 == 1 { 0.0 } else { 1e-3 * (1 + i % 13) as f64 };
        let form_factors: Vec<f64> = (0..n).map(factor).collect();
        let sent: Vec<[f64; 3]> = (0..n).map(|i| [1.0, 2.0, 3.0].map(|s| s * factor(i))).collect();
        let nodes: Vec<NodeFactors> =
            (0..n).map(|i| std::array::from_fn(|k| (factor(i) * (k + 1) as f64 / 136.0) as f32)).collect();
        let gains: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let visible = if i % 9 == 4 { 0.0 } else { 0.25 + 0.5 * (i % 4) as f64 / 3.0 };
                [0, 1, 2].map(|c| receivers[i].reflectance[c] * sent[i][c] * visible)
            })
            .collect();
        (receivers, form_factors, sent, nodes, gains)
    }

    /// What a link holds, flattened: its receivers and their factors in order.
    fn flat(link: &Link) -> (Vec<u32>, Vec<f32>) {
        let ids = link.runs.iter().flat_map(|r| r.receivers.iter().copied()).collect();
        let factors = link.runs.iter().flat_map(|r| r.factors.iter().copied()).collect();
        (ids, factors)
    }

    /// Reading chunk by chunk of 16, in runs of 256 after the shot, and in runs of
    /// 256 pieced from chunks of 16 (the fused region's) make the same link; it holds each lit,
    /// unshadowed, reflecting receiver once, in order, with V·F read back from its gain.
    #[test]
    fn chunks_and_runs_read_the_same_link() {
        let n = 1000;
        let (receivers, form_factors, sent, nodes, gains) = shot(n);
        let reading = LinkReading { weighted: true, shot: [0.0; 3], nodes: 5 };
        let mut chunks: Vec<LinkEntries> = (0..n.div_ceil(16)).map(|_| LinkEntries::default()).collect();
        for (j, entries) in chunks.iter_mut().enumerate() {
            let r = j * 16..((j + 1) * 16).min(n);
            let (f, s, k, g) = (&form_factors[r.clone()], &sent[r.clone()], &nodes[r.clone()], &gains[r.clone()]);
            reading.read(r.start, &receivers[r.clone()], f, s, k, g, entries);
        }
        let mut runs = Vec::new();
        read_links(&reading, &receivers, (&form_factors, &sent, &nodes), &gains, (256, &|_| true), &mut runs);
        // The fused region's way: chunks of 16 read as pieces of runs of 256.
        let mut pieced: Vec<LinkEntries> = (0..n.div_ceil(256)).map(|_| LinkEntries::default()).collect();
        for (run, entries) in pieced.iter_mut().enumerate() {
            let pieces = (run * 16..((run + 1) * 16).min(n.div_ceil(16))).map(|j| {
                let r = j * 16..((j + 1) * 16).min(n);
                ShotPiece {
                    first: r.start,
                    receivers: &receivers[r.clone()],
                    form_factors: &form_factors[r.clone()],
                    sent: &sent[r.clone()],
                    nodes: &nodes[r.clone()],
                    gains: &gains[r],
                }
            });
            reading.read_pieces(256.min(n - run * 256), pieces, entries);
        }
        let nodes_of = || (vec![0u8; 4], 5);
        let by_chunks = Link::from_entries(&mut chunks, &Single, nodes_of(), 1.0).expect("readable");
        let by_runs = Link::from_entries(&mut runs, &Single, nodes_of(), 1.0).expect("readable");
        let by_pieces = Link::from_entries(&mut pieced, &Single, nodes_of(), 1.0).expect("readable");
        assert_eq!(flat(&by_chunks), flat(&by_runs));
        assert_eq!(flat(&by_pieces), flat(&by_runs));
        assert_eq!(by_pieces.runs.len(), by_runs.runs.len(), "a run of links per 256 receivers");
        assert_eq!(by_chunks.bytes, by_runs.bytes);
        let kept: Vec<u32> = (0..n as u32).filter(|&i| i % 5 != 1 && i % 9 != 4 && i % 7 != 3).collect();
        let (ids, factors) = flat(&by_runs);
        assert_eq!(ids, kept);
        assert_eq!(by_runs.bytes, kept.len() * (4 + 4 * 6) + 4);
        for (k, &i) in ids.iter().enumerate() {
            let i = i as usize;
            let visible = 0.25 + 0.5 * (i % 4) as f64 / 3.0;
            assert!((factors[6 * k] as f64 - visible * form_factors[i]).abs() < 1e-6 * form_factors[i], "{i}");
        }
    }

    /// A receiver that reflects but took nothing the shot carried cannot be read back:
    /// no link, whichever way it was read.
    #[test]
    fn an_unreadable_receiver_leaves_no_link() {
        let (receivers, form_factors, mut sent, nodes, gains) = shot(300);
        sent[200] = [0.0; 3];
        let reading = LinkReading { weighted: true, shot: [0.0; 3], nodes: 5 };
        let mut runs = Vec::new();
        read_links(&reading, &receivers, (&form_factors, &sent, &nodes), &gains, (256, &|_| true), &mut runs);
        assert!(Link::from_entries(&mut runs, &Single, (vec![0u8; 4], 5), 1.0).is_none());
    }
}
