//! Pictures (`relmo::render`): PNGs decode with the announced size and show
//! what the data says where the layout says; SVGs parse as XML and carry the
//! labels as text; the same picture gives the same bytes twice.

mod common;

use relmo::features::{FeatureMatrix, FeatureSet};
use relmo::render::{
    self, curves, feature_matrix, hits_timeline, template, CurveChart, CurveHit, CurveSeries,
    ImageFormat, Options, Picture, TimelineHit, TimelineRow, CLASS_COLOURS,
};
use relmo::templates::MotionTemplate;

/// A decoded 8-bit RGB image.
struct Image {
    w: u32,
    h: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn px(&self, x: i32, y: i32) -> [u8; 3] {
        assert!(
            x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h,
            "({x}, {y}) outside"
        );
        let i = (y as usize * self.w as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn count(&self, c: [u8; 3]) -> usize {
        self.rgb.chunks(3).filter(|p| *p == c).count()
    }
}

fn decode(png_bytes: &[u8]) -> Image {
    let dec = png::Decoder::new(png_bytes);
    let mut reader = dec.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    Image {
        w: info.width,
        h: info.height,
        rgb: buf,
    }
}

fn png_of(p: &Picture) -> Image {
    let bytes = p.to_png().unwrap();
    // RELMO_PICTURES_OUT=/tmp/dir keeps the pictures for a look.
    if let Some(dir) = std::env::var_os("RELMO_PICTURES_OUT") {
        let name = format!(
            "{}-{}x{}.png",
            std::thread::current().name().unwrap_or("t"),
            p.width(),
            p.height()
        );
        std::fs::write(
            std::path::Path::new(&dir).join(name.replace("::", "-")),
            &bytes,
        )
        .unwrap();
    }
    let img = decode(&bytes);
    assert_eq!((img.w, img.h), (p.width(), p.height()));
    img
}

/// All text of an SVG document (it must parse as XML with an `svg` root).
fn svg_texts(p: &Picture) -> Vec<String> {
    let svg = p.to_svg().unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("SVG is XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert_eq!(
        doc.root_element().attribute("width"),
        Some(p.width().to_string().as_str())
    );
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

fn dark(c: [u8; 3]) -> bool {
    c.iter().all(|&v| v < 60)
}

fn light(c: [u8; 3]) -> bool {
    c.iter().all(|&v| v > 200)
}

/// 90 frames at 30 Hz with F17 on in frames 30..60 and F2 on in frame 80 only.
fn matrix() -> FeatureMatrix {
    let set = FeatureSet::standard();
    let rows = (0..90)
        .map(|t| {
            let mut r = 0u64;
            if (30..60).contains(&t) {
                r |= 1 << 16;
            }
            if t == 80 {
                r |= 1 << 1;
            }
            r
        })
        .collect();
    FeatureMatrix::from_rows(30.0, rows, set.mask(), set.mirror_permutation())
}

#[test]
fn feature_matrix_is_dark_exactly_where_features_are_on() {
    let set = FeatureSet::standard();
    let m = matrix();
    let pic = feature_matrix(&m, set, &Options::default()).unwrap();
    assert_eq!(pic.width(), 1000);
    assert!(pic.height() > 500 && pic.height() < 900, "{}", pic.height());
    let img = png_of(&pic);
    let l = pic.layout();
    assert_eq!(l.rows.len(), 39);
    let plot = l.plots[0];
    let x_of = |f: f64| plot.x0 + ((f / 90.0) * (plot.x1 - plot.x0) as f64) as i32;
    // Groups are upper, lower, mix from the top, each in Table 1 order.
    let ids: Vec<u8> = l.rows.iter().map(|r| r.0).collect();
    assert_eq!(ids, (1..=39).collect::<Vec<u8>>());
    assert!(
        l.rows[14].1 - l.rows[13].2 > 10,
        "a gap with a caption between upper and lower"
    );
    for &(id, y0, y1) in &l.rows {
        let y = (y0 + y1) / 2;
        for f in 0..90 {
            let c = img.px(x_of(f as f64 + 0.5), y);
            let on = (id == 17 && (30..60).contains(&f)) || (id == 2 && f == 80);
            if on {
                assert!(dark(c), "F{id} frame {f}: {c:?} should be black");
            } else {
                assert!(light(c), "F{id} frame {f}: {c:?} should be white");
            }
        }
    }
    // The time axis: 90 frames at 30 Hz are 3 s.
    assert_eq!(l.x_range, (0.0, 3.0));
}

#[test]
fn feature_matrix_svg_names_features_groups_and_time() {
    let set = FeatureSet::standard();
    let pic = feature_matrix(&matrix(), set, &Options::default()).unwrap();
    let texts = svg_texts(&pic);
    let f17 = format!("F17 {}", set.feature(17).unwrap().name);
    assert!(texts.contains(&f17), "{f17} in {texts:?}");
    for want in [
        "upper (F1–F14)",
        "lower (F15–F26)",
        "mix (F27–F39)",
        "time (s)",
        "3.0",
    ] {
        assert!(texts.iter().any(|t| t == want), "{want} in {texts:?}");
    }
    assert_eq!(
        texts
            .iter()
            .filter(|t| t.starts_with('F') && t.contains(' '))
            .count(),
        39
    );
    // The SVG's black cells: F17's run and F2's single frame, as rectangles.
    let svg = pic.to_svg().unwrap();
    assert!(
        svg.matches("fill=\"#000000\"").count() >= 2,
        "two black runs"
    );
}

#[test]
fn pictures_are_byte_for_byte_deterministic() {
    let set = FeatureSet::standard();
    let a = feature_matrix(&matrix(), set, &Options::default()).unwrap();
    let b = feature_matrix(&matrix(), set, &Options::default()).unwrap();
    let (pa, pb) = (a.to_png().unwrap(), b.to_png().unwrap());
    assert_eq!(pa, pb);
    assert_eq!(a.to_svg().unwrap(), b.to_svg().unwrap());
    assert_eq!(a.encode(ImageFormat::Png).unwrap(), pa);
    // A different matrix gives different bytes (the comparison can fail).
    let mut rows = matrix().rows().to_vec();
    rows[10] |= 1 << 30;
    let other = FeatureMatrix::from_rows(30.0, rows, set.mask(), set.mirror_permutation());
    let c = feature_matrix(&other, set, &Options::default()).unwrap();
    assert_ne!(c.to_png().unwrap(), pa);
    let ch = chart();
    assert_eq!(
        curves(&ch, &Options::default()).unwrap().to_png().unwrap(),
        curves(&ch, &Options::default()).unwrap().to_png().unwrap()
    );
}

#[test]
fn width_option_sets_the_width_and_bad_values_are_errors() {
    let set = FeatureSet::standard();
    let pic = feature_matrix(
        &matrix(),
        set,
        &Options {
            width: 1600,
            title: Some("t <&>".into()),
        },
    )
    .unwrap();
    assert_eq!(png_of(&pic).w, 1600);
    assert!(
        svg_texts(&pic).contains(&"t <&>".to_string()),
        "titles are escaped, not dropped"
    );
    for w in [0, 399, 4001] {
        let e = feature_matrix(
            &matrix(),
            set,
            &Options {
                width: w,
                title: None,
            },
        )
        .unwrap_err();
        assert!(matches!(e, render::RenderError::Invalid(_)), "{e}");
        assert!(e.to_string().contains("width"), "{e}");
    }
    let bad = FeatureMatrix::from_rows(0.0, vec![0; 3], set.mask(), set.mirror_permutation());
    assert!(feature_matrix(&bad, set, &Options::default()).is_err());
    // An empty motion still draws (an empty matrix), it does not panic.
    let empty = FeatureMatrix::from_rows(30.0, vec![], set.mask(), set.mirror_permutation());
    let p = feature_matrix(&empty, set, &Options::default()).unwrap();
    png_of(&p);
}

#[test]
fn template_shows_grey_values_beside_the_quantised_mt() {
    let set = FeatureSet::standard();
    // F1 (upper), F17 (lower), F30 (mix); 4 columns.
    let t = MotionTemplate::new(
        "Demo class",
        vec![1, 17, 30],
        30.0,
        vec![
            vec![0.0, 1.0, 0.5],
            vec![1.0, 0.0, 0.5],
            vec![0.5, 0.95, 0.0],
            vec![0.05, 0.25, 1.0],
        ],
        vec![1.0, 2.0, 1.0, 1.0],
    )
    .unwrap();
    let pic = template(&t, 0.1, set, &Options::default()).unwrap();
    let img = png_of(&pic);
    let l = pic.layout();
    assert_eq!(l.plots.len(), 2, "real-valued and quantised panels");
    assert!(l.plots[0].x1 < l.plots[1].x0);
    let cell = |panel: usize, id: u8, col: usize| {
        let p = l.plots[panel];
        let &(_, y0, y1) = l.rows.iter().find(|r| r.0 == id).unwrap();
        let w = (p.x1 - p.x0) as f64 / 4.0;
        img.px(p.x0 + (w * (col as f64 + 0.5)) as i32, (y0 + y1) / 2)
    };
    let grey = |v: f64| (255.0 * (1.0 - v)).round() as u8;
    let cases: [(u8, usize, f64); 12] = [
        (1, 0, 0.0),
        (1, 1, 1.0),
        (1, 2, 0.5),
        (1, 3, 0.05),
        (17, 0, 1.0),
        (17, 1, 0.0),
        (17, 2, 0.95),
        (17, 3, 0.25),
        (30, 0, 0.5),
        (30, 1, 0.5),
        (30, 2, 0.0),
        (30, 3, 1.0),
    ];
    for (id, col, v) in cases {
        let g = grey(v);
        assert_eq!(
            cell(0, id, col),
            [g, g, g],
            "real-valued F{id} column {col} = {v}"
        );
        let q = if v <= 0.1 {
            255
        } else if v >= 0.9 {
            0
        } else {
            0x9a
        };
        assert_eq!(
            cell(1, id, col),
            [q, q, q],
            "quantised F{id} column {col} = {v}"
        );
    }
    let texts = svg_texts(&pic);
    assert!(texts.iter().any(|t| t.contains("Demo class")), "{texts:?}");
    assert!(texts.iter().any(|t| t == "don't care"));
    assert!(texts.contains(&format!("F30 {}", set.feature(30).unwrap().name)));
    assert!(
        template(&t, 0.7, set, &Options::default()).is_err(),
        "δ outside [0, 0.5)"
    );
}

fn chart() -> CurveChart {
    let n = 300;
    let a: Vec<f64> = (0..n)
        .map(|i| {
            if i < 20 {
                f64::INFINITY
            } else {
                0.3 + 0.25 * ((i as f64) / 15.0).sin()
            }
        })
        .collect();
    let b: Vec<f64> = (0..n)
        .map(|i| if (140..160).contains(&i) { 0.05 } else { 0.6 })
        .collect();
    CurveChart {
        fps: 30.0,
        series: vec![
            CurveSeries {
                label: "JumpingJack".into(),
                values: a,
            },
            CurveSeries {
                label: "Squat".into(),
                values: b,
            },
        ],
        tau: 0.1,
        hits: vec![
            CurveHit {
                label: "Squat".into(),
                start_frame: 120,
                end_frame: 150,
                cost: 0.05,
            },
            CurveHit {
                label: "JumpingJack".into(),
                start_frame: 40,
                end_frame: 70,
                cost: 0.08,
            },
        ],
    }
}

#[test]
fn curves_draw_each_class_in_its_colour_with_tau_and_hits() {
    let ch = chart();
    let pic = curves(&ch, &Options::default()).unwrap();
    let img = png_of(&pic);
    let c = |i: usize| [CLASS_COLOURS[i].r, CLASS_COLOURS[i].g, CLASS_COLOURS[i].b];
    for i in 0..2 {
        assert!(
            img.count(c(i)) > 200,
            "class {i} colour: {} pixels",
            img.count(c(i))
        );
    }
    // (Class 7 is the grey of the Tableau palette, which axes may share.)
    for i in [2, 3, 4, 5, 6, 8, 9] {
        assert_eq!(img.count(c(i)), 0, "class {i} is not in the chart");
    }
    let l = pic.layout();
    assert_eq!(l.x_range, (0.0, 10.0));
    assert!(l.y_range.1 > 0.55 && l.y_range.1 < 0.7, "{:?}", l.y_range);
    // The Squat lane bar (second lane, below the plot) spans frames 120..=150.
    let plot = l.plots[0];
    let x_of = |f: f64| plot.x0 + ((f / 300.0) * (plot.x1 - plot.x0) as f64) as i32;
    let lane_y = plot.y1 + 10 + 15 + 6;
    assert_eq!(img.px(x_of(135.0), lane_y), c(1));
    assert_ne!(img.px(x_of(60.0), lane_y), c(1));
    let lane0 = plot.y1 + 10 + 6;
    assert_eq!(img.px(x_of(55.0), lane0), c(0));
    let texts = svg_texts(&pic);
    for want in [
        "JumpingJack (1 hit)",
        "Squat (1 hit)",
        "τ = 0.1",
        "time (s)",
        "Δ",
    ] {
        assert!(texts.iter().any(|t| t == want), "{want} in {texts:?}");
    }
}

#[test]
fn curves_reject_bad_inputs_and_survive_empty_ones() {
    let mut ch = chart();
    ch.tau = f64::NAN;
    assert!(curves(&ch, &Options::default()).is_err());
    let mut ch = chart();
    ch.fps = -1.0;
    assert!(curves(&ch, &Options::default()).is_err());
    let empty = CurveChart {
        fps: 30.0,
        series: vec![],
        tau: 0.1,
        hits: vec![],
    };
    png_of(&curves(&empty, &Options::default()).unwrap());
    // Long curves (more frames than pixels) are reduced, not dropped.
    let long = CurveChart {
        fps: 30.0,
        series: vec![CurveSeries {
            label: "x".into(),
            values: (0..100_000).map(|i| (i % 97) as f64 / 97.0).collect(),
        }],
        tau: 0.1,
        hits: vec![],
    };
    let p = curves(&long, &Options::default()).unwrap();
    assert!(p.to_svg().unwrap().len() < 2_000_000);
    assert!(decode(&p.to_png().unwrap()).count([0x1f, 0x77, 0xb4]) > 1000);
}

#[test]
fn hits_timeline_has_one_row_per_document_and_ranks() {
    let rows = vec![
        TimelineRow {
            label: "walk_01.amc".into(),
            duration_s: Some(10.0),
            hits: vec![
                TimelineHit {
                    start_s: 1.0,
                    end_s: 2.0,
                    score: 0.9,
                    rank: 1,
                },
                TimelineHit {
                    start_s: 6.0,
                    end_s: 7.5,
                    score: 0.2,
                    rank: 3,
                },
            ],
        },
        TimelineRow {
            label: "kick_02.bvh".into(),
            duration_s: None,
            hits: vec![TimelineHit {
                start_s: 3.0,
                end_s: 4.0,
                score: 0.5,
                rank: 2,
            }],
        },
    ];
    let pic = hits_timeline(&rows, &Options::default()).unwrap();
    let img = png_of(&pic);
    let l = pic.layout();
    let plot = l.plots[0];
    assert_eq!(l.x_range, (0.0, 10.0));
    let x_of = |s: f64| plot.x0 + ((s / 10.0) * (plot.x1 - plot.x0) as f64) as i32;
    let bar_y = |row: i32| plot.y0 + row * 26 + 17;
    let blue = |c: [u8; 3]| c[2] as i32 > c[0] as i32 + 40;
    // The best hit is opaque blue; the worst is paler; empty time is not blue.
    let best = img.px(x_of(1.5), bar_y(0));
    let worst = img.px(x_of(6.5), bar_y(0));
    assert_eq!(best, [0x1f, 0x77, 0xb4]);
    assert!(
        blue(worst) && worst[0] > best[0],
        "{worst:?} paler than {best:?}"
    );
    assert!(!blue(img.px(x_of(4.5), bar_y(0))));
    assert!(blue(img.px(x_of(3.5), bar_y(1))));
    assert!(!blue(img.px(x_of(1.5), bar_y(1))));
    let texts = svg_texts(&pic);
    for want in [
        "walk_01.amc",
        "kick_02.bvh",
        "#1",
        "#2",
        "#3",
        "3 hits in 2 documents",
    ] {
        assert!(texts.iter().any(|t| t == want), "{want} in {texts:?}");
    }
    let bad = vec![TimelineRow {
        label: "x".into(),
        duration_s: None,
        hits: vec![TimelineHit {
            start_s: 2.0,
            end_s: 1.0,
            score: 0.0,
            rank: 1,
        }],
    }];
    assert!(hits_timeline(&bad, &Options::default()).is_err());
    png_of(&hits_timeline(&[], &Options::default()).unwrap());
}

#[test]
fn real_hdm05_clip_rows_are_dark_only_for_features_that_are_on() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = data.join("hdm05");
    let m = relmo::mocap::io::load_files(
        &dir.join("depositFloorR/HDM_bd_depositFloorR_001_120.amc"),
        Some(&dir.join("HDM_bd.asf")),
        &Default::default(),
    )
    .unwrap()
    .value;
    let st = relmo::mocap::load::standard_trajectories(&m, None).unwrap();
    let set = FeatureSet::standard();
    let f = set.compute(&st);
    let pic = feature_matrix(&f, set, &Options::default()).unwrap();
    let img = png_of(&pic);
    let plot = pic.layout().plots[0];
    let n = f.n_frames();
    let mut seen_on = 0;
    for &(id, y0, y1) in &pic.layout().rows {
        let y = (y0 + y1) / 2;
        let on_frames = (0..n).filter(|&t| f.get(t, id)).count();
        let dark_px = (plot.x0..plot.x1).filter(|&x| dark(img.px(x, y))).count();
        // Frame t covers pixel columns [x0 + t·w / n, x0 + (t + 1)·w / n).
        let w = (plot.x1 - plot.x0) as usize;
        let want: usize = (0..n)
            .filter(|&t| f.get(t, id))
            .map(|t| ((t + 1) * w / n - t * w / n).max(1))
            .sum();
        assert!(
            dark_px.abs_diff(want) <= 2,
            "F{id}: {dark_px} dark pixels, {want} expected ({on_frames} frames on)"
        );
        if on_frames > 0 {
            seen_on += 1;
        }
    }
    assert!(seen_on >= 10, "the clip has many features on: {seen_on}");
}
