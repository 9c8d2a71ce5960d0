//! The folders a catalogue is made of (site folders, vehicle packages): the subfolders of a root
//! that hold a given manifest, hidden ones (a build's or an install's staging folder) left out.

use std::path::{Path, PathBuf};

/// The folders under `root` with a file `manifest`, not hidden, sorted; none for a missing root.
pub fn with_manifest(root: &Path, manifest: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(root) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .filter(|p| p.join(manifest).is_file())
        .collect();
    dirs.sort();
    dirs
}
