//! End-to-end tests of the `pp` binary on small generated data sets.
use npyz::WriterBuilder;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

const N: usize = 150;
const D: usize = 4;

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("pp-cli-test-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
    /// Path as a string argument.
    fn arg(&self, name: &str) -> String {
        self.path(name).display().to_string()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Deterministic uniform numbers in [-1, 1) (a 64-bit LCG).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// The data: a 2-D linear system `x' = R x + b_a` (3 actions) plus two noise dimensions
/// that are redrawn at every step. Rows of `states` / `next_states`, and the actions.
struct Data {
    states: Vec<Vec<f64>>,
    next_states: Vec<Vec<f64>>,
    actions: Vec<usize>,
}

fn data() -> Data {
    let mut rng = Lcg(42);
    let (c, s) = (0.3f64.cos() * 0.95, 0.3f64.sin() * 0.95);
    let shifts = [[0.2, 0.0], [-0.2, 0.1], [0.0, -0.2]];
    let mut d = Data { states: Vec::new(), next_states: Vec::new(), actions: Vec::new() };
    for i in 0..N {
        let x = [rng.next(), rng.next()];
        let a = i % 3;
        let y = [c * x[0] - s * x[1] + shifts[a][0], s * x[0] + c * x[1] + shifts[a][1]];
        d.states.push(vec![x[0], x[1], rng.next() * 0.5, rng.next() * 0.5]);
        d.next_states.push(vec![y[0], y[1], rng.next() * 0.5, rng.next() * 0.5]);
        d.actions.push(a);
    }
    d
}

fn write_csv(path: &Path, rows: &[Vec<f64>]) {
    let text: String =
        rows.iter().map(|r| r.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(",") + "\n").collect();
    fs::write(path, text).unwrap();
}

fn write_npy<T: npyz::AutoSerialize>(path: &Path, shape: &[u64], values: &[T]) {
    let file = std::io::BufWriter::new(fs::File::create(path).unwrap());
    let mut w = npyz::WriteOptions::<T>::new().default_dtype().shape(shape).writer(file).begin_nd().unwrap();
    for v in values {
        w.push(v).unwrap();
    }
    w.finish().unwrap();
}

fn flat(rows: &[Vec<f64>]) -> Vec<f64> {
    rows.iter().flatten().copied().collect()
}

/// Writes the data set as `s.csv`, `s2.csv`, `a.csv` and `s.npy`, `s2.npy`, `a.npy`
/// (float states, int64 1-D actions), and `m.csv`, the 2 x 4 matrix `[I 0]`.
fn setup(tag: &str) -> (TempDir, Data) {
    let dir = TempDir::new(tag);
    let d = data();
    write_csv(&dir.path("s.csv"), &d.states);
    write_csv(&dir.path("s2.csv"), &d.next_states);
    let a_rows: Vec<Vec<f64>> = d.actions.iter().map(|&a| vec![a as f64]).collect();
    write_csv(&dir.path("a.csv"), &a_rows);
    write_npy(&dir.path("s.npy"), &[N as u64, D as u64], &flat(&d.states));
    write_npy(&dir.path("s2.npy"), &[N as u64, D as u64], &flat(&d.next_states));
    let actions: Vec<i64> = d.actions.iter().map(|&a| a as i64).collect();
    write_npy(&dir.path("a.npy"), &[N as u64], &actions);
    write_csv(&dir.path("m.csv"), &[vec![1.0, 0.0, 0.0, 0.0], vec![0.0, 1.0, 0.0, 0.0]]);
    (dir, d)
}

struct Output {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn pp(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_pp")).args(args).output().unwrap();
    Output {
        code: out.status.code(),
        stdout: String::from_utf8(out.stdout).unwrap(),
        stderr: String::from_utf8(out.stderr).unwrap(),
    }
}

fn objective_args(files: &[String; 4]) -> Vec<&str> {
    vec!["objective", "--states", &files[0], "--next-states", &files[1], "--actions", &files[2], "--matrix", &files[3]]
}

fn files(dir: &TempDir, names: [&str; 4]) -> [String; 4] {
    names.map(|n| dir.arg(n))
}

fn parse_objective(out: &Output) -> (f64, Vec<Vec<f64>>, f64) {
    assert_eq!(out.code, Some(0), "stderr: {}", out.stderr);
    assert_eq!(out.stdout.lines().count(), 1, "{}", out.stdout);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    // value, gradient, seconds_per_evaluation, and which kernels ran (partitions, pairs).
    assert_eq!(obj.len(), 6, "{v}");
    let grad: Vec<Vec<f64>> = obj["gradient"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
        .collect();
    (obj["value"].as_f64().unwrap(), grad, obj["seconds_per_evaluation"].as_f64().unwrap())
}

#[test]
fn objective_prints_json_with_the_gradient_shape() {
    let (dir, _) = setup("objective");
    let csv = files(&dir, ["s.csv", "s2.csv", "a.csv", "m.csv"]);
    let (value, grad, t) = parse_objective(&pp(&objective_args(&csv)));
    assert!(value.is_finite() && value > 0.0, "{value}");
    assert_eq!(grad.len(), 2);
    assert!(grad.iter().all(|r| r.len() == D && r.iter().all(|g| g.is_finite())));
    assert!(t >= 0.0);

    // The same data as .npy (int64 1-D actions) give the same numbers.
    let npy = files(&dir, ["s.npy", "s2.npy", "a.npy", "m.csv"]);
    let mut args = objective_args(&npy);
    args.extend(["--repeat", "3"]);
    let (value_npy, grad_npy, t3) = parse_objective(&pp(&args));
    assert_eq!(value_npy, value);
    assert_eq!(grad_npy, grad);
    assert!(t3 >= 0.0);

    // Raw states and the exact objective are options.
    let mut args = objective_args(&csv);
    args.extend(["--no-whiten", "--mass", "1"]);
    let (raw, _, _) = parse_objective(&pp(&args));
    assert!(raw.is_finite() && raw != value);
}

#[test]
fn fit_then_transform() {
    let (dir, _) = setup("fit");
    let (s, s2, a, map) = (dir.arg("s.csv"), dir.arg("s2.csv"), dir.arg("a.npy"), dir.arg("map.json"));
    let out = pp(&[
        "fit",
        "--states",
        &s,
        "--next-states",
        &s2,
        "--actions",
        &a,
        "--n-components",
        "2",
        "--max-evals",
        "40",
        "--out",
        &map,
    ]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(out.stdout.is_empty());
    assert!(out.stderr.contains("evaluations") && out.stderr.contains("->"), "{}", out.stderr);
    let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
    // The default fit: orthonormal rows, the paper's fit first judged by the search.
    assert_eq!(json["trace"]["params"]["rows"], "orthonormal", "{json}");
    assert!(json["trace"]["params"]["search"]["judge"]["tolerance"].is_number(), "{json}");
    assert!(out.stderr.contains("paper's fit first: its row space scores"), "{}", out.stderr);

    for name in ["z.csv", "z.npy"] {
        let z = dir.arg(name);
        let out = pp(&["transform", "--map", &map, "--states", &s, "--out", &z]);
        assert_eq!(out.code, Some(0), "{}", out.stderr);
        let values: Vec<f64> = if name.ends_with(".csv") {
            let text = fs::read_to_string(&z).unwrap();
            assert_eq!(text.lines().count(), N);
            assert!(text.lines().all(|l| l.split(',').count() == 2));
            text.lines().flat_map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>()).collect()
        } else {
            let bytes = fs::read(&z).unwrap();
            let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
            assert_eq!(npy.shape(), &[N as u64, 2]);
            npy.into_vec::<f64>().unwrap()
        };
        // The training states land in the unit box.
        assert!(values.iter().all(|v| (-1e-12..=1.0 + 1e-12).contains(v)), "{name}");
    }

    // Other initialisations and orthonormalisation.
    let m = dir.arg("m.csv");
    for extra in [
        &["--init", "random", "--seed", "7"][..],
        &["--init", &m, "--gram-schmidt"][..],
        &["--search-candidates", "2"][..],
        &[
            "--search-candidates",
            "2",
            "--search-samples",
            "50",
            "--search-evals",
            "3",
            "--search-keep",
            "2",
            "--search-seed",
            "5",
        ][..],
        &["--orthonormal", "--search", "--search-candidates", "2", "--search-paper-first", "false"][..],
        &["--orthonormal", "false", "--restarts", "0", "--init", "identity"][..],
        &["--orthonormal", "false", "--search", "--search-candidates", "2"][..],
        &["--whitening", "3"][..],
        &["--whitening", "0.999"][..],
        &["--action-echo", "0.5"][..],
    ] {
        let mut args = vec![
            "fit",
            "--states",
            &s,
            "--next-states",
            &s2,
            "--actions",
            &a,
            "--n-components",
            "2",
            "--max-evals",
            "10",
        ];
        args.extend(["--out", &map]);
        args.extend(extra);
        let out = pp(&args);
        assert_eq!(out.code, Some(0), "{extra:?}: {}", out.stderr);
        if extra.contains(&"--whitening") {
            let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
            let expected = if extra[1] == "3" {
                serde_json::json!({"count": 3})
            } else {
                serde_json::json!({"variance_fraction": 0.999})
            };
            assert_eq!(json["trace"]["params"]["whitening"], expected, "{json}");
        }
        if extra.contains(&"--action-echo") {
            let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
            assert_eq!(json["trace"]["params"]["action_echo"], 0.5, "{json}");
            assert!(json["trace"]["action_echo"]["dropped"].is_array(), "{json}");
            assert!(out.stderr.contains("action echo: "), "{}", out.stderr);
        }
        if extra == ["--orthonormal", "false", "--restarts", "0", "--init", "identity"] {
            // The paper's fit, exactly: free rows and no search.
            let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
            assert_eq!(json["trace"]["params"]["rows"], "free", "{json}");
            assert!(json["trace"]["params"]["search"].is_null(), "{json}");
            assert!(!out.stderr.contains("starts screened on"), "{}", out.stderr);
        }
        if extra.contains(&"--search-candidates") {
            assert!(out.stderr.contains("starts screened on"), "{}", out.stderr);
            let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
            assert_eq!(json["trace"]["params"]["search"]["candidates"], 2, "{json}");
            if extra.contains(&"--search-samples") {
                let search = &json["trace"]["params"]["search"];
                assert_eq!((&search["samples"], &search["evals"]), (&50.into(), &3.into()), "{json}");
                assert_eq!((&search["keep"], &search["seed"]), (&2.into(), &5.into()), "{json}");
                assert!(json["trace"]["search"]["screened"].as_array().unwrap().iter().all(|s| s["evaluations"] == 3));
            }
            let first = !extra.contains(&"false");
            assert_eq!(json["trace"]["params"]["search"]["judge"].is_object(), first, "{json}");
            assert_eq!(out.stderr.contains("paper's fit first: its row space scores"), first, "{}", out.stderr);
            assert_eq!(json["trace"]["search"]["paper"].is_object(), first, "{json}");
        }
    }
}

/// Runs `args`, expecting exit status 2 and a single stderr line containing `needle`.
fn expect_error(args: &[&str], needle: &str) {
    let out = pp(args);
    assert_eq!(out.code, Some(2), "{args:?}: stdout {:?} stderr {:?}", out.stdout, out.stderr);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    assert_eq!(out.stderr.lines().count(), 1, "{args:?}: not one line: {:?}", out.stderr);
    assert!(out.stderr.starts_with("error: "), "{}", out.stderr);
    assert!(out.stderr.contains(needle), "{args:?}: expected {needle:?} in {:?}", out.stderr);
    assert!(out.stdout.is_empty());
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    let (dir, d) = setup("bad");
    let arg = |n: &str| dir.arg(n);
    let (s, s2, a, m) = (arg("s.csv"), arg("s2.csv"), arg("a.csv"), arg("m.csv"));
    let objective = |states: &str, next: &str, actions: &str, matrix: &str, extra: &[&str], needle: &str| {
        let mut args = vec!["objective", "--states", states, "--next-states", next, "--actions", actions];
        args.extend(["--matrix", matrix]);
        args.extend(extra);
        expect_error(&args, needle);
    };
    let fit = |extra: &[&str], needle: &str| {
        let out = arg("map.json");
        let mut args = vec!["fit", "--states", &s, "--next-states", &s2, "--actions", &a, "--out", &out];
        args.extend(extra);
        expect_error(&args, needle);
    };

    // Missing and malformed files.
    objective(&arg("nope.csv"), &s2, &a, &m, &[], "nope.csv: cannot read the file");
    objective(&arg("s.txt"), &s2, &a, &m, &[], "unsupported file extension");
    fs::write(arg("header.csv"), "x0,x1,x2,x3\n1,2,3,4\n").unwrap();
    objective(&arg("header.csv"), &s2, &a, &m, &[], "line 1, column 1: cannot parse \"x0\"");
    fs::write(arg("garbage.npy"), "not numpy").unwrap();
    objective(&s, &arg("garbage.npy"), &a, &m, &[], "garbage.npy: not a valid .npy file");

    // NaN in the states.
    let mut rows = d.states.clone();
    rows[3][1] = f64::NAN;
    write_csv(&dir.path("nan.csv"), &rows);
    objective(&arg("nan.csv"), &s2, &a, &m, &[], "nan.csv: line 4, column 2 is NaN");

    // Shapes that do not fit together.
    write_csv(&dir.path("short.csv"), &d.next_states[..N - 1]);
    objective(&s, &arg("short.csv"), &a, &m, &[], "short.csv: has 149 rows but");
    let narrow: Vec<Vec<f64>> = d.next_states.iter().map(|r| r[..3].to_vec()).collect();
    write_csv(&dir.path("narrow.csv"), &narrow);
    objective(&s, &arg("narrow.csv"), &a, &m, &[], "narrow.csv: has 3 columns but");
    write_npy(&dir.path("a_short.npy"), &[10], &[0i32; 10]);
    objective(&s, &s2, &arg("a_short.npy"), &m, &[], "a_short.npy: has 10 rows but");
    write_csv(&dir.path("m3.csv"), &[vec![1.0, 0.0, 0.0]]);
    objective(&s, &s2, &a, &arg("m3.csv"), &[], "m3.csv: A is 1 x 3, expected d x 4");

    // An action that occurs once.
    let mut acts: Vec<Vec<f64>> = d.actions.iter().map(|&x| vec![x as f64]).collect();
    acts[5] = vec![3.0];
    write_csv(&dir.path("a_single.csv"), &acts);
    objective(&s, &s2, &arg("a_single.csv"), &m, &[], "action 3 has only 1 sample");
    acts[5] = vec![1.5];
    write_csv(&dir.path("a_frac.csv"), &acts);
    objective(&s, &s2, &arg("a_frac.csv"), &m, &[], "line 6: action 1.5 is not an integer");

    // Whitening drops a constant column: A must then be d x 3, and the message says why.
    let constant: Vec<Vec<f64>> = d.states.iter().map(|r| vec![r[0], r[1], r[2], 1.0]).collect();
    let constant2: Vec<Vec<f64>> = d.next_states.iter().map(|r| vec![r[0], r[1], r[2], 1.0]).collect();
    write_csv(&dir.path("c.csv"), &constant);
    write_csv(&dir.path("c2.csv"), &constant2);
    objective(&arg("c.csv"), &arg("c2.csv"), &a, &m, &[], "whitening kept only 3 of the D = 4");
    let (c, c2, out) = (arg("c.csv"), arg("c2.csv"), arg("map.json"));
    let dropped = ["fit", "--states", &c, "--next-states", &c2, "--actions", &a, "--out", &out, "--n-components", "4"];
    expect_error(
        &dropped,
        "--n-components: n_components d = 4 must be between 1 and the state width D = 3; whitening kept",
    );

    // Bad flag values.
    objective(&s, &s2, &a, &m, &["--mass", "2"], "--mass: mass must be in (0, 1]");
    objective(&s, &s2, &a, &m, &["--mass", "abc"], "--mass");
    objective(&s, &s2, &a, &m, &["--repeat", "0"], "--repeat: must be at least 1");
    objective(&s, &s2, &a, &m, &["--method", "grid"], "unknown method 'grid': use auto, exact, truncated or fast");
    objective(&s, &s2, &a, &m, &["--method", "fast", "--tolerance", "0"], "--tolerance: tolerance must be in (0, 0.1]");
    expect_error(&["objective", "--states", &s], "required");
    expect_error(&["frobnicate"], "frobnicate");

    // Fit: dimension, budget, initialisation.
    fit(&["--n-components", "5"], "--n-components: n_components d = 5");
    fit(&["--n-components", "0"], "--n-components: n_components d = 0");
    fit(&["--n-components", "2", "--max-evals", "0"], "--max-evals: the evaluation budget must be at least 1");
    fit(&["--n-components", "2", "--seed", "3"], "--seed: only applies to --init random");
    fit(&["--n-components", "2", "--init", &m, "--no-whiten", "--mass", "0"], "--mass");
    fit(&["--n-components", "2", "--init", &arg("m3.csv")], "m3.csv: projection matrix is 1 x 3, expected 2 x 4");
    fit(&["--n-components", "2", "--init", &arg("missing.npy")], "missing.npy: cannot read the file");
    fit(&["--n-components", "2", "--orthonormal", "--gram-schmidt"], "--gram-schmidt: choose one of --orthonormal");
    fit(
        &["--n-components", "2", "--orthonormal", "false", "--search-candidates", "3"],
        "--search-candidates: only applies with --search (the default search needs orthonormal rows; add --search)",
    );
    fit(
        &["--n-components", "2", "--search", "false", "--search-paper-first"],
        "--search-paper-first: only applies with --search",
    );
    fit(
        &["--n-components", "2", "--search", "false", "--search-evals", "5"],
        "--search-evals: only applies with --search",
    );
    fit(&["--n-components", "2", "--search-samples", "1"], "--search-samples: search.samples = 1");
    fit(&["--n-components", "2", "--search-evals", "0"], "--search-evals: search.evals = 0");
    fit(&["--n-components", "2", "--search-keep", "0"], "--search-keep: search.keep = 0");
    fit(
        &["--n-components", "2", "--orthonormal", "false", "--search-seed", "1"],
        "--search-seed: only applies with --search",
    );
    fit(&["--n-components", "2", "--gram-schmidt", "--search", "--search-paper-first"], "search.judge");
    fit(&["--n-components", "2", "--action-echo", "1.5"], "--action-echo: action_echo = 1.5 is invalid");
    fit(&["--n-components", "2", "--whitening", "1.5"], "a variance fraction must be in (0, 1]");
    fit(&["--n-components", "2", "--whitening", "most"], "expected a number of components");
    fit(&["--n-components", "2", "--whitening", "3", "--no-whiten"], "cannot be used with");

    // Transform: a bad map, states of the wrong width, a bad output name.
    fs::write(arg("bad.json"), "{\"not\": \"a map\"}").unwrap();
    let z = arg("z.csv");
    expect_error(&["transform", "--map", &arg("bad.json"), "--states", &s, "--out", &z], "bad.json: state map:");
    expect_error(&["transform", "--map", &arg("none.json"), "--states", &s, "--out", &z], "none.json: cannot read");
    // `--dim` is the alias of `--n-components`.
    let map = arg("good.json");
    let out = pp(&["fit", "--states", &s, "--next-states", &s2, "--actions", &a, "--dim", "1", "--out", &map]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    expect_error(&["transform", "--map", &map, "--states", &arg("narrow.csv"), "--out", &z], "has 3 columns but");
    expect_error(&["transform", "--map", &map, "--states", &s, "--out", &arg("z.txt")], "z.txt: unsupported file");

    // A corrupted map that still reads as JSON: the whitening mean one entry longer than its
    // components are wide (this used to panic inside the linear algebra), and a scaling of
    // the wrong width.
    let good: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
    let mut long_mean = good.clone();
    long_mean["whitening"]["pca"]["mean"].as_array_mut().unwrap().push(0.5.into());
    fs::write(arg("long_mean.json"), long_mean.to_string()).unwrap();
    expect_error(
        &["transform", "--map", &arg("long_mean.json"), "--states", &s, "--out", &z],
        "long_mean.json: state map: PCA components width: found 4, expected 5 (one column per entry of the mean)",
    );
    let mut wide_scaling = good;
    wide_scaling["scaling"]["max"].as_array_mut().unwrap().push(1.0.into());
    fs::write(arg("wide_scaling.json"), wide_scaling.to_string()).unwrap();
    expect_error(
        &["transform", "--map", &arg("wide_scaling.json"), "--states", &s, "--out", &z],
        "wide_scaling.json: state map: unit-box maxima: found 2, expected 1 (one per minimum)",
    );
}

#[test]
fn restarts_list_every_start() {
    let (dir, _) = setup("restarts");
    let (s, s2, a, map) = (dir.arg("s.csv"), dir.arg("s2.csv"), dir.arg("a.npy"), dir.arg("map.json"));
    let args =
        ["fit", "--states", &s, "--next-states", &s2, "--actions", &a, "--n-components", "2", "--max-evals", "10"];
    let out = pp(&[&args[..], &["--restarts", "2", "--seed", "5", "--out", &map]].concat());
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(out.stderr.contains("restarts: kept start") && out.stderr.contains("of 3"), "{}", out.stderr);
    let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
    assert_eq!(json["trace"]["starts"].as_array().unwrap().len(), 3);
}

/// Residual sum of squares of the least-squares fit of `y` on `[x0, x1, 1]`.
#[allow(clippy::needless_range_loop)] // a textbook elimination reads best with indices
fn residual_on_first_two(states: &[Vec<f64>], y: &[f64]) -> f64 {
    // Normal equations, 3 x 3, by Gaussian elimination.
    let rows: Vec<[f64; 3]> = states.iter().map(|s| [s[0], s[1], 1.0]).collect();
    let mut m = [[0.0; 4]; 3];
    for (r, &t) in rows.iter().zip(y) {
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += r[i] * r[j];
            }
            m[i][3] += r[i] * t;
        }
    }
    for p in 0..3 {
        for i in p + 1..3 {
            let f = m[i][p] / m[p][p];
            for j in p..4 {
                m[i][j] -= f * m[p][j];
            }
        }
    }
    let mut b = [0.0; 3];
    for i in (0..3).rev() {
        b[i] = (m[i][3] - (i + 1..3).map(|j| m[i][j] * b[j]).sum::<f64>()) / m[i][i];
    }
    rows.iter().zip(y).map(|(r, t)| (t - (0..3).map(|j| r[j] * b[j]).sum::<f64>()).powi(2)).sum()
}

#[test]
fn baselines_then_transform() {
    let (dir, d) = setup("baseline");
    let (s, s2, a) = (dir.arg("s.csv"), dir.arg("s2.csv"), dir.arg("a.npy"));
    for method in ["pca", "tica", "linear"] {
        let (map, z) = (dir.arg(&format!("{method}.json")), dir.arg(&format!("{method}.csv")));
        let out = pp(&[
            "baseline",
            method,
            "--states",
            &s,
            "--next-states",
            &s2,
            "--actions",
            &a,
            "--n-components",
            "2",
            "--out",
            &map,
        ]);
        assert_eq!(out.code, Some(0), "{method}: {}", out.stderr);
        assert!(out.stderr.contains("closed form"), "{}", out.stderr);
        let out = pp(&["transform", "--map", &map, "--states", &s, "--out", &z]);
        assert_eq!(out.code, Some(0), "{method}: {}", out.stderr);
        let text = fs::read_to_string(&z).unwrap();
        let cols: Vec<Vec<f64>> = text.lines().map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
        assert_eq!((cols.len(), cols[0].len()), (N, 2));
        assert!(cols.iter().flatten().all(|v| (-1e-12..=1.0 + 1e-12).contains(v)), "{method}");
        if method == "linear" {
            // The first two coordinates follow an exact linear law per action: the linear
            // predictive projection is an affine function of them alone.
            for c in 0..2 {
                let y: Vec<f64> = cols.iter().map(|r| r[c]).collect();
                let var: f64 = {
                    let mean = y.iter().sum::<f64>() / N as f64;
                    y.iter().map(|v| (v - mean).powi(2)).sum()
                };
                assert!(residual_on_first_two(&d.states, &y) < 1e-12 * var, "component {c}");
            }
        }
    }
    // The linear start of the fit.
    let map = dir.arg("fit.json");
    let out = pp(&[
        "fit",
        "--states",
        &s,
        "--next-states",
        &s2,
        "--actions",
        &a,
        "--n-components",
        "2",
        "--max-evals",
        "10",
        "--init",
        "linear",
        "--out",
        &map,
    ]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    // Errors name what to fix.
    let base = |dim: &'static str| {
        vec![
            "baseline",
            "tica",
            "--states",
            &s,
            "--next-states",
            &s2,
            "--actions",
            &a,
            "--n-components",
            dim,
            "--out",
            &map,
        ]
    };
    expect_error(&base("5"), "--n-components");
    expect_error(&base("0"), "n_components");
    // --whitening keeps that many components for tica and linear; pca has its own.
    for method in ["tica", "linear"] {
        let mut args = base("2");
        args[1] = method;
        args.extend(["--whitening", "3"]);
        let out = pp(&args);
        assert_eq!(out.code, Some(0), "{method}: {}", out.stderr);
        let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
        assert_eq!(json["projection"][0].as_array().map(Vec::len), Some(3), "{json}");
    }
    let mut pca = base("2");
    pca[1] = "pca";
    pca.extend(["--whitening", "3"]);
    expect_error(&pca, "--whitening: applies to tica and linear");
    let out = pp(&[
        "baseline",
        "nonsense",
        "--states",
        &s,
        "--next-states",
        &s2,
        "--actions",
        &a,
        "--n-components",
        "2",
        "--out",
        &map,
    ]);
    assert_eq!(out.code, Some(2));
}

#[test]
fn rewards_turn_the_reward_term_on() {
    let (dir, d) = setup("rewards");
    let (s, s2, a, map) = (dir.arg("s.csv"), dir.arg("s2.csv"), dir.arg("a.npy"), dir.arg("map.json"));
    // A reward that depends on the first state coordinate.
    let r: Vec<f64> = d.states.iter().map(|row| if row[0] > 0.0 { -1.0 } else { 0.0 }).collect();
    write_npy(&dir.path("r.npy"), &[N as u64], &r);
    write_csv(&dir.path("r2.csv"), &r.iter().map(|&v| vec![v, v]).collect::<Vec<_>>());
    write_npy(&dir.path("flat.npy"), &[N as u64], &vec![0.5; N]);
    write_npy(&dir.path("short.npy"), &[3], &[0.0, 1.0, 0.0]);
    let rewards = dir.arg("r.npy");
    let args =
        ["fit", "--states", &s, "--next-states", &s2, "--actions", &a, "--n-components", "2", "--max-evals", "10"];
    let out = pp(&[&args[..], &["--rewards", &rewards, "--out", &map]].concat());
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(out.stderr.contains("reward term: weight 100,"), "{}", out.stderr);
    // The reward-led start runs after [I 0]: two starts.
    let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&map).unwrap()).unwrap();
    let starts = json["trace"]["starts"].as_array().unwrap();
    assert_eq!(starts.len(), 2);
    assert_eq!(starts[1]["init"], "reward_led", "{}", starts[1]);
    let out = pp(&[&args[..], &["--rewards", &rewards, "--reward-weight", "3.5", "--out", &map]].concat());
    assert!(out.code == Some(0) && out.stderr.contains("reward term: weight 3.5,"), "{}", out.stderr);
    // Weight 0: the plain fit.
    let out = pp(&[&args[..], &["--rewards", &rewards, "--reward-weight", "0", "--out", &map]].concat());
    assert!(out.code == Some(0) && !out.stderr.contains("reward term"), "{}", out.stderr);
    // Bad inputs: one line naming the problem.
    let bad = |extra: &[&str], needle: &str| expect_error(&[&args[..], extra, &["--out", &map]].concat(), needle);
    bad(&["--rewards", &dir.arg("r2.csv")], "one reward per sample");
    bad(&["--rewards", &dir.arg("short.npy")], "every sample needs a reward");
    bad(&["--rewards", &dir.arg("flat.npy")], "nothing to predict");
    bad(&["--rewards", &rewards, "--reward-weight=-1"], "--reward-weight");
    bad(&["--rewards", &rewards, "--method", "fast"], "no reward channel");
    let out = pp(&[&args[..], &["--reward-weight", "2", "--out", &map]].concat());
    assert_eq!(out.code, Some(2), "--reward-weight needs --rewards: {}", out.stderr);
}

#[test]
fn uint8_and_float32_frames_are_memory_mapped_and_fit_alike() {
    let (dir, d) = setup("frames");
    // The states quantised to 0..=255 (as a camera would): u8 and the same values as f32.
    let q = |rows: &[Vec<f64>]| -> Vec<u8> { flat(rows).iter().map(|v| ((v + 1.0) * 127.0).round() as u8).collect() };
    let (s8, s28) = (q(&d.states), q(&d.next_states));
    let shape = [N as u64, D as u64];
    write_npy(&dir.path("s8.npy"), &shape, &s8);
    write_npy(&dir.path("s28.npy"), &shape, &s28);
    let widen = |v: &[u8]| -> Vec<f32> { v.iter().map(|&x| f32::from(x)).collect() };
    write_npy(&dir.path("s32.npy"), &shape, &widen(&s8));
    write_npy(&dir.path("s232.npy"), &shape, &widen(&s28));
    write_npy(&dir.path("short.npy"), &[N as u64 - 1, D as u64], &s28[D..]);
    let a = dir.arg("a.npy");
    let mut maps = Vec::new();
    for (s, s2, out) in [("s8.npy", "s28.npy", "m8.json"), ("s32.npy", "s232.npy", "m32.json")] {
        let (s, s2, m) = (dir.arg(s), dir.arg(s2), dir.arg(out));
        let args = ["fit", "--states", &s, "--next-states", &s2, "--actions", &a, "--n-components", "2"];
        let out = pp(&[&args[..], &["--max-evals", "20", "--whitening", "3", "--out", &m]].concat());
        assert_eq!(out.code, Some(0), "{}", out.stderr);
        assert!(out.stderr.contains("memory-mapped"), "{}", out.stderr);
        let json: serde_json::Value = serde_json::from_str(&fs::read_to_string(&m).unwrap()).unwrap();
        maps.push(json["projection"].clone());
    }
    assert_eq!(maps[0], maps[1], "u8 and f32 frames of the same values fit the same A");
    // The map reads the frames in place too, with the numbers of the float64 file.
    write_npy(&dir.path("s8f64.npy"), &shape, &s8.iter().map(|&x| f64::from(x)).collect::<Vec<_>>());
    let read = |name: &str| -> Vec<f64> {
        let (m, s, z) = (dir.arg("m8.json"), dir.arg(name), dir.arg(&format!("z-{name}")));
        let out = pp(&["transform", "--map", &m, "--states", &s, "--out", &z]);
        assert_eq!(out.code, Some(0), "{}", out.stderr);
        let bytes = fs::read(dir.path(&format!("z-{name}"))).unwrap();
        npyz::NpyFile::new(&bytes[..]).unwrap().into_vec::<f64>().unwrap()
    };
    let (z8, z64) = (read("s8.npy"), read("s8f64.npy"));
    assert!(z8.iter().zip(&z64).all(|(a, b)| (a - b).abs() < 1e-9));
    let (s, short) = (dir.arg("s8.npy"), dir.arg("short.npy"));
    expect_error(
        &["fit", "--states", &s, "--next-states", &short, "--actions", &a, "--n-components", "2", "--out", "x.json"],
        "rows but",
    );
    let base = ["fit", "--states", &s, "--next-states", &s, "--actions", &a, "--n-components", "2"];
    expect_error(
        &[&base[..], &["--whitening-solver", "fast"]].concat(),
        "use auto, exact, randomized or randomized:SEED",
    );
    expect_error(&[&base[..], &["--whitening-solver", "randomized", "--out", "x.json"]].concat(), "whitening_solver");
}
