//! The report a run writes is a page a person can look at, with figures a paper can use:
//! headless Chromium renders `index.html` with every figure (the screenshot is far from blank),
//! and lays out each figure on its own so the test can read the real geometry of every label
//! (`getBoundingClientRect` after the browser's own font layout): text at least 12 px, no two
//! labels overlapping (the critical-difference diagram's above all), whole-number ticks on the
//! axes of counts and seconds, one colour per method across every figure, and the wall moves,
//! kills and partitions marked on the time axis. The page states the experiment and has the
//! per-robot table.
//!
//! Needs Debian's `chromium` (`./scripts/test` installs it when missing).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Output;

use integration_tests::{Run, describe, headless_chromium, scratch};

/// Headless Chromium on one `file://` page.
fn browse(profile: &Path, page: &Path, extra: &[String]) -> Output {
    headless_chromium(profile, &format!("file://{}", page.display()), extra)
}

/// One `<text>` of a figure as the browser laid it out.
#[derive(Debug)]
struct Label {
    text: String,
    fill: String,
    size_px: f64,
    rect: [f64; 4],
}

/// Every non-empty `<text>` of each figure, laid out by Chromium at the figure's natural width
/// (one page holding them all, so one browser start), by figure name.
fn layout(dir: &Path, figures: &[(String, String)]) -> BTreeMap<String, Vec<Label>> {
    let page = dir.join("figures.probe.html");
    let mut html = String::from("<!DOCTYPE html><html><body style=\"margin:0\">");
    for (name, svg) in figures {
        html.push_str(&format!("<div class=\"fig\" data-name=\"{name}\">{svg}</div>"));
    }
    html.push_str(
        "<pre id=\"out\"></pre><script>const r={};for(const d of document.querySelectorAll('div.fig')){\
r[d.dataset.name]=[...d.querySelectorAll('text')].filter(t=>t.textContent.trim()!=='').map(t=>{\
const b=t.getBoundingClientRect();return {text:t.textContent.trim(),fill:t.getAttribute('fill')||'',\
size:parseFloat(getComputedStyle(t).fontSize),rect:[b.left,b.top,b.right,b.bottom]}})}\
document.getElementById('out').textContent=JSON.stringify(r);</script></body></html>",
    );
    std::fs::write(&page, html).unwrap();
    let o = browse(&dir.join("profile-probe"), &page, &["--dump-dom".to_string()]);
    assert!(o.status.success(), "{}", describe(&o));
    let dom = String::from_utf8_lossy(&o.stdout);
    let start = dom.find("<pre id=\"out\">").expect("probe output") + "<pre id=\"out\">".len();
    let json = dom[start..start + dom[start..].find("</pre>").unwrap()]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
    let label = |l: &serde_json::Value| Label {
        text: l["text"].as_str().unwrap().to_string(),
        fill: l["fill"].as_str().unwrap().to_ascii_uppercase(),
        size_px: l["size"].as_f64().unwrap(),
        rect: [0, 1, 2, 3].map(|i| l["rect"][i].as_f64().unwrap()),
    };
    v.as_object()
        .unwrap()
        .iter()
        .map(|(name, labels)| (name.clone(), labels.as_array().unwrap().iter().map(label).collect()))
        .collect()
}

/// Pairs of labels whose boxes overlap by more than a pixel each way.
fn overlaps(labels: &[Label]) -> Vec<String> {
    let mut out = Vec::new();
    for (i, a) in labels.iter().enumerate() {
        for b in &labels[i + 1..] {
            let w = a.rect[2].min(b.rect[2]) - a.rect[0].max(b.rect[0]);
            let h = a.rect[3].min(b.rect[3]) - a.rect[1].max(b.rect[1]);
            if w > 1.0 && h > 1.0 {
                out.push(format!("'{}' {:?} overlaps '{}' {:?}", a.text, a.rect, b.text, b.rect));
            }
        }
    }
    out
}

/// Every `#RRGGBB` of fills and strokes that is not a grey (r = g = b).
fn colours(svg: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for attr in ["fill=\"#", "stroke=\"#"] {
        for (i, _) in svg.match_indices(attr) {
            let hex = svg[i + attr.len()..i + attr.len() + 6].to_ascii_uppercase();
            if !(hex[0..2] == hex[2..4] && hex[2..4] == hex[4..6]) {
                out.insert(format!("#{hex}"));
            }
        }
    }
    out
}

fn run_the_report() -> (std::path::PathBuf, std::path::PathBuf) {
    let out = scratch("screenshot");
    let run = out.join("run");
    // Two trials (error bars), grid-test's wall (moved at 60 s and 180 s), a kill with a
    // restart and a partition: every kind of event on the time axis.
    let o = Run::preset("grid-test")
        .methods("saude,dtag")
        .duration("6m")
        .args(["--trials", "2", "--kill", "1@200s:240s", "--partition", "0@100s-130s"])
        .output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    (out, run)
}

#[test]
fn index_html_renders_with_figures_a_paper_can_use_in_headless_chromium() {
    let (out, run) = run_the_report();
    let html = std::fs::read_to_string(run.join("index.html")).unwrap();
    let figures: Vec<&str> =
        html.match_indices("figures/").map(|(i, _)| &html[i..i + html[i..].find('"').unwrap()]).collect();
    assert!(figures.len() >= 4, "index.html shows {} figures", figures.len());

    let svgs: Vec<(String, String)> = figures
        .iter()
        .map(|f| (f.to_string(), std::fs::read_to_string(run.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))))
        .collect();
    let laid_out = layout(&out, &svgs);

    // The method colours, from the critical-difference diagram's labels ("SAUDE #1 a (..%)").
    let cd_file = figures.iter().find(|f| f.contains("/cd-")).expect("a critical-difference diagram");
    let mut method_colour: BTreeMap<String, String> = BTreeMap::new();
    for l in laid_out[*cd_file].iter().filter(|l| l.text.contains(" #")) {
        method_colour.insert(l.text.split(' ').next().unwrap().to_string(), l.fill.clone());
    }
    assert_eq!(method_colour.keys().collect::<Vec<_>>(), ["DTAG", "SAUDE"], "{:?}", laid_out[*cd_file]);
    let palette: BTreeSet<String> = method_colour.values().cloned().collect();
    assert_eq!(palette.len(), 2, "one colour per method: {method_colour:?}");

    for (f, svg) in &svgs {
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{f} is not a complete SVG");
        let labels = &laid_out[f];
        assert!(!labels.is_empty(), "{f}: no text");
        for l in labels {
            assert!(l.size_px >= 12.0, "{f}: '{}' is {} px", l.text, l.size_px);
        }
        let clashes = overlaps(labels);
        assert!(clashes.is_empty(), "{f}: overlapping labels:\n{}", clashes.join("\n"));
        if f.contains("/map-") {
            // The map figure colours robots and waiting times too; its titles are the methods'.
            let titles: BTreeSet<String> =
                labels.iter().filter(|l| l.text.ends_with(": mean")).map(|l| l.fill.clone()).collect();
            assert_eq!(titles, palette, "{f}: a column per method, titled in its colour");
            continue;
        }
        assert_eq!(colours(svg), palette, "{f}: its colours are exactly the methods' ({method_colour:?})");
        if f != cd_file {
            // Counts and seconds: every tick label that is a number is a whole one.
            for l in labels.iter().filter(|l| l.text.parse::<f64>().is_ok()) {
                assert!(!l.text.contains('.'), "{f}: tick label '{}' is not a whole number", l.text);
            }
        }
    }

    // The time axis marks the walls (grid-test toggles them at 60 and 180 s), the kill and the
    // partition; the bars have whiskers across the two trials.
    let scatter_file = figures.iter().find(|f| f.contains("/scatter-")).unwrap();
    let scatter = std::fs::read_to_string(run.join(scatter_file)).unwrap();
    for mark in ["wall", "kill agent-1", "partition 0", "partition ends 0"] {
        assert!(scatter.contains(mark), "{scatter_file} does not mark '{mark}'");
    }
    // The map figure: every method side by side (a mean and a max panel each), both robots'
    // trajectories in their colours, a colour scale; each trial has its own map and a replay.
    let map_file = figures.iter().find(|f| f.contains("/map-2r")).expect("index.html shows the map figure");
    let map = std::fs::read_to_string(run.join(map_file)).unwrap();
    for part in
        ["SAUDE: mean", "SAUDE: max", "DTAG: mean", "DTAG: max", "waiting time (s)", "robot 0", "robot 1"]
    {
        assert!(map.contains(part), "{map_file} lacks '{part}'");
    }
    for robot in ["#E31A1C", "#387DB8"] {
        assert!(
            map.to_ascii_uppercase().contains(&format!("STROKE=\"{robot}\"")),
            "{map_file}: no trajectory in {robot}"
        );
    }
    for trial in ["saude-2r-t1", "saude-2r-t2", "dtag-2r-t1", "dtag-2r-t2"] {
        for page in ["replay.html", "map.svg"] {
            let link = format!("href=\"trials/{trial}/{page}\"");
            assert!(html.contains(&link), "index.html lacks {link}");
            assert!(run.join("trials").join(trial).join(page).is_file(), "{trial}/{page} not written");
        }
    }
    let bars =
        std::fs::read_to_string(run.join(figures.iter().find(|f| f.contains("/bars-")).unwrap())).unwrap();
    assert!(bars.contains("range across trials"), "the bar graph has no error bars across its 2 trials");

    // The page states the experiment, has the per-robot table, and keeps the paper's columns
    // out (grid-test is not the paper's experiment).
    for part in [
        "<h2>Experiment</h2>",
        "grid.yaml",
        "kill agent-1 at 200 s",
        "agents 0 cut off 100-130 s",
        "Robots per trial",
    ] {
        assert!(html.contains(part), "index.html lacks '{part}'");
    }
    assert!(!html.contains("class=\"paper\">paper "), "paper columns on a run that is not the paper's");
    assert!(html.contains("<th>distance (m)</th><th>idle (s)</th><th>stuck (s)</th>"));

    let shot = out.join("index.png");
    let o = browse(
        &out.join("chromium-profile"),
        &run.join("index.html"),
        &["--window-size=1200,4400".to_string(), format!("--screenshot={}", shot.display())],
    );
    assert!(o.status.success(), "{}", describe(&o));
    let png = std::fs::read(&shot).expect("screenshot written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // A blank 1200 x 4400 page compresses to a few KiB; tables and four charts to far more.
    assert!(png.len() > 60_000, "screenshot is only {} bytes: the page looks blank", png.len());
}
