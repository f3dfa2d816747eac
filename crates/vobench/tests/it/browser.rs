//! `report.html` in a real browser: a reduced `reproduce` run's report loaded in headless
//! Chromium (Debian's `chromium`, installed for CI by `scripts/chromium-local.sh install`).
//! After load, the DOM has every table and every figure, each inlined SVG has a non-zero box,
//! no image is broken and nothing reached the console; a screenshot is written.
//!
//! Without Chromium (a fresh clone, no root) the test says so loudly and passes.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The browser: `$VOBENCH_CHROMIUM`, else the first of the usual names on PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("VOBENCH_CHROMIUM").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        for dir in std::env::split_paths(&path) {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return Some(candidate);
            }
        }
    }
    None
}

/// Runs the browser headless on `page` with `extra` flags; returns (stdout, stderr).
fn headless(browser: &Path, profile: &Path, page: &Path, extra: &[&str]) -> (String, String) {
    let url = format!("file://{}", page.display());
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-dev-shm-usage",
            "--enable-logging=stderr",
            "--v=0",
            // Load events and layout settle within the budget before the dump or screenshot.
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(&url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{}: {e}", browser.display()));
    let (mut out, mut err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut out, &mut s).ok();
        s
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut err, &mut s).ok();
        s
    });
    let started = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed() > Duration::from_secs(120) {
            child.kill().ok();
            panic!("{} on {url}: no result in 120 s", browser.display());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    (reader.join().unwrap(), err_reader.join().unwrap())
}

/// Measures the page from inside: injected before everything else into a copy of the report,
/// it records errors and console output, and after load writes what it measured as JSON into
/// `<pre id="probe">`, which `--dump-dom` then prints.
const PROBE: &str = r#"<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target || {};
  window.__errors.push(String(e.message || ('failed to load ' + (t.src || t.href || t.tagName))));
}, true);
['error', 'warn', 'log'].forEach(function (k) {
  var orig = console[k];
  console[k] = function () { window.__errors.push(k + ': ' + Array.prototype.join.call(arguments, ' ')); orig.apply(console, arguments); };
});
window.addEventListener('load', function () {
  var r = {
    tables: Array.prototype.map.call(document.querySelectorAll('table'), function (t) { return t.id; }),
    h2: Array.prototype.map.call(document.querySelectorAll('h2'), function (h) { return h.textContent; }),
    svgs: Array.prototype.map.call(document.querySelectorAll('svg.figure'), function (s) {
      var b = s.getBoundingClientRect(); return [b.width, b.height];
    }),
    captions: document.querySelectorAll('figcaption').length,
    images: Array.prototype.map.call(document.images, function (i) {
      return [i.getAttribute('src'), i.complete, i.naturalWidth, i.naturalHeight];
    }),
    errors: window.__errors
  };
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(r);
  document.body.appendChild(pre);
});
</script>"#;

fn unescape(html: &str) -> String {
    html.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&amp;", "&")
}

/// The probe's JSON, read from the DOM Chromium dumped (`log`: its stderr, for the message).
fn probe_of(dom: &str, log: &str) -> serde_json::Value {
    let start = dom
        .find("<pre id=\"probe\">")
        .unwrap_or_else(|| panic!("the probe did not run:\n{log}"));
    let end = start + dom[start..].find("</pre>").unwrap();
    let json = unescape(&dom[start + "<pre id=\"probe\">".len()..end]);
    serde_json::from_str(&json).unwrap()
}

/// The strings of one of the probe's lists (`tables`, `h2`).
fn strings<'a>(probe: &'a serde_json::Value, key: &str) -> Vec<&'a str> {
    probe[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect()
}

/// Every inlined figure has a real size.
fn assert_figures_sized(probe: &serde_json::Value, figures: usize) {
    let svgs = probe["svgs"].as_array().unwrap();
    assert_eq!(svgs.len(), figures, "every figure inlined");
    for (i, b) in svgs.iter().enumerate() {
        let (w, h) = (b[0].as_f64().unwrap(), b[1].as_f64().unwrap());
        assert!(w > 100.0 && h > 100.0, "figure {i}: {w}x{h}");
    }
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a reduced study and headless Chromium"]
fn report_html_renders_in_chromium_with_every_table_and_figure() {
    let Some(browser) = chromium() else {
        eprintln!(
            "NOTE: no Chromium found (VOBENCH_CHROMIUM or chromium on PATH): report.html was NOT \
             checked in a browser. `scripts/chromium-local.sh install` installs it."
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config =
        common::reduced_paper_config(dir.path(), &kitti.to_string_lossy(), &["fast", "orb"], 5);
    let out = dir.path().join("paper");
    let run = Command::new(env!("CARGO_BIN_EXE_vobench"))
        .args(["reproduce", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "2"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = out.join("report.html");
    let html = std::fs::read_to_string(&report).unwrap();
    let figures = std::fs::read_dir(out.join("figures"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    let overlays = std::fs::read_dir(out.join("overlays")).unwrap().count();
    let tables: Vec<String> = std::fs::read_dir(out.join("tables"))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "csv").then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    // Figs. 5, 8–10 and 11 (twice), 12–15 per dataset; Figs. 2 (two detectors) and 3 (ORB).
    assert_eq!((figures, overlays, tables.len()), (16, 3, 8));
    let profile = dir.path().join("profile");

    // The report itself, untouched: nothing in the console, the DOM has it all.
    let (dom, log) = headless(&browser, &profile, &report, &["--dump-dom"]);
    let console: Vec<&str> = log
        .lines()
        .filter(|l| l.contains(":CONSOLE") || l.contains("net::ERR") || l.contains("Uncaught"))
        .collect();
    assert!(console.is_empty(), "console output: {console:#?}");
    assert!(dom.contains("</html>"), "no DOM dumped: {log}");
    for t in &tables {
        assert!(
            dom.contains(&format!("<table id=\"{t}\">")),
            "DOM lacks {t}"
        );
    }
    assert_eq!(dom.matches("<svg class=\"figure\"").count(), figures);

    // The probe, on a copy beside it (so relative image paths resolve alike).
    let probe_page = out.join("probe.html");
    std::fs::write(
        &probe_page,
        html.replacen("<head>", &format!("<head>\n{PROBE}"), 1),
    )
    .unwrap();
    let (dom, log) = headless(&browser, &profile, &probe_page, &["--dump-dom"]);
    let probe = probe_of(&dom, &log);
    let ids = strings(&probe, "tables");
    for t in &tables {
        assert!(
            ids.contains(&t.as_str()),
            "{t} not in the DOM after load: {ids:?}"
        );
    }
    assert!(ids.iter().any(|i| i.ends_with("_ratio")), "{ids:?}");
    assert_figures_sized(&probe, figures);
    assert_eq!(
        probe["captions"].as_u64().unwrap() as usize,
        figures + overlays
    );
    let images = probe["images"].as_array().unwrap();
    assert_eq!(images.len(), overlays);
    for i in images {
        assert!(
            i[1].as_bool().unwrap() && i[2].as_u64().unwrap() > 0 && i[3].as_u64().unwrap() > 0,
            "broken image {i}"
        );
    }
    let errors = probe["errors"].as_array().unwrap();
    assert!(errors.is_empty(), "page errors: {errors:?}");
    let h2 = strings(&probe, "h2");
    assert_eq!(h2.first(), Some(&"Machine and data"), "{h2:?}");
    assert_eq!(h2.last(), Some(&"Keypoint overlays"), "{h2:?}");

    // A screenshot of the top of the page, kept where a person can look at it.
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report-screenshot.png");
    std::fs::remove_file(&shot).ok();
    headless(
        &browser,
        &profile,
        &report,
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1400,2400",
            "--hide-scrollbars",
        ],
    );
    let reader = png::Decoder::new(std::fs::File::open(&shot).unwrap())
        .read_info()
        .unwrap();
    assert_eq!((reader.info().width, reader.info().height), (1400, 2400));
    eprintln!("screenshot: {}", shot.display());
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a small study, its report and headless Chromium"]
fn study_report_html_renders_in_chromium_with_every_table_and_figure() {
    let Some(browser) = chromium() else {
        eprintln!(
            "NOTE: no Chromium found (VOBENCH_CHROMIUM or chromium on PATH): the study's \
             report.html was NOT checked in a browser. `scripts/chromium-local.sh install` \
             installs it."
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run_dir = common::small_study(dir.path());
    let out = dir.path().join("study");
    let run = Command::new(env!("CARGO_BIN_EXE_vobench"))
        .arg("report")
        .arg(&run_dir)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = out.join("report.html");
    let html = std::fs::read_to_string(&report).unwrap();
    let stems = |dir: &str, ext: &str| -> Vec<String> {
        std::fs::read_dir(out.join(dir))
            .unwrap()
            .filter_map(|e| {
                let p = e.unwrap().path();
                (p.extension()? == ext)
                    .then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
            })
            .collect()
    };
    let (tables, figures) = (stems("tables", "md"), stems("figures", "svg"));
    assert_eq!(
        (tables.len(), figures.len()),
        (12, 2),
        "{tables:?} {figures:?}"
    );

    let probe_page = out.join("probe.html");
    std::fs::write(
        &probe_page,
        html.replacen("<head>", &format!("<head>\n{PROBE}"), 1),
    )
    .unwrap();
    let profile = dir.path().join("profile");
    let (dom, log) = headless(&browser, &profile, &probe_page, &["--dump-dom"]);
    let console: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("net::ERR") || l.contains("Uncaught"))
        .collect();
    assert!(console.is_empty(), "console output: {console:#?}");
    let probe = probe_of(&dom, &log);
    let ids = strings(&probe, "tables");
    for t in &tables {
        assert!(ids.contains(&t.as_str()), "{t} not in the DOM: {ids:?}");
    }
    assert_figures_sized(&probe, figures.len());
    assert_eq!(probe["captions"].as_u64().unwrap() as usize, figures.len());
    let errors = probe["errors"].as_array().unwrap();
    assert!(errors.is_empty(), "page errors: {errors:?}");
    let h2 = strings(&probe, "h2");
    assert_eq!(h2.len(), 4, "{h2:?}");
    assert!(h2[0].starts_with("Which detector"), "{h2:?}");
    assert_eq!(h2[3], "Planned and measured cost", "{h2:?}");
}
