//! Geodesic distances on triangle meshes: fast marching (Kimmel & Sethian 1998) and Dijkstra
//! on the edge graph.
//!
//! Conventions: distances are in the mesh's length unit; sources are 0-based vertex indices or
//! points inside faces given by barycentric coordinates; vertices that cannot be reached (other
//! components) or lie beyond the stop radius get `f64::INFINITY`.
//!
//! Fast marching uses the first-order update inside each triangle (a planar wave through the
//! two known corners) when its characteristic comes from inside the triangle, edge updates
//! otherwise. An obtuse corner is split, as in Kimmel & Sethian, by unfolding the triangles
//! beyond its opposite edge into the plane until a vertex is found that divides the obtuse
//! angle into two non-obtuse ones; that virtual edge then serves the update.

use crate::error::{Error, Result};
use crate::mesh::{dot, norm, sub, Mesh};
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

/// A source point: a vertex, or a point inside face `face` with barycentric weights `bary`
/// (on the face's vertices, in face order; non-negative, summing to 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Source {
    Vertex(usize),
    Face { face: usize, bary: [f64; 3] },
}

/// A min-heap entry `(distance, vertex)`, ties broken by vertex index (deterministic).
#[derive(Clone, Copy, PartialEq)]
pub(crate) struct Item(pub(crate) f64, pub(crate) usize);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on distance, ties by vertex index (deterministic).
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// The virtual split of an obtuse corner: vertex `c` at planar distance `len` from the corner,
/// with the cosines of the two angles it makes with the corner's edges to `a` and `b`.
#[derive(Clone, Copy, Debug)]
struct Split {
    c: usize,
    len: f64,
    cos_ac: f64,
    cos_cb: f64,
}

/// Precomputed geometry for repeated fast marching on one mesh (vertex indices are stored as
/// 32 bits: up to 2^32 - 1 vertices).
#[derive(Clone, Debug)]
pub struct FastMarching {
    positions: Vec<[f64; 3]>,
    faces: Vec<[usize; 3]>,
    /// What accepting vertex `u` can change: `incident[incident_start[u]..incident_start[u + 1]]`
    /// holds a copy of every corner of another vertex that uses `u` (as an edge end or as its
    /// split vertex), grouped by that vertex (one cache line each, stored where the march
    /// reads them).
    incident: Vec<IncidentCorner>,
    incident_start: Vec<usize>,
    /// The march's own vertex numbering (breadth-first over the edges, so that vertices the
    /// front reaches one after the other lie near each other in memory): `order[i]` is the
    /// mesh vertex of internal vertex `i`, `rank[v]` the internal vertex of mesh vertex `v`.
    order: Vec<u32>,
    rank: Vec<u32>,
}

/// A breadth-first order of the `n` vertices over the edges of `faces` (each component from
/// its lowest vertex, neighbours in increasing index): returns `(order, rank)` with
/// `order[rank[v]] == v`.
fn breadth_first_order(n: usize, faces: &[[usize; 3]]) -> (Vec<u32>, Vec<u32>) {
    let nb = vertex_neighbors(n, faces);
    let mut rank = vec![u32::MAX; n];
    let mut order = Vec::with_capacity(n);
    for s in 0..n {
        if rank[s] != u32::MAX {
            continue;
        }
        rank[s] = order.len() as u32;
        order.push(s as u32);
        let mut head = order.len() - 1;
        while head < order.len() {
            let u = order[head] as usize;
            head += 1;
            for &w in &nb[u] {
                if rank[w] == u32::MAX {
                    rank[w] = order.len() as u32;
                    order.push(w as u32);
                }
            }
        }
    }
    (order, rank)
}

/// A [`Corner`] of vertex `v` in compact form (`c == u32::MAX`: no split).
#[derive(Clone, Copy, Debug)]
struct IncidentCorner {
    v: u32,
    a: u32,
    b: u32,
    c: u32,
    la: f64,
    lb: f64,
    cos: f64,
    len: f64,
    cos_ac: f64,
    cos_cb: f64,
}

/// A face corner seen from its vertex `v`: the other two vertices, the edge lengths to them,
/// the cosine of the angle, and for an obtuse corner its split (if unfolding found one).
#[derive(Clone, Copy, Debug)]
struct Corner {
    a: usize,
    b: usize,
    la: f64,
    lb: f64,
    cos: f64,
    split: Option<Split>,
}

fn corner_cos(p: &[[f64; 3]], v: usize, a: usize, b: usize) -> f64 {
    let (u, w) = (sub(p[a], p[v]), sub(p[b], p[v]));
    dot(u, w) / (norm(u) * norm(w))
}

fn dist(p: &[[f64; 3]], a: usize, b: usize) -> f64 {
    norm(sub(p[a], p[b]))
}

/// Arrival time at a corner with edges of lengths `a`, `b` (to corners with known times `ta`,
/// `tb`) and angle cosine `cos`: the planar-wave update when its characteristic lies inside the
/// angle, otherwise the better edge update.
fn local_update(a: f64, b: f64, cos: f64, ta: f64, tb: f64) -> f64 {
    let mut best = (ta + a).min(tb + b);
    if ta.is_finite() && tb.is_finite() && cos > -1e-12 {
        // Gram matrix G of the edge vectors, Q = G^-1; solve (d - t e)^T Q (d - t e) = 1.
        let g12 = a * b * cos;
        let det = a * a * b * b - g12 * g12;
        if det > 0.0 {
            let (q11, q12, q22) = (b * b / det, -g12 / det, a * a / det);
            let qe = (q11 + q12, q12 + q22); // Q e
            let ee = qe.0 + qe.1; // e^T Q e
            let ed = qe.0 * ta + qe.1 * tb; // e^T Q d
            let dd = q11 * ta * ta + 2.0 * q12 * ta * tb + q22 * tb * tb;
            let disc = ed * ed - ee * (dd - 1.0);
            if disc >= 0.0 {
                let t = (ed + disc.sqrt()) / ee;
                // Causality: -Q (d - t e) >= 0 (the characteristic comes through the triangle).
                let (r1, r2) = (ta - t, tb - t);
                let l1 = -(q11 * r1 + q12 * r2);
                let l2 = -(q12 * r1 + q22 * r2);
                if t >= ta.max(tb) && l1 >= 0.0 && l2 >= 0.0 {
                    best = best.min(t);
                }
            }
        }
    }
    best
}

impl FastMarching {
    /// Precomputes adjacency and the splits of obtuse corners. Faces with a repeated index are
    /// ignored; the mesh needs no manifoldness (unfolding stops at boundaries and
    /// non-manifold edges).
    pub fn new(mesh: &Mesh) -> Self {
        let n = mesh.num_vertices();
        let faces_in: Vec<[usize; 3]> =
            mesh.faces.iter().copied().filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
        let (order, rank) = breadth_first_order(n, &faces_in);
        // Everything below is in the internal numbering.
        let pn: Vec<[f64; 3]> = order.iter().map(|&v| mesh.positions[v as usize]).collect();
        let p = &pn;
        let faces: Vec<[usize; 3]> = faces_in.iter().map(|t| t.map(|v| rank[v] as usize)).collect();
        let mut edge_faces: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
        for (f, t) in faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edge_faces.entry((a.min(b), a.max(b))).or_default().push(f);
            }
        }
        let mut per_vertex: Vec<Vec<Corner>> = vec![Vec::new(); n];
        for (f, t) in faces.iter().enumerate() {
            for k in 0..3 {
                let (v, a, b) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                let cos = corner_cos(p, v, a, b);
                let split = if cos < 0.0 { unfold_split(p, &faces, &edge_faces, f, v, a, b) } else { None };
                per_vertex[v].push(Corner { a, b, la: dist(p, v, a), lb: dist(p, v, b), cos, split });
            }
        }
        let mut corner_start = Vec::with_capacity(n + 1);
        corner_start.push(0);
        for c in &per_vertex {
            corner_start.push(corner_start.last().unwrap() + c.len());
        }
        let corners = per_vertex.concat();
        let mut by_source: Vec<Vec<(u32, u32)>> = vec![Vec::new(); n];
        for v in 0..n {
            for ci in corner_start[v]..corner_start[v + 1] {
                let c = &corners[ci];
                let mut users = [c.a, c.b, c.split.map_or(usize::MAX, |s| s.c)];
                users.sort_unstable();
                for (k, &u) in users.iter().enumerate() {
                    if u != usize::MAX && u != v && (k == 0 || users[k - 1] != u) {
                        by_source[u].push((v as u32, ci as u32));
                    }
                }
            }
        }
        let mut incident_start = Vec::with_capacity(n + 1);
        incident_start.push(0);
        let mut incident = Vec::new();
        for l in &mut by_source {
            l.sort_unstable();
            incident.extend(l.iter().map(|&(v, ci)| {
                let c = &corners[ci as usize];
                let s = c.split.unwrap_or(Split { c: u32::MAX as usize, len: 0.0, cos_ac: 0.0, cos_cb: 0.0 });
                IncidentCorner { v, a: c.a as u32, b: c.b as u32, c: s.c as u32, la: c.la, lb: c.lb, cos: c.cos, len: s.len, cos_ac: s.cos_ac, cos_cb: s.cos_cb }
            }));
            incident_start.push(incident.len());
        }
        FastMarching { positions: mesh.positions.clone(), faces: faces_in, incident, incident_start, order, rank }
    }

    /// Arrival time at the corner's vertex through corner `c`, from the known (accepted)
    /// times `known` (infinite where not accepted).
    #[inline]
    fn corner_update(c: &IncidentCorner, known: &[f64]) -> f64 {
        let (ta, tb) = (known[c.a as usize], known[c.b as usize]);
        if c.c != u32::MAX {
            let tc = known[c.c as usize];
            local_update(c.la, c.len, c.cos_ac, ta, tc).min(local_update(c.len, c.lb, c.cos_cb, tc, tb)).min((ta + c.la).min(tb + c.lb))
        } else {
            local_update(c.la, c.lb, c.cos, ta, tb)
        }
    }

    /// Distances from `sources` (to the nearest one), marching no farther than `radius`
    /// (`f64::INFINITY` for no limit). Length `V`.
    pub fn distances(&self, sources: &[Source], radius: f64) -> Result<Vec<f64>> {
        self.march_from(sources, radius, None, None)
    }

    /// Geodesic distance from vertex `source` to the nearest of `targets` (fast marching,
    /// stopped when the first of them is reached, so the cost grows with the distance);
    /// infinite when none is reachable or `targets` is empty.
    pub fn distance_to_nearest(&self, source: usize, targets: &[usize]) -> Result<f64> {
        for &t in targets {
            check_vertex(t, self.positions.len())?;
        }
        if targets.is_empty() {
            return Ok(f64::INFINITY);
        }
        Ok(self.march_to_nearest(check_vertex(source, self.positions.len())?, targets))
    }

    /// Distances from `sources`, where the front stops spreading wherever it reaches a vertex
    /// no closer than `bound[v]` (length `V`): the values below the bound are those of
    /// [`Self::distances`] (up to the scheme's error); the others are larger than the bound or
    /// infinite. This is the update step of farthest point sampling.
    pub fn distances_below(&self, sources: &[Source], bound: &[f64]) -> Result<Vec<f64>> {
        if bound.len() != self.positions.len() {
            return Err(Error::InvalidArgument(format!("bound has {} entries for {} vertices", bound.len(), self.positions.len())));
        }
        self.march_from(sources, f64::INFINITY, Some(bound), None)
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    fn march_from(&self, sources: &[Source], radius: f64, bound: Option<&[f64]>, stop_at: Option<&[usize]>) -> Result<Vec<f64>> {
        let n = self.positions.len();
        let mut seeds = Vec::new();
        for s in sources {
            match *s {
                Source::Vertex(v) => seeds.push((check_vertex(v, n)?, 0.0)),
                Source::Face { face, bary } => {
                    if face >= self.faces.len() {
                        return Err(Error::InvalidArgument(format!("source face {face} out of range")));
                    }
                    if bary.iter().any(|w| !(*w >= -1e-12)) || (bary.iter().sum::<f64>() - 1.0).abs() > 1e-9 {
                        return Err(Error::InvalidArgument(format!("barycentric weights {bary:?} must be >= 0 and sum to 1")));
                    }
                    let tri = self.faces[face];
                    let p = &self.positions;
                    let x = [0, 1, 2].map(|c| bary[0] * p[tri[0]][c] + bary[1] * p[tri[1]][c] + bary[2] * p[tri[2]][c]);
                    seeds.extend(tri.iter().map(|&v| (v, norm(sub(p[v], x)))));
                }
            }
        }
        Ok(self.march(&seeds, radius, bound, stop_at))
    }

    /// Fast marching from `seeds` (vertex, initial distance), with the stopping rules of
    /// [`march`]. When `u` is accepted, each vertex `v` with a corner that uses `u` gets the
    /// best update through those corners (the others cannot have changed). The heap holds the
    /// distance's bits (non-negative floats order as their bits) and the vertex, so ties go to
    /// the smaller (internal) index, as in [`march`].
    fn march(&self, seeds: &[(usize, f64)], radius: f64, bound: Option<&[f64]>, stop_at: Option<&[usize]>) -> Vec<f64> {
        let n = self.positions.len();
        // Seeds are mapped in; `bound` and `stop_at` (mesh numbering) are read through `order`.
        let seeds: Vec<(usize, f64)> = seeds.iter().map(|&(v, d)| (self.rank[v] as usize, d)).collect();
        let mut t = vec![f64::INFINITY; n];
        // Accepted times; infinite until accepted.
        let mut known = vec![f64::INFINITY; n];
        let mut accepted = vec![false; n];
        let mut heap = FrontHeap::new(n);
        for &(v, d) in &seeds {
            let d = d.max(0.0);
            if d < t[v] {
                t[v] = d;
                heap.set(d.to_bits(), v as u32);
            }
        }
        while let Some((bits, u)) = heap.pop() {
            let (d, u) = (f64::from_bits(bits), u as usize);
            if d > radius {
                break;
            }
            accepted[u] = true;
            known[u] = d;
            if stop_at.is_some_and(|s| s.contains(&(self.order[u] as usize))) {
                break;
            }
            if bound.is_some_and(|b| d >= b[self.order[u] as usize]) {
                continue;
            }
            self.relax_from(u, &known, &accepted, &mut t, &mut heap, |_| {});
        }
        let mut out = vec![f64::INFINITY; n];
        for i in 0..n {
            if accepted[i] {
                out[self.order[i] as usize] = t[i];
            }
        }
        out
    }

    /// One step of a march after `u` was accepted: each vertex `v` with a corner that uses `u`
    /// gets the best update through those corners, and is (re)queued when it improves;
    /// `first` is called for each vertex whose time was infinite until then.
    #[inline(always)]
    fn relax_from(&self, u: usize, known: &[f64], accepted: &[bool], t: &mut [f64], heap: &mut FrontHeap, mut first: impl FnMut(usize)) {
        // The next vertex to accept is most likely the heap's top now: fetch the start of
        // its corners while this one's are processed (a vertex's corners are one
        // contiguous run, but the runs of successive vertices are far apart in memory).
        if let Some(&(_, next)) = heap.heap.first() {
            prefetch(self.incident[self.incident_start[next as usize]..].as_ptr());
        }
        let inc = &self.incident[self.incident_start[u]..self.incident_start[u + 1]];
        let mut k = 0;
        while k < inc.len() {
            let v = inc[k].v as usize;
            let mut end = k + 1;
            while end < inc.len() && inc[end].v as usize == v {
                end += 1;
            }
            if !accepted[v] {
                let mut nt = f64::INFINITY;
                for c in &inc[k..end] {
                    nt = nt.min(Self::corner_update(c, known));
                }
                if nt < t[v] {
                    if t[v] == f64::INFINITY {
                        first(v);
                    }
                    t[v] = nt;
                    heap.set(nt.to_bits(), v as u32);
                }
            }
            k = end;
        }
    }

    /// The march of [`FastMarching::distance_to_nearest`] from vertex `source` (checked): the
    /// same steps as [`Self::march`] with `stop_at = targets`, on buffers kept per thread and
    /// reset only where the front went, so that a short march costs what it visits and not
    /// `O(V)` (the evaluation marches once per ground-truth row, mostly a few edges).
    fn march_to_nearest(&self, source: usize, targets: &[usize]) -> f64 {
        let source = self.rank[source] as usize;
        let targets: Vec<usize> = targets.iter().map(|&v| self.rank[v] as usize).collect();
        let targets = &targets[..];
        thread_local! {
            static SCRATCH: std::cell::RefCell<Option<MarchScratch>> = const { std::cell::RefCell::new(None) };
        }
        let n = self.positions.len();
        SCRATCH.with(|cell| {
            let mut cell = cell.borrow_mut();
            if cell.as_ref().is_none_or(|s| s.t.len() != n) {
                *cell = Some(MarchScratch { t: vec![f64::INFINITY; n], known: vec![f64::INFINITY; n], accepted: vec![false; n], heap: FrontHeap::new(n), touched: Vec::new() });
            }
            let s = cell.as_mut().expect("just set");
            let MarchScratch { t, known, accepted, heap, touched } = s;
            t[source] = 0.0;
            touched.push(source);
            heap.set(0.0f64.to_bits(), source as u32);
            let mut found = f64::INFINITY;
            while let Some((bits, u)) = heap.pop() {
                let (d, u) = (f64::from_bits(bits), u as usize);
                accepted[u] = true;
                known[u] = d;
                if targets.contains(&u) {
                    found = d;
                    break;
                }
                self.relax_from(u, known, accepted, t, heap, |v| touched.push(v));
            }
            for &v in touched.iter() {
                t[v] = f64::INFINITY;
                known[v] = f64::INFINITY;
                accepted[v] = false;
                heap.pos[v] = u32::MAX;
            }
            heap.heap.clear();
            touched.clear();
            found
        })
    }
}

/// Buffers of one thread's [`FastMarching::march_to_nearest`], all at their initial state
/// between marches.
struct MarchScratch {
    t: Vec<f64>,
    known: Vec<f64>,
    accepted: Vec<bool>,
    heap: FrontHeap,
    /// Vertices whose time became finite in this march.
    touched: Vec<usize>,
}

/// Hints the CPU to load the two cache lines from `p` (one corner entry each). A hint only: no
/// effect on results, and none on other architectures.
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let b = p as *const i8;
        // SAFETY: prefetching never faults, whatever the address; SSE is part of x86-64.
        unsafe {
            _mm_prefetch(b, _MM_HINT_T0);
            _mm_prefetch(b.wrapping_add(64), _MM_HINT_T0);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// The front of a march: a 4-ary min-heap of `(key, vertex)` with one entry per vertex, whose
/// key only decreases ([`FrontHeap::set`]). Keys are the bits of non-negative distances, which
/// order as the distances; ties go to the smaller vertex.
struct FrontHeap {
    heap: Vec<(u64, u32)>,
    /// Position of each vertex in `heap` (`u32::MAX`: not there).
    pos: Vec<u32>,
}

impl FrontHeap {
    fn new(n: usize) -> Self {
        FrontHeap { heap: Vec::new(), pos: vec![u32::MAX; n] }
    }

    /// Inserts `v` with `key`, or lowers its key to `key` (never raises it).
    fn set(&mut self, key: u64, v: u32) {
        let i = match self.pos[v as usize] {
            u32::MAX => {
                self.heap.push((key, v));
                self.heap.len() - 1
            }
            i => {
                let i = i as usize;
                if (key, v) >= self.heap[i] {
                    return;
                }
                self.heap[i].0 = key;
                i
            }
        };
        self.sift_up(i);
    }

    /// Puts `item` at slot `i` and records its position.
    #[inline]
    fn place(&mut self, i: usize, item: (u64, u32)) {
        self.heap[i] = item;
        self.pos[item.1 as usize] = i as u32;
    }

    fn sift_up(&mut self, mut i: usize) {
        let item = self.heap[i];
        while i > 0 {
            let parent = (i - 1) / 4;
            if self.heap[parent] <= item {
                break;
            }
            self.place(i, self.heap[parent]);
            i = parent;
        }
        self.place(i, item);
    }

    fn pop(&mut self) -> Option<(u64, u32)> {
        let top = *self.heap.first()?;
        let last = self.heap.pop().expect("not empty");
        self.pos[top.1 as usize] = u32::MAX;
        if !self.heap.is_empty() {
            let n = self.heap.len();
            let mut i = 0;
            loop {
                let first = 4 * i + 1;
                if first >= n {
                    break;
                }
                let mut best = first;
                for c in first + 1..(first + 4).min(n) {
                    if self.heap[c] < self.heap[best] {
                        best = c;
                    }
                }
                if self.heap[best] >= last {
                    break;
                }
                self.place(i, self.heap[best]);
                i = best;
            }
            self.place(i, last);
        }
        Some(top)
    }
}

pub(crate) fn check_vertex(v: usize, n: usize) -> Result<usize> {
    if v >= n {
        return Err(Error::InvalidArgument(format!("source vertex {v} out of range (mesh has {n} vertices)")));
    }
    Ok(v)
}

/// Sorted, deduplicated edge neighbours of every vertex (length `n`).
pub(crate) fn vertex_neighbors(n: usize, faces: &[[usize; 3]]) -> Vec<Vec<usize>> {
    let mut neighbors = vec![Vec::new(); n];
    for t in faces {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a != b {
                neighbors[a].push(b);
                neighbors[b].push(a);
            }
        }
    }
    for nb in &mut neighbors {
        nb.sort_unstable();
        nb.dedup();
    }
    neighbors
}

/// Breadth-first balls on an edge graph (`nbrs` as [`vertex_neighbors`] gives it), reusing one
/// visit stamp per vertex across searches.
pub(crate) struct Ball {
    stamp: Vec<u32>,
    current: u32,
    order: Vec<usize>,
    /// After [`Ball::around`]: how many of its vertices lie within `rings - 1` edges.
    inner: usize,
}

impl Ball {
    /// For a graph of `n` vertices.
    pub(crate) fn new(n: usize) -> Ball {
        Ball { stamp: vec![0; n], current: 0, order: Vec::new(), inner: 0 }
    }

    /// Whether `goal` lies within `rings` edges of `start`, by a breadth-first search that
    /// stops there; when it does not, [`Ball::holds`] then tells which vertices the ball holds.
    pub(crate) fn reaches(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize, goal: usize) -> bool {
        self.search(nbrs, start, rings, Some(goal))
    }

    /// Whether `v` was reached by the last search (after a search that did not stop early:
    /// whether `v` lies in its ball).
    pub(crate) fn holds(&self, v: usize) -> bool {
        self.stamp[v] == self.current
    }

    /// The vertices within `rings` edges of `start` (itself first), in breadth-first order
    /// (each vertex's neighbours in the order of `nbrs`).
    pub(crate) fn around(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize) -> &[usize] {
        self.search(nbrs, start, rings, None);
        &self.order
    }

    /// After [`Ball::around`] with `rings` of at least 1: how many of its vertices (the first
    /// ones) lie within `rings - 1` edges of its start.
    pub(crate) fn inner(&self) -> usize {
        self.inner
    }

    /// Breadth-first search from `start` to `rings` edges; true (stopping at once) when it
    /// meets `goal`.
    fn search(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize, goal: Option<usize>) -> bool {
        self.current = self.current.wrapping_add(1);
        if self.current == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.current = 1;
        }
        self.order.clear();
        self.order.push(start);
        self.stamp[start] = self.current;
        self.inner = 1;
        let (mut lo, mut hi) = (0, 1);
        for ring in 0..rings {
            if ring + 1 == rings {
                self.inner = hi;
            }
            for k in lo..hi {
                let v = self.order[k];
                for &w in &nbrs[v] {
                    if self.stamp[w] != self.current {
                        if Some(w) == goal {
                            return true;
                        }
                        self.stamp[w] = self.current;
                        self.order.push(w);
                    }
                }
            }
            (lo, hi) = (hi, self.order.len());
            if lo == hi {
                // The ball is whole: every vertex lies within any further ring.
                self.inner = hi;
                break;
            }
        }
        Some(start) == goal
    }
}

/// The front propagation shared by fast marching and Dijkstra. `seeds` are initial
/// (vertex, distance) values; when vertex `u` is accepted, every vertex `v` that
/// `targets(u, ..)` visits gets the candidate `relax(u, v, t, accepted)`. Vertices never
/// accepted, or beyond `radius`, end at infinity. With `bound`, the front does not spread from
/// a vertex whose distance is not below its bound (its value is still final). With `stop_at`,
/// the march ends when one of those vertices is accepted.
fn march(
    n: usize,
    seeds: &[(usize, f64)],
    radius: f64,
    bound: Option<&[f64]>,
    stop_at: Option<&[usize]>,
    targets: impl Fn(usize, &mut dyn FnMut(usize)),
    relax: impl Fn(usize, usize, &[f64], &[bool]) -> f64,
) -> Vec<f64> {
    let mut t = vec![f64::INFINITY; n];
    let mut accepted = vec![false; n];
    let mut heap = BinaryHeap::new();
    for &(v, d) in seeds {
        if d < t[v] {
            t[v] = d;
            heap.push(Item(d, v));
        }
    }
    while let Some(Item(d, u)) = heap.pop() {
        if accepted[u] || d > t[u] {
            continue;
        }
        if d > radius {
            break;
        }
        accepted[u] = true;
        if stop_at.is_some_and(|s| s.contains(&u)) {
            break;
        }
        if bound.is_some_and(|b| d >= b[u]) {
            continue;
        }
        targets(u, &mut |v| {
            if !accepted[v] {
                let nt = relax(u, v, &t, &accepted);
                if nt < t[v] {
                    t[v] = nt;
                    heap.push(Item(nt, v));
                }
            }
        });
    }
    for v in 0..n {
        if !accepted[v] {
            t[v] = f64::INFINITY;
        }
    }
    t
}

/// Unfolds the faces beyond edge `(a, b)` of face `f` into the plane of the obtuse corner `v`
/// until a vertex splits the corner into two non-obtuse angles.
fn unfold_split(
    p: &[[f64; 3]],
    faces: &[[usize; 3]],
    edge_faces: &HashMap<(usize, usize), Vec<usize>>,
    f: usize,
    v: usize,
    a: usize,
    b: usize,
) -> Option<Split> {
    // Planar frame: v at the origin, a on the x axis, b in the upper half plane.
    let la = dist(p, v, a);
    let lb = dist(p, v, b);
    let cos = corner_cos(p, v, a, b);
    let pa = [la, 0.0];
    let pb = [lb * cos, lb * (1.0 - cos * cos).max(0.0).sqrt()];
    let (ua, ub) = ([pa[0] / la, pa[1] / la], [pb[0] / lb, pb[1] / lb]);
    let (mut e0, mut e1) = ((a, pa), (b, pb));
    let mut face = f;
    for _ in 0..16 {
        let key = (e0.0.min(e1.0), e0.0.max(e1.0));
        let adj = edge_faces.get(&key)?;
        if adj.len() != 2 {
            return None;
        }
        let g = if adj[0] == face { adj[1] } else { adj[0] };
        let c = faces[g].iter().copied().find(|&x| x != e0.0 && x != e1.0)?;
        // Unfold c across the edge e0-e1, on the side away from v.
        let (d0, d1) = (dist(p, c, e0.0), dist(p, c, e1.0));
        let (x0, x1) = (e0.1, e1.1);
        let ex = [x1[0] - x0[0], x1[1] - x0[1]];
        let l = (ex[0] * ex[0] + ex[1] * ex[1]).sqrt();
        let s = (d0 * d0 - d1 * d1 + l * l) / (2.0 * l);
        let h = (d0 * d0 - s * s).max(0.0).sqrt();
        let (tx, ty) = (ex[0] / l, ex[1] / l);
        // Normal pointing away from v (the origin).
        let mut nx = [-ty, tx];
        if nx[0] * (-x0[0]) + nx[1] * (-x0[1]) > 0.0 {
            nx = [ty, -tx];
        }
        let pc = [x0[0] + s * tx + h * nx[0], x0[1] + s * ty + h * nx[1]];
        let lc = (pc[0] * pc[0] + pc[1] * pc[1]).sqrt();
        if lc == 0.0 {
            return None;
        }
        let uc = [pc[0] / lc, pc[1] / lc];
        let cos_ac = ua[0] * uc[0] + ua[1] * uc[1];
        let cos_cb = uc[0] * ub[0] + uc[1] * ub[1];
        // c must lie inside the obtuse angle, splitting it into two non-obtuse parts.
        let inside = (ua[0] * uc[1] - ua[1] * uc[0]) >= 0.0 && (uc[0] * ub[1] - uc[1] * ub[0]) >= 0.0;
        if !inside {
            return None;
        }
        if cos_ac >= 0.0 && cos_cb >= 0.0 {
            return Some(Split { c, len: lc, cos_ac, cos_cb });
        }
        // Continue across the edge that the acute cone still crosses.
        if cos_cb < 0.0 {
            e0 = (c, pc); // the cone lies between c and b
        } else {
            e1 = (c, pc); // between a and c
        }
        face = g;
    }
    None
}

/// Fast-marching distances from `sources` (one-shot; see [`FastMarching`] to reuse the setup).
pub fn fast_marching(mesh: &Mesh, sources: &[Source]) -> Result<Vec<f64>> {
    FastMarching::new(mesh).distances(sources, f64::INFINITY)
}

/// Dijkstra distances along mesh edges from the vertex `sources` (an upper bound of the
/// geodesic distance), no farther than `radius`. Length `V`; unreachable vertices are infinite.
pub fn dijkstra(mesh: &Mesh, sources: &[usize], radius: f64) -> Result<Vec<f64>> {
    let n = mesh.num_vertices();
    let neighbors = vertex_neighbors(n, &mesh.faces);
    let seeds = sources.iter().map(|&s| Ok((check_vertex(s, n)?, 0.0))).collect::<Result<Vec<_>>>()?;
    let p = &mesh.positions;
    Ok(march(
        n,
        &seeds,
        radius,
        None,
        None,
        |u, visit| neighbors[u].iter().for_each(|&v| visit(v)),
        |u, v, t, _| t[u] + dist(p, u, v),
    ))
}

impl FastMarching {
    /// Distances from each vertex of `sources` separately (`S` vectors of length `V`), computed
    /// in parallel over the sources.
    pub fn distances_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>> {
        use rayon::prelude::*;
        let n = self.num_vertices();
        for &s in sources {
            check_vertex(s, n)?;
        }
        sources.par_iter().map(|&s| self.distances(&[Source::Vertex(s)], f64::INFINITY)).collect()
    }

    /// Geodesic distances between the vertex `samples` (`S x S`, row-major, symmetrised as
    /// `(d_i(s_j) + d_j(s_i)) / 2`, zero diagonal), computed in parallel over the sources with
    /// memory `O(S^2 + threads * V)`.
    pub fn distance_matrix(&self, samples: &[usize]) -> Result<Vec<f64>> {
        use rayon::prelude::*;
        let n = self.num_vertices();
        for &s in samples {
            check_vertex(s, n)?;
        }
        let s = samples.len();
        let rows: Vec<Vec<f64>> = samples
            .par_iter()
            .map(|&src| {
                let d = self.distances(&[Source::Vertex(src)], f64::INFINITY)?;
                Ok(samples.iter().map(|&t| d[t]).collect())
            })
            .collect::<Result<_>>()?;
        let mut out = vec![0.0; s * s];
        for i in 0..s {
            for j in 0..s {
                out[i * s + j] = if i == j { 0.0 } else { 0.5 * (rows[i][j] + rows[j][i]) };
            }
        }
        Ok(out)
    }
}

/// Distance rows from single source vertices: `rows[s][v]` is the geodesic distance (mesh
/// units) from `sources[s]` to vertex `v` (`S x V`; unreachable vertices `inf`).
pub trait DistanceRows: Sync {
    fn rows_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>>;
    /// `V`, the length of every row (the mesh's vertex count).
    fn num_vertices(&self) -> usize;
}

impl DistanceRows for FastMarching {
    /// [`FastMarching::distances_each`].
    fn rows_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>> {
        self.distances_each(sources)
    }

    fn num_vertices(&self) -> usize {
        FastMarching::num_vertices(self)
    }
}

/// Distance rows kept for reuse: each source vertex is computed once by the [`DistanceRows`]
/// source given to [`CachedRows::new`] (fast marching, or e.g. the heat method), while the rows kept hold at most `limit` distances in all (beyond, new rows are computed and
/// not kept). The rows equal the source's (for fast marching,
/// [`FastMarching::distances_each`]'s). Thread-safe; the missing rows of one request are
/// computed together (in parallel for fast marching).
pub struct CachedRows<'a> {
    source: &'a dyn DistanceRows,
    rows: std::sync::Mutex<HashMap<usize, std::sync::Arc<Vec<f64>>>>,
    limit: usize,
}

impl<'a> CachedRows<'a> {
    /// The rows of `source` (fast marching, the heat method, ...), kept up to `limit`
    /// distances in all.
    pub fn new(source: &'a dyn DistanceRows, limit: usize) -> CachedRows<'a> {
        CachedRows { source, rows: Default::default(), limit }
    }

    /// Rows computed so far and kept.
    pub fn len(&self) -> usize {
        self.rows.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl DistanceRows for CachedRows<'_> {
    fn rows_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>> {
        let n = self.source.num_vertices();
        for &s in sources {
            check_vertex(s, n)?;
        }
        let mut missing: Vec<usize> = {
            let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
            sources.iter().copied().filter(|s| !rows.contains_key(s)).collect()
        };
        missing.sort_unstable();
        missing.dedup();
        // Computed without holding the lock.
        let fresh = self.source.rows_each(&missing)?;
        let mut rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        let mut fresh_of: HashMap<usize, Vec<f64>> = HashMap::new();
        for (s, r) in missing.into_iter().zip(fresh) {
            if (rows.len() + 1) * n <= self.limit {
                rows.insert(s, std::sync::Arc::new(r));
            } else {
                fresh_of.insert(s, r);
            }
        }
        Ok(sources.iter().map(|s| rows.get(s).map(|r| r.as_ref().clone()).or_else(|| fresh_of.get(s).cloned()).expect("every source marched")).collect())
    }

    fn num_vertices(&self) -> usize {
        self.source.num_vertices()
    }
}

#[cfg(test)]
mod tests {
    use super::FrontHeap;

    /// Pops come out in (key, vertex) order, each vertex once, with its last (lowest) key.
    #[test]
    fn front_heap_pops_in_order_with_decreased_keys() {
        let n = 500;
        let mut heap = FrontHeap::new(n);
        let mut best = vec![u64::MAX; n];
        let mut x: u64 = 12345;
        for _ in 0..3000 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let v = ((x >> 33) % n as u64) as usize;
            let key = (x >> 50) % 64; // many ties
            heap.set(key, v as u32);
            best[v] = best[v].min(key);
        }
        let mut expected: Vec<(u64, u32)> = (0..n).filter(|&v| best[v] != u64::MAX).map(|v| (best[v], v as u32)).collect();
        expected.sort_unstable();
        let mut got = Vec::new();
        while let Some(item) = heap.pop() {
            got.push(item);
        }
        assert_eq!(got, expected);
    }

    #[test]
    fn ball_search_reaches_exactly_the_vertices_within_its_rings() {
        // A path graph 0 - 1 - ... - 9.
        let nbrs: Vec<Vec<usize>> = (0..10).map(|v: usize| [v.checked_sub(1), (v + 1 < 10).then_some(v + 1)].into_iter().flatten().collect()).collect();
        let mut ball = super::Ball::new(10);
        assert_eq!(ball.around(&nbrs, 4, 2), &[4, 3, 5, 2, 6]);
        assert!(ball.reaches(&nbrs, 4, 2, 6) && ball.reaches(&nbrs, 4, 0, 4));
        assert!(!ball.reaches(&nbrs, 4, 2, 7));
        // After a search that did not stop early, its marks are the ball.
        assert_eq!((0..10).filter(|&v| ball.holds(v)).collect::<Vec<_>>(), vec![2, 3, 4, 5, 6]);
        // Within one edge fewer: the first three; a ball that runs out is whole within it.
        ball.around(&nbrs, 4, 2);
        assert_eq!(ball.inner(), 3);
        ball.around(&nbrs, 0, 20);
        assert_eq!((ball.inner(), ball.around(&nbrs, 0, 20).len()), (10, 10));
    }
}
