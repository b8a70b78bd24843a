//! The report a run writes is a page a person can look at (issue 6): headless Chromium renders
//! `index.html` with every figure, and the screenshot is far from blank.
//!
//! Needs Debian's `chromium` (`./scripts/test` installs it when missing).

use std::process::Command;

use integration_tests::{Run, describe, scratch};

fn chromium() -> Option<String> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .find(|p| std::path::Path::new(p).is_file())
        .map(|p| p.to_string())
}

#[test]
fn index_html_renders_with_its_figures_in_headless_chromium() {
    let browser =
        chromium().expect("chromium is not installed: run ./scripts/test, which installs Debian's chromium");
    let out = scratch("screenshot");
    let run = out.join("run");
    let o = Run::preset("grid-test").methods("saude,dtag").duration("4m").output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    let html = std::fs::read_to_string(run.join("index.html")).unwrap();
    let figures: Vec<&str> =
        html.match_indices("figures/").map(|(i, _)| &html[i..i + html[i..].find('"').unwrap()]).collect();
    assert!(figures.len() >= 4, "index.html shows {} figures", figures.len());
    for f in &figures {
        let svg = std::fs::read_to_string(run.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{f} is not a complete SVG");
    }
    let shot = out.join("index.png");
    let profile = out.join("chromium-profile");
    let status = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1200,3000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", run.join("index.html").display()))
        .output()
        .expect("start chromium");
    assert!(status.status.success(), "{}", describe(&status));
    let png = std::fs::read(&shot).expect("screenshot written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // A blank 1200 x 3000 page compresses to a few KiB; tables and four charts to far more.
    assert!(png.len() > 60_000, "screenshot is only {} bytes: the page looks blank", png.len());
}
