//! The quadratic correspondence problem `dis(p) = b^T p + alpha * p^T Q p`.
//!
//! Points `i = 0..n` of X are matched to points of a set of `ny` points of Y (indices into
//! that set). Each X point `i` has a list of candidate Y points `cand[i]`; a correspondence
//! picks one candidate per X point. With `k = (i, j)`, `l = (m, n)`:
//! `b_k` is the descriptor dissimilarity and `Q_kl = |d_X(x_i, x_m) - d_Y(y_j, y_n)|`, so
//! `dis = sum_i b(i, a_i) + alpha * sum_{i != m} |d_X(i, m) - d_Y(a_i, a_m)|` (each unordered
//! pair counted twice, as in `p^T Q p`). Distances are expected scaled by `sqrt(area)`.

/// Which correspondences are allowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Constraint {
    /// Every X point gets one Y point, and no Y point is used twice (injective; needs at
    /// least as many Y points as X points).
    #[default]
    Bijective,
    /// Every X point gets one Y point; Y points may be shared (a map onto its image, the
    /// seed's surjective variant).
    Surjective,
}

/// An instance. `dx` is `n x n` row-major, `dy` is `ny x ny` row-major; `b[i][s]` is the cost
/// of matching X point `i` to its candidate `cand[i][s]`.
#[derive(Clone, Debug)]
pub struct Qap {
    pub n: usize,
    pub ny: usize,
    pub dx: Vec<f64>,
    pub dy: Vec<f64>,
    pub cand: Vec<Vec<usize>>,
    pub b: Vec<Vec<f64>>,
    pub alpha: f64,
    pub constraint: Constraint,
}

impl Qap {
    /// Pair term `|d_X(i, m) - d_Y(y, z)|`.
    #[inline]
    pub fn q(&self, i: usize, m: usize, y: usize, z: usize) -> f64 {
        (self.dx[i * self.n + m] - self.dy[y * self.ny + z]).abs()
    }

    /// Linear cost of matching `i` to Y point `y` (infinite if `y` is not a candidate).
    pub fn linear(&self, i: usize, y: usize) -> f64 {
        self.cand[i].iter().position(|&c| c == y).map_or(f64::INFINITY, |s| self.b[i][s])
    }

    /// `dis` of an assignment (`a[i]` = Y point of X point `i`).
    pub fn objective(&self, a: &[usize]) -> f64 {
        let mut s: f64 = (0..self.n).map(|i| self.linear(i, a[i])).sum();
        let mut pairs = 0.0;
        for i in 0..self.n {
            for m in 0..self.n {
                if m != i {
                    pairs += self.q(i, m, a[i], a[m]);
                }
            }
        }
        s += self.alpha * pairs;
        s
    }

    /// Whether `a` satisfies the constraint and uses only candidates.
    pub fn feasible(&self, a: &[usize]) -> bool {
        if a.len() != self.n || (0..self.n).any(|i| !self.cand[i].contains(&a[i])) {
            return false;
        }
        if self.constraint == Constraint::Bijective {
            let mut s = a.to_vec();
            s.sort_unstable();
            s.dedup();
            return s.len() == a.len();
        }
        true
    }
}
