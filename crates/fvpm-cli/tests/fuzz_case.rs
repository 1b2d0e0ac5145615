//! Fuzzing the case input (issue 5, reliability): random mutations of cases/scratch.toml
//! (keys dropped, values replaced by other types or by NaN/±inf/huge/negative/tiny
//! numbers, unknown keys, whole sections replaced), random edits of its text, garbage text
//! and random `--set` items go through `case::parse`, and a smaller set through the CLI's
//! `check` path. Never a panic: always a case or a `CaseError` whose message names the file;
//! an accepted case validates and reads back from its effective text unchanged.
//!
//! Bounded: about 1,500 parser inputs and 36 `check` runs, under a second in the dev profile.

use fvpm_core::case;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};

const FILE: &str = "fuzz.toml";

fn base_text() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/scratch.toml");
    std::fs::read_to_string(path).expect("cases/scratch.toml")
}

fn base_table() -> toml::Table {
    toml::from_str(&base_text()).expect("the seed case parses")
}

/// Every leaf key path of a table, e.g. ["indenter", "depth"].
fn leaves(t: &toml::Table, prefix: &[String], out: &mut Vec<Vec<String>>) {
    for (k, v) in t {
        let mut p = prefix.to_vec();
        p.push(k.clone());
        match v {
            toml::Value::Table(sub) => leaves(sub, &p, out),
            _ => out.push(p),
        }
    }
}

fn all_leaves() -> Vec<Vec<String>> {
    let mut v = Vec::new();
    leaves(&base_table(), &[], &mut v);
    v
}

/// Numbers that break naive validation.
fn nasty_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(-1.0),
        Just(1e300),
        Just(-1e300),
        Just(1e-300),
        Just(5e-324),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        (-300i32..300, any::<bool>()).prop_map(|(e, neg)| {
            let v = 10f64.powi(e);
            if neg {
                -v
            } else {
                v
            }
        }),
        any::<f64>(),
    ]
}

/// A TOML value of any kind.
fn any_value() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        4 => nasty_float().prop_map(toml::Value::Float),
        2 => any::<i64>().prop_map(toml::Value::Integer),
        1 => any::<bool>().prop_map(toml::Value::Boolean),
        1 => ".{0,12}".prop_map(toml::Value::String),
        1 => prop::collection::vec(nasty_float(), 0..4)
            .prop_map(|v| toml::Value::Array(v.into_iter().map(toml::Value::Float).collect())),
        1 => Just(toml::Value::Table(toml::Table::new())),
    ]
}

/// Values that a case must reject or that leave the particle count as it is: no positive
/// numbers, which on specimen keys could ask for millions of particles in `check`.
fn rejected_value() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-1.0),
            Just(-1e300)
        ]
        .prop_map(toml::Value::Float),
        (i64::MIN..=0).prop_map(toml::Value::Integer),
        any::<bool>().prop_map(toml::Value::Boolean),
        ".{0,8}".prop_map(toml::Value::String),
        Just(toml::Value::Array(Vec::new())),
        Just(toml::Value::Table(toml::Table::new())),
    ]
}

#[derive(Debug, Clone)]
enum Mutation {
    Drop(usize),
    Set(usize, toml::Value),
    Unknown(usize, String, toml::Value),
    Section(usize, toml::Value),
}

fn mutation(values: BoxedStrategy<toml::Value>, drops: bool) -> BoxedStrategy<Mutation> {
    let n = all_leaves().len();
    let mut options: Vec<(u32, BoxedStrategy<Mutation>)> = vec![
        (
            5,
            (0..n, values.clone())
                .prop_map(|(k, v)| Mutation::Set(k, v))
                .boxed(),
        ),
        (
            1,
            (0..n, "[a-z_]{1,10}", values.clone())
                .prop_map(|(k, name, v)| Mutation::Unknown(k, name, v))
                .boxed(),
        ),
        (
            1,
            (0..n, values)
                .prop_map(|(k, v)| Mutation::Section(k, v))
                .boxed(),
        ),
    ];
    if drops {
        options.push((2, (0..n).prop_map(Mutation::Drop).boxed()));
    }
    proptest::strategy::Union::new_weighted(options).boxed()
}

fn apply(table: &mut toml::Table, leaves: &[Vec<String>], m: &Mutation) {
    let path = |k: usize| &leaves[k % leaves.len()];
    // the table holding a path's last key, if the path still exists as tables
    fn parent<'a>(t: &'a mut toml::Table, path: &[String]) -> Option<&'a mut toml::Table> {
        let mut cur = t;
        for part in &path[..path.len() - 1] {
            cur = cur.get_mut(part)?.as_table_mut()?;
        }
        Some(cur)
    }
    match m {
        Mutation::Drop(k) => {
            let p = path(*k);
            if let Some(t) = parent(table, p) {
                t.remove(p.last().unwrap());
            }
        }
        Mutation::Set(k, v) => {
            let p = path(*k);
            if let Some(t) = parent(table, p) {
                t.insert(p.last().unwrap().clone(), v.clone());
            }
        }
        Mutation::Unknown(k, name, v) => {
            let p = path(*k);
            if let Some(t) = parent(table, p) {
                t.insert(format!("x_{name}"), v.clone());
            }
        }
        Mutation::Section(k, v) => {
            let p = path(*k);
            table.insert(p[0].clone(), v.clone());
        }
    }
}

/// The property every input must satisfy.
fn parse_never_panics(text: &str, overrides: &[String]) -> Result<(), TestCaseError> {
    match case::parse(text, FILE, overrides) {
        Ok((c, effective)) => {
            prop_assert!(c.validate(FILE).is_ok());
            let (again, _) = case::parse(&effective, FILE, &[])
                .map_err(|e| TestCaseError::fail(format!("effective text rejected: {e}")))?;
            prop_assert_eq!(again, c);
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with(FILE), "message without the file: {}", msg);
            prop_assert!(msg.len() > FILE.len() + 2, "empty message: {}", msg);
        }
    }
    Ok(())
}

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(config(600))]
    #[test]
    fn mutated_tables(ms in prop::collection::vec(mutation(any_value().boxed(), true), 1..5)) {
        let leaves = all_leaves();
        let mut t = base_table();
        for m in &ms {
            apply(&mut t, &leaves, m);
        }
        let text = toml::to_string(&t).unwrap();
        parse_never_panics(&text, &[])?;
    }
}

proptest! {
    #![proptest_config(config(400))]
    #[test]
    fn edited_text(edits in prop::collection::vec((any::<prop::sample::Index>(), 0usize..4, ".{0,6}"), 1..6)) {
        let mut chars: Vec<char> = base_text().chars().collect();
        for (at, op, s) in &edits {
            let i = at.index(chars.len() + 1);
            match op {
                0 => { chars.splice(i..i, s.chars()); }
                1 => { chars.drain(i..(i + s.len()).min(chars.len())); }
                2 => { chars.truncate(i); }
                _ => {
                    let end = (i + s.chars().count()).min(chars.len());
                    chars.splice(i..end, s.chars());
                }
            }
        }
        let text: String = chars.into_iter().collect();
        parse_never_panics(&text, &[])?;
    }

    #[test]
    fn garbage_text(text in ".{0,200}") {
        parse_never_panics(&text, &[])?;
    }
}

proptest! {
    #![proptest_config(config(300))]
    #[test]
    fn random_overrides(items in prop::collection::vec(
        prop_oneof![
            ".{0,20}",
            "[a-z_.]{0,24}=.{0,12}",
            (prop::sample::select(all_leaves()), any_value())
                .prop_map(|(p, v)| format!("{}={}", p.join("."), v)),
            (prop::sample::select(all_leaves()), "[a-z]{1,4}")
                .prop_map(|(p, s)| format!("{}.{s}=1", p.join("."))),
        ],
        1..4,
    )) {
        parse_never_panics(&base_text(), &items)?;
    }
}

/// The tiny scene of the CLI tests, as `--set` items.
fn tiny_sets() -> Vec<String> {
    [
        "specimen.finest_spacing=80e-6",
        "specimen.refined_radius=250e-6",
        "specimen.total_radius=0.5e-3",
        "specimen.scratch_length=0.6e-3",
        "indenter.start_x=0.15e-3",
        "indenter.slide_distance=0.2e-3",
        "indenter.depth=30e-6",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

proptest! {
    #![proptest_config(config(24))]
    #[test]
    fn check_path(ms in prop::collection::vec(mutation(rejected_value().boxed(), false), 1..3)) {
        // the tiny case as a table, then mutations that cannot grow the specimen
        let (_, tiny) = case::parse(&base_text(), FILE, &tiny_sets()).unwrap();
        let mut t: toml::Table = toml::from_str(&tiny).unwrap();
        let leaves = all_leaves();
        for m in &ms {
            apply(&mut t, &leaves, m);
        }
        let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-check");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(FILE);
        std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
        let code = fvpm_cli::main_with_args(["fvpm", "check", path.to_str().unwrap()]);
        prop_assert!([0, 2, 3].contains(&code), "exit code {}", code);
        // a case the parser rejects is exit code 2 in `check`
        if case::load(&path, &[]).is_err() {
            prop_assert_eq!(code, 2);
        }
    }
}

proptest! {
    #![proptest_config(config(12))]
    #[test]
    fn check_path_on_plausible_cases(
        edits in prop::collection::vec((any::<prop::sample::Index>(), 0.25f64..4.0, any::<bool>()), 1..4)
    ) {
        // the tiny case with keys outside [specimen] scaled by 1/4..4 or dropped: mostly
        // valid cases, so `check` builds the scene and runs its probe steps
        let (_, tiny) = case::parse(&base_text(), FILE, &tiny_sets()).unwrap();
        let mut t: toml::Table = toml::from_str(&tiny).unwrap();
        let leaves: Vec<Vec<String>> = all_leaves()
            .into_iter()
            .filter(|p| p[0] != "specimen" && p[0] != "output")
            .collect();
        for (at, factor, drop) in &edits {
            let p = &leaves[at.index(leaves.len())];
            let mut cur = &mut t;
            for part in &p[..p.len() - 1] {
                cur = cur.get_mut(part).unwrap().as_table_mut().unwrap();
            }
            let key = p.last().unwrap();
            if *drop {
                cur.remove(key);
            } else if let Some(toml::Value::Float(v)) = cur.get(key).cloned() {
                cur.insert(key.clone(), toml::Value::Float(v * factor));
            }
        }
        let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-check-plausible");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(FILE);
        std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
        let code = fvpm_cli::main_with_args(["fvpm", "check", path.to_str().unwrap()]);
        prop_assert!([0, 2, 3].contains(&code), "exit code {}", code);
        // only a case the parser rejects gives exit code 2 (a scene that cannot be built
        // would too, but none of these edits touch the specimen)
        if code != 2 {
            prop_assert!(case::load(&path, &[]).is_ok());
        }
    }
}
