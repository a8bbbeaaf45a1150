//! Route planning on the street grid: the random walk and the KITTI-like test drive of the ego, and the walks of
//! the agents (lane-offset paths with filleted corners, and the arc lengths of the crossings they pass).

use crate::SimError;
use crate::path::{Path, Seg, line_and_fillet};
use crate::rng::Rng;
use crate::world::Grid;

/// How the ego's route through a street grid is planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Route {
    /// A random walk over the grid (turns at the style's 45 % of crossings, or the variation's), entering the
    /// first crossing at cruise speed; the route of every sequence before the KITTI-like one, and the default.
    #[default]
    RandomWalk,
    /// A test drive shaped like a KITTI odometry sequence: it starts from rest, turns at 75 % of the crossings
    /// on the way out (left and right, never revisiting a crossing), stops at least once for 4–8 s (and at the
    /// style's share of the other crossings for 2–8 s), comes back to its start by the shortest way (turning
    /// wherever that is as short, a staircase) and drives straight through it (a loop closure would be possible
    /// there), then goes on turning at 60 % of the crossings. Corners of 11–15 m (left) and 7.5–10 m (right),
    /// top speed 14 m/s (1.4 m per scan at 10 Hz). Urban and suburban styles only.
    KittiLike,
}

impl Route {
    /// Lower-case name, as `lodo simulate --route` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Route::RandomWalk => "random-walk",
            Route::KittiLike => "kitti-like",
        }
    }

    /// Parse `random-walk` or `kitti-like`.
    pub fn parse(text: &str) -> Result<Self, SimError> {
        match text {
            "random-walk" => Ok(Route::RandomWalk),
            "kitti-like" => Ok(Route::KittiLike),
            other => Err(SimError::BadConfig(format!(
                "unknown route `{other}` (expected random-walk or kitti-like)"
            ))),
        }
    }
}

/// Directions on the grid: 0 = +x, 1 = +y, 2 = -x, 3 = -y.
pub(crate) const DIRS: [[i64; 2]; 4] = [[1, 0], [0, 1], [-1, 0], [0, -1]];

/// Radii of the arcs a grid walk turns on (drawn per turn, uniform), metres.
pub(crate) struct Fillets {
    pub(crate) left_m: (f64, f64),
    pub(crate) right_m: (f64, f64),
}

/// The random walk's corners (and the agents'): 9–12 m turning left, 5.5–7.5 m turning right.
pub(crate) const CITY_FILLETS: Fillets = Fillets { left_m: (9.0, 12.0), right_m: (5.5, 7.5) };

/// The KITTI-like route's wider corners, 11–15 m left and 7.5–10 m right: with the curve speed limit
/// (√(lateral acceleration · r)) the car turns at most ≈ 32°/s, as KITTI's cars do at urban crossings.
pub(crate) const KITTI_FILLETS: Fillets = Fillets { left_m: (11.0, 15.0), right_m: (7.5, 10.0) };

/// What a route planner sees at the next node of a grid walk.
pub(crate) struct NodeChoice<'a> {
    /// The heading arriving there.
    dir: usize,
    /// Directions that stay inside the grid, in the order straight, left, right (never a U-turn).
    allowed: &'a [usize],
}

/// The random walk's choice at a node: straight with probability `1 − turn_prob`, left or right with
/// `turn_prob / 2` each, among the allowed directions (left when none is allowed).
pub(crate) fn random_turn(rng: &mut Rng, c: &NodeChoice<'_>, turn_prob: f64) -> usize {
    let dir = c.dir;
    let mut options: Vec<(usize, f64)> =
        vec![(dir, 1.0 - turn_prob), ((dir + 1) % 4, turn_prob / 2.0), ((dir + 3) % 4, turn_prob / 2.0)];
    options.retain(|(d, _)| c.allowed.contains(d));
    if options.is_empty() {
        options.push(((dir + 1) % 4, 1.0));
    }
    let total: f64 = options.iter().map(|o| o.1).sum();
    let mut u = rng.f64() * total;
    let mut next = options[0].0;
    for (d, w) in &options {
        if u < *w {
            next = *d;
            break;
        }
        u -= w;
    }
    next
}

/// A walk on the grid from node (i, j) heading `dir`, as a lane-offset path of at least `length_m`; `choose`
/// picks the direction at every node among those that stay inside the grid and that `keep` allows entering.
/// `offset_of(road_lanes, half_width)` gives the lateral offset to the right of the centre line. Returns the path
/// and the arc lengths of the intersections it crosses.
#[allow(clippy::too_many_arguments)]
pub(crate) fn grid_walk(
    grid: &Grid,
    start: (usize, usize),
    mut dir: usize,
    length_m: f64,
    rng: &mut Rng,
    offset_of: &dyn Fn(i64, f64) -> f64,
    keep: &dyn Fn(usize, usize) -> bool,
    choose: &mut dyn FnMut(&mut Rng, &NodeChoice<'_>) -> usize,
    fillets: &Fillets,
) -> (Path, Vec<f64>) {
    let n = grid.xs.len() as i64;
    let (mut i, mut j) = (start.0 as i64, start.1 as i64);
    let lane_point = |i: i64, j: i64, dir: usize| -> [f64; 2] {
        // point on the lane of a road segment leaving node (i, j) in `dir`
        let c = grid.node(i as usize, j as usize);
        let d = DIRS[dir];
        let right = [d[1] as f64, -(d[0] as f64)];
        let off = if d[0] != 0 {
            offset_of(grid.ly[j as usize], grid.hy[j as usize])
        } else {
            offset_of(grid.lx[i as usize], grid.hx[i as usize])
        };
        [c[0] + right[0] * off, c[1] + right[1] * off]
    };
    let mut path = Path::default();
    let mut crossings = Vec::new();
    let mut cur = lane_point(i, j, dir);
    let mut guard = 0;
    while path.length() < length_m && guard < 10_000 {
        guard += 1;
        let (ni, nj) = (i + DIRS[dir][0], j + DIRS[dir][1]);
        if ni < 1 || nj < 1 || ni >= n - 1 || nj >= n - 1 {
            // Turn around at the edge of the grid: pick any allowed side.
            dir = (dir + 1) % 4;
            continue;
        }
        // Choose the direction at the next node.
        let allowed: Vec<usize> = [dir, (dir + 1) % 4, (dir + 3) % 4]
            .into_iter()
            .filter(|d| {
                let (ti, tj) = (ni + DIRS[*d][0], nj + DIRS[*d][1]);
                ti >= 1 && tj >= 1 && ti < n - 1 && tj < n - 1 && keep(ti as usize, tj as usize)
            })
            .collect();
        let next = choose(rng, &NodeChoice { dir, allowed: &allowed });
        let d_in = [DIRS[dir][0] as f64, DIRS[dir][1] as f64];
        let d_out = [DIRS[next][0] as f64, DIRS[next][1] as f64];
        // The corner: intersection of the incoming and outgoing lane lines.
        let in_pt = lane_point(ni, nj, dir);
        let out_pt = lane_point(ni, nj, next);
        let corner = if next == dir {
            in_pt
        } else if d_in[0] != 0.0 {
            [out_pt[0], in_pt[1]]
        } else {
            [in_pt[0], out_pt[1]]
        };
        let node = grid.node(ni as usize, nj as usize);
        let hw_cross = if d_in[0] != 0.0 { grid.hx[ni as usize] } else { grid.hy[nj as usize] };
        let dist_to_node = ((corner[0] - cur[0]) * d_in[0] + (corner[1] - cur[1]) * d_in[1]).abs();
        let before = path.length()
            + (dist_to_node - hw_cross - (corner[0] - node[0]).abs().max((corner[1] - node[1]).abs()) * 0.0)
                .max(0.0);
        crossings.push(before);
        if next == dir {
            path.push(Seg::Line { a: cur, b: corner });
            cur = corner;
        } else {
            let left = d_in[0] * d_out[1] - d_in[1] * d_out[0] > 0.0;
            let r = if left {
                rng.range(fillets.left_m.0, fillets.left_m.1)
            } else {
                rng.range(fillets.right_m.0, fillets.right_m.1)
            };
            cur = line_and_fillet(&mut path, cur, corner, d_in, d_out, r);
        }
        i = ni;
        j = nj;
        dir = next;
    }
    (path, crossings)
}

/// The loop of [`Route::KittiLike`], as one direction per block from the start node (heading +x first): a
/// rectangle of `w` × `h` blocks driven anticlockwise from its corner at the start, with an outward detour of one
/// block (a notch: out, along, back in; two left and two right turns) on `n` of its four sides (n ≥ 2, more on
/// bigger loops), `w + h + n = half_blocks`; mirrored across x half of the time (a clockwise loop). Outward
/// notches on different sides never touch, so the loop never enters a node twice before it is back at the
/// start (checked; the plain rectangle otherwise).
pub(crate) fn kitti_loop(rng: &mut Rng, half_blocks: i64) -> Vec<usize> {
    let half_blocks = half_blocks.max(6);
    let notches = (half_blocks / 3).clamp(2, 4);
    let sides_len = half_blocks - notches;
    let w = rng.int(2, sides_len - 2);
    let h = sides_len - w;
    let mirror = rng.chance(0.5);
    // Which sides get a notch: `notches` of the four, drawn without replacement.
    let mut sides = vec![0usize, 1, 2, 3];
    let mut chosen = Vec::new();
    for _ in 0..notches {
        let k = rng.int(0, sides.len() as i64 - 1) as usize;
        chosen.push(sides.remove(k));
    }
    let mut moves = Vec::new();
    for (side, (d, len)) in [(0usize, w), (1, h), (2, w), (3, h)].into_iter().enumerate() {
        if chosen.contains(&side) {
            // The first side may not begin with its notch: the drive leaves the start heading +x.
            let at = rng.int(if side == 0 { 1 } else { 0 }, len - 1);
            let out = (d + 3) % 4; // outward of an anticlockwise loop = to the right
            moves.extend(std::iter::repeat_n(d, at as usize));
            moves.extend([out, d, (out + 2) % 4]);
            moves.extend(std::iter::repeat_n(d, (len - at - 1) as usize));
        } else {
            moves.extend(std::iter::repeat_n(d, len as usize));
        }
    }
    let flip = |d: usize| if mirror && d % 2 == 1 { (d + 2) % 4 } else { d };
    let moves: Vec<usize> = moves.into_iter().map(flip).collect();
    let simple = {
        let mut at = (0i64, 0i64);
        let mut seen = vec![at];
        moves.iter().enumerate().all(|(k, d)| {
            at = (at.0 + DIRS[*d][0], at.1 + DIRS[*d][1]);
            let ok = if k + 1 == moves.len() { at == (0, 0) } else { !seen.contains(&at) };
            seen.push(at);
            ok
        })
    };
    if simple {
        moves
    } else {
        [(0usize, w), (1, h), (2, w), (3, h)]
            .into_iter()
            .flat_map(|(d, n)| std::iter::repeat_n(flip(d), n as usize))
            .collect()
    }
}

/// The route planner of [`Route::KittiLike`]: around the loop of [`kitti_loop`], straight through the start node
/// when it is back there, then on as a random walk that turns at 60 % of the crossings.
pub(crate) struct KittiLikePlanner {
    pub(crate) moves: Vec<usize>,
    /// Blocks driven so far.
    pub(crate) done: usize,
}

impl KittiLikePlanner {
    pub(crate) fn choose(&mut self, rng: &mut Rng, c: &NodeChoice<'_>) -> usize {
        self.done += 1;
        match self.moves.get(self.done) {
            Some(d) if c.allowed.contains(d) => *d,
            // Back at the start (or, impossibly, blocked): keep going straight when allowed, then wander.
            _ if self.done == self.moves.len() && c.allowed.contains(&c.dir) => c.dir,
            _ => random_turn(rng, c, 0.6),
        }
    }
}
