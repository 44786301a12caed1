//! SVG figures that mirror the seed's: the terminal currents i_odq of each IBR, and each
//! SEI-equipped IBR's produced power P with the SEI sources' P_v and P_c.

use crate::model::System;
use crate::sim::Trace;
use plotters::prelude::*;

fn figure(
    title: &str,
    t: &[f64],
    series: &[(&str, Vec<f64>, RGBColor)],
    ylabel: &str,
) -> Result<String, String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (1200, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (t0, t1) = (
            t.first().copied().unwrap_or(0.0),
            t.last().copied().unwrap_or(1.0).max(1e-9),
        );
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, ys, _) in series {
            for &y in ys {
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return Err("no finite samples to plot".into());
        }
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(ylabel)
            .draw()
            .map_err(|e| e.to_string())?;
        for (name, ys, colour) in series {
            chart
                .draw_series(LineSeries::new(
                    t.iter().copied().zip(ys.iter().copied()),
                    colour.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], *colour));
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// (file name, SVG text) for every figure of a run.
pub fn figures(sys: &System, trace: &Trace) -> Result<Vec<(String, String)>, String> {
    let header = crate::output::header(sys);
    let col = |name: &str| header.iter().position(|h| h == name);
    let rows: Vec<Vec<f64>> = trace
        .t
        .iter()
        .zip(&trace.x)
        .map(|(t, x)| crate::output::signals(sys, *t, x))
        .collect();
    let series = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
    let mut out = Vec::new();
    for ibr in &sys.ibrs {
        let (Some(d), Some(q)) = (
            col(&format!("{}.i_od", ibr.name)),
            col(&format!("{}.i_oq", ibr.name)),
        ) else {
            continue;
        };
        let svg = figure(
            &format!("{}: terminal current i_odq ({})", ibr.name, sys.name),
            &trace.t,
            &[("i_od", series(d), BLUE), ("i_oq", series(q), RED)],
            "A",
        )?;
        out.push((format!("{}_i_odq.svg", ibr.name), svg));
    }
    let powers = crate::output::power_series(sys, trace)?;
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        if ibr.sei.is_none() {
            continue;
        }
        let p = &powers[k];
        let svg = figure(
            &format!(
                "{}: produced power P and SEI powers P_v, P_c ({})",
                ibr.name, sys.name
            ),
            &trace.t,
            &[
                ("P", p.p_out.clone(), BLUE),
                ("P_v", p.p_v.clone(), RED),
                ("P_c", p.p_c.clone(), GREEN),
            ],
            "W",
        )?;
        out.push((format!("{}_power.svg", ibr.name), svg));
    }
    Ok(out)
}
