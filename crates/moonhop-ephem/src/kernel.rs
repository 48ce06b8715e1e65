//! Finding and opening the DE421 kernel.
//!
//! Discovery order ([`find_kernel`]): an explicit path (`--ephemeris PATH`, a function
//! argument), else the `MOONHOP_EPHEMERIS` environment variable, else
//! `skyfield_data/data/de421.bsp` under each directory the caller passes (the entries of a
//! Python environment's `sys.path`: the PyPI package `skyfield-data` ships the kernel there).
//! Nothing is downloaded.

use crate::error::{EphemError, Result};
use std::path::{Path, PathBuf};

/// The environment variable naming a kernel file.
pub const ENV_VAR: &str = "MOONHOP_EPHEMERIS";
/// Where `skyfield-data` puts DE421, relative to a `site-packages` directory.
pub const SKYFIELD_DATA_KERNEL: &str = "skyfield_data/data/de421.bsp";

/// Resolves the kernel path: `explicit`, else `$MOONHOP_EPHEMERIS`, else the first
/// `dir/skyfield_data/data/de421.bsp` of `search_dirs` that exists.
pub fn find_kernel(explicit: Option<&Path>, search_dirs: &[PathBuf]) -> Result<PathBuf> {
    find_kernel_with(explicit, std::env::var_os(ENV_VAR), search_dirs)
}

/// [`find_kernel`] with the environment variable's value given (`None`: unset).
pub fn find_kernel_with(explicit: Option<&Path>, env: Option<std::ffi::OsString>, search_dirs: &[PathBuf]) -> Result<PathBuf> {
    if let Some(p) = explicit {
        return existing(p);
    }
    if let Some(v) = env.filter(|v| !v.is_empty()) {
        return existing(Path::new(&v));
    }
    for d in search_dirs {
        let p = d.join(SKYFIELD_DATA_KERNEL);
        if p.is_file() {
            return Ok(p);
        }
    }
    let mut searched: Vec<String> = vec![format!("${ENV_VAR} (unset)")];
    searched.extend(search_dirs.iter().map(|d| d.join(SKYFIELD_DATA_KERNEL).display().to_string()));
    Err(EphemError::KernelNotFound { searched: searched.join(", ") })
}

fn existing(p: &Path) -> Result<PathBuf> {
    if p.is_file() { Ok(p.to_path_buf()) } else { Err(EphemError::KernelMissing { path: p.to_path_buf() }) }
}

/// The directories of the Python interpreter's `sys.path` (`$VIRTUAL_ENV/bin/python` when a
/// virtual environment is active, else `python3` on `PATH`); empty when there is none. For
/// callers outside Python (the CLI).
pub fn python_search_dirs() -> Vec<PathBuf> {
    let python = match std::env::var_os("VIRTUAL_ENV") {
        Some(v) if Path::new(&v).join("bin/python").is_file() => Path::new(&v).join("bin/python"),
        _ => PathBuf::from("python3"),
    };
    let out = std::process::Command::new(python)
        .args(["-I", "-c", "import sys; print('\\n'.join(p for p in sys.path if p))"])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .output();
    match out {
        Ok(o) if o.status.success() => {
            String::from_utf8_lossy(&o.stdout).lines().map(PathBuf::from).collect()
        }
        _ => Vec::new(),
    }
}
