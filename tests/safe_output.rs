//! Output that is safe by construction (issue 26, item 3): nothing a user would paste,
//! open or see in a terminal runs or acts on text taken from a file. (The study page's
//! re-run commands: `coincide-view`'s `rerun_commands_are_shell_quoted_and_run_nothing_from_data`;
//! the pages in a browser: `tests/browser/view.test.mjs`.)

use std::path::Path;

use coincide_target::TargetDescriptor;
use coincide_tests::{coincide, copy_fixture, scratch_dir, set_text, tamper};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A terminal's escape sequences: an OSC that sets the window title (ended by BEL), a
/// CSI that clears the screen, a C1 CSI, a carriage return and a direction override.
const ESCAPES: &str = "\u{1b}]0;owned\u{7}\u{1b}[2J\u{9b}31m\rx\u{202e}";

/// The first character a terminal would act on, other than a line break.
fn control(text: &str) -> Option<(usize, char)> {
    text.char_indices().find(|&(_, c)| {
        c != '\n'
            && (c.is_control()
                || ('\u{202a}'..='\u{202e}').contains(&c)
                || ('\u{2066}'..='\u{2069}').contains(&c))
    })
}

#[test]
fn replay_prints_a_recordings_texts_with_their_control_characters_escaped() {
    let dir = scratch_dir("escapes-replay");
    // The recorded error reaches the report on standard output (the engine now stops
    // with another error); the rig's name reaches the refusal on standard error.
    let f = copy_fixture(&dir, "refused-start.h5", "error.h5");
    set_text(&f, "result", "error", &format!("stopped {ESCAPES} here"));
    let (code, out, err) = coincide(&["replay", s(&f)]);
    assert_eq!(code, 1, "{out}{err}");
    assert_eq!(control(&out), None, "{out:?}");
    assert_eq!(control(&err), None, "{err:?}");
    assert!(
        out.contains("stopped \\x1b]0;owned\\x07\\x1b[2J\\x9b31m\\x0dx\\u{202e} here"),
        "{out:?}"
    );
    let f = copy_fixture(&dir, "ideal-analytic.h5", "rig.h5");
    set_text(&f, "config", "rig", &format!("moon{ESCAPES}"));
    let (code, out, err) = coincide(&["replay", s(&f)]);
    assert_eq!(code, 2, "{out}{err}");
    assert_eq!(control(&err), None, "{err:?}");
    assert!(err.contains("moon\\x1b]0;owned\\x07"), "{err:?}");
}

#[test]
fn a_non_physical_signal_is_a_malformed_recording_named_by_field_and_row() {
    let dir = scratch_dir("signal-bound");
    for v in [1e308, -1e308, 1.5e3] {
        let f = copy_fixture(&dir, "ideal-sim-backlash-rereads.h5", "signal.h5");
        tamper(&f, 3, |r| r.signal_v = v);
        let page = dir.join("page");
        for args in [
            vec!["replay", s(&f)],
            vec!["view", s(&f), "--out", s(&page)],
        ] {
            let (code, out, err) = coincide(&args);
            assert_eq!(code, 2, "{args:?} with signal_v = {v}: {out}{err}");
            assert!(err.contains("row 3") && err.contains("signal_v"), "{err}");
        }
    }
    // Within the bound it is a value like any other.
    let f = copy_fixture(&dir, "ideal-sim-backlash-rereads.h5", "signal.h5");
    tamper(&f, 3, |r| r.signal_v = -999.0);
    let (code, out, err) = coincide(&["replay", s(&f)]);
    assert_eq!(code, 0, "{out}{err}");
}

#[test]
fn target_render_writes_a_hostile_name_as_data_in_the_svg_and_the_placement() {
    let dir = scratch_dir("target-name");
    let name =
        "a -- b --><?xml-stylesheet href=\"x.xsl\"?><script>alert(1)</script> \" \\ ' [x] k = 1\" x = \"1";
    let mut t = TargetDescriptor::teachmover_t();
    t.name = name.into();
    let desc = dir.join("t.toml");
    std::fs::write(&desc, toml::to_string(&t).unwrap()).unwrap();
    let png = dir.join("out.png");
    let (code, out, err) = coincide(&[
        "target",
        "render",
        "--target",
        s(&desc),
        "--dpi",
        "30",
        "--out",
        s(&png),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let svg = std::fs::read_to_string(dir.join("out.svg")).unwrap();
    assert!(
        !svg.contains("<!--") && !svg.contains("<script") && !svg.contains("<?xml-stylesheet"),
        "{svg}"
    );
    let title = &svg[svg.find("<title>").unwrap() + 7..svg.find("</title>").unwrap()];
    assert_eq!(
        title,
        "a -- b --&gt;&lt;?xml-stylesheet href=&quot;x.xsl&quot;?&gt;&lt;script&gt;alert(1)&lt;/script&gt; &quot; \\ &apos; [x] k = 1&quot; x = &quot;1"
    );
    let placement: toml::Table = std::fs::read_to_string(dir.join("out.placement.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(placement["target"].as_str(), Some(name));
    assert!(
        !placement.contains_key("x") && !placement.contains_key("k"),
        "{placement:?}"
    );
    // A name with a line break (which a comment or a TOML key could be made of) is not
    // a name: refused when the target is read.
    t.name = "two\n[x]\nk = 1".into();
    std::fs::write(&desc, toml::to_string(&t).unwrap()).unwrap();
    let (code, _, err) = coincide(&["target", "render", "--target", s(&desc), "--out", s(&png)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("target.name") && err.contains("\\x0a"),
        "{err}"
    );
}
