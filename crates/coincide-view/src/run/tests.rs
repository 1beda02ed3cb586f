use super::extract::ink;
use super::*;

fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let ([xi, yi], [xj, yj]) = (poly[i], poly[j]);
        if (yi > p[1]) != (yj > p[1]) && p[0] < (xj - xi) * (p[1] - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[test]
fn the_drawn_ink_is_where_the_target_is_dark() {
    for e in [0.0, 3.0] {
        let mut t = TargetDescriptor::teachmover_t();
        t.line_a.e_mm = e;
        t.line_a.azimuth_deg = 7.0;
        let polys = ink(&t, e);
        let (mut dark, mut checked) = (0, 0);
        // A grid offset from every round edge.
        for i in 0..300 {
            for k in 0..200 {
                let p = [-10.0 + 0.9137 * f64::from(i), -60.0 + 0.8731 * f64::from(k)];
                let drawn = polys.iter().any(|q| inside(q, p));
                assert_eq!(drawn, t.is_dark(p), "e = {e}, at {p:?}");
                dark += usize::from(drawn);
                checked += 1;
            }
        }
        assert!(dark > checked / 50, "{dark} of {checked}");
    }
}

#[test]
fn a_motion_is_drawn_from_its_start_to_its_end() {
    let arm = ArmConfig::teachmover();
    let a = Joints::from_deg(-8.0, 38.0, 277.0);
    let b = Joints::from_deg(-8.0, 30.0, 277.0);
    let poses = interpolate(&arm, Some(a), b, MAX_FRAMES_PER_REQUEST);
    assert_eq!(poses.len(), 16, "one pose per 0.5°");
    assert_eq!(poses.last(), Some(&Pose::of(&arm, &b)));
    assert!((poses[0].joints_deg[1] - 37.5).abs() < 1e-9);
    assert_eq!(interpolate(&arm, None, b, 40), vec![Pose::of(&arm, &b)]);
    // A long motion is capped.
    let c = Joints::from_deg(20.0, 38.0, 277.0);
    assert_eq!(
        interpolate(&arm, Some(a), c, MAX_FRAMES_PER_REQUEST).len(),
        MAX_FRAMES_PER_REQUEST
    );
    assert_eq!(interpolate(&arm, Some(a), c, 1).len(), 1);
}
