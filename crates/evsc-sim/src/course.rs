//! Test courses: the ISO 3888-1 double lane change (cones, lanes, the driver's reference line) and
//! the straight road. The course runs along +X; the lane change moves to the left (+Y).
//!
//! ISO 3888-1, w the vehicle width: section 1 is 15 m long and 1.1 w + 0.25 m wide; a 30 m gap;
//! section 3 (the offset lane) 25 m long and 1.2 w + 0.25 m wide; a 25 m gap; section 5 15 m long
//! and 1.3 w + 0.25 m wide. The offset is taken between the lane centre lines (3.5 m by default;
//! sources differ on the reference line). Cones stand on both lane edges every 2.5 m.
//!
//! ISO 3888-2 (obstacle avoidance): section 1 is 12 m long and 1.1 w + 0.25 m wide; a 13.5 m gap;
//! section 2 (the offset lane) 11 m long and w + 1 m wide; a 12.5 m gap; section 3 12 m long and
//! 1.3 w + 0.25 m but at least 3 m wide. Our reading of the lateral layout: lane 2's right edge lies
//! 1 m left of lane 1's left edge (so the centre lines are w₁/2 + 1 m + w₂/2 apart), and lane 3's
//! right edge is on the line of lane 1's right edge. Cones every ≤ 2.5 m along each lane edge; as
//! the standard says (4.2), the lane's edges are tangent to the cones' bases, so each cone's centre
//! stands a base radius outside the lane. (Part 1 keeps its cones' centres on the lane edges, which
//! narrows each of its lanes by a cone diameter: the paper's scenarios are built on it.)

use serde::{Deserialize, Serialize};

/// Spacing of the cones along a lane edge [m].
pub const CONE_SPACING: f64 = 2.5;
/// Radius of a cone's base [m]: a cone is hit when the body comes this close.
pub const CONE_RADIUS: f64 = 0.15;

/// How the course is described in a scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum CourseSpec {
    /// A straight road along Y = 0.
    Straight,
    /// ISO 3888-1 double lane change starting at `start_x` [m], centre lines `offset` [m] apart.
    /// The reference line leaves lane 1 `lead` [m] before its end and reaches lane 3 `lead` [m]
    /// after its start (and the same on the way back): drivers use the lane width.
    Iso3888_1 {
        start_x: f64,
        #[serde(default = "default_offset")]
        offset: f64,
        #[serde(default = "default_lead")]
        lead: f64,
        /// Cones tangent to the lane edges (their centres a base radius outside, as ISO 3888-2
        /// §4.2 says of its own track) instead of centred on them (the paper's scenarios).
        #[serde(default)]
        tangent_cones: bool,
    },
    /// ISO 3888-2 obstacle avoidance starting at `start_x` [m]. Each of the reference line's two
    /// transitions (lane 1 → offset lane, offset lane → lane 3, to the lane centres; in lane 1 the
    /// line runs [`SET_UP_2`] right of the centre) starts `turn_in` [m] past the end of the lane it
    /// leaves and ends `arrive` [m] past the start of the lane it reaches (negative: before). A
    /// previewing driver turns before the line does, so the line starts late.
    Iso3888_2 {
        start_x: f64,
        #[serde(default = "default_turn_in")]
        turn_in: f64,
        #[serde(default = "default_arrive")]
        arrive: f64,
    },
}

fn default_turn_in() -> f64 {
    TURN_IN_2
}

fn default_arrive() -> f64 {
    ARRIVE_2
}

/// Default `turn_in` of the ISO 3888-2 reference line [m] (tuned, docs/scenarios.md).
pub const TURN_IN_2: f64 = 1.0;
/// Default `arrive` of the ISO 3888-2 reference line [m].
pub const ARRIVE_2: f64 = -3.0;
/// In lane 1 the ISO 3888-2 reference line runs this far right of the lane's centre [m]: the
/// driver sets up on the outside of the coming left turn (the lane leaves 0.21 m a side).
pub const SET_UP_2: f64 = 0.08;

fn default_offset() -> f64 {
    3.5
}

fn default_lead() -> f64 {
    1.0
}

/// A section between cones: the body must stay within `y_center ± width/2` for `x_from..x_to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lane {
    pub x_from: f64,
    pub x_to: f64,
    pub y_center: f64,
    pub width: f64,
}

/// A course built for a vehicle of a given width.
#[derive(Clone, Debug, PartialEq)]
pub struct Course {
    /// `"iso3888-1"`, `"iso3888-2"` or `"straight"`.
    pub name: &'static str,
    pub lanes: Vec<Lane>,
    pub cones: Vec<(f64, f64)>,
    /// Reference line: `(x_from, x_to, y_from, y_to)` transitions, constant in between.
    transitions: Vec<(f64, f64, f64, f64)>,
}

/// Cones on both edges of every lane, at most [`CONE_SPACING`] apart, their centres `outset` [m]
/// outside the lane's edges.
fn cones(lanes: &[Lane], outset: f64) -> Vec<(f64, f64)> {
    let mut cones = Vec::new();
    for l in lanes {
        let n = ((l.x_to - l.x_from) / CONE_SPACING).ceil().max(1.0) as usize;
        for k in 0..=n {
            let x = l.x_from + (l.x_to - l.x_from) * k as f64 / n as f64;
            cones.push((x, l.y_center - 0.5 * l.width - outset));
            cones.push((x, l.y_center + 0.5 * l.width + outset));
        }
    }
    cones
}

/// Quintic smooth step with zero slope and curvature at both ends, and its derivatives.
fn smoothstep(u: f64) -> (f64, f64, f64) {
    let u = u.clamp(0.0, 1.0);
    let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
    let ds = 30.0 * u * u * (1.0 - u) * (1.0 - u);
    let dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u);
    (s, ds, dds)
}

impl Course {
    pub fn build(spec: &CourseSpec, vehicle_width: f64) -> Course {
        match *spec {
            CourseSpec::Straight => {
                Course { name: "straight", lanes: vec![], cones: vec![], transitions: vec![] }
            }
            CourseSpec::Iso3888_1 { start_x: x0, offset, lead, tangent_cones } => {
                let w = vehicle_width;
                let lanes = vec![
                    Lane { x_from: x0, x_to: x0 + 15.0, y_center: 0.0, width: 1.1 * w + 0.25 },
                    Lane { x_from: x0 + 45.0, x_to: x0 + 70.0, y_center: offset, width: 1.2 * w + 0.25 },
                    Lane { x_from: x0 + 95.0, x_to: x0 + 110.0, y_center: 0.0, width: 1.3 * w + 0.25 },
                ];
                let cones = cones(&lanes, if tangent_cones { CONE_RADIUS } else { 0.0 });
                let transitions = vec![
                    (x0 + 15.0 - lead, x0 + 45.0 + lead, 0.0, offset),
                    (x0 + 70.0 - lead, x0 + 95.0 + lead, offset, 0.0),
                ];
                Course { name: "iso3888-1", lanes, cones, transitions }
            }
            CourseSpec::Iso3888_2 { start_x: x0, turn_in, arrive } => {
                let w = vehicle_width;
                let (w1, w2, w3) = (1.1 * w + 0.25, w + 1.0, (1.3 * w + 0.25).max(3.0));
                let y2 = 0.5 * w1 + 1.0 + 0.5 * w2;
                let y3 = -0.5 * w1 + 0.5 * w3;
                let lanes = vec![
                    Lane { x_from: x0, x_to: x0 + 12.0, y_center: 0.0, width: w1 },
                    Lane { x_from: x0 + 25.5, x_to: x0 + 36.5, y_center: y2, width: w2 },
                    Lane { x_from: x0 + 49.0, x_to: x0 + 61.0, y_center: y3, width: w3 },
                ];
                // ISO 3888-2:2011, 4.2: the track limits are tangent to the cones' bases.
                let cones = cones(&lanes, CONE_RADIUS);
                let transitions = vec![
                    (x0 + 12.0 + turn_in, x0 + 25.5 + arrive, -SET_UP_2, y2),
                    (x0 + 36.5 + turn_in, x0 + 49.0 + arrive, y2, y3),
                ];
                Course { name: "iso3888-2", lanes, cones, transitions }
            }
        }
    }

    /// Reference line at `x`: lateral position, slope and second derivative.
    pub fn reference(&self, x: f64) -> (f64, f64, f64) {
        let mut y = self.transitions.first().map_or(0.0, |t| t.2);
        for &(a, b, y0, y1) in &self.transitions {
            if x <= a {
                return (y, 0.0, 0.0);
            }
            if x < b {
                let l = b - a;
                let (s, ds, dds) = smoothstep((x - a) / l);
                let h = y1 - y0;
                return (y0 + h * s, h * ds / l, h * dds / (l * l));
            }
            y = y1;
        }
        (y, 0.0, 0.0)
    }

    /// X of the entry gate (start of the first lane), if the course has lanes.
    pub fn entry_x(&self) -> Option<f64> {
        self.lanes.first().map(|l| l.x_from)
    }

    /// X at which the course is complete (end of the last lane), if it has lanes.
    pub fn exit_x(&self) -> Option<f64> {
        self.lanes.last().map(|l| l.x_to)
    }

    /// Indices of the cones inside the vehicle's footprint (a `length` × `width` rectangle at
    /// (x, y) with heading psi), inflated by the cone radius.
    pub fn cones_hit(
        &self,
        x: f64,
        y: f64,
        psi: f64,
        length: f64,
        width: f64,
    ) -> impl Iterator<Item = usize> + '_ {
        let (s, c) = psi.sin_cos();
        let (hl, hw) = (0.5 * length + CONE_RADIUS, 0.5 * width + CONE_RADIUS);
        self.cones.iter().enumerate().filter_map(move |(i, &(cx, cy))| {
            let (dx, dy) = (cx - x, cy - y);
            let (lx, ly) = (dx * c + dy * s, -dx * s + dy * c);
            (lx.abs() <= hl && ly.abs() <= hw).then_some(i)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_geometry_and_reference_line() {
        let spec = CourseSpec::Iso3888_1 { start_x: 100.0, offset: 3.5, lead: 2.0, tangent_cones: false };
        let c = Course::build(&spec, 1.725);
        assert_eq!(c.lanes.len(), 3);
        assert!((c.lanes[0].width - 2.1475).abs() < 1e-12);
        assert!((c.lanes[2].width - (1.3 * 1.725 + 0.25)).abs() < 1e-12);
        assert_eq!(c.exit_x(), Some(210.0));
        // Reference line: in lane 1, the offset lane and the exit lane.
        assert_eq!(c.reference(105.0).0, 0.0);
        assert!((c.reference(160.0).0 - 3.5).abs() < 1e-12);
        assert_eq!(c.reference(205.0).0, 0.0);
        // Slope from a finite difference.
        let (y0, dy, _) = c.reference(130.0);
        let (y1, _, _) = c.reference(130.0 + 1e-6);
        assert!(((y1 - y0) / 1e-6 - dy).abs() < 1e-5);
        // A car centred in lane 1 touches nothing; one 0.3 m off does.
        assert_eq!(c.cones_hit(107.0, 0.0, 0.0, 4.7, 1.725).count(), 0);
        assert!(c.cones_hit(107.0, 0.3, 0.0, 4.7, 1.725).count() > 0);
        // Tangent cones give the lane's whole width: (2.1475 − 1.725) / 2 = 0.21 m a side.
        let t = Course::build(
            &CourseSpec::Iso3888_1 { start_x: 100.0, offset: 3.5, lead: 2.0, tangent_cones: true },
            1.725,
        );
        assert_eq!(t.lanes, c.lanes);
        assert_eq!(t.cones_hit(107.0, 0.2, 0.0, 4.7, 1.725).count(), 0);
        assert!(t.cones_hit(107.0, 0.22, 0.0, 4.7, 1.725).count() > 0);
    }

    #[test]
    fn iso_3888_2_geometry() {
        let w = 1.725;
        let spec = CourseSpec::Iso3888_2 { start_x: 50.0, turn_in: TURN_IN_2, arrive: ARRIVE_2 };
        let c = Course::build(&spec, w);
        assert_eq!(c.name, "iso3888-2");
        let l = &c.lanes;
        // Lengths and gaps: 12, 13.5, 11, 12.5, 12 m; 61 m in all.
        assert_eq!((l[0].x_from, l[0].x_to, l[1].x_from, l[1].x_to), (50.0, 62.0, 75.5, 86.5));
        assert_eq!((l[2].x_from, l[2].x_to), (99.0, 111.0));
        assert_eq!((c.entry_x(), c.exit_x()), (Some(50.0), Some(111.0)));
        // Widths.
        assert!((l[0].width - (1.1 * w + 0.25)).abs() < 1e-12);
        assert!((l[1].width - (w + 1.0)).abs() < 1e-12);
        assert_eq!(l[2].width, 3.0);
        // Lane 2's right edge 1 m left of lane 1's left edge; lane 3's right edge on lane 1's.
        let right = |l: &Lane| l.y_center - 0.5 * l.width;
        let left = |l: &Lane| l.y_center + 0.5 * l.width;
        assert!((right(&l[1]) - left(&l[0]) - 1.0).abs() < 1e-12);
        assert!((right(&l[2]) - right(&l[0])).abs() < 1e-12);
        assert!((l[1].y_center - (0.5 * (1.1 * w + 0.25) + 1.0 + 0.5 * (w + 1.0))).abs() < 1e-12);
        // Cones no more than 2.5 m apart on every edge, both ends included, the lane's edges
        // tangent to their bases.
        assert_eq!(c.cones.iter().filter(|p| p.0 == 50.0 || p.0 == 62.0).count(), 4);
        for (x, y) in [(50.0, left(&l[0])), (62.0, right(&l[0])), (75.5, right(&l[1]))] {
            let d = |p: &&(f64, f64)| p.0 == x && ((p.1 - y).abs() - CONE_RADIUS).abs() < 1e-12;
            assert_eq!(c.cones.iter().filter(d).count(), 1, "{x} {y}");
        }
        for l in &c.lanes {
            let beside = c.cones.iter().filter(|p| p.0 >= l.x_from && p.0 <= l.x_to);
            assert!(beside
                .clone()
                .all(|p| ((p.1 - l.y_center).abs() - 0.5 * l.width - CONE_RADIUS).abs() < 1e-12));
            assert_eq!(beside.count(), 2 * ((l.x_to - l.x_from) / CONE_SPACING).ceil() as usize + 2);
        }
        // A car centred in lane 1 has (1.1 w + 0.25 − w) / 2 = 0.21 m a side.
        assert_eq!(c.cones_hit(55.0, 0.0, 0.0, 4.7, w).count(), 0);
        assert_eq!(c.cones_hit(55.0, 0.2, 0.0, 4.7, w).count(), 0);
        assert!(c.cones_hit(55.0, 0.22, 0.0, 4.7, w).count() > 0);
        // The reference line: set up right of the centre in lane 1, then the lane centres.
        assert_eq!(c.reference(55.0).0, -SET_UP_2);
        assert_eq!(c.reference(62.0 + TURN_IN_2 - 0.1).0, -SET_UP_2);
        assert!((c.reference(81.0).0 - l[1].y_center).abs() < 1e-12);
        assert!((c.reference(105.0).0 - l[2].y_center).abs() < 1e-12);
        // Lane 3 is 1.3 w + 0.25 m wide when that is more than 3 m.
        let wide = Course::build(&spec, 2.5);
        assert!((wide.lanes[2].width - 3.5).abs() < 1e-12);
    }
}
