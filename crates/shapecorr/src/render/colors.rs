//! Colour fields on meshes and their transfer through maps.

use crate::dense::VertexMap;
use crate::mesh::{sub, Mesh};
use crate::geodesic::Item;
use std::collections::BinaryHeap;

/// A smooth colour field from the coordinates: each axis of the bounding box scaled to
/// 40..255 in red, green and blue.
pub fn coordinate_colors(mesh: &Mesh) -> Vec<[u8; 3]> {
    let Some((lo, hi)) = mesh.bounding_box() else { return Vec::new() };
    mesh.positions.iter().map(|p| [0, 1, 2].map(|c| (40.0 + 215.0 * (p[c] - lo[c]) / (hi[c] - lo[c]).max(1e-300)).round() as u8)).collect()
}

/// `count` distinct, well-separated colours (golden-ratio hues, bright).
pub fn palette(count: usize) -> Vec<[u8; 3]> {
    (0..count)
        .map(|i| {
            let h = (i as f64 * 0.618_033_988_75).fract() * 6.0;
            let (s, v) = (0.75, if i % 2 == 0 { 0.95 } else { 0.75 });
            let f = h.fract();
            let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
            let (r, g, b) = match h as usize {
                0 => (v, t, p),
                1 => (q, v, p),
                2 => (p, v, t),
                3 => (p, q, v),
                4 => (t, p, v),
                _ => (v, p, q),
            };
            [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
        })
        .collect()
}

/// For every vertex, the index (into `seeds`) of the nearest seed along mesh edges
/// (Dijkstra with Euclidean edge lengths: the Voronoi cells of the seeds); `usize::MAX` where no
/// seed is reachable.
pub fn voronoi_labels(mesh: &Mesh, seeds: &[usize]) -> Vec<usize> {
    let n = mesh.num_vertices();
    let mut nb = vec![Vec::new(); n];
    for t in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            nb[a].push(b);
            nb[b].push(a);
        }
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut label = vec![usize::MAX; n];
    let mut heap = BinaryHeap::new();
    for (i, &s) in seeds.iter().enumerate() {
        if s < n && dist[s] > 0.0 {
            dist[s] = 0.0;
            label[s] = i;
            heap.push(Item(0.0, s));
        }
    }
    while let Some(Item(d, u)) = heap.pop() {
        if d > dist[u] {
            continue;
        }
        for &v in &nb[u] {
            let e = sub(mesh.positions[u], mesh.positions[v]);
            let nd = d + (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            if nd < dist[v] {
                dist[v] = nd;
                label[v] = label[u];
                heap.push(Item(nd, v));
            }
        }
    }
    label
}

/// Colours on B carried from colours on A through `map` (A to B): each vertex of B takes the
/// mean colour of the vertices of A mapped onto it; vertices of B that nothing maps onto take
/// the colour of the nearest vertex that something does (along edges). Grey where nothing is
/// reachable.
pub fn transfer_colors(map: &VertexMap, colors_a: &[[u8; 3]], b: &Mesh) -> Vec<[u8; 3]> {
    let nb = b.num_vertices();
    let mut sum = vec![[0.0f64; 3]; nb];
    let mut cnt = vec![0usize; nb];
    for (i, &j) in map.images.iter().enumerate() {
        if j < nb && i < colors_a.len() {
            for c in 0..3 {
                sum[j][c] += colors_a[i][c] as f64;
            }
            cnt[j] += 1;
        }
    }
    let hit: Vec<usize> = (0..nb).filter(|&j| cnt[j] > 0).collect();
    let own: Vec<[u8; 3]> = hit.iter().map(|&j| [0, 1, 2].map(|c| (sum[j][c] / cnt[j] as f64).round() as u8)).collect();
    let labels = voronoi_labels(b, &hit);
    labels.iter().map(|&l| if l == usize::MAX { [128, 128, 128] } else { own[l] }).collect()
}
