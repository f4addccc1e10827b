//! The Embree 3 backend (Debian's 3.13.5 through the `embree3` crate), with each
//! of Embree's ways of taking rays: one at a time (`rtcOccluded1`/`rtcIntersect1`),
//! in packets of 4, 8 or 16 (`rtcOccluded4/8/16`, `rtcIntersect4/8/16`: a batch's
//! consecutive rays, such as one receiver's rays to one shooter, in lanes) and as a
//! stream (`rtcOccluded1M`/`rtcIntersect1M`: the whole batch in one call, which
//! Embree may regroup). Private: nothing outside this crate sees an Embree type.

use embree3::{BufferUsage, Device, Format, GeometryKind, IntersectContext, RayHit, Scene, SceneFlags};
use espelho_scene::Mesh;

use crate::caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};
use crate::BuildError;

/// How the Embree backend hands a batch of rays to Embree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmbreeQuery {
    /// One call per ray (`rtcOccluded1`, `rtcIntersect1`).
    Single,
    /// Consecutive rays in packets of 4 (`rtcOccluded4`, `rtcIntersect4`).
    Packet4,
    /// … of 8 (`rtcOccluded8`, `rtcIntersect8`).
    Packet8,
    /// … of 16 (`rtcOccluded16`, `rtcIntersect16`).
    Packet16,
    /// The whole batch in one call (`rtcOccluded1M`, `rtcIntersect1M`).
    Stream,
}

/// Embree scene over the mesh's elements: one triangle geometry, `primID` = element index.
pub(crate) struct EmbreeCaster {
    scene: Scene<'static>,
    query: EmbreeQuery,
    /// Bytes Embree has allocated on this caster's device, net (its memory
    /// monitor's count: the BVH, the geometry's buffers and the device's own).
    allocated: std::sync::Arc<std::sync::atomic::AtomicI64>,
}

impl std::fmt::Debug for EmbreeCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmbreeCaster").field("query", &self.query).finish_non_exhaustive()
    }
}

impl EmbreeCaster {
    /// Builds a robust Embree scene over every element of the mesh.
    ///
    /// Precondition: the mesh has at least one element.
    pub(crate) fn new(mesh: &Mesh, query: EmbreeQuery) -> Result<EmbreeCaster, BuildError> {
        let err = |step: &'static str, e: embree3::Error| BuildError::Embree { step, detail: format!("{e:?}") };
        let device = Device::new().map_err(|e| err("creating the device", e))?;
        let allocated = std::sync::Arc::new(std::sync::atomic::AtomicI64::new(0));
        let count = allocated.clone();
        device.set_memory_monitor_function(move |bytes, _post| {
            count.fetch_add(bytes as i64, std::sync::atomic::Ordering::Relaxed);
            true
        });
        let mut geometry =
            device.create_geometry(GeometryKind::TRIANGLE).map_err(|e| err("creating the triangle geometry", e))?;
        // Stride 16 (a padding float per vertex): Embree reads vertices with 16-byte loads.
        geometry
            .set_new_buffer::<[f32; 4]>(BufferUsage::VERTEX, 0, Format::FLOAT3, 16, mesh.positions.len())
            .map_err(|e| err("allocating the vertex buffer", e))?
            .copy_from_slice(
                &mesh.positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect::<Vec<_>>(),
            );
        geometry
            .set_new_buffer::<[u32; 3]>(BufferUsage::INDEX, 0, Format::UINT3, 12, mesh.elements.len())
            .map_err(|e| err("allocating the index buffer", e))?
            .copy_from_slice(&mesh.elements.iter().map(|e| e.vertices).collect::<Vec<_>>());
        let geometry = geometry.commit();
        let mut scene = device.create_scene().map_err(|e| err("creating the scene", e))?;
        // Robust traversal: rays through shared edges and vertices (centre-to-centre,
        // vertex-to-sample) must not slip between neighbouring triangles.
        scene.set_flags(SceneFlags::ROBUST);
        scene.attach_geometry(&geometry);
        scene.commit();
        Ok(EmbreeCaster { scene, query, allocated })
    }
}

/// Converts a ray to Embree's layout.
fn to_embree(ray: &Ray) -> embree3::Ray {
    embree3::Ray::segment(ray.origin.to_array(), ray.direction.to_array(), ray.t_min, ray.t_max)
}

/// A hit as Embree reports it, if there was one.
fn hit_of(t: f32, element: u32, geometry: u32, u: f32, v: f32) -> Option<Hit> {
    (geometry != embree3::INVALID_ID).then_some(Hit { t, element, u, v })
}

fn context(coherence: Coherence) -> IntersectContext {
    match coherence {
        Coherence::Coherent => IntersectContext::coherent(),
        Coherence::Incoherent => IntersectContext::incoherent(),
    }
}

/// `rtcIntersect1` over every ray of a staged batch: the one loop that both the
/// renderer's batches and the bare baseline run (never inlined, so that the two run
/// the very same machine code and their ratio measures only the renderer's own work).
#[inline(never)]
fn intersect_all(scene: &Scene<'static>, coherence: Coherence, rays: &mut [RayHit]) {
    let mut context = context(coherence);
    for ray in rays.iter_mut() {
        scene.intersect(&mut context, ray);
    }
}

/// `rtcOccluded1` over every ray of a staged batch, each answer into `occluded`
/// (as long as `rays`): the one loop of the renderer and the bare baseline alike.
#[inline(never)]
fn occlude_all(scene: &Scene<'static>, rays: &mut [embree3::Ray], occluded: &mut [bool]) {
    let mut context = context(Coherence::Incoherent);
    for (ray, answer) in rays.iter_mut().zip(occluded.iter_mut()) {
        *answer = scene.occluded(&mut context, ray);
    }
}

/// `rtcOccluded1M` over a staged batch: the stream form of [`occlude_all`]. An
/// occluded ray comes back with `tfar` = −∞.
#[inline(never)]
fn occlude_stream(scene: &Scene<'static>, rays: &mut Vec<embree3::Ray>, occluded: &mut [bool]) {
    scene.occluded_stream_aos(&mut context(Coherence::Incoherent), rays);
    for (ray, answer) in rays.iter().zip(occluded.iter_mut()) {
        *answer = ray.tfar == f32::NEG_INFINITY;
    }
}

/// `rtcIntersect1M` over a staged batch: the stream form of [`intersect_all`].
#[inline(never)]
fn intersect_stream(scene: &Scene<'static>, coherence: Coherence, rays: &mut Vec<RayHit>) {
    scene.intersect_stream_aos(&mut context(coherence), rays);
}

/// The packet forms, one module per width: a batch's consecutive rays packed in
/// Embree's SoA layout, the last packet's empty lanes masked off.
macro_rules! packet_width {
    ($module:ident, $n:literal, $ray:ident, $rayhit:ident, $hit:ident, $occluded:ident, $intersect:ident) => {
        mod $module {
            use embree3::{$hit, $ray, $rayhit, Scene, ValidMask, ValidMaskN};

            use super::{context, hit_of};
            use crate::caster::{Coherence, Hit, Ray, StagedBatch};

            /// Up to N rays in lanes, and which lanes hold one.
            pub(super) struct Packet {
                rays: $ray,
                valid: ValidMaskN<$n>,
            }

            pub(super) fn pack(rays: &[Ray]) -> Packet {
                let mut packet = Packet { rays: $ray::empty(), valid: ValidMaskN::new([ValidMask::Invalid; $n]) };
                for (lane, r) in rays.iter().enumerate() {
                    let p = &mut packet.rays;
                    (p.org_x[lane], p.org_y[lane], p.org_z[lane]) = (r.origin.x, r.origin.y, r.origin.z);
                    (p.dir_x[lane], p.dir_y[lane], p.dir_z[lane]) = (r.direction.x, r.direction.y, r.direction.z);
                    (p.tnear[lane], p.tfar[lane]) = (r.t_min, r.t_max);
                    packet.valid.lanes_mut()[lane] = ValidMask::Valid;
                }
                packet
            }

            /// The packet call over every packet, then each ray's answer (an
            /// occluded ray comes back with `tfar` = −∞).
            #[inline(never)]
            pub(super) fn occlude(scene: &Scene<'static>, packets: &mut [Packet], occluded: &mut [bool]) {
                let mut context = context(Coherence::Incoherent);
                for packet in packets.iter_mut() {
                    scene.$occluded(&mut context, &mut packet.rays, &packet.valid);
                }
                for (packet, answers) in packets.iter().zip(occluded.chunks_mut($n)) {
                    for (lane, answer) in answers.iter_mut().enumerate() {
                        *answer = packet.rays.tfar[lane] == f32::NEG_INFINITY;
                    }
                }
            }

            pub(super) struct HitPacket {
                rayhit: $rayhit,
                valid: ValidMaskN<$n>,
            }

            pub(super) fn pack_hits(rays: &[Ray]) -> HitPacket {
                let Packet { rays, valid } = pack(rays);
                HitPacket { rayhit: $rayhit { ray: rays, hit: $hit::new() }, valid }
            }

            /// The packet call over every packet, then each ray's hit.
            #[inline(never)]
            pub(super) fn intersect(
                scene: &Scene<'static>,
                coherence: Coherence,
                packets: &mut [HitPacket],
                hits: &mut [Option<Hit>],
            ) {
                let mut context = context(coherence);
                for packet in packets.iter_mut() {
                    scene.$intersect(&mut context, &mut packet.rayhit, &packet.valid);
                }
                for (packet, hits) in packets.iter().zip(hits.chunks_mut($n)) {
                    let (r, h) = (&packet.rayhit.ray, &packet.rayhit.hit);
                    for (lane, hit) in hits.iter_mut().enumerate() {
                        *hit = hit_of(r.tfar[lane], h.primID[lane], h.geomID[lane], h.u[lane], h.v[lane]);
                    }
                }
            }

            /// A batch staged in packets, for the bare loop.
            pub(super) enum Staged<'a> {
                Occluded(&'a Scene<'static>, Vec<Packet>, Vec<bool>),
                ClosestHit(&'a Scene<'static>, Coherence, Vec<HitPacket>, Vec<Option<Hit>>),
            }

            impl<'a> Staged<'a> {
                pub(super) fn occluded(scene: &'a Scene<'static>, rays: &[Ray]) -> Staged<'a> {
                    Staged::Occluded(scene, rays.chunks($n).map(pack).collect(), vec![false; rays.len()])
                }

                pub(super) fn closest(scene: &'a Scene<'static>, coherence: Coherence, rays: &[Ray]) -> Staged<'a> {
                    Staged::ClosestHit(scene, coherence, rays.chunks($n).map(pack_hits).collect(), vec![None; rays.len()])
                }
            }

            impl StagedBatch for Staged<'_> {
                fn trace(&mut self) -> usize {
                    match self {
                        Staged::Occluded(scene, packets, answers) => {
                            occlude(scene, packets, answers);
                            answers.iter().filter(|&&a| a).count()
                        }
                        Staged::ClosestHit(scene, coherence, packets, hits) => {
                            intersect(scene, *coherence, packets, hits);
                            hits.iter().filter(|h| h.is_some()).count()
                        }
                    }
                }
            }

            thread_local! {
                /// Per-thread packets for the renderer's batches.
                pub(super) static PACKETS: std::cell::RefCell<Vec<Packet>> = const { std::cell::RefCell::new(Vec::new()) };
                pub(super) static HIT_PACKETS: std::cell::RefCell<Vec<HitPacket>> = const { std::cell::RefCell::new(Vec::new()) };
            }
        }
    };
}

packet_width!(packet4, 4, Ray4, RayHit4, Hit4, occluded4, intersect4);
packet_width!(packet8, 8, Ray8, RayHit8, Hit8, occluded8, intersect8);
packet_width!(packet16, 16, Ray16, RayHit16, Hit16, occluded16, intersect16);

/// Runs `$body` with `$module` bound to the packet module of `$query`'s width;
/// `$other` for the forms without packets.
macro_rules! by_width {
    ($query:expr, |$module:ident| $body:expr, $other:expr) => {
        match $query {
            EmbreeQuery::Packet4 => {
                use packet4 as $module;
                $body
            }
            EmbreeQuery::Packet8 => {
                use packet8 as $module;
                $body
            }
            EmbreeQuery::Packet16 => {
                use packet16 as $module;
                $body
            }
            EmbreeQuery::Single | EmbreeQuery::Stream => $other,
        }
    };
}

/// A batch staged in Embree's layout: the bare loop over it is [`occlude_all`] or
/// [`intersect_all`] and nothing else.
enum Staged<'a> {
    /// The rays and a slot for each answer; `true` for the stream form.
    Occluded(&'a Scene<'static>, Vec<embree3::Ray>, Vec<bool>, bool),
    ClosestHit(&'a Scene<'static>, Coherence, Vec<RayHit>, bool),
}

impl StagedBatch for Staged<'_> {
    fn trace(&mut self) -> usize {
        match self {
            Staged::Occluded(scene, rays, answers, stream) => {
                if *stream {
                    occlude_stream(scene, rays, answers);
                } else {
                    occlude_all(scene, rays, answers);
                }
                answers.iter().filter(|&&a| a).count()
            }
            Staged::ClosestHit(scene, coherence, rays, stream) => {
                if *stream {
                    intersect_stream(scene, *coherence, rays);
                } else {
                    intersect_all(scene, *coherence, rays);
                }
                rays.iter().filter(|r| r.hit.is_valid()).count()
            }
        }
    }
}

impl RayCaster for EmbreeCaster {
    fn name(&self) -> &'static str {
        crate::Backend::Embree(self.query).name()
    }

    fn memory_bytes(&self) -> u64 {
        self.allocated.load(std::sync::atomic::Ordering::Relaxed).max(0) as u64
    }

    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        // As in `occluded`: stage the batch in Embree's layout, then the bare loop.
        by_width!(
            self.query,
            |width| width::HIT_PACKETS.with_borrow_mut(|packets| {
                packets.clear();
                packets.extend(rays.chunks(packets_of(self.query)).map(width::pack_hits));
                width::intersect(&self.scene, coherence, packets, hits);
            }),
            HIT_BUFFER.with_borrow_mut(|buffer| {
                buffer.clear();
                buffer.extend(rays.iter().map(|r| RayHit::from_ray(to_embree(r))));
                if self.query == EmbreeQuery::Stream {
                    intersect_stream(&self.scene, coherence, buffer);
                } else {
                    intersect_all(&self.scene, coherence, buffer);
                }
                for (rayhit, hit) in buffer.iter().zip(hits.iter_mut()) {
                    let (r, h) = (&rayhit.ray, &rayhit.hit);
                    *hit = hit_of(r.tfar, h.primID, h.geomID, h.u, h.v);
                }
            })
        )
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        // Convert the whole batch first, then run the loop of the bare baseline
        // (`occlude_all`): interleaving conversion with traversal measured 30% slower.
        by_width!(
            self.query,
            |width| width::PACKETS.with_borrow_mut(|packets| {
                packets.clear();
                packets.extend(rays.chunks(packets_of(self.query)).map(width::pack));
                width::occlude(&self.scene, packets, occluded);
            }),
            BUFFER.with_borrow_mut(|buffer| {
                buffer.clear();
                buffer.extend(rays.iter().map(to_embree));
                if self.query == EmbreeQuery::Stream {
                    occlude_stream(&self.scene, buffer, occluded);
                } else {
                    occlude_all(&self.scene, buffer, occluded);
                }
            })
        )
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        let scene = &self.scene;
        let stream = self.query == EmbreeQuery::Stream;
        by_width!(
            self.query,
            |width| match query {
                Query::Occluded => Box::new(width::Staged::occluded(scene, rays)),
                Query::ClosestHit(coherence) => Box::new(width::Staged::closest(scene, coherence, rays)),
            },
            Box::new(match query {
                Query::Occluded =>
                    Staged::Occluded(scene, rays.iter().map(to_embree).collect(), vec![false; rays.len()], stream),
                Query::ClosestHit(coherence) => Staged::ClosestHit(
                    scene,
                    coherence,
                    rays.iter().map(|r| RayHit::from_ray(to_embree(r))).collect(),
                    stream,
                ),
            })
        )
    }
}

/// The rays in a packet of `query`'s form.
fn packets_of(query: EmbreeQuery) -> usize {
    match query {
        EmbreeQuery::Packet4 => 4,
        EmbreeQuery::Packet8 => 8,
        EmbreeQuery::Packet16 => 16,
        EmbreeQuery::Single | EmbreeQuery::Stream => 1,
    }
}

thread_local! {
    /// Per-thread staging buffer for batches in Embree's layout.
    static BUFFER: std::cell::RefCell<Vec<embree3::Ray>> = const { std::cell::RefCell::new(Vec::new()) };
    static HIT_BUFFER: std::cell::RefCell<Vec<RayHit>> = const { std::cell::RefCell::new(Vec::new()) };
}
