//! # shapecorr
//!
//! Non-rigid shape correspondence in the framework of Dubrovina & Kimmel: the Laplace-Beltrami
//! operator and its spectrum, geodesic distances, pointwise descriptors and matching.
//!
//! Conventions shared by every module:
//! - Vertex and face indices are **0-based** in memory; 1-based indices exist only at file
//!   boundaries (`.vts`, OBJ).
//! - Lengths are in the mesh's own unit; areas in its square; Laplacian eigenvalues in
//!   1/length^2 (see [`laplacian`] for the sign and form of the operator).
//! - Dense `n x k` arrays are column-major `faer::Mat<f64>`; rows are vertices.

pub mod correspond;
pub mod dense;
pub mod descriptors;
pub mod error;
pub mod eval;
pub mod geodesic;
pub mod heat;
pub mod intrinsic;
pub mod io;
pub mod laplacian;
pub mod matching;
pub mod mesh;
pub mod render;
pub mod sampling;
pub mod shapes;
pub mod spectral;
pub mod util;

pub use error::{Error, Result};
pub use mesh::{Mesh, MeshStats};
