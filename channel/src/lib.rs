//! The replay's radio channel as a ray tracer over planar faces: line of sight, specular reflections to
//! order N (ground included), UTD edge diffraction, polarisation carried as field vectors, vegetation as lossy volumes.
//!
//! It knows nothing of the planner: the caller turns its buildings into a [`Scene`], so the replay does
//! not grade the planner with the planner's own model (SPEC section 7).

mod bvh;
mod cull;
pub mod error;
pub mod material;
pub mod scene;
pub mod tracer;
pub mod utd;
pub mod vec3;
pub mod vegetation;

pub use error::{Error, Result};
pub use material::{
    fresnel_coefficient, fresnel_coefficient_complex, ItuMaterial, Polarisation,
    DEFAULT_GROUND_MATERIAL,
};
pub use scene::{Edge, Face, Ground, Scene, SceneMaterial};
pub use tracer::{
    excess_length_m, DiffractionCoefficients, PathKind, Polarimetry, RayOptions, RayPath,
    RayTracer, TxPolarisation, GROUND_ID, MAX_ORDER, SPEED_OF_LIGHT_M_S,
};
pub use vegetation::{weissberger_loss_db, Foliage, Vegetation};
