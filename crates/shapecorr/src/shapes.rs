//! Meshes generated in code, for tests, demos and benchmarks. All faces are counter-clockwise
//! seen from outside (from +z for flat ones).

use crate::mesh::Mesh;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

/// Merges vertices with bit-identical positions (keeping the first), dropping faces that
/// become degenerate.
pub fn weld(mesh: &Mesh) -> Mesh {
    let mut index: HashMap<[u64; 3], usize> = HashMap::new();
    let mut remap = Vec::with_capacity(mesh.positions.len());
    let mut positions = Vec::new();
    for p in &mesh.positions {
        let id = *index.entry(crate::mesh::position_key(p)).or_insert_with(|| {
            positions.push(*p);
            positions.len() - 1
        });
        remap.push(id);
    }
    let faces = mesh
        .faces
        .iter()
        .map(|t| [remap[t[0]], remap[t[1]], remap[t[2]]])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    Mesh { positions, faces }
}

/// Icosahedron subdivided `level` times (each triangle into four), projected onto the sphere of
/// radius `radius` centred at the origin. `10 * 4^level + 2` vertices.
pub fn icosphere(level: usize, radius: f64) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let faces: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let unit = |p: [f64; 3]| {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / r, p[1] / r, p[2] / r]
    };
    positions.iter_mut().for_each(|p| *p = unit(*p));
    let mut mesh = Mesh { positions, faces };
    for _ in 0..level {
        mesh = subdivide(&mesh);
        mesh.positions.iter_mut().for_each(|p| *p = unit(*p));
    }
    let Mesh { mut positions, faces } = mesh;
    positions.iter_mut().for_each(|p| *p = [p[0] * radius, p[1] * radius, p[2] * radius]);
    Mesh { positions, faces }
}

/// Midpoint subdivision: each triangle becomes four, new vertices at the edge midpoints (the
/// surface is unchanged). Old vertices keep their indices; new ones follow.
pub fn subdivide(mesh: &Mesh) -> Mesh {
    let mut positions = mesh.positions.clone();
    let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
    let mut faces = Vec::with_capacity(mesh.faces.len() * 4);
    for f in &mesh.faces {
        let mut m = [0usize; 3];
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            m[k] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (pa, pb) = (positions[a], positions[b]);
                positions.push([0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1]), 0.5 * (pa[2] + pb[2])]);
                positions.len() - 1
            });
        }
        faces.push([f[0], m[0], m[2]]);
        faces.push([f[1], m[1], m[0]]);
        faces.push([f[2], m[2], m[1]]);
        faces.push([m[0], m[1], m[2]]);
    }
    Mesh { positions, faces }
}

/// Flat rectangle `[0, width] x [0, height]` in the plane z = 0, `nx x ny` quads each split
/// along the diagonal from (i, j) to (i+1, j+1). Vertex `(i, j)` has index `j * (nx + 1) + i`.
pub fn grid(nx: usize, ny: usize, width: f64, height: f64) -> Mesh {
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            positions.push([width * i as f64 / nx as f64, height * j as f64 / ny as f64, 0.0]);
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh { positions, faces }
}

/// Torus around the z axis: tube centre radius `major`, tube radius `minor`, `nu` segments
/// around the axis and `nv` around the tube.
pub fn torus(nu: usize, nv: usize, major: f64, minor: f64) -> Mesh {
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let v = TAU * j as f64 / nv as f64;
            let r = major + minor * v.cos();
            positions.push([r * u.cos(), r * u.sin(), minor * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| (i % nu) * nv + (j % nv);
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh { positions, faces }
}

/// Surface of the cube `[0, size]^3`, each side an `s x s` grid of split quads, welded.
pub fn cube(s: usize, size: f64) -> Mesh {
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    // Each side: an origin corner and two edge directions (u x v points outward).
    let sides: [([f64; 3], [f64; 3], [f64; 3]); 6] = [
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]), // z = 0, normal -z
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), // z = 1, normal +z
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), // y = 0, normal -y
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), // y = 1, normal +y
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]), // x = 0, normal -x
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]), // x = 1, normal +x
    ];
    for (o, u, v) in sides {
        let base = positions.len();
        for j in 0..=s {
            for i in 0..=s {
                let (a, b) = (i as f64 / s as f64, j as f64 / s as f64);
                positions.push([
                    size * (o[0] + a * u[0] + b * v[0]),
                    size * (o[1] + a * u[1] + b * v[1]),
                    size * (o[2] + a * u[2] + b * v[2]),
                ]);
            }
        }
        let id = |i: usize, j: usize| base + j * (s + 1) + i;
        for j in 0..s {
            for i in 0..s {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    weld(&Mesh { positions, faces })
}

/// Open cylinder (no caps) around the z axis: radius `radius`, height `height`, `nu` segments
/// around and `nz` along.
pub fn cylinder(nu: usize, nz: usize, radius: f64, height: f64) -> Mesh {
    let mut positions = Vec::with_capacity(nu * (nz + 1));
    for j in 0..=nz {
        for i in 0..nu {
            let u = TAU * i as f64 / nu as f64;
            positions.push([radius * u.cos(), radius * u.sin(), height * j as f64 / nz as f64]);
        }
    }
    let id = |i: usize, j: usize| j * nu + (i % nu);
    let mut faces = Vec::with_capacity(2 * nu * nz);
    for j in 0..nz {
        for i in 0..nu {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh { positions, faces }
}

/// The flat strip [`grid`]`(nx, ny, length, width)` bent around the y axis into a cylinder
/// section of radius `radius` (the x direction becomes arc length), with the same vertex order
/// and faces. The smooth surfaces are exactly isometric; the meshes nearly so (bent edges are
/// chords, shorter by a relative `h^2 / (24 radius^2)` for a flat edge length `h` along x).
/// `length < 2 pi radius` keeps it embedded.
pub fn bent_strip(nx: usize, ny: usize, length: f64, width: f64, radius: f64) -> Mesh {
    let mut m = grid(nx, ny, length, width);
    for p in &mut m.positions {
        let a = p[0] / radius - 0.5 * length / radius + 0.5 * PI;
        let (x, z) = (radius * a.cos(), radius * a.sin());
        *p = [-x, p[1], z];
    }
    m
}

/// Unit-radius UV sphere with `nu` meridian segments and `nv` latitude bands (poles are single
/// vertices).
pub fn uv_sphere(nu: usize, nv: usize) -> Mesh {
    let mut positions = vec![[0.0, 0.0, 1.0]];
    for j in 1..nv {
        let th = PI * j as f64 / nv as f64;
        for i in 0..nu {
            let ph = TAU * i as f64 / nu as f64;
            positions.push([th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]);
        }
    }
    positions.push([0.0, 0.0, -1.0]);
    let south = positions.len() - 1;
    let id = |i: usize, j: usize| 1 + (j - 1) * nu + (i % nu);
    let mut faces = Vec::new();
    for i in 0..nu {
        faces.push([0, id(i, 1), id(i + 1, 1)]);
        faces.push([south, id(i + 1, nv - 1), id(i, nv - 1)]);
    }
    for j in 1..nv - 1 {
        for i in 0..nu {
            faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    Mesh { positions, faces }
}

/// An icosphere of subdivision `level` with a smooth asymmetric radial bump field
/// (`r = 1 + amplitude * f(p)`, `f` a fixed mix of low-degree monomials): a closed shape with no
/// isometric self-map but the identity, for tests that need one correct answer.
pub fn bumpy_sphere(level: usize, amplitude: f64) -> Mesh {
    let mut m = icosphere(level, 1.0);
    for p in &mut m.positions {
        let [x, y, z] = *p;
        let f = 0.6 * x + 0.35 * y * y - 0.5 * x * z + 0.45 * z * z * z + 0.3 * x * y + 0.25 * y * z * z;
        let r = 1.0 + amplitude * f;
        *p = [x * r, y * r, z * r];
    }
    m
}

/// A flat L-shaped sheet in the plane z = 0: the union of `[0, 4] x [0, 1]` and
/// `[0, 1] x [0, 2.5]`, triangulated on a lattice of spacing `1 / n`. Its arms differ in length,
/// so it has no isometric self-map but the identity.
pub fn l_sheet(n: usize) -> Mesh {
    let n = n.max(2);
    let h = 1.0 / n as f64;
    let (nx, ny) = (4 * n, (5 * n).div_ceil(2));
    let inside_cell = |i: usize, j: usize| j < n || i < n;
    let mut index = vec![usize::MAX; (nx + 1) * (ny + 1)];
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    let mut id = |i: usize, j: usize, positions: &mut Vec<[f64; 3]>| {
        let k = j * (nx + 1) + i;
        if index[k] == usize::MAX {
            index[k] = positions.len();
            positions.push([i as f64 * h, (j as f64 * h).min(2.5), 0.0]);
        }
        index[k]
    };
    for j in 0..ny {
        for i in 0..nx {
            if inside_cell(i, j) {
                let (a, b, c, d) = (id(i, j, &mut positions), id(i + 1, j, &mut positions), id(i + 1, j + 1, &mut positions), id(i, j + 1, &mut positions));
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            }
        }
    }
    Mesh { positions, faces }
}

/// `mesh` bent isometrically around a cylinder: the coordinate along `axis` (0: x, 1: y) is
/// wrapped onto a circle of `radius` (arc length kept), the other in-plane coordinate kept.
/// For a flat mesh in z = 0 the bent mesh is an exact isometry of the smooth surfaces.
pub fn bend(mesh: &Mesh, axis: usize, radius: f64) -> Mesh {
    let mut m = mesh.clone();
    for p in &mut m.positions {
        let s = p[axis];
        let a = s / radius;
        let (u, z) = (radius * a.sin(), radius * (1.0 - a.cos()));
        p[axis] = u;
        p[2] = z;
    }
    m
}
