//! The figures of a run directory, like the paper's panels: the network, per-agent and average
//! MSEE over time (Algorithm 1 vs 2 vs the CKF), the innovation statistic against the
//! threshold, and the detection map. Drawn from `ticks.csv` and `network.json`, for one seed.

use crate::runs::{NetworkView, TickRow};
use anyhow::{anyhow, Result};
use cotrack_core::metrics::running_mean;
use plotters::coord::combinators::LogCoord;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// Per agent (`None`: the network), its curve of (x, y) points.
type CurvesByAgent = BTreeMap<Option<u32>, Vec<(f64, f64)>>;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
mod detection;
pub use detection::detection;

const SANS: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid TrueType; should it ever not be, text is left out, not the plot.
        let _ = plotters::style::register_font(SANS, FontStyle::Normal, FONT);
    });
}

/// One run's rows for the plotted seed.
pub struct PlotRun<'a> {
    pub label: &'a str,
    pub rows: &'a [TickRow],
    pub detecting: bool,
    pub is_ckf: bool,
}

/// The rows with an estimate (not a gap's), by agent, in tick order.
fn by_agent(rows: &[TickRow]) -> BTreeMap<Option<u32>, Vec<&TickRow>> {
    let mut map: BTreeMap<Option<u32>, Vec<&TickRow>> = BTreeMap::new();
    for row in rows.iter().filter(|r| r.gap.is_none()) {
        map.entry(row.agent).or_default().push(row);
    }
    for list in map.values_mut() {
        list.sort_by_key(|r| r.tick);
    }
    map
}

fn running_msee(rows: &[&TickRow]) -> Vec<(f64, f64)> {
    let errors: Vec<f64> = rows.iter().map(|r| r.err_pos).collect();
    rows.iter().zip(running_mean(&errors)).map(|(r, e)| (f64::from(r.tick), e.max(1e-9))).collect()
}

fn average_curve(rows: &[TickRow]) -> Vec<(f64, f64)> {
    let mut per_tick: BTreeMap<u32, (f64, usize)> = BTreeMap::new();
    for row in rows.iter().filter(|r| r.gap.is_none()) {
        let entry = per_tick.entry(row.tick).or_insert((0.0, 0));
        entry.0 += row.err_pos;
        entry.1 += 1;
    }
    let ticks: Vec<u32> = per_tick.keys().copied().collect();
    let means: Vec<f64> = per_tick.values().map(|(s, c)| s / *c as f64).collect();
    ticks.iter().zip(running_mean(&means)).map(|(k, e)| (f64::from(*k), e.max(1e-9))).collect()
}

fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) =
        values.filter(|v| v.is_finite() && *v > 0.0).fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return 1e-3..1.0;
    }
    (lo / 2.0)..(hi * 2.0)
}

fn tick_range(rows: &[TickRow]) -> std::ops::Range<f64> {
    let max = rows.iter().map(|r| r.tick).max().unwrap_or(1);
    1.0..f64::from(max.max(2))
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing a figure: {e}")
}

fn agent_color(index: usize) -> RGBColor {
    let c = Palette99::pick(index).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

fn title_area<'a>(
    root: &DrawingArea<BitMapBackend<'a>, Shift>,
    title: &str,
) -> Result<DrawingArea<BitMapBackend<'a>, Shift>> {
    root.fill(&WHITE).map_err(err)?;
    root.titled(title, (SANS, 30)).map_err(err)
}

type TimeChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, LogCoord<f64>>>;

/// A panel with ticks on x and a log scale on y.
fn time_chart<'a, 'b>(
    panel: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: &str,
    x_range: std::ops::Range<f64>,
    y_range: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<TimeChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(panel)
        .caption(caption, (SANS, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(x_range, y_range.log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("tick k")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc(y_desc)
        .label_style((SANS, 16))
        .axis_desc_style((SANS, 18))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

fn draw_legend<'a, 'b: 'a>(chart: &mut TimeChart<'a, 'b>, font: u32) -> Result<()> {
    draw_legend_at(chart, SeriesLabelPosition::UpperRight, font)
}

/// The series labels of any chart, in a white box at `position`.
fn draw_legend_at<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    position: SeriesLabelPosition,
    font: u32,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((SANS, font))
        .draw()
        .map_err(err)
}

/// `network.png`: the graph projected on the x-y plane, attacked agents in red.
pub fn network(path: &Path, title: &str, view: &NetworkView) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    let area = title_area(&root, title)?;
    let xs = view.positions.iter().map(|p| p[0]);
    let ys = view.positions.iter().map(|p| p[1]);
    let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((x1 - x0).max(y1 - y0) * 0.06).max(1.0);
    let mut chart = ChartBuilder::on(&area)
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + 3.0 * pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((SANS, 18))
        .axis_desc_style((SANS, 20))
        .light_line_style(WHITE)
        .draw()
        .map_err(err)?;
    let n = view.positions.len();
    for [i, j] in view.edges() {
        let (a, b) = (view.positions[i as usize], view.positions[j as usize]);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(a[0], a[1]), (b[0], b[1])],
                RGBColor(170, 170, 170).stroke_width(1),
            )))
            .map_err(err)?;
    }
    let attacked = |i: usize| view.attacked_agents.contains(&(i as u32));
    chart
        .draw_series(
            (0..n)
                .filter(|&i| !attacked(i))
                .map(|i| Circle::new((view.positions[i][0], view.positions[i][1]), 9, BLUE.filled())),
        )
        .map_err(err)?
        .label(if view.attacked_agents.is_empty() { "agent" } else { "benign agent" })
        .legend(|(x, y)| Circle::new((x + 10, y), 6, BLUE.filled()));
    if !view.attacked_agents.is_empty() {
        chart
            .draw_series(
                (0..n)
                    .filter(|&i| attacked(i))
                    .map(|i| Circle::new((view.positions[i][0], view.positions[i][1]), 11, RED.filled())),
            )
            .map_err(err)?
            .label("attacked agent")
            .legend(|(x, y)| Circle::new((x + 10, y), 7, RED.filled()));
    }
    chart
        .draw_series((0..n).map(|i| {
            Text::new(
                format!("{i}"),
                (view.positions[i][0] + pad * 0.25, view.positions[i][1] + pad * 0.3),
                (SANS, 18).into_font(),
            )
        }))
        .map_err(err)?;
    draw_legend_at(&mut chart, SeriesLabelPosition::UpperLeft, 18)?;
    root.present().map_err(err)?;
    Ok(())
}

/// `msee.png`: per-agent running MSEE for each consensus run, then the averages side by side.
pub fn msee(path: &Path, title: &str, runs: &[PlotRun]) -> Result<()> {
    register_font();
    let consensus: Vec<&PlotRun> = runs.iter().filter(|r| !r.is_ckf).collect();
    let panels_wanted = consensus.len() + 1;
    let root = BitMapBackend::new(path, (620 * panels_wanted as u32, 560)).into_drawing_area();
    let area = title_area(&root, title)?;
    let panels = area.split_evenly((1, panels_wanted));
    let x_range = tick_range(runs.first().map_or(&[][..], |r| r.rows));
    let per_agent: Vec<CurvesByAgent> = consensus
        .iter()
        .map(|r| by_agent(r.rows).into_iter().map(|(a, rows)| (a, running_msee(&rows))).collect())
        .collect();
    let averages: Vec<Vec<(f64, f64)>> = runs.iter().map(|r| average_curve(r.rows)).collect();
    let y_range = log_range(
        per_agent.iter().flat_map(|m| m.values().flatten().map(|p| p.1)).chain(averages.iter().flatten().map(|p| p.1)),
    );
    for (panel, (run, curves)) in panels.iter().zip(consensus.iter().zip(&per_agent)) {
        let mut chart = time_chart(
            panel,
            &format!("{}: MSEE of each agent", run.label),
            x_range.clone(),
            y_range.clone(),
            "running position MSEE (m²)",
        )?;
        for (index, (_, points)) in curves.iter().enumerate() {
            chart
                .draw_series(LineSeries::new(points.iter().copied(), agent_color(index).stroke_width(1)))
                .map_err(err)?;
        }
    }
    let last = &panels[panels_wanted - 1];
    let mut chart = time_chart(last, "average MSEE of all agents", x_range, y_range, "running position MSEE (m²)")?;
    for (index, (run, curve)) in runs.iter().zip(&averages).enumerate() {
        let (color, dashed) = match (run.is_ckf, run.detecting) {
            (true, _) => (BLACK, false),
            (false, true) => (BLUE, false),
            (false, false) => (if index == 0 { RED } else { agent_color(index + 3) }, true),
        };
        let style = color.stroke_width(3);
        let label = if run.is_ckf { format!("{} (centralised floor)", run.label) } else { run.label.to_string() };
        if dashed {
            chart.draw_series(DashedLineSeries::new(curve.iter().copied(), 10, 6, style)).map_err(err)?
        } else {
            chart.draw_series(LineSeries::new(curve.iter().copied(), style)).map_err(err)?
        }
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
    }
    draw_legend(&mut chart, 17)?;
    root.present().map_err(err)?;
    Ok(())
}

/// `innovation.png`: each agent's detection statistic against its threshold, for each
/// consensus run; attacked agents in colour, benign ones in grey.
pub fn innovation(path: &Path, title: &str, runs: &[PlotRun]) -> Result<()> {
    register_font();
    let consensus: Vec<&PlotRun> = runs.iter().filter(|r| !r.is_ckf).collect();
    if consensus.is_empty() {
        return Ok(());
    }
    let root = BitMapBackend::new(path, (900 * consensus.len() as u32, 600)).into_drawing_area();
    let area = title_area(&root, title)?;
    let panels = area.split_evenly((1, consensus.len()));
    for (panel, run) in panels.iter().zip(&consensus) {
        let agents = by_agent(run.rows);
        let attacked_agents: Vec<Option<u32>> =
            agents.iter().filter(|(_, rows)| rows.iter().any(|r| r.attacked)).map(|(a, _)| *a).collect();
        let values = run.rows.iter().flat_map(|r| [r.statistic, r.threshold]).flatten();
        let y_range = log_range(values);
        let y_range = y_range.start..(y_range.end * 20.0);
        let caption = format!("{}: innovation statistic vs threshold φ", run.label);
        let mut chart = time_chart(panel, &caption, tick_range(run.rows), y_range, "statistic (m)")?;
        let mut benign_labelled = false;
        for (agent, rows) in &agents {
            if attacked_agents.contains(agent) {
                continue;
            }
            let points: Vec<(f64, f64)> =
                rows.iter().filter_map(|r| r.statistic.map(|s| (f64::from(r.tick), s.max(1e-9)))).collect();
            let series =
                chart.draw_series(LineSeries::new(points, RGBColor(175, 175, 175).stroke_width(1))).map_err(err)?;
            if !benign_labelled {
                series.label("benign agents").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], RGBColor(150, 150, 150).stroke_width(2))
                });
                benign_labelled = true;
            }
        }
        for (index, agent) in attacked_agents.iter().enumerate() {
            let rows = &agents[agent];
            let points: Vec<(f64, f64)> =
                rows.iter().filter_map(|r| r.statistic.map(|s| (f64::from(r.tick), s.max(1e-9)))).collect();
            let color = ATTACKED_COLORS[index % ATTACKED_COLORS.len()];
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(2)))
                .map_err(err)?
                .label(format!("agent {} (attacked)", agent.map_or(-1, i64::from)))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2)));
        }
        // The threshold differs a little between agents; draw the median across agents.
        let mut per_tick: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
        for row in run.rows {
            if let Some(t) = row.threshold {
                per_tick.entry(row.tick).or_default().push(t);
            }
        }
        let threshold: Vec<(f64, f64)> = per_tick
            .into_iter()
            .map(|(k, mut v)| {
                v.sort_by(f64::total_cmp);
                (f64::from(k), v[v.len() / 2].max(1e-9))
            })
            .collect();
        chart
            .draw_series(DashedLineSeries::new(threshold, 10, 6, RED.stroke_width(3)))
            .map_err(err)?
            .label("threshold φ (median over agents)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], RED.stroke_width(3)));
        draw_legend(&mut chart, 16)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Dark, mutually distinct colours for attacked agents (red is the threshold's).
const ATTACKED_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
];

/// Every figure for one variant's runs on one seed; returns the files written.
pub fn draw_all(
    dir: &Path,
    scenario: &str,
    variant: &str,
    seed: u64,
    runs: &[PlotRun],
    view: Option<&NetworkView>,
) -> Result<Vec<PathBuf>> {
    let suffix = if variant.is_empty() { String::new() } else { format!("_{}", variant.replace(['/', ' '], "_")) };
    let what = if variant.is_empty() {
        format!("{scenario}, seed {seed}")
    } else {
        format!("{scenario} ({variant}), seed {seed}")
    };
    let mut written = Vec::new();
    if let Some(view) = view {
        let path = dir.join(format!("network{suffix}.png"));
        network(&path, &format!("network: {what}"), view)?;
        written.push(path);
    }
    let path = dir.join(format!("msee{suffix}.png"));
    msee(&path, &format!("estimation error: {what}"), runs)?;
    written.push(path);
    if runs.iter().any(|r| !r.is_ckf) {
        let path = dir.join(format!("innovation{suffix}.png"));
        innovation(&path, &format!("innovation: {what}"), runs)?;
        written.push(path);
    }
    if runs.iter().any(|r| r.detecting) {
        let path = dir.join(format!("detection{suffix}.png"));
        detection(&path, &format!("detection: {what}"), runs)?;
        written.push(path);
    }
    Ok(written)
}

/// One bar of the comparison figure: its group (scenario or scenario/variant), its series
/// (the run's name within the group) and its height.
pub struct Bar {
    pub group: String,
    pub series: String,
    pub value: f64,
}

/// Grouped bars on a log scale: one group per scenario (and variant), one colour per run.
pub fn draw_bars(path: &Path, title: &str, y_desc: &str, bars: &[Bar]) -> Result<PathBuf> {
    register_font();
    let mut groups: Vec<&str> = Vec::new();
    let mut series: Vec<&str> = Vec::new();
    for b in bars {
        if !groups.contains(&b.group.as_str()) {
            groups.push(&b.group);
        }
        if !series.contains(&b.series.as_str()) {
            series.push(&b.series);
        }
    }
    let values: Vec<f64> = bars.iter().map(|b| b.value).filter(|v| v.is_finite() && *v > 0.0).collect();
    let low = values.iter().copied().fold(f64::INFINITY, f64::min).min(1.0) / 2.0;
    let high = values.iter().copied().fold(0.0, f64::max).max(low * 10.0) * 2.0;
    let width = (160 * groups.len().max(1)) as u32 + 200;
    let root = BitMapBackend::new(path, (width, 620)).into_drawing_area();
    let area = title_area(&root, title)?;
    let mut chart = ChartBuilder::on(&area)
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..groups.len() as f64, (low..high).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc(y_desc)
        .label_style((SANS, 16))
        .axis_desc_style((SANS, 18))
        .draw()
        .map_err(err)?;
    let slot = 0.8 / series.len().max(1) as f64;
    for (s, name) in series.iter().enumerate() {
        let color = ATTACKED_COLORS[s % ATTACKED_COLORS.len()];
        let rects: Vec<_> = bars
            .iter()
            .filter(|b| b.series == *name && b.value.is_finite() && b.value > 0.0)
            .filter_map(|b| groups.iter().position(|g| *g == b.group).map(|g| (g, b.value)))
            .map(|(g, v)| {
                let x0 = g as f64 + 0.1 + s as f64 * slot;
                Rectangle::new([(x0, low), (x0 + slot * 0.9, v)], color.filled())
            })
            .collect();
        chart
            .draw_series(rects)
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], color.filled()));
    }
    // Each group's name centred under it, in the label area below the axis.
    let style = TextStyle::from((SANS, 16).into_font()).color(&BLACK).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Center,
        plotters::style::text_anchor::VPos::Top,
    ));
    for (g, name) in groups.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(g as f64 + 0.5, low));
        root.draw(&Text::new(name.to_string(), (x, y + 10), style.clone())).map_err(err)?;
    }
    draw_legend_at(&mut chart, SeriesLabelPosition::UpperLeft, 16)?;
    root.present().map_err(err)?;
    Ok(path.to_path_buf())
}
