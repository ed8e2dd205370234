//! A PNG picture of one episode, so a person can see what happened.
//!
//! [`render_png`] draws a top view (x–y) and a side view (x–z) of the tray scene in the robot
//! base frame — tray, slots, zones and the end-effector limit box — with the gripper path (closed
//! stretches in red), both block paths with start and end squares, and numbered event markers,
//! plus a legend and the episode's event list. Each view has an equal aspect ratio. Text uses an
//! embedded DejaVu Sans, so rendering needs no fonts installed on the machine.

use std::ops::Range;
use std::path::{Path, PathBuf};

use crate::font::{FONT, register_font};
use lfgp_sim::scene;
use lfgp_sim::trace::EpisodeTrace;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Picture size in pixels (width, height).
const SIZE_PX: (u32, u32) = (1400, 700);
/// Width of the left (top-view) panel in pixels; the side view and legend share the rest.
const TOP_PANEL_W_PX: u32 = 690;
/// Height of the side-view panel in pixels; the legend and event list fill the space below.
const SIDE_PANEL_H_PX: u32 = 340;
/// Space above the title in pixels.
const TITLE_TOP_PX: u32 = 8;
/// Margin around each chart, and sizes of its x (below) and y (left) label areas, in pixels.
const CHART_MARGIN_PX: u32 = 12;
const X_LABEL_PX: u32 = 42;
const Y_LABEL_PX: u32 = 66;

/// Tray outer square side (m) and centre (x, y) in the base frame (m).
const TRAY_OUTER: f64 = 2.0 * scene::TRAY_OUTER_HALF;
const TRAY_CENTRE: (f64, f64) = (scene::TRAY_CENTRE[0], scene::TRAY_CENTRE[1]);
/// Tray flat floor: square side (m) and height (m); sloped walls (1:2) rise to the rim at `TRAY_RIM_Z` (m).
const TRAY_FLOOR: f64 = 2.0 * scene::TRAY_FLOOR_HALF;
const TRAY_FLOOR_Z: f64 = scene::TRAY_FLOOR_Z;
const TRAY_RIM_Z: f64 = scene::TRAY_RIM_Z;
/// Slots: square side (m), floor height (m), and centres (x, y) of blue's and green's slot (m).
const SLOT_SIZE: f64 = scene::SLOT_SIDE;
const SLOT_FLOOR_Z: f64 = scene::TRAY_FLOOR_Z - scene::SLOT_DEPTH;
const SLOT_CENTRES: [(f64, f64); 2] =
    [(scene::SLOT_CENTRES[0][0], scene::SLOT_CENTRES[0][1]), (scene::SLOT_CENTRES[1][0], scene::SLOT_CENTRES[1][1])];
/// Zones (visual only): square side (m) and centres (x, y) of the blue and green zone (m).
const ZONE_SIZE: f64 = scene::ZONE_SIDE;
const ZONE_CENTRES: [(f64, f64); 2] =
    [(scene::ZONE_CENTRES[0][0], scene::ZONE_CENTRES[0][1]), (scene::ZONE_CENTRES[1][0], scene::ZONE_CENTRES[1][1])];
/// Height (m) of the band drawn on the floor to mark a zone in the side view, and zone fill opacity.
const ZONE_BAND_H: f64 = 0.005;
const ZONE_ALPHA: f64 = 0.16;
/// Block cube edge (m), and fill opacity of a block's end square.
const BLOCK_SIZE: f64 = scene::BLOCK_SIZE;
const BLOCK_END_ALPHA: f64 = 0.55;
/// End-effector limit box in the base frame (m).
const EE_X: Range<f64> = scene::EE_LIMITS[0][0]..scene::EE_LIMITS[0][1];
const EE_Y: Range<f64> = scene::EE_LIMITS[1][0]..scene::EE_LIMITS[1][1];
const EE_Z: Range<f64> = scene::EE_LIMITS[2][0]..scene::EE_LIMITS[2][1];
/// Minimum extent of each view (m): the whole tray plus some air; widened to fit the trace.
const VIEW_X: Range<f64> = -0.265..0.265;
const VIEW_Y: Range<f64> = 0.235..0.765;
const VIEW_Z: Range<f64> = 0.10..0.30;
/// Padding (m) kept around trace points when a view is widened to fit them.
const VIEW_PAD: f64 = 0.01;
/// Events whose markers would land closer than this (pixels) share one marker.
const EVENT_MERGE_PX: i32 = 12;

const TRAY_WALL: RGBColor = RGBColor(231, 221, 199);
const TRAY_FLOOR_FILL: RGBColor = RGBColor(245, 240, 228);
const TRAY_EDGE: RGBColor = RGBColor(150, 118, 76);
const SLOT_FILL: RGBColor = RGBColor(214, 202, 178);
const LIMIT: RGBColor = RGBColor(105, 105, 105);
const BLUE_BLOCK: RGBColor = RGBColor(25, 85, 215);
const GREEN_BLOCK: RGBColor = RGBColor(20, 140, 55);
const GRIPPER_OPEN: RGBColor = RGBColor(35, 35, 35);
const GRIPPER_CLOSED: RGBColor = RGBColor(220, 30, 30);
const EVENT: RGBColor = RGBColor(150, 40, 170);

/// Why an episode picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The trace has no gripper or block positions at all.
    #[error("episode trace is empty: no gripper or block positions to draw")]
    EmptyTrace,
    /// The embedded font could not be parsed (a build problem, not a run-time one).
    #[error("the embedded font assets/DejaVuSans.ttf could not be loaded")]
    Font,
    /// Drawing or writing the PNG failed.
    #[error("could not render episode picture to {}: {message}", path.display())]
    Draw {
        /// Where the PNG was to be written.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Writes a PNG (1400 × 700 px) with a top view (x–y) and a side view (x–z) of the gripper and
/// block paths, the tray, the two zones and slots, and the EE limit box; a legend; the title;
/// event markers.
pub fn render_png(trace: &EpisodeTrace, path: &Path) -> Result<(), RenderError> {
    if trace.ee.is_empty() && trace.blue.is_empty() && trace.green.is_empty() {
        return Err(RenderError::EmptyTrace);
    }
    register_font().map_err(|_| RenderError::Font)?;
    let root = BitMapBackend::new(path, SIZE_PX).into_drawing_area();
    draw(&root, trace).and_then(|()| root.present()).map_err(|e| RenderError::Draw { path: path.to_path_buf(), message: e.to_string() })
}

type DrawResult<DB, T = ()> = Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;
type Area<DB> = DrawingArea<DB, Shift>;
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Which projection of the base frame a chart shows: `Top` looks down (x right, y up), `Side` looks along +y
/// (x right, z up).
#[derive(Clone, Copy, PartialEq)]
enum View {
    Top,
    Side,
}

impl View {
    /// The point's (horizontal, vertical) chart coordinates in metres.
    fn project(self, p: [f32; 3]) -> (f64, f64) {
        let v = if self == View::Top { p[1] } else { p[2] };
        (f64::from(p[0]), f64::from(v))
    }
}

/// The whole picture: title, the two views, legend and event list.
fn draw<DB: DrawingBackend>(root: &Area<DB>, trace: &EpisodeTrace) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let title = if trace.title.is_empty() { "episode" } else { &trace.title };
    let body = root.margin(TITLE_TOP_PX, 0, 0, 0).titled(title, (FONT, 26))?;
    let (left, right) = body.split_horizontally(TOP_PANEL_W_PX);
    let (side, info) = right.split_vertically(SIDE_PANEL_H_PX);
    draw_view(&left.titled("top view (x–y)", (FONT, 18))?, trace, View::Top)?;
    draw_view(&side.titled("side view (x–z), tray cut at y = 0.5", (FONT, 18))?, trace, View::Side)?;
    draw_info(&info, trace)
}

/// Widens `x` or `y` about its centre so both axes of a `w_px` × `h_px` plot share one scale.
fn equal_aspect(x: Range<f64>, y: Range<f64>, (w_px, h_px): (u32, u32)) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(w_px.max(1)), f64::from(h_px.max(1)));
    let scale = ((x.end - x.start) / w).max((y.end - y.start) / h); // metres per pixel
    let widen = |r: Range<f64>, px: f64| {
        let (mid, half) = ((r.start + r.end) / 2.0, scale * px / 2.0);
        mid - half..mid + half
    };
    (widen(x, w), widen(y, h))
}

/// Smallest range holding `base` and every finite value of `vals` with `pad` either side.
fn fit(base: Range<f64>, vals: impl Iterator<Item = f64>, pad: f64) -> Range<f64> {
    vals.filter(|v| v.is_finite()).fold(base, |r, v| r.start.min(v - pad)..r.end.max(v + pad))
}

/// Pixel size of the plotting area `build_chart` leaves inside an area of `(w, h)` pixels.
fn plot_size((w, h): (u32, u32)) -> (u32, u32) {
    let margins = 2 * CHART_MARGIN_PX;
    (w.saturating_sub(margins + Y_LABEL_PX), h.saturating_sub(margins + X_LABEL_PX))
}

/// A chart over `x` × `y` (m) with the layout `plot_size` assumes.
fn build_chart<DB: DrawingBackend>(area: &Area<DB>, x: Range<f64>, y: Range<f64>) -> DrawResult<DB, Chart<'_, DB>> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(CHART_MARGIN_PX).x_label_area_size(X_LABEL_PX).y_label_area_size(Y_LABEL_PX);
    builder.build_cartesian_2d(x, y)
}

/// One view: axes, scene, then block and gripper paths on top. It spans the scene and every trace point.
fn draw_view<DB: DrawingBackend>(area: &Area<DB>, trace: &EpisodeTrace, view: View) -> DrawResult<DB> {
    let pts = || trace.ee.iter().chain(&trace.blue).chain(&trace.green).map(|&p| view.project(p));
    let pad = VIEW_PAD + BLOCK_SIZE / 2.0;
    let base_v = if view == View::Top { VIEW_Y } else { VIEW_Z };
    let (x, v) = (fit(VIEW_X, pts().map(|p| p.0), pad), fit(base_v, pts().map(|p| p.1), pad));
    let (x, v) = equal_aspect(x, v, plot_size(area.dim_in_pixel()));
    let mut chart = build_chart(area, x, v.clone())?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc(if view == View::Top { "y [m]" } else { "z [m]" })
        .x_labels(12)
        .y_labels(if view == View::Top { 12 } else { 6 })
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .bold_line_style(RGBColor(228, 228, 228))
        .light_line_style(RGBColor(244, 244, 244))
        .max_light_lines(1)
        .draw()?;
    if view == View::Top {
        draw_tray_top(&mut chart)?
    } else {
        draw_tray_side(&mut chart, v.start)?
    }
    let (x, y) = (EE_X, if view == View::Top { EE_Y } else { EE_Z });
    let corners = [(x.start, y.start), (x.end, y.start), (x.end, y.end), (x.start, y.end), (x.start, y.start)];
    chart.draw_series(DashedLineSeries::new(corners, 7, 5, LIMIT.stroke_width(1)))?;
    // The block that ends higher is drawn last: seen from above, a stacked block covers its base.
    let mut blocks = [(&trace.blue, BLUE_BLOCK), (&trace.green, GREEN_BLOCK)];
    let end_z = |b: &[[f32; 3]]| ends(b).1.map_or(f32::NEG_INFINITY, |p| p[2]);
    blocks.sort_by(|a, b| end_z(a.0).total_cmp(&end_z(b.0)));
    for (pts, colour) in blocks {
        draw_block(&mut chart, pts, view, colour)?;
    }
    draw_gripper(&mut chart, trace, view)
}

fn square(c: (f64, f64), side: f64) -> [(f64, f64); 2] {
    let h = side / 2.0;
    [(c.0 - h, c.1 - h), (c.0 + h, c.1 + h)]
}

fn draw_tray_top<DB: DrawingBackend>(chart: &mut Chart<DB>) -> DrawResult<DB> {
    let (outer, floor) = (square(TRAY_CENTRE, TRAY_OUTER), square(TRAY_CENTRE, TRAY_FLOOR));
    chart.draw_series([Rectangle::new(outer, TRAY_WALL.filled()), Rectangle::new(floor, TRAY_FLOOR_FILL.filled())])?;
    // Slope edges from the floor corners to the rim corners.
    let corner = |r: [(f64, f64); 2], i: usize| (r[i & 1].0, r[i >> 1].1);
    chart.draw_series((0..4).map(|i| PathElement::new([corner(floor, i), corner(outer, i)], TRAY_EDGE)))?;
    // The floor edge is left unoutlined: the dashed EE limit box drawn later lies exactly on it.
    chart.draw_series([Rectangle::new(outer, TRAY_EDGE.stroke_width(1))])?;
    let zones = ZONE_CENTRES.map(|c| square(c, ZONE_SIZE)).into_iter().zip([BLUE_BLOCK, GREEN_BLOCK]);
    let zones = zones.map(|(r, c)| (r, c.mix(ZONE_ALPHA).filled(), c.mix(0.5).stroke_width(1)));
    let slots = SLOT_CENTRES.map(|c| (square(c, SLOT_SIZE), SLOT_FILL.filled(), TRAY_EDGE.stroke_width(1)));
    for (r, fill, edge) in zones.chain(slots) {
        chart.draw_series([Rectangle::new(r, fill), Rectangle::new(r, edge)])?;
    }
    Ok(())
}

/// The tray's cross-section through the slot centres (y ≈ 0.5), down to `z_min`.
fn draw_tray_side<DB: DrawingBackend>(chart: &mut Chart<DB>, z_min: f64) -> DrawResult<DB> {
    let (outer, floor, cx) = (TRAY_OUTER / 2.0, TRAY_FLOOR / 2.0, TRAY_CENTRE.0);
    let mut profile = vec![(cx - outer, TRAY_RIM_Z), (cx - floor, TRAY_FLOOR_Z)];
    let mut slots = SLOT_CENTRES.map(|c| c.0);
    slots.sort_by(f64::total_cmp);
    for sx in slots {
        let (a, b) = (sx - SLOT_SIZE / 2.0, sx + SLOT_SIZE / 2.0);
        profile.extend([(a, TRAY_FLOOR_Z), (a, SLOT_FLOOR_Z), (b, SLOT_FLOOR_Z), (b, TRAY_FLOOR_Z)]);
    }
    profile.extend([(cx + floor, TRAY_FLOOR_Z), (cx + outer, TRAY_RIM_Z)]);
    let mut solid = profile.clone();
    solid.extend([(cx + outer, z_min), (cx - outer, z_min)]);
    chart.draw_series([Polygon::new(solid, TRAY_WALL.filled())])?;
    chart.draw_series([PathElement::new(profile, TRAY_EDGE.stroke_width(2))])?;
    for (zone, colour) in ZONE_CENTRES.into_iter().zip([BLUE_BLOCK, GREEN_BLOCK]) {
        let x = zone.0 - ZONE_SIZE / 2.0..zone.0 + ZONE_SIZE / 2.0;
        let band = [(x.start, TRAY_FLOOR_Z), (x.end, TRAY_FLOOR_Z + ZONE_BAND_H)];
        chart.draw_series([Rectangle::new(band, colour.mix(2.0 * ZONE_ALPHA).filled())])?;
    }
    Ok(())
}

/// Polylines of consecutive finite points; all segments `i → i+1` of one polyline share `class(i)`.
fn polylines<K: PartialEq>(pts: &[[f32; 3]], view: View, class: impl Fn(usize) -> K) -> Vec<(K, Vec<(f64, f64)>)> {
    let mut out: Vec<(K, Vec<(f64, f64)>)> = Vec::new();
    for (i, seg) in pts.windows(2).enumerate().filter(|(_, seg)| seg.iter().all(is_finite)) {
        let joined = i > 0 && is_finite(&pts[i - 1]); // segment i - 1 was drawn and ends where this one starts
        let (k, b) = (class(i), view.project(seg[1]));
        match out.last_mut() {
            Some((last, line)) if joined && *last == k => line.push(b),
            _ => out.push((k, vec![view.project(seg[0]), b])),
        }
    }
    out
}

fn is_finite(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// The first and last finite points of a path.
fn ends(pts: &[[f32; 3]]) -> (Option<[f32; 3]>, Option<[f32; 3]>) {
    (pts.iter().copied().find(is_finite), pts.iter().copied().rfind(is_finite))
}

/// A block's path, its start as a hollow square and its end as a filled one (axis-aligned: the trace has no yaw).
fn draw_block<DB: DrawingBackend>(chart: &mut Chart<DB>, pts: &[[f32; 3]], view: View, c: RGBColor) -> DrawResult<DB> {
    chart.draw_series(polylines(pts, view, |_| ()).into_iter().map(|(_, l)| PathElement::new(l, c.stroke_width(2))))?;
    let (start, end) = ends(pts);
    for (p, fill) in [(start, WHITE.mix(0.5)), (end, c.mix(BLOCK_END_ALPHA))] {
        let Some(p) = p else { continue };
        let r = square(view.project(p), BLOCK_SIZE);
        chart.draw_series([Rectangle::new(r, fill.filled()), Rectangle::new(r, c.stroke_width(2))])?;
    }
    Ok(())
}

/// The gripper path (segment `i → i+1` red and thick when `gripper_closed[i]`), its ends, and event markers.
fn draw_gripper<DB: DrawingBackend>(chart: &mut Chart<DB>, trace: &EpisodeTrace, view: View) -> DrawResult<DB> {
    let closed = |i: usize| trace.gripper_closed.get(i).copied().unwrap_or(false);
    for (is_closed, line) in polylines(&trace.ee, view, closed) {
        let style = if is_closed { GRIPPER_CLOSED.stroke_width(3) } else { GRIPPER_OPEN.stroke_width(1) };
        chart.draw_series([PathElement::new(line, style)])?;
    }
    let (start, end) = ends(&trace.ee);
    let rings = [(start, GRIPPER_OPEN.stroke_width(2)), (end, GRIPPER_OPEN.filled())];
    chart.draw_series(rings.into_iter().filter_map(|(p, style)| Some(Circle::new(view.project(p?), 5, style))))?;
    // Events closer than `EVENT_MERGE_PX` on screen share one marker labelled "3,4".
    let near = |a: (i32, i32), b: (i32, i32)| (a.0 - b.0).abs().max((a.1 - b.1).abs()) < EVENT_MERGE_PX;
    let mut marks: Vec<((f64, f64), String)> = Vec::new();
    for (n, (step, _)) in trace.events.iter().enumerate() {
        let Some(p) = trace.ee.get(*step).filter(|p| is_finite(p)).map(|&p| view.project(p)) else { continue };
        match marks.iter_mut().find(|(q, _)| near(chart.backend_coord(q), chart.backend_coord(&p))) {
            Some((_, label)) => label.push_str(&format!(",{}", n + 1)),
            None => marks.push((p, (n + 1).to_string())),
        }
    }
    let font = TextStyle::from((FONT, 14)).color(&EVENT);
    let marks = marks
        .into_iter()
        .map(|(p, label)| EmptyElement::at(p) + Circle::new((0, 0), 4, EVENT.filled()) + Text::new(label, (5, -16), font.clone()));
    chart.draw_series(marks)?;
    Ok(())
}

/// Legend (left column) and the episode summary and event list (right column).
fn draw_info<DB: DrawingBackend>(area: &Area<DB>, trace: &EpisodeTrace) -> DrawResult<DB> {
    // Row height, first row's centre, left edge and event-list column, in pixels.
    let (row_h, top, left, events_x) = (21, 18, 24, 340);
    let font = TextStyle::from((FONT, 15)).pos(Pos::new(HPos::Left, VPos::Center));
    let text = |s: &str, at: (i32, i32)| Text::new(s.to_owned(), at, font.clone());
    let y = |row: usize| top + row_h * row as i32;
    let swatch_x = left..left + 34;
    let line = |row: usize, style| PathElement::new([(swatch_x.start, y(row)), (swatch_x.end, y(row))], style);
    let rect = |row: usize, x: i32, style: ShapeStyle| Rectangle::new([(x, y(row) - 6), (x + 12, y(row) + 6)], style);
    area.draw(&line(0, GRIPPER_OPEN.stroke_width(1)))?;
    area.draw(&line(1, GRIPPER_CLOSED.stroke_width(3)))?;
    area.draw(&Circle::new((left + 6, y(2)), 5, GRIPPER_OPEN.stroke_width(2)))?;
    area.draw(&Circle::new((left + 26, y(2)), 5, GRIPPER_OPEN.filled()))?;
    for (row, colour) in [(3, BLUE_BLOCK), (4, GREEN_BLOCK)] {
        area.draw(&rect(row, left, colour.stroke_width(2)))?;
        area.draw(&rect(row, left + 22, colour.mix(BLOCK_END_ALPHA).filled()))?;
        area.draw(&rect(row, left + 22, colour.stroke_width(2)))?;
        area.draw(&rect(5, left + (row as i32 - 3) * 22, colour.mix(ZONE_ALPHA).filled()))?;
    }
    area.draw(&rect(6, left, SLOT_FILL.filled()))?;
    area.draw(&rect(6, left, TRAY_EDGE.stroke_width(1)))?;
    area.draw(&DashedPathElement::new([(swatch_x.start, y(7)), (swatch_x.end, y(7))], 7, 5, LIMIT.stroke_width(1)))?;
    area.draw(&Circle::new((left + 6, y(8)), 4, EVENT.filled()))?;
    let labels = [
        "gripper path, gripper open",
        "gripper path, gripper closed",
        "gripper start (ring) / end (dot)",
        "blue block path, start (hollow) / end (filled)",
        "green block path, start (hollow) / end (filled)",
        "blue zone / green zone (visual only)",
        "slot (0.041 m square, 0.010 m deep)",
        "EE limit box (x–y: same as tray floor)",
        "event (number as in the list)",
    ];
    for (row, label) in labels.iter().enumerate() {
        area.draw(&text(label, (swatch_x.end + 12, y(row))))?;
    }

    let x = events_x + left;
    let steps = trace.ee.len().max(trace.blue.len()).max(trace.green.len());
    let closed = trace.gripper_closed.iter().filter(|&&c| c).count();
    area.draw(&text(&format!("{steps} steps, gripper closed for {closed}"), (x, y(0))))?;
    area.draw(&text(if trace.events.is_empty() { "no events" } else { "events:" }, (x, y(1))))?;
    // Rows below the two header rows; when the list is too long, the last row says how many are left out.
    let rows = (area.dim_in_pixel().1 as i32 - top) / row_h - 2;
    let shown = if trace.events.len() as i32 > rows { (rows - 1).max(0) as usize } else { trace.events.len() };
    for (n, (step, label)) in trace.events.iter().enumerate().take(shown) {
        area.draw(&text(&format!("{}.  step {step}: {label}", n + 1), (x, y(n + 2))))?;
    }
    if shown < trace.events.len() {
        area.draw(&text(&format!("… and {} more", trace.events.len() - shown), (x, y(shown + 2))))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pick the blue block up, carry it over the green one and set it down: 120 steps.
    fn pick_and_place() -> EpisodeTrace {
        let mut t = EpisodeTrace { title: "test · pick and place".into(), ..Default::default() };
        let (green, mut blue) = ([-0.07_f32, 0.56, 0.145], [0.06_f32, 0.42, 0.145]);
        for i in 0..120 {
            let s = i as f32 / 40.0;
            let ee = match i {
                0..40 => [0.06, 0.42, 0.25 - 0.105 * s],
                40..80 => [0.06 - 0.13 * (s - 1.0), 0.42 + 0.14 * (s - 1.0), 0.145 + 0.04 * (s - 1.0)],
                _ => [-0.07, 0.56, 0.185 + 0.05 * (s - 2.0)],
            };
            let closed = (40..80).contains(&i);
            if closed {
                blue = ee;
            }
            t.ee.push(ee);
            t.blue.push(blue);
            t.green.push(green);
            t.gripper_closed.push(closed);
        }
        t.events = vec![(40, "grasp".into()), (80, "release".into())];
        t
    }

    fn temp_path(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("lfgp_render_{}_{name}", std::process::id()))
    }

    #[test]
    fn writes_a_png_of_the_expected_size() {
        let path = temp_path("episode.png");
        render_png(&pick_and_place(), &path).expect("render");
        let bytes = std::fs::read(&path).expect("read back");
        std::fs::remove_file(&path).ok();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
        assert_eq!((be(16), be(20)), SIZE_PX);
    }

    #[test]
    fn picture_is_not_blank() {
        register_font().expect("font");
        let mut rgb = vec![0_u8; (SIZE_PX.0 * SIZE_PX.1 * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, SIZE_PX).into_drawing_area();
            draw(&root, &pick_and_place()).expect("draw");
            root.present().expect("present");
        }
        let colours: std::collections::HashSet<&[u8]> = rgb.chunks_exact(3).collect();
        assert!(colours.len() > 20, "only {} colours", colours.len());
        for c in [GRIPPER_CLOSED, GRIPPER_OPEN, BLUE_BLOCK, GREEN_BLOCK, TRAY_EDGE, EVENT] {
            assert!(colours.contains(&[c.0, c.1, c.2][..]), "{c:?} missing");
        }
    }

    #[test]
    fn empty_trace_is_an_error() {
        let err = render_png(&EpisodeTrace::default(), &temp_path("empty.png")).unwrap_err();
        assert!(matches!(err, RenderError::EmptyTrace), "{err}");
    }

    #[test]
    fn unwritable_path_is_an_error_naming_it() {
        let path = temp_path("no_such_dir").join("episode.png");
        let err = render_png(&pick_and_place(), &path).unwrap_err();
        assert!(matches!(err, RenderError::Draw { .. }), "{err}");
        assert!(err.to_string().contains(&path.display().to_string()), "{err}");
    }

    #[test]
    fn odd_traces_still_render() {
        let mut t = pick_and_place();
        t.ee.push([f32::NAN; 3]);
        t.green.truncate(3);
        t.gripper_closed.clear();
        t.events.push((10_000, "past the end".into()));
        t.blue.push([0.6, -0.2, -0.1]); // far outside the tray: the views widen
        let path = temp_path("odd.png");
        render_png(&t, &path).expect("render");
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn plot_area_is_what_equal_aspect_assumes() {
        let mut rgb = vec![0_u8; 700 * 300 * 3];
        let area = BitMapBackend::with_buffer(&mut rgb, (700, 300)).into_drawing_area();
        let chart = build_chart(&area, 0.0..1.0, 0.0..1.0).expect("chart");
        assert_eq!(chart.plotting_area().dim_in_pixel(), plot_size((700, 300)));
    }

    #[test]
    fn equal_aspect_gives_one_scale() {
        let (x, y) = equal_aspect(-0.2..0.2, 0.1..0.3, (800, 200));
        assert!(((x.end - x.start) / 800.0 - (y.end - y.start) / 200.0).abs() < 1e-12);
        assert!(x.start <= -0.2 && x.end >= 0.2 && y.start <= 0.1 && y.end >= 0.3);
        assert!((y.start + y.end - 0.4).abs() < 1e-12, "stays centred");
    }

    #[test]
    fn polylines_split_by_class_and_at_non_finite_points() {
        let p = |x: f32| [x, 0.0, 0.0];
        let pts = [p(0.0), p(1.0), p(2.0), p(3.0), [f32::NAN; 3], p(5.0), p(6.0)];
        let lines = polylines(&pts, View::Top, |i| i >= 2);
        let xs: Vec<(bool, Vec<f64>)> = lines.into_iter().map(|(k, l)| (k, l.iter().map(|q| q.0).collect())).collect();
        assert_eq!(xs, vec![(false, vec![0.0, 1.0, 2.0]), (true, vec![2.0, 3.0]), (true, vec![5.0, 6.0])]);
    }
}
