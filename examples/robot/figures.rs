//! The experiment's pictures: camera frames, the paper's Figure 4 (samples in the PCA and PP
//! spaces, coloured by the learned policy's action, with camera thumbnails) and Figure 5
//! (reward per method).
use super::MethodResult;
use plotters::prelude::*;
use pp::envs::create::{Frame, Pose, SimCreate};
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::error::Error;
use std::path::Path;

/// Action colours of the paper's Figure 4: Left red, Right blue, Forward green.
const ACTION_COLOURS: [RGBColor; 3] = [RGBColor(220, 40, 40), RGBColor(40, 80, 230), RGBColor(30, 160, 60)];

/// `frame` shrunk by area averaging to `w x h`, as RGB bytes.
fn thumbnail(frame: &Frame, w: usize, h: usize) -> Vec<u8> {
    let img = pp::envs::create::pipeline::resize_area(frame, w, h).expect("a positive size");
    img.pixels.iter().flat_map(|p| p.map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)).collect()
}

/// Writes `frame` as a PNG.
fn save_png(frame: &Frame, path: &Path) -> Result<(), Box<dyn Error + Send + Sync>> {
    let (w, h) = (frame.width() as u32, frame.height() as u32);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let bitmap = BitMapElement::with_owned_buffer((0, 0), (w, h), frame.data().to_vec()).ok_or("frame size")?;
    root.draw(&bitmap)?;
    root.present()?;
    Ok(())
}

/// A few camera frames as the robot sees them (`frame_*.png`, 160 x 120) and a contact sheet
/// of them with their processed 20 x 20 versions (`frames.png`).
pub fn frames(robot: &mut SimCreate, out: &Path) -> Result<(), Box<dyn Error + Send + Sync>> {
    let s = robot.size();
    let views = [
        ("far", Pose::new(0.25, s / 2.0, 0.0)),
        ("near", Pose::new(s - 0.3, s / 2.0, 0.0)),
        ("angled", Pose::new(s - 0.45, s / 2.0, 0.6)),
        ("corner", Pose::new(s - 0.4, s - 0.4, std::f64::consts::FRAC_PI_4)),
    ];
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(1);
    let (w, h) = (160u32, 120u32);
    let sheet_path = out.join("frames.png");
    let sheet = BitMapBackend::new(&sheet_path, (4 * (w + 8) + 8, 2 * h + 24 + 8)).into_drawing_area();
    sheet.fill(&WHITE)?;
    let pipeline = robot.pipeline().clone();
    for (k, (name, pose)) in views.into_iter().enumerate() {
        let (frame, _) = robot.renderer_mut().render(pose, &mut rng);
        save_png(&frame, &out.join(format!("frame_{name}.png")))?;
        let x = 8 + k as i32 * (w as i32 + 8);
        let raw = BitMapElement::with_owned_buffer((x, 8), (w, h), frame.data().to_vec()).ok_or("frame size")?;
        sheet.draw(&raw)?;
        // The processed image, shown at the crop's aspect ratio (each value an 8 x 5 block).
        let small = pipeline.unflatten(&pipeline.process(&frame)?)?;
        let mut big = Vec::with_capacity((w * 100 * 3) as usize);
        for y in 0..100 {
            for xx in 0..w as usize {
                let p = small.pixels[(y / 5) * 20 + xx / 8];
                big.extend(p.map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8));
            }
        }
        let processed = BitMapElement::with_owned_buffer((x, 16 + h as i32), (w, 100), big).ok_or("size")?;
        sheet.draw(&processed)?;
        sheet.draw(&Text::new(name, (x, 16 + h as i32 + 102), ("sans-serif", 14).into_font()))?;
    }
    sheet.present()?;
    Ok(())
}

/// The samples nearest to a few spread-out points of the unit square, for thumbnails.
fn spread(points: &[[f64; 2]]) -> Vec<usize> {
    let targets =
        [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9], [0.9, 0.9], [0.5, 0.5], [0.5, 0.1], [0.5, 0.9], [0.1, 0.5], [0.9, 0.5]];
    let mut chosen: Vec<usize> = targets
        .iter()
        .filter_map(|t| {
            (0..points.len()).min_by(|&a, &b| {
                let d = |i: usize| (points[i][0] - t[0]).powi(2) + (points[i][1] - t[1]).powi(2);
                d(a).total_cmp(&d(b))
            })
        })
        .collect();
    chosen.dedup();
    chosen
}

/// Figure 4: the training samples in the PCA space (left) and the PP space (right), each
/// coloured by the action its LSPI policy takes there, with camera thumbnails at the
/// projections of a few samples.
pub fn figure4(
    robot: &mut SimCreate,
    out: &Path,
    poses: &[Pose],
    panels: [(&Vec<[f64; 2]>, &Vec<usize>); 2],
) -> Result<(), Box<dyn Error + Send + Sync>> {
    let path = out.join("fig4_projections.png");
    let root = BitMapBackend::new(&path, (1100, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let halves = root.split_evenly((1, 2));
    for ((area, (points, actions)), title) in halves.iter().zip(panels).zip(["PCA (first two components)", "PP"]) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(-0.05f64..1.05, -0.05f64..1.05)?;
        chart.configure_mesh().disable_mesh().x_desc("z1").y_desc("z2").draw()?;
        chart.draw_series(
            points.iter().zip(actions).map(|(p, &a)| Circle::new((p[0], p[1]), 1, ACTION_COLOURS[a].filled())),
        )?;
        for i in spread(points) {
            let (frame, _) = robot.renderer_mut().render_clean(poses[i]);
            let (w, h) = (56usize, 42usize);
            let thumb = thumbnail(&frame, w, h);
            let at = chart.backend_coord(&(points[i][0], points[i][1]));
            let corner = (at.0 - w as i32 / 2, at.1 - h as i32 / 2);
            let element = BitMapElement::with_owned_buffer(corner, (w as u32, h as u32), thumb).ok_or("size")?;
            // Backend coordinates are the whole figure's: draw on the root.
            root.draw(&element)?;
            root.draw(&Rectangle::new(
                [corner, (corner.0 + w as i32, corner.1 + h as i32)],
                ACTION_COLOURS[actions[i]].stroke_width(2),
            ))?;
        }
        for (a, name) in ["Left", "Right", "Forward"].iter().enumerate() {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(*name)
                .legend(move |(x, y)| Circle::new((x, y), 4, ACTION_COLOURS[a].filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Figure 5: mean reward per method with its 95% confidence interval (thick) and the range of
/// the trials (thin), the oracle's mean as a dotted line.
pub fn figure5(out: &Path, methods: &BTreeMap<&'static str, MethodResult>) -> Result<(), Box<dyn Error + Send + Sync>> {
    let path = out.join("fig5_rewards.png");
    let root = BitMapBackend::new(&path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let order = ["pp", "pp_rich", "pca", "random"];
    let top = methods.values().map(|m| m.max).fold(1.0, f64::max) + 2.0;
    let mut chart = ChartBuilder::on(&root)
        .caption("Reward per trial (80 trials, at most 50 steps)", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(-0.5f64..order.len() as f64 - 0.5, 0f64..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE)
        .x_labels(order.len())
        .x_label_formatter(&|x| {
            let i = x.round() as usize;
            if (x - x.round()).abs() < 1e-6 && i < order.len() { order[i].to_owned() } else { String::new() }
        })
        .y_desc("reward")
        .draw()?;
    for (i, name) in order.iter().enumerate() {
        let Some(m) = methods.get(name) else { continue };
        let x = i as f64;
        chart.draw_series(std::iter::once(PathElement::new(vec![(x, m.min), (x, m.max)], BLACK.stroke_width(1))))?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.12, m.ci95[0]), (x + 0.12, m.ci95[1])],
            RGBColor(70, 110, 200).filled(),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x - 0.2, m.mean_reward), (x + 0.2, m.mean_reward)],
            BLACK.stroke_width(3),
        )))?;
    }
    if let Some(oracle) = methods.get("oracle") {
        let y = oracle.mean_reward;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(-0.5, y), (order.len() as f64 - 0.5, y)],
                4,
                6,
                BLACK.stroke_width(2),
            ))?
            .label(format!("oracle {y:.1}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    root.present()?;
    Ok(())
}
