use super::*;

const EPS: f64 = 1e-12;

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).amax() <= tol
}

fn flat_unit() -> Patch {
    Patch::new([
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
    ])
    .expect("valid flat patch")
}

/// The expected (t_x, t_y, n) of table 3.2.
fn table_frame(kind: TiltKind, th: f64) -> [Vector3<f64>; 3] {
    let (s, c) = th.sin_cos();
    match kind {
        TiltKind::Flat => [Vector3::x(), Vector3::y(), Vector3::z()],
        TiltKind::XPositive => [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, c, s),
            Vector3::new(0.0, -s, c),
        ],
        TiltKind::XNegative => [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, c, -s),
            Vector3::new(0.0, s, c),
        ],
        TiltKind::YPositive => [
            Vector3::new(c, 0.0, -s),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(s, 0.0, c),
        ],
        TiltKind::YNegative => [
            Vector3::new(c, 0.0, s),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(-s, 0.0, c),
        ],
    }
}

#[test]
fn tilted_frames_match_table() {
    let kinds = [TiltKind::Flat]
        .into_iter()
        .chain(TiltKind::TILTED)
        .collect::<Vec<_>>();
    for &kind in &kinds {
        for &th in &[0.08, 0.137, 0.2, 17f64.to_radians(), 26f64.to_radians()] {
            let p = tilted_patch(0.775, 1.35, 0.0, 1.0, kind, th);
            let th = if kind == TiltKind::Flat { 0.0 } else { th };
            let [tx, ty, n] = table_frame(kind, th);
            assert!(close(&p.tx(), &tx, EPS), "{kind} {th}: tx {}", p.tx());
            assert!(close(&p.ty(), &ty, EPS), "{kind} {th}: ty {}", p.ty());
            assert!(close(&p.normal(), &n, EPS), "{kind} {th}: n {}", p.normal());
            let r = p.rotation();
            assert!(close(&r.column(0).into(), &tx, EPS));
            assert!(close(&r.column(1).into(), &ty, EPS));
            assert!(close(&r.column(2).into(), &n, EPS));
            assert!((r.transpose() * r - Matrix3::identity()).amax() < EPS);
            assert!((p.slope() - th).abs() < EPS, "{kind}: slope {}", p.slope());
            assert!(p.centre().z.abs() < EPS);
            assert!((p.centre().x - 1.0625).abs() < EPS);
            assert!((p.centre().y - 0.5).abs() < EPS);
            // Footprint unchanged.
            let v = p.vertices_array();
            assert_eq!(
                [v[0][0], v[0][1], v[1][0], v[1][1]],
                [1.35, 1.0, 0.775, 1.0]
            );
            assert_eq!(
                [v[2][0], v[2][1], v[3][0], v[3][1]],
                [0.775, 0.0, 1.35, 0.0]
            );
            // The plane passes through every vertex.
            for q in p.vertices() {
                assert!((p.normal().dot(q) - p.plane_offset()).abs() < EPS);
                assert!(p.outside_distance(q) < EPS);
            }
            assert!(close(&p.to_local(&n), &Vector3::z(), EPS));
        }
    }
}

#[test]
fn tilt_z_offsets_match_table() {
    let th: f64 = 0.1;
    let (l, w) = (0.575, 1.0);
    let dx = 0.5 * l * th.tan();
    let dy = 0.5 * w * th.tan();
    let cases = [
        (TiltKind::XPositive, [dy, dy, -dy, -dy]),
        (TiltKind::XNegative, [-dy, -dy, dy, dy]),
        (TiltKind::YPositive, [-dx, dx, dx, -dx]),
        (TiltKind::YNegative, [dx, -dx, -dx, dx]),
        (TiltKind::Flat, [0.0; 4]),
    ];
    for (kind, z) in cases {
        let p = tilted_patch(0.2, 0.775, -1.0, 0.0, kind, th);
        let v = p.vertices_array();
        for i in 0..4 {
            assert!((v[i][2] - z[i]).abs() < EPS, "{kind} p{}", i + 1);
        }
    }
}

#[test]
fn tilt_kind_names() {
    let json = serde_json::to_string(&TiltKind::XPositive).expect("serialise");
    assert_eq!(json, "\"x_positive\"");
    let k: TiltKind = serde_json::from_str("\"y_negative\"").expect("deserialise");
    assert_eq!(k, TiltKind::YNegative);
    for k in [TiltKind::Flat].into_iter().chain(TiltKind::TILTED) {
        assert_eq!(
            serde_json::to_string(&k).expect("serialise"),
            format!("\"{k}\"")
        );
        assert_eq!(k.name().parse::<TiltKind>(), Ok(k));
    }
    let err = "sideways".parse::<TiltKind>().expect_err("unknown name");
    assert!(err.contains("sideways"));
}

#[test]
fn alpha_round_trip_and_corners() {
    for kind in TiltKind::TILTED {
        let p = tilted_patch(0.2, 0.775, 0.0, 1.0, kind, 0.15);
        let v = p.vertices();
        let a3 = p.alpha(&v[2]);
        let a1 = p.alpha(&v[0]);
        let a2 = p.alpha(&v[1]);
        let a4 = p.alpha(&v[3]);
        for (got, want) in [
            (a3, [0.0, 0.0]),
            (a1, [1.0, 1.0]),
            (a2, [0.0, 1.0]),
            (a4, [1.0, 0.0]),
        ] {
            assert!((got[0] - want[0]).abs() < EPS && (got[1] - want[1]).abs() < EPS);
        }
        for a in [[0.3, 0.7], [0.5, 0.5], [0.19, 0.94], [-0.2, 1.3]] {
            let q = p.from_alpha(a);
            let b = p.alpha(&q);
            assert!((a[0] - b[0]).abs() < EPS && (a[1] - b[1]).abs() < EPS);
        }
        // Exact formula for rectangles (formulation 5.3).
        let q = p.from_alpha([0.4, 0.25]);
        let r1 = v[0] - v[1];
        let r2 = v[1] - v[2];
        let d = q - v[2];
        let exact = [
            d.dot(&r1) / r1.norm_squared(),
            d.dot(&r2) / r2.norm_squared(),
        ];
        let got = p.alpha(&q);
        assert!((exact[0] - got[0]).abs() < EPS && (exact[1] - got[1]).abs() < EPS);
    }
}

#[test]
fn alpha_general_quad() {
    // A sheared (non-rectangular) convex planar quad.
    let p = Patch::new([
        [1.2, 1.0, 0.1],
        [-0.8, 1.0, 0.1],
        [-1.0, -1.0, -0.1],
        [1.0, -1.0, -0.1],
    ])
    .expect("valid parallelogram");
    for a in [[0.0, 0.0], [1.0, 1.0], [0.3, 0.6], [1.0, 0.0]] {
        let q = p.from_alpha(a);
        let b = p.alpha(&q);
        assert!(
            (a[0] - b[0]).abs() < EPS && (a[1] - b[1]).abs() < EPS,
            "{a:?} {b:?}"
        );
    }
    assert!(close(&p.from_alpha([1.0, 0.0]), &p.vertices()[3], EPS));
    // Off-plane points project (least squares) onto the plane.
    let q = p.from_alpha([0.3, 0.6]) + p.normal() * 0.2;
    let b = p.alpha(&q);
    assert!((b[0] - 0.3).abs() < EPS && (b[1] - 0.6).abs() < EPS);
    // ty is orthogonal to tx even though the corner at p2 is not square.
    assert!(p.tx().dot(&p.ty()).abs() < EPS);
    assert!((p.ty().norm() - 1.0).abs() < EPS);
}

#[test]
fn outside_distance_flat() {
    let p = flat_unit();
    assert_eq!(p.outside_distance(&Vector3::new(0.0, 0.0, 0.0)), 0.0);
    assert_eq!(p.outside_distance(&Vector3::new(0.99, -0.5, 0.0)), 0.0);
    assert!((p.outside_distance(&Vector3::new(1.5, 0.0, 0.0)) - 0.5).abs() < EPS);
    assert!((p.outside_distance(&Vector3::new(0.0, -1.25, 0.0)) - 0.25).abs() < EPS);
    assert!((p.outside_distance(&Vector3::new(0.0, 0.0, 0.3)) - 0.3).abs() < EPS);
    assert!((p.outside_distance(&Vector3::new(-1.1, 1.2, -0.05)) - 0.2).abs() < EPS);
    // Half-spaces: unit, outward, through the edge.
    let hs = p.edge_halfspaces();
    let want = [Vector3::y(), -Vector3::x(), -Vector3::y(), Vector3::x()];
    for ((a, b), w) in hs.iter().zip(want) {
        assert!(close(a, &w, EPS));
        assert!((b - 1.0).abs() < EPS);
    }
}

#[test]
fn outside_distance_tilted() {
    let p = tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::YPositive, 0.2);
    let c = p.centre();
    assert_eq!(p.outside_distance(&c), 0.0);
    // 0.1 beyond the x_max edge along t_x (in the plane).
    let half = 0.5 * (p.vertices()[0] - p.vertices()[1]).norm();
    let q = c + p.tx() * (half + 0.1);
    assert!((p.outside_distance(&q) - 0.1).abs() < EPS);
    // 0.05 above the plane at the centre.
    let q = c + p.normal() * 0.05;
    assert!((p.outside_distance(&q) - 0.05).abs() < EPS);
    for (a, _) in p.edge_halfspaces() {
        assert!(a.dot(&p.normal()).abs() < EPS);
        assert!((a.norm() - 1.0).abs() < EPS);
    }
    let h = p.halfspace_vector();
    for v in p.vertices() {
        for i in 0..4 {
            let a = Vector3::new(h[3 * i], h[3 * i + 1], h[3 * i + 2]);
            assert!(a.dot(v) <= h[15 + i] + EPS);
        }
        let e = Vector3::new(h[12], h[13], h[14]);
        assert!((e.dot(v) - h[19]).abs() < EPS);
    }
}

#[test]
fn foot_corners_inside_patch() {
    for kind in [TiltKind::Flat].into_iter().chain(TiltKind::TILTED) {
        let p = tilted_patch(0.2, 0.775, 0.0, 1.0, kind, 0.2);
        let c = p.centre();
        let corners = p.foot_corners(&c);
        let offsets = p.foot_corner_offsets();
        for (k, o) in corners.iter().zip(offsets) {
            assert!(p.outside_distance(k) < EPS, "{kind}");
            assert!(close(&(k - c), &o, EPS));
            let l = p.to_local(&o);
            assert!((l.x.abs() - FOOT_HALF_LENGTH).abs() < EPS);
            assert!((l.y.abs() - FOOT_HALF_WIDTH).abs() < EPS);
            assert!(l.z.abs() < EPS);
        }
        // FL, FR, RL, RR.
        let l: Vec<_> = offsets.iter().map(|o| p.to_local(o)).collect();
        assert!(l[0].x > 0.0 && l[0].y > 0.0);
        assert!(l[1].x > 0.0 && l[1].y < 0.0);
        assert!(l[2].x < 0.0 && l[2].y > 0.0);
        assert!(l[3].x < 0.0 && l[3].y < 0.0);
        // A foot hanging over the edge is outside by the overhang.
        let q = p.from_alpha([1.0, 0.5]);
        let worst = p
            .foot_corners(&q)
            .iter()
            .map(|k| p.outside_distance(k))
            .fold(0.0, f64::max);
        assert!((worst - FOOT_HALF_LENGTH).abs() < EPS);
    }
}

#[test]
fn transformed_vertices_into_own_frame() {
    let p = tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::XNegative, 0.12);
    let v = p.transformed_vertices(&p.vertices()[2], &p.rotation());
    // In its own frame with p3 at the origin, the patch is the flat rectangle [0, L] x [0, W'].
    let w = 1.0 / 0.12f64.cos();
    let want = [
        [0.575, w, 0.0],
        [0.0, w, 0.0],
        [0.0, 0.0, 0.0],
        [0.575, 0.0, 0.0],
    ];
    for (a, b) in v.iter().zip(want) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < EPS, "{v:?}");
        }
    }
    let q = Patch::new(v).expect("transformed patch is valid");
    assert!(close(&q.normal(), &Vector3::z(), EPS));
}

#[test]
fn serde_round_trip() {
    let p = tilted_patch(0.2, 0.775, -1.0, 0.0, TiltKind::YNegative, 0.18);
    let s = serde_json::to_string(&p).expect("serialise");
    let q: Patch = serde_json::from_str(&s).expect("deserialise");
    assert_eq!(p, q);
    let bad = "[[1,1,0],[1,-1,0],[-1,-1,0],[-1,1,0]]";
    let err = serde_json::from_str::<Patch>(bad).expect_err("clockwise");
    assert!(err.to_string().contains("clockwise"), "{err}");
}

#[test]
fn from_vecs_checks_shape() {
    let ok = vec![
        vec![1.0, 1.0, 0.0],
        vec![-1.0, 1.0, 0.0],
        vec![-1.0, -1.0, 0.0],
        vec![1.0, -1.0, 0.0],
    ];
    assert_eq!(Patch::from_vecs(&ok), Ok(flat_unit()));
    assert_eq!(
        Patch::from_vecs(&ok[..3]),
        Err(PatchError::WrongVertexCount { got: 3 })
    );
    let mut bad = ok.clone();
    bad[2].push(0.0);
    match Patch::from_vecs(&bad) {
        Err(PatchError::Degenerate { what }) => {
            assert!(
                what.contains("p3") && what.contains("4 coordinates"),
                "{what}"
            )
        }
        other => panic!("expected Degenerate, got {other:?}"),
    }
}

#[test]
fn validation_errors() {
    let good = [
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
    ];
    assert!(Patch::new(good).is_ok());

    // Non-planar by 1e-3.
    let mut v = good;
    v[3][2] = 1e-3;
    match Patch::new(v) {
        Err(PatchError::NotPlanar { distance }) => assert!((distance - 1e-3).abs() < 1e-12),
        other => panic!("expected NotPlanar, got {other:?}"),
    }
    // Within tolerance is accepted.
    let mut v = good;
    v[3][2] = 0.5e-6;
    assert!(Patch::new(v).is_ok());

    // NaN and infinity.
    let mut v = good;
    v[1][0] = f64::NAN;
    assert_eq!(Patch::new(v), Err(PatchError::NonFinite { vertex: 1 }));
    let mut v = good;
    v[3][2] = f64::INFINITY;
    assert_eq!(Patch::new(v), Err(PatchError::NonFinite { vertex: 3 }));

    // Three vertices.
    let three: Vec<Vec<f64>> = good[..3].iter().map(|p| p.to_vec()).collect();
    assert_eq!(
        Patch::from_vecs(&three),
        Err(PatchError::WrongVertexCount { got: 3 })
    );

    // Clockwise order.
    let cw = [good[0], good[3], good[2], good[1]];
    assert_eq!(Patch::new(cw), Err(PatchError::NotCounterClockwise));
    let tilted_cw = {
        let p = tilted_patch(0.0, 1.0, 0.0, 1.0, TiltKind::XPositive, 0.3).vertices_array();
        [p[3], p[2], p[1], p[0]]
    };
    assert_eq!(Patch::new(tilted_cw), Err(PatchError::NotCounterClockwise));

    // Duplicate vertex.
    let dup = [good[0], good[0], good[2], good[3]];
    assert!(matches!(
        Patch::new(dup),
        Err(PatchError::Degenerate { .. })
    ));

    // Collinear p1, p2, p3.
    let col = [
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ];
    assert!(matches!(
        Patch::new(col),
        Err(PatchError::Degenerate { .. })
    ));

    // Tiny area (thin sliver with long edges).
    let sliver = [
        [1.0, 1e-7, 0.0],
        [-1.0, 1e-7, 0.0],
        [-1.0, -1e-7, 0.0],
        [1.0, -1e-7, 0.0],
    ];
    assert!(matches!(
        Patch::new(sliver),
        Err(PatchError::Degenerate { .. })
    ));

    // Non-convex (dart) and self-intersecting (bow tie).
    let dart = [
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [-0.5, 0.0, 0.0],
    ];
    assert_eq!(Patch::new(dart), Err(PatchError::NotConvex));
    let bow = [good[0], good[2], good[1], good[3]];
    assert_eq!(Patch::new(bow), Err(PatchError::NotConvex));

    // Overhanging / too steep normal: slopes of 85 degrees and 92 degrees.
    for deg in [85.0f64, 92.0] {
        let t = deg.to_radians();
        let (s, c) = t.sin_cos();
        // A 1 x 1 square with t_x = (1,0,0), t_y = (0, cos, sin).
        let v = [[1.0, c, s], [0.0, c, s], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        match Patch::new(v) {
            Err(PatchError::NormalNotUp { nz }) => assert!((nz - c).abs() < 1e-12),
            other => panic!("{deg}: expected NormalNotUp, got {other:?}"),
        }
    }
    // 84 degrees is still accepted.
    let t = 84f64.to_radians();
    let v = [
        [1.0, t.cos(), t.sin()],
        [0.0, t.cos(), t.sin()],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    assert!(Patch::new(v).is_ok());
}

#[test]
fn error_messages_are_sentences() {
    let e = PatchError::NotPlanar { distance: 3.2e-3 };
    assert_eq!(
        e.to_string(),
        "patch is not planar: vertex p4 lies 3.200e-3 m off the plane of p1, p2, p3 (tolerance 1e-6)"
    );
    assert_eq!(
        PatchError::NonFinite { vertex: 0 }.to_string(),
        "vertex p1 has a coordinate that is NaN or infinite"
    );
    assert!(PatchError::WrongVertexCount { got: 3 }
        .to_string()
        .contains("got 3"));
    assert!(PatchError::NormalNotUp { nz: 0.05 }
        .to_string()
        .contains("0.0500"));
}

#[test]
#[should_panic(expected = "not a valid patch")]
fn tilted_patch_panics_on_empty_rectangle() {
    let _ = tilted_patch(1.0, 1.0, 0.0, 1.0, TiltKind::Flat, 0.0);
}
