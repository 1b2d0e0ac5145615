//! The pictures, one function each, from plain data to PNG bytes.

use std::iter::once;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::colour::viridis;
use super::{HistoryData, Limits, PlotError, ScratchData, SurfaceData};
use crate::post::grooves::Along;
use crate::post::topography::Topography;

/// DejaVu Sans, bundled (licence: assets/fonts/LICENSE-DejaVu.txt).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
/// The family plotters asks for by default, served by the bundled font.
const FAMILY: &str = "sans-serif";

/// Series colours (the usual ten-colour qualitative palette of plotting tools).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const COPPER: RGBColor = RGBColor(184, 115, 51);
const GRID: RGBColor = RGBColor(225, 225, 225);

type Drawn = Result<(), Box<dyn std::error::Error>>;
type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn fonts() -> Result<(), PlotError> {
    static LOADED: OnceLock<bool> = OnceLock::new();
    if *LOADED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok()) {
        Ok(())
    } else {
        Err(PlotError::Draw {
            picture: "any picture".into(),
            why: "the bundled font DejaVu Sans does not load".into(),
        })
    }
}

/// Draw with `f` on a white canvas of `size` pixels and encode it as an 8-bit RGB PNG.
fn render(
    picture: &str,
    size: (u32, u32),
    f: impl FnOnce(&Area<'_>) -> Drawn,
) -> Result<Vec<u8>, PlotError> {
    fonts()?;
    let failed = |why: String| PlotError::Draw {
        picture: picture.to_string(),
        why,
    };
    let (w, h) = size;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
        f(&root).map_err(|e| failed(e.to_string()))?;
        root.present().map_err(|e| failed(e.to_string()))?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Default);
        enc.set_filter(png::FilterType::Sub);
        let mut writer = enc.write_header().map_err(|e| failed(e.to_string()))?;
        writer
            .write_image_data(&rgb)
            .map_err(|e| failed(e.to_string()))?;
    }
    Ok(png_bytes)
}

/// [lo, hi] of the finite values, widened by `pad` of the span on each side (and to a
/// non-empty range); `given` wins.
fn range(values: impl Iterator<Item = f64>, pad: f64, given: Option<[f64; 2]>) -> (f64, f64) {
    if let Some([a, b]) = given {
        return (a, b);
    }
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1.0) * 1e-3
    };
    (lo - pad * span, hi + pad * span)
}

/// A tick label with `digits` decimals, never "-0.0".
fn tick(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// Decimals for ticks about `span` / 10 apart.
fn digits(span: f64) -> usize {
    (-(0.1 * span.abs()).log10().floor()).clamp(0.0, 6.0) as usize
}

fn font(size: u32) -> FontDesc<'static> {
    (FAMILY, size).into_font()
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series legend of every picture: a light box at `position`, labels of `size` px.
fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    size: u32,
) -> Drawn
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .label_font(font(size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

/// A label at `at` (chart coordinates), shifted by `shift` pixels.
fn label(
    chart: &mut Chart<'_, '_>,
    text: String,
    at: (f64, f64),
    shift: (i32, i32),
    size: u32,
    colour: RGBColor,
) -> Drawn {
    let element = EmptyElement::at(at) + Text::new(text, shift, font(size).color(&colour));
    chart.draw_series(once(element))?;
    Ok(())
}

/// A chart over `x` × `y` on the whole of `root` with a caption, grid lines and axis
/// titles: the frame of forces.png and profile.png.
fn framed<'a, 'b>(
    root: &'a Area<'b>,
    caption: String,
    (x, y): ((f64, f64), (f64, f64)),
    (x_desc, y_desc): (&str, &str),
) -> Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, font(24))
        .margin(18)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| tick(*v, digits(x.1 - x.0)))
        .y_label_formatter(&|v| tick(*v, digits(y.1 - y.0)))
        .label_style(font(18))
        .axis_desc_style(font(20))
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .draw()?;
    Ok(chart)
}

/// forces.png: L, F and the lateral force against the sliding distance; the descent
/// shaded, the averaging window shaded with each load's mean (dashed) ± std (band), the
/// numbers of summary.json in the legend.
pub fn forces_png(d: &ScratchData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let s: Vec<f64> = d
        .forces
        .iter()
        .map(|r| 1e3 * d.sliding_distance(r.t_s))
        .collect();
    let loads: [(&str, Vec<f64>); 3] = [
        ("L (normal)", d.forces.iter().map(|r| r.normal_n).collect()),
        (
            "F (tangential)",
            d.forces.iter().map(|r| r.tangential_n).collect(),
        ),
        ("lateral", d.forces.iter().map(|r| r.lateral_n).collect()),
    ];
    let (x0, x1) = range(s.iter().copied(), 0.0, limits.x_mm);
    let shown = |k: usize| s[k] >= x0 && s[k] <= x1;
    let values = loads.iter().flat_map(|(_, v)| {
        v.iter()
            .enumerate()
            .filter(|(k, _)| shown(*k))
            .map(|(_, x)| *x)
    });
    let (y0, y1) = range(values.chain(once(0.0)), 0.08, None);
    let means = d.mean_lines();
    let w = d.window_s.map(|t| 1e3 * d.sliding_distance(t));
    let first = s.iter().copied().fold(0.0, f64::min);
    let title = if d.title.is_empty() {
        format!("Loads on the indenter ({})", d.run_line())
    } else {
        format!("Loads on the indenter: {} ({})", d.title, d.run_line())
    };
    render("forces.png", (1200, 720), |root| {
        let mut chart = framed(
            root,
            title,
            ((x0, x1), (y0, y1)),
            ("sliding distance (mm)", "load (N)"),
        )?;
        if first < 0.0 {
            let band = [(first.max(x0), y0), (0.0_f64.min(x1), y1)];
            chart.draw_series(once(Rectangle::new(band, PALETTE[3].mix(0.10).filled())))?;
            label(
                &mut chart,
                "descent".into(),
                (first.max(x0), y1),
                (4, 6),
                17,
                PALETTE[3],
            )?;
        }
        let window = [(w[0], y0), (w[1], y1)];
        chart.draw_series(once(Rectangle::new(window, BLACK.mix(0.06).filled())))?;
        label(
            &mut chart,
            "averaging window (mean ± std)".into(),
            (w[0], y1),
            (6, 6),
            17,
            RGBColor(80, 80, 80),
        )?;
        for (k, &(m, sd)) in means.iter().enumerate() {
            if m.is_finite() && sd.is_finite() {
                let band = [(w[0], m - sd), (w[1], m + sd)];
                chart.draw_series(once(Rectangle::new(band, PALETTE[k].mix(0.22).filled())))?;
            }
        }
        for (k, (name, v)) in loads.iter().enumerate() {
            let colour = PALETTE[k];
            let (m, sd) = means[k];
            chart
                .draw_series(LineSeries::new(
                    s.iter().copied().zip(v.iter().copied()),
                    colour.stroke_width(2),
                ))?
                .label(format!("{name}: {m:.3} ± {sd:.3} N"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
        }
        for (k, &(m, _)) in means.iter().enumerate() {
            if m.is_finite() {
                chart.draw_series(DashedLineSeries::new(
                    vec![(w[0], m), (w[1], m)],
                    12,
                    6,
                    PALETTE[k].stroke_width(3),
                ))?;
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, 18)?;
        Ok(())
    })
}

/// The x and y ranges of a height map's cells (mm).
fn map_extent(t: &Topography) -> ((f64, f64), (f64, f64)) {
    let dx = 1e3 * t.dx;
    (
        (1e3 * t.x0 - 0.5 * dx, 1e3 * t.x0 + (t.nx as f64 - 0.5) * dx),
        (1e3 * t.y0 - 0.5 * dx, 1e3 * t.y0 + (t.ny as f64 - 0.5) * dx),
    )
}

/// A dashed white line on a height map from one point to another (mm), labelled at its
/// end.
struct MapLine {
    from: (f64, f64),
    to: (f64, f64),
    label: String,
}

/// topography.png: the residual height map (µm above the undeformed level, x and y in
/// mm at the same scale) with a colour bar and the mid-slide cross-section marked.
pub fn topography_png(d: &ScratchData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let (_, (gy0, gy1)) = map_extent(&d.topography);
    let profile_x = 1e3 * d.profile_x_m;
    let line = MapLine {
        from: (profile_x, gy0),
        to: (profile_x, gy1),
        label: "cross-section (profile.png)".into(),
    };
    height_map_png(&d.topography, d.level_m, &[line], limits)
}

/// topography.png of a general run: the whole surface with each tool's cross-section
/// marked across its groove.
pub fn surface_png(d: &SurfaceData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let lines: Vec<MapLine> = d
        .cuts
        .iter()
        .map(|c| {
            let (at, [a, b]) = (1e3 * c.at_m, c.band_m.map(|v| 1e3 * v));
            let (from, to) = match c.along {
                Along::X => ((at, a), (at, b)),
                Along::Y => ((a, at), (b, at)),
            };
            MapLine {
                from,
                to,
                label: format!("tool {}", c.tool),
            }
        })
        .collect();
    height_map_png(&d.topography, d.level_m, &lines, limits)
}

/// A height map of `t` from `level` with `lines` on it, and a colour bar.
fn height_map_png(
    t: &Topography,
    level: f64,
    lines: &[MapLine],
    limits: &Limits,
) -> Result<Vec<u8>, PlotError> {
    let dx = 1e3 * t.dx;
    let ((gx0, gx1), (gy0, gy1)) = map_extent(t);
    let (x0, x1) = limits.x_mm.map_or((gx0, gx1), |[a, b]| (a, b));
    let heights: Vec<f64> = t.z.iter().map(|z| 1e6 * (z - level)).collect();
    let (lo, hi) = range(heights.iter().copied(), 0.0, limits.z_um);
    // the map's plotting area at one scale for x and y
    let (width, bar, left, bottom, top) = (1400u32, 190u32, 80u32, 64u32, 66u32);
    let plot_w = (width - bar - left - 20) as f64;
    let plot_h = (plot_w * (gy1 - gy0) / (x1 - x0).abs().max(1e-12)).clamp(160.0, 1100.0) as u32;
    let height = plot_h + top + bottom;
    let colour_of = |h: f64| {
        if h.is_finite() {
            let [r, g, b] = viridis((h - lo) / (hi - lo));
            RGBColor(r, g, b)
        } else {
            RGBColor(200, 200, 200)
        }
    };
    render("topography.png", (width, height), |root| {
        let (map, side) = root.split_horizontally(width - bar);
        let mut chart = ChartBuilder::on(&map)
            .caption(
                "Residual topography: height above the undeformed level",
                font(24),
            )
            .margin_top(10)
            .margin_right(20)
            .x_label_area_size(bottom)
            .y_label_area_size(left)
            .build_cartesian_2d(x0..x1, gy0..gy1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x along the scratch (mm)")
            .y_desc("y (mm)")
            .x_label_formatter(&|v| tick(*v, digits(x1 - x0)))
            .y_label_formatter(&|v| tick(*v, digits(gy1 - gy0)))
            .label_style(font(17))
            .axis_desc_style(font(19))
            .draw()?;
        let cells = (0..t.ny).flat_map(|iy| (0..t.nx).map(move |ix| (ix, iy)));
        chart.draw_series(
            cells
                .map(|(ix, iy)| {
                    let (x, y) = (1e3 * t.x0 + ix as f64 * dx, 1e3 * t.y0 + iy as f64 * dx);
                    (x, y, heights[iy * t.nx + ix])
                })
                .filter(|&(x, _, _)| x + 0.5 * dx >= x0.min(x1) && x - 0.5 * dx <= x0.max(x1))
                .map(|(x, y, h)| {
                    let cell = [(x - 0.5 * dx, y - 0.5 * dx), (x + 0.5 * dx, y + 0.5 * dx)];
                    Rectangle::new(cell, colour_of(h).filled())
                }),
        )?;
        for l in lines {
            chart.draw_series(DashedLineSeries::new(
                vec![l.from, l.to],
                10,
                6,
                WHITE.stroke_width(2),
            ))?;
            label(&mut chart, l.label.clone(), l.to, (6, 4), 16, WHITE)?;
        }
        // the colour bar, its scale on the right
        let mut scale = ChartBuilder::on(&side)
            .margin_top(top)
            .margin_bottom(bottom)
            .margin_left(10)
            .margin_right(10)
            .right_y_label_area_size(110)
            .build_cartesian_2d(0.0..1.0, lo..hi)?
            .set_secondary_coord(0.0..1.0, lo..hi);
        let steps = 256;
        scale.draw_series((0..steps).map(|k| {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / steps as f64,
                lo + (hi - lo) * (k + 1) as f64 / steps as f64,
            );
            Rectangle::new([(0.0, a), (1.0, b)], colour_of(0.5 * (a + b)).filled())
        }))?;
        scale
            .configure_secondary_axes()
            .y_desc("height (µm)")
            .y_label_formatter(&|v| tick(*v, digits(hi - lo)))
            .label_style(font(17))
            .axis_desc_style(font(19))
            .draw()?;
        Ok(())
    })
}

/// profile.png: the mid-slide cross-section as a profilometer report: the undeformed
/// level, and the groove depth, width and pile-up of summary.json drawn where they are
/// read.
pub fn profile_png(d: &ScratchData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let title = format!(
        "Cross-section at x = {:.3} mm (mid-slide), heights from the undeformed level ({})",
        1e3 * d.profile_x_m,
        d.run_line()
    );
    render("profile.png", (1200, 650), |root| {
        profile_chart(
            root,
            title,
            &d.profile,
            d.level_m,
            limits,
            "y across the scratch (µm)",
        )
    })
}

/// profile.png of a general run: each tool's cross-section at its mid-slide, one panel
/// per tool (as the scratch's profile.png).
pub fn grooves_png(d: &SurfaceData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let n = d.cuts.len().max(1);
    render("profile.png", (1200, 480 * n as u32), |root| {
        for (area, c) in root.split_evenly((n, 1)).iter().zip(&d.cuts) {
            let (at, across) = match c.along {
                Along::X => ("x", "y"),
                Along::Y => ("y", "x"),
            };
            let title = format!(
                "Tool {}: cross-section at {at} = {:.3} mm (mid-slide), from the undeformed level",
                c.tool,
                1e3 * c.at_m
            );
            let desc = format!("{across} across the groove (µm)");
            profile_chart(area, title, &c.profile, d.level_m, limits, &desc)?;
        }
        Ok(())
    })
}

/// A cross-section as a profilometer report on `root`: the undeformed `level`, and the
/// groove depth, width and pile-up drawn where they are read.
fn profile_chart(
    root: &Area<'_>,
    title: String,
    profile: &[(f64, f64)],
    level: f64,
    limits: &Limits,
    across: &str,
) -> Drawn {
    let pts: Vec<(f64, f64)> = profile
        .iter()
        .filter(|p| p.1.is_finite())
        .map(|&(y, z)| (1e6 * y, 1e6 * (z - level)))
        .collect();
    let (x0, x1) = range(pts.iter().map(|p| p.0), 0.0, None);
    let (z0, z1) = range(pts.iter().map(|p| p.1).chain(once(0.0)), 0.25, limits.z_um);
    let marks = Topography::groove_marks(profile, level);
    {
        let mut chart = framed(root, title, ((x0, x1), (z0, z1)), (across, "height (µm)"))?;
        chart.draw_series(
            AreaSeries::new(pts.iter().copied(), z0, COPPER.mix(0.30))
                .border_style(COPPER.stroke_width(3)),
        )?;
        chart.draw_series(DashedLineSeries::new(
            vec![(x0, 0.0), (x1, 0.0)],
            10,
            6,
            BLACK.mix(0.6).stroke_width(2),
        ))?;
        label(
            &mut chart,
            "undeformed level".into(),
            (x0, 0.0),
            (8, -24),
            17,
            RGBColor(60, 60, 60),
        )?;
        let Some(m) = marks else {
            return Ok(());
        };
        let g = m.groove(level);
        let um = |v: f64| 1e6 * v;
        // depth: from the level down to the bottom
        let (yb, zb) = (um(m.bottom.0), um(m.bottom.1 - level));
        let depth_colour = PALETTE[0];
        chart.draw_series(LineSeries::new(
            vec![(yb, 0.0), (yb, zb)],
            depth_colour.stroke_width(3),
        ))?;
        chart.draw_series(once(Circle::new((yb, zb), 5, depth_colour.filled())))?;
        label(
            &mut chart,
            format!("depth {:.2} µm", um(g.depth_m)),
            (yb, zb),
            (10, 4),
            18,
            depth_colour,
        )?;
        // width: between the crossings of the level
        let (yl, yr) = (um(m.left_y), um(m.right_y));
        let width_colour = PALETTE[3];
        let tick = 0.03 * (z1 - z0);
        for y in [yl, yr] {
            chart.draw_series(LineSeries::new(
                vec![(y, -tick), (y, tick)],
                width_colour.stroke_width(3),
            ))?;
        }
        chart.draw_series(LineSeries::new(
            vec![(yl, 0.0), (yr, 0.0)],
            width_colour.stroke_width(3),
        ))?;
        label(
            &mut chart,
            format!("width {:.1} µm", um(g.width_m)),
            (yr, 0.0),
            (10, 8),
            18,
            width_colour,
        )?;
        // pile-up: the higher crest above the level
        let pile_colour = PALETTE[2];
        let crest = if m.crest_left.1 >= m.crest_right.1 {
            m.crest_left
        } else {
            m.crest_right
        };
        let zc = um(crest.1 - level);
        chart.draw_series(DashedLineSeries::new(
            vec![(um(m.crest_left.0), zc), (um(m.crest_right.0), zc)],
            8,
            5,
            pile_colour.stroke_width(2),
        ))?;
        for c in [m.crest_left, m.crest_right] {
            chart.draw_series(once(Circle::new(
                (um(c.0), um(c.1 - level)),
                5,
                pile_colour.filled(),
            )))?;
        }
        label(
            &mut chart,
            format!(
                "pile-up {:.2} µm, crests {:.1} µm apart",
                um(g.pileup_m),
                um(g.crest_distance_m)
            ),
            (0.5 * um(m.crest_left.0 + m.crest_right.0), zc),
            (-150, -28),
            18,
            pile_colour,
        )?;
        Ok(())
    }
}

/// history.png: a general run's energies and, if it has tools, the tools' force
/// components against time (µs).
pub fn history_png(d: &HistoryData, limits: &Limits) -> Result<Vec<u8>, PlotError> {
    let t = &d.table;
    let time: Vec<f64> = t.column(t.index("t_s")?).iter().map(|v| 1e6 * v).collect();
    let named = |names: Vec<String>| -> Vec<(String, Vec<f64>)> {
        names
            .into_iter()
            .filter_map(|n| t.index(&n).ok().map(|k| (n, t.column(k))))
            .collect()
    };
    let energies = named(
        t.header
            .iter()
            .filter(|h| h.ends_with("_J"))
            .cloned()
            .collect(),
    );
    let forces = named(
        t.header
            .iter()
            .filter(|h| h.starts_with("tool") && h.ends_with("_N"))
            .cloned()
            .collect(),
    );
    let (x0, x1) = range(time.iter().copied(), 0.0, limits.x_mm);
    let height = if forces.is_empty() { 560 } else { 980 };
    let title = if d.title.is_empty() {
        "History".to_string()
    } else {
        format!("History: {}", d.title)
    };
    let panel = |area: &Area<'_>,
                 caption: Option<String>,
                 unit: &str,
                 series: &[(String, Vec<f64>)]|
     -> Drawn {
        let (y0, y1) = range(
            series
                .iter()
                .flat_map(|(_, v)| v.iter().copied())
                .chain(once(0.0)),
            0.06,
            None,
        );
        let mut b = ChartBuilder::on(area);
        if let Some(c) = caption {
            b.caption(c, font(24));
        }
        let mut chart = b
            .margin(16)
            .x_label_area_size(56)
            .y_label_area_size(100)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("time (µs)")
            .y_desc(unit)
            .label_style(font(17))
            .axis_desc_style(font(19))
            .light_line_style(TRANSPARENT)
            .bold_line_style(GRID)
            .y_label_formatter(&|v| format!("{v:.3e}"))
            .draw()?;
        for (k, (name, v)) in series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    time.iter().copied().zip(v.iter().copied()),
                    colour.stroke_width(2),
                ))?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft, 16)?;
        Ok(())
    };
    render("history.png", (1200, height), |root| {
        if forces.is_empty() {
            return panel(root, Some(title), "energy (J)", &energies);
        }
        let (upper, lower) = root.split_vertically(height / 2);
        panel(&upper, Some(title), "energy (J)", &energies)?;
        panel(
            &lower,
            None,
            "force of the particles on the tool (N)",
            &forces,
        )
    })
}

/// What converge.png draws: the plain numbers of a convergence study (built from its
/// report by `run::converge`), so that the drawing does not depend on the study.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvergeChart {
    pub title: String,
    /// Spacing ratio between successive levels.
    pub ratio: f64,
    /// Roache's safety factor F_s of the band.
    pub safety_factor: f64,
    /// The finest spacing of each level (m), coarsest first.
    pub spacings_m: Vec<f64>,
    pub quantities: Vec<ConvergeSeries>,
}

/// One quantity of a [`ConvergeChart`]: its value per level and its estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvergeSeries {
    pub name: String,
    /// "m" is drawn in µm.
    pub unit: String,
    pub values: Vec<f64>,
    /// The finest level's value, the band U around it and U relative to it.
    pub finest: f64,
    pub band: f64,
    pub relative_band: f64,
    /// Richardson's f∞ and the observed order, where the levels give them.
    pub extrapolated: Option<f64>,
    pub order: Option<f64>,
    pub asymptotic: bool,
}

/// converge.png: one panel per quantity of a convergence study, its value against the
/// spacing Δx of each level, with the Richardson estimate f∞ and the band f₃ ± U drawn at
/// Δx = 0 (and the power law through the three finest levels when they converge
/// monotonically); outside the asymptotic range the band is drawn in red and says so.
pub fn converge_png(r: &ConvergeChart) -> Result<Vec<u8>, PlotError> {
    let panel_h = 480u32;
    let n = r.quantities.len().max(1) as u32;
    let height = panel_h * n;
    let dx: Vec<f64> = r.spacings_m.iter().map(|s| 1e6 * s).collect();
    let x1 = 1.08 * dx.iter().copied().fold(0.0, f64::max);
    let x0 = -0.06 * x1;
    let panel = |area: &Area<'_>, q: &ConvergeSeries| -> Drawn {
        let e = q;
        let (scale, unit) = if q.unit == "m" {
            (1e6, "µm")
        } else {
            (1.0, q.unit.as_str())
        };
        let values: Vec<f64> = q.values.iter().map(|v| scale * v).collect();
        let (finest, band) = (scale * e.finest, scale * e.band);
        let f_inf = e.extrapolated.map(|f| scale * f);
        let ys = values
            .iter()
            .copied()
            .chain([finest - band, finest + band])
            .chain(f_inf);
        let (y0, y1) = range(ys, 0.12, None);
        let caption = if r.title.is_empty() {
            format!("{} against the spacing", q.name)
        } else {
            format!("{} against the spacing: {}", q.name, r.title)
        };
        let mut chart = framed(
            area,
            caption,
            ((x0, x1), (y0, y1)),
            (
                "finest particle spacing Δx (µm)",
                &format!("{} ({unit})", q.name),
            ),
        )?;
        let level_colour = PALETTE[0];
        chart
            .draw_series(LineSeries::new(
                dx.iter().copied().zip(values.iter().copied()),
                level_colour.stroke_width(2),
            ))?
            .label(format!("levels (ratio {:.3})", r.ratio))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], level_colour.stroke_width(3))
            });
        chart.draw_series(
            dx.iter()
                .zip(&values)
                .map(|(&x, &y)| Circle::new((x, y), 5, level_colour.filled())),
        )?;
        if let (Some(p), Some(f)) = (e.order, f_inf) {
            let h3 = dx[dx.len() - 1];
            let c = (finest - f) / h3.powf(p);
            let fit_colour = PALETTE[2];
            let curve: Vec<(f64, f64)> = (0..=100)
                .map(|k| {
                    let h = x1 / 1.08 * k as f64 / 100.0;
                    (h, f + c * h.powf(p))
                })
                .collect();
            chart
                .draw_series(DashedLineSeries::new(
                    curve,
                    10,
                    6,
                    fit_colour.stroke_width(2),
                ))?
                .label(format!("f∞ + C Δx^p, observed order p = {p:.2}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], fit_colour.stroke_width(3))
                });
        }
        let band_colour = if e.asymptotic { BLACK } else { PALETTE[3] };
        if band.is_finite() {
            let (lo, hi) = (finest - band, finest + band);
            let cap = 0.012 * (x1 - x0);
            chart
                .draw_series(once(PathElement::new(
                    vec![(0.0, lo), (0.0, hi)],
                    band_colour.stroke_width(3),
                )))?
                .label(if e.asymptotic {
                    format!(
                        "band f₃ ± U = {finest:.4} ± {band:.4} {unit} (GCI {:.1} %)",
                        100.0 * e.relative_band
                    )
                } else {
                    format!(
                        "not in the asymptotic range: f₃ ± {:.2} × spread = {finest:.4} ± {band:.4} {unit}",
                        r.safety_factor
                    )
                })
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x + 12, y - 8), (x + 12, y + 8)], band_colour.stroke_width(3))
                });
            for y in [lo, hi] {
                chart.draw_series(once(PathElement::new(
                    vec![(-cap, y), (cap, y)],
                    band_colour.stroke_width(3),
                )))?;
            }
        }
        if let Some(f) = f_inf {
            let colour = PALETTE[1];
            chart
                .draw_series(once(TriangleMarker::new((0.0, f), 9, colour.filled())))?
                .label(format!("Richardson f∞ = {f:.4} {unit}"))
                .legend(move |(x, y)| TriangleMarker::new((x + 12, y), 7, colour.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, 17)?;
        Ok(())
    };
    render("converge.png", (1200, height), |root| {
        let areas = root.split_evenly((n as usize, 1));
        for (area, q) in areas.iter().zip(&r.quantities) {
            panel(area, q)?;
        }
        Ok(())
    })
}
