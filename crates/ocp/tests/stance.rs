//! The double-support certificate (`lgrhp_ocp::stance`) against an independent LP (scipy/HiGHS, run
//! by hand: `python3 tools/stance_lp.py TERRAIN 5 6`), against the polytopes it is built from, and against terrains the
//! planner is known to cross.

use std::path::PathBuf;

use lgrhp_ocp::robot::{Foot, KinematicModel, COM_HEIGHT_MAX, COM_HEIGHT_MIN};
use lgrhp_ocp::stance::{
    double_support, every_step_possible, first_possible_slope_draw, terrain_stances, worst_stance,
    StanceError,
};
use lgrhp_terrain::suite::{generate_file_with_draw, load_terrains};
use lgrhp_terrain::{
    tilted_patch, GeneratorKind, Manifest, Patch, Split, Terrain, TiltKind, Vector3,
};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The CS2 terrain of `seed` with the seed's **first** slope draw (the suite replaces the impossible
/// ones).
fn cs2(seed: u64) -> Terrain {
    generate_file_with_draw(GeneratorKind::LargeSlope, seed, 12, 0)
        .validate()
        .unwrap()
}

/// Step 5 lands the right foot on the slope (left on patch 4), step 6 the left foot on patch 6.
/// Margins from `lgrhp terrain generate --kind large-slope --seed S --slope-draw 0 --out T.json;
/// python3 tools/stance_lp.py T.json 5 6` (HiGHS).
#[test]
fn slope_margins_match_an_independent_lp() {
    let cases = [
        (1004, 0.024446, 0.010958),
        (1009, 0.100000, 0.100000),
        (1039, -0.014338, 0.020385),
        (1044, -0.012526, 0.025566),
        (1064, -0.003056, 0.021246),
        (1099, 0.051085, 0.025663),
    ];
    let model = KinematicModel::talos();
    for (seed, before, after) in cases {
        let st = terrain_stances(model, &cs2(seed));
        let m5 = st[6].margin();
        let m6 = st[7].margin();
        assert_eq!(st[6].step, Some(5));
        assert_eq!(
            (st[6].left_patch.as_str(), st[6].right_patch.as_str()),
            ("patches[4]", "patches[5]")
        );
        assert!(
            (m5 - before).abs() < 2e-5,
            "seed {seed} step 5: {m5} vs {before}"
        );
        assert!(
            (m6 - after).abs() < 2e-5,
            "seed {seed} step 6: {m6} vs {after}"
        );
    }
}

/// The stance the LP returns really has its margin, by the polytopes' own `violation`.
#[test]
fn witness_has_the_margin() {
    let model = KinematicModel::talos();
    let t = cs2(1009);
    for step in [2, 5, 6] {
        let (l, r) = if step % 2 == 0 {
            (step, step - 1)
        } else {
            (step - 1, step)
        };
        let (lp, rp) = (&t.patches[l], &t.patches[r]);
        let s = double_support(model, lp, rp).unwrap();
        assert!(s.margin > 0.0);
        for (foot, patch, p) in [(Foot::Left, lp, s.left), (Foot::Right, rp, s.right)] {
            let local = patch.rotation().tr_mul(&(s.com - p));
            let v = model
                .com_polytope(foot)
                .violation(&[local.x, local.y, local.z]);
            assert!(
                v <= -s.margin + 1e-6,
                "step {step} {foot} CoM: {v} vs margin {}",
                s.margin
            );
            assert!(local.z >= COM_HEIGHT_MIN + s.margin - 1e-6);
            assert!(local.z <= COM_HEIGHT_MAX - s.margin + 1e-6);
            // on the plane, the whole foot inside the patch
            assert!((patch.normal().dot(&p) - patch.plane_offset()).abs() < 1e-7);
            for c in patch.foot_corners(&p) {
                assert!(
                    patch.outside_distance(&c) < 1e-7,
                    "step {step} {foot} corner outside"
                );
            }
        }
        let rel = |m: Foot, pm: Vector3<f64>, reference_patch: &Patch, pr: Vector3<f64>| {
            let d = reference_patch.rotation().tr_mul(&(pm - pr));
            model
                .foot_polytope(m, m.other())
                .violation(&[d.x, d.y, d.z])
        };
        assert!(rel(Foot::Right, s.right, lp, s.left) <= -s.margin + 1e-6);
        assert!(rel(Foot::Left, s.left, rp, s.right) <= -s.margin + 1e-6);
    }
}

/// Every double support of the CS1 test terrains, which the long-horizon baselines walk in ≥ 99.5 %
/// of cycles, has room (the least, 8.3 mm, at step 39 of cs1-seed-4: `lgrhp terrain stances`).
#[test]
fn cs1_terrains_have_positive_margins_everywhere() {
    let model = KinematicModel::talos();
    let spec = repo().join("terrains/cs1/manifest.json");
    let terrains = load_terrains(spec.to_str().unwrap()).unwrap();
    assert_eq!(terrains.len(), 20);
    for (name, f) in terrains {
        let t = f.validate().unwrap();
        let st = terrain_stances(model, &t);
        assert_eq!(st.len(), t.patches.len() + 1);
        let w = worst_stance(&st).unwrap();
        assert!(
            w.margin() > 0.0,
            "{name}: step {:?} margin {}",
            w.step,
            w.margin()
        );
    }
}

#[test]
fn a_patch_too_small_for_the_foot_is_named() {
    let model = KinematicModel::talos();
    let ok = tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::Flat, 0.0);
    let tiny = tilted_patch(0.2, 0.3, -1.0, 0.0, TiltKind::Flat, 0.0); // 0.1 m < 0.22 m foot
    assert_eq!(
        double_support(model, &ok, &tiny),
        Err(StanceError::FootDoesNotFit(Foot::Right))
    );
    assert_eq!(
        double_support(model, &tiny, &ok),
        Err(StanceError::FootDoesNotFit(Foot::Left))
    );
}

/// The CS2 suite keeps, for every seed, the first slope draw that leaves a double support at every
/// step: `slope_draws` of the manifest lists exactly the seeds whose first draw does not, with the
/// draw `lgrhp terrain generate` picks. Each listed seed's earlier draws are certified impossible.
#[test]
fn cs2_manifest_slope_draws_are_the_first_possible_ones() {
    let model = KinematicModel::talos();
    let m = Manifest::read(&repo().join("terrains/cs2/manifest.json")).unwrap();
    let mut listed = 0;
    for seed in m.seeds(Split::All) {
        let want = first_possible_slope_draw(model, seed, m.steps)
            .unwrap_or_else(|| panic!("seed {seed}: no possible draw"));
        let have = m.slope_draws.get(&seed).copied().unwrap_or(0);
        assert_eq!(
            have, want,
            "seed {seed}: the manifest's slope draw is {have}, the first possible one is {want}"
        );
        if want > 0 {
            listed += 1;
            let st = terrain_stances(model, &cs2(seed));
            let w = worst_stance(&st).unwrap();
            assert!(
                w.margin() < 0.0 && matches!(w.step, Some(5 | 6)),
                "seed {seed}"
            );
        }
        // the terrain the suite uses is possible everywhere
        assert!(every_step_possible(
            model,
            &m.generate(seed).unwrap().validate().unwrap()
        ));
    }
    assert_eq!(listed, m.slope_draws.len());
    assert_eq!(listed, 31); // 15 of the seeds 1000–1099, 16 of the sealed test seeds 91000–91099
}
