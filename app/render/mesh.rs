//! Tessellation of the primitive shapes into indexed triangle lists with outward normals.
//!
//! The renderer draws both faces of every triangle and turns normals toward the viewer, so the
//! winding order of meshes read from files does not matter; the normals made here still point
//! out of the solid so that lighting is right from either side.

use bytemuck::{Pod, Zeroable};

use super::frame::ItemShape;
use crate::motion::robot::TriangleMesh;

/// One vertex: position and unit normal in the shape's local frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

/// An indexed triangle list.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshData {
    pub vertices: Vec<Vertex>,
    /// Three vertex indices per triangle.
    pub indices: Vec<u32>,
}

/// Segments around round shapes: enough that a 14 cm bowl looks round at 1280x720.
const ROUND_SEGMENTS: u32 = 32;

impl MeshData {
    fn vertex(&mut self, p: [f64; 3], n: [f64; 3]) -> u32 {
        let i = self.vertices.len() as u32;
        self.vertices.push(Vertex {
            position: p.map(|x| x as f32),
            normal: n.map(|x| x as f32),
        });
        i
    }

    /// A flat quad with corners in order around its rim.
    fn quad(&mut self, c: [[f64; 3]; 4], n: [f64; 3]) {
        let i: Vec<u32> = c.iter().map(|p| self.vertex(*p, n)).collect();
        self.indices
            .extend_from_slice(&[i[0], i[1], i[2], i[0], i[2], i[3]]);
    }

    /// An axis-aligned box face set between `lo` and `hi`; `faces` picks which of the six
    /// (-x, +x, -y, +y, -z, +z) to emit, `sign` -1 turns the normals inward.
    fn box_faces(&mut self, lo: [f64; 3], hi: [f64; 3], faces: [bool; 6], sign: f64) {
        let [x0, y0, z0] = lo;
        let [x1, y1, z1] = hi;
        let s = sign;
        let all = [
            (
                [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
                [-s, 0.0, 0.0],
            ),
            (
                [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
                [s, 0.0, 0.0],
            ),
            (
                [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
                [0.0, -s, 0.0],
            ),
            (
                [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
                [0.0, s, 0.0],
            ),
            (
                [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
                [0.0, 0.0, -s],
            ),
            (
                [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
                [0.0, 0.0, s],
            ),
        ];
        for ((corners, n), on) in all.into_iter().zip(faces) {
            if on {
                self.quad(corners, n);
            }
        }
    }

    /// The side of a cylinder of `radius` between heights `z0` and `z1`; `sign` -1 points
    /// the normals toward the axis.
    fn tube(&mut self, radius: f64, z0: f64, z1: f64, sign: f64) {
        let base = self.vertices.len() as u32;
        for k in 0..=ROUND_SEGMENTS {
            let a = std::f64::consts::TAU * k as f64 / ROUND_SEGMENTS as f64;
            let (c, s) = (a.cos(), a.sin());
            self.vertex([radius * c, radius * s, z0], [sign * c, sign * s, 0.0]);
            self.vertex([radius * c, radius * s, z1], [sign * c, sign * s, 0.0]);
        }
        for k in 0..ROUND_SEGMENTS {
            let i = base + 2 * k;
            self.indices
                .extend_from_slice(&[i, i + 2, i + 3, i, i + 3, i + 1]);
        }
    }

    /// A flat ring (a disc when `inner` is 0) at height `z` facing `nz` (+1 up, -1 down).
    fn annulus(&mut self, inner: f64, outer: f64, z: f64, nz: f64) {
        let base = self.vertices.len() as u32;
        for k in 0..=ROUND_SEGMENTS {
            let a = std::f64::consts::TAU * k as f64 / ROUND_SEGMENTS as f64;
            let (c, s) = (a.cos(), a.sin());
            self.vertex([inner * c, inner * s, z], [0.0, 0.0, nz]);
            self.vertex([outer * c, outer * s, z], [0.0, 0.0, nz]);
        }
        for k in 0..ROUND_SEGMENTS {
            let i = base + 2 * k;
            self.indices
                .extend_from_slice(&[i, i + 1, i + 3, i, i + 3, i + 2]);
        }
    }
}

/// A box centred on the origin.
pub fn box_mesh(size: [f64; 3]) -> MeshData {
    let h = size.map(|s| 0.5 * s);
    let mut m = MeshData::default();
    m.box_faces([-h[0], -h[1], -h[2]], h, [true; 6], 1.0);
    m
}

/// A closed cylinder along z, centred on the origin.
pub fn cylinder(radius: f64, length: f64) -> MeshData {
    let mut m = MeshData::default();
    let h = 0.5 * length;
    m.tube(radius, -h, h, 1.0);
    m.annulus(0.0, radius, h, 1.0);
    m.annulus(0.0, radius, -h, -1.0);
    m
}

/// A sphere whose two hemispheres are pushed `half_length` apart along z (a capsule; a plain
/// sphere when it is 0), with `rings` latitude bands per hemisphere.
fn rounded(radius: f64, half_length: f64, segments: u32, rings: u32) -> MeshData {
    let mut m = MeshData::default();
    let rings = rings.max(1);
    // Latitude rows from the south pole to the north pole; the equator appears twice (once
    // per hemisphere) so that the band between the copies is the cylinder of a capsule.
    let mut rows = Vec::new();
    for r in 0..=rings {
        rows.push((-90.0 + 90.0 * r as f64 / rings as f64, -half_length));
    }
    for r in 0..=rings {
        rows.push((90.0 * r as f64 / rings as f64, half_length));
    }
    let per_row = segments + 1;
    for (lat, dz) in &rows {
        let phi = lat.to_radians();
        for k in 0..=segments {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            let n = [phi.cos() * a.cos(), phi.cos() * a.sin(), phi.sin()];
            m.vertex([radius * n[0], radius * n[1], radius * n[2] + dz], n);
        }
    }
    for r in 0..rows.len() as u32 - 1 {
        if half_length == 0.0 && r == rings {
            continue; // the two equator copies coincide: no band between them
        }
        for k in 0..segments {
            let i = r * per_row + k;
            let j = i + per_row;
            m.indices.extend_from_slice(&[i, i + 1, j + 1, i, j + 1, j]);
        }
    }
    m
}

/// A UV sphere centred on the origin.
pub fn sphere(radius: f64, segments: u32, rings: u32) -> MeshData {
    rounded(radius, 0.0, segments, rings)
}

/// A capsule along z: a cylinder of `length` with hemispherical caps.
pub fn capsule(radius: f64, length: f64) -> MeshData {
    rounded(radius, 0.5 * length, ROUND_SEGMENTS, 8)
}

/// The wall thickness actually used: no more than a third of the smallest inner span, so
/// thin trays keep a hollow.
fn clamp_wall(wall: f64, spans: &[f64]) -> f64 {
    let limit = spans.iter().copied().fold(f64::INFINITY, f64::min) / 3.0;
    wall.min(limit).max(1e-4)
}

/// A box open on top: outer faces (no lid), inner walls and floor, and the rim.
pub fn open_box(size: [f64; 3], wall: f64) -> MeshData {
    let o = size.map(|s| 0.5 * s);
    let w = clamp_wall(wall, &size);
    let (ix, iy, floor) = (o[0] - w, o[1] - w, -o[2] + w);
    let mut m = MeshData::default();
    m.box_faces(
        [-o[0], -o[1], -o[2]],
        o,
        [true, true, true, true, true, false],
        1.0,
    );
    m.box_faces(
        [-ix, -iy, floor],
        [ix, iy, o[2]],
        [true, true, true, true, true, false],
        -1.0,
    );
    let z = o[2];
    let up = [0.0, 0.0, 1.0];
    m.quad(
        [
            [ix, -o[1], z],
            [o[0], -o[1], z],
            [o[0], o[1], z],
            [ix, o[1], z],
        ],
        up,
    );
    m.quad(
        [
            [-o[0], -o[1], z],
            [-ix, -o[1], z],
            [-ix, o[1], z],
            [-o[0], o[1], z],
        ],
        up,
    );
    m.quad(
        [[-ix, iy, z], [ix, iy, z], [ix, o[1], z], [-ix, o[1], z]],
        up,
    );
    m.quad(
        [[-ix, -o[1], z], [ix, -o[1], z], [ix, -iy, z], [-ix, -iy, z]],
        up,
    );
    m
}

/// A cylinder open on top: outer wall and bottom, inner wall and floor, and the rim.
pub fn open_cylinder(radius: f64, length: f64, wall: f64) -> MeshData {
    let w = clamp_wall(wall, &[2.0 * radius, length]);
    let h = 0.5 * length;
    let mut m = MeshData::default();
    m.tube(radius, -h, h, 1.0);
    m.annulus(0.0, radius, -h, -1.0);
    m.tube(radius - w, -h + w, h, -1.0);
    m.annulus(0.0, radius - w, -h + w, 1.0);
    m.annulus(radius - w, radius, h, 1.0);
    m
}

/// A mesh read from a file; vertex normals are made (area-weighted) when the file has none.
/// Triangles that refer to missing vertices are left out.
pub fn from_triangle_mesh(t: &TriangleMesh) -> MeshData {
    let n = t.vertices.len();
    let valid: Vec<[u32; 3]> = t
        .triangles
        .iter()
        .filter(|tri| tri.iter().all(|&i| (i as usize) < n))
        .copied()
        .collect();
    let normals = if t.normals.len() == t.vertices.len() {
        t.normals.iter().map(|n| n.map(f64::from)).collect()
    } else {
        let mut acc = vec![[0.0f64; 3]; n];
        for tri in &valid {
            let [a, b, c] = tri.map(|i| t.vertices[i as usize].map(f64::from));
            let (u, v) = (sub(b, a), sub(c, a));
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            for &i in tri {
                for k in 0..3 {
                    acc[i as usize][k] += n[k];
                }
            }
        }
        acc
    };
    let mut m = MeshData::default();
    for (p, n) in t.vertices.iter().zip(normals) {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        // A vertex of degenerate triangles only has no direction; any unit normal will do.
        let n = if len > 1e-12 && len.is_finite() {
            n.map(|x| x / len)
        } else {
            [0.0, 0.0, 1.0]
        };
        m.vertex(p.map(f64::from), n);
    }
    m.indices = valid.into_iter().flatten().collect();
    m
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// A square in the z = 0 plane, `half` metres from the origin to each side, facing up.
pub fn floor_quad(half: f64) -> MeshData {
    let mut m = MeshData::default();
    m.quad(
        [
            [-half, -half, 0.0],
            [half, -half, 0.0],
            [half, half, 0.0],
            [-half, half, 0.0],
        ],
        [0.0, 0.0, 1.0],
    );
    m
}

/// The tessellation of an item shape.
pub fn tessellate(shape: &ItemShape) -> MeshData {
    match shape {
        ItemShape::Box { size } => box_mesh(*size),
        ItemShape::Cylinder { radius, length } => cylinder(*radius, *length),
        ItemShape::Capsule { radius, length } => capsule(*radius, *length),
        ItemShape::Sphere { radius } => sphere(*radius, ROUND_SEGMENTS, 12),
        ItemShape::OpenBox { size, wall } => open_box(*size, *wall),
        ItemShape::OpenCylinder {
            radius,
            length,
            wall,
        } => open_cylinder(*radius, *length, *wall),
        ItemShape::Mesh(t) => from_triangle_mesh(t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(m: &MeshData) {
        assert!(!m.indices.is_empty());
        assert_eq!(m.indices.len() % 3, 0);
        assert!(m.indices.iter().all(|&i| (i as usize) < m.vertices.len()));
        for v in &m.vertices {
            let n = v.normal;
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-5, "{n:?}");
        }
    }

    #[test]
    fn shapes_are_well_formed_and_sized() {
        let all = [
            box_mesh([0.1, 0.2, 0.3]),
            cylinder(0.05, 0.2),
            capsule(0.05, 0.2),
            sphere(0.1, 16, 8),
            open_box([0.3, 0.2, 0.02], 0.004),
            open_cylinder(0.07, 0.06, 0.004),
            floor_quad(3.0),
        ];
        for m in &all {
            check(m);
        }
        let zmax = |m: &MeshData| {
            m.vertices
                .iter()
                .map(|v| v.position[2])
                .fold(f32::MIN, f32::max)
        };
        assert!((zmax(&all[2]) - 0.15).abs() < 1e-6, "capsule top");
        assert!((zmax(&all[1]) - 0.1).abs() < 1e-6);
        // An open box has no face at its top covering the cavity: no up-facing vertex over
        // the centre at the rim height.
        let lid = all[4]
            .vertices
            .iter()
            .any(|v| v.position == [0.0, 0.0, 0.01]);
        assert!(!lid);
    }

    #[test]
    fn file_meshes_get_normals() {
        let t = TriangleMesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: Vec::new(),
            triangles: vec![[0, 1, 2], [0, 1, 9]],
        };
        let m = from_triangle_mesh(&t);
        check(&m);
        assert_eq!(m.indices.len(), 3, "the broken triangle is dropped");
        assert_eq!(m.vertices[0].normal, [0.0, 0.0, 1.0]);
    }
}
