//! The pinhole camera.

use espelho_scene::Camera;
use glam::DVec3;

/// A pinhole camera ready to generate rays for an image of a given size.
#[derive(Debug, Clone, Copy)]
pub struct PinholeCamera {
    eye: DVec3,
    forward: DVec3,
    /// Image-plane vectors at unit distance, scaled to half the image's extent.
    right: DVec3,
    up: DVec3,
    /// 2/width and 2/height: image to screen coordinates without a division per ray.
    x_scale: f64,
    y_scale: f64,
}

impl PinholeCamera {
    /// A camera for a `width` × `height` image. Precondition: the camera was validated on load.
    pub fn new(camera: &Camera, width: u32, height: u32) -> PinholeCamera {
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up).normalize();
        let up = right.cross(forward);
        let half_height = (camera.fov_y_degrees.to_radians() / 2.0).tan();
        let half_width = half_height * width as f64 / height as f64;
        PinholeCamera {
            eye: camera.eye,
            forward,
            right: right * half_width,
            up: up * half_height,
            x_scale: 2.0 / width as f64,
            y_scale: 2.0 / height as f64,
        }
    }

    pub fn eye(&self) -> DVec3 {
        self.eye
    }

    /// Unit direction through image point (x, y) in pixels, (0, 0) the top-left corner.
    pub fn direction(&self, x: f64, y: f64) -> DVec3 {
        self.ray_direction(x, y).normalize()
    }

    /// Direction through image point (x, y), not normalised: its component along
    /// the view axis is one. What eye rays use (Embree needs no unit direction).
    #[inline]
    pub fn ray_direction(&self, x: f64, y: f64) -> DVec3 {
        let sx = x * self.x_scale - 1.0;
        let sy = 1.0 - y * self.y_scale;
        self.forward + sx * self.right + sy * self.up
    }
}
