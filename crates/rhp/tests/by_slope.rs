//! The default oracle's automatic choice between a moderate and a large-slope oracle.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use lgrhp_oracle::{INPUT_DIM, OUTPUT_DIM};
use lgrhp_rhp::{
    load_default_oracle, BySlope, Predictor, LARGE_SLOPE_ORACLE, MODERATE_COMPANION_ORACLE,
};
use lgrhp_terrain::{tilted_patch, TiltKind};

struct Constant(f64);

impl Predictor for Constant {
    fn predict(&self, _x: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], String> {
        Ok([self.0; OUTPUT_DIM])
    }
}

#[test]
fn by_slope_chooses_by_the_steepest_patch_of_the_terrain() {
    let b = BySlope {
        moderate: Arc::new(Constant(1.0)),
        large: Arc::new(Constant(2.0)),
    };
    let x = [0.0; INPUT_DIM];
    let p = |kind, deg: f64| tilted_patch(0.2, 0.775, 0.0, 1.0, kind, deg.to_radians());
    let moderate = [p(TiltKind::XPositive, 11.0), p(TiltKind::YNegative, 5.0)];
    assert_eq!(b.predict_on(&x, &moderate).unwrap()[0], 1.0);
    let with_slope = [p(TiltKind::XPositive, 11.0), p(TiltKind::YPositive, 17.0)];
    assert_eq!(b.predict_on(&x, &with_slope).unwrap()[0], 2.0);
    // 15° is the threshold (LARGE_SLOPE_THRESHOLD, the one of the default slack)
    assert_eq!(
        b.predict_on(&x, &[p(TiltKind::XNegative, 14.9)]).unwrap()[0],
        1.0
    );
    assert_eq!(
        b.predict_on(&x, &[p(TiltKind::XNegative, 15.1)]).unwrap()[0],
        2.0
    );
    // without a preview: the moderate one
    assert_eq!(b.predict(&x).unwrap()[0], 1.0);
    assert_eq!(b.predict_on(&x, &[]).unwrap()[0], 1.0);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// `load_default_oracle`: the default alone, or BySlope over it and `large-slope` beside it.
#[test]
fn the_default_pairs_with_a_large_slope_oracle_beside_it() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = std::env::temp_dir().join(format!("lgrhp_by_slope_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    copy_dir(&repo.join("oracles/default"), &tmp.join("default"));
    let x = {
        let mut x = [0.0; INPUT_DIM];
        x[2] = 0.75;
        x
    };
    let steep = [tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::YPositive, 0.4)];
    let alone = load_default_oracle(&tmp.join("default")).unwrap();
    let y_default = alone.predict(&x).unwrap();
    assert_eq!(
        alone.predict_on(&x, &steep).unwrap(),
        y_default,
        "no large-slope oracle yet"
    );
    // a different network as the large-slope oracle
    copy_dir(&repo.join("oracles/both"), &tmp.join(LARGE_SLOPE_ORACLE));
    let y_other = lgrhp_oracle::Oracle::load(&tmp.join(LARGE_SLOPE_ORACLE))
        .unwrap()
        .predict(&x)
        .unwrap();
    assert_ne!(y_other, y_default);
    let paired = load_default_oracle(&tmp.join("default")).unwrap();
    assert_eq!(paired.predict(&x).unwrap(), y_default);
    assert_eq!(paired.predict_on(&x, &steep).unwrap(), y_other);
    // a broken large-slope oracle is an error naming it, not a silent fallback
    std::fs::write(
        tmp.join(LARGE_SLOPE_ORACLE).join("model.safetensors"),
        b"junk",
    )
    .unwrap();
    let e = load_default_oracle(&tmp.join("default")).err().unwrap();
    assert!(e.contains(LARGE_SLOPE_ORACLE), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// With a moderate-terrain companion beside it, the default's prediction on moderate terrain is
/// the mean of the two; on a large slope the large-slope oracle's alone. The shipped directories
/// are the configuration `lgrhp` runs with.
#[test]
fn the_default_averages_with_its_moderate_companion_beside_it() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = std::env::temp_dir().join(format!("lgrhp_companion_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    for name in ["default", MODERATE_COMPANION_ORACLE, LARGE_SLOPE_ORACLE] {
        copy_dir(&repo.join("oracles").join(name), &tmp.join(name));
    }
    let mut x = [0.0; INPUT_DIM];
    x[2] = 0.75;
    let one = |name: &str| {
        lgrhp_oracle::Oracle::load(&tmp.join(name))
            .unwrap()
            .predict(&x)
            .unwrap()
    };
    let (a, b, l) = (
        one("default"),
        one(MODERATE_COMPANION_ORACLE),
        one(LARGE_SLOPE_ORACLE),
    );
    assert_ne!(a, b);
    let o = load_default_oracle(&tmp.join("default")).unwrap();
    let flat = [tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::YPositive, 0.1)];
    let steep = [tilted_patch(0.2, 0.775, 0.0, 1.0, TiltKind::YPositive, 0.4)];
    let y = o.predict_on(&x, &flat).unwrap();
    for k in 0..OUTPUT_DIM {
        assert!(
            (y[k] - 0.5 * (a[k] + b[k])).abs() <= 1e-12 * (1.0 + y[k].abs()),
            "output {k}"
        );
    }
    assert_eq!(o.predict_on(&x, &steep).unwrap(), l);
    // a broken companion is an error naming it
    std::fs::write(
        tmp.join(MODERATE_COMPANION_ORACLE)
            .join("model.safetensors"),
        b"junk",
    )
    .unwrap();
    let e = load_default_oracle(&tmp.join("default")).err().unwrap();
    assert!(e.contains(MODERATE_COMPANION_ORACLE), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
