//! Atomic file writing and safetensors / JSON helpers for checkpoints.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::Serialize;
use serde::de::DeserializeOwned;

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

/// Reads JSON from `path`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(serde_json::from_slice(&bytes)?)
}

/// Writes named tensors as a safetensors file, atomically.
pub fn save_tensors(path: &Path, tensors: &HashMap<String, Tensor>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = tmp_path(path);
    candle_core::safetensors::save(tensors, &tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Reads a safetensors file onto `device`.
pub fn load_tensors(path: &Path, device: &Device) -> Result<HashMap<String, Tensor>> {
    if !path.exists() {
        return Err(Error::BadCheckpoint {
            path: path.into(),
            reason: "file not found".into(),
        });
    }
    Ok(candle_core::safetensors::load(path, device)?)
}

/// Writes the variables of `varmap` to a safetensors file, atomically.
pub fn save_varmap(varmap: &VarMap, path: &Path) -> Result<()> {
    let tensors = crate::nn::sorted_vars(varmap)?
        .into_iter()
        .map(|(k, v)| (k, v.as_tensor().clone()))
        .collect();
    save_tensors(path, &tensors)
}

/// Loads a safetensors file into the variables of `varmap`, which must hold exactly the names
/// and shapes of the file (unlike `VarMap::load`, a missing or extra name is an error).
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
