//! The renderer: a ray caster for level cameras over a flat ground with upright boxes.
//!
//! A level camera (rotation about the vertical only) sees one horizontal direction per image
//! column, so each column casts one 2D ray against the box footprints, and each pixel of the
//! column only walks the few boxes that ray crosses. Textures are procedural and anchored to
//! the world (façade, car and ground coordinates in metres), so a 3D point looks the same in
//! both cameras and in every frame.

use rayon::prelude::*;
use vo_dataset::GrayImage;

use crate::camera::CameraConfig;
use crate::noise::{
    aa_band, fbm, floor, gaussian, hash3, repair_patches, trunc_small, unit, value2,
};
use crate::route::GroundPose;
use crate::world::{
    Hills, Material, RoadGeom, RoadGrid, RoadProfile, SceneBox, CURB_WIDTH_M, LANE_EDGE_M,
    ROAD_HALF_WIDTH_M, SIDEWALK_WIDTH_M, VIEW_RANGE_M,
};

/// Nothing nearer than this is drawn (metres), so a box that reaches the camera is skipped.
const NEAR_M: f64 = 0.3;
/// Vertical faces are lit by a low sun from this horizontal direction (a heading) …
const SUN_HEADING: f64 = 2.3;
/// … with this much ambient light and this much direct light (faces away get only ambient),
/// so the faces of a box differ in brightness as in daylight.
const AMBIENT: f64 = 0.62;
const DIRECT: f64 = 0.38;

/// How a frame is finished after shading.
#[derive(Debug, Clone, Copy)]
pub struct Finish {
    /// Samples per pixel along each axis (1: one sample at the pixel centre).
    pub supersampling: u32,
    /// Exposure gain (1: nominal).
    pub gain: f64,
    /// Sensor noise, standard deviation in gray levels (0: none).
    pub noise_sigma: f64,
    /// Seeds the sensor noise (differs per frame and camera).
    pub noise_seed: u64,
    /// A colour sensor: the scene in colour through an RGGB Bayer mosaic, the noise per
    /// photosite, then bilinear demosaicing (see [`render_camera`]).
    pub colour: bool,
}

/// What a sample saw: its surface decides its colour.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Surface {
    Ground,
    Sky,
    /// Index into `Surroundings::boxes`.
    Box(u32),
    /// The distant hills (see [`crate::world::Hills`]).
    Hill,
}

/// A surface's colour as RGB factors with BT.601 luma 1, so the gray the reader makes of a
/// colour render is the gray render's brightness (before mosaic, noise and clipping).
fn surface_tint(surface: Surface, surroundings: &Surroundings<'_>) -> [f64; 3] {
    let raw: (f64, f64, f64) = match surface {
        Surface::Ground => (1.02, 1.0, 0.96),
        Surface::Sky => (0.82, 0.97, 1.35),
        // Green hills, blued by the haze.
        Surface::Hill => (0.85, 1.08, 1.05),
        Surface::Box(i) => {
            let b = surroundings.boxes[i as usize].b;
            let pick = |palette: &[(f64, f64, f64)]| {
                palette[(hash3(b.id, 0x7197, 0, 0) % palette.len() as u64) as usize]
            };
            match b.material {
                // Beige, brick, blue-grey, cream and white render.
                Material::Facade => pick(&[
                    (1.15, 1.0, 0.82),
                    (1.35, 0.9, 0.75),
                    (0.92, 1.0, 1.12),
                    (1.1, 1.05, 0.85),
                    (1.0, 1.0, 1.0),
                ]),
                // Red, blue, silver, dark green and yellow paint.
                Material::Car => pick(&[
                    (1.7, 0.7, 0.6),
                    (0.7, 0.9, 1.6),
                    (1.0, 1.0, 1.02),
                    (0.8, 1.1, 0.85),
                    (1.3, 1.1, 0.5),
                ]),
                Material::Pole | Material::Flat(_) => (1.0, 1.0, 1.0),
                Material::Trunk => (1.3, 0.95, 0.7),
                Material::GuardRail => (0.97, 1.0, 1.06),
                Material::Crown => (0.8, 1.15, 0.7),
            }
        }
    };
    let luma = 0.299 * raw.0 + 0.587 * raw.1 + 0.114 * raw.2;
    [raw.0 / luma, raw.1 / luma, raw.2 / luma]
}

/// The colour a photosite of an RGGB mosaic records: 0 red, 1 green, 2 blue.
#[inline]
fn bayer_channel(row: usize, col: usize) -> usize {
    match (row & 1, col & 1) {
        (0, 0) => 0,
        (1, 1) => 2,
        _ => 1,
    }
}

/// Bilinear demosaicing of an RGGB mosaic (`raw`, one value per photosite): each pixel's
/// missing colours are the means of the nearest photosites of that colour (two or four),
/// borders mirrored about the edge pixel so the mosaic's parity holds. 8-bit RGB, interleaved.
fn demosaic_bilinear(raw: &[f32], w: usize, h: usize) -> Vec<u8> {
    let mirror = |i: isize, n: usize| -> usize {
        if i < 0 {
            (-i) as usize
        } else if i as usize >= n {
            2 * (n - 1) - i as usize
        } else {
            i as usize
        }
        .min(n - 1)
    };
    let at = |r: isize, c: isize| raw[mirror(r, h) * w + mirror(c, w)];
    let mut rgb = vec![0u8; 3 * w * h];
    rgb.par_chunks_mut(3 * w)
        .enumerate()
        .for_each(|(row, out)| {
            let r = row as isize;
            for col in 0..w {
                let c = col as isize;
                let cross = 0.25 * (at(r - 1, c) + at(r + 1, c) + at(r, c - 1) + at(r, c + 1));
                let diagonal = 0.25
                    * (at(r - 1, c - 1) + at(r - 1, c + 1) + at(r + 1, c - 1) + at(r + 1, c + 1));
                let across = 0.5 * (at(r, c - 1) + at(r, c + 1));
                let along = 0.5 * (at(r - 1, c) + at(r + 1, c));
                let own = at(r, c);
                let [red, green, blue] = match (row & 1, col & 1) {
                    (0, 0) => [own, cross, diagonal],
                    (1, 1) => [diagonal, cross, own],
                    // Green in a red row: red left and right, blue above and below.
                    (0, _) => [across, own, along],
                    _ => [along, own, across],
                };
                for (k, v) in [red, green, blue].into_iter().enumerate() {
                    out[3 * col + k] = trunc_small(f64::from(v + 0.5).clamp(0.0, 255.0)) as u8;
                }
            }
        });
    rgb
}

/// The boxes and roads near one camera position.
pub struct Surroundings<'a> {
    pub boxes: Vec<Prepared<'a>>,
    pub roads: &'a [RoadGeom],
    pub grid: &'a RoadGrid,
    pub seed: u64,
    /// How the ground between the roads' centre lines looks.
    pub profile: RoadProfile,
    pub hills: Option<Hills>,
}

impl<'a> Surroundings<'a> {
    pub fn near(
        x: f64,
        z: f64,
        boxes: impl Iterator<Item = &'a SceneBox>,
        roads: &'a [RoadGeom],
        grid: &'a RoadGrid,
        seed: u64,
    ) -> Self {
        let range = VIEW_RANGE_M;
        let boxes = boxes
            .filter(|b| {
                let r = b.half_length.hypot(b.half_width);
                (b.centre_x - x).hypot(b.centre_z - z) < range + r
            })
            .map(|b| {
                let axes = b.axes();
                Prepared {
                    b,
                    axes,
                    light: face_normals(axes).map(|(nx, nz)| {
                        AMBIENT
                            + DIRECT * (nx * SUN_HEADING.sin() + nz * SUN_HEADING.cos()).max(0.0)
                    }),
                    facade: FacadeLayout::of(b),
                }
            })
            .collect();
        Self {
            boxes,
            roads,
            grid,
            seed,
            profile: RoadProfile::Street,
            hills: None,
        }
    }

    /// The world's road profile and hills (`near` assumes streets and no hills).
    pub fn in_world(self, profile: RoadProfile, hills: Option<Hills>) -> Self {
        Self {
            profile,
            hills,
            ..self
        }
    }
}

/// A box with its axes worked out once per frame (they cost a sine and a cosine).
pub struct Prepared<'a> {
    pub b: &'a SceneBox,
    pub axes: ((f64, f64), (f64, f64)),
    /// Light on each side face (see `Crossing::face`): a sine and a cosine per pixel before.
    light: [f64; 4],
    /// Used by façades only; computed for every box because it costs seven hashes, once per
    /// frame instead of once per pixel (it was a sixth of a façade pixel's cost).
    facade: FacadeLayout,
}

/// Outward normals of a box's side faces, in `Crossing::face` order.
#[inline]
fn face_normals(((ux, uz), (vx, vz)): ((f64, f64), (f64, f64))) -> [(f64, f64); 4] {
    [(ux, uz), (-ux, -uz), (vx, vz), (-vx, -vz)]
}

/// One ray–box crossing of a column.
#[derive(Debug, Clone, Copy)]
struct Crossing {
    /// Depths (camera z) where the column's ray enters and leaves the footprint.
    enter: f64,
    exit: f64,
    /// Camera-frame y (down) of the box's top and bottom: here, not behind `index`, because
    /// every sample tests them for every crossing it walks.
    y_top: f64,
    y_bottom: f64,
    /// Index into the surroundings' boxes.
    index: u32,
    /// Which side face the ray enters (0/1: across the length axis, 2/3: along it).
    face: u8,
    /// Position on that face, metres from its left end seen from outside.
    along: f64,
}

/// The 2D rays of all (sub)columns of one camera and the boxes each one crosses.
struct Columns {
    /// Per subcolumn: horizontal world direction for unit camera depth, the x slope and the
    /// sky's brightening towards the sun (it depends on the azimuth only).
    dir: Vec<(f64, f64, f64, f64)>,
    ranges: Vec<(u32, u32)>,
    crossings: Vec<Crossing>,
    /// 1 / fx: every sample needs its pixel's size, and a division costs a dozen
    /// multiplications' time.
    inv_fx: f64,
}

/// `ss`: subcolumns per pixel.
fn cast_columns(
    eye: &GroundPose,
    cam: &CameraConfig,
    ss: u32,
    surroundings: &Surroundings<'_>,
) -> Columns {
    let n = cam.width as usize * ss as usize;
    let (sh, ch) = eye.heading.sin_cos();
    let dir: Vec<(f64, f64, f64, f64)> = (0..n)
        .map(|sc| {
            let u = (sc as f64 + 0.5) / f64::from(ss) - 0.5;
            let a = (u - cam.cx) / cam.fx;
            // R_y(heading) · (a, 0, 1).
            let (dx, dz) = (a * ch + sh, -a * sh + ch);
            (dx, dz, a, sun_glow(dx.atan2(dz)))
        })
        .collect();
    let mut per_column: Vec<Vec<Crossing>> = vec![Vec::new(); n];
    for (i, p) in surroundings.boxes.iter().enumerate() {
        let ((ux, uz), (vx, vz)) = p.axes;
        let b = p.b;
        let (px, pz) = (eye.x - b.centre_x, eye.z - b.centre_z);
        let (ou, ov) = (px * ux + pz * uz, px * vx + pz * vz);
        // The subcolumns the footprint can cover: project its corners (all of them when a
        // corner is beside or behind the camera).
        let mut range = (f64::INFINITY, f64::NEG_INFINITY);
        let mut behind = 0;
        let mut straddles = false;
        for (l, w) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            let (x, z) = (
                b.centre_x + l * b.half_length * ux + w * b.half_width * vx - eye.x,
                b.centre_z + l * b.half_length * uz + w * b.half_width * vz - eye.z,
            );
            let (xc, zc) = (x * ch - z * sh, x * sh + z * ch);
            if zc <= NEAR_M {
                behind += 1;
                straddles = true;
                continue;
            }
            let u = cam.cx + cam.fx * xc / zc;
            range = (range.0.min(u), range.1.max(u));
        }
        if behind == 4 {
            continue;
        }
        let (first, last) = if straddles {
            (0, n - 1)
        } else {
            let to_sc = |u: f64| (u + 0.5) * f64::from(ss) - 0.5;
            let lo = floor(to_sc(range.0)) - 1.0;
            let hi = floor(to_sc(range.1)) + 2.0;
            if hi < 0.0 || lo > (n - 1) as f64 {
                continue;
            }
            (lo.max(0.0) as usize, (hi as usize).min(n - 1))
        };
        for sc in first..=last {
            let (dx, dz, _, _) = dir[sc];
            let (du, dv) = (dx * ux + dz * uz, dx * vx + dz * vz);
            if let Some(c) = slab2(ou, ov, du, dv, b.half_length, b.half_width) {
                if c.enter > NEAR_M {
                    per_column[sc].push(Crossing {
                        index: i as u32,
                        y_top: cam.height_above_road - b.top,
                        y_bottom: cam.height_above_road - b.bottom,
                        ..c
                    });
                }
            }
        }
    }
    let mut columns = Columns {
        inv_fx: 1.0 / cam.fx,
        dir,
        ranges: Vec::with_capacity(n),
        crossings: Vec::new(),
    };
    for mut hits in per_column {
        hits.sort_by(|p, q| p.enter.total_cmp(&q.enter));
        let start = columns.crossings.len() as u32;
        columns.crossings.extend_from_slice(&hits);
        columns.ranges.push((start, hits.len() as u32));
    }
    columns
}

/// Offset of subsample `i` of `n` from the pixel centre (pixel centres at integers, as in
/// `PinholeCamera::project`): a regular grid over the pixel.
#[inline]
fn sub_offset(i: u32, n: u32) -> f64 {
    (f64::from(i) + 0.5) / f64::from(n) - 0.5
}

/// Ray–rectangle crossing in the box frame: origin (ou, ov), direction (du, dv).
#[inline]
fn slab2(ou: f64, ov: f64, du: f64, dv: f64, hu: f64, hv: f64) -> Option<Crossing> {
    let axis = |o: f64, d: f64, h: f64| -> Option<(f64, f64)> {
        if d.abs() < 1e-12 {
            (o.abs() <= h).then_some((f64::NEG_INFINITY, f64::INFINITY))
        } else {
            let (t0, t1) = ((-h - o) / d, (h - o) / d);
            Some(if t0 < t1 { (t0, t1) } else { (t1, t0) })
        }
    };
    let (u0, u1) = axis(ou, du, hu)?;
    let (v0, v1) = axis(ov, dv, hv)?;
    let enter = u0.max(v0);
    let exit = u1.min(v1);
    if enter >= exit || exit <= 0.0 {
        return None;
    }
    // Face coordinates run along the face, measured from a fixed corner of the box.
    let (face, along) = if u0 >= v0 {
        let f = if du > 0.0 { 1 } else { 0 };
        (f, ov + dv * enter + hv)
    } else {
        let f = if dv > 0.0 { 3 } else { 2 };
        (f, ou + du * enter + hu)
    };
    Some(Crossing {
        enter,
        exit,
        y_top: 0.0,
        y_bottom: 0.0,
        index: 0,
        face,
        along,
    })
}

/// A rendered image with the mask of pixels that saw a moving object.
pub struct RenderedImage {
    /// Gray; from a colour sensor, the demosaiced image read as gray ([`vo_dataset::luma`]).
    pub image: GrayImage,
    /// From a colour sensor: the demosaiced 8-bit RGB, interleaved.
    pub rgb: Option<Vec<u8>>,
    pub moving: Vec<bool>,
}

/// Renders one camera.
pub fn render_camera(
    eye: &GroundPose,
    cam: &CameraConfig,
    surroundings: &Surroundings<'_>,
    finish: &Finish,
) -> RenderedImage {
    // n × n samples per pixel on an "n-rooks" pattern: n² distinct column offsets and n²
    // distinct row offsets, so a straight edge is resolved to 1/n² of a pixel, not 1/n (the
    // rotated-grid idea). Sample k sits at column offset k and row offset (k mod n)·n + k / n.
    let ss = finish.supersampling.max(1) as usize;
    let spp = ss * ss;
    let columns = cast_columns(eye, cam, spp as u32, surroundings);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut data = vec![0u8; w * h];
    let mut moving = vec![false; w * h];
    // A colour sensor's photosites before demosaicing (one colour each).
    let mut raw = if finish.colour {
        vec![0f32; w * h]
    } else {
        Vec::new()
    };
    let inv_samples = 1.0 / spp as f64;
    let mut raw_rows: Vec<&mut [f32]> = if finish.colour {
        raw.chunks_mut(w).collect()
    } else {
        (0..h).map(|_| &mut [][..]).collect()
    };
    data.par_chunks_mut(w)
        .zip(moving.par_chunks_mut(w))
        .zip(raw_rows.par_iter_mut())
        .enumerate()
        .for_each(|(row, ((out, out_moving), out_raw))| {
            // Vertical slope of each subrow's rays, and the depth where they meet the ground
            // (infinite above the horizon).
            let slopes: Vec<(f64, f64)> = (0..spp)
                .map(|k| {
                    let row_index = (k % ss) * ss + k / ss;
                    let s =
                        (row as f64 + sub_offset(row_index as u32, spp as u32) - cam.cy) / cam.fy;
                    let ground_depth = if s > 0.0 {
                        cam.height_above_road / s
                    } else {
                        f64::INFINITY
                    };
                    (s, ground_depth)
                })
                .collect();
            for (col, (px, pm)) in out.iter_mut().zip(out_moving.iter_mut()).enumerate() {
                let mut sum = 0.0;
                let mut saw_moving = false;
                let channel = bayer_channel(row, col);
                for (k, &s) in slopes.iter().enumerate() {
                    let (value, surface) =
                        shade_sample(&columns, col * spp + k, s, eye, cam, surroundings);
                    sum += if finish.colour {
                        value * surface_tint(surface, surroundings)[channel]
                    } else {
                        value
                    };
                    if let Surface::Box(i) = surface {
                        saw_moving |= surroundings.boxes[i as usize].b.moving;
                    }
                }
                let radiance = sum * inv_samples;
                let mut level = radiance * 255.0 * finish.gain;
                if finish.noise_sigma > 0.0 {
                    let k = (row * w + col) as i64;
                    level += finish.noise_sigma * gaussian(hash3(finish.noise_seed, k, 0, 0));
                }
                // Truncation is the floor once clamped to [0, 255] (and NaN gives 0, as a
                // saturating cast would, which costs a few instructions more).
                if finish.colour {
                    // The photosite saturates; it is quantised only after demosaicing.
                    out_raw[col] = level.clamp(0.0, 255.0) as f32;
                } else {
                    *px = trunc_small((level + 0.5).clamp(0.0, 255.0)) as u8;
                }
                *pm = saw_moving;
            }
        });
    drop(raw_rows);
    let rgb = finish.colour.then(|| {
        let rgb = demosaic_bilinear(&raw, w, h);
        for (px, p) in data.iter_mut().zip(rgb.chunks_exact(3)) {
            *px = vo_dataset::luma(p[0], p[1], p[2]);
        }
        rgb
    });
    RenderedImage {
        image: GrayImage {
            width: cam.width,
            height: cam.height,
            data,
        },
        rgb,
        moving,
    }
}

/// Radiance (0 … 1 before exposure) of one sample, and the surface it saw.
#[inline]
fn shade_sample(
    columns: &Columns,
    sc: usize,
    (s, ground_depth): (f64, f64),
    eye: &GroundPose,
    cam: &CameraConfig,
    surroundings: &Surroundings<'_>,
) -> (f64, Surface) {
    let (dx, dz, a, glow) = columns.dir[sc];
    let (start, len) = columns.ranges[sc];
    let ground_y = cam.height_above_road;
    // Nearest surface: (depth, crossing, kind) with kind 0 side face, 1 top, 2 bottom.
    let mut best = f64::INFINITY;
    let mut best_hit: Option<(Crossing, u8)> = None;
    // A ray that meets the ground meets nothing beyond it: boxes stand on the ground, so a
    // crossing entered further away can only be hit further away (most ground pixels stopped
    // walking their column's crossings here).
    for c in &columns.crossings[start as usize..(start + len) as usize] {
        if c.enter >= best || c.enter > ground_depth {
            break;
        }
        let (y_top, y_bottom) = (c.y_top, c.y_bottom);
        let y_in = s * c.enter;
        let (depth, kind) = if y_in >= y_top && y_in <= y_bottom {
            (c.enter, 0)
        } else if s > 0.0 && y_in < y_top {
            (y_top / s, 1)
        } else if s < 0.0 && y_in > y_bottom {
            (y_bottom / s, 2)
        } else {
            continue;
        };
        if depth <= c.exit && depth < best {
            best = depth;
            best_hit = Some((*c, kind));
        }
    }
    let ray_len = (a * a + s * s + 1.0).sqrt();
    // The size of a pixel at unit depth, facing the camera.
    let pixel = ray_len * columns.inv_fx;
    // Hills stand beyond every box and beyond the ground as far as them.
    if let Some(hills) = &surroundings.hills {
        if best_hit.is_none() {
            let depth = hills.depth(eye, dx, dz);
            if ground_depth > depth {
                let height = ground_y - s * depth;
                let value = hills.shade(eye, (dx, dz), depth, height, depth * pixel, sky(glow, s));
                return (value, Surface::Hill);
            }
        }
    }
    // (The ground depth is infinite for rays at or above the horizon.)
    if s > 0.0 && ground_depth < best {
        let (x, z) = (eye.x + dx * ground_depth, eye.z + dz * ground_depth);
        // Grazing rays see a longer footprint: divide by the cosine of incidence.
        let footprint = ground_depth * pixel * ray_len / s;
        return (ground(x, z, footprint, surroundings), Surface::Ground);
    }
    let Some((c, kind)) = best_hit else {
        return (sky(glow, s), Surface::Sky);
    };
    let prepared = &surroundings.boxes[c.index as usize];
    let b = prepared.b;
    let ((ux, uz), (vx, vz)) = prepared.axes;
    let height = ground_y - s * best;
    let value = match kind {
        0 => {
            let face = usize::from(c.face & 3);
            let (nx, nz) = face_normals(prepared.axes)[face];
            let half_len = if face < 2 {
                b.half_width
            } else {
                b.half_length
            };
            let face_len = 2.0 * half_len;
            let cos = ((nx * dx + nz * dz) * (1.0 / ray_len)).abs().max(0.05);
            let fp_v = best * pixel;
            let fp_along = fp_v / cos;
            let light = prepared.light[face];
            let sample = FaceSample {
                face: c.face,
                face_len,
                along: c.along,
                height,
                fp_along,
                fp_v,
            };
            side_albedo(prepared, &sample) * light
        }
        _ => {
            let (x, z) = (eye.x + dx * best, eye.z + dz * best);
            let (px, pz) = (x - b.centre_x, z - b.centre_z);
            let cos = (s / ray_len).abs().max(0.05);
            let footprint = best * pixel / cos;
            cap_albedo(
                b,
                px * ux + pz * uz,
                px * vx + pz * vz,
                kind == 1,
                footprint,
            )
        }
    };
    (value, Surface::Box(c.index))
}

/// The sky: bright and smooth, brightest near the horizon (KITTI's sky is nearly saturated),
/// brighter towards the sun (`glow`, from [`sun_glow`]).
pub(crate) fn sky(glow: f64, s: f64) -> f64 {
    let elevation = (-s).max(0.0);
    (0.95 - 0.22 * elevation.min(1.0) + glow).clamp(0.0, 1.0)
}

/// The sun's side of the sky is a little brighter; no texture, as in KITTI.
fn sun_glow(azimuth: f64) -> f64 {
    0.03 * (azimuth - SUN_HEADING).cos()
}

/// The ground at (x, z): asphalt with markings and manholes, curbs, paved sidewalks, and
/// rough verges beyond.
fn ground(x: f64, z: f64, footprint: f64, surroundings: &Surroundings<'_>) -> f64 {
    if surroundings.profile == RoadProfile::Highway {
        return crate::highway::ground(
            x,
            z,
            footprint,
            surroundings.seed,
            surroundings.roads,
            surroundings.grid,
        );
    }
    let seed = surroundings.seed;
    // The nearest road and whether a second one is near (an intersection: no markings).
    let mut nearest = (f64::INFINITY, 0.0);
    let mut second = f64::INFINITY;
    for &k in surroundings.grid.near(x, z) {
        let c = surroundings.roads[k as usize].coord(x, z);
        if c.distance < nearest.0 {
            second = nearest.0;
            nearest = (c.distance, c.along);
        } else if c.distance < second {
            second = c.distance;
        }
    }
    let (d, along) = nearest;
    let fp = footprint;
    if d < ROAD_HALF_WIDTH_M {
        // Asphalt: large patches, aggregate grain, repaired rectangles.
        let coarse = fbm(seed ^ 0xa5, x, z, 8.0, 1, fp);
        let grain = fbm(seed ^ 0xa6, x, z, 0.25, 2, fp);
        let mut v = 0.20 + 0.14 * (coarse - 0.5) + 0.28 * (grain - 0.5);
        v = repair_patches(seed, x, z, fp, v);
        v = manhole(seed, x, z, fp, v);
        if second > ROAD_HALF_WIDTH_M + 2.0 {
            // Dashed centre line (3 m dashes, 6 m gaps) and solid lane edges, worn in places.
            // `rem_euclid` is a libm `fmod` call: a tenth of a ground sample's cost.
            const DASH_PERIOD_M: f64 = 9.0;
            let dash_phase = along - DASH_PERIOD_M * floor(along * (1.0 / DASH_PERIOD_M));
            let centre = aa_band(-0.07, 0.07, d, fp) * aa_band(0.0, 3.0, dash_phase, fp);
            let edge = aa_band(LANE_EDGE_M - 0.07, LANE_EDGE_M + 0.07, d, fp);
            let paint = (centre + edge).min(1.0);
            if paint > 0.0 {
                let wear = 0.55 + 0.45 * value2(seed ^ 0x3e, x * 0.7, z * 0.7);
                v += (0.78 - v) * paint * wear;
            }
        }
        v
    } else if d < ROAD_HALF_WIDTH_M + CURB_WIDTH_M {
        0.52 + 0.1 * (fbm(seed ^ 0xc0, x, z, 0.5, 2, fp) - 0.5)
    } else if d < ROAD_HALF_WIDTH_M + CURB_WIDTH_M + SIDEWALK_WIDTH_M {
        // Paving slabs of 0.6 m × 0.5 m in road-aligned coordinates, each its own shade.
        let lateral = d - ROAD_HALF_WIDTH_M - CURB_WIDTH_M;
        let (i, j) = (floor(along * (1.0 / 0.6)), floor(lateral * 2.0));
        let shade = unit(hash3(seed ^ 0x51ab, i as i64, j as i64, 0));
        let joint_u =
            aa_band(-0.02, 0.02, along - i * 0.6, fp).max(aa_band(0.58, 0.62, along - i * 0.6, fp));
        let joint_v = aa_band(-0.02, 0.02, lateral - j * 0.5, fp).max(aa_band(
            0.48,
            0.52,
            lateral - j * 0.5,
            fp,
        ));
        let joint = joint_u.max(joint_v);
        let stain = fbm(seed ^ 0x52, x, z, 2.0, 2, fp);
        let v = (0.36 + 0.10 * (shade - 0.5)) * (0.8 + 0.4 * stain);
        v * (1.0 - 0.45 * joint)
    } else {
        // Verge: grass and dirt with blobs at several scales.
        let n = fbm(seed ^ 0x6a, x, z, 2.5, 2, fp);
        (0.26 + 0.45 * (n - 0.5)).clamp(0.02, 0.9)
    }
}

/// Manhole covers: round dark plates with a bright rim, one per 25 m cell at most (blobs).
fn manhole(seed: u64, x: f64, z: f64, fp: f64, v: f64) -> f64 {
    const CELL: f64 = 25.0;
    let (i, j) = (floor(x * (1.0 / CELL)), floor(z * (1.0 / CELL)));
    let h = hash3(seed ^ 0x3a41, i as i64, j as i64, 0);
    if unit(h) > 0.5 {
        return v;
    }
    let r = |k: u32| unit(crate::noise::mix64(h.wrapping_add(u64::from(k))));
    let (cx, cz) = (i * CELL + r(1) * CELL, j * CELL + r(2) * CELL);
    let d2 = (x - cx) * (x - cx) + (z - cz) * (z - cz);
    if d2 > 0.25 {
        return v;
    }
    let dist = d2.sqrt();
    let plate = aa_band(-1.0, 0.32, dist, fp);
    let rim = aa_band(0.32, 0.38, dist, fp);
    let v = v + (0.08 - v) * plate;
    v + (0.45 - v) * rim
}

/// Where a ray meets a box's side face.
struct FaceSample {
    /// Which face (see `Crossing::face`), how long it is and where on it (metres).
    face: u8,
    face_len: f64,
    along: f64,
    /// Height above the road (metres).
    height: f64,
    /// Pixel footprint along the face and vertically (metres).
    fp_along: f64,
    fp_v: f64,
}

/// Albedo of a box's side face.
fn side_albedo(prepared: &Prepared<'_>, f: &FaceSample) -> f64 {
    let b = prepared.b;
    let FaceSample {
        face,
        along,
        height,
        fp_along,
        fp_v,
        ..
    } = *f;
    match b.material {
        Material::Flat(v) => v,
        Material::Facade => facade(b, &prepared.facade, f),
        Material::Car => car_side(b, f),
        Material::Pole => 0.42 + 0.2 * (fbm(b.id, along, height, 1.5, 2, fp_along.max(fp_v)) - 0.5),
        Material::Trunk => {
            0.16 + 0.12 * (fbm(b.id, along * 3.0, height, 0.5, 2, fp_along.max(fp_v)) - 0.5)
        }
        Material::Crown => crown(b.id ^ u64::from(face), along, height, fp_along.max(fp_v)),
        Material::GuardRail => crate::highway::guard_rail(b, along, height, fp_along, fp_v),
    }
}

/// Albedo of a box's top (or bottom) at box coordinates (u, v).
fn cap_albedo(b: &SceneBox, u: f64, v: f64, top: bool, fp: f64) -> f64 {
    match b.material {
        Material::Flat(value) => value,
        Material::Car => {
            let base = car_colour(b.id);
            // Roof with a darker windscreen strip at the front.
            let screen = aa_band(b.half_length - 1.6, b.half_length - 1.0, u, fp);
            base * (0.95 + 0.1 * fbm(b.id, u, v, 1.0, 2, fp)) * (1.0 - 0.7 * screen)
        }
        Material::Crown => crown(b.id ^ 7, u, v, fp) * if top { 1.1 } else { 0.6 },
        _ => {
            let n = fbm(b.id ^ 0x70, u, v, 3.0, 3, fp);
            (0.35 + 0.2 * (n - 0.5)) * if top { 1.0 } else { 0.5 }
        }
    }
}

/// Foliage: high-contrast blobs at several scales.
fn crown(seed: u64, x: f64, y: f64, fp: f64) -> f64 {
    let n = fbm(seed, x, y, 1.2, 2, fp);
    (0.17 + 0.55 * (n - 0.5) * 2.0).clamp(0.03, 0.6)
}

/// A building's layout: its wall tone and the sizes of its floors, windows and shops (metres).
/// They come from the building's id, so no two buildings repeat. Reciprocals too, since
/// divisions per pixel cost more than the rest of the layout.
#[derive(Debug, Clone, Copy)]
struct FacadeLayout {
    base: f64,
    floor_h: f64,
    spacing: f64,
    win_w: f64,
    win_h: f64,
    ground_h: f64,
    cell_w: f64,
    inv_floor_h: f64,
    inv_spacing: f64,
    inv_win_h: f64,
    inv_cell_w: f64,
    /// Windows per floor and the margin at each end, on the short faces (0, 1) and on the
    /// long ones (2, 3).
    window_columns: [(f64, f64); 2],
}

impl FacadeLayout {
    fn of(b: &SceneBox) -> Self {
        let p = |k: u64| unit(crate::noise::mix64(b.id.wrapping_add(k)));
        let floor_h = 2.8 + 0.8 * p(2);
        let spacing = 2.0 + 1.8 * p(3);
        let win_h = floor_h * (0.4 + 0.25 * p(5));
        let cell_w = 3.0 + 2.5 * p(7);
        let columns = |face_len: f64| {
            let n_cols = floor((face_len - 1.0) / spacing).max(0.0);
            (n_cols, (face_len - n_cols * spacing) / 2.0)
        };
        Self {
            base: 0.28 + 0.5 * p(1),
            floor_h,
            spacing,
            win_w: spacing * (0.35 + 0.3 * p(4)),
            win_h,
            ground_h: 3.2 + 1.0 * p(6),
            cell_w,
            inv_floor_h: 1.0 / floor_h,
            inv_spacing: 1.0 / spacing,
            inv_win_h: 1.0 / win_h,
            inv_cell_w: 1.0 / cell_w,
            window_columns: [columns(2.0 * b.half_width), columns(2.0 * b.half_length)],
        }
    }
}

/// Building façades: a wall with stains at several scales, floors of windows (each its own
/// glass shade), a ground floor of shop windows, doors and signs, a parapet and dirt at the
/// base.
fn facade(b: &SceneBox, layout: &FacadeLayout, f: &FaceSample) -> f64 {
    let FaceSample {
        face,
        along,
        height,
        fp_along,
        fp_v,
        ..
    } = *f;
    let id = b.id;
    let FacadeLayout {
        base,
        floor_h,
        spacing,
        win_w,
        win_h,
        ground_h,
        cell_w,
        inv_floor_h,
        inv_spacing,
        inv_win_h,
        inv_cell_w,
        window_columns,
    } = *layout;
    let fp = fp_along.max(fp_v);
    let face_seed = id ^ (u64::from(face) << 40);
    // The stained wall, evaluated only where something shows it: under whole window panes,
    // shop fronts and the parapet its three noise octaves were a third of a façade pixel.
    let wall = || base * (0.72 + 0.56 * fbm(face_seed, along, height, 4.0, 3, fp));
    let mut v;
    let top = b.top;
    if height > ground_h && height < top - 0.7 {
        let y = height - ground_h;
        let row = floor(y * inv_floor_h);
        let hy = y - row * floor_h;
        let (n_cols, margin) = window_columns[usize::from(face >= 2)];
        let x = along - margin;
        let col = floor(x * inv_spacing);
        v = if col >= 0.0 && col < n_cols {
            let tx = x - col * spacing;
            let (wx0, wy0) = ((spacing - win_w) / 2.0, floor_h * 0.3);
            let frame = aa_band(wx0 - 0.12, wx0 + win_w + 0.12, tx, fp_along)
                * aa_band(wy0 - 0.12, wy0 + win_h + 0.12, hy, fp_v);
            let glass_cover =
                aa_band(wx0, wx0 + win_w, tx, fp_along) * aa_band(wy0, wy0 + win_h, hy, fp_v);
            let wh = hash3(id, i64::from(face), row as i64, col as i64);
            let g = unit(wh);
            // Mostly dark glass; some windows lit or reflecting the sky; some with blinds.
            let mut glass = 0.05 + 0.25 * g * g + 0.06 * (hy - wy0) * inv_win_h;
            if g > 0.9 {
                glass = 0.75;
            } else if g > 0.75 {
                let blind = aa_band(wy0, wy0 + win_h * unit(wh >> 7), hy, fp_v);
                glass += (0.55 - glass) * blind;
            }
            if glass_cover >= 1.0 {
                // The frame band holds the pane's, so it is whole too.
                glass
            } else {
                let mut v = wall();
                let frame_tone = (base * 1.35).min(0.92);
                v += (frame_tone - v) * frame;
                v + (glass - v) * glass_cover
            }
        } else {
            wall()
        };
        // A thin cornice at every floor.
        v *= 1.0 - 0.22 * aa_band(0.0, 0.15, hy, fp_v);
    } else if height <= ground_h {
        let cell = floor(along * inv_cell_w);
        let tx = along - cell * cell_w;
        let kind = hash3(id, i64::from(face), cell as i64, 99);
        // Shop window, door, sign, or plain wall: the rectangle and its tone.
        let shop = match kind % 4 {
            0 => Some((
                0.3,
                cell_w - 0.3,
                0.5,
                ground_h - 0.9,
                0.06 + 0.2 * unit(kind >> 8),
            )),
            1 => Some((cell_w / 2.0 - 0.6, cell_w / 2.0 + 0.6, 0.0, 2.2, 0.12)),
            2 => Some((
                0.2,
                cell_w - 0.2,
                ground_h - 0.75,
                ground_h - 0.2,
                unit(kind >> 16),
            )),
            _ => None,
        };
        v = match shop {
            Some((kx0, kx1, ky0, ky1, tone)) => {
                let cover = aa_band(kx0, kx1, tx, fp_along) * aa_band(ky0, ky1, height, fp_v);
                if cover >= 1.0 {
                    tone
                } else {
                    let wall = wall();
                    wall + (tone - wall) * cover
                }
            }
            None => wall(),
        };
    } else {
        // Parapet.
        v = (base * 1.15).min(0.9);
    }
    // Dirt and shadow at the base.
    v * (0.7 + 0.3 * (height * (1.0 / 0.6)).min(1.0))
}

fn car_colour(id: u64) -> f64 {
    let c = unit(crate::noise::mix64(id ^ 0xca7));
    // Many cars are white, silver or black.
    0.06 + 0.8 * c
}

/// Car sides: body colour, a dark window band, wheels on the long sides, lights at the ends.
fn car_side(b: &SceneBox, f: &FaceSample) -> f64 {
    let FaceSample {
        face,
        face_len,
        along,
        height,
        fp_along,
        fp_v,
    } = *f;
    let base = car_colour(b.id);
    let fp = fp_along.max(fp_v);
    let mut v = base * (0.9 + 0.2 * fbm(b.id, along, height, 1.0, 1, fp));
    let window =
        aa_band(0.95, 1.35, height, fp_v) * aa_band(0.35, face_len - 0.35, along, fp_along);
    v += (0.07 - v) * window;
    // Bumper line.
    v *= 1.0 - 0.3 * aa_band(0.35, 0.42, height, fp_v);
    if face >= 2 {
        // Long side: two wheels.
        for wx in [0.85, face_len - 0.85] {
            // sqrt, not hypot: libm's hypot was a tenth of a car pixel's cost.
            let (du, dv) = (along - wx, height - 0.32);
            let r = (du * du + dv * dv).sqrt();
            let tyre = aa_band(-1.0, 0.32, r, fp);
            let hub = aa_band(-1.0, 0.16, r, fp);
            v += (0.04 - v) * tyre;
            v += (0.45 - v) * hub;
        }
    } else {
        // Front or back: two lights.
        for lx in [0.25, face_len - 0.25] {
            let light =
                aa_band(lx - 0.15, lx + 0.15, along, fp_along) * aa_band(0.6, 0.78, height, fp_v);
            v += (0.85 - v) * light;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The RGGB mosaic of an RGB function sampled at each photosite.
    fn mosaic(w: usize, h: usize, rgb: impl Fn(usize, usize) -> [f32; 3]) -> Vec<f32> {
        (0..h)
            .flat_map(|r| (0..w).map(move |c| (r, c)))
            .map(|(r, c)| rgb(r, c)[bayer_channel(r, c)])
            .collect()
    }

    #[test]
    fn bilinear_demosaicing_restores_flat_colours_and_linear_ramps() {
        let (w, h) = (9, 7);
        // A flat colour comes back exactly, borders included.
        let flat = demosaic_bilinear(&mosaic(w, h, |_, _| [200.0, 120.0, 40.0]), w, h);
        assert!(flat.chunks(3).all(|p| p == [200, 120, 40]), "{flat:?}");
        // A ramp linear in both directions is exact in the interior (bilinear interpolation
        // of a linear function); the mosaic's layout is RGGB: red at (0, 0).
        let ramp = |r: usize, c: usize| {
            let (r, c) = (r as f32, c as f32);
            [10.0 + 8.0 * c, 20.0 + 4.0 * r, 30.0 + 3.0 * c + 5.0 * r]
        };
        let out = demosaic_bilinear(&mosaic(w, h, ramp), w, h);
        for r in 1..h - 1 {
            for c in 1..w - 1 {
                let expected = ramp(r, c).map(|v| v.round() as u8);
                assert_eq!(
                    out[3 * (r * w + c)..3 * (r * w + c) + 3],
                    expected,
                    "({r}, {c})"
                );
            }
        }
        assert_eq!(
            [
                bayer_channel(0, 0),
                bayer_channel(0, 1),
                bayer_channel(1, 0),
                bayer_channel(1, 1)
            ],
            [0, 1, 1, 2]
        );
    }

    #[test]
    fn tints_keep_the_gray_brightness() {
        let world_box = SceneBox {
            centre_x: 0.0,
            centre_z: 0.0,
            heading: 0.0,
            half_length: 1.0,
            half_width: 1.0,
            bottom: 0.0,
            top: 1.0,
            material: Material::Car,
            id: 3,
            moving: false,
        };
        let grid = RoadGrid::default();
        let boxes = [world_box];
        let surroundings = Surroundings::near(0.0, 0.0, boxes.iter(), &[], &grid, 0);
        for surface in [Surface::Ground, Surface::Sky, Surface::Box(0)] {
            let [r, g, b] = surface_tint(surface, &surroundings);
            assert!((0.299 * r + 0.587 * g + 0.114 * b - 1.0).abs() < 1e-12);
        }
        let [r, _, b] = surface_tint(Surface::Sky, &surroundings);
        assert!(b > 1.2 * r, "the sky is blue");
    }

    #[test]
    fn slab_enters_the_facing_side() {
        // A 2 × 1 box at the origin seen from (0, −5) looking +v.
        let c = slab2(0.3, -5.0, 0.0, 1.0, 1.0, 0.5).unwrap();
        assert!((c.enter - 4.5).abs() < 1e-12 && (c.exit - 5.5).abs() < 1e-12);
        assert_eq!(c.face, 3);
        assert!((c.along - 1.3).abs() < 1e-12);
        assert!(slab2(3.0, -5.0, 0.0, 1.0, 1.0, 0.5).is_none());
        assert!(slab2(0.3, -5.0, 0.0, -1.0, 1.0, 0.5).is_none());
    }
}
