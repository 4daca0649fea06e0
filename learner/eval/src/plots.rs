//! An evaluation's PNG plots, drawn in Rust (plotters) with the bundled DejaVu Sans (no system
//! fonts): the terrain trials' stacked outcome bars (Fig. 7), the long-horizon walk's tracking error
//! against peak motor temperature per robot (Fig. 5), and the step responses against the command
//! (Fig. 6).

use std::collections::BTreeMap;
use std::error::Error;

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

use crate::outcome::Outcome;
use crate::scenario::{PolicyReport, Reports, Scenario};
use crate::step_commands::AXES;

/// The bundled font (learner/eval/fonts/README.md).
const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// The font family every plot's text uses.
pub(crate) const FAMILY: &str = "sans-serif";

/// What drawing a plot returns.
pub(crate) type Drawn = Result<(), Box<dyn Error>>;

/// The drawing area a plot draws on.
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws a chart's series labels in the plots' one legend style (text of `font_size` px).
pub(crate) fn draw_legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    font_size: u32,
) -> Drawn {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FAMILY, font_size))
        .draw()?;
    Ok(())
}

/// One colour per policy, in request order (then repeated).
pub(crate) const POLICY_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
];

/// One colour per outcome, in `Outcome::ALL`'s order (hot, fallen, stuck, drifting, success).
const OUTCOME_COLOURS: [RGBColor; 5] = [
    RGBColor(214, 39, 40),
    RGBColor(64, 64, 64),
    RGBColor(255, 187, 40),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
];

fn register_font() {
    static REGISTERED: std::sync::Once = std::sync::Once::new();
    REGISTERED.call_once(|| {
        if plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            tracing::error!("the bundled font does not parse; plots will have no text");
        }
    });
}

/// Draws a `width` x `height` RGB picture with `draw` and encodes it as PNG.
fn render(width: u32, height: u32, draw: impl FnOnce(&Area<'_>) -> Drawn) -> Result<Vec<u8>, Box<dyn Error>> {
    register_font();
    let mut pixels = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(&pixels)?;
    Ok(png_bytes)
}

/// The scenario's plots, by file name (none for the walking check); a plot that fails to draw is
/// logged and left out.
pub fn png_files(scenario: &Scenario, reports: &Reports) -> BTreeMap<String, Vec<u8>> {
    let drawn = match scenario {
        Scenario::Walk(_) => vec![],
        Scenario::TerrainTrials(_) => vec![("outcomes.png", render(1400, 600, |root| outcome_bars(root, reports)))],
        Scenario::LongHorizon(_) => {
            vec![("long_horizon.png", render(900, 650, |root| error_against_peak(root, reports)))]
        }
        Scenario::StepCommands(settings) => {
            let rows = settings.start_temperatures_c.len().max(1) as u32;
            vec![("step_commands.png", render(1500, 380 * rows, |root| step_responses(root, reports)))]
        }
        Scenario::LongCourse(_) => {
            let mut plots = vec![(
                "course_hottest.png",
                render(1100, 600, |root| crate::course_output::hottest_over_time(root, reports)),
            )];
            let residual = reports
                .iter()
                .any(|(_, report)| matches!(report, PolicyReport::LongCourse(course) if course.residual_rms.is_some()));
            if residual {
                plots.push((
                    "course_residual_rms.png",
                    render(1100, 500, |root| crate::course_output::residual_heat_map(root, reports)),
                ));
            }
            plots
        }
    };
    let mut files = BTreeMap::new();
    for (name, bytes) in drawn {
        match bytes {
            Ok(bytes) => {
                files.insert(name.to_string(), bytes);
            }
            Err(error) => tracing::warn!(plot = name, %error, "cannot draw a plot"),
        }
    }
    files
}

/// Fig. 7: per policy, course and start temperature, the outcome shares stacked to 100 %.
fn outcome_bars(root: &Area<'_>, reports: &Reports) -> Drawn {
    let mut groups = Vec::new();
    for (name, report) in reports {
        let PolicyReport::TerrainTrials(report) = report else { continue };
        for terrain in &report.settings.terrains {
            for &start_c in &report.settings.start_temperatures_c {
                let label = format!("{name} {} {start_c:.0}C", terrain.name().trim_end_matches("_course"));
                groups.push((label, report.shares(terrain.name(), start_c)));
            }
        }
    }
    let labels: Vec<String> = groups.iter().map(|(label, _)| label.clone()).collect();
    let mut chart = ChartBuilder::on(root)
        .caption("Terrain trials: outcomes (Fig. 7)", (FAMILY, 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((0..groups.len().saturating_sub(1)).into_segmented(), 0f32..100f32)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_desc("share of trials, %")
        .x_labels(groups.len())
        .x_label_formatter(&|value| match value {
            SegmentValue::CenterOf(index) => labels.get(*index).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style((FAMILY, 13))
        .draw()?;
    for (column, outcome) in Outcome::ALL.iter().enumerate() {
        let colour = OUTCOME_COLOURS[column];
        let bars = groups.iter().enumerate().map(move |(index, (_, shares))| {
            let below: f32 = shares[..column].iter().sum::<f32>() * 100.0;
            let top = below + shares[column] * 100.0;
            let mut bar = Rectangle::new(
                [(SegmentValue::Exact(index), below), (SegmentValue::Exact(index + 1), top)],
                colour.filled(),
            );
            bar.set_margin(0, 0, 6, 6);
            bar
        });
        chart
            .draw_series(bars)?
            .label(outcome.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], colour.filled()));
    }
    draw_legend(&mut chart, 14)?;
    Ok(())
}

/// Fig. 5: each robot's mean tracking error against its peak motor temperature, one colour per policy.
fn error_against_peak(root: &Area<'_>, reports: &Reports) -> Drawn {
    let walks: Vec<_> = reports
        .iter()
        .filter_map(|(name, report)| match report {
            PolicyReport::LongHorizon(report) => Some((name, report)),
            _ => None,
        })
        .collect();
    let points = walks.iter().flat_map(|(_, report)| report.robots.iter());
    let (mut low_c, mut high_c, mut high_error) = (60.0f32, 60.0f32, 0.05f32);
    for robot in points {
        low_c = low_c.min(robot.peak_c);
        high_c = high_c.max(robot.peak_c);
        high_error = high_error.max(robot.mean_lin_vel_error);
    }
    let mut chart = ChartBuilder::on(root)
        .caption("Long-horizon walk: tracking error against peak temperature (Fig. 5)", (FAMILY, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((low_c - 1.0)..(high_c + 1.0), 0f32..(high_error * 1.1))?;
    chart
        .configure_mesh()
        .x_desc("peak motor temperature, C")
        .y_desc("mean planar tracking error, m/s")
        .label_style((FAMILY, 14))
        .draw()?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(60.0, 0.0), (60.0, high_error * 1.1)],
        BLACK.stroke_width(1),
    )))?;
    for (index, (name, report)) in walks.iter().enumerate() {
        let colour = POLICY_COLOURS[index % POLICY_COLOURS.len()];
        chart
            .draw_series(
                report
                    .robots
                    .iter()
                    .map(move |robot| Circle::new((robot.peak_c, robot.mean_lin_vel_error), 4, colour.filled())),
            )?
            .label(name.as_str())
            .legend(move |(x, y)| Circle::new((x + 6, y), 5, colour.filled()));
    }
    draw_legend(&mut chart, 14)?;
    Ok(())
}

/// Fig. 6: per start temperature (rows) and axis (columns), the mean response of each policy
/// against the command.
fn step_responses(root: &Area<'_>, reports: &Reports) -> Drawn {
    let steps: Vec<_> = reports
        .iter()
        .filter_map(|(name, report)| match report {
            PolicyReport::StepCommands(report) => Some((name, report)),
            _ => None,
        })
        .collect();
    let Some((_, first)) = steps.first() else { return Ok(()) };
    let rows = first.runs.len().max(1);
    let panels = root.split_evenly((rows, AXES.len()));
    for (panel_index, panel) in panels.iter().enumerate() {
        let (row, axis) = (panel_index / AXES.len(), panel_index % AXES.len());
        let Some(run) = first.runs.get(row) else { continue };
        let end = run.time_s.last().copied().unwrap_or(1.0);
        let values = steps
            .iter()
            .flat_map(|(_, report)| report.runs.get(row))
            .flat_map(|run| run.response[axis].iter().chain(&run.command[axis]));
        let (low, high) = values.fold((0.0f32, 0.0f32), |(low, high), value| (low.min(*value), high.max(*value)));
        let pad = ((high - low) * 0.1).max(0.05);
        let unit = if axis == 2 { "rad/s" } else { "m/s" };
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("{} at {:.0} C", AXES[axis], run.start_c), (FAMILY, 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0f32..end, (low - pad)..(high + pad))?;
        chart.configure_mesh().x_desc("time, s").y_desc(unit).label_style((FAMILY, 12)).draw()?;
        let command: Vec<(f32, f32)> = run.time_s.iter().copied().zip(run.command[axis].iter().copied()).collect();
        chart
            .draw_series(LineSeries::new(command, BLACK.stroke_width(2)))?
            .label("command")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], BLACK));
        for (index, (name, report)) in steps.iter().enumerate() {
            let Some(run) = report.runs.get(row) else { continue };
            let colour = POLICY_COLOURS[index % POLICY_COLOURS.len()];
            let line: Vec<(f32, f32)> = run.time_s.iter().copied().zip(run.response[axis].iter().copied()).collect();
            chart
                .draw_series(LineSeries::new(line, colour.stroke_width(2)))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], colour.stroke_width(2)));
        }
        draw_legend(&mut chart, 12)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rendered_picture_decodes_to_its_size_with_text_and_lines_on_white() {
        let bytes = render(320, 200, |root| {
            let mut chart = ChartBuilder::on(root)
                .caption("check", (FAMILY, 20))
                .x_label_area_size(30)
                .y_label_area_size(30)
                .build_cartesian_2d(0f32..1f32, 0f32..1f32)?;
            chart.configure_mesh().draw()?;
            chart.draw_series(LineSeries::new(vec![(0.0, 0.0), (1.0, 1.0)], RED))?;
            Ok(())
        })
        .unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), (320, 200));
        let not_white = pixels.chunks(3).filter(|pixel| pixel != &[255, 255, 255]).count();
        assert!(not_white > 500, "{not_white} drawn pixels");
        // The caption's glyphs are drawn in the top 30 rows (the bundled font rasterises).
        let caption_rows = &pixels[..320 * 3 * 30];
        assert!(caption_rows.chunks(3).any(|pixel| pixel != [255, 255, 255]));
    }
}
