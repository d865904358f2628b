//! Mesh files of link visuals (STL, OBJ, COLLADA), read with mesh-loader for rendering.
//! Kinematics never needs them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::model::{Robot, RobotError, Shape};

/// A triangle mesh in the mesh file's own frame, scaled as the URDF asks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<[f32; 3]>,
    /// One normal per vertex when the file has them (empty otherwise).
    pub normals: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Reads a mesh file (format from the extension: .stl, .obj, .dae), all its parts merged.
pub fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<TriangleMesh, RobotError> {
    let fail = |message: String| RobotError::Invalid {
        path: path.to_path_buf(),
        element: "mesh".into(),
        message,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("stl" | "obj" | "dae")) {
        return Err(fail(
            "unsupported mesh format (STL, OBJ and COLLADA .dae are read)".into(),
        ));
    }
    let bytes = crate::fsutil::read_input(path, crate::limits::MESH)
        .map_err(|e| fail(e.source.to_string()))?;
    if ext.as_deref() == Some("dae") {
        // mesh-loader walks COLLADA's node tree recursively.
        let text = String::from_utf8_lossy(&bytes);
        super::model::check_depth(&text, crate::limits::MESH_XML_DEPTH).map_err(fail)?;
    }
    // An OBJ's material library is read with the same checks.
    let reader = |p: &Path| {
        crate::fsutil::read_input(p, crate::limits::MESH)
            .map_err(|e| std::io::Error::new(e.source.kind(), e.to_string()))
    };
    let scene = mesh_loader::Loader::default()
        .merge_meshes(true)
        .load_from_slice_with_reader(&bytes, path, reader)
        .map_err(|e| fail(format!("cannot read the mesh: {e}")))?;
    let mut out = TriangleMesh::default();
    for mesh in scene.meshes {
        let base = out.vertices.len() as u32;
        let has_normals = mesh.normals.len() == mesh.vertices.len();
        out.vertices.extend(mesh.vertices.iter().map(|v| {
            [
                (v[0] as f64 * scale[0]) as f32,
                (v[1] as f64 * scale[1]) as f32,
                (v[2] as f64 * scale[2]) as f32,
            ]
        }));
        if has_normals {
            out.normals.extend_from_slice(&mesh.normals);
        }
        for f in &mesh.faces {
            if f.iter().any(|&i| i as usize >= mesh.vertices.len()) {
                return Err(fail("a face refers to a vertex that does not exist".into()));
            }
            out.triangles.push([base + f[0], base + f[1], base + f[2]]);
        }
    }
    if out.normals.len() != out.vertices.len() {
        out.normals.clear();
    }
    if out.triangles.is_empty() {
        return Err(fail("the mesh has no triangles".into()));
    }
    if out.vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(fail(
            "the mesh has a vertex that is not a finite number".into(),
        ));
    }
    Ok(out)
}

impl Robot {
    /// Loads every visual mesh, keyed by its resolved path. A mesh that could not be found or
    /// read is an error naming the link and the file.
    pub fn load_meshes(&self) -> Result<BTreeMap<PathBuf, TriangleMesh>, RobotError> {
        let mut meshes = BTreeMap::new();
        for link in &self.links {
            for visual in &link.visuals {
                let Shape::Mesh {
                    filename,
                    path,
                    scale,
                } = &visual.shape
                else {
                    continue;
                };
                let Some(path) = path else {
                    return Err(RobotError::Argument(format!(
                        "link '{}': mesh '{filename}' not found (give the folder that holds its package with --package-path)",
                        link.name
                    )));
                };
                if !meshes.contains_key(path) {
                    meshes.insert(path.clone(), load_mesh(path, *scale)?);
                }
            }
        }
        Ok(meshes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_stl_and_obj_and_rejects_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let stl = dir.path().join("tri.stl");
        std::fs::write(&stl, "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n").unwrap();
        let m = load_mesh(&stl, [2.0, 2.0, 2.0]).unwrap();
        assert_eq!(m.triangles.len(), 1);
        assert!(m.vertices.contains(&[2.0, 0.0, 0.0]));
        let obj = dir.path().join("quad.obj");
        std::fs::write(
            &obj,
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n",
        )
        .unwrap();
        assert_eq!(load_mesh(&obj, [1.0; 3]).unwrap().triangles.len(), 2);
        let bad = dir.path().join("bad.dae");
        std::fs::write(&bad, "<COLLADA><not closed").unwrap();
        let err = load_mesh(&bad, [1.0; 3]).unwrap_err().to_string();
        assert!(err.contains("bad.dae"), "{err}");
        let ply = dir.path().join("m.ply");
        std::fs::write(&ply, "ply").unwrap();
        assert!(
            load_mesh(&ply, [1.0; 3])
                .unwrap_err()
                .to_string()
                .contains("unsupported mesh format")
        );
    }
}
