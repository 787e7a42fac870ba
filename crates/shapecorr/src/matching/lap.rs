//! Linear assignment (Hungarian method with potentials, O(n^2 m)), rectangular `n <= m`.

/// Minimum-cost assignment of each of the `n` rows to a distinct column of the `n x m` cost
/// matrix (`cost[i * m + j]`, `n <= m`, finite entries). Returns `col[i]` for every row.
pub fn assign(cost: &[f64], n: usize, m: usize) -> Vec<usize> {
    assert!(n <= m && cost.len() == n * m, "assignment needs n <= m and an n x m matrix");
    if n == 0 {
        return Vec::new();
    }
    // 1-based potentials u (rows), v (columns); p[j] = row matched to column j (0 = none).
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![inf; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            col[p[j] - 1] = j - 1;
        }
    }
    col
}

/// Cost of an assignment.
pub fn assignment_cost(cost: &[f64], m: usize, col: &[usize]) -> f64 {
    col.iter().enumerate().map(|(i, &j)| cost[i * m + j]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(cost: &[f64], n: usize, m: usize) -> f64 {
        fn rec(cost: &[f64], n: usize, m: usize, i: usize, used: &mut Vec<bool>) -> f64 {
            if i == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..m {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[i * m + j] + rec(cost, n, m, i + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        rec(cost, n, m, 0, &mut vec![false; m])
    }

    #[test]
    fn matches_brute_force_and_is_injective() {
        let mut rng = crate::util::Rng::new(5);
        for &(n, m) in &[(1, 1), (3, 3), (4, 6), (6, 6), (5, 8)] {
            for _ in 0..20 {
                let c: Vec<f64> = (0..n * m).map(|_| rng.uniform()).collect();
                let a = assign(&c, n, m);
                let mut s = a.clone();
                s.sort();
                s.dedup();
                assert_eq!(s.len(), n);
                assert!((assignment_cost(&c, m, &a) - brute(&c, n, m)).abs() < 1e-12);
            }
        }
    }
}
