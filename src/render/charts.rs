//! Time charts: Δ curves of several classes with τ and hits (the paper's
//! Fig. 23), and query hits on a timeline.

use super::picture::{text_width, Align, Picture, PixelRect};
use super::{
    check_fps, draw_title, ellipsize, tick_label, ticks, x_axis, Options, RenderError, Rgba, Scale,
    AXIS, CLASS_COLOURS, LABEL_SIZE, LEFT_MARGIN, MUTED, SMALL_SIZE, TEXT,
};
use crate::templates::annotate::Annotation;

const RIGHT_MARGIN: i32 = 24;
const GRID: Rgba = Rgba::grey(0xe4);

/// One class's Δ curve: one value per frame at [`CurveChart::fps`]; a
/// non-finite value means no path ends there (drawn as a gap).
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSeries {
    /// The class name (legend and lane label).
    pub label: String,
    /// Δ per frame.
    pub values: Vec<f64>,
}

/// One hit of a class: frames at [`CurveChart::fps`], `end_frame` inclusive.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveHit {
    /// The class (matches a [`CurveSeries::label`]; others are drawn in grey).
    pub label: String,
    /// First frame.
    pub start_frame: usize,
    /// Last frame (inclusive): where the dot sits on the curve.
    pub end_frame: usize,
    /// Δ at the end frame.
    pub cost: f64,
}

/// The input of [`curves`].
#[derive(Debug, Clone, PartialEq)]
pub struct CurveChart {
    /// Frame rate of the curves and hit frames.
    pub fps: f64,
    /// One curve per class, in legend order (colour i = [`CLASS_COLOURS`]\[i % 10\]).
    pub series: Vec<CurveSeries>,
    /// The hit threshold τ (dashed line).
    pub tau: f64,
    /// The hits.
    pub hits: Vec<CurveHit>,
}

impl CurveChart {
    /// The curves and hits of an [`Annotation`] at threshold `tau`.
    pub fn from_annotation(a: &Annotation, tau: f64) -> CurveChart {
        CurveChart {
            fps: a.fps,
            series: a
                .curves
                .iter()
                .map(|(label, c)| CurveSeries {
                    label: label.clone(),
                    values: c.values.clone(),
                })
                .collect(),
            tau,
            hits: a
                .hits
                .iter()
                .map(|h| CurveHit {
                    label: h.label.clone(),
                    start_frame: h.start_frame,
                    end_frame: h.end_frame,
                    cost: h.cost,
                })
                .collect(),
        }
    }
}

/// Colour of class `i`.
fn colour(i: usize) -> Rgba {
    CLASS_COLOURS[i % CLASS_COLOURS.len()]
}

/// Lays out swatch + text entries left to right from `(x, y)`, wrapping at
/// `x_max`; returns the y of the last line.
fn legend(pic: &mut Picture, entries: &[(Rgba, String)], x: i32, y: i32, x_max: i32) -> i32 {
    let (mut cx, mut cy) = (x, y);
    for (c, text) in entries {
        let w = 22 + text_width(text, SMALL_SIZE) + 16;
        if cx > x && cx + w > x_max {
            cx = x;
            cy += 18;
        }
        pic.rect(cx, cy - 2, cx + 16, cy + 2, *c);
        pic.text(cx + 22, cy, text.clone(), SMALL_SIZE, TEXT, Align::Left);
        cx += w;
    }
    cy
}

/// Δ curves of several classes over one motion, as the paper's Fig. 23 (but
/// overlaid in one plot): one coloured line per class, the dashed τ line,
/// every hit as a light span in its class colour with a dot at its end frame
/// (x = end frame, y = its cost), and below the plot one lane per class with
/// a bar per hit. Time axis in seconds.
pub fn curves(chart: &CurveChart, opts: &Options) -> Result<Picture, RenderError> {
    opts.check()?;
    check_fps(chart.fps)?;
    if !(chart.tau.is_finite() && chart.tau >= 0.0) {
        return Err(RenderError::Invalid(format!(
            "tau {} is not a finite number ≥ 0",
            chart.tau
        )));
    }
    let width = opts.width as i32;
    let mut pic = Picture::new(opts.width, 100);
    let n = chart
        .series
        .iter()
        .map(|s| s.values.len())
        .max()
        .unwrap_or(0);
    let dur = (n as f64 / chart.fps).max(1.0 / chart.fps);
    draw_title(&mut pic, opts, || {
        format!(
            "Δ curves of {} class{} ({} at τ = {})",
            chart.series.len(),
            if chart.series.len() == 1 { "" } else { "es" },
            super::count_noun(chart.hits.len(), "hit"),
            chart.tau
        )
    });
    let lane_labels: Vec<String> = chart
        .series
        .iter()
        .map(|s| ellipsize(&s.label, 18))
        .collect();
    let x0 = LEFT_MARGIN
        + lane_labels
            .iter()
            .map(|l| text_width(l, SMALL_SIZE))
            .max()
            .unwrap_or(0)
            .max(36)
        + 14;
    let x1 = width - RIGHT_MARGIN;
    let entries: Vec<(Rgba, String)> = chart
        .series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let k = chart.hits.iter().filter(|h| h.label == s.label).count();
            (
                colour(i),
                format!(
                    "{} ({})",
                    ellipsize(&s.label, 40),
                    super::count_noun(k, "hit")
                ),
            )
        })
        .collect();
    let ly = legend(&mut pic, &entries, LEFT_MARGIN, 40, x1);
    let y0 = ly + 18;
    let y1 = y0 + 300;
    // y range: every finite value and τ, with headroom.
    let vmax = chart
        .series
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .filter(|v| v.is_finite())
        .fold(chart.tau, f64::max);
    let ytop = if vmax > 0.0 { vmax * 1.08 } else { 1.0 };
    let ys = Scale::new(0.0, ytop, y1, y0);
    let xs = Scale::new(0.0, dur, x0, x1);
    // Grid and y axis.
    let (yt, ystep) = ticks(0.0, ytop, 6);
    for v in yt {
        let y = ys.px(v);
        pic.line(vec![(x0, y), (x1, y)], GRID, 1);
        pic.text(
            x0 - 6,
            y,
            tick_label(v, ystep),
            SMALL_SIZE,
            TEXT,
            Align::Right,
        );
    }
    pic.text(
        LEFT_MARGIN,
        (y0 + y1) / 2,
        "Δ",
        LABEL_SIZE,
        MUTED,
        Align::Left,
    );
    // Hit spans under the curves.
    let index_of = |label: &str| chart.series.iter().position(|s| s.label == label);
    let hit_colour = |h: &CurveHit| index_of(&h.label).map_or(Rgba::grey(0x80), colour);
    let fx = |f: f64| xs.px(f / chart.fps);
    for h in &chart.hits {
        let (a, b) = (fx(h.start_frame as f64), fx(h.end_frame as f64 + 1.0));
        pic.rect(a, y0, b.max(a + 1), y1, hit_colour(h).alpha(0.13));
    }
    // Curves: runs of finite values; more frames than pixels are reduced to
    // each pixel column's first, min, max and last value, in order.
    for (i, s) in chart.series.iter().enumerate() {
        let mut run: Vec<(i32, i32)> = Vec::new();
        let flush = |run: &mut Vec<(i32, i32)>, pic: &mut Picture| {
            if run.len() == 1 {
                let (x, y) = run[0];
                run.push((x + 1, y));
            }
            pic.line(std::mem::take(run), colour(i), 2);
        };
        let mut col: Option<(i32, Vec<i32>)> = None;
        let push_col = |col: &mut Option<(i32, Vec<i32>)>, run: &mut Vec<(i32, i32)>| {
            if let Some((x, ys)) = col.take() {
                let (first, last) = (ys[0], ys[ys.len() - 1]);
                let (lo, hi) = (*ys.iter().min().unwrap(), *ys.iter().max().unwrap());
                for y in [first, lo, hi, last] {
                    if run.last() != Some(&(x, y)) {
                        run.push((x, y));
                    }
                }
            }
        };
        for (f, &v) in s.values.iter().enumerate() {
            if !v.is_finite() {
                push_col(&mut col, &mut run);
                flush(&mut run, &mut pic);
                continue;
            }
            let (x, y) = (fx(f as f64), ys.px(v.min(ytop)));
            match &mut col {
                Some((cx, ys)) if *cx == x => ys.push(y),
                _ => {
                    push_col(&mut col, &mut run);
                    col = Some((x, vec![y]));
                }
            }
        }
        push_col(&mut col, &mut run);
        flush(&mut run, &mut pic);
    }
    // τ.
    let ty = ys.px(chart.tau);
    pic.dashed_hline(x0, x1, ty, Rgba::grey(0x30), 6);
    pic.text(
        x1 - 4,
        ty - 9,
        format!("τ = {}", chart.tau),
        SMALL_SIZE,
        TEXT,
        Align::Right,
    );
    // Dots at the hits' end frames.
    for h in &chart.hits {
        let c = hit_colour(h);
        let y = ys.px(if h.cost.is_finite() {
            h.cost.min(ytop)
        } else {
            ytop
        });
        pic.circle(fx(h.end_frame as f64), y, 4, c, Rgba::grey(0));
    }
    pic.frame(x0, y0, x1 + 1, y1 + 1, AXIS);
    // Lanes: one per class, a bar per hit.
    let lane_h = 12;
    let mut y = y1 + 10;
    for (i, s) in chart.series.iter().enumerate() {
        pic.rect(x0, y, x1, y + lane_h, Rgba::grey(0xf2));
        pic.text(
            x0 - 6,
            y + lane_h / 2,
            lane_labels[i].clone(),
            SMALL_SIZE,
            TEXT,
            Align::Right,
        );
        for h in chart.hits.iter().filter(|h| h.label == s.label) {
            let (a, b) = (fx(h.start_frame as f64), fx(h.end_frame as f64 + 1.0));
            pic.rect(a, y + 1, b.max(a + 2), y + lane_h - 1, colour(i));
        }
        y += lane_h + 3;
    }
    x_axis(&mut pic, xs, y + 2, "time (s)", false);
    pic.set_height((y + 48) as u32);
    let l = pic.layout_mut();
    l.plots = vec![PixelRect { x0, y0, x1, y1 }];
    l.x_range = (0.0, dur);
    l.y_range = (0.0, ytop);
    Ok(pic)
}

/// One hit on a [`hits_timeline`] row (seconds; `end_s` is the end of the
/// last frame).
#[derive(Debug, Clone, PartialEq)]
pub struct TimelineHit {
    /// Start in seconds.
    pub start_s: f64,
    /// End in seconds.
    pub end_s: f64,
    /// Score (higher is better; opacity grows with it).
    pub score: f64,
    /// Rank among all hits (1 = best), shown as `#rank`.
    pub rank: usize,
}

/// One document of a [`hits_timeline`].
#[derive(Debug, Clone, PartialEq)]
pub struct TimelineRow {
    /// Its name.
    pub label: String,
    /// Its length in seconds, when known (drawn as a light bar).
    pub duration_s: Option<f64>,
    /// Its hits.
    pub hits: Vec<TimelineHit>,
}

/// Most rows drawn by [`hits_timeline`]; the rest are counted in a note.
pub const MAX_TIMELINE_ROWS: usize = 60;

/// Query hits on a timeline: one row per document (in the given order, at
/// most `MAX_TIMELINE_ROWS`), its length as a light bar, each hit a bar
/// whose opacity grows with its score and labelled `#rank`. Time axis in
/// seconds.
pub fn hits_timeline(rows: &[TimelineRow], opts: &Options) -> Result<Picture, RenderError> {
    opts.check()?;
    for r in rows {
        if let Some(d) = r.duration_s {
            if !(d.is_finite() && d >= 0.0) {
                return Err(RenderError::Invalid(format!(
                    "document {}: duration {d} is not a number ≥ 0",
                    r.label
                )));
            }
        }
        for h in &r.hits {
            if !(h.start_s.is_finite() && h.end_s.is_finite() && h.start_s <= h.end_s) {
                return Err(RenderError::Invalid(format!(
                    "document {}: hit {}–{} s is not a time range",
                    r.label, h.start_s, h.end_s
                )));
            }
        }
    }
    let width = opts.width as i32;
    let mut pic = Picture::new(opts.width, 100);
    let n_hits: usize = rows.iter().map(|r| r.hits.len()).sum();
    draw_title(&mut pic, opts, || {
        format!(
            "{} in {}",
            super::count_noun(n_hits, "hit"),
            super::count_noun(rows.len(), "document")
        )
    });
    let scores: Vec<f64> = rows
        .iter()
        .flat_map(|r| r.hits.iter().map(|h| h.score))
        .filter(|s| s.is_finite())
        .collect();
    let smin = scores.iter().copied().fold(f64::INFINITY, f64::min);
    let smax = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sub = if scores.is_empty() {
        "no hits".to_string()
    } else {
        format!("bar opacity grows with the score ({smin:.3} … {smax:.3}); #k = rank, 1 = best")
    };
    pic.text(LEFT_MARGIN, 38, sub, SMALL_SIZE, MUTED, Align::Left);
    let shown = &rows[..rows.len().min(MAX_TIMELINE_ROWS)];
    let labels: Vec<String> = shown.iter().map(|r| ellipsize(&r.label, 40)).collect();
    let lw = labels
        .iter()
        .map(|l| text_width(l, SMALL_SIZE))
        .max()
        .unwrap_or(0)
        .min(width * 2 / 5);
    let x0 = LEFT_MARGIN + lw + 12;
    let x1 = width - RIGHT_MARGIN;
    let tmax = shown
        .iter()
        .flat_map(|r| r.hits.iter().map(|h| h.end_s).chain(r.duration_s))
        .fold(0.0, f64::max);
    let xs = Scale::new(0.0, if tmax > 0.0 { tmax } else { 1.0 }, x0, x1);
    let colour = CLASS_COLOURS[0];
    let row_h = 26;
    let top = 56;
    for (i, r) in shown.iter().enumerate() {
        let y = top + i as i32 * row_h;
        let bar = (y + 11, y + 23);
        if i % 2 == 0 {
            pic.rect(LEFT_MARGIN, y, x1, y + row_h, Rgba::grey(0xf7));
        }
        pic.text(
            LEFT_MARGIN,
            (bar.0 + bar.1) / 2,
            labels[i].clone(),
            SMALL_SIZE,
            TEXT,
            Align::Left,
        );
        if let Some(d) = r.duration_s {
            pic.rect(
                x0,
                bar.0 + 3,
                xs.px(d).max(x0 + 1),
                bar.1 - 3,
                Rgba::grey(0xcc),
            );
        }
        let mut hits: Vec<&TimelineHit> = r.hits.iter().collect();
        hits.sort_by(|a, b| a.start_s.total_cmp(&b.start_s).then(a.rank.cmp(&b.rank)));
        let mut label_end = i32::MIN;
        for h in hits {
            let a = if smax > smin && h.score.is_finite() {
                0.3 + 0.7 * (h.score - smin) / (smax - smin)
            } else {
                1.0
            };
            let (ha, hb) = (xs.px(h.start_s), xs.px(h.end_s));
            pic.rect(ha, bar.0, hb.max(ha + 2), bar.1, colour.alpha(a));
            let text = format!("#{}", h.rank);
            if ha >= label_end {
                pic.text(ha, y + 5, text.clone(), 10.0, TEXT, Align::Left);
                label_end = ha + text_width(&text, 10.0) + 4;
            }
        }
    }
    let mut bottom = top + shown.len() as i32 * row_h;
    if rows.len() > shown.len() {
        pic.text(
            LEFT_MARGIN,
            bottom + 10,
            format!("… and {} more documents", rows.len() - shown.len()),
            SMALL_SIZE,
            MUTED,
            Align::Left,
        );
        bottom += 20;
    }
    x_axis(&mut pic, xs, bottom + 4, "time (s)", false);
    pic.set_height((bottom + 48) as u32);
    let l = pic.layout_mut();
    l.plots = vec![PixelRect {
        x0,
        y0: top,
        x1,
        y1: bottom,
    }];
    l.x_range = (0.0, tmax);
    Ok(pic)
}
