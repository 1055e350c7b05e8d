//! Named-tensor checkpoint I/O: copies with shape checks, variables under a prefix, the finiteness
//! check, and tensor files.

use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use tch::Tensor;

use super::TensorMap;

/// Copies the checkpoint tensor `key` into `dst`, requiring the same shape.
pub fn copy_checked(dst: &Tensor, tensors: &TensorMap, key: &str) -> Result<()> {
    let src = tensors
        .get(key)
        .ok_or_else(|| anyhow!("checkpoint lacks tensor {key}"))?;
    ensure!(
        src.size() == dst.size(),
        "checkpoint tensor {key} has shape {:?}, expected {:?}",
        src.size(),
        dst.size()
    );
    tch::no_grad(|| {
        let mut d = dst.shallow_clone();
        d.copy_(&src.to_kind(dst.kind()));
    });
    Ok(())
}

/// Puts every variable of `vars` under `prefix` into `out`.
pub fn export_variables(vars: &TensorMap, prefix: &str, out: &mut Vec<(String, Tensor)>) {
    for (name, t) in vars {
        out.push((format!("{prefix}.{name}"), t.shallow_clone()));
    }
}

/// Restores every variable of `vars` from `prefix.name` in `tensors`.
pub fn import_variables(vars: &TensorMap, prefix: &str, tensors: &TensorMap) -> Result<()> {
    for (name, t) in vars {
        copy_checked(t, tensors, &format!("{prefix}.{name}"))?;
    }
    Ok(())
}

/// True when every variable is finite (the NaN guard's check after an update).
pub fn all_finite(vars: &TensorMap) -> bool {
    tch::no_grad(|| {
        vars.values()
            .all(|t| t.isfinite().all().int64_value(&[]) != 0)
    })
}

pub fn save_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    Tensor::save_multi(tensors, path)
        .with_context(|| format!("writing tensors to {}", path.display()))
}

pub fn load_tensors(path: &Path) -> Result<TensorMap> {
    if !path.exists() {
        bail!("checkpoint file {} does not exist", path.display());
    }
    let list = Tensor::load_multi(path).map_err(|e| {
        anyhow!(
            "checkpoint file {} cannot be read (corrupt?): {e}",
            path.display()
        )
    })?;
    Ok(list.into_iter().collect())
}
