//! Plot fonts: plotters' pure-Rust text renderer needs a TrueType font registered once.

use crate::Context;
use plotters::prelude::*;
use std::path::PathBuf;

/// Font files tried in order (the DejaVu fonts Debian ships); `VFAUG_FONT` overrides.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a TrueType font as plotters' "sans-serif" (its pure-Rust text renderer needs one).
pub fn register_font() -> crate::Result<()> {
    let candidates: Vec<PathBuf> = std::env::var_os("VFAUG_FONT")
        .map(PathBuf::from)
        .into_iter()
        .chain(FONT_PATHS.iter().map(PathBuf::from))
        .collect();
    for p in &candidates {
        if let Ok(bytes) = std::fs::read(p) {
            // plotters keeps fonts for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
        }
    }
    crate::bail!(
        "no usable TrueType font for plot labels (tried {}); install fonts-dejavu-core or set \
         VFAUG_FONT to a .ttf file",
        candidates
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The drawing area of a PNG figure.
pub type Canvas<'a> =
    plotters::drawing::DrawingArea<plotters::prelude::BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws a `size` PNG figure with `draw` on a white canvas and writes it to `path` (under a
/// temporary name first, so a failed figure leaves no half-written file).
pub fn png(
    path: &std::path::Path,
    size: (u32, u32),
    draw: impl FnOnce(&Canvas<'_>) -> crate::Result<()>,
) -> crate::Result<()> {
    register_font()?;
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()
            .with_context(|| format!("rendering {}", path.display()))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// A chart over `f64 × f64` on a PNG canvas.
pub type Chart<'a, 'b> = plotters::chart::ChartContext<
    'a,
    BitMapBackend<'b>,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// A success-rate series: `(x, k, n)` points drawn as a labelled line through `k / n` with dots
/// and the 95 % Wilson interval of each point as a vertical bar.
pub fn rate_series(
    chart: &mut Chart<'_, '_>,
    label: &str,
    color: RGBAColor,
    points: &[(f64, u64, u64)],
) -> crate::Result<()> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .map(|&(x, k, n)| (x, crate::util::stats::rate(k, n)))
        .collect();
    chart
        .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    for &(x, k, n) in points {
        let (lo, hi) = crate::util::stats::wilson(k, n);
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x, lo), (x, hi)],
            color.stroke_width(1),
        )))?;
    }
    chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
    Ok(())
}

/// The figures' legend: at `position`, on a translucent white box with a black border.
pub fn legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut plotters::chart::ChartContext<'a, BitMapBackend<'a>, CT>,
    position: SeriesLabelPosition,
    font_size: u32,
) -> crate::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()?;
    Ok(())
}
