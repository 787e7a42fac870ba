//! Intrinsic reflection symmetry of one shape (a bilateral symmetry: left onto right).
//!
//! The self-map is the dense map from the shape to itself with the orientation term reversed
//! (see [`super::DenseOptions::reversing`]): WKS descriptors and Laplacian commutativity are
//! satisfied by the identity and by the symmetry alike, and the reversed orientation term rules
//! the identity out. Then ZoomOut as for any dense map.
//!
//! Direction: `images[i]` is the vertex the symmetry sends vertex `i` to (0-based); for an exact
//! symmetry the map is an involution.

use super::{DenseMap, DenseOptions, DenseShape, DenseSolver};
use crate::error::Result;

/// The reflection symmetry of `s` (options as for a dense map; landmarks and `reversing` are
/// set here).
pub fn reflection_symmetry(s: &DenseShape<'_>, opts: &DenseOptions) -> Result<DenseMap> {
    let o = DenseOptions { reversing: true, landmark_times: Vec::new(), ..opts.clone() };
    DenseSolver::new(s, s, &o)?.dense_map(&[])
}

/// Share of vertices `v` with `images[images[v]] == v`.
pub fn involution_share(images: &[usize]) -> f64 {
    if images.is_empty() {
        return 0.0;
    }
    images.iter().enumerate().filter(|&(v, &w)| images.get(w) == Some(&v)).count() as f64 / images.len() as f64
}
