//! Seams of a vertex map: edges of A whose two ends land far apart on B.
//!
//! A map that is right almost everywhere but sends one part to its symmetric twin (a leg onto
//! the other leg, an arm turned about its axis) is continuous inside the part and inside the
//! rest, and torn along the border between them: there, neighbouring vertices of A are sent
//! to the two sides of the body. Geodesic distortion at a few samples and the share of faces
//! that keep their orientation see such a part only weakly (a limb turned half round keeps its
//! orientation); the tear is plain. Maps that are wrong everywhere in one piece (a reflection,
//! a half turn of the whole body) have no seam: orientation and descriptors tell those.
//!
//! The measure: the total length of the edges `(i, j)` of A whose images are more than
//! `stretch` times farther apart (straight-line distance on B, over sqrt(area of B)) than the
//! edge is long (over sqrt(area of A)), in units of sqrt(area of A). A map that follows the
//! surface stretches an edge by a few at most; a vertex matched a few edges off stretches its
//! own edges by up to about ten; a tear stretches them by the width of the body, tens of edge
//! lengths.
//!
//! Map direction: A to B (`images[i]` is the vertex of B matched to vertex `i` of A). Cost
//! `O(F log F)` for the edge list, then `O(E)`.

use crate::mesh::{norm, sub, Mesh};

/// Default stretch above which an edge counts as torn.
pub const SEAM_STRETCH: f64 = 10.0;

/// Total length (units of sqrt(area of A)) of the edges of A that `images` (A to B, one vertex
/// of B per vertex of A, each below B's vertex count) stretches by more than `stretch` (see
/// the module docs). 0 for a mesh of zero area, or when `images` does not have one entry per
/// vertex of A.
pub fn seam_length(a: &Mesh, b: &Mesh, images: &[usize], stretch: f64) -> f64 {
    let (sa, sb) = (a.area().sqrt(), b.area().sqrt());
    if !(sa > 0.0 && sb > 0.0) || images.len() != a.num_vertices() {
        return 0.0;
    }
    let mut total = 0.0;
    for ((i, j), _) in a.edge_face_counts() {
        let la = norm(sub(a.positions[i], a.positions[j])) / sa;
        let lb = norm(sub(b.positions[images[i]], b.positions[images[j]])) / sb;
        if lb > stretch * la {
            total += la;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn identity_has_no_seam_and_a_swap_of_halves_tears_between_them() {
        // A flat grid of 20 x 20 vertices; the map swaps its left and right halves (x -> x +- 10
        // columns): continuous inside each half, torn between columns 9 and 10 (the outer
        // borders are not edges).
        let n = 20;
        let g = shapes::grid(n - 1, n - 1, 1.0, 1.0);
        let id: Vec<usize> = (0..g.num_vertices()).collect();
        assert_eq!(seam_length(&g, &g, &id, SEAM_STRETCH), 0.0);
        let swap: Vec<usize> = (0..g.num_vertices()).map(|v| if v % n < n / 2 { v + n / 2 } else { v - n / 2 }).collect();
        let s = seam_length(&g, &g, &swap, SEAM_STRETCH);
        // Torn: the horizontal edge between columns 9 and 10 of each of the 20 rows (1/19 long)
        // and the 19 diagonals that cross it (sqrt(2)/19 long).
        let expected = (20.0 + 19.0 * 2f64.sqrt()) / 19.0;
        assert!((s - expected).abs() < 1e-9, "seam {s}, expected {expected}");
        // Mild noise (each vertex moved to a neighbour) tears nothing.
        let jitter: Vec<usize> = (0..g.num_vertices()).map(|v| if v % n + 1 < n && v % 3 == 0 { v + 1 } else { v }).collect();
        assert_eq!(seam_length(&g, &g, &jitter, SEAM_STRETCH), 0.0);
    }
}
