//! Occupancy maps in the ROS `map_server` format: a small `.yaml` metadata file (image, resolution,
//! origin, negate, occupied/free thresholds) and a `.pgm` image (binary P5 or ASCII P2).
//!
//! Cells are classified exactly as `map_server` does: with `p = (maxval - v) / maxval` (or `v /
//! maxval` when `negate: 1`), a cell is occupied when `p > occupied_thresh`, free when
//! `p < free_thresh`, unknown otherwise. The world treats every cell that is not free as an
//! obstacle (a documented choice): the shipped Cumberland plan draws most of its thin room walls
//! with anti-aliased grey pixels that fall in the "unknown" band, and they must stay walls.
//!
//! Row 0 of [`OccupancyMap`] is the *bottom* row of the image (ROS map frame: y up, origin at the
//! lower-left corner), so cell `(col, row)` covers `[origin + col*res, origin + (col+1)*res)` in x
//! and likewise in y.
//!
//! Every error names the file and the line (yaml, pgm header) or field.

use std::path::{Path, PathBuf};

use crate::error::ScenarioError;
use crate::source::{FileSource, FsSource, resolve};

/// How a cell of the occupancy image is classified.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    Free,
    Unknown,
    Occupied,
}

/// The parsed `.yaml` metadata of a map.
#[derive(Clone, Debug, PartialEq)]
pub struct MapMeta {
    /// Image path as written in the yaml (relative to the yaml's folder unless absolute).
    pub image: String,
    pub resolution: f64,
    /// x, y (m) and yaw (rad) of the lower-left pixel's corner.
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
}

/// A grey-level image as read from a PGM file.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyImage {
    pub width: u32,
    pub height: u32,
    pub maxval: u16,
    /// Row-major, top row first (as stored in the file).
    pub pixels: Vec<u16>,
}

/// A classified occupancy grid in the map frame (row 0 at the bottom).
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyMap {
    pub width: u32,
    pub height: u32,
    /// Metres per cell.
    pub resolution: f64,
    /// Map-frame position (m) of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    /// Row-major, bottom row first.
    pub cells: Vec<Cell>,
    /// The yaml this map was loaded from (for messages and for exporting the scenario).
    pub yaml_file: PathBuf,
    /// The image file it names.
    pub image_file: PathBuf,
}

impl OccupancyMap {
    pub fn cell(&self, col: u32, row: u32) -> Cell {
        self.cells[(row * self.width + col) as usize]
    }

    /// True for cells the world treats as walls (anything not free).
    pub fn is_blocked(&self, col: u32, row: u32) -> bool {
        self.cell(col, row) != Cell::Free
    }

    /// The cell containing map-frame point `(x, y)`, if it lies on the map.
    pub fn cell_at(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let c = ((x - self.origin[0]) / self.resolution).floor();
        let r = ((y - self.origin[1]) / self.resolution).floor();
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return None;
        }
        Some((c as u32, r as u32))
    }

    /// True when the point is on a blocked cell or off the map.
    pub fn blocked_at(&self, x: f64, y: f64) -> bool {
        self.cell_at(x, y).is_none_or(|(c, r)| self.is_blocked(c, r))
    }

    /// Width and height of the map in metres.
    pub fn size_m(&self) -> [f64; 2] {
        [self.width as f64 * self.resolution, self.height as f64 * self.resolution]
    }

    /// True when a disc of `radius` centred at `(x, y)` touches no blocked cell.
    pub fn disc_is_free(&self, x: f64, y: f64, radius: f64) -> bool {
        let res = self.resolution;
        let c0 = ((x - radius - self.origin[0]) / res).floor() as i64;
        let c1 = ((x + radius - self.origin[0]) / res).floor() as i64;
        let r0 = ((y - radius - self.origin[1]) / res).floor() as i64;
        let r1 = ((y + radius - self.origin[1]) / res).floor() as i64;
        for r in r0..=r1 {
            for c in c0..=c1 {
                if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
                    return false;
                }
                if !self.is_blocked(c as u32, r as u32) {
                    continue;
                }
                // distance from the disc centre to the cell square
                let cx0 = self.origin[0] + c as f64 * res;
                let cy0 = self.origin[1] + r as f64 * res;
                let dx = (cx0 - x).max(0.0).max(x - (cx0 + res));
                let dy = (cy0 - y).max(0.0).max(y - (cy0 + res));
                if dx * dx + dy * dy < radius * radius {
                    return false;
                }
            }
        }
        true
    }
}

fn err(file: &Path, line: usize, field: Option<&str>, message: impl Into<String>) -> ScenarioError {
    ScenarioError {
        file: file.to_path_buf(),
        line,
        field: field.map(str::to_string),
        message: message.into(),
    }
}

/// Load a map from its `.yaml` file (which names the image).
pub fn load(yaml: &Path) -> Result<OccupancyMap, ScenarioError> {
    load_from(&FsSource, yaml)
}

/// Load a map through a [`FileSource`] (the file system or the embedded scenarios).
pub fn load_from(source: &dyn FileSource, yaml: &Path) -> Result<OccupancyMap, ScenarioError> {
    let bytes =
        source.read(yaml).map_err(|e| err(yaml, 0, None, format!("cannot read map metadata: {e}")))?;
    let text = String::from_utf8(bytes).map_err(|_| err(yaml, 0, None, "map metadata is not UTF-8 text"))?;
    let meta = parse_yaml(&text, yaml)?;
    let image_path = resolve(yaml, &meta.image);
    let bytes = source.read(&image_path).map_err(|e| {
        err(&image_path, 0, None, format!("cannot read map image (named by {}): {e}", yaml.display()))
    })?;
    let image = parse_pgm(&bytes, &image_path)?;
    Ok(classify(&meta, &image, yaml, &image_path))
}

/// Load a `.pgm` image alone (for `world --validate`).
pub fn load_pgm(path: &Path) -> Result<GreyImage, ScenarioError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, 0, None, format!("cannot read image: {e}")))?;
    parse_pgm(&bytes, path)
}

/// Classify an image's pixels with the metadata's thresholds, flipping rows so row 0 is the bottom.
pub fn classify(meta: &MapMeta, image: &GreyImage, yaml: &Path, image_file: &Path) -> OccupancyMap {
    let (w, h) = (image.width as usize, image.height as usize);
    let max = image.maxval as f64;
    let mut cells = Vec::with_capacity(w * h);
    for row in 0..h {
        let src_row = h - 1 - row;
        for col in 0..w {
            let v = image.pixels[src_row * w + col] as f64;
            let p = if meta.negate { v / max } else { (max - v) / max };
            cells.push(if p > meta.occupied_thresh {
                Cell::Occupied
            } else if p < meta.free_thresh {
                Cell::Free
            } else {
                Cell::Unknown
            });
        }
    }
    OccupancyMap {
        width: image.width,
        height: image.height,
        resolution: meta.resolution,
        origin: [meta.origin[0], meta.origin[1]],
        cells,
        yaml_file: yaml.to_path_buf(),
        image_file: image_file.to_path_buf(),
    }
}

/// Parse the `map_server` yaml: `key: value` lines, `#` comments, `[a, b, c]` lists.
pub fn parse_yaml(text: &str, file: &Path) -> Result<MapMeta, ScenarioError> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = None;
    let mut occupied = None;
    let mut free = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let Some((key, value)) = content.split_once(':') else {
            return Err(err(file, line, None, format!("expected 'key: value', found '{content}'")));
        };
        let (key, value) = (key.trim(), value.trim());
        let number = |v: &str| -> Result<f64, ScenarioError> {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(file, line, Some(key), format!("expected a number, found '{v}'")))
        };
        match key {
            "image" => {
                let v = value.trim_matches(|c| c == '"' || c == '\'');
                if v.is_empty() {
                    return Err(err(file, line, Some(key), "image file name is empty"));
                }
                image = Some((v.to_string(), line));
            }
            "resolution" => resolution = Some((number(value)?, line)),
            "origin" => {
                let inner = value.strip_prefix('[').and_then(|v| v.strip_suffix(']')).ok_or_else(|| {
                    err(file, line, Some(key), format!("expected [x, y, yaw], found '{value}'"))
                })?;
                let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
                if parts.len() != 3 {
                    return Err(err(
                        file,
                        line,
                        Some(key),
                        format!("expected 3 values [x, y, yaw], found {}", parts.len()),
                    ));
                }
                origin = Some([number(parts[0])?, number(parts[1])?, number(parts[2])?]);
            }
            "negate" => {
                negate = Some(match value {
                    "0" | "false" => false,
                    "1" | "true" => true,
                    _ => return Err(err(file, line, Some(key), format!("expected 0 or 1, found '{value}'"))),
                })
            }
            "occupied_thresh" => occupied = Some((number(value)?, line)),
            "free_thresh" => free = Some((number(value)?, line)),
            // map_server also knows "mode"; other keys are ignored like map_server does.
            _ => {}
        }
    }
    let missing = |k: &str| err(file, 0, Some(k), "missing (required by the map_server format)");
    let (image, _) = image.ok_or_else(|| missing("image"))?;
    let (resolution, rline) = resolution.ok_or_else(|| missing("resolution"))?;
    if resolution <= 0.0 {
        return Err(err(file, rline, Some("resolution"), format!("must be positive, found {resolution}")));
    }
    let (occupied_thresh, oline) = occupied.ok_or_else(|| missing("occupied_thresh"))?;
    let (free_thresh, fline) = free.ok_or_else(|| missing("free_thresh"))?;
    if !(0.0..=1.0).contains(&occupied_thresh) {
        return Err(err(
            file,
            oline,
            Some("occupied_thresh"),
            format!("must be in [0, 1], found {occupied_thresh}"),
        ));
    }
    if !(0.0..=1.0).contains(&free_thresh) || free_thresh > occupied_thresh {
        return Err(err(
            file,
            fline,
            Some("free_thresh"),
            format!("must be in [0, occupied_thresh = {occupied_thresh}], found {free_thresh}"),
        ));
    }
    Ok(MapMeta {
        image,
        resolution,
        origin: origin.unwrap_or([0.0; 3]),
        negate: negate.unwrap_or(false),
        occupied_thresh,
        free_thresh,
    })
}

/// Parse a PGM image: binary `P5` (1 or 2 bytes per sample) or ASCII `P2`, with `#` comments.
pub fn parse_pgm(bytes: &[u8], file: &Path) -> Result<GreyImage, ScenarioError> {
    let mut r = PgmReader { bytes, file, pos: 0, line: 1 };
    let header = r.header()?;
    let pixels = if header.binary { r.binary_raster(&header)? } else { r.ascii_raster(&header)? };
    let PgmHeader { width, height, maxval, .. } = header;
    if let Some((i, v)) = pixels.iter().enumerate().find(|(_, v)| **v as u32 > maxval) {
        return Err(err(
            file,
            0,
            None,
            format!("pixel {i} has value {v}, above the maximum grey value {maxval}"),
        ));
    }
    Ok(GreyImage { width, height, maxval: maxval as u16, pixels })
}

/// A PGM header, with the line of its maximum grey value (the raster starts after it).
struct PgmHeader {
    binary: bool,
    width: u32,
    height: u32,
    maxval: u32,
    maxval_line: usize,
}

impl PgmHeader {
    fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// A cursor over a PGM file's bytes that tracks the 1-based line for error messages.
struct PgmReader<'a> {
    bytes: &'a [u8],
    file: &'a Path,
    pos: usize,
    line: usize,
}

impl PgmReader<'_> {
    /// The next token, skipping whitespace and comments, with the line it stands on.
    fn token(&mut self, what: &str) -> Result<(String, usize), ScenarioError> {
        loop {
            match self.bytes.get(self.pos) {
                None => {
                    return Err(err(
                        self.file,
                        self.line,
                        None,
                        format!("file ends where the {what} was expected"),
                    ));
                }
                Some(b'#') => {
                    while self.bytes.get(self.pos).is_some_and(|&c| c != b'\n') {
                        self.pos += 1;
                    }
                }
                Some(b'\n') => {
                    self.line += 1;
                    self.pos += 1;
                }
                Some(c) if c.is_ascii_whitespace() => self.pos += 1,
                Some(_) => break,
            }
        }
        let start = self.pos;
        while self.bytes.get(self.pos).is_some_and(|c| !c.is_ascii_whitespace() && *c != b'#') {
            self.pos += 1;
        }
        Ok((String::from_utf8_lossy(&self.bytes[start..self.pos]).into_owned(), self.line))
    }

    fn header_number(&mut self, what: &str) -> Result<(u32, usize), ScenarioError> {
        let (t, l) = self.token(what)?;
        t.parse::<u32>()
            .map(|v| (v, l))
            .map_err(|_| err(self.file, l, None, format!("{what}: expected a positive integer, found '{t}'")))
    }

    /// Magic number, width, height and maximum grey value, each checked.
    fn header(&mut self) -> Result<PgmHeader, ScenarioError> {
        let (magic, _) = self.token("magic number")?;
        let binary = match magic.as_str() {
            "P5" => true,
            "P2" => false,
            other => {
                return Err(err(
                    self.file,
                    1,
                    None,
                    format!("not a PGM image: magic number '{other}' (expected P5 or P2)"),
                ));
            }
        };
        let (width, wl) = self.header_number("image width")?;
        let (height, _) = self.header_number("image height")?;
        if width == 0 || height == 0 || (width as u64) * (height as u64) > 100_000_000 {
            return Err(err(self.file, wl, None, format!("image size {width} x {height} px is not valid")));
        }
        let (maxval, ml) = self.header_number("maximum grey value")?;
        if maxval == 0 || maxval > 65535 {
            return Err(err(
                self.file,
                ml,
                None,
                format!("maximum grey value must be in 1..=65535, found {maxval}"),
            ));
        }
        Ok(PgmHeader { binary, width, height, maxval, maxval_line: ml })
    }

    /// The `P5` raster: exactly one whitespace byte after the header, then exactly
    /// width x height samples of 1 byte (maximum grey value below 256) or 2 (big-endian).
    fn binary_raster(&mut self, h: &PgmHeader) -> Result<Vec<u16>, ScenarioError> {
        let (file, ml, n) = (self.file, h.maxval_line, h.pixel_count());
        let (width, height) = (h.width, h.height);
        if self.bytes.get(self.pos).is_none_or(|c| !c.is_ascii_whitespace()) {
            return Err(err(file, ml, None, "missing whitespace after the maximum grey value"));
        }
        let bps = if h.maxval < 256 { 1 } else { 2 };
        let data = &self.bytes[self.pos + 1..];
        if data.len() < n * bps {
            return Err(err(
                file,
                ml + 1,
                None,
                format!(
                    "image data is {} bytes, but the header's {width} x {height} px at {bps} byte(s) per pixel needs {}",
                    data.len(),
                    n * bps
                ),
            ));
        }
        if data.len() > n * bps {
            return Err(err(
                file,
                ml + 1,
                None,
                format!(
                    "image data is {} bytes, more than the header's {width} x {height} px at {bps} byte(s) per pixel ({}): wrong size in the header?",
                    data.len(),
                    n * bps
                ),
            ));
        }
        Ok(if bps == 1 {
            data.iter().map(|&b| b as u16).collect()
        } else {
            data.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect()
        })
    }

    /// The `P2` raster: width x height decimal samples, and nothing after them.
    fn ascii_raster(&mut self, h: &PgmHeader) -> Result<Vec<u16>, ScenarioError> {
        let (width, height, n) = (h.width, h.height, h.pixel_count());
        let mut pixels = Vec::with_capacity(n);
        for i in 0..n {
            let (t, l) = self.token("pixel value").map_err(|e| ScenarioError {
                message: format!("{} (pixel {i} of the header's {width} x {height} = {n})", e.message),
                ..e
            })?;
            let v: u32 = t.parse().map_err(|_| {
                err(self.file, l, None, format!("pixel value: expected an integer, found '{t}'"))
            })?;
            pixels.push(v as u16);
        }
        if let Ok((t, l)) = self.token("end") {
            return Err(err(
                self.file,
                l,
                None,
                format!("unexpected data '{t}' after the header's {width} x {height} pixels"),
            ));
        }
        Ok(pixels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0 # c\noccupied_thresh: 0.65\nfree_thresh: 0.19\n";

    #[test]
    fn yaml_parses() {
        let m = parse_yaml(YAML, Path::new("m.yaml")).unwrap();
        assert_eq!(m.image, "m.pgm");
        assert_eq!(m.origin, [1.0, 2.0, 0.0]);
        assert!(!m.negate);
    }

    #[test]
    fn yaml_errors_name_line_and_field() {
        let e = parse_yaml(&YAML.replace("0.5", "abc"), Path::new("m.yaml")).unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (2, Some("resolution")), "{e}");
        let e = parse_yaml(&YAML.replace("image: m.pgm\n", ""), Path::new("m.yaml")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("image"));
        let e = parse_yaml(&YAML.replace("[1.0, 2.0, 0.0]", "[1.0, 2.0]"), Path::new("m.yaml")).unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.to_string().starts_with("m.yaml:3: field 'origin'"), "{e}");
    }

    #[test]
    fn ascii_and_binary_pgm_agree_and_rows_flip() {
        let p2 = parse_pgm(b"P2\n# c\n2 2\n255\n0 255\n255 255\n", Path::new("a.pgm")).unwrap();
        let p5 = parse_pgm(b"P5\n2 2\n255\n\x00\xff\xff\xff", Path::new("b.pgm")).unwrap();
        assert_eq!(p2, p5);
        let meta = parse_yaml(YAML, Path::new("m.yaml")).unwrap();
        let map = classify(&meta, &p5, Path::new("m.yaml"), Path::new("b.pgm"));
        // the black pixel is the top-left one in the file: row 1 (top) of the map frame
        assert_eq!(map.cell(0, 1), Cell::Occupied);
        assert_eq!(map.cell(0, 0), Cell::Free);
        assert!(map.blocked_at(1.1, 2.6));
        assert!(!map.blocked_at(1.1, 2.1));
        assert!(map.blocked_at(-5.0, 0.0));
    }

    proptest::proptest! {
        /// Arbitrary bytes never make the parsers panic: they parse or give an error.
        #[test]
        fn arbitrary_input_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
            let _ = parse_pgm(&bytes, Path::new("x.pgm"));
            let mut with_header = b"P5\n3 2\n255\n".to_vec();
            with_header.extend_from_slice(&bytes);
            let _ = parse_pgm(&with_header, Path::new("x.pgm"));
            let _ = parse_yaml(&String::from_utf8_lossy(&bytes), Path::new("x.yaml"));
            let _ = crate::robot::parse(&String::from_utf8_lossy(&bytes), Path::new("x.urdf"));
        }
    }

    #[test]
    fn pgm_size_mismatch_is_reported() {
        let e = parse_pgm(b"P5\n3 2\n255\n\x00\xff\xff\xff", Path::new("b.pgm")).unwrap_err();
        assert!(e.message.contains("needs 6"), "{e}");
        let e = parse_pgm(b"P2\n2 2\n255\n0 1 2\n", Path::new("a.pgm")).unwrap_err();
        assert!(e.message.contains("file ends"), "{e}");
        let e = parse_pgm(b"P6\n2 2\n255\n", Path::new("a.pgm")).unwrap_err();
        assert!(e.message.contains("magic"), "{e}");
        let e = parse_pgm(b"P2\n2 x\n255\n", Path::new("a.pgm")).unwrap_err();
        assert_eq!(e.line, 2);
    }
}
