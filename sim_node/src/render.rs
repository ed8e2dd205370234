//! A PNG picture of one episode, so a person can see what happened.
//!
//! [`render_png`] draws a top view (x–y) and a side view (x–z) of the tray scene in the robot
//! base frame — tray, slots, zones and the end-effector limit box — with the gripper path (closed
//! stretches in red), both block paths with start and end squares, and numbered event markers,
//! plus a legend and the episode's event list. Each view has an equal aspect ratio. Text uses an
//! embedded DejaVu Sans, so rendering needs no fonts installed on the machine.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Picture size in pixels (width, height).
const SIZE_PX: (u32, u32) = (1400, 700);
/// Width of the left (top-view) panel in pixels; the side view and legend share the rest.
const TOP_PANEL_W_PX: u32 = 690;
/// Height of the side-view panel in pixels; the legend and event list fill the space below.
const SIDE_PANEL_H_PX: u32 = 340;
/// Margin around each chart, and sizes of its x (below) and y (left) label areas, in pixels.
const CHART_MARGIN_PX: u32 = 12;
const X_LABEL_PX: u32 = 42;
const Y_LABEL_PX: u32 = 66;

/// Tray outer square side (m) and centre (x, y) in the base frame (m).
const TRAY_OUTER: f64 = 0.48;
const TRAY_CENTRE: (f64, f64) = (0.0, 0.5);
/// Tray flat floor: square side (m) and height (m); sloped walls (1:2) rise to the rim at `TRAY_RIM_Z` (m).
const TRAY_FLOOR: f64 = 0.30;
const TRAY_FLOOR_Z: f64 = 0.125;
const TRAY_RIM_Z: f64 = 0.17;
/// Slots: square side (m), floor height (m), and centres (x, y) of blue's and green's slot (m).
const SLOT_SIZE: f64 = 0.041;
const SLOT_FLOOR_Z: f64 = 0.115;
const SLOT_CENTRES: [(f64, f64); 2] = [(0.075, 0.4995), (-0.075, 0.4995)];
/// Zones (visual only): square side (m) and centres (x, y) of the blue and green zone (m).
const ZONE_SIZE: f64 = 0.08;
const ZONE_CENTRES: [(f64, f64); 2] = [(0.075, 0.5), (-0.075, 0.5)];
/// Height (m) of the band drawn on the floor to mark a zone in the side view.
const ZONE_BAND_H: f64 = 0.005;
/// Block cube edge (m).
const BLOCK_SIZE: f64 = 0.04;
/// End-effector limit box in the base frame (m).
const EE_X: Range<f64> = -0.15..0.15;
const EE_Y: Range<f64> = 0.35..0.65;
const EE_Z: Range<f64> = 0.145..0.28;
/// Minimum extent of each view (m): the whole tray plus some air; widened to fit the trace.
const VIEW_X: Range<f64> = -0.265..0.265;
const VIEW_Y: Range<f64> = 0.235..0.765;
const VIEW_Z: Range<f64> = 0.10..0.30;
/// Padding (m) kept around trace points when a view is widened to fit them.
const VIEW_PAD: f64 = 0.01;

const FONT: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/DejaVuSans.ttf"));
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

/// What happened in one episode, in the robot base frame (metres).
#[derive(Clone, Debug, Default)]
pub struct EpisodeTrace {
    /// Picture title, e.g. "seed 3 · stack · scripted expert".
    pub title: String,
    /// Tool (gripper) position per control step.
    pub ee: Vec<[f32; 3]>,
    /// Blue block centre per step.
    pub blue: Vec<[f32; 3]>,
    /// Green block centre per step.
    pub green: Vec<[f32; 3]>,
    /// Commanded gripper state per step (`true` = closed); missing steps count as open.
    pub gripper_closed: Vec<bool>,
    /// Labelled steps, e.g. `(143, "lift success")`, marked on the gripper path.
    pub events: Vec<(usize, String)>,
}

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
    register_font()?;
    let root = BitMapBackend::new(path, SIZE_PX).into_drawing_area();
    draw(&root, trace).and_then(|()| root.present()).map_err(|e| RenderError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Registers the embedded font with plotters once per process.
fn register_font() -> Result<(), RenderError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok { Ok(()) } else { Err(RenderError::Font) }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Which projection of the base frame a chart shows.
#[derive(Clone, Copy, PartialEq)]
enum View {
    /// Looking down: x right, y up.
    Top,
    /// Looking along +y: x right, z up.
    Side,
}

impl View {
    fn project(self, p: [f32; 3]) -> (f64, f64) {
        let v = if self == View::Top { p[1] } else { p[2] };
        (f64::from(p[0]), f64::from(v))
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, trace: &EpisodeTrace) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let title = if trace.title.is_empty() { "episode" } else { &trace.title };
    let body = root.titled(title, (FONT, 26))?;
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

/// Smallest range holding `base` and every finite `coord` of `pts` with `pad` around it.
fn fit(base: Range<f64>, pts: impl Iterator<Item = f64>, pad: f64) -> Range<f64> {
    pts.filter(|v| v.is_finite())
        .fold(base, |r, v| r.start.min(v - pad)..r.end.max(v + pad))
}

fn draw_view<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, trace: &EpisodeTrace, view: View) -> DrawResult<DB> {
    let pts = || trace.ee.iter().chain(&trace.blue).chain(&trace.green).map(|&p| view.project(p));
    let pad = VIEW_PAD + BLOCK_SIZE / 2.0;
    let base_v = if view == View::Top { VIEW_Y } else { VIEW_Z };
    let (w, h) = area.dim_in_pixel();
    let margins = 2 * CHART_MARGIN_PX;
    let plot_px = (w.saturating_sub(margins + Y_LABEL_PX), h.saturating_sub(margins + X_LABEL_PX));
    let (xr, vr) = equal_aspect(fit(VIEW_X, pts().map(|p| p.0), pad), fit(base_v, pts().map(|p| p.1), pad), plot_px);
    let z_min = vr.start;
    let mut chart = ChartBuilder::on(area)
        .margin(CHART_MARGIN_PX)
        .x_label_area_size(X_LABEL_PX)
        .y_label_area_size(Y_LABEL_PX)
        .build_cartesian_2d(xr, vr)?;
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
        .draw()?;
    if view == View::Top { draw_tray_top(&mut chart)? } else { draw_tray_side(&mut chart, z_min)? }
    let (lx, lv) = if view == View::Top { (EE_X, EE_Y) } else { (EE_X, EE_Z) };
    let corners = [(lx.start, lv.start), (lx.end, lv.start), (lx.end, lv.end), (lx.start, lv.end), (lx.start, lv.start)];
    chart.draw_series(DashedLineSeries::new(corners, 7, 5, LIMIT.stroke_width(1)))?;
    for (pts, colour) in [(&trace.blue, BLUE_BLOCK), (&trace.green, GREEN_BLOCK)] {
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
    // Slope edges from the floor corners to the rim corners, then both outlines.
    let corner = |r: [(f64, f64); 2], i: usize| (r[i & 1].0, r[i >> 1].1);
    chart.draw_series((0..4).map(|i| PathElement::new([corner(floor, i), corner(outer, i)], TRAY_EDGE)))?;
    chart.draw_series([outer, floor].map(|r| Rectangle::new(r, TRAY_EDGE.stroke_width(1))))?;
    for (zone, colour) in ZONE_CENTRES.into_iter().zip([BLUE_BLOCK, GREEN_BLOCK]) {
        chart.draw_series([Rectangle::new(square(zone, ZONE_SIZE), colour.mix(0.16).filled())])?;
        chart.draw_series([Rectangle::new(square(zone, ZONE_SIZE), colour.mix(0.5).stroke_width(1))])?;
    }
    for slot in SLOT_CENTRES {
        chart.draw_series([Rectangle::new(square(slot, SLOT_SIZE), SLOT_FILL.mix(0.8).filled())])?;
        chart.draw_series([Rectangle::new(square(slot, SLOT_SIZE), TRAY_EDGE.stroke_width(1))])?;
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
        chart.draw_series([Rectangle::new(band, colour.mix(0.35).filled())])?;
    }
    Ok(())
}

/// Polylines of consecutive finite points; all segments `i → i+1` of one polyline share `class(i)`.
fn polylines<K: PartialEq>(pts: &[[f32; 3]], view: View, class: impl Fn(usize) -> K) -> Vec<(K, Vec<(f64, f64)>)> {
    let mut out: Vec<(K, Vec<(f64, f64)>)> = Vec::new();
    let mut joined = false;
    for (i, seg) in pts.windows(2).enumerate() {
        if !seg.iter().flatten().all(|v| v.is_finite()) {
            joined = false;
            continue;
        }
        let (k, b) = (class(i), view.project(seg[1]));
        match out.last_mut() {
            Some((last, line)) if joined && *last == k => line.push(b),
            _ => out.push((k, vec![view.project(seg[0]), b])),
        }
        joined = true;
    }
    out
}

fn finite_point(p: Option<&[f32; 3]>) -> Option<[f32; 3]> {
    p.copied().filter(|p| p.iter().all(|v| v.is_finite()))
}

fn draw_block<DB: DrawingBackend>(chart: &mut Chart<DB>, pts: &[[f32; 3]], view: View, colour: RGBColor) -> DrawResult<DB> {
    let lines = polylines(pts, view, |_| ());
    chart.draw_series(lines.into_iter().map(|(_, l)| PathElement::new(l, colour.stroke_width(2))))?;
    if let Some(start) = finite_point(pts.first()) {
        let r = square(view.project(start), BLOCK_SIZE);
        chart.draw_series([Rectangle::new(r, WHITE.mix(0.5).filled()), Rectangle::new(r, colour.stroke_width(2))])?;
    }
    if let Some(end) = finite_point(pts.last()) {
        let r = square(view.project(end), BLOCK_SIZE);
        chart.draw_series([Rectangle::new(r, colour.mix(0.55).filled()), Rectangle::new(r, colour.stroke_width(2))])?;
    }
    Ok(())
}

fn draw_gripper<DB: DrawingBackend>(chart: &mut Chart<DB>, trace: &EpisodeTrace, view: View) -> DrawResult<DB> {
    let closed = |i: usize| trace.gripper_closed.get(i).copied().unwrap_or(false);
    for (is_closed, line) in polylines(&trace.ee, view, closed) {
        let style = if is_closed { GRIPPER_CLOSED.stroke_width(3) } else { GRIPPER_OPEN.stroke_width(1) };
        chart.draw_series([PathElement::new(line, style)])?;
    }
    if let Some(p) = finite_point(trace.ee.first()) {
        chart.draw_series([Circle::new(view.project(p), 5, GRIPPER_OPEN.stroke_width(2))])?;
    }
    if let Some(p) = finite_point(trace.ee.last()) {
        chart.draw_series([Circle::new(view.project(p), 5, GRIPPER_OPEN.filled())])?;
    }
    let marks = trace.events.iter().enumerate().filter_map(|(n, (step, _))| {
        let p = view.project(finite_point(trace.ee.get(*step))?);
        Some(EmptyElement::at(p) + Circle::new((0, 0), 4, EVENT.filled()) + Text::new((n + 1).to_string(), (5, -16), (FONT, 14).into_font().color(&EVENT)))
    });
    chart.draw_series(marks)?;
    Ok(())
}

/// Legend (left column) and the episode summary and event list (right column).
fn draw_info<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, trace: &EpisodeTrace) -> DrawResult<DB> {
    const ROW: i32 = 21;
    const TOP: i32 = 18;
    const LEFT: i32 = 24;
    const EVENTS_X: i32 = 340;
    let text = |s: &str, at: (i32, i32)| Text::new(s.to_owned(), at, TextStyle::from((FONT, 15)).pos(Pos::new(HPos::Left, VPos::Center)));
    let y = |row: usize| TOP + ROW * row as i32;
    let swatch_x = LEFT..LEFT + 34;
    let line = |row: usize, style: ShapeStyle| PathElement::new([(swatch_x.start, y(row)), (swatch_x.end, y(row))], style);
    let rect = |row: usize, x: i32, style: ShapeStyle| Rectangle::new([(x, y(row) - 6), (x + 12, y(row) + 6)], style);
    area.draw(&line(0, GRIPPER_OPEN.stroke_width(1)))?;
    area.draw(&line(1, GRIPPER_CLOSED.stroke_width(3)))?;
    area.draw(&Circle::new((LEFT + 6, y(2)), 5, GRIPPER_OPEN.stroke_width(2)))?;
    area.draw(&Circle::new((LEFT + 26, y(2)), 5, GRIPPER_OPEN.filled()))?;
    for (row, colour) in [(3, BLUE_BLOCK), (4, GREEN_BLOCK)] {
        area.draw(&rect(row, LEFT, colour.stroke_width(2)))?;
        area.draw(&rect(row, LEFT + 22, colour.mix(0.55).filled()))?;
        area.draw(&rect(row, LEFT + 22, colour.stroke_width(2)))?;
        area.draw(&rect(5, LEFT + (row as i32 - 3) * 22, colour.mix(0.16).filled()))?;
    }
    area.draw(&rect(6, LEFT, SLOT_FILL.filled()))?;
    area.draw(&rect(6, LEFT, TRAY_EDGE.stroke_width(1)))?;
    area.draw(&DashedPathElement::new([(swatch_x.start, y(7)), (swatch_x.end, y(7))], 7, 5, LIMIT.stroke_width(1)))?;
    area.draw(&Circle::new((LEFT + 6, y(8)), 4, EVENT.filled()))?;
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

    let x = EVENTS_X + LEFT;
    let steps = trace.ee.len().max(trace.blue.len()).max(trace.green.len());
    let closed = trace.gripper_closed.iter().filter(|&&c| c).count();
    area.draw(&text(&format!("{steps} steps, gripper closed for {closed}"), (x, y(0))))?;
    area.draw(&text(if trace.events.is_empty() { "no events" } else { "events:" }, (x, y(1))))?;
    let rows = ((area.dim_in_pixel().1 as i32 - TOP) / ROW).max(3) as usize - 2;
    let shown = if trace.events.len() > rows { rows - 1 } else { rows };
    for (n, (step, label)) in trace.events.iter().enumerate().take(shown) {
        area.draw(&text(&format!("{}.  step {step}: {label}", n + 1), (x, y(n + 2))))?;
    }
    if trace.events.len() > shown {
        area.draw(&text(&format!("… and {} more", trace.events.len() - shown), (x, y(shown + 2))))?;
    }
    Ok(())
}
