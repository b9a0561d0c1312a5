//! The face-normal network (thesis §6.2, the cross-modal network): a photo and its 468
//! landmarks → a unit normal per photo pixel of the face, in the camera frame.
//!
//! Normative definitions: `docs/face-normals.md` (shared with the Python side,
//! `training/mien_training/normals/predict.py`, which this module mirrors).
//!
//! **Bundle** (`assets/models/face-normals/`, [`NetworkManifest`]): `manifest.json` with
//! `"format": "mien-network"`, `"kind": "face_normals"`, the graph file, its input
//! (`image`, `[B, 3, R, R]`), its outputs (`normals` `[B, 3, R, R]`, `mask` `[B, 1, R, R]`,
//! found by name) and the crop rule (`crop.scale` 1.1, `crop.resolution` R = 128).
//!
//! **Crop** ([`CropBox`]): the tightest square around the landmarks' (x, y) (side = the
//! longer side of their bounding box, centred on it), scaled by `crop.scale` about its
//! centre; in photo pixels (x right, y down, pixel centres at +0.5) it is
//! `(left, top, side)`. Crop pixel (u, v) samples the photo at
//! `(left + (u + 0.5)·side/R, top + (v + 0.5)·side/R)`, bilinearly, with photo pixels
//! outside the picture reading 0. The input tensor is NCHW, RGB in [0, 1] (8-bit / 255;
//! a grey photo arrives from [`crate::image_input`] as three equal channels).
//!
//! **Paste-back** ([`paste_back`]): photo pixel (i, j) reads the crop at
//! `c = ((i + 0.5 − left)·R/side − 0.5, (j + 0.5 − top)·R/side − 0.5)` (crop pixel
//! indices), bilinearly with the taps clamped to the crop; a pixel whose `c` lies outside
//! `[−0.5, R − 0.5]²` is outside the crop. Normals are renormalised after interpolation.
//!
//! **Face region** ([`FaceRegion`], the manifest's `face_region`): a pixel inside the
//! crop is face when its interpolated mask probability p reaches a threshold that depends
//! on whether its centre lies inside the filled polygon of the landmarks' face oval
//! ([`FACE_OVAL`], even-odd rule): `inside_min_probability` there (default 0: all of the
//! oval), `outside_min_probability` elsewhere (default 0.5: where the network is sure,
//! e.g. the upper forehead above the oval's top; `null`: never). The network's mask head
//! alone is not the face region: it learned the holes of its photometric-stereo training
//! targets (eyes, nostrils, the lips' parting), where a user wants detail; the oval fills
//! them. `"polygon": "none"` is an empty polygon, so the network mask alone at
//! `outside_min_probability` (by default the manifest's `outputs.mask.threshold`, 0.5),
//! as before the face oval. Defaults measured on the Yale B validation subjects
//! (`training/reports/app_normals.md`). Elsewhere the normal is exactly (0, 0, 0).
//!
//! **Frame of the normals**: camera frame, x to the image's right, y **up** in the image,
//! z toward the viewer; stored row-major from the top row (so +y points to row 0).
//! All arithmetic is f32.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{Vec2, Vec3};
use image::RgbImage;
use mien_model::SessionOptions;
use ort::session::Session;
use ort::value::{TensorRef, ValueType};

use crate::PhotoError;

/// `format` of a network manifest.
pub const NETWORK_FORMAT: &str = "mien-network";
/// `kind` of the face-normal network.
pub const FACE_NORMALS_KIND: &str = "face_normals";
/// Folder of the face-normal bundle, relative to the repository root.
pub const FACE_NORMALS_DIR: &str = "assets/models/face-normals";
/// Environment variable naming the folder of the model bundles (mien-app's).
pub const MODELS_DIR_VAR: &str = "MIEN_MODELS_DIR";

/// What [`NormalNet`] needs from `manifest.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkManifest {
    /// The bundle folder.
    pub dir: PathBuf,
    pub id: String,
    /// The graph file (absolute, or relative to the current folder as `dir` is).
    pub graph: PathBuf,
    /// Name of the image input.
    pub input: String,
    /// R: the network's square input and output side, in pixels.
    pub resolution: usize,
    /// Side of the crop square over the landmarks' bounding square.
    pub crop_scale: f32,
    /// Mask probability from which a pixel is face by the network alone
    /// (`outputs.mask.threshold`, 0.5).
    pub mask_threshold: f32,
    /// Which pixels of the map are face (`face_region`; see the module documentation).
    pub face_region: FaceRegion,
}

/// The 36 landmarks of the face oval, in order around it (starting at the forehead's top,
/// 10, going to the image's right, down to the chin, 152, and back up): the loop of
/// `FACEMESH_FACE_OVAL` in MediaPipe's face-mesh topology
/// (`mediapipe/python/solutions/face_mesh_connections.py`, google/mediapipe).
pub const FACE_OVAL: [usize; 36] = [
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
    148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
];

/// Mask probability a pixel inside the face oval needs when the manifest does not say
/// (measured on the Yale B validation subjects: `training/reports/app_normals.md`).
pub const DEFAULT_INSIDE_MIN_PROBABILITY: f32 = 0.0;
/// Mask probability a pixel outside the face oval needs when the manifest does not say.
pub const DEFAULT_OUTSIDE_MIN_PROBABILITY: f32 = 0.5;

/// The polygon that bounds the face region.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegionPolygon {
    /// The filled polygon of the landmarks' face oval ([`FACE_OVAL`]).
    FaceOval,
    /// No polygon: the network's mask alone.
    None,
}

/// Which pixels of the map are face: those whose mask probability reaches
/// `inside_min_probability` inside `polygon`, `outside_min_probability` outside it (`None`:
/// none outside).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceRegion {
    pub polygon: RegionPolygon,
    pub inside_min_probability: f32,
    pub outside_min_probability: Option<f32>,
}

impl Default for FaceRegion {
    fn default() -> Self {
        FaceRegion {
            polygon: RegionPolygon::FaceOval,
            inside_min_probability: DEFAULT_INSIDE_MIN_PROBABILITY,
            outside_min_probability: Some(DEFAULT_OUTSIDE_MIN_PROBABILITY),
        }
    }
}

impl NetworkManifest {
    /// Reads and checks `dir/manifest.json`.
    pub fn read(dir: &Path) -> Result<NetworkManifest, PhotoError> {
        let path = dir.join("manifest.json");
        let bad = |message: String| PhotoError::BadNetwork {
            path: path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                PhotoError::NetworkMissing {
                    path: path.clone(),
                    hint: network_hint(),
                }
            } else {
                PhotoError::Io {
                    path: path.clone(),
                    source,
                }
            }
        })?;
        let json: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| bad(format!("not valid JSON (a damaged copy?): {e}")))?;
        let string = |key: &str| json.get(key).and_then(serde_json::Value::as_str);
        match string("format") {
            Some(NETWORK_FORMAT) => {}
            Some(other) => {
                return Err(bad(format!(
                    "format is {other:?}, expected {NETWORK_FORMAT:?} (is this a face-model \
                     bundle rather than the face-normal network?)"
                )));
            }
            None => return Err(bad(format!("no \"format\" (expected {NETWORK_FORMAT:?})"))),
        }
        match string("kind") {
            Some(FACE_NORMALS_KIND) => {}
            other => {
                return Err(bad(format!(
                    "kind is {other:?}, expected {FACE_NORMALS_KIND:?}"
                )));
            }
        }
        let graph = string("graph").ok_or_else(|| bad("no \"graph\" file named".to_string()))?;
        let input = json
            .pointer("/input/name")
            .and_then(serde_json::Value::as_str)
            .unwrap_or("image")
            .to_string();
        let resolution = json
            .pointer("/crop/resolution")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| bad("no \"crop.resolution\"".to_string()))?;
        if !(8..=4096).contains(&resolution) {
            return Err(bad(format!(
                "crop.resolution {resolution} is not a side between 8 and 4096"
            )));
        }
        let crop_scale = json
            .pointer("/crop/scale")
            .and_then(serde_json::Value::as_f64)
            .ok_or_else(|| bad("no \"crop.scale\"".to_string()))? as f32;
        if !(crop_scale.is_finite() && (0.5..=4.0).contains(&crop_scale)) {
            return Err(bad(format!(
                "crop.scale {crop_scale} is not between 0.5 and 4"
            )));
        }
        let mask_threshold = json
            .pointer("/outputs/mask/threshold")
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.5) as f32;
        let polygon = match json
            .pointer("/face_region/polygon")
            .map(|v| v.as_str().ok_or(v))
        {
            None | Some(Ok("face_oval")) => RegionPolygon::FaceOval,
            Some(Ok("none")) => RegionPolygon::None,
            Some(other) => {
                return Err(bad(format!(
                    "face_region.polygon is {}, expected \"face_oval\" or \"none\"",
                    match other {
                        Ok(s) => format!("{s:?}"),
                        Err(v) => v.to_string(),
                    }
                )));
            }
        };
        let probability = |key: &str| -> Result<Option<Option<f32>>, PhotoError> {
            match json.pointer(&format!("/face_region/{key}")) {
                None => Ok(None),
                Some(serde_json::Value::Null) => Ok(Some(None)),
                Some(v) => v
                    .as_f64()
                    .map(|p| p as f32)
                    .filter(|p| (0.0..=1.0).contains(p))
                    .map(|p| Some(Some(p)))
                    .ok_or_else(|| {
                        bad(format!(
                            "face_region.{key} is {v}, expected a number in [0, 1] or null"
                        ))
                    }),
            }
        };
        let inside_min_probability = match probability("inside_min_probability")? {
            Some(Some(p)) => p,
            Some(None) => {
                return Err(bad(
                    "face_region.inside_min_probability is null, expected a number in [0, 1]"
                        .to_string(),
                ));
            }
            None => DEFAULT_INSIDE_MIN_PROBABILITY,
        };
        let outside_min_probability = match probability("outside_min_probability")? {
            Some(p) => p,
            None if polygon == RegionPolygon::None => Some(mask_threshold),
            None => Some(DEFAULT_OUTSIDE_MIN_PROBABILITY),
        };
        Ok(NetworkManifest {
            dir: dir.to_path_buf(),
            id: string("id").unwrap_or("face-normals").to_string(),
            graph: dir.join(graph),
            input,
            resolution: resolution as usize,
            crop_scale,
            mask_threshold,
            face_region: FaceRegion {
                polygon,
                inside_min_probability,
                outside_min_probability,
            },
        })
    }
}

fn network_hint() -> String {
    format!(
        "The face-normal network is the bundle {FACE_NORMALS_DIR}/ (manifest.json, \
         face_normals.onnx); give its folder with --model DIR, or set {MODELS_DIR_VAR} to \
         the folder holding face-normals/"
    )
}

/// `assets/models` of the source tree this crate was built from (the last fallback).
const SOURCE_MODELS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/models");

/// Finds the face-normal bundle: `$MIEN_MODELS_DIR/face-normals` if the variable is set
/// (then nothing else); else the first `assets/models/face-normals` with a manifest,
/// walking up from the executable's folder, from `CARGO_MANIFEST_DIR` and from the
/// current folder; last, the source tree's.
pub fn find_normal_net() -> Result<PathBuf, PhotoError> {
    let name = "face-normals";
    if let Some(dir) = std::env::var_os(MODELS_DIR_VAR).filter(|d| !d.is_empty()) {
        let dir = PathBuf::from(dir).join(name);
        return if dir.join("manifest.json").is_file() {
            Ok(dir)
        } else {
            Err(PhotoError::NetworkMissing {
                path: dir.join("manifest.json"),
                hint: network_hint(),
            })
        };
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
    let roots: Vec<PathBuf> = [exe_dir, manifest_dir, std::env::current_dir().ok()]
        .into_iter()
        .flatten()
        .collect();
    let mut candidates: Vec<PathBuf> = Vec::new();
    for root in &roots {
        for a in root.ancestors() {
            let c = a.join(FACE_NORMALS_DIR);
            if !candidates.contains(&c) {
                candidates.push(c);
            }
        }
    }
    candidates.push(PathBuf::from(SOURCE_MODELS_DIR).join(name));
    if let Some(found) = candidates
        .iter()
        .find(|c| c.join("manifest.json").is_file())
    {
        return Ok(found.clone());
    }
    Err(PhotoError::NetworkMissing {
        path: PathBuf::from(FACE_NORMALS_DIR).join("manifest.json"),
        hint: network_hint(),
    })
}

/// The square crop of the face, in photo pixels (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropBox {
    /// Left edge (x of the square's left side), photo pixels.
    pub left: f32,
    /// Top edge, photo pixels.
    pub top: f32,
    /// Side, photo pixels.
    pub side: f32,
}

impl CropBox {
    /// The crop rule on 2-D points: their bounding square (longer side, centred on the
    /// box) scaled by `scale` about its centre. `None` without points or with a
    /// non-finite one.
    pub fn of_points(points: impl IntoIterator<Item = Vec2>, scale: f32) -> Option<CropBox> {
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        let mut any = false;
        for p in points {
            if !p.is_finite() {
                return None;
            }
            lo = lo.min(p);
            hi = hi.max(p);
            any = true;
        }
        if !any {
            return None;
        }
        let side = (hi - lo).max_element() * scale;
        let c = (lo + hi) * 0.5;
        Some(CropBox {
            left: c.x - side * 0.5,
            top: c.y - side * 0.5,
            side,
        })
    }

    /// Photo coordinates of crop pixel (u, v)'s centre in an `r × r` crop.
    pub fn crop_to_photo(&self, u: usize, v: usize, r: usize) -> Vec2 {
        let step = self.side / r as f32;
        Vec2::new(
            self.left + (u as f32 + 0.5) * step,
            self.top + (v as f32 + 0.5) * step,
        )
    }

    /// Crop pixel index coordinates (centre of pixel k at k) of photo point `p`.
    pub fn photo_to_crop(&self, p: Vec2, r: usize) -> Vec2 {
        let k = r as f32 / self.side;
        Vec2::new((p.x - self.left) * k - 0.5, (p.y - self.top) * k - 0.5)
    }
}

/// Bilinear sample of a `w × h` grid of `C`-vectors at pixel index coordinates
/// (x, y) (pixel k's centre at k). With `zero_outside`, taps outside the grid read 0;
/// otherwise they are clamped to the border.
fn bilinear<const C: usize>(
    w: usize,
    h: usize,
    x: f32,
    y: f32,
    zero_outside: bool,
    fetch: impl Fn(usize, usize) -> [f32; C],
) -> [f32; C] {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let mut out = [0.0f32; C];
    for (dy, wy) in [(0i64, 1.0 - fy), (1, fy)] {
        for (dx, wx) in [(0i64, 1.0 - fx), (1, fx)] {
            let (mut xx, mut yy) = (x0 + dx, y0 + dy);
            let outside = xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64;
            if outside {
                if zero_outside {
                    continue;
                }
                xx = xx.clamp(0, w as i64 - 1);
                yy = yy.clamp(0, h as i64 - 1);
            }
            let wgt = wx * wy;
            if wgt == 0.0 {
                continue;
            }
            let v = fetch(xx as usize, yy as usize);
            for c in 0..C {
                out[c] += wgt * v[c];
            }
        }
    }
    out
}

/// Resamples the `w × h` grid `fetch` into an `r × r` crop (the crop rule: bilinear,
/// outside the grid reads 0) and returns it as `C` planes (CHW, row-major).
pub fn crop_planes<const C: usize>(
    w: usize,
    h: usize,
    crop: &CropBox,
    r: usize,
    fetch: impl Fn(usize, usize) -> [f32; C],
) -> Vec<f32> {
    let mut out = vec![0.0f32; C * r * r];
    for v in 0..r {
        for u in 0..r {
            let p = crop.crop_to_photo(u, v, r);
            let s = bilinear::<C>(w, h, p.x - 0.5, p.y - 0.5, true, &fetch);
            for c in 0..C {
                out[c * r * r + v * r + u] = s[c];
            }
        }
    }
    out
}

/// The network input of `image`: `[1, 3, r, r]` RGB in [0, 1] (see [`crop_planes`]).
pub fn crop_image(image: &RgbImage, crop: &CropBox, r: usize) -> Vec<f32> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let raw = image.as_raw();
    crop_planes::<3>(w, h, crop, r, |x, y| {
        let i = (y * w + x) * 3;
        [
            f32::from(raw[i]) / 255.0,
            f32::from(raw[i + 1]) / 255.0,
            f32::from(raw[i + 2]) / 255.0,
        ]
    })
}

/// Maps the network's `normals` (`3 × r × r`, CHW) and `mask` (`r × r`) back onto a
/// `width × height` photo with the network's mask alone as the face (probability at
/// least `threshold`): [`paste_back_in_region`] with an empty polygon.
pub fn paste_back(
    normals: &[f32],
    mask: &[f32],
    r: usize,
    crop: &CropBox,
    width: u32,
    height: u32,
    threshold: f32,
) -> (Vec<[f32; 3]>, Vec<bool>) {
    let region = FaceRegion {
        polygon: RegionPolygon::None,
        inside_min_probability: threshold,
        outside_min_probability: Some(threshold),
    };
    paste_back_in_region(normals, mask, r, crop, width, height, &region, None)
}

/// The pixels of a `width × height` photo whose centre lies inside `polygon` (photo
/// pixels, closed implicitly; even-odd rule), row-major. A scanline fill: per row, the
/// crossings of the edges with the row's centre line, sorted, filled pairwise.
pub fn polygon_mask(polygon: &[Vec2], width: u32, height: u32) -> Vec<bool> {
    let (w, h) = (width as usize, height as usize);
    let mut inside = vec![false; w * h];
    if polygon.len() < 3 || polygon.iter().any(|p| !p.is_finite()) {
        return inside;
    }
    let (lo, hi) = polygon
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    // Rows whose centre j + 0.5 can lie in [lo, hi].
    let first = (lo - 0.5).ceil().max(0.0) as usize;
    let last = ((hi - 0.5).floor() + 1.0).clamp(0.0, h as f32) as usize;
    let mut xs: Vec<f32> = Vec::with_capacity(polygon.len());
    for j in first..last {
        let y = j as f32 + 0.5;
        xs.clear();
        for (k, a) in polygon.iter().enumerate() {
            let b = polygon[(k + 1) % polygon.len()];
            if (a.y <= y) != (b.y <= y) {
                xs.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        xs.sort_by(f32::total_cmp);
        for pair in xs.chunks_exact(2) {
            // Pixels i with pair[0] <= i + 0.5 < pair[1].
            let from = (pair[0] - 0.5).ceil().clamp(0.0, w as f32) as usize;
            let to = (pair[1] - 0.5).ceil().clamp(0.0, w as f32) as usize;
            inside[j * w + from..j * w + to.max(from)].fill(true);
        }
    }
    inside
}

/// The face-oval polygon ([`FACE_OVAL`]) of 468 landmarks, in photo pixels; `None` with
/// fewer landmarks.
pub fn face_oval(landmarks: &[Vec3]) -> Option<Vec<Vec2>> {
    FACE_OVAL
        .iter()
        .map(|&i| landmarks.get(i).map(|p| p.truncate()))
        .collect()
}

/// Maps the network's `normals` (`3 × r × r`, CHW) and `mask` (`r × r`) back onto a
/// `width × height` photo (see the module documentation): unit normals inside the face,
/// (0, 0, 0) elsewhere, and the face mask. A pixel is face when it is inside the crop and
/// its interpolated mask probability reaches `region.inside_min_probability` if its
/// centre lies inside `polygon` ([`polygon_mask`]; `None` is the empty polygon), else
/// `region.outside_min_probability` (`None`: never). `region.polygon` is not read: the
/// caller gives the polygon.
#[allow(clippy::too_many_arguments)]
pub fn paste_back_in_region(
    normals: &[f32],
    mask: &[f32],
    r: usize,
    crop: &CropBox,
    width: u32,
    height: u32,
    region: &FaceRegion,
    polygon: Option<&[Vec2]>,
) -> (Vec<[f32; 3]>, Vec<bool>) {
    let (w, h) = (width as usize, height as usize);
    let mut out = vec![[0.0f32; 3]; w * h];
    let mut face = vec![false; w * h];
    if normals.len() < 3 * r * r || mask.len() < r * r || r == 0 {
        return (out, face);
    }
    let inside = polygon.map(|p| polygon_mask(p, width, height));
    let plane = r * r;
    let lim = r as f32 - 0.5;
    for j in 0..h {
        for i in 0..w {
            let threshold = if inside.as_ref().is_some_and(|m| m[j * w + i]) {
                region.inside_min_probability
            } else {
                match region.outside_min_probability {
                    Some(t) => t,
                    None => continue,
                }
            };
            let c = crop.photo_to_crop(Vec2::new(i as f32 + 0.5, j as f32 + 0.5), r);
            if !(c.x >= -0.5 && c.x <= lim && c.y >= -0.5 && c.y <= lim) {
                continue;
            }
            let [m] = bilinear::<1>(r, r, c.x, c.y, false, |x, y| [mask[y * r + x]]);
            // A NaN probability is not face.
            if m.is_nan() || m < threshold {
                continue;
            }
            let n = bilinear::<3>(r, r, c.x, c.y, false, |x, y| {
                let k = y * r + x;
                [normals[k], normals[plane + k], normals[2 * plane + k]]
            });
            let n = Vec3::from_array(n);
            let len = n.length();
            if !(len > 1e-6 && len.is_finite()) {
                continue;
            }
            out[j * w + i] = (n / len).to_array();
            face[j * w + i] = true;
        }
    }
    (out, face)
}

/// Milliseconds of the network's stages.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NetTimings {
    /// Crop box and resampling into the input tensor.
    pub crop_ms: f64,
    /// The ONNX Runtime run.
    pub network_ms: f64,
    /// Mapping the outputs back onto the photo.
    pub paste_ms: f64,
}

/// A photo's normal map.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotoNormals {
    pub width: u32,
    pub height: u32,
    /// `width × height` unit normals, row-major from the top row, camera frame (x right,
    /// y up, z toward the viewer); exactly (0, 0, 0) outside the face.
    pub normals: Vec<[f32; 3]>,
    /// `width × height`: whether the pixel carries a normal.
    pub mask: Vec<bool>,
    /// The crop the network saw, in photo pixels.
    pub crop: CropBox,
    pub timings: NetTimings,
}

impl PhotoNormals {
    /// Number of face pixels.
    pub fn face_pixels(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }
}

/// The face-normal network's ONNX Runtime session, opened once for many photos.
pub struct NormalNet {
    session: Session,
    manifest: NetworkManifest,
    normals_output: String,
    mask_output: String,
}

impl std::fmt::Debug for NormalNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NormalNet")
            .field("manifest", &self.manifest)
            .finish_non_exhaustive()
    }
}

impl NormalNet {
    /// Opens the bundle in `dir` (`manifest.json` and its graph), checking the graph's
    /// input and outputs against the manifest.
    pub fn open(dir: &Path, options: &SessionOptions) -> Result<NormalNet, PhotoError> {
        let manifest = NetworkManifest::read(dir)?;
        let graph = &manifest.graph;
        if !graph.is_file() {
            return Err(PhotoError::NetworkMissing {
                path: graph.clone(),
                hint: network_hint(),
            });
        }
        let session = mien_model::open_session(graph, options).map_err(|e| match e {
            mien_model::ModelError::InvalidOnnx { path, message } => {
                PhotoError::BadNetwork { path, message }
            }
            other => PhotoError::from(other),
        })?;
        let bad = |message: String| PhotoError::BadNetwork {
            path: graph.clone(),
            message,
        };
        let r = manifest.resolution as i64;
        let input = session
            .inputs()
            .iter()
            .find(|i| i.name() == manifest.input)
            .ok_or_else(|| {
                bad(format!(
                    "the graph has no input {:?} (inputs: {})",
                    manifest.input,
                    names(session.inputs().iter().map(|i| i.name()))
                ))
            })?;
        check_shape(input.dtype(), &[1, 3, r, r]).map_err(|got| {
            bad(format!(
                "input {:?} has shape {got}, expected [B, 3, {r}, {r}]",
                manifest.input
            ))
        })?;
        let mut normals_output = None;
        let mut mask_output = None;
        for o in session.outputs() {
            match o.name() {
                "normals" => {
                    check_shape(o.dtype(), &[1, 3, r, r]).map_err(|got| {
                        bad(format!(
                            "output \"normals\" has shape {got}, expected [B, 3, {r}, {r}]"
                        ))
                    })?;
                    normals_output = Some(o.name().to_string());
                }
                "mask" => {
                    check_shape(o.dtype(), &[1, 1, r, r]).map_err(|got| {
                        bad(format!(
                            "output \"mask\" has shape {got}, expected [B, 1, {r}, {r}]"
                        ))
                    })?;
                    mask_output = Some(o.name().to_string());
                }
                _ => {}
            }
        }
        let outputs = names(session.outputs().iter().map(|o| o.name()));
        let (Some(normals_output), Some(mask_output)) = (normals_output, mask_output) else {
            return Err(bad(format!(
                "the graph needs outputs \"normals\" and \"mask\" (it has: {outputs})"
            )));
        };
        Ok(NormalNet {
            session,
            manifest,
            normals_output,
            mask_output,
        })
    }

    /// The manifest the network was opened with.
    pub fn manifest(&self) -> &NetworkManifest {
        &self.manifest
    }

    /// The crop box of a face's landmarks (x, y in photo pixels).
    pub fn crop_box(&self, landmarks: &[Vec3]) -> Option<CropBox> {
        CropBox::of_points(
            landmarks.iter().map(|p| p.truncate()),
            self.manifest.crop_scale,
        )
    }

    /// The normal map of `photo` (8-bit RGB, upright) whose face has `landmarks` (468
    /// points, x and y in photo pixels).
    pub fn run(
        &mut self,
        photo: &RgbImage,
        landmarks: &[Vec3],
    ) -> Result<PhotoNormals, PhotoError> {
        let r = self.manifest.resolution;
        let t0 = Instant::now();
        let crop = self
            .crop_box(landmarks)
            .filter(|c| c.side > 1.0)
            .ok_or_else(|| PhotoError::NoFace {
                detail: "the landmarks give no crop (none, non-finite, or all in one place)"
                    .to_string(),
            })?;
        let tensor = crop_image(photo, &crop, r);
        let crop_ms = ms(t0);
        let t1 = Instant::now();
        let input = TensorRef::from_array_view(([1usize, 3, r, r], &tensor[..]))
            .map_err(|e| PhotoError::Runtime(format!("face-normal network input: {e}")))?;
        let outputs = self
            .session
            .run(ort::inputs![self.manifest.input.as_str() => input])
            .map_err(|e| PhotoError::Runtime(format!("the face-normal network failed: {e}")))?;
        let read = |name: &str, len: usize| -> Result<Vec<f32>, PhotoError> {
            let value = outputs.get(name).ok_or_else(|| {
                PhotoError::Runtime(format!("the face-normal network gave no output {name:?}"))
            })?;
            let (_, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| PhotoError::Runtime(format!("face-normal output {name:?}: {e}")))?;
            if data.len() != len {
                return Err(PhotoError::Runtime(format!(
                    "face-normal output {name:?} has {} values, expected {len}",
                    data.len()
                )));
            }
            Ok(data.to_vec())
        };
        let normals = read(&self.normals_output, 3 * r * r)?;
        let mask = read(&self.mask_output, r * r)?;
        drop(outputs);
        let network_ms = ms(t1);
        let t2 = Instant::now();
        let (width, height) = photo.dimensions();
        let region = self.manifest.face_region;
        let oval = match region.polygon {
            RegionPolygon::FaceOval => {
                Some(face_oval(landmarks).ok_or_else(|| PhotoError::NoFace {
                    detail: format!(
                        "{} landmarks, the face oval needs {}",
                        landmarks.len(),
                        crate::landmarks::NUM_LANDMARKS
                    ),
                })?)
            }
            RegionPolygon::None => None,
        };
        let (normals, mask) = paste_back_in_region(
            &normals,
            &mask,
            r,
            &crop,
            width,
            height,
            &region,
            oval.as_deref(),
        );
        Ok(PhotoNormals {
            width,
            height,
            normals,
            mask,
            crop,
            timings: NetTimings {
                crop_ms,
                network_ms,
                paste_ms: ms(t2),
            },
        })
    }
}

fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<String> = it.map(|n| format!("{n:?}")).collect();
    if v.is_empty() {
        "none".to_string()
    } else {
        v.join(", ")
    }
}

/// Ok when `dtype` is a tensor of `want`'s rank whose fixed dimensions agree (negative
/// = dynamic); else the shape found, for the message.
fn check_shape(dtype: &ValueType, want: &[i64]) -> Result<(), String> {
    let ValueType::Tensor { shape, .. } = dtype else {
        return Err("(not a tensor)".to_string());
    };
    let dims: &[i64] = shape;
    let ok = dims.len() == want.len() && dims.iter().zip(want).all(|(&g, &w)| g < 0 || g == w);
    if ok { Ok(()) } else { Err(format!("{dims:?}")) }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_box_of_known_points() {
        // Bounding box x 10..50 (40 wide), y 20..100 (80 high): square side 80, centred
        // at (30, 60), × 1.1 → 88.
        let pts = [
            Vec2::new(10.0, 20.0),
            Vec2::new(50.0, 100.0),
            Vec2::new(30.0, 60.0),
        ];
        let c = CropBox::of_points(pts, 1.1).unwrap();
        assert!((c.side - 88.0).abs() < 1e-4, "{c:?}");
        assert!((c.left - (30.0 - 44.0)).abs() < 1e-4, "{c:?}");
        assert!((c.top - (60.0 - 44.0)).abs() < 1e-4, "{c:?}");
        // Crop pixel 0's centre and the inverse map.
        let p = c.crop_to_photo(0, 0, 128);
        assert!((p.x - (c.left + 0.5 * 88.0 / 128.0)).abs() < 1e-4);
        let q = c.photo_to_crop(p, 128);
        assert!(q.length() < 1e-4, "{q}");
        assert!(CropBox::of_points([], 1.1).is_none());
        assert!(CropBox::of_points([Vec2::new(f32::NAN, 0.0)], 1.1).is_none());
    }

    fn smooth(x: f32, y: f32) -> [f32; 3] {
        Vec3::new(0.4 * (x / 60.0).sin(), 0.3 * (y / 80.0).cos(), 1.0)
            .normalize()
            .to_array()
    }

    #[test]
    fn crop_then_paste_back_is_the_identity_on_a_smooth_field() {
        let (w, h) = (220u32, 180u32);
        let field: Vec<[f32; 3]> = (0..h)
            .flat_map(|j| (0..w).map(move |i| smooth(i as f32 + 0.5, j as f32 + 0.5)))
            .collect();
        let crop =
            CropBox::of_points([Vec2::new(60.0, 40.0), Vec2::new(170.0, 150.0)], 1.1).unwrap();
        let r = 128;
        let planes = crop_planes::<3>(w as usize, h as usize, &crop, r, |x, y| {
            field[y * w as usize + x]
        });
        let mask = vec![1.0f32; r * r];
        let (back, face) = paste_back(&planes, &mask, r, &crop, w, h, 0.5);
        let mut checked = 0;
        for j in 0..h as usize {
            for i in 0..w as usize {
                let c = crop.photo_to_crop(Vec2::new(i as f32 + 0.5, j as f32 + 0.5), r);
                let well_inside =
                    c.x >= 1.0 && c.y >= 1.0 && c.x <= r as f32 - 2.0 && c.y <= r as f32 - 2.0;
                if !well_inside {
                    continue;
                }
                assert!(face[j * w as usize + i]);
                let d = Vec3::from_array(back[j * w as usize + i])
                    - Vec3::from_array(field[j * w as usize + i]);
                assert!(d.length() < 1e-3, "({i}, {j}): {d}");
                checked += 1;
            }
        }
        assert!(checked > 10_000, "{checked}");
    }

    #[test]
    fn normals_outside_the_crop_or_mask_are_zero() {
        let (w, h) = (100u32, 80u32);
        let r = 16;
        let crop = CropBox {
            left: 30.0,
            top: 20.0,
            side: 32.0,
        };
        let mut planes = vec![0.0f32; 3 * r * r];
        planes[2 * r * r..].fill(1.0); // (0, 0, 1) everywhere
        // Mask: left half of the crop face, right half not.
        let mask: Vec<f32> = (0..r * r)
            .map(|k| if k % r < r / 2 { 0.9 } else { 0.1 })
            .collect();
        let (n, face) = paste_back(&planes, &mask, r, &crop, w, h, 0.5);
        for j in 0..h as usize {
            for i in 0..w as usize {
                let (x, y) = (i as f32 + 0.5, j as f32 + 0.5);
                let inside = (30.0..=62.0).contains(&x) && (20.0..=52.0).contains(&y);
                let k = j * w as usize + i;
                if !inside || x > 47.0 {
                    assert!(!face[k], "({i}, {j})");
                    assert_eq!(n[k], [0.0, 0.0, 0.0], "({i}, {j})");
                }
                if face[k] {
                    assert!((Vec3::from_array(n[k]).length() - 1.0).abs() < 1e-5);
                }
            }
        }
        assert!(face.iter().any(|&f| f));
    }

    #[test]
    fn polygon_mask_fills_pixel_centres_inside() {
        // A square 10..20 × 5..15: pixel centres 10.5..19.5 → columns 10..=19, rows 5..=14.
        let square = [
            Vec2::new(10.0, 5.0),
            Vec2::new(20.0, 5.0),
            Vec2::new(20.0, 15.0),
            Vec2::new(10.0, 15.0),
        ];
        let (w, h) = (30u32, 20u32);
        let m = polygon_mask(&square, w, h);
        for j in 0..h as usize {
            for i in 0..w as usize {
                let want = (10..20).contains(&i) && (5..15).contains(&j);
                assert_eq!(m[j * w as usize + i], want, "({i}, {j})");
            }
        }
        // A triangle: inside where the pixel centre is, by the even-odd rule; clipped to
        // the photo; reversed order gives the same.
        let tri = [
            Vec2::new(-5.0, -5.0),
            Vec2::new(25.0, 2.0),
            Vec2::new(3.0, 30.0),
        ];
        let m = polygon_mask(&tri, w, h);
        let rev: Vec<Vec2> = tri.iter().rev().copied().collect();
        assert_eq!(m, polygon_mask(&rev, w, h));
        let cross = |a: Vec2, b: Vec2, p: Vec2| (b - a).perp_dot(p - a);
        let mut n = 0;
        for j in 0..h as usize {
            for i in 0..w as usize {
                let p = Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
                let s = [
                    cross(tri[0], tri[1], p),
                    cross(tri[1], tri[2], p),
                    cross(tri[2], tri[0], p),
                ];
                let inside = s.iter().all(|&v| v > 0.0) || s.iter().all(|&v| v < 0.0);
                assert_eq!(m[j * w as usize + i], inside, "({i}, {j})");
                n += usize::from(inside);
            }
        }
        assert!(n > 100, "{n}");
        assert!(!polygon_mask(&square[..2], w, h).iter().any(|&b| b));
    }

    #[test]
    fn the_face_region_keeps_the_oval_and_drops_the_rest() {
        // A synthetic oval: the 36 oval landmarks on an ellipse about (50, 40).
        let mut landmarks = vec![Vec3::new(50.0, 40.0, 0.0); 468];
        for (k, &i) in FACE_OVAL.iter().enumerate() {
            let a = std::f32::consts::TAU * k as f32 / FACE_OVAL.len() as f32;
            landmarks[i] = Vec3::new(50.0 + 20.0 * a.sin(), 40.0 - 30.0 * a.cos(), 0.0);
        }
        let oval = face_oval(&landmarks).unwrap();
        assert_eq!(oval[0], Vec2::new(50.0, 10.0));
        assert!(face_oval(&landmarks[..400]).is_none());
        let (w, h) = (100u32, 80u32);
        let r = 16;
        let crop = CropBox {
            left: 10.0,
            top: 0.0,
            side: 80.0,
        };
        let mut planes = vec![0.0f32; 3 * r * r];
        planes[2 * r * r..].fill(1.0);
        // The network's mask has a hole in the middle (an "eye") at probability 0.2.
        let mask: Vec<f32> = (0..r * r)
            .map(|k| {
                let (u, v) = (k % r, k / r);
                if (6..10).contains(&u) && (6..10).contains(&v) {
                    0.2
                } else {
                    0.9
                }
            })
            .collect();
        let (_, alone) = paste_back(&planes, &mask, r, &crop, w, h, 0.5);
        let centre = 40 * w as usize + 50;
        assert!(!alone[centre], "the network's hole");
        let oval_only = FaceRegion {
            polygon: RegionPolygon::FaceOval,
            inside_min_probability: 0.1,
            outside_min_probability: None,
        };
        let (n, face) = paste_back_in_region(
            &planes,
            &mask,
            r,
            &crop,
            w,
            h,
            &oval_only,
            Some(oval.as_slice()),
        );
        assert!(face[centre], "the oval fills the hole");
        let poly = polygon_mask(&oval, w, h);
        for k in 0..(w * h) as usize {
            assert!(!face[k] || poly[k], "{k}: face outside the oval");
            if !face[k] {
                assert_eq!(n[k], [0.0, 0.0, 0.0]);
            }
        }
        // Inside the oval every pixel is face at this threshold (the crop covers it).
        assert_eq!(face, poly);
        let strict = FaceRegion {
            inside_min_probability: 0.5,
            ..oval_only
        };
        let (_, strict) = paste_back_in_region(
            &planes,
            &mask,
            r,
            &crop,
            w,
            h,
            &strict,
            Some(oval.as_slice()),
        );
        assert!(!strict[centre]);
        // The default: all of the oval, and outside it where the network is sure (0.9
        // inside the crop, which reaches beyond the oval).
        let (_, union) = paste_back_in_region(
            &planes,
            &mask,
            r,
            &crop,
            w,
            h,
            &FaceRegion::default(),
            Some(oval.as_slice()),
        );
        let (_, crop_only) = paste_back(&planes, &vec![1.0; r * r], r, &crop, w, h, 0.5);
        for k in 0..(w * h) as usize {
            assert_eq!(union[k], poly[k] || (alone[k] && crop_only[k]), "{k}");
        }
        assert!(union.iter().filter(|&&b| b).count() > poly.iter().filter(|&&b| b).count());
    }

    #[test]
    fn crop_reads_zero_outside_the_photo() {
        let img = RgbImage::from_pixel(40, 40, image::Rgb([255, 255, 255]));
        let crop = CropBox {
            left: -40.0,
            top: 0.0,
            side: 80.0,
        };
        let t = crop_image(&img, &crop, 8);
        // Column 0 samples x = -35: outside → 0; column 7 samples x = 35 → 1.
        assert_eq!(t[0], 0.0);
        assert!((t[7] - 1.0).abs() < 1e-6);
        assert!((t[2 * 64 + 7] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn manifest_errors_are_typed() {
        let dir = std::env::temp_dir().join(format!("mien-normal-net-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert!(matches!(
            NetworkManifest::read(&dir),
            Err(PhotoError::NetworkMissing { .. })
        ));
        std::fs::write(dir.join("manifest.json"), "{ \"format\": ").unwrap();
        let e = NetworkManifest::read(&dir).unwrap_err();
        assert!(matches!(e, PhotoError::BadNetwork { .. }), "{e}");
        std::fs::write(
            dir.join("manifest.json"),
            r#"{"format": "mien-bundle", "kind": "face_normals"}"#,
        )
        .unwrap();
        let e = NetworkManifest::read(&dir).unwrap_err().to_string();
        assert!(e.contains("mien-network"), "{e}");
        std::fs::write(
            dir.join("manifest.json"),
            r#"{"format": "mien-network", "kind": "face_normals", "graph": "g.onnx",
                "crop": {"scale": 1.1, "resolution": 128}}"#,
        )
        .unwrap();
        let m = NetworkManifest::read(&dir).unwrap();
        assert_eq!(m.resolution, 128);
        assert_eq!(m.input, "image");
        assert_eq!(m.mask_threshold, 0.5);
        assert_eq!(m.face_region, FaceRegion::default());
        let with_region = |region: &str| {
            std::fs::write(
                dir.join("manifest.json"),
                format!(
                    r#"{{"format": "mien-network", "kind": "face_normals", "graph": "g.onnx",
                        "crop": {{"scale": 1.1, "resolution": 128}}, "face_region": {region}}}"#
                ),
            )
            .unwrap();
            NetworkManifest::read(&dir)
        };
        let m = with_region(r#"{"polygon": "none"}"#).unwrap();
        assert_eq!(m.face_region.polygon, RegionPolygon::None);
        assert_eq!(m.face_region.outside_min_probability, Some(0.5));
        let m = with_region(
            r#"{"polygon": "face_oval", "inside_min_probability": 0.25,
                "outside_min_probability": null}"#,
        )
        .unwrap();
        assert_eq!(m.face_region.polygon, RegionPolygon::FaceOval);
        assert_eq!(m.face_region.inside_min_probability, 0.25);
        assert_eq!(m.face_region.outside_min_probability, None);
        for bad in [
            r#"{"polygon": "hull"}"#,
            r#"{"polygon": 3}"#,
            r#"{"inside_min_probability": 1.5}"#,
            r#"{"inside_min_probability": null}"#,
            r#"{"outside_min_probability": "low"}"#,
        ] {
            let e = with_region(bad).unwrap_err();
            assert!(matches!(e, PhotoError::BadNetwork { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("face_region"), "{bad}: {e}");
        }
        std::fs::write(
            dir.join("manifest.json"),
            r#"{"format": "mien-network", "kind": "face_normals", "graph": "g.onnx",
                "crop": {"scale": 1.1, "resolution": 128}}"#,
        )
        .unwrap();
        let e = NormalNet::open(&dir, &SessionOptions::default()).unwrap_err();
        assert!(matches!(e, PhotoError::NetworkMissing { .. }), "{e}");
        std::fs::write(dir.join("g.onnx"), b"not a graph").unwrap();
        if mien_model::init_onnx_runtime().is_ok() {
            let e = NormalNet::open(&dir, &SessionOptions::default()).unwrap_err();
            assert!(matches!(e, PhotoError::BadNetwork { .. }), "{e}");
            assert!(e.to_string().contains("g.onnx"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
