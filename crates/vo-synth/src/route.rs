//! Routes: the camera's path on the ground (straights and circular arcs) and the speed at which
//! a car drives it, so that the pose at any time is known exactly.
//!
//! Ground coordinates are (x, z) of the world frame (x right, z forward at the start; y points
//! down). A heading θ drives along (sin θ, cos θ); θ grows in a right turn.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use vo_geometry::Pose;

/// One piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    /// A straight segment.
    Straight {
        /// Its length (metres).
        length: f64,
    },
    /// A circular arc; `angle` > 0 turns right, < 0 turns left (radians).
    Arc {
        /// The arc's radius (metres).
        radius: f64,
        /// The heading change (radians).
        angle: f64,
    },
}

impl Piece {
    /// Arc length of the piece (metres).
    pub fn length(&self) -> f64 {
        match *self {
            Piece::Straight { length } => length,
            Piece::Arc { radius, angle } => radius * angle.abs(),
        }
    }

    fn curvature(&self) -> f64 {
        match *self {
            Piece::Straight { .. } => 0.0,
            Piece::Arc { radius, angle } => angle.signum() / radius,
        }
    }
}

/// A 2D pose on the ground: position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPose {
    /// World x (metres, to the right at the start).
    pub x: f64,
    /// World z (metres, ahead at the start).
    pub z: f64,
    /// Heading θ (radians): the direction (sin θ, cos θ), growing in a right turn.
    pub heading: f64,
}

impl GroundPose {
    /// Unit vector of the driving direction.
    pub fn forward(&self) -> (f64, f64) {
        (self.heading.sin(), self.heading.cos())
    }

    /// Unit vector to the driver's right (the camera's +x).
    pub fn right(&self) -> (f64, f64) {
        (self.heading.cos(), -self.heading.sin())
    }

    /// The point `lateral` metres to the right (negative: left).
    pub fn offset(&self, lateral: f64) -> (f64, f64) {
        let (rx, rz) = self.right();
        (self.x + lateral * rx, self.z + lateral * rz)
    }

    /// The camera pose `T_w_c` of a level camera here (KITTI axes: y down, z forward).
    pub fn camera_pose(&self) -> Pose {
        Pose::from_parts(
            Translation3::new(self.x, 0.0, self.z),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.heading),
        )
    }
}

/// A chain of pieces starting at the origin, heading +z.
#[derive(Debug, Clone)]
pub struct Path {
    /// The pieces, in driving order.
    pub pieces: Vec<Piece>,
    /// Arc length and ground pose at the start of each piece.
    starts: Vec<(f64, GroundPose)>,
    length: f64,
}

impl Path {
    /// The path of `pieces` driven one after the other from the origin.
    pub fn new(pieces: Vec<Piece>) -> Self {
        let mut starts = Vec::with_capacity(pieces.len());
        let mut s = 0.0;
        let mut pose = GroundPose {
            x: 0.0,
            z: 0.0,
            heading: 0.0,
        };
        for piece in &pieces {
            starts.push((s, pose));
            pose = advance(&pose, piece, piece.length());
            s += piece.length();
        }
        Self {
            pieces,
            starts,
            length: s,
        }
    }

    /// Total arc length (metres).
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The ground pose at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> GroundPose {
        let s = s.clamp(0.0, self.length);
        let i = self.starts.partition_point(|(s0, _)| *s0 <= s).max(1) - 1;
        let (s0, start) = self.starts[i];
        advance(&start, &self.pieces[i], s - s0)
    }

    /// The pose where the path ends.
    pub fn end(&self) -> GroundPose {
        match (self.starts.last(), self.pieces.last()) {
            (Some((_, start)), Some(piece)) => advance(start, piece, piece.length()),
            _ => GroundPose {
                x: 0.0,
                z: 0.0,
                heading: 0.0,
            },
        }
    }

    /// Each piece with its start arc length and start pose.
    pub fn pieces_with_starts(&self) -> impl Iterator<Item = (&Piece, f64, GroundPose)> {
        self.pieces
            .iter()
            .zip(&self.starts)
            .map(|(p, (s, g))| (p, *s, *g))
    }

    /// Total heading change (radians; right turns positive).
    pub fn total_turn(&self) -> f64 {
        self.pieces
            .iter()
            .map(|p| match *p {
                Piece::Arc { angle, .. } => angle,
                Piece::Straight { .. } => 0.0,
            })
            .sum()
    }
}

/// Moves `d` metres along a piece from `start` (closed form, so poses are exact).
fn advance(start: &GroundPose, piece: &Piece, d: f64) -> GroundPose {
    let k = piece.curvature();
    if k == 0.0 {
        let (fx, fz) = start.forward();
        return GroundPose {
            x: start.x + d * fx,
            z: start.z + d * fz,
            heading: start.heading,
        };
    }
    let h0 = start.heading;
    let h1 = h0 + k * d;
    // ∫ (sin θ, cos θ) ds with θ = θ0 + k s.
    GroundPose {
        x: start.x + (h0.cos() - h1.cos()) / k,
        z: start.z + (h1.sin() - h0.sin()) / k,
        heading: h1,
    }
}

/// How a car drives a path: speed limits, then constant-acceleration cells, so s(t) is exact.
#[derive(Debug, Clone)]
pub struct SpeedProfile {
    /// Arc length, speed and time at each node.
    s: Vec<f64>,
    v: Vec<f64>,
    t: Vec<f64>,
}

/// Spacing of the speed-profile nodes (metres); finer only costs memory.
const PROFILE_STEP_M: f64 = 0.5;

/// Driving limits of the simulated car.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivingLimits {
    /// Top speed on straights (m/s).
    pub max_speed: f64,
    /// Lateral acceleration allowed in curves (m/s²); sets the turn speed v = sqrt(a·R).
    pub max_lateral_accel: f64,
    /// Acceleration (m/s², positive).
    pub max_accel: f64,
    /// Braking (m/s², positive).
    pub max_decel: f64,
}

impl SpeedProfile {
    /// The fastest drive within the limits, starting (and, for a closed loop, ending) at the
    /// speed limit of the first piece: a rolling start, as in most KITTI sequences.
    pub fn new(path: &Path, limits: &DrivingLimits) -> Self {
        let n = (path.length() / PROFILE_STEP_M).ceil().max(1.0) as usize;
        let s: Vec<f64> = (0..=n)
            .map(|i| (i as f64 * PROFILE_STEP_M).min(path.length()))
            .collect();
        let limit_at = |si: f64| -> f64 {
            // The tightest piece within one step either side, so a node never sits in a turn
            // at straight-road speed.
            let mut v = limits.max_speed;
            for probe in [si - PROFILE_STEP_M, si, si + PROFILE_STEP_M] {
                if let Some(Piece::Arc { radius, .. }) =
                    piece_at(path, probe.clamp(0.0, path.length()))
                {
                    v = v.min((limits.max_lateral_accel * radius).sqrt());
                }
            }
            v
        };
        let mut v: Vec<f64> = s.iter().map(|&si| limit_at(si)).collect();
        for i in 1..v.len() {
            let ds = s[i] - s[i - 1];
            v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * limits.max_accel * ds).sqrt());
        }
        for i in (0..v.len() - 1).rev() {
            let ds = s[i + 1] - s[i];
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * limits.max_decel * ds).sqrt());
        }
        let mut t = vec![0.0; v.len()];
        for i in 1..v.len() {
            t[i] = t[i - 1] + 2.0 * (s[i] - s[i - 1]) / (v[i] + v[i - 1]);
        }
        Self { s, v, t }
    }

    /// Time to drive the whole path (seconds).
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Speed at the start (m/s).
    pub fn start_speed(&self) -> f64 {
        self.v.first().copied().unwrap_or(0.0)
    }

    /// Speed at the end (m/s).
    pub fn end_speed(&self) -> f64 {
        self.v.last().copied().unwrap_or(0.0)
    }

    /// Arc length reached at time `t` (clamped to the drive); constant acceleration per cell.
    pub fn distance_at(&self, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        if t >= self.duration() {
            return self.s.last().copied().unwrap_or(0.0);
        }
        let i = self.t.partition_point(|ti| *ti <= t).max(1) - 1;
        let tau = t - self.t[i];
        let ds = self.s[i + 1] - self.s[i];
        let (v0, v1) = (self.v[i], self.v[i + 1]);
        let a = (v1 * v1 - v0 * v0) / (2.0 * ds);
        (self.s[i] + v0 * tau + 0.5 * a * tau * tau).min(self.s[i + 1])
    }

    /// The time at which arc length `s` is reached (the inverse of `distance_at`).
    pub fn time_at_distance(&self, s: f64) -> f64 {
        let end = self.s.last().copied().unwrap_or(0.0);
        let s = s.clamp(0.0, end);
        let i =
            (self.s.partition_point(|si| *si <= s).max(1) - 1).min(self.s.len().saturating_sub(2));
        if i + 1 >= self.s.len() {
            return self.duration();
        }
        let ds = self.s[i + 1] - self.s[i];
        let (v0, v1) = (self.v[i], self.v[i + 1]);
        let a = (v1 * v1 - v0 * v0) / (2.0 * ds);
        let delta = s - self.s[i];
        let tau = if a.abs() < 1e-12 {
            delta / v0
        } else {
            (-v0 + (v0 * v0 + 2.0 * a * delta).max(0.0).sqrt()) / a
        };
        self.t[i] + tau
    }

    /// Speed at time `t` (m/s).
    pub fn speed_at(&self, t: f64) -> f64 {
        let t = t.clamp(0.0, self.duration());
        let i = (self.t.partition_point(|ti| *ti <= t).max(1) - 1).min(self.v.len() - 1);
        if i + 1 >= self.v.len() {
            return self.end_speed();
        }
        let ds = self.s[i + 1] - self.s[i];
        let (v0, v1) = (self.v[i], self.v[i + 1]);
        v0 + (v1 * v1 - v0 * v0) / (2.0 * ds) * (t - self.t[i])
    }
}

fn piece_at(path: &Path, s: f64) -> Option<&Piece> {
    let mut end = 0.0;
    for p in &path.pieces {
        end += p.length();
        if s <= end {
            return Some(p);
        }
    }
    path.pieces.last()
}

/// Top speed on town streets (m/s): below the 15 m/s of KITTI's fastest urban drives.
pub const TOWN_MAX_SPEED: f64 = 14.0;
/// Top speed on the motorway (m/s, 97 km/h): within the 25–30 m/s of a highway drive.
pub const HIGHWAY_MAX_SPEED: f64 = 27.0;

/// The named routes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Route {
    /// A closed loop of about 2 km: four left and one right 90° turn at intersections and a
    /// gentle 90° curve (R = 120 m). Frames beyond one lap drive it again.
    #[default]
    Loop,
    /// 120 m straight, a 90° left turn at an intersection, 200 m straight: about 30 s, a
    /// 300-frame sequence with one turn.
    Turn,
    /// 1 km straight ahead, with cross streets.
    Straight,
    /// 1 km of motorway (three lanes each way and a median) driven at highway speed: two
    /// gentle curves (R = 600 m right, R = 450 m left) between straights.
    Highway,
}

impl Route {
    /// Every route, in the order the CLI lists them.
    pub const ALL: [Route; 4] = [Route::Loop, Route::Turn, Route::Straight, Route::Highway];

    /// The route's name on the command line and in configs.
    pub fn name(self) -> &'static str {
        match self {
            Route::Loop => "loop",
            Route::Turn => "turn",
            Route::Straight => "straight",
            Route::Highway => "highway",
        }
    }

    /// Whether the route is a motorway (its own world, cross-section and traffic) rather than
    /// a town street.
    pub fn is_highway(self) -> bool {
        self == Route::Highway
    }

    /// The top speed a car drives on this route unless told otherwise (m/s): town speed on the
    /// streets, highway speed on the motorway.
    pub fn default_max_speed(self) -> f64 {
        if self.is_highway() {
            HIGHWAY_MAX_SPEED
        } else {
            TOWN_MAX_SPEED
        }
    }

    /// Whether the path ends where it starts, with the same heading (driven in laps).
    pub fn is_closed(self) -> bool {
        self == Route::Loop
    }

    /// The camera's path.
    pub fn path(self) -> Path {
        use std::f64::consts::FRAC_PI_2;
        /// Camera-path radius of a 90° turn at an intersection (a car turning in town).
        const TURN_RADIUS_M: f64 = 10.0;
        /// The gentle curve of the loop.
        const CURVE_RADIUS_M: f64 = 120.0;
        let s = |length: f64| Piece::Straight { length };
        let left = Piece::Arc {
            radius: TURN_RADIUS_M,
            angle: -FRAC_PI_2,
        };
        let right = Piece::Arc {
            radius: TURN_RADIUS_M,
            angle: FRAC_PI_2,
        };
        match self {
            // Straight lengths chosen so the loop closes exactly (see `loop_closes` test):
            // north 300, W 200, N 120, W 150, curve to S, S 410, E 480, N 80 back to the start.
            Route::Loop => Path::new(vec![
                s(300.0),
                left,
                s(200.0),
                right,
                s(120.0),
                left,
                s(150.0),
                Piece::Arc {
                    radius: CURVE_RADIUS_M,
                    angle: -FRAC_PI_2,
                },
                s(410.0),
                left,
                s(480.0),
                left,
                s(80.0),
            ]),
            Route::Turn => Path::new(vec![s(120.0), left, s(200.0)]),
            Route::Straight => Path::new(vec![s(1000.0)]),
            // Motorway curves of several hundred metres radius (design radii for 100 km/h
            // start near 450 m), each well below the lateral-acceleration limit at 27 m/s.
            Route::Highway => Path::new(vec![
                s(160.0),
                Piece::Arc {
                    radius: 600.0,
                    angle: 0.3,
                },
                s(180.0),
                Piece::Arc {
                    radius: 450.0,
                    angle: -0.4,
                },
                s(300.0),
            ]),
        }
    }
}

impl std::str::FromStr for Route {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Route::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("unknown route {s:?} (loop, turn, straight or highway)"))
    }
}

impl std::fmt::Display for Route {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A route driven in time: the camera's ground pose at any instant.
#[derive(Debug, Clone)]
pub struct Drive {
    /// The route driven.
    pub route: Route,
    /// Its path on the ground.
    pub path: Path,
    /// The speed along the path.
    pub profile: SpeedProfile,
}

impl Drive {
    /// `route` driven within `limits`.
    pub fn new(route: Route, limits: &DrivingLimits) -> Self {
        let path = route.path();
        let profile = SpeedProfile::new(&path, limits);
        Self {
            route,
            path,
            profile,
        }
    }

    /// Distance driven at time `t` (metres), counting laps of a closed route.
    pub fn distance_at(&self, t: f64) -> f64 {
        let lap = self.profile.duration();
        if self.route.is_closed() && t > lap && lap > 0.0 {
            let laps = (t / lap).floor();
            laps * self.path.length() + self.profile.distance_at(t - laps * lap)
        } else {
            self.profile.distance_at(t)
        }
    }

    /// Ground pose at arc length `s` (wrapped for a closed route).
    pub fn ground_at_distance(&self, s: f64) -> GroundPose {
        if self.route.is_closed() {
            self.path.at(s.rem_euclid(self.path.length()))
        } else {
            self.path.at(s)
        }
    }

    /// Ground pose at time `t` (seconds from the first frame).
    pub fn ground_at(&self, t: f64) -> GroundPose {
        self.ground_at_distance(self.distance_at(t))
    }

    /// The exact camera-0 pose `T_w_c` at time `t`.
    pub fn pose_at(&self, t: f64) -> Pose {
        self.ground_at(t).camera_pose()
    }

    /// Frames in one drive of the route at `rate` Hz (for a loop: one lap, the frame that
    /// would repeat the start left out).
    pub fn natural_frames(&self, rate_hz: f64) -> usize {
        let d = self.profile.duration() * rate_hz;
        if self.route.is_closed() {
            d.ceil() as usize
        } else {
            d.floor() as usize + 1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn limits() -> DrivingLimits {
        DrivingLimits {
            max_speed: 14.0,
            max_lateral_accel: 2.0,
            max_accel: 1.5,
            max_decel: 2.0,
        }
    }

    #[test]
    fn loop_closes_and_turns_once_around() {
        let path = Route::Loop.path();
        let end = path.end();
        assert!(end.x.abs() < 1e-9 && end.z.abs() < 1e-9, "{end:?}");
        assert!((path.total_turn() + 2.0 * PI).abs() < 1e-12);
        assert!((path.length() - 2000.0).abs() < 100.0, "{}", path.length());
        let rights = path
            .pieces
            .iter()
            .filter(|p| matches!(p, Piece::Arc { angle, .. } if *angle > 0.0))
            .count();
        assert_eq!(rights, 1);
    }

    #[test]
    fn arcs_are_continuous() {
        let path = Route::Loop.path();
        for (_, s0, g0) in path.pieces_with_starts().skip(1) {
            let before = path.at(s0 - 1e-9);
            assert!((before.x - g0.x).abs() < 1e-6 && (before.z - g0.z).abs() < 1e-6);
        }
    }

    #[test]
    fn speed_respects_limits_and_slows_in_turns() {
        let drive = Drive::new(Route::Turn, &limits());
        let p = &drive.profile;
        assert_eq!(p.start_speed(), 14.0);
        for i in 0..p.v.len() {
            assert!(p.v[i] <= 14.0 + 1e-12);
        }
        // Within the turn (arc length 120 … 135.7 m) the car drives at sqrt(2 · 10) m/s.
        let turn_speed = 20f64.sqrt();
        let i = p.s.partition_point(|s| *s < 127.0);
        assert!((p.v[i] - turn_speed).abs() < 1e-9, "{}", p.v[i]);
        // s(t) is continuous and monotonic.
        let mut prev = 0.0;
        for k in 1..3000 {
            let s = drive.distance_at(k as f64 * 0.01);
            assert!(s >= prev && s - prev < 0.15);
            prev = s;
        }
        let frames = drive.natural_frames(10.0);
        assert!((290..=330).contains(&frames), "{frames}");
    }

    #[test]
    fn loop_laps_are_seamless() {
        let drive = Drive::new(Route::Loop, &limits());
        assert!((drive.profile.end_speed() - drive.profile.start_speed()).abs() < 1e-12);
        let lap = drive.profile.duration();
        let a = drive.pose_at(lap - 1e-6);
        let b = drive.pose_at(lap + 1e-6);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-3);
    }
}
