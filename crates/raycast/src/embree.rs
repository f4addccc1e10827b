//! The Embree 3 backend (Debian's 3.13.5 through the `embree3` crate). Private:
//! nothing outside this crate sees an Embree type.

use embree3::{BufferUsage, Device, Format, GeometryKind, IntersectContext, RayHit, Scene, SceneFlags};
use espelho_scene::Mesh;

use crate::caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};
use crate::BuildError;

/// Embree scene over the mesh's elements: one triangle geometry, `primID` = element index.
pub(crate) struct EmbreeCaster {
    scene: Scene<'static>,
}

impl std::fmt::Debug for EmbreeCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmbreeCaster").finish_non_exhaustive()
    }
}

impl EmbreeCaster {
    /// Builds a robust Embree scene over every element of the mesh.
    ///
    /// Precondition: the mesh has at least one element.
    pub(crate) fn new(mesh: &Mesh) -> Result<EmbreeCaster, BuildError> {
        let err = |step: &'static str, e: embree3::Error| BuildError::Embree { step, detail: format!("{e:?}") };
        let device = Device::new().map_err(|e| err("creating the device", e))?;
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
        Ok(EmbreeCaster { scene })
    }
}

/// Converts a ray to Embree's layout.
fn to_embree(ray: &Ray) -> embree3::Ray {
    embree3::Ray::segment(ray.origin.to_array(), ray.direction.to_array(), ray.t_min, ray.t_max)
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

/// A batch staged in Embree's layout: the bare loop over it is [`occlude_all`] or
/// [`intersect_all`] and nothing else.
enum Staged<'a> {
    /// The rays and a slot for each answer.
    Occluded(&'a Scene<'static>, Vec<embree3::Ray>, Vec<bool>),
    ClosestHit(&'a Scene<'static>, Coherence, Vec<RayHit>),
}

impl StagedBatch for Staged<'_> {
    fn trace(&mut self) -> usize {
        match self {
            Staged::Occluded(scene, rays, answers) => {
                occlude_all(scene, rays, answers);
                answers.iter().filter(|&&a| a).count()
            }
            Staged::ClosestHit(scene, coherence, rays) => {
                intersect_all(scene, *coherence, rays);
                rays.iter().filter(|r| r.hit.is_valid()).count()
            }
        }
    }
}

impl RayCaster for EmbreeCaster {
    fn name(&self) -> &'static str {
        "embree"
    }

    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        // As in `occluded`: stage the batch in Embree's layout, then the bare loop.
        HIT_BUFFER.with_borrow_mut(|buffer| {
            buffer.clear();
            buffer.extend(rays.iter().map(|r| RayHit::from_ray(to_embree(r))));
            intersect_all(&self.scene, coherence, buffer);
            for (rayhit, hit) in buffer.iter().zip(hits.iter_mut()) {
                *hit = rayhit.hit.is_valid().then_some(Hit {
                    t: rayhit.ray.tfar,
                    element: rayhit.hit.primID,
                    u: rayhit.hit.u,
                    v: rayhit.hit.v,
                });
            }
        });
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        // Convert the whole batch first, then run the loop of the bare baseline
        // (`occlude_all`): interleaving conversion with traversal measured 30% slower.
        BUFFER.with_borrow_mut(|buffer| {
            buffer.clear();
            buffer.extend(rays.iter().map(to_embree));
            occlude_all(&self.scene, buffer, occluded);
        });
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        Box::new(match query {
            Query::Occluded => {
                Staged::Occluded(&self.scene, rays.iter().map(to_embree).collect(), vec![false; rays.len()])
            }
            Query::ClosestHit(coherence) => Staged::ClosestHit(
                &self.scene,
                coherence,
                rays.iter().map(|r| RayHit::from_ray(to_embree(r))).collect(),
            ),
        })
    }
}

thread_local! {
    /// Per-thread staging buffer for batches in Embree's layout.
    static BUFFER: std::cell::RefCell<Vec<embree3::Ray>> = const { std::cell::RefCell::new(Vec::new()) };
    static HIT_BUFFER: std::cell::RefCell<Vec<RayHit>> = const { std::cell::RefCell::new(Vec::new()) };
}
