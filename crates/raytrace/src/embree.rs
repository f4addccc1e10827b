//! The Embree 3 backend (Debian's 3.13.5 through the `embree3` crate).

use embree3::{BufferUsage, Device, Format, GeometryKind, IntersectContext, RayHit, Scene, SceneFlags};
use espelho_scene::Mesh;

use crate::caster::{Coherence, Hit, Ray, RayCaster};

/// Embree scene over the mesh's elements: one triangle geometry, `primID` = element index.
pub struct EmbreeCaster {
    scene: Scene<'static>,
}

impl std::fmt::Debug for EmbreeCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmbreeCaster").finish_non_exhaustive()
    }
}

/// Embree could not build the scene.
#[derive(Debug, thiserror::Error)]
#[error("Embree: {0}")]
pub struct EmbreeError(String);

impl EmbreeCaster {
    /// Builds a robust Embree scene over every element of the mesh.
    ///
    /// Precondition: the mesh has at least one element.
    pub fn new(mesh: &Mesh) -> Result<EmbreeCaster, EmbreeError> {
        let err = |what: &str, e: embree3::Error| EmbreeError(format!("{what}: {e:?}"));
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
pub fn to_embree(ray: &Ray) -> embree3::Ray {
    embree3::Ray::segment(ray.origin.to_array(), ray.direction.to_array(), ray.t_min, ray.t_max)
}

impl EmbreeCaster {
    /// The bare loop the benchmarks compare against: `rtcOccluded1` over rays
    /// already in Embree's layout, nothing else. Returns how many were occluded.
    pub fn bare_occluded(&self, rays: &mut [embree3::Ray]) -> usize {
        let mut context = IntersectContext::incoherent();
        let mut count = 0;
        for ray in rays.iter_mut() {
            count += self.scene.occluded(&mut context, ray) as usize;
        }
        count
    }

    /// The bare loop for closest hits: `rtcIntersect1` over rays already in
    /// Embree's layout. Returns how many hit.
    pub fn bare_intersect(&self, rays: &mut [RayHit], coherence: Coherence) -> usize {
        let mut context = match coherence {
            Coherence::Coherent => IntersectContext::coherent(),
            Coherence::Incoherent => IntersectContext::incoherent(),
        };
        let mut count = 0;
        for ray in rays.iter_mut() {
            self.scene.intersect(&mut context, ray);
            count += ray.hit.is_valid() as usize;
        }
        count
    }
}

impl RayCaster for EmbreeCaster {
    fn name(&self) -> &'static str {
        "embree"
    }

    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        let mut context = match coherence {
            Coherence::Coherent => IntersectContext::coherent(),
            Coherence::Incoherent => IntersectContext::incoherent(),
        };
        // As in `occluded`: stage the batch in Embree's layout, then a bare loop.
        HIT_BUFFER.with_borrow_mut(|buffer| {
            buffer.clear();
            buffer.extend(rays.iter().map(|r| RayHit::from_ray(to_embree(r))));
            for rayhit in buffer.iter_mut() {
                self.scene.intersect(&mut context, rayhit);
            }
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
        // Convert the whole batch first, then run the same loop as `bare_occluded`:
        // interleaving conversion with traversal measured 30% slower.
        BUFFER.with_borrow_mut(|buffer| {
            buffer.clear();
            buffer.extend(rays.iter().map(to_embree));
            let mut context = IntersectContext::incoherent();
            for (ray, answer) in buffer.iter_mut().zip(occluded.iter_mut()) {
                *answer = self.scene.occluded(&mut context, ray);
            }
        });
    }
}

thread_local! {
    /// Per-thread staging buffer for batches in Embree's layout.
    static BUFFER: std::cell::RefCell<Vec<embree3::Ray>> = const { std::cell::RefCell::new(Vec::new()) };
    static HIT_BUFFER: std::cell::RefCell<Vec<RayHit>> = const { std::cell::RefCell::new(Vec::new()) };
}
