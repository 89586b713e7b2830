//! Minimal mesh readers (vertices only) for convex hulls: binary and ASCII STL, Wavefront OBJ.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use crate::{CollisionError, Result};

/// Resolves a URDF mesh file name against the URDF's folder.
///
/// `file://` prefixes are stripped; `package://` names cannot be resolved without a ROS
/// package path and return [`CollisionError::Unsupported`].
pub(crate) fn resolve(link: &str, filename: &str, source_dir: Option<&Path>) -> Result<PathBuf> {
    if filename.starts_with("package://") {
        return Err(CollisionError::Unsupported {
            link: link.to_string(),
            what: format!("mesh `{filename}` uses a ROS package:// path"),
            hint: "rewrite the path relative to the URDF file, or replace the mesh with primitives",
        });
    }
    let name = filename.strip_prefix("file://").unwrap_or(filename);
    let p = PathBuf::from(name);
    Ok(match (p.is_absolute(), source_dir) {
        (false, Some(dir)) => dir.join(p),
        _ => p,
    })
}

/// Reads the vertices of an STL or OBJ file.
pub(crate) fn read_vertices(link: &str, path: &Path) -> Result<Vec<Point3<f64>>> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let io = |source| CollisionError::MeshIo {
        path: path.to_path_buf(),
        source,
    };
    match ext.as_str() {
        "stl" => {
            let bytes = std::fs::read(path).map_err(io)?;
            parse_stl(&bytes).map_err(|reason| CollisionError::MeshParse {
                path: path.to_path_buf(),
                reason,
            })
        }
        "obj" => {
            let text = std::fs::read_to_string(path).map_err(io)?;
            parse_obj(&text).map_err(|reason| CollisionError::MeshParse {
                path: path.to_path_buf(),
                reason,
            })
        }
        _ => Err(CollisionError::Unsupported {
            link: link.to_string(),
            what: format!("mesh format `{}`", path.display()),
            hint: "convert the mesh to STL or OBJ, or replace it with primitives (sphere, box, cylinder, capsule)",
        }),
    }
}

fn parse_stl(bytes: &[u8]) -> std::result::Result<Vec<Point3<f64>>, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if 84 + 50 * n == bytes.len() {
            let mut out = Vec::with_capacity(3 * n);
            for t in 0..n {
                let base = 84 + 50 * t + 12;
                for v in 0..3 {
                    let o = base + 12 * v;
                    let f = |k: usize| {
                        let i = o + 4 * k;
                        f64::from(f32::from_le_bytes([
                            bytes[i],
                            bytes[i + 1],
                            bytes[i + 2],
                            bytes[i + 3],
                        ]))
                    };
                    out.push(Point3::new(f(0), f(1), f(2)));
                }
            }
            return Ok(out);
        }
    }
    let text = std::str::from_utf8(bytes)
        .map_err(|_| "neither a binary STL (size mismatch) nor ASCII text".to_string())?;
    let mut out = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if it.next() == Some("vertex") {
            out.push(parse_xyz(&mut it).ok_or_else(|| format!("bad vertex line `{line}`"))?);
        }
    }
    if out.is_empty() {
        return Err("no vertices".into());
    }
    Ok(out)
}

fn parse_xyz<'a>(it: &mut impl Iterator<Item = &'a str>) -> Option<Point3<f64>> {
    let x = it.next()?.parse().ok()?;
    let y = it.next()?.parse().ok()?;
    let z = it.next()?.parse().ok()?;
    Some(Point3::new(x, y, z))
}

fn parse_obj(text: &str) -> std::result::Result<Vec<Point3<f64>>, String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if it.next() == Some("v") {
            out.push(parse_xyz(&mut it).ok_or_else(|| format!("bad vertex line `{line}`"))?);
        }
    }
    if out.is_empty() {
        return Err("no vertices".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_and_ascii_stl() {
        let v = parse_obj("# c\nv 0 0 0\nv 1 0 0\nvn 0 0 1\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(v.len(), 3);
        let s = "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid a\n";
        assert_eq!(parse_stl(s.as_bytes()).unwrap().len(), 3);
        assert!(parse_obj("nothing").is_err());
    }

    #[test]
    fn binary_stl() {
        let mut b = vec![0u8; 80];
        b.extend_from_slice(&1u32.to_le_bytes());
        for f in [
            0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ] {
            b.extend_from_slice(&f.to_le_bytes());
        }
        b.extend_from_slice(&[0, 0]);
        let v = parse_stl(&b).unwrap();
        assert_eq!(v.len(), 3);
        assert_eq!(v[1], Point3::new(1.0, 0.0, 0.0));
    }
}
