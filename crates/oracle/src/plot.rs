//! A hand-written SVG line plot of a training curve.

use std::fmt::Write;

use crate::EpochLog;

const WIDTH: f64 = 720.0;
const HEIGHT: f64 = 440.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 56.0;
const TRAIN_COLOUR: &str = "#1f77b4";
const VAL_COLOUR: &str = "#ff7f0e";

/// An SVG picture of the training and validation losses against the epoch: log-scale y axis
/// with decade grid lines, x axis in epochs, a legend, and a dashed line at `best_epoch`
/// (0: none). Values that are not positive and finite are left out.
pub fn training_curve_svg(curve: &[EpochLog], best_epoch: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        s,
        r#"<rect x="0" y="0" width="{WIDTH}" height="{HEIGHT}" fill="white"/>"#
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">Training curve (MSE in original output units)</text>"#,
        WIDTH / 2.0
    );
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let values: Vec<f64> = curve
        .iter()
        .flat_map(|e| [e.train_loss, e.val_loss])
        .filter(|&v| positive(v))
        .collect();
    if values.is_empty() {
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">no data</text>"#,
            WIDTH / 2.0,
            HEIGHT / 2.0
        );
        s.push_str("</svg>\n");
        return s;
    }
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min).log10();
    let hi = values
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .log10();
    let mut y_lo = lo.floor();
    let mut y_hi = hi.ceil();
    if y_hi - y_lo < 1.0 {
        y_lo -= 0.5;
        y_hi += 0.5;
    }
    let x_hi = curve.iter().map(|e| e.epoch).max().unwrap_or(1).max(2) as f64;
    let ax = Axes {
        x_lo: 1.0,
        x_hi,
        y_lo,
        y_hi,
        plot_w: WIDTH - LEFT - RIGHT,
        plot_h: HEIGHT - TOP - BOTTOM,
    };
    ax.y_grid(&mut s);
    ax.x_ticks(&mut s);
    ax.frame(&mut s, best_epoch);
    ax.curves(&mut s, curve);
    legend(&mut s, &ax, best_epoch);
    s.push_str("</svg>\n");
    s
}

/// The plot area: epochs on x, log10 of the loss on y.
struct Axes {
    x_lo: f64,
    x_hi: f64,
    y_lo: f64,
    y_hi: f64,
    plot_w: f64,
    plot_h: f64,
}

impl Axes {
    fn px(&self, epoch: f64) -> f64 {
        LEFT + (epoch - self.x_lo) / (self.x_hi - self.x_lo) * self.plot_w
    }

    fn py(&self, v: f64) -> f64 {
        TOP + (self.y_hi - v.log10()) / (self.y_hi - self.y_lo) * self.plot_h
    }

    /// Grid lines and y ticks: decades, plus 2× and 5× when the range is short.
    fn y_grid(&self, s: &mut String) {
        let (y_lo, y_hi, plot_w) = (self.y_lo, self.y_hi, self.plot_w);
        let few_decades = y_hi - y_lo <= 3.0;
        let mut d = y_lo.floor() as i32;
        while d as f64 <= y_hi {
            for (mult, major) in [(1.0, true), (2.0, false), (5.0, false)] {
                if !major && !few_decades {
                    continue;
                }
                let v = mult * 10f64.powi(d);
                let lv = v.log10();
                if lv < y_lo - 1e-9 || lv > y_hi + 1e-9 {
                    continue;
                }
                let y = self.py(v);
                let (colour, dash) = if major {
                    ("#cccccc", "")
                } else {
                    ("#eeeeee", r#" stroke-dasharray="3,3""#)
                };
                let _ = writeln!(
                    s,
                    r#"<line x1="{LEFT}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="{colour}"{dash}/>"#,
                    LEFT + plot_w
                );
                let label = if mult == 1.0 {
                    format!("1e{d}")
                } else {
                    format!("{mult}e{d}")
                };
                let _ = writeln!(
                    s,
                    r#"<text x="{:.2}" y="{:.2}" text-anchor="end">{label}</text>"#,
                    LEFT - 6.0,
                    y + 4.0
                );
            }
            d += 1;
        }
    }

    /// X ticks at a "nice" step.
    fn x_ticks(&self, s: &mut String) {
        let (x_lo, x_hi, plot_h) = (self.x_lo, self.x_hi, self.plot_h);
        let span = x_hi - x_lo;
        let raw = span / 8.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * mag)
            .find(|&st| st >= raw)
            .unwrap_or(10.0 * mag)
            .max(1.0);
        let mut t = (x_lo / step).ceil() * step;
        if t > x_lo + 1e-9 {
            tick_x(s, self.px(x_lo), x_lo, plot_h);
        }
        while t <= x_hi + 1e-9 {
            tick_x(s, self.px(t), t, plot_h);
            t += step;
        }
    }

    /// The frame, the axis labels and the best epoch's dashed line.
    fn frame(&self, s: &mut String, best_epoch: usize) {
        let (x_hi, plot_w, plot_h) = (self.x_hi, self.plot_w, self.plot_h);
        let _ = writeln!(
            s,
            r#"<rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}" fill="none" stroke="black"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle">epoch</text>"#,
            LEFT + plot_w / 2.0,
            HEIGHT - 14.0
        );
        let _ = writeln!(
            s,
            r#"<text x="18" y="{:.2}" text-anchor="middle" transform="rotate(-90 18 {:.2})">MSE (log scale)</text>"#,
            TOP + plot_h / 2.0,
            TOP + plot_h / 2.0
        );
        // Best epoch.
        if best_epoch >= 1 && best_epoch as f64 <= x_hi {
            let x = self.px(best_epoch as f64);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.2}" y1="{TOP}" x2="{x:.2}" y2="{:.2}" stroke="#2ca02c" stroke-dasharray="6,4"/>"##,
                TOP + plot_h
            );
        }
    }

    /// The training and validation curves; values that are not positive and finite break them.
    fn curves(&self, s: &mut String, curve: &[EpochLog]) {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        for (colour, pick) in [
            (
                TRAIN_COLOUR,
                (|e: &EpochLog| e.train_loss) as fn(&EpochLog) -> f64,
            ),
            (VAL_COLOUR, |e: &EpochLog| e.val_loss),
        ] {
            let mut segment = Vec::new();
            let mut segments = Vec::new();
            for e in curve {
                let v = pick(e);
                if positive(v) {
                    segment.push(format!("{:.2},{:.2}", self.px(e.epoch as f64), self.py(v)));
                } else if !segment.is_empty() {
                    segments.push(std::mem::take(&mut segment));
                }
            }
            if !segment.is_empty() {
                segments.push(segment);
            }
            for seg in segments {
                if seg.len() == 1 {
                    let (x, y) = seg[0].split_once(',').unwrap_or(("0", "0"));
                    let _ = writeln!(s, r#"<circle cx="{x}" cy="{y}" r="2.5" fill="{colour}"/>"#);
                } else {
                    let _ = writeln!(
                        s,
                        r#"<polyline fill="none" stroke="{colour}" stroke-width="1.8" points="{}"/>"#,
                        seg.join(" ")
                    );
                }
            }
        }
    }
}

/// The legend box at the top right.
fn legend(s: &mut String, ax: &Axes, best_epoch: usize) {
    let lx = LEFT + ax.plot_w - 170.0;
    let ly = TOP + 10.0;
    let _ = writeln!(
        s,
        r##"<rect x="{lx:.2}" y="{ly:.2}" width="160" height="{}" fill="white" fill-opacity="0.85" stroke="#999999"/>"##,
        if best_epoch >= 1 { 66 } else { 46 }
    );
    let entries: Vec<(&str, String, &str)> = {
        let mut v = vec![
            (TRAIN_COLOUR, "training loss".to_string(), ""),
            (VAL_COLOUR, "validation loss".to_string(), ""),
        ];
        if best_epoch >= 1 {
            v.push((
                "#2ca02c",
                format!("best epoch ({best_epoch})"),
                r#" stroke-dasharray="6,4""#,
            ));
        }
        v
    };
    for (k, (colour, label, dash)) in entries.iter().enumerate() {
        let y = ly + 16.0 + 20.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{:.2}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="{colour}" stroke-width="2"{dash}/>"#,
            lx + 10.0,
            lx + 40.0
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}">{label}</text>"#,
            lx + 48.0,
            y + 4.0
        );
    }
}

fn tick_x(s: &mut String, x: f64, epoch: f64, plot_h: f64) {
    let _ = writeln!(
        s,
        r#"<line x1="{x:.2}" y1="{:.2}" x2="{x:.2}" y2="{:.2}" stroke="black"/>"#,
        TOP + plot_h,
        TOP + plot_h + 5.0
    );
    let _ = writeln!(
        s,
        r#"<text x="{x:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
        TOP + plot_h + 19.0,
        epoch.round() as i64
    );
}
