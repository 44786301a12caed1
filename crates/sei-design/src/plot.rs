//! The σ–effort trade-off as an SVG plot (plotters' SVG backend).

use crate::design::TradeoffRow;
use plotters::prelude::*;

/// The plotting backend refused to draw (its message).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlotError(String);

impl PlotError {
    fn new(e: impl std::fmt::Display) -> Self {
        Self(e.to_string())
    }
}

/// Renders the trade-off curve of both objectives; `chosen` marks a design (σ, effort).
pub fn tradeoff_svg(
    rows: &[TradeoffRow],
    gamma: f64,
    chosen: Option<(f64, f64)>,
) -> Result<String, PlotError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (720, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::new)?;
        let xs: Vec<f64> = rows.iter().map(|r| r.sigma).collect();
        let (xmin, xmax) = (
            xs.iter().cloned().fold(f64::INFINITY, f64::min),
            xs.iter().cloned().fold(0.0, f64::max),
        );
        let ymax = rows
            .iter()
            .map(|r| r.paper.effort.max(r.min_effort.effort))
            .fold(0.0, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("SEI effort vs. passivity index σ (γ = {gamma:.6} Ω)"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d((xmin..xmax).log_scale(), 0.0..ymax)
            .map_err(PlotError::new)?;
        chart
            .configure_mesh()
            .x_desc("σ (S)")
            .y_desc("effort (dimensionless)")
            .draw()
            .map_err(PlotError::new)?;
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.sigma, r.min_effort.effort)),
                BLUE.stroke_width(2),
            ))
            .map_err(PlotError::new)?
            .label("min-effort")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.sigma, r.paper.effort)),
                RED.stroke_width(2),
            ))
            .map_err(PlotError::new)?
            .label("paper rule")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED));
        if let Some((s, e)) = chosen {
            chart
                .draw_series(std::iter::once(Circle::new((s, e), 5, BLACK.filled())))
                .map_err(PlotError::new)?
                .label("this design")
                .legend(|(x, y)| Circle::new((x + 9, y), 4, BLACK.filled()));
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()
            .map_err(PlotError::new)?;
        root.present().map_err(PlotError::new)?;
    }
    Ok(out)
}
