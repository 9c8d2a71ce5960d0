use super::*;
use std::io::Write;

const SHEET: &[u8] = b"Flight #,Route #\n8,5\n";
const LIMITS: UploadLimits = UploadLimits {
    max_unpacked_bytes: 1 << 20,
    max_entries: 100,
};

/// A tar archive of regular files (path, bytes).
fn tar_of(files: &[(&str, &[u8])]) -> Vec<u8> {
    let mut b = tar::Builder::new(Vec::new());
    for (path, bytes) in files {
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        h.set_entry_type(tar::EntryType::Regular);
        set_name(&mut h, path);
        b.append(&h, *bytes).unwrap();
    }
    b.into_inner().unwrap()
}

/// Writes the name into the header's own bytes, as a hostile archiver may (tar's setters
/// refuse `..` and absolute paths).
fn set_name(h: &mut tar::Header, path: &str) {
    let name = &mut h.as_old_mut().name;
    name.fill(0);
    name[..path.len()].copy_from_slice(path.as_bytes());
    h.set_cksum();
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(bytes).unwrap();
    gz.finish().unwrap()
}

#[test]
fn archives_are_read_at_their_top_or_in_one_folder_gzip_or_not() {
    let top = tar_of(&[
        ("flight-sheet.csv", SHEET),
        ("flights/8.csv", b"a"),
        ("flights/12.csv", b"b"),
        ("README.md", b"notes"),
    ]);
    let upload = read_archive(&top, LIMITS).unwrap();
    assert_eq!(upload.flight_ids(), [8, 12]);
    assert_eq!(upload.ignored, 1);
    assert!(upload.split.is_none());

    let folder = gzip(&tar_of(&[
        ("m100-energy/flight-sheet.csv", SHEET),
        ("m100-energy/split.json", b"{}"),
        ("m100-energy/flights/8.csv", b"a"),
        // Not the layout: two folders down, or not a flight's name.
        ("a/b/flights/9.csv", b"c"),
        ("m100-energy/flights/notes.csv", b"d"),
        ("m100-energy/flights/-1.csv", b"e"),
    ]));
    let upload = read_archive(&folder, LIMITS).unwrap();
    assert_eq!(upload.flight_ids(), [8]);
    assert_eq!(upload.split.as_deref(), Some(&b"{}"[..]));
    assert_eq!(upload.ignored, 3);
    assert_eq!(upload.flights[&8], b"a");
}

#[test]
fn hostile_or_broken_archives_are_refused_or_their_entries_left_out() {
    let refused = |bytes: &[u8], limits: UploadLimits| read_archive(bytes, limits).unwrap_err();
    // A path out of the upload is never a layout file: without it there is no sheet.
    let out = tar_of(&[("../flight-sheet.csv", SHEET), ("flights/8.csv", b"a")]);
    assert!(refused(&out, LIMITS).starts_with("no flight-sheet.csv"));
    let rooted = tar_of(&[("/flight-sheet.csv", SHEET), ("flights/8.csv", b"a")]);
    assert!(refused(&rooted, LIMITS).starts_with("no flight-sheet.csv"));

    // A link named as a flight is not followed.
    let mut b = tar::Builder::new(Vec::new());
    let mut h = tar::Header::new_gnu();
    h.set_size(SHEET.len() as u64);
    h.set_entry_type(tar::EntryType::Regular);
    set_name(&mut h, "flight-sheet.csv");
    b.append(&h, SHEET).unwrap();
    let mut link = tar::Header::new_gnu();
    link.set_entry_type(tar::EntryType::Symlink);
    link.set_size(0);
    b.append_link(&mut link, "flights/8.csv", "/etc/passwd")
        .unwrap();
    let linked = b.into_inner().unwrap();
    assert_eq!(refused(&linked, LIMITS), "no flights (flights/<id>.csv)");

    let twice = tar_of(&[
        ("flight-sheet.csv", SHEET),
        ("x/flight-sheet.csv", SHEET),
        ("flights/8.csv", b"a"),
    ]);
    assert_eq!(
        refused(&twice, LIMITS),
        "x/flight-sheet.csv: this file is in the archive twice"
    );

    // A gzip bomb: 8 MB of zeros in 8 kB, against 1 MiB unpacked.
    let zeros = vec![0u8; 8 << 20];
    let bomb = gzip(&tar_of(&[
        ("flight-sheet.csv", SHEET),
        ("flights/8.csv", &zeros),
    ]));
    assert!(bomb.len() < 64 << 10, "{} bytes", bomb.len());
    assert_eq!(
        refused(&bomb, LIMITS),
        "the archive unpacks to more than 1048576 bytes"
    );
    let many: Vec<(String, &[u8])> = (0..5)
        .map(|i| (format!("flights/{i}.csv"), &b"a"[..]))
        .collect();
    let many: Vec<(&str, &[u8])> = many.iter().map(|(p, b)| (p.as_str(), *b)).collect();
    let few = UploadLimits {
        max_entries: 3,
        ..LIMITS
    };
    assert_eq!(refused(&tar_of(&many), few), "more than 3 entries");

    assert!(refused(b"this is not an archive at all, not even close", LIMITS).contains("broken"));
    assert!(refused(&gzip(b"gzip, but of no tar"), LIMITS).contains("broken"));
    let truncated = tar_of(&[
        ("flight-sheet.csv", SHEET),
        ("flights/8.csv", &[b'x'; 4096]),
    ]);
    assert!(refused(&truncated[..1700], LIMITS).contains("broken"));
}

fn temp(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flightrisk-upload-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The shared data's Matrice 100 folder; `None` (said plainly) outside CI when missing. The
/// lib tests that read the real flights take it from here.
pub(crate) fn m100_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
        .join("m100-energy");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "shared data missing at {} (required with CI=true)",
        dir.display()
    );
    eprintln!("SKIPPED: no Matrice 100 flights at {}", dir.display());
    None
}

/// An archive of the data's flight sheet and its first `n` route-5 flights, one broken
/// (rows cut to the header), in a folder as `tar czf` of a folder writes it.
pub(crate) fn m100_archive(data: &Path, n: usize) -> (Vec<u8>, Vec<u32>) {
    let sheet = std::fs::read(data.join(SHEET_FILE)).unwrap();
    let ids: Vec<u32> = crate::train::data::load_sheet(data)
        .unwrap()
        .into_iter()
        .filter(|e| e.route == "5" && data.join(format!("flights/{}.csv", e.flight)).is_file())
        .map(|e| e.flight)
        .take(n)
        .collect();
    let flights: Vec<(String, Vec<u8>)> = ids
        .iter()
        .map(|id| {
            let bytes = std::fs::read(data.join(format!("flights/{id}.csv"))).unwrap();
            (format!("mine/flights/{id}.csv"), bytes)
        })
        .collect();
    let mut files: Vec<(&str, &[u8])> = vec![("mine/flight-sheet.csv", &sheet)];
    files.extend(flights.iter().map(|(p, b)| (p.as_str(), b.as_slice())));
    let header_only = b"time,airspeed\n";
    let broken = format!("mine/flights/{}.csv", ids[1]);
    files[2] = (&broken, header_only);
    (gzip(&tar_of(&files)), ids)
}

#[test]
fn an_upload_unpacks_once_and_its_flights_are_checked() {
    let Some(data) = m100_dir() else {
        return;
    };
    let root = temp("check");
    let catalog = VehicleCatalog::load(
        &root,
        crate::energy::load_model(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/liu.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let (archive, ids) = m100_archive(&data, 12);
    let prepared = prepare(&catalog, "quad", &archive, LIMITS_BIG).unwrap();
    assert!(prepared.fresh);
    assert_eq!(
        prepared.dir,
        root.join(UPLOADS_DIR).join(upload_key("quad", &archive))
    );
    assert_eq!(prepared.split, make_split(&ids, DEFAULT_SPLIT_SEED));
    // The broken flight is named as in the archive, without the server's folders.
    assert_eq!(prepared.refused.len(), 1, "{:?}", prepared.refused);
    assert_eq!(prepared.refused[0].file, format!("flights/{}.csv", ids[1]));
    assert!(
        !prepared.refused[0]
            .reason
            .contains(&*root.to_string_lossy()),
        "{:?}",
        prepared.refused
    );
    // A retry finds the same folder; another name gets its own.
    let again = prepare(&catalog, "quad", &archive, LIMITS_BIG).unwrap();
    assert_eq!(
        (again.dir.clone(), again.fresh),
        (prepared.dir.clone(), false)
    );
    let other = prepare(&catalog, "quad-2", &archive, LIMITS_BIG).unwrap();
    assert_ne!(other.dir, prepared.dir);
    // A flight whose sheet row commands no single altitude (flight 278, a test at
    // 25-50-100-25 m) has its row: it is split (with the flights off route 5) and checked
    // like the others, not refused as unsheeted.
    let mut files: Vec<(String, Vec<u8>)> = ids
        .iter()
        .chain([&278])
        .map(|id| {
            let bytes = std::fs::read(data.join(format!("flights/{id}.csv"))).unwrap();
            (format!("flights/{id}.csv"), bytes)
        })
        .collect();
    files.push((
        SHEET_FILE.into(),
        std::fs::read(data.join(SHEET_FILE)).unwrap(),
    ));
    let entries: Vec<(&str, &[u8])> = files
        .iter()
        .map(|(p, b)| (p.as_str(), b.as_slice()))
        .collect();
    let staged = prepare(&catalog, "quad-6", &tar_of(&entries), LIMITS_BIG).unwrap();
    assert_eq!(staged.split.random, [278], "{:?}", staged.split);
    // Then refused for its own reason, as `vehicle fit` refuses it.
    assert!(
        staged
            .refused
            .iter()
            .any(|r| r.file == "flights/278.csv" && r.reason.starts_with("clock gap")),
        "{:?}",
        staged.refused
    );

    let invalid = |r: Result<Prepared, PrepareError>| match r.unwrap_err() {
        PrepareError::Invalid { field, detail } => (field, detail),
        other => panic!("{other}"),
    };
    assert_eq!(
        invalid(prepare(&catalog, "m100", &archive, LIMITS_BIG)).0,
        "name"
    );
    assert_eq!(
        invalid(prepare(&catalog, "Quad!", &archive, LIMITS_BIG)).0,
        "name"
    );
    // A split naming a flight the archive lacks; a sheet without one of the flights.
    let (sheet, flight) = (
        std::fs::read(data.join(SHEET_FILE)).unwrap(),
        std::fs::read(data.join(format!("flights/{}.csv", ids[0]))).unwrap(),
    );
    let split = br#"{"seed": 1, "train": [1], "validation": [], "test": [], "random": []}"#;
    let named = tar_of(&[
        ("flight-sheet.csv", &sheet),
        ("split.json", split),
        (&format!("flights/{}.csv", ids[0]), &flight),
    ]);
    let (field, detail) = invalid(prepare(&catalog, "quad-3", &named, LIMITS_BIG));
    assert_eq!(
        (field, detail.as_str()),
        (
            "body",
            "split.json names flight 1, which has no flights/1.csv"
        )
    );
    let unsheeted = tar_of(&[
        ("flight-sheet.csv", b"Flight #\n"),
        (&format!("flights/{}.csv", ids[0]), &flight),
    ]);
    let (_, detail) = invalid(prepare(&catalog, "quad-4", &unsheeted, LIMITS_BIG));
    assert!(
        detail.ends_with("has no row in flight-sheet.csv"),
        "{detail}"
    );
    // Too few flights to fit and hold out: a 422's words, and its folder gone.
    let one = tar_of(&[
        ("flight-sheet.csv", &sheet),
        (&format!("flights/{}.csv", ids[0]), &flight),
    ]);
    let (_, detail) = invalid(prepare(&catalog, "quad-5", &one, LIMITS_BIG));
    assert!(detail.starts_with("too few usable flights"), "{detail}");
    assert!(
        !root
            .join(UPLOADS_DIR)
            .join(upload_key("quad-5", &one))
            .exists()
    );
    std::fs::remove_dir_all(&root).unwrap();
}

const LIMITS_BIG: UploadLimits = UploadLimits {
    max_unpacked_bytes: 64 << 20,
    max_entries: 1000,
};

#[test]
fn stale_uploads_and_working_folders_are_cleaned_by_age() {
    let root = temp("stale");
    let made = |rel: &str, age_s: u64| {
        let dir = root.join(rel);
        std::fs::create_dir_all(&dir).unwrap();
        let t = std::time::SystemTime::now() - std::time::Duration::from_secs(age_s);
        std::fs::File::open(&dir).unwrap().set_modified(t).unwrap();
        dir
    };
    let day = 24 * 3600;
    let kept = [
        made(".fitting-quad-1", 60),
        made(".uploads/abc", day),
        made("quad", 30 * day),
    ];
    let gone = [
        made(".fitting-quad-2", day),
        made(".deleting-quad-3", day),
        made(".uploads/.partial-abc-4", day),
        made(".uploads/old", 8 * day),
    ];
    assert_eq!(
        clean_stale(&root, std::time::Duration::from_secs(7 * day)),
        gone.len()
    );
    assert!(kept.iter().all(|d| d.is_dir()));
    assert!(gone.iter().all(|d| !d.exists()));
    std::fs::remove_dir_all(&root).unwrap();
}
