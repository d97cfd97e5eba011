//! `dmc::rng::RandomState` against numpy's legacy `np.random.RandomState`.
//!
//! The reference values below were produced once by numpy 2.4.6 itself with
//! `tests/gen/gen_rng_reference.py` (see its docstring for the exact command); they are what
//! numpy returned, not what this crate computes. Every comparison is bit-exact.

use std::path::{Path, PathBuf};

use dmc::rng::{RandomState, RngError};

/// One numpy call, mirrored by `run` below (names follow the generator script).
#[derive(Debug)]
enum Op {
    Sample(usize),
    Rand(usize),
    Randn(usize),
    StandardNormal(usize),
    /// `random_sample(n)[-1]`: long runs across block regenerations, keeping only the last.
    SampleLast(usize),
    /// `randn(n)[-1]`.
    RandnLast(usize),
    Uniform(f64, f64, usize),
    UniformEach(&'static [f64], &'static [f64]),
    Normal(f64, f64, usize),
    Randint(i64, i64, usize),
    /// `choice(len(p), p=p)`, called `n` times with no size, as dm_control calls it.
    Choice(&'static [f64], usize),
    /// `choice(pop)` without probabilities, called `n` times.
    ChoiceUniform(usize, usize),
}

struct Step {
    op: Op,
    floats: &'static [f64],
    ints: &'static [i64],
}

struct Case {
    seed: u32,
    /// `get_state()[1]` words 0, 1, 311 and 623 right after seeding.
    seeded_key: [u32; 4],
    steps: &'static [Step],
    /// The same words, the position and the cached Gaussian after the last step.
    end_key: [u32; 4],
    end_pos: usize,
    end_gauss: Option<f64>,
}

fn run(rng: &mut RandomState, op: &Op) -> (Vec<f64>, Vec<i64>) {
    match *op {
        Op::Sample(n) => (rng.random_sample_n(n), vec![]),
        Op::Rand(n) => (rng.rand_n(n), vec![]),
        Op::Randn(n) => (rng.randn_n(n), vec![]),
        Op::StandardNormal(n) => (rng.standard_normal_n(n), vec![]),
        Op::SampleLast(n) => (rng.random_sample_n(n).split_off(n - 1), vec![]),
        Op::RandnLast(n) => (rng.randn_n(n).split_off(n - 1), vec![]),
        Op::Uniform(lo, hi, n) => (rng.uniform_n(lo, hi, n).unwrap(), vec![]),
        Op::UniformEach(lo, hi) => (rng.uniform_each(lo, hi).unwrap(), vec![]),
        Op::Normal(loc, scale, n) => (rng.normal_n(loc, scale, n).unwrap(), vec![]),
        Op::Randint(lo, hi, n) => (vec![], rng.randint_n(lo, hi, n).unwrap()),
        Op::Choice(p, n) => {
            let ints = (0..n)
                .map(|_| rng.choice_index(p).unwrap() as i64)
                .collect();
            (vec![], ints)
        }
        Op::ChoiceUniform(pop, n) => {
            let ints = (0..n)
                .map(|_| rng.choice_uniform(pop).unwrap() as i64)
                .collect();
            (vec![], ints)
        }
    }
}

fn key_words(rng: &RandomState) -> [u32; 4] {
    let key = rng.state().key;
    [key[0], key[1], key[311], key[623]]
}

#[test]
fn streams_match_numpy_bit_for_bit() {
    let mut draws = 0;
    for case in CASES {
        let mut rng = RandomState::new(case.seed);
        assert_eq!(
            key_words(&rng),
            case.seeded_key,
            "seed {}: seeded key",
            case.seed
        );
        assert_eq!(rng.state().pos, 624, "seed {}: seeded position", case.seed);
        for (i, step) in case.steps.iter().enumerate() {
            let (floats, ints) = run(&mut rng, &step.op);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&floats),
                bits(step.floats),
                "seed {} step {i} {:?}: got {floats:?}, numpy {:?}",
                case.seed,
                step.op,
                step.floats
            );
            assert_eq!(ints, step.ints, "seed {} step {i} {:?}", case.seed, step.op);
            draws += floats.len() + ints.len();
        }
        let end = rng.state();
        assert_eq!(
            key_words(&rng),
            case.end_key,
            "seed {}: final key",
            case.seed
        );
        assert_eq!(end.pos, case.end_pos, "seed {}: final position", case.seed);
        assert_eq!(
            end.cached_gaussian.map(f64::to_bits),
            case.end_gauss.map(f64::to_bits),
            "seed {}: cached Gaussian",
            case.seed
        );
    }
    assert!(draws > 100, "the reference table is unexpectedly small");
}

#[test]
fn seeds_outside_u32_are_rejected_like_numpy() {
    for bad in [-1i128, 1 << 32, i128::from(u64::MAX)] {
        let err = RandomState::from_seed(bad).unwrap_err();
        assert_eq!(err, RngError::SeedOutOfRange(bad));
        assert!(err.to_string().contains("2**32 - 1"), "{err}");
    }
    for good in [0i64, 1, 4_294_967_295] {
        let rng = RandomState::from_seed(good).unwrap();
        assert_eq!(rng, RandomState::new(good as u32));
    }
}

#[test]
fn state_round_trip_keeps_the_cached_gaussian() {
    let mut rng = RandomState::new(7);
    rng.randn_n(3);
    let saved = rng.state();
    assert!(
        saved.cached_gaussian.is_some(),
        "three Gaussians leave one cached"
    );
    let expected: Vec<f64> = (0..5).map(|_| rng.randn()).collect();
    let mut other = RandomState::new(99);
    other.set_state(&saved).unwrap();
    let got: Vec<f64> = (0..5).map(|_| other.randn()).collect();
    assert_eq!(got, expected);

    let mut bad = saved.clone();
    bad.pos = 625;
    assert_eq!(other.set_state(&bad), Err(RngError::BadPosition(625)));
}

#[test]
fn rejected_calls_draw_nothing() {
    let mut rng = RandomState::new(3);
    let before = rng.state();
    let nan = f64::NAN;
    assert!(matches!(
        rng.uniform(0.0, f64::INFINITY),
        Err(RngError::NonFiniteRange { .. })
    ));
    assert!(matches!(
        rng.uniform(nan, 1.0),
        Err(RngError::NonFiniteRange { .. })
    ));
    assert!(matches!(
        rng.uniform(1e308, -1e308),
        Err(RngError::NonFiniteRange { .. })
    ));
    assert!(rng
        .uniform_each(&[0.0, 0.0], &[1.0, f64::INFINITY])
        .is_err());
    assert!(matches!(
        rng.uniform_each(&[0.0], &[1.0, 2.0]),
        Err(RngError::LengthMismatch { .. })
    ));
    assert_eq!(rng.normal(0.0, -0.0), Err(RngError::NegativeScale(-0.0)));
    assert_eq!(
        rng.randint(3, 3),
        Err(RngError::EmptyInterval { low: 3, high: 3 })
    );
    let p_errors = [
        (&[0.5, 0.5, 0.1][..], "do not sum to 1"),
        (&[0.5, 0.6, -0.1][..], "not non-negative"),
        (&[nan, 1.0][..], "NaN"),
    ];
    for (p, message) in p_errors {
        let err = rng.choice_index(p).unwrap_err();
        assert!(err.to_string().contains(message), "{p:?}: {err}");
    }
    assert_eq!(rng.choice_index(&[]), Err(RngError::EmptyPopulation));
    assert!(rng.choice(&["a", "b"], &[1.0]).is_err());
    assert_eq!(rng.choice_uniform(0), Err(RngError::EmptyPopulation));
    assert_eq!(
        rng.state(),
        before,
        "a rejected call consumed random numbers"
    );
}

#[test]
fn choice_returns_the_item() {
    let items = ["in_hand", "in_target", "uniform"];
    let p = [0.1, 0.1, 0.8];
    let mut a = RandomState::new(2);
    let mut b = RandomState::new(2);
    for _ in 0..20 {
        assert_eq!(
            *a.choice(&items, &p).unwrap(),
            items[b.choice_index(&p).unwrap()]
        );
    }
}

/// The golden traces drew their actions as `RandomState(seed + 1000).uniform(min, max)`
/// with the action spec's arrays: 58 files × 60 steps of independent numpy reference values.
#[test]
fn trace_actions_are_reproduced() {
    let dir = reference_dir().join("traces/visible");
    let entries = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {} ({e}); the golden data must be at ../shared relative to the repository root", dir.display()));
    let mut checked = 0;
    for entry in entries {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "jsonl") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let header: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
        let floats = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let low = floats(&header["action_spec"]["min"]);
        let high = floats(&header["action_spec"]["max"]);
        let seed = header["action_seed"].as_u64().unwrap();
        let mut rng = RandomState::from_seed(seed).unwrap();
        for line in lines {
            let step: serde_json::Value = serde_json::from_str(line).unwrap();
            if step["action"].is_null() {
                continue;
            }
            let expected = floats(&step["action"]);
            let got = rng.uniform_each(&low, &high).unwrap();
            assert_eq!(got, expected, "{} step {}", path.display(), step["step"]);
            checked += 1;
        }
    }
    assert_eq!(
        checked,
        58 * 60,
        "expected 58 traces of 60 steps in {}",
        dir.display()
    );
}

fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/dmc-reference")
}

// ---- generated block: do not edit by hand; re-run tests/gen/gen_rng_reference.py ----
// Generated by dmc/tests/gen/gen_rng_reference.py with numpy 2.4.6.
#[allow(clippy::approx_constant)] // exact reprs of math.pi etc., as numpy got them
const CASES: &[Case] = &[
    Case {
        seed: 0,
        seeded_key: [0, 1, 200524822, 1796872496],
        steps: &[
            Step {
                op: Op::Sample(5),
                floats: &[
                    0.5488135039273248,
                    0.7151893663724195,
                    0.6027633760716439,
                    0.5448831829968969,
                    0.4236547993389047,
                ],
                ints: &[],
            },
            Step {
                op: Op::Randn(3),
                floats: &[-0.8427240538292873, 1.9699244478698945, 1.2661185298577784],
                ints: &[],
            },
            Step {
                op: Op::Sample(2),
                floats: &[0.5288949197529045, 0.5680445610939323],
                ints: &[],
            },
            Step {
                op: Op::Randn(1),
                floats: &[-0.5058765397605117],
                ints: &[],
            },
            Step {
                op: Op::Randn(1),
                floats: &[0.48431215412066475],
                ints: &[],
            },
            Step {
                op: Op::Uniform(-0.1, 0.1, 1),
                floats: &[0.07400242964936385],
                ints: &[],
            },
            Step {
                op: Op::UniformEach(&[-1.0, -1.0, -0.8], &[1.0, 1.1, 0.8]),
                floats: &[0.957236684465528, 0.6782329848551196, -0.061633020395309046],
                ints: &[],
            },
            Step {
                op: Op::Randint(0, 10, 5),
                floats: &[],
                ints: &[3, 3, 7, 0, 1],
            },
            Step {
                op: Op::Randint(-5, 1099511627776, 3),
                floats: &[],
                ints: &[548719075867, 133598855877, 1050006118546],
            },
            Step {
                op: Op::Randint(0, 4294967296, 2),
                floats: &[],
                ints: &[1136257699, 800291326],
            },
            Step {
                op: Op::Randint(7, 8, 2),
                floats: &[],
                ints: &[7, 7],
            },
            Step {
                op: Op::Choice(&[0.1, 0.1, 0.8], 10),
                floats: &[],
                ints: &[2, 2, 2, 0, 2, 2, 2, 2, 2, 2],
            },
            Step {
                op: Op::Normal(1.5, 0.25, 3),
                floats: &[1.644785119676682, 1.9468710113907506, 1.3576206840273144],
                ints: &[],
            },
            Step {
                op: Op::Rand(4),
                floats: &[
                    0.06022547162926983,
                    0.6667667154456677,
                    0.6706378696181594,
                    0.2103825610738409,
                ],
                ints: &[],
            },
            Step {
                op: Op::StandardNormal(5),
                floats: &[
                    -0.38586333644309273,
                    -0.7757623533740768,
                    0.9957113486470573,
                    -1.9332047794071159,
                    0.24853062742969095,
                ],
                ints: &[],
            },
        ],
        end_key: [2443250962, 1093594115, 1904234879, 1678096082],
        end_pos: 106,
        end_gauss: Some(-0.03124533542395122),
    },
    Case {
        seed: 1,
        seeded_key: [1, 1812433254, 230472465, 2069268389],
        steps: &[
            Step {
                op: Op::Uniform(-0.1, 0.1, 1),
                floats: &[-0.016595599059485197],
                ints: &[],
            },
            Step {
                op: Op::Uniform(-0.034, 0.034, 1),
                floats: &[0.014982065554066754],
                ints: &[],
            },
            Step {
                op: Op::Randn(2),
                floats: &[-0.5281717522634557, -1.0729686221561705],
                ints: &[],
            },
            Step {
                op: Op::Randn(1),
                floats: &[0.8654076293246785],
                ints: &[],
            },
            Step {
                op: Op::Uniform(-3.141592653589793, 3.141592653589793, 2),
                floats: &[-0.5077158398407295, 1.1637684434960631],
                ints: &[],
            },
            Step {
                op: Op::Choice(
                    &[0.3333333333333333, 0.3333333333333333, 0.3333333333333333],
                    6,
                ),
                floats: &[],
                ints: &[0, 2, 0, 2, 1, 1],
            },
            Step {
                op: Op::ChoiceUniform(5, 4),
                floats: &[],
                ints: &[0, 1, 1, 1],
            },
            Step {
                op: Op::Rand(4),
                floats: &[
                    0.8763891522960383,
                    0.8946066635038473,
                    0.08504421136977791,
                    0.03905478323288236,
                ],
                ints: &[],
            },
            Step {
                op: Op::Randn(4),
                floats: &[
                    -2.3015386968802827,
                    -0.17242820755043575,
                    -0.8778584179213718,
                    0.04221374671559283,
                ],
                ints: &[],
            },
            Step {
                op: Op::SampleLast(1000),
                floats: &[0.4216578860324509],
                ints: &[],
            },
            Step {
                op: Op::Randn(3),
                floats: &[
                    0.5828152137158222,
                    -1.0678765764865552,
                    -0.07667936270573186,
                ],
                ints: &[],
            },
        ],
        end_key: [1290493101, 1211363167, 1625487518, 1734794135],
        end_pos: 204,
        end_gauss: None,
    },
    Case {
        seed: 4294967295,
        seeded_key: [4294967295, 1340201581, 2715907864, 3413567280],
        steps: &[
            Step {
                op: Op::Randn(7),
                floats: &[
                    0.6484086742306527,
                    0.6693235306338161,
                    -1.0805437227474493,
                    0.2845010447986309,
                    0.11388773652167104,
                    0.8676218937929382,
                    -0.044026015448043285,
                ],
                ints: &[],
            },
            Step {
                op: Op::Uniform(0.0, 6.283185307179586, 2),
                floats: &[2.0370114410914746, 1.1420780150293677],
                ints: &[],
            },
            Step {
                op: Op::Choice(&[0.25, 0.0, 0.25, 0.5], 8),
                floats: &[],
                ints: &[3, 3, 3, 2, 0, 3, 0, 3],
            },
            Step {
                op: Op::Randint(-4611686018427387904, 4611686018427387904, 3),
                floats: &[],
                ints: &[
                    456151743294457545,
                    -3126352530656061211,
                    -4034619172385838335,
                ],
            },
            Step {
                op: Op::Randint(-9223372036854775808, 9223372036854775807, 2),
                floats: &[],
                ints: &[1854747921990304215, 214642623894320596],
            },
            Step {
                op: Op::UniformEach(&[0.05, -0.4, 0.1], &[0.2, 0.4, 0.3]),
                floats: &[0.1818212135171987, -0.31433984739375476, 0.1878419453598043],
                ints: &[],
            },
            Step {
                op: Op::RandnLast(1001),
                floats: &[0.16339722910167592],
                ints: &[],
            },
            Step {
                op: Op::Sample(3),
                floats: &[0.36738168474215716, 0.5167136738819096, 0.4848099401240261],
                ints: &[],
            },
        ],
        end_key: [252401186, 742134708, 1758078404, 1695893775],
        end_pos: 142,
        end_gauss: None,
    },
    Case {
        seed: 2,
        seeded_key: [2, 3624866507, 2430443623, 765480627],
        steps: &[
            Step {
                op: Op::Choice(&[0.1, 0.1, 0.8], 3),
                floats: &[],
                ints: &[2, 0, 2],
            },
            Step {
                op: Op::Uniform(-0.5, 0.5, 2),
                floats: &[-0.06467760738172312, -0.07963219791251097],
                ints: &[],
            },
            Step {
                op: Op::Randn(1),
                floats: &[-1.0744555184469111],
                ints: &[],
            },
            Step {
                op: Op::Sample(1),
                floats: &[0.6192709663506637],
                ints: &[],
            },
        ],
        end_key: [1091773355, 4273755357, 3579342239, 754723103],
        end_pos: 16,
        end_gauss: Some(-0.6172231073548774),
    },
    Case {
        seed: 1000,
        seeded_key: [1000, 4252021385, 4195975031, 4259078808],
        steps: &[
            Step {
                op: Op::UniformEach(
                    &[-1.0, -1.0, -1.0, -1.0, -1.0, -1.0],
                    &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
                ),
                floats: &[
                    0.3071791709292191,
                    -0.7699861137511885,
                    0.9005657286980491,
                    -0.035617197144003576,
                    0.7449490703640707,
                    -0.5753346381545601,
                ],
                ints: &[],
            },
            Step {
                op: Op::UniformEach(
                    &[-1.0, -1.0, -1.0, -1.0, -1.0, -1.0],
                    &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
                ),
                floats: &[
                    -0.9185807504618217,
                    -0.2056110773085884,
                    -0.53373560530324,
                    0.6834814485061231,
                    -0.5858353112265062,
                    0.4849390671648173,
                ],
                ints: &[],
            },
        ],
        end_key: [2087735533, 924839053, 1706390861, 2600406622],
        end_pos: 24,
        end_gauss: None,
    },
    Case {
        seed: 123456789,
        seeded_key: [123456789, 2139825738, 639135096, 3075821708],
        steps: &[
            Step {
                op: Op::Randn(5),
                floats: &[
                    2.2129019979039612,
                    2.128397797652002,
                    1.8417114045748335,
                    0.08238247951406152,
                    0.858963679564603,
                ],
                ints: &[],
            },
            Step {
                op: Op::Randint(0, 1000, 10),
                floats: &[],
                ints: &[956, 852, 736, 611, 879, 628, 974, 338, 996, 123],
            },
            Step {
                op: Op::Sample(3),
                floats: &[0.24931197478284972, 0.6110511876486876, 0.49122168871427996],
                ints: &[],
            },
        ],
        end_key: [3610864396, 1752320947, 1625246349, 3809091348],
        end_pos: 29,
        end_gauss: Some(-0.8260164271334273),
    },
];
