//! Errors of model loading and building.

use thiserror::Error;

/// A model could not be loaded: every variant names the file and element.
#[derive(Debug, Error)]
pub enum ModelError {
    #[error("{path}: cannot read URDF: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: malformed URDF: {message}")]
    Malformed { path: String, message: String },
    #[error("{path}: duplicate {what} name `{name}`")]
    Duplicate { path: String, what: &'static str, name: String },
    #[error("{path}: joint `{joint}` names an unknown {role} link `{link}`")]
    UnknownLink { path: String, joint: String, role: &'static str, link: String },
    #[error("{path}: several root links {roots:?}: a URDF tree has exactly one link that is no joint's child")]
    SeveralRoots { path: String, roots: Vec<String> },
    #[error("{path}: kinematic cycle: link `{link}` cannot be reached from a root")]
    Cycle { path: String, link: String },
    #[error("{path}: link `{link}` is the child of two joints, `{first}` and `{second}`")]
    TwoParents { path: String, link: String, first: String, second: String },
    #[error("{path}: link `{link}`: non-positive mass {mass} in <inertial>")]
    NonPositiveMass { path: String, link: String, mass: f64 },
    #[error("{path}: link `{link}`: invalid <inertia> tensor: {detail}")]
    BadInertia { path: String, link: String, detail: String },
    #[error("{path}: joint `{joint}`: {message}")]
    BadJoint { path: String, joint: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}
