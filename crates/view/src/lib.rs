//! The passes that follow eye rays, beside the first pass over the same ray
//! casting: the pinhole camera ([`camera`]), the view pass of the two-pass method
//! ([`view`]) and the unbiased reference path tracer ([`path`]).

pub mod camera;
pub mod direct;
pub mod emitters;
pub mod light_tree;
pub mod path;
pub mod seen;
mod settings;
pub mod solid_angle;
pub mod view;

pub use direct::{DirectLights, DirectMode, LightSelection, LightSummary};
pub use settings::{ImageSettings, RenderMode, RenderSettings, MAX_IMAGE_SIDE};
