//! [`Picture`]: a small display list (rectangles, polylines, circles, text)
//! in integer pixel coordinates, replayed on plotters' SVG or bitmap backend.
//!
//! Every chart of [`super`] is laid out once into a `Picture`; the two output
//! formats come from the same list, so a PNG and an SVG of one chart show the
//! same thing. Text uses the embedded DejaVu Sans (registered with plotters
//! as `sans-serif` on first use), so no system font library is needed and the
//! PNG bytes do not depend on the machine.

use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::RenderError;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font once; `false` when it could not be parsed.
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_TTF).is_ok()
    })
}

fn font(size: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::SansSerif, size, FontStyle::Normal)
}

/// Width in pixels of `text` at font size `size` (an estimate when the font
/// is unavailable).
pub(crate) fn text_width(text: &str, size: f64) -> i32 {
    if font_ready() {
        if let Ok((w, _)) = font(size).box_size(text) {
            return w as i32;
        }
    }
    (text.chars().count() as f64 * size * 0.6).ceil() as i32
}

/// An sRGB colour with opacity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rgba {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
    /// Opacity in [0, 1].
    pub a: f64,
}

impl Rgba {
    /// An opaque colour.
    pub const fn rgb(r: u8, g: u8, b: u8) -> Rgba {
        Rgba { r, g, b, a: 1.0 }
    }

    /// The same colour with opacity `a`.
    pub fn alpha(self, a: f64) -> Rgba {
        Rgba {
            a: a.clamp(0.0, 1.0),
            ..self
        }
    }

    /// A grey level (0 = black, 255 = white).
    pub const fn grey(v: u8) -> Rgba {
        Rgba::rgb(v, v, v)
    }

    fn plotters(self) -> RGBAColor {
        RGBAColor(self.r, self.g, self.b, self.a)
    }
}

/// Horizontal anchor of a text item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Align {
    Left,
    Center,
    Right,
}

#[derive(Debug, Clone, PartialEq)]
enum Item {
    Rect {
        x0: i32,
        y0: i32,
        x1: i32,
        y1: i32,
        fill: Rgba,
    },
    Frame {
        x0: i32,
        y0: i32,
        x1: i32,
        y1: i32,
        color: Rgba,
    },
    Line {
        points: Vec<(i32, i32)>,
        color: Rgba,
        width: u32,
    },
    Circle {
        x: i32,
        y: i32,
        r: i32,
        fill: Rgba,
        outline: Rgba,
    },
    Text {
        x: i32,
        y: i32,
        text: String,
        size: f64,
        color: Rgba,
        align: Align,
    },
}

/// A pixel rectangle: `x0..x1` × `y0..y1` (right and bottom exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// Left edge.
    pub x0: i32,
    /// Top edge.
    pub y0: i32,
    /// Right edge (exclusive).
    pub x1: i32,
    /// Bottom edge (exclusive).
    pub y1: i32,
}

/// Where things are in a [`Picture`], for callers that want to point at
/// parts of it (and for tests that check pixels).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Layout {
    /// The data areas (one per panel), left to right.
    pub plots: Vec<PixelRect>,
    /// Feature rows: `(feature id, top y, bottom y exclusive)`.
    pub rows: Vec<(u8, i32, i32)>,
    /// Time (or column) range shown on the x axis of the plots: `(start, end)`.
    pub x_range: (f64, f64),
    /// Value range of the y axis (curve charts): `(bottom, top)`.
    pub y_range: (f64, f64),
}

/// A finished chart: its size, its display list and its [`Layout`].
/// Encode it with [`Picture::to_png`], [`Picture::to_svg`] or [`Picture::encode`].
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    width: u32,
    height: u32,
    items: Vec<Item>,
    layout: Layout,
}

impl Picture {
    pub(crate) fn new(width: u32, height: u32) -> Picture {
        Picture {
            width,
            height,
            items: Vec::new(),
            layout: Layout::default(),
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Where the plots and rows are.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub(crate) fn layout_mut(&mut self) -> &mut Layout {
        &mut self.layout
    }

    pub(crate) fn set_height(&mut self, height: u32) {
        self.height = height;
    }

    /// Every text item, in drawing order.
    pub fn texts(&self) -> Vec<&str> {
        self.items
            .iter()
            .filter_map(|i| match i {
                Item::Text { text, .. } => Some(text.as_str()),
                _ => None,
            })
            .collect()
    }

    /// A filled rectangle `x0..x1` × `y0..y1` (empty ones are skipped).
    pub(crate) fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, fill: Rgba) {
        if x1 > x0 && y1 > y0 && fill.a > 0.0 {
            self.items.push(Item::Rect {
                x0,
                y0,
                x1,
                y1,
                fill,
            });
        }
    }

    /// A one-pixel outline of `x0..x1` × `y0..y1`.
    pub(crate) fn frame(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, color: Rgba) {
        self.items.push(Item::Frame {
            x0,
            y0,
            x1,
            y1,
            color,
        });
    }

    /// A polyline.
    pub(crate) fn line(&mut self, points: Vec<(i32, i32)>, color: Rgba, width: u32) {
        if points.len() >= 2 {
            self.items.push(Item::Line {
                points,
                color,
                width,
            });
        }
    }

    /// A dashed horizontal line from `x0` to `x1` at `y`.
    pub(crate) fn dashed_hline(&mut self, x0: i32, x1: i32, y: i32, color: Rgba, dash: i32) {
        let mut x = x0;
        while x < x1 {
            let e = (x + dash).min(x1);
            self.line(vec![(x, y), (e, y)], color, 1);
            x += 2 * dash;
        }
    }

    /// A filled circle with an outline.
    pub(crate) fn circle(&mut self, x: i32, y: i32, r: i32, fill: Rgba, outline: Rgba) {
        self.items.push(Item::Circle {
            x,
            y,
            r,
            fill,
            outline,
        });
    }

    /// Text whose vertical centre is at `y`, anchored at `x` by `align`.
    pub(crate) fn text(
        &mut self,
        x: i32,
        y: i32,
        text: impl Into<String>,
        size: f64,
        color: Rgba,
        align: Align,
    ) {
        self.items.push(Item::Text {
            x,
            y,
            text: text.into(),
            size,
            color,
            align,
        });
    }

    fn paint<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        for item in &self.items {
            match item {
                Item::Rect {
                    x0,
                    y0,
                    x1,
                    y1,
                    fill,
                } => {
                    // Filled rectangles cover [x0, x1) × [y0, y1) in both
                    // backends; outlines (below) run through both corners.
                    let style = ShapeStyle {
                        color: fill.plotters(),
                        filled: true,
                        stroke_width: 0,
                    };
                    root.draw(&Rectangle::new([(*x0, *y0), (*x1, *y1)], style))
                        .map_err(err)?
                }
                Item::Frame {
                    x0,
                    y0,
                    x1,
                    y1,
                    color,
                } => {
                    let style = ShapeStyle {
                        color: color.plotters(),
                        filled: false,
                        stroke_width: 1,
                    };
                    root.draw(&Rectangle::new([(*x0, *y0), (x1 - 1, y1 - 1)], style))
                        .map_err(err)?
                }
                Item::Line {
                    points,
                    color,
                    width,
                } => {
                    let style = ShapeStyle {
                        color: color.plotters(),
                        filled: false,
                        stroke_width: *width,
                    };
                    root.draw(&PathElement::new(points.clone(), style))
                        .map_err(err)?
                }
                Item::Circle {
                    x,
                    y,
                    r,
                    fill,
                    outline,
                } => {
                    root.draw(&Circle::new(
                        (*x, *y),
                        *r,
                        ShapeStyle {
                            color: fill.plotters(),
                            filled: true,
                            stroke_width: 0,
                        },
                    ))
                    .map_err(err)?;
                    root.draw(&Circle::new(
                        (*x, *y),
                        *r,
                        ShapeStyle {
                            color: outline.plotters(),
                            filled: false,
                            stroke_width: 1,
                        },
                    ))
                    .map_err(err)?
                }
                Item::Text {
                    x,
                    y,
                    text,
                    size,
                    color,
                    align,
                } => {
                    let h = match align {
                        Align::Left => HPos::Left,
                        Align::Center => HPos::Center,
                        Align::Right => HPos::Right,
                    };
                    let style = font(*size)
                        .color(&color.plotters())
                        .pos(Pos::new(h, VPos::Center));
                    root.draw(&Text::new(text.clone(), (*x, *y), style))
                        .map_err(err)?
                }
            }
        }
        root.present().map_err(err)?;
        Ok(())
    }

    /// The picture as an SVG document (text stays text, in `sans-serif`).
    pub fn to_svg(&self) -> Result<String, RenderError> {
        if !font_ready() {
            return Err(RenderError::Font);
        }
        let mut out = String::new();
        {
            let root =
                SVGBackend::with_string(&mut out, (self.width, self.height)).into_drawing_area();
            self.paint(&root).map_err(RenderError::Draw)?;
        }
        Ok(out)
    }

    /// The picture as a PNG (8-bit RGB), rendered with the embedded font.
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        if !font_ready() {
            return Err(RenderError::Font);
        }
        let (w, h) = (self.width, self.height);
        let mut rgb = vec![255u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.paint(&root).map_err(RenderError::Draw)?;
        }
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::Default);
            let mut writer = enc
                .write_header()
                .map_err(|e| RenderError::Encode(e.to_string()))?;
            writer
                .write_image_data(&rgb)
                .map_err(|e| RenderError::Encode(e.to_string()))?;
        }
        Ok(out)
    }

    /// The picture in `format`.
    pub fn encode(&self, format: super::ImageFormat) -> Result<Vec<u8>, RenderError> {
        match format {
            super::ImageFormat::Png => self.to_png(),
            super::ImageFormat::Svg => self.to_svg().map(String::into_bytes),
        }
    }
}
