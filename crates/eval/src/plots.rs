//! PNG figures of the report (plotters, bitmap backend).
//!
//! Text needs a TTF font: [`init_font`] reads DejaVu Sans from a system path at runtime
//! (fonts-dejavu-core). Without one, the figures are drawn without any text.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gaitcast_method::evaluate::Trace;
use gaitcast_method::Model;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::EvalError;

/// Where the font is looked for, first match wins. `GAITCAST_FONT` overrides.
pub const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

static FONT: OnceLock<Option<PathBuf>> = OnceLock::new();

/// Register a system font for plot text once per process. Returns the font's path, or
/// `None` (figures are then drawn without text).
pub fn init_font() -> Option<PathBuf> {
    FONT.get_or_init(|| {
        let candidates = std::env::var("GAITCAST_FONT")
            .ok()
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()));
        for p in candidates {
            if let Ok(bytes) = std::fs::read(&p) {
                // plotters keeps fonts for the life of the process: leak one copy, once.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Some(PathBuf::from(p));
                }
            }
        }
        None
    })
    .clone()
}

fn perr<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> EvalError + '_ {
    move |e| EvalError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn finite_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Colour of a phase in [0, 1): a hue wheel, so 0 and 1 have the same colour.
pub fn phase_colour(phase: f64) -> HSLColor {
    HSLColor(phase.rem_euclid(1.0), 0.85, 0.45)
}

/// Pick a step in the middle of a trace's walking window: (start, end) sample indices.
pub fn middle_step(tr: &Trace) -> Option<(usize, usize)> {
    let hs = &tr.heel_strikes;
    if hs.len() < 2 {
        return None;
    }
    let i = (hs.len() - 2) / 2;
    Some((hs[i], hs[i + 1]))
}

/// One test step (plus a quarter step either side): for each controlled channel the
/// measurement, the estimate now with its +-2 sigma band, and the forecast made
/// `horizon_samples` earlier for each sample.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn plot_step(tr: &Trace, names: &[String], path: &Path) -> Result<(), EvalError> {
    let text = init_font().is_some();
    let (a, b) = middle_step(tr).ok_or_else(|| {
        EvalError::Input(format!(
            "trace {} has fewer than two heel strikes",
            tr.trial
        ))
    })?;
    let margin = (b - a) / 4;
    let (lo, hi) = (
        a.saturating_sub(margin),
        (b + margin).min(tr.phase.len().saturating_sub(1)),
    );
    let fs = tr.sample_rate_hz;
    let h = tr.horizon_samples;
    let panel_h = 230u32;
    let root =
        BitMapBackend::new(path, (760, panel_h * names.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(perr(path))?;
    let panels = root.split_evenly((names.len().max(1), 1));
    for (c, (name, area)) in names.iter().zip(panels.iter()).enumerate() {
        let t = |k: usize| (k as f64 - a as f64) / fs;
        let now = &tr.now[c];
        let ahead = &tr.ahead[c];
        let meas = &tr.measured[c];
        let vals = (lo..=hi).flat_map(|k| {
            [
                meas[k],
                now[k].mean - 2.0 * now[k].sd,
                now[k].mean + 2.0 * now[k].sd,
            ]
        });
        let (y0, y1) = finite_range(vals);
        let mut cb = ChartBuilder::on(area);
        cb.margin(8)
            .x_label_area_size(if text { 30 } else { 5 })
            .y_label_area_size(if text { 60 } else { 5 });
        if text {
            cb.caption(
                format!(
                    "{} - {} ({}): measured, now +-2 sd, forecast +{} ms",
                    tr.trial,
                    name,
                    tr.method,
                    (h as f64 / fs * 1000.0).round()
                ),
                ("sans-serif", 16),
            );
        }
        let mut chart = cb
            .build_cartesian_2d(t(lo)..t(hi), y0..y1)
            .map_err(perr(path))?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(WHITE);
        if text {
            mesh.x_desc("time from heel strike (s)")
                .y_desc(name.as_str());
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(perr(path))?;
        let band: Vec<(f64, f64)> = (lo..=hi)
            .filter(|&k| now[k].mean.is_finite() && now[k].sd.is_finite())
            .map(|k| (t(k), now[k].mean + 2.0 * now[k].sd))
            .chain(
                (lo..=hi)
                    .rev()
                    .filter(|&k| now[k].mean.is_finite() && now[k].sd.is_finite())
                    .map(|k| (t(k), now[k].mean - 2.0 * now[k].sd)),
            )
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.18).filled())))
            .map_err(perr(path))?;
        let line = |pts: Vec<(f64, f64)>| pts;
        let s_now = chart
            .draw_series(LineSeries::new(
                line(
                    (lo..=hi)
                        .filter(|&k| now[k].mean.is_finite())
                        .map(|k| (t(k), now[k].mean))
                        .collect(),
                ),
                BLUE.stroke_width(2),
            ))
            .map_err(perr(path))?;
        if text {
            s_now
                .label("estimate now")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE.stroke_width(2)));
        }
        // forecast made at k - h, plotted at its target time k
        let fc: Vec<(f64, f64)> = (lo.max(h)..=hi)
            .filter(|&k| ahead[k - h].mean.is_finite())
            .map(|k| (t(k), ahead[k - h].mean))
            .collect();
        let s_fc = chart
            .draw_series(LineSeries::new(fc, RGBColor(230, 120, 0).stroke_width(1)))
            .map_err(perr(path))?;
        if text {
            s_fc.label("forecast (made earlier)").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(230, 120, 0))
            });
        }
        let s_m = chart
            .draw_series(LineSeries::new(
                (lo..=hi)
                    .filter(|&k| meas[k].is_finite())
                    .map(|k| (t(k), meas[k]))
                    .collect::<Vec<_>>(),
                BLACK.stroke_width(2),
            ))
            .map_err(perr(path))?;
        if text {
            s_m.label("measured").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2))
            });
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(perr(path))?;
        }
    }
    root.present().map_err(perr(path))?;
    Ok(())
}

fn portrait_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    xr: (f64, f64),
    yr: (f64, f64),
    path: &Path,
) -> Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    EvalError,
> {
    let text = init_font().is_some();
    let mut cb = ChartBuilder::on(area);
    cb.margin(10)
        .x_label_area_size(if text { 35 } else { 5 })
        .y_label_area_size(if text { 60 } else { 5 });
    if text {
        cb.caption(title, ("sans-serif", 16));
    }
    let mut chart = cb
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(perr(path))?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(WHITE);
    if text {
        mesh.x_desc("shank angle (deg)")
            .y_desc("sagittal angular velocity (deg/s)");
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(perr(path))?;
    Ok(chart)
}

/// The limit cycle (angle against angular velocity) of a test trial's walking window, each
/// point coloured by the phase the method estimated there.
pub fn plot_limit_cycle(tr: &Trace, path: &Path) -> Result<(), EvalError> {
    let (a, b) = match (tr.heel_strikes.first(), tr.heel_strikes.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        _ => (0, tr.angle.len().saturating_sub(1)),
    };
    let pts: Vec<(f64, f64, f64)> = (a..=b)
        .map(|k| (tr.angle[k], tr.velocity[k], tr.phase[k]))
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
        .collect();
    let root = BitMapBackend::new(path, (600, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(perr(path))?;
    let xr = finite_range(pts.iter().map(|p| p.0));
    let yr = finite_range(pts.iter().map(|p| p.1));
    let mut chart = portrait_chart(
        &root,
        &format!(
            "limit cycle of {} coloured by {} phase (hue wheel: 0 = 1 = red)",
            tr.trial, tr.method
        ),
        xr,
        yr,
        path,
    )?;
    chart
        .draw_series(
            pts.iter()
                .map(|&(x, y, p)| Circle::new((x, y), 2, phase_colour(p).filled())),
        )
        .map_err(perr(path))?;
    root.present().map_err(perr(path))?;
    Ok(())
}

/// The Phase Projection surface of the model over the angle-velocity plane (colour = phase),
/// with the test trial's limit cycle in black.
pub fn plot_phase_surface(model: &Model, tr: &Trace, path: &Path) -> Result<(), EvalError> {
    let xr = finite_range(tr.angle.iter().copied());
    let yr = finite_range(tr.velocity.iter().copied());
    let (xr, yr) = (
        (xr.0 - 0.2 * (xr.1 - xr.0), xr.1 + 0.2 * (xr.1 - xr.0)),
        (yr.0 - 0.2 * (yr.1 - yr.0), yr.1 + 0.2 * (yr.1 - yr.0)),
    );
    let root = BitMapBackend::new(path, (600, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(perr(path))?;
    let mut chart = portrait_chart(
        &root,
        "Phase Projection surface: phase over the tibia phase plane",
        xr,
        yr,
        path,
    )?;
    let n = 90usize;
    let (dx, dy) = ((xr.1 - xr.0) / n as f64, (yr.1 - yr.0) / n as f64);
    let cells = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter_map(|(i, j)| {
            let (x, y) = (xr.0 + (i as f64 + 0.5) * dx, yr.0 + (j as f64 + 0.5) * dy);
            let (p, _) = model.surface.project(x, y);
            p.is_finite().then(|| {
                Rectangle::new(
                    [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                    phase_colour(p).filled(),
                )
            })
        });
    chart.draw_series(cells).map_err(perr(path))?;
    let (a, b) = match (tr.heel_strikes.first(), tr.heel_strikes.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        _ => (0, tr.angle.len().saturating_sub(1)),
    };
    let line: Vec<(f64, f64)> = (a..=b)
        .map(|k| (tr.angle[k], tr.velocity[k]))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    chart
        .draw_series(LineSeries::new(line, BLACK.stroke_width(1)))
        .map_err(perr(path))?;
    root.present().map_err(perr(path))?;
    Ok(())
}
