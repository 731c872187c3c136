//! Deterministic terrain generators (formulation 3.1–3.2).
//!
//! [`moderate`] builds the authors' CS1 "moderate slope" terrain: two flat initial patches under the feet
//! and a row of contact patches, left and right side by side, each tilted about one axis by a small angle.
//! [`flat`] builds the same layout with every patch horizontal.
//!
//! # Layout
//!
//! * Initial patches, flat at `z = 0`: left `x ∈ [−0.2, 0.2]`, `y ∈ [0, 1]`; right `x ∈ [−0.2, 0.2]`,
//!   `y ∈ [−1, 0]`.
//! * Contact patch `k` (0-based, the landing surface of step `k`; the left foot swings first, so even `k`
//!   are left patches and odd `k` right patches): `x ∈ [0.2 + 0.575⌊k/2⌋, 0.775 + 0.575⌊k/2⌋]`,
//!   `y ∈ [0, 1]` for even `k`, `y ∈ [−1, 0]` for odd `k`. The footprints tile the ground without gaps.
//! * Vertex order p1 (x+,y+), p2 (x−,y+), p3 (x−,y−), p4 (x+,y−), centre at `z = 0` (see
//!   [`tilted_patch`]).
//!
//! # Randomness
//!
//! Each contact patch gets a tilt kind drawn uniformly from [`TiltKind::TILTED`] and an angle drawn from
//! `U(0.08, 0.2)` rad, rounded to 3 decimals. The draws come from a SplitMix64 generator written out in
//! this file and seeded with `seed`, two draws per patch in patch order (kind, then angle), so
//!
//! * the terrain of a seed is the same on every platform and in every version of this crate (no external
//!   generator whose stream could change);
//! * `moderate(seed, m)` is a prefix of `moderate(seed, n)` for `m ≤ n`.
//!
//! This is **not** numpy's stream: the same seed does not give the authors' terrain of that seed (their
//! `np.random.choice` draws all 200 kinds first, then the angles, from a Mersenne Twister). Terrains of
//! this generator have the same distribution, not the same samples.
//!
//! # Large slope (CS2, formulation 3.3)
//!
//! [`large_slope`] is [`moderate`] of the same seed and length, except that contact patch
//! [`LARGE_SLOPE_INDEX`] (= 5, the 6th contact patch, a right patch) is replaced by its flat footprint
//! tilted by a large angle: kind uniform over [`TiltKind::TILTED`], angle `θ ~ U(17°, 25°)` drawn in
//! degrees, converted to radians and rounded to 3 decimals (so `θ ∈ [0.297, 0.436]` rad, still inside
//! `[17°, 25°]`). The paper says 17–25°, the authors' code draws from 17–26° (formulation 9.7); this
//! follows the paper.
//!
//! The two draws (kind, then angle, as for the moderate patches) come from a second SplitMix64 stream,
//! seeded with the first output of `SplitMix64(seed ^ LARGE_SLOPE_STREAM_KEY)` (see
//! [`LARGE_SLOPE_STREAM_KEY`]), so the moderate stream of the seed is untouched: every patch but the
//! slope is bit for bit the patch of `moderate(seed, n)`.
//!
//! **Departure from the authors.** They build a CS2 terrain from a successful CS1 ground-truth rollout:
//! the episode starts from the state of round 12 or 13 of that rollout, on the (generally tilted) patches
//! under its feet, with the following contact patches. We start instead at rest on the two flat initial
//! patches (the "null" initial condition of formulation 4.2), with the slope as the 6th contact patch.
//! As in the authors' episodes the foot lands on the slope at cycle 5 and leaves it at cycle 7, and with
//! a 4-step horizon the slope enters the horizon at cycle 2, so the 8-cycle episodes and their scored
//! window (cycles 2–7) keep their meaning; what differs is that the state at cycle 0 is at rest and the
//! patches before the slope are fresh moderate ones rather than the continuation of a rollout.

use crate::{tilted_patch, Patch, TiltKind};

pub use crate::suite::{generate_file, GeneratorKind};

/// Length of a contact patch along `x` (m), the `Projected_Length` of the authors' generator.
pub const PATCH_LENGTH: f64 = 0.575;
/// Width of a contact patch along `y` (m), the `Projected_Width` of the authors' generator.
pub const PATCH_WIDTH: f64 = 1.0;
/// `x` of the front edge of the initial patches and of the rear edge of the first contact patches (m).
pub const START_X_MAX: f64 = 0.2;
/// `x` of the rear edge of the initial patches (m).
pub const START_X_MIN: f64 = -0.2;
/// Smallest tilt angle of [`moderate`] (rad), before rounding.
pub const MODERATE_ANGLE_MIN: f64 = 0.08;
/// Largest tilt angle of [`moderate`] (rad), before rounding.
pub const MODERATE_ANGLE_MAX: f64 = 0.2;

/// A generated terrain: the patches under the feet at the start and the landing patch of every step.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingTerrain {
    /// The flat patch under the left foot at the start.
    pub left_start: Patch,
    /// The flat patch under the right foot at the start.
    pub right_start: Patch,
    /// Contact patch `k`: the landing surface of step `k` (left foot for even `k`).
    pub patches: Vec<Patch>,
    /// The tilt kind of each contact patch.
    pub kinds: Vec<TiltKind>,
    /// The tilt angle (rad) of each contact patch (0 for flat ones).
    pub angles: Vec<f64>,
}

impl MovingTerrain {
    /// The landing patches of the `n` steps planned at cycle `r`: contact patches `r … r+n−1`.
    ///
    /// # Panics
    ///
    /// If the terrain has fewer than `r + n` contact patches.
    pub fn horizon(&self, r: usize, n: usize) -> &[Patch] {
        &self.patches[r..r + n]
    }
}

/// The footprint `(x_min, x_max, y_min, y_max)` of contact patch `k` (formulation 3.1).
pub fn contact_footprint(k: usize) -> (f64, f64, f64, f64) {
    // Both edges as `0.2 + 0.575 j`, so that the front edge of a patch is bit for bit the rear edge of the
    // next one on the same side (and patch 0 ends at 0.2 + 0.575 = 0.7749999999999999, as in the authors'
    // numpy terrain).
    let x_min = START_X_MAX + PATCH_LENGTH * (k / 2) as f64;
    let x_max = START_X_MAX + PATCH_LENGTH * (k / 2 + 1) as f64;
    if k.is_multiple_of(2) {
        (x_min, x_max, 0.0, PATCH_WIDTH)
    } else {
        (x_min, x_max, -PATCH_WIDTH, 0.0)
    }
}

fn start_patches() -> (Patch, Patch) {
    (
        tilted_patch(
            START_X_MIN,
            START_X_MAX,
            0.0,
            PATCH_WIDTH,
            TiltKind::Flat,
            0.0,
        ),
        tilted_patch(
            START_X_MIN,
            START_X_MAX,
            -PATCH_WIDTH,
            0.0,
            TiltKind::Flat,
            0.0,
        ),
    )
}

fn build(kinds: Vec<TiltKind>, angles: Vec<f64>) -> MovingTerrain {
    let patches = kinds
        .iter()
        .zip(&angles)
        .enumerate()
        .map(|(k, (&kind, &angle))| {
            let (x0, x1, y0, y1) = contact_footprint(k);
            tilted_patch(x0, x1, y0, y1, kind, angle)
        })
        .collect();
    let (left_start, right_start) = start_patches();
    MovingTerrain {
        left_start,
        right_start,
        patches,
        kinds,
        angles,
    }
}

/// The authors' moderate-slope terrain (CS1) with `num_patches` contact patches: each tilted about one
/// axis, kind uniform over [`TiltKind::TILTED`], angle `U(0.08, 0.2)` rad rounded to 3 decimals, from a
/// SplitMix64 stream seeded with `seed` (deterministic, but not numpy's stream; see the module docs).
pub fn moderate(seed: u64, num_patches: usize) -> MovingTerrain {
    let mut rng = SplitMix64::new(seed);
    let mut kinds = Vec::with_capacity(num_patches);
    let mut angles = Vec::with_capacity(num_patches);
    for _ in 0..num_patches {
        // 4 kinds: the top two bits of one draw are exactly uniform.
        kinds.push(TiltKind::TILTED[(rng.next_u64() >> 62) as usize]);
        let a = MODERATE_ANGLE_MIN + (MODERATE_ANGLE_MAX - MODERATE_ANGLE_MIN) * rng.next_f64();
        angles.push((a * 1000.0).round() / 1000.0);
    }
    build(kinds, angles)
}

/// Index of the large slope among the contact patches of [`large_slope`] (the 6th contact patch).
pub const LARGE_SLOPE_INDEX: usize = 5;
/// Smallest tilt angle of the large slope (degrees), before rounding (the paper's 17–25°).
pub const LARGE_SLOPE_DEG_MIN: f64 = 17.0;
/// Largest tilt angle of the large slope (degrees), before rounding.
pub const LARGE_SLOPE_DEG_MAX: f64 = 25.0;
/// Key of the large-slope stream: its SplitMix64 is seeded with the first output of
/// `SplitMix64(seed ^ LARGE_SLOPE_STREAM_KEY)` (the bytes are ASCII `"lgslope!"`).
pub const LARGE_SLOPE_STREAM_KEY: u64 = 0x6C67_736C_6F70_6521;

/// The kind and angle (rad, rounded to 3 decimals) of the large slope of `seed`, from the large-slope
/// stream of that seed (module docs): its first draw, [`large_slope_draw_at`]`(seed, 0)`.
pub fn large_slope_draw(seed: u64) -> (TiltKind, f64) {
    large_slope_draw_at(seed, 0)
}

/// Draw `draw` (0-based) of the large-slope stream of `seed`: the stream yields (kind, angle) pairs,
/// two numbers each, and draw `i` is the `i`-th pair. Later draws replace a first draw that no plan can
/// cross (a step without any double support; `lgrhp terrain stances`): see [`large_slope_at`].
pub fn large_slope_draw_at(seed: u64, draw: usize) -> (TiltKind, f64) {
    let mut rng = SplitMix64::new(SplitMix64::new(seed ^ LARGE_SLOPE_STREAM_KEY).next_u64());
    let mut pair = || {
        let kind = TiltKind::TILTED[(rng.next_u64() >> 62) as usize];
        let deg =
            LARGE_SLOPE_DEG_MIN + (LARGE_SLOPE_DEG_MAX - LARGE_SLOPE_DEG_MIN) * rng.next_f64();
        (kind, (deg.to_radians() * 1000.0).round() / 1000.0)
    };
    for _ in 0..draw {
        pair();
    }
    pair()
}

/// The large-slope terrain (CS2) of `seed`: [`moderate`]`(seed, num_patches)` with contact patch
/// [`LARGE_SLOPE_INDEX`] replaced by its footprint tilted by [`large_slope_draw`]`(seed)` (module docs).
/// With `num_patches <= 5` there is no patch 5 and the result is the moderate terrain.
pub fn large_slope(seed: u64, num_patches: usize) -> MovingTerrain {
    large_slope_at(seed, num_patches, 0)
}

/// [`large_slope`] with the slope of draw `draw` of the seed's large-slope stream
/// ([`large_slope_draw_at`]); `draw = 0` is [`large_slope`]. Every patch but the slope is the same
/// for every draw.
///
/// Why later draws: with the formulation's kinematic polytopes, some 17–25° lateral slopes leave no
/// double support with the neighbouring patches (the CoM polytope and height rows are in the tilted
/// frame of the slope), so no planner can cross them. The authors' CS2 statistics only come from
/// terrains their ground-truth planner crossed; the project's suites keep a seed's first draw whose
/// every step has a double support instead (the `slope_draws` of a manifest, checked by
/// `lgrhp terrain stances` and the tests of `lgrhp_ocp::stance`).
pub fn large_slope_at(seed: u64, num_patches: usize, draw: usize) -> MovingTerrain {
    let mut t = moderate(seed, num_patches);
    if num_patches > LARGE_SLOPE_INDEX {
        let (kind, angle) = large_slope_draw_at(seed, draw);
        let (x0, x1, y0, y1) = contact_footprint(LARGE_SLOPE_INDEX);
        t.patches[LARGE_SLOPE_INDEX] = tilted_patch(x0, x1, y0, y1, kind, angle);
        t.kinds[LARGE_SLOPE_INDEX] = kind;
        t.angles[LARGE_SLOPE_INDEX] = angle;
    }
    t
}

/// The same layout as [`moderate`] with every contact patch flat at `z = 0`.
pub fn flat(num_patches: usize) -> MovingTerrain {
    build(vec![TiltKind::Flat; num_patches], vec![0.0; num_patches])
}

/// SplitMix64 (Steele, Lea and Flood, 2014; the constants of Vigna's reference implementation).
/// Small, fast, and fixed forever here, so generated terrains never change.
#[derive(Debug, Clone)]
struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform on `[0, 1)` with 53 random bits.
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-12;

    #[test]
    fn splitmix64_reference_values() {
        // First outputs for seed 1234567 of Vigna's splitmix64.c.
        let mut r = SplitMix64::new(1234567);
        let expected: [u64; 5] = [
            6457827717110365317,
            3203168211198807973,
            9817491932198370423,
            4593380528125082431,
            16408922859458223821,
        ];
        for e in expected {
            assert_eq!(r.next_u64(), e);
        }
    }

    #[test]
    fn deterministic_per_seed() {
        for seed in [0, 1, 7, 42, u64::MAX] {
            assert_eq!(moderate(seed, 40), moderate(seed, 40));
        }
    }

    #[test]
    fn shorter_terrain_is_a_prefix() {
        let long = moderate(3, 50);
        let short = moderate(3, 17);
        assert_eq!(short.patches[..], long.patches[..17]);
        assert_eq!(short.kinds[..], long.kinds[..17]);
        assert_eq!(short.angles[..], long.angles[..17]);
    }

    #[test]
    fn different_seeds_differ() {
        let terrains: Vec<MovingTerrain> = (0..20).map(|s| moderate(s, 30)).collect();
        for i in 0..terrains.len() {
            for j in i + 1..terrains.len() {
                assert_ne!(
                    (&terrains[i].kinds, &terrains[i].angles),
                    (&terrains[j].kinds, &terrains[j].angles),
                    "seeds {i} and {j} give the same terrain"
                );
            }
        }
    }

    #[test]
    fn angles_in_range_and_rounded() {
        for seed in 0..20 {
            let t = moderate(seed, 100);
            for (k, &a) in t.angles.iter().enumerate() {
                assert!(
                    (MODERATE_ANGLE_MIN..=MODERATE_ANGLE_MAX).contains(&a),
                    "seed {seed} patch {k}: angle {a} out of range"
                );
                let milli = a * 1000.0;
                assert!(
                    (milli - milli.round()).abs() < 1e-9,
                    "seed {seed} patch {k}: angle {a} not rounded to 3 decimals"
                );
                assert!((t.patches[k].slope() - a).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn kinds_and_angles_are_spread() {
        // 4000 draws: every kind about 1000 times, the angles cover the interval.
        let t = moderate(11, 4000);
        for kind in TiltKind::TILTED {
            let c = t.kinds.iter().filter(|&&k| k == kind).count();
            assert!((850..=1150).contains(&c), "{kind}: {c} of 4000");
        }
        assert!(!t.kinds.contains(&TiltKind::Flat));
        let lo = t.angles.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = t.angles.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(lo < 0.085 && hi > 0.195, "angles span only [{lo}, {hi}]");
        let mean = t.angles.iter().sum::<f64>() / t.angles.len() as f64;
        assert!((mean - 0.14).abs() < 0.005, "mean angle {mean}");
    }

    fn footprint(p: &Patch) -> (f64, f64, f64, f64) {
        let v = p.vertices();
        (v[1].x, v[0].x, v[2].y, v[1].y)
    }

    fn check_layout(t: &MovingTerrain) {
        // Initial patches.
        assert_eq!(footprint(&t.left_start), (-0.2, 0.2, 0.0, 1.0));
        assert_eq!(footprint(&t.right_start), (-0.2, 0.2, -1.0, 0.0));
        for p in [&t.left_start, &t.right_start] {
            assert!(p.vertices().iter().all(|v| v.z == 0.0));
        }
        assert_eq!(t.kinds.len(), t.patches.len());
        assert_eq!(t.angles.len(), t.patches.len());
        for (k, p) in t.patches.iter().enumerate() {
            let v = p.vertices();
            // Vertex order p1 (x+,y+), p2 (x-,y+), p3 (x-,y-), p4 (x+,y-) on an axis-aligned footprint.
            assert_eq!(v[0].x, v[3].x);
            assert_eq!(v[1].x, v[2].x);
            assert_eq!(v[0].y, v[1].y);
            assert_eq!(v[2].y, v[3].y);
            assert!(v[0].x > v[1].x && v[1].y > v[2].y);
            let (x0, x1, y0, y1) = footprint(p);
            assert_eq!((x0, x1, y0, y1), contact_footprint(k));
            assert!((x1 - x0 - PATCH_LENGTH).abs() < TOL);
            assert_eq!(y1 - y0, PATCH_WIDTH);
            // Left patches for even k, right for odd k, side by side at y = 0.
            if k.is_multiple_of(2) {
                assert_eq!((y0, y1), (0.0, 1.0));
            } else {
                assert_eq!((y0, y1), (-1.0, 0.0));
            }
            // Centre at z = 0.
            assert!(p.centre().z.abs() < TOL, "patch {k} centre {}", p.centre());
            // Slope and kind.
            assert!((p.slope() - t.angles[k]).abs() < TOL);
            assert_eq!(*p, tilted_patch(x0, x1, y0, y1, t.kinds[k], t.angles[k]));
        }
        // No gaps: along x, each side's patch starts where the previous one (or the initial patch) ends;
        // across y, the pair shares x and meets at y = 0.
        let mut prev_x = [0.2, 0.2];
        for (k, p) in t.patches.iter().enumerate() {
            let (x0, x1, _, _) = footprint(p);
            assert_eq!(x0, prev_x[k % 2], "gap before patch {k}");
            prev_x[k % 2] = x1;
            if k % 2 == 1 {
                assert_eq!(footprint(&t.patches[k - 1]).0, x0);
                assert_eq!(footprint(&t.patches[k - 1]).1, x1);
            }
        }
        // No drift along a long terrain.
        if t.patches.len() > 128 {
            assert!((footprint(&t.patches[128]).0 - 37.0).abs() < 1e-9);
        }
    }

    #[test]
    fn tiling_and_vertex_order() {
        check_layout(&moderate(0, 131));
        check_layout(&moderate(5, 9));
        check_layout(&flat(131));
    }

    #[test]
    fn every_patch_valid() {
        for seed in 0..50 {
            let t = moderate(seed, 131);
            for p in t.patches.iter().chain([&t.left_start, &t.right_start]) {
                let again = Patch::new(p.vertices_array()).expect("generated patch revalidates");
                assert_eq!(&again, p);
                assert!(p.normal().z > 0.97);
            }
        }
    }

    #[test]
    fn flat_terrain() {
        let t = flat(12);
        assert_eq!(t.patches.len(), 12);
        assert!(t.kinds.iter().all(|&k| k == TiltKind::Flat));
        assert!(t.angles.iter().all(|&a| a == 0.0));
        assert!(t
            .patches
            .iter()
            .all(|p| p.vertices().iter().all(|v| v.z == 0.0)));
        assert!(flat(0).patches.is_empty());
        assert!(moderate(1, 0).patches.is_empty());
    }

    #[test]
    fn horizon_slices() {
        let t = moderate(2, 10);
        assert_eq!(t.horizon(3, 4), &t.patches[3..7]);
        assert_eq!(t.horizon(0, 1).len(), 1);
    }
}
