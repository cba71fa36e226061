//! Feature-row pictures: a motion's feature matrix and a motion template
//! (real-valued and quantised, as the paper's Fig. 21).

use super::picture::{text_width, Align, Picture, PixelRect};
use super::{
    check_fps, x_axis, Options, RenderError, Rgba, Scale, LABEL_SIZE, LEFT_MARGIN, MUTED,
    SMALL_SIZE, TEXT,
};
use crate::features::{FeatureMatrix, FeatureSet, SubIndex};
use crate::templates::{quantize_value, MotionTemplate, Quantized};

const ROW_H: i32 = 14;
const GROUP_HEADER_H: i32 = 18;
const GROUP_GAP: i32 = 6;
const TOP: i32 = 62;
const RIGHT_MARGIN: i32 = 24;
const GRID: Rgba = Rgba::grey(0xd0);
const OFF: Rgba = Rgba::rgb(0xff, 0xff, 0xff);
const ON: Rgba = Rgba::rgb(0, 0, 0);
/// The "don't care" (0.5) cells of a quantised template.
pub(crate) const DONT_CARE: Rgba = Rgba::grey(0x9a);

/// One group of rows: its caption and its feature ids in display order.
struct Group {
    caption: String,
    ids: Vec<u8>,
}

/// Groups `ids` by sub-index (upper, lower, mix, then features the set does
/// not know), keeping their order inside each group.
fn groups(ids: &[u8], set: &FeatureSet) -> Vec<Group> {
    let mut out = Vec::new();
    for s in SubIndex::ALL {
        let g: Vec<u8> = ids
            .iter()
            .copied()
            .filter(|&id| set.feature(id).is_some_and(|d| d.sub_index == s))
            .collect();
        if !g.is_empty() {
            let (lo, hi) = (g.iter().min().unwrap(), g.iter().max().unwrap());
            let range = if lo == hi {
                format!("F{lo}")
            } else {
                format!("F{lo}–F{hi}")
            };
            out.push(Group {
                caption: format!("{} ({range})", s.name()),
                ids: g,
            });
        }
    }
    let other: Vec<u8> = ids
        .iter()
        .copied()
        .filter(|&id| set.feature(id).is_none())
        .collect();
    if !other.is_empty() {
        out.push(Group {
            caption: "other".into(),
            ids: other,
        });
    }
    out
}

fn row_label(id: u8, set: &FeatureSet) -> String {
    match set.feature(id) {
        Some(d) => format!("F{id} {}", d.name),
        None => format!("F{id}"),
    }
}

/// Draws group captions and row labels from `top`; returns the rows
/// `(id, y0, y1)` and the y below the last row. Each group's rows get a grid
/// background from `x0` to `x1` (several panels: pass their union).
fn feature_rows(
    pic: &mut Picture,
    ids: &[u8],
    set: &FeatureSet,
    label_x: i32,
    panels: &[(i32, i32)],
    top: i32,
) -> (Vec<(u8, i32, i32)>, i32) {
    let mut y = top;
    let mut rows = Vec::new();
    for (gi, g) in groups(ids, set).into_iter().enumerate() {
        if gi > 0 {
            y += GROUP_GAP;
        }
        pic.text(
            label_x,
            y + GROUP_HEADER_H / 2,
            g.caption,
            LABEL_SIZE,
            MUTED,
            Align::Left,
        );
        y += GROUP_HEADER_H;
        let block_y0 = y;
        let block_y1 = y + ROW_H * g.ids.len() as i32;
        for &(x0, x1) in panels {
            pic.rect(x0 - 1, block_y0 - 1, x1 + 1, block_y1, GRID);
        }
        for id in g.ids {
            pic.text(
                label_x + 8,
                y + ROW_H / 2,
                row_label(id, set),
                SMALL_SIZE,
                TEXT,
                Align::Left,
            );
            rows.push((id, y, y + ROW_H - 1));
            y += ROW_H;
        }
    }
    (rows, y)
}

fn label_width(ids: &[u8], set: &FeatureSet) -> i32 {
    let rows = ids
        .iter()
        .map(|&id| text_width(&row_label(id, set), SMALL_SIZE) + 8)
        .max()
        .unwrap_or(0);
    let heads = groups(ids, set)
        .iter()
        .map(|g| text_width(&g.caption, LABEL_SIZE))
        .max()
        .unwrap_or(0);
    rows.max(heads) + 12
}

fn title(pic: &mut Picture, opts: &Options, default: String, subtitle: &str) {
    super::draw_title(pic, opts, || default);
    pic.text(LEFT_MARGIN, 38, subtitle, SMALL_SIZE, MUTED, Align::Left);
}

fn fmt_hz(fps: f64) -> String {
    if (fps - fps.round()).abs() < 1e-6 {
        format!("{fps:.0}")
    } else {
        format!("{fps:.2}")
    }
}

/// A motion's feature matrix: one row per feature of `m` (Table 1 order,
/// grouped upper / lower / mix, labelled `F<id> <name>` from `set`), one
/// column per frame, black where the feature is on; x axis in seconds from
/// `start_s` (the time of the first row, e.g. when `m` is a range cut from
/// a longer motion).
pub fn feature_matrix(
    m: &FeatureMatrix,
    set: &FeatureSet,
    opts: &Options,
) -> Result<Picture, RenderError> {
    feature_matrix_from(m, set, 0.0, opts)
}

/// [`feature_matrix`] with the time axis starting at `start_s`.
pub fn feature_matrix_from(
    m: &FeatureMatrix,
    set: &FeatureSet,
    start_s: f64,
    opts: &Options,
) -> Result<Picture, RenderError> {
    opts.check()?;
    check_fps(m.fps())?;
    if !start_s.is_finite() {
        return Err(RenderError::Invalid(format!(
            "start time {start_s} is not finite"
        )));
    }
    let ids: Vec<u8> = m.feature_ids().collect();
    let width = opts.width as i32;
    let mut pic = Picture::new(opts.width, 100);
    let n = m.n_frames();
    let dur = n as f64 / m.fps();
    title(
        &mut pic,
        opts,
        format!(
            "relational features: {n} frames at {} Hz ({dur:.2} s)",
            fmt_hz(m.fps())
        ),
        "black = feature on, white = off",
    );
    let x0 = LEFT_MARGIN + label_width(&ids, set);
    let x1 = width - RIGHT_MARGIN;
    if x1 - x0 < 100 {
        return Err(RenderError::Invalid(format!(
            "width {} leaves no room for the matrix beside the labels",
            opts.width
        )));
    }
    let (rows, bottom) = feature_rows(&mut pic, &ids, set, LEFT_MARGIN, &[(x0, x1)], TOP);
    // Frame f covers [x(f), x(f + 1)).
    let xf = |f: usize| -> i32 {
        if n == 0 {
            x0
        } else {
            x0 + ((f as i64 * (x1 - x0) as i64) / n as i64) as i32
        }
    };
    for &(id, y0, y1) in &rows {
        pic.rect(x0, y0, x1, y1, OFF);
        let bit = 1u64 << (id - 1);
        let mut t = 0;
        while t < n {
            if m.row(t) & bit == 0 {
                t += 1;
                continue;
            }
            let s = t;
            while t < n && m.row(t) & bit != 0 {
                t += 1;
            }
            let (a, b) = (xf(s), xf(t));
            pic.rect(a, y0, b.max(a + 1), y1, ON);
        }
    }
    let scale = Scale::new(start_s, start_s + dur.max(1.0 / m.fps()), x0, x1);
    x_axis(&mut pic, scale, bottom + 4, "time (s)", false);
    pic.set_height((bottom + 48) as u32);
    let l = pic.layout_mut();
    l.plots = vec![PixelRect {
        x0,
        y0: TOP,
        x1,
        y1: bottom,
    }];
    l.rows = rows;
    l.x_range = (start_s, start_s + dur);
    Ok(pic)
}

/// A motion template as the paper's Fig. 21: left the real-valued MT in grey
/// levels (0 white … 1 black), right the MT quantised with `delta` (0 white,
/// 1 black, "don't care" mid-grey). Rows are the template's features grouped
/// by sub-index, columns its K aligned time steps.
pub fn template(
    t: &MotionTemplate,
    delta: f64,
    set: &FeatureSet,
    opts: &Options,
) -> Result<Picture, RenderError> {
    opts.check()?;
    if !(0.0..0.5).contains(&delta) {
        return Err(RenderError::Invalid(format!(
            "delta {delta} must be in [0, 0.5)"
        )));
    }
    let ids = t.features().to_vec();
    let width = opts.width as i32;
    let mut pic = Picture::new(opts.width, 100);
    let k = t.len();
    let secs: f64 = t.weights().iter().sum::<f64>() / t.fps();
    title(
        &mut pic,
        opts,
        format!(
            "motion template \u{201c}{}\u{201d}: {} features × {k} columns (≈ {secs:.2} s)",
            super::ellipsize(t.name(), 60),
            ids.len()
        ),
        "",
    );
    let x0 = LEFT_MARGIN + label_width(&ids, set);
    let x1 = width - RIGHT_MARGIN;
    let gap = 28;
    let pw = (x1 - x0 - gap) / 2;
    if pw < 80 {
        return Err(RenderError::Invalid(format!(
            "width {} leaves no room for two panels beside the labels",
            opts.width
        )));
    }
    let panels = [(x0, x0 + pw), (x1 - pw, x1)];
    // Panel captions and the legend of the quantised panel share the subtitle line.
    pic.text(
        panels[0].0,
        38,
        "real-valued: grey = fraction of examples on (black = 1)",
        SMALL_SIZE,
        MUTED,
        Align::Left,
    );
    let (qx, qy) = (panels[1].0, 38);
    let mut x = qx;
    let caption = format!("quantised, δ = {delta}:");
    pic.text(x, qy, caption.clone(), SMALL_SIZE, MUTED, Align::Left);
    x += text_width(&caption, SMALL_SIZE) + 8;
    for (c, name) in [(OFF, "0"), (ON, "1"), (DONT_CARE, "don't care")] {
        pic.rect(x, qy - 5, x + 11, qy + 6, c);
        pic.frame(x, qy - 5, x + 11, qy + 6, MUTED);
        x += 15;
        pic.text(x, qy, name, SMALL_SIZE, MUTED, Align::Left);
        x += text_width(name, SMALL_SIZE) + 12;
    }
    let (rows, bottom) = feature_rows(&mut pic, &ids, set, LEFT_MARGIN, &panels, TOP);
    let q = t.quantize(delta);
    let f = ids.len();
    let values = t.values();
    for (pi, &(px0, px1)) in panels.iter().enumerate() {
        let xc = |c: usize| px0 + ((c as i64 * (px1 - px0) as i64) / k.max(1) as i64) as i32;
        for &(id, y0, y1) in &rows {
            let r = ids.iter().position(|&i| i == id).unwrap_or(0);
            let colour = |c: usize| {
                let v = values[c * f + r];
                if pi == 0 {
                    Rgba::grey((255.0 * (1.0 - v.clamp(0.0, 1.0))).round() as u8)
                } else {
                    match q.get(id, c).unwrap_or_else(|| quantize_value(v, delta)) {
                        Quantized::Zero => OFF,
                        Quantized::One => ON,
                        Quantized::Gray => DONT_CARE,
                    }
                }
            };
            // Runs of equal cells are one rectangle (smaller SVGs).
            let mut c = 0;
            while c < k {
                let col = colour(c);
                let start = c;
                while c < k && colour(c) == col {
                    c += 1;
                }
                let (a, b) = (xc(start), xc(c));
                pic.rect(a, y0, b.max(a + 1), y1, col);
            }
        }
        let scale = Scale::new(0.0, k as f64, px0, px1);
        x_axis(
            &mut pic,
            scale,
            bottom + 4,
            "template column (aligned time, ≈ 30 Hz frames)",
            true,
        );
    }
    pic.set_height((bottom + 48) as u32);
    let l = pic.layout_mut();
    l.plots = panels
        .iter()
        .map(|&(a, b)| PixelRect {
            x0: a,
            y0: TOP,
            x1: b,
            y1: bottom,
        })
        .collect();
    l.rows = rows;
    l.x_range = (0.0, k as f64);
    Ok(pic)
}
