//! Pages that show what coincide did: one self-contained HTML file (its script, style
//! and data inline; no network, no server; it works from `file://`).
//!
//! - [`RunView`]: a recorded initialization ([`coincide_record::Recording`]): the
//!   target from above with the sensor's path, every request's end point and the fixes;
//!   the arm in its plane, animated over the run; the registers, face height, signal,
//!   trigger state and each cycle's residual against the request index; the
//!   configuration, result and hashes. [`RunView::with_replay`] adds a replay's
//!   comparison (the recorded and the new requests side by side).
//! - [`StudyView`]: a study's folder: histograms with whole counts, the mean ± σ and
//!   zero marked; every failure with a `coincide init` command line; a sweep's curves.
//!
//! The views are typed data built from the recording or the study's runs; [`run_page`]
//! and [`study_page`] render them as the HTML text (the data as JSON inside it, drawn by
//! the hand-written scripts in `assets/`). Nothing here reads or writes files.
#![warn(unreachable_pub)]

mod run;
mod study;

pub use run::{
    ArmGeometry, ConfigText, CycleView, Drawn, FileInfo, FixView, Frame, Hashes, Pose,
    RecordedConfig, RecordedOutcome, RecordedReport, RecordedText, ReplayRow, ReplayView,
    RequestView, RunView, StoppedReport, SummaryItem, TargetDrawing, Trigger, MAX_DRAWN_FIXES,
    MAX_DRAWN_REQUESTS, MAX_REPLAY_ROWS, PAGE_CAP_BYTES,
};
pub use study::{shell_quote, Curve, CurveSeries, FailureView, StudyView};

/// The id of the `<script type="application/json">` element that holds a page's data.
pub const DATA_ELEMENT_ID: &str = "view-data";

const CSS: &str = include_str!("../assets/view.css");
const COMMON_JS: &str = include_str!("../assets/common.js");
const RUN_JS: &str = include_str!("../assets/run.js");
const STUDY_JS: &str = include_str!("../assets/study.js");

/// A view that cannot be made from its input: what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ViewError {
    pub message: String,
}

impl ViewError {
    pub(crate) fn new(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ViewError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ViewError {}

/// Text for HTML element content or an attribute value.
fn escape_html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// JSON that can stand inside a `<script>` element: no `<` (so no `</script>`), which
/// JSON allows escaped as `\u003c` inside its strings, the only place it can occur.
fn script_json(value: &impl serde::Serialize) -> Result<String, ViewError> {
    let text = serde_json::to_string(value)
        .map_err(|e| ViewError::new(format!("cannot render the page's data: {e}")))?;
    Ok(text.replace('<', "\\u003c"))
}

fn page(kind: &str, title: &str, data: &str, script: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <meta name=\"generator\" content=\"coincide {version} (coincide view)\">\n\
         <title>{title}</title>\n<style>\n{CSS}</style>\n</head>\n\
         <body data-page=\"{kind}\">\n<noscript><p class=\"warning\">This page draws its \
         plots with JavaScript; turn it on. The data is in the element \
         #{DATA_ELEMENT_ID} of the page's source (JSON).</p></noscript>\n\
         <main id=\"app\"></main>\n\
         <script type=\"application/json\" id=\"{DATA_ELEMENT_ID}\">{data}</script>\n\
         <script>\n\"use strict\";\n{COMMON_JS}\n{script}\n</script>\n</body>\n</html>\n",
        version = env!("CARGO_PKG_VERSION"),
        title = escape_html(title),
    )
}

/// The page of a recorded run (and its replay, where the view has one).
pub fn run_page(view: &RunView) -> Result<String, ViewError> {
    let title = format!(
        "coincide: {} ({} rig, {} sensor)",
        view.file.path, view.rig, view.sensor
    );
    Ok(page("run", &title, &script_json(view)?, RUN_JS))
}

/// The page of a study.
pub fn study_page(view: &StudyView) -> Result<String, ViewError> {
    let title = format!("coincide: study {} in {}", view.study, view.dir);
    Ok(page("study", &title, &script_json(view)?, STUDY_JS))
}

/// The JSON text of the data embedded in a page, as the page holds it.
pub fn page_data_text(html: &str) -> Option<&str> {
    let open = format!("<script type=\"application/json\" id=\"{DATA_ELEMENT_ID}\">");
    let start = html.find(&open)? + open.len();
    let end = start + html[start..].find("</script>")?;
    Some(&html[start..end])
}

/// The data embedded in a page, read back as `T` (for tests and tools): any type that
/// deserializes from the view's JSON, e.g. a struct of the fields a tool wants; `None`
/// where the page has no data or it does not read as `T`.
pub fn page_data<T: serde::de::DeserializeOwned>(html: &str) -> Option<T> {
    serde_json::from_str(page_data_text(html)?).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Probe {
        error: String,
    }

    #[test]
    fn data_cannot_close_its_script_element() {
        let hostile = Probe {
            error: "</script><script>alert(1)".into(),
        };
        let text = script_json(&hostile).unwrap_or_default();
        assert!(!text.contains('<'), "{text}");
        assert!(text.contains("\\u003c/script>"), "{text}");
        let html = page("run", "a <b> & \"c\"", &text, "");
        assert!(html.contains("<title>a &lt;b&gt; &amp; &quot;c&quot;</title>"));
        assert_eq!(page_data_text(&html), Some(text.as_str()));
        assert_eq!(page_data::<Probe>(&html), Some(hostile));
        // Data of another shape is not read as it.
        assert!(page_data::<Vec<f64>>(&html).is_none());
        assert!(page_data::<Probe>("<html>no data</html>").is_none());
    }
}
