//! Artwork rendered, written, read back and seen by the sensor, against the vector target.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use coincide_artwork::{render, svg, ArtworkError, ArtworkSurface, Inks, Raster};
use coincide_sensor::{flux, SensorConfig, SensorPose, Surface};
use coincide_target::TargetDescriptor;

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("coincide-artwork-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn rendered_artwork_has_the_targets_scale_and_place() {
    let t = TargetDescriptor::teachmover_t();
    let r = render(&t, 100.0).unwrap();
    assert!((r.dpi() - 100.0).abs() < 1e-9);
    // Line B at x = 140 mm: dark just inside, white just outside (beyond the body).
    assert_eq!(r.grey_at([139.0, -30.0]), Some(0));
    assert_eq!(r.grey_at([141.0, -30.0]), Some(255));
    // The body, beyond line B, counter-clockwise of line A.
    assert_eq!(r.grey_at([200.0, 10.0]), Some(0));
    assert_eq!(r.grey_at([200.0, -3.0]), Some(255));
    // The sheet ends 15 mm beyond the outline.
    assert!(r.grey_at([275.0 + 20.0, 0.0]).is_none());
}

#[test]
fn png_round_trip_keeps_every_pixel() {
    let r = render(&TargetDescriptor::teachmover_t(), 50.0).unwrap();
    let dir = scratch("png");
    let p = dir.join("t.png");
    r.write_png(&p).unwrap();
    let back = Raster::read_png(&p, r.top_left_mm, 50.0).unwrap();
    assert_eq!(back, r);
}

#[test]
fn the_sensor_sees_the_artwork_as_it_sees_the_vector_target() {
    let t = TargetDescriptor::teachmover_t();
    let inks = Inks::default();
    let (ink, paper) = (
        inks.get("carbon-black").unwrap(),
        inks.get("paper").unwrap(),
    );
    let art = ArtworkSurface::new(render(&t, 300.0).unwrap(), ink, paper, 0.5).unwrap();
    let vector = |xy: [f64; 2]| if t.is_dark(xy) { ink } else { paper };
    let c = SensorConfig::default();
    // White, line B (either side), line A, inside the head.
    // Away from edges the two agree to the integrator's accuracy. Near an edge the
    // artwork's edge is where its 4 × 4 antialiasing samples put it, within p/8 = 11 µm
    // of the vector edge at 300 dpi; the flux there changes by up to 0.7 % per 10 µm.
    for (xy, h, tol) in [
        ([180.0, -20.0], 8.0, 1e-4),
        ([125.0, 0.0], 10.0, 1e-4),
        ([141.0, -12.0], 8.0, 1e-2),
        ([139.5, -12.0], 6.0, 1e-2),
        ([200.0, 0.5], 8.0, 1e-2),
    ] {
        let pose = SensorPose {
            xy_mm: xy,
            height_mm: h,
            baseline_rad: 0.0,
        };
        let a = flux(&c, &pose, &art);
        let v = flux(&c, &pose, &vector);
        assert!((a - v).abs() <= tol * v, "{xy:?}: artwork {a}, vector {v}");
    }
    assert_eq!(
        art.reflectance([1000.0, 0.0]),
        0.5,
        "beyond the sheet: the work surface"
    );
}

#[test]
fn svg_is_at_one_to_one_scale() {
    let t = TargetDescriptor::teachmover_t();
    let s = svg(&t);
    assert!(s.starts_with("<?xml"));
    assert_eq!(s.matches("<path").count(), 2);
    // Width and height in millimetres: the outline plus the sheet's margin on each side.
    let [x0, x1, y0, y1] = coincide_artwork::target_bounds(&t);
    let m = coincide_artwork::BACKGROUND_MARGIN_MM;
    let attr = |name: &str| -> f64 {
        let start = s.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        let end = start + s[start..].find("mm\"").unwrap();
        s[start..end].parse().unwrap()
    };
    assert!((attr("width") - (x1 - x0 + 2.0 * m)).abs() < 1e-3);
    assert!((attr("height") - (y1 - y0 + 2.0 * m)).abs() < 1e-3);
    // Line B (u = K = 140 mm) is 140 - (x0 - m) mm from the sheet's left edge: the head's
    // outer corners are drawn there.
    let b = format!("{:.4},", 140.0 - (x0 - m));
    assert!(s.contains(&b), "no vertex on line B at x = {b}");
}

/// A target's name that would end an XML comment, open a stylesheet instruction or a
/// script, or break a comment with `--`: the SVG stays well-formed, the name is its
/// `<title>`'s text, and no comment holds it.
#[test]
fn svg_keeps_a_hostile_target_name_as_title_text() {
    for name in [
        "a -- b",
        "--><?xml-stylesheet type=\"text/xsl\" href=\"data:,x\"?><!--",
        "<script>window.__pwned=1</script>",
        "x\"y'z & <b>",
        "bell\u{7} esc\u{1b}[2J",
    ] {
        let mut t = TargetDescriptor::teachmover_t();
        t.name = name.into();
        let s = svg(&t);
        let doc = roxmltree::Document::parse(&s).unwrap_or_else(|e| panic!("{name:?}: {e}\n{s}"));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg");
        let title = root
            .children()
            .find(|n| n.has_tag_name("title"))
            .expect("a <title>");
        let want: String = name
            .chars()
            .map(|c| if u32::from(c) < 0x20 { '\u{fffd}' } else { c })
            .collect();
        assert_eq!(title.text(), Some(want.as_str()), "{s}");
        for n in doc.descendants() {
            assert!(!n.is_comment(), "a comment: {:?}", n.text());
            assert!(!n.is_pi(), "a processing instruction: {:?}", n.pi());
        }
        assert_eq!(root.children().filter(|n| n.is_element()).count(), 5, "{s}");
    }
}

#[test]
fn bad_artwork_and_inks_are_named() {
    let e =
        Raster::read_png(std::path::Path::new("/nonexistent.png"), [0.0; 2], 600.0).unwrap_err();
    assert!(matches!(e, ArtworkError::Read { .. }) && e.to_string().contains("/nonexistent.png"));
    let dir = scratch("bad");
    let p = dir.join("not.png");
    std::fs::write(&p, b"not a png").unwrap();
    assert!(Raster::read_png(&p, [0.0; 2], 600.0)
        .unwrap_err()
        .to_string()
        .contains("cannot read the artwork"));
    let e = Inks::default().get("sepia").unwrap_err().to_string();
    assert!(
        e.contains("unknown ink 'sepia'") && e.contains("carbon-black"),
        "{e}"
    );
    let inks = dir.join("inks.toml");
    std::fs::write(&inks, "toner = 1.5\n").unwrap();
    let e = Inks::with_file(&inks).unwrap_err().to_string();
    assert!(
        e.contains("inks.toner = 1.5: a reflectance must lie in [0, 1]"),
        "{e}"
    );
    assert!(ArtworkSurface::new(
        render(&TargetDescriptor::teachmover_t(), 20.0).unwrap(),
        -0.1,
        0.8,
        0.5
    )
    .is_err());
}
