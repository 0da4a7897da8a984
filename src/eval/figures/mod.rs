//! The paper's figures from finished run folders: Fig. 4 (training curves),
//! Fig. 5 (the estimator study), Fig. 6 (V_ai, V_h, σ_h over an episode and
//! the similarities against σ_h with LOWESS trends and 95% bands), Fig. 7
//! (success heatmap), Fig. 8 (return per noise setting), Fig. 9 (survival
//! steps and smoothness box plots). Each is written as PNG and SVG with
//! `plotters`; text uses the DejaVu Sans font shipped in `assets/fonts/`.
//! The runs are read by [`super::runs`]; the numbers come from
//! [`super::stats`].

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

pub use outcomes::{Fig7, Fig8, Fig9};
pub use training::{Fig4, Fig5, Fig6};

const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Why a figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// Plotting failed.
    #[error("{0}")]
    Draw(String),
    /// Drawing into or encoding a file failed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] crate::dataset::DatasetError),
}

/// The colour of a method (and of the reference rows) in every figure.
#[must_use]
pub fn method_color(method: &str) -> RGBColor {
    match method {
        "una-sac" => RGBColor(214, 39, 40),
        "una-k1" => RGBColor(255, 127, 14),
        "sac" => RGBColor(31, 119, 180),
        "ula-sac" => RGBColor(44, 160, 44),
        "hil-sac" => RGBColor(148, 103, 189),
        "rpl-sac" => RGBColor(140, 86, 75),
        "human-only" => RGBColor(127, 127, 127),
        _ => RGBColor(30, 30, 30),
    }
}

/// The label of a noise setting.
#[must_use]
pub fn noise_label(noise: &str) -> &'static str {
    match noise {
        "hn" => "HN",
        "an" => "AN",
        "han" => "HAN",
        _ => "none",
    }
}

pub(crate) fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// What drawing a figure returns.
type DrawResult = Result<(), FigureError>;

/// A plotting call's error as a [`FigureError::Draw`].
macro_rules! t {
    ($e:expr) => {
        $e.map_err(|e| $crate::eval::figures::FigureError::Draw(e.to_string()))?
    };
}

// After the macro, which the figures use.
mod outcomes;
mod training;

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    /// File stem (`fig4-training`).
    fn name(&self) -> &'static str;
    /// Size in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws on `root`.
    ///
    /// # Errors
    /// A plotting failure.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::warn!("the figure font could not be registered; text will be missing");
        }
    });
}

/// Writes `fig` as `DIR/NAME.png` and `DIR/NAME.svg`; returns both paths.
///
/// # Errors
/// A message naming the file that could not be drawn or written.
pub fn save<F: Figure>(fig: &F, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    register_font();
    let (w, h) = fig.size();
    let svg = dir.join(format!("{}.svg", fig.name()));
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        t!(root.fill(&WHITE));
        fig.draw(&root).map_err(|e| FigureError::File { path: svg.clone(), message: e.to_string() })?;
        t!(root.present());
    }
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        t!(root.fill(&WHITE));
        fig.draw(&root)?;
        t!(root.present());
    }
    let png = dir.join(format!("{}.png", fig.name()));
    write_png(&png, w, h, &buf)?;
    Ok(vec![png, svg])
}

fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), FigureError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| FigureError::File { path: path.to_owned(), message: e.to_string() })?;
        wr.write_image_data(rgb).map_err(|e| FigureError::File { path: path.to_owned(), message: e.to_string() })?;
    }
    Ok(crate::dataset::store::write_atomic(path, &out)?)
}
