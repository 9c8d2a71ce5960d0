//! VTK importer: a vector field on a structured grid, as ParaView or VTK writes it, into a
//! [`VectorGrid`]. Coordinates are taken as ENU metres of the site (x East, y North, z Up).
//!
//! Supported: legacy `.vtk` files (ASCII or BINARY) with `DATASET STRUCTURED_POINTS` or
//! `RECTILINEAR_GRID` and point data given as `VECTORS` or a 3-component `FIELD` array; XML
//! `.vti` (ImageData) and `.vtr` (RectilinearGrid) with `ascii`, `binary` (base64) or appended
//! (raw or base64) data arrays, uncompressed, Float32 or Float64. Rectilinear grids with
//! uneven spacing are resampled linearly onto even spacing with the same node count.

use super::VectorGrid;
use crate::math::Vec3;
use std::path::Path;

/// Why a VTK file cannot be imported.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct VtkError {
    pub path: String,
    pub reason: String,
}

/// Nodes along each axis, their coordinates, and x-fastest vectors.
struct Structured {
    coords: [Vec<f64>; 3],
    vectors: Vec<[f64; 3]>,
}

/// Reads `path` (legacy or XML, by content) and returns its vector field named `array` (the
/// first 3-component point array when `None`).
pub fn read_vtk(path: &Path, array: Option<&str>) -> Result<VectorGrid, VtkError> {
    let err = |reason: String| VtkError {
        path: path.display().to_string(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    let s = if bytes.starts_with(b"# vtk DataFile") {
        legacy(&bytes, array)
    } else if bytes.windows(8).take(4096).any(|w| w == b"<VTKFile") {
        xml(&bytes, array)
    } else {
        Err("neither a legacy VTK file nor an XML VTKFile".into())
    }
    .map_err(err)?;
    to_grid(s).map_err(err)
}

fn to_grid(s: Structured) -> Result<VectorGrid, String> {
    let dims = [s.coords[0].len(), s.coords[1].len(), s.coords[2].len()];
    if dims.iter().product::<usize>() != s.vectors.len() {
        return Err(format!("{} vectors for {dims:?} nodes", s.vectors.len()));
    }
    let even = |c: &[f64]| -> Vec<f64> {
        if c.len() < 2 {
            return c.to_vec();
        }
        let (a, b) = (c[0], c[c.len() - 1]);
        (0..c.len())
            .map(|i| a + (b - a) * i as f64 / (c.len() - 1) as f64)
            .collect()
    };
    let targets = [even(&s.coords[0]), even(&s.coords[1]), even(&s.coords[2])];
    for (a, c) in s.coords.iter().enumerate() {
        if c.windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(format!("axis {a} coordinates are not increasing"));
        }
    }
    // Per axis: for each target node, (lower source index, fraction).
    let weights: Vec<Vec<(usize, f64)>> = (0..3)
        .map(|a| {
            let c = &s.coords[a];
            targets[a]
                .iter()
                .map(|&t| {
                    if c.len() == 1 {
                        return (0, 0.0);
                    }
                    let i = c.partition_point(|&x| x <= t).clamp(1, c.len() - 1) - 1;
                    (i, ((t - c[i]) / (c[i + 1] - c[i])).clamp(0.0, 1.0))
                })
                .collect()
        })
        .collect();
    let [nx, ny, nz] = dims;
    let at = |i: usize, j: usize, k: usize| s.vectors[i + nx * (j + ny * k)];
    let mut data = Vec::with_capacity(s.vectors.len());
    for &(k, fz) in &weights[2] {
        for &(j, fy) in &weights[1] {
            for &(i, fx) in &weights[0] {
                let mut v = [0.0; 3];
                for (dk, wz) in [(0, 1.0 - fz), (usize::from(nz > 1), fz)] {
                    for (dj, wy) in [(0, 1.0 - fy), (usize::from(ny > 1), fy)] {
                        for (di, wx) in [(0, 1.0 - fx), (usize::from(nx > 1), fx)] {
                            let w = wx * wy * wz;
                            if w == 0.0 {
                                continue;
                            }
                            let q = at(i + di, j + dj, k + dk);
                            for c in 0..3 {
                                v[c] += w * q[c];
                            }
                        }
                    }
                }
                data.push([v[0] as f32, v[1] as f32, v[2] as f32]);
            }
        }
    }
    let step = |t: &[f64]| if t.len() > 1 { t[1] - t[0] } else { 1.0 };
    VectorGrid::new(
        Vec3::new(targets[0][0], targets[1][0], targets[2][0]),
        Vec3::new(step(&targets[0]), step(&targets[1]), step(&targets[2])),
        dims,
        data,
    )
    .map_err(|e| e.to_string())
}

/// A cursor over a legacy file: whitespace-separated tokens, and raw big-endian binary.
struct Legacy<'a> {
    b: &'a [u8],
    pos: usize,
    binary: bool,
}

impl<'a> Legacy<'a> {
    fn line(&mut self) -> Option<&'a str> {
        if self.pos >= self.b.len() {
            return None;
        }
        let end = self.b[self.pos..]
            .iter()
            .position(|&c| c == b'\n')
            .map_or(self.b.len(), |e| self.pos + e);
        let l = std::str::from_utf8(&self.b[self.pos..end]).ok();
        self.pos = end + 1;
        l.map(str::trim)
    }

    fn token(&mut self) -> Option<&'a str> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        std::str::from_utf8(&self.b[start..self.pos])
            .ok()
            .filter(|t| !t.is_empty())
    }

    fn numbers(&mut self, n: usize, ty: &str) -> Result<Vec<f64>, String> {
        if !self.binary {
            return (0..n)
                .map(|_| {
                    self.token()
                        .and_then(|t| t.parse::<f64>().ok())
                        .ok_or_else(|| "truncated or non-numeric data".to_string())
                })
                .collect();
        }
        // One newline follows the header line before binary data.
        let size = match ty {
            "float" => 4,
            "double" => 8,
            other => return Err(format!("binary data of type '{other}' is not supported")),
        };
        if self.pos < self.b.len() && self.b[self.pos] == b'\n' {
            self.pos += 1;
        }
        let end = self.pos + n * size;
        let raw = self.b.get(self.pos..end).ok_or("truncated binary data")?;
        self.pos = end;
        Ok(raw
            .chunks_exact(size)
            .map(|c| {
                if size == 4 {
                    f32::from_be_bytes(c.try_into().expect("4 bytes")) as f64
                } else {
                    f64::from_be_bytes(c.try_into().expect("8 bytes"))
                }
            })
            .collect())
    }
}

fn legacy(bytes: &[u8], array: Option<&str>) -> Result<Structured, String> {
    let mut p = Legacy {
        b: bytes,
        pos: 0,
        binary: false,
    };
    p.line(); // version
    p.line(); // title
    match p.line() {
        Some(f) if f.eq_ignore_ascii_case("ASCII") => {}
        Some(f) if f.eq_ignore_ascii_case("BINARY") => p.binary = true,
        other => return Err(format!("expected ASCII or BINARY, found {other:?}")),
    }
    let kind = p.token().zip(p.token()).ok_or("no DATASET line")?;
    if kind.0 != "DATASET" {
        return Err(format!("expected DATASET, found {}", kind.0));
    }
    let structured_points = match kind.1 {
        "STRUCTURED_POINTS" => true,
        "RECTILINEAR_GRID" => false,
        other => {
            return Err(format!(
                "DATASET {other} is not supported (structured points or rectilinear grids only)"
            ));
        }
    };
    let mut dims = [0usize; 3];
    let (mut origin, mut spacing) = ([0.0; 3], [1.0; 3]);
    let mut coords: [Vec<f64>; 3] = Default::default();
    let mut vectors: Option<Vec<[f64; 3]>> = None;
    while let Some(t) = p.token() {
        match t {
            "DIMENSIONS" => {
                for d in &mut dims {
                    *d = p
                        .token()
                        .and_then(|v| v.parse().ok())
                        .ok_or("bad DIMENSIONS")?;
                }
            }
            "ORIGIN" | "SPACING" | "ASPECT_RATIO" => {
                // Header numbers are text even in BINARY files.
                let binary = std::mem::replace(&mut p.binary, false);
                let v = p.numbers(3, "float").map_err(|e| format!("{t}: {e}"));
                p.binary = binary;
                let v = v?;
                let v = [v[0], v[1], v[2]];
                if t == "ORIGIN" {
                    origin = v;
                } else {
                    spacing = v;
                }
            }
            "X_COORDINATES" | "Y_COORDINATES" | "Z_COORDINATES" => {
                let n: usize = p
                    .token()
                    .and_then(|v| v.parse().ok())
                    .ok_or("bad coordinates")?;
                let ty = p.token().ok_or("no coordinate type")?.to_string();
                let axis = (t.as_bytes()[0] - b'X') as usize;
                coords[axis] = p.numbers(n, &ty)?;
            }
            "POINT_DATA" => {
                p.token();
            }
            "VECTORS" => {
                let name = p.token().ok_or("no VECTORS name")?.to_string();
                let ty = p.token().ok_or("no VECTORS type")?.to_string();
                let n = dims.iter().product::<usize>();
                let v = p.numbers(3 * n, &ty)?;
                if vectors.is_none() && array.is_none_or(|a| a == name) {
                    vectors = Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
                }
            }
            "FIELD" => {
                p.token();
                let count: usize = p.token().and_then(|v| v.parse().ok()).ok_or("bad FIELD")?;
                for _ in 0..count {
                    let name = p.token().ok_or("no array name")?.to_string();
                    let comps: usize = p.token().and_then(|v| v.parse().ok()).ok_or("bad array")?;
                    let tuples: usize =
                        p.token().and_then(|v| v.parse().ok()).ok_or("bad array")?;
                    let ty = p.token().ok_or("no array type")?.to_string();
                    let v = p.numbers(comps * tuples, &ty)?;
                    if comps == 3 && vectors.is_none() && array.is_none_or(|a| a == name) {
                        vectors = Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
                    }
                }
            }
            "SCALARS" => {
                let _name = p.token();
                let ty = p.token().ok_or("no SCALARS type")?.to_string();
                let rest = p.line().unwrap_or("");
                let comps: usize = rest
                    .split_whitespace()
                    .next()
                    .and_then(|c| c.parse().ok())
                    .unwrap_or(1);
                if p.token() != Some("LOOKUP_TABLE") {
                    return Err("SCALARS without LOOKUP_TABLE".into());
                }
                p.token();
                p.numbers(comps * dims.iter().product::<usize>(), &ty)?;
            }
            _ => {}
        }
    }
    if structured_points {
        for a in 0..3 {
            coords[a] = (0..dims[a])
                .map(|i| origin[a] + i as f64 * spacing[a])
                .collect();
        }
    }
    Ok(Structured {
        coords,
        vectors: vectors.ok_or("no 3-component point array found")?,
    })
}

fn floats(s: &str) -> Result<Vec<f64>, String> {
    s.split_whitespace()
        .map(|t| t.parse::<f64>().map_err(|_| format!("bad number '{t}'")))
        .collect()
}

/// Decoded values of one `<DataArray>`.
fn data_array(
    node: roxmltree::Node<'_, '_>,
    appended: Option<&Appended<'_>>,
    header64: bool,
) -> Result<Vec<f64>, String> {
    let body = node.text().unwrap_or("");
    let ty = node.attribute("type").ok_or("DataArray without type")?;
    let size = match ty {
        "Float32" => 4,
        "Float64" => 8,
        other => return Err(format!("DataArray type {other} is not supported")),
    };
    let decode = |raw: &[u8]| -> Vec<f64> {
        raw.chunks_exact(size)
            .map(|c| {
                if size == 4 {
                    f32::from_le_bytes(c.try_into().expect("4")) as f64
                } else {
                    f64::from_le_bytes(c.try_into().expect("8"))
                }
            })
            .collect()
    };
    let hlen = if header64 { 8 } else { 4 };
    let read_len = |b: &[u8]| -> Result<usize, String> {
        let h = b.get(..hlen).ok_or("truncated block header")?;
        Ok(if header64 {
            u64::from_le_bytes(h.try_into().expect("8")) as usize
        } else {
            u32::from_le_bytes(h.try_into().expect("4")) as usize
        })
    };
    match node.attribute("format").unwrap_or("ascii") {
        "ascii" => floats(body),
        "binary" => {
            let raw = base64_decode(body.trim())?;
            let n = read_len(&raw)?;
            Ok(decode(
                raw.get(hlen..hlen + n).ok_or("truncated binary array")?,
            ))
        }
        "appended" => {
            let app = appended.ok_or("appended array without AppendedData")?;
            let offset: usize = node
                .attribute("offset")
                .and_then(|o| o.parse().ok())
                .ok_or("bad offset")?;
            let block = app.data.get(offset..).ok_or("offset beyond AppendedData")?;
            if app.base64 {
                // VTK encodes the header and the data as two separate base64 runs.
                let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
                let h_chars = hlen.div_ceil(3) * 4;
                let head = base64_decode(&text(block.get(..h_chars).ok_or("truncated header")?))?;
                let n = read_len(&head)?;
                let d_chars = n.div_ceil(3) * 4;
                let data = block
                    .get(h_chars..h_chars + d_chars)
                    .ok_or("truncated appended array")?;
                let raw = base64_decode(&text(data))?;
                Ok(decode(raw.get(..n).ok_or("truncated appended array")?))
            } else {
                let n = read_len(block)?;
                Ok(decode(
                    block
                        .get(hlen..hlen + n)
                        .ok_or("truncated appended array")?,
                ))
            }
        }
        other => Err(format!("DataArray format {other} is not supported")),
    }
}

fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    use base64::Engine;
    let clean: String = s.chars().filter(|c| !c.is_ascii_whitespace()).collect();
    base64::engine::general_purpose::STANDARD
        .decode(clean)
        .map_err(|e| format!("base64: {e}"))
}

/// The `<AppendedData>` section: its bytes after `_`, and whether they are base64 text.
struct Appended<'a> {
    data: &'a [u8],
    base64: bool,
}

/// A VTK XML file: its head (everything before the raw appended bytes, closed) read by
/// roxmltree, the arrays decoded from it or from the appended section.
fn xml(bytes: &[u8], array: Option<&str>) -> Result<Structured, String> {
    // The XML part ends where raw appended data starts (after `<AppendedData ...>` and `_`);
    // closed there, the head is a document of its own.
    let (head, appended_at) = match find(bytes, b"<AppendedData") {
        Some(a) => {
            let tag_end = a + find(&bytes[a..], b">").ok_or("unterminated AppendedData")?;
            let us = tag_end + find(&bytes[tag_end..], b"_").ok_or("AppendedData without '_'")?;
            let tag = std::str::from_utf8(&bytes[..=tag_end]).map_err(|e| e.to_string())?;
            let head = format!("{tag}</AppendedData></VTKFile>");
            (std::borrow::Cow::Owned(head), Some(us + 1))
        }
        // Without appended data the file is its own document: read in place, not copied
        // (an ASCII field of a fine grid is hundreds of megabytes).
        None => (
            std::borrow::Cow::Borrowed(std::str::from_utf8(bytes).map_err(|e| e.to_string())?),
            None,
        ),
    };
    let doc = roxmltree::Document::parse(&head).map_err(|e| format!("XML: {e}"))?;
    let root = doc.root_element();
    if !root.has_tag_name("VTKFile") {
        return Err("no VTKFile".into());
    }
    if root.attribute("compressor").is_some() {
        return Err("compressed VTK XML is not supported; save uncompressed".into());
    }
    let header64 = root.attribute("header_type") == Some("UInt64");
    let kind = root.attribute("type").ok_or("VTKFile without type")?;
    let appended = appended_at.map(|at| Appended {
        data: &bytes[at..],
        base64: child(root, "AppendedData").and_then(|a| a.attribute("encoding")) == Some("base64"),
    });
    if !matches!(kind, "ImageData" | "RectilinearGrid") {
        return Err(format!(
            "{kind} is not supported (ImageData or RectilinearGrid only)"
        ));
    }
    let dataset = child(root, kind).ok_or(format!("no <{kind}> element"))?;
    let extent = floats(dataset.attribute("WholeExtent").ok_or("no WholeExtent")?)?;
    if extent.len() != 6 {
        return Err("WholeExtent needs 6 numbers".into());
    }
    let dims: Vec<usize> = (0..3)
        .map(|a| (extent[2 * a + 1] - extent[2 * a]) as usize + 1)
        .collect();
    let mut pieces = dataset.children().filter(|c| c.has_tag_name("Piece"));
    let (Some(piece), None) = (pieces.next(), pieces.next()) else {
        return Err("only single-piece files are supported".into());
    };
    let decode = |node| data_array(node, appended.as_ref(), header64);
    let point_data = child(piece, "PointData").ok_or("no PointData")?;
    let chosen = arrays(Some(point_data)).find(|a| {
        a.attribute("NumberOfComponents") == Some("3")
            && array.is_none_or(|name| a.attribute("Name") == Some(name))
    });
    let vectors = match chosen {
        Some(a) => decode(a)?
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        None => return Err("no 3-component point array found".into()),
    };
    let mut coords: [Vec<f64>; 3] = Default::default();
    if kind == "ImageData" {
        let origin = floats(dataset.attribute("Origin").unwrap_or("0 0 0"))?;
        let spacing = floats(dataset.attribute("Spacing").unwrap_or("1 1 1"))?;
        if origin.len() != 3 || spacing.len() != 3 {
            return Err("Origin and Spacing need 3 numbers each".into());
        }
        for a in 0..3 {
            coords[a] = (0..dims[a])
                .map(|i| origin[a] + (extent[2 * a] + i as f64) * spacing[a])
                .collect();
        }
    } else {
        for (axis, a) in coords.iter_mut().zip(arrays(child(piece, "Coordinates"))) {
            *axis = decode(a)?;
        }
    }
    for a in 0..3 {
        if coords[a].len() != dims[a] {
            return Err(format!(
                "axis {a}: {} coordinates for {} nodes",
                coords[a].len(),
                dims[a]
            ));
        }
    }
    Ok(Structured { coords, vectors })
}

/// The first child element of `node` named `name`.
fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|c| c.has_tag_name(name))
}

/// The `<DataArray>` children of `node`, in order (none without a node).
fn arrays<'a, 'i>(
    node: Option<roxmltree::Node<'a, 'i>>,
) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> {
    node.into_iter()
        .flat_map(|n| n.children().filter(|c| c.has_tag_name("DataArray")))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(x: f64, y: f64, z: f64) -> [f64; 3] {
        [1.0 + 0.1 * x, 2.0 - 0.05 * y, 0.01 * z]
    }

    fn check(g: &VectorGrid) {
        let p = Vec3::new(7.0, 3.0, 1.5);
        let want = field(p.x, p.y, p.z);
        let got = g.sample(&p);
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < 1e-4, "{got:?} vs {want:?}");
        }
    }

    fn temp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("flightrisk-vtk-{}-{name}", std::process::id()));
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn nodes() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for k in 0..3 {
            for j in 0..3 {
                for i in 0..4 {
                    v.push(field(5.0 * i as f64, 2.5 * j as f64, 1.0 * k as f64));
                }
            }
        }
        v
    }

    #[test]
    fn legacy_ascii_and_binary_structured_points() {
        let mut ascii = String::from(
            "# vtk DataFile Version 3.0\nwind\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 4 3 3\nORIGIN 0 0 0\nSPACING 5 2.5 1\nPOINT_DATA 36\nVECTORS U float\n",
        );
        for v in nodes() {
            ascii += &format!("{} {} {}\n", v[0], v[1], v[2]);
        }
        check(&read_vtk(&temp("a.vtk", ascii.as_bytes()), None).unwrap());
        let mut bin = b"# vtk DataFile Version 3.0\nwind\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS 4 3 3\nORIGIN 0 0 0\nSPACING 5 2.5 1\nPOINT_DATA 36\nVECTORS U float\n".to_vec();
        for v in nodes() {
            for c in v {
                bin.extend_from_slice(&(c as f32).to_be_bytes());
            }
        }
        check(&read_vtk(&temp("b.vtk", &bin), Some("U")).unwrap());
    }

    #[test]
    fn legacy_rectilinear_with_uneven_spacing_is_resampled() {
        // x nodes 0, 4, 15 (uneven); a linear field survives linear resampling exactly.
        let xs = [0.0, 4.0, 15.0];
        let mut s = String::from(
            "# vtk DataFile Version 3.0\nwind\nASCII\nDATASET RECTILINEAR_GRID\nDIMENSIONS 3 3 3\nX_COORDINATES 3 float\n0 4 15\nY_COORDINATES 3 float\n0 2.5 5\nZ_COORDINATES 3 float\n0 1 2\nPOINT_DATA 27\nFIELD FieldData 1\nU 3 27 float\n",
        );
        for k in 0..3 {
            for j in 0..3 {
                for x in xs {
                    let v = field(x, 2.5 * j as f64, k as f64);
                    s += &format!("{} {} {}\n", v[0], v[1], v[2]);
                }
            }
        }
        let g = read_vtk(&temp("r.vtk", s.as_bytes()), None).unwrap();
        assert_eq!(g.dims(), [3, 3, 3]);
        check(&g);
    }

    #[test]
    fn xml_image_data_ascii_base64_and_appended() {
        let values: Vec<f32> = nodes().iter().flatten().map(|&c| c as f32).collect();
        let ascii: String = values.iter().map(|v| format!("{v} ")).collect();
        let head = |body: &str, fmt: &str, extra: &str| {
            format!(
                "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n<ImageData WholeExtent=\"0 3 0 2 0 2\" Origin=\"0 0 0\" Spacing=\"5 2.5 1\">\n<Piece Extent=\"0 3 0 2 0 2\">\n<PointData Vectors=\"U\">\n<DataArray type=\"Float32\" Name=\"U\" NumberOfComponents=\"3\" format=\"{fmt}\"{extra}>{body}</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n"
            )
        };
        let a = head(&ascii, "ascii", "") + "</VTKFile>\n";
        check(&read_vtk(&temp("a.vti", a.as_bytes()), None).unwrap());
        let mut raw = ((values.len() * 4) as u32).to_le_bytes().to_vec();
        for v in &values {
            raw.extend_from_slice(&v.to_le_bytes());
        }
        let b64 = base64_encode(&raw);
        let b = head(&b64, "binary", "") + "</VTKFile>\n";
        check(&read_vtk(&temp("b.vti", b.as_bytes()), None).unwrap());
        let mut c = (head("", "appended", " offset=\"0\"") + "<AppendedData encoding=\"raw\">\n_")
            .into_bytes();
        c.extend_from_slice(&raw);
        c.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
        check(&read_vtk(&temp("c.vti", &c), None).unwrap());
    }

    /// As ParaView writes a rectilinear grid by default: base64 appended data with 64-bit
    /// block headers, a scalar before the vector, the coordinates after the point data.
    #[test]
    fn xml_rectilinear_base64_appended_with_64_bit_headers() {
        let xs = [0.0, 4.0, 15.0];
        let mut u = Vec::new();
        for k in 0..3 {
            for j in 0..3 {
                for x in xs {
                    u.extend(field(x, 2.5 * j as f64, k as f64));
                }
            }
        }
        // Each array's tag, its data appended to `data` as VTK writes it: header and values
        // as two base64 runs, the offset counted in encoded characters.
        let mut data = String::new();
        let mut array = |name: &str, comps: usize, values: &[f64]| {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            let tag = format!(
                "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{}\"/>\n",
                data.len()
            );
            data += &base64_encode(&(bytes.len() as u64).to_le_bytes());
            data += &base64_encode(&bytes);
            tag
        };
        let point_data = array("p", 1, &[0.0; 27]) + &array("U", 3, &u);
        let arrays = array("x", 1, &xs)
            + &array("y", 1, &[0.0, 2.5, 5.0])
            + &array("z", 1, &[0.0, 1.0, 2.0]);
        let file = format!(
            "<?xml version=\"1.0\"?>\n<!-- written as ParaView does -->\n<VTKFile type=\"RectilinearGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<RectilinearGrid WholeExtent=\"0 2 0 2 0 2\">\n<Piece Extent=\"0 2 0 2 0 2\">\n<PointData Vectors=\"U\">\n{point_data}</PointData>\n<CellData>\n</CellData>\n<Coordinates>\n{arrays}</Coordinates>\n</Piece>\n</RectilinearGrid>\n<AppendedData encoding=\"base64\">\n_{data}\n</AppendedData>\n</VTKFile>\n"
        );
        let g = read_vtk(&temp("r.vtr", file.as_bytes()), None).unwrap();
        assert_eq!(g.dims(), [3, 3, 3]);
        check(&g);
        let e = read_vtk(&temp("r2.vtr", file.as_bytes()), Some("V"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no 3-component point array"), "{e}");
        let broken = file.replace("</Piece>", "");
        let e = read_vtk(&temp("r3.vtr", broken.as_bytes()), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("XML"), "{e}");
    }

    #[test]
    fn unsupported_files_are_named() {
        let e = read_vtk(&temp("x.vtk", b"hello"), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.vtk") && e.contains("neither"), "{e}");
        let e = read_vtk(
            &temp(
                "u.vtk",
                b"# vtk DataFile Version 3.0\nt\nASCII\nDATASET UNSTRUCTURED_GRID\n",
            ),
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("UNSTRUCTURED_GRID"), "{e}");
    }

    fn base64_encode(b: &[u8]) -> String {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD.encode(b)
    }
}
