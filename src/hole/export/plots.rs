//! The report's plots as inline SVG, drawn with plotters' SVG backend: plan view with the
//! 2-sigma horizontal ellipses, vertical section, inclination and azimuth against depth with
//! ±2σ bars (runs overlaid), and S per station against its threshold. A big hole's series are
//! thinned to their shape and extremes first (`decimate.rs`), so a plot's size is bounded.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::decimate::{self, ELLIPSE_BUCKETS, PLOT_BUCKETS};
use crate::hole::angles::wrap_180;
use crate::hole::survey::{HoleSurvey, RunSurvey, SurveyStation};

const WIDTH: u32 = 600;
const HEIGHT: u32 = 440;
const COLOURS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type Failure = Box<dyn std::error::Error>;

fn colour(k: usize) -> RGBColor {
    COLOURS[k % COLOURS.len()]
}

fn label(run: &RunSurvey) -> String {
    format!("run {} ({})", run.id, run.direction)
}

/// Bounds of values with a margin; a flat range is widened to ±1.
fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    if hi - lo < 1e-6 { (lo - 1.0, hi + 1.0) } else { (lo - pad, hi + pad) }
}

/// A chart in the report's one look: its caption, margins, and the mesh with both axes named.
fn chart<'a, 'b>(
    root: &'a Area<'b>,
    caption: &str,
    (x, y): (Range<f64>, Range<f64>),
    (x_desc, y_desc): (&str, &str),
) -> Result<Chart<'a, 'b>, Failure> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw()?;
    Ok(chart)
}

/// The legend's key for a run drawn as a line.
fn line_key(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
}

/// The legend of the runs, drawn last so that it lies over the series.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<(), Failure> {
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    Ok(())
}

/// Draws with `draw` into a fresh SVG string; a failure becomes a visible note.
fn svg(draw: impl FnOnce(&Area) -> Result<(), Failure>) -> String {
    let mut out = String::new();
    let result = {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| Box::new(e) as Failure)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(|e| e.into()))
    };
    match result {
        Ok(()) => out,
        Err(e) => format!(
            "<p class=\"plot-error\">plot not drawn: {}</p>",
            super::markup::html(&e.to_string())
        ),
    }
}

/// Plan view: east against north at equal scale, 2σ ellipses.
pub(super) fn plan_view(s: &HoleSurvey) -> String {
    svg(|root| {
        let stations = || s.all_stations().map(|(_, st)| st);
        let (mut e0, mut e1) = bounds(stations().map(|st| st.trajectory.east_m).chain([0.0]));
        let (mut n0, mut n1) = bounds(stations().map(|st| st.trajectory.north_m).chain([0.0]));
        // Equal scale: widen the narrower span to the plot area's aspect (about 520 × 360).
        let aspect = 520.0 / 360.0;
        let (we, wn) = (e1 - e0, n1 - n0);
        if we / wn < aspect {
            let grow = (wn * aspect - we) / 2.0;
            (e0, e1) = (e0 - grow, e1 + grow);
        } else {
            let grow = (we / aspect - wn) / 2.0;
            (n0, n1) = (n0 - grow, n1 + grow);
        }
        let mut chart = chart(
            root,
            "Plan view (2σ horizontal ellipses)",
            (e0..e1, n0..n1),
            ("east (m)", "north (m)"),
        )?;
        let total = super::station_count(s);
        for (k, run) in s.runs.iter().enumerate() {
            let c = colour(k);
            let drawn = decimate::thin(
                &run.stations,
                decimate::share(PLOT_BUCKETS, run.stations.len(), total),
                &[&|st| st.trajectory.east_m, &|st| st.trajectory.north_m],
            );
            let path = std::iter::once((run.tie_on_row.east_m, run.tie_on_row.north_m))
                .chain(drawn.iter().map(|st| (st.trajectory.east_m, st.trajectory.north_m)));
            chart
                .draw_series(LineSeries::new(path, c.stroke_width(2)))?
                .label(label(run))
                .legend(line_key(c));
            // The ellipses reaching furthest each way, per bucket (the semi-major as reach).
            let reach = |st: &SurveyStation| 2.0 * st.uncertainty.ellipse.semi_major_m;
            let ellipses = decimate::thin(
                &run.stations,
                decimate::share(ELLIPSE_BUCKETS, run.stations.len(), total),
                &[
                    &|st| st.trajectory.east_m - reach(st),
                    &|st| st.trajectory.east_m + reach(st),
                    &|st| st.trajectory.north_m - reach(st),
                    &|st| st.trajectory.north_m + reach(st),
                ],
            );
            chart.draw_series(ellipses.into_iter().map(|st| {
                let e = st.uncertainty.ellipse;
                let (sin_t, cos_t) = e.major_azimuth_deg.to_radians().sin_cos();
                let (cn, ce) = (st.trajectory.north_m, st.trajectory.east_m);
                let points: Vec<(f64, f64)> = (0..=24)
                    .map(|j| {
                        let phi = std::f64::consts::TAU * j as f64 / 24.0;
                        let (a, b) =
                            (2.0 * e.semi_major_m * phi.cos(), 2.0 * e.semi_minor_m * phi.sin());
                        // Major axis along azimuth θ: north = a cos θ − b sin θ, east = a sin θ + b cos θ.
                        (ce + a * sin_t + b * cos_t, cn + a * cos_t - b * sin_t)
                    })
                    .collect();
                PathElement::new(points, c.mix(0.6))
            }))?;
        }
        legend(&mut chart)
    })
}

/// Vertical section against TVD (down the page).
pub(super) fn vertical_section(s: &HoleSurvey) -> String {
    svg(|root| {
        let rows = || {
            s.runs.iter().flat_map(|r| {
                std::iter::once(&r.tie_on_row).chain(r.stations.iter().map(|st| &st.trajectory))
            })
        };
        let (x0, x1) = bounds(rows().map(|r| r.vertical_section_m));
        let (t0, t1) = bounds(rows().map(|r| r.tvd_m));
        let caption = format!("Vertical section at {:.1}°", s.vertical_section_azimuth_deg);
        let mut chart =
            chart(root, &caption, (x0..x1, t1..t0), ("vertical section (m)", "TVD (m, down)"))?;
        let total = super::station_count(s);
        for (k, run) in s.runs.iter().enumerate() {
            let c = colour(k);
            let drawn = decimate::thin(
                &run.stations,
                decimate::share(PLOT_BUCKETS, run.stations.len(), total),
                &[&|st| st.trajectory.vertical_section_m, &|st| st.trajectory.tvd_m],
            );
            let path = std::iter::once(&run.tie_on_row)
                .chain(drawn.into_iter().map(|st| &st.trajectory))
                .map(|r| (r.vertical_section_m, r.tvd_m));
            chart
                .draw_series(LineSeries::new(path, c.stroke_width(2)))?
                .label(label(run))
                .legend(line_key(c));
        }
        legend(&mut chart)
    })
}

/// An angle per station against depth with ±2σ bars, runs overlaid. Azimuths are unwrapped
/// along each run so a hole crossing North is not drawn as a jump of 360°.
pub(super) fn angle_vs_depth(s: &HoleSurvey, azimuth: bool) -> String {
    let series: Vec<Vec<(f64, f64, f64)>> = s
        .runs
        .iter()
        .map(|run| {
            let mut previous: Option<f64> = None;
            run.stations
                .iter()
                .filter(|st| !azimuth || st.trajectory.azimuth_defined)
                .map(|st| {
                    let r = &st.trajectory;
                    if azimuth {
                        let a = match previous {
                            Some(p) => p + wrap_180(r.azimuth_deg - p),
                            None => r.azimuth_deg,
                        };
                        previous = Some(a);
                        (r.md_m, a, 2.0 * st.station.sigma_azimuth_deg())
                    } else {
                        (r.md_m, r.inclination_deg, 2.0 * st.station.sigma_inclination_deg())
                    }
                })
                .collect()
        })
        .collect();
    svg(|root| {
        let all = || series.iter().flatten();
        let (d0, d1) = bounds(all().map(|p| p.0));
        let (v0, v1) = bounds(all().flat_map(|p| [p.1 - p.2.min(45.0), p.1 + p.2.min(45.0)]));
        let (title, unit) = if azimuth {
            ("Hole azimuth against depth (±2σ; unwrapped across north)", "azimuth (°, true north)")
        } else {
            ("Hole inclination against depth (±2σ)", "inclination (°, 0 = down)")
        };
        let mut chart = chart(root, title, (d0..d1, v0..v1), ("measured depth (m)", unit))?;
        let total = super::station_count(s);
        for (k, (run, points)) in s.runs.iter().zip(&series).enumerate() {
            let c = colour(k);
            // The value and both ends of its bar (as bounded above) keep their extremes.
            let points = decimate::thin(
                points,
                decimate::share(PLOT_BUCKETS, points.len(), total),
                &[&|p| p.1, &|p| p.1 - p.2.min(45.0), &|p| p.1 + p.2.min(45.0)],
            );
            chart
                .draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.1)), c.stroke_width(1)))?
                .label(label(run))
                .legend(line_key(c));
            chart.draw_series(
                points
                    .iter()
                    .map(|&&(d, v, e)| PathElement::new(vec![(d, v - e), (d, v + e)], c.mix(0.7))),
            )?;
            chart
                .draw_series(points.iter().map(|&&(d, v, _)| Circle::new((d, v), 2, c.filled())))?;
        }
        legend(&mut chart)
    })
}

/// S per station against its threshold (`None` when no station carries S).
pub(super) fn s_per_station(s: &HoleSurvey) -> Option<String> {
    let points: Vec<(usize, f64, f64, f64)> = s
        .runs
        .iter()
        .enumerate()
        .flat_map(|(k, run)| {
            run.stations.iter().filter_map(move |st| {
                let check = st.qc.iter().find(|c| c.name == "s_chi2")?;
                Some((k, st.trajectory.md_m, check.value, check.threshold))
            })
        })
        .collect();
    if points.is_empty() {
        return None;
    }
    Some(svg(|root| {
        let (d0, d1) = bounds(points.iter().map(|p| p.1));
        let (_, v1) = bounds(points.iter().flat_map(|p| [p.2, p.3]));
        let mut chart = chart(
            root,
            "S per station against its threshold",
            (d0..d1, 0.0..v1),
            ("measured depth (m)", "S (χ²)"),
        )?;
        for (k, run) in s.runs.iter().enumerate() {
            let c = colour(k);
            let mine: Vec<_> = points.iter().filter(|p| p.0 == k).copied().collect();
            let buckets = decimate::share(PLOT_BUCKETS, mine.len(), points.len());
            let mine = decimate::thin(&mine, buckets, &[&|p| p.2, &|p| p.3]);
            chart
                .draw_series(mine.iter().map(|p| Circle::new((p.1, p.2), 3, c.filled())))?
                .label(label(run))
                .legend(move |(x, y)| Circle::new((x + 9, y), 3, c.filled()));
            chart.draw_series(LineSeries::new(
                mine.iter().map(|p| (p.1, p.3)),
                BLACK.stroke_width(1),
            ))?;
        }
        legend(&mut chart)
    }))
}
