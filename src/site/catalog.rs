use super::Site;
use crate::wind::hawkins;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

/// What the hawkins site is, wherever it is loaded or imported from.
pub const HAWKINS_DESCRIPTION: &str = "external CFD map of the CVaR energy-risk paper's case \
     study (CMU AirLab, BSD-4-Clause): one horizontal slice, 36 inlet directions, 10 m grid";

/// Failure to load a site that was asked for.
#[derive(Debug, thiserror::Error)]
#[error("site '{name}' at {}: {source}", .path.display())]
pub struct CatalogError {
    pub name: String,
    pub path: PathBuf,
    #[source]
    pub source: LoadError,
}

/// Why a site's folder did not load.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Hawkins(#[from] hawkins::HawkinsError),
    #[error(transparent)]
    Site(#[from] super::format::FormatError),
}

/// A loaded site and the folder it came from (none for the data directory's hawkins map).
#[derive(Debug, Clone)]
struct Entry {
    site: Arc<Site>,
    dir: Option<PathBuf>,
}

/// The sites a process knows. Shared behind `Arc` and changed in place: a site built while
/// the service runs is added with [`Self::insert`], and one that another process wrote into
/// the windfields folder (a replica on a shared volume) is loaded on its first request, so
/// neither needs a restart. Readers hold the lock only to clone an `Arc`.
#[derive(Debug, Default)]
pub struct SiteCatalog {
    sites: RwLock<BTreeMap<String, Entry>>,
    /// Where site folders live and new ones are written.
    windfields_dir: Option<PathBuf>,
}

impl SiteCatalog {
    /// Loads the sites found under a data directory (the layout of `../shared/data`):
    /// `windfields/hawkins/` becomes site `hawkins`. A missing directory gives an empty
    /// catalogue; a present but broken one is an error.
    pub fn load_data_dir(data_dir: &Path) -> Result<Self, CatalogError> {
        let cat = Self::default();
        let dir = hawkins::dir_in(data_dir);
        if hawkins::holds_map(&dir) {
            let map = hawkins::read_hawkins(&dir).map_err(|e| CatalogError {
                name: "hawkins".into(),
                path: dir.clone(),
                source: e.into(),
            })?;
            cat.insert(
                Site {
                    name: "hawkins".into(),
                    description: HAWKINS_DESCRIPTION.into(),
                    field: Arc::new(map.field),
                    geo_origin: None,
                    buildings: Vec::new(),
                },
                None,
            );
        }
        Ok(cat)
    }

    /// The sites of a data directory plus every site folder (with a `site.json`) under
    /// `windfields_dir` (the repository's `windfields/`), which is also where
    /// [`Self::site_dir`] puts new sites. Hidden folders (a build's `.building-*` staging
    /// folder left by a crash) are not sites.
    pub fn load(data_dir: &Path, windfields_dir: &Path) -> Result<Self, CatalogError> {
        let mut cat = Self::load_data_dir(data_dir)?;
        cat.windfields_dir = Some(windfields_dir.to_path_buf());
        for dir in site_folders(windfields_dir) {
            let site = load_dir(&dir)?;
            cat.insert(site, Some(dir));
        }
        Ok(cat)
    }

    /// Loads the site folders that appeared in the windfields folder since (built by another
    /// process on a shared volume); a folder that does not load is logged and skipped. Returns
    /// how many were added.
    pub fn discover(&self) -> usize {
        let Some(root) = self.windfields_dir.as_deref() else {
            return 0;
        };
        let known: Vec<PathBuf> = self.read().values().filter_map(|e| e.dir.clone()).collect();
        let mut added = 0;
        for dir in site_folders(root)
            .into_iter()
            .filter(|d| !known.contains(d))
        {
            match load_dir(&dir) {
                Ok(site) => {
                    tracing::info!(site = %site.name, dir = %dir.display(), "site folder found and loaded");
                    self.insert(site, Some(dir));
                    added += 1;
                }
                Err(e) => tracing::warn!(error = %e, "site folder present but not loadable"),
            }
        }
        added
    }

    /// Adds or replaces a site; `dir` is its folder, if it has one.
    pub fn insert(&self, site: Site, dir: Option<PathBuf>) {
        let entry = Entry {
            site: Arc::new(site),
            dir,
        };
        self.write().insert(entry.site.name.clone(), entry);
    }

    /// The site of that name; one not loaded yet whose folder exists in the windfields
    /// folder (written by another process) is loaded now. A folder that does not load is
    /// logged and the site stays unknown.
    pub fn get(&self, name: &str) -> Option<Arc<Site>> {
        if let Some(e) = self.read().get(name) {
            return Some(e.site.clone());
        }
        let dir = self.site_dir(name)?;
        if !dir.join("site.json").is_file() {
            return None;
        }
        match load_dir(&dir) {
            Ok(site) => {
                tracing::info!(site = name, dir = %dir.display(), "site folder found and loaded");
                self.insert(site, Some(dir));
                self.read().get(name).map(|e| e.site.clone())
            }
            Err(e) => {
                tracing::warn!(site = name, error = %e, "site folder present but not loadable");
                None
            }
        }
    }

    /// The folder a site was loaded from, if it has one.
    pub fn dir_of(&self, name: &str) -> Option<PathBuf> {
        self.read().get(name).and_then(|e| e.dir.clone())
    }

    /// Where the folder of a site of this name is, or would be written: under the windfields
    /// folder. `None` for a catalogue without one, or a name that is no plain folder name.
    pub fn site_dir(&self, name: &str) -> Option<PathBuf> {
        let plain = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        plain.then(|| self.windfields_dir.as_ref().map(|d| d.join(name)))?
    }

    /// The windfields folder, if the catalogue has one.
    pub fn windfields_dir(&self) -> Option<&Path> {
        self.windfields_dir.as_deref()
    }

    /// Whether a site of this name is loaded or has a folder in the windfields folder.
    pub fn contains(&self, name: &str) -> bool {
        self.read().contains_key(name)
            || self
                .site_dir(name)
                .is_some_and(|d| d.join("site.json").is_file())
    }

    /// Names in order.
    pub fn names(&self) -> Vec<String> {
        self.read().keys().cloned().collect()
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Entry>> {
        // A panic while holding the lock cannot leave the map half-written (inserts are one
        // call), so a poisoned lock is still a consistent map.
        self.sites.read().unwrap_or_else(|p| p.into_inner())
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, BTreeMap<String, Entry>> {
        self.sites.write().unwrap_or_else(|p| p.into_inner())
    }
}

/// The folders under `root` with a `site.json`, hidden ones left out, sorted.
fn site_folders(root: &Path) -> Vec<PathBuf> {
    crate::folders::with_manifest(root, "site.json")
}

fn load_dir(dir: &Path) -> Result<Site, CatalogError> {
    super::format::load_site_dir(dir).map_err(|e| CatalogError {
        name: dir
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
        path: dir.to_path_buf(),
        source: e.into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("windfields")
    }

    fn copy_campus_into(dir: &Path) {
        std::fs::create_dir_all(dir).unwrap();
        for f in std::fs::read_dir(shipped().join("campus")).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
        }
    }

    #[test]
    fn a_folder_written_after_loading_is_found_on_first_request_or_by_a_scan() {
        let dir = std::env::temp_dir().join(format!("catalog-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let cat = SiteCatalog::load(&dir.join("no-data"), &dir).unwrap();
        let scanning = SiteCatalog::load(&dir.join("no-data"), &dir).unwrap();
        assert!(cat.names().is_empty() && cat.get("campus").is_none());
        assert!(!cat.contains("campus"));
        // A staging folder (a build that crashed before its rename) is no site.
        copy_campus_into(&dir.join(".building-campus-1"));
        assert_eq!(scanning.discover(), 0);
        assert!(!cat.contains("campus") && cat.get("campus").is_none());
        // Another process writes the folder (as a build on a shared volume does).
        let copy = dir.join("campus");
        copy_campus_into(&copy);
        assert!(cat.contains("campus"));
        let site = cat.get("campus").expect("loaded on first request");
        assert_eq!(site.name, "campus");
        assert_eq!(cat.names(), ["campus"]);
        assert_eq!(cat.dir_of("campus"), Some(copy));
        assert_eq!(scanning.discover(), 1);
        assert_eq!(scanning.names(), ["campus"]);
        assert_eq!(scanning.discover(), 0, "loaded once");
        assert_eq!(
            SiteCatalog::load(&dir.join("no-data"), &dir)
                .unwrap()
                .names(),
            ["campus"]
        );
        // Names that are not plain folder names never reach the file system.
        assert_eq!(cat.site_dir("../campus"), None);
        assert_eq!(cat.site_dir(""), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
