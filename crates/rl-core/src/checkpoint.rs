//! Atomic file writing, safetensors / JSON helpers and checksummed folders for checkpoints.

use std::collections::BTreeMap;
#[cfg(feature = "nn")]
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[cfg(feature = "nn")]
use candle_core::{Device, Tensor};
#[cfg(feature = "nn")]
use candle_nn::VarMap;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `path` atomically: `write` fills a temporary file next to it, which is synced and then
/// renamed over `path`, so a crash never leaves a half-written file under the final name.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = tmp_path(path);
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    write(&mut f).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value)?;
    write_atomic(path, |w| w.write_all(&bytes))
}

/// Reads JSON from `path`; errors name the file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|source| Error::JsonFile {
        path: path.into(),
        source,
    })
}

/// The file in a checkpoint or model folder that lists every other file with its size and
/// CRC-32, written last and checked by [`verify_manifest`] before anything is loaded.
pub const MANIFEST: &str = "manifest.json";

/// One file's size and checksum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileSum {
    /// Length, bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) of the contents.
    pub crc32: u32,
}

impl FileSum {
    /// The size and checksum of `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        FileSum {
            bytes: bytes.len() as u64,
            crc32: crc32fast::hash(bytes),
        }
    }

    /// The size and checksum of the file at `path`.
    pub fn of_file(path: &Path) -> Result<Self> {
        let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut h = crc32fast::Hasher::new();
        let mut buf = vec![0u8; 1 << 20];
        let mut bytes = 0u64;
        loop {
            let n = std::io::Read::read(&mut f, &mut buf).map_err(|e| Error::io(path, e))?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
            bytes += n as u64;
        }
        Ok(FileSum {
            bytes,
            crc32: h.finalize(),
        })
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: String,
    /// Path relative to the folder (`/`-separated) to its sum.
    files: BTreeMap<String, FileSum>,
}

const MANIFEST_FORMAT: &str = "veer manifest v1";

/// Every regular file under `dir` (recursively) but the manifest, by relative path.
fn folder_files(dir: &Path) -> Result<BTreeMap<String, PathBuf>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![(dir.to_path_buf(), String::new())];
    while let Some((d, rel)) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))? {
            let e = e.map_err(|e| Error::io(&d, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            let rel = if rel.is_empty() {
                name
            } else {
                format!("{rel}/{name}")
            };
            let kind = e.file_type().map_err(|e| Error::io(&path, e))?;
            if kind.is_dir() {
                stack.push((path, rel));
            } else if rel != MANIFEST {
                out.insert(rel, path);
            }
        }
    }
    Ok(out)
}

/// Writes [`MANIFEST`] into `dir`: the size and CRC-32 of every other file under it.
pub fn write_manifest(dir: &Path) -> Result<()> {
    let files = folder_files(dir)?
        .into_iter()
        .map(|(rel, path)| Ok((rel, FileSum::of_file(&path)?)))
        .collect::<Result<_>>()?;
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        files,
    };
    write_json(&dir.join(MANIFEST), &m)
}

/// Checks `dir` against its [`MANIFEST`]: every listed file present with its size and CRC-32,
/// and no other file. A folder without a manifest, or with any difference, is a
/// [`Error::BadCheckpoint`] naming the file.
pub fn verify_manifest(dir: &Path) -> Result<()> {
    let bad = |path: PathBuf, reason: String| Error::BadCheckpoint { path, reason };
    let mpath = dir.join(MANIFEST);
    if !mpath.is_file() {
        return Err(bad(
            mpath,
            "missing: the folder has no checksums (incomplete, or written by an older veer)".into(),
        ));
    }
    let m: Manifest = read_json(&mpath)?;
    if m.format != MANIFEST_FORMAT {
        return Err(bad(mpath, format!("unknown format {:?}", m.format)));
    }
    let present = folder_files(dir)?;
    for (rel, sum) in &m.files {
        let path = dir.join(rel);
        if !present.contains_key(rel) {
            return Err(bad(path, "listed in the manifest but missing".into()));
        }
        let got = FileSum::of_file(&path)?;
        if got != *sum {
            return Err(bad(
                path,
                format!(
                    "damaged: {} bytes with CRC-32 {:08x}, the manifest says {} bytes with {:08x}",
                    got.bytes, got.crc32, sum.bytes, sum.crc32
                ),
            ));
        }
    }
    if let Some(rel) = present.keys().find(|k| !m.files.contains_key(*k)) {
        return Err(bad(dir.join(rel), "not listed in the manifest".into()));
    }
    Ok(())
}

/// Writes named tensors as a safetensors file, atomically.
#[cfg(feature = "nn")]
pub fn save_tensors(path: &Path, tensors: &HashMap<String, Tensor>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = tmp_path(path);
    candle_core::safetensors::save(tensors, &tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Reads a safetensors file onto `device`.
#[cfg(feature = "nn")]
pub fn load_tensors(path: &Path, device: &Device) -> Result<HashMap<String, Tensor>> {
    if !path.exists() {
        return Err(Error::BadCheckpoint {
            path: path.into(),
            reason: "file not found".into(),
        });
    }
    candle_core::safetensors::load(path, device).map_err(|e| Error::BadCheckpoint {
        path: path.into(),
        reason: e.to_string(),
    })
}

/// Writes the variables of `varmap` to a safetensors file, atomically.
#[cfg(feature = "nn")]
pub fn save_varmap(varmap: &VarMap, path: &Path) -> Result<()> {
    let tensors = crate::nn::sorted_vars(varmap)?
        .into_iter()
        .map(|(k, v)| (k, v.as_tensor().clone()))
        .collect();
    save_tensors(path, &tensors)
}

/// Loads a safetensors file into the variables of `varmap`, which must hold exactly the names
/// and shapes of the file (unlike `VarMap::load`, a missing or extra name is an error).
#[cfg(feature = "nn")]
pub fn load_varmap(varmap: &VarMap, path: &Path) -> Result<()> {
    let vars = crate::nn::sorted_vars(varmap)?;
    let device = vars
        .first()
        .map(|(_, v)| v.device().clone())
        .unwrap_or(Device::Cpu);
    let tensors = load_tensors(path, &device)?;
    if tensors.len() != vars.len() {
        return Err(Error::BadCheckpoint {
            path: path.into(),
            reason: format!(
                "file holds {} tensors, the model {}",
                tensors.len(),
                vars.len()
            ),
        });
    }
    for (name, var) in &vars {
        let t = tensors.get(name).ok_or_else(|| Error::BadCheckpoint {
            path: path.into(),
            reason: format!("missing tensor {name}"),
        })?;
        if t.shape() != var.shape() || t.dtype() != var.dtype() {
            return Err(Error::BadCheckpoint {
                path: path.into(),
                reason: format!(
                    "{name}: file {:?} {:?}, model {:?} {:?}",
                    t.shape(),
                    t.dtype(),
                    var.shape(),
                    var.dtype()
                ),
            });
        }
        var.set(t)?;
    }
    Ok(())
}
