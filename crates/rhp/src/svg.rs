//! Minimal SVG charts (bars, lines, histograms) for the evaluation report: no plotting
//! dependency, readable in any browser and on GitHub.

use std::fmt::Write as _;

/// Colours of the series, in order.
pub const PALETTE: [&str; 8] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A chart with a linear or logarithmic y axis, drawn into a fixed-size SVG.
pub struct Chart {
    pub width: f64,
    pub height: f64,
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub log_y: bool,
    body: String,
    legend: Vec<(String, String)>,
}

const ML: f64 = 70.0;
const MR: f64 = 170.0;
const MT: f64 = 40.0;
const MB: f64 = 50.0;

impl Chart {
    pub fn new(title: &str, x_label: &str, y_label: &str, x: (f64, f64), y: (f64, f64)) -> Self {
        Chart {
            width: 860.0,
            height: 420.0,
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: x,
            y_range: y,
            log_y: false,
            body: String::new(),
            legend: Vec::new(),
        }
    }

    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }

    fn tx(&self, x: f64) -> f64 {
        let (a, b) = self.x_range;
        ML + (x - a) / (b - a).max(1e-12) * (self.width - ML - MR)
    }

    fn ty(&self, y: f64) -> f64 {
        let (a, b) = self.y_range;
        let f = if self.log_y {
            (y.max(a).ln() - a.ln()) / (b.ln() - a.ln()).max(1e-12)
        } else {
            (y - a) / (b - a).max(1e-12)
        };
        self.height - MB - f.clamp(-0.02, 1.02) * (self.height - MT - MB)
    }

    /// A bar from y-axis bottom to `y`, centred on `x`, `w` wide in data units.
    pub fn bar(&mut self, x: f64, w: f64, y: f64, colour: &str, tooltip: &str) {
        let (x0, x1) = (self.tx(x - w / 2.0), self.tx(x + w / 2.0));
        let y0 = self.ty(self.y_range.0);
        let y1 = self.ty(y);
        let _ = write!(
            self.body,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{colour}"><title>{}</title></rect>"#,
            x0,
            y1.min(y0),
            (x1 - x0).max(0.5),
            (y0 - y1).abs(),
            esc(tooltip)
        );
    }

    /// A polyline through the points.
    pub fn line(&mut self, pts: &[(f64, f64)], colour: &str, dashed: bool) {
        if pts.is_empty() {
            return;
        }
        let d: Vec<String> = pts
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", self.tx(x), self.ty(y)))
            .collect();
        let dash = if dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let _ = write!(
            self.body,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
            d.join(" ")
        );
    }

    /// A marker at a point.
    pub fn marker(&mut self, x: f64, y: f64, colour: &str, tooltip: &str) {
        let _ = write!(
            self.body,
            r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{colour}"><title>{}</title></circle>"#,
            self.tx(x),
            self.ty(y),
            esc(tooltip)
        );
    }

    pub fn legend(&mut self, label: &str, colour: &str) {
        self.legend.push((label.into(), colour.into()));
    }

    fn ticks(a: f64, b: f64, log: bool) -> Vec<f64> {
        if log {
            let mut t = Vec::new();
            let mut p = 10f64.powf(a.log10().floor());
            while p <= b * 1.0001 {
                for m in [1.0, 2.0, 5.0] {
                    let v = p * m;
                    if v >= a * 0.9999 && v <= b * 1.0001 {
                        t.push(v);
                    }
                }
                p *= 10.0;
            }
            t
        } else {
            let span = (b - a).max(1e-12);
            let raw = span / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| span / s <= 7.0)
                .unwrap_or(10.0 * mag);
            let mut v = (a / step).ceil() * step;
            let mut t = Vec::new();
            while v <= b + 1e-9 * span {
                t.push(v);
                v += step;
            }
            t
        }
    }

    /// The finished SVG document.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let (w, h) = (self.width, self.height);
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
            (ML + w - MR) / 2.0,
            esc(&self.title)
        );
        // grid and ticks
        for t in Self::ticks(self.y_range.0, self.y_range.1, self.log_y) {
            let y = self.ty(t);
            let _ = write!(
                s,
                r##"<line x1="{ML}" x2="{:.1}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                w - MR,
                ML - 6.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        for t in Self::ticks(self.x_range.0, self.x_range.1, false) {
            let x = self.tx(t);
            let _ = write!(
                s,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                h - MB + 16.0,
                fmt_tick(t)
            );
        }
        let _ = write!(
            s,
            r#"<line x1="{ML}" x2="{ML}" y1="{MT}" y2="{:.1}" stroke="black"/><line x1="{ML}" x2="{:.1}" y1="{:.1}" y2="{:.1}" stroke="black"/>"#,
            h - MB,
            w - MR,
            h - MB,
            h - MB
        );
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            (ML + w - MR) / 2.0,
            h - 12.0,
            esc(&self.x_label)
        );
        let _ = write!(
            s,
            r#"<text x="16" y="{:.1}" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"#,
            (MT + h - MB) / 2.0,
            (MT + h - MB) / 2.0,
            esc(&self.y_label)
        );
        s.push_str(&self.body);
        for (i, (label, c)) in self.legend.iter().enumerate() {
            let y = MT + 10.0 + 20.0 * i as f64;
            let x = w - MR + 12.0;
            let _ = write!(
                s,
                r#"<rect x="{x:.1}" y="{:.1}" width="14" height="10" fill="{c}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                y - 9.0,
                x + 20.0,
                y,
                esc(label)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 100.0 || (v.fract() == 0.0 && v.abs() >= 1.0) {
        format!("{v:.0}")
    } else if v.abs() >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.0e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_a_well_formed_document() {
        let mut c = Chart::new("t <1>", "x", "y", (0.0, 10.0), (0.01, 10.0)).log_y();
        c.bar(1.0, 0.8, 0.5, PALETTE[0], "bar & 1");
        c.line(&[(0.0, 0.1), (10.0, 1.0)], PALETTE[1], true);
        c.legend("a", PALETTE[0]);
        let s = c.render();
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert!(s.contains("t &lt;1&gt;") && s.contains("bar &amp; 1"));
        assert_eq!(s.matches("<rect").count(), 3); // background, bar, legend swatch
                                                   // log ticks 0.01 … 10 include 0.1 and 1
        let t = Chart::ticks(0.01, 10.0, true);
        assert!(t.contains(&0.1) && t.contains(&1.0) && t.contains(&10.0));
    }
}
