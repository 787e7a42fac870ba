//! Matching: the quadratic correspondence problem of Dubrovina & Kimmel, its exact solution at
//! the coarse level by branch and bound, hierarchical refinement with a relaxed solve, and
//! several ranked correspondences for symmetric shapes.

pub mod bnb;
pub mod lap;
pub mod pipeline;
pub mod qap;
pub mod relaxed;

pub use bnb::{branch_and_bound, brute_force, BnbOptions, BnbResult};
pub use pipeline::{match_shapes, MatchCandidate, MatchOptions, MatchResult, MatchShape, Orientation, OrientationTest, Polish, SecondLook};
pub use qap::{Constraint, Qap};
pub use relaxed::{relaxed_refine, RelaxedOptions, RelaxedResult};
