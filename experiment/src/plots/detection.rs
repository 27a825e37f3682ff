//! `detection.png`: the detection map, agent x tick, coloured by flag and ground truth.

use super::*;

const BENIGN: RGBColor = RGBColor(120, 190, 120);
const CAUGHT: RGBColor = RGBColor(200, 30, 30);
const COMPROMISED: RGBColor = RGBColor(25, 25, 25);
const FALSE_ALARM: RGBColor = RGBColor(245, 160, 40);
const MISSED: RGBColor = RGBColor(90, 40, 140);

/// `detection.png`: agent x tick, coloured by flag and ground truth, for each detecting run.
pub fn detection(path: &Path, title: &str, runs: &[PlotRun]) -> Result<()> {
    register_font();
    let detecting: Vec<&PlotRun> = runs.iter().filter(|r| r.detecting).collect();
    if detecting.is_empty() {
        return Ok(());
    }
    let root = BitMapBackend::new(path, (1100, 520 * detecting.len() as u32)).into_drawing_area();
    let area = title_area(&root, title)?;
    let panels = area.split_evenly((detecting.len(), 1));
    for (panel, run) in panels.iter().zip(&detecting) {
        let agents = run.rows.iter().filter_map(|r| r.agent).max().map_or(1, |a| a + 1);
        let ticks = run.rows.iter().map(|r| r.tick).max().unwrap_or(1);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{}: red caught, purple missed, orange false alarm, green benign, black compromised, dot suspected",
                    run.label
                ),
                (SANS, 17),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0.5f64..(f64::from(ticks) + 0.5), -0.5f64..(f64::from(agents) - 0.5))
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("tick k")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc("agent")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .y_labels(agents.min(25) as usize)
            .label_style((SANS, 15))
            .axis_desc_style((SANS, 18))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(run.rows.iter().filter_map(|r| {
                let agent = f64::from(r.agent?);
                let color = match (r.byzantine, r.attacked, r.flagged) {
                    (true, _, _) => COMPROMISED,
                    (false, true, true) => CAUGHT,
                    (false, true, false) => MISSED,
                    (false, false, true) => FALSE_ALARM,
                    (false, false, false) => BENIGN,
                };
                let k = f64::from(r.tick);
                Some(Rectangle::new([(k - 0.5, agent - 0.5), (k + 0.5, agent + 0.5)], color.filled()))
            }))
            .map_err(err)?;
        // A white dot where some neighbour suspected the agent that tick.
        let suspected: std::collections::BTreeSet<(u32, u32)> = run
            .rows
            .iter()
            .filter(|r| !r.byzantine)
            .flat_map(|r| r.suspects.iter().map(move |j| (r.tick, *j)))
            .collect();
        chart
            .draw_series(suspected.iter().map(|&(k, j)| Circle::new((f64::from(k), f64::from(j)), 2, WHITE.filled())))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
