//! The motorway of [`Route::Highway`](crate::Route::Highway): a median with a guard rail and
//! lamp posts, three lanes each way, hard shoulders, guard rails along the verges, sparse trees
//! beyond them, farm and industrial buildings 110–230 m off the road and hills about 2.6 km
//! away, so that few features are near; and traffic overtaking the camera in the left lane
//! and oncoming beyond the median.
//!
//! Cross-section (metres from the road's centre line, the same on both carriageways): grass
//! median to 1.5, inner strip to 2.25, lanes of 3.75 m to 13.5, hard shoulder to 16.5, gravel
//! to 17.0, the guard rail at 17.2, grass verge beyond. The camera drives in the middle lane.

use crate::noise::{aa_band, fbm, floor, hash3, repair_patches, uniform, unit};
use crate::route::{Drive, GroundPose, Piece};
pub use crate::world::Hills;
use crate::world::{
    car_box, road_length, road_pose, tree, Material, RoadGeom, RoadGrid, RoadProfile, SceneBox,
    World, VIEW_RANGE_M,
};

/// Half the grass median's width, from the centre line (metres; cross-section distances are
/// from the motorway's centre line).
pub const MEDIAN_GRASS_HALF_WIDTH_M: f64 = 1.5;
/// The inner edge of the left lane.
pub const LANES_START_M: f64 = 2.25;
/// A lane's width (metres).
pub const LANE_WIDTH_M: f64 = 3.75;
/// The outer edge of the right lane (three lanes).
pub const LANES_END_M: f64 = LANES_START_M + 3.0 * LANE_WIDTH_M;
/// The outer edge of the hard shoulder.
pub const SHOULDER_END_M: f64 = LANES_END_M + 3.0;
const GRAVEL_END_M: f64 = SHOULDER_END_M + 0.5;
/// Lateral position of the verges' guard rails.
pub const GUARD_RAIL_M: f64 = GRAVEL_END_M + 0.2;
/// The camera drives in the middle of the middle lane.
pub const CAMERA_OFFSET_M: f64 = LANES_START_M + 1.5 * LANE_WIDTH_M;
/// The motorway goes on this far behind the start and beyond the end of the route, so the
/// first and last frames look along a road, not into empty ground.
const LEAD_IN_M: f64 = 100.0;
const RUN_OUT_M: f64 = VIEW_RANGE_M + 50.0;
/// A guard rail is laid in straight pieces this long (a 4 m chord of a 450 m arc bows by
/// 4 mm) on posts this far apart.
const RAIL_PIECE_M: f64 = 4.0;
const RAIL_POST_SPACING_M: f64 = 2.0;
/// The W-beam's height above the road (metres).
const RAIL_BOTTOM_M: f64 = 0.5;
const RAIL_TOP_M: f64 = 0.82;
/// Lamp posts in the median.
const LAMP_SPACING_M: f64 = 60.0;
const LAMP_HEIGHT_M: f64 = 10.5;
/// The hills stand on a circle of this radius around the middle of the route.
const HILLS_RADIUS_M: f64 = 2600.0;

/// The motorway world of a drive: roads along the route (with a lead-in and a run-out),
/// guard rails, lamp posts, trees, far buildings and hills.
pub fn motorway_world(drive: &Drive, seed: u64) -> World {
    let mut world = World::empty();
    world.profile = RoadProfile::Highway;
    let left = CAMERA_OFFSET_M;
    let first = drive.path.at(0.0);
    let (fx, fz) = first.forward();
    let (sx, sz) = first.offset(-left);
    world.roads.push(RoadGeom::line(
        (sx - LEAD_IN_M * fx, sz - LEAD_IN_M * fz),
        first.heading,
        LEAD_IN_M,
    ));
    for (piece, _, g) in drive.path.pieces_with_starts() {
        world.roads.push(match *piece {
            Piece::Straight { length } => RoadGeom::line(g.offset(-left), g.heading, length),
            Piece::Arc { radius, angle } => RoadGeom::arc_beside(&g, radius, angle, left),
        });
    }
    let end = drive.path.end();
    world
        .roads
        .push(RoadGeom::line(end.offset(-left), end.heading, RUN_OUT_M));
    world.grid = RoadGrid::build(&world.roads, GUARD_RAIL_M + 2.0);

    let mut id = 0u64;
    let mut next_id = || {
        id += 1;
        hash3(seed, 0x4a11, id as i64, 0)
    };
    let roads = world.roads.clone();
    for (ri, road) in roads.iter().enumerate() {
        let length = road_length(road);
        let road_seed = hash3(seed, 0x4a12, ri as i64, 0);
        // The median's rail (one beam, seen from both carriageways) and lamps.
        world.lay_rail(road, length, 0.0, 0.25, &mut next_id);
        let mut at = uniform(road_seed, 0, 0, 0.0, LAMP_SPACING_M);
        while at < length {
            let g = road_pose(road, at);
            let pole = SceneBox {
                centre_x: g.x,
                centre_z: g.z,
                heading: g.heading,
                half_length: 0.13,
                half_width: 0.13,
                bottom: 0.0,
                top: LAMP_HEIGHT_M,
                material: Material::Pole,
                id: next_id(),
                moving: false,
            };
            // The arm reaches over both inner lanes.
            let arm = SceneBox {
                heading: g.heading + std::f64::consts::FRAC_PI_2,
                half_length: 2.6,
                half_width: 0.12,
                bottom: LAMP_HEIGHT_M - 0.35,
                top: LAMP_HEIGHT_M - 0.1,
                id: next_id(),
                ..pole
            };
            world.boxes.push(pole);
            world.boxes.push(arm);
            at += LAMP_SPACING_M;
        }
        for side in [-1.0, 1.0] {
            let side_seed = hash3(road_seed, side as i64, 1, 0);
            world.lay_rail(road, length, side * GUARD_RAIL_M, 0.08, &mut next_id);
            world.plant_trees(road, length, side, side_seed, &mut next_id);
            world.place_far_buildings(road, length, side, side_seed, &mut next_id);
        }
    }
    // Hills around the middle of the route.
    let samples = 64;
    let (mut cx, mut cz) = (0.0, 0.0);
    for k in 0..=samples {
        let g = drive
            .path
            .at(drive.path.length() * k as f64 / samples as f64);
        cx += g.x / (samples + 1) as f64;
        cz += g.z / (samples + 1) as f64;
    }
    world.hills = Some(Hills {
        centre_x: cx,
        centre_z: cz,
        radius: HILLS_RADIUS_M,
        seed,
    });
    world
}

impl World {
    /// Lays the streets of a route and lines them with buildings, trees, poles and parked cars.
    /// The highway route gets a motorway instead ([`motorway_world`]).
    pub fn along_route(drive: &Drive, seed: u64) -> Self {
        if drive.route.is_highway() {
            return motorway_world(drive, seed);
        }
        World::streets_along_route(drive, seed)
    }

    /// A guard rail `lateral` metres right of a road's centre line (negative: left), its beam
    /// `half_width` thick either side, on posts on its far side.
    fn lay_rail(
        &mut self,
        road: &RoadGeom,
        length: f64,
        lateral: f64,
        half_width: f64,
        next_id: &mut impl FnMut() -> u64,
    ) {
        let mut at = 0.0;
        while at < length {
            let piece = RAIL_PIECE_M.min(length - at);
            let g = road_pose(road, at + piece / 2.0);
            let (x, z) = g.offset(lateral);
            self.boxes.push(SceneBox {
                centre_x: x,
                centre_z: z,
                heading: g.heading,
                half_length: piece / 2.0,
                half_width,
                bottom: RAIL_BOTTOM_M,
                top: RAIL_TOP_M,
                material: Material::GuardRail,
                id: next_id(),
                moving: false,
            });
            at += piece;
        }
        // Posts behind the beam (under it, for the median's).
        let behind = if lateral == 0.0 {
            0.0
        } else {
            lateral.signum() * (half_width + 0.07)
        };
        let mut at = RAIL_POST_SPACING_M / 2.0;
        while at < length {
            let g = road_pose(road, at);
            let (x, z) = g.offset(lateral + behind);
            self.boxes.push(SceneBox {
                centre_x: x,
                centre_z: z,
                heading: g.heading,
                half_length: 0.06,
                half_width: 0.06,
                bottom: 0.0,
                top: RAIL_TOP_M - 0.05,
                material: Material::Pole,
                id: next_id(),
                moving: false,
            });
            at += RAIL_POST_SPACING_M;
        }
    }

    /// Sparse trees beyond a verge's guard rail, 4 … 40 m from it.
    fn plant_trees(
        &mut self,
        road: &RoadGeom,
        length: f64,
        side: f64,
        seed: u64,
        next_id: &mut impl FnMut() -> u64,
    ) {
        let mut at = uniform(seed, 0, 30, 0.0, 40.0);
        let mut k = 0;
        while at < length {
            k += 1;
            if uniform(seed, k, 31, 0.0, 1.0) < 0.5 {
                let g = road_pose(road, at);
                let lateral = GUARD_RAIL_M + uniform(seed, k, 32, 4.0, 40.0);
                let (x, z) = g.offset(side * lateral);
                let (trunk, crown) = tree(
                    (x, z),
                    g.heading + uniform(seed, k, 34, 0.0, 1.5),
                    0.22,
                    uniform(seed, k, 33, 2.0, 3.5),
                    uniform(seed, k, 35, 1.5, 3.0),
                    uniform(seed, k, 36, 3.0, 7.0),
                    next_id,
                );
                if self.clear_of_roads(&crown, GUARD_RAIL_M + 1.0, None) {
                    self.boxes.push(trunk);
                    self.boxes.push(crown);
                }
            }
            at += uniform(seed, k, 37, 25.0, 70.0);
        }
    }

    /// Farms and industrial halls 110 … 230 m off the road, one every 80 … 200 m at most.
    fn place_far_buildings(
        &mut self,
        road: &RoadGeom,
        length: f64,
        side: f64,
        seed: u64,
        next_id: &mut impl FnMut() -> u64,
    ) {
        let mut at = uniform(seed, 0, 40, 0.0, 80.0);
        let mut k = 0;
        while at < length {
            k += 1;
            if uniform(seed, k, 41, 0.0, 1.0) < 0.6 {
                let g = road_pose(road, at);
                let (x, z) = g.offset(side * uniform(seed, k, 42, 110.0, 230.0));
                let b = SceneBox {
                    centre_x: x,
                    centre_z: z,
                    heading: g.heading + uniform(seed, k, 43, -0.4, 0.4),
                    half_length: uniform(seed, k, 44, 8.0, 24.0),
                    half_width: uniform(seed, k, 45, 6.0, 15.0),
                    bottom: 0.0,
                    top: uniform(seed, k, 46, 6.0, 18.0),
                    material: Material::Facade,
                    id: next_id(),
                    moving: false,
                };
                if self.clear_of_roads(&b, 60.0, None) {
                    self.boxes.push(b);
                }
            }
            at += uniform(seed, k, 47, 80.0, 200.0);
        }
    }
}

/// The motorway's ground at (x, z): asphalt with lane markings, hard shoulders, gravel and
/// grass, by the distance from the nearest road's centre line.
pub(crate) fn ground(
    x: f64,
    z: f64,
    footprint: f64,
    seed: u64,
    roads: &[RoadGeom],
    grid: &RoadGrid,
) -> f64 {
    let mut nearest = (f64::INFINITY, 0.0);
    for &k in grid.near(x, z) {
        let c = roads[k as usize].coord(x, z);
        if c.distance < nearest.0 {
            nearest = (c.distance, c.along);
        }
    }
    let (d, along) = nearest;
    let fp = footprint;
    if (MEDIAN_GRASS_HALF_WIDTH_M..SHOULDER_END_M).contains(&d) {
        let coarse = fbm(seed ^ 0xa5, x, z, 8.0, 1, fp);
        let grain = fbm(seed ^ 0xa6, x, z, 0.25, 2, fp);
        let mut v = 0.22 + 0.12 * (coarse - 0.5) + 0.24 * (grain - 0.5);
        v = repair_patches(seed, x, z, fp, v);
        // Edge lines (solid, 0.3 m) and lane lines (6 m dashes, 12 m gaps, 0.15 m).
        const DASH_PERIOD_M: f64 = 18.0;
        let dash_phase = along - DASH_PERIOD_M * floor(along * (1.0 / DASH_PERIOD_M));
        let dash = aa_band(0.0, 6.0, dash_phase, fp);
        let mut paint = aa_band(LANES_START_M, LANES_START_M + 0.3, d, fp)
            + aa_band(LANES_END_M - 0.3, LANES_END_M, d, fp);
        for k in 1..3 {
            let line = LANES_START_M + f64::from(k) * LANE_WIDTH_M;
            paint += aa_band(line - 0.075, line + 0.075, d, fp) * dash;
        }
        let paint = paint.min(1.0);
        if paint > 0.0 {
            let wear = 0.6 + 0.4 * crate::noise::value2(seed ^ 0x3e, x * 0.7, z * 0.7);
            v += (0.8 - v) * paint * wear;
        }
        v
    } else if (SHOULDER_END_M..GRAVEL_END_M).contains(&d) {
        0.4 + 0.16 * (fbm(seed ^ 0xc1, x, z, 0.15, 2, fp) - 0.5)
    } else {
        // Mown grass: smoother than a town verge.
        let n = fbm(seed ^ 0x6b, x, z, 3.0, 2, fp);
        (0.28 + 0.3 * (n - 0.5)).clamp(0.02, 0.9)
    }
}

/// A galvanised W-beam: two bulges along its height (lit from above, so bright over dark),
/// weathered, with a dark splice where pieces meet.
pub(crate) fn guard_rail(b: &SceneBox, along: f64, height: f64, fp_along: f64, fp_v: f64) -> f64 {
    let t = (height - b.bottom) / (b.top - b.bottom);
    let profile = (t * 2.0 * std::f64::consts::TAU).cos();
    // The bulges fade out where a period covers fewer than four pixels (as `fbm`'s octaves).
    let period = 0.5 * (b.top - b.bottom);
    let resolved = (period * (0.5 / fp_v) - 1.0).clamp(0.0, 1.0);
    let weather = fbm(b.id, along, height, 0.8, 2, fp_along.max(fp_v));
    let mut v = 0.55 + 0.1 * profile * resolved + 0.12 * (weather - 0.5);
    let splice = aa_band(-0.05, 0.05, along, fp_along)
        + aa_band(
            2.0 * b.half_length - 0.05,
            2.0 * b.half_length + 0.05,
            along,
            fp_along,
        );
    v += (0.3 - v) * splice.min(1.0);
    v
}

/// Cars overtake the camera in the left lane, a few m/s faster, one about every 5 s; oncoming
/// cars drive the far carriageway's two inner lanes at 30 m/s. `seed` is the scene's, `duration`
/// the time of its last frame (s).
pub(crate) fn traffic(drive: &Drive, seed: u64, duration: f64, t: f64) -> Vec<SceneBox> {
    const OVERTAKE_INTERVAL_S: f64 = 5.0;
    const ONCOMING_SPACING_M: f64 = 90.0;
    const ONCOMING_SPEED: f64 = 30.0;
    let seed = seed ^ 0x0ea7;
    let cam_s = drive.distance_at(t);
    let mut out = Vec::new();
    let overtakers = (duration / OVERTAKE_INTERVAL_S).ceil() as i64 + 1;
    for j in 0..overtakers {
        // Level with the camera at t_j, faster by `excess`: behind it (unseen) before.
        let t_j = 2.0 + j as f64 * OVERTAKE_INTERVAL_S;
        let excess = uniform(seed, j, 0, 4.0, 9.0);
        let ahead = excess * (t - t_j);
        if !(-8.0..VIEW_RANGE_M).contains(&ahead) {
            continue;
        }
        let g = beyond_path(drive, cam_s + ahead);
        let (x, z) = g.offset(-LANE_WIDTH_M);
        let length = uniform(seed, j, 1, 4.0, 5.0);
        out.push(car_box(x, z, g.heading, length, hash3(seed, j, 2, 0), true));
    }
    let span = drive.path.length() + ONCOMING_SPEED * duration + VIEW_RANGE_M;
    let count = (span / ONCOMING_SPACING_M).ceil() as i64 + 1;
    for j in 0..count {
        let s = j as f64 * ONCOMING_SPACING_M + 40.0 - ONCOMING_SPEED * t;
        if !(2.0..VIEW_RANGE_M).contains(&(s - cam_s)) {
            continue;
        }
        let g = beyond_path(drive, s);
        // The far carriageway's inner and middle lanes, mirrored about the centre line.
        let lane = 0.5 + (hash3(seed, j, 3, 0) & 1) as f64;
        let lateral = -CAMERA_OFFSET_M - LANES_START_M - lane * LANE_WIDTH_M;
        let (x, z) = g.offset(lateral);
        let length = 3.9 + unit(hash3(seed, j, 4, 0));
        let heading = g.heading + std::f64::consts::PI;
        out.push(car_box(x, z, heading, length, hash3(seed, j, 5, 0), true));
    }
    out
}

/// The camera path's ground pose at arc length `s`, continued straight before its start and
/// beyond its end (where the motorway's lead-in and run-out lie).
fn beyond_path(drive: &Drive, s: f64) -> GroundPose {
    let length = drive.path.length();
    let (g, extra) = if s < 0.0 {
        (drive.path.at(0.0), s)
    } else if s > length {
        (drive.path.end(), s - length)
    } else {
        return drive.path.at(s);
    };
    let (fx, fz) = g.forward();
    GroundPose {
        x: g.x + extra * fx,
        z: g.z + extra * fz,
        ..g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hills_depth_lands_on_the_cylinder_ahead() {
        let hills = Hills {
            centre_x: 120.0,
            centre_z: 480.0,
            radius: HILLS_RADIUS_M,
            seed: 0,
        };
        for (x, z, heading) in [(0.0, 0.0, 0.0), (300.0, 900.0, 1.2), (-50.0, 20.0, -2.5)] {
            let eye = GroundPose { x, z, heading };
            for a in [-0.8, 0.0, 0.5] {
                // A column's ray: R_y(heading) · (a, 0, 1), as the renderer casts it.
                let (s, c) = f64::sin_cos(heading);
                let (dx, dz) = (a * c + s, -a * s + c);
                let t = hills.depth(&eye, dx, dz);
                assert!(t > 0.0);
                let (px, pz) = (x + t * dx, z + t * dz);
                let r = (px - hills.centre_x).hypot(pz - hills.centre_z);
                assert!((r - HILLS_RADIUS_M).abs() < 1e-6, "{r}");
            }
        }
    }
}
