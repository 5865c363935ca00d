//! The HTML report: tables and SVG plots of dI and dT against tool face per
//! inclination for each stage (like the paper's Fig. 7). Builds a string;
//! the caller writes it.

use crate::core::attitude::angle_difference;
use crate::core::calibration::{Calibration, Stage};
use crate::core::check::IntervalCheck;
use crate::core::stations::TestRow;
use crate::eval::evaluate::{
    Angle, Evaluation, render_text, table_mean_sigma, table_ratios, table_standardized,
};
use std::collections::BTreeMap;
use std::fmt::Write;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn html_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table><tr>");
    for h in header {
        let _ = write!(s, "<th>{}</th>", escape(h));
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", escape(c));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

const STAGES: [(Stage, &str); 3] = [
    (Stage::EfPf, "#d62728"),
    (Stage::Tumble, "#1f77b4"),
    (Stage::Balance, "#2ca02c"),
];

/// One plot: station-mean error (degrees) against tool face, one series per stage.
fn svg_plot(title: &str, series: &[(&str, Vec<(f64, f64)>)]) -> String {
    let (w, h, left, bottom) = (420.0, 220.0, 60.0, 30.0);
    let max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1.abs()))
        .fold(1e-12f64, f64::max);
    let x = |t: f64| left + t / 360.0 * (w - left - 10.0);
    let y = |v: f64| (h - bottom) / 2.0 - v / max * ((h - bottom) / 2.0 - 15.0) + 5.0;
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = write!(s, r#"<text x="{left}" y="12">{}</text>"#, escape(title));
    let _ = write!(
        s,
        "<line x1=\"{left}\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" stroke=\"#999\"/>",
        y(0.0),
        w - 10.0
    );
    let _ = write!(s, r#"<text x="2" y="{}">{:+.2e}</text>"#, y(max) + 4.0, max);
    let _ = write!(
        s,
        r#"<text x="2" y="{}">{:+.2e}</text>"#,
        y(-max) + 4.0,
        -max
    );
    for t in [0.0, 90.0, 180.0, 270.0, 360.0] {
        let _ = write!(s, r#"<text x="{}" y="{}">{t}°</text>"#, x(t) - 8.0, h - 8.0);
    }
    for (k, (stage, color)) in STAGES.iter().enumerate() {
        let Some((_, pts)) = series.iter().find(|s| s.0 == stage.name()) else {
            continue;
        };
        let path: Vec<String> = pts
            .iter()
            .map(|(t, v)| format!("{:.1},{:.1}", x(*t), y(*v)))
            .collect();
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{color}" stroke-width="1.2" points="{}"/>"#,
            path.join(" ")
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="12" fill="{color}">{}</text>"#,
            w - 170.0 + 55.0 * k as f64,
            stage.name()
        );
    }
    s.push_str("</svg>");
    s
}

/// Station-mean errors per (inclination, stage): tool face → (dI, dT) in degrees.
type Curves = BTreeMap<(i64, Stage), BTreeMap<i64, (f64, f64, usize)>>;

fn curves(cal: &Calibration, rows: &[TestRow]) -> Curves {
    let mut out: Curves = BTreeMap::new();
    for row in rows {
        let ik = (row.reference.inclination.to_degrees() * 1000.0).round() as i64;
        let tk = (row.reference.toolface.to_degrees() * 1000.0).round() as i64;
        for (stage, _) in STAGES {
            let got = cal.correct(&row.accel_g, stage);
            if got.stage != stage {
                continue;
            }
            let e = out
                .entry((ik, stage))
                .or_default()
                .entry(tk)
                .or_insert((0.0, 0.0, 0));
            e.0 += (got.attitude.inclination - row.truth.inclination).to_degrees();
            e.1 += angle_difference(got.attitude.toolface, row.truth.toolface).to_degrees();
            e.2 += 1;
        }
    }
    out
}

/// The bands and what each stage left there.
fn bands_section(cal: &Calibration) -> String {
    let f = &cal.record;
    let header: Vec<String> = [
        "I (deg)",
        "stations",
        "EF+PF rms (g)",
        "tumble rms (g)",
        "three_point rms (g)",
        "all_stations rms (g)",
        "held-out validation",
        "notes",
    ]
    .iter()
    .map(|h| h.to_string())
    .collect();
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.3e}")).unwrap_or_else(|| "-".into());
    let bands: Vec<Vec<String>> = f
        .bands
        .iter()
        .map(|b| {
            vec![
                format!("{:.3}", b.inclination_deg),
                b.stations.to_string(),
                format!("{:.3e}", b.stage_rms.efpf_g),
                opt(b.stage_rms.tumble_g),
                opt(b.stage_rms.three_point_g),
                opt(b.stage_rms.all_stations_g),
                b.validation
                    .as_ref()
                    .map_or_else(|| "-".into(), |v| v.summary()),
                b.notes.join("; "),
            ]
        })
        .collect();
    let mut s = String::from("<h2>Bands</h2>");
    s.push_str(&html_table(&header, &bands));
    for note in &f.statistics.notes {
        let _ = write!(s, "<p>Note: {}</p>", escape(note));
    }
    s
}

/// One plot per inclination and angle: each stage's station-mean error
/// against tool face.
fn curves_section(cal: &Calibration, rows: &[TestRow]) -> String {
    let mut s = String::from("<h2>Error against tool face (station means, degrees)</h2>");
    let c = curves(cal, rows);
    let mut incls: Vec<i64> = c.keys().map(|k| k.0).collect();
    incls.dedup();
    for ik in incls {
        s.push_str("<div class=\"plots\">");
        for (pick, label) in [(0usize, "dI"), (1, "dT")] {
            let series: Vec<(&str, Vec<(f64, f64)>)> = STAGES
                .iter()
                .filter_map(|(stage, _)| {
                    let m = c.get(&(ik, *stage))?;
                    let points = m
                        .iter()
                        .map(|(tk, v)| {
                            let n = v.2 as f64;
                            let y = if pick == 0 { v.0 / n } else { v.1 / n };
                            (*tk as f64 / 1000.0, y)
                        })
                        .collect();
                    Some((stage.name(), points))
                })
                .collect();
            let title = format!("{label} at I = {:.3}°", ik as f64 / 1000.0);
            s.push_str(&svg_plot(&title, &series));
        }
        s.push_str("</div>");
    }
    s
}

pub fn html(cal: &Calibration, ev: &Evaluation, rows: &[TestRow], source: &str) -> String {
    let f = &cal.record;
    let mut s = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>tiltcal report</title><style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right;font-size:12px}h2{margin-top:2em}.plots{display:flex;flex-wrap:wrap;gap:8px}</style></head><body>",
    );
    let _ = write!(
        s,
        "<h1>tiltcal report</h1><p>Calibration <b>{}</b>, created {}, {} rows in {} stations, noise σ {:.3e} g per sample, balance variant <b>{}</b>. Test data: {}.</p>",
        escape(&f.id),
        escape(&f.created),
        f.statistics.rows,
        f.statistics.stations,
        f.noise_sigma_g,
        f.balance_variant.name(),
        escape(source)
    );
    s.push_str(&bands_section(cal));
    for (angle, name) in [(Angle::Inclination, "dI"), (Angle::Toolface, "dT")] {
        let (h, r) = table_mean_sigma(ev, angle);
        let _ = write!(s, "<h2>{name}: mean ± 1σ (degrees) against truth</h2>");
        s.push_str(&html_table(&h, &r));
        if let Some((h, r)) = table_ratios(ev, angle) {
            let _ = write!(s, "<h2>{name}: RMS over the noise floor</h2>");
            s.push_str(&html_table(&h, &r));
        }
    }
    if let Some((h, r)) = table_standardized(ev) {
        s.push_str("<h2>Error over the published sigma (RMS; 1 where the sigmas are honest)</h2>");
        s.push_str(&html_table(&h, &r));
    }
    s.push_str(&curves_section(cal, rows));
    s.push_str("</body></html>\n");
    s
}

/// The evaluation as text, for the terminal.
pub fn text(ev: &Evaluation) -> String {
    let mut s = String::new();
    for (angle, name) in [(Angle::Inclination, "dI"), (Angle::Toolface, "dT")] {
        let (h, r) = table_mean_sigma(ev, angle);
        let _ = writeln!(s, "{name}: mean ± 1σ (degrees) against truth");
        s.push_str(&render_text(&h, &r));
        if let Some((h, r)) = table_ratios(ev, angle) {
            let _ = writeln!(
                s,
                "\n{name}: RMS over the noise floor (1.000 = as good as the exact sensor model)"
            );
            s.push_str(&render_text(&h, &r));
        }
        s.push('\n');
    }
    if let Some((h, r)) = table_standardized(ev) {
        let _ = writeln!(
            s,
            "error over the published sigma, full pipeline (RMS; 1.000 = honest sigmas)"
        );
        s.push_str(&render_text(&h, &r));
        s.push('\n');
    }
    s
}

/// The raw signal of a recording (each axis, in its own unit) with the
/// static intervals drawn on it: green where the G-total check passed, red
/// where it failed. At most about 2,000 points per axis are drawn.
fn recording_svg(
    times: &[f64],
    samples: &[nalgebra::Vector3<f64>],
    checks: &[IntervalCheck],
) -> String {
    let (w, h, left, bottom) = (1000.0, 300.0, 70.0, 25.0);
    let (t0, t1) = (times[0], *times.last().unwrap_or(&times[0]));
    let span = (t1 - t0).max(1e-9);
    let (lo, hi) = samples
        .iter()
        .flat_map(|a| a.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), v| {
            (l.min(v), u.max(v))
        });
    let range = (hi - lo).max(1e-12);
    let x = |t: f64| left + (t - t0) / span * (w - left - 10.0);
    let y = |v: f64| 10.0 + (hi - v) / range * (h - bottom - 10.0);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    for c in checks {
        let color = if c.passed { "#2ca02c" } else { "#d62728" };
        let _ = write!(
            s,
            r#"<rect x="{:.1}" y="10" width="{:.1}" height="{}" fill="{color}" fill-opacity="0.2"/>"#,
            x(c.start_s),
            (x(c.end_s) - x(c.start_s)).max(1.0),
            h - bottom - 10.0
        );
    }
    let step = (samples.len() / 2000).max(1);
    for (axis, color) in ["#1f77b4", "#ff7f0e", "#9467bd"].iter().enumerate() {
        let points: Vec<String> = (0..samples.len())
            .step_by(step)
            .map(|i| format!("{:.1},{:.1}", x(times[i]), y(samples[i][axis])))
            .collect();
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{color}" stroke-width="0.8" points="{}"/>"#,
            points.join(" ")
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" fill="{color}">a{}</text>"#,
            w - 120.0 + 30.0 * axis as f64,
            h - 6.0,
            ['x', 'y', 'z'][axis]
        );
    }
    let _ = write!(s, r#"<text x="2" y="16">{hi:.4e}</text>"#);
    let _ = write!(s, r#"<text x="2" y="{}">{lo:.4e}</text>"#, h - bottom);
    let _ = write!(s, r#"<text x="{left}" y="{}">{t0:.1} s</text>"#, h - 6.0);
    let _ = write!(
        s,
        r#"<text x="{}" y="{}">{t1:.1} s</text>"#,
        w - 220.0,
        h - 6.0
    );
    s.push_str("</svg>");
    s
}

/// The page of `tiltcal check --report`: the verdict, the raw signal with
/// the intervals on it, and the table of intervals.
pub fn check_html(
    source: &str,
    unit: &str,
    times: &[f64],
    samples: &[nalgebra::Vector3<f64>],
    checks: &[IntervalCheck],
    gravity_mps2: f64,
    tolerance: f64,
) -> String {
    let failed = checks.iter().filter(|c| !c.passed).count();
    let mut s = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>tiltcal check</title><style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right;font-size:12px}</style></head><body>",
    );
    let _ = write!(
        s,
        "<h1>G-total check: {}</h1><p>{} of {} static intervals of <b>{}</b> within {} of {} m/s². Raw signal in {} with the intervals (green: pass, red: fail).</p>",
        if failed == 0 { "PASS" } else { "FAIL" },
        checks.len() - failed,
        checks.len(),
        escape(source),
        tolerance,
        gravity_mps2,
        escape(unit)
    );
    if !times.is_empty() {
        s.push_str(&recording_svg(times, samples, checks));
    }
    let header: Vec<String> = [
        "#",
        "start s",
        "end s",
        "samples",
        "inclination °",
        "1σ",
        "tool face °",
        "1σ",
        "|g| m/s²",
        "error",
        "result",
    ]
    .iter()
    .map(|h| h.to_string())
    .collect();
    let rows: Vec<Vec<String>> = checks
        .iter()
        .enumerate()
        .map(|(k, c)| {
            vec![
                (k + 1).to_string(),
                format!("{:.3}", c.start_s),
                format!("{:.3}", c.end_s),
                c.samples.to_string(),
                format!("{:.4}", c.attitude.inclination.to_degrees()),
                format!("{:.4}", c.inclination_sigma.to_degrees()),
                format!("{:.4}", c.attitude.toolface.to_degrees()),
                format!("{:.4}", c.toolface_sigma.to_degrees()),
                format!("{:.5}", c.gravity_mps2),
                format!("{:+.2e}", c.relative_error),
                if c.passed { "pass" } else { "FAIL" }.to_string(),
            ]
        })
        .collect();
    s.push_str(&html_table(&header, &rows));
    s.push_str("</body></html>\n");
    s
}
