//! Geoid undulation grids: the height `N` of the geoid above the WGS 84 ellipsoid, read from a
//! PROJ vertical-shift grid in the GTX format (e.g. Debian `proj-data`'s
//! `/usr/share/proj/egm96_15.gtx`, EGM96 on a 15′ grid) and interpolated as PROJ's
//! `+proj=vgridshift` does.
//!
//! # The GTX format
//!
//! NOAA VDatum's grid format as PROJ reads it (`GTXVerticalShiftGrid` in PROJ's `grids.cpp`): a
//! 40-byte big-endian header — latitude of the south-west node (f64, degrees), its longitude
//! (f64, degrees), the latitude step and the longitude step (f64, degrees), the number of rows
//! and of columns (i32) — then `rows × columns` big-endian f32 values in metres, row by row from
//! south to north, each row west to east. Nodes are points: node `(i, j)` sits at
//! `lon0 + i·dlon`, `lat0 + j·dlat`. A longitude origin ≥ 180° is moved down by 360°, as PROJ
//! does. A value of −88.8888 (GTX's nodata) or beyond ±1000 m (PROJ's test for other nodata
//! markers) is nodata; so is a non-finite value (PROJ would pass a NaN through).
//!
//! # PROJ's GeoTIFF grids
//!
//! PROJ's current grid format (`.tif`, e.g. `us_nga_egm96_15.tif`), read as PROJ's `GTiffGrid`
//! does, with the `tiff` crate decoding the image (strips or tiles, uncompressed, DEFLATE or
//! LZW): one IFD, one sample per pixel (integer or float, converted to f32 as PROJ does); the
//! georeferencing from `ModelTransformationTag` (no rotation) or `ModelPixelScaleTag` +
//! `ModelTiepointTag`; `GTRasterTypeGeoKey` = PixelIsArea moves the first node half a pixel
//! in from the tie point's corner (PixelIsPoint, GeoTIFF's other value, puts it on the tie
//! point); `GTModelTypeGeoKey` must be geographic (degrees). Rows run north to south unless the
//! scale is negative (bottom-up). Nodata: the `GDAL_NODATA` value, and NaN. Per-band scale and
//! offset (`GDAL_METADATA`), several grids (IFDs) and several samples are refused with
//! [`GeoidError::UnsupportedFormat`] rather than misread.
//!
//! This module does no IO: the caller reads the file ([`GeoidGrid::check_file_len`] first, on
//! its first 40 bytes and the file's length, then [`GeoidGrid::from_bytes`]).
//!
//! # Interpolation (PROJ's `read_vgrid_value`)
//!
//! A point inside the grid's latitude span (a point on the north or south edge included) is
//! interpolated bilinearly between the four surrounding nodes, in radians as PROJ computes it.
//! A grid whose columns cover the whole circle (`east − west + dlon ≥ 2π`, EGM96 15′: 1440
//! columns from −180°) wraps in longitude: the cell east of the last column uses the first
//! column, so ±180° and every longitude outside [−180°, 180°) are defined. A regional grid
//! takes a longitude ±2π when that brings it inside, else the point is outside. On the northern
//! edge row (the pole on a global grid) the interpolation stays in the last row. Nodata nodes
//! are left out and the remaining weights renormalised; four nodata nodes is an error.

/// Why a grid could not be read or a point not interpolated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeoidError {
    /// A form of grid this reader does not take.
    #[error("{format} geoid grids are not supported")]
    UnsupportedFormat {
        /// What the file is.
        format: &'static str,
    },
    /// The TIFF could not be decoded, or its GeoTIFF georeferencing is missing or bad.
    #[error("GeoTIFF: {0}")]
    BadGeoTiff(String),
    /// A GeoTIFF larger than [`MAX_GEOTIFF_BYTES`].
    #[error("a {len}-byte GeoTIFF is beyond the {MAX_GEOTIFF_BYTES}-byte limit")]
    TooLarge {
        /// File length, bytes.
        len: u64,
    },
    /// The file is shorter than the 40-byte GTX header.
    #[error("{len} bytes is too short for a GTX header (40 bytes)")]
    TooShort {
        /// File length, bytes.
        len: u64,
    },
    /// A header field is out of range.
    #[error("bad GTX header: {0}")]
    BadHeader(String),
    /// The file length does not match the header's rows × columns.
    #[error("GTX header says {rows}×{columns} values ({expected} bytes), the file has {actual}")]
    SizeMismatch {
        /// Rows in the header.
        rows: u32,
        /// Columns in the header.
        columns: u32,
        /// Bytes the header implies (header included).
        expected: u64,
        /// Bytes in the file.
        actual: u64,
    },
    /// The point is not covered by the grid.
    #[error("({lat_deg}°, {lon_deg}°) is outside the geoid grid")]
    OutsideGrid {
        /// Latitude, deg.
        lat_deg: f64,
        /// Longitude, deg.
        lon_deg: f64,
    },
    /// All four nodes around the point are nodata.
    #[error("the geoid grid has no data at ({lat_deg}°, {lon_deg}°)")]
    NoData {
        /// Latitude, deg.
        lat_deg: f64,
        /// Longitude, deg.
        lon_deg: f64,
    },
}

/// GTX's official nodata value.
const GTX_NODATA: f32 = -88.8888;

/// Largest GeoTIFF grid read, bytes (EGM2008 at 2.5′ is ~150 MB as float32).
pub const MAX_GEOTIFF_BYTES: u64 = 1 << 30;

/// Which values are nodata.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Nodata {
    /// GTX: −88.8888, beyond ±1000 m, non-finite.
    Gtx,
    /// GeoTIFF: the `GDAL_NODATA` value if any, NaN.
    Tiff(Option<f32>),
}

impl Nodata {
    fn valid(self, v: f32) -> bool {
        match self {
            Nodata::Gtx => v.is_finite() && v != GTX_NODATA && (-1000.0..=1000.0).contains(&v),
            Nodata::Tiff(nd) => !v.is_nan() && nd != Some(v),
        }
    }
}

/// A geoid undulation grid (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct GeoidGrid {
    west_rad: f64,
    south_rad: f64,
    east_rad: f64,
    north_rad: f64,
    res_x_rad: f64,
    res_y_rad: f64,
    inv_res_x: f64,
    inv_res_y: f64,
    columns: usize,
    rows: usize,
    /// Row-major, south row first.
    values_m: Vec<f32>,
    nodata: Nodata,
}

impl GeoidGrid {
    /// Checks a grid file's start (its first 40 bytes, if it has that many) against the file's
    /// length `file_len`, before the caller reads the rest: a hostile GTX header cannot make a
    /// reader allocate more than the file holds (the same errors as [`GeoidGrid::from_gtx_bytes`]
    /// for the header and the size), and a GeoTIFF is at most [`MAX_GEOTIFF_BYTES`] (its
    /// decoding is bounded by the `tiff` crate's limits).
    pub fn check_file_len(start: &[u8], file_len: u64) -> Result<(), GeoidError> {
        if is_tiff(start) {
            check_magic(start)?;
            return if file_len > MAX_GEOTIFF_BYTES {
                Err(GeoidError::TooLarge { len: file_len })
            } else {
                Ok(())
            };
        }
        let Some(header) = start.first_chunk::<40>() else {
            return Err(GeoidError::TooShort { len: file_len.min(start.len() as u64) });
        };
        let h = Header::parse(header)?;
        let expected = h.file_len()?;
        if expected != file_len {
            return Err(h.mismatch(expected, file_len));
        }
        Ok(())
    }

    /// Parses a whole grid file held in memory: a GeoTIFF (by its magic number) or else GTX.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, GeoidError> {
        if is_tiff(bytes) { Self::from_geotiff_bytes(bytes) } else { Self::from_gtx_bytes(bytes) }
    }

    /// Parses a whole GeoTIFF grid held in memory (see the module documentation).
    pub fn from_geotiff_bytes(bytes: &[u8]) -> Result<Self, GeoidError> {
        check_magic(bytes)?;
        if bytes.len() as u64 > MAX_GEOTIFF_BYTES {
            return Err(GeoidError::TooLarge { len: bytes.len() as u64 });
        }
        geotiff(bytes)
    }

    /// Parses a whole GTX file held in memory.
    pub fn from_gtx_bytes(bytes: &[u8]) -> Result<Self, GeoidError> {
        check_magic(bytes)?;
        let Some(header) = bytes.first_chunk::<40>() else {
            return Err(GeoidError::TooShort { len: bytes.len() as u64 });
        };
        let h = Header::parse(header)?;
        let expected = h.file_len()?;
        if expected != bytes.len() as u64 {
            return Err(h.mismatch(expected, bytes.len() as u64));
        }
        Ok(h.grid(&bytes[40..]))
    }

    /// Rows (latitudes) of the grid.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns (longitudes) of the grid.
    pub fn columns(&self) -> usize {
        self.columns
    }

    /// South-west node (latitude, longitude) and steps (latitude, longitude), deg.
    pub fn origin_and_steps_deg(&self) -> ([f64; 2], [f64; 2]) {
        (
            [self.south_rad.to_degrees(), self.west_rad.to_degrees()],
            [self.res_y_rad.to_degrees(), self.res_x_rad.to_degrees()],
        )
    }

    /// Whether the columns go all the way round (longitude wraps).
    pub fn is_global_in_longitude(&self) -> bool {
        self.east_rad - self.west_rad + self.res_x_rad >= 2.0 * std::f64::consts::PI - 1e-10
    }

    /// The value of node (`column`, `row`), m (row 0 is the southernmost).
    pub fn node_m(&self, column: usize, row: usize) -> Option<f32> {
        (column < self.columns && row < self.rows)
            .then(|| self.values_m[row * self.columns + column])
    }

    /// Whether a node value is valid (not the grid's nodata).
    pub fn is_valid(&self, value: f32) -> bool {
        self.nodata.valid(value)
    }

    /// The geoid undulation `N` (geoid above the ellipsoid, m) at geodetic latitude/longitude
    /// (rad), interpolated as PROJ's `vgridshift` (see the module documentation).
    pub fn undulation_m(&self, lat_rad: f64, lon_rad: f64) -> Result<f64, GeoidError> {
        let outside = || GeoidError::OutsideGrid {
            lat_deg: lat_rad.to_degrees(),
            lon_deg: lon_rad.to_degrees(),
        };
        if !(lat_rad >= self.south_rad && lat_rad <= self.north_rad && lon_rad.is_finite()) {
            return Err(outside());
        }
        let global = self.is_global_in_longitude();
        let w = self.columns as f64;
        let mut lam = lon_rad;
        if !global {
            if lam < self.west_rad {
                lam += 2.0 * std::f64::consts::PI;
            } else if lam > self.east_rad {
                lam -= 2.0 * std::f64::consts::PI;
            }
            if !(lam >= self.west_rad && lam <= self.east_rad) {
                return Err(outside());
            }
        }
        let mut gx = (lam - self.west_rad) * self.inv_res_x;
        if global && (lam < self.west_rad || lam > self.east_rad) {
            // Into [0, columns): Rust's float `%` is C's fmod.
            gx = ((gx + w) % w + w) % w;
        }
        let gy = (lat_rad - self.south_rad) * self.inv_res_y;
        let ix_f = gx.floor();
        let iy_f = gy.floor();
        if !(ix_f >= 0.0 && ix_f < w && iy_f >= 0.0 && iy_f < self.rows as f64) {
            return Err(outside());
        }
        let (ix, iy) = (ix_f as usize, iy_f as usize);
        let (fx, fy) = (gx - ix_f, gy - iy_f);
        let ix2 = if ix + 1 < self.columns {
            ix + 1
        } else if global {
            0
        } else {
            self.columns - 1
        };
        let iy2 = (iy + 1).min(self.rows - 1);
        let at = |c: usize, r: usize| self.values_m[r * self.columns + c];
        let fxy = fx * fy;
        let nodes = [
            (at(ix, iy), 1.0 - fx - fy + fxy),
            (at(ix2, iy), fx - fxy),
            (at(ix, iy2), fy - fxy),
            (at(ix2, iy2), fxy),
        ];
        let valid = |v: f32| self.nodata.valid(v);
        let (mut value, mut total, mut count) = (0.0, 0.0, 0);
        for (v, weight) in nodes {
            if valid(v) {
                value += f64::from(v) * weight;
                total += weight;
                count += 1;
            }
        }
        match count {
            4 if value.is_finite() => Ok(value),
            0 => Err(GeoidError::NoData {
                lat_deg: lat_rad.to_degrees(),
                lon_deg: lon_rad.to_degrees(),
            }),
            // PROJ divides by the remaining weight (0 when the point sits on invalid nodes
            // only: then the valid neighbours' weights are all 0 too and this is NaN in PROJ).
            _ if total > 0.0 => Ok(value / total),
            _ => Err(GeoidError::NoData {
                lat_deg: lat_rad.to_degrees(),
                lon_deg: lon_rad.to_degrees(),
            }),
        }
    }
}

/// Whether the bytes start like a TIFF or BigTIFF (GTX has no magic number).
fn is_tiff(start: &[u8]) -> bool {
    [&b"II*\0"[..], b"MM\0*", b"II+\0", b"MM\0+"].iter().any(|m| start.starts_with(m))
}

/// Refuses BigTIFF (PROJ's grids are classic TIFF; the `tiff` crate would read it, but no
/// grid this was checked on is one).
fn check_magic(start: &[u8]) -> Result<(), GeoidError> {
    if start.starts_with(b"II+\0") || start.starts_with(b"MM\0+") {
        return Err(GeoidError::UnsupportedFormat { format: "BigTIFF" });
    }
    Ok(())
}

/// TIFF tag numbers PROJ reads beyond the `tiff` crate's names.
const TAG_GDAL_METADATA: u16 = 42112;

/// The GeoTIFF reader (see the module documentation; PROJ's `GTiffGrid` rules).
fn geotiff(bytes: &[u8]) -> Result<GeoidGrid, GeoidError> {
    use tiff::decoder::{Decoder, DecodingResult};
    use tiff::tags::Tag;
    let bad = |m: String| GeoidError::BadGeoTiff(m);
    let tiff = |e: tiff::TiffError| GeoidError::BadGeoTiff(e.to_string());
    let mut d = Decoder::new(std::io::Cursor::new(bytes)).map_err(tiff)?;
    let (w, h) = d.dimensions().map_err(tiff)?;
    let samples = d.find_tag_unsigned::<u16>(Tag::SamplesPerPixel).map_err(tiff)?.unwrap_or(1);
    if samples != 1 {
        return Err(GeoidError::UnsupportedFormat { format: "multi-sample GeoTIFF" });
    }
    if d.more_images() {
        return Err(GeoidError::UnsupportedFormat { format: "multi-grid GeoTIFF" });
    }
    if let Some(meta) = d.find_tag(Tag::Unknown(TAG_GDAL_METADATA)).map_err(tiff)? {
        let text = meta.into_string().map_err(tiff)?;
        if text.contains("role=\"offset\"") || text.contains("role=\"scale\"") {
            return Err(GeoidError::UnsupportedFormat { format: "scaled GeoTIFF" });
        }
    }
    let mut pixel_is_area = false;
    if let Some(keys) = d.find_tag(Tag::GeoKeyDirectoryTag).map_err(tiff)? {
        let keys = keys.into_u16_vec().map_err(tiff)?;
        if keys.len() < 4 || keys.len() % 4 != 0 || keys[0] != 1 {
            return Err(bad(format!(
                "GeoKeyDirectory of {} values, version {:?}",
                keys.len(),
                keys.first()
            )));
        }
        for k in keys[4..].chunks_exact(4) {
            match (k[0], k[3]) {
                // GTModelTypeGeoKey: 2 = geographic; 1 = projected, which a geoid grid is not.
                (1024, 2) => {}
                (1024, m) => {
                    return Err(bad(format!("GTModelTypeGeoKey {m} is not geographic (2)")));
                }
                // GTRasterTypeGeoKey: 1 = PixelIsArea, 2 = PixelIsPoint.
                (1025, 1) => pixel_is_area = true,
                _ => {}
            }
        }
    }
    let f64s = |d: &mut Decoder<_>, t: Tag| -> Result<Option<Vec<f64>>, GeoidError> {
        d.find_tag(t).map_err(tiff)?.map(|v| v.into_f64_vec().map_err(tiff)).transpose()
    };
    let (mut west, mut north, hres, vres) = match f64s(&mut d, Tag::ModelTransformationTag)? {
        Some(m) if m.len() == 16 => {
            if m[1] != 0.0 || m[4] != 0.0 {
                return Err(bad("rotation in ModelTransformationTag".into()));
            }
            (m[3], m[7], m[0], -m[5])
        }
        _ => {
            let scale = f64s(&mut d, Tag::ModelPixelScaleTag)?
                .filter(|v| v.len() == 3)
                .ok_or_else(|| bad("no ModelPixelScaleTag of 3 values".into()))?;
            let tie = f64s(&mut d, Tag::ModelTiepointTag)?
                .filter(|v| v.len() == 6)
                .ok_or_else(|| bad("no ModelTiepointTag of 6 values".into()))?;
            (tie[3] - tie[0] * scale[0], tie[4] + tie[1] * scale[1], scale[0], scale[1])
        }
    };
    if pixel_is_area {
        west += 0.5 * hres;
        north -= 0.5 * vres;
    }
    let (w_f, h_f) = (f64::from(w), f64::from(h));
    let east = west + hres * (w_f - 1.0);
    let (mut south, mut top) = (north - vres * (h_f - 1.0), north);
    if vres < 0.0 {
        std::mem::swap(&mut south, &mut top);
    }
    let ok = [west, east, south, top, hres, vres].iter().all(|x| x.is_finite())
        && west.abs() <= 720.0
        && east.abs() <= 720.0
        && south >= -90.0 - 1e-6
        && top <= 90.0 + 1e-6
        && west < east
        && south < top
        && hres.abs() > 1e-8
        && vres.abs() > 1e-8
        && hres > 0.0
        && hres * w_f <= 360.0 + 1e-6;
    if !ok {
        return Err(bad(format!(
            "georeferencing west {west}° east {east}° south {south}° north {top}°, \
             steps {hres}° × {vres}° for {w} × {h} nodes"
        )));
    }
    let nodata = match d.find_tag(Tag::GdalNodata).map_err(tiff)? {
        Some(v) => {
            let t = v.into_string().map_err(tiff)?;
            let t = t.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            Some(t.parse::<f64>().map_err(|_| bad(format!("GDAL_NODATA {t:?}")))? as f32)
        }
        None => None,
    };
    let img = d.read_image().map_err(tiff)?;
    let values: Vec<f32> = match img {
        DecodingResult::F32(v) => v,
        DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::I16(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::I32(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::U32(v) => v.into_iter().map(|x| x as f32).collect(),
        _ => return Err(GeoidError::UnsupportedFormat { format: "GeoTIFF of this sample type" }),
    };
    let (cols, rows) = (w as usize, h as usize);
    if values.len() != cols * rows {
        return Err(bad(format!("{} values for {cols} × {rows} nodes", values.len())));
    }
    // South row first: a top-down image (positive scale) is flipped.
    let values_m = if vres > 0.0 {
        values.chunks_exact(cols).rev().flatten().copied().collect()
    } else {
        values
    };
    let r = std::f64::consts::PI / 180.0;
    let (res_x, res_y) = (hres * r, vres.abs() * r);
    Ok(GeoidGrid {
        west_rad: west * r,
        south_rad: south * r,
        east_rad: east * r,
        north_rad: top * r,
        res_x_rad: res_x,
        res_y_rad: res_y,
        inv_res_x: 1.0 / res_x,
        inv_res_y: 1.0 / res_y,
        columns: cols,
        rows,
        values_m,
        nodata: Nodata::Tiff(nodata),
    })
}

/// The GTX header, checked.
#[derive(Debug, Clone, Copy)]
struct Header {
    lat0_deg: f64,
    lon0_deg: f64,
    dlat_deg: f64,
    dlon_deg: f64,
    rows: u32,
    columns: u32,
}

impl Header {
    fn parse(b: &[u8; 40]) -> Result<Self, GeoidError> {
        let f = |i: usize| f64::from_be_bytes(b[i..i + 8].try_into().unwrap_or([0; 8]));
        let n = |i: usize| i32::from_be_bytes(b[i..i + 4].try_into().unwrap_or([0; 4]));
        let (lat0, mut lon0, dlat, dlon) = (f(0), f(8), f(16), f(24));
        let (rows, columns) = (n(32), n(36));
        let bad = |m: String| Err(GeoidError::BadHeader(m));
        if rows <= 0 || columns <= 0 {
            return bad(format!("{rows} rows × {columns} columns"));
        }
        // PROJ's range checks, with finiteness added.
        if !(-360.0..=360.0).contains(&lon0) || !(-90.0..=90.0).contains(&lat0) {
            return bad(format!("origin latitude {lat0}°, longitude {lon0}°"));
        }
        if !(dlat.is_finite() && dlat > 0.0 && dlon.is_finite() && dlon > 0.0) {
            return bad(format!("steps {dlat}° × {dlon}° (must be > 0)"));
        }
        let north = lat0 + dlat * f64::from(rows - 1);
        // A micro-degree of slack for the rounding of the header's own figures.
        if north > 90.0 + 1e-6 {
            return bad(format!("the last row is at latitude {north}°, beyond the pole"));
        }
        if dlon * f64::from(columns) > 360.0 + 1e-6 {
            return bad(format!("{columns} columns of {dlon}° span more than 360°"));
        }
        if lon0 >= 180.0 {
            lon0 -= 360.0;
        }
        Ok(Header {
            lat0_deg: lat0,
            lon0_deg: lon0,
            dlat_deg: dlat,
            dlon_deg: dlon,
            rows: rows as u32,
            columns: columns as u32,
        })
    }

    /// Header plus values, bytes (`None` never: u32 × u32 × 4 + 40 fits u64).
    fn file_len(&self) -> Result<u64, GeoidError> {
        u64::from(self.rows)
            .checked_mul(u64::from(self.columns))
            .and_then(|c| c.checked_mul(4))
            .and_then(|c| c.checked_add(40))
            .ok_or_else(|| GeoidError::BadHeader("rows × columns overflows".into()))
    }

    fn mismatch(&self, expected: u64, actual: u64) -> GeoidError {
        GeoidError::SizeMismatch { rows: self.rows, columns: self.columns, expected, actual }
    }

    /// The grid from the values (`body` has exactly rows × columns × 4 bytes).
    fn grid(&self, body: &[u8]) -> GeoidGrid {
        let values_m: Vec<f32> =
            body.chunks_exact(4).map(|c| f32::from_be_bytes([c[0], c[1], c[2], c[3]])).collect();
        let d = std::f64::consts::PI / 180.0;
        let (res_x, res_y) = (self.dlon_deg * d, self.dlat_deg * d);
        GeoidGrid {
            west_rad: self.lon0_deg * d,
            south_rad: self.lat0_deg * d,
            east_rad: (self.lon0_deg + self.dlon_deg * f64::from(self.columns - 1)) * d,
            north_rad: (self.lat0_deg + self.dlat_deg * f64::from(self.rows - 1)) * d,
            res_x_rad: res_x,
            res_y_rad: res_y,
            inv_res_x: 1.0 / res_x,
            inv_res_y: 1.0 / res_y,
            columns: self.columns as usize,
            rows: self.rows as usize,
            values_m,
            nodata: Nodata::Gtx,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GTX file: header fields and values (south row first).
    fn gtx(lat0: f64, lon0: f64, dlat: f64, dlon: f64, rows: i32, cols: i32, v: &[f32]) -> Vec<u8> {
        let mut b = Vec::new();
        for x in [lat0, lon0, dlat, dlon] {
            b.extend_from_slice(&x.to_be_bytes());
        }
        b.extend_from_slice(&rows.to_be_bytes());
        b.extend_from_slice(&cols.to_be_bytes());
        for x in v {
            b.extend_from_slice(&x.to_be_bytes());
        }
        b
    }

    fn rad(lat: f64, lon: f64) -> (f64, f64) {
        (lat.to_radians(), lon.to_radians())
    }

    #[test]
    fn bilinear_between_nodes_and_exact_on_them() {
        // 2 rows × 3 columns from (10°, 20°), 1° steps: values = 10·row + column.
        let g = GeoidGrid::from_gtx_bytes(&gtx(
            10.0,
            20.0,
            1.0,
            1.0,
            2,
            3,
            &[0., 1., 2., 10., 11., 12.],
        ))
        .unwrap();
        assert!(!g.is_global_in_longitude());
        let (la, lo) = rad(10.0, 20.0);
        assert!((g.undulation_m(la, lo).unwrap()).abs() < 1e-9);
        let (la, lo) = rad(11.0, 22.0);
        assert!((g.undulation_m(la, lo).unwrap() - 12.0).abs() < 1e-9);
        // A plane: bilinear is exact on it.
        let (la, lo) = rad(10.25, 21.5);
        assert!((g.undulation_m(la, lo).unwrap() - (2.5 + 1.5)).abs() < 1e-9);
        for (lat, lon) in
            [(9.99, 21.0), (11.01, 21.0), (10.5, 19.9), (10.5, 22.1), (f64::NAN, 21.0)]
        {
            let (la, lo) = rad(lat, lon);
            assert!(
                matches!(g.undulation_m(la, lo), Err(GeoidError::OutsideGrid { .. })),
                "{lat} {lon}"
            );
        }
        // A regional grid across nothing: a longitude 360° off is the same place.
        let (la, lo) = rad(10.5, 21.5 - 360.0);
        assert!((g.undulation_m(la, lo).unwrap() - 6.5).abs() < 1e-9);
    }

    #[test]
    fn global_grid_wraps_at_the_antimeridian_and_stays_on_the_pole_row() {
        // 3 rows (−90, 0, 90) × 4 columns (−180, −90, 0, 90): the last cell wraps to column 0.
        let v = [0., 1., 2., 3., 10., 11., 12., 13., 20., 20., 20., 20.];
        let g = GeoidGrid::from_gtx_bytes(&gtx(-90.0, -180.0, 90.0, 90.0, 3, 4, &v)).unwrap();
        assert!(g.is_global_in_longitude());
        // Halfway between 90° (13) and 180° = −180° (10).
        let (la, lo) = rad(0.0, 135.0);
        assert!((g.undulation_m(la, lo).unwrap() - 11.5).abs() < 1e-9);
        for lon in [180.0, -180.0, 540.0, -540.0] {
            let (la, lo) = rad(0.0, lon);
            assert!((g.undulation_m(la, lo).unwrap() - 10.0).abs() < 1e-9, "{lon}");
        }
        let (la, lo) = rad(0.0, -225.0); // = 135°
        assert!((g.undulation_m(la, lo).unwrap() - 11.5).abs() < 1e-9);
        for lon in [-180.0, 0.0, 77.0, 179.9] {
            let (la, lo) = rad(90.0, lon);
            assert!((g.undulation_m(la, lo).unwrap() - 20.0).abs() < 1e-9, "{lon}");
        }
        let (la, lo) = rad(90.000001, 0.0);
        assert!(g.undulation_m(la, lo).is_err());
    }

    #[test]
    fn nodata_nodes_are_left_out() {
        let g =
            GeoidGrid::from_gtx_bytes(&gtx(0.0, 0.0, 1.0, 1.0, 2, 2, &[GTX_NODATA, 4.0, 4.0, 4.0]))
                .unwrap();
        let (la, lo) = rad(0.5, 0.5);
        assert!((g.undulation_m(la, lo).unwrap() - 4.0).abs() < 1e-9);
        let g = GeoidGrid::from_gtx_bytes(&gtx(
            0.0,
            0.0,
            1.0,
            1.0,
            2,
            2,
            &[f32::NAN, -9999.0, 5e3, GTX_NODATA],
        ))
        .unwrap();
        assert!(matches!(g.undulation_m(la, lo), Err(GeoidError::NoData { .. })));
    }

    #[test]
    fn truncated_and_hostile_files_are_errors_not_panics() {
        let good = gtx(-90.0, -180.0, 90.0, 90.0, 3, 4, &[0.0; 12]);
        for n in 0..good.len() {
            let e = GeoidGrid::from_gtx_bytes(&good[..n]).unwrap_err();
            assert!(
                matches!(e, GeoidError::TooShort { .. } | GeoidError::SizeMismatch { .. }),
                "{n}: {e}"
            );
        }
        let mut long = good.clone();
        long.push(0);
        assert!(matches!(GeoidGrid::from_gtx_bytes(&long), Err(GeoidError::SizeMismatch { .. })));
        // Headers that would make a reader allocate terabytes, or divide by zero, or wrap.
        for h in [
            gtx(0.0, 0.0, 1.0, 1.0, i32::MAX, i32::MAX, &[]),
            gtx(0.0, 0.0, 1.0, 1.0, -1, 4, &[]),
            gtx(0.0, 0.0, 1.0, 1.0, 0, 4, &[]),
            gtx(0.0, 0.0, 0.0, 1.0, 2, 2, &[0.0; 4]),
            gtx(0.0, 0.0, 1.0, -1.0, 2, 2, &[0.0; 4]),
            gtx(0.0, 0.0, f64::NAN, 1.0, 2, 2, &[0.0; 4]),
            gtx(f64::NAN, 0.0, 1.0, 1.0, 2, 2, &[0.0; 4]),
            gtx(0.0, f64::INFINITY, 1.0, 1.0, 2, 2, &[0.0; 4]),
            gtx(95.0, 0.0, 1.0, 1.0, 2, 2, &[0.0; 4]),
            gtx(80.0, 0.0, 20.0, 1.0, 2, 2, &[0.0; 4]),
            gtx(0.0, 0.0, 1.0, 200.0, 2, 3, &[0.0; 6]),
        ] {
            assert!(GeoidGrid::from_gtx_bytes(&h).is_err(), "{:?}", &h[..40]);
        }
        // TIFF magics: a TIFF reader's errors, never a panic (GeoTIFF is read by from_bytes).
        for magic in [&b"II*\0"[..], b"MM\0*", b"II+\0"] {
            let mut t = magic.to_vec();
            t.resize(100, 0);
            assert!(GeoidGrid::from_gtx_bytes(&t).is_err());
            assert!(GeoidGrid::from_bytes(&t).is_err());
            for n in 0..t.len() {
                assert!(GeoidGrid::from_bytes(&t[..n]).is_err());
            }
        }
    }

    #[test]
    fn the_length_check_needs_only_the_header() {
        let v = [0.0f32; 12];
        let bytes = gtx(-90.0, -180.0, 90.0, 90.0, 3, 4, &v);
        let len = bytes.len() as u64;
        assert_eq!(GeoidGrid::check_file_len(&bytes[..40], len), Ok(()));
        assert!(matches!(
            GeoidGrid::check_file_len(&bytes[..40], len - 1),
            Err(GeoidError::SizeMismatch { expected: 88, actual: 87, .. })
        ));
        // A header claiming 4 TB in a 44-byte file.
        let huge = gtx(0.0, 0.0, 1e-5, 1e-5, 1 << 20, 1 << 20, &[1.0]);
        assert!(matches!(
            GeoidGrid::check_file_len(&huge, 44),
            Err(GeoidError::SizeMismatch { expected: 4_398_046_511_144, .. })
        ));
        assert!(matches!(
            GeoidGrid::check_file_len(&bytes[..7], 7),
            Err(GeoidError::TooShort { len: 7 })
        ));
        assert_eq!(GeoidGrid::check_file_len(b"II*\0", 1000), Ok(()));
        assert!(matches!(
            GeoidGrid::check_file_len(b"MM\0*", MAX_GEOTIFF_BYTES + 1),
            Err(GeoidError::TooLarge { .. })
        ));
    }
}
