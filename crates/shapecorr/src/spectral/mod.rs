//! Spectral geometry: eigenpairs of the Laplace-Beltrami operator.

pub mod eigensolver;
mod kernels;

pub use eigensolver::{max_relative_residual, smallest_eigenpairs, EigenInfo, EigenMethod, EigenOptions, Eigenpairs};
