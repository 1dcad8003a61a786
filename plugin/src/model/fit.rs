//! One refit (Algorithm 2 on one aggregate), and the registration of an
//! observation to its stairway's lattice before it joins the aggregate.

use nalgebra::{Point3, Vector3};

use super::steps::{self, EdgeCluster};
use super::voxel::VoxelGrid;
use super::{outliers, ransac, BoxSize, ModelConfig, StairwayModel, StdErrors, StepEstimate, WidthSource};

/// Moves `points` (one observation, in the map frame) along `model`'s
/// direction of ascent so that its step edges sit on the model's lattice,
/// and returns the shift \[m\], or `None` (points unchanged) when the
/// observation does not pin it down.
///
/// Odometry drifts between observations, so each one lands in the map a few
/// centimetres off the last, and the aggregate becomes copies of every edge
/// smeared along the ascent, which shortens or lengthens the measured step
/// depth. Within one frame the edges are rigid, so one shift per frame
/// undoes the drift along the ascent: the median, over the edges the frame
/// sees, of each edge's front (as [`steps::edge_clusters`] measures it)
/// less the lattice's position of that edge. Only shifts under a third of a
/// step depth are applied: a shift near a whole step is ambiguous. Points
/// are assigned to an edge by height (within a quarter rise), so the
/// lattice's heights are taken as they are.
pub fn register_to_lattice(
    model: &StairwayModel,
    floor_z: f64,
    points: &mut [Point3<f64>],
    front_window_m: f64,
) -> Option<f64> {
    let (h, d) = (model.step_height_m, model.step_depth_m);
    // A model restored from a stored state is checked like any input: no
    // registration against one that no flight could have.
    const MAX_STEPS: u32 = 1000;
    let plausible = h.is_finite() && h > 0.0 && d.is_finite() && d > 0.0 && model.yaw_rad.is_finite();
    if model.estimate != StepEstimate::Lattice
        || !plausible
        || model.step_count > MAX_STEPS
        || !model.bottom_m.iter().all(|c| c.is_finite())
    {
        return None;
    }
    let ascent = Vector3::new(model.yaw_rad.cos(), model.yaw_rad.sin(), 0.0);
    let s_first = Vector3::from(model.bottom_m).dot(&ascent);
    let steps = model.step_count as usize;
    let mut offsets: Vec<Vec<f64>> = vec![Vec::new(); steps];
    for p in points.iter() {
        let k = ((p.z - floor_z) / h - 1.0).round();
        if k < 0.0 || k >= steps as f64 || (p.z - floor_z - (k + 1.0) * h).abs() > h / 4.0 {
            continue;
        }
        offsets[k as usize].push(p.coords.dot(&ascent) - (s_first + k * d));
    }
    const MIN_POINTS: usize = 10;
    let mut fronts: Vec<f64> =
        offsets.iter_mut().filter(|o| o.len() >= MIN_POINTS).map(|o| steps::front(o, front_window_m)).collect();
    if fronts.len() < 2 {
        return None;
    }
    let mid = fronts.len() / 2;
    let shift = *fronts.select_nth_unstable_by(mid, f64::total_cmp).1;
    if shift.abs() > d / 3.0 {
        return None;
    }
    for p in points.iter_mut() {
        *p -= ascent * shift;
    }
    Some(shift)
}

/// The floors a flight joins, as far as its observations know them: the
/// one at its foot, where the robot stood below it or saw the floor beyond
/// its lowest nosing, and the one at its head, where the robot stood above it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Floors {
    /// Height of the floor at the foot \[m\].
    pub foot: Option<f64>,
    /// Height of the floor at the head \[m\].
    pub head: Option<f64>,
}

impl From<f64> for Floors {
    /// The floor at the foot, as a robot below an ascending flight knows it.
    fn from(foot: f64) -> Self {
        Floors { foot: Some(foot), head: None }
    }
}

/// Algorithm 2 on one aggregate: the model, or `None` when it shows no flight
/// (no plane, or fewer than two edges).
///
/// With the foot's floor known, the edges are counted from it. With only the
/// head's, they are counted down from it, and the lowest edge seen is taken
/// for the first: the count is then a lower bound, and `seen.foot` says so.
pub fn fit_model(
    grid: &VoxelGrid,
    floors: impl Into<Floors>,
    config: &ModelConfig,
    seed: u64,
) -> Option<StairwayModel> {
    let floors = floors.into();
    let (normal, points) = edge_plane(grid, floors, config, seed)?;
    let up = Vector3::z();
    // The plane rises along -(its normal's horizontal part).
    let ascent = Vector3::new(-normal.x, -normal.y, 0.0).try_normalize(1e-6)?;
    let across = up.cross(&ascent);
    let local: Vec<[f64; 3]> = points.iter().map(|p| [p.coords.dot(&ascent), p.z, p.coords.dot(&across)]).collect();
    // Support: a fraction of a full-width edge, from the points' own extent across.
    let min_support = (config.edge_support_width_fraction * rough_width(&local) / config.voxel_m)
        .max(config.edge_support_aggregate_fraction * points.len() as f64)
        .max(5.0) as usize;
    // Every point stands at least the floor filter's height, so every cluster does too.
    let edges: Vec<EdgeCluster> =
        steps::edge_clusters(&local, config.cluster_cell_m, min_support, config.nosing_window_m);
    let differences = steps::adjacent_differences(&edges);
    let (fit, estimate) = step_lattice(&edges)?;
    let (h, d, se_h, se_d, low) = (fit.step_height_m, fit.step_depth_m, fit.se_height_m, fit.se_depth_m, fit.origin);
    let used = fit.indexed;
    let span = used.iter().map(|(n, _)| *n).max().unwrap_or(0);
    let at = |n: f64| (low.0 + n * d, low.1 + n * h);
    let Count { floor_z, first, step_count } = count_steps(floors, low.1, span, h);
    let width = aggregate_width(&used, config.voxel_m);
    // Pitch from the lattice: the angle of the nosing line, atan(h / d). The
    // RANSAC plane through the same edges agrees within its noise, but h and d
    // are measured on every edge's centre and are the better determined.
    let pitch = h.atan2(d);
    let se_p = ((d * se_h).powi(2) + (h * se_d).powi(2)).sqrt() / (h * h + d * d);
    let to_map = |s: f64, z: f64, t: f64| ascent * s + across * t + up * z;
    // The flight's first edge (lattice index -first from the lowest seen) and its last seen one.
    let (s_first, z_first) = at(-(first as f64));
    let (s_last, z_last) = at(span as f64);
    let bottom = to_map(s_first, floor_z, width.t_mid);
    let top = to_map(s_last, floor_z + step_count as f64 * h, width.t_mid);
    let centroid = to_map((s_first + s_last) / 2.0, (z_first + z_last) / 2.0, width.t_mid);
    let edges_m = used.iter().map(|(_, e)| [e.t_range.0, e.t_range.1].map(|t| to_map(e.s, e.z, t).into())).collect();
    Some(StairwayModel {
        id: 0,
        observations: 0,
        centroid_m: [centroid.x, centroid.y, centroid.z],
        size_m: BoxSize {
            height: step_count as f64 * h,
            width: width.width_m,
            depth: (step_count as f64 - 1.0).max(0.0) * d,
        },
        yaw_rad: ascent.y.atan2(ascent.x),
        pitch_deg: pitch.to_degrees(),
        step_height_m: h,
        step_depth_m: d,
        step_count,
        bottom_m: [bottom.x, bottom.y, bottom.z],
        top_m: [top.x, top.y, top.z],
        plane_normal: [normal.x, normal.y, normal.z],
        edges_m,
        estimate,
        seen: Default::default(),
        seen_from: Default::default(),
        differences_m: differences.map(|(h, d)| [h, d]),
        std_error: StdErrors {
            step_height_m: se_h,
            step_depth_m: se_d,
            width_m: width.se_m,
            pitch_deg: se_p.to_degrees(),
        },
        converged: false,
        width_source: WidthSource::Aggregate,
        voxels: grid.len(),
        inliers: points.len(),
    })
}

/// Where a fit's edges stand on the flight: the foot's floor height, the
/// lattice index of the lowest seen edge counted from it, and the steps.
struct Count {
    floor_z: f64,
    first: i64,
    step_count: u32,
}

/// Counts a flight's steps from the floors its observations know, the lowest
/// seen edge's height `low_z`, the lattice index `span` of the highest seen
/// edge above it, and the step height `h`.
fn count_steps(floors: Floors, low_z: f64, span: i64, h: f64) -> Count {
    let floor_z = match floors {
        Floors { foot: Some(foot), .. } => foot,
        // Counted down from the head, whose nosing is the head's floor edge: the
        // edges missing above the highest seen, the seen ones, and one rise below the lowest.
        Floors { foot: None, head: Some(head) } => {
            let missing = ((head - (low_z + span as f64 * h)) / h).round().max(0.0);
            head - (missing + span as f64 + 1.0) * h
        }
        Floors { foot: None, head: None } => low_z - h,
    };
    // Lattice index of the lowest edge counted from the floor: edge k stands at floor + (k + 1) h.
    let first = (((low_z - floor_z) / h).round() as i64 - 1).max(0);
    let seen_count = first + span + 1;
    // With both floors known, the head's floor stands a whole number of rises above the foot's.
    let between = match floors {
        Floors { foot: Some(foot), head: Some(head) } => Some(((head - foot) / h).round() as i64),
        _ => None,
    };
    let step_count = between.filter(|&n| n >= seen_count && n < 1000).unwrap_or(seen_count) as u32;
    Count { floor_z, first, step_count }
}

/// The aggregate's edge points on the edge plane: outliers removed, the
/// points near the floor dropped, then a RANSAC plane and its inliers, the
/// normal pointing up.
fn edge_plane(
    grid: &VoxelGrid,
    floors: Floors,
    config: &ModelConfig,
    seed: u64,
) -> Option<(Vector3<f64>, Vec<Point3<f64>>)> {
    let cells = grid.centroids();
    let indices: Vec<[i64; 3]> = cells.iter().map(|(i, _)| *i).collect();
    let keep = outliers::keep_inliers(&indices, config.outlier_neighbours, config.outlier_std_ratio);
    // Step edges stand a riser or more above the foot's floor: a line on the floor
    // (the foot of the first riser, a wall's foot along the same line) is
    // none, and left in it would pull the plane down to the floor. None
    // stands above the head's floor, whose own edge is the top nosing.
    let low = floors.foot.map_or(f64::NEG_INFINITY, |z| z + config.min_edge_height_m);
    let high = floors.head.map_or(f64::INFINITY, |z| z + config.min_edge_height_m);
    let points: Vec<Point3<f64>> = cells
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| k)
        .map(|((_, p), _)| *p)
        .filter(|p| (low..=high).contains(&p.z))
        .collect();
    let (plane, inliers) = ransac::fit_plane(&points, config.ransac_threshold_m, config.ransac_iterations, seed)?;
    let points: Vec<Point3<f64>> = points.iter().zip(&inliers).filter(|(_, &k)| k).map(|(p, _)| *p).collect();
    let normal = if plane.normal.z < 0.0 { -plane.normal } else { plane.normal };
    Some((normal, points))
}

/// Points a rough width is measured on, at most: the 2nd and 98th
/// percentiles of 8,192 points are within a few millimetres of all's, and
/// this width only sets the edges' support.
const ROUGH_WIDTH_SAMPLE: usize = 8192;

/// The points' extent across the flight (their 2nd to 98th percentile), from
/// at most [`ROUGH_WIDTH_SAMPLE`] of them taken at an even stride.
fn rough_width(local: &[[f64; 3]]) -> f64 {
    let stride = local.len().div_ceil(ROUGH_WIDTH_SAMPLE).max(1);
    let mut t: Vec<f64> = local.iter().step_by(stride).map(|p| p[2]).collect();
    if t.is_empty() {
        return 0.0;
    }
    let n = t.len() - 1;
    let (low, high) = steps::order_statistics(&mut t, n * 2 / 100, n * 98 / 100);
    high - low
}

/// The step height and depth: the lattice fit of every edge, or with two
/// edges only the paper's difference, as a two-point lattice without error
/// estimates.
fn step_lattice(edges: &[EdgeCluster]) -> Option<(steps::Lattice, StepEstimate)> {
    if let Some(l) = steps::fit_lattice(edges) {
        return Some((l, StepEstimate::Lattice));
    }
    let distinct = steps::one_per_height(edges);
    let (h, d) = steps::adjacent_differences(&distinct).filter(|(h, _)| *h >= steps::MIN_RISE_M)?;
    let lattice = steps::Lattice {
        step_height_m: h,
        step_depth_m: d,
        se_height_m: f64::INFINITY,
        se_depth_m: f64::INFINITY,
        origin: (distinct[0].s, distinct[0].z),
        indexed: distinct.iter().enumerate().map(|(i, e)| (i as i64, e.clone())).collect(),
    };
    Some((lattice, StepEstimate::Differences))
}

/// The share of an edge that the 2nd to 98th percentile of points spread
/// evenly along it cover: an edge's extent over this is its length.
const PERCENTILE_SPAN: f64 = 0.96;

/// The aggregate's own width, before any observation's edge lengths.
struct AggregateWidth {
    /// The median of the widest three edges' lengths \[m\].
    width_m: f64,
    /// Its standard error, from their spread \[m\].
    se_m: f64,
    /// The widest edge's middle across the flight \[m\].
    t_mid: f64,
}

/// The width from the widest edges' robust extents, its error from the
/// spread of the widest three. The highest edge is left out when others
/// remain: it may be the nosing of the landing, often wider than the flight.
fn aggregate_width(used: &[(i64, EdgeCluster)], voxel_m: f64) -> AggregateWidth {
    let flight_edges = if used.len() > 2 { &used[..used.len() - 1] } else { used };
    let length = |e: &EdgeCluster| e.t_range.1 - e.t_range.0;
    let mut widths: Vec<f64> = flight_edges.iter().map(|(_, e)| length(e) / PERCENTILE_SPAN).collect();
    widths.sort_by(|a, b| b.total_cmp(a));
    let top3 = &widths[..widths.len().min(3)];
    // The median of the widest three: the widest alone is biased up by its noise.
    let width_m = top3.get(top3.len() / 2).copied().unwrap_or(0.0);
    let se_m = if top3.len() > 1 {
        let mean = top3.iter().sum::<f64>() / top3.len() as f64;
        (top3.iter().map(|w| (w - mean).powi(2)).sum::<f64>() / (top3.len() - 1) as f64).sqrt()
    } else {
        voxel_m
    };
    let widest = flight_edges.iter().max_by(|a, b| length(&a.1).total_cmp(&length(&b.1)));
    let t_mid = widest.map_or(0.0, |(_, e)| (e.t_range.0 + e.t_range.1) / 2.0);
    AggregateWidth { width_m, se_m, t_mid }
}
