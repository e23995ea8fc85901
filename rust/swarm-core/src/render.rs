//! Software rasteriser for swarm-env frames (std only, no allocation per frame).
//!
//! [`render`] draws an `height × width × 3` RGB `u8` frame (row-major) with two panels side by
//! side: on the left a TOP view (world x → right, world y ↑ up) and on the right a SIDE view
//! (world x → right, world z ↑ up), plus a progress bar along the bottom of the frame.
//!
//! World frame: metres, x forward, y left, z up. The camera follows the swarm: both panels are
//! centred on [`RenderScene::center`] in x, the top view also in y; the side view shows the
//! fixed altitude band [`RenderScene::z_range`]. The top view has the same scale in x and y;
//! the side view keeps the x scale of the top view and stretches z to fit its range, so metric
//! discs (obstacles, rings) are drawn as ellipses there while drone and slot markers stay round.
//!
//! Annotations: the simulated time and a scale bar (a round number of metres) in the top view,
//! panel names, and a legend (drones by subgroup colour, slots, obstacles, Kalman estimates,
//! predicted tracks) in the side view, written with a built-in 5×7 bitmap font; they are left
//! out when a panel is too small to hold them.
//!
//! Why a hand-written rasteriser rather than a drawing crate (tiny-skia + a font rasteriser):
//! the frame must cost well under 0.5 ms at 800×400 (≥ 2,000 frames/s is the target, so that
//! `rgb_array` recording never dominates an RL loop), be bit-identical across platforms and
//! crate versions (frames are compared in tests), never allocate per frame, and accept any
//! input without panicking; the scene needs only discs, rings, lines and a handful of labels,
//! which this file covers with span-based fills and one small bitmap font.
//!
//! Every primitive is anti-aliased and clipped to its panel. Non-finite coordinates are
//! skipped, huge ones are clipped, inconsistent slice lengths draw what is consistent, and a
//! frame too small for the layout is filled with the background. The only error is an output
//! buffer whose length is not `width * height * 3`.

use std::fmt;

/// Everything one frame shows. All lengths are metres, all positions are world-frame
/// `[x, y, z]` in metres (x forward, y left, z up).
pub struct RenderScene<'a> {
    /// Camera centre `[x, y, z]`, m (the formation's nominal centre). Both panels are centred on
    /// its x, the top view on its y; its z is the fallback centre of the side view's range.
    /// A non-finite component counts as 0.
    pub center: [f64; 3],
    /// Half extent of the x axis in both panels, m (default 40). The top view's y extent
    /// follows from the panel's aspect ratio. Not finite or ≤ 0 → 40.
    pub half_width_m: f64,
    /// Side view vertical range `[z_lo, z_hi]`, m. If not finite or `z_hi <= z_lo`, the range
    /// `[center_z − 12, center_z + 12]` is used.
    pub z_range: [f64; 2],
    /// Drone positions, m.
    pub drones: &'a [[f64; 3]],
    /// Subgroup index per drone (same length as `drones`); selects the palette colour (cycling).
    /// A drone without an entry uses group 0.
    pub groups: &'a [usize],
    /// Alive flag per drone; dead drones are drawn as a dark grey "x". Missing entry → alive.
    pub alive: &'a [bool],
    /// Nominal formation slot per drone, m (may be empty → not drawn); hollow grey circles.
    pub slots: &'a [[f64; 3]],
    /// True obstacle positions, m; filled red discs of radius `safety_radius`.
    pub obstacles: &'a [[f64; 3]],
    /// Kalman-filter estimates of the obstacle positions, m, same count as `obstacles` (may be
    /// empty); magenta rings of radius `safety_radius`.
    pub estimates: &'a [[f64; 3]],
    /// Obstacle-major predicted tracks, m: `estimates.len() * horizon` points, track `i` being
    /// `predicted[i*horizon .. (i+1)*horizon]`. Each is drawn as a polyline from estimate `i`
    /// (if any) through its points, with a dot at the horizon end. Only complete tracks are drawn.
    pub predicted: &'a [[f64; 3]],
    /// Number of points per predicted track (0 → no tracks drawn).
    pub horizon: usize,
    /// Obstacle safety radius, m (drawn at least 3 px). Not finite or < 0 → 0.
    pub safety_radius: f64,
    /// Extra margin, m: a thin red ring at `safety_radius + safety_margin` (≤ 0 or NaN → none).
    pub safety_margin: f64,
    /// Trigger distance d_trig, m: a dashed ring of this radius around each obstacle estimate,
    /// top view only (`None`, non-finite or ≤ 0 → none).
    pub trigger_radius: Option<f64>,
    /// Episode progress in [0, 1] (clamped; NaN → 0), shown by the bar along the bottom.
    pub progress: f64,
    /// Simulated time, s, printed in the top view's corner ("t = 12.3 s"); NaN → not shown.
    pub time_s: f64,
}

/// Error returned by [`render`]: only for an output buffer of the wrong length.
#[derive(Debug)]
pub struct RenderError(pub String);

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "render error: {}", self.0)
    }
}

impl std::error::Error for RenderError {}

type Rgb = [u8; 3];

/// Panel background.
const BG: Rgb = [255, 255, 255];
/// Side view below z = 0.
const GROUND: Rgb = [244, 239, 228];
/// Ground line z = 0 in the side view.
const GROUND_LINE: Rgb = [186, 172, 146];
/// 10 m metric grid.
const GRID: Rgb = [226, 228, 232];
/// Panel borders.
const BORDER: Rgb = [60, 64, 72];
/// Progress strip background, track and fill.
const STRIP: Rgb = [242, 242, 242];
const TRACK_BG: Rgb = [214, 216, 220];
const PROGRESS: Rgb = [52, 92, 150];
const TICK: Rgb = [250, 250, 250];
/// Nominal slots (hollow).
const SLOT: Rgb = [150, 150, 150];
/// Dead drone "x".
const DEAD: Rgb = [64, 64, 64];
/// True obstacle disc and its margin ring.
const OBSTACLE: Rgb = [214, 39, 40];
/// Filter estimate ring, predicted track, trigger ring.
const ESTIMATE: Rgb = [190, 30, 190];

/// Subgroup palette: tab10 without red (obstacles), pink (estimates) and grey (slots).
const PALETTE: [Rgb; 7] = [
    [31, 119, 180],  // blue
    [255, 127, 14],  // orange
    [44, 160, 44],   // green
    [148, 103, 189], // purple
    [140, 86, 75],   // brown
    [188, 189, 34],  // olive
    [23, 190, 207],  // cyan
];

/// Drone marker radius, m (at least `MIN_MARKER_PX`).
const DRONE_RADIUS_M: f64 = 0.6;
const MIN_MARKER_PX: f64 = 3.0;
/// Minimum drawn obstacle radius, px.
const MIN_OBSTACLE_PX: f64 = 3.0;
/// Metric grid spacing, m.
const GRID_M: f64 = 10.0;
/// Default half width in x, m, and half height of the default side-view range, m.
const DEFAULT_HALF_WIDTH_M: f64 = 40.0;
const DEFAULT_HALF_Z_M: f64 = 12.0;
/// Frames smaller than this in either dimension are only filled with the background.
const MIN_SIZE_PX: usize = 16;

/// Renders `scene` into `out`, an `height × width × 3` row-major RGB buffer.
///
/// Returns `Err` only if `out.len() != width * height * 3` (or that product overflows). Any
/// scene content is accepted: non-finite coordinates are skipped, anything outside a panel is
/// clipped, and a frame smaller than 16 px in either dimension is just filled with the
/// background. Deterministic: the same scene and size always give the same bytes.
pub fn render(
    scene: &RenderScene,
    width: usize,
    height: usize,
    out: &mut [u8],
) -> Result<(), RenderError> {
    let need = width.checked_mul(height).and_then(|n| n.checked_mul(3));
    if need != Some(out.len()) {
        return Err(RenderError(format!(
            "output buffer has {} bytes, expected width*height*3 = {}x{}x3",
            out.len(),
            width,
            height
        )));
    }
    let mut cv = Canvas {
        buf: out,
        w: width,
        h: height,
    };
    let full = Rect {
        x0: 0,
        y0: 0,
        x1: width as i64,
        y1: height as i64,
    };
    let lay = match layout(width, height) {
        Some(l) => l,
        None => {
            cv.fill(full, BG);
            return Ok(());
        }
    };

    let cam = [
        fin0(scene.center[0]),
        fin0(scene.center[1]),
        fin0(scene.center[2]),
    ];
    let hw = if scene.half_width_m.is_finite() && scene.half_width_m >= 1e-6 {
        scene.half_width_m
    } else {
        DEFAULT_HALF_WIDTH_M
    };
    let [zl, zh] = scene.z_range;
    let (z_lo, z_hi) =
        if zl.is_finite() && zh.is_finite() && (zh - zl).is_finite() && zh - zl >= 1e-6 {
            (zl, zh)
        } else {
            (cam[2] - DEFAULT_HALF_Z_M, cam[2] + DEFAULT_HALF_Z_M)
        };

    // Top view: uniform scale, centred on (cx, cy).
    let r = lay.top;
    let sx = r.w() as f64 / (2.0 * hw);
    let top = View {
        r,
        umin: cam[0] - hw,
        vmax: cam[1] + 0.5 * r.h() as f64 / sx,
        su: sx,
        sv: sx,
        axis: 1,
    };
    // Side view: same x scale, z stretched to [z_lo, z_hi].
    let r = lay.side;
    let sx = r.w() as f64 / (2.0 * hw);
    let side = View {
        r,
        umin: cam[0] - hw,
        vmax: z_hi,
        su: sx,
        sv: r.h() as f64 / (z_hi - z_lo),
        axis: 2,
    };

    cv.fill(lay.bar, STRIP);
    for v in [&top, &side] {
        if !(v.su.is_finite() && v.sv.is_finite() && v.su > 0.0 && v.sv > 0.0) {
            cv.fill(v.r, BG);
            continue;
        }
        draw_view(&mut cv, v, scene);
    }
    for o in [lay.top_outer, lay.side_outer] {
        cv.frame(o, BORDER);
    }
    draw_progress(&mut cv, lay.bar, scene.progress);
    draw_annotations(&mut cv, &top, &side, scene);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Annotations: time, scale bar, panel names, legend (5×7 bitmap font)

/// Label text colour.
const TEXT: Rgb = [40, 44, 52];
/// Background of label boxes.
const LABEL_BG: Rgb = [250, 250, 250];

/// 5×7 glyphs, one row per byte (bit 4 = leftmost column).
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        '=' => [0, 0, 31, 0, 31, 0, 0],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        '–' => [0, 0, 0, 31, 0, 0, 0],
        'a' => [0, 0, 14, 1, 15, 17, 15],
        'b' => [16, 16, 22, 25, 17, 17, 30],
        'c' => [0, 0, 14, 16, 16, 17, 14],
        'd' => [1, 1, 13, 19, 17, 17, 15],
        'e' => [0, 0, 14, 17, 31, 16, 14],
        'f' => [6, 9, 8, 28, 8, 8, 8],
        'g' => [0, 15, 17, 17, 15, 1, 14],
        'h' => [16, 16, 22, 25, 17, 17, 17],
        'i' => [4, 0, 12, 4, 4, 4, 14],
        'k' => [16, 16, 18, 20, 24, 20, 18],
        'l' => [12, 4, 4, 4, 4, 4, 14],
        'm' => [0, 0, 26, 21, 21, 17, 17],
        'n' => [0, 0, 22, 25, 17, 17, 17],
        'o' => [0, 0, 14, 17, 17, 17, 14],
        'p' => [0, 0, 30, 17, 30, 16, 16],
        'r' => [0, 0, 22, 25, 16, 16, 16],
        's' => [0, 0, 14, 16, 14, 1, 30],
        't' => [8, 8, 28, 8, 8, 9, 6],
        'u' => [0, 0, 17, 17, 17, 19, 13],
        'v' => [0, 0, 17, 17, 17, 10, 4],
        'w' => [0, 0, 17, 17, 21, 21, 10],
        'x' => [0, 0, 17, 10, 4, 10, 17],
        'y' => [0, 0, 17, 17, 15, 1, 14],
        'z' => [0, 0, 31, 2, 4, 8, 31],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        _ => [0; 7],
    }
}

/// Pixel width of `text` at scale `k` (6·k per character, no trailing gap).
fn text_width(text: &str, k: i64) -> i64 {
    (text.chars().count() as i64 * 6 - 1).max(0) * k
}

/// Draws `text` with its top-left corner at `(x, y)`, each font pixel a `k`×`k` block,
/// clipped to `clip`.
fn text(cv: &mut Canvas, clip: Rect, x: i64, y: i64, k: i64, s: &str, c: Rgb) {
    let mut cx = x;
    for ch in s.chars() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (16 >> col) != 0 {
                    let r = Rect {
                        x0: cx + col * k,
                        y0: y + row as i64 * k,
                        x1: cx + (col + 1) * k,
                        y1: y + (row as i64 + 1) * k,
                    };
                    let r = Rect {
                        x0: r.x0.max(clip.x0),
                        y0: r.y0.max(clip.y0),
                        x1: r.x1.min(clip.x1),
                        y1: r.y1.min(clip.y1),
                    };
                    cv.fill(r, c);
                }
            }
        }
        cx += 6 * k;
    }
}

/// `text` on a light box with a thin border, top-left at `(x, y)`; returns the box.
fn label(cv: &mut Canvas, clip: Rect, x: i64, y: i64, k: i64, s: &str) -> Rect {
    let b = Rect {
        x0: x,
        y0: y,
        x1: x + text_width(s, k) + 4 * k,
        y1: y + 11 * k,
    };
    let inner = Rect {
        x0: b.x0.max(clip.x0),
        y0: b.y0.max(clip.y0),
        x1: b.x1.min(clip.x1),
        y1: b.y1.min(clip.y1),
    };
    cv.fill(inner, LABEL_BG);
    text(cv, clip, x + 2 * k, y + 2 * k, k, s, TEXT);
    b
}

/// The largest of 1, 2, 5 × 10ⁿ m not longer than `max_m`.
fn nice_length(max_m: f64) -> f64 {
    if !(max_m.is_finite() && max_m > 0.0) {
        return 0.0;
    }
    let p = 10f64.powf(max_m.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|f| f * p)
        .find(|&l| l <= max_m)
        .unwrap_or(p)
}

fn draw_annotations(cv: &mut Canvas, top: &View, side: &View, s: &RenderScene) {
    let k = if top.r.h() >= 600 { 2 } else { 1 };
    let room = |r: Rect| r.w() >= 150 * k && r.h() >= 60 * k;
    if room(top.r) {
        let r = top.r;
        let mut x = r.x0 + 4 * k;
        x = label(cv, r, x, r.y0 + 4 * k, k, "top x-y").x1 + 4 * k;
        if s.time_s.is_finite() && s.time_s.abs() < 1e9 {
            label(cv, r, x, r.y0 + 4 * k, k, &format!("t = {:.1} s", s.time_s));
        }
        // Scale bar: a round length of at most a quarter of the panel width.
        let len_m = nice_length(0.25 * r.w() as f64 / top.su);
        let len_px = (len_m * top.su).round() as i64;
        if len_px >= 8 {
            let text_s = format!("{} m", len_m);
            let bx = r.x0 + 4 * k;
            let by = r.y1 - 14 * k;
            let bar_box = Rect {
                x0: bx,
                y0: by - 2 * k,
                x1: bx + len_px.max(text_width(&text_s, k)) + 8 * k,
                y1: r.y1 - 3 * k,
            };
            cv.fill(bar_box, LABEL_BG);
            let y = by + 8 * k;
            cv.fill(
                Rect {
                    x0: bx + 4 * k,
                    y0: y,
                    x1: bx + 4 * k + len_px,
                    y1: y + k + 1,
                },
                TEXT,
            );
            for xe in [bx + 4 * k, bx + 4 * k + len_px - 1] {
                cv.vline(xe, y - 2 * k, y + 2 * k + 1, TEXT);
            }
            text(cv, r, bx + 4 * k, by, k, &text_s, TEXT);
        }
    }
    if room(side.r) {
        let r = side.r;
        label(cv, r, r.x0 + 4 * k, r.y0 + 4 * k, k, "side x-z");
        // Legend, top right: marker, then its name.
        let entries = ["drones", "slot", "obstacle", "KF estimate", "prediction"];
        let w = entries.iter().map(|e| text_width(e, k)).max().unwrap_or(0) + 26 * k;
        let row_h = 10 * k;
        let lx = r.x1 - w - 4 * k;
        let ly = r.y0 + 4 * k;
        let b = Rect {
            x0: lx,
            y0: ly,
            x1: r.x1 - 4 * k,
            y1: ly + entries.len() as i64 * row_h + 4 * k,
        };
        if lx <= r.x0 + 70 * k || b.y1 >= r.y1 {
            return;
        }
        cv.fill(b, LABEL_BG);
        cv.frame(b, GRID);
        let marker_x = (lx + 9 * k) as f64;
        for (i, name) in entries.iter().enumerate() {
            let y0 = ly + 3 * k + i as i64 * row_h;
            let cy = (y0 + 3 * k) as f64 + 0.5;
            let rr = 3.0 * k as f64;
            match i {
                0 => {
                    for g in 0..3 {
                        let c = PALETTE[g % PALETTE.len()];
                        let cx = marker_x - 4.0 * k as f64 + 4.0 * (g as f64) * k as f64;
                        ellipse(
                            cv,
                            b,
                            cx,
                            cy,
                            1.8 * k as f64,
                            1.8 * k as f64,
                            0.0,
                            c,
                            1.0,
                            0.0,
                        );
                    }
                }
                1 => ellipse(cv, b, marker_x, cy, rr, rr, 1.0, SLOT, 1.0, 0.0),
                2 => ellipse(cv, b, marker_x, cy, rr, rr, 0.0, OBSTACLE, 1.0, 0.0),
                3 => ellipse(cv, b, marker_x, cy, rr, rr, 1.2, ESTIMATE, 1.0, 0.0),
                _ => line(
                    cv,
                    b,
                    marker_x - 6.0,
                    cy,
                    marker_x + 6.0,
                    cy,
                    1.2,
                    ESTIMATE,
                    0.8,
                ),
            }
            text(cv, b, lx + 20 * k, y0, k, name, TEXT);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Layout and views

#[derive(Clone, Copy, Debug, PartialEq)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    fn w(&self) -> i64 {
        self.x1 - self.x0
    }
    fn h(&self) -> i64 {
        self.y1 - self.y0
    }
    fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
}

struct Layout {
    /// Panel rectangles including their 1 px border.
    top_outer: Rect,
    side_outer: Rect,
    /// Drawable insides of the panels.
    top: Rect,
    side: Rect,
    /// Progress strip below the panels, full width.
    bar: Rect,
}

fn layout(width: usize, height: usize) -> Option<Layout> {
    if width < MIN_SIZE_PX || height < MIN_SIZE_PX {
        return None;
    }
    let (w, h) = (width as i64, height as i64);
    let bar_h = (h / 36).clamp(4, 14);
    let ph = h - bar_h;
    let mid = w / 2;
    let top_outer = Rect {
        x0: 0,
        y0: 0,
        x1: mid,
        y1: ph,
    };
    let side_outer = Rect {
        x0: mid,
        y0: 0,
        x1: w,
        y1: ph,
    };
    let inset = |r: Rect| Rect {
        x0: r.x0 + 1,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    };
    Some(Layout {
        top_outer,
        side_outer,
        top: inset(top_outer),
        side: inset(side_outer),
        bar: Rect {
            x0: 0,
            y0: ph,
            x1: w,
            y1: h,
        },
    })
}

/// Maps world `(u, v)` to continuous pixel coordinates inside `r`: `u` is world x, `v` is world
/// y (top view) or z (side view). Pixel `(i, j)` covers `[i, i+1) × [j, j+1)`.
struct View {
    r: Rect,
    umin: f64,
    vmax: f64,
    /// px per m horizontally / vertically.
    su: f64,
    sv: f64,
    /// Index of the world coordinate on the vertical axis: 1 (y) or 2 (z).
    axis: usize,
}

impl View {
    #[inline]
    fn px(&self, p: &[f64; 3]) -> (f64, f64) {
        (
            self.r.x0 as f64 + (p[0] - self.umin) * self.su,
            self.r.y0 as f64 + (self.vmax - p[self.axis]) * self.sv,
        )
    }
    #[inline]
    fn py_of(&self, v: f64) -> f64 {
        self.r.y0 as f64 + (self.vmax - v) * self.sv
    }
    #[inline]
    fn px_of(&self, u: f64) -> f64 {
        self.r.x0 as f64 + (u - self.umin) * self.su
    }
}

#[inline]
fn fin0(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[inline]
fn finite3(p: &[f64; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}

fn draw_view(cv: &mut Canvas, v: &View, s: &RenderScene) {
    let clip = v.r;
    let is_top = v.axis == 1;

    // Background; the side view is tinted below z = 0.
    let ground_row = if is_top {
        clip.y1
    } else {
        let gy = v.py_of(0.0);
        if gy.is_nan() {
            clip.y1
        } else {
            gy.floor().clamp(clip.y0 as f64, clip.y1 as f64) as i64
        }
    };
    cv.fill(
        Rect {
            y1: ground_row,
            ..clip
        },
        BG,
    );
    cv.fill(
        Rect {
            y0: ground_row,
            ..clip
        },
        GROUND,
    );

    // Metric grid, fixed in world coordinates (scrolls with the camera).
    let umax = v.umin + clip.w() as f64 / v.su;
    grid(v.umin, umax, clip.w() as f64, |u| {
        let col = v.px_of(u).floor();
        if col >= clip.x0 as f64 && col < clip.x1 as f64 {
            cv.vline(col as i64, clip.y0, clip.y1, GRID);
        }
    });
    let vmin = v.vmax - clip.h() as f64 / v.sv;
    grid(vmin, v.vmax, clip.h() as f64, |w| {
        let row = v.py_of(w).floor();
        if row >= clip.y0 as f64 && row < clip.y1 as f64 {
            cv.hline(row as i64, clip.x0, clip.x1, GRID);
        }
    });
    if !is_top {
        let row = v.py_of(0.0).floor();
        if row >= clip.y0 as f64 && row < clip.y1 as f64 {
            cv.hline(row as i64, clip.x0, clip.x1, GROUND_LINE);
        }
    }

    let rs = if s.safety_radius.is_finite() && s.safety_radius > 0.0 {
        s.safety_radius
    } else {
        0.0
    };
    // Metric radius → pixel semi-axes (at least `min_px`).
    let axes = |r_m: f64, min_px: f64| ((r_m * v.su).max(min_px), (r_m * v.sv).max(min_px));

    // Trigger rings around the estimates (top view only): dashed, light.
    if is_top {
        if let Some(d) = s.trigger_radius {
            if d.is_finite() && d > 0.0 {
                let (rx, ry) = axes(d, 1.0);
                for e in s.estimates.iter().filter(|p| finite3(p)) {
                    let (x, y) = v.px(e);
                    ellipse(cv, clip, x, y, rx, ry, 1.2, ESTIMATE, 0.55, 7.0);
                }
            }
        }
    }

    // Obstacles: margin ring, then the filled safety disc.
    let (orx, ory) = axes(rs, MIN_OBSTACLE_PX);
    let margin = s.safety_margin;
    let ring = if margin.is_finite() && margin > 0.0 {
        Some(axes(rs + margin, MIN_OBSTACLE_PX + 1.0))
    } else {
        None
    };
    for o in s.obstacles.iter().filter(|p| finite3(p)) {
        let (x, y) = v.px(o);
        if let Some((mrx, mry)) = ring {
            ellipse(cv, clip, x, y, mrx, mry, 1.0, OBSTACLE, 0.7, 0.0);
        }
        ellipse(cv, clip, x, y, orx, ory, 0.0, OBSTACLE, 1.0, 0.0);
    }

    // Predicted tracks: polyline from the estimate through the horizon, dot at the end.
    if let Some(n_tracks) = s.predicted.len().checked_div(s.horizon) {
        for i in 0..n_tracks {
            let track = &s.predicted[i * s.horizon..(i + 1) * s.horizon];
            let mut last: Option<(f64, f64)> =
                s.estimates.get(i).filter(|p| finite3(p)).map(|p| v.px(p));
            for p in track.iter().filter(|p| finite3(p)) {
                let (x, y) = v.px(p);
                if let Some((lx, ly)) = last {
                    line(cv, clip, lx, ly, x, y, 1.6, ESTIMATE, 0.85);
                }
                last = Some((x, y));
            }
            if let Some(p) = track.last().filter(|p| finite3(p)) {
                let (x, y) = v.px(p);
                ellipse(cv, clip, x, y, 2.6, 2.6, 0.0, ESTIMATE, 1.0, 0.0);
            }
        }
    }

    // Estimates: magenta ring of the safety radius at the estimated position.
    let (erx, ery) = axes(rs, MIN_OBSTACLE_PX + 1.0);
    for e in s.estimates.iter().filter(|p| finite3(p)) {
        let (x, y) = v.px(e);
        ellipse(cv, clip, x, y, erx, ery, 2.0, ESTIMATE, 1.0, 0.0);
    }

    // Markers: round in pixels in both views, sized from the horizontal scale.
    let mr = (DRONE_RADIUS_M * v.su).max(MIN_MARKER_PX);
    for p in s.slots.iter().filter(|p| finite3(p)) {
        let (x, y) = v.px(p);
        ellipse(cv, clip, x, y, mr, mr, 1.2, SLOT, 1.0, 0.0);
    }
    for (i, p) in s.drones.iter().enumerate() {
        if !finite3(p) {
            continue;
        }
        let (x, y) = v.px(p);
        if s.alive.get(i).copied().unwrap_or(true) {
            let g = s.groups.get(i).copied().unwrap_or(0);
            ellipse(
                cv,
                clip,
                x,
                y,
                mr,
                mr,
                0.0,
                PALETTE[g % PALETTE.len()],
                1.0,
                0.0,
            );
        } else {
            let a = mr * 0.8;
            line(cv, clip, x - a, y - a, x + a, y + a, 2.0, DEAD, 1.0);
            line(cv, clip, x - a, y + a, x + a, y - a, 2.0, DEAD, 1.0);
        }
    }
}

/// Calls `f(w)` for every multiple `w` of the grid spacing in `[lo, hi]`. The spacing is 10 m,
/// multiplied by 10 while lines would be closer than 4 px (`extent_px` px span `[lo, hi]`).
fn grid(lo: f64, hi: f64, extent_px: f64, mut f: impl FnMut(f64)) {
    if !(lo.is_finite() && hi.is_finite() && hi > lo && extent_px > 0.0) {
        return;
    }
    let mut sp = GRID_M;
    let mut n = 0;
    while (hi - lo) / sp > extent_px / 4.0 {
        sp *= 10.0;
        n += 1;
        if n > 400 {
            return;
        }
    }
    let k0 = (lo / sp).ceil();
    let k1 = (hi / sp).floor();
    let mut k = k0;
    let mut count = 0;
    while k <= k1 && count <= extent_px as i64 + 2 {
        f(k * sp);
        k += 1.0;
        count += 1;
    }
}

fn draw_progress(cv: &mut Canvas, bar: Rect, progress: f64) {
    let p = if progress.is_nan() {
        0.0
    } else {
        progress.clamp(0.0, 1.0)
    };
    let pad_y = if bar.h() >= 8 { 2 } else { 1 };
    let track = Rect {
        x0: bar.x0 + 3,
        y0: bar.y0 + pad_y,
        x1: bar.x1 - 3,
        y1: bar.y1 - pad_y,
    };
    if track.is_empty() {
        return;
    }
    cv.fill(track, TRACK_BG);
    let fw = (p * track.w() as f64).round() as i64;
    cv.fill(
        Rect {
            x1: track.x0 + fw,
            ..track
        },
        PROGRESS,
    );
    for q in 1..4 {
        let x = track.x0 + track.w() * q / 4;
        cv.vline(x, track.y0, track.y1, TICK);
    }
}

// ---------------------------------------------------------------------------------------------
// Canvas and primitives

struct Canvas<'a> {
    buf: &'a mut [u8],
    w: usize,
    h: usize,
}

impl Canvas<'_> {
    fn clip(&self, r: Rect) -> Rect {
        Rect {
            x0: r.x0.max(0),
            y0: r.y0.max(0),
            x1: r.x1.min(self.w as i64),
            y1: r.y1.min(self.h as i64),
        }
    }

    /// Fills `r` (clipped to the canvas) with `c`.
    fn fill(&mut self, r: Rect, c: Rgb) {
        let r = self.clip(r);
        if r.is_empty() {
            return;
        }
        let (x0, x1) = (r.x0 as usize, r.x1 as usize);
        let first = r.y0 as usize;
        let row_start = |y: usize, w: usize| (y * w + x0) * 3;
        let n = (x1 - x0) * 3;
        let s = row_start(first, self.w);
        if let Some(row) = self.buf.get_mut(s..s + n) {
            for px in row.chunks_exact_mut(3) {
                px.copy_from_slice(&c);
            }
        }
        for y in first + 1..r.y1 as usize {
            let d = row_start(y, self.w);
            if d + n <= self.buf.len() {
                self.buf.copy_within(s..s + n, d);
            }
        }
    }

    /// Horizontal run `[x0, x1)` on row `y`.
    fn hline(&mut self, y: i64, x0: i64, x1: i64, c: Rgb) {
        self.fill(
            Rect {
                x0,
                y0: y,
                x1,
                y1: y + 1,
            },
            c,
        );
    }

    /// Vertical run `[y0, y1)` on column `x`.
    fn vline(&mut self, x: i64, y0: i64, y1: i64, c: Rgb) {
        let r = self.clip(Rect {
            x0: x,
            y0,
            x1: x + 1,
            y1,
        });
        if r.is_empty() {
            return;
        }
        for y in r.y0..r.y1 {
            self.put(x, y, c);
        }
    }

    /// 1 px outline of `r`.
    fn frame(&mut self, r: Rect, c: Rgb) {
        if r.is_empty() {
            return;
        }
        self.hline(r.y0, r.x0, r.x1, c);
        self.hline(r.y1 - 1, r.x0, r.x1, c);
        self.vline(r.x0, r.y0, r.y1, c);
        self.vline(r.x1 - 1, r.y0, r.y1, c);
    }

    #[inline]
    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
            return;
        }
        let i = (y as usize * self.w + x as usize) * 3;
        if let Some(px) = self.buf.get_mut(i..i + 3) {
            px.copy_from_slice(&c);
        }
    }

    /// Blends `c` over pixel `(x, y)` with opacity `a` ∈ [0, 1].
    #[inline(always)]
    fn blend(&mut self, x: i64, y: i64, c: Rgb, a: f64) {
        if a >= 0.998 {
            self.put(x, y, c);
            return;
        }
        if a.is_nan()
            || a <= 0.002
            || x < 0
            || y < 0
            || x as usize >= self.w
            || y as usize >= self.h
        {
            return;
        }
        let i = (y as usize * self.w + x as usize) * 3;
        let ai = (a * 256.0) as u32;
        if let Some(px) = self.buf.get_mut(i..i + 3) {
            for k in 0..3 {
                px[k] = ((px[k] as u32 * (256 - ai) + c[k] as u32 * ai + 128) >> 8) as u8;
            }
        }
    }
}

#[inline]
fn clamp01(v: f64) -> f64 {
    v.clamp(0.0, 1.0)
}

/// `atan2(y, x)` to about 1e-5 rad (plenty for dash phases), much cheaper than libm's.
#[inline]
fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ax >= ay { (ay, ax) } else { (ax, ay) };
    if den == 0.0 {
        return 0.0;
    }
    let a = num / den;
    let s = a * a;
    let mut r = (((((0.0208351 * s - 0.0851330) * s + 0.1801410) * s - 0.3302995) * s + 0.9998660)
        * a)
        .clamp(0.0, FRAC_PI_2 / 2.0 + 1e-3);
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// Approximate signed distance, px, from `(dx, dy)` (relative to the centre) to the ellipse with
/// semi-axes `rx`, `ry` (exact for circles); negative inside.
#[inline]
fn ellipse_sd(dx: f64, dy: f64, rx: f64, ry: f64, circle: bool) -> f64 {
    if circle {
        return (dx * dx + dy * dy).sqrt() - rx;
    }
    let (ux, uy) = (dx / rx, dy / ry);
    let f = (ux * ux + uy * uy).sqrt();
    let (gx, gy) = (ux / rx, uy / ry);
    let g = (gx * gx + gy * gy).sqrt();
    if g < 1e-12 {
        return -rx.min(ry);
    }
    (f - 1.0) * f / g
}

/// Half width, px, of the ellipse with semi-axes `ax`, `ay` at vertical offset `dy`, if the row
/// crosses it.
#[inline]
fn half_span(ax: f64, ay: f64, dy: f64) -> Option<f64> {
    if ax <= 0.0 || ay <= 0.0 {
        return None;
    }
    let t = dy / ay;
    if t.abs() >= 1.0 {
        None
    } else {
        Some(ax * (1.0 - t * t).sqrt())
    }
}

/// `floor(v)` clamped to `[lo, hi]` (NaN → `lo`), without a libm call on baseline x86-64.
#[inline]
fn ifloor(v: f64, lo: i64, hi: i64) -> i64 {
    let v = if v.is_nan() {
        lo as f64
    } else {
        v.clamp(lo as f64, hi as f64)
    };
    let i = v as i64;
    i - ((i as f64) > v) as i64
}

/// `ceil(v)` clamped to `[lo, hi]` (NaN → `lo`).
#[inline]
fn iceil(v: f64, lo: i64, hi: i64) -> i64 {
    let v = if v.is_nan() {
        lo as f64
    } else {
        v.clamp(lo as f64, hi as f64)
    };
    let i = v as i64;
    i + ((i as f64) < v) as i64
}

/// Pixels `[a, b)` of a row, clipped to `[x0, x1)`, whose centres lie strictly within `h` px of
/// `cx`.
#[inline]
fn centre_run(cx: f64, h: f64, x0: i64, x1: i64) -> (i64, i64) {
    // Centre x + 0.5 in (cx - h, cx + h)  ⇔  x in (cx - h - 0.5, cx + h - 0.5).
    let a = ifloor(cx - h - 0.5, x0 - 1, x1) + 1;
    let b = iceil(cx + h - 0.5, x0, x1 + 1);
    (a.max(x0), b.min(x1))
}

/// Anti-aliased ellipse centred at `(cx, cy)` px with semi-axes `rx`, `ry` px, clipped to
/// `clip`. `stroke > 0`: a ring of that width centred on the ellipse; `stroke <= 0`: filled.
/// `alpha` scales the coverage; `dash > 0` draws dashes of about that period, px.
#[allow(clippy::too_many_arguments)]
fn ellipse(
    cv: &mut Canvas,
    clip: Rect,
    cx: f64,
    cy: f64,
    rx: f64,
    ry: f64,
    stroke: f64,
    c: Rgb,
    alpha: f64,
    dash: f64,
) {
    if !(cx.is_finite() && cy.is_finite() && rx.is_finite() && ry.is_finite() && stroke.is_finite())
        || rx <= 0.0
        || ry <= 0.0
        || clip.is_empty()
    {
        return;
    }
    let filled = stroke <= 0.0;
    let half = if filled { 0.0 } else { 0.5 * stroke };
    let circle = (rx - ry).abs() <= 1e-9 * rx.max(ry);
    // Coverage is exact for circles (pixel-centre distance), approximate for ellipses: widen the
    // searched band for those.
    let slack = if circle { 0.5 + 1e-6 } else { 1.5 };
    let reach = half + slack;
    let (ox, oy) = (rx + reach, ry + reach);
    let y_lo = ifloor(cy - oy, clip.y0, clip.y1);
    let y_hi = iceil(cy + oy, clip.y0, clip.y1);
    if y_lo >= y_hi {
        return;
    }
    let n_dash = if dash > 0.0 {
        (std::f64::consts::PI * (rx + ry) / dash)
            .round()
            .clamp(4.0, 1e6)
    } else {
        0.0
    };
    let solid_fill = filled && alpha >= 0.998 && n_dash == 0.0;
    // Pixels whose centres lie inside these ellipses are fully hollow (ring) / fully solid (disc).
    let (hx_in, hy_in) = (rx - half - slack, ry - half - slack);
    let (sx_in, sy_in) = (rx - slack, ry - slack);
    const NONE: (i64, i64) = (i64::MAX, i64::MIN);

    for y in y_lo..y_hi {
        let dy = y as f64 + 0.5 - cy;
        let (xa, xb) = match half_span(ox, oy, dy) {
            Some(h) => centre_run(cx, h, clip.x0, clip.x1),
            None => continue,
        };
        if xa >= xb {
            continue;
        }
        let inner = |ax: f64, ay: f64| match half_span(ax, ay, dy) {
            Some(h) => centre_run(cx, h, clip.x0, clip.x1),
            None => NONE,
        };
        let (ha, hb) = if filled { NONE } else { inner(hx_in, hy_in) };
        let (sa, sb) = if solid_fill {
            inner(sx_in, sy_in)
        } else {
            NONE
        };
        let mut x = xa;
        while x < xb {
            if x >= ha && x < hb {
                x = hb;
                continue;
            }
            if x >= sa && x < sb {
                let e = sb.min(xb);
                cv.fill(
                    Rect {
                        x0: x,
                        y0: y,
                        x1: e,
                        y1: y + 1,
                    },
                    c,
                );
                x = e;
                continue;
            }
            let dx = x as f64 + 0.5 - cx;
            let sd = ellipse_sd(dx, dy, rx, ry, circle);
            let cov = if filled {
                clamp01(0.5 - sd)
            } else {
                clamp01(half + 0.5 - sd) - clamp01(0.5 - half - sd)
            };
            if cov > 0.0 {
                let on = n_dash == 0.0 || {
                    let q = fast_atan2(dy, dx) * (n_dash / std::f64::consts::TAU);
                    q - (ifloor(q, -2_000_000, 2_000_000) as f64) < 0.55
                };
                if on {
                    cv.blend(x, y, c, cov * alpha);
                }
            }
            x += 1;
        }
    }
}

/// Liang–Barsky: clips the segment to `[xmin, xmax] × [ymin, ymax]`, in place. Uses the half
/// difference as direction so that huge finite endpoints cannot overflow.
fn clip_segment(p: &mut [f64; 4], xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> bool {
    let [x0, y0, x1, y1] = *p;
    let (hx, hy) = (0.5 * x1 - 0.5 * x0, 0.5 * y1 - 0.5 * y0);
    let (mut t0, mut t1) = (0.0f64, 2.0f64);
    for (pp, q) in [
        (-hx, x0 - xmin),
        (hx, xmax - x0),
        (-hy, y0 - ymin),
        (hy, ymax - y0),
    ] {
        if !(q.is_finite() && pp.is_finite()) {
            return false;
        }
        if pp == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let r = q / pp;
            if pp < 0.0 {
                if r > t1 {
                    return false;
                }
                t0 = t0.max(r);
            } else {
                if r < t0 {
                    return false;
                }
                t1 = t1.min(r);
            }
        }
    }
    *p = [x0 + t0 * hx, y0 + t0 * hy, x0 + t1 * hx, y0 + t1 * hy];
    p.iter().all(|v| v.is_finite())
}

/// Anti-aliased segment of width `width` px with round caps from `(x0, y0)` to `(x1, y1)` px,
/// clipped to `clip`.
#[allow(clippy::too_many_arguments)]
fn line(
    cv: &mut Canvas,
    clip: Rect,
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    width: f64,
    c: Rgb,
    alpha: f64,
) {
    if !(width.is_finite() && width > 0.0) || clip.is_empty() {
        return;
    }
    let r = 0.5 * width;
    let pad = r + 2.0;
    let mut seg = [x0, y0, x1, y1];
    if !clip_segment(
        &mut seg,
        clip.x0 as f64 - pad,
        clip.y0 as f64 - pad,
        clip.x1 as f64 + pad,
        clip.y1 as f64 + pad,
    ) {
        return;
    }
    let [x0, y0, x1, y1] = seg;
    let (dx, dy) = (x1 - x0, y1 - y0);
    let len2 = dx * dx + dy * dy;
    let cov_at = |px: f64, py: f64| -> f64 {
        let t = if len2 > 0.0 {
            (((px - x0) * dx + (py - y0) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (px - (x0 + t * dx), py - (y0 + t * dy));
        clamp01(r + 0.5 - (ex * ex + ey * ey).sqrt())
    };
    let cross = (r + 0.5) * 1.5 + 1.0;
    // Walk the major axis; `(a0, b0) → (a1, b1)` are the endpoints in (major, minor) order.
    let steep = dy.abs() > dx.abs();
    let (a0, b0, a1, b1) = if steep {
        (y0, x0, y1, x1)
    } else {
        (x0, y0, x1, y1)
    };
    let (amin, amax) = (a0.min(a1), a0.max(a1));
    let (ma_lo, ma_hi, mi_lo, mi_hi) = if steep {
        (clip.y0, clip.y1, clip.x0, clip.x1)
    } else {
        (clip.x0, clip.x1, clip.y0, clip.y1)
    };
    let i0 = ifloor(amin - r - 1.0, ma_lo, ma_hi);
    let i1 = iceil(amax + r + 1.0, ma_lo, ma_hi);
    let da = a1 - a0;
    for i in i0..i1 {
        let ac = (i as f64 + 0.5).clamp(amin, amax);
        let bc = if da.abs() > 1e-12 {
            b0 + (ac - a0) * (b1 - b0) / da
        } else {
            b0
        };
        let j0 = ifloor(bc - cross, mi_lo, mi_hi);
        let j1 = iceil(bc + cross, mi_lo, mi_hi);
        for j in j0..j1 {
            let (x, y) = if steep { (j, i) } else { (i, j) };
            let cov = cov_at(x as f64 + 0.5, y as f64 + 0.5);
            if cov > 0.0 {
                cv.blend(x, y, c, cov * alpha);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 800;
    const H: usize = 400;

    fn scene<'a>(
        drones: &'a [[f64; 3]],
        groups: &'a [usize],
        alive: &'a [bool],
        obstacles: &'a [[f64; 3]],
    ) -> RenderScene<'a> {
        RenderScene {
            center: [0.0, 0.0, 10.0],
            half_width_m: 40.0,
            z_range: [-2.0, 22.0],
            drones,
            groups,
            alive,
            slots: &[],
            obstacles,
            estimates: &[],
            predicted: &[],
            horizon: 0,
            safety_radius: 2.0,
            safety_margin: 0.0,
            trigger_radius: None,
            progress: 0.5,
            time_s: f64::NAN,
        }
    }

    fn draw(s: &RenderScene, w: usize, h: usize) -> Vec<u8> {
        let mut out = vec![0u8; w * h * 3];
        render(s, w, h, &mut out).expect("render");
        out
    }

    fn px(buf: &[u8], w: usize, x: i64, y: i64) -> Rgb {
        let i = (y as usize * w + x as usize) * 3;
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    fn centre(r: Rect) -> (i64, i64) {
        (r.x0 + r.w() / 2, r.y0 + r.h() / 2)
    }

    #[test]
    fn layout_is_two_panels_and_a_bar() {
        let l = layout(W, H).unwrap();
        assert_eq!(
            l.top_outer,
            Rect {
                x0: 0,
                y0: 0,
                x1: 400,
                y1: 389
            }
        );
        assert_eq!(
            l.side_outer,
            Rect {
                x0: 400,
                y0: 0,
                x1: 800,
                y1: 389
            }
        );
        assert_eq!(
            l.top,
            Rect {
                x0: 1,
                y0: 1,
                x1: 399,
                y1: 388
            }
        );
        assert_eq!(
            l.bar,
            Rect {
                x0: 0,
                y0: 389,
                x1: 800,
                y1: 400
            }
        );
        let b = draw(&scene(&[], &[], &[], &[]), W, H);
        assert_eq!(px(&b, W, 0, 100), BORDER);
        assert_eq!(px(&b, W, 399, 100), BORDER);
        assert_eq!(px(&b, W, 400, 100), BORDER);
        assert_eq!(px(&b, W, 799, 100), BORDER);
    }

    #[test]
    fn drone_at_centre_colours_both_panel_centres() {
        let l = layout(W, H).unwrap();
        let blank = draw(&scene(&[], &[], &[], &[]), W, H);
        for (g, &colour) in PALETTE.iter().enumerate().take(3) {
            let d = [[0.0, 0.0, 10.0]];
            let gr = [g];
            let b = draw(&scene(&d, &gr, &[true], &[]), W, H);
            let (tx, ty) = centre(l.top);
            let (sx, sy) = centre(l.side);
            assert_eq!(px(&b, W, tx, ty), colour, "top centre, group {g}");
            assert_eq!(px(&b, W, sx, sy), colour, "side centre, group {g}");
            assert_ne!(px(&blank, W, tx, ty), colour);
        }
        // Groups cycle through the palette.
        let b = draw(
            &scene(&[[0.0, 0.0, 10.0]], &[PALETTE.len() + 1], &[true], &[]),
            W,
            H,
        );
        let (tx, ty) = centre(l.top);
        assert_eq!(px(&b, W, tx, ty), PALETTE[1]);
    }

    #[test]
    fn drone_outside_view_changes_nothing() {
        let blank = draw(&scene(&[], &[], &[], &[]), W, H);
        let far = [[200.0, 0.0, 10.0], [0.0, 0.0, 500.0], [-41.0, 0.0, 10.0]];
        let b = draw(&scene(&far[..1], &[0], &[true], &[]), W, H);
        assert!(b == blank, "drone at x = +200 m must not be drawn");
        // High above the side view's range: visible in the top view only.
        let b = draw(&scene(&far[1..2], &[0], &[true], &[]), W, H);
        let l = layout(W, H).unwrap();
        let (sx, sy) = centre(l.side);
        assert_eq!(px(&b, W, sx, sy), px(&blank, W, sx, sy));
        let (tx, ty) = centre(l.top);
        assert_eq!(px(&b, W, tx, ty), PALETTE[0]);
        // Just outside the left edge (beyond the marker radius): the border stays intact.
        let b = draw(&scene(&far[2..], &[0], &[true], &[]), W, H);
        assert!(b == blank);
    }

    fn redness(p: Rgb) -> f64 {
        // Coverage estimate of OBSTACLE over white from the green channel.
        let (g_bg, g_fg) = (255.0, OBSTACLE[1] as f64);
        let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
        if r < 180 || r - g < 20 || (g - b).abs() > 20 {
            return 0.0;
        }
        ((g_bg - p[1] as f64) / (g_bg - g_fg)).clamp(0.0, 1.0)
    }

    #[test]
    fn obstacle_area_matches_pi_r_squared() {
        let l = layout(W, H).unwrap();
        for &r in &[1.0, 2.0, 4.0] {
            let mut s = scene(&[], &[], &[], &[]);
            let obs = [[3.0, -4.0, 9.0]];
            s.obstacles = &obs;
            s.safety_radius = r;
            let b = draw(&s, W, H);
            let scale = l.top.w() as f64 / 80.0; // px per m
            let side_sz = l.side.h() as f64 / 24.0;
            let (mut top, mut top_px, mut side) = (0.0, 0usize, 0.0);
            for y in 0..H as i64 {
                for x in 0..W as i64 {
                    let v = redness(px(&b, W, x, y));
                    if x < l.top_outer.x1 {
                        top += v;
                        if v > 0.5 {
                            top_px += 1;
                        }
                    } else {
                        side += v;
                    }
                }
            }
            let want_top = std::f64::consts::PI * (r * scale).powi(2);
            let want_side = std::f64::consts::PI * (r * scale) * (r * side_sz);
            assert!(
                (top / want_top - 1.0).abs() < 0.3,
                "r={r}: top {top} vs {want_top}"
            );
            assert!(
                ((top_px as f64) / want_top - 1.0).abs() < 0.3,
                "r={r}: top px {top_px} vs {want_top}"
            );
            assert!(
                (side / want_side - 1.0).abs() < 0.3,
                "r={r}: side {side} vs {want_side}"
            );
        }
    }

    #[test]
    fn wrong_length_is_err() {
        let s = scene(&[], &[], &[], &[]);
        let mut out = vec![0u8; W * H * 3 - 1];
        assert!(render(&s, W, H, &mut out).is_err());
        let mut out = vec![0u8; W * H * 3 + 3];
        assert!(render(&s, W, H, &mut out).is_err());
        let mut out = vec![0u8; 3];
        assert!(render(&s, usize::MAX, 2, &mut out).is_err());
        assert!(render(&s, 0, 0, &mut []).is_ok());
        let e = render(&s, 2, 2, &mut []).unwrap_err();
        assert!(e.to_string().contains("expected"));
    }

    #[test]
    fn nan_coordinates_are_skipped() {
        let blank = draw(&scene(&[], &[], &[], &[]), W, H);
        let nan = f64::NAN;
        let d = [
            [nan, 0.0, 10.0],
            [0.0, nan, 10.0],
            [0.0, 0.0, f64::INFINITY],
        ];
        let o = [[nan, nan, nan], [f64::NEG_INFINITY, 0.0, 10.0]];
        let mut s = scene(&d, &[0, 1, 2], &[true, false, true], &o);
        let slots = [[nan; 3]];
        s.slots = &slots;
        s.estimates = &o;
        let pred = [[nan; 3]; 4];
        s.predicted = &pred;
        s.horizon = 2;
        s.trigger_radius = Some(nan);
        s.safety_margin = nan;
        let mut out = vec![0u8; W * H * 3];
        assert!(render(&s, W, H, &mut out).is_ok());
        assert!(out == blank, "NaN/inf items must not change the frame");
        // A NaN radius/camera still renders a sane frame.
        s.safety_radius = nan;
        s.center = [nan, f64::INFINITY, nan];
        s.half_width_m = nan;
        s.z_range = [nan, nan];
        s.progress = nan;
        let b2 = draw(&s, W, H);
        assert_eq!(b2.len(), blank.len());
    }

    #[test]
    fn tiny_and_odd_sizes_do_not_panic() {
        let d = [[0.0, 0.0, 10.0]];
        let s = scene(&d, &[0], &[true], &d);
        for &(w, h) in &[
            (0, 0),
            (1, 1),
            (0, 5),
            (5, 0),
            (2, 3),
            (15, 15),
            (16, 16),
            (17, 16),
            (31, 9),
            (1000, 17),
            (17, 1000),
        ] {
            let mut out = vec![7u8; w * h * 3];
            render(&s, w, h, &mut out).unwrap();
            if w < MIN_SIZE_PX || h < MIN_SIZE_PX {
                assert!(
                    out.chunks(3).all(|p| p == BG),
                    "{w}x{h} must be background only"
                );
            }
        }
    }

    #[test]
    fn huge_and_mismatched_inputs_do_not_panic() {
        let big = 1e300;
        let d = [
            [big, -big, big],
            [0.0, 0.0, 10.0],
            [-1e308, 1e308, 0.0],
            [1.0, 2.0, 3.0],
        ];
        let mut s = scene(&d, &[5], &[false, true], &d);
        s.slots = &d[..2];
        s.estimates = &d[..3];
        s.predicted = &d;
        s.horizon = 3; // 4 points → one complete track
        s.trigger_radius = Some(1e200);
        s.safety_radius = 1e200;
        s.safety_margin = 1e300;
        s.progress = 7.0;
        let b = draw(&s, W, H);
        assert_eq!(b.len(), W * H * 3);
        s.horizon = usize::MAX;
        s.half_width_m = 1e-300;
        s.center = [1e307, -1e307, 1e307];
        let _ = draw(&s, 480, 240);
        s.half_width_m = 1e300;
        s.z_range = [-1e300, 1e300];
        let _ = draw(&s, 480, 240);
    }

    #[test]
    fn fast_atan2_is_close() {
        for i in 0..1000 {
            let a = i as f64 * 0.0123 - 6.0;
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 1e-4, "angle {a}");
        }
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn deterministic() {
        let d = [[0.0, 0.0, 10.0], [3.0, 1.0, 11.0]];
        let o = [[5.0, 5.0, 10.0]];
        let p = [[4.0, 4.0, 10.0], [3.0, 2.0, 10.0]];
        let mut s = scene(&d, &[0, 1], &[true, false], &o);
        s.estimates = &o;
        s.predicted = &p;
        s.horizon = 2;
        s.trigger_radius = Some(8.0);
        s.safety_margin = 1.0;
        assert!(draw(&s, W, H) == draw(&s, W, H));
        // Every byte is written: the previous buffer content must not leak into the frame.
        for &(w, h) in &[(W, H), (481, 241), (16, 16), (7, 5)] {
            let mut a = vec![0x00u8; w * h * 3];
            let mut b = vec![0xffu8; w * h * 3];
            render(&s, w, h, &mut a).unwrap();
            render(&s, w, h, &mut b).unwrap();
            assert!(
                a == b,
                "{w}x{h}: output depends on the previous buffer content"
            );
        }
    }

    #[test]
    fn grid_scrolls_with_the_camera() {
        let mut s = scene(&[], &[], &[], &[]);
        let a = draw(&s, W, H);
        s.center[0] = 5.0;
        let b = draw(&s, W, H);
        assert!(a != b, "moving the camera must move the grid");
        s.center[0] = 10.0;
        let c = draw(&s, W, H);
        assert!(a == c, "a 10 m shift brings the grid back");
    }

    #[test]
    fn track_estimate_and_progress_are_drawn() {
        let l = layout(W, H).unwrap();
        let mut s = scene(&[], &[], &[], &[]);
        let e = [[-20.0, 0.0, 10.0]];
        let p = [[-10.0, 0.0, 10.0], [0.0, 0.0, 10.0], [10.0, 0.0, 10.0]];
        s.estimates = &e;
        s.predicted = &p;
        s.horizon = 3;
        s.progress = 0.25;
        let b = draw(&s, W, H);
        let blank = draw(&scene(&[], &[], &[], &[]), W, H);
        // Track passes through the top panel's centre (magenta-ish), ends at +10 m with a dot.
        let (tx, ty) = centre(l.top);
        let c = px(&b, W, tx - 30, ty);
        assert!(c[1] < 120 && c[0] > 150 && c[2] > 150, "track pixel {c:?}");
        let scale = l.top.w() as f64 / 80.0;
        let end_x = l.top.x0 + (50.0 * scale) as i64;
        assert_eq!(px(&b, W, end_x, ty), ESTIMATE);
        // Nothing beyond the horizon end.
        assert_eq!(px(&b, W, end_x + 12, ty), px(&blank, W, end_x + 12, ty));
        assert_ne!(px(&b, W, end_x - 12, ty), px(&blank, W, end_x - 12, ty));
        // Progress bar: filled at 20 %, track at 30 %.
        let by = l.bar.y0 + l.bar.h() / 2;
        assert_eq!(px(&b, W, (W as f64 * 0.2) as i64, by), PROGRESS);
        assert_eq!(px(&b, W, (W as f64 * 0.3) as i64, by), TRACK_BG);
    }

    #[test]
    fn dead_drone_is_dark_cross_not_palette() {
        let l = layout(W, H).unwrap();
        let d = [[0.0, 0.0, 10.0]];
        let b = draw(&scene(&d, &[0], &[false], &[]), W, H);
        let (tx, ty) = centre(l.top);
        let c = px(&b, W, tx, ty);
        assert!(c[0] < 120 && c[1] < 120 && c[2] < 120, "dead centre {c:?}");
        // Nowhere in the top view (the side view's legend shows the palette on purpose).
        for y in l.top.y0..l.top.y1 {
            for x in l.top.x0..l.top.x1 {
                assert_ne!(px(&b, W, x, y), PALETTE[0], "palette colour at ({x}, {y})");
            }
        }
    }

    #[test]
    fn annotations_show_time_scale_and_legend() {
        let l = layout(W, H).unwrap();
        let mut s = scene(&[], &[], &[], &[]);
        let blank = draw(&s, W, H);
        s.time_s = 12.3;
        let with_time = draw(&s, W, H);
        // The time label changes pixels only in the top view's top band.
        let changed: Vec<(i64, i64)> = (0..H as i64)
            .flat_map(|y| (0..W as i64).map(move |x| (x, y)))
            .filter(|&(x, y)| px(&blank, W, x, y) != px(&with_time, W, x, y))
            .collect();
        assert!(
            changed.len() > 40,
            "the time is drawn: {} px",
            changed.len()
        );
        assert!(changed
            .iter()
            .all(|&(x, y)| x < l.top.x1 && y < l.top.y0 + 20));
        s.time_s = 12.4;
        assert_ne!(draw(&s, W, H), with_time, "another time, another label");
        // Scale bar: 40 m half width, at most a quarter of the panel → 20 m ≈ 100 px.
        let y_bar = l.top.y1 - 14 + 8;
        let dark = (l.top.x0..l.top.x0 + 120)
            .filter(|&x| px(&blank, W, x, y_bar)[0] < 100)
            .count() as f64;
        let twenty_m = 20.0 * l.top.w() as f64 / 80.0;
        assert!((dark - twenty_m).abs() <= 2.0, "{dark} px vs {twenty_m}");
        // Legend, side view top right: every marker colour is present there.
        let legend = |c: Rgb| {
            (l.side.y0..l.side.y0 + 60).any(|y| {
                (l.side.x1 - 120..l.side.x1).any(|x| {
                    let p = px(&blank, W, x, y);
                    p.iter()
                        .zip(c.iter())
                        .all(|(a, b)| (*a as i32 - *b as i32).abs() < 30)
                })
            })
        };
        for c in [PALETTE[0], PALETTE[1], PALETTE[2], OBSTACLE, ESTIMATE] {
            assert!(legend(c), "legend colour {c:?}");
        }
        // Too small a frame: no annotations, no panic.
        let small = draw(&s, 120, 60);
        assert_eq!(small.len(), 120 * 60 * 3);
    }

    #[test]
    fn nice_lengths_are_round() {
        assert_eq!(nice_length(12.0), 10.0);
        assert_eq!(nice_length(27.0), 20.0);
        assert_eq!(nice_length(0.7), 0.5);
        assert_eq!(nice_length(5.0), 5.0);
        assert_eq!(nice_length(f64::NAN), 0.0);
    }
}
