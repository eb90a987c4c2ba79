//! SVG figures in the style of the paper's Figs. 6–8 (plotters, SVG backend: no fonts, no system
//! library).
//!
//! Every function takes plain data and returns the SVG document as a `String`; writing it to disk is
//! the caller's business, so figures can be tested without a filesystem.

use plotters::prelude::*;

/// Why a figure could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FigureError {
    /// There is nothing finite to plot.
    #[error("figure `{figure}`: no finite data to plot")]
    NoData {
        /// Which figure.
        figure: &'static str,
    },
    /// plotters refused to draw.
    #[error("figure `{figure}`: drawing failed: {message}")]
    Draw {
        /// Which figure.
        figure: &'static str,
        /// plotters' message.
        message: String,
    },
}

/// One labelled time series.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Legend label.
    pub label: String,
    /// (x, y) points, e.g. (time s, stiffness kPa).
    pub points: Vec<(f64, f64)>,
}

/// One labelled bar with an optional ± error.
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Category label (e.g. a location name).
    pub label: String,
    /// Bar height.
    pub value: f64,
    /// Half-width of the error bar (e.g. one standard deviation), if any.
    pub error: Option<f64>,
}

/// One labelled point of a scatter plot.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledPoint {
    /// Point label (drawn beside it).
    pub label: String,
    /// x value.
    pub x: f64,
    /// y value.
    pub y: f64,
}

const WIDTH_PX: u32 = 900;
const HEIGHT_PX: u32 = 520;

fn palette(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    COLOURS[i % COLOURS.len()]
}

/// The finite range of `values`, widened so that a flat series still gets an axis.
fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(hi.abs().max(1e-9) * 1e-3);
    Some((lo - pad, hi + pad))
}

fn draw_err(figure: &'static str) -> impl Fn(String) -> FigureError {
    move |message| FigureError::Draw { figure, message }
}

/// Our chart on a white `root`: the title, margins and label areas every figure shares, on
/// `x` × `y` (f64 ranges).
fn chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    err: &impl Fn(String) -> FigureError,
) -> Result<
    ChartContext<
        'a,
        SVGBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    FigureError,
> {
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(e.to_string()))
}

/// Stiffness (or any y) traces against time, with an optional dotted horizontal reference line (the
/// static stiffness), as in the paper's Fig. 6.
pub fn traces_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    traces: &[Trace],
    reference: Option<(&str, f64)>,
) -> Result<String, FigureError> {
    const FIGURE: &str = "traces";
    let err = draw_err(FIGURE);
    let all = || traces.iter().flat_map(|t| t.points.iter());
    let (x0, x1) = span(all().map(|p| p.0)).ok_or(FigureError::NoData { figure: FIGURE })?;
    let ys = all().map(|p| p.1).chain(reference.map(|r| r.1));
    let (y0, y1) = span(ys).ok_or(FigureError::NoData { figure: FIGURE })?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
        let mut chart = chart(&root, title, x0..x1, y0..y1, &err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, trace) in traces.iter().enumerate() {
            let colour = palette(i);
            let points: Vec<(f64, f64)> = trace
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                .map_err(|e| err(e.to_string()))?
                .label(trace.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        if let Some((label, value)) = reference {
            let style = BLACK.stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, value), (x1, value)],
                    3,
                    6,
                    style,
                ))
                .map_err(|e| err(e.to_string()))?
                .label(label.to_owned())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

/// A bar chart with optional error bars, as in the paper's Fig. 7.
pub fn bars_svg(title: &str, y_label: &str, bars: &[Bar]) -> Result<String, FigureError> {
    const FIGURE: &str = "bars";
    let err = draw_err(FIGURE);
    let finite: Vec<&Bar> = bars.iter().filter(|b| b.value.is_finite()).collect();
    if finite.is_empty() {
        return Err(FigureError::NoData { figure: FIGURE });
    }
    let extents = finite.iter().flat_map(|b| {
        let e = b.error.filter(|e| e.is_finite()).unwrap_or(0.0).abs();
        [b.value - e, b.value + e, 0.0]
    });
    let (y0, y1) = span(extents).ok_or(FigureError::NoData { figure: FIGURE })?;
    let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
        let mut chart = chart(&root, title, -0.5..(bars.len() as f64 - 0.5), y0..y1, &err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(bars.len().max(1))
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(y_label)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, bar) in bars.iter().enumerate() {
            if !bar.value.is_finite() {
                continue;
            }
            let x = i as f64;
            let colour = palette(i);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.35, 0.0), (x + 0.35, bar.value)],
                    colour.mix(0.8).filled(),
                )))
                .map_err(|e| err(e.to_string()))?;
            if let Some(e) = bar.error.filter(|e| e.is_finite()) {
                let (lo, hi) = (bar.value - e.abs(), bar.value + e.abs());
                let whisker = vec![
                    PathElement::new(vec![(x, lo), (x, hi)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(x - 0.1, lo), (x + 0.1, lo)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(x - 0.1, hi), (x + 0.1, hi)], BLACK.stroke_width(1)),
                ];
                chart.draw_series(whisker).map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

/// A labelled scatter plot, as in the paper's Fig. 8 (variance against magnitude difference).
pub fn scatter_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[LabelledPoint],
) -> Result<String, FigureError> {
    const FIGURE: &str = "scatter";
    let err = draw_err(FIGURE);
    let finite: Vec<&LabelledPoint> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    let (x0, x1) =
        span(finite.iter().map(|p| p.x)).ok_or(FigureError::NoData { figure: FIGURE })?;
    let (y0, y1) =
        span(finite.iter().map(|p| p.y)).ok_or(FigureError::NoData { figure: FIGURE })?;
    let (x0, x1) = (x0 - (x1 - x0) * 0.1, x1 + (x1 - x0) * 0.2);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
        let mut chart = chart(&root, title, x0..x1, y0..y1, &err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, p) in finite.iter().enumerate() {
            let colour = palette(i);
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((p.x, p.y))
                        + Circle::new((0, 0), 5, colour.filled())
                        + Text::new(p.label.clone(), (8, -8), ("sans-serif", 14)),
                ))
                .map_err(|e| err(e.to_string()))?;
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(label: &str, scale: f64) -> Trace {
        Trace {
            label: label.to_owned(),
            points: (0..50)
                .map(|i| {
                    (
                        f64::from(i) * 0.12,
                        scale * (1.0 + f64::from(i).sin() * 0.1),
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn traces_are_drawn_with_their_labels_and_a_dashed_reference() {
        let svg = traces_svg(
            "Stiffness, nodule-12",
            "time (s)",
            "E (kPa)",
            &[trace("trial 1", 40.0), trace("trial 2", 42.0)],
            Some(("static", 41.0)),
        )
        .unwrap();
        assert!(svg.starts_with("<svg"));
        for needle in [
            "trial 1",
            "trial 2",
            "static",
            "Stiffness, nodule-12",
            "E (kPa)",
        ] {
            assert!(svg.contains(needle), "missing {needle}");
        }
        assert!(
            svg.matches("<polyline").count() >= 2,
            "one polyline per trace"
        );
    }

    #[test]
    fn nothing_finite_is_a_typed_error_not_a_panic() {
        let empty = Trace {
            label: "x".into(),
            points: vec![(f64::NAN, 1.0)],
        };
        assert_eq!(
            traces_svg("t", "x", "y", &[empty], None),
            Err(FigureError::NoData { figure: "traces" })
        );
        assert_eq!(
            bars_svg("t", "y", &[]),
            Err(FigureError::NoData { figure: "bars" })
        );
        assert_eq!(
            scatter_svg("t", "x", "y", &[]),
            Err(FigureError::NoData { figure: "scatter" })
        );
    }

    #[test]
    fn bars_and_scatter_carry_every_label() {
        let bars: Vec<Bar> = ["none", "nodule-3", "nodule-15"]
            .iter()
            .enumerate()
            .map(|(i, l)| Bar {
                label: (*l).to_owned(),
                value: i as f64 + 1.0,
                error: Some(0.2),
            })
            .collect();
        let svg = bars_svg("variance", "kPa²", &bars).unwrap();
        assert!(bars.iter().all(|b| svg.contains(&b.label)));
        let points: Vec<LabelledPoint> = bars
            .iter()
            .map(|b| LabelledPoint {
                label: b.label.clone(),
                x: b.value,
                y: -b.value,
            })
            .collect();
        let svg = scatter_svg("fig 8", "variance", "difference", &points).unwrap();
        assert!(points.iter().all(|p| svg.contains(&p.label)));
        assert_eq!(svg.matches("<circle").count(), 3);
    }
}
