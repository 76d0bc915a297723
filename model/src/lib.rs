//! exo-model: the rigid-body model shared by the optimizer and the runtime.
//!
//! Pinocchio-style: an immutable [`Model`] (built from a URDF by
//! [`load_urdf`]) and a reusable [`Data`] workspace, one algorithm per
//! module named after it. Every algorithm is generic over [`Scalar`], so
//! dual numbers flow through it for exact derivatives.
//!
//! | module | thesis | what |
//! |---|---|---|
//! | [`kinematics`] | (2.3)–(2.5) | forward kinematics of bodies and frames |
//! | [`jacobian`] | (2.10) `J_i` | frame Jacobians and drift |
//! | [`kinematics_hessian`] | (2.5), (2.7) | second derivatives of frame placements, velocities and the CoM, closed form |
//! | [`com`] | (2.7) `c` | CoM, its velocity and Jacobian |
//! | [`centroidal`] | (2.7) `L` | momentum about the CoM, energies |
//! | [`rnea`] | (2.10) | inverse dynamics with external wrenches |
//! | [`crba`] | (2.10) `M` | joint-space inertia matrix |
//! | [`forward_dynamics`] | (2.13) | accelerations from torques and wrenches |
//! | [`aba`] | (2.13) | the same by the Articulated-Body Algorithm |
//! | [`derivatives`] | | exact derivatives of RNEA by dual numbers (the oracle) |
//! | [`rnea_derivatives`] | (2.10) | analytical derivatives of RNEA, one pass |
//! | [`projected_rnea_derivatives`] | (2.10) | `λᵀ ∂τ/∂(q, v, a)` in one pass, no matrices |
//! | [`rnea_velocity_hessian`] | (2.10) | `∂²(λᵀτ)/∂v²`, the Coriolis curvature, closed form |
//! | [`symmetry`] | (2.12e) | left/right mirror map |
//! | [`transmission`] | | actuators' reflected inertia from `<transmission>` |

pub mod aba;
pub mod centroidal;
pub mod com;
pub mod crba;
pub mod data;
pub mod derivatives;
pub mod error;
pub mod feet;
pub mod forward_dynamics;
pub mod jacobian;
pub mod kinematics;
pub mod kinematics_hessian;
pub mod model;
pub mod projected_rnea_derivatives;
pub mod rnea;
pub mod rnea_derivatives;
pub mod rnea_velocity_hessian;
pub mod scalar;
pub mod spatial;
pub mod symmetry;
pub mod transmission;
pub mod urdf;

pub use aba::{Aba, AbaError};
pub use centroidal::{centroidal_momentum, kinetic_energy, potential_energy};
pub use com::{center_of_mass, center_of_mass_velocity, com_jacobian};
pub use crba::crba;
pub use data::Data;
pub use derivatives::RneaDerivatives;
pub use error::ModelError;
pub use forward_dynamics::{DynamicsError, forward_dynamics};
pub use jacobian::{frame_jacobian, frame_jacobian_drift};
pub use kinematics::{
    ReferenceFrame, forward_kinematics, forward_kinematics_acceleration, forward_kinematics_acceleration_of,
    forward_kinematics_of, forward_kinematics_velocity, forward_kinematics_velocity_of, frame_classical_acceleration,
    frame_placement, frame_velocity,
};
pub use kinematics_hessian::{FrameWeights, KinematicsHessian};
pub use model::{Axis, BaseKind, Frame, FrameId, Joint, JointId, JointKind, JointLimits, Model};
pub use projected_rnea_derivatives::ProjectedRneaDerivatives;
pub use rnea::{ExternalWrench, gravity, nonlinear_effects, rnea};
pub use rnea_derivatives::AnalyticalRneaDerivatives;
pub use rnea_velocity_hessian::RneaVelocityHessian;
pub use scalar::Scalar;
pub use symmetry::{DEFAULT_SYMMETRY_TOLERANCE, SymmetryMap};
pub use urdf::{load_urdf, parse_urdf};
pub mod artifact;
pub mod patient;
