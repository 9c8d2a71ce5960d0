//! Vehicles fitted from uploaded flights (`POST /v1/vehicles`). The upload is a tar archive,
//! gzip-compressed or not, of flights in the Matrice 100 CSV layout (`flight-sheet.csv`,
//! `flights/<id>.csv`, optionally `split.json`; at its top or in one folder). It is read and
//! checked at the edge ([`read_archive`], [`check_flights`]), unpacked into the vehicles folder
//! where every replica sharing that folder finds it ([`Upload::unpack`]), fitted by a job
//! (`crate::train::vehicle_fit`, in servers built with `--features train`), and the package
//! moved into the catalogue with one rename ([`install`]).

use crate::train::log_checks::{Refusal, usable_split};
use crate::train::split::{Split, make_split};
use crate::vehicle::VehicleCatalog;
use crate::vehicle::catalog::Vehicle;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use utoipa::ToSchema;

/// The upload's files, as `vehicle fit` reads them.
pub const SHEET_FILE: &str = "flight-sheet.csv";
pub const FLIGHTS_DIR: &str = "flights";
pub const SPLIT_FILE: &str = "split.json";
/// Where uploads wait for their job, in the vehicles folder (hidden: never a package).
pub const UPLOADS_DIR: &str = ".uploads";
/// Seed of the split of an upload without `split.json` (`vehicle fit`'s default).
pub const DEFAULT_SPLIT_SEED: u64 = 42;

/// What an archive may unpack to: a gzip bomb or a million tiny entries is refused while read.
#[derive(Debug, Clone, Copy)]
pub struct UploadLimits {
    pub max_unpacked_bytes: u64,
    pub max_entries: usize,
}

impl UploadLimits {
    /// Eight times the upload (CSV compresses about fourfold) and 100 000 entries.
    pub fn for_upload(max_upload_bytes: usize) -> Self {
        Self {
            max_unpacked_bytes: 8 * max_upload_bytes as u64,
            max_entries: 100_000,
        }
    }
}

/// A fit job as stored: everything the job needs, the flights in their upload folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleFitRequest {
    pub name: String,
    pub title: String,
    /// The upload's folder under [`UPLOADS_DIR`] ([`upload_key`]): a retried upload finds its
    /// folder and its job.
    pub upload: String,
    /// The split fitted and held out by, before the refused flights are taken out.
    pub split: Split,
    pub callback_url: Option<String>,
}

/// A fitted vehicle: the job's result. Its figures are `GET /v1/vehicles/{name}`'s.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleFitResult {
    /// What this result is: the job's kind (`JobResult` is told apart by it).
    #[serde(default)]
    #[schema(required = true)]
    pub kind: crate::result_kind::VehicleFitKind,
    /// What routes name it by (`"vehicle": {"name": ...}`), served from now on.
    pub vehicle: String,
    pub title: String,
    /// Flights per set (`train`, `validation`, `test`, `random`) after the refusals: fitted on
    /// the first two, replayed on all.
    pub flights: BTreeMap<String, usize>,
    /// Flights left out of every set, with the reason.
    pub refused: Vec<RefusedFlight>,
    /// The energy model its routes fly with.
    pub default_model: String,
    pub wall_time_s: f64,
    pub links: VehicleLinks,
}

/// A flight of the upload that cannot be used.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct RefusedFlight {
    /// Its file in the archive, e.g. `flights/278.csv`.
    pub file: String,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleLinks {
    /// The vehicle: its envelope, models and figures.
    pub vehicle: String,
}

impl VehicleLinks {
    pub fn of(name: &str) -> Self {
        Self {
            vehicle: format!("/v1/vehicles/{name}"),
        }
    }
}

/// The flights of an upload, read from its archive.
#[derive(Debug, Default)]
pub struct Upload {
    /// Always there in an upload [`read_archive`] gives.
    sheet: Option<Vec<u8>>,
    flights: BTreeMap<u32, Vec<u8>>,
    split: Option<Vec<u8>>,
    /// Entries that are none of the layout's files (left out).
    pub ignored: usize,
}

impl Upload {
    /// Flight ids in the archive, ascending.
    pub fn flight_ids(&self) -> Vec<u32> {
        self.flights.keys().copied().collect()
    }

    /// Writes the flights into `root/.uploads/<key>` (written beside, then renamed: a reader
    /// never sees half an upload; one already there is the same upload, another request's, and
    /// is kept). The folder, and whether this call wrote it.
    pub fn unpack(&self, root: &Path, key: &str) -> std::io::Result<(PathBuf, bool)> {
        let uploads = root.join(UPLOADS_DIR);
        let dir = uploads.join(key);
        if dir.join(SHEET_FILE).is_file() {
            return Ok((dir, false));
        }
        let partial = uploads.join(format!(".partial-{key}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&partial);
        std::fs::create_dir_all(partial.join(FLIGHTS_DIR))?;
        std::fs::write(
            partial.join(SHEET_FILE),
            self.sheet.as_deref().unwrap_or_default(),
        )?;
        if let Some(split) = &self.split {
            std::fs::write(partial.join(SPLIT_FILE), split)?;
        }
        for (id, bytes) in &self.flights {
            std::fs::write(partial.join(FLIGHTS_DIR).join(format!("{id}.csv")), bytes)?;
        }
        match std::fs::rename(&partial, &dir) {
            Ok(()) => Ok((dir, true)),
            // Another request unpacked the same archive first.
            Err(_) if dir.join(SHEET_FILE).is_file() => {
                let _ = std::fs::remove_dir_all(&partial);
                Ok((dir, false))
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(&partial);
                Err(e)
            }
        }
    }
}

/// An upload's folder name: the hex SHA-256 of the vehicle's name, a NUL and the archive.
pub fn upload_key(name: &str, archive: &[u8]) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    h.update(name.as_bytes());
    h.update([0]);
    h.update(archive);
    hex::encode(h.finalize())
}

/// Reads a tar archive (gzip-compressed if it starts with gzip's magic bytes). Only regular
/// files named as the layout's are kept, found at the archive's top or one folder down; links,
/// devices and paths with `..` or a root are never followed or written. The reason, in the
/// client's words, when it cannot be used.
pub fn read_archive(bytes: &[u8], limits: UploadLimits) -> Result<Upload, String> {
    let reader: Box<dyn Read + '_> = if bytes.starts_with(&[0x1f, 0x8b]) {
        Box::new(flate2::read::GzDecoder::new(bytes))
    } else {
        Box::new(bytes)
    };
    // The tar stream is cut one byte past the limit; what was read tells a cut from a break.
    let read = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let counted = Counted {
        inner: reader.take(limits.max_unpacked_bytes + 1),
        read: read.clone(),
    };
    let not_read = |e: std::io::Error| {
        if read.get() > limits.max_unpacked_bytes {
            too_large(limits)
        } else {
            format!("the archive is broken: {e}")
        }
    };
    let mut archive = tar::Archive::new(counted);
    let entries = archive.entries().map_err(not_read)?;
    let mut upload = Upload::default();
    for (i, entry) in entries.enumerate() {
        if i >= limits.max_entries {
            return Err(format!("more than {} entries", limits.max_entries));
        }
        let mut entry = entry.map_err(not_read)?;
        if !entry.header().entry_type().is_file() {
            upload.ignored += usize::from(!entry.header().entry_type().is_dir());
            continue;
        }
        let path = entry
            .path()
            .map_err(|e| format!("an entry's name is not readable: {e}"))?
            .into_owned();
        let Some(file) = layout_file(&path) else {
            upload.ignored += 1;
            continue;
        };
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).map_err(not_read)?;
        let shown = path.display().to_string();
        let twice = match file {
            LayoutFile::Sheet => upload.sheet.replace(bytes).is_some(),
            LayoutFile::Split => upload.split.replace(bytes).is_some(),
            LayoutFile::Flight(id) => upload.flights.insert(id, bytes).is_some(),
        };
        if twice {
            return Err(format!("{shown}: this file is in the archive twice"));
        }
    }
    if read.get() > limits.max_unpacked_bytes {
        return Err(too_large(limits));
    }
    if upload.sheet.is_none() {
        return Err(format!(
            "no {SHEET_FILE} (the Matrice 100 layout: {SHEET_FILE} and {FLIGHTS_DIR}/<id>.csv, at the archive's top or in one folder)"
        ));
    }
    if upload.flights.is_empty() {
        return Err(format!("no flights ({FLIGHTS_DIR}/<id>.csv)"));
    }
    Ok(upload)
}

fn too_large(limits: UploadLimits) -> String {
    format!(
        "the archive unpacks to more than {} bytes",
        limits.max_unpacked_bytes
    )
}

/// A reader that counts the bytes read through it.
struct Counted<R> {
    inner: R,
    read: std::rc::Rc<std::cell::Cell<u64>>,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
}

enum LayoutFile {
    Sheet,
    Split,
    Flight(u32),
}

/// Which of the layout's files `path` is: `flight-sheet.csv`, `split.json` or
/// `flights/<id>.csv`, optionally under one folder.
fn layout_file(path: &Path) -> Option<LayoutFile> {
    let parts: Vec<&str> = path
        .components()
        .map(|c| match c {
            Component::Normal(s) => s.to_str(),
            _ => None,
        })
        .collect::<Option<_>>()?;
    let parts = match parts.as_slice() {
        [_, rest @ ..] if !matches!(parts[0], SHEET_FILE | SPLIT_FILE | FLIGHTS_DIR) => rest,
        all => all,
    };
    match parts {
        [SHEET_FILE] => Some(LayoutFile::Sheet),
        [SPLIT_FILE] => Some(LayoutFile::Split),
        [FLIGHTS_DIR, file] => {
            let id = file.strip_suffix(".csv")?;
            let digits = !id.is_empty() && id.len() <= 9 && id.bytes().all(|b| b.is_ascii_digit());
            digits
                .then(|| id.parse().ok())
                .flatten()
                .map(LayoutFile::Flight)
        }
        _ => None,
    }
}

/// The split of an unpacked upload (its `split.json`, else the protocol's split of its flights
/// with [`DEFAULT_SPLIT_SEED`]), checked against its flights and sheet, and the flights the
/// fit would refuse. The reason, in the client's words, when it cannot be fitted.
pub fn check_flights(dir: &Path) -> Result<(Split, Vec<RefusedFlight>), String> {
    let shown = |e: &dyn std::fmt::Display| shown_in(dir, e);
    let ids = crate::train::data::flight_ids(dir).map_err(|e| shown(&e))?;
    let sheet = crate::train::data::sheet_flights(dir).map_err(|e| shown(&e))?;
    let split = match std::fs::read(dir.join(SPLIT_FILE)) {
        Ok(bytes) => serde_json::from_slice::<Split>(&bytes)
            .map_err(|e| format!("{SPLIT_FILE} is not a split: {e}"))?,
        Err(_) => make_split(&ids, DEFAULT_SPLIT_SEED),
    };
    let named = [&split.train, &split.validation, &split.test, &split.random];
    for &id in named.into_iter().flatten() {
        if !ids.contains(&id) {
            return Err(format!(
                "{SPLIT_FILE} names flight {id}, which has no {FLIGHTS_DIR}/{id}.csv"
            ));
        }
        if !sheet.contains(&id) {
            return Err(format!("flight {id} has no row in {SHEET_FILE}"));
        }
    }
    let (_, refused) = usable_split(dir, &split).map_err(|e| shown(&e))?;
    Ok((split, refused_flights(refused)))
}

/// The refused flights, as the job's result lists them.
pub fn refused_flights(refused: Vec<(String, Refusal)>) -> Vec<RefusedFlight> {
    refused
        .into_iter()
        .map(|(file, why)| RefusedFlight {
            file,
            reason: why.to_string(),
        })
        .collect()
}

/// A message about the upload in `dir` with its files named as in the archive: the server's
/// folders are no business of the client's.
fn shown_in(dir: &Path, e: &dyn std::fmt::Display) -> String {
    e.to_string().replace(&format!("{}/", dir.display()), "")
}

/// An upload unpacked into the vehicles folder and found fittable.
#[derive(Debug)]
pub struct Prepared {
    pub dir: PathBuf,
    /// Whether this request unpacked it (else an earlier request of the same name and archive
    /// did, and its job may need it).
    pub fresh: bool,
    /// Its folder's name under [`UPLOADS_DIR`].
    pub upload: String,
    pub split: Split,
    /// The flights the fit will leave out, and why.
    pub refused: Vec<RefusedFlight>,
}

/// Why an upload is not fitted.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// The client's to mend: the field (`name` or `body`) and why.
    #[error("{field}: {detail}")]
    Invalid { field: &'static str, detail: String },
    #[error("this server has no vehicles folder")]
    NoFolder,
    #[error("unpacking the upload: {0}")]
    Io(#[from] std::io::Error),
}

/// Everything `POST /v1/vehicles` checks before a fit becomes a job: the name free, the archive
/// readable, its flights unpacked into the vehicles folder (keyed by name and archive, so a
/// retry finds its folder and two names never share one) and fittable. An upload that cannot
/// be fitted is removed again.
pub fn prepare(
    catalog: &VehicleCatalog,
    name: &str,
    archive: &[u8],
    limits: UploadLimits,
) -> Result<Prepared, PrepareError> {
    let invalid = |field, detail| PrepareError::Invalid { field, detail };
    crate::vehicle::catalog::check_name(name).map_err(|why| invalid("name", why))?;
    if catalog.get(name).is_some() {
        return Err(invalid(
            "name",
            format!("a vehicle named '{name}' exists; choose another name"),
        ));
    }
    let upload = read_archive(archive, limits).map_err(|why| invalid("body", why))?;
    let root = catalog.root().ok_or(PrepareError::NoFolder)?;
    let key = upload_key(name, archive);
    let (dir, fresh) = upload.unpack(root, &key)?;
    match check_flights(&dir) {
        Ok((split, refused)) => Ok(Prepared {
            dir,
            fresh,
            upload: key,
            split,
            refused,
        }),
        Err(why) => {
            if fresh {
                let _ = std::fs::remove_dir_all(&dir);
            }
            Err(invalid("body", why))
        }
    }
}

/// Why a fitted package was not installed.
#[derive(Debug, thiserror::Error)]
pub enum InstallError {
    #[error("a vehicle named '{0}' exists already (installed meanwhile)")]
    Exists(String),
    #[error("this server has no vehicles folder")]
    NoFolder,
    #[error("installing the package: {0}")]
    Failed(String),
}

/// The folder an upload was unpacked into ([`Upload::unpack`]); none without a vehicles
/// folder or for a name that is not an upload's.
pub fn upload_dir(catalog: &VehicleCatalog, key: &str) -> Option<PathBuf> {
    let hex = key.len() == 64 && key.bytes().all(|b| b.is_ascii_hexdigit());
    hex.then(|| catalog.root().map(|r| r.join(UPLOADS_DIR).join(key)))
        .flatten()
}

/// Where a fit of `name` writes its package before [`install`]: a hidden folder of this
/// process beside the packages (the same file system, so the install is one rename).
pub fn staging_dir(catalog: &VehicleCatalog, name: &str) -> Option<PathBuf> {
    let dir = catalog.package_dir(name)?;
    Some(
        dir.parent()?
            .join(format!(".fitting-{name}-{}", std::process::id())),
    )
}

/// Moves the package fitted in `staging` into the vehicles folder and the catalogue. rename(2)
/// onto an existing non-empty folder fails: of two fits of one name, the second to finish is
/// refused instead of replacing a vehicle in use.
pub fn install(
    staging: &Path,
    catalog: &VehicleCatalog,
    name: &str,
) -> Result<Arc<Vehicle>, InstallError> {
    let dir = catalog.package_dir(name).ok_or(InstallError::NoFolder)?;
    if catalog.get(name).is_some() {
        return Err(InstallError::Exists(name.into()));
    }
    if let Err(e) = std::fs::rename(staging, &dir) {
        return Err(
            if dir.join(crate::vehicle::catalog::MANIFEST_FILE).is_file() {
                InstallError::Exists(name.into())
            } else {
                InstallError::Failed(format!("moving it into {}: {e}", dir.display()))
            },
        );
    }
    let vehicle = Vehicle::load(&dir).map_err(|e| InstallError::Failed(e.to_string()))?;
    catalog.insert(vehicle);
    catalog
        .get(name)
        .ok_or_else(|| InstallError::Failed("the installed package did not load".into()))
}

/// Age past which a hidden working folder (a fit's staging, a delete's, a partial upload) is a
/// dead server's: a fit takes minutes. By age, not by process id: replicas on other hosts may
/// share the vehicles folder.
pub const STALE_WORK: std::time::Duration = std::time::Duration::from_secs(6 * 3600);

/// Deletes what servers that died left in the vehicles folder: working folders older than
/// [`STALE_WORK`], and uploads older than `upload_age` (a job's retention: a job dismissed
/// before it ran never deletes its upload). Returns the folders deleted.
pub fn clean_stale(root: &Path, upload_age: std::time::Duration) -> usize {
    let older = |p: &Path, age: std::time::Duration| {
        std::fs::metadata(p)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|e| e > age))
    };
    let working = |n: &str| {
        [".fitting-", ".deleting-", ".partial-"]
            .iter()
            .any(|p| n.starts_with(p))
    };
    let folders = |dir: &Path| -> Vec<(PathBuf, String)> {
        std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .filter_map(|e| {
                let e = e.ok()?;
                let name = e.file_name().to_str()?.to_string();
                e.file_type().ok()?.is_dir().then(|| (e.path(), name))
            })
            .collect()
    };
    let uploads = root.join(UPLOADS_DIR);
    let doomed: Vec<PathBuf> = folders(root)
        .into_iter()
        .chain(folders(&uploads))
        .filter(|(path, name)| {
            if working(name) {
                older(path, STALE_WORK)
            } else {
                path.parent() == Some(uploads.as_path()) && older(path, upload_age)
            }
        })
        .map(|(path, _)| path)
        .collect();
    doomed
        .iter()
        .filter(|p| {
            tracing::warn!(dir = %p.display(), "deleting a stale vehicle upload or working folder");
            std::fs::remove_dir_all(p).is_ok()
        })
        .count()
}

#[cfg(test)]
pub(crate) mod tests;
