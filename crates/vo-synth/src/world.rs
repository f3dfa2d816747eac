//! The static street world laid along a route (roads, façades, roadside objects) and the cars
//! that move through it. Everything stands on a flat ground and is an upright box with an
//! oriented rectangular footprint, which lets the renderer cast one 2D ray per image column.

use crate::noise::{aa_band, fbm, hash3, uniform};
use crate::route::{Drive, GroundPose, Piece};

/// Boxes and roads further than this from the camera are not drawn (metres). At KITTI's focal
/// length a 10 m façade at this range is 29 pixels tall, small enough to appear without fuss.
pub const VIEW_RANGE_M: f64 = 250.0;

/// The camera drives in the middle of the right lane: half a 3.5 m lane right of the centre
/// line (KITTI drives on the right).
pub const LANE_OFFSET_M: f64 = 1.75;
/// Half the road: a 3.5 m lane and a 2 m parking strip on each side of the centre line.
pub const ROAD_HALF_WIDTH_M: f64 = 5.5;
/// Lateral position of the line between lane and parking strip.
pub const LANE_EDGE_M: f64 = 3.5;
/// The curb's width between road and sidewalk (metres).
pub const CURB_WIDTH_M: f64 = 0.2;
/// The sidewalk's width (metres).
pub const SIDEWALK_WIDTH_M: f64 = 3.0;
/// Cross streets continue this far past an intersection.
const STUB_LENGTH_M: f64 = 60.0;
/// Mid-block cross streets on long straights, this far apart.
const CROSS_STREET_SPACING_M: f64 = 200.0;
/// Arcs tighter than this are turns at intersections (with cross streets).
const INTERSECTION_MAX_RADIUS_M: f64 = 30.0;

/// What a surface looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// A building's front: floors of windows, shop fronts, doors.
    Facade,
    /// A car's body (parked or moving).
    Car,
    /// A street light's or a sign's pole.
    Pole,
    /// A tree's trunk.
    Trunk,
    /// A tree's crown.
    Crown,
    /// A steel guard rail (W-beam) of a motorway.
    GuardRail,
    /// One albedo, unlit and untextured (test markers).
    Flat(f64),
}

/// An upright box: an oriented rectangle on the ground, between two heights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Centre of the footprint, world x (metres).
    pub centre_x: f64,
    /// Centre of the footprint, world z (metres).
    pub centre_z: f64,
    /// Heading of the box's length axis (same convention as a route heading).
    pub heading: f64,
    /// Half length along the heading and half width across it (metres).
    pub half_length: f64,
    /// Half width across the heading (metres).
    pub half_width: f64,
    /// Heights above the road (metres), bottom < top.
    pub bottom: f64,
    /// Height of the top (metres).
    pub top: f64,
    /// What the box's faces look like.
    pub material: Material,
    /// Seeds the box's own texture (window layout, car colour, …).
    pub id: u64,
    /// Moves during the sequence (not part of the static scene).
    pub moving: bool,
}

impl SceneBox {
    /// Unit vector of the length axis (u) and of the width axis (v, to the right of u).
    pub fn axes(&self) -> ((f64, f64), (f64, f64)) {
        let (s, c) = self.heading.sin_cos();
        ((s, c), (c, -s))
    }

    fn corners_and_midpoints(&self) -> [(f64, f64); 9] {
        let ((ux, uz), (vx, vz)) = self.axes();
        let mut out = [(0.0, 0.0); 9];
        let mut k = 0;
        for a in [-1.0, 0.0, 1.0] {
            for b in [-1.0, 0.0, 1.0] {
                let (l, w) = (a * self.half_length, b * self.half_width);
                out[k] = (
                    self.centre_x + l * ux + w * vx,
                    self.centre_z + l * uz + w * vz,
                );
                k += 1;
            }
        }
        out
    }

    /// Whether two footprints overlap (separating-axis test).
    fn overlaps(&self, other: &SceneBox) -> bool {
        let axes = [self.axes().0, self.axes().1, other.axes().0, other.axes().1];
        let (dx, dz) = (
            other.centre_x - self.centre_x,
            other.centre_z - self.centre_z,
        );
        let radius = |b: &SceneBox, (ax, az): (f64, f64)| {
            let ((ux, uz), (vx, vz)) = b.axes();
            b.half_length * (ux * ax + uz * az).abs() + b.half_width * (vx * ax + vz * az).abs()
        };
        axes.iter().all(|&axis| {
            (dx * axis.0 + dz * axis.1).abs() <= radius(self, axis) + radius(other, axis)
        })
    }
}

/// A road centre line: a segment or an arc, with the arc length where it starts (for the
/// dashes of the centre line).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RoadGeom {
    /// A straight centre line.
    Line {
        /// Start, world x (metres).
        x0: f64,
        /// Start, world z (metres).
        z0: f64,
        /// Unit direction, x.
        dx: f64,
        /// Unit direction, z.
        dz: f64,
        /// Length (metres).
        length: f64,
    },
    /// A circular centre line.
    Arc {
        /// Centre of the circle, world x (metres).
        cx: f64,
        /// Centre of the circle, world z (metres).
        cz: f64,
        /// Radius (metres).
        radius: f64,
        /// Radial unit vector at the start, x.
        r0x: f64,
        /// Radial unit vector at the start, z.
        r0z: f64,
        /// The sweep (radians, > 0: a right turn).
        sweep: f64,
        /// Radial unit vector at the end (the start's turned by the sweep), x.
        r1x: f64,
        /// Radial unit vector at the end, z.
        r1z: f64,
        /// Heading at the start.
        heading: f64,
    },
}

/// Where a ground point lies relative to one road.
#[derive(Debug, Clone, Copy)]
pub struct RoadCoord {
    /// Distance from the centre line (metres, ≥ 0).
    pub distance: f64,
    /// Arc length along the road (metres).
    pub along: f64,
}

impl RoadGeom {
    pub(crate) fn line(start: (f64, f64), heading: f64, length: f64) -> Self {
        RoadGeom::Line {
            x0: start.0,
            z0: start.1,
            dx: heading.sin(),
            dz: heading.cos(),
            length,
        }
    }

    /// The centre line of a road `left_m` metres left of a camera arc (radius, signed angle)
    /// that starts at `g`.
    pub(crate) fn arc_beside(g: &GroundPose, radius: f64, angle: f64, left_m: f64) -> Self {
        let start = g.offset(-left_m);
        let sign = angle.signum();
        // Right turns: the centre line is on the outside of the camera's arc.
        let road_radius = radius + left_m * sign;
        let road_start = GroundPose {
            x: start.0,
            z: start.1,
            heading: g.heading,
        };
        let (cx, cz) = road_start.offset(road_radius * sign);
        let (r0x, r0z) = ((start.0 - cx) / road_radius, (start.1 - cz) / road_radius);
        let (r1x, r1z) = rotate((r0x, r0z), angle);
        RoadGeom::Arc {
            cx,
            cz,
            radius: road_radius,
            r0x,
            r0z,
            sweep: angle,
            r1x,
            r1z,
            heading: g.heading,
        }
    }

    /// Distance from the point to the road's centre line, and the arc length of its foot.
    #[inline]
    pub fn coord(&self, x: f64, z: f64) -> RoadCoord {
        match *self {
            RoadGeom::Line {
                x0,
                z0,
                dx,
                dz,
                length,
            } => {
                let (px, pz) = (x - x0, z - z0);
                let along = px * dx + pz * dz;
                let lateral = px * dz - pz * dx;
                let distance = if along < 0.0 {
                    (px * px + pz * pz).sqrt()
                } else if along > length {
                    let (ex, ez) = (px - length * dx, pz - length * dz);
                    (ex * ex + ez * ez).sqrt()
                } else {
                    lateral.abs()
                };
                RoadCoord { distance, along }
            }
            RoadGeom::Arc {
                cx,
                cz,
                radius,
                r0x,
                r0z,
                sweep,
                r1x,
                r1z,
                ..
            } => {
                let (px, pz) = (x - cx, z - cz);
                let r = (px * px + pz * pz).sqrt();
                // The angle from the start radial vector to the point, in the sweep's sense
                // (negative ones need no atan2: libm's was a tenth of a ground pixel's cost).
                let cross = (px * r0z - pz * r0x) * sweep.signum();
                let dot = r0x * px + r0z * pz;
                let phi = if cross < 0.0 { -1.0 } else { cross.atan2(dot) };
                if (0.0..=sweep.abs()).contains(&phi) {
                    RoadCoord {
                        distance: (r - radius).abs(),
                        along: phi * radius,
                    }
                } else {
                    // Beyond the arc's ends: distance to the nearer end point.
                    let distance = |ex: f64, ez: f64| (ex * ex + ez * ez).sqrt();
                    let d0 = distance(px - radius * r0x, pz - radius * r0z);
                    let d1 = distance(px - radius * r1x, pz - radius * r1z);
                    RoadCoord {
                        distance: d0.min(d1),
                        along: if d0 < d1 { 0.0 } else { sweep.abs() * radius },
                    }
                }
            }
        }
    }
}

/// A place where a cross street meets the route, for crossing traffic.
#[derive(Debug, Clone, Copy)]
pub struct Crossing {
    /// Where the cross street's centre line meets the route's road: world x (metres).
    pub x: f64,
    /// World z of that point (metres).
    pub z: f64,
    /// Heading of the cross street.
    pub heading: f64,
    /// Arc length of the camera path nearest the crossing.
    pub route_distance: f64,
}

/// Cell size of the road index (metres).
const ROAD_GRID_CELL_M: f64 = 8.0;

/// The roads near each cell of a coarse grid over the world, so that shading a ground point
/// looks at one or two roads instead of all of them.
#[derive(Debug, Clone, Default)]
pub struct RoadGrid {
    x0: f64,
    z0: f64,
    nx: usize,
    nz: usize,
    /// Per cell: start and count in `items`.
    cells: Vec<(u32, u32)>,
    items: Vec<u32>,
}

impl RoadGrid {
    /// Lists, per cell, every road whose centre line comes within `reach` of the cell.
    pub(crate) fn build(roads: &[RoadGeom], reach: f64) -> Self {
        if roads.is_empty() {
            return Self::default();
        }
        let (mut xmin, mut xmax, mut zmin, mut zmax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for r in roads {
            let (a, b) = match *r {
                RoadGeom::Line {
                    x0,
                    z0,
                    dx,
                    dz,
                    length,
                } => ((x0, z0), (x0 + length * dx, z0 + length * dz)),
                RoadGeom::Arc { cx, cz, radius, .. } => {
                    ((cx - radius, cz - radius), (cx + radius, cz + radius))
                }
            };
            xmin = xmin.min(a.0.min(b.0));
            xmax = xmax.max(a.0.max(b.0));
            zmin = zmin.min(a.1.min(b.1));
            zmax = zmax.max(a.1.max(b.1));
        }
        let cell = ROAD_GRID_CELL_M;
        let (x0, z0) = (xmin - reach - cell, zmin - reach - cell);
        let nx = ((xmax + reach + cell - x0) / cell).ceil() as usize;
        let nz = ((zmax + reach + cell - z0) / cell).ceil() as usize;
        // A point of a cell is at most half a diagonal from its centre.
        let radius = reach + cell * std::f64::consts::FRAC_1_SQRT_2;
        let mut cells = Vec::with_capacity(nx * nz);
        let mut items = Vec::new();
        for j in 0..nz {
            for i in 0..nx {
                let (x, z) = (x0 + (i as f64 + 0.5) * cell, z0 + (j as f64 + 0.5) * cell);
                let start = items.len() as u32;
                for (k, r) in roads.iter().enumerate() {
                    if r.coord(x, z).distance < radius {
                        items.push(k as u32);
                    }
                }
                cells.push((start, items.len() as u32 - start));
            }
        }
        Self {
            x0,
            z0,
            nx,
            nz,
            cells,
            items,
        }
    }

    /// Indices of the roads that may be within reach of (x, z).
    #[inline]
    pub fn near(&self, x: f64, z: f64) -> &[u32] {
        // Integer cell indices: float-to-usize casts and usize-to-float compares cost more than
        // the lookup itself.
        let i = crate::noise::floor_i((x - self.x0) * (1.0 / ROAD_GRID_CELL_M)).1;
        let j = crate::noise::floor_i((z - self.z0) * (1.0 / ROAD_GRID_CELL_M)).1;
        let (Ok(i), Ok(j)) = (usize::try_from(i), usize::try_from(j)) else {
            return &[];
        };
        if i >= self.nx || j >= self.nz {
            return &[];
        }
        let (start, len) = self.cells[j * self.nx + i];
        &self.items[start as usize..(start + len) as usize]
    }
}

/// What the ground between the boxes looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RoadProfile {
    /// Town streets: two lanes, parking strips, curbs and sidewalks.
    #[default]
    Street,
    /// A motorway: a median, three lanes each way, hard shoulders and grass verges.
    Highway,
}

/// Distant hills: a ridge on a vertical cylinder around the world, far enough that it shows
/// little parallax but at a finite, exact distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hills {
    /// The cylinder's axis, world x (metres).
    pub centre_x: f64,
    /// The cylinder's axis, world z (metres).
    pub centre_z: f64,
    /// The cylinder's radius (metres).
    pub radius: f64,
    /// Seed of the ridge's height profile.
    pub seed: u64,
}

impl Hills {
    /// Camera depth (the units of a column's ray direction `(dx, dz)` per unit depth) where the
    /// ray from `eye` meets the cylinder; the eye is inside it.
    #[inline]
    pub fn depth(&self, eye: &GroundPose, dx: f64, dz: f64) -> f64 {
        let (ox, oz) = (eye.x - self.centre_x, eye.z - self.centre_z);
        let a = dx * dx + dz * dz;
        let b = ox * dx + oz * dz;
        let c = ox * ox + oz * oz - self.radius * self.radius;
        (-b + (b * b - a * c).max(0.0).sqrt()) / a
    }

    /// Height of the ridge (metres above the road) at arc length `u` along the cylinder.
    fn ridge(&self, u: f64, footprint: f64) -> f64 {
        let n = fbm(self.seed ^ 0x41d6, u, 0.0, 900.0, 4, footprint);
        25.0 + 260.0 * (n - 0.3).max(0.0)
    }

    /// Radiance of the ray that meets the cylinder at `depth`, `height` metres above the road:
    /// fields and woods through the haze below the ridge, `sky` above it.
    pub fn shade(
        &self,
        eye: &GroundPose,
        (dx, dz): (f64, f64),
        depth: f64,
        height: f64,
        footprint: f64,
        sky: f64,
    ) -> f64 {
        let (x, z) = (eye.x + dx * depth, eye.z + dz * depth);
        let u = self.radius * (x - self.centre_x).atan2(z - self.centre_z);
        let cover = aa_band(-1e9, self.ridge(u, footprint), height, footprint);
        if cover <= 0.0 {
            return sky;
        }
        let fields = fbm(self.seed ^ 0x41d7, u, height, 150.0, 3, footprint);
        let woods = fbm(self.seed ^ 0x41d8, u, height, 30.0, 2, footprint);
        let albedo = 0.12 + 0.35 * fields + 0.25 * (woods - 0.5);
        // Aerial perspective: at 2.6 km most of the light is the haze's.
        let hill = 0.55 * sky + 0.45 * albedo;
        sky + (hill - sky) * cover
    }
}

/// The static world: roads and boxes.
#[derive(Debug, Clone)]
pub struct World {
    pub(crate) roads: Vec<RoadGeom>,
    pub(crate) grid: RoadGrid,
    /// Every upright object: façades, cars, poles, trees, rails.
    pub boxes: Vec<SceneBox>,
    /// Where cross streets meet the route (crossing traffic).
    pub crossings: Vec<Crossing>,
    /// The roads' cross-section: a town street or the motorway.
    pub profile: RoadProfile,
    /// Distant hills around the world (the highway's), drawn beyond every box.
    pub hills: Option<Hills>,
}

impl World {
    /// No roads, no boxes: ground and sky (tests add markers).
    pub fn empty() -> Self {
        Self {
            roads: Vec::new(),
            grid: RoadGrid::default(),
            boxes: Vec::new(),
            crossings: Vec::new(),
            profile: RoadProfile::Street,
            hills: None,
        }
    }

    /// The road centre lines (the route's pieces first, then cross streets).
    pub fn roads(&self) -> &[RoadGeom] {
        &self.roads
    }

    /// The roads near each cell of a coarse grid over the ground (which roads a ground point
    /// can be on).
    pub fn road_grid(&self) -> &RoadGrid {
        &self.grid
    }

    /// Distance from a ground point to the nearest road centre line.
    pub fn road_distance(&self, x: f64, z: f64) -> f64 {
        self.roads
            .iter()
            .map(|r| r.coord(x, z).distance)
            .fold(f64::INFINITY, f64::min)
    }

    /// The streets of a route lined with buildings, trees, poles and parked cars: what
    /// [`World::along_route`] lays for every route but the highway.
    pub(crate) fn streets_along_route(drive: &Drive, seed: u64) -> Self {
        let mut world = World::empty();
        // The road centre line runs LANE_OFFSET_M left of the camera.
        let mut route_roads = Vec::new();
        for (piece, s0, g) in drive.path.pieces_with_starts() {
            let start = g.offset(-LANE_OFFSET_M);
            match *piece {
                Piece::Straight { length } => {
                    route_roads.push(RoadGeom::line(start, g.heading, length));
                    // Mid-block cross streets.
                    let mut at = CROSS_STREET_SPACING_M / 2.0;
                    while length > 2.0 * STUB_LENGTH_M && at < length - STUB_LENGTH_M {
                        let (fx, fz) = g.forward();
                        let centre = (start.0 + at * fx, start.1 + at * fz);
                        let cross_heading = g.heading + std::f64::consts::FRAC_PI_2;
                        let (cx, cz) = (cross_heading.sin(), cross_heading.cos());
                        world.roads.push(RoadGeom::line(
                            (centre.0 - STUB_LENGTH_M * cx, centre.1 - STUB_LENGTH_M * cz),
                            cross_heading,
                            2.0 * STUB_LENGTH_M,
                        ));
                        world.crossings.push(Crossing {
                            x: centre.0,
                            z: centre.1,
                            heading: cross_heading,
                            route_distance: s0 + at,
                        });
                        at += CROSS_STREET_SPACING_M;
                    }
                }
                Piece::Arc { radius, angle } => {
                    route_roads.push(RoadGeom::arc_beside(&g, radius, angle, LANE_OFFSET_M));
                    let road_radius = radius + LANE_OFFSET_M * angle.signum();
                    if radius < INTERSECTION_MAX_RADIUS_M {
                        // The streets of the intersection go on: straight ahead, and back from
                        // the road turned into.
                        let end_heading = g.heading + angle;
                        let end = drive.path.at(s0 + piece.length()).offset(-LANE_OFFSET_M);
                        world.roads.push(RoadGeom::line(
                            start,
                            g.heading,
                            road_radius + STUB_LENGTH_M,
                        ));
                        world.roads.push(RoadGeom::line(
                            end,
                            end_heading + std::f64::consts::PI,
                            road_radius + STUB_LENGTH_M,
                        ));
                        // The corner where the two centre lines meet.
                        let (fx, fz) = g.forward();
                        world.crossings.push(Crossing {
                            x: start.0 + road_radius * fx,
                            z: start.1 + road_radius * fz,
                            heading: end_heading,
                            route_distance: s0,
                        });
                    }
                }
            }
        }
        world.roads.splice(0..0, route_roads);
        // Shading needs every road within a sidewalk's reach of a ground point.
        world.grid = RoadGrid::build(
            &world.roads,
            ROAD_HALF_WIDTH_M + CURB_WIDTH_M + SIDEWALK_WIDTH_M + 2.0,
        );
        let roads = world.roads.clone();
        let mut id = 0u64;
        let mut next_id = || {
            id += 1;
            hash3(seed, 0x0b1e, id as i64, 0)
        };
        for (ri, road) in roads.iter().enumerate() {
            let length = road_length(road);
            for side in [-1.0, 1.0] {
                let side_seed = hash3(seed, ri as i64, side as i64, 1);
                world.line_with_buildings(road, length, side, side_seed, &mut next_id);
                world.line_with_roadside(ri, road, length, side, side_seed, &mut next_id);
            }
        }
        world
    }

    /// Whether a box keeps `clearance` metres from every road centre line (except `except`).
    pub(crate) fn clear_of_roads(
        &self,
        b: &SceneBox,
        clearance: f64,
        except: Option<usize>,
    ) -> bool {
        b.corners_and_midpoints().iter().all(|&(x, z)| {
            self.roads
                .iter()
                .enumerate()
                .filter(|(i, _)| Some(*i) != except)
                .all(|(_, r)| r.coord(x, z).distance >= clearance)
        })
    }

    fn line_with_buildings(
        &mut self,
        road: &RoadGeom,
        length: f64,
        side: f64,
        seed: u64,
        next_id: &mut impl FnMut() -> u64,
    ) {
        let front = ROAD_HALF_WIDTH_M + CURB_WIDTH_M + SIDEWALK_WIDTH_M;
        let mut at = uniform(seed, 0, 0, 0.0, 6.0);
        let mut k = 0i64;
        while at < length {
            k += 1;
            let frontage = uniform(seed, k, 1, 8.0, 24.0);
            let depth = uniform(seed, k, 2, 8.0, 16.0);
            let height = uniform(seed, k, 3, 5.0, 22.0);
            let setback = uniform(seed, k, 4, 0.0, 2.5);
            let gap = if uniform(seed, k, 5, 0.0, 1.0) < 0.3 {
                uniform(seed, k, 6, 3.0, 9.0)
            } else {
                uniform(seed, k, 6, 0.3, 1.5)
            };
            let centre_at = (at + frontage / 2.0).min(length);
            let g = road_pose(road, centre_at);
            let (cx, cz) = g.offset(side * (front + setback + depth / 2.0));
            let b = SceneBox {
                centre_x: cx,
                centre_z: cz,
                heading: g.heading,
                half_length: frontage / 2.0,
                half_width: depth / 2.0,
                bottom: 0.0,
                top: height,
                material: Material::Facade,
                id: next_id(),
                moving: false,
            };
            if self.clear_of_roads(&b, front - 0.01, None)
                && !self
                    .boxes
                    .iter()
                    .any(|o| o.material == Material::Facade && o.overlaps(&b))
            {
                self.boxes.push(b);
            }
            at += frontage + gap;
        }
    }

    fn line_with_roadside(
        &mut self,
        road_index: usize,
        road: &RoadGeom,
        length: f64,
        side: f64,
        seed: u64,
        next_id: &mut impl FnMut() -> u64,
    ) {
        let sidewalk_edge = ROAD_HALF_WIDTH_M + CURB_WIDTH_M;
        // Street lights.
        let mut at = uniform(seed, 1, 10, 2.0, 30.0);
        let mut k = 0;
        while at < length {
            k += 1;
            let g = road_pose(road, at);
            let (x, z) = g.offset(side * (sidewalk_edge + 0.5));
            let pole = SceneBox {
                centre_x: x,
                centre_z: z,
                heading: g.heading,
                half_length: 0.1,
                half_width: 0.1,
                bottom: 0.0,
                top: uniform(seed, k, 11, 5.0, 7.5),
                material: Material::Pole,
                id: next_id(),
                moving: false,
            };
            if self.clear_of_roads(&pole, sidewalk_edge, None) {
                self.boxes.push(pole);
            }
            at += uniform(seed, k, 12, 25.0, 40.0);
        }
        // Trees on the sidewalk.
        let mut at = uniform(seed, 2, 10, 0.0, 15.0);
        while at < length {
            k += 1;
            if uniform(seed, k, 13, 0.0, 1.0) < 0.55 {
                let g = road_pose(road, at);
                let (x, z) = g.offset(side * (sidewalk_edge + 1.8));
                let (trunk, crown) = tree(
                    (x, z),
                    g.heading + uniform(seed, k, 15, 0.0, 1.5),
                    0.18,
                    uniform(seed, k, 14, 2.0, 2.8),
                    uniform(seed, k, 16, 1.2, 1.9),
                    uniform(seed, k, 17, 2.5, 4.5),
                    next_id,
                );
                if self.clear_of_roads(&trunk, sidewalk_edge, None)
                    && self.clear_of_roads(&crown, LANE_EDGE_M + 1.0, None)
                {
                    self.boxes.push(trunk);
                    self.boxes.push(crown);
                }
            }
            at += uniform(seed, k, 18, 10.0, 22.0);
        }
        // Parked cars in the parking strip, in runs.
        let lateral = (LANE_EDGE_M + ROAD_HALF_WIDTH_M) / 2.0;
        let mut at = uniform(seed, 3, 10, 0.0, 10.0);
        while at < length {
            k += 1;
            if uniform(seed, k, 19, 0.0, 1.0) < 0.45 {
                let car_length = uniform(seed, k, 20, 3.8, 4.8);
                let g = road_pose(road, at + car_length / 2.0);
                let (x, z) = g.offset(side * lateral);
                let car = car_box(x, z, g.heading, car_length, next_id(), false);
                if self.clear_of_roads(&car, ROAD_HALF_WIDTH_M + 1.0, Some(road_index)) {
                    self.boxes.push(car);
                }
                at += car_length + uniform(seed, k, 21, 0.8, 3.0);
            } else {
                at += uniform(seed, k, 22, 5.0, 20.0);
            }
        }
    }
}

/// A car-sized box.
pub fn car_box(x: f64, z: f64, heading: f64, length: f64, id: u64, moving: bool) -> SceneBox {
    SceneBox {
        centre_x: x,
        centre_z: z,
        heading,
        half_length: length / 2.0,
        half_width: 0.9,
        bottom: 0.0,
        top: 1.45,
        material: Material::Car,
        id,
        moving,
    }
}

/// A tree at ground point `(x, z)`: a square trunk of half width `trunk_half` up into a
/// square crown of half width `crown_half` and height `crown_height` starting at
/// `crown_bottom`. The trunk takes the first id.
pub(crate) fn tree(
    (x, z): (f64, f64),
    heading: f64,
    trunk_half: f64,
    crown_bottom: f64,
    crown_half: f64,
    crown_height: f64,
    next_id: &mut impl FnMut() -> u64,
) -> (SceneBox, SceneBox) {
    let trunk = SceneBox {
        centre_x: x,
        centre_z: z,
        heading,
        half_length: trunk_half,
        half_width: trunk_half,
        bottom: 0.0,
        top: crown_bottom + 0.5,
        material: Material::Trunk,
        id: next_id(),
        moving: false,
    };
    let crown = SceneBox {
        half_length: crown_half,
        half_width: crown_half,
        bottom: crown_bottom,
        top: crown_bottom + crown_height,
        material: Material::Crown,
        id: next_id(),
        ..trunk
    };
    (trunk, crown)
}

pub(crate) fn road_length(road: &RoadGeom) -> f64 {
    match *road {
        RoadGeom::Line { length, .. } => length,
        RoadGeom::Arc { radius, sweep, .. } => radius * sweep.abs(),
    }
}

/// Position and driving direction on a road's centre line at arc length `at`.
pub(crate) fn road_pose(road: &RoadGeom, at: f64) -> GroundPose {
    match *road {
        RoadGeom::Line { x0, z0, dx, dz, .. } => GroundPose {
            x: x0 + at * dx,
            z: z0 + at * dz,
            heading: dx.atan2(dz),
        },
        RoadGeom::Arc {
            cx,
            cz,
            radius,
            r0x,
            r0z,
            sweep,
            heading,
            ..
        } => {
            // The radial vector turns with the heading.
            let turned = sweep.signum() * at / radius;
            let (rx, rz) = rotate((r0x, r0z), turned);
            GroundPose {
                x: cx + radius * rx,
                z: cz + radius * rz,
                heading: heading + turned,
            }
        }
    }
}

/// Rotates a ground vector by `angle` in the heading sense (positive: clockwise seen from
/// above, like a right turn).
pub(crate) fn rotate((x, z): (f64, f64), angle: f64) -> (f64, f64) {
    let (s, c) = angle.sin_cos();
    (x * c + z * s, z * c - x * s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::route::{DrivingLimits, Route};

    fn drive(route: Route) -> Drive {
        Drive::new(
            route,
            &DrivingLimits {
                max_speed: 14.0,
                max_lateral_accel: 2.0,
                max_accel: 1.5,
                max_decel: 2.0,
            },
        )
    }

    #[test]
    fn camera_path_stays_in_its_lane_and_clear_of_boxes() {
        let d = drive(Route::Loop);
        let world = World::along_route(&d, 1);
        assert!(world.boxes.len() > 500, "{}", world.boxes.len());
        let mut s = 0.0;
        while s < d.path.length() {
            let g = d.path.at(s);
            let dist = world.roads[..d.path.pieces.len()]
                .iter()
                .map(|r| r.coord(g.x, g.z).distance)
                .fold(f64::INFINITY, f64::min);
            assert!((dist - LANE_OFFSET_M).abs() < 1e-6, "s {s}: {dist}");
            for b in &world.boxes {
                let ((ux, uz), (vx, vz)) = b.axes();
                let (px, pz) = (g.x - b.centre_x, g.z - b.centre_z);
                let inside = (px * ux + pz * uz).abs() < b.half_length + 1.0
                    && (px * vx + pz * vz).abs() < b.half_width + 1.0;
                assert!(!inside, "camera at s {s} within 1 m of {b:?}");
            }
            s += 0.5;
        }
    }

    #[test]
    fn road_pose_follows_arcs() {
        let d = drive(Route::Turn);
        let world = World::along_route(&d, 1);
        let arc = world.roads[1];
        let len = road_length(&arc);
        for k in 0..=10 {
            let g = road_pose(&arc, len * k as f64 / 10.0);
            assert!(arc.coord(g.x, g.z).distance < 1e-9);
            let cam = d
                .path
                .at(120.0 + d.path.pieces[1].length() * k as f64 / 10.0);
            assert!((g.heading - cam.heading).abs() < 1e-9);
        }
    }
}
