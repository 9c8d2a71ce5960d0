use super::Site;
use crate::wind::hawkins;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the hawkins site is, wherever it is loaded or imported from.
pub const HAWKINS_DESCRIPTION: &str = "external CFD map of the CVaR energy-risk paper's case \
     study (CMU AirLab, BSD-4-Clause): one horizontal slice, 36 inlet directions, 10 m grid";

/// Failure to load a site that was asked for.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    #[error("site '{name}' at {path}: {reason}")]
    Load {
        name: String,
        path: PathBuf,
        reason: String,
    },
}

/// The sites a process knows, loaded once.
#[derive(Debug, Clone, Default)]
pub struct SiteCatalog {
    sites: BTreeMap<String, Arc<Site>>,
}

impl SiteCatalog {
    /// Loads the sites found under a data directory (the layout of `../shared/data`):
    /// `windfields/hawkins/` becomes site `hawkins`. A missing directory gives an empty
    /// catalogue; a present but broken one is an error.
    pub fn load_data_dir(data_dir: &Path) -> Result<Self, CatalogError> {
        let mut cat = Self::default();
        let dir = data_dir.join("windfields").join("hawkins");
        if dir.join("dataset_hawkins.npy").is_file() {
            let map = hawkins::read_hawkins(&dir).map_err(|e| CatalogError::Load {
                name: "hawkins".into(),
                path: dir.clone(),
                reason: e.to_string(),
            })?;
            cat.insert(Site {
                name: "hawkins".into(),
                description: HAWKINS_DESCRIPTION.into(),
                field: Arc::new(map.field),
                geo_origin: None,
                buildings: Vec::new(),
            });
        }
        Ok(cat)
    }

    /// The sites of a data directory plus every site folder (with a `site.json`) under
    /// `windfields_dir` (the repository's `windfields/`).
    pub fn load(data_dir: &Path, windfields_dir: &Path) -> Result<Self, CatalogError> {
        let mut cat = Self::load_data_dir(data_dir)?;
        let Ok(entries) = std::fs::read_dir(windfields_dir) else {
            return Ok(cat);
        };
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("site.json").is_file())
            .collect();
        dirs.sort();
        for dir in dirs {
            let site = super::format::load_site_dir(&dir).map_err(|e| CatalogError::Load {
                name: dir
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
                path: dir.clone(),
                reason: e.to_string(),
            })?;
            cat.insert(site);
        }
        Ok(cat)
    }

    /// Adds or replaces a site.
    pub fn insert(&mut self, site: Site) {
        self.sites.insert(site.name.clone(), Arc::new(site));
    }

    /// The site of that name.
    pub fn get(&self, name: &str) -> Option<Arc<Site>> {
        self.sites.get(name).cloned()
    }

    /// Names in order.
    pub fn names(&self) -> Vec<String> {
        self.sites.keys().cloned().collect()
    }
}
